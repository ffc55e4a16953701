//! `handsim controller`: a law as a bus service.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use handsim_bus::client::{ClientOptions, ControllerSummary};
use handsim_bus::controller_service::ControllerOptions;
use handsim_bus::services::{self, ServiceError};
use handsim_bus::{BusConfig, WaitStrategy};
use handsim_scenario::{KindVisitor, PlantKind, Scenario, PRIMARY_CONTROLLER};

use super::load;
use crate::args::BusArgs;
use crate::exit::Exit;

/// Run a controller as a bus service: it answers the plant's states while it is the active
/// controller, and stands by otherwise (ready for a swap).
///
/// A law needs the plant's link lengths, masses and inertias, which the plant description
/// does not carry: the model knowledge always comes from the scenario ([controller_model],
/// else [model]). Without --law the law is the scenario's [controllers.<ID>] table if it
/// has one, else its [controller] table (so the same law can run under several ids).
///
/// `handsim list --laws` names every law (planar and 3-D), its parameters with their defaults
/// and its formula; the bus protocol a controller in another language speaks is PROTOCOL.md.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario file: model knowledge, and the law unless --law is given.
    #[arg(long, value_name = "SCENARIO")]
    pub scenario: PathBuf,
    /// A law of the scenario's plant kind (e.g. paper000_orientation) instead of the scenario's
    /// own (`handsim list --laws` lists them).
    #[arg(long, value_name = "NAME")]
    pub law: Option<String>,
    /// TOML file of the law's gains (the keys of a [controller] table, without `law`).
    #[arg(long, value_name = "FILE", requires = "law")]
    pub gains: Option<PathBuf>,
    /// This controller's id (its liveliness token).
    #[arg(long, value_name = "ID", default_value = "controller")]
    pub id: String,
    #[command(flatten)]
    pub bus: BusArgs,
    /// Wait strategy: block or spin.
    #[arg(long, value_name = "block|spin", default_value = "block")]
    pub wait: WaitStrategy,
    /// Testing aid: wait N ms before answering each state, i.e. a slow law, to try the
    /// plant's --deadline-ms and --on-fault policies.
    #[arg(long, allow_negative_numbers = true, value_name = "N", default_value_t = 0)]
    pub delay_ms: u64,
    /// Time the controller's stages (decoding, hand-off, law, sending) and print their means
    /// as one JSON line, `controller breakdown_us: {…}`, on stderr (`bench lockstep --breakdown`).
    #[arg(long)]
    pub breakdown: bool,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let scenario = match load(&args.scenario) {
        Ok(s) => s,
        Err(exit) => return Ok(exit),
    };
    let gains = match &args.gains {
        Some(file) => Some(std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?),
        None => None,
    };
    let options = ControllerOptions {
        client: ClientOptions {
            session: args.bus.session.clone(),
            id: args.id.clone(),
            wait: args.wait,
            breakdown: args.breakdown,
            ..ClientOptions::default()
        },
        answer_delay: Duration::from_millis(args.delay_ms),
        ..ControllerOptions::default()
    };
    let summary = scenario.visit(Service {
        law: args.law.as_deref(),
        gains: gains.as_deref(),
        bus: &args.bus.config()?,
        options: &options,
    })?;
    eprintln!(
        "controller {}: answered {} states ({} takeovers), finished: {:?}",
        options.client.id, summary.answered, summary.takeovers, summary.finished
    );
    if args.breakdown {
        eprintln!(
            "{}{}",
            crate::lockstep::BREAKDOWN_LINE,
            serde_json::to_string(&summary.breakdown_us)?
        );
    }
    let ignored = summary.ignored();
    if !ignored.is_empty() {
        eprintln!("controller {}: ignored {ignored}", options.client.id);
    }
    Ok(Exit::Success)
}

struct Service<'a> {
    law: Option<&'a str>,
    gains: Option<&'a str>,
    bus: &'a BusConfig,
    options: &'a ControllerOptions,
}

impl KindVisitor for Service<'_> {
    type Output = Result<ControllerSummary, ServiceError>;
    fn visit<K: PlantKind>(self, scenario: &Scenario<K>) -> Self::Output {
        let mut law = match self.law {
            Some(name) => services::law_from_name(scenario, name, self.gains)?,
            // The scenario's controller of this id if it has one, else its [controller].
            None if scenario.controller_ids().contains(&self.options.client.id) => {
                scenario.build_law(&self.options.client.id)?
            }
            None => scenario.build_law(PRIMARY_CONTROLLER)?,
        };
        services::run_controller(scenario, law.as_mut(), self.bus, self.options)
    }
}
