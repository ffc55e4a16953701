//! The controller's side of the protocol, pull-style: the one implementation that the Rust
//! controller service ([`crate::controller_service`]) and the C library (`clients/c`) drive.
//!
//! ```text
//! open:  fetch the Description (query on handsim/<s>/description, every reply read, retried):
//!          the first that decodes, names this session, has an instance and fits is the plant's
//!        declare: state subscriber, event subscriber, plant-token watch, command publisher (Block)
//!        declare the liveliness token handsim/<s>/controllers/<id>/<instance>   (after the
//!          subscribers, so that the plant, which waits for the token, never publishes a state
//!          nobody receives; `instance` is the session's zid, also every command's `instance`)
//! next:  the next State of the plant's instance, in k order, addressed to this id
//!          (`takeover` when it (re)becomes the active one: reset the law), or the run's end
//!        on Event::CommandRejected of its own id and instance: a fatal reason is an error (below)
//!        on the plant's liveliness token disappearing (handsim/<s>/plant): BusError::PlantGone
//! send:  Command k for the state `next` gave
//! close: undeclare the token ⇒ the summary
//! ```
//! States addressed to another controller are only counted (standby): this controller is
//! ready to take over at a step boundary (swap, or a pause resumed by a swap request).
//!
//! What it ignores (and counts in [`ControllerSummary`]): states of another instance than the
//! description's (another peer publishing on the state key), and states whose `k` is below
//! the highest it saw or one it already answered (replayed or reordered). The plant never
//! publishes those: its `k` only grows, and a state is re-published at the same `k` only to
//! hand it to another controller or to a process that joined after it was first published.
//!
//! Rejections of its own commands (`command_rejected` with its id and its instance):
//! `duplicate_id` (another process has bound its id: none of its commands will ever be
//! applied), `no_token`, `wrong_length`, `non_finite` and `undecodable` are
//! [`BusError::Rejected`] naming the reason ([`fatal`]); a late answer after a fault policy
//! moved on (`wrong_step`, `not_active`) is counted and leaves it on standby.

use std::sync::Arc;
use std::time::{Duration, Instant};

use handsim_schemas::{keys, Command, Description, Event, FinishReason, RejectReason, Space, State, SCHEMA_VERSION};
use handsim_wire::codec::{decode, encode, ENCODING};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::query::{ConsolidationMode, QueryTarget};
use zenoh::{Session, Wait};

use crate::breakdown::{Breakdown, Stage};
use crate::inbox::{Inbox, WaitStrategy};
use crate::BusError;

/// Who the client is and how it waits.
#[derive(Debug, Clone)]
pub struct ClientOptions {
    pub session: String,
    /// This controller's id (its liveliness token's `<id>` chunk, every command's `controller_id`).
    pub id: String,
    pub wait: WaitStrategy,
    /// How long to look for the plant's description.
    pub start_timeout: Duration,
    /// Publish without batching (Zenoh `express`).
    pub express: bool,
    /// Time the controller's stages ([`ControllerSummary::breakdown_us`]).
    pub breakdown: bool,
}

