//! `replay::verify` against tampered, damaged and cut copies of a recorded run: each attack
//! is caught and named, and only the complete, untampered log verifies.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::{record, rewrite, step_of, temp_dir, RunShape, PLANAR, SPATIAL};
use handsim_log::mcap_log;
use handsim_log::replay::{self, Divergence, Outcome, ReplayError, Verification};
use handsim_schemas::{keys, GroundTruth, State};
use handsim_wire::codec::{decode, encode};

/// The planar run, recorded once, and its last step.
fn recorded() -> &'static (PathBuf, u64) {
    static RUN: OnceLock<(PathBuf, u64)> = OnceLock::new();
    RUN.get_or_init(|| record(&temp_dir("recorded"), PLANAR, RunShape::default()))
}

fn verify(path: &Path) -> Result<Verification, ReplayError> {
    replay::verify(&mcap_log::read(path).unwrap())
}

/// A copy of the recorded run with `edit` applied (see [`rewrite`]), 100 messages a chunk.
fn tampered(name: &str, edit: impl FnMut(&str, &[u8]) -> Option<Vec<u8>>) -> PathBuf {
    let target = temp_dir(name).join("run.mcap");
    rewrite(&recorded().0, &target, 100, edit)
}

/// The divergence `path` verifies to (and its whole verdict, printed).
fn diverges(path: &Path) -> Divergence {
    let v = verify(path).unwrap();
    println!("{v}");
    assert!(v.to_string().starts_with("DIVERGES at "), "{v}");
    match v.outcome {
        Outcome::Diverged(d) => d,
        other => panic!("expected a divergence, got {other:?}"),
    }
}

fn topic(suffix: &str) -> String {
    format!("handsim/{}/{suffix}", common::SESSION)
}

#[test]
fn a_recorded_run_verifies_every_message_and_a_plain_copy_too() {
    let (path, steps) = recorded();
    let log = mcap_log::read(path).unwrap();
    let plant_events = log
        .messages
        .iter()
        .filter(|m| m.topic == topic(keys::EVENT) && step_of(&m.data).is_none())
        .count() as u64;
    assert!(plant_events > 0, "the scenario must produce plant events");
    for path in [path.clone(), tampered("copy", |_, data| Some(data.to_vec()))] {
        let v = verify(&path).unwrap();
        assert_eq!(v.outcome, Outcome::Verified, "{v}");
        assert_eq!(
            (
                v.states_checked,
                v.ground_truths_checked,
                v.steps_simulated,
                v.commands_checked
            ),
            (steps + 1, steps + 1, *steps, steps + 1)
        );
        // The plant's events, joined, activated, finished.
        assert_eq!(v.events_checked, plant_events + 3);
        assert_eq!(v.descriptions_checked, 2);
        assert_eq!((v.verified_through, v.finished_at), (Some(*steps), Some(*steps)));
        assert!(v.to_string().starts_with(&format!(
            "verified bit for bit: {} states, {} ground truths, {steps} steps re-simulated",
            steps + 1,
            steps + 1
        )));
    }
}

#[test]
fn a_takeover_after_a_pause_publishes_the_state_again_and_verification_counts_it() {
    let dir = temp_dir("takeover");
    let (path, steps) = record(&dir, PLANAR, RunShape { takeover_at: Some(200) });
    let v = verify(&path).unwrap();
    assert_eq!(v.outcome, Outcome::Verified, "{v}");
    assert_eq!(v.states_checked, steps + 2);
    // Without the state published again for the new controller: missing.
    let mut seen = 0;
    let dropped = rewrite(&path, &dir.join("dropped.mcap"), 100, |suffix, data| {
        let again = suffix == keys::STATE && step_of(data) == Some(200) && {
            seen += 1;
            seen == 2
        };
        (!again).then(|| data.to_vec())
    });
    let d = diverges(&dropped);
    assert_eq!(
        (d.k, d.topic.as_str(), d.message_index),
        (200, topic(keys::STATE).as_str(), None)
    );
    assert!(d.detail.contains("addressed to \"backup\" is missing"), "{d}");
    // Addressed to the old controller instead: the bytes differ.
    let mut seen = 0;
    let readdressed = rewrite(&path, &dir.join("readdressed.mcap"), 100, |suffix, data| {
        if suffix == keys::STATE && step_of(data) == Some(200) {
            seen += 1;
            if seen == 2 {
                let mut s: State = decode(data).unwrap();
                s.active_controller = "controller".into();
                return Some(encode(&s).unwrap());
            }
        }
        Some(data.to_vec())
    });
    assert!(diverges(&readdressed).detail.contains("active_controller"));
}

