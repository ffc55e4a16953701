//! `handsim swap`: ask a running plant to make another live controller active, and report its
//! answer.

use std::time::Duration;

use handsim_bus::services::{request_swap, SwapAnswer};

use crate::args::{wait_seconds, BusArgs};
use crate::exit::Exit;

/// How long `handsim swap` waits for the plant's subscriber before sending the request.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

/// Ask a running plant to make another live controller active at the next step boundary, and
/// print its answer: "accepted: ID active from step K" (exit 0), or "refused: …" with the
/// plant's reason (exit 1). No answer within --answer-timeout-s is an error too (exit 1).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The controller id to activate.
    #[arg(long, value_name = "ID")]
    pub to: String,
    /// How long to wait for the plant's answer (`controller_activated` or `swap_refused`),
    /// in seconds, once the request is sent.
    #[arg(long, allow_negative_numbers = true, value_name = "S", default_value_t = 5.0, value_parser = wait_seconds)]
    pub answer_timeout_s: f64,
    #[command(flatten)]
    pub bus: BusArgs,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let answer_timeout = Duration::from_secs_f64(args.answer_timeout_s);
    match request_swap(
        &args.bus.config()?,
        &args.bus.session,
        &args.to,
        CONNECT_TIMEOUT,
        answer_timeout,
    )? {
        SwapAnswer::Accepted { k } => {
            println!("accepted: {} active from step {k}", args.to);
            Ok(Exit::Success)
        }
        SwapAnswer::Refused { k, detail } => {
            eprintln!("refused: the plant did not activate {} at step {k}: {detail}", args.to);
            Ok(Exit::Error)
        }
    }
}
