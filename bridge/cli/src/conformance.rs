//! `handsim conformance`: a controller implementation checked against PROTOCOL.md by running it.
//!
//! The controller under test is a command line (with the placeholders of [`ControllerCommand`])
//! that implements the `[controller]` law of a scenario under the id `controller`. The check
//! launches it itself, once or twice per run, each run against a plant of its own on a free
//! loopback port with fresh credentials: the plant service in this process
//! ([`services::run_plant`], the very plant of `handsim plant`), or for the plant-gone run a
//! `handsim plant` child, which it kills. Every run is a variant of the scenario, written next
//! to the others and handed to the command as `{scenario}`: cut to `--steps`, without its
//! `[[expect]]` and `[[schedule]]` entries, and
//!
//! | run | the variant | what it exercises |
//! | --- | --- | --- |
//! | `sensors-…` | each `[sensors]` configuration the scenario's law can run with, its own first | the State's optional fields present and `nil`; every state answered, the final one too; exit 0 at `run_finished` |
//! | `swap` | `[controllers.reference]` = `[controller]`; `[[schedule]]` to `reference` at N/3, back to `controller` at 2N/3 | standby; a takeover by the schedule; the reset (with `--law-reference`) |
//! | `restart` | paced to a few seconds, fault policy `pause`; the controller killed after state N/3 and started again | a fresh process taking over a paused state `k > 0` |
//! | `duplicate` | paced; a second process of the command once the first is bound | `duplicate_id`: the second stops non-zero naming it, the first goes on |
//! | `plant-gone` | a `handsim plant` child, paced to a minute, killed after state 5 | the controller exits non-zero |
//!
//! The `swap` run's other controller is `handsim controller` with the same law. Every run but
//! `restart` uses fault policy `abort` with `--deadline-ms`, so that a controller that stops
//! answering ends its run instead of pausing it; when the first run (the scenario's own sensors)
//! does not complete, the others are not made. The verdicts ([`rules`]) come from what the plant saw — its
//! summary: rejections by reason, bus events — and from how the processes ended, never from
//! the trajectory, except for `law-reference` and `reset-on-takeover` (with `--law-reference`):
//! each run's `trajectory.csv` against the in-process run of the same variant ([`run_any`],
//! what `handsim sim` writes), byte for byte.
//!
//! Not exercised: states of another instance on the key, description replies to skip, a plant
//! of another schema version, hung (not killed) peers.

mod rules;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use handsim_bus::plant_service::FaultPolicy;
use handsim_bus::services::{self, PlantRunOptions, Watch};
use handsim_bus::{BusConfig, Credentials, WaitStrategy};
use handsim_run::{run_any, RunOptions, RunResult};
use handsim_scenario::{AnyScenario, KindVisitor, PlantKind, Scenario, PRIMARY_CONTROLLER};
use handsim_schemas::{Event, Sensors};

use crate::spawn::{free_port, BusPlaceholders, ControllerCommand, Ended, Process};

pub use rules::{Outcome, Verdict};

/// The id the controller under test runs under: the scenario's `[controller]`, which a plant
/// with a `[[schedule]]` activates first.
pub const TESTED_ID: &str = PRIMARY_CONTROLLER;
/// The id of the other controller of the swap run (`handsim controller`, the same law).
const REFERENCE_ID: &str = "reference";
/// How long a controller may take to exit once its run is over (or its plant gone).
const EXIT_GRACE: Duration = Duration::from_secs(10);
/// The wall-clock length of the paced restart run, and the least of the duplicate run's.
const PACED_RUN: Duration = Duration::from_secs(3);
/// The plant-gone run is paced to this length: it is killed long before it ends.
const PLANT_GONE_RUN: Duration = Duration::from_secs(60);
/// The plant-gone run's plant is killed after this state.
const PLANT_GONE_AFTER: u64 = 5;

/// Why a run was not made: once the first fails, the others would tell nothing new (and a
/// controller that never joins would cost each of them the start timeout).
const NOT_RUN: &str = "not run: the first run did not complete (see the rules above)";

/// The four `[sensors]` configurations (joint angles and velocities are always measured).
const SENSOR_CONFIGS: [Sensors; 4] = [
    Sensors {
        object_position: false,
        object_angle: false,
    },
    Sensors {
        object_position: true,
        object_angle: false,
    },
    Sensors {
        object_position: false,
        object_angle: true,
    },
    Sensors {
        object_position: true,
        object_angle: true,
    },
];

