//! Replaying a recorded run: [`verify`] re-simulates it bit for bit, for every plant kind, and
//! checks that the log holds everything the run published.
//!
//! **Verification.** From the scenario attached to the log, the plant is rebuilt at its
//! initial state; then the run is walked step by step, `k = 0, 1, …` up to the `k` of the
//! log's `run_finished` event (the run's own account of its length, not the scenario's
//! duration):
//! * every `description` must equal, byte for byte, the one re-derived from the scenario (with
//!   the run's `instance`, which the plant draws at random: the first description's);
//! * states of another `instance` than the description's, and what the plant's recorder
//!   logged apart under `intrusion/<key>` (another process publishing on the plant's keys), are
//!   intrusions: counted ([`Verification::intrusions`]), not checked;
//! * `ground_truth` `k` (one per step) must equal the re-simulated one byte for byte (every
//!   position, velocity, force, energy, residual, event and the command's signals), and the
//!   plant events on `event` must be the re-simulated plant's events of each step, in order;
//! * the states of step `k` must be exactly those the plant published: one, plus one per
//!   takeover after a pause (`controller_activated` + `run_resumed` at `k`), each equal byte
//!   for byte to the re-simulated state addressed to the controller the events make active
//!   (an empty id while the plant holds the torque);
//! * the torques applied over step `k` are those of a **recorded command** for `k` from the
//!   controller the state addressed (`ground_truth.controller_id`, matched on the exact
//!   torques), or, for a held step (policy `hold`, empty controller id), the previous torques;
//!   the last state's command is recorded, not applied, and must be there too; a run that
//!   ended on a plant error must fail the same way when re-simulated;
//! * the bus and wall-clock events (joins, leaves, deadlines, rejections, pauses, swaps) are not
//!   re-simulated: they are checked for order (non-decreasing `k`, `run_finished` last and
//!   once) and consistency (a controller is activated only while live; a pause follows a
//!   missed deadline or the active controller leaving; a held step follows a pause; a
//!   deadline is missed by the controller the state addressed; a run is aborted only where a
//!   controller failed, a pause began, or — an impersonation — something intruded; there are
//!   no more `command_rejected` events than logged commands the plant did not apply);
//! * every handsim channel has the `msgpack` encoding and its message's JSON Schema; nothing
//!   of the plant's is published after `run_finished`, nor for a step after it.
//!
//! The outcome ([`Outcome`]) is the first divergence (the message, its step and the first
//! differing field, or the first missing message's step); or, for a log whose unreadable
//! records (a chunk failing its CRC) hide steps, which steps were verified and which are
//! unreadable; or, for a log without `run_finished` (a killed plant or recorder), the verified
//! prefix. Which of several commands the plant *chose* (duplicate ids, late commands) is not
//! re-decided here: the plant's acceptance rules are tested on their own.

use std::collections::BTreeMap;
use std::path::Path;

use handsim_scenario::{AnyScenario, KindVisitor, PlantKind, RecordedReport, Scenario, ScenarioError, SimPlant};
use handsim_schemas::{keys, Command, Description, Event, FinishReason, GroundTruth, State};
use handsim_wire::codec::{decode, encode};
use handsim_wire::message_of_key;
use thiserror::Error;

use crate::mcap_log::{schema_name, CorruptRecord, Log, LogError, LoggedMessage, MESSAGE_ENCODING, SCHEMA_ENCODING};

#[derive(Debug, Error)]
pub enum ReplayError {
    #[error(transparent)]
    Log(#[from] LogError),
    #[error("the recorded scenario {file}: {source}")]
    Scenario { file: String, source: Box<ScenarioError> },
    /// A message the plant cannot have published in this form (undecodable, of the wrong
    /// type, with the wrong number of torques).
    #[error("message #{index} on {topic}: {problem}")]
    Malformed {
        index: usize,
        topic: String,
        problem: String,
    },
    #[error("the log has no description message")]
    NoDescription,
    #[error("re-encoding the re-simulated {what}: {detail}")]
    Encode { what: &'static str, detail: String },
}

/// The first place where the log and the re-simulation disagree.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    /// Index of the message in the log (0-based, file order); `None` for a missing message.
    pub message_index: Option<usize>,
    pub topic: String,
    pub k: u64,
    /// What differs (e.g. the first differing field with both values), or what is missing.
    pub detail: String,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.message_index {
            Some(i) => write!(f, "message #{i} on {} (step {}): {}", self.topic, self.k, self.detail),
            None => write!(f, "{} (step {}): {}", self.topic, self.k, self.detail),
        }
    }
}

/// How verification ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The log is complete and every message matched.
    Verified,
    /// A message differs from the re-simulation, one the run published is missing, or one it
    /// cannot have published is there.
    Diverged(Divergence),
    /// Unreadable records of the file (see [`Log::corrupt`]) hide the steps from `unreadable_from`
    /// to `unreadable_to` (`None`: to the end); the re-simulation cannot cross them.
    /// `unreadable_from` is `None` when every step was verified despite them.
    Partial {
        unreadable_from: Option<u64>,
        unreadable_to: Option<u64>,
        corrupt: Vec<CorruptRecord>,
    },
    /// The log has no `run_finished` (a killed plant or recorder): what it holds matched.
    EndsEarly { why: String },
}

