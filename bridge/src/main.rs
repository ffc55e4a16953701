//! `handsim`: run scenarios of the handsim plant and controllers.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::{Parser, Subcommand};
use handsim_bridge::bus::controller_service::{ControllerOptions, ControllerSummary};
use handsim_bridge::bus::plant_service::FaultPolicy;
use handsim_bridge::bus::{BusConfig, RouterConfig, WaitStrategy};
use handsim_bridge::cosim::{self, request_swap, LawChoice, PlantRunOptions};
use handsim_bridge::viewer::{ViewerOptions, ViewerSinks};
use handsim_bridge::{mcap_log, replay, AnyScenario, RunError, RunOptions, RunResult};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Co-simulation server for dexterous robot hands: runs scenario files (TOML) of planar
/// fingers, grasped objects and control laws, and checks their expectations.
///
/// Exit status: 0 success (all expectations passed), 2 an expectation failed, 1 any error.
#[derive(Parser, Debug)]
#[command(name = "handsim", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a scenario with plant and controller in this process and check its expectations.
    ///
    /// Writes DIR/trajectory.csv (one row per recorded step, header row) and DIR/summary.json,
    /// and prints a summary table. Exit status: 0 all expectations passed, 2 an expectation
    /// failed, 1 the scenario is invalid or the run stopped on an error (outputs up to the
    /// error are still written). A progress bar is drawn on stderr for runs that last more than
    /// about a second, when stderr is a terminal.
    Sim {
        /// Scenario file (TOML), e.g. scenarios/demo-finger-swing.toml.
        scenario: PathBuf,
        /// Output directory [default: out/NAME, with NAME the scenario's name].
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Write every N-th step to trajectory.csv (and always the last); expectations and the
        /// summary still see every step.
        #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
        record_every: u64,
        /// No progress bar and no summary table: print only the verdict line and errors.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run a scenario's plant as a bus service (lockstep over Zenoh) and check its expectations.
    ///
    /// Publishes the plant description, waits for a controller (with a [[schedule]]: for
    /// "controller" and every scheduled one), then runs lockstep: state k ⇒ command k ⇒ one
    /// control period. Writes the same DIR/trajectory.csv and DIR/summary.json as `sim`; the
    /// summary also carries the lockstep figures (steps/s, round-trip percentiles, rejected
    /// commands by reason, bus events). Exit status as `sim`.
    Plant {
        /// Scenario file (TOML).
        scenario: PathBuf,
        #[command(flatten)]
        bus: BusArgs,
        #[command(flatten)]
        lockstep: LockstepArgs,
        /// How long to wait for the controllers at start (seconds).
        #[arg(long, value_name = "S", default_value_t = 30.0)]
        start_timeout_s: f64,
        /// Output directory [default: out/NAME, with NAME the scenario's name].
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        #[command(flatten)]
        observe: ObserveArgs,
        /// Print only the verdict line and errors.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run a controller as a bus service: it answers the plant's states while it is the active
    /// controller, and stands by otherwise (ready for a swap).
    ///
    /// A law needs the plant's link lengths, masses and inertias, which the plant description
    /// does not carry: the model knowledge always comes from the scenario ([controller_model],
    /// else [model]). Without --law the law is the scenario's [controllers.<ID>] table if it
    /// has one, else its [controller] table (so the same law can run under several ids).
    Controller {
        /// Scenario file: model knowledge, and the law unless --law is given.
        #[arg(long, value_name = "SCENARIO")]
        scenario: PathBuf,
        /// A law of the controller crate (e.g. paper000_orientation) instead of the scenario's.
        #[arg(long, value_name = "NAME")]
        law: Option<String>,
        /// TOML file of the law's gains (the keys of a [controller] table, without `law`).
        #[arg(long, value_name = "FILE", requires = "law")]
        gains: Option<PathBuf>,
        /// This controller's id (its liveliness token).
        #[arg(long, value_name = "ID", default_value = "controller")]
        id: String,
        #[command(flatten)]
        bus: BusArgs,
        /// Wait strategy: block or spin.
        #[arg(long, value_name = "block|spin", default_value = "block")]
        wait: WaitStrategy,
        /// Testing aid: wait N ms before answering each state, i.e. a slow law, to try the
        /// plant's --deadline-ms and --on-fault policies.
        #[arg(long, value_name = "N", default_value_t = 0)]
        delay_ms: u64,
    },
    /// Run a scenario as a co-simulation: `handsim plant` and one `handsim controller` per
    /// controller of the scenario, as separate processes on a free loopback port.
    ///
    /// Same outputs, summary and exit status as `sim`, plus the lockstep figures; the
    /// trajectory is the one of `sim`, bit for bit. The lockstep options are passed to the
    /// plant process (--wait also to the controllers); the pause timeout defaults to 20 s here,
    /// so a crashed controller ends the run. Children are killed if anything fails.
    Run {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output directory [default: out/NAME, with NAME the scenario's name].
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        #[command(flatten)]
        lockstep: LockstepArgs,
        /// Zenoh low-latency transport (lowlatency, qos off) for every process.
        #[arg(long)]
        low_latency: bool,
        #[command(flatten)]
        observe: ObserveArgs,
        /// Print only the verdict line and errors.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Attach a Rerun view to a plant that is already running (e.g. halfway through a long run).
    ///
    /// Shows the plant's ground truths and events from now on, until the run finishes or
    /// nothing arrives for --idle-timeout-s. Without --connect, spawns a viewer (the `rerun`
    /// binary of `pip install rerun-sdk==0.36.3`).
    View {
        #[command(flatten)]
        bus: BusArgs,
        /// Stream to the viewer at URL instead of spawning one.
        #[arg(long, value_name = "URL")]
        connect: Option<String>,
        /// Also write the view to FILE (.rrd).
        #[arg(long, value_name = "FILE")]
        rrd: Option<PathBuf>,
        /// Scene and time-series rate of the view, in simulated-time Hz.
        #[arg(long, value_name = "HZ", default_value_t = handsim_bridge::viewer::DEFAULT_SCENE_RATE_HZ)]
        view_rate_hz: f64,
        /// Stop after this long without a message from the plant (seconds).
        #[arg(long, value_name = "S", default_value_t = 30.0)]
        idle_timeout_s: f64,
    },
    /// Record a plant that runs elsewhere (another process or host): run.mcap (every bus
    /// message, the scenario attached) and run.rrd, until the run finishes.
    ///
    /// Start it before the controllers to record the run from its first step. The log is
    /// complete (commands included, so that `replay --verify` can check it) when the
    /// recorder reaches the bus through a Zenoh router (`--zenoh-config` in client mode); a
    /// recorder connected to the plant as a peer sees only the plant's own messages.
    Record {
        #[command(flatten)]
        bus: BusArgs,
        /// The scenario the plant runs (attached to the log; its name must match the plant's).
        #[arg(long, value_name = "FILE")]
        scenario: PathBuf,
        /// Output directory (created): run.mcap and run.rrd.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Don't write run.rrd.
        #[arg(long)]
        no_rrd: bool,
        /// Scene and time-series rate of the .rrd, in simulated-time Hz.
        #[arg(long, value_name = "HZ", default_value_t = handsim_bridge::viewer::DEFAULT_SCENE_RATE_HZ)]
        view_rate_hz: f64,
        /// Stop after this long without a message from the plant (seconds).
        #[arg(long, value_name = "S", default_value_t = 30.0)]
        idle_timeout_s: f64,
    },
    /// Stream a recorded run (run.mcap) into Rerun, or re-simulate it and check it bit for bit.
    ///
    /// --verify rebuilds the plant from the scenario attached to the log, applies the
    /// recorded commands and compares every recorded state and ground truth byte for byte;
    /// it prints the first divergence (message, step, field) and exits 2 if there is one.
    Replay {
        /// The log (run.mcap of `handsim run` / `handsim plant`).
        log: PathBuf,
        /// Re-simulate and compare instead of viewing.
        #[arg(long, conflicts_with_all = ["viewer", "connect", "rrd"])]
        verify: bool,
        /// Spawn a Rerun viewer.
        #[arg(long)]
        viewer: bool,
        /// Stream to the viewer at URL.
        #[arg(long, value_name = "URL", conflicts_with = "viewer")]
        connect: Option<String>,
        /// Write the view to FILE (.rrd).
        #[arg(long, value_name = "FILE", required_unless_present_any = ["verify", "viewer", "connect"])]
        rrd: Option<PathBuf>,
        /// Scene and time-series rate of the view, in simulated-time Hz.
        #[arg(long, value_name = "HZ", default_value_t = handsim_bridge::viewer::DEFAULT_SCENE_RATE_HZ)]
        view_rate_hz: f64,
    },
    /// Export a recorded run (run.mcap): one CSV per topic, and/or a JSON copy for Foxglove
    /// (which cannot decode MessagePack).
    Export {
        /// The log.
        log: PathBuf,
        /// Write DIR/<topic>.csv (state.csv, command.csv, ground_truth.csv, event.csv, …).
        #[arg(long, value_name = "DIR", required_unless_present = "foxglove")]
        csv: Option<PathBuf>,
        /// Write FILE.mcap with JSON messages (message encoding `json`, JSON Schemas).
        #[arg(long, value_name = "FILE")]
        foxglove: Option<PathBuf>,
    },
    /// Plot a recorded run (run.mcap) as PNG figures in the layout of the papers' figures
    /// (force errors, α_i, object coordinates and θ, Δθ̄, energies).
    Plot {
        /// The log.
        log: PathBuf,
        /// Output directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Print the JSON Schema of every bus message as one JSON document ({"name": schema, …}).
    Schema,
    /// Benchmarks (`handsim bench lockstep`).
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Ask a running plant to make another live controller active at the next step boundary.
    Swap {
        /// The controller id to activate.
        #[arg(long, value_name = "ID")]
        to: String,
        #[command(flatten)]
        bus: BusArgs,
    },
    /// Run a Zenoh router for multi-host deployments: plant, controllers and recorders on
    /// other hosts connect to it (client mode, `--zenoh-config` files with `connect/endpoints`).
    /// Runs until killed.
    Router {
        /// Endpoint to listen on (e.g. tcp/0.0.0.0:7447).
        #[arg(
            long,
            value_name = "ENDPOINT",
            default_value = "tcp/0.0.0.0:7447",
            conflicts_with = "zenoh_config"
        )]
        listen: String,
        /// A Zenoh router config file (JSON5, `mode: "router"`) used verbatim instead of
        /// `--listen`: TLS, access control (bridge/zenoh/router.json5)…
        #[arg(long, value_name = "FILE")]
        zenoh_config: Option<PathBuf>,
    },
    /// List the scenarios in a directory with their one-line descriptions.
    ///
    /// Every *.toml file is loaded and validated; a file with an error is listed with it.
    /// Exit status: 0 when all are valid, 1 otherwise.
    List {
        /// Directory of scenario files.
        #[arg(default_value = "scenarios")]
        dir: PathBuf,
    },
}

/// Default loopback port of the plant (Zenoh's usual one).
const DEFAULT_PORT: u16 = 7447;

/// What a plant run records and shows besides trajectory.csv and summary.json.
#[derive(clap::Args, Debug, Clone)]
struct ObserveArgs {
    /// Don't write run.mcap (every bus message) and run.rrd (the Rerun view).
    #[arg(long)]
    no_record: bool,
    /// Spawn a Rerun viewer (the `rerun` binary of `pip install rerun-sdk==0.36.3`) and
    /// stream the run to it.
    #[arg(long, conflicts_with = "connect")]
    viewer: bool,
    /// Stream the run to the Rerun viewer at URL (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL")]
    connect: Option<String>,
    /// Scene and time-series rate of the Rerun view, in simulated-time Hz (the MCAP log has
    /// every message).
    #[arg(long, value_name = "HZ", default_value_t = handsim_bridge::viewer::DEFAULT_SCENE_RATE_HZ)]
    view_rate_hz: f64,
    /// Write every N-th step to trajectory.csv (and always the last); expectations, the
    /// summary and run.mcap still see every step.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    record_every: u64,
}

impl ObserveArgs {
    fn observe(&self) -> cosim::Observe {
        cosim::Observe {
            record: !self.no_record,
            spawn_viewer: self.viewer,
            connect_url: self.connect.clone(),
            viewer: view_options(self.view_rate_hz),
            record_every: self.record_every,
        }
    }

    /// The same options as arguments of a child `handsim plant`.
    fn to_args(&self) -> Vec<String> {
        let mut args = vec![
            "--view-rate-hz".to_string(),
            self.view_rate_hz.to_string(),
            "--record-every".to_string(),
            self.record_every.to_string(),
        ];
        if self.no_record {
            args.push("--no-record".into());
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

fn view_options(scene_rate_hz: f64) -> ViewerOptions {
    ViewerOptions {
        scene_rate_hz,
        ..ViewerOptions::default()
    }
}

/// Where the bus is.
#[derive(clap::Args, Debug, Clone)]
struct BusArgs {
    /// Session name (the second chunk of every key, handsim/<session>/…).
    #[arg(long, value_name = "S", default_value = handsim_schemas::keys::DEFAULT_SESSION)]
    session: String,
    /// Loopback port: the plant listens on tcp/127.0.0.1:P, controllers connect to it.
    #[arg(long, value_name = "P", default_value_t = DEFAULT_PORT, conflicts_with = "zenoh_config")]
    port: u16,
    /// A Zenoh config file (JSON5) used verbatim instead of the loopback defaults (routers,
    /// TLS, access control…).
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Zenoh transport knobs for latency: `transport/unicast/lowlatency = true` and
    /// `transport/unicast/qos/enabled = false` (plant and controllers must agree).
    #[arg(long, conflicts_with = "zenoh_config")]
    low_latency: bool,
}

impl BusArgs {
    fn config(&self) -> BusConfig {
        BusConfig {
            user_file: self.zenoh_config.clone(),
            low_latency: self.low_latency,
            ..BusConfig::loopback(self.port)
        }
    }
}

/// How the plant runs the lockstep: shared by `plant` and `run` (which passes them to its
/// plant process).
#[derive(clap::Args, Debug, Clone)]
struct LockstepArgs {
    /// Wait strategy of the lockstep loop: block (no CPU while waiting) or spin (busy-polling:
    /// lowest latency, one core busy). `run` uses it for every process and, with spin, gives
    /// them a single-worker ZENOH_RUNTIME (`handsim bench lockstep` prints it) unless
    /// ZENOH_RUNTIME is set.
    #[arg(long, value_name = "block|spin", default_value = "block")]
    wait: WaitStrategy,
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
    on_fault: FaultArg,
    /// The controller of `--on-fault fallback`.
    #[arg(long, value_name = "ID")]
    fallback: Option<String>,
    /// Wall-clock time (ms) the active controller has to answer a state: the bound on
    /// detecting a hung controller.
    #[arg(long, value_name = "N", default_value_t = 1000)]
    deadline_ms: u64,
    /// Abort a pause that lasts longer than this (seconds) [default: `plant` waits for ever,
    /// `run` 20 s].
    #[arg(long, value_name = "S")]
    pause_timeout_s: Option<f64>,
}

impl LockstepArgs {
    /// The fault policy of `--on-fault` and `--fallback` (exits with a usage error when they
    /// disagree).
    fn policy(&self) -> FaultPolicy {
        self.on_fault
            .clone()
            .policy(self.fallback.clone())
            .unwrap_or_else(|e| clap::Error::raw(clap::error::ErrorKind::ArgumentConflict, format!("{e}\n")).exit())
    }

    /// The same options as `handsim plant` arguments.
    fn plant_args(&self, default_pause_timeout_s: f64) -> Vec<String> {
        let pause_timeout_s = self.pause_timeout_s.unwrap_or(default_pause_timeout_s);
        [
            "--wait".into(),
            self.wait.name().into(),
            "--on-fault".into(),
            self.policy().to_string(),
            "--deadline-ms".into(),
            self.deadline_ms.to_string(),
            "--pause-timeout-s".into(),
            pause_timeout_s.to_string(),
        ]
        .into()
    }
}

/// `handsim bench …`.
#[derive(Subcommand, Debug)]
enum BenchCommand {
    /// Lockstep steps/s and round-trip percentiles beside a raw Zenoh pub/sub ping-pong of a
    /// State-sized payload, per wait strategy, measured in the same run; prints a table.
    ///
    /// Each measurement runs separate processes on a free loopback port: `handsim bench
    /// ping` + `handsim bench pong` for the raw round trip, then `handsim plant` + `handsim
    /// controller` on the built-in demo grasp (lengthened to --steps). With spin, the children
    /// get a single-worker ZENOH_RUNTIME (last column) unless ZENOH_RUNTIME is set. Use a
    /// release build (`cargo run --release -- bench lockstep`) for meaningful figures.
    Lockstep {
        /// Lockstep steps per wait strategy.
        #[arg(long, value_name = "N", default_value_t = 20_000)]
        steps: u64,
        /// Raw round trips per wait strategy (after a tenth as many warm-up ones).
        #[arg(long, value_name = "N", default_value_t = 20_000)]
        pings: usize,
        /// Only this wait strategy [default: block and spin].
        #[arg(long, value_name = "block|spin")]
        wait: Option<WaitStrategy>,
        /// Zenoh low-latency transport (lowlatency, qos off) for every process.
        #[arg(long)]
        low_latency: bool,
        /// Lockstep runs without and with the bus recorder (run.mcap + run.rrd), side by side.
        #[arg(long, value_name = "off|on|both", default_value = "both")]
        recording: RecordingArg,
    },
    /// A long co-simulated run (the demo grasp as `handsim plant`, recording, + `handsim
    /// controller`) that samples both processes' resident memory and checks the MCAP log:
    /// missed steps, memory growth after warm-up, messages per topic. Use a release build.
    Soak {
        /// Lockstep steps.
        #[arg(long, value_name = "N", default_value_t = 1_000_000)]
        steps: u64,
        /// Seconds between memory samples.
        #[arg(long, value_name = "S", default_value_t = 1.0)]
        sample_s: f64,
        /// The plant's --record-every (trajectory.csv rows; the log keeps every message).
        #[arg(long, value_name = "N", default_value_t = 100)]
        record_every: u64,
        /// Keep the run's files in DIR (default: a temporary directory, removed).
        #[arg(long, value_name = "DIR")]
        keep: Option<PathBuf>,
    },
    /// (internal) The measuring end of the raw ping-pong: listens, prints one JSON line.
    #[command(hide = true)]
    Ping {
        #[arg(long)]
        port: u16,
        #[arg(long, default_value = "block")]
        wait: WaitStrategy,
        #[arg(long)]
        low_latency: bool,
        #[arg(long, default_value_t = 200)]
        size: usize,
        #[arg(long, default_value_t = 20_000)]
        count: usize,
    },
    /// (internal) The echoing end of the raw ping-pong: connects.
    #[command(hide = true)]
    Pong {
        #[arg(long)]
        port: u16,
        #[arg(long, default_value = "block")]
        wait: WaitStrategy,
        #[arg(long)]
        low_latency: bool,
    },
}

/// `handsim bench lockstep --recording`.
#[derive(clap::ValueEnum, Debug, Clone, Copy)]
enum RecordingArg {
    Off,
    On,
    Both,
}

/// `--on-fault`: a [`FaultPolicy`], or `fallback` with the id given by `--fallback`.
#[derive(Debug, Clone)]
enum FaultArg {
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Sim {
            scenario,
            out,
            record_every,
            quiet,
        } => sim(&scenario, out, record_every, quiet),
        Command::List { dir } => list(&dir),
        Command::Plant {
            scenario,
            bus,
            lockstep,
            start_timeout_s,
            out,
            observe,
            quiet,
        } => {
            let options = PlantRunOptions {
                bus: bus.config(),
                session: bus.session.clone(),
                wait: lockstep.wait,
                on_fault: lockstep.policy(),
                deadline: Duration::from_millis(lockstep.deadline_ms),
                pause_timeout: lockstep.pause_timeout_s.map(Duration::from_secs_f64),
                start_timeout: Duration::from_secs_f64(start_timeout_s),
                out_dir: None,
                observe: observe.observe(),
            };
            plant(&scenario, out, options, quiet)
        }
        Command::Controller {
            scenario,
            law,
            gains,
            id,
            bus,
            wait,
            delay_ms,
        } => {
            let options = ControllerOptions {
                session: bus.session.clone(),
                id,
                wait,
                answer_delay: Duration::from_millis(delay_ms),
                ..ControllerOptions::default()
            };
            controller(&scenario, law, gains, &bus, &options)
        }
        Command::Run {
            scenario,
            out,
            lockstep,
            low_latency,
            observe,
            quiet,
        } => cosim_run(&scenario, out, &lockstep, low_latency, &observe, quiet),
        Command::View {
            bus,
            connect,
            rrd,
            view_rate_hz,
            idle_timeout_s,
        } => {
            let sinks = ViewerSinks {
                rrd,
                spawn_viewer: connect.is_none(),
                connect_url: connect,
            };
            let options = cosim::AttachOptions {
                mcap: None,
                viewer: Some((sinks, view_options(view_rate_hz))),
            };
            cosim::Attachment::start(&bus.config(), &bus.session, &options)
                .and_then(|a| a.record_to_end(Duration::from_secs_f64(idle_timeout_s)))
                .map(|summary| {
                    eprintln!("view finished ({} steps dropped by the viewer)", summary.viewer_dropped);
                    ExitCode::from(0)
                })
                .map_err(anyhow::Error::new)
        }
        Command::Record {
            bus,
            scenario,
            out,
            no_rrd,
            view_rate_hz,
            idle_timeout_s,
        } => record(&bus, &scenario, &out, no_rrd, view_rate_hz, idle_timeout_s),
        Command::Replay {
            log,
            verify,
            viewer,
            connect,
            rrd,
            view_rate_hz,
        } => replay(
            &log,
            verify,
            ViewerSinks {
                rrd,
                connect_url: connect,
                spawn_viewer: viewer,
            },
            view_rate_hz,
        ),
        Command::Export { log, csv, foxglove } => export(&log, csv.as_deref(), foxglove.as_deref()),
        Command::Plot { log, out } => plot(&log, &out),
        Command::Schema => schema(),
        Command::Bench { what } => bench(what),
        Command::Router { listen, zenoh_config } => router(match &zenoh_config {
            Some(path) => RouterConfig::File(path),
            None => RouterConfig::Listen(&listen),
        }),
        Command::Swap { to, bus } => request_swap(&bus.config(), &bus.session, &to, Duration::from_secs(10))
            .map(|()| ExitCode::from(0))
            .map_err(anyhow::Error::new),
    };
    match outcome {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// The scenario, or `None` with its error (and the offending line) printed.
fn report_load_error<S>(loaded: Result<S, handsim_bridge::ScenarioError>) -> Option<S> {
    match loaded {
        Ok(s) => Some(s),
        Err(e) => {
            eprintln!("error: {e}");
            if let Some(snippet) = e.snippet() {
                eprintln!("{snippet}");
            }
            None
        }
    }
}

fn print_result(name: &str, result: &RunResult, out_dir: &Path, quiet: bool) {
    if quiet {
        let verdict = if result.passed() { "PASSED" } else { "FAILED" };
        println!("{name}: {verdict}");
    } else {
        print!("{}", result.summary.table());
        println!("outputs: {}", out_dir.display());
    }
}

fn plant(path: &Path, out: Option<PathBuf>, mut options: PlantRunOptions, quiet: bool) -> anyhow::Result<ExitCode> {
    let Some(scenario) = report_load_error(AnyScenario::load(path)) else {
        return Ok(ExitCode::from(1));
    };
    let out_dir = out.unwrap_or_else(|| Path::new("out").join(scenario.name()));
    options.out_dir = Some(out_dir.clone());
    let result = match &scenario {
        AnyScenario::Planar(s) => cosim::run_plant(s, &options),
        AnyScenario::Spatial(s) => cosim::run_spatial_plant(s, &options),
    }
    .with_context(|| format!("plant service for {}", path.display()))?;
    print_result(scenario.name(), &result, &out_dir, quiet);
    if let Some(err) = &result.summary.error {
        eprintln!("error: {}: {err}", path.display());
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::from(if result.passed() { 0 } else { 2 }))
}

fn controller(
    path: &Path,
    law: Option<String>,
    gains: Option<PathBuf>,
    bus: &BusArgs,
    options: &ControllerOptions,
) -> anyhow::Result<ExitCode> {
    let scenario = match report_load_error(AnyScenario::load(path)) {
        None => return Ok(ExitCode::from(1)),
        Some(AnyScenario::Planar(s)) => s,
        Some(AnyScenario::Spatial(s)) => {
            if law.is_some() || gains.is_some() {
                anyhow::bail!(
                    "{}: --law and --gains choose planar laws; a 3-D scenario runs its own [controller]",
                    path.display()
                );
            }
            let summary = cosim::run_spatial_controller(&s, &bus.config(), options)?;
            report_controller(options, &summary);
            return Ok(ExitCode::from(0));
        }
    };
    let choice = match &law {
        // The scenario's [controllers.<ID>] if it has one, else its [controller].
        None if scenario.controller_spec(&options.id).is_some() => LawChoice::Scenario(options.id.clone()),
        None => LawChoice::Scenario(handsim_bridge::scenario::PRIMARY_CONTROLLER.into()),
        Some(name) => {
            let text = match &gains {
                Some(file) => {
                    Some(std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?)
                }
                None => None,
            };
            LawChoice::Spec(Box::new(cosim::spec_from_law(name, text.as_deref())?))
        }
    };
    let summary = cosim::run_controller(&scenario, &choice, &bus.config(), options)?;
    report_controller(options, &summary);
    Ok(ExitCode::from(0))
}

fn report_controller(options: &ControllerOptions, summary: &ControllerSummary) {
    eprintln!(
        "controller {}: answered {} states ({} takeovers), finished: {:?}",
        options.id, summary.answered, summary.takeovers, summary.finished
    );
}

/// Children killed (and reaped) when dropped, so that nothing is left running on an error.
struct Children(Vec<(String, std::process::Child)>);

impl Drop for Children {
    fn drop(&mut self) {
        for (_, child) in &mut self.0 {
            if let Ok(None) = child.try_wait() {
                let _ = child.kill();
            }
            let _ = child.wait();
        }
    }
}

/// `handsim run`'s pause timeout unless --pause-timeout-s is given: a crashed controller ends
/// the run instead of leaving it paused for ever.
const RUN_PAUSE_TIMEOUT_S: f64 = 20.0;

/// A free loopback port: bind 127.0.0.1:0, read the port, release it.
fn free_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

fn cosim_run(
    path: &Path,
    out: Option<PathBuf>,
    lockstep: &LockstepArgs,
    low_latency: bool,
    observe: &ObserveArgs,
    quiet: bool,
) -> anyhow::Result<ExitCode> {
    use std::process::{Command as Process, Stdio};
    // Before anything starts: exits on a bad --on-fault / --fallback pair.
    let lockstep_args = lockstep.plant_args(RUN_PAUSE_TIMEOUT_S);
    let Some(scenario) = report_load_error(AnyScenario::load(path)) else {
        return Ok(ExitCode::from(1));
    };
    let out_dir = out.unwrap_or_else(|| Path::new("out").join(scenario.name()));
    let exe = std::env::current_exe().context("locating the handsim executable")?;
    let port = free_port().context("choosing a free loopback port")?.to_string();
    let session = format!("run{}", std::process::id());
    let wait = lockstep.wait.name();
    let runtime_env = handsim_bridge::bench::child_env(lockstep.wait);
    let latency: &[&str] = if low_latency { &["--low-latency"] } else { &[] };
    let mut children = Children(Vec::new());
    let mut plant = Process::new(&exe);
    if let Some((key, value)) = runtime_env {
        plant.env(key, value);
    }
    plant
        .arg("plant")
        .args(latency)
        .arg(path)
        .args(["--session", &session, "--port", &port])
        .args(&lockstep_args)
        .args(["--start-timeout-s", "30"])
        .arg("--out")
        .arg(&out_dir)
        .args(observe.to_args())
        .stdout(Stdio::piped());
    if quiet {
        plant.arg("--quiet");
    }
    children
        .0
        .push(("plant".into(), plant.spawn().context("starting the plant process")?));
    for id in scenario.controller_ids() {
        let mut controller = Process::new(&exe);
        if let Some((key, value)) = runtime_env {
            controller.env(key, value);
        }
        let child = controller
            .arg("controller")
            .args(latency)
            .arg("--scenario")
            .arg(path)
            .args(["--id", &id, "--session", &session, "--port", &port, "--wait", wait])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .with_context(|| format!("starting the controller process {id}"))?;
        children.0.push((id, child));
    }
    let plant = &mut children.0[0].1;
    let mut plant_out = String::new();
    if let Some(mut stdout) = plant.stdout.take() {
        std::io::Read::read_to_string(&mut stdout, &mut plant_out).context("reading the plant's output")?;
    }
    let status = plant.wait().context("waiting for the plant process")?;
    // The controllers leave on the plant's run_finished: give them a moment, then kill.
    let until = Instant::now() + Duration::from_secs(5);
    for (id, child) in children.0.iter_mut().skip(1) {
        loop {
            match child.try_wait() {
                Ok(Some(s)) => {
                    if !s.success() && status.success() {
                        eprintln!("warning: controller {id} exited with {s}");
                    }
                    break;
                }
                Ok(None) if Instant::now() < until => std::thread::sleep(Duration::from_millis(20)),
                _ => {
                    let _ = child.kill();
                    break;
                }
            }
        }
    }
    print!("{plant_out}");
    Ok(match status.code() {
        Some(code @ 0..=2) => ExitCode::from(code as u8),
        _ => {
            eprintln!("error: the plant process ended with {status}");
            ExitCode::from(1)
        }
    })
}

fn record(
    bus: &BusArgs,
    scenario_path: &Path,
    out: &Path,
    no_rrd: bool,
    view_rate_hz: f64,
    idle_timeout_s: f64,
) -> anyhow::Result<ExitCode> {
    let Some(scenario) = report_load_error(AnyScenario::load(scenario_path)) else {
        return Ok(ExitCode::from(1));
    };
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mcap = out.join(handsim_bridge::output::MCAP_FILE);
    let rrd = out.join(handsim_bridge::output::RRD_FILE);
    let mut view = view_options(view_rate_hz);
    view.recording_name = scenario.name().to_string();
    let options = cosim::AttachOptions {
        mcap: Some((mcap.clone(), cosim::ScenarioAttachment::of(&scenario, scenario_path))),
        viewer: (!no_rrd).then(|| {
            let sinks = ViewerSinks {
                rrd: Some(rrd.clone()),
                ..ViewerSinks::default()
            };
            (sinks, view)
        }),
    };
    let attachment = cosim::Attachment::start(&bus.config(), &bus.session, &options)?;
    eprintln!(
        "handsim record: recording session {} of scenario {} into {}",
        bus.session,
        scenario.name(),
        out.display()
    );
    let summary = attachment.record_to_end(Duration::from_secs_f64(idle_timeout_s))?;
    let rrd_note = if no_rrd {
        String::new()
    } else {
        format!(" and {}", rrd.display())
    };
    println!("{} messages recorded in {}{rrd_note}", summary.logged, mcap.display());
    Ok(ExitCode::from(0))
}

fn replay(log_path: &Path, verify: bool, sinks: ViewerSinks, view_rate_hz: f64) -> anyhow::Result<ExitCode> {
    let log = mcap_log::read(log_path)?;
    if let Some(why) = &log.truncated {
        eprintln!(
            "warning: {}: the log ends early ({why}); using its {} complete messages",
            log_path.display(),
            log.messages.len()
        );
    }
    if !verify {
        let rrd = sinks.rrd.clone();
        let logged = replay::view(&log, &sinks, &view_options(view_rate_hz))?;
        let into = rrd.map_or_else(|| "the viewer".to_string(), |p| p.display().to_string());
        println!("{}: {logged} steps streamed into {into}", log_path.display());
        return Ok(ExitCode::from(0));
    }
    let v = replay::verify(&log)?;
    match &v.divergence {
        None => {
            println!(
                "{}: verified bit for bit: {} states, {} ground truths, {} steps re-simulated",
                log_path.display(),
                v.states_checked,
                v.ground_truths_checked,
                v.steps_simulated
            );
            Ok(ExitCode::from(0))
        }
        Some(d) => {
            println!(
                "{}: DIVERGES at {d} (after {} states and {} ground truths matched)",
                log_path.display(),
                v.states_checked,
                v.ground_truths_checked
            );
            Ok(ExitCode::from(2))
        }
    }
}

fn export(log_path: &Path, csv: Option<&Path>, foxglove: Option<&Path>) -> anyhow::Result<ExitCode> {
    let log = mcap_log::read(log_path)?;
    if let Some(why) = &log.truncated {
        eprintln!("warning: {}: the log ends early ({why})", log_path.display());
    }
    if let Some(dir) = csv {
        let files = handsim_bridge::export::csv(&log, dir)?;
        println!("{} CSV files in {}", files.len(), dir.display());
    }
    if let Some(out) = foxglove {
        let n = handsim_bridge::export::foxglove(&log, out)?;
        println!("{n} messages as JSON in {}", out.display());
    }
    Ok(ExitCode::from(0))
}

fn plot(log_path: &Path, out: &Path) -> anyhow::Result<ExitCode> {
    let log = mcap_log::read(log_path)?;
    let (description, truths) = replay::ground_truths(&log)?;
    let figures = handsim_bridge::plot::write_figures(&description, &truths, out)?;
    for f in &figures {
        println!("{}", f.path.display());
    }
    Ok(ExitCode::from(0))
}

fn bench(what: BenchCommand) -> anyhow::Result<ExitCode> {
    use handsim_bridge::bench;
    match what {
        BenchCommand::Lockstep {
            steps,
            pings,
            wait,
            low_latency,
            recording,
        } => {
            let exe = std::env::current_exe().context("locating the handsim executable")?;
            let work = std::env::temp_dir().join(format!("handsim-bench-{}", std::process::id()));
            let options = bench::BenchOptions {
                steps,
                pings,
                waits: wait.map_or_else(|| vec![WaitStrategy::Block, WaitStrategy::Spin], |w| vec![w]),
                low_latency,
                recording: match recording {
                    RecordingArg::Off => vec![false],
                    RecordingArg::On => vec![true],
                    RecordingArg::Both => vec![false, true],
                },
            };
            let report = bench::run(&exe, &work, &options);
            let _ = std::fs::remove_dir_all(&work);
            print!("{}", report?.table());
            Ok(ExitCode::from(0))
        }
        BenchCommand::Soak {
            steps,
            sample_s,
            record_every,
            keep,
        } => {
            anyhow::ensure!(sample_s > 0.0 && sample_s.is_finite(), "--sample-s must be > 0");
            let exe = std::env::current_exe().context("locating the handsim executable")?;
            let work = keep
                .clone()
                .unwrap_or_else(|| std::env::temp_dir().join(format!("handsim-soak-{}", std::process::id())));
            let options = handsim_bridge::soak::SoakOptions {
                steps,
                sample_period: Duration::from_secs_f64(sample_s),
                record_every,
            };
            let report = handsim_bridge::soak::soak(&exe, &work, &options);
            if keep.is_none() {
                let _ = std::fs::remove_dir_all(&work);
            }
            let report = report?;
            print!("{}", report.text());
            let complete = report.incomplete_topics().is_empty() && report.steps == steps;
            Ok(ExitCode::from(if complete && report.deadline_misses == 0 {
                0
            } else {
                2
            }))
        }
        BenchCommand::Ping {
            port,
            wait,
            low_latency,
            size,
            count,
        } => {
            let config = BusConfig {
                low_latency,
                ..BusConfig::loopback(port)
            };
            let result = bench::ping(&config, wait, size, count)?;
            println!("{}", serde_json::to_string(&result)?);
            Ok(ExitCode::from(0))
        }
        BenchCommand::Pong {
            port,
            wait,
            low_latency,
        } => {
            let config = BusConfig {
                low_latency,
                ..BusConfig::loopback(port)
            };
            bench::pong(&config, wait)?;
            Ok(ExitCode::from(0))
        }
    }
}

fn schema() -> anyhow::Result<ExitCode> {
    let all: serde_json::Map<String, serde_json::Value> = handsim_schemas::all_schemas()
        .into_iter()
        .map(|(name, schema)| Ok((name.to_string(), serde_json::to_value(schema)?)))
        .collect::<Result<_, serde_json::Error>>()?;
    println!("{}", serde_json::to_string_pretty(&serde_json::Value::Object(all))?);
    Ok(ExitCode::from(0))
}

fn sim(path: &Path, out: Option<PathBuf>, record_every: u64, quiet: bool) -> anyhow::Result<ExitCode> {
    let Some(scenario) = report_load_error(AnyScenario::load(path)) else {
        return Ok(ExitCode::from(1));
    };
    let out_dir = out.unwrap_or_else(|| Path::new("out").join(scenario.name()));
    let options = RunOptions {
        out_dir: Some(out_dir.clone()),
        record_every,
    };

    // A progress bar only for runs that last more than about a second, on a terminal.
    let bar = ProgressBar::with_draw_target(Some(scenario.timing().steps), ProgressDrawTarget::hidden());
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps, t = {msg} s, eta {eta}")
            .context("progress bar template")?,
    );
    let show_bar = !quiet && std::io::stderr().is_terminal();
    let started = Instant::now();
    let mut shown = false;
    // Updated every 64 steps while hidden too (cheap), so the bar is current when it appears.
    let period_s = scenario.timing().control_period_s();
    let progress = |p: &handsim_bridge::Progress| {
        if !show_bar || (!p.step.is_multiple_of(64) && p.step != p.steps) {
            return;
        }
        bar.set_message(format!("{:.3}", p.step as f64 * period_s));
        bar.set_position(p.step);
        if !shown && started.elapsed() > Duration::from_secs(1) {
            bar.set_draw_target(ProgressDrawTarget::stderr());
            shown = true;
        }
    };
    let outcome = scenario.run_in_process(&options, progress);
    bar.finish_and_clear();

    let print = |result: &RunResult| {
        if quiet {
            let verdict = if result.passed() { "PASSED" } else { "FAILED" };
            println!("{}: {verdict}", scenario.name());
        } else {
            print!("{}", result.summary.table());
            println!("outputs: {}", out_dir.display());
        }
    };
    match outcome {
        Ok(result) => {
            print(&result);
            Ok(ExitCode::from(if result.passed() { 0 } else { 2 }))
        }
        Err(RunError::Stopped {
            step,
            time_s,
            failure,
            result,
        }) => {
            print(&result);
            eprintln!(
                "error: {}: the run stopped at step {step} (t = {time_s} s): {failure}",
                path.display()
            );
            Ok(ExitCode::from(1))
        }
        Err(e) => Err(anyhow::Error::new(e).context(format!("running {}", path.display()))),
    }
}

fn router(config: RouterConfig) -> anyhow::Result<ExitCode> {
    let session = handsim_bridge::bus::open_router(config).context("starting the Zenoh router")?;
    let from = match config {
        RouterConfig::Listen(endpoint) => format!("listening on {endpoint}"),
        RouterConfig::File(path) => format!("configured by {}", path.display()),
    };
    eprintln!("handsim router: {from} (Zenoh id {})", session.zid());
    loop {
        std::thread::park();
    }
}

fn list(dir: &Path) -> anyhow::Result<ExitCode> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading the scenario directory {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml") && p.is_file())
        .collect();
    files.sort();
    let loaded: Vec<(String, Result<AnyScenario, String>)> = files
        .iter()
        .map(|p| {
            let stem = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            (stem, AnyScenario::load(p).map_err(|e| e.to_string()))
        })
        .collect();
    let width = loaded
        .iter()
        .map(|(stem, r)| r.as_ref().map_or(stem.len(), |s| s.name().len()))
        .max()
        .unwrap_or(0);
    let mut invalid = 0;
    for (stem, r) in &loaded {
        match r {
            Ok(s) => println!("{:<width$}  {}", s.name(), s.description()),
            Err(e) => {
                invalid += 1;
                println!("{stem:<width$}  INVALID: {e}");
            }
        }
    }
    if loaded.is_empty() {
        println!("no scenario files (*.toml) in {}", dir.display());
    }
    if invalid > 0 {
        eprintln!("{invalid} of {} scenarios are invalid", loaded.len());
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::from(0))
}
