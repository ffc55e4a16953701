//! `handsim bench lockstep`: the co-simulation's rate beside a raw Zenoh ping-pong of the
//! same payload, measured in the same run.
//!
//! Per wait strategy (block, spin): a raw pub/sub ping-pong of a State-sized payload between
//! two processes (`handsim bench ping` listens and measures, `handsim bench pong` connects
//! and echoes; same transport settings and wait strategy as the lockstep), then a lockstep run
//! of the demo grasp (`scenarios/demo-disc-grasp-hold.toml`, built in, lengthened to the
//! requested number of steps) as `handsim plant` + `handsim controller` processes; the figures
//! come from the plant's `summary.json`. With `--scenario FILE` that scenario runs as it is; each
//! `--client NAME=COMMAND` is run after `handsim controller` against the same plant options, a
//! row of its own (C, C++, Octave or Python controllers, measured in the same run). Every child
//! runs on its own free loopback port, with a credentials file of its own, and is killed if
//! anything fails.
//!
//! With `spin`, every child gets [`crate::spawn::SINGLE_WORKER_RUNTIME`] in `ZENOH_RUNTIME`
//! unless the user set that variable (a spinning waiter and two Zenoh RX workers do not fit on two cores).

use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use handsim_bus::ping::{PingPercentiles, PingResult};
use handsim_bus::WaitStrategy;
use handsim_scenario::{AnyScenario, KindVisitor, PlantKind, Scenario, SimPlant, PRIMARY_CONTROLLER};
use handsim_wire::codec::encode;

use crate::spawn::{child_env, free_port, BusPlaceholders, ControllerCommand, Process};

/// The built-in benchmark scenario (the demo grasp).
pub const SCENARIO: &str = include_str!("../../../scenarios/demo-disc-grasp-hold.toml");
const SCENARIO_DURATION: &str = "duration_s = 1.0";
const SCENARIO_PERIOD_S: f64 = 0.0005;

/// An external controller the bench runs beside `handsim controller` (`--client NAME=COMMAND`).
#[derive(Debug, Clone, PartialEq)]
pub struct Client {
    pub name: String,
    pub command: ControllerCommand,
}

impl Client {
    /// `NAME=COMMAND` (the command split at white space: use a script for quoting).
    pub fn parse(text: &str) -> Result<Self, String> {
        let (name, command) = text
            .split_once('=')
            .ok_or_else(|| format!("{text:?} is not NAME=COMMAND"))?;
        match ControllerCommand::split(command) {
            Some(command) if !name.trim().is_empty() => Ok(Self {
                name: name.trim().into(),
                command,
            }),
            _ => Err(format!("{text:?}: both NAME and COMMAND must be given")),
        }
    }
}

/// What `handsim bench lockstep` measures.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// A scenario of the user's, run as it is [default: the demo grasp lengthened to `steps`].
    pub scenario: Option<std::path::PathBuf>,
    /// External controllers, each run like `handsim controller` (a row of its own).
    pub clients: Vec<Client>,
    pub steps: u64,
    pub pings: u64,
    pub waits: Vec<WaitStrategy>,
    pub low_latency: bool,
    /// Lockstep runs per wait strategy: without (`false`) and/or with (`true`) the bus
    /// recorder (run.mcap + run.rrd), to measure what recording costs the lockstep rate.
    pub recording: Vec<bool>,
}

/// One row of the table: one wait strategy.
#[derive(Debug, Clone)]
pub struct BenchRow {
    /// `handsim-controller` or a client's name.
    pub controller: String,
    pub wait: WaitStrategy,
    /// The plant recorded run.mcap and run.rrd.
    pub recording: bool,
    pub raw: PingResult,
    pub steps: u64,
    pub steps_per_s: f64,
    pub round_trip_us: PingPercentiles,
    pub rejected: u64,
}

/// The whole benchmark.
#[derive(Debug, Clone)]
pub struct BenchReport {
    pub state_bytes: usize,
    pub low_latency: bool,
    pub rows: Vec<BenchRow>,
}

/// The built-in demo grasp lengthened to `steps`, written into `work` ⇒ its path.
pub fn lengthened_scenario(work: &Path, steps: u64) -> anyhow::Result<std::path::PathBuf> {
    anyhow::ensure!(SCENARIO.contains(SCENARIO_DURATION), "the built-in scenario changed");
    let path = work.join("bench-lockstep.toml");
    let duration = steps as f64 * SCENARIO_PERIOD_S;
    std::fs::write(
        &path,
        SCENARIO.replace(SCENARIO_DURATION, &format!("duration_s = {duration:?}")),
    )?;
    Ok(path)
}