/// What verification checked, and its outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct Verification {
    pub states_checked: u64,
    pub ground_truths_checked: u64,
    pub steps_simulated: u64,
    pub commands_checked: u64,
    /// Plant events re-simulated and bus events checked.
    pub events_checked: u64,
    pub descriptions_checked: u64,
    /// Messages of other processes on the plant's keys (states of another instance; or what the
    /// plant's recorder logged apart under `intrusion/<key>`), ignored.
    pub intrusions: u64,
    /// Steps `0..=n` matched in every message (`None`: not even step 0).
    pub verified_through: Option<u64>,
    /// The last step, as the log's `run_finished` says (`None`: it has none).
    pub finished_at: Option<u64>,
    pub outcome: Outcome,
}

/// `0..k`, or "no step" (inclusive ranges, as steps are counted).
fn steps(through: Option<u64>) -> String {
    through.map_or_else(|| "no step".to_string(), |k| format!("steps 0..{k}"))
}

impl std::fmt::Display for Verification {
    /// The verdict in one line.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut counts = format!(
            "{} states, {} ground truths, {} steps re-simulated, {} commands, {} events, {} descriptions",
            self.states_checked,
            self.ground_truths_checked,
            self.steps_simulated,
            self.commands_checked,
            self.events_checked,
            self.descriptions_checked
        );
        if self.intrusions > 0 {
            counts += &format!(" ({} intrusions ignored)", self.intrusions);
        }
        match &self.outcome {
            Outcome::Verified => write!(f, "verified bit for bit: {counts}"),
            Outcome::Diverged(d) => write!(
                f,
                "DIVERGES at {d} (after {} states and {} ground truths matched; {} verified)",
                self.states_checked,
                self.ground_truths_checked,
                steps(self.verified_through)
            ),
            Outcome::EndsEarly { why } => write!(
                f,
                "verified {}; the log ends early ({why}): {counts}",
                steps(self.verified_through)
            ),
            Outcome::Partial {
                unreadable_from,
                unreadable_to,
                corrupt,
            } => {
                let first = &corrupt[0];
                let more = match corrupt.len() {
                    1 => String::new(),
                    n => format!(" and {} more unreadable record(s)", n - 1),
                };
                write!(f, "partial: {} verified, ", steps(self.verified_through))?;
                match unreadable_from {
                    None => write!(f, "but the log is damaged: {first}{more}")?,
                    Some(from) => {
                        let to = unreadable_to.map_or_else(|| "the end".to_string(), |to| to.to_string());
                        write!(f, "{from}..{to} unreadable ({first}{more})")?;
                        let last = self
                            .finished_at
                            .map_or_else(|| "the end".to_string(), |k| k.to_string());
                        if let Some(to) = unreadable_to.filter(|to| self.finished_at.is_none_or(|end| *to < end)) {
                            write!(
                                f,
                                "; steps {}..{last} not re-simulated (the re-simulation cannot cross unreadable steps)",
                                to + 1
                            )?;
                        }
                    }
                }
                write!(f, ": {counts}")
            }
        }
    }
}

/// Re-simulates `log` from its scenario and commands and checks every message of the run.
pub fn verify(log: &Log) -> Result<Verification, ReplayError> {
    struct Verify<'a>(&'a Log);
    impl KindVisitor for Verify<'_> {
        type Output = Result<Verification, ReplayError>;
        fn visit<K: PlantKind>(self, scenario: &Scenario<K>) -> Self::Output {
            let plant = scenario.build_plant().map_err(|e| ReplayError::Scenario {
                file: self.0.header.scenario_file.clone(),
                source: Box::new(e),
            })?;
            verify_with(self.0, plant, scenario)
        }
    }
    recorded_scenario(log)?.visit(Verify(log))
}

/// What verification reads of a recorded ground truth, planar or 3-D (both messages carry
/// these fields; the decoder ignores the others).
#[derive(serde::Deserialize)]
struct AppliedTruth {
    k: u64,
    controller_id: Option<String>,
    torques_nm: Vec<f64>,
}

/// Why verification stopped before the end.
enum Stop {
    Error(ReplayError),
    /// A message differs from what the plant published.
    Diverged(Divergence),
    /// A message the run published is not in the log.
    Missing(Divergence),
}

impl From<ReplayError> for Stop {
    fn from(e: ReplayError) -> Self {
        Stop::Error(e)
    }
}

fn verify_with<K: PlantKind>(log: &Log, plant: K::Plant, scenario: &Scenario<K>) -> Result<Verification, ReplayError> {
    let mut description = K::description(scenario, &plant, &log.header.session);
    let gt_suffix = keys::ground_truth_suffix(<K::Plant as SimPlant>::SPACE);
    let index = match Index::of(log, gt_suffix) {
        Ok(index) => index,
        Err(Stop::Error(e)) => return Err(e),
        Err(Stop::Diverged(d) | Stop::Missing(d)) => {
            return Ok(Verification {
                states_checked: 0,
                ground_truths_checked: 0,
                steps_simulated: 0,
                commands_checked: 0,
                events_checked: 0,
                descriptions_checked: 0,
                intrusions: 0,
                verified_through: None,
                finished_at: None,
                outcome: Outcome::Diverged(d),
            })
        }
    };
    description.instance.clone_from(&index.instance);
    let mut walk = Walk {
        log,
        instance: index.instance.clone(),
        torques: vec![0.0; plant.joint_count()],
        plant,
        sensors: scenario.sensors,
        control_period_ns: scenario.timing.control_period_ns,
        applied: None,
        held: false,
        live: Vec::new(),
        active: None,
        bus_cursor: 0,
        plant_event_cursor: 0,
        result: Verification {
            states_checked: 0,
            ground_truths_checked: 0,
            steps_simulated: 0,
            commands_checked: 0,
            events_checked: 0,
            descriptions_checked: 0,
            intrusions: index.intrusions,
            verified_through: None,
            finished_at: index.finished.as_ref().map(|f| f.1),
            outcome: Outcome::Verified,
        },
        index,
    };
    let stop = match walk.run(&description) {
        Ok(()) => None,
        Err(Stop::Error(e)) => return Err(e),
        Err(Stop::Diverged(d)) => Some((d, false)),
        Err(Stop::Missing(d)) => Some((d, true)),
    };
    walk.result.outcome = walk.outcome(stop);
    Ok(walk.result)
}

