//! `handsim bench lockstep`: the co-simulation's rate beside a raw Zenoh ping-pong of the
//! same payload, measured in the same run.
//!
//! Per transport (tcp, unix, shm) and wait strategy (block, spin): a raw pub/sub ping-pong of a
//! State-sized payload between two processes (`handsim bench ping` listens and measures,
//! `handsim bench pong` connects and echoes; same transport settings and wait strategy as the
//! lockstep), then a lockstep run
//! of the demo grasp (`scenarios/demo-disc-grasp-hold.toml`, built in, lengthened to the
//! requested number of steps) as `handsim plant` + `handsim controller` processes; the figures
//! come from the plant's `summary.json`. With `--scenario FILE` that scenario runs as it is; each
//! `--client NAME=COMMAND` is run after `handsim controller` against the same plant options, a
//! row of its own (C, C++, Octave or Python controllers, measured in the same run). Every child
//! runs on its own free loopback port, with a credentials file of its own, and is killed if
//! anything fails. With `--repeat N` the raw ping-pong and the lockstep runs without and with
//! recording alternate N times (so that a drift of the machine's load falls on all alike): a row
//! gives the median run beside the median ping-pong, and the recording's cost is the median, min
//! and max of the N paired costs. With `--python`, each round's ping-pong is followed by one
//! with the Python pong ([`PYTHON_PONG`]). With `--breakdown`, a row of `handsim controller`
//! also gives the serial work a ping-pong lacks and the rate ratio it leaves at most.
//!
//! With `spin`, every child gets [`crate::spawn::SINGLE_WORKER_RUNTIME`] in `ZENOH_RUNTIME`
//! unless the user set that variable (a spinning waiter and two Zenoh RX workers do not fit on two cores).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use handsim_bus::ping::{PingPercentiles, PingResult};
use handsim_bus::{Transport, WaitStrategy};
use handsim_scenario::{AnyScenario, KindVisitor, PlantKind, Scenario, SimPlant, PRIMARY_CONTROLLER};
use handsim_wire::codec::encode;

use crate::spawn::{child_env, free_port, BusPlaceholders, ControllerCommand, Process};

/// What starts the line `handsim controller --breakdown` prints on stderr (the JSON of its
/// stages' means follows).
pub const BREAKDOWN_LINE: &str = "controller breakdown_us: ";

/// The Python client's joint PD (the demo grasp's law), which `--python` runs; written into the
/// work directory, so that the bench needs only the installed `handsim_client` package.
pub const PYTHON_JOINT_PD: &str = include_str!("../../../clients/python/examples/joint_pd.py");

/// The Python end of the raw ping-pong, which `--python` runs beside `handsim bench pong`.
pub const PYTHON_PONG: &str = include_str!("../../../clients/python/examples/pong.py");

/// The row name of the `--python` controller.
pub const PYTHON: &str = "python";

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
    /// The shipped Python joint PD at `script`, with the bench's wait strategy and transport
    /// settings (a plant with the low-latency transport and a client without it still connect,
    /// at a fraction of the rate).
    fn python_joint_pd(script: &Path, wait: WaitStrategy, low_latency: bool) -> Self {
        let script = script.display().to_string();
        Self {
            name: PYTHON.into(),
            command: ControllerCommand {
                argv: ["python3", &script, "{scenario}"]
                    .into_iter()
                    .chain(["--endpoint", "{endpoint}", "--session", "{session}"])
                    .chain(["--credentials", "{credentials}", "--wait", wait.name()])
                    .chain(low_latency.then_some("--low-latency"))
                    .map(String::from)
                    .collect(),
            },
        }
    }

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
    pub transports: Vec<Transport>,
    pub waits: Vec<WaitStrategy>,
    pub low_latency: bool,
    /// Lockstep runs per wait strategy: without (`false`) and/or with (`true`) the bus
    /// recorder (run.mcap + run.rrd), to measure what recording costs the lockstep rate.
    pub recording: Vec<bool>,
    /// How many times the runs of `recording` alternate (≥ 1).
    pub repeat: u64,
    /// Time the stages of `handsim plant` and `handsim controller` (`--breakdown`).
    pub breakdown: bool,
    /// Also run the shipped Python client's joint PD ([`PYTHON_JOINT_PD`]) with `python3`.
    pub python: bool,
}

