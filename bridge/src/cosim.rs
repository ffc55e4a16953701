//! Co-simulation services built from a scenario: the plant service with the same recording as
//! [`crate::run_in_process`], a controller service for any controller the scenario names, and
//! the swap request.
//!
//! The plant records row k from its report k and the accepted command k (torques and the
//! law's signals, which the controller sends with each command), so `trajectory.csv` is the
//! in-process one, bit for bit: the state crosses the bus as MessagePack float64 (lossless),
//! and the controller computes from the same numbers.
//!
//! Model knowledge: a law needs the link lengths, masses and inertias, which the plant's
//! [`handsim_schemas::Description`] does not carry (it names fingers and joints only). The
//! controller service therefore takes its model from the scenario file (`[controller_model]`,
//! else `[model]`), exactly as `handsim sim` does, and checks it against the description
//! (schema version, joint count).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use handsim_controller::ControllerSpec;
use handsim_schemas::{keys, ActivateRequest, Description};
use thiserror::Error;
use zenoh::Wait;

use crate::bus::controller_service::{self, BusLaw, ControllerOptions, ControllerSummary, Planar};
use crate::bus::plant_service::{BusPlant, FaultPolicy, PlantOptions, PlantService};
use crate::bus::{convert, BusConfig, BusError, Role, WaitStrategy};
use crate::mcap_log::LogHeader;
use crate::output::{self, InitialProjection, Lockstep, RunHeader, Summary};
use crate::record::{Layout, RecorderError, RowLayout};
use crate::run::{RecorderStartError, RunResult};
use crate::scenario::{Expectation, Scenario, ScenarioError};
use crate::spatial::{SpatialLayout, SpatialScenario};
use crate::tap::{BusTap, TapError, TapOptions};
use crate::viewer::{ViewerOptions, ViewerSinks};

#[derive(Debug, Error)]
pub enum CosimError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error("{0}")]
    Recorder(RecorderError),
    #[error("{}: {source}", path.display())]
    Output { path: PathBuf, source: std::io::Error },
    #[error("the scenario has no controller {0:?}")]
    NoController(String),
    #[error("controller spec: {0}")]
    Spec(String),
    #[error("recorder: {0}")]
    Tap(#[from] TapError),
}

/// How to run the plant service.
#[derive(Debug, Clone)]
pub struct PlantRunOptions {
    pub bus: BusConfig,
    pub session: String,
    pub wait: WaitStrategy,
    pub on_fault: FaultPolicy,
    /// Wall-clock time the active controller has to answer a state.
    pub deadline: Duration,
    /// How long a pause may last before the run is aborted (`None`: for ever).
    pub pause_timeout: Option<Duration>,
    /// How long to wait for the controllers at start.
    pub start_timeout: Duration,
    /// Write trajectory.csv and summary.json here (and run.mcap, run.rrd with `observe.record`).
    pub out_dir: Option<PathBuf>,
    pub observe: Observe,
}

/// Runs longer than this write their .rrd without the footer manifest, which Rerun keeps in
/// memory until the end (≈ 14 MB at this length, 70 MB per million steps).
pub const RRD_FOOTER_MAX_STEPS: u64 = 200_000;

/// What the plant service records and shows besides trajectory.csv and summary.json.
#[derive(Debug, Clone)]
pub struct Observe {
    /// Write run.mcap (every bus message) and run.rrd (the Rerun view) in the output directory.
    pub record: bool,
    /// Spawn a Rerun viewer (the `rerun` binary of `rerun-sdk==0.36.3`).
    pub spawn_viewer: bool,
    /// Stream to the Rerun viewer at this URL (e.g. `rerun+http://127.0.0.1:9876/proxy`).
    pub connect_url: Option<String>,
    pub viewer: ViewerOptions,
    /// Write every N-th step to trajectory.csv (and always the last); ≥ 1.
    pub record_every: u64,
}

impl Default for Observe {
    fn default() -> Self {
        Self {
            record: true,
            spawn_viewer: false,
            connect_url: None,
            viewer: ViewerOptions::default(),
            record_every: 1,
        }
    }
}

