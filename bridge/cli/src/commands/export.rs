//! `handsim export`: a log as CSV per topic, or as JSON for Foxglove.

use std::path::PathBuf;

use handsim_log::{export, mcap_log};

use crate::exit::Exit;

/// Export a recorded run (run.mcap): one CSV per topic (joints named `q_rad.<finger>.<joint>`),
/// and/or a JSON copy for Foxglove (which cannot decode MessagePack): log times at the run's
/// wall clock, signals as a map, and a 3-D scene of the hand on /scene (foxglove.SceneUpdate).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The log.
    pub log: PathBuf,
    /// Write DIR/<topic>.csv (state.csv, command.csv, ground_truth.csv, event.csv, …).
    #[arg(long, value_name = "DIR", required_unless_present = "foxglove")]
    pub csv: Option<PathBuf>,
    /// Write FILE.mcap with JSON messages (message encoding `json`, JSON Schemas) and the scene.
    #[arg(long, value_name = "FILE")]
    pub foxglove: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let log = mcap_log::read(&args.log)?;
    if let Some(why) = &log.truncated {
        eprintln!("warning: {}: the log ends early ({why})", args.log.display());
    }
    if let Some(dir) = &args.csv {
        let files = export::csv(&log, dir)?;
        println!("{} CSV files in {}", files.len(), dir.display());
    }
    if let Some(out) = &args.foxglove {
        let copy = export::foxglove(&log, out)?;
        println!(
            "{} messages as JSON and {} scene updates ({}) in {}",
            copy.messages,
            copy.scene_updates,
            handsim_log::scene::TOPIC,
            out.display()
        );
        if copy.scene_updates == 0 {
            eprintln!(
                "warning: {}: no description or ground truth: no scene",
                args.log.display()
            );
        }
    }
    Ok(Exit::Success)
}