/// A log's messages by kind and step, with their indices in the log.
struct Index {
    descriptions: Vec<usize>,
    /// The plant's instance: the first description's.
    instance: String,
    /// Messages on the state key of another instance, and on `intrusion/state`.
    intrusions: u64,
    states: BTreeMap<u64, Vec<usize>>,
    ground_truths: BTreeMap<u64, Vec<(usize, AppliedTruth)>>,
    /// Decodable commands answering each step, in arrival order (an undecodable one was
    /// rejected by the plant: it cannot have been applied).
    commands: BTreeMap<u64, Vec<(usize, Command)>>,
    /// Messages on the command key, decodable or not.
    commands_logged: u64,
    /// `command_rejected` events.
    rejections: u64,
    /// Plant (physics) events, in log order.
    plant_events: Vec<usize>,
    /// Bus events (all but `run_finished`) with their step, in log order.
    bus_events: Vec<(usize, u64, Event)>,
    /// The `run_finished` event: its index, step and reason.
    finished: Option<(usize, u64, FinishReason)>,
}

impl Index {
    /// Ground truths on the topic of `ground_truth_suffix`. Undecodable plant messages are
    /// errors; a wrong channel encoding, or a plant message after `run_finished`, a divergence.
    fn of(log: &Log, ground_truth_suffix: &str) -> Result<Self, Stop> {
        let intrusion_prefix = log.topic(&keys::intrusion_suffix(""));
        let (description_topic, state_topic, command_topic, event_topic, gt_topic) = (
            log.topic(keys::DESCRIPTION),
            log.topic(keys::STATE),
            log.topic(keys::COMMAND),
            log.topic(keys::EVENT),
            log.topic(ground_truth_suffix),
        );
        let mut index = Self {
            descriptions: Vec::new(),
            instance: String::new(),
            intrusions: 0,
            states: BTreeMap::new(),
            commands: BTreeMap::new(),
            commands_logged: 0,
            rejections: 0,
            ground_truths: BTreeMap::new(),
            plant_events: Vec::new(),
            bus_events: Vec::new(),
            finished: None,
        };
        let prefix = log.topic("");
        for (i, message) in log.messages.iter().enumerate() {
            if message.topic.starts_with(&intrusion_prefix) {
                index.intrusions += 1;
                continue;
            }
            let Some(name) = message.topic.strip_prefix(&prefix).and_then(message_of_key) else {
                continue;
            };
            check_channel(i, message, name)?;
            let topic = &message.topic;
            // Another peer's state (a recorder elsewhere logs all it hears); one of the plant's
            // instance is the plant's, checked (and malformed, an error) below.
            if *topic == state_topic && !index.of_plant_instance(&message.data) {
                index.intrusions += 1;
                continue;
            }
            let of_plant = [&description_topic, &state_topic, &event_topic, &gt_topic].contains(&topic);
            if let (true, Some((_, k, _))) = (of_plant, &index.finished) {
                return Err(Stop::Diverged(Divergence {
                    message_index: Some(i),
                    topic: topic.clone(),
                    k: *k,
                    detail: "published after run_finished".into(),
                }));
            }
            if *topic == description_topic {
                let description = decode_at::<Description>(message, i)?;
                if index.descriptions.is_empty() {
                    index.instance = description.instance;
                }
                index.descriptions.push(i);
            } else if *topic == state_topic {
                let state: State = decode_at(message, i)?;
                index.states.entry(state.k).or_default().push(i);
            } else if *topic == command_topic {
                index.commands_logged += 1;
                if let Ok(command) = decode::<Command>(&message.data) {
                    index.commands.entry(command.k).or_default().push((i, command));
                }
            } else if *topic == gt_topic {
                let truth: AppliedTruth = decode_at(message, i)?;
                index.ground_truths.entry(truth.k).or_default().push((i, truth));
            } else if *topic == event_topic {
                match decode_at::<Event>(message, i)? {
                    Event::RunFinished { k, reason } => index.finished = Some((i, k, reason)),
                    event => match bus_event_step(&event) {
                        Some(k) => {
                            index.rejections += u64::from(matches!(event, Event::CommandRejected { .. }));
                            index.bus_events.push((i, k, event));
                        }
                        None => index.plant_events.push(i),
                    },
                }
            }
        }
        Ok(index)
    }
}

/// What tells the plant's states from another peer's.
#[derive(serde::Deserialize)]
struct StateInstance {
    instance: String,
}

impl Index {
    /// Whether the state payload `data` carries the plant's instance.
    fn of_plant_instance(&self, data: &[u8]) -> bool {
        decode::<StateInstance>(data).is_ok_and(|s| s.instance == self.instance)
    }
}

