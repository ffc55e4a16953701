//! `handsim swap`: ask a running plant to make another live controller active.

use std::time::Duration;

use handsim_bus::services::request_swap;

use crate::args::BusArgs;
use crate::exit::Exit;

/// Ask a running plant to make another live controller active at the next step boundary.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The controller id to activate.
    #[arg(long, value_name = "ID")]
    pub to: String,
    #[command(flatten)]
    pub bus: BusArgs,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    request_swap(&args.bus.config(), &args.bus.session, &args.to, Duration::from_secs(10))?;
    Ok(Exit::Success)
}