impl Observe {
    fn tap_options(
        &self,
        scenario: &RunHeader<'_>,
        source: &str,
        session: &str,
        out_dir: Option<&Path>,
    ) -> Option<TapOptions> {
        let in_out = |file: &str| out_dir.filter(|_| self.record).map(|d| d.join(file));
        let rrd = in_out(output::RRD_FILE);
        let sinks = ViewerSinks {
            rrd,
            connect_url: self.connect_url.clone(),
            spawn_viewer: self.spawn_viewer,
        };
        let viewer = (sinks.rrd.is_some() || sinks.connect_url.is_some() || sinks.spawn_viewer).then(|| {
            let mut options = self.viewer.clone();
            options.recording_name = scenario.name.to_string();
            options.rrd_footer = scenario.timing.steps <= RRD_FOOTER_MAX_STEPS;
            (sinks, options)
        });
        let mcap = in_out(output::MCAP_FILE);
        if mcap.is_none() && viewer.is_none() {
            return None;
        }
        let header = LogHeader {
            session: session.into(),
            scenario_name: scenario.name.to_string(),
            scenario_file: scenario.path.file_name().map_or_else(
                || format!("{}.toml", scenario.name),
                |n| n.to_string_lossy().into_owned(),
            ),
            scenario_source: source.to_string(),
            control_period_ns: scenario.timing.control_period_ns,
        };
        Some(TapOptions {
            mcap,
            header: Some(header),
            viewer,
        })
    }
}

impl Default for PlantRunOptions {
    fn default() -> Self {
        Self {
            bus: BusConfig::default(),
            session: keys::DEFAULT_SESSION.into(),
            wait: WaitStrategy::Block,
            on_fault: FaultPolicy::Pause,
            deadline: Duration::from_secs(1),
            pause_timeout: None,
            start_timeout: Duration::from_secs(30),
            out_dir: None,
            observe: Observe::default(),
        }
    }
}

/// Runs `scenario`'s plant as a bus service until the run finishes; writes the same outputs as
/// `handsim sim`, plus [`Summary::lockstep`].
///
/// With a `[[schedule]]`, the controller "controller" is activated first and the plant waits
/// at start until every scheduled controller is live; without one, the first controller to
/// appear is activated.
pub fn run_plant(scenario: &Scenario, options: &PlantRunOptions) -> Result<RunResult, CosimError> {
    let plant = scenario.build_plant()?;
    let names: Vec<&str> = scenario.controller_signals.iter().map(String::as_str).collect();
    let layout = Layout::new(plant.model(), &names);
    let header = RunHeader::from(scenario);
    let sensors = handsim_schemas::Sensors {
        object_position: scenario.sensors.object_position,
        object_angle: scenario.sensors.object_angle,
    };
    let scheduled: Vec<String> = scenario.schedule.iter().map(|e| e.controller.clone()).collect();
    let plant_options = PlantOptions {
        controller: (!scheduled.is_empty()).then(|| crate::scenario::PRIMARY_CONTROLLER.to_string()),
        schedule: scenario
            .schedule
            .iter()
            .map(|e| (e.at_ns, e.controller.clone()))
            .collect(),
        wait_for: scheduled,
        ..plant_options(&header, sensors, options)
    };
    let description = convert::description(
        plant.model(),
        &options.session,
        &scenario.name,
        scenario.timing.control_period_ns,
        sensors,
    );
    let initial_projection = plant.data().initial_adjustment.into();
    let job = PlantJob {
        header,
        source: &scenario.source,
        expectations: &scenario.expectations,
        plant,
        layout,
        plant_options,
        description,
        initial_projection,
    };
    run_plant_job(job, options)
}

