//! `handsim bench`: the lockstep beside the transport's floor, and the soak.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use handsim_bus::{flood, ping, BusConfig, Transport, WaitStrategy};

use crate::args::MAX_WAIT_S;
use crate::exit::Exit;
use crate::{lockstep, sessions, soak};

/// The most steps (and round trips) a bench takes: the scenario limit of `timing`.
const MAX_BENCH_STEPS: u64 = handsim_scenario::timing::MAX_STEPS;

/// `--sample-s`: a wait of more than 0 s.
fn sample_seconds(text: &str) -> Result<f64, String> {
    crate::args::wait_seconds(text).and_then(|s| {
        if s > 0.0 {
            Ok(s)
        } else {
            Err("must be more than 0".into())
        }
    })
}

/// Benchmarks (`handsim bench lockstep`, `handsim bench sessions`, `handsim bench soak`).
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub what: BenchCommand,
}

/// `handsim bench …`.
#[derive(clap::Subcommand, Debug)]
pub enum BenchCommand {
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
        #[arg(long, allow_negative_numbers = true, value_name = "N", default_value_t = 20_000, value_parser = clap::value_parser!(u64).range(1..=MAX_BENCH_STEPS))]
        steps: u64,
        /// Raw round trips per wait strategy (after a tenth as many warm-up ones).
        #[arg(long, allow_negative_numbers = true, value_name = "N", default_value_t = 20_000, value_parser = clap::value_parser!(u64).range(1..=MAX_BENCH_STEPS))]
        pings: u64,
        /// Only this wait strategy [default: block and spin].
        #[arg(long, value_name = "block|spin")]
        wait: Option<WaitStrategy>,
        /// Zenoh low-latency transport (lowlatency, qos off) for every process.
        #[arg(long)]
        low_latency: bool,
        /// The transports to measure, each with its own raw ping-pong (comma-separated; by
        /// default every one this build has).
        #[cfg_attr(
            feature = "shm",
            arg(
                long,
                value_name = "tcp,unix,shm",
                value_delimiter = ',',
                default_value = "tcp,unix,shm"
            )
        )]
        #[cfg_attr(
            not(feature = "shm"),
            arg(long, value_name = "tcp,unix", value_delimiter = ',', default_value = "tcp,unix")
        )]
        transport: Vec<Transport>,
        /// Lockstep runs without and with the bus recorder (run.mcap + run.rrd), side by side.
        #[arg(long, value_name = "off|on|both", default_value = "both")]
        recording: RecordingArg,
        /// Alternate the runs N times (the raw ping-pong; without and with recording; the Rust
        /// controller, the Python one and the external clients): each row is the median run
        /// beside the median raw ping-pong, the recording's cost and Python's ratio to Rust the
        /// median (min, max) of the N pairs.
        #[arg(long, allow_negative_numbers = true, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=1000))]
        repeat: u64,
        /// Time the stages of the plant and of `handsim controller` (encoding, publishing,
        /// the by-products and recording hook, the wait, the thread hand-offs, decoding, the
        /// plant step, the law) and print, per row, the mean of each beside the raw round trip.
        #[arg(long)]
        breakdown: bool,
        /// Also run the shipped Python client's joint PD (clients/python/examples/joint_pd.py,
        /// with `python3`; `pip install ./clients/python`) on the demo grasp: rows of its own
        /// and its rate beside the Rust controller's; and the raw ping-pong with a Python pong
        /// (clients/python/examples/pong.py) beside the Rust one: what the Zenoh binding alone
        /// costs and, blocking, the ratio to Rust it alone would give.
        #[arg(long)]
        python: bool,
        /// Run this scenario as it is (e.g. a paper's, cut short), not the built-in demo grasp
        /// lengthened to --steps.
        #[arg(long, value_name = "FILE")]
        scenario: Option<std::path::PathBuf>,
        /// An external controller to measure beside `handsim controller`, a row of its own:
        /// NAME=COMMAND, the command split at white space, with {endpoint}, {port}, {session},
        /// {credentials} and {scenario} replaced for each run (e.g. `cpp=./paper000_orientation
        /// {endpoint} {session} controller {credentials}`). Repeatable.
        #[arg(long, value_name = "NAME=COMMAND", value_parser = lockstep::Client::parse)]
        client: Vec<lockstep::Client>,
    },
    /// N independent plant/controller pairs at once, each in a session of its own, for each N
    /// of --n: through one `handsim router` (every process its client), then peer to peer
    /// (each pair on a loopback bus of its own); prints the aggregate steps/s and the
    /// sessions' p99 round trips. Recording off. Use a release build.
    Sessions {
        /// The numbers of pairs (comma-separated).
        #[arg(long, value_name = "N,…", value_delimiter = ',', default_value = "1,2,4,8", value_parser = clap::value_parser!(u64).range(1..=64))]
        n: Vec<u64>,
        /// Lockstep steps per pair.
        #[arg(long, allow_negative_numbers = true, value_name = "N", default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..=MAX_BENCH_STEPS))]
        steps: u64,
        /// Wait strategy of every process (spin: N pairs busy-poll 2·N cores).
        #[arg(long, value_name = "block|spin", default_value = "block")]
        wait: WaitStrategy,
    },
    /// A long co-simulated run (the demo grasp as `handsim plant`, recording, + `handsim
    /// controller`) that samples both processes' resident memory and checks the MCAP log:
    /// missed steps, memory growth after warm-up, messages per topic. Use a release build.
    Soak {
        /// Lockstep steps.
        #[arg(long, allow_negative_numbers = true, value_name = "N", default_value_t = 1_000_000, value_parser = clap::value_parser!(u64).range(1..=MAX_BENCH_STEPS))]
        steps: u64,
        /// Seconds between memory samples (more than 0).
        #[arg(long, allow_negative_numbers = true, value_name = "S", default_value_t = 1.0, value_parser = sample_seconds)]
        sample_s: f64,
        /// The plant's --record-every (trajectory.csv rows; the log keeps every message).
        #[arg(long, allow_negative_numbers = true, value_name = "N", default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..))]
        record_every: u64,
        /// Keep the run's files in DIR (default: a temporary directory, removed).
        #[arg(long, value_name = "DIR")]
        keep: Option<PathBuf>,
        /// Flood the plant with N bad commands a second from a third process (wrong id, NaN
        /// torques, undecodable bytes, a megabyte of garbage in a hundred) during the run: its
        /// memory must stay flat, its log small, its trajectory unchanged [default: no flood].
        #[arg(long, allow_negative_numbers = true, value_name = "N", default_value_t = 0)]
        flood_per_s: u64,
        /// The plant writes run.mcap but not run.rrd (whose footer manifest, kept in memory
        /// up to 200 000 steps, grows with the run's wall time).
        #[arg(long)]
        no_rrd: bool,
    },
    /// (internal) The flooding process of `bench soak --flood-per-s`: connects, floods.
    #[command(hide = true)]
    Flood {
        #[command(flatten)]
        bus: crate::args::BusArgs,
        #[arg(long, allow_negative_numbers = true, value_parser = clap::value_parser!(u64).range(1..))]
        per_s: u64,
    },
    /// (internal) The measuring end of the raw ping-pong: listens, prints one JSON line.
    #[command(hide = true)]
    Ping {
        #[arg(long, allow_negative_numbers = true)]
        port: u16,
        #[arg(long, default_value = "block")]
        wait: WaitStrategy,
        #[arg(long)]
        low_latency: bool,
        #[arg(long, default_value = "tcp")]
        transport: Transport,
        #[arg(long, allow_negative_numbers = true, default_value_t = 200)]
        size: usize,
        #[arg(long, allow_negative_numbers = true, default_value_t = 20_000)]
        count: usize,
    },
    /// (internal) The echoing end of the raw ping-pong: connects.
    #[command(hide = true)]
    Pong {
        #[arg(long, allow_negative_numbers = true)]
        port: u16,
        #[arg(long, default_value = "block")]
        wait: WaitStrategy,
        #[arg(long)]
        low_latency: bool,
        #[arg(long, default_value = "tcp")]
        transport: Transport,
    },
}

