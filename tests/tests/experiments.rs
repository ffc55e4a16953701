//! The experiments of `scenarios/experiments/` (variants of the paper scenarios that look for
//! the cause of a non-reproduction; `scenarios/experiments/README.md` holds their results).
//! They are not part of the scenario suite (`scenarios.rs` reads only the top level): here
//! every file must load and validate, so that none rots, and
//! `cargo test --workspace --test experiments -- --ignored --nocapture` runs them (a subset:
//! `HANDSIM_EXPERIMENTS=fig13`) and prints every expectation's measured value and outcome.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use handsim_run::RunOptions;
use handsim_scenario::AnyScenario;

fn experiment_files() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/experiments");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("scenarios/experiments/ exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_experiment_loads_and_validates() {
    let files = experiment_files();
    assert!(!files.is_empty(), "no experiments found");
    let invalid: Vec<String> = files
        .iter()
        .filter_map(|p| AnyScenario::load(p).err().map(|e| format!("{}: {e}", p.display())))
        .collect();
    assert!(invalid.is_empty(), "invalid experiments:\n{}", invalid.join("\n"));
}

/// Runs one experiment ⇒ its report: every expectation's outcome and message.
fn report(path: &Path) -> String {
    let name = path.file_stem().unwrap().to_string_lossy().to_string();
    let scenario = match AnyScenario::load(path) {
        Ok(s) => s,
        Err(e) => return format!("{name}: INVALID {e}"),
    };
    let options = RunOptions {
        out_dir: None,
        record_every: 1,
    };
    let start = std::time::Instant::now();
    match handsim_run::run_any(&scenario, &options, |_| {}) {
        Ok(result) => {
            let s = &result.summary;
            let lines: String = s
                .expectations
                .iter()
                .map(|e| {
                    let held = if e.bounds_met { "HOLDS" } else { "FAILS" };
                    let what = e.note.as_deref().unwrap_or(&e.signal);
                    format!("\n    {held} {what}: {}", e.message)
                })
                .collect();
            format!(
                "{name}: {} steps in {:.1} s{}{lines}",
                s.steps,
                start.elapsed().as_secs_f64(),
                s.error.as_ref().map(|e| format!(", stopped: {e}")).unwrap_or_default()
            )
        }
        Err(e) => format!("{name}: ERROR {e}"),
    }
}

#[test]
#[ignore = "minutes of simulation: run on purpose (see the module doc)"]
fn run_the_experiments() {
    let filter = std::env::var("HANDSIM_EXPERIMENTS").unwrap_or_default();
    let files: Vec<PathBuf> = experiment_files()
        .into_iter()
        .filter(|p| p.to_string_lossy().contains(&filter))
        .collect();
    let queue = Mutex::new(files);
    let reports = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| loop {
                let Some(path) = queue.lock().unwrap().pop() else { break };
                let line = report(&path);
                eprintln!("{line}");
                reports.lock().unwrap().push(line);
            });
        }
    });
    let mut reports = reports.into_inner().unwrap();
    reports.sort();
    println!("{}", reports.join("\n"));
}
