//! `handsim bench lockstep`: the co-simulation's rate beside a raw Zenoh ping-pong of the
//! same payload, measured in the same run.
//!
//! Per wait strategy (block, spin): a raw pub/sub ping-pong of a State-sized payload between
//! two processes (`handsim bench ping` listens and measures, `handsim bench pong` connects
//! and echoes; same transport settings and wait strategy as the lockstep), then a lockstep run
//! of the demo grasp (`scenarios/demo-disc-grasp-hold.toml`, built in, lengthened to the
//! requested number of steps) as `handsim plant` + `handsim controller` processes; the figures
//! come from the plant's `summary.json`. Every child runs on its own free loopback port and is
//! killed if anything fails.
//!
//! With `spin`, every child gets [`SINGLE_WORKER_RUNTIME`] in `ZENOH_RUNTIME` unless the user
//! set that variable (a spinning waiter and two Zenoh RX workers do not fit on two cores).

use std::path::Path;
use std::process::{Child, Command as Process, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

use crate::bus::codec::encode;
use crate::bus::inbox::{Inbox, WaitStrategy};
use crate::bus::stats::{percentiles, Percentiles};
use crate::bus::{convert, BusConfig, BusError, Role};
use crate::Scenario;

/// The `ZENOH_RUNTIME` value for busy-polling: one worker in the RX pool (Zenoh's default is
/// two; every other pool already has one), and the acceptor and application pools handed over
/// to it. A TCP link's socket is registered with the I/O driver of the pool that opened it
/// (acceptor in the plant, application in a controller), which then wakes the RX worker for
/// every message; with one pool for the three, the RX worker polls the socket itself: about
/// one context switch less per message and process (measured ≈ 2.2 instead of ≈ 3.4 per
/// lockstep step in the plant with blocking waits). Never set the variable empty: Zenoh panics.
pub const SINGLE_WORKER_RUNTIME: &str = "(acc: (handover: rx), app: (handover: rx), rx: (worker_threads: 1))";

/// The environment a child process should get for `wait`: `ZENOH_RUNTIME` =
/// [`SINGLE_WORKER_RUNTIME`] for `spin` when the user has not set it, else nothing.
pub fn child_env(wait: WaitStrategy) -> Option<(&'static str, &'static str)> {
    (wait == WaitStrategy::Spin && std::env::var_os("ZENOH_RUNTIME").is_none())
        .then_some(("ZENOH_RUNTIME", SINGLE_WORKER_RUNTIME))
}

/// The built-in benchmark scenario (the demo grasp).
const SCENARIO: &str = include_str!("../../scenarios/demo-disc-grasp-hold.toml");
const SCENARIO_DURATION: &str = "duration_s = 1.0";
const SCENARIO_PERIOD_S: f64 = 0.0005;

const PING_KEY: &str = "handsim-bench/ping";
const PONG_KEY: &str = "handsim-bench/pong";

/// What `handsim bench ping` prints (one JSON line).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PingResult {
    pub size: usize,
    pub round_trips: usize,
    pub per_s: f64,
    pub round_trip_us: PingPercentiles,
}

/// [`Percentiles`] as read back from JSON.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct PingPercentiles {
    pub mean_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
}

impl From<Percentiles> for PingPercentiles {
    fn from(p: Percentiles) -> Self {
        Self {
            mean_us: p.mean_us,
            p50_us: p.p50_us,
            p90_us: p.p90_us,
            p99_us: p.p99_us,
        }
    }
}

