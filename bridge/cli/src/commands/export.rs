//! `handsim export`: a log as CSV per topic, or as JSON for Foxglove.

use std::path::PathBuf;

use handsim_log::{export, mcap_log};

use crate::exit::Exit;

/// Export a recorded run (run.mcap): one CSV per topic, and/or a JSON copy for Foxglove
/// (which cannot decode MessagePack).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The log.
    pub log: PathBuf,
    /// Write DIR/<topic>.csv (state.csv, command.csv, ground_truth.csv, event.csv, …).
    #[arg(long, value_name = "DIR", required_unless_present = "foxglove")]
    pub csv: Option<PathBuf>,
    /// Write FILE.mcap with JSON messages (message encoding `json`, JSON Schemas).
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
        let n = export::foxglove(&log, out)?;
        println!("{n} messages as JSON in {}", out.display());
    }
    Ok(Exit::Success)
}
