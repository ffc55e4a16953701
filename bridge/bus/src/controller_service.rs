//! The controller service: answers the plant's states with a [`Law`] of any plant kind.
//!
//! ```text
//! fetch the Description (query on handsim/<s>/description, retried) and check it
//! declare: state subscriber, event subscriber, command publisher (Block)
//! declare the liveliness token handsim/<s>/controllers/<id>   (after the subscribers, so
//!   that the plant, which waits for the token, never publishes a state nobody receives)
//! for each State: if state.active_controller == id → (reset on takeover) → step → Command k
//! on Event::RunFinished: undeclare the token and return
//! on the plant's liveliness token disappearing (handsim/<s>/plant): BusError::PlantGone
//! ```
//! States addressed to another controller are only counted (standby): this controller is
//! ready to take over at a step boundary (swap, or a pause resumed by a swap request).

use std::sync::Arc;
use std::time::{Duration, Instant};

use handsim_scenario::Law;
use handsim_schemas::{keys, Command, Description, Event, FinishReason, Space, State, SCHEMA_VERSION};
use handsim_wire::codec::{decode, encode, ENCODING};
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

use crate::inbox::{Inbox, WaitStrategy};
use crate::BusError;

#[derive(Debug, Clone)]
pub struct ControllerOptions {
    pub session: String,
    /// This controller's id (its liveliness token's last chunk).
    pub id: String,
    pub wait: WaitStrategy,
    /// How long to look for the plant's description.
    pub start_timeout: Duration,
    /// Give up when no state arrives for this long (`None`: wait for ever).
    pub idle_timeout: Option<Duration>,
    /// Publish without batching (Zenoh `express`).
    pub express: bool,
    /// Testing aid: wait this long before computing each answer (a slow law), to exercise the
    /// plant's deadline and fault policies.
    pub answer_delay: Duration,
}

impl Default for ControllerOptions {
    fn default() -> Self {
        Self {
            session: keys::DEFAULT_SESSION.into(),
            id: "controller".into(),
            wait: WaitStrategy::Block,
            start_timeout: Duration::from_secs(30),
            idle_timeout: None,
            express: true,
            answer_delay: Duration::ZERO,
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
    /// How the run ended, when the plant said so.
    pub finished: Option<FinishReason>,
}

enum Input {
    /// Boxed: a state is large beside the other inputs.
    State(Result<Box<State>, String>),
    Finished(FinishReason),
    /// The plant's liveliness token disappeared.
    PlantGone,
}

/// Queries the plant's description, retrying until `timeout`.
pub fn fetch_description(session: &Session, session_name: &str, timeout: Duration) -> Result<Description, BusError> {
    let give_up = Instant::now() + timeout;
    let key = keys::description(session_name);
    loop {
        let replies = session
            .get(&key)
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(BusError::zenoh)?;
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result() {
                let description: Description = decode(&sample.payload().to_bytes())
                    .map_err(|e| BusError::Protocol(format!("undecodable description: {e}")))?;
                return Ok(description);
            }
        }
        if Instant::now() >= give_up {
            return Err(BusError::Timeout(format!(
                "no plant answered on {key} within {timeout:?}"
            )));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Checks a description against what this controller was built for.
pub fn check_description(description: &Description, space: Space, joint_count: usize) -> Result<(), BusError> {
    if description.schema_version != SCHEMA_VERSION {
        return Err(BusError::Protocol(format!(
            "plant speaks schema version {}, this controller {}",
            description.schema_version, SCHEMA_VERSION
        )));
    }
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

/// Runs `law` against the plant of `options.session` until the run finishes.
pub fn run(
    session: &Session,
    law: &mut dyn Law,
    joint_count: usize,
    options: &ControllerOptions,
) -> Result<ControllerSummary, BusError> {
    if !keys::is_valid_name(&options.id) || !keys::is_valid_name(&options.session) {
        return Err(BusError::Protocol(format!(
            "invalid session {:?} or controller id {:?}",
            options.session, options.id
        )));
    }
    let s = &options.session;
    let description = fetch_description(session, s, options.start_timeout)?;
    check_description(&description, law.space(), joint_count)?;

    let inbox = Arc::new(Inbox::new(options.wait));
    let _state_sub = {
        let inbox = inbox.clone();
        session
            .declare_subscriber(keys::state(s))
            .callback(move |sample| inbox.push(Input::State(decode(&sample.payload().to_bytes()).map(Box::new))))
            .wait()
            .map_err(BusError::zenoh)?
    };
    let _event_sub = {
        let inbox = inbox.clone();
        session
            .declare_subscriber(keys::event(s))
            .callback(move |sample| {
                if let Ok(Event::RunFinished { reason, .. }) = decode::<Event>(&sample.payload().to_bytes()) {
                    inbox.push(Input::Finished(reason));
                }
            })
            .wait()
            .map_err(BusError::zenoh)?
    };
    let _plant_sub = {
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
        .declare_token(keys::controller_token(s, &options.id))
        .wait()
        .map_err(BusError::zenoh)?;

    let mut summary = ControllerSummary::default();
    let mut was_active = false;
    let mut command = Command {
        k: 0,
        controller_id: options.id.clone(),
        torques_nm: vec![0.0; joint_count],
        instance: Some(session.zid().to_string()),
        signals: Vec::new(),
    };
    let result = loop {
        let deadline = options.idle_timeout.map(|t| Instant::now() + t);
        let Some(input) = inbox.pop(deadline) else {
            break Err(BusError::Timeout(format!("no state for {:?}", options.idle_timeout)));
        };
        let state = match input {
            Input::Finished(reason) => {
                summary.finished = Some(reason);
                break Ok(());
            }
            Input::PlantGone => {
                let last = summary
                    .last_k
                    .map_or_else(|| "before any state".into(), |k| format!("after state {k}"));
                break Err(BusError::PlantGone(format!(
                    "the plant of session {s:?} left without finishing the run ({last}): its process exited or was killed"
                )));
            }
            Input::State(Err(_)) => {
                summary.undecodable_states += 1;
                continue;
            }
            Input::State(Ok(state)) => state,
        };
        if state.active_controller != options.id {
            was_active = false;
            summary.standby_states += 1;
            continue;
        }
        if !was_active {
            law.reset();
            summary.takeovers += 1;
            was_active = true;
        }
        std::thread::sleep(options.answer_delay);
        if let Err(e) = law.answer(&state, &mut command.torques_nm, &mut command.signals) {
            break Err(BusError::Law(e));
        }
        command.k = state.k;
        command_pub.put(encode(&command)?).wait().map_err(BusError::zenoh)?;
        summary.answered += 1;
        summary.first_k.get_or_insert(state.k);
        summary.last_k = Some(state.k);
    };
    token.undeclare().wait().map_err(BusError::zenoh)?;
    result.map(|()| summary)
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
}