/// What `handsim conformance` checks, and how.
#[derive(Debug, Clone)]
pub struct Options {
    /// This `handsim` (the reference controller, the plant of the plant-gone run).
    pub exe: PathBuf,
    /// The scenario whose `[controller]` law the command implements.
    pub scenario: PathBuf,
    pub command: ControllerCommand,
    /// States per run (the scenario cut to this many steps, fewer if it is shorter).
    pub steps: u64,
    /// How long the active controller has to answer a state.
    pub deadline: Duration,
    /// How long a process of the command has to join (and a pause to end).
    pub start_timeout: Duration,
    /// Compare each run's trajectory with the in-process run of the same variant.
    pub law_reference: bool,
    /// The runs' files (variants, outputs, the processes' stdout and stderr).
    pub work: PathBuf,
}

/// Why a process of a run was started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    /// The command under test, expected to run to the end.
    Tested,
    /// The command under test, killed by the check (restart run).
    Killed,
    /// A second process of the command under the bound id (duplicate run).
    Second,
    /// `handsim controller` as `reference` (swap run).
    Reference,
}

/// A process of a run and how it ended (`Err`: still running after [`EXIT_GRACE`], killed).
struct Launch {
    part: Part,
    ended: Result<Ended, String>,
}

/// One run of a plant against the command.
struct Run {
    name: String,
    /// The states the plant publishes: 0 … `steps`.
    steps: u64,
    /// The plant's outcome (`Err`: it could not run, e.g. no controller joined).
    plant: Result<RunResult, String>,
    launches: Vec<Launch>,
    /// `--law-reference`: `Ok` when the trajectory is the in-process one, else how it differs.
    law: Option<Result<(), String>>,
}

impl Run {
    /// The plant's bus events (joins, activations, rejections, the end), in order.
    fn events(&self) -> &[Event] {
        match &self.plant {
            Ok(result) => result.summary.lockstep.as_ref().map_or(&[], |l| &l.bus_events),
            Err(_) => &[],
        }
    }

    /// The run reached state `steps` and recorded its command.
    fn completed(&self) -> bool {
        self.events().iter().any(|e| {
            matches!(e, Event::RunFinished { k, reason: handsim_schemas::FinishReason::Completed } if *k == self.steps)
        })
    }

    /// The instances of the processes that joined under [`TESTED_ID`], in order.
    fn tested_instances(&self) -> Vec<&str> {
        self.events()
            .iter()
            .filter_map(|e| match e {
                Event::ControllerJoined {
                    controller_id,
                    instance,
                    ..
                } if controller_id == TESTED_ID => Some(instance.as_str()),
                _ => None,
            })
            .collect()
    }

    /// How long the first process took to join and be answered, about: the plant's wall time
    /// less its lockstep's (which leaves the plant's wait for the tokens to go in).
    fn startup(&self) -> Duration {
        let Ok(result) = &self.plant else {
            return Duration::ZERO;
        };
        let summary = &result.summary;
        let lockstep_s = summary
            .lockstep
            .as_ref()
            .map_or(0.0, |l| summary.steps as f64 / l.steps_per_s.max(1e-9));
        Duration::from_secs_f64((summary.wall_time_s - lockstep_s).clamp(0.0, 600.0))
    }
}

/// A run of the four sensor configurations (`Err`: not made, and why).
struct SensorRun {
    sensors: Sensors,
    run: Result<Run, String>,
}

/// The restart run: the first process killed after state `killed_after`.
struct RestartRun {
    run: Run,
    killed_after: Result<u64, String>,
}

/// The duplicate run: the second process started after state `second_after`.
struct DuplicateRun {
    run: Run,
    second_after: Result<u64, String>,
}

/// The plant-gone run: the plant killed after state `killed_after`, and how the controller ended
/// (`after`: how long after the kill).
struct PlantGoneRun {
    killed_after: Result<u64, String>,
    ended: Result<Ended, String>,
    after: Duration,
}

/// Every run of a check.
struct Runs {
    steps: u64,
    law_reference: bool,
    sensors: Vec<SensorRun>,
    swap: Result<(Run, SwapSteps), String>,
    restart: Result<RestartRun, String>,
    duplicate: Result<DuplicateRun, String>,
    plant_gone: Result<PlantGoneRun, String>,
}