impl Default for ClientOptions {
    fn default() -> Self {
        Self {
            session: keys::DEFAULT_SESSION.into(),
            id: "controller".into(),
            wait: WaitStrategy::Block,
            start_timeout: Duration::from_secs(30),
            express: true,
            breakdown: false,
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct ControllerSummary {
    /// Commands sent.
    pub answered: u64,
    /// First and last `k` answered.
    pub first_k: Option<u64>,
    pub last_k: Option<u64>,
    /// Times this controller became the active one (each followed by a reset).
    pub takeovers: u64,
    /// States addressed to another controller.
    pub standby_states: u64,
    pub undecodable_states: u64,
    /// States of another instance than the plant's (ignored).
    pub foreign_states: u64,
    /// States of the plant's instance with a `k` already answered or below the highest seen
    /// (ignored).
    pub stale_states: u64,
    /// Rejections of its own commands that did not end the run (`wrong_step`, `not_active`).
    pub rejected: u64,
    /// Description replies skipped before the plant's, each named with why.
    pub skipped_descriptions: Vec<String>,
    /// How the run ended, when the plant said so.
    pub finished: Option<FinishReason>,
    /// With [`ClientOptions::breakdown`]: the mean time of each of the controller's stages, µs.
    pub breakdown_us: std::collections::BTreeMap<String, f64>,
}

impl ControllerSummary {
    /// What was ignored, for a report line (empty when nothing was).
    pub fn ignored(&self) -> String {
        let counts = [
            (self.foreign_states, "states of another instance"),
            (self.stale_states, "stale or reordered states"),
            (self.undecodable_states, "undecodable states"),
            (self.rejected, "rejected commands of its own"),
        ];
        counts
            .iter()
            .filter(|(n, _)| *n > 0)
            .map(|(n, what)| format!("{n} {what}"))
            .chain(
                self.skipped_descriptions
                    .iter()
                    .map(|s| format!("skipped description reply: {s}")),
            )
            .collect::<Vec<_>>()
            .join("; ")
    }
}

/// What [`ControllerClient::next`] gives.
#[derive(Debug, Clone, PartialEq)]
pub enum Next {
    /// A state this controller must answer with [`ControllerClient::send`]. `takeover`: it
    /// (re)became the active controller at this state, so the law resets first.
    State { state: Box<State>, takeover: bool },
    /// The plant finished the run (the last thing `next` gives; it gives it again if called).
    Finished(FinishReason),
}

enum Input {
    /// Boxed: a state is large beside the other inputs.
    State(Result<Box<State>, String>),
    Finished(FinishReason),
    /// One of its own commands was rejected (the step the plant waited on, why).
    Rejected(u64, RejectReason),
    /// The plant's liveliness token disappeared.
    PlantGone,
}

/// A controller connected to the plant of one session: [`open`](Self::open) ⇒ loop
/// [`next`](Self::next) → [`send`](Self::send) ⇒ [`close`](Self::close).
pub struct ControllerClient {
    session_name: String,
    id: String,
    description: Description,
    inbox: Arc<Inbox<Input>>,
    /// The stages' timing (off unless [`ClientOptions::breakdown`]).
    breakdown: Arc<Breakdown>,
    /// Held for their callbacks (undeclared when dropped).
    _subscribers: [Subscriber<()>; 3],
    command_pub: Publisher<'static>,
    token: Option<LivelinessToken>,
    order: StateOrder,
    was_active: bool,
    /// The state `next` handed out and `send` has not answered yet.
    pending_k: Option<u64>,
    /// Reused for every command (its torque buffer is not reallocated).
    command: Command,
    summary: ControllerSummary,
}

impl ControllerClient {
    /// Fetches the plant's description (the first valid reply that passes `fits`), subscribes and
    /// declares this controller's liveliness token: from here the plant may activate it.
    pub fn open(
        session: &Session,
        options: &ClientOptions,
        fits: &dyn Fn(&Description) -> Result<(), BusError>,
    ) -> Result<Self, BusError> {
        if !keys::is_valid_name(&options.id) || !keys::is_valid_name(&options.session) {
            return Err(BusError::Protocol(format!(
                "invalid session {:?} or controller id {:?}",
                options.session, options.id
            )));
        }
        let s = &options.session;
        let FetchedDescription { description, skipped } = fetch_description(session, s, options.start_timeout, fits)?;
        let instance = session.zid().to_string();

        let breakdown = Arc::new(Breakdown::new(options.breakdown));
        let inbox = Arc::new(Inbox::stamped(options.wait, options.breakdown));
        let state_sub = {
            let (inbox, breakdown) = (inbox.clone(), breakdown.clone());
            session
                .declare_subscriber(keys::state(s))
                .callback(move |sample| {
                    let start = breakdown.now();
                    let state = decode(&sample.payload().to_bytes()).map(Box::new);
                    breakdown.lap(Stage::Decode, start);
                    inbox.push(Input::State(state))
                })
                .wait()
                .map_err(BusError::zenoh)?
        };
        let event_sub = {
            let inbox = inbox.clone();
            let (id, instance) = (options.id.clone(), instance.clone());
            session
                .declare_subscriber(keys::event(s))
                .callback(move |sample| match decode::<Event>(&sample.payload().to_bytes()) {
                    Ok(Event::RunFinished { reason, .. }) => inbox.push(Input::Finished(reason)),
                    Ok(Event::CommandRejected {
                        controller_id: Some(c),
                        instance: Some(i),
                        k,
                        reason,
                    }) if c == id && i == instance => inbox.push(Input::Rejected(k, reason)),
                    _ => {}
                })
                .wait()
                .map_err(BusError::zenoh)?
        };
        let plant_sub = {
            let inbox = inbox.clone();
            session
                .liveliness()
                .declare_subscriber(keys::plant_token(s))
                .history(true)
                .callback(move |sample| {
                    if sample.kind() == zenoh::sample::SampleKind::Delete {
                        inbox.push(Input::PlantGone);
                    }
                })
                .wait()
                .map_err(BusError::zenoh)?
        };
        let command_pub = session
            .declare_publisher(keys::command(s))
            .encoding(ENCODING)
            .congestion_control(CongestionControl::Block)
            .express(options.express)
            .wait()
            .map_err(BusError::zenoh)?;
        let token = session
            .liveliness()
            .declare_token(keys::controller_token(s, &options.id, &instance))
            .wait()
            .map_err(BusError::zenoh)?;
        Ok(Self {
            session_name: s.clone(),
            id: options.id.clone(),
            inbox,
            breakdown,
            _subscribers: [state_sub, event_sub, plant_sub],
            command_pub,
            token: Some(token),
            order: StateOrder::default(),
            was_active: false,
            pending_k: None,
            command: Command {
                k: 0,
                controller_id: options.id.clone(),
                torques_nm: vec![0.0; description.joint_count as usize],
                instance: Some(instance),
                signals: Vec::new(),
            },
            summary: ControllerSummary {
                skipped_descriptions: skipped,
                ..ControllerSummary::default()
            },
            description,
        })
    }

    /// The timing of this controller's stages (a law's caller adds [`Stage::Law`]).
    pub fn breakdown(&self) -> &Breakdown {
        &self.breakdown
    }

    /// The plant's description.
    pub fn description(&self) -> &Description {
        &self.description
    }

    /// This process's instance (its token's last chunk, every command's `instance`).
    pub fn instance(&self) -> &str {
        self.command.instance.as_deref().unwrap_or_default()
    }

    /// The counters so far.
    pub fn summary(&self) -> &ControllerSummary {
        &self.summary
    }

    /// Waits for the next state this controller must answer, or the end of the run. `timeout`
    /// bounds the wait for each message (`None`: for ever): a silence that long is
    /// [`BusError::Timeout`]. A state handed out and not answered is given up (the next one
    /// supersedes it).
    pub fn next(&mut self, timeout: Option<Duration>) -> Result<Next, BusError> {
        if let Some(reason) = &self.summary.finished {
            return Ok(Next::Finished(reason.clone()));
        }
        self.pending_k = None;
        loop {
            let deadline = timeout.map(|t| Instant::now() + t);
            let Some((input, pushed)) = self.inbox.pop_stamped(deadline) else {
                return Err(BusError::Timeout(format!("no state for {timeout:?}")));
            };
            let state = match input {
                Input::Finished(reason) => {
                    self.summary.finished = Some(reason.clone());
                    return Ok(Next::Finished(reason));
                }
                Input::PlantGone => {
                    let last = self
                        .summary
                        .last_k
                        .map_or_else(|| "before any state".into(), |k| format!("after state {k}"));
                    return Err(BusError::PlantGone(format!(
                        "the plant of session {:?} left without finishing the run ({last}): its process exited or was killed",
                        self.session_name
                    )));
                }
                Input::Rejected(k, reason) => match fatal(&reason) {
                    Some(why) => {
                        return Err(BusError::Rejected(format!(
                            "the plant rejected command {k} of controller {:?} (instance {}) as {}: {why}",
                            self.id,
                            self.instance(),
                            reason.kind(),
                        )));
                    }
                    None => {
                        self.summary.rejected += 1;
                        continue;
                    }
                },
                Input::State(Err(_)) => {
                    self.summary.undecodable_states += 1;
                    continue;
                }
                Input::State(Ok(state)) => state,
            };
            if state.instance != self.description.instance {
                self.summary.foreign_states += 1;
                continue;
            }
            if !self.order.admit(state.k) {
                self.summary.stale_states += 1;
                continue;
            }
            if state.active_controller != self.id {
                self.was_active = false;
                self.summary.standby_states += 1;
                continue;
            }
            let takeover = !self.was_active;
            if takeover {
                self.summary.takeovers += 1;
                self.was_active = true;
            }
            self.pending_k = Some(state.k);
            self.breakdown.lap(Stage::InboxHandoff, pushed);
            return Ok(Next::State { state, takeover });
        }
    }

    /// Answers state `k` (the one [`next`](Self::next) gave) with one torque per joint and the
    /// law's named signals. Answering another `k`, twice, or with another number of torques
    /// than the plant's joints is [`BusError::Usage`] (nothing is sent).
    pub fn send(&mut self, k: u64, torques_nm: &[f64], signals: &[(String, f64)]) -> Result<(), BusError> {
        if self.pending_k != Some(k) {
            let pending = self
                .pending_k
                .map_or_else(|| "no state is pending".into(), |p| format!("the pending state is {p}"));
            return Err(BusError::Usage(format!("a command for state {k}, but {pending}")));
        }
        if torques_nm.len() != self.command.torques_nm.len() {
            return Err(BusError::Usage(format!(
                "{} torques for a plant of {} joints",
                torques_nm.len(),
                self.command.torques_nm.len()
            )));
        }
        self.command.k = k;
        self.command.torques_nm.copy_from_slice(torques_nm);
        self.command.signals.clear();
        self.command.signals.extend_from_slice(signals);
        self.pending_k = None;
        self.order.answered(k);
        let sending = self.breakdown.now();
        self.command_pub
            .put(encode(&self.command)?)
            .wait()
            .map_err(BusError::zenoh)?;
        self.breakdown.lap(Stage::SendCommand, sending);
        self.summary.answered += 1;
        self.summary.first_k.get_or_insert(k);
        self.summary.last_k = Some(k);
        Ok(())
    }

    /// Undeclares the liveliness token (the plant sees this controller leave) ⇒ the summary.
    pub fn close(mut self) -> Result<ControllerSummary, BusError> {
        if let Some(token) = self.token.take() {
            token.undeclare().wait().map_err(BusError::zenoh)?;
        }
        self.summary.breakdown_us = self.breakdown.means_us();
        Ok(std::mem::take(&mut self.summary))
    }
}

/// The plant's description and the replies skipped before it.
#[derive(Debug, Clone)]
pub struct FetchedDescription {
    pub description: Description,
    /// Each skipped reply, named with why (undecodable, another session, no instance, does not
    /// fit).
    pub skipped: Vec<String>,
}

/// Queries the plant's description, retrying until `timeout`. Every reply is read: one that
/// does not decode, names another session, has no instance or does not pass `fits` is skipped
/// (another peer may answer on the key too), and the first valid one is the plant's. Without
/// one by `timeout`, the error names what was received.
pub fn fetch_description(
    session: &Session,
    session_name: &str,
    timeout: Duration,
    fits: &dyn Fn(&Description) -> Result<(), BusError>,
) -> Result<FetchedDescription, BusError> {
    let give_up = Instant::now() + timeout;
    let key = keys::description(session_name);
    let mut skipped = Vec::new();
    loop {
        // Every queryable, every reply: by default Zenoh asks only the best-matching one and
        // keeps one reply per key, which may be another peer's rather than the plant's.
        let replies = session
            .get(&key)
            .target(QueryTarget::All)
            .consolidation(ConsolidationMode::None)
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(BusError::zenoh)?;
        while let Ok(reply) = replies.recv() {
            let Ok(sample) = reply.result() else {
                skipped.push("an error reply".to_string());
                continue;
            };
            match judge_description(&sample.payload().to_bytes(), session_name, fits) {
                Ok(description) => return Ok(FetchedDescription { description, skipped }),
                Err(why) => skipped.push(why),
            }
        }
        if Instant::now() >= give_up {
            let received = match skipped.len() {
                0 => "no reply".to_string(),
                n => format!("{n} invalid replies: {}", skipped.join("; ")),
            };
            return Err(BusError::Timeout(format!(
                "no valid plant description on {key} within {timeout:?} ({received})"
            )));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A description reply ⇒ the plant's description, or why it is not.
fn judge_description(
    bytes: &[u8],
    session_name: &str,
    fits: &dyn Fn(&Description) -> Result<(), BusError>,
) -> Result<Description, String> {
    let description: Description = decode(bytes).map_err(|e| format!("undecodable ({} bytes: {e})", bytes.len()))?;
    if description.session != session_name {
        return Err(format!("of session {:?}, not {session_name:?}", description.session));
    }
    if description.instance.is_empty() {
        return Err(format!("scenario {:?} without an instance", description.scenario));
    }
    fits(&description).map_err(|e| format!("instance {:?} does not fit: {e}", description.instance))?;
    Ok(description)
}

/// The schema version a client speaks.
pub fn check_schema_version(description: &Description) -> Result<(), BusError> {
    if description.schema_version != SCHEMA_VERSION {
        return Err(BusError::Protocol(format!(
            "plant speaks schema version {}, this client {}",
            description.schema_version, SCHEMA_VERSION
        )));
    }
    Ok(())
}

/// Checks a description against what this controller was built for.
pub fn check_description(description: &Description, space: Space, joint_count: usize) -> Result<(), BusError> {
    check_schema_version(description)?;
    if description.space != space {
        return Err(BusError::Protocol(format!(
            "the plant is {:?}, this controller is built for a {space:?} plant",
            description.space
        )));
    }
    if description.joint_count as usize != joint_count {
        return Err(BusError::Protocol(format!(
            "plant has {} joints, the controller's model {}",
            description.joint_count, joint_count
        )));
    }
    Ok(())
}

/// Why a rejection of this controller's own command ends its run, or `None` for one that a slow
/// controller racing a fault or a swap meets (`wrong_step`, `not_active`: counted).
fn fatal(reason: &RejectReason) -> Option<String> {
    match reason {
        RejectReason::DuplicateId => {
            Some("another process has bound this controller id, none of its commands will be applied".into())
        }
        RejectReason::NoToken => Some("the plant does not see this process's liveliness token".into()),
        RejectReason::WrongLength { expected, got } => {
            Some(format!("{got} torques where the plant has {expected} joints"))
        }
        RejectReason::NonFinite { index } => Some(format!("torque {index} is not finite")),
        RejectReason::Undecodable { detail } => Some(format!("the plant could not decode it: {detail}")),
        RejectReason::WrongStep { .. } | RejectReason::NotActive { .. } => None,
    }
}

/// Which states of the plant's instance a controller acts on: `k` never below the highest seen
/// and never one it already answered.
#[derive(Debug, Default)]
struct StateOrder {
    highest_seen: Option<u64>,
    last_answered: Option<u64>,
}

impl StateOrder {
    /// Whether state `k` is in order (and, if so, notes it as seen).
    fn admit(&mut self, k: u64) -> bool {
        let stale = self.highest_seen.is_some_and(|h| k < h) || self.last_answered.is_some_and(|a| k <= a);
        if !stale {
            self.highest_seen = Some(k);
        }
        !stale
    }

    fn answered(&mut self, k: u64) {
        self.last_answered = Some(k);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_controller_of_the_other_space_is_refused_by_the_description() {
        let setup = handsim_controller::paper002::setups::four_and_three_dof_fingers().unwrap();
        let model = handsim_plant::spatial::Model::new(&setup.model).unwrap();
        let d = handsim_scenario::spatial::wire::description(&model, "s", "paper002", 1_000_000, Default::default());
        assert_eq!(
            (d.joint_count, d.object, d.space),
            (7, handsim_schemas::ObjectKind::Sphere, Space::Spatial)
        );
        check_description(&d, Space::Spatial, 7).unwrap();
        let e = check_description(&d, Space::Planar, 7).unwrap_err();
        assert!(e.to_string().contains("the plant is Spatial"), "{e}");
        assert!(check_description(&d, Space::Spatial, 6).is_err());
    }

    fn planar_description() -> Description {
        let mut d =
            handsim_scenario::kind::describe_fingers([("f", 2, 0.01)].into_iter(), "s", "x", 1, Default::default());
        d.instance = crate::plant_service::new_instance();
        d
    }

    #[test]
    fn description_replies_are_judged_and_the_skipped_ones_named() {
        let fits = |d: &Description| check_description(d, Space::Planar, 2);
        let good = planar_description();
        assert_eq!(judge_description(&encode(&good).unwrap(), "s", &fits), Ok(good.clone()));
        let garbage = judge_description(b"\xc1 garbage", "s", &fits).unwrap_err();
        assert!(garbage.starts_with("undecodable (9 bytes"), "{garbage}");
        let other = judge_description(&encode(&good).unwrap(), "t", &fits).unwrap_err();
        assert_eq!(other, r#"of session "s", not "t""#);
        let anonymous = Description {
            instance: String::new(),
            ..good.clone()
        };
        let why = judge_description(&encode(&anonymous).unwrap(), "s", &fits).unwrap_err();
        assert_eq!(why, r#"scenario "x" without an instance"#);
        let bigger = Description {
            joint_count: 3,
            ..good.clone()
        };
        let why = judge_description(&encode(&bigger).unwrap(), "s", &fits).unwrap_err();
        assert!(why.contains("does not fit: plant has 3 joints"), "{why}");
        assert!(why.contains(&good.instance), "{why}");
    }

    #[test]
    fn plant_instances_are_fresh_and_hexadecimal() {
        let (a, b) = (
            crate::plant_service::new_instance(),
            crate::plant_service::new_instance(),
        );
        assert_ne!(a, b);
        assert!(a.len() == 32 && a.bytes().all(|c| c.is_ascii_hexdigit()), "{a}");
    }

    #[test]
    fn states_are_taken_in_k_order_each_answered_once() {
        let mut order = StateOrder::default();
        assert!(order.admit(0));
        order.answered(0);
        assert!(!order.admit(0), "already answered");
        assert!(order.admit(5));
        assert!(order.admit(5), "seen, not answered: a takeover at the same k");
        assert!(!order.admit(4), "below the highest seen");
        order.answered(5);
        assert!(!order.admit(5));
        assert!(order.admit(6));
    }

    #[test]
    fn only_fatal_rejections_end_a_run() {
        for (reason, kind) in [
            (RejectReason::DuplicateId, "duplicate_id"),
            (RejectReason::NoToken, "no_token"),
            (RejectReason::WrongLength { expected: 8, got: 7 }, "wrong_length"),
            (RejectReason::NonFinite { index: 3 }, "non_finite"),
            (RejectReason::Undecodable { detail: "eof".into() }, "undecodable"),
        ] {
            assert_eq!(reason.kind(), kind);
            assert!(fatal(&reason).is_some(), "{kind}");
        }
        assert_eq!(fatal(&RejectReason::WrongStep { expected: 2, got: 1 }), None);
        assert_eq!(fatal(&RejectReason::NotActive { active: "a".into() }), None);
    }

    #[test]
    fn what_was_ignored_is_named_in_one_line() {
        let summary = ControllerSummary {
            foreign_states: 3,
            stale_states: 1,
            skipped_descriptions: vec!["undecodable (2 bytes: eof)".into()],
            ..ControllerSummary::default()
        };
        assert_eq!(
            summary.ignored(),
            "3 states of another instance; 1 stale or reordered states; \
             skipped description reply: undecodable (2 bytes: eof)"
        );
        assert_eq!(ControllerSummary::default().ignored(), "");
    }
}