/// [`run_plant`] for a 3-D scenario: one controller ("controller"), which sees the object's
/// full motion (paper 002's law needs it).
pub fn run_spatial_plant(scenario: &SpatialScenario, options: &PlantRunOptions) -> Result<RunResult, CosimError> {
    let plant = scenario.build_plant()?;
    let layout = SpatialLayout::new(plant.model(), &scenario.controller_signals);
    let header = RunHeader::from(scenario);
    let sensors = SpatialScenario::SENSORS;
    let description = convert::spatial::description(
        plant.model(),
        &options.session,
        &scenario.name,
        scenario.timing.control_period_ns,
        sensors,
    );
    let initial_projection = plant.data().initial_adjustment.into();
    let job = PlantJob {
        plant_options: plant_options(&header, sensors, options),
        header,
        source: &scenario.source,
        expectations: &scenario.expectations,
        plant,
        layout,
        description,
        initial_projection,
    };
    run_plant_job(job, options)
}

/// The plant service's options common to both plants.
fn plant_options(
    scenario: &RunHeader<'_>,
    sensors: handsim_schemas::Sensors,
    options: &PlantRunOptions,
) -> PlantOptions {
    PlantOptions {
        session: options.session.clone(),
        scenario: scenario.name.to_string(),
        control_period_ns: scenario.timing.control_period_ns,
        steps: scenario.timing.steps,
        sensors,
        wait: options.wait,
        deadline: options.deadline,
        on_fault: options.on_fault.clone(),
        start_timeout: options.start_timeout,
        pause_timeout: options.pause_timeout,
        ..PlantOptions::default()
    }
}

/// What the plant service takes from a scenario of either plant.
struct PlantJob<'a, P, L> {
    header: RunHeader<'a>,
    source: &'a str,
    expectations: &'a [Expectation],
    plant: P,
    layout: L,
    plant_options: PlantOptions,
    description: Description,
    initial_projection: InitialProjection,
}

