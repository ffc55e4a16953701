//! `handsim export --foxglove` as a Foxglove user opens it: short `handsim run`s (paper 000's
//! orientation law, planar; paper 002's rolling fingers, 3-D) exported and read back by the
//! independent Python `mcap` reader, every message validated with `jsonschema` against its
//! channel's schema — for `/scene`, Foxglove's own `foxglove.SceneUpdate`, vendored from
//! `@foxglove/schemas` 2.1.0 (bridge/log/foxglove/) — and the scene checked against the ground
//! truths it was drawn from (tests/support/check_foxglove.py).
//!
//! Needs `python3` with `mcap` and `jsonschema` (`.ci/run` installs them): a missing one fails
//! the test with the install command.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command as Process, Stdio};
use std::time::{SystemTime, UNIX_EPOCH};

use serde_json::Value;

const HANDSIM: &str = env!("CARGO_BIN_EXE_handsim");
/// One scene update per 20 ms of simulation time.
const SCENE_PERIOD_NS: u64 = 20_000_000;

fn unix_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as u64
}

/// A `handsim run` of `scenario` cut to `duration_s`, exported: the copy's reading by
/// check_foxglove.py and the wall-clock times just before and after the run.
struct Exported {
    got: Value,
    started_after_ns: u64,
    finished_before_ns: u64,
}

fn run_and_export(scenario: &str, duration_s: f64) -> Exported {
    let dir = common::temp_dir(&format!("foxglove-{scenario}"));
    let path = common::shortened(scenario, &dir, duration_s);
    let started_after_ns = unix_ns();
    let status = Process::new(HANDSIM)
        .arg("run")
        .arg(&path)
        .arg("--out")
        .arg(dir.join("out"))
        .arg("--quiet")
        .stdout(Stdio::null())
        .status()
        .unwrap();
    let finished_before_ns = unix_ns();
    assert!(status.success(), "handsim run {scenario}: {status}");
    let copy = dir.join("foxglove.mcap");
    let out = Process::new(HANDSIM)
        .args(["export", "--foxglove"])
        .arg(&copy)
        .arg(dir.join("out/run.mcap"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let script = repo("bridge/cli/tests/support/check_foxglove.py");
    let out = Process::new("python3")
        .arg(script)
        .arg(&copy)
        .arg(repo("bridge/log/foxglove/SceneUpdate.json"))
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3: {e} (install: pip install mcap jsonschema)"));
    assert!(
        out.status.success(),
        "check_foxglove.py (install: pip install mcap jsonschema): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Exported {
        got: serde_json::from_slice(&out.stdout).unwrap(),
        started_after_ns,
        finished_before_ns,
    }
}

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(path)
}

fn topic_ending(got: &Value, suffix: &str) -> String {
    got["counts"]
        .as_object()
        .unwrap()
        .keys()
        .find(|t| t.ends_with(suffix))
        .unwrap_or_else(|| panic!("no topic …{suffix}: {}", got["counts"]))
        .clone()
}

fn xyz(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    let c = |i: usize| a.get(i).and_then(Value::as_f64).unwrap_or(0.0);
    [c(0), c(1), c(2)]
}

fn close(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9)
}