/// Runs the benchmark with the `handsim` executable `exe`, temporary files under `work`.
pub fn run(exe: &Path, work: &Path, options: &BenchOptions) -> anyhow::Result<BenchReport> {
    anyhow::ensure!(
        options.steps >= 1 && options.pings >= 1,
        "--steps and --pings must be ≥ 1"
    );
    std::fs::create_dir_all(work).with_context(|| format!("creating {}", work.display()))?;
    let scenario_path = match &options.scenario {
        Some(path) => path.clone(),
        None => lengthened_scenario(work, options.steps)?,
    };
    let state_bytes = AnyScenario::load(&scenario_path)
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .visit(StateBytes)?;
    let mut rows = Vec::new();
    for &wait in &options.waits {
        let name = wait.name();
        let mut common = vec!["--wait".to_string(), name.into()];
        if options.low_latency {
            common.push("--low-latency".into());
        }
        let start = |name: &str, args: Vec<String>| Process::start(name, exe, &args, wait);
        // Raw ping-pong.
        let port = free_port()?.to_string();
        let mut args = vec!["bench".into(), "ping".into(), "--port".into(), port.clone()];
        args.extend(common.clone());
        args.extend([
            "--size".into(),
            state_bytes.to_string(),
            "--count".into(),
            options.pings.to_string(),
        ]);
        let ping = start("bench ping", args)?;
        let mut args = vec!["bench".into(), "pong".into(), "--port".into(), port];
        args.extend(common.clone());
        let pong = start("bench pong", args)?;
        let ended = ping.wait(Some(Duration::from_secs(120)))?;
        anyhow::ensure!(
            ended.status.success(),
            "handsim bench ping ({name}) failed: {}\n{}",
            ended.status,
            ended.stderr_block()
        );
        let out = &ended.stdout;
        let raw: PingResult = serde_json::from_str(out.lines().last().unwrap_or(""))
            .with_context(|| format!("reading the ping result {out:?}"))?;
        let _ = pong.wait(Some(Duration::from_secs(10)));

        // Lockstep: plant and controller processes, without and/or with recording; then each
        // client, with the same plant options.
        for &recording in &options.recording {
            let controllers = std::iter::once(None).chain(options.clients.iter().map(Some));
            for (n, client) in controllers.enumerate() {
                let port = free_port()?.to_string();
                let session = format!("bench{}{name}{recording}{n}", std::process::id());
                let out_dir = work.join(format!("out-{name}-{recording}-{n}"));
                let credentials = work.join(format!("credentials-{name}-{recording}-{n}.toml"));
                let bus = vec![
                    "--port".to_string(),
                    port.clone(),
                    "--session".into(),
                    session.clone(),
                    "--credentials".into(),
                    credentials.display().to_string(),
                ];
                let mut args = vec!["plant".into(), scenario_path.display().to_string()];
                args.extend(bus.clone());
                args.extend(common.clone());
                args.extend(["--quiet".into(), "--start-timeout-s".into(), "30".into()]);
                args.extend(["--out".into(), out_dir.display().to_string()]);
                if !recording {
                    args.push("--no-record".into());
                }
                let plant = start("plant", args)?;
                let (controller_name, controller) = match client {
                    None => {
                        let mut args = vec![
                            "controller".into(),
                            "--scenario".into(),
                            scenario_path.display().to_string(),
                        ];
                        args.extend(bus);
                        args.extend(common.clone());
                        ("handsim-controller".to_string(), start("controller", args)?)
                    }
                    Some(client) => {
                        // The plant writes the credentials file; the client may read it at once.
                        let values = BusPlaceholders {
                            port: port.parse()?,
                            session,
                            credentials,
                            scenario: scenario_path.clone(),
                        };
                        let process = client.command.start(&client.name, &values, wait)?;
                        (client.name.clone(), process)
                    }
                };
                let ended = plant.wait(Some(Duration::from_secs(600)))?;
                // 2: the expectations of the shortened scenario failed; the lockstep ran.
                anyhow::ensure!(
                    matches!(ended.status.code(), Some(0 | 2)),
                    "handsim plant ({name}, {controller_name}) failed: {}\n{}",
                    ended.status,
                    ended.stderr_block()
                );
                let ended = controller.wait(Some(Duration::from_secs(10)))?;
                anyhow::ensure!(
                    ended.status.success(),
                    "the controller {controller_name} ({name}) failed: {}\n{}",
                    ended.status,
                    ended.stderr_block()
                );
                let summary: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json"))?)?;
                let lockstep = &summary["lockstep"];
                let number = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
                let rt = &lockstep["round_trip_us"];
                rows.push(BenchRow {
                    controller: controller_name,
                    wait,
                    recording,
                    raw: raw.clone(),
                    steps: summary["steps"].as_u64().unwrap_or(0),
                    steps_per_s: number(&lockstep["steps_per_s"]),
                    round_trip_us: PingPercentiles {
                        mean_us: number(&rt["mean_us"]),
                        p50_us: number(&rt["p50_us"]),
                        p90_us: number(&rt["p90_us"]),
                        p99_us: number(&rt["p99_us"]),
                    },
                    rejected: lockstep["rejected"]
                        .as_object()
                        .map_or(0, |m| m.values().filter_map(|v| v.as_u64()).sum()),
                });
            }
        }
    }
    Ok(BenchReport {
        state_bytes,
        low_latency: options.low_latency,
        rows,
    })
}

