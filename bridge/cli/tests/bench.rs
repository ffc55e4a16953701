//! Smoke test of `handsim bench lockstep`: the table's fields, not its timings.
//! Per transport and wait strategy, one lockstep run without and one with the bus recorder,
//! then one line per transport and strategy with the recording's cost.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const HEADER: [&str; 18] = [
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
];

/// `handsim bench lockstep --steps 200 --pings 200 ARGS…`, which must succeed within 300 s ⇒ its stdout.
fn bench_lockstep(args: &[&str]) -> String {
    let mut child = Command::new(env!("CARGO_BIN_EXE_handsim"))
        .args(["bench", "lockstep", "--steps", "200", "--pings", "200"])
        .args(args)
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn handsim bench");
    let give_up = Instant::now() + Duration::from_secs(300);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > give_up {
            let _ = child.kill();
            let _ = child.wait();
            panic!("handsim bench lockstep {args:?} took more than 300 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(out.status.success(), "{:?}: {text}", out.status);
    text
}

/// The table's rows (fields split at white space, without the `|`) and the recording-cost
/// lines after them.
fn rows_and_rest(text: &str) -> (Vec<Vec<&str>>, Vec<&str>) {
    let mut lines = text.lines();
    let first = lines.next().unwrap();
    assert!(
        first.starts_with("state message: ") && first.contains(" bytes"),
        "{text}"
    );
    let header: Vec<&str> = lines.next().unwrap().split_whitespace().filter(|f| *f != "|").collect();
    assert_eq!(header, HEADER, "{text}");
    let lines: Vec<&str> = lines.collect();
    // The rows, then the lines that sum them up: recording costs, Python's ratio, breakdowns.
    let trailer = ["recording cost", "python / rust", "python pong", "breakdown ", "  "];
    let end = lines
        .iter()
        .position(|l| trailer.iter().any(|t| l.starts_with(t)))
        .unwrap_or(lines.len());
    let rows = lines[..end]
        .iter()
        .map(|l| l.split_whitespace().filter(|f| *f != "|").collect())
        .collect();
    let costs = lines[end..]
        .iter()
        .copied()
        .filter(|l| l.starts_with("recording cost"))
        .collect();
    (rows, costs)
}

/// `--breakdown --python`: a Python row beside each Rust one, its rate as a fraction of the
/// Rust controller's, and, for the plant and `handsim controller`, the mean of every stage
/// beside the raw round trip.
#[test]
fn bench_lockstep_breaks_a_step_down_and_runs_the_python_client() {
    let python = Command::new("python3")
        .args(["-c", "import handsim_client"])
        .status()
        .is_ok_and(|s| s.success());
    let mut args = vec![
        "--transport",
        "unix",
        "--wait",
        "block",
        "--recording",
        "off",
        "--breakdown",
    ];
    if python {
        args.push("--python");
    } else {
        // `.ci/run` installs it: there, its absence is a failure, not a skip.
        let why = "handsim_client is not installed (pip install ./clients/python): --python not run";
        assert!(std::env::var("CI").as_deref() != Ok("true"), "CI: {why}");
        eprintln!("SKIPPED: {why}");
    }
    let text = bench_lockstep(&args);
    let (rows, _) = rows_and_rest(&text);
    let controllers: Vec<&str> = rows.iter().map(|r| r[0]).collect();
    let expected: &[&str] = if python {
        &["handsim-controller", "python"]
    } else {
        &["handsim-controller"]
    };
    assert_eq!(controllers, expected, "{text}");
    for (row, name) in rows.iter().zip(expected) {
        assert_row(row, name, "unix", "block", "off", &text);
    }
    if python {
        let ratio = text
            .lines()
            .find_map(|l| l.strip_prefix("python / rust (unix, block, recording off): "))
            .unwrap_or_else(|| panic!("no python ratio: {text}"));
        // The median of its runs paired with the Rust controller's (one here).
        assert!(ratio.contains("(median of 1 runs; min "), "{text}");
        let ratio: f64 = ratio.split_whitespace().next().unwrap().parse().unwrap();
        assert!(ratio > 0.0 && ratio.is_finite(), "{text}");
        // The Python pong beside the Rust one, and the ratio its cost alone gives at the Rust
        // period.
        let pong = text
            .lines()
            .find_map(|l| l.strip_prefix("python pong / rust pong (unix, block): "))
            .unwrap_or_else(|| panic!("no python pong: {text}"));
        assert!(pong.contains("(median of 1 pairs; min "), "{text}");
        let alone: f64 = pong
            .split("that alone gives python / rust ")
            .nth(1)
            .and_then(|rest| rest.split_whitespace().next())
            .unwrap_or_else(|| panic!("no ratio of the binding alone: {text}"))
            .parse()
            .unwrap();
        assert!(alone > 0.0 && alone.is_finite(), "{text}");
    }
    let block = text
        .split("breakdown (handsim-controller, unix, block, recording off): mean µs per step\n")
        .nth(1)
        .unwrap_or_else(|| panic!("no breakdown: {text}"));
    let stages: Vec<(&str, f64)> = block
        .lines()
        .take_while(|l| l.starts_with("  "))
        .filter(|l| l.trim_start().starts_with("plant ") || l.trim_start().starts_with("controller "))
        .map(|l| {
            let (name, value) = l.trim().rsplit_once(' ').unwrap();
            let value = value.trim().parse().unwrap_or_else(|_| panic!("{l:?} in {text}"));
            (name.trim(), value)
        })
        .collect();
    let names: Vec<&str> = stages.iter().map(|(n, _)| *n).collect();
    for stage in [
        "plant await_command",
        "plant by_products",
        "plant decode",
        "plant encode_state",
        "plant inbox_handoff",
        "plant plant_step",
        "plant publish_state",
        "controller decode",
        "controller inbox_handoff",
        "controller law",
        "controller send_command",
    ] {
        assert!(names.contains(&stage), "{stage} missing: {text}");
    }
    assert!(stages.iter().all(|(_, us)| us.is_finite() && *us >= 0.0), "{text}");
    // A step waits for its command longer than the controller computes its answer.
    let us = |name: &str| stages.iter().find(|(n, _)| *n == name).unwrap().1;
    assert!(us("plant await_command") > us("controller law"), "{text}");
    // The serial work holds the plant step, and the ceiling it leaves is a ratio below 1.
    let figure = |name: &str| -> f64 {
        let line = block
            .lines()
            .find_map(|l| l.trim_start().strip_prefix(name))
            .unwrap_or_else(|| panic!("no {name}: {text}"));
        line.split_whitespace().next().unwrap().parse().unwrap()
    };
    assert!(
        figure("serial work the ping-pong lacks") >= us("plant plant_step"),
        "{text}"
    );
    let ceiling = figure("rate_ratio ceiling");
    assert!(ceiling > 0.0 && ceiling < 1.0, "{text}");
}

#[test]
fn bench_lockstep_prints_raw_and_lockstep_figures_for_each_transport_and_wait() {
    let text = bench_lockstep(&[]);
    let (rows, costs) = rows_and_rest(&text);
    let mut runs = Vec::new();
    for transport in ["tcp", "unix", "shm"] {
        for wait in ["block", "spin"] {
            runs.extend([(transport, wait, "off"), (transport, wait, "on")]);
        }
    }
    assert_eq!(rows.len(), runs.len(), "{text}");
    for (row, (transport, wait, record)) in rows.iter().zip(&runs) {
        assert_row(row, "handsim-controller", transport, wait, record, &text);
    }
    assert_eq!(costs.len(), runs.len() / 2, "{text}");
    for (line, (transport, wait, _)) in costs.iter().zip(runs.iter().step_by(2)) {
        assert!(
            line.starts_with(&format!("recording cost (handsim-controller, {transport}, {wait}): ")),
            "{text}"
        );
        assert!(line.contains("median of 1 runs"), "{text}");
    }
}

#[test]
fn bench_lockstep_repeats_alternate_and_the_cost_is_a_median_of_pairs() {
    let text = bench_lockstep(&["--transport", "shm", "--wait", "block", "--repeat", "3"]);
    let (rows, costs) = rows_and_rest(&text);
    assert_eq!(rows.len(), 2, "{text}");
    assert_row(&rows[0], "handsim-controller", "shm", "block", "off", &text);
    assert_row(&rows[1], "handsim-controller", "shm", "block", "on", &text);
    assert_eq!(costs.len(), 1, "{text}");
    let cost = costs[0];
    assert!(cost.contains("median of 3 runs; min "), "{text}");
    // The median lies between the min and the max it prints.
    let percent = |after: &str| -> f64 {
        let rest = &cost[cost.find(after).unwrap() + after.len()..];
        rest[..rest.find(" %").unwrap()].trim().parse().unwrap()
    };
    let (median, min, max) = (percent("): "), percent("min "), percent("max "));
    assert!(min <= median && median <= max, "{text}");
}

/// A lockstep row of the table: its controller, transport, wait and recording, finite
/// non-negative figures, 200 steps and no rejection.
fn assert_row(row: &[&str], controller: &str, transport: &str, wait: &str, record: &str, text: &str) {
    // (The last column, the Zenoh runtime, may hold spaces.)
    assert!(row.len() >= HEADER.len(), "{text}");
    assert_eq!(
        (row[0], row[1], row[2], row[3]),
        (controller, transport, wait, record),
        "{text}"
    );
    for value in &row[4..17] {
        let v: f64 = value.parse().unwrap_or_else(|_| panic!("{value:?} in {text}"));
        assert!(v.is_finite() && v >= 0.0, "{v} in {text}");
    }
    assert_eq!(row[9], "200", "steps: {text}");
    assert_eq!(row[16], "0", "rejected: {text}");
}

#[test]
fn bench_lockstep_runs_an_external_client_beside_the_rust_controller() {
    // The client is `handsim controller` again, through the placeholders a C, Octave or Python
    // client's command line gets.
    let client = format!(
        "again={} controller --scenario {{scenario}} --port {{port}} --transport {{transport}} --session {{session}} --credentials {{credentials}}",
        env!("CARGO_BIN_EXE_handsim")
    );
    let text = bench_lockstep(&[
        "--wait",
        "block",
        "--transport",
        "tcp,unix",
        "--recording",
        "off",
        "--client",
        &client,
    ]);
    let (rows, _) = rows_and_rest(&text);
    assert_eq!(rows.len(), 4, "{text}");
    assert_row(&rows[0], "handsim-controller", "tcp", "block", "off", &text);
    assert_row(&rows[1], "again", "tcp", "block", "off", &text);
    assert_row(&rows[2], "handsim-controller", "unix", "block", "off", &text);
    assert_row(&rows[3], "again", "unix", "block", "off", &text);
    // A malformed --client is a usage error naming it.
    let bad = Command::new(env!("CARGO_BIN_EXE_handsim"))
        .args(["bench", "lockstep", "--client", "no-command"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("is not NAME=COMMAND"));
}

/// `handsim bench sessions`: per N, a row through the router and one peer to peer, the
/// aggregate rate the sum of the sessions' (so at least the fastest one's).
#[test]
fn bench_sessions_prints_a_row_per_topology_and_count() {
    let out = Command::new(env!("CARGO_BIN_EXE_handsim"))
        .args(["bench", "sessions", "--n", "1,2", "--steps", "200"])
        .output()
        .expect("run handsim bench sessions");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split_whitespace().collect();
    assert_eq!(
        header,
        [
            "topology",
            "pairs",
            "aggregate_steps_s",
            "min_session_steps_s",
            "max_session_steps_s",
            "median_p99_rt_us",
            "max_p99_rt_us"
        ],
        "{text}"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split_whitespace().collect()).collect();
    let expected = [("router", "1"), ("peer", "1"), ("router", "2"), ("peer", "2")];
    assert_eq!(rows.len(), expected.len(), "{text}");
    for (row, (topology, pairs)) in rows.iter().zip(expected) {
        assert_eq!((row[0], row[1]), (topology, pairs), "{text}");
        let v: Vec<f64> = row[2..].iter().map(|x| x.parse().unwrap()).collect();
        assert!(v.iter().all(|x| x.is_finite() && *x > 0.0), "{text}");
        let (aggregate, min, max) = (v[0], v[1], v[2]);
        assert!(min <= max && aggregate >= max, "{text}");
    }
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
