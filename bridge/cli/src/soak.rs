//! `handsim bench soak`: a long co-simulated run that watches memory and checks the log.
//!
//! The built-in demo grasp (the scenario of `handsim bench lockstep`) lengthened to `steps`,
//! run as `handsim plant` (recording run.mcap and run.rrd; the recorder lives in the plant
//! process) + `handsim controller` processes on a free loopback port. Every `sample_period`
//! the resident set size of both processes is read from `/proc/<pid>/status`. At the end:
//! the plant's summary (steps, deadline misses, rejected commands) and the MCAP log's
//! statistics (messages per channel, from its summary section).
//!
//! Memory growth is measured from the sample at a tenth of the run and at least
//! [`WARM_UP_S`] into it (after start-up: Zenoh's buffers, allocator arenas, the viewer's first
//! batches) to the largest sample after it; the
//! plant's may be at most [`PLANT_GROWTH_LIMIT_KIB`], with or without a flood of bad commands
//! from a third process (`--flood-per-s`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use handsim_bus::WaitStrategy;

use crate::spawn::{free_port, Process};

/// What `handsim bench soak` runs.
#[derive(Debug, Clone)]
pub struct SoakOptions {
    pub steps: u64,
    pub sample_period: Duration,
    /// The plant's `--record-every` (trajectory.csv rows; the log has every message).
    pub record_every: u64,
    /// Bad commands a second from a flooding process (`handsim bench flood`); 0: none.
    pub flood_per_s: u64,
    /// The plant writes run.mcap only: the .rrd's footer manifest grows with the wall time
    /// (by design, up to [`crate::recording::RRD_FOOTER_MAX_STEPS`]), which a short soak would
    /// count as growth.
    pub no_rrd: bool,
}

/// The most the plant's resident memory may grow after the warm-up sample (KiB): a run whose
/// memory grows with its length (events kept one by one) fails the soak.
pub const PLANT_GROWTH_LIMIT_KIB: i64 = 5 * 1024;
/// No sample before this is a warm-up sample (s): the processes start, load and join first.
pub const WARM_UP_S: f64 = 2.0;

/// Resident memory of both processes at one instant.
#[derive(Debug, Clone, Copy)]
pub struct MemorySample {
    pub wall_s: f64,
    pub plant_kib: u64,
    pub controller_kib: u64,
}

/// What a soak run measured.
#[derive(Debug, Clone)]
pub struct SoakReport {
    pub steps: u64,
    pub planned_steps: u64,
    pub wall_s: f64,
    pub steps_per_s: f64,
    pub deadline_misses: u64,
    pub rejected: u64,
    pub samples: Vec<MemorySample>,
    /// Bad commands a second that flooded the plant (0: none).
    pub flood_per_s: u64,
    /// MCAP messages per topic, from the log's statistics.
    pub logged: BTreeMap<String, u64>,
    pub mcap_bytes: u64,
}

impl SoakReport {
    /// The warm-up sample: the first at a tenth of the run and at least [`WARM_UP_S`] into it.
    fn warm_sample(&self) -> Option<usize> {
        let tenth = self.samples.len() / 10;
        (tenth..self.samples.len()).find(|&i| self.samples[i].wall_s >= WARM_UP_S)
    }

    /// Largest growth (KiB) after the warm-up sample: (plant, controller); zero for a run too
    /// short to have one.
    pub fn growth_kib(&self) -> (i64, i64) {
        let Some(warm) = self.warm_sample() else {
            return (0, 0);
        };
        let base = &self.samples[warm];
        let rest = &self.samples[warm..];
        let max_plant = rest.iter().map(|s| s.plant_kib).max().unwrap_or(base.plant_kib);
        let max_controller = rest
            .iter()
            .map(|s| s.controller_kib)
            .max()
            .unwrap_or(base.controller_kib);
        (
            max_plant as i64 - base.plant_kib as i64,
            max_controller as i64 - base.controller_kib as i64,
        )
    }

    /// The plant's memory grew at most [`PLANT_GROWTH_LIMIT_KIB`] after the warm-up sample.
    pub fn plant_memory_flat(&self) -> bool {
        self.growth_kib().0 <= PLANT_GROWTH_LIMIT_KIB
    }

    /// Topics whose message count is not one per step (steps + 1): states and ground truths
    /// exactly; commands at least (a flood adds its own to the command topic).
    pub fn incomplete_topics(&self) -> Vec<(String, u64)> {
        let expected = self.steps + 1;
        self.logged
            .iter()
            .filter(|(topic, &n)| {
                if topic.ends_with("/command") {
                    n < expected
                } else {
                    (topic.ends_with("/state") || topic.ends_with("/ground_truth")) && n != expected
                }
            })
            .map(|(t, &n)| (t.clone(), n))
            .collect()
    }

