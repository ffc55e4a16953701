//! `handsim bench sessions`: N independent plant/controller pairs at once, each pair in a session
//! of its own, for each N of `--n`: through one `handsim router` (every process a Zenoh client of
//! it), and peer to peer (each plant listening on a loopback port of its own, its controller
//! connected to it: the default bus). Each pair runs the built-in demo grasp lengthened to
//! `--steps`; the figures come from the plants' `summary.json`: the aggregate rate (the sum of
//! the pairs' steps/s, which run side by side) and each session's p99 round trip.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use handsim_bus::WaitStrategy;

use crate::lockstep::{lengthened_scenario, median_min_max, LockstepRun};
use crate::spawn::{free_port, Process};

/// How the N pairs are connected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topology {
    /// Every process a client of one `handsim router`.
    Router,
    /// Each pair on its own loopback bus (the plant listens, its controller connects).
    Peer,
}

impl Topology {
    pub fn name(self) -> &'static str {
        match self {
            Topology::Router => "router",
            Topology::Peer => "peer",
        }
    }
}

/// What `handsim bench sessions` measures.
#[derive(Debug, Clone)]
pub struct SessionsOptions {
    /// The numbers of pairs, each measured in turn.
    pub counts: Vec<usize>,
    pub steps: u64,
    pub wait: WaitStrategy,
}

/// One row: N pairs in one topology.
#[derive(Debug, Clone)]
pub struct SessionsRow {
    pub topology: Topology,
    /// Each pair's run.
    pub runs: Vec<LockstepRun>,
}

/// Runs the benchmark with the `handsim` executable `exe`, temporary files under `work`.
pub fn run(exe: &Path, work: &Path, options: &SessionsOptions) -> anyhow::Result<Vec<SessionsRow>> {
    anyhow::ensure!(
        options.steps >= 1 && options.counts.iter().all(|&n| n >= 1),
        "--steps and every --n must be ≥ 1"
    );
    std::fs::create_dir_all(work).with_context(|| format!("creating {}", work.display()))?;
    let scenario = lengthened_scenario(work, options.steps)?;
    let mut rows = Vec::new();
    for &n in &options.counts {
        for topology in [Topology::Router, Topology::Peer] {
            let pairs = Pairs {
                exe,
                work,
                scenario: &scenario,
                wait: options.wait,
                tag: format!("{}-{n}", topology.name()),
            };
            let runs = match topology {
                Topology::Router => pairs.through_router(n)?,
                Topology::Peer => pairs.peer_to_peer(n)?,
            };
            rows.push(SessionsRow { topology, runs });
        }
    }
    Ok(rows)
}

/// N pairs of one measurement.
struct Pairs<'a> {
    exe: &'a Path,
    work: &'a Path,
    scenario: &'a Path,
    wait: WaitStrategy,
    tag: String,
}

