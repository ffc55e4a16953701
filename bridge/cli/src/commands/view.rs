//! `handsim view`: a Rerun view attached to a running plant.

use std::path::PathBuf;
use std::time::Duration;

use handsim_bus::attach::Attachment;

use crate::args::{rate_hz, wait_seconds, BusArgs, DEFAULT_SCENE_RATE_HZ};
use crate::exit::Exit;
use crate::recording::Plan;

/// Attach a Rerun view to a plant that is already running (e.g. halfway through a long run).
///
/// Shows the plant's ground truths and events from now on, until the run finishes or
/// nothing arrives for --idle-timeout-s. Without --connect, spawns a viewer (the `rerun`
/// binary of `pip install rerun-sdk==0.36.3`).
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub bus: BusArgs,
    /// Stream to the viewer at URL instead of spawning one.
    #[arg(long, value_name = "URL")]
    pub connect: Option<String>,
    /// Also write the view to FILE (.rrd).
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    /// Scene and time-series rate of the view, in simulated-time Hz.
    #[arg(long, allow_negative_numbers = true, value_name = "HZ", default_value_t = DEFAULT_SCENE_RATE_HZ, value_parser = rate_hz)]
    pub view_rate_hz: f64,
    /// Stop after this long without a message from the plant (seconds; 0: stop at the first
    /// pause in the stream).
    #[arg(long, allow_negative_numbers = true, value_name = "S", default_value_t = 30.0, value_parser = wait_seconds)]
    pub idle_timeout_s: f64,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let idle_timeout = Duration::from_secs_f64(args.idle_timeout_s);
    let plan = Plan {
        rrd: args.rrd,
        spawn_viewer: args.connect.is_none(),
        connect_url: args.connect,
        view_rate_hz: args.view_rate_hz,
        rrd_footer: true,
        ..Plan::default()
    };
    let summary = Attachment::start(&args.bus.config()?, &args.bus.session, None, &|d| plan.sinks(d))?
        .record_to_end(idle_timeout)?;
    eprintln!("view finished ({} steps dropped by the viewer)", summary.dropped);
    Ok(Exit::Success)
}
