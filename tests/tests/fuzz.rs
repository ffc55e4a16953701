//! Fuzzing (proptest) of what comes from outside: bus payloads and scenario text. Nothing may
//! panic, and every rejection is an error that says something.
//!
//! Case counts are bounded per CI run: `HANDSIM_FUZZ_CASES` payloads per property (default
//! 20 000) and a twentieth as many scenario texts. The long run (10⁶ payloads per property):
//! `HANDSIM_FUZZ_CASES=1000000 cargo test -p handsim-tests --test fuzz` (≈ 20 s).

use std::path::Path;
use std::sync::OnceLock;

use handsim_scenario::planar::wire as convert;
use handsim_scenario::AnyScenario;
use handsim_scenario::PlanarScenario as Scenario;
use handsim_schemas::{ActivateRequest, Command, Description, Event, GroundTruth, State};
use handsim_wire::codec::{decode, encode};
use proptest::prelude::*;
use serde::de::DeserializeOwned;

fn cases() -> u32 {
    std::env::var("HANDSIM_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20_000)
}

fn scenario_path(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"))
}

/// Decodes `bytes` as every bus message type: a message or a non-empty reason, never a panic.
fn decode_as_every_message(bytes: &[u8]) {
    fn one<T: DeserializeOwned>(bytes: &[u8]) {
        if let Err(reason) = decode::<T>(bytes) {
            assert!(!reason.is_empty(), "an empty reason for {bytes:?}");
        }
    }
    one::<State>(bytes);
    one::<Command>(bytes);
    one::<GroundTruth>(bytes);
    one::<Description>(bytes);
    one::<Event>(bytes);
    one::<ActivateRequest>(bytes);
}

/// Real encodings of every message type (from a real plant), to mutate.
fn seeds() -> &'static [Vec<u8>] {
    static SEEDS: OnceLock<Vec<Vec<u8>>> = OnceLock::new();
    SEEDS.get_or_init(|| {
        let scenario = Scenario::load(scenario_path("paper000-fig08-09-orientation")).unwrap();
        let plant = scenario.build_plant().unwrap();
        let sensors = handsim_schemas::Sensors {
            object_position: true,
            object_angle: true,
        };
        let report = handsim_scenario::SimPlant::report(&plant);
        let torques = vec![0.5; report.q_rad.len()];
        let command = Command {
            k: 3,
            controller_id: "controller".into(),
            torques_nm: torques.clone(),
            instance: Some("abc".into()),
            signals: vec![("f_d_left_n".into(), 1.5)],
        };
        let joints = convert::joints_in_world(plant.model(), &report.q_rad);
        vec![
            encode(&convert::state(report, sensors, "controller")).unwrap(),
            encode(&command).unwrap(),
            encode(&convert::ground_truth(report, joints, &torques, Some(&command))).unwrap(),
            encode(&convert::description(plant.model(), "s", "n", 1_000_000, sensors)).unwrap(),
            encode(&Event::ControllerActivated {
                controller_id: "controller".into(),
                k: 9,
            })
            .unwrap(),
            encode(&ActivateRequest {
                controller_id: "second".into(),
            })
            .unwrap(),
        ]
    })
}

/// One edit of a byte string: replace, insert or remove at a position (modulo its length).
#[derive(Debug, Clone)]
enum Edit {
    Replace(usize, u8),
    Insert(usize, u8),
    Remove(usize),
    Truncate(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Replace(i, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Insert(i, b)),
        any::<usize>().prop_map(Edit::Remove),
        any::<usize>().prop_map(Edit::Truncate),
    ]
}

fn apply<T: Clone>(text: &mut Vec<T>, edit: &Edit, byte: impl Fn(u8) -> T) {
    let at = |i: usize, len: usize| if len == 0 { 0 } else { i % len };
    match *edit {
        Edit::Replace(i, b) if !text.is_empty() => {
            let i = at(i, text.len());
            text[i] = byte(b);
        }
        Edit::Insert(i, b) => {
            let i = at(i, text.len() + 1);
            text.insert(i, byte(b));
        }
        Edit::Remove(i) if !text.is_empty() => {
            let i = at(i, text.len());
            text.remove(i);
        }
        Edit::Truncate(i) => {
            let i = at(i, text.len() + 1);
            text.truncate(i);
        }
        _ => {}
    }
}

/// Characters that change what TOML and numbers mean.
const SCENARIO_CHARS: &[char] = &[
    '0', '1', '9', '-', '+', '.', 'e', 'x', '_', '[', ']', '{', '}', '"', '=', ',', ' ', '\n', '#', 'θ',
];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn random_bytes_never_panic_a_decoder(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        decode_as_every_message(&bytes);
    }

    #[test]
    fn mutated_messages_never_panic_a_decoder(
        seed in 0..6usize,
        edits in prop::collection::vec(edit(), 1..10),
    ) {
        let mut bytes = seeds()[seed].clone();
        for e in &edits {
            apply(&mut bytes, e, |b| b);
        }
        decode_as_every_message(&bytes);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases((cases() / 20).max(50)))]

    /// A mutated scenario (planar or 3-D) loads, or is refused with a located message.
    #[test]
    fn mutated_scenarios_load_or_are_refused_with_a_message(
        which in 0..3usize,
        edits in prop::collection::vec(edit(), 1..6),
    ) {
        static SOURCES: OnceLock<Vec<String>> = OnceLock::new();
        let sources = SOURCES.get_or_init(|| {
            ["demo-disc-grasp-hold", "paper001-fig10-pinch-grasp", "paper002-4-and-3-dof-fingers-null-motion"]
                .iter()
                .map(|n| std::fs::read_to_string(scenario_path(n)).unwrap())
                .collect()
        });
        let mut text: Vec<char> = sources[which].chars().collect();
        for e in &edits {
            apply(&mut text, e, |b| SCENARIO_CHARS[b as usize % SCENARIO_CHARS.len()]);
        }
        let text: String = text.into_iter().collect();
        if let Err(e) = AnyScenario::from_source(text, "fuzz.toml") {
            let message = e.to_string();
            prop_assert!(message.starts_with("fuzz.toml") && message.len() > "fuzz.toml: ".len(), "{message}");
        }
    }
}