/// Where the swap run's schedule swaps: to `reference` at `away`, back at `back`.
#[derive(Debug, Clone, Copy)]
struct SwapSteps {
    away: u64,
    back: u64,
}

/// What a run's variant changes in the scenario file.
#[derive(Debug, Clone, Copy)]
struct Variant {
    steps: u64,
    /// `None`: the scenario's own `[sensors]`.
    sensors: Option<Sensors>,
    swap: Option<SwapSteps>,
}

/// The scenario a check runs, as a file and as the loaded scenario.
struct Base {
    table: toml::Table,
    period_ns: u64,
    sensors: Sensors,
}

/// The bus of one run: a free port, a session, fresh credentials, an output directory.
struct Bus {
    port: u16,
    session: String,
    credentials: PathBuf,
    dir: PathBuf,
}

impl Bus {
    fn new(work: &Path, name: &str) -> anyhow::Result<Self> {
        let dir = work.join(name);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let credentials = dir.join("bus-credentials.toml");
        Credentials::generate()?.write(&credentials)?;
        Ok(Self {
            port: free_port()?,
            session: format!("conformance-{}-{name}", std::process::id()),
            credentials,
            dir,
        })
    }

    fn config(&self) -> BusConfig {
        BusConfig::loopback_with(self.port, Some(self.credentials.clone()))
    }

    fn placeholders(&self, scenario: &Path) -> BusPlaceholders {
        BusPlaceholders {
            endpoint: self.config().endpoint,
            port: self.port,
            transport: handsim_bus::Transport::Tcp,
            session: self.session.clone(),
            credentials: self.credentials.clone(),
            scenario: scenario.to_path_buf(),
        }
    }

    /// The bus options of a `handsim` child.
    fn args(&self) -> Vec<String> {
        vec![
            "--port".into(),
            self.port.to_string(),
            "--session".into(),
            self.session.clone(),
            "--credentials".into(),
            self.credentials.display().to_string(),
        ]
    }
}

/// A process started for a run, not yet ended.
struct Started {
    part: Part,
    process: Process,
}

impl Started {
    /// Waits for it (up to [`EXIT_GRACE`]); its stdout and stderr are kept in `dir`.
    fn finish(self, dir: &Path, n: usize) -> Launch {
        let ended = self.process.wait(Some(EXIT_GRACE)).map_err(|e| format!("{e:#}"));
        if let Ok(ended) = &ended {
            keep_output(dir, &format!("{n}-{:?}", self.part).to_lowercase(), ended);
        }
        Launch { part: self.part, ended }
    }
}

fn keep_output(dir: &Path, stem: &str, ended: &Ended) {
    let _ = std::fs::write(dir.join(format!("{stem}.stdout")), &ended.stdout);
    let _ = std::fs::write(dir.join(format!("{stem}.stderr")), &ended.stderr);
}

/// The plant service of a scenario, in this process.
struct PlantRun<'a>(&'a PlantRunOptions);

impl KindVisitor for PlantRun<'_> {
    type Output = Result<RunResult, services::ServiceError>;
    fn visit<K: PlantKind>(self, scenario: &Scenario<K>) -> Self::Output {
        services::run_plant(scenario, self.0, &|_| Ok(services::Sinks::default()))
    }
}

/// A scenario's `[sensors]`.
struct SensorsOf;

impl KindVisitor for SensorsOf {
    type Output = Sensors;
    fn visit<K: PlantKind>(self, scenario: &Scenario<K>) -> Sensors {
        scenario.sensors
    }
}

/// Runs the plant of `variant` in a thread while `during` starts (and drives) the processes on
/// this one ⇒ the plant's outcome and `during`'s.
fn with_plant<T>(
    variant: &Path,
    options: &PlantRunOptions,
    during: impl FnOnce() -> anyhow::Result<T>,
) -> anyhow::Result<(Result<RunResult, String>, T)> {
    std::thread::scope(|scope| {
        let plant = scope.spawn(|| {
            let scenario = AnyScenario::load(variant).map_err(|e| e.to_string())?;
            scenario.visit(PlantRun(options)).map_err(|e| e.to_string())
        });
        // On an error the processes are dropped (killed) and the plant gives up at its start
        // timeout.
        let during = during();
        let plant = plant.join().unwrap_or_else(|_| Err("the plant thread panicked".into()));
        Ok((plant, during?))
    })
}

