//! The plant service: description, controller discovery, and the lockstep loop.
//!
//! ```text
//! declare: command subscriber, liveliness subscriber (history on), swap-request subscriber,
//!          description queryable, publishers (CongestionControl::Block, reliable), and the
//!          plant's own liveliness token (handsim/<s>/plant)
//! publish Description every `description_period` until a controller's token appears
//!   (the one named in `controller`, else the first), and the state publisher matches it
//!   (and, first, until every controller of `wait_for` is live)
//! publish GroundTruth 0, then for k = 0, 1, …, steps:
//!   with a real-time factor, wait for the wall-clock slot of state k (`pacing.rs`)
//!   publish State k (active_controller = the active id)
//!   the previous step's by-products, while the controller computes: plant Events of step k,
//!     GroundTruth k (only while someone subscribes to it), on_step(report k-1, command k-1)
//!   wait for a valid Command k from the active controller (wall-clock `deadline`);
//!     every other input is handled meanwhile: bad commands rejected (Event), tokens
//!     joining/leaving (Event), swap requests (applied at the next step boundary)
//!   if k = steps: on_step(report k, command k), stop (the last command is recorded, not
//!     applied, as `handsim sim` does)
//!   plant.step(period, torques)
//! publish Event::RunFinished; wait (≤ `linger`) for the controllers to leave
//! ```
//!
//! Faults — the active controller's token disappears, or it misses the deadline — follow
//! [`FaultPolicy`]: `Pause` (default) publishes `run_paused` and waits for a *new* controller
//! token, a swap request naming a live controller, or (after a missed deadline) the late
//! command itself, then resumes at the same `k` (the state is re-published with the new
//! active id); `Abort` ends the run with `run_finished {aborted}`; `Hold` publishes
//! `run_paused` (detail `holding …`), drops the active controller and keeps stepping with the
//! last accepted torque (zeros before the first), states published with an empty active id,
//! until a *new* controller token or a swap request naming a live controller activates it
//! (`run_resumed`); `Fallback(id)` activates `id` at the same `k` if it is live (and, should
//! it fail too, falls back to `Pause`), else behaves as `Pause`.
//!
//! Identity: every state carries `Description::instance`, random per run ([`new_instance`]),
//! so that controllers tell the plant's states from those another peer publishes on the key;
//! every `command_rejected` event names the rejected command's `controller_id` and
//! `instance`, so that its sender recognises its own rejection.
//!
//! Processes: a controller's liveliness token names its id and its instance
//! (`handsim/<s>/controllers/<id>/<instance>`, the instance its commands carry), so two
//! processes claiming one id are two tokens (`membership.rs`). Activation picks an *id*; the
//! first valid command for the awaited step that comes with a live token of its instance
//! *binds* the id to that process (until the next activation). Under the active id, a command
//! of an instance without a token is rejected `no_token`, and once bound, one of another
//! instance `duplicate_id`. A token alone never binds: a new token under the active, unbound
//! id has the awaited state re-published, so that a controller that subscribed after it went
//! out can answer it (an impostor's token declared first cannot block the run). The bound
//! process's token leaving is the active controller leaving (the fault policy applies), even
//! while another process still holds a token under the id.
//!
//! Intrusions: a subscriber per plant key (description, state, event, ground truth) that hears
//! only other processes counts what they publish there ([`RunSummary::intrusions`]). A state
//! under this plant's own instance from another process is an impersonation that controllers
//! cannot detect: the run stops (`run_finished {aborted}`, naming it) before the next command is
//! applied.
//!
//! Detection time: a controller process that exits or is killed closes its TCP link, and its
//! token's deletion reaches the plant within milliseconds (measured: see the tests); a hung
//! controller (SIGSTOP, deadlock) keeps its link alive until the Zenoh link lease expires
//! (`transport/link/tx/lease`, 10 s by default), so the wall-clock `deadline` is what bounds
//! detection: at most `deadline` after State k was published.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use handsim_schemas::{keys, ActivateRequest, Command, Description, Event, FinishReason, RejectReason, Sensors};
use zenoh::bytes::ZBytes;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::sample::{Locality, SampleKind};
use zenoh::{Session, Wait};

use handsim_run::digest::{kind_of, EventDigest};
use handsim_scenario::{RecordedReport, SimPlant};
use handsim_wire::codec::{decode, encode, ENCODING};

use crate::breakdown::{Breakdown, Stage};
use crate::inbox::{Inbox, WaitStrategy};
use crate::membership::{Membership, Token};
use crate::pacing::{Pacer, PacingSummary};
use crate::stats::LatencyRecord;
use crate::BusError;

/// A fresh plant instance id (32 hex digits) for one run's [`Description::instance`]: std's
/// hasher keys are random per process and per `RandomState`, which gives 128 random bits
/// without a dependency; the clock is mixed in so that runs differ even if they did not.
pub fn new_instance() -> String {
    use std::hash::{BuildHasher, Hasher};
    let now_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let word = || {
        let mut hasher = std::collections::hash_map::RandomState::new().build_hasher();
        hasher.write_u128(now_ns);
        hasher.finish()
    };
    format!("{:016x}{:016x}", word(), word())
}