/// A handsim channel carries MessagePack with its message's JSON Schema.
fn check_channel(index: usize, message: &LoggedMessage, name: &str) -> Result<(), Stop> {
    let schema = schema_name(name);
    if message.message_encoding == MESSAGE_ENCODING
        && message.schema_name == schema
        && message.schema_encoding == SCHEMA_ENCODING
    {
        return Ok(());
    }
    let k = decode::<handsim_wire::Stamp>(&message.data)
        .ok()
        .and_then(|s| s.k)
        .unwrap_or(0);
    Err(Stop::Diverged(Divergence {
        message_index: Some(index),
        topic: message.topic.clone(),
        k,
        detail: format!(
            "channel encoding {:?} with schema {:?} ({:?}); expected {MESSAGE_ENCODING:?} with {schema:?} ({SCHEMA_ENCODING:?})",
            message.message_encoding, message.schema_name, message.schema_encoding
        ),
    }))
}

/// The step of a bus event (every one carries it); `None` for a plant event.
fn bus_event_step(event: &Event) -> Option<u64> {
    match event {
        Event::ControllerJoined { k, .. }
        | Event::ControllerLeft { k, .. }
        | Event::ControllerActivated { k, .. }
        | Event::SwapRefused { k, .. }
        | Event::DeadlineMissed { k, .. }
        | Event::CommandRejected { k, .. }
        | Event::RunPaused { k, .. }
        | Event::RunResumed { k, .. }
        | Event::RunFinished { k, .. } => Some(*k),
        _ => None,
    }
}

/// What the bus events of one step say the plant published.
struct StepPlan {
    /// The controller each state of the step was addressed to, in order ("": holding).
    states: Vec<String>,
    /// A pause (or a hold) began after the last state and was not resumed.
    paused: bool,
    /// The controller the last state was addressed to failed (missed its deadline or left)
    /// and no pause or takeover followed: what a fault policy `abort` ends a run on.
    faulted: bool,
}

impl StepPlan {
    /// The controller the last state was addressed to.
    fn addressed(&self) -> &str {
        self.states.last().map_or("", String::as_str)
    }
}

/// The walk through the run, step by step.
struct Walk<'a, P: SimPlant> {
    log: &'a Log,
    /// The plant's instance, stamped on every state it published.
    instance: String,
    index: Index,
    plant: P,
    sensors: handsim_schemas::Sensors,
    control_period_ns: u64,
    /// Held over the step that led to the current state, and the command that sent them.
    torques: Vec<f64>,
    applied: Option<Command>,
    /// That step was held (policy `hold`).
    held: bool,
    /// Controller processes (id, instance) joined and not left (from the events).
    live: Vec<(String, String)>,
    /// The controller states are addressed to, once one is activated.
    active: Option<String>,
    bus_cursor: usize,
    plant_event_cursor: usize,
    result: Verification,
}