#[test]
fn a_spatial_run_verifies() {
    let (path, steps) = record(&temp_dir("spatial"), SPATIAL, RunShape::default());
    let v = verify(&path).unwrap();
    assert_eq!(v.outcome, Outcome::Verified, "{v}");
    assert_eq!((v.states_checked, v.ground_truths_checked), (steps + 1, steps + 1));
}

#[test]
fn deleting_the_middle_half_of_the_states_is_caught_at_the_first_missing_one() {
    let steps = recorded().1;
    let path = tampered("middle-half", |suffix, data| {
        let k = step_of(data).unwrap_or(0);
        (suffix != keys::STATE || !(steps / 4..3 * steps / 4).contains(&k)).then(|| data.to_vec())
    });
    let d = diverges(&path);
    assert_eq!((d.k, d.message_index), (steps / 4, None));
    assert_eq!(d.topic, topic(keys::STATE));
    assert!(d.detail.contains("is missing"), "{d}");
}

#[test]
fn a_state_of_another_instance_is_not_the_plants_and_is_counted_apart() {
    let path = tampered("foreign-instance", |suffix, data| {
        let mut data = data.to_vec();
        if suffix == keys::STATE && step_of(&data) == Some(10) {
            let mut s: State = decode(&data).unwrap();
            s.instance = "stranger".into();
            data = encode(&s).unwrap();
        }
        Some(data)
    });
    let v = verify(&path).unwrap();
    assert_eq!(v.intrusions, 1, "{v}");
    // Without the plant's own state 10, it is missing.
    let d = diverges(&path);
    assert_eq!((d.k, d.message_index), (10, None));
    assert!(d.detail.contains("is missing"), "{d}");
}

#[test]
fn deleting_every_other_state_is_caught_at_step_1() {
    let path = tampered("every-other", |suffix, data| {
        (suffix != keys::STATE || step_of(data).unwrap().is_multiple_of(2)).then(|| data.to_vec())
    });
    let d = diverges(&path);
    assert_eq!((d.k, d.topic), (1, topic(keys::STATE)));
}

#[test]
fn deleting_all_states_is_caught_at_step_0() {
    let path = tampered("no-states", |suffix, data| {
        (suffix != keys::STATE).then(|| data.to_vec())
    });
    let d = diverges(&path);
    assert_eq!((d.k, d.topic), (0, topic(keys::STATE)));
}

#[test]
fn deleting_all_ground_truths_is_caught_at_step_0() {
    let path = tampered("no-truths", |suffix, data| {
        (suffix != keys::GROUND_TRUTH).then(|| data.to_vec())
    });
    let d = diverges(&path);
    assert_eq!((d.k, d.topic.as_str()), (0, topic(keys::GROUND_TRUTH).as_str()));
    assert!(d.detail.contains("no ground truth for step 0"), "{d}");
}

#[test]
fn a_log_without_messages_verifies_nothing() {
    let path = tampered("empty", |_, _| None);
    let v = verify(&path).unwrap();
    assert!(matches!(v.outcome, Outcome::EndsEarly { .. }), "{v}");
    assert_eq!(v.verified_through, None);
    assert!(
        v.to_string()
            .starts_with("verified no step; the log ends early (no run_finished event)"),
        "{v}"
    );
}

#[test]
fn one_flipped_byte_in_a_states_active_controller_is_caught() {
    let path = tampered("active-controller", |suffix, data| {
        let mut data = data.to_vec();
        if suffix == keys::STATE && step_of(&data) == Some(100) {
            // The value, after the key `active_controller`.
            let at = data.windows(10).rposition(|w| w == b"controller").unwrap();
            data[at + 4] ^= 0x01; // "controller" ⇒ "contsoller"
        }
        Some(data)
    });
    let d = diverges(&path);
    assert_eq!(d.k, 100);
    assert!(d.message_index.is_some());
    assert!(
        d.detail
            .contains("active_controller: re-simulated \"controller\", recorded \"contsoller\""),
        "{d}"
    );
}

