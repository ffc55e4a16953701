//! Every scenario in `scenarios/` (planar and 3-D) runs in-process and meets its expectations —
//! the papers' reported behaviour (and the demos' checks) as a test. The scenarios run on two threads
//! (this machine has two cores) and every failure is reported, not just the first.
//!
//! An entry declared `outcome = "deviates"` (an idealised plant doing something physically
//! impossible) must fail its bounds (DEVIATES, reported with its `deviation` note); if it meets
//! them, the declaration is stale: FAIL, and the scenario fails.
//!
//! The reproduction report is rendered from these same runs (the paper scenarios are not run a
//! second time) and must equal the shipped `REPRODUCTION.md`; `HANDSIM_BLESS=1` rewrites it.

use std::path::{Path, PathBuf};

use handsim_run::batch::{run_files, FileRun};
use handsim_run::report::{Invocation, Report, REPORT_FILE};
use handsim_run::RunError;
use handsim_scenario::expect::Outcome;

fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

fn scenario_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(scenarios_dir())
        .expect("scenarios/ exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

/// One scenario's run ⇒ a line for the report and whether it passed.
fn check(run: &FileRun) -> (String, bool) {
    let name = run.path.file_stem().unwrap().to_string_lossy().to_string();
    match &run.outcome {
        Ok(result) => {
            let s = &result.summary;
            let count = |o: Outcome| s.expectations.iter().filter(|e| e.outcome == o).count();
            let (pass, deviates) = (count(Outcome::Pass), count(Outcome::Deviates));
            // FAIL: a bound not met, or a declared deviation whose bounds are met (stale).
            let details: String = s
                .expectations
                .iter()
                .filter_map(|e| match e.outcome {
                    Outcome::Pass => None,
                    Outcome::Fail => Some(format!("\n    FAIL {}", e.message)),
                    Outcome::Deviates => Some(format!(
                        "\n    DEVIATES {} {}: {}",
                        e.signal,
                        e.criterion,
                        e.deviation.as_deref().unwrap_or_default()
                    )),
                })
                .collect();
            let deviating = if deviates > 0 {
                format!(", {deviates} deviate as declared")
            } else {
                String::new()
            };
            let line = format!(
                "{name}: {pass}/{} expectations{deviating}, {} steps{details}",
                s.expectations.len(),
                s.steps,
            );
            // Every outcome as declared (PASS or DEVIATES), no run error, at least one check.
            let ok =
                s.passed && !s.expectations.is_empty() && s.expectations.iter().all(|e| e.outcome != Outcome::Fail);
            (line, ok)
        }
        Err(RunError::Scenario(e)) => (format!("{name}: INVALID {e}"), false),
        Err(e) => (format!("{name}: ERROR {e}"), false),
    }
}

#[test]
fn every_scenario_meets_its_expectations() {
    let files = scenario_files();
    assert!(!files.is_empty(), "no scenarios found");
    let runs = run_files(&files, 2, |_, _| {});
    let results: Vec<(String, bool)> = runs.iter().map(check).collect();
    for (line, _) in &results {
        eprintln!("{line}");
    }
    let failed: Vec<&String> = results.iter().filter(|(_, ok)| !ok).map(|(line, _)| line).collect();
    assert!(
        failed.is_empty(),
        "{} of {} scenarios failed:\n{}",
        failed.len(),
        files.len(),
        failed.iter().map(|l| l.as_str()).collect::<Vec<_>>().join("\n")
    );
    report_is_current(&runs);
}

/// The report of `runs` is the shipped `REPRODUCTION.md`, byte for byte (or, with
/// `HANDSIM_BLESS=1`, becomes it).
fn report_is_current(runs: &[FileRun]) {
    let path = scenarios_dir().join("..").join(REPORT_FILE);
    let expected = Report::of_runs(runs).render(&Invocation::new(&scenarios_dir(), Path::new(REPORT_FILE)));
    if std::env::var_os("HANDSIM_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&path, &expected).expect("REPRODUCTION.md is writable");
        eprintln!("HANDSIM_BLESS=1: wrote {}", path.display());
        return;
    }
    let shipped = std::fs::read_to_string(&path).unwrap_or_default();
    if shipped != expected {
        let line = shipped
            .lines()
            .zip(expected.lines())
            .position(|(a, b)| a != b)
            .unwrap_or_else(|| shipped.lines().count().min(expected.lines().count()));
        panic!(
            "{REPORT_FILE} is not the report of these runs (first difference at line {}:\n  shipped: {:?}\n  now:     {:?}).\n\
             Regenerate it from the repository root with `cargo run --release -p handsim -- report scenarios --out {REPORT_FILE}`, \
             or rerun this test with HANDSIM_BLESS=1 (`HANDSIM_BLESS=1 cargo test --workspace --test scenarios`), \
             and commit it.",
            line + 1,
            shipped.lines().nth(line).unwrap_or("(end of file)"),
            expected.lines().nth(line).unwrap_or("(end of file)"),
        );
    }
}