impl<P: SimPlant> Walk<'_, P> {
    fn message(&self, index: usize) -> &LoggedMessage {
        &self.log.messages[index]
    }

    fn diverged(&self, index: usize, k: u64, detail: String) -> Stop {
        Stop::Diverged(Divergence {
            message_index: Some(index),
            topic: self.message(index).topic.clone(),
            k,
            detail,
        })
    }

    fn missing(&self, suffix: &str, k: u64, detail: String) -> Stop {
        Stop::Missing(Divergence {
            message_index: None,
            topic: self.log.topic(suffix),
            k,
            detail,
        })
    }

    /// `expected` encodes to exactly the bytes of message `index`, else a divergence at step `k`.
    fn expect<T: serde::Serialize>(&self, what: &'static str, expected: &T, index: usize, k: u64) -> Result<(), Stop> {
        match compare(what, expected, &self.message(index).data)? {
            None => Ok(()),
            Some(detail) => Err(self.diverged(index, k, detail)),
        }
    }

    fn run(&mut self, description: &Description) -> Result<(), Stop> {
        if self.index.descriptions.is_empty() {
            let detail = "no description (the plant publishes it before step 0)".to_string();
            return Err(self.missing(keys::DESCRIPTION, 0, detail));
        }
        for i in self.index.descriptions.clone() {
            self.expect("description", description, i, 0)?;
            self.result.descriptions_checked += 1;
        }
        let mut k = self.plant.report().step();
        loop {
            self.ground_truth(k)?;
            let plan = self.step_events(k)?;
            self.states(k, &plan)?;
            self.result.verified_through = Some(k);
            if let Some((index, end, reason)) = self.index.finished.clone() {
                if end == k {
                    return self.finish(k, &plan, index, &reason);
                }
            }
            self.advance(k, &plan)?;
            k += 1;
        }
    }

    /// Ground truth `k` (the initial one, or the outcome of step k−1) and, after a step, its
    /// plant events.
    fn ground_truth(&mut self, k: u64) -> Result<(), Stop> {
        let recorded = self.index.ground_truths.get(&k).map_or(&[][..], Vec::as_slice);
        let Some((index, _)) = recorded.first() else {
            return Err(self.missing(
                keys::ground_truth_suffix(P::SPACE),
                k,
                format!("no ground truth for step {k} (the plant publishes one per step)"),
            ));
        };
        if let Some((second, _)) = recorded.get(1) {
            return Err(self.diverged(*second, k, format!("a second ground truth for step {k}")));
        }
        let expected = self.plant.ground_truth(&self.torques, self.applied.as_ref());
        self.expect("ground truth", &expected, *index, k)?;
        self.result.ground_truths_checked += 1;
        if self.applied.is_some() {
            for event in self.plant.events() {
                let Some(&recorded) = self.index.plant_events.get(self.plant_event_cursor) else {
                    return Err(self.missing(keys::EVENT, k, format!("no event {event:?}")));
                };
                self.expect("event", &event, recorded, k)?;
                self.plant_event_cursor += 1;
                self.result.events_checked += 1;
            }
        }
        Ok(())
    }

    /// The bus events of step `k` ⇒ the states the plant published at `k`, after checking the
    /// events' order and consistency.
    fn step_events(&mut self, k: u64) -> Result<StepPlan, Stop> {
        let start = self.bus_cursor;
        while self
            .index
            .bus_events
            .get(self.bus_cursor)
            .is_some_and(|(_, ek, _)| *ek <= k)
        {
            let (i, ek, _) = &self.index.bus_events[self.bus_cursor];
            if *ek < k {
                return Err(self.diverged(*i, *ek, format!("out of order: after the events of step {k}")));
            }
            self.bus_cursor += 1;
        }
        let events: Vec<(usize, Event)> = self.index.bus_events[start..self.bus_cursor]
            .iter()
            .map(|(i, _, e)| (*i, e.clone()))
            .collect();
        // A takeover after a pause is `controller_activated` then `run_resumed` for the same id
        // (and the state published again); an activation without it precedes the step's state.
        let paired = |n: usize| match (&events[n].1, events.get(n + 1).map(|e| &e.1)) {
            (Event::ControllerActivated { controller_id: a, .. }, Some(Event::RunResumed { controller_id: b, .. })) => {
                a == b
            }
            _ => false,
        };
        let first_activation = events.iter().enumerate().rev().find_map(|(n, (_, e))| match e {
            Event::ControllerActivated { controller_id, .. } if !paired(n) => Some(controller_id.clone()),
            _ => None,
        });
        let first = match (first_activation, self.held, &self.active) {
            (Some(id), _, _) => id,
            (None, true, _) => String::new(),
            (None, false, Some(id)) => id.clone(),
            (None, false, None) => {
                let detail = format!("no controller_activated before state {k}");
                return Err(self.missing(keys::EVENT, k, detail));
            }
        };
        let mut plan = StepPlan {
            states: vec![first],
            paused: false,
            faulted: false,
        };
        let mut fault = false;
        // An activation in this step's events so far: the active id is not yet bound.
        let mut activated_now = false;
        let mut n = 0;
        while n < events.len() {
            let (i, event) = &events[n];
            let i = *i;
            match event {
                Event::ControllerJoined {
                    controller_id,
                    instance,
                    ..
                } => {
                    let process = (controller_id.clone(), instance.clone());
                    if self.live.contains(&process) {
                        let detail = format!("{controller_id} (instance {instance}) joined twice");
                        return Err(self.diverged(i, k, detail));
                    }
                    self.live.push(process);
                    // A process joining under the active id before any command bound it (one was
                    // applied at each step since an activation) is handed the state again.
                    if activated_now && controller_id == plan.addressed() && !plan.paused && !fault {
                        plan.states.push(controller_id.clone());
                    }
                }
                Event::ControllerLeft {
                    controller_id,
                    instance,
                    ..
                } => {
                    self.live.retain(|(id, inst)| id != controller_id || inst != instance);
                    // Whether the process that left was the bound one is the plant's to say
                    // (commands name instances, tokens do not reach the log): it may be a fault.
                    fault |= controller_id == plan.addressed();
                }
                Event::ControllerActivated { controller_id, .. } => {
                    activated_now = true;
                    if !self.live.iter().any(|(id, _)| id == controller_id) {
                        return Err(self.diverged(i, k, format!("{controller_id} activated while not live")));
                    }
                    if paired(n) {
                        if !plan.paused && !plan.addressed().is_empty() {
                            let detail = format!("{controller_id} resumed a run that was not paused");
                            return Err(self.diverged(i, k, detail));
                        }
                        plan.states.push(controller_id.clone());
                        plan.paused = false;
                        fault = false;
                        n += 1;
                    } else if plan.states.len() > 1 || plan.paused || fault {
                        let detail = format!("{controller_id} activated after the state of step {k}");
                        return Err(self.diverged(i, k, detail));
                    }
                }
                Event::RunResumed { controller_id, .. } => {
                    // By the late command of the controller that missed the deadline.
                    if !plan.paused || controller_id != plan.addressed() {
                        return Err(self.diverged(i, k, format!("{controller_id} resumed a run that was not paused")));
                    }
                    plan.paused = false;
                }
                Event::RunPaused { .. } => {
                    if !fault {
                        let detail = "paused without a missed deadline or the controller leaving".to_string();
                        return Err(self.diverged(i, k, detail));
                    }
                    plan.paused = true;
                    fault = false;
                }
                Event::DeadlineMissed { controller_id, .. } => {
                    if controller_id != plan.addressed() {
                        let detail = format!(
                            "{controller_id} missed a deadline of a state addressed to {:?}",
                            plan.addressed()
                        );
                        return Err(self.diverged(i, k, detail));
                    }
                    fault = true;
                }
                _ => {}
            }
            self.result.events_checked += 1;
            n += 1;
        }
        if let Some(id) = plan.states.last().filter(|id| !id.is_empty()) {
            self.active = Some(id.clone());
        }
        plan.faulted = fault;
        Ok(plan)
    }

    /// The states of step `k`: exactly those of `plan`, each the re-simulated one.
    fn states(&mut self, k: u64, plan: &StepPlan) -> Result<(), Stop> {
        let recorded = self.index.states.get(&k).cloned().unwrap_or_default();
        for (n, addressed) in plan.states.iter().enumerate() {
            let Some(&index) = recorded.get(n) else {
                let detail = format!(
                    "state {k} addressed to {addressed:?} is missing (the plant published {} for this step, the log holds {})",
                    plan.states.len(),
                    recorded.len()
                );
                return Err(self.missing(keys::STATE, k, detail));
            };
            let mut expected = self.plant.state(self.sensors, addressed);
            expected.instance.clone_from(&self.instance);
            self.expect("state", &expected, index, k)?;
            self.result.states_checked += 1;
        }
        if let Some(&extra) = recorded.get(plan.states.len()) {
            let detail = format!(
                "one state too many (the plant published {} for this step)",
                plan.states.len()
            );
            return Err(self.diverged(extra, k, detail));
        }
        Ok(())
    }

    /// Step `k` ⇒ `k+1`, with the torques ground truth `k+1` says were applied.
    fn advance(&mut self, k: u64, plan: &StepPlan) -> Result<(), Stop> {
        let Some((index, next)) = self.index.ground_truths.get(&(k + 1)).and_then(|g| g.first()) else {
            let detail = format!("no ground truth for step {} (the plant publishes one per step)", k + 1);
            return Err(self.missing(keys::ground_truth_suffix(P::SPACE), k + 1, detail));
        };
        let index = *index;
        self.check_torques(index, &next.torques_nm)?;
        let controller = next.controller_id.as_deref().unwrap_or("");
        let consistent = if controller.is_empty() {
            plan.addressed().is_empty() || plan.paused
        } else {
            controller == plan.addressed() && !plan.paused
        };
        if !consistent {
            let detail = format!(
                "applied by {controller:?}, but state {k} was addressed to {:?}{}",
                plan.addressed(),
                if plan.paused { " and the run paused" } else { "" }
            );
            return Err(self.diverged(index, k + 1, detail));
        }
        let commands = self.index.commands.get(&k).map_or(&[][..], Vec::as_slice);
        let command = match applied_command(next, commands, k, &self.torques) {
            Ok(command) => command,
            Err(NotApplied { missing: true, detail }) => return Err(self.missing(keys::COMMAND, k, detail)),
            Err(NotApplied { detail, .. }) => return Err(self.diverged(index, k + 1, detail)),
        };
        self.torques.copy_from_slice(&command.torques_nm);
        if let Err(e) = self.plant.advance(self.control_period_ns, &self.torques) {
            return Err(self.diverged(index, k + 1, format!("the re-simulated plant failed: {e}")));
        }
        self.result.steps_simulated += 1;
        self.result.commands_checked += u64::from(!controller.is_empty());
        self.held = controller.is_empty();
        self.applied = Some(command);
        Ok(())
    }

    /// One finite torque per joint, or the message is malformed.
    fn check_torques(&self, index: usize, torques: &[f64]) -> Result<(), Stop> {
        let problem = if torques.len() != self.torques.len() {
            format!(
                "torques_nm has {} values; the plant has {} joints",
                torques.len(),
                self.torques.len()
            )
        } else if let Some(j) = torques.iter().position(|t| !t.is_finite()) {
            format!("torques_nm[{j}] is {}", torques[j])
        } else {
            return Ok(());
        };
        Err(Stop::Error(ReplayError::Malformed {
            index,
            topic: self.message(index).topic.clone(),
            problem,
        }))
    }

    /// The last step `k` (`run_finished` at message `index`): its command, the way the run
    /// ended, and nothing of the plant's after it.
    fn finish(&mut self, k: u64, plan: &StepPlan, index: usize, reason: &FinishReason) -> Result<(), Stop> {
        let from = plan.addressed().to_string();
        let answer = || {
            self.index.commands.get(&k).into_iter().flatten().find(|(_, c)| {
                c.controller_id == from
                    && c.torques_nm.len() == self.torques.len()
                    && c.torques_nm.iter().all(|t| t.is_finite())
            })
        };
        match reason {
            // The last state's command is recorded, not applied (unless the plant held).
            FinishReason::Completed if !from.is_empty() && !plan.paused => {
                if answer().is_none() {
                    let detail = format!("no command from {from:?} answering the last state {k}");
                    return Err(self.missing(keys::COMMAND, k, detail));
                }
                self.result.commands_checked += 1;
            }
            FinishReason::PlantError { detail } => {
                let Some((_, command)) = answer().cloned() else {
                    let detail = format!("no command from {from:?} for the step on which the plant failed");
                    return Err(self.missing(keys::COMMAND, k, detail));
                };
                self.result.commands_checked += 1;
                match self.plant.advance(self.control_period_ns, &command.torques_nm) {
                    Err(e) if e == *detail => self.result.steps_simulated += 1,
                    outcome => {
                        let got = outcome.map_or_else(|e| format!("fails with {e:?}"), |()| "steps on".into());
                        let detail =
                            format!("the run ended on the plant error {detail:?}; the re-simulated plant {got}");
                        return Err(self.diverged(index, k, detail));
                    }
                }
            }
            // A run stops short only on a fault (policy `abort`), a pause that timed out, or
            // another process impersonating the plant (its forgeries are in the log, apart).
            FinishReason::Aborted { detail } => {
                let impersonated = detail.contains("(impersonation)") && self.index.intrusions > 0;
                if !(plan.faulted || plan.paused || impersonated) {
                    let detail = format!(
                        "the run was aborted ({detail:?}) at step {k}, where no controller failed, no pause \
                         began and nothing intruded"
                    );
                    return Err(self.diverged(index, k, detail));
                }
            }
            FinishReason::Completed => {}
        }
        self.result.events_checked += 1;
        let after = |map: &BTreeMap<u64, Vec<usize>>| map.range(k + 1..).next().map(|(_, v)| v[0]);
        let later_truth = self.index.ground_truths.range(k + 1..).next().map(|(_, v)| v[0].0);
        if let Some(i) = after(&self.index.states).or(later_truth) {
            return Err(self.diverged(i, k, format!("a message for a step after the run's last step {k}")));
        }
        if let Some(&i) = self.index.plant_events.get(self.plant_event_cursor) {
            return Err(self.diverged(i, k, "an event the re-simulated plant did not produce".into()));
        }
        if let Some((i, ek, _)) = self.index.bus_events.get(self.bus_cursor) {
            return Err(self.diverged(*i, *ek, format!("an event for a step after the run's last step {k}")));
        }
        // Every rejection answers a command the plant heard and did not apply (the recorder
        // hears every command the plant does).
        let unapplied = self.index.commands_logged.saturating_sub(self.result.commands_checked);
        if self.index.rejections > unapplied {
            let detail = format!(
                "{} command_rejected events, but only {unapplied} logged commands were not applied",
                self.index.rejections
            );
            return Err(self.diverged(index, k, detail));
        }
        Ok(())
    }

    /// How verification ended, given where it stopped (`None`: at the end; `missing`: a
    /// message the run published is not in the log).
    fn outcome(&self, stop: Option<(Divergence, bool)>) -> Outcome {
        let period = self.control_period_ns.max(1);
        // A stop at or after an unreadable record may be its doing: the record hides what follows.
        let hidden = |at: u64| {
            self.log.corrupt.iter().any(|c| {
                let before = c
                    .at_message
                    .checked_sub(1)
                    .map_or(0, |i| self.message(i).log_time_ns / period);
                before <= at
            })
        };
        let partial = |unreadable_from, unreadable_to| Outcome::Partial {
            unreadable_from,
            unreadable_to,
            corrupt: self.log.corrupt.clone(),
        };
        match stop {
            None if self.log.corrupt.is_empty() => Outcome::Verified,
            None => partial(None, None),
            Some((d, _)) if hidden(d.k) => {
                let from = self.result.verified_through.map_or(0, |k| k + 1);
                // The first step after the gap with its state and ground truth.
                let readable = self
                    .index
                    .states
                    .range(from + 1..)
                    .map(|(k, _)| *k)
                    .find(|k| self.index.ground_truths.contains_key(k));
                partial(Some(from), readable.map(|k| k - 1))
            }
            Some((d, true)) if self.index.finished.is_none() && !self.holds_after(d.k) => Outcome::EndsEarly {
                why: self
                    .log
                    .truncated
                    .clone()
                    .unwrap_or_else(|| "no run_finished event".into()),
            },
            Some((d, _)) => Outcome::Diverged(d),
        }
    }

    /// The log has a state or ground truth for a step after `k`.
    fn holds_after(&self, k: u64) -> bool {
        self.index.states.range(k + 1..).next().is_some() || self.index.ground_truths.range(k + 1..).next().is_some()
    }
}

