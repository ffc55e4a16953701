//! `handsim router`: a Zenoh router for multi-host deployments.

use std::path::PathBuf;

use anyhow::Context;
use handsim_bus::{open_router, RouterConfig};

use crate::exit::Exit;

/// Run a Zenoh router for multi-host deployments: plant, controllers and recorders on
/// other hosts connect to it (client mode, `--zenoh-config` files with `connect/endpoints`).
/// Runs until killed.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Endpoint to listen on (e.g. tcp/0.0.0.0:7447).
    #[arg(
        long,
        value_name = "ENDPOINT",
        default_value = "tcp/0.0.0.0:7447",
        conflicts_with = "zenoh_config"
    )]
    pub listen: String,
    /// A Zenoh router config file (JSON5, `mode: "router"`) used verbatim instead of
    /// `--listen`: TLS, access control (bridge/zenoh/router.json5)…
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let config = match &args.zenoh_config {
        Some(path) => RouterConfig::File(path),
        None => RouterConfig::Listen(&args.listen),
    };
    let session = open_router(config).context("starting the Zenoh router")?;
    let from = match config {
        RouterConfig::Listen(endpoint) => format!("listening on {endpoint}"),
        RouterConfig::File(path) => format!("configured by {}", path.display()),
    };
    eprintln!("handsim router: {from} (Zenoh id {})", session.zid());
    loop {
        std::thread::park();
    }
}