/// `handsim bench lockstep --recording`.
#[derive(clap::ValueEnum, Debug, Clone, Copy)]
pub enum RecordingArg {
    Off,
    On,
    Both,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    match args.what {
        BenchCommand::Lockstep {
            steps,
            pings,
            wait,
            low_latency,
            transport,
            recording,
            repeat,
            breakdown,
            python,
            scenario,
            client,
        } => {
            let exe = std::env::current_exe().context("locating the handsim executable")?;
            let work = std::env::temp_dir().join(format!("handsim-bench-{}", std::process::id()));
            let options = lockstep::BenchOptions {
                scenario,
                clients: client,
                steps,
                pings,
                waits: wait.map_or_else(|| vec![WaitStrategy::Block, WaitStrategy::Spin], |w| vec![w]),
                low_latency,
                transports: transport,
                recording: match recording {
                    RecordingArg::Off => vec![false],
                    RecordingArg::On => vec![true],
                    RecordingArg::Both => vec![false, true],
                },
                repeat,
                breakdown,
                python,
            };
            let report = lockstep::run(&exe, &work, &options);
            let _ = std::fs::remove_dir_all(&work);
            print!("{}", report?.table());
            Ok(Exit::Success)
        }
        BenchCommand::Sessions { n, steps, wait } => {
            let exe = std::env::current_exe().context("locating the handsim executable")?;
            let work = std::env::temp_dir().join(format!("handsim-sessions-{}", std::process::id()));
            let options = sessions::SessionsOptions {
                counts: n.into_iter().map(|n| n as usize).collect(),
                steps,
                wait,
            };
            let rows = sessions::run(&exe, &work, &options);
            let _ = std::fs::remove_dir_all(&work);
            print!("{}", sessions::table(&rows?));
            Ok(Exit::Success)
        }
        BenchCommand::Soak {
            steps,
            sample_s,
            record_every,
            keep,
            flood_per_s,
            no_rrd,
        } => {
            let exe = std::env::current_exe().context("locating the handsim executable")?;
            let work = keep
                .clone()
                .unwrap_or_else(|| std::env::temp_dir().join(format!("handsim-soak-{}", std::process::id())));
            let options = soak::SoakOptions {
                steps,
                sample_period: Duration::from_secs_f64(sample_s),
                record_every,
                flood_per_s,
                no_rrd,
            };
            let report = soak::soak(&exe, &work, &options);
            if keep.is_none() {
                let _ = std::fs::remove_dir_all(&work);
            }
            let report = report?;
            print!("{}", report.text());
            let complete = report.incomplete_topics().is_empty() && report.steps == steps;
            Ok(Exit::passed(
                complete && report.deadline_misses == 0 && report.plant_memory_flat(),
            ))
        }
        BenchCommand::Flood { bus, per_s } => {
            // Until the soak that started it kills it.
            let sent = flood::flood(&bus.config()?, &bus.session, per_s, Duration::from_secs_f64(MAX_WAIT_S))?;
            eprintln!("flood: {sent} bad commands sent");
            Ok(Exit::Success)
        }
        BenchCommand::Ping {
            port,
            wait,
            low_latency,
            transport,
            size,
            count,
        } => {
            let config = BusConfig {
                low_latency,
                ..BusConfig::loopback_over(transport, port, None)?
            };
            let result = ping::ping(&config, wait, size, count)?;
            println!("{}", serde_json::to_string(&result)?);
            Ok(Exit::Success)
        }
        BenchCommand::Pong {
            port,
            wait,
            low_latency,
            transport,
        } => {
            let config = BusConfig {
                low_latency,
                ..BusConfig::loopback_over(transport, port, None)?
            };
            ping::pong(&config, wait)?;
            Ok(Exit::Success)
        }
    }
}
