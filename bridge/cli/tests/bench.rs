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
        assert_row(row, "handsim-controller", wait, record, &text);
    }
    assert_eq!(costs.len(), 2, "{text}");
    for (line, wait) in costs.iter().zip(["block", "spin"]) {
        assert!(
            line.starts_with(&format!("recording cost (handsim-controller, {wait}): ")),
            "{text}"
        );
    }
}

/// A lockstep row of the table: its controller, wait and recording, finite non-negative
/// figures, 200 steps and no rejection.
fn assert_row(row: &[&str], controller: &str, wait: &str, record: &str, text: &str) {
    assert_eq!((row[0], row[1], row[2]), (controller, wait, record), "{text}");
    for value in &row[3..16] {
        let v: f64 = value.parse().unwrap_or_else(|_| panic!("{value:?} in {text}"));
        assert!(v.is_finite() && v >= 0.0, "{v} in {text}");
    }
    assert_eq!(row[8], "200", "steps: {text}");
    assert_eq!(row[15], "0", "rejected: {text}");
}

#[test]
fn bench_lockstep_runs_an_external_client_beside_the_rust_controller() {
    // The client is `handsim controller` again, through the placeholders a C, Octave or Python
    // client's command line gets.
    let client = format!(
        "again={} controller --scenario {{scenario}} --port {{port}} --session {{session}} --credentials {{credentials}}",
        env!("CARGO_BIN_EXE_handsim")
    );
    let out = Command::new(env!("CARGO_BIN_EXE_handsim"))
        .args([
            "bench", "lockstep", "--steps", "200", "--pings", "200", "--wait", "block",
        ])
        .args(["--recording", "off", "--client", &client])
        .output()
        .expect("run handsim bench");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(2)
        .map(|l| l.split_whitespace().filter(|f| *f != "|").collect())
        .collect();
    assert_eq!(rows.len(), 2, "{text}");
    assert_row(&rows[0], "handsim-controller", "block", "off", &text);
    assert_row(&rows[1], "again", "block", "off", &text);
    // A malformed --client is a usage error naming it.
    let bad = Command::new(env!("CARGO_BIN_EXE_handsim"))
        .args(["bench", "lockstep", "--client", "no-command"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("is not NAME=COMMAND"));
}

/// `handsim bench soak ARGS --keep DIR`, which must succeed ⇒ its report.
fn soak(args: &[&str], dir: &std::path::Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_handsim"))
        .args(["bench", "soak"])
        .args(args)
        .arg("--keep")
        .arg(dir)
        .output()
        .expect("run handsim bench soak");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{:?}: {text}{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// Smoke test of `handsim bench soak` on a short run: memory is sampled, and the log's
/// statistics count one state, command and ground truth per step.
#[test]
fn bench_soak_samples_memory_and_checks_the_log() {
    let dir = std::env::temp_dir().join(format!("handsim-soak-test-{}", std::process::id()));
    let text = soak(&["--steps", "3000", "--sample-s", "0.05", "--record-every", "10"], &dir);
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

/// `handsim bench soak` under a flood of bad commands from a third process: every one is
/// rejected and counted, the plant's resident memory stays flat (the summary keeps counts and
/// a few examples, not one entry per rejection), the log keeps only the size and first bytes
/// of each megabyte of garbage, and the run loses no step. Without run.rrd, whose footer
/// manifest grows with wall time by design (bounded: runs over 200 000 steps write none), a
/// growth that a run this short would count.
#[test]
fn bench_soak_under_a_command_flood_keeps_the_plant_memory_flat() {
    let dir = std::env::temp_dir().join(format!("handsim-soak-flood-test-{}", std::process::id()));
    let text = soak(
        &[
            "--steps",
            "20000",
            "--sample-s",
            "0.1",
            "--record-every",
            "100",
            "--flood-per-s",
            "2000",
            "--no-rrd",
        ],
        &dir,
    );
    assert!(text.contains("plant memory flat"), "{text}");
    assert!(
        text.contains("log complete: one state, command and ground truth per step 0 … 20000"),
        "{text}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/summary.json")).unwrap()).unwrap();
    let rejected: u64 = summary["lockstep"]["rejected"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert!(rejected > 5_000, "the flood reached the plant: {rejected} rejected");
    let counts = &summary["lockstep"]["bus_event_counts"];
    assert_eq!(
        counts["by_kind"]["command_rejected.undecodable"],
        summary["lockstep"]["rejected"]["undecodable"]
    );
    assert!(
        summary["lockstep"]["bus_events"].as_array().unwrap().len() < 1000,
        "{counts}"
    );
    // The megabytes of garbage (one flood message in a hundred, hundreds of them) are in the
    // log as records of their size, not as themselves.
    let oversize = text
        .lines()
        .find(|l| l.trim_start().starts_with("handsim/") && l.contains("/command/oversize:"))
        .unwrap_or_else(|| panic!("no oversize records: {text}"));
    let records: u64 = oversize.rsplit(' ').next().unwrap().parse().unwrap();
    assert!(records >= 30, "{oversize}");
    let mcap = std::fs::metadata(dir.join("out/run.mcap")).unwrap().len();
    // The run's own messages and the flood's small ones take ≈ 22 MB; whole, the garbage
    // alone would take `records` MB.
    assert!(
        mcap < (records << 20) / 2,
        "run.mcap is {mcap} bytes for {records} megabytes of garbage"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
