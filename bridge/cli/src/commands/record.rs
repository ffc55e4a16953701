//! `handsim record`: run.mcap and run.rrd of a plant that runs elsewhere.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use handsim_bus::attach::Attachment;
use handsim_log::LogHeader;
use handsim_run::output::{MCAP_FILE, RRD_FILE};

use super::load;
use crate::args::{rate_hz, wait_seconds, BusArgs, DEFAULT_SCENE_RATE_HZ};
use crate::exit::Exit;
use crate::recording::Plan;

/// Record a plant that runs elsewhere (another process or host): run.mcap (every bus
/// message, the scenario attached) and run.rrd, until the run finishes.
///
/// Start it before the controllers to record the run from its first step. The log is
/// complete (commands included, so that `replay --verify` can check it) when the
/// recorder reaches the bus through a Zenoh router (`--zenoh-config` in client mode); a
/// recorder connected to the plant as a peer sees only the plant's own messages.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub bus: BusArgs,
    /// The scenario the plant runs (attached to the log; its name must match the plant's).
    #[arg(long, value_name = "FILE")]
    pub scenario: PathBuf,
    /// Output directory (created): run.mcap and run.rrd.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Don't write run.rrd.
    #[arg(long)]
    pub no_rrd: bool,
    /// Scene and time-series rate of the .rrd, in simulated-time Hz.
    #[arg(long, allow_negative_numbers = true, value_name = "HZ", default_value_t = DEFAULT_SCENE_RATE_HZ, value_parser = rate_hz)]
    pub view_rate_hz: f64,
    /// Stop after this long without a message from the plant (seconds; 0: stop at the first
    /// pause in the stream).
    #[arg(long, allow_negative_numbers = true, value_name = "S", default_value_t = 30.0, value_parser = wait_seconds)]
    pub idle_timeout_s: f64,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let idle_timeout = Duration::from_secs_f64(args.idle_timeout_s);
    let scenario = match load(&args.scenario) {
        Ok(s) => s,
        Err(exit) => return Ok(exit),
    };
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mcap = out.join(MCAP_FILE);
    let plan = Plan {
        mcap: Some((mcap.clone(), LogHeader::of(scenario.header(), &args.bus.session))),
        rrd: (!args.no_rrd).then(|| out.join(RRD_FILE)),
        view_rate_hz: args.view_rate_hz,
        recording_name: scenario.name().to_string(),
        rrd_footer: true,
        ..Plan::default()
    };
    let attachment = Attachment::start(&args.bus.config()?, &args.bus.session, Some(scenario.name()), &|d| {
        plan.sinks(d)
    })?;
    eprintln!(
        "handsim record: recording session {} of scenario {} into {}",
        args.bus.session,
        scenario.name(),
        out.display()
    );
    let summary = attachment.record_to_end(idle_timeout)?;
    let rrd_note = plan
        .rrd
        .map_or_else(String::new, |rrd| format!(" and {}", rrd.display()));
    println!("{} messages recorded in {}{rrd_note}", summary.logged, mcap.display());
    Ok(Exit::Success)
}