/// Why no recorded command is the applied one.
#[derive(Debug)]
struct NotApplied {
    /// The controller sent no command for the step at all.
    missing: bool,
    detail: String,
}

/// The command applied over step `k`, as the plant's ground truth `k+1` names it: a recorded
/// command of that controller with exactly the applied torques, or a hold of `previous`.
fn applied_command(
    recorded: &AppliedTruth,
    commands: &[(usize, Command)],
    k: u64,
    previous: &[f64],
) -> Result<Command, NotApplied> {
    let controller = recorded.controller_id.as_deref().unwrap_or("");
    if controller.is_empty() {
        if !bitwise_eq(&recorded.torques_nm, previous) {
            return Err(NotApplied {
                missing: false,
                detail: format!(
                    "held step: applied torques {:?} differ from the previous ones {previous:?}",
                    recorded.torques_nm
                ),
            });
        }
        return Ok(Command {
            k,
            controller_id: String::new(),
            torques_nm: previous.to_vec(),
            instance: None,
            signals: Vec::new(),
        });
    }
    let of_controller = || {
        commands
            .iter()
            .map(|(_, c)| c)
            .filter(|c| c.controller_id == controller)
    };
    of_controller()
        .find(|c| bitwise_eq(&c.torques_nm, &recorded.torques_nm))
        .cloned()
        .ok_or_else(|| {
            let n = of_controller().count();
            NotApplied {
                missing: n == 0,
                detail: format!(
                    "no recorded command for step {k} from {controller:?} has the applied torques {:?} \
                     ({n} recorded command(s) from it for this step)",
                    recorded.torques_nm
                ),
            }
        })
}