/// One row of the table: one controller, transport, wait strategy and recording.
#[derive(Debug, Clone)]
pub struct BenchRow {
    /// `handsim-controller` or a client's name.
    pub controller: String,
    pub transport: Transport,
    pub wait: WaitStrategy,
    /// The plant recorded run.mcap and run.rrd.
    pub recording: bool,
    pub raw: PingResult,
    /// The median run (by steps/s) of the repeats.
    pub run: LockstepRun,
    /// Steps/s of every repeat, in the order they ran.
    pub steps_per_s_runs: Vec<f64>,
}

/// The figures of one lockstep run, from the plant's summary.json.
#[derive(Debug, Clone)]
pub struct LockstepRun {
    pub steps: u64,
    pub steps_per_s: f64,
    pub round_trip_us: PingPercentiles,
    pub rejected: u64,
    /// With `--breakdown`: the mean time of each stage (µs) of the plant and of `handsim
    /// controller` (empty for another controller).
    pub plant_stages_us: BTreeMap<String, f64>,
    pub controller_stages_us: BTreeMap<String, f64>,
}

/// The whole benchmark.
#[derive(Debug, Clone)]
pub struct BenchReport {
    pub state_bytes: usize,
    pub low_latency: bool,
    pub rows: Vec<BenchRow>,
    /// With `--python`: the raw ping-pong with the Python pong beside the Rust one.
    pub pongs: Vec<PongPairs>,
}

/// `--python`, per transport and wait strategy: `repeat` raw ping-pongs with the Rust pong,
/// each followed by one with the Python pong ([`PYTHON_PONG`]): what the Zenoh binding alone
/// costs a Python controller.
#[derive(Debug, Clone)]
pub struct PongPairs {
    pub transport: Transport,
    pub wait: WaitStrategy,
    /// (Rust pong, Python pong) round trips/s, in the order they ran.
    pub per_s: Vec<(f64, f64)>,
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

/// Where one measurement runs: the `handsim` executable, the work directory, and the options
/// every child of one transport and wait strategy gets.
struct Bench<'a> {
    exe: &'a Path,
    work: &'a Path,
    scenario: &'a Path,
    transport: Transport,
    wait: WaitStrategy,
    /// `--transport T --wait W [--low-latency]`.
    link: Vec<String>,
    low_latency: bool,
    breakdown: bool,
}

