//! Zenoh session configuration for handsim.
//!
//! Defaults (no user file): peer mode, multicast scouting and gossip off (a session connects
//! to the endpoint it is given and to nothing it hears about), the plant *listens* on one
//! explicit loopback endpoint and controllers *connect* to it (nothing to install or start
//! beside handsim). A user Zenoh config file (`--zenoh-config FILE`, JSON5) replaces all of
//! this verbatim, so a deployment can use routers, TLS, access control: handsim then sets
//! nothing itself.
//!
//! The loopback bus is closed by Zenoh's user/password authentication
//! (`transport/auth/usrpwd`): it authenticates the side that *connects*, so the plant, the
//! listener, holds the dictionary and every other session presents the user and password of
//! a [`Credentials`] file (mode 0600). The plant creates that file if it is absent; the others
//! wait for it. Without `--credentials` the file is this user's file of the port
//! ([`port_credentials_path`]), so that `handsim plant` and `handsim controller` on the same
//! port find each other with no option.
//!
//! Latency knobs (DESIGN-NOTES §3): `transport/unicast/lowlatency = true` needs
//! `transport/unicast/qos/enabled = false` (the session fails to open otherwise), and both
//! peers must agree on them. [`BusConfig::low_latency`] sets both.
//!
//! Same-host transports ([`Transport`]): a loopback bus runs over TCP by default; `unix` puts
//! it on a Unix stream socket in [`private_dir`] (`port-P.sock`: the port still names the bus),
//! and `shm` adds Zenoh's shared memory on that socket, with the size threshold of Zenoh's
//! implicit copy into shared memory lowered to [`SHM_THRESHOLD_BYTES`] (Zenoh's default, 3 KiB,
//! is larger than a State). Every other transport keeps shared memory off, so that a TCP bus
//! behaves as it did before Zenoh's shared memory was compiled in.

use std::fs;
use std::io::Write;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::BusError;

/// Default loopback endpoint of the plant.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Default loopback port of the plant (that of [`DEFAULT_ENDPOINT`]).
pub const DEFAULT_PORT: u16 = 7447;

/// How long a connecting session waits for the plant: for its credentials file, then (Zenoh's
/// `connect/timeout_ms`) for its endpoint.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

/// Messages of at least this many bytes go through shared memory on a `shm` bus (Zenoh's
/// `transport_optimization/message_size_threshold`): every State and Command does.
pub const SHM_THRESHOLD_BYTES: usize = 1;

/// How the two ends of a loopback bus are linked (both must agree).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Transport {
    /// `tcp/127.0.0.1:PORT`.
    #[default]
    Tcp,
    /// `unixsock-stream/DIR/port-PORT.sock`, `DIR` this user's [`private_dir`].
    Unix,
    /// The Unix socket carrying descriptors of messages in Zenoh's shared memory.
    Shm,
}

impl Transport {
    /// Every transport, in the order the bench measures them.
    pub const ALL: [Transport; 3] = [Transport::Tcp, Transport::Unix, Transport::Shm];

    /// The command-line name (what [`str::parse`] reads back).
    pub fn name(self) -> &'static str {
        match self {
            Self::Tcp => "tcp",
            Self::Unix => "unix",
            Self::Shm => "shm",
        }
    }

    /// Whether this build has it (`shm` needs the `shm` feature).
    pub fn is_built(self) -> bool {
        self != Self::Shm || cfg!(feature = "shm")
    }

    /// The plant's endpoint of the loopback bus on `port`.
    pub fn endpoint(self, port: u16) -> Result<String, BusError> {
        match self {
            Self::Tcp => Ok(format!("tcp/127.0.0.1:{port}")),
            Self::Unix | Self::Shm => Ok(format!("unixsock-stream/{}", unix_socket_path(port)?.display())),
        }
    }
}

impl std::str::FromStr for Transport {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let transport = Self::ALL
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| format!("unknown transport {s:?} (tcp, unix, shm)"))?;
        if !transport.is_built() {
            return Err(format!(
                "transport {s:?}: this handsim is built without Zenoh's shared memory (the `shm` feature, on by default)"
            ));
        }
        Ok(transport)
    }
}

