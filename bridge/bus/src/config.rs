//! Zenoh session configuration for handsim.
//!
//! Defaults (no user file): peer mode, multicast scouting off, the plant *listens* on one
//! explicit loopback endpoint and controllers *connect* to it (nothing to install or start
//! beside handsim). A user Zenoh config file (`--zenoh-config FILE`, JSON5) replaces all of
//! this verbatim, so a deployment can use routers, TLS, access control: handsim then sets
//! nothing itself.
//!
//! Latency knobs (DESIGN-NOTES §3): `transport/unicast/lowlatency = true` needs
//! `transport/unicast/qos/enabled = false` (the session fails to open otherwise), and both
//! peers must agree on them. [`BusConfig::low_latency`] sets both.

use std::path::{Path, PathBuf};

use crate::BusError;

/// Default loopback endpoint of the plant.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Which side of the lockstep a session is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Listens on the endpoint.
    Plant,
    /// Connects to the endpoint (also tools: swap, recorders).
    Controller,
}

#[derive(Debug, Clone, PartialEq)]
pub struct BusConfig {
    /// `tcp/127.0.0.1:PORT`: the plant listens there, controllers connect there.
    pub endpoint: String,
    /// `transport/unicast/lowlatency = true` + `qos/enabled = false` (both sides must agree).
    pub low_latency: bool,
    /// Link lease (`transport/link/tx/lease`): how long a hung (not killed) peer takes to be
    /// declared dead; Zenoh's default is 10 000 ms. A killed process is seen at once (TCP reset).
    pub link_lease_ms: Option<u64>,
    /// A Zenoh JSON5 config file used verbatim instead of all of the above.
    pub user_file: Option<PathBuf>,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            endpoint: DEFAULT_ENDPOINT.into(),
            low_latency: false,
            link_lease_ms: None,
            user_file: None,
        }
    }
}

impl BusConfig {
    /// Loopback endpoint on `port`.
    pub fn loopback(port: u16) -> Self {
        Self {
            endpoint: format!("tcp/127.0.0.1:{port}"),
            ..Self::default()
        }
    }

    /// The Zenoh config of a `role` session.
    pub fn zenoh_config(&self, role: Role) -> Result<zenoh::Config, BusError> {
        if let Some(path) = &self.user_file {
            return zenoh::Config::from_file(path).map_err(|e| BusError::Config(format!("{}: {e}", path.display())));
        }
        let mut c = zenoh::Config::default();
        let endpoint = serde_json::to_string(&self.endpoint).expect("a string serialises");
        let mut set = |key: &str, value: &str| {
            c.insert_json5(key, value)
                .map_err(|e| BusError::Config(format!("{key} = {value}: {e}")))
        };
        set("mode", "\"peer\"")?;
        set("scouting/multicast/enabled", "false")?;
        match role {
            Role::Plant => {
                set("listen/endpoints", &format!("[{endpoint}]"))?;
                set("connect/endpoints", "[]")?;
            }
            Role::Controller => {
                set("listen/endpoints", "[]")?;
                set("connect/endpoints", &format!("[{endpoint}]"))?;
                // Wait up to 10 s for the plant at open, retrying quickly (Zenoh's first retry
                // is after 1 s by default), and fail rather than run alone.
                set("connect/timeout_ms", "10000")?;
                set("connect/exit_on_failure", "true")?;
                // (`connect/retry` is an optional section: set it whole, its sub-keys alone
                // are "unknown keys".)
                set(
                    "connect/retry",
                    "{ period_init_ms: 50, period_max_ms: 500, period_increase_factor: 2 }",
                )?;
            }
        }
        if self.low_latency {
            set("transport/unicast/lowlatency", "true")?;
            set("transport/unicast/qos/enabled", "false")?;
        }
        if let Some(ms) = self.link_lease_ms {
            set("transport/link/tx/lease", &ms.to_string())?;
        }
        Ok(c)
    }

    /// Opens a `role` session (blocking).
    pub fn open(&self, role: Role) -> Result<zenoh::Session, BusError> {
        use zenoh::Wait;
        zenoh::open(self.zenoh_config(role)?).wait().map_err(BusError::zenoh)
    }
}