/// The recorded run in chunks of 200 messages, and the offsets and lengths of its chunks.
fn chunked(name: &str) -> (PathBuf, Vec<(u64, u64)>) {
    let path = temp_dir(name).join("run.mcap");
    rewrite(&recorded().0, &path, 200, |_, data| Some(data.to_vec()));
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let chunks = summary
        .chunk_indexes
        .iter()
        .map(|c| (c.chunk_start_offset, c.chunk_length))
        .collect();
    (path, chunks)
}

#[test]
fn a_chunk_failing_its_crc_is_reported_with_its_offset_and_the_chunks_after_it_are_read() {
    let (path, chunks) = chunked("crc");
    assert!(chunks.len() >= 5, "{chunks:?}");
    let total = mcap_log::read(&path).unwrap().messages.len();
    let (offset, length) = chunks[chunks.len() / 2];
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[(offset + length / 2) as usize] ^= 0x40;
    std::fs::write(&path, &bytes).unwrap();

    let log = mcap_log::read(&path).unwrap();
    assert_eq!(log.truncated, None);
    assert_eq!(log.corrupt.len(), 1, "{:?}", log.corrupt);
    assert_eq!(log.corrupt[0].offset, offset);
    assert!(log.corrupt[0].detail.starts_with("chunk: "), "{:?}", log.corrupt);
    // Only that chunk's 200 messages are lost; the last one (run_finished) is there.
    assert_eq!(log.messages.len(), total - 200);
    assert_eq!(log.messages.last().unwrap().topic, topic(keys::EVENT));

    let v = replay::verify(&log).unwrap();
    let steps = recorded().1;
    let Outcome::Partial {
        unreadable_from: Some(from),
        unreadable_to: Some(to),
        ..
    } = v.outcome
    else {
        panic!("expected a partial verification: {v}");
    };
    let verified = v.verified_through.unwrap();
    assert_eq!(from, verified + 1);
    assert!(0 < verified && from <= to && to < steps, "{v}");
    let text = v.to_string();
    assert!(
        text.starts_with(&format!(
            "partial: steps 0..{verified} verified, {from}..{to} unreadable (the record at byte {offset}: chunk: "
        )),
        "{text}"
    );
    assert!(
        text.contains(&format!("; steps {}..{steps} not re-simulated", to + 1)),
        "{text}"
    );
}

#[test]
fn a_log_cut_mid_chunk_verifies_its_prefix_and_says_it_ends_early() {
    let (path, chunks) = chunked("cut");
    let (offset, length) = chunks[chunks.len() - 3];
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..(offset + length / 2) as usize]).unwrap();
    let log = mcap_log::read(&path).unwrap();
    assert!(log.truncated.is_some());
    let v = replay::verify(&log).unwrap();
    assert!(matches!(v.outcome, Outcome::EndsEarly { .. }), "{v}");
    let verified = v.verified_through.unwrap();
    assert!(verified > 0 && verified < recorded().1, "{v}");
    assert!(
        v.to_string().starts_with(&format!(
            "verified steps 0..{verified}; the log ends early (the record at byte {offset} is cut"
        )),
        "{v}"
    );
}

#[test]
fn a_killed_plant_leaves_a_prefix_that_verifies_but_a_gap_before_the_end_does_not() {
    // Everything from state 300 on is lost (no run_finished): steps 0..299 verify.
    let mut over = false;
    let path = tampered("killed", |suffix, data| {
        over |= suffix == keys::STATE && step_of(data) == Some(300);
        (!over).then(|| data.to_vec())
    });
    let v = verify(&path).unwrap();
    assert!(matches!(v.outcome, Outcome::EndsEarly { .. }), "{v}");
    assert_eq!((v.verified_through, v.finished_at), (Some(299), None));
    // The same with ground truth 100 deleted: a gap, not an early end.
    let mut over = false;
    let path = tampered("killed-gap", |suffix, data| {
        over |= suffix == keys::STATE && step_of(data) == Some(300);
        let gap = suffix == keys::GROUND_TRUTH && step_of(data) == Some(100);
        (!over && !gap).then(|| data.to_vec())
    });
    assert_eq!(diverges(&path).k, 100);
}