    pub fn text(&self) -> String {
        let (plant, controller) = self.growth_kib();
        let first = self.samples.first();
        let last = self.samples.last();
        let mut out = format!(
            "steps {} of {} in {:.1} s ({:.0} steps/s); deadline misses {}; rejected commands {}{}\n",
            self.steps,
            self.planned_steps,
            self.wall_s,
            self.steps_per_s,
            self.deadline_misses,
            self.rejected,
            if self.flood_per_s > 0 {
                format!(" (a flood of {} bad commands/s)", self.flood_per_s)
            } else {
                String::new()
            }
        );
        if let (Some(f), Some(l)) = (first, last) {
            out += &format!(
                "resident memory (KiB): plant {} → {} (growth after warm-up {plant:+}), controller {} → {} (growth {controller:+}); {} samples over {:.1} s\n",
                f.plant_kib,
                l.plant_kib,
                f.controller_kib,
                l.controller_kib,
                self.samples.len(),
                l.wall_s - f.wall_s
            );
            out += &if self.warm_sample().is_none() {
                format!("memory growth not judged: the run is shorter than its {WARM_UP_S} s warm-up\n")
            } else if self.plant_memory_flat() {
                format!("plant memory flat: growth {plant:+} KiB ≤ {PLANT_GROWTH_LIMIT_KIB} KiB\n")
            } else {
                format!("PLANT MEMORY GREW: {plant:+} KiB > {PLANT_GROWTH_LIMIT_KIB} KiB after warm-up\n")
            };
        }
        out += &format!("run.mcap: {} bytes, messages per topic:\n", self.mcap_bytes);
        for (topic, n) in &self.logged {
            out += &format!("  {topic}: {n}\n");
        }
        let incomplete = self.incomplete_topics();
        out += &if incomplete.is_empty() {
            format!(
                "log complete: one state, command and ground truth per step 0 … {}\n",
                self.steps
            )
        } else {
            format!("LOG INCOMPLETE: {incomplete:?} (expected {} each)\n", self.steps + 1)
        };
        out
    }
}

/// `VmRSS` of process `pid` (KiB), if it still runs.
fn resident_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Runs the soak with the `handsim` executable `exe`, files under `work`.
pub fn soak(exe: &Path, work: &Path, options: &SoakOptions) -> anyhow::Result<SoakReport> {
    anyhow::ensure!(options.steps >= 1, "--steps must be ≥ 1");
    std::fs::create_dir_all(work).with_context(|| format!("creating {}", work.display()))?;
    let scenario = crate::lockstep::lengthened_scenario(work, options.steps)?;
    let port = free_port()?.to_string();
    let session = format!("soak{}", std::process::id());
    let out: PathBuf = work.join("out");
    let bus = ["--port", &port, "--session", &session].map(String::from);
    let scenario = scenario.display().to_string();
    let mut args = vec!["plant".to_string(), scenario.clone()];
    args.extend(bus.clone());
    args.extend(["--quiet", "--record-every"].map(String::from));
    args.extend([
        options.record_every.to_string(),
        "--out".into(),
        out.display().to_string(),
    ]);
    if options.no_rrd {
        args.push("--no-rrd".into());
    }
    let mut plant = Process::start("plant", exe, &args, WaitStrategy::Block)?;
    let mut args = vec!["controller".to_string(), "--scenario".into(), scenario];
    args.extend(bus.clone());
    let controller = Process::start("controller", exe, &args, WaitStrategy::Block)?;
    let flood = if options.flood_per_s > 0 {
        let mut args = ["bench", "flood", "--per-s"].map(String::from).to_vec();
        args.push(options.flood_per_s.to_string());
        args.extend(bus);
        Some(Process::start("flood", exe, &args, WaitStrategy::Block)?)
    } else {
        None
    };
    let (plant_pid, controller_pid) = (plant.id(), controller.id());
    let started = Instant::now();
    let mut samples = Vec::new();
    let status = loop {
        if plant.try_status()?.is_some() {
            break plant.wait(None)?;
        }
        if let (Some(plant_kib), Some(controller_kib)) = (resident_kib(plant_pid), resident_kib(controller_pid)) {
            samples.push(MemorySample {
                wall_s: started.elapsed().as_secs_f64(),
                plant_kib,
                controller_kib,
            });
        }
        std::thread::sleep(options.sample_period);
    };
    drop((controller, flood));
    anyhow::ensure!(
        matches!(status.status.code(), Some(0 | 2)),
        "handsim plant failed: {}\n{}",
        status.status,
        status.stderr_block()
    );
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let lockstep = &summary["lockstep"];
    let mcap_path = out.join(handsim_run::output::MCAP_FILE);
    let (mcap_bytes, logged) = handsim_log::mcap_log::message_counts(&mcap_path)?;
    Ok(SoakReport {
        steps: summary["steps"].as_u64().unwrap_or(0),
        planned_steps: options.steps,
        wall_s: started.elapsed().as_secs_f64(),
        steps_per_s: lockstep["steps_per_s"].as_f64().unwrap_or(f64::NAN),
        deadline_misses: lockstep["deadline_misses"].as_u64().unwrap_or(0),
        rejected: lockstep["rejected"]
            .as_object()
            .map_or(0, |m| m.values().filter_map(|v| v.as_u64()).sum()),
        samples,
        flood_per_s: options.flood_per_s,
        logged,
        mcap_bytes,
    })
}