/// The real-time factor that makes `steps` periods of `period_ns` last `wall`.
fn pace(steps: u64, period_ns: u64, wall: Duration) -> f64 {
    steps as f64 * period_ns as f64 * 1e-9 / wall.as_secs_f64()
}

/// The first line of an error, for a verdict.
fn first_line(text: &str) -> &str {
    text.lines().next().unwrap_or("")
}

/// The sensors' name in the rules (`sensors-none`, `sensors-position`, …).
fn sensors_name(sensors: Sensors) -> &'static str {
    match (sensors.object_position, sensors.object_angle) {
        (false, false) => "sensors-none",
        (true, false) => "sensors-position",
        (false, true) => "sensors-angle",
        (true, true) => "sensors-position-angle",
    }
}

impl Base {
    fn load(path: &Path) -> anyhow::Result<(Self, u64)> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let table: toml::Table = toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        let scenario = AnyScenario::load(path).map_err(|e| anyhow::anyhow!("{e}"))?;
        let base = Self {
            table,
            period_ns: scenario.timing().control_period_ns,
            sensors: scenario.visit(SensorsOf),
        };
        Ok((base, scenario.timing().steps))
    }

    /// The variant's file text.
    fn variant(&self, variant: &Variant) -> anyhow::Result<String> {
        let mut table = self.table.clone();
        table.remove("expect");
        table.remove("schedule");
        let seconds = |k: u64| toml::Value::Float(k as f64 * self.period_ns as f64 * 1e-9);
        let section = |table: &mut toml::Table, name: &str| -> anyhow::Result<toml::Table> {
            match table.remove(name) {
                None => Ok(toml::Table::new()),
                Some(toml::Value::Table(t)) => Ok(t),
                Some(_) => anyhow::bail!("the scenario's {name} is not a table"),
            }
        };
        let mut timing = section(&mut table, "timing")?;
        timing.insert("duration_s".into(), seconds(variant.steps));
        table.insert("timing".into(), timing.into());
        if let Some(sensors) = variant.sensors {
            let mut t = toml::Table::new();
            t.insert("object_position".into(), sensors.object_position.into());
            t.insert("object_angle".into(), sensors.object_angle.into());
            table.insert("sensors".into(), t.into());
        }
        if let Some(swap) = variant.swap {
            let law = table
                .get("controller")
                .cloned()
                .context("the scenario has no [controller] table")?;
            let mut controllers = section(&mut table, "controllers")?;
            controllers.insert(REFERENCE_ID.into(), law);
            table.insert("controllers".into(), controllers.into());
            let entry = |k: u64, id: &str| {
                let mut t = toml::Table::new();
                t.insert("at_s".into(), seconds(k));
                t.insert("controller".into(), id.into());
                toml::Value::Table(t)
            };
            table.insert(
                "schedule".into(),
                toml::Value::Array(vec![entry(swap.away, REFERENCE_ID), entry(swap.back, TESTED_ID)]),
            );
        }
        Ok(toml::to_string(&table)?)
    }
}

/// Runs every run of the check ⇒ one verdict per rule, in [`rules::RULES`] order.
pub fn check(options: &Options) -> anyhow::Result<Vec<Verdict>> {
    Checker::new(options)?.runs().map(|runs| rules::judge(&runs))
}

struct Checker<'a> {
    options: &'a Options,
    base: Base,
    steps: u64,
}

impl<'a> Checker<'a> {
    fn new(options: &'a Options) -> anyhow::Result<Self> {
        std::fs::create_dir_all(&options.work).with_context(|| format!("creating {}", options.work.display()))?;
        let (base, scenario_steps) = Base::load(&options.scenario)?;
        Ok(Self {
            options,
            base,
            steps: options.steps.min(scenario_steps),
        })
    }

    fn say(&self, what: &str) {
        eprintln!("conformance: {what}");
    }

    /// Writes the variant `name` ⇒ its path, or why the scenario cannot run so (its load error).
    fn variant(&self, name: &str, variant: &Variant) -> anyhow::Result<Result<PathBuf, String>> {
        let path = self.options.work.join(format!("{name}.toml"));
        std::fs::write(&path, self.base.variant(variant)?).with_context(|| format!("writing {}", path.display()))?;
        Ok(AnyScenario::load(&path).map(|_| path).map_err(|e| e.to_string()))
    }

