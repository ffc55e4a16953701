//! The bus services built from a scenario of any plant kind: the plant service with the same
//! recording as [`handsim_run::run_in_process`], a controller service for any controller the
//! scenario names, and the swap request.
//!
//! The plant records row k from its report k and the accepted command k (torques and the
//! law's signals, which the controller sends with each command), so `trajectory.csv` is the
//! in-process one, bit for bit: the state crosses the bus as MessagePack float64 (lossless),
//! and the law answers the same state in both runs.
//!
//! Model knowledge: a law needs the link lengths, masses and inertias, which the plant's
//! [`Description`] does not carry (it names fingers and joints only). The controller service
//! therefore takes its model from the scenario file, exactly as `handsim sim` does, and
//! checks it against the description (schema version, space, joint count).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use handsim_run::output::{self, BusRecording, Lockstep, Pacing, Summary};
use handsim_run::run::{start_recorder, RecorderStartError};
use handsim_run::{RunOptions, RunResult};
use handsim_scenario::{Law, PlantKind, Scenario, ScenarioError, SimPlant, PRIMARY_CONTROLLER};
use handsim_schemas::{keys, ActivateRequest, Description, Event, FinishReason};
use handsim_wire::codec::{decode, encode, ENCODING};
use handsim_wire::{MessageSink, SinkError};
use thiserror::Error;
use zenoh::Wait;

use crate::client::ControllerSummary;
use crate::controller_service::{self, ControllerOptions};
use crate::plant_service::{FaultPolicy, PlantOptions, PlantService};
use crate::tap::{BusTap, Provenance, TapError};
use crate::{BusConfig, BusError, Role, WaitStrategy};

#[derive(Debug, Error)]
pub enum ServiceError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(transparent)]
    RecorderStart(#[from] RecorderStartError),
    #[error("{}: {source}", path.display())]
    Output { path: PathBuf, source: std::io::Error },
    #[error("the scenario has no controller {0:?}")]
    NoController(String),
    #[error("controller spec: {0}")]
    Spec(String),
    #[error("recorder: {0}")]
    Tap(#[from] TapError),
    #[error("recorder: {0}")]
    Sink(SinkError),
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
    /// Write trajectory.csv and summary.json here.
    pub out_dir: Option<PathBuf>,
    /// Write every N-th step to trajectory.csv (and always the last); ≥ 1.
    pub record_every: u64,
    /// Hold each period to its wall-clock slot at this multiple of real time (`None`: as fast
    /// as possible).
    pub real_time_factor: Option<f64>,
    /// Time the lockstep's stages (`summary.json`: `lockstep.breakdown_us`).
    pub breakdown: bool,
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
            record_every: 1,
            real_time_factor: None,
            breakdown: false,
        }
    }
}

/// What the bus recorder of a run feeds, and the files it writes (for the summary).
#[derive(Default)]
pub struct Sinks {
    pub sinks: Vec<Box<dyn MessageSink>>,
    /// The MCAP log and the Rerun recording, when written.
    pub mcap: Option<PathBuf>,
    pub rrd: Option<PathBuf>,
}

/// Makes the bus recorder's sinks once the plant's description is known; no sink: no
/// recorder.
pub type SinkFactory<'a> = &'a dyn Fn(&Description) -> Result<Sinks, SinkError>;

