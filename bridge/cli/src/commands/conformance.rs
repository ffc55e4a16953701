//! `handsim conformance`: runs a controller implementation against plants that exercise the
//! protocol, one verdict per rule of PROTOCOL.md.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;

use crate::args::wait_seconds;
use crate::conformance::{self, Outcome};
use crate::exit::Exit;
use crate::spawn::ControllerCommand;

/// Check a controller implementation against PROTOCOL.md by running it.
///
/// COMMAND (after `--`) is the controller under test: a program implementing the scenario's
/// [controller] law under the id `controller`, with {endpoint}, {port}, {session},
/// {credentials} and {scenario} in its arguments replaced for each run (as `bench lockstep
/// --client`). The check launches it itself, against plants of its own on free loopback ports:
/// every [sensors] configuration the law runs with, a [[schedule]] swap to `handsim controller`
/// and back, the controller killed and restarted, a second process under the same id, the
/// plant killed mid-run. It prints one line per rule, `PASS|FAIL|SKIP RULE (PROTOCOL.md §…):
/// what it saw`, then a count. Exit status 0 when no rule fails, 2 when one does, 1 on an
/// error of the check itself.
///
/// Examples: `handsim conformance -- clients/c/joint_pd {endpoint} {session} controller
/// {credentials} 5.0 0.02`; `handsim conformance --scenario
/// scenarios/paper000-fig08-09-orientation.toml -- python3
/// clients/python/examples/paper000_orientation.py {scenario} --endpoint {endpoint} --session
/// {session} --credentials {credentials}`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The scenario whose [controller] law COMMAND implements (each run is a variant of it,
    /// cut to --steps) [default: the built-in demo grasp, scenarios/demo-disc-grasp-hold.toml:
    /// a joint PD with kp 5.0, kd 0.02].
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// States per run, 0 … N (fewer if the scenario is shorter).
    #[arg(long, allow_negative_numbers = true, value_name = "N", default_value_t = 200, value_parser = clap::value_parser!(u64).range(10..=handsim_scenario::timing::MAX_STEPS))]
    pub steps: u64,
    /// How long the controller has to answer each state (the plants' --deadline-ms).
    #[arg(long, allow_negative_numbers = true, value_name = "MS", default_value_t = 5000, value_parser = clap::value_parser!(u64).range(1..))]
    pub deadline_ms: u64,
    /// How long each process of COMMAND has to join its plant (seconds).
    #[arg(long, allow_negative_numbers = true, value_name = "S", default_value_t = 30.0, value_parser = wait_seconds)]
    pub start_timeout_s: f64,
    /// Also compare every run's trajectory.csv with the in-process run of the same scenario
    /// (`handsim sim`), byte for byte: COMMAND must compute the law in the Rust law's order of
    /// operations. Judges the reset on takeover.
    #[arg(long)]
    pub law_reference: bool,
    /// Keep the runs' files in DIR (the scenario variants, each plant's outputs, each
    /// process's stdout and stderr) [default: a temporary directory, removed].
    #[arg(long, value_name = "DIR")]
    pub keep: Option<PathBuf>,
    /// The controller under test and its arguments.
    #[arg(last = true, required = true, value_name = "COMMAND")]
    pub command: Vec<String>,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let work = args
        .keep
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(format!("handsim-conformance-{}", std::process::id())));
    let scenario = match args.scenario {
        Some(path) => path,
        None => {
            std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
            let path = work.join("demo-disc-grasp-hold.toml");
            std::fs::write(&path, crate::lockstep::SCENARIO)?;
            path
        }
    };
    let options = conformance::Options {
        exe: std::env::current_exe().context("locating the handsim executable")?,
        scenario,
        command: ControllerCommand { argv: args.command },
        steps: args.steps,
        deadline: Duration::from_millis(args.deadline_ms),
        start_timeout: Duration::from_secs_f64(args.start_timeout_s),
        law_reference: args.law_reference,
        work: work.clone(),
    };
    let verdicts = conformance::check(&options);
    if args.keep.is_none() {
        let _ = std::fs::remove_dir_all(&work);
    }
    let verdicts = verdicts?;
    for verdict in &verdicts {
        println!("{verdict}");
    }
    let count = |outcome| verdicts.iter().filter(|v| v.outcome == outcome).count();
    let failed = count(Outcome::Fail);
    println!(
        "conformance: {} passed, {failed} failed, {} skipped",
        count(Outcome::Pass),
        count(Outcome::Skip)
    );
    Ok(Exit::passed(failed == 0))
}