impl Bench<'_> {
    fn start(&self, name: &str, args: Vec<String>) -> anyhow::Result<Process> {
        Process::start(name, self.exe, &args, self.wait)
    }

    /// `handsim bench ping` + `handsim bench pong` (or, given, the Python pong script) on a
    /// free port ⇒ the raw round trips.
    fn raw(&self, state_bytes: usize, pings: u64, python_pong: Option<&Path>) -> anyhow::Result<PingResult> {
        let port = free_port()?.to_string();
        let mut args = vec!["bench".into(), "ping".into(), "--port".into(), port.clone()];
        args.extend(self.link.clone());
        args.extend([
            "--size".into(),
            state_bytes.to_string(),
            "--count".into(),
            pings.to_string(),
        ]);
        let ping = self.start("bench ping", args)?;
        let pong = match python_pong {
            None => {
                let mut args = vec!["bench".into(), "pong".into(), "--port".into(), port];
                args.extend(self.link.clone());
                self.start("bench pong", args)?
            }
            Some(script) => {
                let port: u16 = port.parse()?;
                let mut args = vec![
                    script.display().to_string(),
                    "--endpoint".into(),
                    self.transport.endpoint(port)?,
                    "--credentials".into(),
                    handsim_bus::config::port_credentials_path(port)?.display().to_string(),
                    "--wait".into(),
                    self.wait.name().into(),
                ];
                if self.low_latency {
                    args.push("--low-latency".into());
                }
                Process::start("python pong", Path::new("python3"), &args, self.wait)?
            }
        };
        let ended = ping.wait(Some(Duration::from_secs(120)))?;
        anyhow::ensure!(
            ended.status.success(),
            "handsim bench ping ({}, {}) failed: {}\n{}",
            self.transport.name(),
            self.wait.name(),
            ended.status,
            ended.stderr_block()
        );
        let out = &ended.stdout;
        let raw: PingResult = serde_json::from_str(out.lines().last().unwrap_or(""))
            .with_context(|| format!("reading the ping result {out:?}"))?;
        let _ = pong.wait(Some(Duration::from_secs(10)));
        Ok(raw)
    }

    /// One lockstep run, `handsim plant` + `client` (`None`: `handsim controller`), named `tag`
    /// in the work directory ⇒ its figures.
    fn lockstep(&self, client: Option<&Client>, recording: bool, tag: &str) -> anyhow::Result<LockstepRun> {
        let (transport, wait) = (self.transport.name(), self.wait.name());
        let port = free_port()?;
        let session = format!("bench{}{transport}{wait}{tag}", std::process::id());
        let out_dir = self.work.join(format!("out-{transport}-{wait}-{tag}"));
        let credentials = self.work.join(format!("credentials-{transport}-{wait}-{tag}.toml"));
        let scenario = self.scenario.display().to_string();
        let mut bus = vec![
            "--port".to_string(),
            port.to_string(),
            "--session".into(),
            session.clone(),
            "--credentials".into(),
            credentials.display().to_string(),
        ];
        bus.extend(self.link.clone());
        let mut args = vec!["plant".into(), scenario.clone()];
        args.extend(bus.clone());
        args.extend(["--quiet".into(), "--start-timeout-s".into(), "30".into()]);
        args.extend(["--out".into(), out_dir.display().to_string()]);
        if !recording {
            args.push("--no-record".into());
        }
        if self.breakdown {
            args.push("--breakdown".into());
        }
        let plant = self.start("plant", args)?;
        let (name, controller) = match client {
            None => {
                let mut args = vec!["controller".into(), "--scenario".into(), scenario];
                args.extend(bus);
                if self.breakdown {
                    args.push("--breakdown".into());
                }
                ("handsim-controller", self.start("controller", args)?)
            }
            Some(client) => {
                // The plant writes the credentials file; the client may read it at once.
                let values = BusPlaceholders {
                    endpoint: self.transport.endpoint(port)?,
                    port,
                    transport: self.transport,
                    session,
                    credentials,
                    scenario: self.scenario.to_path_buf(),
                };
                (
                    client.name.as_str(),
                    client.command.start(&client.name, &values, self.wait)?,
                )
            }
        };
        let ended = plant.wait(Some(Duration::from_secs(600)))?;
        // 2: the expectations of the shortened scenario failed; the lockstep ran.
        anyhow::ensure!(
            matches!(ended.status.code(), Some(0 | 2)),
            "handsim plant ({transport}, {wait}, {name}) failed: {}\n{}",
            ended.status,
            ended.stderr_block()
        );
        let ended = controller.wait(Some(Duration::from_secs(10)))?;
        anyhow::ensure!(
            ended.status.success(),
            "the controller {name} ({transport}, {wait}) failed: {}\n{}",
            ended.status,
            ended.stderr_block()
        );
        let controller_stages_us = match ended.stderr.lines().find_map(|l| l.strip_prefix(BREAKDOWN_LINE)) {
            Some(json) => serde_json::from_str(json).with_context(|| format!("reading {json:?}"))?,
            None => BTreeMap::new(),
        };
        let run = LockstepRun::of_plant(&out_dir, controller_stages_us);
        let _ = std::fs::remove_dir_all(&out_dir);
        run
    }
}

impl LockstepRun {
    /// The figures of the plant's `out_dir/summary.json`, with the controller's stages.
    pub fn of_plant(out_dir: &Path, controller_stages_us: BTreeMap<String, f64>) -> anyhow::Result<Self> {
        let path = out_dir.join("summary.json");
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let summary: serde_json::Value = serde_json::from_str(&text)?;
        let lockstep = &summary["lockstep"];
        let number = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
        let rt = &lockstep["round_trip_us"];
        Ok(LockstepRun {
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
            plant_stages_us: match lockstep.get("breakdown_us") {
                Some(stages) => serde_json::from_value(stages.clone())?,
                None => BTreeMap::new(),
            },
            controller_stages_us,
        })
    }
}