/// Runs `scenario`'s plant as a bus service until the run finishes; writes the same outputs as
/// `handsim sim`, plus [`Summary::lockstep`] and, with sinks, [`Summary::recording`].
///
/// With a `[[schedule]]`, the controller "controller" is activated first and the plant waits
/// at start until every scheduled controller is live; without one, the first controller to
/// appear is activated.
pub fn run_plant<K: PlantKind>(
    scenario: &Scenario<K>,
    options: &PlantRunOptions,
    sinks: SinkFactory<'_>,
) -> Result<RunResult, ServiceError> {
    let mut plant = scenario.build_plant()?;
    let mut description = K::description(scenario, &plant, &options.session);
    // This run's identity, stamped on its states (chosen before the recorder starts, which
    // logs apart the states of any other instance).
    description.instance = crate::plant_service::new_instance();
    let scheduled: Vec<String> = scenario.schedule.iter().map(|e| e.controller.clone()).collect();
    let plant_options = PlantOptions {
        session: options.session.clone(),
        scenario: scenario.name.clone(),
        control_period_ns: scenario.timing.control_period_ns,
        steps: scenario.timing.steps,
        sensors: scenario.sensors,
        wait: options.wait,
        deadline: options.deadline,
        on_fault: options.on_fault.clone(),
        start_timeout: options.start_timeout,
        pause_timeout: options.pause_timeout,
        controller: (!scheduled.is_empty()).then(|| PRIMARY_CONTROLLER.to_string()),
        schedule: scenario
            .schedule
            .iter()
            .map(|e| (e.at_ns, e.controller.clone()))
            .collect(),
        wait_for: scheduled,
        real_time_factor: options.real_time_factor,
        breakdown: options.breakdown,
        ..PlantOptions::default()
    };
    let run_options = RunOptions {
        out_dir: options.out_dir.clone(),
        record_every: options.record_every,
    };
    let mut recorder = start_recorder(scenario.layout(&plant), &scenario.expectations, &run_options)?;
    let sinks = sinks(&description).map_err(ServiceError::Sink)?;
    let session = options.bus.open(Role::Plant)?;
    // The recorder subscribes before the service declares anything, so it sees every message.
    let files = (!sinks.sinks.is_empty()).then(|| (sinks.mcap.clone(), sinks.rrd.clone()));
    let tap = match files {
        Some(_) => Some(BusTap::start(
            &session,
            &options.session,
            Provenance::PlantSession,
            sinks.sinks,
        )?),
        None => None,
    };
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
    let trajectory = run_options.out_dir.as_ref().map(|d| d.join(output::TRAJECTORY_FILE));
    let out_err = |source| ServiceError::Output {
        path: trajectory.clone().unwrap_or_default(),
        source,
    };
    if let Some(e) = io_error {
        return Err(out_err(e));
    }
    let recording = recorder.finish().map_err(out_err)?;
    let error = match &bus_summary.reason {
        FinishReason::Completed => None,
        FinishReason::Aborted { detail } => Some(format!("aborted: {detail}")),
        FinishReason::PlantError { detail } => Some(format!("plant: {detail}")),
    };
    let (tap_summary, tap_error) = match tapped {
        Some(Ok(t)) => (Some(t), None),
        Some(Err(e)) => (None, Some(format!("recording: {e}"))),
        None => (None, None),
    };
    let mut summary = Summary::new(scenario.into(), &recording, wall, error.or(tap_error));
    if let Some((mcap, rrd)) = files {
        let tap_summary = tap_summary.unwrap_or_default();
        summary.recording = Some(BusRecording {
            mcap: mcap.map(|p| p.display().to_string()),
            rrd: rrd.map(|p| p.display().to_string()),
            messages_logged: tap_summary.logged,
            viewer_dropped: tap_summary.dropped,
        });
    }
    summary.initial_projection = plant.initial_projection();
    summary.lockstep = Some(Lockstep {
        steps_per_s: bus_summary.steps_per_s(),
        round_trip_us: bus_summary.round_trips.percentiles(),
        rejected: bus_summary.rejected.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
        deadline_misses: bus_summary.deadline_misses,
        intrusions: bus_summary.intrusions.clone(),
        pacing: bus_summary.pacing.as_ref().map(|p| Pacing {
            requested_real_time_factor: p.real_time_factor,
            late_periods: p.late_periods,
            re_anchored: p.re_anchored,
            slot_error_us: p.slot_errors.percentiles(),
        }),
        bus_events: bus_summary.bus_events.examples(),
        bus_event_counts: bus_summary.bus_events.counts(),
        breakdown_us: bus_summary.breakdown_us.clone(),
    });
    if let Some(dir) = &run_options.out_dir {
        output::write_summary(dir, &summary).map_err(|source| ServiceError::Output {
            path: dir.join(output::SUMMARY_FILE),
            source,
        })?;
    }
    Ok(RunResult {
        summary,
        out_dir: run_options.out_dir,
    })
}

