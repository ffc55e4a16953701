//! `handsim bench soak`: a long co-simulated run that watches memory and checks the log.
//!
//! The built-in demo grasp (the scenario of `handsim bench lockstep`) lengthened to `steps`,
//! run as `handsim plant` (recording run.mcap and run.rrd; the recorder lives in the plant
//! process) + `handsim controller` processes on a free loopback port. Every `sample_period`
//! the resident set size of both processes is read from `/proc/<pid>/status`. At the end:
//! the plant's summary (steps, deadline misses, rejected commands) and the MCAP log's
//! statistics (messages per channel, from its summary section).
//!
//! Memory growth is measured from the sample at a tenth of the run (after start-up: Zenoh's
//! buffers, allocator arenas, the viewer's first batches) to the largest sample after it.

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
}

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
    /// MCAP messages per topic, from the log's statistics.
    pub logged: BTreeMap<String, u64>,
    pub mcap_bytes: u64,
}

impl SoakReport {
    /// Largest growth (KiB) after the warm-up sample: (plant, controller).
    pub fn growth_kib(&self) -> (i64, i64) {
        let warm = self.samples.len() / 10;
        let Some(base) = self.samples.get(warm) else {
            return (0, 0);
        };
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

    /// Topics whose message count is not one per state (steps + 1).
    pub fn incomplete_topics(&self) -> Vec<(String, u64)> {
        self.logged
            .iter()
            .filter(|(topic, _)| {
                ["/state", "/command", "/ground_truth"]
                    .iter()
                    .any(|s| topic.ends_with(s))
            })
            .filter(|(_, &n)| n != self.steps + 1)
            .map(|(t, &n)| (t.clone(), n))
            .collect()
    }

    pub fn text(&self) -> String {
        let (plant, controller) = self.growth_kib();
        let first = self.samples.first();
        let last = self.samples.last();
        let mut out = format!(
            "steps {} of {} in {:.1} s ({:.0} steps/s); deadline misses {}; rejected commands {}\n",
            self.steps, self.planned_steps, self.wall_s, self.steps_per_s, self.deadline_misses, self.rejected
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
    let mut plant = Process::start("plant", exe, &args, WaitStrategy::Block)?;
    let mut args = vec!["controller".to_string(), "--scenario".into(), scenario];
    args.extend(bus);
    let controller = Process::start("controller", exe, &args, WaitStrategy::Block)?;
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
    drop(controller);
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
        logged,
        mcap_bytes,
    })
}