/// Which side of the lockstep a session is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Listens on the endpoint.
    Plant,
    /// Connects to the endpoint (also tools: swap, recorders).
    Controller,
}

/// Which credentials file a loopback session uses.
#[derive(Debug, Clone, PartialEq)]
pub enum CredentialsFile {
    /// This user's file of the port: [`port_credentials_path`].
    PortDefault(u16),
    /// A file named by the user (`--credentials FILE`).
    Path(PathBuf),
}

impl CredentialsFile {
    /// The file's path (for [`CredentialsFile::PortDefault`], the private directory is created
    /// or checked).
    pub fn path(&self) -> Result<PathBuf, BusError> {
        match self {
            CredentialsFile::PortDefault(port) => port_credentials_path(*port),
            CredentialsFile::Path(path) => Ok(path.clone()),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct BusConfig {
    /// `tcp/127.0.0.1:PORT` (or the port's Unix socket, [`Transport`]): the plant listens
    /// there, controllers connect there.
    pub endpoint: String,
    /// The user and password of the loopback bus.
    pub credentials: CredentialsFile,
    /// `transport/unicast/lowlatency = true` + `qos/enabled = false` (both sides must agree).
    pub low_latency: bool,
    /// Link lease (`transport/link/tx/lease`): how long a hung (not killed) peer takes to be
    /// declared dead; Zenoh's default is 10 000 ms. A killed process is seen at once (TCP reset).
    pub link_lease_ms: Option<u64>,
    /// A Zenoh JSON5 config file used verbatim instead of all of the above.
    pub user_file: Option<PathBuf>,
    /// Zenoh's shared memory for messages of [`SHM_THRESHOLD_BYTES`] or more
    /// ([`Transport::Shm`]), between sessions that both enable it (with one that does not,
    /// messages go over the link). Off: shared memory is disabled.
    pub shared_memory: bool,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self::loopback(DEFAULT_PORT)
    }
}

impl BusConfig {
    /// Loopback endpoint on `port`, with this user's credentials file of the port.
    pub fn loopback(port: u16) -> Self {
        Self {
            endpoint: format!("tcp/127.0.0.1:{port}"),
            credentials: CredentialsFile::PortDefault(port),
            low_latency: false,
            link_lease_ms: None,
            user_file: None,
            shared_memory: false,
        }
    }

    /// The loopback bus on `port` over `transport`, with the credentials file `credentials`
    /// (`None`: this user's file of the port).
    pub fn loopback_over(transport: Transport, port: u16, credentials: Option<PathBuf>) -> Result<Self, BusError> {
        Ok(Self {
            endpoint: transport.endpoint(port)?,
            shared_memory: transport == Transport::Shm,
            ..Self::loopback_with(port, credentials)
        })
    }

    /// Loopback endpoint on `port`, with the credentials file `credentials` (`None`: this user's
    /// file of the port).
    pub fn loopback_with(port: u16, credentials: Option<PathBuf>) -> Self {
        let credentials = match credentials {
            Some(path) => CredentialsFile::Path(path),
            None => CredentialsFile::PortDefault(port),
        };
        Self {
            credentials,
            ..Self::loopback(port)
        }
    }

    /// The plant's endpoint `PROTOCOL/HOST:PORT` (e.g. `tcp/127.0.0.1:7447`), with the credentials
    /// file `credentials` (`None`: this user's file of the endpoint's port); or its Unix socket
    /// `unixsock-stream/PATH` (`handsim plant --transport unix|shm`), whose credentials file
    /// must be given.
    pub fn at_endpoint(endpoint: &str, credentials: Option<PathBuf>) -> Result<Self, BusError> {
        if let Some(path) = endpoint.strip_prefix("unixsock-stream/").filter(|p| !p.is_empty()) {
            let credentials = credentials.ok_or_else(|| {
                BusError::Config(format!(
                    "endpoint {endpoint:?}: a Unix socket has no port to find the credentials file by: give it"
                ))
            })?;
            return Ok(Self {
                endpoint: format!("unixsock-stream/{path}"),
                ..Self::loopback_with(DEFAULT_PORT, Some(credentials))
            });
        }
        if endpoint.starts_with("tls/") {
            check_tls_built(&format!("endpoint {endpoint:?}"))?;
        }
        let port = endpoint
            .split_once('/')
            .filter(|(protocol, _)| !protocol.is_empty())
            .and_then(|(_, address)| address.rsplit_once(':'))
            .filter(|(host, _)| !host.is_empty())
            .and_then(|(_, port)| port.parse::<u16>().ok())
            .filter(|&port| port > 0)
            .ok_or_else(|| BusError::Config(format!("endpoint {endpoint:?} is not PROTOCOL/HOST:PORT")))?;
        Ok(Self {
            endpoint: endpoint.into(),
            ..Self::loopback_with(port, credentials)
        })
    }

    /// Opens a `role` session (blocking). On the loopback defaults, the plant reads (or
    /// creates) the credentials file and admits only its user; other roles wait for the file
    /// and present its user and password.
    pub fn open(&self, role: Role) -> Result<zenoh::Session, BusError> {
        use zenoh::Wait;
        if let Some(path) = &self.user_file {
            return zenoh::open(user_config(path)?).wait().map_err(BusError::zenoh);
        }
        let path = self.credentials.path()?;
        match role {
            Role::Plant => {
                let credentials = Credentials::load_or_create(&path)?;
                let dictionary = Dictionary::write(&credentials)?;
                let config = self.loopback_config(Auth::Dictionary(&dictionary.path))?;
                // Zenoh reads the dictionary while opening: the file is removed when this returns.
                zenoh::open(config).wait().map_err(BusError::zenoh)
            }
            Role::Controller => {
                let credentials = Credentials::wait_for(&path, CONNECT_TIMEOUT)?;
                zenoh::open(self.loopback_config(Auth::User(&credentials))?)
                    .wait()
                    .map_err(BusError::zenoh)
            }
        }
    }

    /// The Zenoh config of a loopback session: a plant's with `Auth::Dictionary`, a
    /// connecting session's with `Auth::User`.
    fn loopback_config(&self, auth: Auth) -> Result<zenoh::Config, BusError> {
        let mut c = zenoh::Config::default();
        let endpoint = json(&self.endpoint);
        let mut set = |key: &str, value: &str| {
            c.insert_json5(key, value)
                .map_err(|e| BusError::Config(format!("{key} = {value}: {e}")))
        };
        set("mode", "\"peer\"")?;
        set("scouting/multicast/enabled", "false")?;
        // Gossip would make a controller connect to any listener a peer tells of: a stranger's.
        set("scouting/gossip/enabled", "false")?;
        match auth {
            Auth::Dictionary(dictionary) => {
                set("listen/endpoints", &format!("[{endpoint}]"))?;
                set("connect/endpoints", "[]")?;
                set(
                    "transport/auth/usrpwd/dictionary_file",
                    &json(&dictionary.display().to_string()),
                )?;
            }
            Auth::User(credentials) => {
                set("listen/endpoints", "[]")?;
                set("connect/endpoints", &format!("[{endpoint}]"))?;
                // Wait up to 10 s for the plant at open, retrying quickly (Zenoh's first retry
                // is after 1 s by default), and fail rather than run alone.
                set("connect/timeout_ms", &CONNECT_TIMEOUT.as_millis().to_string())?;
                set("connect/exit_on_failure", "true")?;
                // (`connect/retry` is an optional section: set it whole, its sub-keys alone
                // are "unknown keys".)
                set(
                    "connect/retry",
                    "{ period_init_ms: 50, period_max_ms: 500, period_increase_factor: 2 }",
                )?;
                set("transport/auth/usrpwd/user", &json(&credentials.user))?;
                set("transport/auth/usrpwd/password", &json(&credentials.password))?;
            }
        }
        if self.low_latency {
            set("transport/unicast/lowlatency", "true")?;
            set("transport/unicast/qos/enabled", "false")?;
        }
        if let Some(ms) = self.link_lease_ms {
            set("transport/link/tx/lease", &ms.to_string())?;
        }
        set("transport/shared_memory/enabled", &self.shared_memory.to_string())?;
        if self.shared_memory {
            // Initialised at open, not at the first message: the first steps are not slower.
            set("transport/shared_memory/mode", "\"init\"")?;
            set(
                "transport/shared_memory/transport_optimization/message_size_threshold",
                &SHM_THRESHOLD_BYTES.to_string(),
            )?;
        }
        Ok(c)
    }
}

/// A user's Zenoh config file, verbatim.
fn user_config(path: &Path) -> Result<zenoh::Config, BusError> {
    let c = zenoh::Config::from_file(path).map_err(|e| BusError::Config(format!("{}: {e}", path.display())))?;
    for key in ["listen/endpoints", "connect/endpoints"] {
        let endpoints = c
            .get_json(key)
            .map_err(|e| BusError::Config(format!("{}: {key}: {e}", path.display())))?;
        if endpoints.contains("\"tls/") {
            check_tls_built(&format!("{}: {key} = {endpoints}", path.display()))?;
        }
    }
    Ok(c)
}

/// `Ok` if this build has Zenoh's TLS link, else the error that `what` needs it.
fn check_tls_built(what: &str) -> Result<(), BusError> {
    if cfg!(feature = "tls") {
        Ok(())
    } else {
        Err(BusError::Config(format!(
            "{what} names a TLS endpoint, and this handsim is built without TLS (the `tls` feature, on by default)"
        )))
    }
}

/// A string as a JSON5 value.
fn json(s: &str) -> String {
    serde_json::to_string(s).expect("a string serialises")
}

/// What a loopback session authenticates with.
#[derive(Clone, Copy)]
enum Auth<'a> {
    /// The listening plant: the Zenoh dictionary file (`user:password` lines).
    Dictionary(&'a Path),
    /// A connecting session.
    User(&'a Credentials),
}

/// The user and password of a loopback bus, as its credentials file holds them (TOML, mode
/// 0600, readable and writable by its owner only):
///
/// ```toml
/// user = "handsim-…"
/// password = "…"
/// ```
///
/// The user is 1 to 64 of `A-Z a-z 0-9 - _ .`; the password 1 to 256 printable ASCII
/// characters (no space).
#[derive(Clone, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Credentials {
    pub user: String,
    pub password: String,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Credentials")
            .field("user", &self.user)
            .field("password", &"…")
            .finish()
    }
}

impl Credentials {
    /// New random credentials (128-bit user suffix, 256-bit password, from the OS).
    pub fn generate() -> Result<Self, BusError> {
        let hex = |n: usize| -> Result<String, BusError> {
            let mut bytes = vec![0u8; n];
            getrandom::getrandom(&mut bytes)
                .map_err(|e| BusError::Config(format!("no random bytes for the bus credentials: {e}")))?;
            Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
        };
        Ok(Self {
            user: format!("handsim-{}", hex(16)?),
            password: hex(32)?,
        })
    }