#[test]
fn the_run_must_be_complete_up_to_its_run_finished() {
    let steps = recorded().1;
    // The last state's command (recorded, not applied) is part of the run.
    let path = tampered("last-command", |suffix, data| {
        (suffix != keys::COMMAND || step_of(data) != Some(steps)).then(|| data.to_vec())
    });
    let d = diverges(&path);
    assert_eq!((d.k, d.topic), (steps, topic(keys::COMMAND)));
    // So are the descriptions, the activation and the plant's events.
    let path = tampered("no-description", |suffix, data| {
        (suffix != keys::DESCRIPTION).then(|| data.to_vec())
    });
    assert_eq!(diverges(&path).topic, topic(keys::DESCRIPTION));
    let path = tampered("no-activation", |suffix, data| {
        let activation = suffix == keys::EVENT && String::from_utf8_lossy(data).contains("controller_activated");
        (!activation).then(|| data.to_vec())
    });
    assert!(diverges(&path)
        .detail
        .contains("no controller_activated before state 0"));
    let mut first = true;
    let path = tampered("no-plant-event", |suffix, data| {
        let drop = suffix == keys::EVENT && step_of(data).is_none() && std::mem::take(&mut first);
        (!drop).then(|| data.to_vec())
    });
    assert_eq!(diverges(&path).topic, topic(keys::EVENT));
    // A description the scenario does not give.
    let path = tampered("description", |suffix, data| {
        let mut data = data.to_vec();
        if suffix == keys::DESCRIPTION {
            let mut d: handsim_schemas::Description = decode(&data).unwrap();
            d.fingers[0].tip_radius_m *= 2.0;
            data = encode(&d).unwrap();
        }
        Some(data)
    });
    assert!(diverges(&path).detail.starts_with("fingers[0].tip_radius_m"));
    // A ground truth twice.
    let path = tampered("twice", |suffix, data| {
        let mut data = data.to_vec();
        if suffix == keys::GROUND_TRUTH && step_of(&data) == Some(8) {
            let mut gt: GroundTruth = decode(&data).unwrap();
            gt.k = 7;
            data = encode(&gt).unwrap();
        }
        Some(data)
    });
    assert!(diverges(&path).detail.contains("a second ground truth for step 7"));
}

#[test]
fn without_run_finished_a_complete_run_still_only_ends_early() {
    let path = tampered("no-finish", |suffix, data| {
        let finished = suffix == keys::EVENT && String::from_utf8_lossy(data).contains("run_finished");
        (!finished).then(|| data.to_vec())
    });
    let v = verify(&path).unwrap();
    assert!(matches!(v.outcome, Outcome::EndsEarly { .. }), "{v}");
    assert_eq!(v.verified_through, Some(recorded().1));
}

#[test]
fn malformed_messages_are_errors_that_name_the_message_not_panics() {
    // A ground truth with one torque too many (the applied torques are copied into the plant's).
    let path = tampered("torque-length", |suffix, data| {
        let mut data = data.to_vec();
        if suffix == keys::GROUND_TRUTH && step_of(&data) == Some(50) {
            let mut gt: GroundTruth = decode(&data).unwrap();
            gt.torques_nm.push(0.0);
            data = encode(&gt).unwrap();
        }
        Some(data)
    });
    let joints = handsim_wire::codec::decode::<GroundTruth>(
        &mcap_log::read(&recorded().0)
            .unwrap()
            .messages
            .iter()
            .find(|m| m.topic == topic(keys::GROUND_TRUTH))
            .unwrap()
            .data,
    )
    .unwrap()
    .torques_nm
    .len();
    let err = verify(&path).unwrap_err().to_string();
    assert!(
        err.contains(&format!(
            "on {}: torques_nm has {} values; the plant has {joints} joints",
            topic(keys::GROUND_TRUTH),
            joints + 1
        )),
        "{err}"
    );
    // A state whose joint angles are a string.
    let path = tampered("wrong-type", |suffix, data| {
        let mut data = data.to_vec();
        if suffix == keys::STATE && step_of(&data) == Some(10) {
            let mut v: serde_json::Value = decode(&data).unwrap();
            v["q_rad"] = "angles".into();
            data = encode(&v).unwrap();
        }
        Some(data)
    });
    let err = verify(&path).unwrap_err();
    assert!(
        matches!(&err, ReplayError::Malformed { topic: t, problem, .. } if *t == topic(keys::STATE) && problem.contains("invalid type")),
        "{err}"
    );
    // A state for a step beyond the run's end.
    let path = tampered("huge-k", |suffix, data| {
        let mut data = data.to_vec();
        if suffix == keys::STATE && step_of(&data) == Some(3) {
            let mut s: State = decode(&data).unwrap();
            s.k = u64::MAX;
            data = encode(&s).unwrap();
        }
        Some(data)
    });
    let d = diverges(&path);
    assert_eq!(d.k, 3, "{d}");
}