/// Runs `law` as the controller service of a `K` plant until the plant finishes (its joint
/// count is the scenario's plant's).
pub fn run_controller<K: PlantKind>(
    scenario: &Scenario<K>,
    law: &mut dyn Law,
    bus: &BusConfig,
    options: &ControllerOptions,
) -> Result<ControllerSummary, ServiceError> {
    let joint_count = scenario.build_plant()?.joint_count();
    let session = bus.open(Role::Controller)?;
    let result = controller_service::run(&session, law, joint_count, options);
    let _ = session.close().wait();
    Ok(result?)
}

/// The law `law` (a law name of `K`) with the gains of `gains_toml` (the keys of a
/// `[controller]` table without `law`), with the scenario's model knowledge.
pub fn law_from_name<K: PlantKind>(
    scenario: &Scenario<K>,
    law: &str,
    gains_toml: Option<&str>,
) -> Result<Box<dyn Law>, ServiceError> {
    use serde::Deserialize;
    let mut table: toml::Table = match gains_toml {
        Some(text) => toml::from_str(text).map_err(|e| ServiceError::Spec(e.to_string()))?,
        None => toml::Table::new(),
    };
    table.insert("law".into(), toml::Value::String(law.into()));
    let spec =
        K::ControllerSpec::deserialize(toml::Value::Table(table)).map_err(|e| ServiceError::Spec(e.to_string()))?;
    K::build_law_from_spec(scenario, &spec).map_err(|e| ServiceError::Spec(e.to_string()))
}

/// The plant's answer to a swap request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SwapAnswer {
    /// The controller answers from state `k` on (`controller_activated`, or a state addressed
    /// to it: it was active already).
    Accepted { k: u64 },
    /// The plant did not carry it out at step `k` (`swap_refused`).
    Refused { k: u64, detail: String },
}

/// What a [`Watch`] hears.
#[derive(Debug, Clone)]
pub enum Heard {
    Event(Event),
    /// The `k` and addressee of a state (the rest is not decoded).
    State(StateAddress),
}

/// The `k` and addressee of a state.
#[derive(Debug, Clone, serde::Deserialize)]
pub struct StateAddress {
    pub k: u64,
    pub active_controller: String,
}

/// An observer of a session on a session of its own: the events and the states' `k` and
/// addressee, in arrival order (`handsim swap` waiting for the plant's answer, `handsim
/// conformance` watching a run's progress). It publishes nothing.
pub struct Watch {
    hear: std::sync::mpsc::Receiver<Heard>,
    _subscribers: [zenoh::pubsub::Subscriber<()>; 2],
    session: zenoh::Session,
}

impl Watch {
    /// Opens a session on `bus` (as a controller would) and subscribes to the events and
    /// states of `session_name`.
    pub fn open(bus: &BusConfig, session_name: &str) -> Result<Self, BusError> {
        let session = bus.open(Role::Controller)?;
        let (heard, hear) = std::sync::mpsc::channel();
        let event_sub = {
            let heard = heard.clone();
            session
                .declare_subscriber(keys::event(session_name))
                .callback(move |sample| {
                    if let Ok(event) = decode::<Event>(&sample.payload().to_bytes()) {
                        let _ = heard.send(Heard::Event(event));
                    }
                })
                .wait()
                .map_err(BusError::zenoh)?
        };
        let state_sub = session
            .declare_subscriber(keys::state(session_name))
            .callback(move |sample| {
                if let Ok(state) = decode::<StateAddress>(&sample.payload().to_bytes()) {
                    let _ = heard.send(Heard::State(state));
                }
            })
            .wait()
            .map_err(BusError::zenoh)?;
        Ok(Self {
            hear,
            _subscribers: [event_sub, state_sub],
            session,
        })
    }