/// Runs the benchmark with the `handsim` executable `exe`, temporary files under `work`.
pub fn run(exe: &Path, work: &Path, options: &BenchOptions) -> anyhow::Result<BenchReport> {
    anyhow::ensure!(
        options.steps >= 1 && options.pings >= 1 && options.repeat >= 1,
        "--steps, --pings and --repeat must be ≥ 1"
    );
    std::fs::create_dir_all(work).with_context(|| format!("creating {}", work.display()))?;
    let scenario_path = match &options.scenario {
        Some(path) => path.clone(),
        None => lengthened_scenario(work, options.steps)?,
    };
    let state_bytes = AnyScenario::load(&scenario_path)
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .visit(StateBytes)?;
    let (python_script, python_pong) = (work.join("joint_pd.py"), work.join("pong.py"));
    if options.python {
        std::fs::write(&python_script, PYTHON_JOINT_PD)?;
        std::fs::write(&python_pong, PYTHON_PONG)?;
    }
    let (mut rows, mut pongs) = (Vec::new(), Vec::new());
    for &transport in &options.transports {
        for &wait in &options.waits {
            let mut link = vec![
                "--transport".to_string(),
                transport.name().into(),
                "--wait".into(),
                wait.name().into(),
            ];
            if options.low_latency {
                link.push("--low-latency".into());
            }
            let bench = Bench {
                exe,
                work,
                scenario: &scenario_path,
                transport,
                wait,
                link,
                low_latency: options.low_latency,
                breakdown: options.breakdown,
            };
            let python = options
                .python
                .then(|| Client::python_joint_pd(&python_script, wait, options.low_latency));
            // The controllers and their recording settings alternate `repeat` times: run i of
            // each is paired with run i of the others (they ran one after the other).
            let controllers: Vec<Option<&Client>> = std::iter::once(None)
                .chain(python.as_ref().map(Some))
                .chain(options.clients.iter().map(Some))
                .collect();
            let mut runs: Vec<Vec<Vec<LockstepRun>>> =
                vec![vec![Vec::new(); options.recording.len()]; controllers.len()];
            // Each round starts with a raw ping-pong (and, with `--python`, one with the
            // Python pong): the floor drifts with the machine's load like the runs.
            let (mut raws, mut pong_pairs) = (Vec::new(), Vec::new());
            for i in 0..options.repeat {
                let raw = bench.raw(state_bytes, options.pings, None)?;
                if options.python {
                    let python = bench.raw(state_bytes, options.pings, Some(&python_pong))?;
                    pong_pairs.push((raw.per_s, python.per_s));
                }
                raws.push(raw);
                for (n, (client, runs)) in controllers.iter().zip(&mut runs).enumerate() {
                    for (runs, &recording) in runs.iter_mut().zip(&options.recording) {
                        runs.push(bench.lockstep(*client, recording, &format!("{n}-{recording}-{i}"))?);
                    }
                }
            }
            if options.python {
                pongs.push(PongPairs {
                    transport,
                    wait,
                    per_s: pong_pairs,
                });
            }
            raws.sort_by(|a, b| a.per_s.total_cmp(&b.per_s));
            let raw = raws.swap_remove(raws.len() / 2);
            for (client, runs) in controllers.into_iter().zip(runs) {
                for (runs, &recording) in runs.into_iter().zip(&options.recording) {
                    let steps_per_s_runs: Vec<f64> = runs.iter().map(|r| r.steps_per_s).collect();
                    let mut by_rate = runs;
                    by_rate.sort_by(|a, b| a.steps_per_s.total_cmp(&b.steps_per_s));
                    rows.push(BenchRow {
                        controller: client.map_or("handsim-controller", |c| c.name.as_str()).into(),
                        transport,
                        wait,
                        recording,
                        raw: raw.clone(),
                        run: by_rate.swap_remove(by_rate.len() / 2),
                        steps_per_s_runs,
                    });
                }
            }
        }
    }
    Ok(BenchReport {
        state_bytes,
        low_latency: options.low_latency,
        rows,
        pongs,
    })
}