/// What to do when the active controller disappears or misses the deadline.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum FaultPolicy {
    /// Wait for a controller (a new token, a swap request, or the late command), then continue.
    #[default]
    Pause,
    /// End the run cleanly (`run_finished {aborted}`).
    Abort,
    /// Keep stepping with the last accepted torque until a new controller (a new token or a
    /// swap request) takes over.
    Hold,
    /// Activate this live controller at the same step; if it is not live, as `Pause`.
    Fallback(String),
}

impl std::str::FromStr for FaultPolicy {
    type Err = String;
    /// `pause`, `hold`, `abort` or `fallback:ID`.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "pause" => Ok(Self::Pause),
            "hold" => Ok(Self::Hold),
            "abort" => Ok(Self::Abort),
            _ => match s.strip_prefix("fallback:") {
                Some(id) if keys::is_valid_name(id) => Ok(Self::Fallback(id.into())),
                Some(id) => Err(format!("invalid fallback controller id {id:?}")),
                None => Err(format!(
                    "unknown fault policy {s:?} (pause, hold, abort or fallback:ID)"
                )),
            },
        }
    }
}

impl std::fmt::Display for FaultPolicy {
    /// What [`str::parse`] reads back.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Pause => f.write_str("pause"),
            Self::Hold => f.write_str("hold"),
            Self::Abort => f.write_str("abort"),
            Self::Fallback(id) => write!(f, "fallback:{id}"),
        }
    }
}

#[derive(Debug, Clone)]
pub struct PlantOptions {
    /// Session name (second key chunk).
    pub session: String,
    pub scenario: String,
    pub control_period_ns: u64,
    /// Control steps to run (the last state published is `steps`).
    pub steps: u64,
    pub sensors: Sensors,
    pub wait: WaitStrategy,
    /// Wall-clock time the active controller has to answer a state.
    pub deadline: Duration,
    pub on_fault: FaultPolicy,
    /// The controller to activate first; `None`: the first token to appear.
    pub controller: Option<String>,
    /// How long to wait for the first controller.
    pub start_timeout: Duration,
    /// Re-publication period of the description until a controller is active.
    pub description_period: Duration,
    /// How long a pause may last before the run is aborted (`None`: for ever).
    pub pause_timeout: Option<Duration>,
    /// After `run_finished`, how long to wait for the controllers to leave.
    pub linger: Duration,
    /// Publish without batching (Zenoh `express`).
    pub express: bool,
    /// Scheduled swaps `(time_ns, controller id)`: at the first step boundary at or after
    /// `time_ns`, the controller becomes active if it is live (the scenario's `[[schedule]]`).
    pub schedule: Vec<(u64, String)>,
    /// Controllers that must all be live before step 0 (those a schedule names).
    pub wait_for: Vec<String>,
    /// Hold each period to its wall-clock slot at this multiple of real time ([`Pacer`]);
    /// `None`: as fast as possible.
    pub real_time_factor: Option<f64>,
    /// Time the lockstep's stages ([`RunSummary::breakdown_us`]).
    pub breakdown: bool,
}

impl Default for PlantOptions {
    fn default() -> Self {
        Self {
            session: keys::DEFAULT_SESSION.into(),
            scenario: String::new(),
            control_period_ns: 1_000_000,
            steps: 1000,
            sensors: Sensors::default(),
            wait: WaitStrategy::Block,
            deadline: Duration::from_secs(1),
            on_fault: FaultPolicy::Pause,
            controller: None,
            start_timeout: Duration::from_secs(30),
            description_period: Duration::from_millis(500),
            pause_timeout: None,
            linger: Duration::from_secs(2),
            express: true,
            schedule: Vec::new(),
            wait_for: Vec::new(),
            real_time_factor: None,
            breakdown: false,
        }
    }
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// Control steps taken (= final `k`).
    pub steps: u64,
    pub reason: FinishReason,
    /// Rejected commands by reason kind (`wrong_step`, `not_active`, …).
    pub rejected: BTreeMap<&'static str, u64>,
    pub deadline_misses: u64,
    /// Messages other processes published on the plant's own keys (description, state,
    /// event, ground truth), by key suffix; only keys that saw any.
    pub intrusions: BTreeMap<String, u64>,
    /// Per accepted command: wall time from publishing State k to dequeuing Command k.
    pub round_trips: LatencyRecord,
    /// Wall time of the lockstep loop (first State to last GroundTruth).
    pub lockstep_wall: Duration,
    /// What real-time pacing did (`None`: not paced).
    pub pacing: Option<PacingSummary>,
    /// The bus events published (joins, activations, pauses, rejections…): counted by kind,
    /// the first and last of each kept — a flood of bad commands cannot grow it.
    pub bus_events: EventDigest<Event>,
    /// With [`PlantOptions::breakdown`]: the mean time of each lockstep stage, µs.
    pub breakdown_us: BTreeMap<String, f64>,
}

impl RunSummary {
    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }
    pub fn steps_per_s(&self) -> f64 {
        self.steps as f64 / self.lockstep_wall.as_secs_f64().max(1e-12)
    }
}

/// Publications of other processes on the plant's own keys, counted by one subscriber per key
/// that hears only remote origins (the plant's own puts are local): for the summary.
#[derive(Default)]
struct Intrusions {
    counts: [AtomicU64; 4],
    /// States another process published under this plant's instance: a controller cannot tell
    /// them from the plant's, so the run cannot be trusted.
    impersonations: AtomicU64,
}

