//! `handsim plant`: the plant as a bus service, with the run's recording.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use handsim_bus::services::{self, PlantRunOptions};
use handsim_bus::Credentials;
use handsim_log::LogHeader;
use handsim_run::RunResult;
use handsim_scenario::{KindVisitor, PlantKind, Scenario};

use super::{load, out_dir, print_result};
use crate::args::{wait_seconds, BusArgs, LockstepArgs, ObserveArgs};
use crate::exit::Exit;
use crate::recording::Plan;

/// Run a scenario's plant as a bus service (lockstep over Zenoh) and check its expectations.
///
/// Publishes the plant description, waits for a controller (with a [[schedule]]: for
/// "controller" and every scheduled one), then runs lockstep: state k ⇒ command k ⇒ one
/// control period. Writes the same DIR/trajectory.csv and DIR/summary.json as `sim`; the
/// summary also carries the lockstep figures (steps/s, round-trip percentiles, rejected
/// commands by reason, bus events). Exit status as `sim`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    #[command(flatten)]
    pub bus: BusArgs,
    #[command(flatten)]
    pub lockstep: LockstepArgs,
    /// How long to wait for the controllers at start (seconds; 0: they must be there).
    #[arg(long, allow_negative_numbers = true, value_name = "S", default_value_t = 30.0, value_parser = wait_seconds)]
    pub start_timeout_s: f64,
    /// Output directory [default: out/NAME, with NAME the scenario's name].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub observe: ObserveArgs,
    /// Time the lockstep's stages (encoding, publishing, by-products, waiting, hand-off,
    /// decoding, plant step): their means in summary.json, `lockstep.breakdown_us`.
    #[arg(long)]
    pub breakdown: bool,
    /// Print only the verdict line and errors.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let options = PlantRunOptions {
        bus: args.bus.config()?,
        session: args.bus.session.clone(),
        wait: args.lockstep.wait,
        on_fault: args.lockstep.policy()?,
        deadline: Duration::from_millis(args.lockstep.deadline_ms),
        pause_timeout: args.lockstep.pause_timeout_s.map(Duration::from_secs_f64),
        start_timeout: Duration::from_secs_f64(args.start_timeout_s),
        out_dir: None,
        record_every: args.observe.record_every,
        real_time_factor: args.lockstep.real_time_factor,
        breakdown: args.breakdown,
    };
    let scenario = match load(&args.scenario) {
        Ok(s) => s,
        Err(exit) => return Ok(exit),
    };
    let out_dir = out_dir(args.out, &scenario);
    if args.bus.zenoh_config.is_none() && args.bus.credentials.is_none() {
        // This user's file of the port: created now if absent, so that its path can be handed
        // to controllers that do not find it by the port (another user's, a container's).
        let path = options.bus.credentials.path()?;
        Credentials::load_or_create(&path)?;
        if !args.quiet {
            eprintln!(
                "bus credentials: {} (pass it with --credentials to controllers)",
                path.display()
            );
        }
    }
    let options = PlantRunOptions {
        out_dir: Some(out_dir.clone()),
        ..options
    };
    let mut plan = Plan::in_dir(
        &out_dir,
        !args.observe.no_record,
        LogHeader::of(scenario.header(), &options.session),
        scenario.timing().steps,
    );
    if args.observe.no_rrd {
        plan.rrd = None;
    }
    plan.connect_url = args.observe.connect.clone();
    plan.spawn_viewer = args.observe.viewer;
    plan.view_rate_hz = args.observe.view_rate_hz;
    let result = scenario
        .visit(Service {
            options: &options,
            plan: &plan,
        })
        .with_context(|| format!("plant service for {}", args.scenario.display()))?;
    print_result(scenario.name(), &result, &out_dir, args.quiet);
    if let Some(err) = &result.summary.error {
        eprintln!("error: {}: {err}", args.scenario.display());
        return Ok(Exit::Error);
    }
    Ok(Exit::passed(result.passed()))
}

struct Service<'a> {
    options: &'a PlantRunOptions,
    plan: &'a Plan,
}

impl KindVisitor for Service<'_> {
    type Output = Result<RunResult, services::ServiceError>;
    fn visit<K: PlantKind>(self, scenario: &Scenario<K>) -> Self::Output {
        services::run_plant(scenario, self.options, &|d| self.plan.sinks(d))
    }
}
