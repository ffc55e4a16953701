//! `handsim report`: every paper scenario of a directory run in process, and the reproduction
//! report of the papers' claims written as Markdown.

use std::num::NonZeroUsize;
use std::path::PathBuf;

use anyhow::Context;
use handsim_run::batch::{run_files, FileRun};
use handsim_run::report::{paper_scenarios, Invocation, Report, REPORT_FILE};
use handsim_run::RunError;

use crate::exit::Exit;

/// Run every paper scenario and write the reproduction report: each claim of the papers that
/// the scenarios encode, REPRODUCED or DEVIATES, with what handsim measured.
///
/// Runs each paper*.toml file of SCENARIO_DIR (not its subfolders) in process, as `handsim sim`
/// does but writing no outputs, and writes one Markdown table per paper: the claim's source
/// (figure, section), the claim quoted, the scenario, the outcome, the check as encoded beside
/// the measured value, and the deviation's explanation; counts per paper and per scenario
/// (guards only counted). The file holds no times: the same scenarios give
/// the same bytes. Progress goes to stderr, one line per finished scenario. Exit status: 0
/// every expectation as declared, 2 one is not (the report is still written, the claim marked
/// FAIL), 1 a scenario did not load or its run stopped on an error (written too, naming it).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Directory of scenario files.
    #[arg(default_value = "scenarios")]
    pub dir: PathBuf,
    /// The report to write (Markdown).
    #[arg(long, value_name = "FILE", default_value = REPORT_FILE)]
    pub out: PathBuf,
    /// Scenarios run at once [default: the number of CPUs].
    #[arg(long, short, value_name = "N")]
    pub jobs: Option<NonZeroUsize>,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let files = paper_scenarios(&args.dir)?;
    if files.is_empty() {
        anyhow::bail!("no paper scenarios (paper*.toml) in {}", args.dir.display());
    }
    let jobs = args
        .jobs
        .or_else(|| std::thread::available_parallelism().ok())
        .map_or(1, NonZeroUsize::get);
    eprintln!(
        "running {} paper scenarios of {} on {jobs} thread(s)",
        files.len(),
        args.dir.display()
    );
    let width = files.len().to_string().len();
    let runs = run_files(&files, jobs, |run, ended| {
        eprintln!("[{ended:>width$}/{}] {}", files.len(), progress_line(run));
    });
    let report = Report::of_runs(&runs);
    std::fs::write(&args.out, report.render(&Invocation::new(&args.dir, &args.out)))
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("wrote {}", args.out.display());
    for (paper, counts) in report.counts() {
        println!("  {paper}: {}", counts.line());
    }
    let errors = runs.iter().filter(|r| r.outcome.is_err()).count();
    let failed = runs.iter().filter(|r| r.result().is_some_and(|r| !r.passed())).count();
    if errors > 0 {
        eprintln!(
            "error: {errors} of {} scenarios did not load or stopped on an error",
            runs.len()
        );
        return Ok(Exit::Error);
    }
    if failed > 0 {
        eprintln!(
            "{failed} of {} scenarios have an expectation not as declared (FAIL)",
            runs.len()
        );
    }
    Ok(Exit::passed(failed == 0))
}

/// `NAME: PASSED, 12/12 expectations passed (…) (3.2 s)`, or the scenario's error.
fn progress_line(run: &FileRun) -> String {
    let file = run.path.display();
    match &run.outcome {
        Ok(result) => {
            let s = &result.summary;
            let verdict = if s.passed { "PASSED" } else { "FAILED" };
            format!(
                "{}: {verdict}, {} ({:.1} s)",
                s.scenario,
                s.expectation_counts.line(),
                s.wall_time_s
            )
        }
        Err(RunError::Scenario(e)) => format!("{file}: INVALID {e}"),
        Err(e) => format!("{file}: ERROR {e}"),
    }
}
