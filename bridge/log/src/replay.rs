//! Replaying a recorded run: [`verify`] re-simulates it bit for bit, for every plant kind.
//!
//! **Verification.** From the scenario attached to the log, the plant is rebuilt at its
//! initial state; then the log is walked in bus order:
//! * every `state` message must equal, byte for byte, the state the re-simulated plant
//!   publishes at that step (with the recorded `active_controller`, a bus-level choice);
//! * the torques applied over step `k` are those of a **recorded command** for `k` from the
//!   controller the plant says it applied (`ground_truth.controller_id`, matched on the exact
//!   torques), or, for a held step (policy `hold`, empty controller id), the previous torques;
//! * the re-simulated plant steps with them, and the recorded `ground_truth` `k+1` must equal
//!   the re-encoded one byte for byte (every position, velocity, force, energy, residual,
//!   event and the command's signals).
//!
//! A tampered command (its torques no longer match what was applied), state or ground truth,
//! or a plant that is not deterministic, shows as the first divergence: the message, its step
//! and the first differing field. Which of several commands the plant *chose* (duplicate ids,
//! late commands) is not re-decided here: the plant's acceptance rules are tested on their own.

use std::collections::BTreeMap;
use std::path::Path;

use handsim_scenario::{AnyScenario, KindVisitor, PlantKind, RecordedReport, Scenario, ScenarioError, SimPlant};
use handsim_schemas::{keys, Command, Description, GroundTruth, State};
use handsim_wire::codec::{decode, encode};
use thiserror::Error;

use crate::mcap_log::{Log, LogError, LoggedMessage};

#[derive(Debug, Error)]
pub enum ReplayError {
    #[error(transparent)]
    Log(#[from] LogError),
    #[error("the recorded scenario {file}: {source}")]
    Scenario { file: String, source: Box<ScenarioError> },
    #[error("{0}")]
    Malformed(String),
}

/// The first place where the log and the re-simulation disagree.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    /// Index of the message in the log (0-based, file order).
    pub message_index: usize,
    pub topic: String,
    pub k: u64,
    /// What differs (e.g. the first differing field with both values).
    pub detail: String,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "message #{} on {} (step {}): {}",
            self.message_index, self.topic, self.k, self.detail
        )
    }
}

/// What verification checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Verification {
    pub states_checked: u64,
    pub ground_truths_checked: u64,
    pub steps_simulated: u64,
    /// `None`: every checked message matched.
    pub divergence: Option<Divergence>,
    /// The log's tail was truncated (a killed recorder): verification covers what it holds.
    pub truncated: Option<String>,
}

/// Re-simulates `log` from its scenario and commands and compares every state and ground truth.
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

fn verify_with<K: PlantKind>(
    log: &Log,
    mut plant: K::Plant,
    scenario: &Scenario<K>,
) -> Result<Verification, ReplayError> {
    type P<K> = <K as PlantKind>::Plant;
    let (sensors, control_period_ns) = (scenario.sensors, scenario.timing.control_period_ns);
    let steps = StepMessages::of(log, keys::ground_truth_suffix(<P<K> as SimPlant>::SPACE))?;
    let mut result = Verification {
        states_checked: 0,
        ground_truths_checked: 0,
        steps_simulated: 0,
        divergence: None,
        truncated: log.truncated.clone(),
    };
    let mut torques = vec![0.0; plant.joint_count()];
    let mut applied: Option<Command> = None;
    let mut k = plant.report().step();
    loop {
        // Ground truth k (the initial one, or the outcome of step k−1), then every state k.
        if let Some((index, recorded)) = steps.ground_truths.get(&k) {
            let expected = plant.ground_truth(&torques, applied.as_ref());
            if let Some(detail) = compare(&expected, &recorded.data)? {
                result.divergence = Some(divergence(*index, recorded, k, detail));
                break;
            }
            result.ground_truths_checked += 1;
        }
        for (index, recorded) in steps.states.get(&k).into_iter().flatten() {
            let state: State = decode_at(recorded, *index)?;
            let expected = plant.state(sensors, &state.active_controller);
            if let Some(detail) = compare(&expected, &recorded.data)? {
                result.divergence = Some(divergence(*index, recorded, k, detail));
                break;
            }
            result.states_checked += 1;
        }
        if result.divergence.is_some() {
            break;
        }
        // Step k → k+1 with the command ground truth k+1 says was applied.
        let Some((index, next)) = steps.ground_truths.get(&(k + 1)) else {
            break;
        };
        let next_truth: AppliedTruth = decode_at(next, *index)?;
        let commands = steps.commands.get(&k).map_or(&[][..], Vec::as_slice);
        let command = match applied_command(&next_truth, commands, k, &torques) {
            Ok(command) => command,
            Err(detail) => {
                result.divergence = Some(divergence(*index, next, k + 1, detail));
                break;
            }
        };
        torques.copy_from_slice(&command.torques_nm);
        if let Err(e) = plant.advance(control_period_ns, &torques) {
            let detail = format!("the re-simulated plant failed: {e}");
            result.divergence = Some(divergence(*index, next, k + 1, detail));
            break;
        }
        result.steps_simulated += 1;
        applied = Some(command);
        k += 1;
    }
    Ok(result)
}