impl BenchReport {
    /// The table `handsim bench lockstep` prints.
    pub fn table(&self) -> String {
        let runtime = |wait| match (child_env(wait), std::env::var("ZENOH_RUNTIME")) {
            (Some((_, v)), _) => v.to_string(),
            (None, Ok(v)) => v,
            (None, Err(_)) => "(default)".into(),
        };
        let mut s = format!(
            "state message: {} bytes; transport: {}\n",
            self.state_bytes,
            if self.low_latency {
                "low-latency (lowlatency, qos off)"
            } else {
                "default"
            }
        );
        s += &format!(
            "{:<20} {:<6} {:<6} {:>10} {:>10} {:>10} {:>10} {:>10} | {:>7} {:>10} {:>10} {:>10} {:>10} {:>10} {:>9} {:>8}  {}\n",
            "controller",
            "wait",
            "record",
            "raw_p50_us",
            "raw_p90_us",
            "raw_p99_us",
            "raw_mean_us",
            "raw_per_s",
            "steps",
            "steps_per_s",
            "rt_p50_us",
            "rt_p90_us",
            "rt_p99_us",
            "rt_mean_us",
            "p50_ratio",
            "rejected",
            "zenoh_runtime",
        );
        for r in &self.rows {
            let raw = &r.raw.round_trip_us;
            let rt = &r.round_trip_us;
            s += &format!(
                "{:<20} {:<6} {:<6} {:>10.1} {:>10.1} {:>10.1} {:>11.1} {:>10.0} | {:>7} {:>11.0} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>9.2} {:>8}  {}\n",
                r.controller,
                r.wait.name(),
                if r.recording { "on" } else { "off" },
                raw.p50_us,
                raw.p90_us,
                raw.p99_us,
                raw.mean_us,
                r.raw.per_s,
                r.steps,
                r.steps_per_s,
                rt.p50_us,
                rt.p90_us,
                rt.p99_us,
                rt.mean_us,
                rt.p50_us / raw.p50_us,
                r.rejected,
                runtime(r.wait),
            );
        }
        for on in self.rows.iter().filter(|r| r.recording) {
            let off = self
                .rows
                .iter()
                .find(|r| r.wait == on.wait && !r.recording && r.controller == on.controller);
            if let Some(off) = off {
                s += &format!(
                    "recording cost ({}, {}): {:.1} % of the lockstep rate ({:.0} vs {:.0} steps/s)\n",
                    on.controller,
                    on.wait.name(),
                    100.0 * (1.0 - on.steps_per_s / off.steps_per_s),
                    on.steps_per_s,
                    off.steps_per_s
                );
            }
        }
        s
    }
}

/// The size of the scenario's first state on the bus.
struct StateBytes;

impl KindVisitor for StateBytes {
    type Output = anyhow::Result<usize>;
    fn visit<K: PlantKind>(self, scenario: &Scenario<K>) -> Self::Output {
        let plant = scenario.build_plant().map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(encode(&plant.state(scenario.sensors, PRIMARY_CONTROLLER))?.len())
    }
}