    fn plant_options(&self, bus: &Bus, on_fault: FaultPolicy, wall: Option<Duration>) -> PlantRunOptions {
        PlantRunOptions {
            bus: bus.config(),
            session: bus.session.clone(),
            wait: WaitStrategy::Block,
            on_fault,
            deadline: self.options.deadline,
            pause_timeout: Some(self.options.start_timeout),
            start_timeout: self.options.start_timeout,
            out_dir: Some(bus.dir.join("plant")),
            record_every: 1,
            real_time_factor: wall.map(|w| pace(self.steps, self.base.period_ns, w)),
            breakdown: false,
        }
    }

    /// Starts the command under test on `bus`.
    fn tested(&self, part: Part, bus: &Bus, variant: &Path) -> anyhow::Result<Started> {
        let process =
            self.options
                .command
                .start("controller under test", &bus.placeholders(variant), WaitStrategy::Block)?;
        Ok(Started { part, process })
    }

    /// Starts `handsim controller` as [`REFERENCE_ID`] on `bus`.
    fn reference(&self, bus: &Bus, variant: &Path) -> anyhow::Result<Started> {
        let mut args = vec![
            "controller".to_string(),
            "--scenario".into(),
            variant.display().to_string(),
            "--id".into(),
            REFERENCE_ID.into(),
        ];
        args.extend(bus.args());
        let process = Process::start("handsim controller", &self.options.exe, &args, WaitStrategy::Block)?;
        Ok(Started {
            part: Part::Reference,
            process,
        })
    }

