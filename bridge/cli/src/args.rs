//! The command-line options several commands share: where the bus is, how the plant runs the
//! lockstep, what a plant run records.

use std::path::PathBuf;

use handsim_bus::plant_service::FaultPolicy;
use handsim_bus::{BusConfig, Transport, WaitStrategy};
#[cfg(feature = "view")]
use handsim_view::ViewerOptions;

/// Default loopback port of the plant (Zenoh's usual one).
pub const DEFAULT_PORT: u16 = handsim_bus::config::DEFAULT_PORT;

/// The default scene rate of the Rerun view (also without the view, so that the option parses
/// the same in a headless build).
pub const DEFAULT_SCENE_RATE_HZ: f64 = 60.0;

/// The longest wait a seconds option takes (about 31 years: for a run, "for ever").
pub const MAX_WAIT_S: f64 = 1e9;

/// A seconds option (`--start-timeout-s`, `--pause-timeout-s`, `--idle-timeout-s`,
/// `--sample-s`): a number from 0 (do not wait) to [`MAX_WAIT_S`]; clap names the option
/// in the error.
pub fn wait_seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(s) if (0.0..=MAX_WAIT_S).contains(&s) => Ok(s),
        _ => Err(format!("must be a number of seconds from 0 to {MAX_WAIT_S:e}")),
    }
}

/// A rate option (`--view-rate-hz`): a finite number of hertz greater than 0.
pub fn rate_hz(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(hz) if hz.is_finite() && hz > 0.0 => Ok(hz),
        _ => Err("must be a finite number of hertz greater than 0".into()),
    }
}

/// `--real-time-factor`: a finite multiple of real time greater than 0.
pub fn real_time_factor(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err("must be a finite multiple of real time greater than 0 (1: real time, 2: twice as fast)".into()),
    }
}

/// What a plant run records and shows besides trajectory.csv and summary.json.
#[derive(clap::Args, Debug, Clone)]
pub struct ObserveArgs {
    /// Don't write run.mcap (every bus message) and run.rrd (the Rerun view).
    #[arg(long)]
    pub no_record: bool,
    /// Write run.mcap but not run.rrd.
    #[arg(long)]
    pub no_rrd: bool,
    /// Spawn a Rerun viewer (the `rerun` binary of `pip install rerun-sdk==0.36.3`) and
    /// stream the run to it.
    #[arg(long, conflicts_with = "connect")]
    pub viewer: bool,
    /// Stream the run to the Rerun viewer at URL (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL")]
    pub connect: Option<String>,
    /// Scene and time-series rate of the Rerun view, in simulated-time Hz (the MCAP log has
    /// every message).
    #[arg(long, allow_negative_numbers = true, value_name = "HZ", default_value_t = DEFAULT_SCENE_RATE_HZ, value_parser = rate_hz)]
    pub view_rate_hz: f64,
    /// Write every N-th step to trajectory.csv (and always the last); expectations, the
    /// summary and run.mcap still see every step.
    #[arg(long, allow_negative_numbers = true, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub record_every: u64,
}

impl ObserveArgs {
    /// The same options as arguments of a child `handsim plant`.
    pub fn to_args(&self) -> Vec<String> {
        let mut args = vec![
            "--view-rate-hz".to_string(),
            self.view_rate_hz.to_string(),
            "--record-every".to_string(),
            self.record_every.to_string(),
        ];
        if self.no_record {
            args.push("--no-record".into());
        }
        if self.no_rrd {
            args.push("--no-rrd".into());
        }
        if self.viewer {
            args.push("--viewer".into());
        }
        if let Some(url) = &self.connect {
            args.extend(["--connect".to_string(), url.clone()]);
        }
        args
    }
}

/// The view at `scene_rate_hz`, the other options at their defaults.
#[cfg(feature = "view")]
pub fn view_options(scene_rate_hz: f64) -> ViewerOptions {
    ViewerOptions {
        scene_rate_hz,
        ..ViewerOptions::default()
    }
}

/// Where the bus is.
#[derive(clap::Args, Debug, Clone)]
pub struct BusArgs {
    /// Session name (the second chunk of every key, handsim/<session>/…).
    #[arg(long, value_name = "S", default_value = handsim_schemas::keys::DEFAULT_SESSION)]
    pub session: String,
    /// Loopback port: the plant listens on tcp/127.0.0.1:P, controllers connect to it.
    #[arg(long, allow_negative_numbers = true, value_name = "P", default_value_t = DEFAULT_PORT,
          conflicts_with = "zenoh_config", value_parser = clap::value_parser!(u16).range(1..))]
    pub port: u16,
    /// A Zenoh config file (JSON5) used verbatim instead of the loopback defaults (routers,
    /// TLS, access control…).
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// The loopback bus credentials file (TOML `user = "…"`, `password = "…"`, mode 0600):
    /// the plant admits only sessions that present them. The plant creates the file if it is
    /// absent, the others wait for it. [default: this user's file of the port,
    /// $XDG_RUNTIME_DIR/handsim/port-P.toml or /tmp/handsim-UID/port-P.toml]
    #[arg(long, value_name = "FILE", conflicts_with = "zenoh_config")]
    pub credentials: Option<PathBuf>,
    /// Zenoh transport knobs for latency: `transport/unicast/lowlatency = true` and
    /// `transport/unicast/qos/enabled = false` (plant and controllers must agree).
    #[arg(long, conflicts_with = "zenoh_config")]
    pub low_latency: bool,
    /// How the plant and the processes on its host are linked (all must agree): tcp
    /// (tcp/127.0.0.1:P), unix (a Unix socket, port-P.sock in the credentials directory) or
    /// shm (that socket carrying Zenoh shared-memory buffers: the fastest; see README,
    /// Performance).
    #[arg(
        long,
        value_name = "tcp|unix|shm",
        default_value = "tcp",
        conflicts_with = "zenoh_config"
    )]
    pub transport: Transport,
}