/// Opens the session, starts the recorders, runs the lockstep and writes the outputs.
fn run_plant_job<P, L>(job: PlantJob<'_, P, L>, options: &PlantRunOptions) -> Result<RunResult, CosimError>
where
    P: BusPlant,
    L: RowLayout<Report = P::Report>,
{
    let PlantJob {
        header,
        source,
        expectations,
        mut plant,
        layout,
        plant_options,
        description,
        initial_projection,
    } = job;
    let out_err = |path: &Path| {
        let path = path.to_path_buf();
        move |source| CosimError::Output { path, source }
    };
    let out_dir = options.out_dir.clone();
    let trajectory = out_dir.as_ref().map(|d| d.join(output::TRAJECTORY_FILE));
    let run_options = crate::RunOptions {
        out_dir: out_dir.clone(),
        record_every: options.observe.record_every,
    };
    let mut recorder = crate::run::start_recorder(layout, expectations, &run_options).map_err(|e| match e {
        RecorderStartError::Output { path, source } => CosimError::Output { path, source },
        RecorderStartError::Recorder(e) => CosimError::Recorder(e),
    })?;
    let session = options.bus.open(Role::Plant)?;
    // The recorder subscribes before the service declares anything, so it sees every message.
    let tap = match options
        .observe
        .tap_options(&header, source, &options.session, out_dir.as_deref())
    {
        Some(tap_options) => Some(BusTap::start(&session, &options.session, &description, &tap_options)?),
        None => None,
    };
    let recorded_files = tap.as_ref().map(|_| {
        let path = |file: &str| {
            out_dir
                .as_ref()
                .filter(|_| options.observe.record)
                .map(|d| d.join(file).display().to_string())
        };
        (path(output::MCAP_FILE), path(output::RRD_FILE))
    });
    let service = PlantService::new(&session, description, plant_options)?;
    let mut io_error = None;
    let started = Instant::now();
    let bus_summary = service.run(&mut plant, |report, command| {
        if io_error.is_none() {
            if let Err(e) = recorder.record(report, &command.torques_nm, &command.signals) {
                io_error = Some(e);
            }
        }
    });
    let wall = started.elapsed();
    // Stop the recorder before the session: it drains what the run published.
    let tapped = tap.map(BusTap::finish);
    let _ = session.close().wait();
    let bus_summary = bus_summary?;
    if let Some(e) = io_error {
        return Err(out_err(trajectory.as_deref().unwrap_or(Path::new("")))(e));
    }
    let recording = recorder
        .finish()
        .map_err(out_err(trajectory.as_deref().unwrap_or(Path::new(""))))?;
    let error = match &bus_summary.reason {
        handsim_schemas::FinishReason::Completed => None,
        handsim_schemas::FinishReason::Aborted { detail } => Some(format!("aborted: {detail}")),
        handsim_schemas::FinishReason::PlantError { detail } => Some(format!("plant: {detail}")),
    };
    let (tap_summary, tap_error) = match tapped {
        Some(Ok(t)) => (Some(t), None),
        Some(Err(e)) => (None, Some(format!("recording: {e}"))),
        None => (None, None),
    };
    let mut summary = Summary::new(header, &recording, wall, error.or(tap_error));
    if let Some((mcap, rrd)) = recorded_files {
        let tap_summary = tap_summary.unwrap_or_default();
        summary.recording = Some(output::BusRecording {
            mcap,
            rrd,
            messages_logged: tap_summary.logged,
            viewer_dropped: tap_summary.viewer_dropped,
        });
    }
    summary.initial_projection = initial_projection;
    summary.lockstep = Some(Lockstep {
        steps_per_s: bus_summary.steps_per_s(),
        round_trip_us: bus_summary.round_trips.percentiles(),
        rejected: bus_summary.rejected.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
        deadline_misses: bus_summary.deadline_misses,
        bus_events: bus_summary
            .events
            .into_iter()
            .filter(|e| {
                use handsim_schemas::Event as E;
                !matches!(
                    e,
                    E::ContactLost { .. }
                        | E::ContactRegained { .. }
                        | E::ContactPulling { .. }
                        | E::ContactPushing { .. }
                        | E::LinkInsideObject { .. }
                        | E::LinkClear { .. }
                )
            })
            .collect(),
    });
    if let Some(dir) = &out_dir {
        output::write_summary(dir, &summary).map_err(out_err(&dir.join(output::SUMMARY_FILE)))?;
    }
    Ok(RunResult { summary, out_dir })
}

/// Which law a controller service runs.
#[derive(Debug, Clone)]
pub enum LawChoice {
    /// The scenario's controller with this id ("controller" or a `[controllers]` key).
    Scenario(String),
    /// An explicit spec (e.g. `--law NAME --gains FILE`).
    Spec(Box<ControllerSpec>),
}

/// Builds a [`ControllerSpec`] from a law name and an optional TOML table of gains.
pub fn spec_from_law(law: &str, gains_toml: Option<&str>) -> Result<ControllerSpec, CosimError> {
    let mut table: toml::Table = match gains_toml {
        Some(text) => toml::from_str(text).map_err(|e| CosimError::Spec(e.to_string()))?,
        None => toml::Table::new(),
    };
    table.insert("law".into(), toml::Value::String(law.into()));
    ControllerSpec::deserialize(toml::Value::Table(table)).map_err(|e| CosimError::Spec(e.to_string()))
}

use serde::Deserialize;

/// Runs a controller service with the scenario's model knowledge until the plant finishes.
pub fn run_controller(
    scenario: &Scenario,
    law: &LawChoice,
    bus: &BusConfig,
    options: &ControllerOptions,
) -> Result<ControllerSummary, CosimError> {
    let mut controller = match law {
        LawChoice::Scenario(id) => {
            if scenario.controller_spec(id).is_none() {
                return Err(CosimError::NoController(id.clone()));
            }
            scenario.build_controller_by_id(id)?
        }
        LawChoice::Spec(spec) => handsim_controller::build(spec, scenario.controller_knowledge())
            .map_err(|e| CosimError::Spec(e.to_string()))?,
    };
    let joint_count = handsim_plant::Model::new(scenario.controller_knowledge())
        .map_err(|e| CosimError::Spec(e.to_string()))?
        .joint_count();
    serve_law(&mut Planar(controller.as_mut()), joint_count, bus, options)
}

/// Runs the 3-D scenario's controller as a bus service until the plant finishes.
pub fn run_spatial_controller(
    scenario: &SpatialScenario,
    bus: &BusConfig,
    options: &ControllerOptions,
) -> Result<ControllerSummary, CosimError> {
    let mut law = scenario.build_controller()?;
    let joint_count = scenario.build_plant()?.model().joint_count;
    serve_law(&mut law, joint_count, bus, options)
}

fn serve_law(
    law: &mut dyn BusLaw,
    joint_count: usize,
    bus: &BusConfig,
    options: &ControllerOptions,
) -> Result<ControllerSummary, CosimError> {
    let session = bus.open(Role::Controller)?;
    let result = controller_service::run(&session, law, joint_count, options);
    let _ = session.close().wait();
    Ok(result?)
}

/// Asks the plant of `session_name` to make `controller_id` active at the next step boundary.
/// Waits (up to `timeout`) for the plant's subscriber so that the request is not lost.
pub fn request_swap(
    bus: &BusConfig,
    session_name: &str,
    controller_id: &str,
    timeout: Duration,
) -> Result<(), CosimError> {
    let session = bus.open(Role::Controller)?;
    let result = (|| {
        let publisher = session
            .declare_publisher(keys::control_active(session_name))
            .encoding(handsim_schemas::ENCODING)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(BusError::zenoh)?;
        let give_up = Instant::now() + timeout;
        while !publisher.matching_status().wait().map_err(BusError::zenoh)?.matching() {
            if Instant::now() >= give_up {
                return Err(BusError::Timeout(format!(
                    "no plant listens on {} within {timeout:?}",
                    keys::control_active(session_name)
                )));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let request = ActivateRequest {
            controller_id: controller_id.into(),
        };
        publisher
            .put(crate::bus::codec::encode(&request)?)
            .wait()
            .map_err(BusError::zenoh)?;
        Ok(())
    })();
    let _ = session.close().wait();
    Ok(result?)
}

/// What a recorder attached to a running plant writes (`handsim view`, `handsim record`).
#[derive(Debug, Clone, Default)]
pub struct AttachOptions {
    /// Write the MCAP log here, with this scenario attached (it must be the one the plant runs).
    pub mcap: Option<(PathBuf, ScenarioAttachment)>,
    /// The Rerun view: an .rrd and/or a live viewer.
    pub viewer: Option<(ViewerSinks, ViewerOptions)>,
}

/// The scenario file a log carries (for `replay --verify`).
#[derive(Debug, Clone)]
pub struct ScenarioAttachment {
    /// The scenario's name (checked against the plant's description).
    pub name: String,
    pub file_name: String,
    pub source: String,
}

impl ScenarioAttachment {
    /// The attachment of the scenario loaded from `path`.
    pub fn of(scenario: &crate::AnyScenario, path: &Path) -> Self {
        Self {
            name: scenario.name().to_string(),
            file_name: path.file_name().map_or_else(
                || format!("{}.toml", scenario.name()),
                |n| n.to_string_lossy().into_owned(),
            ),
            source: scenario.source().to_string(),
        }
    }
}

/// A recorder attached to the running plant of a session, from another process or host: it
/// fetched the plant's description and subscribes to everything of the session. Through a
/// Zenoh router it sees every message, the controllers' commands included; connected to the
/// plant as a peer it sees only the plant's publications (see [`handsim_schemas`]' topology
/// note): enough for a view, not for a log that `replay --verify` can check.
pub struct Attachment {
    session: zenoh::Session,
    session_name: String,
    tap: BusTap,
    /// `true`: the run finished; `false`: the plant's liveliness token disappeared.
    finished: std::sync::mpsc::Receiver<bool>,
    /// Ground truths seen: the heartbeat of the idle timeout.
    alive: std::sync::Arc<std::sync::atomic::AtomicU64>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl Attachment {
    /// Opens a session, fetches the plant's description and starts recording. Messages
    /// published from the moment this returns are recorded.
    pub fn start(bus: &BusConfig, session_name: &str, options: &AttachOptions) -> Result<Self, CosimError> {
        let session = bus.open(Role::Controller)?;
        Self::start_on(session.clone(), session_name, options).inspect_err(|_| {
            let _ = session.close().wait();
        })
    }

    fn start_on(session: zenoh::Session, session_name: &str, options: &AttachOptions) -> Result<Self, CosimError> {
        use std::sync::atomic::{AtomicU64, Ordering};
        let description = controller_service::fetch_description(&session, session_name, Duration::from_secs(10))?;
        let header = match &options.mcap {
            Some((_, attachment)) if attachment.name != description.scenario => {
                return Err(CosimError::Spec(format!(
                    "the plant of session {session_name:?} runs scenario {:?}, not {:?}",
                    description.scenario, attachment.name
                )));
            }
            Some((_, attachment)) => Some(LogHeader {
                session: session_name.into(),
                scenario_name: attachment.name.clone(),
                scenario_file: attachment.file_name.clone(),
                scenario_source: attachment.source.clone(),
                control_period_ns: description.control_period_ns,
            }),
            None => None,
        };
        let (finished_tx, finished) = std::sync::mpsc::channel::<bool>();
        let plant_gone_tx = finished_tx.clone();
        let finished_sub = session
            .declare_subscriber(keys::event(session_name))
            .callback(move |sample| {
                let event = crate::bus::codec::decode::<handsim_schemas::Event>(&sample.payload().to_bytes());
                if matches!(event, Ok(handsim_schemas::Event::RunFinished { .. })) {
                    let _ = finished_tx.send(true);
                }
            })
            .wait()
            .map_err(BusError::zenoh)?;
        let plant_sub = session
            .liveliness()
            .declare_subscriber(keys::plant_token(session_name))
            .history(true)
            .callback(move |sample| {
                if sample.kind() == zenoh::sample::SampleKind::Delete {
                    let _ = plant_gone_tx.send(false);
                }
            })
            .wait()
            .map_err(BusError::zenoh)?;
        let alive = std::sync::Arc::new(AtomicU64::new(0));
        let counter = alive.clone();
        let heartbeat_sub = session
            .declare_subscriber(keys::ground_truth_of(description.space, session_name))
            .callback(move |_| {
                counter.fetch_add(1, Ordering::Relaxed);
            })
            .wait()
            .map_err(BusError::zenoh)?;
        let tap_options = TapOptions {
            mcap: options.mcap.as_ref().map(|(path, _)| path.clone()),
            header,
            viewer: options.viewer.clone(),
        };
        let tap = BusTap::start(&session, session_name, &description, &tap_options)?;
        Ok(Self {
            session,
            session_name: session_name.into(),
            tap,
            finished,
            alive,
            subscribers: vec![finished_sub, heartbeat_sub, plant_sub],
        })
    }

    /// Records until the run finishes, the plant disappears or no ground truth has arrived
    /// for `idle_timeout`; then closes the log and the view (nothing seen is lost) and returns
    /// the recorder's summary. A plant that disappeared is [`BusError::PlantGone`].
    pub fn record_to_end(self, idle_timeout: Duration) -> Result<crate::tap::TapSummary, CosimError> {
        use std::sync::atomic::Ordering;
        use std::sync::mpsc::RecvTimeoutError;
        let mut seen = 0;
        let plant_gone = loop {
            match self.finished.recv_timeout(idle_timeout) {
                Ok(finished) => break !finished,
                Err(RecvTimeoutError::Disconnected) => break false,
                Err(RecvTimeoutError::Timeout) => {
                    let now = self.alive.load(Ordering::Relaxed);
                    if now == seen {
                        break false;
                    }
                    seen = now;
                }
            }
        };
        drop(self.subscribers);
        // What was seen is written in any case.
        let summary = self.tap.finish();
        let _ = self.session.close().wait();
        let summary = summary?;
        if plant_gone {
            return Err(CosimError::Bus(BusError::PlantGone(format!(
                "the plant of session {:?} left without finishing the run; what was recorded up to then is kept",
                self.session_name
            ))));
        }
        Ok(summary)
    }
}
