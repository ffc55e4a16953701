//! `handsim replay`: a recorded run re-simulated and checked bit for bit, or streamed into
//! Rerun.

use std::path::PathBuf;

use handsim_log::replay::Outcome;
use handsim_log::{mcap_log, replay, Log};

use crate::args::{rate_hz, DEFAULT_SCENE_RATE_HZ};
use crate::exit::Exit;

/// Stream a recorded run (run.mcap) into Rerun, or re-simulate it and check it bit for bit.
///
/// --verify rebuilds the plant from the scenario attached to the log, applies the recorded
/// commands and compares every state, ground truth, plant event and description byte for
/// byte, for every step up to the run's `run_finished` (bus events — joins, deadlines, pauses
/// — are checked for order and consistency). Exit status: 0 verified (a complete log that
/// matches); 2 a divergence or a missing message (the first one is printed: message, step,
/// field); 3 the log ends early (no `run_finished`), its steps verified; 4 unreadable records
/// (a chunk failing its CRC) hide steps; 1 an error (a malformed message, an unreadable file).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The log (run.mcap of `handsim run` / `handsim plant`).
    pub log: PathBuf,
    /// Re-simulate and compare instead of viewing.
    #[arg(long, conflicts_with_all = ["viewer", "connect", "rrd"])]
    pub verify: bool,
    /// Spawn a Rerun viewer.
    #[arg(long)]
    pub viewer: bool,
    /// Stream to the viewer at URL.
    #[arg(long, value_name = "URL", conflicts_with = "viewer")]
    pub connect: Option<String>,
    /// Write the view to FILE (.rrd).
    #[arg(long, value_name = "FILE", required_unless_present_any = ["verify", "viewer", "connect"])]
    pub rrd: Option<PathBuf>,
    /// Scene and time-series rate of the view, in simulated-time Hz.
    #[arg(long, allow_negative_numbers = true, value_name = "HZ", default_value_t = DEFAULT_SCENE_RATE_HZ, value_parser = rate_hz)]
    pub view_rate_hz: f64,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let log = mcap_log::read(&args.log)?;
    if let Some(why) = &log.truncated {
        eprintln!(
            "warning: {}: the log ends early ({why}); using its {} complete messages",
            args.log.display(),
            log.messages.len()
        );
    }
    if !args.verify {
        return view(&args, &log);
    }
    for corrupt in &log.corrupt {
        eprintln!("warning: {}: corrupt: {corrupt}; skipped", args.log.display());
    }
    let v = replay::verify(&log)?;
    println!("{}: {v}", args.log.display());
    Ok(match v.outcome {
        Outcome::Verified => Exit::Success,
        Outcome::Diverged(_) => Exit::Failed,
        Outcome::EndsEarly { .. } => Exit::EndsEarly,
        Outcome::Partial { .. } => Exit::Partial,
    })
}

/// The log's description, ground truths and events ⇒ Rerun.
#[cfg(feature = "view")]
fn view(args: &Args, log: &Log) -> anyhow::Result<Exit> {
    let description = replay::description(log)?;
    let sinks = handsim_view::ViewerSinks {
        rrd: args.rrd.clone(),
        connect_url: args.connect.clone(),
        spawn_viewer: args.viewer,
    };
    let mut options = crate::args::view_options(args.view_rate_hz);
    options.recording_name = log.header.scenario_name.clone();
    let prefix = log.topic("");
    let messages = log
        .messages
        .iter()
        .filter_map(|m| Some((m.topic.strip_prefix(&prefix)?, m.data.as_slice())));
    let replayed = handsim_view::feed::replay(&description, messages, &sinks, &options)?;
    let into = args
        .rrd
        .as_ref()
        .map_or_else(|| "the viewer".to_string(), |p| p.display().to_string());
    println!(
        "{}: {} simulation steps of {} streamed into {into} ({} drawn, at most {} per simulated second)",
        args.log.display(),
        replayed.steps,
        log.header.scenario_name,
        replayed.drawn,
        args.view_rate_hz
    );
    Ok(Exit::Success)
}

#[cfg(not(feature = "view"))]
fn view(_: &Args, _: &Log) -> anyhow::Result<Exit> {
    anyhow::bail!(crate::recording::NO_VIEW)
}