impl Pairs<'_> {
    /// `handsim router` on a free port, and `n` pairs as its clients.
    fn through_router(&self, n: usize) -> anyhow::Result<Vec<LockstepRun>> {
        let port = free_port()?;
        let _router = Process::start(
            "router",
            self.exe,
            &["router".into(), "--listen".into(), format!("tcp/127.0.0.1:{port}")],
            self.wait,
        )?;
        let config = self.work.join(format!("client-{}.json5", self.tag));
        std::fs::write(
            &config,
            format!(
                "{{ mode: \"client\", connect: {{ endpoints: [\"tcp/127.0.0.1:{port}\"], timeout_ms: 10000, \
                 exit_on_failure: true }}, scouting: {{ multicast: {{ enabled: false }} }} }}\n"
            ),
        )?;
        let bus = ["--zenoh-config".to_string(), config.display().to_string()];
        self.run(n, |_| Ok(bus.to_vec()))
    }

    /// `n` pairs, each on a loopback bus of its own.
    fn peer_to_peer(&self, n: usize) -> anyhow::Result<Vec<LockstepRun>> {
        self.run(n, |i| {
            let credentials = self.work.join(format!("credentials-{}-{i}.toml", self.tag));
            Ok(vec![
                "--port".into(),
                free_port()?.to_string(),
                "--credentials".into(),
                credentials.display().to_string(),
            ])
        })
    }

    /// Starts every plant, then every controller (pair `i` on the bus options `bus(i)`, in
    /// session `s<i>`), and waits for them ⇒ each plant's figures.
    fn run(&self, n: usize, bus: impl Fn(usize) -> anyhow::Result<Vec<String>>) -> anyhow::Result<Vec<LockstepRun>> {
        let wait = ["--wait".to_string(), self.wait.name().into()];
        let scenario = self.scenario.display().to_string();
        let mut plants = Vec::new();
        let mut controllers = Vec::new();
        let mut out_dirs: Vec<PathBuf> = Vec::new();
        for i in 0..n {
            let mut common = bus(i)?;
            common.extend(["--session".into(), format!("s{i}")]);
            common.extend(wait.clone());
            let out = self.work.join(format!("out-{}-{i}", self.tag));
            let mut args = vec![
                "plant".to_string(),
                scenario.clone(),
                "--quiet".into(),
                "--no-record".into(),
            ];
            args.extend([
                "--start-timeout-s".into(),
                "60".into(),
                "--out".into(),
                out.display().to_string(),
            ]);
            args.extend(common.clone());
            plants.push(Process::start(format!("plant {i}"), self.exe, &args, self.wait)?);
            let mut args = vec!["controller".to_string(), "--scenario".into(), scenario.clone()];
            args.extend(common);
            controllers.push(args);
            out_dirs.push(out);
        }
        let controllers = controllers
            .iter()
            .enumerate()
            .map(|(i, args)| Process::start(format!("controller {i}"), self.exe, args, self.wait))
            .collect::<anyhow::Result<Vec<_>>>()?;
        for (i, plant) in plants.into_iter().enumerate() {
            let ended = plant.wait(Some(Duration::from_secs(600)))?;
            // 2: the expectations of the shortened scenario failed; the lockstep ran.
            anyhow::ensure!(
                matches!(ended.status.code(), Some(0 | 2)),
                "handsim plant {i} ({}) failed: {}\n{}",
                self.tag,
                ended.status,
                ended.stderr_block()
            );
        }
        for (i, controller) in controllers.into_iter().enumerate() {
            let ended = controller.wait(Some(Duration::from_secs(10)))?;
            anyhow::ensure!(
                ended.status.success(),
                "handsim controller {i} ({}) failed: {}\n{}",
                self.tag,
                ended.status,
                ended.stderr_block()
            );
        }
        out_dirs
            .iter()
            .map(|dir| LockstepRun::of_plant(dir, Default::default()))
            .collect()
    }
}

/// The table `handsim bench sessions` prints.
pub fn table(rows: &[SessionsRow]) -> String {
    let mut s = format!(
        "{:<8} {:>5} {:>17} {:>19} {:>19} {:>18} {:>18}\n",
        "topology",
        "pairs",
        "aggregate_steps_s",
        "min_session_steps_s",
        "max_session_steps_s",
        "median_p99_rt_us",
        "max_p99_rt_us"
    );
    for row in rows {
        let rates = || row.runs.iter().map(|r| r.steps_per_s);
        let p99: Vec<f64> = row.runs.iter().map(|r| r.round_trip_us.p99_us).collect();
        let (median_p99, _, max_p99) = median_min_max(&p99).unwrap_or((f64::NAN, f64::NAN, f64::NAN));
        s += &format!(
            "{:<8} {:>5} {:>17.0} {:>19.0} {:>19.0} {:>18.1} {:>18.1}\n",
            row.topology.name(),
            row.runs.len(),
            rates().sum::<f64>(),
            rates().fold(f64::INFINITY, f64::min),
            rates().fold(0.0, f64::max),
            median_p99,
            max_p99,
        );
    }
    s
}