#[test]
fn a_channel_with_another_encoding_is_caught() {
    let source = &recorded().0;
    let target = temp_dir("channel-encoding").join("run.mcap");
    let mut json = None;
    let path = common::rewrite_messages(source, &target, 100, |suffix, message| {
        if suffix == keys::STATE {
            let channel = json.get_or_insert_with(|| {
                let mut channel = (*common::owned_channel(&message.channel)).clone();
                channel.message_encoding = "json".into();
                std::sync::Arc::new(channel)
            });
            message.channel = channel.clone();
        }
        Some(())
    });
    let d = diverges(&path);
    assert_eq!(d.topic, topic(keys::STATE));
    assert!(d.detail.starts_with(r#"channel encoding "json""#), "{}", d.detail);
}

/// A copy of the recorded run whose `run_finished` says `reason`.
fn finished_with(name: &str, reason: handsim_schemas::FinishReason) -> PathBuf {
    tampered(name, |suffix, data| {
        let mut data = data.to_vec();
        if suffix == keys::EVENT {
            if let Ok(handsim_schemas::Event::RunFinished { k, .. }) = decode(&data) {
                let reason = reason.clone();
                data = encode(&handsim_schemas::Event::RunFinished { k, reason }).unwrap();
            }
        }
        Some(data)
    })
}

#[test]
fn a_plant_error_the_re_simulated_plant_does_not_make_is_caught() {
    let detail = "state not finite at t = 1 s".to_string();
    let path = finished_with("plant-error", handsim_schemas::FinishReason::PlantError { detail });
    let d = diverges(&path);
    assert_eq!(d.k, recorded().1);
    assert!(
        d.detail.contains(
            r#"the run ended on the plant error "state not finite at t = 1 s"; the re-simulated plant steps on"#
        ),
        "{}",
        d.detail
    );
}

#[test]
fn an_abort_where_no_controller_failed_and_nothing_intruded_is_caught() {
    for detail in [
        "controller controller left (fault policy abort)",
        "3 state(s) … (impersonation)",
    ] {
        let reason = handsim_schemas::FinishReason::Aborted { detail: detail.into() };
        let d = diverges(&finished_with("aborted", reason));
        assert!(
            d.detail
                .contains("where no controller failed, no pause began and nothing intruded"),
            "{}",
            d.detail
        );
    }
}

#[test]
fn more_rejections_than_commands_the_plant_did_not_apply_is_caught() {
    // The second description (the plant publishes it until a controller is live) replaced by a
    // rejection: no logged command answers it.
    let source = &recorded().0;
    let bytes = std::fs::read(source).unwrap();
    let messages: Vec<_> = mcap::MessageStream::new(&bytes).unwrap().map(Result::unwrap).collect();
    let logged = |suffix: &str| messages.iter().filter(|m| m.channel.topic == topic(suffix)).count();
    assert!(
        logged(keys::DESCRIPTION) >= 2,
        "the recorded run publishes the description twice"
    );
    let event = messages.iter().find(|m| m.channel.topic == topic(keys::EVENT));
    let event_channel = common::owned_channel(&event.expect("an event").channel);
    let rejection = handsim_schemas::Event::CommandRejected {
        controller_id: Some("controller".into()),
        instance: Some("c1".into()),
        k: 0,
        reason: handsim_schemas::RejectReason::WrongStep { expected: 0, got: 1 },
    };
    let mut descriptions = 0;
    let target = temp_dir("rejections").join("run.mcap");
    let path = common::rewrite_messages(source, &target, 100, |suffix, message| {
        if suffix == keys::DESCRIPTION {
            descriptions += 1;
            if descriptions == 2 {
                message.channel = event_channel.clone();
                message.data = std::borrow::Cow::Owned(encode(&rejection).unwrap());
            }
        }
        Some(())
    });
    let d = diverges(&path);
    assert!(
        d.detail
            .contains("1 command_rejected events, but only 0 logged commands were not applied"),
        "{}",
        d.detail
    );
}
