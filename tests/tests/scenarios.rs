//! Every scenario in `scenarios/` (planar and 3-D) runs in-process and meets its expectations —
//! the papers' reported behaviour (and the demos' checks) as a test. The scenarios run on two threads
//! (this machine has two cores) and every failure is reported, not just the first.
//!
//! An entry declared `outcome = "deviates"` (an idealised plant doing something physically
//! impossible) must fail its bounds (DEVIATES, reported with its `deviation` note); if it meets
//! them, the declaration is stale: FAIL, and the scenario fails.

use std::path::{Path, PathBuf};

use handsim_run::batch::{run_files, FileRun};
use handsim_run::RunError;
use handsim_scenario::expect::Outcome;

fn scenario_files() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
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
}