    /// Reads a credentials file, refusing one that others may read or write.
    pub fn load(path: &Path) -> Result<Self, BusError> {
        let problem = |problem: String| BusError::Credentials {
            path: path.to_path_buf(),
            problem,
        };
        let meta = fs::metadata(path).map_err(|e| problem(e.to_string()))?;
        let mode = meta.mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(problem(format!(
                "mode {mode:03o} lets other users read or write it (chmod 600 it)"
            )));
        }
        let text = fs::read_to_string(path).map_err(|e| problem(e.to_string()))?;
        let credentials: Credentials = toml::from_str(&text).map_err(|e| problem(e.to_string()))?;
        credentials.check().map_err(problem)?;
        Ok(credentials)
    }

    /// Reads the file, or creates it with new credentials if there is none.
    pub fn load_or_create(path: &Path) -> Result<Self, BusError> {
        if path.exists() {
            return Self::load(path);
        }
        let credentials = Self::generate()?;
        credentials.write(path)?;
        Ok(credentials)
    }

    /// Reads the file once it exists (the plant may be creating it), waiting up to `timeout`.
    pub fn wait_for(path: &Path, timeout: Duration) -> Result<Self, BusError> {
        let give_up = Instant::now() + timeout;
        while !path.exists() {
            if Instant::now() >= give_up {
                return Err(BusError::Credentials {
                    path: path.to_path_buf(),
                    problem: format!(
                        "no such file after {timeout:?} (the plant creates it: is it running? else pass \
                         the plant's file with --credentials)"
                    ),
                });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Self::load(path)
    }

    /// Writes the file, mode 0600, replacing any: whole or not at all (a reader waiting for it
    /// never sees half a file).
    pub fn write(&self, path: &Path) -> Result<(), BusError> {
        let text = format!(
            "# handsim loopback bus credentials: keep this file private (mode 0600).\n{}",
            toml::to_string(self).expect("two strings serialise")
        );
        let name = path.file_name().map(|n| n.to_string_lossy()).unwrap_or_default();
        let partial = path.with_file_name(format!(".{name}.{}.partial", std::process::id()));
        write_private(&partial, &text)
            .and_then(|()| fs::rename(&partial, path))
            .map_err(|e| {
                let _ = fs::remove_file(&partial);
                BusError::Credentials {
                    path: path.to_path_buf(),
                    problem: format!("cannot write it: {e}"),
                }
            })
    }

    /// Why these credentials cannot be used (Zenoh's dictionary is `user:password` lines).
    fn check(&self) -> Result<(), String> {
        let user_ok = |c: char| c.is_ascii_alphanumeric() || "-_.".contains(c);
        if self.user.is_empty() || self.user.len() > 64 || !self.user.chars().all(user_ok) {
            return Err(format!("user {:?} is not 1 to 64 of A-Z a-z 0-9 - _ .", self.user));
        }
        if self.password.is_empty() || self.password.len() > 256 || !self.password.chars().all(|c| c.is_ascii_graphic())
        {
            return Err("the password is not 1 to 256 printable ASCII characters without spaces".into());
        }
        Ok(())
    }
}

/// Creates `path` (it must not exist) with mode 0600 and writes `text`.
fn write_private(path: &Path, text: &str) -> std::io::Result<()> {
    let _ = fs::remove_file(path);
    let mut file = fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)?;
    file.write_all(text.as_bytes())?;
    file.sync_all()
}

/// The plant's Zenoh dictionary file (`user:password`, mode 0600, in [`private_dir`]),
/// removed when dropped.
struct Dictionary {
    path: PathBuf,
}

impl Dictionary {
    fn write(credentials: &Credentials) -> Result<Self, BusError> {
        static COUNT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let path = private_dir()?.join(format!("dictionary-{}-{n}", std::process::id()));
        write_private(&path, &format!("{}:{}\n", credentials.user, credentials.password)).map_err(|e| {
            BusError::Credentials {
                path: path.clone(),
                problem: format!("cannot write the Zenoh dictionary: {e}"),
            }
        })?;
        Ok(Self { path })
    }
}

impl Drop for Dictionary {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.path);
    }
}