/// What both spaces share: valid messages, wall-clock log times over simulation time kept in
/// the messages, named signals, and one scene update per period that draws each ground truth's
/// links and tips. Returns the scene updates.
fn check_copy(e: &Exported) -> &Vec<Value> {
    let got = &e.got;
    assert_eq!(
        got["invalid_count"], 0,
        "messages failing their schemas: {}",
        got["invalid"]
    );
    assert_eq!(
        got["negative_control_rejected"], true,
        "the validator refuses a broken entity"
    );
    assert_eq!(
        got["scene_schema_is_vendored"], true,
        "/scene's schema is Foxglove's, as vendored"
    );

    // Log times: the run's wall clock; the simulation time stays in the messages.
    let start_ns: u64 = got["metadata"]["handsim"]["wall_clock_start_unix_ns"]
        .as_str()
        .expect("the log records its wall-clock start")
        .parse()
        .unwrap();
    assert!(
        (e.started_after_ns..=e.finished_before_ns).contains(&start_ns),
        "start {start_ns} outside the run [{}, {}]",
        e.started_after_ns,
        e.finished_before_ns
    );
    let truths = got["ground_truths"].as_array().unwrap();
    assert!(truths.len() > 100, "{} ground truths", truths.len());
    for t in truths {
        let (log_ns, sim_ns) = (t["log_time"].as_u64().unwrap(), t["time_ns"].as_u64().unwrap());
        assert_eq!(
            log_ns - start_ns,
            sim_ns,
            "log time = wall-clock start + simulation time"
        );
    }

    // Signals: a map, so that a plot path is `signals.<name>`.
    let command = &got["first_json"][topic_ending(got, "/command")];
    let signals = command["signals"].as_object().unwrap_or_else(|| panic!("{command}"));
    assert!(
        !signals.is_empty() && signals.values().all(|v| v.is_number() || v.is_null()),
        "{signals:?}"
    );

    // The scene: one update per period of simulation time, at a ground truth's time.
    let scenes = got["scenes"].as_array().unwrap();
    let periods: std::collections::BTreeSet<u64> = truths
        .iter()
        .map(|t| t["time_ns"].as_u64().unwrap() / SCENE_PERIOD_NS)
        .collect();
    assert_eq!(scenes.len(), periods.len(), "scene updates");
    let description = &got["first_json"][topic_ending(got, "/description")];
    let tip_diameters_m: Vec<f64> = description["fingers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| 2.0 * f["tip_radius_m"].as_f64().unwrap())
        .collect();
    for scene in scenes {
        let log_ns = scene["log_time"].as_u64().unwrap();
        let truth = truths
            .iter()
            .find(|t| t["log_time"].as_u64() == Some(log_ns))
            .unwrap_or_else(|| panic!("a scene at {log_ns} without its ground truth"));
        let entities = scene["entities"].as_object().unwrap();
        for id in ["links", "tips", "object", "forces"] {
            let entity = &entities[id];
            assert_eq!(entity["frame_id"], "world", "{id}");
            assert_eq!(entity["timestamp_ns"].as_u64(), Some(log_ns), "{id}");
        }
        let tips = entities["tips"]["spheres"].as_array().unwrap();
        let links = entities["links"]["lines"].as_array().unwrap();
        let truth_tips = truth["tips"].as_array().unwrap();
        assert_eq!(tips.len(), truth_tips.len());
        assert_eq!(links.len(), truth_tips.len());
        for (i, tip) in truth_tips.iter().enumerate() {
            let sphere = tips[i].as_array().unwrap();
            assert!(close(xyz(&tips[i]), xyz(tip)), "tip {i}: {sphere:?} vs {tip}");
            assert_eq!(sphere[3].as_f64(), Some(tip_diameters_m[i]), "tip {i}'s diameter");
            // The finger's line: its joints, base first, then the tip centre.
            let mut expected: Vec<[f64; 3]> = truth["joints"][i].as_array().unwrap().iter().map(xyz).collect();
            expected.push(xyz(tip));
            let drawn: Vec<[f64; 3]> = links[i].as_array().unwrap().iter().map(xyz).collect();
            assert_eq!(drawn.len(), expected.len(), "finger {i}'s points");
            assert!(
                drawn.iter().zip(&expected).all(|(a, b)| close(*a, *b)),
                "finger {i}: {drawn:?}"
            );
        }
    }
    // The fingers hold the object: its forces are drawn once they touch.
    let last = &scenes.last().unwrap()["entities"];
    assert!(last["forces"]["arrows"].as_u64() >= Some(2), "{}", last["forces"]);
    scenes
}

#[test]
fn the_foxglove_copy_of_a_planar_run_draws_the_hand_in_the_plane() {
    let e = run_and_export("paper000-fig08-09-orientation", 0.5);
    let scenes = check_copy(&e);
    // Planar: everything in z = 0; the disc's outline a loop of points at its radius.
    for scene in scenes {
        for entity in scene["entities"].as_object().unwrap().values() {
            for line in entity["lines"].as_array().unwrap() {
                assert!(line.as_array().unwrap().iter().all(|p| xyz(p)[2] == 0.0), "{line}");
            }
        }
    }
    let object = &scenes[0]["entities"]["object"];
    let outline = object["lines"]
        .as_array()
        .unwrap()
        .iter()
        .max_by_key(|l| l.as_array().unwrap().len());
    let radius_m = e.got["first_json"][topic_ending(&e.got, "/description")]["object_geometry"]["radius_m"]
        .as_f64()
        .unwrap();
    for p in outline.unwrap().as_array().unwrap() {
        let [x, y, _] = xyz(p);
        assert!((x.hypot(y) - radius_m).abs() < 1e-12, "({x}, {y}) off the rim");
    }
    // The orientation law's signal by name.
    let command = &e.got["first_json"][topic_ending(&e.got, "/command")];
    assert!(command["signals"]["theta_hat_rad"].is_number(), "{command}");
}

#[test]
fn the_foxglove_copy_of_a_3d_run_draws_the_hand_in_space() {
    let e = run_and_export("paper002-two-3dof-fingers-rolling", 0.3);
    let scenes = check_copy(&e);
    let description = &e.got["first_json"][topic_ending(&e.got, "/description")];
    assert_eq!(description["space"], "spatial");
    // Out of the plane, and the object is its sphere.
    let tips = scenes[0]["entities"]["tips"]["spheres"].as_array().unwrap();
    assert!(tips.iter().any(|t| xyz(t)[2].abs() > 1e-6), "{tips:?}");
    let sphere = scenes[0]["entities"]["object"]["spheres"].as_array().unwrap();
    let radius_m = description["object_geometry"]["radius_m"].as_f64().unwrap();
    assert_eq!(sphere.len(), 1);
    assert_eq!(sphere[0][3].as_f64(), Some(2.0 * radius_m));
}