/// Where the Zenoh config of a router (`handsim router`) comes from.
#[derive(Debug, Clone, Copy)]
pub enum RouterConfig<'a> {
    /// Listen on this endpoint, multicast scouting off.
    Listen(&'a str),
    /// A Zenoh JSON5 file used verbatim (TLS, access control…); its `mode` must be `router`.
    File(&'a Path),
}

impl RouterConfig<'_> {
    /// The Zenoh config of the router.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, BusError> {
        match *self {
            RouterConfig::Listen(endpoint) => {
                let mut c = zenoh::Config::default();
                let endpoint_json = serde_json::to_string(endpoint).expect("a string serialises");
                for (key, value) in [
                    ("mode", "\"router\"".to_string()),
                    ("scouting/multicast/enabled", "false".to_string()),
                    ("listen/endpoints", format!("[{endpoint_json}]")),
                ] {
                    c.insert_json5(key, &value)
                        .map_err(|e| BusError::Config(format!("{key} = {value}: {e}")))?;
                }
                Ok(c)
            }
            RouterConfig::File(path) => {
                let c =
                    zenoh::Config::from_file(path).map_err(|e| BusError::Config(format!("{}: {e}", path.display())))?;
                // A client or peer file would open a session that routes nothing for others:
                // the deployment would fail later, far from its cause.
                let mode = c
                    .get_json("mode")
                    .map_err(|e| BusError::Config(format!("{}: {e}", path.display())))?;
                if mode != "\"router\"" {
                    let mode = if mode == "null" {
                        "not set (Zenoh's default: peer)".to_string()
                    } else {
                        mode
                    };
                    return Err(BusError::Config(format!(
                        "{}: mode is {mode}; handsim router needs mode: \"router\"",
                        path.display()
                    )));
                }
                Ok(c)
            }
        }
    }
}

/// Opens a Zenoh router (blocking): the hub of a multi-host deployment, whose plant and
/// controllers connect to it in client mode.
pub fn open_router(config: RouterConfig) -> Result<zenoh::Session, BusError> {
    use zenoh::Wait;
    zenoh::open(config.zenoh_config()?).wait().map_err(BusError::zenoh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_and_low_latency_configs_are_accepted() {
        for low_latency in [false, true] {
            let cfg = BusConfig {
                low_latency,
                link_lease_ms: Some(1000),
                ..BusConfig::loopback(17447)
            };
            for role in [Role::Plant, Role::Controller] {
                let z = cfg.zenoh_config(role).unwrap();
                let json = format!("{z}");
                assert!(json.contains("17447"), "{json}");
            }
        }
    }

    #[test]
    fn a_user_file_is_used_verbatim() {
        let dir = std::env::temp_dir().join(format!("bus-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("z.json5");
        std::fs::write(
            &path,
            r#"{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:9999"] } }"#,
        )
        .unwrap();
        let cfg = BusConfig {
            user_file: Some(path.clone()),
            ..BusConfig::default()
        };
        let json = format!("{}", cfg.zenoh_config(Role::Plant).unwrap());
        // Nothing of ours was added: mode stays client, multicast scouting untouched.
        assert!(json.contains("9999") && json.contains(r#""mode":"client""#), "{json}");
        assert!(!json
            .contains(r#""multicast":{"address":null,"autoconnect":null,"autoconnect_strategy":null,"enabled":false"#));
        std::fs::write(&path, "{ not json5").unwrap();
        assert!(matches!(cfg.zenoh_config(Role::Plant), Err(BusError::Config(_))));
    }

    #[test]
    fn a_router_file_must_say_mode_router() {
        let dir = std::env::temp_dir().join(format!("bus-router-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.json5");
        let config = RouterConfig::File(&path);
        std::fs::write(
            &path,
            r#"{ mode: "router", listen: { endpoints: ["tcp/127.0.0.1:9998"] } }"#,
        )
        .unwrap();
        assert!(format!("{}", config.zenoh_config().unwrap()).contains("9998"));
        for (text, said) in [
            (r#"{ mode: "client" }"#, r#"mode is "client""#),
            ("{}", "mode is not set (Zenoh's default: peer)"),
        ] {
            std::fs::write(&path, text).unwrap();
            let error = config.zenoh_config().unwrap_err().to_string();
            assert!(
                error.contains(&path.display().to_string()) && error.contains(said),
                "{error}"
            );
        }
    }
}
