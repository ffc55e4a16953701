//! `handsim`: run scenarios of the handsim plant and controllers.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::{Parser, Subcommand};
use handsim_bridge::{run_in_process, RunError, RunOptions, RunResult, Scenario};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Co-simulation server for dexterous robot hands: runs scenario files (TOML) of planar
/// fingers, grasped objects and control laws, and checks their expectations.
///
/// Exit status: 0 success (all expectations passed), 2 an expectation failed, 1 any error.
#[derive(Parser, Debug)]
#[command(name = "handsim", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a scenario with plant and controller in this process and check its expectations.
    ///
    /// Writes DIR/trajectory.csv (one row per recorded step, header row) and DIR/summary.json,
    /// and prints a summary table. Exit status: 0 all expectations passed, 2 an expectation
    /// failed, 1 the scenario is invalid or the run stopped on an error (outputs up to the
    /// error are still written). A progress bar is drawn on stderr for runs that last more than
    /// about a second, when stderr is a terminal.
    Sim {
        /// Scenario file (TOML), e.g. scenarios/demo-finger-swing.toml.
        scenario: PathBuf,
        /// Output directory [default: out/NAME, with NAME the scenario's name].
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Write every N-th step to trajectory.csv (and always the last); expectations and the
        /// summary still see every step.
        #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
        record_every: u64,
        /// No progress bar and no summary table: print only the verdict line and errors.
        #[arg(long, short)]
        quiet: bool,
    },
    /// List the scenarios in a directory with their one-line descriptions.
    ///
    /// Every *.toml file is loaded and validated; a file with an error is listed with it.
    /// Exit status: 0 when all are valid, 1 otherwise.
    List {
        /// Directory of scenario files.
        #[arg(default_value = "scenarios")]
        dir: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Sim {
            scenario,
            out,
            record_every,
            quiet,
        } => sim(&scenario, out, record_every, quiet),
        Command::List { dir } => list(&dir),
    };
    match outcome {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn sim(path: &Path, out: Option<PathBuf>, record_every: u64, quiet: bool) -> anyhow::Result<ExitCode> {
    let scenario = match Scenario::load(path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            if let Some(snippet) = e.snippet() {
                eprintln!("{snippet}");
            }
            return Ok(ExitCode::from(1));
        }
    };
    let out_dir = out.unwrap_or_else(|| Path::new("out").join(&scenario.name));
    let options = RunOptions {
        out_dir: Some(out_dir.clone()),
        record_every,
    };

    // A progress bar only for runs that last more than about a second, on a terminal.
    let bar = ProgressBar::with_draw_target(Some(scenario.timing.steps), ProgressDrawTarget::hidden());
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps, t = {msg} s, eta {eta}")
            .context("progress bar template")?,
    );
    let show_bar = !quiet && std::io::stderr().is_terminal();
    let started = Instant::now();
    let mut shown = false;
    // Updated every 64 steps while hidden too (cheap), so the bar is current when it appears.
    let period_s = scenario.timing.control_period_s();
    let progress = |p: &handsim_bridge::Progress| {
        if !show_bar || (!p.step.is_multiple_of(64) && p.step != p.steps) {
            return;
        }
        bar.set_message(format!("{:.3}", p.step as f64 * period_s));
        bar.set_position(p.step);
        if !shown && started.elapsed() > Duration::from_secs(1) {
            bar.set_draw_target(ProgressDrawTarget::stderr());
            shown = true;
        }
    };
    let outcome = run_in_process(&scenario, &options, progress);
    bar.finish_and_clear();

    let print = |result: &RunResult| {
        if quiet {
            let verdict = if result.passed() { "PASSED" } else { "FAILED" };
            println!("{}: {verdict}", scenario.name);
        } else {
            print!("{}", result.summary.table());
            println!("outputs: {}", out_dir.display());
        }
    };
    match outcome {
        Ok(result) => {
            print(&result);
            Ok(ExitCode::from(if result.passed() { 0 } else { 2 }))
        }
        Err(RunError::Stopped {
            step,
            time_s,
            failure,
            result,
        }) => {
            print(&result);
            eprintln!(
                "error: {}: the run stopped at step {step} (t = {time_s} s): {failure}",
                path.display()
            );
            Ok(ExitCode::from(1))
        }
        Err(e) => Err(anyhow::Error::new(e).context(format!("running {}", path.display()))),
    }
}

fn list(dir: &Path) -> anyhow::Result<ExitCode> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading the scenario directory {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml") && p.is_file())
        .collect();
    files.sort();
    let loaded: Vec<(String, Result<Scenario, String>)> = files
        .iter()
        .map(|p| {
            let stem = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            (stem, Scenario::load(p).map_err(|e| e.to_string()))
        })
        .collect();
    let width = loaded
        .iter()
        .map(|(stem, r)| r.as_ref().map_or(stem.len(), |s| s.name.len()))
        .max()
        .unwrap_or(0);
    let mut invalid = 0;
    for (stem, r) in &loaded {
        match r {
            Ok(s) => println!("{:<width$}  {}", s.name, s.description),
            Err(e) => {
                invalid += 1;
                println!("{stem:<width$}  INVALID: {e}");
            }
        }
    }
    if loaded.is_empty() {
        println!("no scenario files (*.toml) in {}", dir.display());
    }
    if invalid > 0 {
        eprintln!("{invalid} of {} scenarios are invalid", loaded.len());
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::from(0))
}