/// Raw ping-pong: listens on `config`, waits for a ponger, then `count` round trips of a
/// `size`-byte payload (after `count / 10` warm-up ones), then tells the ponger to stop.
pub fn ping(config: &BusConfig, wait: WaitStrategy, size: usize, count: usize) -> Result<PingResult, BusError> {
    let session = config.open(Role::Plant)?;
    let publisher = session
        .declare_publisher(PING_KEY)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(BusError::zenoh)?;
    let inbox = Arc::new(Inbox::new(wait));
    let _subscriber = {
        let inbox = inbox.clone();
        session
            .declare_subscriber(PONG_KEY)
            .callback(move |s| inbox.push(s.payload().len()))
            .wait()
            .map_err(BusError::zenoh)?
    };
    let give_up = Instant::now() + Duration::from_secs(20);
    while !publisher.matching_status().wait().map_err(BusError::zenoh)?.matching() {
        if Instant::now() >= give_up {
            return Err(BusError::Timeout("no ponger".into()));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let payload = vec![0xA5u8; size.max(1)];
    let warmup = count / 10;
    let mut samples = Vec::with_capacity(count);
    let mut start = Instant::now();
    for i in 0..count + warmup {
        if i == warmup {
            samples.clear();
            start = Instant::now();
        }
        let t0 = Instant::now();
        publisher.put(payload.clone()).wait().map_err(BusError::zenoh)?;
        match inbox.pop(Some(t0 + Duration::from_secs(5))) {
            Some(n) if n == payload.len() => samples.push(t0.elapsed().as_nanos() as u64),
            Some(n) => return Err(BusError::Protocol(format!("pong of {n} bytes"))),
            None => return Err(BusError::Timeout("pong lost".into())),
        }
    }
    let wall = start.elapsed();
    // An empty payload stops the ponger.
    publisher.put(Vec::<u8>::new()).wait().map_err(BusError::zenoh)?;
    std::thread::sleep(Duration::from_millis(100));
    session.close().wait().map_err(BusError::zenoh)?;
    Ok(PingResult {
        size: payload.len(),
        round_trips: samples.len(),
        per_s: samples.len() as f64 / wall.as_secs_f64().max(1e-12),
        round_trip_us: percentiles(&samples).into(),
    })
}

/// Raw echo: connects to `config` and publishes every ping back, until an empty one (or 20 s
/// without any).
pub fn pong(config: &BusConfig, wait: WaitStrategy) -> Result<(), BusError> {
    let session = config.open(Role::Controller)?;
    let publisher = session
        .declare_publisher(PONG_KEY)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(BusError::zenoh)?;
    let inbox = Arc::new(Inbox::new(wait));
    let _subscriber = {
        let inbox = inbox.clone();
        session
            .declare_subscriber(PING_KEY)
            .callback(move |s| inbox.push(s.payload().to_bytes().into_owned()))
            .wait()
            .map_err(BusError::zenoh)?
    };
    loop {
        let Some(bytes) = inbox.pop(Some(Instant::now() + Duration::from_secs(20))) else {
            return Err(BusError::Timeout("no ping for 20 s".into()));
        };
        if bytes.is_empty() {
            return session.close().wait().map_err(BusError::zenoh);
        }
        publisher.put(bytes).wait().map_err(BusError::zenoh)?;
    }
}

/// What `handsim bench lockstep` measures.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    pub steps: u64,
    pub pings: usize,
    pub waits: Vec<WaitStrategy>,
    pub low_latency: bool,
    /// Lockstep runs per wait strategy: without (`false`) and/or with (`true`) the bus
    /// recorder (run.mcap + run.rrd), to measure what recording costs the lockstep rate.
    pub recording: Vec<bool>,
}

/// One row of the table: one wait strategy.
#[derive(Debug, Clone)]
pub struct BenchRow {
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

/// Children killed (and reaped) when dropped.
struct Children(Vec<Child>);

impl Drop for Children {
    fn drop(&mut self) {
        for child in &mut self.0 {
            if let Ok(None) = child.try_wait() {
                let _ = child.kill();
            }
            let _ = child.wait();
        }
    }
}

/// Waits for `child` (≤ `timeout`, killed otherwise) ⇒ its exit code and stdout.
fn finish(child: &mut Child, timeout: Duration) -> anyhow::Result<(Option<i32>, String)> {
    let mut stdout = child.stdout.take();
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        if let Some(out) = stdout.as_mut() {
            let _ = std::io::Read::read_to_string(out, &mut text);
        }
        text
    });
    let give_up = Instant::now() + timeout;
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if Instant::now() >= give_up {
            let _ = child.kill();
            let _ = child.wait();
            anyhow::bail!("a benchmark process took more than {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    Ok((status.code(), reader.join().unwrap_or_default()))
}

fn free_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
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
    use anyhow::Context;
    anyhow::ensure!(
        options.steps >= 1 && options.pings >= 1,
        "--steps and --pings must be ≥ 1"
    );
    std::fs::create_dir_all(work).with_context(|| format!("creating {}", work.display()))?;
    let scenario_path = lengthened_scenario(work, options.steps)?;
    let scenario = Scenario::load(&scenario_path).map_err(|e| anyhow::anyhow!("{e}"))?;
    let plant = scenario.build_plant().map_err(|e| anyhow::anyhow!("{e}"))?;
    let sensors = handsim_schemas::Sensors {
        object_position: scenario.sensors.object_position,
        object_angle: scenario.sensors.object_angle,
    };
    let state_bytes = encode(&convert::state(plant.report(), sensors, "controller"))?.len();
    let mut rows = Vec::new();
    for &wait in &options.waits {
        let name = wait.name();
        let mut common = vec!["--wait".to_string(), name.into()];
        if options.low_latency {
            common.push("--low-latency".into());
        }
        // Errors of the measuring ends are shown; the echoing ends' reports are not.
        let spawn = |args: Vec<String>| -> anyhow::Result<Child> {
            let quiet = args[0] == "controller" || args[1] == "pong";
            let mut command = Process::new(exe);
            command
                .args(&args)
                .stdout(Stdio::piped())
                .stderr(if quiet { Stdio::null() } else { Stdio::inherit() });
            if let Some((key, value)) = child_env(wait) {
                command.env(key, value);
            }
            command.spawn().with_context(|| format!("starting handsim {args:?}"))
        };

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
        let mut children = Children(vec![spawn(args)?]);
        let mut args = vec!["bench".into(), "pong".into(), "--port".into(), port];
        args.extend(common.clone());
        children.0.push(spawn(args)?);
        let (code, out) = finish(&mut children.0[0], Duration::from_secs(120))?;
        anyhow::ensure!(code == Some(0), "handsim bench ping ({name}) failed: {code:?}");
        let raw: PingResult = serde_json::from_str(out.lines().last().unwrap_or(""))
            .with_context(|| format!("reading the ping result {out:?}"))?;
        let _ = finish(&mut children.0[1], Duration::from_secs(10));
        drop(children);

        // Lockstep: plant and controller processes, without and/or with recording.
        for &recording in &options.recording {
            let port = free_port()?.to_string();
            let session = format!("bench{}{name}{recording}", std::process::id());
            let out_dir = work.join(format!("out-{name}-{recording}"));
            let bus = vec!["--port".to_string(), port, "--session".into(), session];
            let mut args = vec!["plant".into(), scenario_path.display().to_string()];
            args.extend(bus.clone());
            args.extend(common.clone());
            args.extend(["--quiet".into(), "--start-timeout-s".into(), "30".into()]);
            args.extend(["--out".into(), out_dir.display().to_string()]);
            if !recording {
                args.push("--no-record".into());
            }
            let mut children = Children(vec![spawn(args)?]);
            let mut args = vec![
                "controller".into(),
                "--scenario".into(),
                scenario_path.display().to_string(),
            ];
            args.extend(bus);
            args.extend(common.clone());
            children.0.push(spawn(args)?);
            let (code, _) = finish(&mut children.0[0], Duration::from_secs(600))?;
            // 2: the expectations of the shortened scenario failed; the lockstep ran.
            anyhow::ensure!(matches!(code, Some(0 | 2)), "handsim plant ({name}) failed: {code:?}");
            let _ = finish(&mut children.0[1], Duration::from_secs(10));
            drop(children);
            let summary: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json"))?)?;
            let lockstep = &summary["lockstep"];
            let number = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
            let rt = &lockstep["round_trip_us"];
            rows.push(BenchRow {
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
            "{:<6} {:<6} {:>10} {:>10} {:>10} {:>10} {:>10} | {:>7} {:>10} {:>10} {:>10} {:>10} {:>10} {:>9} {:>8}  {}\n",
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
                "{:<6} {:<6} {:>10.1} {:>10.1} {:>10.1} {:>11.1} {:>10.0} | {:>7} {:>11.0} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>9.2} {:>8}  {}\n",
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
            if let Some(off) = self.rows.iter().find(|r| r.wait == on.wait && !r.recording) {
                s += &format!(
                    "recording cost ({}): {:.1} % of the lockstep rate ({:.0} vs {:.0} steps/s)\n",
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
