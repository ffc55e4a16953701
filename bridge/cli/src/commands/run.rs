//! `handsim run`: the plant and one controller per scenario controller as separate processes
//! of this executable, on a free loopback port.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;

use handsim_bus::{Credentials, Transport};

use super::{load, out_dir};
use crate::args::{LockstepArgs, ObserveArgs};
use crate::exit::Exit;
use crate::spawn::{free_port, Process};

/// `handsim run`'s pause timeout unless --pause-timeout-s is given: a crashed controller ends
/// the run instead of leaving it paused for ever.
const RUN_PAUSE_TIMEOUT_S: f64 = 20.0;

/// Run a scenario as a co-simulation: `handsim plant` and one `handsim controller` per
/// controller of the scenario, as separate processes on a free loopback port.
///
/// Same outputs, summary and exit status as `sim`, plus the lockstep figures; the
/// trajectory is the one of `sim`, bit for bit. The lockstep options are passed to the
/// plant process (--wait also to the controllers); the pause timeout defaults to 20 s here,
/// so a crashed controller ends the run. Children are killed if anything fails. The bus
/// admits only the run's processes: new random credentials in DIR/bus-credentials.toml (mode
/// 0600), passed to the children as that file's path: never on a command line.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Output directory [default: out/NAME, with NAME the scenario's name].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub lockstep: LockstepArgs,
    /// Zenoh low-latency transport (lowlatency, qos off) for every process.
    #[arg(long)]
    pub low_latency: bool,
    /// How the processes are linked: tcp, unix (a Unix socket) or shm (that socket with
    /// Zenoh's shared memory); the trajectory is the same.
    #[arg(long, value_name = "tcp|unix|shm", default_value = "tcp")]
    pub transport: Transport,
    #[command(flatten)]
    pub observe: ObserveArgs,
    /// Print only the verdict line and errors.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    // Before anything starts: exits on a bad --on-fault / --fallback pair.
    let lockstep_args = args.lockstep.plant_args(RUN_PAUSE_TIMEOUT_S)?;
    let scenario = match load(&args.scenario) {
        Ok(s) => s,
        Err(exit) => return Ok(exit),
    };
    let out_dir = out_dir(args.out, &scenario);
    let credentials = write_credentials(&out_dir)?;
    let exe = std::env::current_exe().context("locating the handsim executable")?;
    let port = free_port()?.to_string();
    let session = format!("run{}", std::process::id());
    let wait = args.lockstep.wait;
    let path = args.scenario.display().to_string();
    let bus = [
        "--session",
        &session,
        "--port",
        &port,
        "--credentials",
        &credentials.display().to_string(),
    ]
    .map(String::from);
    let mut link = vec!["--transport".to_string(), args.transport.name().into()];
    if args.low_latency {
        link.push("--low-latency".into());
    }

    let mut plant_args = vec!["plant".to_string()];
    plant_args.extend(link.iter().cloned());
    plant_args.push(path.clone());
    plant_args.extend(bus.iter().cloned());
    plant_args.extend(lockstep_args);
    plant_args.extend(["--start-timeout-s", "30", "--out"].map(String::from));
    plant_args.push(out_dir.display().to_string());
    plant_args.extend(args.observe.to_args());
    if args.quiet {
        plant_args.push("--quiet".into());
    }
    let plant = Process::start("plant", &exe, &plant_args, wait)?;
    let mut controllers = Vec::new();
    for id in scenario.controller_ids() {
        let mut controller_args = vec!["controller".to_string()];
        controller_args.extend(link.iter().cloned());
        controller_args.extend(["--scenario".to_string(), path.clone(), "--id".into(), id.clone()]);
        controller_args.extend(bus.iter().cloned());
        controller_args.extend(["--wait".to_string(), wait.name().into()]);
        controllers.push(Process::start(
            format!("controller {id}"),
            &exe,
            &controller_args,
            wait,
        )?);
    }
    let plant = plant.wait(None)?;
    // The controllers leave on the plant's run_finished: give them a moment, then kill.
    let until = Instant::now() + Duration::from_secs(5);
    for controller in controllers {
        let name = controller.name.clone();
        let left = until.saturating_duration_since(Instant::now());
        match controller.wait(Some(left)) {
            Ok(ended) if !ended.status.success() => {
                eprintln!("warning: {name} exited with {}", ended.status);
                eprint!("{}", ended.stderr_block());
            }
            Ok(_) => {}
            Err(e) => eprintln!("warning: {e}"),
        }
    }
    print!("{}", plant.stdout);
    eprint!("{}", plant.stderr);
    Ok(match plant.status.code() {
        Some(code @ 0..=2) => Exit::of_code(Some(code)),
        _ => {
            eprintln!("error: the plant process ended with {}", plant.status);
            Exit::Error
        }
    })
}

/// New random credentials for this run's bus in `out_dir/bus-credentials.toml` (mode 0600) ⇒ its path.
fn write_credentials(out_dir: &Path) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let path = out_dir.join("bus-credentials.toml");
    Credentials::generate()?.write(&path)?;
    Ok(path)
}