fn divergence(message_index: usize, message: &LoggedMessage, k: u64, detail: String) -> Divergence {
    Divergence {
        message_index,
        topic: message.topic.clone(),
        k,
        detail,
    }
}

/// A log's states, commands and ground truths by step, with their indices in the log. (The
/// plant publishes state k+1 before ground truth k+1, so verification goes by step, not by
/// file order.)
struct StepMessages<'a> {
    states: BTreeMap<u64, Vec<(usize, &'a LoggedMessage)>>,
    /// Decodable commands answering each step, in arrival order (an undecodable one was
    /// rejected by the plant: it cannot have been applied).
    commands: BTreeMap<u64, Vec<Command>>,
    /// The first ground truth of each step.
    ground_truths: BTreeMap<u64, (usize, &'a LoggedMessage)>,
}

impl<'a> StepMessages<'a> {
    /// Ground truths on the topic of `ground_truth_suffix`.
    fn of(log: &'a Log, ground_truth_suffix: &str) -> Result<Self, ReplayError> {
        let (state_topic, command_topic, gt_topic) = (
            log.topic(keys::STATE),
            log.topic(keys::COMMAND),
            log.topic(ground_truth_suffix),
        );
        let mut steps = Self {
            states: BTreeMap::new(),
            commands: BTreeMap::new(),
            ground_truths: BTreeMap::new(),
        };
        for (index, message) in log.messages.iter().enumerate() {
            if message.topic == state_topic {
                let state: State = decode_at(message, index)?;
                steps.states.entry(state.k).or_default().push((index, message));
            } else if message.topic == command_topic {
                if let Ok(command) = decode::<Command>(&message.data) {
                    steps.commands.entry(command.k).or_default().push(command);
                }
            } else if message.topic == gt_topic {
                let truth: AppliedTruth = decode_at(message, index)?;
                steps.ground_truths.entry(truth.k).or_insert((index, message));
            }
        }
        Ok(steps)
    }
}

/// The command applied over step `k`, as the plant's ground truth `k+1` names it: a recorded
/// command of that controller with exactly the applied torques, or a hold of `previous`.
fn applied_command(recorded: &AppliedTruth, commands: &[Command], k: u64, previous: &[f64]) -> Result<Command, String> {
    let controller = recorded.controller_id.as_deref().unwrap_or("");
    if controller.is_empty() {
        if !bitwise_eq(&recorded.torques_nm, previous) {
            return Err(format!(
                "held step: applied torques {:?} differ from the previous ones {previous:?}",
                recorded.torques_nm
            ));
        }
        return Ok(Command {
            k,
            controller_id: String::new(),
            torques_nm: previous.to_vec(),
            instance: None,
            signals: Vec::new(),
        });
    }
    commands
        .iter()
        .find(|c| c.controller_id == controller && bitwise_eq(&c.torques_nm, &recorded.torques_nm))
        .cloned()
        .ok_or_else(|| {
            let of_controller = commands.iter().filter(|c| c.controller_id == controller).count();
            format!(
                "no recorded command for step {k} from {controller:?} has the applied torques {:?} \
                 ({of_controller} recorded command(s) from it for this step)",
                recorded.torques_nm
            )
        })
}

fn bitwise_eq(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

fn decode_at<T: serde::de::DeserializeOwned>(message: &LoggedMessage, index: usize) -> Result<T, ReplayError> {
    decode(&message.data).map_err(|e| ReplayError::Malformed(format!("message #{index} on {}: {e}", message.topic)))
}

/// `None` if `expected` encodes to exactly `recorded`; else the first differing field.
fn compare<T: serde::Serialize>(expected: &T, recorded: &[u8]) -> Result<Option<String>, ReplayError> {
    let bytes = encode(expected).map_err(|e| ReplayError::Malformed(e.to_string()))?;
    if bytes == recorded {
        return Ok(None);
    }
    let expected: serde_json::Value = decode(&bytes).map_err(ReplayError::Malformed)?;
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
        .ok_or_else(|| ReplayError::Malformed("the log has no description message".into()))?;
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
        let recorded = [command("other", vec![0.5, -0.25]), command("pd", vec![0.5, -0.25])];
        assert_eq!(
            applied_command(&read(&gt), &recorded, 5, &[0.0, 0.0]).unwrap(),
            recorded[1]
        );
        // One ulp off: not the applied command.
        let tampered = [command("pd", vec![0.5, f64::from_bits((-0.25f64).to_bits() + 1)])];
        let err = applied_command(&read(&gt), &tampered, 5, &[0.0, 0.0]).unwrap_err();
        assert!(err.contains("1 recorded command(s)"), "{err}");
        // A held step keeps the previous torques.
        let held = GroundTruth {
            controller_id: Some(String::new()),
            ..gt.clone()
        };
        assert!(applied_command(&read(&held), &[], 5, &[0.5, -0.25]).is_ok());
        assert!(applied_command(&read(&held), &[], 5, &[0.5, 0.0]).is_err());
    }
}