/// The median of `values` (the upper one of an even count) with the min and max; `None` if empty.
pub fn median_min_max(values: &[f64]) -> Option<(f64, f64, f64)> {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    Some((*sorted.get(sorted.len() / 2)?, sorted[0], sorted[sorted.len() - 1]))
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
            "state message: {} bytes; zenoh: {}\n",
            self.state_bytes,
            if self.low_latency {
                "low-latency (lowlatency, qos off)"
            } else {
                "default"
            }
        );
        s += &format!(
            "{:<20} {:<9} {:<6} {:<6} {:>10} {:>10} {:>10} {:>10} {:>10} | {:>7} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8}  {}\n",
            "controller",
            "transport",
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
            "rate_ratio",
            "rejected",
            "zenoh_runtime",
        );
        for r in &self.rows {
            let raw = &r.raw.round_trip_us;
            let rt = &r.run.round_trip_us;
            s += &format!(
                "{:<20} {:<9} {:<6} {:<6} {:>10.1} {:>10.1} {:>10.1} {:>11.1} {:>10.0} | {:>7} {:>11.0} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10.2} {:>8}  {}\n",
                r.controller,
                r.transport.name(),
                r.wait.name(),
                if r.recording { "on" } else { "off" },
                raw.p50_us,
                raw.p90_us,
                raw.p99_us,
                raw.mean_us,
                r.raw.per_s,
                r.run.steps,
                r.run.steps_per_s,
                rt.p50_us,
                rt.p90_us,
                rt.p99_us,
                rt.mean_us,
                r.run.steps_per_s / r.raw.per_s,
                r.run.rejected,
                runtime(r.wait),
            );
        }
        for on in self.rows.iter().filter(|r| r.recording) {
            let off = self.rows.iter().find(|r| {
                !r.recording && r.controller == on.controller && r.transport == on.transport && r.wait == on.wait
            });
            let Some(off) = off else { continue };
            // Run i with recording beside run i without: the pairs ran one after the other.
            let costs: Vec<f64> = on
                .steps_per_s_runs
                .iter()
                .zip(&off.steps_per_s_runs)
                .map(|(on, off)| 100.0 * (1.0 - on / off))
                .collect();
            if let Some((median, min, max)) = median_min_max(&costs) {
                // (Pairs in the order they ran.)
                s += &format!(
                    "recording cost ({}, {}, {}): {median:.1} % of the lockstep rate (median of {} runs; min {min:.1} %, max {max:.1} %; {:.0} vs {:.0} steps/s)\n",
                    on.controller,
                    on.transport.name(),
                    on.wait.name(),
                    costs.len(),
                    on.run.steps_per_s,
                    off.run.steps_per_s
                );
            }
        }
        for py in self.rows.iter().filter(|r| r.controller == PYTHON) {
            let rust = self.rows.iter().find(|r| {
                r.controller == "handsim-controller"
                    && (r.transport, r.wait, r.recording) == (py.transport, py.wait, py.recording)
            });
            let Some(rust) = rust else { continue };
            // Python's run i beside Rust's run i: they ran one after the other.
            let ratios: Vec<f64> = py
                .steps_per_s_runs
                .iter()
                .zip(&rust.steps_per_s_runs)
                .map(|(py, rust)| py / rust)
                .collect();
            if let Some((median, min, max)) = median_min_max(&ratios) {
                s += &format!(
                    "python / rust ({}, {}, recording {}): {median:.2} of the Rust controller's rate (median of {} runs; min {min:.2}, max {max:.2}; {:.0} vs {:.0} steps/s)\n",
                    py.transport.name(),
                    py.wait.name(),
                    if py.recording { "on" } else { "off" },
                    ratios.len(),
                    py.run.steps_per_s,
                    rust.run.steps_per_s
                );
            }
        }
        for pair in &self.pongs {
            let ratios: Vec<f64> = pair.per_s.iter().map(|(rust, python)| python / rust).collect();
            let added_us: Vec<f64> = pair
                .per_s
                .iter()
                .map(|(rust, python)| 1e6 / python - 1e6 / rust)
                .collect();
            let (Some((median, min, max)), Some((added_us, _, _))) =
                (median_min_max(&ratios), median_min_max(&added_us))
            else {
                continue;
            };
            s += &format!(
                "python pong / rust pong ({}, {}): {median:.2} of the Rust pong's round trips/s (median of {} pairs; min {min:.2}, max {max:.2}): the Zenoh binding adds {added_us:.1} µs per round trip",
                pair.transport.name(),
                pair.wait.name(),
                ratios.len(),
            );
            let rust = self
                .rows
                .iter()
                .find(|r| r.controller == "handsim-controller" && (r.transport, r.wait) == (pair.transport, pair.wait));
            // Blocking, the binding's cost added to the Rust lockstep's period estimates what
            // Python / Rust would be were it all Python added. Spinning it estimates nothing:
            // two spinning pongers contend for the cores otherwise than a lockstep, whose plant
            // works between its waits (a Python pong measures far slower than the client runs).
            if let (Some(rust), WaitStrategy::Block) = (rust, pair.wait) {
                let period_us = 1e6 / rust.run.steps_per_s;
                s += &format!(
                    "; at the Rust lockstep's period ({period_us:.1} µs, recording {}) that alone gives python / rust {:.2}",
                    if rust.recording { "on" } else { "off" },
                    period_us / (period_us + added_us),
                );
            }
            s += "\n";
        }
        for r in self.rows.iter().filter(|r| !r.run.plant_stages_us.is_empty()) {
            s += &r.breakdown();
        }
        s
    }
}