impl Intrusions {
    /// The plant's keys; `ground_truth` stands for the plant kind's ground truth key.
    const KEYS: [&'static str; 4] = [keys::DESCRIPTION, keys::STATE, keys::EVENT, keys::GROUND_TRUTH];
    const STATE: usize = 1;

    /// Counts a publication of another process on key `KEYS[n]` (`payload`: its bytes).
    fn count(&self, n: usize, payload: &[u8], plant_instance: &str) {
        self.counts[n].fetch_add(1, Ordering::Relaxed);
        if n == Self::STATE && decode::<InstanceOnly>(payload).is_ok_and(|s| s.instance == plant_instance) {
            self.impersonations.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Why the run cannot go on, once another process has published states under this
    /// plant's instance.
    fn impersonation(&self, plant_instance: &str) -> Option<String> {
        let n = self.impersonations.load(Ordering::Relaxed);
        (n > 0).then(|| {
            format!(
                "another process published {n} state(s) under this plant's instance {plant_instance}: its \
                 controllers cannot tell them from the plant's, so the run stops (impersonation)"
            )
        })
    }

    /// The counts so far, by key suffix (only the keys that saw an intrusion).
    fn counts(&self) -> BTreeMap<String, u64> {
        Self::KEYS
            .iter()
            .zip(&self.counts)
            .map(|(key, n)| (key.to_string(), n.load(Ordering::Relaxed)))
            .filter(|(_, n)| *n > 0)
            .collect()
    }
}

/// What marks a message as one of an instance's.
#[derive(serde::Deserialize)]
struct InstanceOnly {
    instance: String,
}

/// What the callbacks deliver to the loop.
enum Input {
    Command(Result<Command, String>),
    Joined(Token),
    Left(Token),
    Activate(Result<ActivateRequest, String>),
}

/// Why waiting for a command stopped without one.
enum Fault {
    Left(String),
    Deadline(String),
}

pub struct PlantService {
    options: PlantOptions,
    description: Description,
    inbox: Arc<Inbox<Input>>,
    /// The stages' timing (off unless [`PlantOptions::breakdown`]).
    breakdown: Arc<Breakdown>,
    state_pub: Publisher<'static>,
    ground_truth_pub: Publisher<'static>,
    /// Someone subscribes to the ground truth (kept by a matching listener): without one, it
    /// is neither built nor encoded.
    ground_truth_wanted: Arc<AtomicBool>,
    event_pub: Publisher<'static>,
    description_pub: Publisher<'static>,
    _command_sub: zenoh::pubsub::Subscriber<()>,
    _liveliness_sub: zenoh::pubsub::Subscriber<()>,
    _plant_token: zenoh::liveliness::LivelinessToken,
    _activate_sub: zenoh::pubsub::Subscriber<()>,
    _queryable: zenoh::query::Queryable<()>,
    /// Live controller processes, in order of appearance.
    live: Membership,
    active: Option<String>,
    /// A swap to apply at the next step boundary.
    pending_swap: Option<String>,
    /// The instance of the process that drives the active id: after each activation, the
    /// first valid command that comes with a live token of its instance binds it.
    bound_instance: Option<String>,
    /// The last state published (its `k` and bytes): re-published to a process that joins
    /// under the active, unbound id, which subscribed after it went out.
    last_state: Option<(u64, ZBytes)>,
    /// Publications of other processes on the plant's own keys, by key suffix.
    intrusions: Arc<Intrusions>,
    _intrusion_subs: Vec<zenoh::pubsub::Subscriber<()>>,
    /// Policy `hold` in force: the controller processes live when it began (they do not end it).
    holding: Option<Membership>,
    /// Why a fault policy stopped the run (the `aborted` detail).
    stop_detail: Option<String>,
    summary: RunSummary,
}

impl PlantService {
    /// Declares everything on `session`. Nothing is published yet. `description.instance` is
    /// this run's (see [`new_instance`]); every state is stamped with it.
    pub fn new(session: &Session, description: Description, options: PlantOptions) -> Result<Self, BusError> {
        if !keys::is_valid_name(&options.session) {
            return Err(BusError::Protocol(format!(
                "invalid session name {:?}",
                options.session
            )));
        }
        if description.instance.is_empty() {
            return Err(BusError::Protocol(format!(
                "the description of scenario {:?} has no instance (see plant_service::new_instance)",
                description.scenario
            )));
        }
        let s = &options.session;
        let breakdown = Arc::new(Breakdown::new(options.breakdown));
        let inbox = Arc::new(Inbox::stamped(options.wait, options.breakdown));
        let publisher = |key: String| {
            session
                .declare_publisher(key)
                .encoding(ENCODING)
                .congestion_control(CongestionControl::Block)
                .express(options.express)
                .wait()
                .map_err(BusError::zenoh)
        };
        let state_pub = publisher(keys::state(s))?;
        let ground_truth_pub = publisher(keys::ground_truth_of(description.space, s))?;
        let ground_truth_wanted = Arc::new(AtomicBool::new(false));
        {
            let wanted = ground_truth_wanted.clone();
            ground_truth_pub
                .matching_listener()
                .callback(move |status| wanted.store(status.matching(), Ordering::Relaxed))
                .background()
                .wait()
                .map_err(BusError::zenoh)?;
        }
        let event_pub = publisher(keys::event(s))?;
        let description_pub = publisher(keys::description(s))?;

        let subscriber = |key: String, to_input: fn(&[u8]) -> Input| {
            let (inbox, breakdown) = (inbox.clone(), breakdown.clone());
            session
                .declare_subscriber(key)
                .callback(move |sample| {
                    let start = breakdown.now();
                    let input = to_input(&sample.payload().to_bytes());
                    breakdown.lap(Stage::Decode, start);
                    inbox.push(input)
                })
                .wait()
                .map_err(BusError::zenoh)
        };
        let command_sub = subscriber(keys::command(s), |bytes| Input::Command(decode(bytes)))?;
        let activate_sub = subscriber(keys::control_active(s), |bytes| Input::Activate(decode(bytes)))?;
        let liveliness_sub = {
            let inbox = inbox.clone();
            let session_name = s.clone();
            session
                .liveliness()
                .declare_subscriber(keys::controller_tokens(s))
                .history(true)
                .callback(move |sample| {
                    let Some((id, instance)) = keys::controller_of_token(&session_name, sample.key_expr().as_str())
                    else {
                        return;
                    };
                    let token = Token {
                        id: id.to_string(),
                        instance: instance.to_string(),
                    };
                    inbox.push(match sample.kind() {
                        SampleKind::Put => Input::Joined(token),
                        SampleKind::Delete => Input::Left(token),
                    })
                })
                .wait()
                .map_err(BusError::zenoh)?
        };
        let queryable = {
            let bytes = encode(&description)?;
            let key = keys::description(s);
            session
                .declare_queryable(keys::description(s))
                .callback(move |query| {
                    let _ = query.reply(key.clone(), bytes.clone()).encoding(ENCODING).wait();
                })
                .wait()
                .map_err(BusError::zenoh)?
        };
        let intrusions = Arc::new(Intrusions::default());
        let intrusion_subs = Intrusions::KEYS
            .iter()
            .enumerate()
            .map(|(n, suffix)| {
                let (intrusions, instance) = (intrusions.clone(), description.instance.clone());
                let suffix = match *suffix {
                    keys::GROUND_TRUTH => keys::ground_truth_suffix(description.space),
                    other => other,
                };
                session
                    .declare_subscriber(format!("{}/{s}/{suffix}", keys::ROOT))
                    .allowed_origin(Locality::Remote)
                    .callback(move |sample| intrusions.count(n, &sample.payload().to_bytes(), &instance))
                    .wait()
                    .map_err(BusError::zenoh)
            })
            .collect::<Result<Vec<_>, _>>()?;
        // Controllers and recorders watch it to notice a plant that died.
        let plant_token = session
            .liveliness()
            .declare_token(keys::plant_token(s))
            .wait()
            .map_err(BusError::zenoh)?;
        Ok(Self {
            options,
            description,
            inbox,
            breakdown,
            _plant_token: plant_token,
            state_pub,
            ground_truth_pub,
            ground_truth_wanted,
            event_pub,
            description_pub,
            _command_sub: command_sub,
            _liveliness_sub: liveliness_sub,
            _activate_sub: activate_sub,
            _queryable: queryable,
            live: Membership::default(),
            active: None,
            pending_swap: None,
            bound_instance: None,
            last_state: None,
            intrusions,
            _intrusion_subs: intrusion_subs,
            holding: None,
            stop_detail: None,
            summary: RunSummary {
                steps: 0,
                reason: FinishReason::Completed,
                rejected: BTreeMap::new(),
                deadline_misses: 0,
                intrusions: BTreeMap::new(),
                pacing: None,
                round_trips: LatencyRecord::default(),
                lockstep_wall: Duration::ZERO,
                bus_events: EventDigest::default(),
                breakdown_us: BTreeMap::new(),
            },
        })
    }

    pub fn description(&self) -> &Description {
        &self.description
    }

    /// Runs the lockstep to the end (or to a fault policy's stop). `on_step` sees every
    /// report with the accepted command answering it, k = 0 … steps (recording hook, called
    /// on the lockstep thread: keep it cheap).
    pub fn run<P: SimPlant>(
        mut self,
        plant: &mut P,
        mut on_step: impl FnMut(&P::Report, &Command),
    ) -> Result<RunSummary, BusError> {
        let joint_count = plant.joint_count();
        if joint_count != self.description.joint_count as usize || P::SPACE != self.description.space {
            return Err(BusError::Protocol(format!(
                "description ({} joints, {:?}) and plant ({joint_count} joints, {:?}) disagree",
                self.description.joint_count,
                self.description.space,
                P::SPACE
            )));
        }
        let mut k = plant.report().step();
        self.wait_for_first_controller(k)?;
        let start = Instant::now();
        let mut torques = vec![0.0; joint_count];
        if self.ground_truth_wanted.load(Ordering::Relaxed) {
            self.put(&self.ground_truth_pub, &plant.ground_truth(&torques, None))?;
        }
        // Report k-1 and command k-1, handled once State k is out (off the lockstep's path).
        let mut previous: Option<(P::Report, Command)> = None;
        let mut pacer = (self.options.real_time_factor).map(|x| Pacer::new(self.options.control_period_ns, x));
        let reason = loop {
            if k > self.options.steps {
                break FinishReason::Completed;
            }
            if let Some(pacer) = &mut pacer {
                pacer.wait_for_slot(k);
            }
            let now_ns = plant.report().time_ns();
            if let Some(i) = self.options.schedule.iter().position(|(t, _)| *t <= now_ns) {
                let (_, id) = self.options.schedule.remove(i);
                self.pending_swap = Some(id);
            }
            if let Some(id) = self.pending_swap.take() {
                if self.active.as_deref() == Some(&id) {
                    // Already active: nothing to do.
                } else if self.live.is_live(&id) {
                    self.activate(id, k)?;
                } else {
                    let detail = format!("no live controller {id:?} (live: {:?})", self.live.ids());
                    self.publish_event(Event::SwapRefused {
                        controller_id: id,
                        k,
                        detail,
                    })?;
                }
            }
            let outcome = if self.holding.is_some() {
                self.step_outputs(plant, previous.take(), &mut on_step)?;
                self.hold_step(k, plant, &torques)?
            } else {
                let active = self.active.clone().expect("a controller is active in lockstep");
                let published = Instant::now();
                self.put_state(plant, &active)?;
                let by_products = self.breakdown.now();
                self.step_outputs(plant, previous.take(), &mut on_step)?;
                let waiting = self.breakdown.lap(Stage::ByProducts, by_products);
                let outcome = self.await_command(k, published, Some(published + self.options.deadline))?;
                self.breakdown.lap(Stage::AwaitCommand, waiting);
                outcome
            };
            let command = match outcome {
                Ok(command) => command,
                Err(fault) => match self.handle_fault(fault, k, plant, &torques)? {
                    Some(command) => command,
                    None => {
                        let detail = self.stop_detail.take().unwrap_or_else(|| "fault policy abort".into());
                        break FinishReason::Aborted { detail };
                    }
                },
            };
            // A command answering a forged state reaches the plant after the forgery did (it
            // is counted first), so checking here stops the run before it is applied.
            // The command is not recorded: it may answer a forgery.
            if let Some(detail) = self.intrusions.impersonation(&self.description.instance) {
                break FinishReason::Aborted { detail };
            }
            if k == self.options.steps {
                on_step(plant.report(), &command);
                break FinishReason::Completed;
            }
            torques.copy_from_slice(&command.torques_nm);
            let report = plant.report().clone();
            let stepping = self.breakdown.now();
            let advanced = plant.advance(self.options.control_period_ns, &torques);
            self.breakdown.lap(Stage::PlantStep, stepping);
            match advanced {
                Ok(()) => k = plant.report().step(),
                Err(detail) => {
                    on_step(&report, &command);
                    break FinishReason::PlantError { detail };
                }
            }
            previous = Some((report, command));
        };
        self.summary.lockstep_wall = start.elapsed();
        self.summary.steps = k;
        self.summary.reason = reason.clone();
        self.summary.intrusions = self.intrusions.counts();
        self.summary.pacing = pacer.map(|p| p.summary());
        self.summary.breakdown_us = self.breakdown.means_us();
        self.publish_event(Event::RunFinished { k, reason })?;
        self.linger();
        Ok(self.summary)
    }

    /// The by-products of the step from `previous` to the plant's current state: its plant
    /// events, its ground truth (when wanted) and the recording hook of `previous`.
    fn step_outputs<P: SimPlant>(
        &mut self,
        plant: &P,
        previous: Option<(P::Report, Command)>,
        on_step: &mut impl FnMut(&P::Report, &Command),
    ) -> Result<(), BusError> {
        let Some((report, command)) = previous else {
            return Ok(());
        };
        for e in plant.events() {
            self.publish_event(e)?;
        }
        if self.ground_truth_wanted.load(Ordering::Relaxed) {
            let gt = plant.ground_truth(&command.torques_nm, Some(&command));
            self.put(&self.ground_truth_pub, &gt)?;
        }
        on_step(&report, &command);
        Ok(())
    }

    /// Publishes State k of `plant`, addressed to `active_controller`, stamped with this run's
    /// instance.
    fn put_state(&mut self, plant: &impl SimPlant, active_controller: &str) -> Result<(), BusError> {
        let encoding = self.breakdown.now();
        let mut state = plant.state(self.options.sensors, active_controller);
        state.instance.clone_from(&self.description.instance);
        // Reference-counted: keeping it for a re-publication copies nothing.
        let bytes = ZBytes::from(encode(&state)?);
        let publishing = self.breakdown.lap(Stage::EncodeState, encoding);
        self.state_pub.put(bytes.clone()).wait().map_err(BusError::zenoh)?;
        self.breakdown.lap(Stage::PublishState, publishing);
        self.last_state = Some((state.k, bytes));
        Ok(())
    }

    fn put<T: serde::Serialize>(&self, publisher: &Publisher<'static>, message: &T) -> Result<(), BusError> {
        publisher.put(encode(message)?).wait().map_err(BusError::zenoh)
    }

    fn publish_event(&mut self, event: Event) -> Result<(), BusError> {
        self.put(&self.event_pub, &event)?;
        if event.is_bus_event() {
            let kind = kind_of(&serde_json::to_value(&event).unwrap_or_default());
            self.summary.bus_events.push(&kind, event);
        }
        Ok(())
    }

    fn activate(&mut self, id: String, k: u64) -> Result<(), BusError> {
        self.active = Some(id.clone());
        self.bound_instance = None;
        self.holding = None;
        self.publish_event(Event::ControllerActivated { controller_id: id, k })
    }

    /// Rejects `command` (`None`: undecodable), naming its id and instance so that its sender
    /// recognises its own rejection.
    fn reject(&mut self, command: Option<Command>, k: u64, reason: RejectReason) -> Result<(), BusError> {
        *self.summary.rejected.entry(reason.kind()).or_default() += 1;
        let (controller_id, instance) = command.map_or((None, None), |c| (Some(c.controller_id), c.instance));
        self.publish_event(Event::CommandRejected {
            controller_id,
            instance,
            k,
            reason,
        })
    }

    /// Why `command` cannot answer state `k`, if it cannot.
    fn check(&self, command: &Command, k: u64) -> Option<RejectReason> {
        let active = self.active.as_deref().unwrap_or("");
        if command.controller_id != active {
            return Some(RejectReason::NotActive { active: active.into() });
        }
        match (&self.bound_instance, &command.instance) {
            (Some(bound), Some(instance)) if bound == instance => {}
            (Some(_), _) => return Some(RejectReason::DuplicateId),
            (None, Some(instance)) if self.live.holds(active, instance) => {}
            (None, _) => return Some(RejectReason::NoToken),
        }
        if command.k != k {
            return Some(RejectReason::WrongStep {
                expected: k,
                got: command.k,
            });
        }
        let expected = self.description.joint_count;
        if command.torques_nm.len() != expected as usize {
            return Some(RejectReason::WrongLength {
                expected,
                got: command.torques_nm.len().min(u32::MAX as usize) as u32,
            });
        }
        command
            .torques_nm
            .iter()
            .position(|t| !t.is_finite())
            .map(|index| RejectReason::NonFinite { index: index as u32 })
    }

    /// A swap request for `id` while no controller answers (a pause, a hold): `id` if it is
    /// live, else refused (`swap_refused`, so that the requester hears an answer).
    fn live_or_refused(&mut self, id: String, k: u64) -> Result<Option<String>, BusError> {
        if self.live.is_live(&id) {
            return Ok(Some(id));
        }
        let detail = format!("no live controller {id:?} (live: {:?})", self.live.ids());
        self.publish_event(Event::SwapRefused {
            controller_id: id,
            k,
            detail,
        })?;
        Ok(None)
    }

    /// `command` (valid for the awaited step) binds the active id to its process, if unbound.
    fn bind(&mut self, command: &Command) {
        if self.bound_instance.is_none() {
            self.bound_instance.clone_from(&command.instance);
        }
    }

    /// Handles one non-command input (tokens, swap requests); `Some(fault)` when the active
    /// controller left: the bound process's token went, or the id's last token while unbound.
    fn handle_membership(&mut self, input: Input, k: u64) -> Result<Option<Fault>, BusError> {
        match input {
            Input::Joined(token) => {
                if self.live.join(token.clone()) {
                    let Token { id, instance } = token;
                    self.publish_event(Event::ControllerJoined {
                        controller_id: id,
                        instance,
                        k,
                    })?;
                }
            }
            Input::Left(token) => {
                if self.live.leave(&token) {
                    let Token { id, instance } = token;
                    let active = self.active.as_deref() == Some(&id);
                    let fault = active
                        && match &self.bound_instance {
                            Some(bound) => *bound == instance,
                            None => !self.live.is_live(&id),
                        };
                    self.publish_event(Event::ControllerLeft {
                        controller_id: id.clone(),
                        instance,
                        k,
                    })?;
                    if fault {
                        return Ok(Some(Fault::Left(id)));
                    }
                }
            }
            Input::Activate(Ok(request)) => {
                // Applied at the next step boundary if the controller is live then.
                self.pending_swap = Some(request.controller_id);
            }
            Input::Activate(Err(_)) | Input::Command(_) => {}
        }
        Ok(None)
    }

    /// Waits for a valid command `k` from the active controller until `deadline`.
    fn await_command(
        &mut self,
        k: u64,
        published: Instant,
        deadline: Option<Instant>,
    ) -> Result<Result<Command, Fault>, BusError> {
        loop {
            let Some((input, pushed)) = self.inbox.pop_stamped(deadline) else {
                let controller_id = self.active.clone().unwrap_or_default();
                let waited_ns = published.elapsed().as_nanos() as u64;
                self.summary.deadline_misses += 1;
                self.publish_event(Event::DeadlineMissed {
                    controller_id: controller_id.clone(),
                    k,
                    waited_ns,
                })?;
                return Ok(Err(Fault::Deadline(controller_id)));
            };
            match input {
                Input::Command(Ok(command)) => match self.check(&command, k) {
                    None => {
                        self.summary.round_trips.record(published.elapsed().as_nanos() as u64);
                        self.breakdown.lap(Stage::InboxHandoff, pushed);
                        self.bind(&command);
                        return Ok(Ok(command));
                    }
                    Some(reason) => self.reject(Some(command), k, reason)?,
                },
                Input::Command(Err(detail)) => self.reject(None, k, RejectReason::Undecodable { detail })?,
                other => {
                    // A token alone never binds: a process joining under the active, unbound id
                    // subscribed after state k went out, so it is handed the state again.
                    let newcomer = matches!(&other, Input::Joined(t)
                        if self.active.as_deref() == Some(&t.id) && self.bound_instance.is_none() && !self.live.contains(t));
                    if let Some(fault) = self.handle_membership(other, k)? {
                        return Ok(Err(fault));
                    }
                    if let Some((_, bytes)) = self.last_state.as_ref().filter(|(at, _)| newcomer && *at == k) {
                        self.state_pub.put(bytes.clone()).wait().map_err(BusError::zenoh)?;
                    }
                }
            }
        }
    }

    /// The held command answering state `k` (policy `hold`, no active controller).
    fn held(k: u64, torques: &[f64]) -> Command {
        Command {
            k,
            controller_id: String::new(),
            torques_nm: torques.to_vec(),
            instance: None,
            signals: Vec::new(),
        }
    }

    /// One step under policy `hold`: publishes state `k` with no active controller, handles
    /// what arrived meanwhile (without waiting), and either activates a new controller (a new
    /// token or a swap request for a live one) and waits for its command, or holds `torques`.
    fn hold_step(
        &mut self,
        k: u64,
        plant: &impl SimPlant,
        torques: &[f64],
    ) -> Result<Result<Command, Fault>, BusError> {
        self.put_state(plant, "")?;
        let mut candidate = self.pending_swap.take().filter(|id| self.live.is_live(id));
        while candidate.is_none() {
            let Some(input) = self.inbox.pop(Some(Instant::now())) else {
                break;
            };
            candidate = match input {
                Input::Command(Ok(command)) => {
                    let reason = RejectReason::NotActive { active: String::new() };
                    self.reject(Some(command), k, reason)?;
                    None
                }
                Input::Command(Err(detail)) => {
                    self.reject(None, k, RejectReason::Undecodable { detail })?;
                    None
                }
                Input::Joined(token) => {
                    let fresh = !self.holding.as_ref().is_some_and(|s| s.contains(&token));
                    let id = token.id.clone();
                    self.handle_membership(Input::Joined(token), k)?;
                    let wanted = self.options.controller.as_ref().is_none_or(|c| c == &id);
                    (fresh && wanted).then_some(id)
                }
                Input::Activate(Ok(request)) => self.live_or_refused(request.controller_id, k)?,
                other => {
                    self.handle_membership(other, k)?;
                    None
                }
            };
        }
        let Some(id) = candidate else {
            return Ok(Ok(Self::held(k, torques)));
        };
        self.holding = None;
        self.activate(id.clone(), k)?;
        self.publish_event(Event::RunResumed {
            k,
            controller_id: id.clone(),
        })?;
        let published = Instant::now();
        self.put_state(plant, &id)?;
        self.await_command(k, published, Some(published + self.options.deadline))
    }

    /// Applies the fault policy at state `k` ⇒ the command to continue with, or `None` to stop.
    fn handle_fault(
        &mut self,
        fault: Fault,
        k: u64,
        plant: &impl SimPlant,
        torques: &[f64],
    ) -> Result<Option<Command>, BusError> {
        let (failed, detail) = match &fault {
            Fault::Left(id) => (id.clone(), format!("controller {id} left")),
            Fault::Deadline(id) => (id.clone(), format!("controller {id} missed the deadline")),
        };
        match self.options.on_fault.clone() {
            FaultPolicy::Abort => {
                self.stop_detail = Some(format!("{detail} (fault policy abort)"));
                return Ok(None);
            }
            FaultPolicy::Hold => {
                self.active = None;
                self.bound_instance = None;
                let standby = self.live.clone();
                self.holding = Some(standby);
                let detail = format!("{detail}; holding the last torque");
                self.publish_event(Event::RunPaused { k, detail })?;
                return Ok(Some(Self::held(k, torques)));
            }
            FaultPolicy::Fallback(id) if id != failed && self.live.is_live(&id) => {
                let detail = format!("{detail}; falling back to {id}");
                self.publish_event(Event::RunPaused { k, detail })?;
                self.activate(id.clone(), k)?;
                self.publish_event(Event::RunResumed {
                    k,
                    controller_id: id.clone(),
                })?;
                let published = Instant::now();
                self.put_state(plant, &id)?;
                return match self.await_command(k, published, Some(published + self.options.deadline))? {
                    Ok(command) => Ok(Some(command)),
                    Err(fault) => self.handle_fault(fault, k, plant, torques),
                };
            }
            FaultPolicy::Pause | FaultPolicy::Fallback(_) => {}
        }
        if let Fault::Left(_) = fault {
            self.active = None;
        }
        self.publish_event(Event::RunPaused {
            k,
            detail: detail.clone(),
        })?;
        let paused = Instant::now();
        let give_up = self.options.pause_timeout.map(|t| paused + t);
        // Tokens present when the pause starts do not resume it: only a new one, a swap
        // request for a live controller, or the active controller's late command does.
        let standby = self.live.clone();
        loop {
            let Some(input) = self.inbox.pop(give_up) else {
                self.stop_detail = Some(format!("{detail}; pause timeout"));
                return Ok(None);
            };
            let candidate = match input {
                Input::Command(Ok(command)) if self.active.is_some() => match self.check(&command, k) {
                    None => {
                        self.bind(&command);
                        let id = command.controller_id.clone();
                        self.publish_event(Event::RunResumed { k, controller_id: id })?;
                        return Ok(Some(command));
                    }
                    Some(reason) => {
                        self.reject(Some(command), k, reason)?;
                        None
                    }
                },
                Input::Command(Ok(command)) => {
                    let reason = RejectReason::NotActive { active: String::new() };
                    self.reject(Some(command), k, reason)?;
                    None
                }
                Input::Command(Err(detail)) => {
                    self.reject(None, k, RejectReason::Undecodable { detail })?;
                    None
                }
                Input::Joined(token) => {
                    let fresh = !standby.contains(&token);
                    let id = token.id.clone();
                    self.handle_membership(Input::Joined(token), k)?;
                    let wanted = self.options.controller.as_ref().is_none_or(|c| c == &id);
                    (fresh && wanted).then_some(id)
                }
                Input::Activate(Ok(request)) => self.live_or_refused(request.controller_id, k)?,
                other => {
                    if let Some(Fault::Left(_)) = self.handle_membership(other, k)? {
                        self.active = None;
                    }
                    None
                }
            };
            if let Some(id) = candidate {
                self.activate(id.clone(), k)?;
                self.publish_event(Event::RunResumed {
                    k,
                    controller_id: id.clone(),
                })?;
                let published = Instant::now();
                self.put_state(plant, &id)?;
                match self.await_command(k, published, Some(published + self.options.deadline))? {
                    Ok(command) => return Ok(Some(command)),
                    Err(fault) => return self.handle_fault(fault, k, plant, torques),
                }
            }
        }
    }

    /// Publishes the description until the first controller is live (and matched), then
    /// activates it.
    fn wait_for_first_controller(&mut self, k: u64) -> Result<(), BusError> {
        let give_up = Instant::now() + self.options.start_timeout;
        let mut next_description = Instant::now();
        loop {
            if Instant::now() >= next_description {
                self.put(&self.description_pub, &self.description.clone())?;
                next_description = Instant::now() + self.options.description_period;
            }
            let chosen = match &self.options.controller {
                Some(name) => self.live.is_live(name).then(|| name.clone()),
                None => self.live.first_id().map(str::to_string),
            }
            .filter(|_| self.options.wait_for.iter().all(|w| self.live.is_live(w)));
            if let Some(id) = chosen {
                self.wait_for_state_subscriber(give_up)?;
                return self.activate(id, k);
            }
            if Instant::now() >= give_up {
                return Err(BusError::Timeout(format!(
                    "no controller appeared on {} within {:?}",
                    keys::controller_tokens(&self.options.session),
                    self.options.start_timeout
                )));
            }
            if let Some(input) = self.inbox.pop(Some(next_description.min(give_up))) {
                match input {
                    Input::Command(Ok(command)) => {
                        self.reject(Some(command), k, RejectReason::NotActive { active: String::new() })?
                    }
                    Input::Command(Err(detail)) => self.reject(None, k, RejectReason::Undecodable { detail })?,
                    other => {
                        self.handle_membership(other, k)?;
                    }
                }
            }
        }
    }

    /// A controller declares its state subscriber before its token, so this is normally
    /// immediate; it guards against State 0 being published to nobody (silently lost).
    fn wait_for_state_subscriber(&self, give_up: Instant) -> Result<(), BusError> {
        loop {
            let matching = self
                .state_pub
                .matching_status()
                .wait()
                .map_err(BusError::zenoh)?
                .matching();
            if matching {
                return Ok(());
            }
            if Instant::now() >= give_up {
                return Err(BusError::Timeout("no subscriber for the state".into()));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// After `run_finished`: give the controllers `linger` to receive it and leave.
    fn linger(&mut self) {
        let until = Instant::now() + self.options.linger;
        while !self.live.is_empty() {
            match self.inbox.pop(Some(until)) {
                Some(Input::Left(token)) => {
                    self.live.leave(&token);
                }
                Some(_) => {}
                None => break,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::FaultPolicy;

    #[test]
    fn fault_policies_parse_and_print_back() {
        for text in ["pause", "hold", "abort", "fallback:pd2"] {
            assert_eq!(text.parse::<FaultPolicy>().map(|p| p.to_string()), Ok(text.into()));
        }
        assert_eq!("pause".parse(), Ok(FaultPolicy::Pause));
        assert_eq!("hold".parse(), Ok(FaultPolicy::Hold));
        assert_eq!("abort".parse(), Ok(FaultPolicy::Abort));
        assert_eq!("fallback:pd2".parse(), Ok(FaultPolicy::Fallback("pd2".into())));
        assert!("fallback:".parse::<FaultPolicy>().is_err());
        assert!("fallback:a/b".parse::<FaultPolicy>().is_err());
        assert!("stop".parse::<FaultPolicy>().is_err());
    }
}