/// This user's private directory of bus credentials: `$XDG_RUNTIME_DIR/handsim`, else
/// `$TMPDIR/handsim-UID` (`/tmp/handsim-UID`); created mode 0700, and refused if it is a
/// symbolic link, another user's, or open to others.
pub fn private_dir() -> Result<PathBuf, BusError> {
    // SAFETY: getuid has no preconditions and cannot fail.
    let uid = unsafe { libc::getuid() };
    let dir = match std::env::var_os("XDG_RUNTIME_DIR").filter(|d| !d.is_empty()) {
        Some(runtime) => PathBuf::from(runtime).join("handsim"),
        None => std::env::temp_dir().join(format!("handsim-{uid}")),
    };
    let problem = |problem: String| BusError::Credentials {
        path: dir.clone(),
        problem,
    };
    match fs::DirBuilder::new().mode(0o700).create(&dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(problem(format!("cannot create the credentials directory: {e}"))),
    }
    let meta = fs::symlink_metadata(&dir).map_err(|e| problem(e.to_string()))?;
    if !meta.is_dir() {
        return Err(problem("is not a directory".into()));
    }
    if meta.uid() != uid {
        return Err(problem(format!(
            "belongs to user {}, not to this user ({uid})",
            meta.uid()
        )));
    }
    if meta.mode() & 0o077 != 0 {
        return Err(problem(format!(
            "mode {:03o} lets other users in (chmod 700 it)",
            meta.mode() & 0o777
        )));
    }
    Ok(dir)
}

