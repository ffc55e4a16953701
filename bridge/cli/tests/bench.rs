//! Smoke test of `handsim bench lockstep`: the table's fields, not its timings.
//! Per wait strategy, one lockstep run without and one with the bus recorder, then one line
//! per strategy with the recording's cost.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn bench_lockstep_prints_raw_and_lockstep_figures_for_block_and_spin() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_handsim"))
        .args(["bench", "lockstep", "--steps", "200", "--pings", "200"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn handsim bench");
    let give_up = Instant::now() + Duration::from_secs(180);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > give_up {
            let _ = child.kill();
            let _ = child.wait();
            panic!("handsim bench lockstep took more than 180 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{:?}", out.status);
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    let first = lines.next().unwrap();
    assert!(
        first.starts_with("state message: ") && first.contains(" bytes"),
        "{text}"
    );
    let header: Vec<&str> = lines.next().unwrap().split_whitespace().filter(|f| *f != "|").collect();
    let expected = [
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
    ];
    assert_eq!(header, expected, "{text}");
    let lines: Vec<&str> = lines.collect();
    let (rows, costs) = lines.split_at(4.min(lines.len()));
    let rows: Vec<Vec<&str>> = rows
        .iter()
        .map(|l| l.split_whitespace().filter(|f| *f != "|").collect())
        .collect();
    assert_eq!(rows.len(), 4, "{text}");
    let runs = [("block", "off"), ("block", "on"), ("spin", "off"), ("spin", "on")];
    for (row, (wait, record)) in rows.iter().zip(runs) {
        assert_eq!((row[0], row[1]), (wait, record), "{text}");
        for (name, value) in expected[2..15].iter().zip(&row[2..15]) {
            let v: f64 = value.parse().unwrap_or_else(|_| panic!("{name} = {value:?} in {text}"));
            assert!(v.is_finite() && v >= 0.0, "{name} = {v}");
        }
        assert_eq!(row[7], "200", "steps: {text}");
        assert_eq!(row[14], "0", "rejected: {text}");
    }
    assert_eq!(costs.len(), 2, "{text}");
    for (line, wait) in costs.iter().zip(["block", "spin"]) {
        assert!(line.starts_with(&format!("recording cost ({wait}): ")), "{text}");
    }
}

/// Smoke test of `handsim bench soak` on a short run: memory is sampled, and the log's
/// statistics count one state, command and ground truth per step.
#[test]
fn bench_soak_samples_memory_and_checks_the_log() {
    let dir = std::env::temp_dir().join(format!("handsim-soak-test-{}", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_handsim"))
        .args([
            "bench",
            "soak",
            "--steps",
            "3000",
            "--sample-s",
            "0.05",
            "--record-every",
            "10",
            "--keep",
        ])
        .arg(&dir)
        .output()
        .expect("run handsim bench soak");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{:?}: {text}{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.starts_with("steps 3000 of 3000"), "{text}");
    assert!(text.contains("deadline misses 0"), "{text}");
    assert!(text.contains("resident memory (KiB): plant "), "{text}");
    assert!(
        text.contains("log complete: one state, command and ground truth per step 0 … 3000"),
        "{text}"
    );
    let state_line = text
        .lines()
        .find(|l| l.trim_start().starts_with("handsim/") && l.contains("/state:"))
        .unwrap();
    assert!(state_line.ends_with(": 3001"), "{state_line}");
    // --record-every 10: rows 0, 10, …, 3000 and the header.
    let rows = std::fs::read_to_string(dir.join("out/trajectory.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(rows, 302);
    let _ = std::fs::remove_dir_all(&dir);
}