    /// With `--law-reference`: the trajectory of `bus`'s run against the in-process run of
    /// `variant`.
    fn law(&self, variant: &Path, bus: &Bus) -> Option<Result<(), String>> {
        self.options.law_reference.then(|| {
            let scenario = AnyScenario::load(variant).map_err(|e| e.to_string())?;
            let sim = bus.dir.join("sim");
            let options = RunOptions {
                out_dir: Some(sim.clone()),
                record_every: 1,
            };
            run_any(&scenario, &options, |_| {}).map_err(|e| format!("the in-process run failed: {e}"))?;
            let read = |dir: &Path| {
                let path = dir.join(handsim_run::output::TRAJECTORY_FILE);
                std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))
            };
            let (bus_rows, sim_rows) = (read(&bus.dir.join("plant"))?, read(&sim)?);
            if bus_rows == sim_rows {
                return Ok(());
            }
            let row = bus_rows.lines().zip(sim_rows.lines()).position(|(a, b)| a != b);
            Err(match row {
                // Line 0 is the header; line n is step n − 1.
                Some(0) => "the trajectory.csv headers differ (the controller's signals?)".into(),
                Some(n) => format!("trajectory.csv differs from the in-process run's from step {}", n - 1),
                None => format!(
                    "trajectory.csv has {} rows, the in-process run's {}",
                    bus_rows.lines().count(),
                    sim_rows.lines().count()
                ),
            })
        })
    }

    /// A run of the command (and, for the swap, of the reference) to the end.
    fn plain_run(&self, name: &str, variant: &Path, with_reference: bool) -> anyhow::Result<Run> {
        self.say(&format!("run {name}"));
        let bus = Bus::new(&self.options.work, name)?;
        let options = self.plant_options(&bus, FaultPolicy::Abort, None);
        let (plant, started) = with_plant(variant, &options, || {
            let mut started = vec![self.tested(Part::Tested, &bus, variant)?];
            if with_reference {
                started.push(self.reference(&bus, variant)?);
            }
            Ok(started)
        })?;
        Ok(self.finish(name, &bus, variant, plant, started))
    }

    fn finish(
        &self,
        name: &str,
        bus: &Bus,
        variant: &Path,
        plant: Result<RunResult, String>,
        started: Vec<Started>,
    ) -> Run {
        let launches = started
            .into_iter()
            .enumerate()
            .map(|(n, s)| s.finish(&bus.dir, n))
            .collect();
        let law = plant.is_ok().then(|| self.law(variant, bus)).flatten();
        Run {
            name: name.into(),
            steps: self.steps,
            plant,
            launches,
            law,
        }
    }

    fn runs(&self) -> anyhow::Result<Runs> {
        let steps = self.steps;
        let own = self.base.sensors;
        let configs = std::iter::once(own).chain(SENSOR_CONFIGS.into_iter().filter(|s| *s != own));
        let mut sensors = Vec::new();
        // The variant of the scenario's own sensors, once it has run: the later runs' too.
        let mut own_variant = None;
        for config in configs {
            let name = sensors_name(config);
            let variant = Variant {
                steps,
                sensors: (config != own).then_some(config),
                swap: None,
            };
            let first_failed = sensors
                .first()
                .is_some_and(|s: &SensorRun| !s.run.as_ref().is_ok_and(Run::completed));
            let run = match self.variant(name, &variant)? {
                Ok(_) if first_failed => Err(NOT_RUN.into()),
                Ok(path) => {
                    let run = self.plain_run(name, &path, false)?;
                    if config == own {
                        own_variant = Some(path);
                    }
                    Ok(run)
                }
                Err(why) => Err(format!("the scenario does not run so: {}", first_line(&why))),
            };
            sensors.push(SensorRun { sensors: config, run });
        }
        let main = sensors.first().and_then(|s| s.run.as_ref().ok());
        let (swap, restart, duplicate, plant_gone) = match (main, &own_variant) {
            (Some(main), Some(own)) if main.completed() => (
                self.swap_run()?,
                Ok(self.restart_run(own)?),
                Ok(self.duplicate_run(own, main.startup())?),
                Ok(self.plant_gone_run(own)?),
            ),
            _ => (
                Err(NOT_RUN.into()),
                Err(NOT_RUN.into()),
                Err(NOT_RUN.into()),
                Err(NOT_RUN.into()),
            ),
        };
        Ok(Runs {
            steps,
            law_reference: self.options.law_reference,
            sensors,
            swap,
            restart,
            duplicate,
            plant_gone,
        })
    }

    fn swap_run(&self) -> anyhow::Result<Result<(Run, SwapSteps), String>> {
        let swap = SwapSteps {
            away: self.steps / 3,
            back: 2 * self.steps / 3,
        };
        let variant = Variant {
            steps: self.steps,
            sensors: None,
            swap: Some(swap),
        };
        Ok(match self.variant("swap", &variant)? {
            Ok(path) => Ok((self.plain_run("swap", &path, true)?, swap)),
            Err(why) => Err(format!("the scenario takes no [[schedule]]: {}", first_line(&why))),
        })
    }

    fn restart_run(&self, variant: &Path) -> anyhow::Result<RestartRun> {
        self.say("run restart");
        let bus = Bus::new(&self.options.work, "restart")?;
        let options = self.plant_options(&bus, FaultPolicy::Pause, Some(PACED_RUN));
        let (plant, (started, killed_after)) = with_plant(variant, &options, || {
            let first = self.tested(Part::Killed, &bus, variant)?;
            let watch = Watch::open(&bus.config(), &bus.session)?;
            match watch.state_at_least(self.steps / 3, self.options.start_timeout + PACED_RUN) {
                Ok(k) => {
                    let killed = first.process.kill()?;
                    keep_output(&bus.dir, "0-killed", &killed);
                    let second = self.tested(Part::Tested, &bus, variant)?;
                    Ok((vec![second], Ok(k)))
                }
                Err(e) => Ok((vec![first], Err(e.to_string()))),
            }
        })?;
        Ok(RestartRun {
            run: self.finish("restart", &bus, variant, plant, started),
            killed_after,
        })
    }

    fn duplicate_run(&self, variant: &Path, startup: Duration) -> anyhow::Result<DuplicateRun> {
        self.say("run duplicate");
        let bus = Bus::new(&self.options.work, "duplicate")?;
        // Long enough for the second process to start and hear a state while the first runs.
        let wall = 3 * startup + PACED_RUN;
        let options = self.plant_options(&bus, FaultPolicy::Abort, Some(wall));
        let (plant, (started, second_after)) = with_plant(variant, &options, || {
            let first = self.tested(Part::Tested, &bus, variant)?;
            let watch = Watch::open(&bus.config(), &bus.session)?;
            // State 1 is out once command 0 was accepted: the first process is bound.
            match watch.state_at_least(1, self.options.start_timeout) {
                Ok(k) => Ok((vec![first, self.tested(Part::Second, &bus, variant)?], Ok(k))),
                Err(e) => Ok((vec![first], Err(e.to_string()))),
            }
        })?;
        Ok(DuplicateRun {
            run: self.finish("duplicate", &bus, variant, plant, started),
            second_after,
        })
    }

    fn plant_gone_run(&self, variant: &Path) -> anyhow::Result<PlantGoneRun> {
        self.say("run plant-gone");
        let bus = Bus::new(&self.options.work, "plant-gone")?;
        let mut args = vec!["plant".to_string(), variant.display().to_string()];
        args.extend(bus.args());
        args.extend([
            "--no-record".into(),
            "--quiet".into(),
            "--out".into(),
            bus.dir.join("plant").display().to_string(),
            "--on-fault".into(),
            "abort".into(),
            "--deadline-ms".into(),
            self.options.deadline.as_millis().to_string(),
            "--start-timeout-s".into(),
            self.options.start_timeout.as_secs_f64().to_string(),
            "--real-time-factor".into(),
            pace(self.steps, self.base.period_ns, PLANT_GONE_RUN).to_string(),
        ]);
        let plant = Process::start("handsim plant", &self.options.exe, &args, WaitStrategy::Block)?;
        let tested = self.tested(Part::Tested, &bus, variant)?;
        let after = PLANT_GONE_AFTER.min(self.steps / 2);
        let reached = Watch::open(&bus.config(), &bus.session)
            .and_then(|watch| watch.state_at_least(after, self.options.start_timeout))
            .map_err(|e| e.to_string());
        let killed = Instant::now();
        let plant = plant.kill()?;
        keep_output(&bus.dir, "plant", &plant);
        let ended = tested.process.wait(Some(EXIT_GRACE)).map_err(|e| format!("{e:#}"));
        let after = killed.elapsed();
        if let Ok(ended) = &ended {
            keep_output(&bus.dir, "0-tested", ended);
        }
        Ok(PlantGoneRun {
            killed_after: reached,
            ended,
            after,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The built-in demo grasp (0.5 ms periods, no schedule, no sensors) as a [`Base`].
    fn demo() -> Base {
        let table: toml::Table = toml::from_str(crate::lockstep::SCENARIO).unwrap();
        Base {
            table,
            period_ns: 500_000,
            sensors: Sensors::default(),
        }
    }

    fn load(text: String) -> AnyScenario {
        AnyScenario::from_source(text, "variant.toml").unwrap()
    }

    #[test]
    fn a_variant_is_cut_to_its_steps_without_expectations_and_with_its_sensors() {
        let variant = Variant {
            steps: 30,
            sensors: Some(SENSOR_CONFIGS[1]),
            swap: None,
        };
        let text = demo().variant(&variant).unwrap();
        let scenario = load(text.clone());
        assert_eq!(scenario.timing().steps, 30);
        assert_eq!(
            scenario.visit(SensorsOf),
            Sensors {
                object_position: true,
                object_angle: false
            }
        );
        assert!(!text.contains("[[expect]]"), "{text}");
        // The scenario's own sensors: no [sensors] table written.
        let own = demo()
            .variant(&Variant {
                sensors: None,
                ..variant
            })
            .unwrap();
        assert!(!own.contains("[sensors]"), "{own}");
    }

    /// What the in-process run of a swap variant makes of its schedule.
    struct Schedule;

    impl KindVisitor for Schedule {
        type Output = (Vec<(u64, String)>, Vec<String>);
        fn visit<K: PlantKind>(self, scenario: &Scenario<K>) -> Self::Output {
            let entries = scenario
                .schedule
                .iter()
                .map(|e| (e.at_ns, e.controller.clone()))
                .collect();
            (entries, scenario.controller_ids())
        }
    }

    #[test]
    fn a_swap_variant_schedules_the_reference_and_back_at_those_steps() {
        let variant = Variant {
            steps: 30,
            sensors: None,
            swap: Some(SwapSteps { away: 10, back: 20 }),
        };
        let (schedule, ids) = load(demo().variant(&variant).unwrap()).visit(Schedule);
        // 0.5 ms a step: steps 10 and 20 are at 5 ms and 10 ms.
        assert_eq!(
            schedule,
            [
                (5_000_000, "reference".to_string()),
                (10_000_000, "controller".to_string())
            ]
        );
        assert_eq!(ids, ["controller", "reference"]);
    }

    #[test]
    fn the_pace_makes_the_run_last_the_wall_time_asked() {
        // 200 steps of 0.5 ms (0.1 s) in 2 s: a twentieth of real time.
        assert_eq!(pace(200, 500_000, Duration::from_secs(2)), 0.05);
    }
}