/// This user's credentials file of the loopback `port`: `private_dir()/port-PORT.toml`. The
/// first plant on the port creates it; later plants on the port reuse it.
pub fn port_credentials_path(port: u16) -> Result<PathBuf, BusError> {
    Ok(private_dir()?.join(format!("port-{port}.toml")))
}

/// This user's Unix socket of the loopback `port` ([`Transport::Unix`], [`Transport::Shm`]):
/// `private_dir()/port-PORT.sock`, where no other user can connect to it.
pub fn unix_socket_path(port: u16) -> Result<PathBuf, BusError> {
    Ok(private_dir()?.join(format!("port-{port}.sock")))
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
                if endpoint.starts_with("tls/") {
                    check_tls_built(&format!("endpoint {endpoint:?}"))?;
                }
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
                let c = user_config(path)?;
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

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("bus-config-{name}-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn loopback_configs_authenticate_and_do_not_gossip() {
        let credentials = Credentials::generate().unwrap();
        for low_latency in [false, true] {
            let cfg = BusConfig {
                low_latency,
                link_lease_ms: Some(1000),
                ..BusConfig::loopback(17447)
            };
            let dictionary = Path::new("/run/dictionary");
            for auth in [Auth::Dictionary(dictionary), Auth::User(&credentials)] {
                let z = cfg.loopback_config(auth).unwrap();
                assert_eq!(z.get_json("scouting/gossip/enabled").unwrap(), "false");
                assert_eq!(z.get_json("scouting/multicast/enabled").unwrap(), "false");
                // Shared memory only where asked for (Zenoh enables it by default).
                assert_eq!(z.get_json("transport/shared_memory/enabled").unwrap(), "false");
                assert!(format!("{z}").contains("17447"));
                let usrpwd = |key: &str| z.get_json(&format!("transport/auth/usrpwd/{key}")).unwrap();
                match auth {
                    Auth::Dictionary(_) => {
                        assert_eq!(usrpwd("dictionary_file"), r#""/run/dictionary""#);
                        assert_eq!(usrpwd("user"), "null");
                    }
                    Auth::User(c) => {
                        assert_eq!(usrpwd("user"), json(&c.user));
                        assert_eq!(usrpwd("password"), json(&c.password));
                        assert_eq!(usrpwd("dictionary_file"), "null");
                    }
                }
            }
        }
    }

    /// Over each transport, a message from the plant's session reaches a controller's: through
    /// shared memory exactly on `shm`, and on `unix` and `shm` over the port's Unix socket with
    /// nothing listening on the TCP port.
    #[test]
    fn each_transport_links_a_plant_and_a_controller_as_it_says() {
        use zenoh::Wait;
        let dir = temp_dir("transports");
        for transport in Transport::ALL.into_iter().filter(|t| t.is_built()) {
            let port = std::net::TcpListener::bind("127.0.0.1:0")
                .unwrap()
                .local_addr()
                .unwrap()
                .port();
            let credentials = dir.join(format!("{}.toml", transport.name()));
            let cfg = BusConfig::loopback_over(transport, port, Some(credentials)).unwrap();
            assert_eq!(cfg.endpoint, transport.endpoint(port).unwrap());
            let plant = cfg.open(Role::Plant).unwrap();
            let controller = cfg.open(Role::Controller).unwrap();
            let socket = unix_socket_path(port).unwrap();
            let over_unix = transport != Transport::Tcp;
            assert_eq!(socket.exists(), over_unix, "{transport:?}: {}", socket.display());
            assert_eq!(
                std::net::TcpStream::connect(("127.0.0.1", port)).is_ok(),
                !over_unix,
                "{transport:?}: TCP port {port}"
            );
            let (tx, rx) = std::sync::mpsc::channel();
            let _sub = controller
                .declare_subscriber("handsim-test/transport")
                .callback(move |s| {
                    #[cfg(feature = "shm")]
                    let in_shm = s.payload().as_shm().is_some();
                    #[cfg(not(feature = "shm"))]
                    let in_shm = false;
                    let _ = tx.send((s.payload().len(), in_shm));
                })
                .wait()
                .unwrap();
            let publisher = plant.declare_publisher("handsim-test/transport").wait().unwrap();
            let give_up = Instant::now() + Duration::from_secs(10);
            while !publisher.matching_status().wait().unwrap().matching() {
                assert!(Instant::now() < give_up, "{transport:?}: no subscriber matched");
                std::thread::sleep(Duration::from_millis(5));
            }
            // About a State's size (the bench prints it: 303 bytes), under Zenoh's default
            // threshold. Zenoh starts its shared-memory provider at the first message and
            // sends over the link until it is ready: look at 200 messages.
            let mut in_shm = 0;
            for _ in 0..200 {
                publisher.put(vec![7u8; 300]).wait().unwrap();
                let (len, shm) = rx.recv_timeout(Duration::from_secs(10)).unwrap();
                assert_eq!(len, 300, "{transport:?}");
                in_shm += usize::from(shm);
                std::thread::sleep(Duration::from_millis(2));
            }
            match transport {
                Transport::Shm => assert!(in_shm > 100, "{in_shm} of 200 in shared memory"),
                _ => assert_eq!(in_shm, 0, "{transport:?}"),
            }
            plant.close().wait().unwrap();
            controller.close().wait().unwrap();
        }
    }

    /// A TLS endpoint, in a user's Zenoh file or given alone, needs the `tls` feature: this
    /// build has it and takes them, a build without it names the feature.
    #[test]
    fn a_tls_endpoint_needs_the_tls_feature() {
        let file = temp_dir("tls").join("tls.json5");
        fs::write(
            &file,
            r#"{ mode: "peer", connect: { endpoints: ["tls/127.0.0.1:7447"] } }"#,
        )
        .unwrap();
        let results = [
            user_config(&file).map(|_| ()),
            BusConfig::at_endpoint("tls/127.0.0.1:7447", None).map(|_| ()),
            RouterConfig::Listen("tls/127.0.0.1:7447").zenoh_config().map(|_| ()),
        ];
        for result in results {
            if cfg!(feature = "tls") {
                result.unwrap();
            } else {
                let e = result.unwrap_err().to_string();
                assert!(e.contains("tls/") && e.contains("the `tls` feature"), "{e}");
            }
        }
    }

    #[test]
    fn transports_parse_back_their_names() {
        for transport in Transport::ALL {
            match transport.name().parse::<Transport>() {
                Ok(parsed) => assert_eq!(parsed, transport),
                Err(e) => assert!(!transport.is_built() && e.contains("the `shm` feature"), "{e}"),
            }
        }
        assert!("udp".parse::<Transport>().unwrap_err().contains("tcp, unix, shm"));
    }

    #[test]
    fn an_endpoint_names_its_port_and_default_credentials() {
        let socket = BusConfig::at_endpoint("unixsock-stream/run/p.sock", Some("c.toml".into())).unwrap();
        assert_eq!(socket.endpoint, "unixsock-stream/run/p.sock");
        assert_eq!(socket.credentials, CredentialsFile::Path("c.toml".into()));
        let error = BusConfig::at_endpoint("unixsock-stream/run/p.sock", None)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("run/p.sock") && error.contains("credentials file"),
            "{error}"
        );
        let at = BusConfig::at_endpoint("tcp/10.0.0.2:7450", None).unwrap();
        assert_eq!(at.endpoint, "tcp/10.0.0.2:7450");
        assert_eq!(at.credentials, CredentialsFile::PortDefault(7450));
        let given = BusConfig::at_endpoint("tcp/127.0.0.1:7447", Some("c.toml".into())).unwrap();
        assert_eq!(given.credentials, CredentialsFile::Path("c.toml".into()));
        for bad in [
            "127.0.0.1:7447",
            "tcp/127.0.0.1",
            "tcp/:7447",
            "/h:1",
            "tcp/h:0",
            "tcp/h:70000",
        ] {
            let error = BusConfig::at_endpoint(bad, None).unwrap_err().to_string();
            assert!(error.contains(bad) && error.contains("PROTOCOL/HOST:PORT"), "{error}");
        }
    }

    #[test]
    fn credentials_files_are_private_and_checked() {
        let dir = temp_dir("credentials");
        let path = dir.join("bus.toml");
        let _ = fs::remove_file(&path);
        let created = Credentials::load_or_create(&path).unwrap();
        assert_eq!(fs::metadata(&path).unwrap().mode() & 0o777, 0o600);
        // Created once, then reused; two generations differ.
        assert_eq!(Credentials::load_or_create(&path).unwrap(), created);
        assert_ne!(Credentials::generate().unwrap(), created);
        assert!(!format!("{created:?}").contains(&created.password));

        let refused = |text: &str, mode: u32, said: &str| {
            fs::write(&path, text).unwrap();
            fs::set_permissions(&path, std::os::unix::fs::PermissionsExt::from_mode(mode)).unwrap();
            let error = Credentials::load(&path).unwrap_err().to_string();
            assert!(
                error.contains(&path.display().to_string()) && error.contains(said),
                "{error}"
            );
        };
        refused("user = \"u\"\npassword = \"p\"\n", 0o644, "mode 644");
        refused("user = \"u:x\"\npassword = \"p\"\n", 0o600, "user \"u:x\"");
        refused("user = \"u\"\npassword = \"a b\"\n", 0o600, "password");
        refused("user = \"u\"\n", 0o600, "password");
        refused("user = \"u\"\npassword = \"p\"\nrole = \"x\"\n", 0o600, "role");
        fs::write(&path, "user = \"u\"\npassword = \"p:q\"\n").unwrap();
        assert_eq!(Credentials::load(&path).unwrap().password, "p:q");

        let missing = dir.join("missing.toml");
        let error = Credentials::wait_for(&missing, Duration::from_millis(50))
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("missing.toml") && error.contains("is it running?"),
            "{error}"
        );
    }

    #[test]
    fn the_private_dir_is_this_users_only() {
        let dir = private_dir().unwrap();
        let meta = fs::symlink_metadata(&dir).unwrap();
        assert!(meta.is_dir() && meta.mode() & 0o077 == 0, "{}", dir.display());
        let port = port_credentials_path(17447).unwrap();
        assert_eq!(port, dir.join("port-17447.toml"));
    }

    #[test]
    fn a_user_file_is_used_verbatim() {
        let path = temp_dir("user").join("z.json5");
        fs::write(
            &path,
            r#"{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:9999"] } }"#,
        )
        .unwrap();
        let json = format!("{}", user_config(&path).unwrap());
        // Nothing of ours was added: mode stays client, scouting and authentication untouched.
        assert!(json.contains("9999") && json.contains(r#""mode":"client""#), "{json}");
        let z = user_config(&path).unwrap();
        assert_eq!(z.get_json("scouting/gossip/enabled").unwrap(), "null");
        assert_eq!(z.get_json("transport/auth/usrpwd/user").unwrap(), "null");
        fs::write(&path, "{ not json5").unwrap();
        let cfg = BusConfig {
            user_file: Some(path.clone()),
            ..BusConfig::default()
        };
        assert!(matches!(cfg.open(Role::Plant), Err(BusError::Config(_))));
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