impl BusArgs {
    /// The bus these options name (the Unix socket's directory is created or checked).
    pub fn config(&self) -> anyhow::Result<BusConfig> {
        Ok(BusConfig {
            user_file: self.zenoh_config.clone(),
            low_latency: self.low_latency,
            ..BusConfig::loopback_over(self.transport, self.port, self.credentials.clone())?
        })
    }
}

/// How the plant runs the lockstep: shared by `plant` and `run` (which passes them to its
/// plant process).
#[derive(clap::Args, Debug, Clone)]
pub struct LockstepArgs {
    /// Wait strategy of the lockstep loop: block (no CPU while waiting) or spin (busy-polling:
    /// lowest latency, one core busy). `run` uses it for every process and, with spin, gives
    /// them a single-worker ZENOH_RUNTIME (`handsim bench lockstep` prints it) unless
    /// ZENOH_RUNTIME is set.
    #[arg(long, value_name = "block|spin", default_value = "block")]
    pub wait: WaitStrategy,
    /// What to do when the active controller leaves or misses the deadline: pause (wait for
    /// a new controller, a swap request or the late command, then continue at the same
    /// step), hold (keep stepping with the last accepted torque until a new controller or a
    /// swap request takes over), abort (stop cleanly, outputs written, exit status 1) or
    /// fallback:ID (activate the live controller ID at the same step; not live: as pause;
    /// `--on-fault fallback --fallback ID` is the same).
    ///
    /// Detection time: a controller process that exits or is killed is seen within
    /// milliseconds (its liveliness token disappears with its TCP link); a hung one
    /// (SIGSTOP, deadlock) only by --deadline-ms (or, much later, the Zenoh link lease,
    /// 10 s by default).
    #[arg(long, value_name = "pause|hold|abort|fallback:ID", default_value = "pause")]
    pub on_fault: FaultArg,
    /// The controller of `--on-fault fallback`.
    #[arg(long, value_name = "ID")]
    pub fallback: Option<String>,
    /// Wall-clock time (ms, 1 or more) the active controller has to answer a state: the
    /// bound on detecting a hung controller.
    #[arg(long, allow_negative_numbers = true, value_name = "N", default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..))]
    pub deadline_ms: u64,
    /// Abort a pause that lasts longer than this (seconds; 0: abort at once) [default:
    /// `plant` waits for ever, `run` 20 s].
    #[arg(long, allow_negative_numbers = true, value_name = "S", value_parser = wait_seconds)]
    pub pause_timeout_s: Option<f64>,
    /// Hold each control period to its wall-clock slot at X times real time (1: real time,
    /// for hardware in the loop or to watch the run at its real speed; 0.5: half speed) [default:
    /// as fast as possible]. Late periods and the slot error (p50/p99) are in summary.json
    /// (`lockstep.pacing`).
    #[arg(long, allow_negative_numbers = true, value_name = "X", value_parser = real_time_factor)]
    pub real_time_factor: Option<f64>,
}

impl LockstepArgs {
    /// The fault policy of `--on-fault` and `--fallback`, or why they disagree.
    pub fn policy(&self) -> anyhow::Result<FaultPolicy> {
        self.on_fault
            .clone()
            .policy(self.fallback.clone())
            .map_err(anyhow::Error::msg)
    }

    /// The same options as `handsim plant` arguments.
    pub fn plant_args(&self, default_pause_timeout_s: f64) -> anyhow::Result<Vec<String>> {
        let pause_timeout_s = self.pause_timeout_s.unwrap_or(default_pause_timeout_s);
        let mut args: Vec<String> = [
            "--wait".into(),
            self.wait.name().into(),
            "--on-fault".into(),
            self.policy()?.to_string(),
            "--deadline-ms".into(),
            self.deadline_ms.to_string(),
            "--pause-timeout-s".into(),
            pause_timeout_s.to_string(),
        ]
        .into();
        if let Some(x) = self.real_time_factor {
            args.extend(["--real-time-factor".into(), x.to_string()]);
        }
        Ok(args)
    }
}

/// `--on-fault`: a [`FaultPolicy`], or `fallback` with the id given by `--fallback`.
#[derive(Debug, Clone)]
pub enum FaultArg {
    Policy(FaultPolicy),
    Fallback,
}

impl std::str::FromStr for FaultArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "fallback" {
            return Ok(Self::Fallback);
        }
        s.parse().map(Self::Policy)
    }
}

impl FaultArg {
    fn policy(self, fallback: Option<String>) -> Result<FaultPolicy, String> {
        match (self, fallback) {
            (FaultArg::Policy(FaultPolicy::Fallback(id)), Some(other)) if id != other => {
                Err(format!("--on-fault fallback:{id} and --fallback {other} disagree"))
            }
            (FaultArg::Policy(p @ FaultPolicy::Fallback(_)), _) => Ok(p),
            (FaultArg::Policy(_), Some(_)) => Err("--fallback needs --on-fault fallback".into()),
            (FaultArg::Policy(p), None) => Ok(p),
            (FaultArg::Fallback, Some(id)) => format!("fallback:{id}").parse(),
            (FaultArg::Fallback, None) => Err("--on-fault fallback needs --fallback ID".into()),
        }
    }
}