fn bitwise_eq(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

fn decode_at<T: serde::de::DeserializeOwned>(message: &LoggedMessage, index: usize) -> Result<T, ReplayError> {
    decode(&message.data).map_err(|problem| ReplayError::Malformed {
        index,
        topic: message.topic.clone(),
        problem,
    })
}

/// `None` if `expected` encodes to exactly `recorded`; else the first differing field.
fn compare<T: serde::Serialize>(
    what: &'static str,
    expected: &T,
    recorded: &[u8],
) -> Result<Option<String>, ReplayError> {
    let encode_error = |detail: String| ReplayError::Encode { what, detail };
    let bytes = encode(expected).map_err(|e| encode_error(e.to_string()))?;
    if bytes == recorded {
        return Ok(None);
    }
    let expected: serde_json::Value = decode(&bytes).map_err(encode_error)?;
    let got: serde_json::Value = match decode(recorded) {
        Ok(v) => v,
        Err(e) => return Ok(Some(format!("recorded bytes undecodable: {e}"))),
    };
    Ok(Some(first_difference("", &expected, &got).unwrap_or_else(|| {
        "same values, different bytes (encoding differs)".into()
    })))
}

/// Path and both values of the first difference between two JSON values.
fn first_difference(path: &str, expected: &serde_json::Value, got: &serde_json::Value) -> Option<String> {
    use serde_json::Value;
    match (expected, got) {
        (Value::Object(a), Value::Object(b)) => {
            for (key, va) in a {
                let sub = format!("{path}.{key}");
                match b.get(key) {
                    Some(vb) => {
                        if let Some(d) = first_difference(&sub, va, vb) {
                            return Some(d);
                        }
                    }
                    None => return Some(format!("{sub}: missing in the log")),
                }
            }
            b.keys()
                .find(|key| !a.contains_key(*key))
                .map(|key| format!("{path}.{key}: not expected"))
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => a
            .iter()
            .zip(b)
            .enumerate()
            .find_map(|(i, (va, vb))| first_difference(&format!("{path}[{i}]"), va, vb)),
        _ if expected == got => None,
        _ => Some(format!(
            "{}: re-simulated {expected}, recorded {got}",
            path.trim_start_matches('.')
        )),
    }
}

/// The scenario attached to the log (planar or 3-D).
pub fn recorded_scenario(log: &Log) -> Result<AnyScenario, ReplayError> {
    AnyScenario::from_source(log.header.scenario_source.clone(), Path::new(&log.header.scenario_file)).map_err(|e| {
        ReplayError::Scenario {
            file: log.header.scenario_file.clone(),
            source: Box::new(e),
        }
    })
}

/// The plant's description recorded in `log` (its first publication).
pub fn description(log: &Log) -> Result<Description, ReplayError> {
    let (index, message) = log
        .messages
        .iter()
        .enumerate()
        .find(|(_, m)| m.topic == log.topic(keys::DESCRIPTION))
        .ok_or(ReplayError::NoDescription)?;
    decode_at(message, index)
}

/// The description and every ground truth of `log`, in step order (for plots).
pub fn ground_truths(log: &Log) -> Result<(Description, Vec<GroundTruth>), ReplayError> {
    let description = description(log)?;
    let topic = log.topic(keys::GROUND_TRUTH);
    let truths = log
        .messages
        .iter()
        .enumerate()
        .filter(|(_, m)| m.topic == topic)
        .map(|(i, m)| decode_at(m, i))
        .collect::<Result<Vec<GroundTruth>, _>>()?;
    Ok((description, truths))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_first_difference_names_the_field_and_both_values() {
        let a = json!({"k": 3, "q_rad": [0.1, 0.2], "energy": {"kinetic_j": 1.0}});
        let b = json!({"k": 3, "q_rad": [0.1, 0.25], "energy": {"kinetic_j": 1.0}});
        assert_eq!(
            first_difference("", &a, &b).unwrap(),
            "q_rad[1]: re-simulated 0.2, recorded 0.25"
        );
        assert_eq!(first_difference("", &a, &a), None);
        let c = json!({"k": 3, "q_rad": [0.1], "energy": {"kinetic_j": 1.0}});
        assert!(first_difference("", &a, &c).unwrap().starts_with("q_rad: "));
    }

    #[test]
    fn the_applied_command_must_be_recorded_with_the_exact_torques() {
        let gt = GroundTruth {
            k: 6,
            controller_id: Some("pd".into()),
            torques_nm: vec![0.5, -0.25],
            ..GroundTruth::default()
        };
        let command = |id: &str, t: Vec<f64>| Command {
            k: 5,
            controller_id: id.into(),
            torques_nm: t,
            ..Command::default()
        };
        // What verification reads of the recorded message.
        let read = |gt: &GroundTruth| -> AppliedTruth { decode(&encode(gt).unwrap()).unwrap() };
        let recorded = [
            (0, command("other", vec![0.5, -0.25])),
            (1, command("pd", vec![0.5, -0.25])),
        ];
        assert_eq!(
            applied_command(&read(&gt), &recorded, 5, &[0.0, 0.0]).unwrap(),
            recorded[1].1
        );
        // One ulp off: not the applied command (a tampered one, not a missing one).
        let tampered = [(0, command("pd", vec![0.5, f64::from_bits((-0.25f64).to_bits() + 1)]))];
        let err = applied_command(&read(&gt), &tampered, 5, &[0.0, 0.0]).unwrap_err();
        assert!(!err.missing && err.detail.contains("1 recorded command(s)"), "{err:?}");
        // None from the controller at all: missing.
        assert!(
            applied_command(&read(&gt), &recorded[..1], 5, &[0.0, 0.0])
                .unwrap_err()
                .missing
        );
        // A held step keeps the previous torques.
        let held = GroundTruth {
            controller_id: Some(String::new()),
            ..gt.clone()
        };
        assert!(applied_command(&read(&held), &[], 5, &[0.5, -0.25]).is_ok());
        assert!(applied_command(&read(&held), &[], 5, &[0.5, 0.0]).is_err());
    }
}
