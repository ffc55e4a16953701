//! `handsim sim`: plant and controller in this process.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use handsim_run::{run_any, Progress, RunError, RunOptions};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::{load, out_dir, print_result};
use crate::exit::Exit;

/// Run a scenario with plant and controller in this process and check its expectations.
///
/// Writes DIR/trajectory.csv (one row per recorded step, header row) and DIR/summary.json,
/// and prints a summary table. Exit status: 0 all expectations passed, 2 an expectation
/// failed, 1 the scenario is invalid or the run stopped on an error (outputs up to the
/// error are still written). A progress bar is drawn on stderr for runs that last more than
/// about a second, when stderr is a terminal.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario file (TOML), e.g. scenarios/demo-finger-swing.toml.
    pub scenario: PathBuf,
    /// Output directory [default: out/NAME, with NAME the scenario's name].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Write every N-th step to trajectory.csv (and always the last); expectations and the
    /// summary still see every step.
    #[arg(long, allow_negative_numbers = true, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub record_every: u64,
    /// No progress bar and no summary table: print only the verdict line and errors.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let scenario = match load(&args.scenario) {
        Ok(s) => s,
        Err(exit) => return Ok(exit),
    };
    let out_dir = out_dir(args.out, &scenario);
    let options = RunOptions {
        out_dir: Some(out_dir.clone()),
        record_every: args.record_every,
    };

    // A progress bar only for runs that last more than about a second, on a terminal.
    let bar = ProgressBar::with_draw_target(Some(scenario.timing().steps), ProgressDrawTarget::hidden());
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps, t = {msg} s, eta {eta}")
            .context("progress bar template")?,
    );
    let show_bar = !args.quiet && std::io::stderr().is_terminal();
    let started = Instant::now();
    let mut shown = false;
    // Updated every 64 steps while hidden too (cheap), so the bar is current when it appears.
    let period_s = scenario.timing().control_period_s();
    let progress = |p: &Progress| {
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
    let outcome = run_any(&scenario, &options, progress);
    bar.finish_and_clear();
    match outcome {
        Ok(result) => {
            print_result(scenario.name(), &result, &out_dir, args.quiet);
            Ok(Exit::passed(result.passed()))
        }
        Err(RunError::Stopped {
            step,
            time_s,
            failure,
            result,
        }) => {
            print_result(scenario.name(), &result, &out_dir, args.quiet);
            eprintln!(
                "error: {}: the run stopped at step {step} (t = {time_s} s): {failure}",
                args.scenario.display()
            );
            Ok(Exit::Error)
        }
        Err(e) => Err(anyhow::Error::new(e).context(format!("running {}", args.scenario.display()))),
    }
}
