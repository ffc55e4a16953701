//! One module per subcommand: its options (`Args`) and what it does (`run`).

use std::path::{Path, PathBuf};

use handsim_run::RunResult;
use handsim_scenario::AnyScenario;

use crate::exit::Exit;

pub mod bench;
pub mod conformance;
pub mod controller;
pub mod export;
pub mod list;
pub mod plant;
pub mod plot;
pub mod protocol;
pub mod record;
pub mod replay;
pub mod report;
pub mod router;
pub mod run;
pub mod schema;
pub mod sim;
pub mod swap;
pub mod view;

/// The scenario at `path`, or its error (and the offending line) printed and [`Exit::Error`].
pub fn load(path: &Path) -> Result<AnyScenario, Exit> {
    AnyScenario::load(path).map_err(|e| {
        eprintln!("error: {e}");
        if let Some(snippet) = e.snippet() {
            eprintln!("{snippet}");
        }
        Exit::Error
    })
}

/// `--out DIR`, or `out/NAME`.
pub fn out_dir(out: Option<PathBuf>, scenario: &AnyScenario) -> PathBuf {
    out.unwrap_or_else(|| Path::new("out").join(scenario.name()))
}

/// The verdict line (`quiet`), or the summary table and where the outputs are.
pub fn print_result(name: &str, result: &RunResult, out_dir: &Path, quiet: bool) {
    if quiet {
        let verdict = if result.passed() { "PASSED" } else { "FAILED" };
        // Declared deviations (`outcome = "deviates"`) count as passed: say how many there are.
        let deviates = result.summary.expectation_counts.deviates;
        if deviates > 0 {
            println!("{name}: {verdict} ({deviates} deviate as declared)");
        } else {
            println!("{name}: {verdict}");
        }
    } else {
        print!("{}", result.summary.table());
        println!("outputs: {}", out_dir.display());
    }
}