    /// The next thing heard within `timeout`.
    pub fn next(&self, timeout: Duration) -> Option<Heard> {
        self.hear.recv_timeout(timeout).ok()
    }

    /// Forgets what was heard so far.
    pub fn drain(&self) {
        while self.hear.try_recv().is_ok() {}
    }

    /// Waits up to `timeout` for a state with `k ≥ at_least` ⇒ its `k`; a `run_finished` first
    /// is an error naming its step.
    pub fn state_at_least(&self, at_least: u64, timeout: Duration) -> Result<u64, BusError> {
        let give_up = Instant::now() + timeout;
        loop {
            match self.next(give_up.saturating_duration_since(Instant::now())) {
                Some(Heard::State(StateAddress { k, .. })) if k >= at_least => return Ok(k),
                Some(Heard::Event(Event::RunFinished { k, .. })) => {
                    return Err(BusError::Protocol(format!(
                        "the run finished at step {k}, before state {at_least}"
                    )))
                }
                Some(_) => {}
                None => {
                    return Err(BusError::Timeout(format!(
                        "no state {at_least} or later within {timeout:?}"
                    )))
                }
            }
        }
    }

    /// Its session (e.g. to publish a request whose answer it hears).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }
}

impl Drop for Watch {
    fn drop(&mut self) {
        let _ = self.session.close().wait();
    }
}

/// Asks the plant of `session_name` to make `controller_id` active at the next step boundary
/// and waits for its answer. Waits (up to `connect_timeout`) for the plant's subscriber so
/// that the request is not lost, then up to `answer_timeout` for `controller_activated` or
/// `swap_refused` naming `controller_id`, or a state addressed to it; the event and state
/// subscribers are declared before the request goes out, so the answer cannot be missed.
pub fn request_swap(
    bus: &BusConfig,
    session_name: &str,
    controller_id: &str,
    connect_timeout: Duration,
    answer_timeout: Duration,
) -> Result<SwapAnswer, ServiceError> {
    let watch = Watch::open(bus, session_name)?;
    let session = watch.session();
    let result = (|| {
        // Declared after the subscribers, so the answer cannot be missed.
        let publisher = session
            .declare_publisher(keys::control_active(session_name))
            .encoding(ENCODING)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(BusError::zenoh)?;
        let give_up = Instant::now() + connect_timeout;
        while !publisher.matching_status().wait().map_err(BusError::zenoh)?.matching() {
            if Instant::now() >= give_up {
                return Err(BusError::Timeout(format!(
                    "no plant listens on {} within {connect_timeout:?}",
                    keys::control_active(session_name)
                )));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        // What was heard before the request is no answer to it.
        watch.drain();
        let request = ActivateRequest {
            controller_id: controller_id.into(),
        };
        publisher.put(encode(&request)?).wait().map_err(BusError::zenoh)?;
        let give_up = Instant::now() + answer_timeout;
        loop {
            let left = give_up.saturating_duration_since(Instant::now());
            let Some(heard) = watch.next(left) else {
                return Err(BusError::Timeout(format!(
                    "the plant of session {session_name:?} did not answer the swap to {controller_id:?} within \
                     {answer_timeout:?} (neither controller_activated nor swap_refused)"
                )));
            };
            match heard {
                Heard::Event(Event::ControllerActivated { controller_id: id, k }) if id == controller_id => {
                    return Ok(SwapAnswer::Accepted { k })
                }
                Heard::Event(Event::SwapRefused {
                    controller_id: id,
                    k,
                    detail,
                }) if id == controller_id => return Ok(SwapAnswer::Refused { k, detail }),
                Heard::State(StateAddress { k, active_controller }) if active_controller == controller_id => {
                    return Ok(SwapAnswer::Accepted { k })
                }
                _ => {}
            }
        }
    })();
    Ok(result?)
}