impl BenchRow {
    /// `--breakdown`: what one step of this row's median run spent where, beside the raw
    /// ping-pong's round trip.
    fn breakdown(&self) -> String {
        let period_us = 1e6 / self.run.steps_per_s;
        let raw_us = 1e6 / self.raw.per_s;
        let mut s = format!(
            "breakdown ({}, {}, {}, recording {}): mean µs per step\n  {:<34} {:>8.1}\n  {:<34} {:>8.1}  (+{:.1} over the raw round trip)\n",
            self.controller,
            self.transport.name(),
            self.wait.name(),
            if self.recording { "on" } else { "off" },
            "raw round trip (1 / raw_per_s)",
            raw_us,
            "lockstep period (1 / steps_per_s)",
            period_us,
            period_us - raw_us,
        );
        for (side, stages) in [
            ("plant", &self.run.plant_stages_us),
            ("controller", &self.run.controller_stages_us),
        ] {
            for (stage, us) in stages {
                s += &format!("  {:<34} {us:>8.2}\n", format!("{side} {stage}"));
            }
        }
        if self.run.controller_stages_us.is_empty() {
            // Another controller's stages are not timed: no ceiling to give.
            return s;
        }
        // Work the lockstep does between a message's arrival and the next send, which the
        // ping-pong does not: no wait strategy or transport removes it. (The controller's
        // encoding is left out, timed together with its `put`: the ceiling is an upper bound.)
        let stage = |stages: &BTreeMap<String, f64>, name: &str| stages.get(name).copied().unwrap_or(0.0);
        let (plant, controller) = (&self.run.plant_stages_us, &self.run.controller_stages_us);
        let serial_us = stage(plant, "plant_step")
            + stage(plant, "encode_state")
            + stage(plant, "decode")
            + stage(controller, "decode")
            + stage(controller, "law");
        s += &format!(
            "  {:<34} {serial_us:>8.1}  (plant step, state encoding, decoding on both sides, law)\n  {:<34} {:>8.2}  (raw / (raw + serial))\n",
            "serial work the ping-pong lacks",
            "rate_ratio ceiling",
            raw_us / (raw_us + serial_us),
        );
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_python_client_gets_the_wait_strategy_and_the_low_latency_transport_of_the_bench() {
        let argv = |wait, low_latency| {
            Client::python_joint_pd(Path::new("pd.py"), wait, low_latency)
                .command
                .argv
        };
        let block = argv(WaitStrategy::Block, false);
        assert_eq!(&block[..3], ["python3", "pd.py", "{scenario}"]);
        assert!(block.windows(2).any(|w| w == ["--wait", "block"]), "{block:?}");
        assert!(!block.contains(&"--low-latency".to_string()), "{block:?}");
        let spin = argv(WaitStrategy::Spin, true);
        assert!(spin.windows(2).any(|w| w == ["--wait", "spin"]), "{spin:?}");
        assert!(spin.contains(&"--low-latency".to_string()), "{spin:?}");
    }
}
