//! Observability end to end: the MCAP log and the .rrd recording a real `handsim run` leaves,
//! read back by independent tools (the Python `mcap` reader with CRC validation, `rerun mcap
//! check`, `rerun rrd verify`, `rerun-sdk`'s `RrdReader`); `handsim replay --verify` on the log
//! and on tampered copies; `handsim export`; a plant killed mid-run.
//!
//! Needs `python3` with `mcap` and `rerun-sdk==0.36.3` (and so the `rerun` CLI) installed:
//! `.ci/run` installs them. A missing tool fails the test with the install command.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command as Process, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use common::Guard;
use handsim_log::mcap_log::{self, LogWriter};
use handsim_schemas::{keys, Command, SpatialGroundTruth, State};
use handsim_view::viewer;
use handsim_wire::codec::{decode, encode};
use serde_json::Value;

const HANDSIM: &str = env!("CARGO_BIN_EXE_handsim");
const SCENARIO: &str = "demo-disc-grasp-hold";
/// 1 s at 0.5 ms.
const STEPS: u64 = 2000;

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(path)
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("handsim-observe-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs a tool to completion; panics with its output if it cannot be started.
fn tool(program: &str, args: &[&str]) -> Output {
    Process::new(program)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {program}: {e} (install: pip install mcap rerun-sdk==0.36.3)"))
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The Python `mcap` reader's view of a log (tests/support/check_mcap.py).
fn python_mcap(mode: &str, path: &Path) -> Value {
    let script = repo("bridge/cli/tests/support/check_mcap.py");
    let out = tool("python3", &[script.to_str().unwrap(), mode, path.to_str().unwrap()]);
    assert!(out.status.success(), "check_mcap.py {mode}: {}", text(&out));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// One `handsim run` of the demo grasp shared by the tests of this file.
fn recorded_run() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let out = temp_dir("run");
        let status = Process::new(HANDSIM)
            .arg("run")
            .arg(repo(&format!("scenarios/{SCENARIO}.toml")))
            .arg("--out")
            .arg(&out)
            .arg("--quiet")
            .stdout(Stdio::null())
            .status()
            .unwrap();
        assert!(status.success(), "handsim run: {status}");
        out
    })
}

fn topic(suffix: &str) -> String {
    // `handsim run` names its session after its process id: find it in the log.
    let log = mcap_log::read(&recorded_run().join("run.mcap")).unwrap();
    log.topic(suffix)
}

#[test]
fn the_mcap_log_holds_every_bus_message_with_schemas_and_metadata() {
    let path = recorded_run().join("run.mcap");
    let got = python_mcap("full", &path);
    let counts = &got["counts"];
    // States 0..=STEPS, each answered by one command; ground truths 0..=STEPS.
    for (suffix, expected) in [
        (keys::STATE, STEPS + 1),
        (keys::COMMAND, STEPS + 1),
        (keys::GROUND_TRUTH, STEPS + 1),
    ] {
        assert_eq!(counts[topic(suffix)].as_u64(), Some(expected), "{suffix}: {counts}");
    }
    assert!(counts[topic(keys::DESCRIPTION)].as_u64() >= Some(1), "{counts}");
    assert!(counts[topic(keys::EVENT)].as_u64() >= Some(2), "{counts}");
    for message in [
        "description",
        "state",
        "command",
        "event",
        "ground_truth",
        "activate_request",
    ] {
        assert_eq!(
            got["schemas"][format!("handsim.{message}")],
            "jsonschema",
            "{}",
            got["schemas"]
        );
    }
    assert_eq!(got["encodings"][topic(keys::STATE)], "msgpack");
    let meta = &got["metadata"]["handsim"];
    assert_eq!(meta["scenario"], SCENARIO);
    assert_eq!(meta["schema_version"], handsim_schemas::SCHEMA_VERSION.to_string());
    assert_eq!(meta["control_period_ns"], "500000");
    assert_eq!(meta["handsim_version"], env!("CARGO_PKG_VERSION"));
    assert!(meta["git_commit"].as_str().is_some_and(|c| !c.is_empty()), "{meta}");
    // The run's wall-clock start, where the Foxglove copy anchors its log times: before every
    // message's receipt time, within the run's few seconds of it.
    let start_ns: u64 = meta["wall_clock_start_unix_ns"].as_str().unwrap().parse().unwrap();
    let log = mcap_log::read(&path).unwrap();
    let first_receipt_ns = log.messages.iter().map(|m| m.publish_time_ns).min().unwrap();
    assert!(
        start_ns <= first_receipt_ns && first_receipt_ns - start_ns < 30_000_000_000,
        "start {start_ns}, first receipt {first_receipt_ns}"
    );
    let scenario_size = std::fs::metadata(repo(&format!("scenarios/{SCENARIO}.toml")))
        .unwrap()
        .len();
    assert_eq!(
        got["attachments"],
        serde_json::json!([{"name": format!("{SCENARIO}.toml"), "media_type": "application/toml", "size": scenario_size}])
    );
    // `rerun mcap check` accepts it too.
    let check = tool("rerun", &["mcap", "check", path.to_str().unwrap()]);
    assert!(check.status.success(), "rerun mcap check: {}", text(&check));
    // The summary says what was recorded.
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(recorded_run().join("summary.json")).unwrap()).unwrap();
    let logged = summary["recording"]["messages_logged"].as_u64().unwrap();
    let total: u64 = counts.as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(logged, total);
}

#[test]
fn replay_verify_passes_on_the_recorded_run() {
    let path = recorded_run().join("run.mcap");
    let out = tool(HANDSIM, &["replay", "--verify", path.to_str().unwrap()]);
    let t = text(&out);
    assert!(out.status.success(), "{t}");
    assert!(
        t.contains(&format!(
            "verified bit for bit: {} states, {} ground truths, {STEPS} steps",
            STEPS + 1,
            STEPS + 1
        )),
        "{t}"
    );
}

/// A copy of the log `source` with `edit` applied to every payload of `suffix`.
fn tampered(source: &Path, name: &str, suffix: &str, edit: impl Fn(&[u8]) -> Option<Vec<u8>>) -> PathBuf {
    let log = mcap_log::read(source).unwrap();
    let path = temp_dir(name).join("run.mcap");
    let mut w = LogWriter::create(&path, &log.header).unwrap();
    let target = log.topic(suffix);
    let mut edited = 0;
    for m in &log.messages {
        let data = match (m.topic == target).then(|| edit(&m.data)).flatten() {
            Some(d) => {
                edited += 1;
                d
            }
            None => m.data.clone(),
        };
        w.write(&m.topic, handsim_schemas::ENCODING, &data, m.publish_time_ns)
            .unwrap();
    }
    w.finish().unwrap();
    assert_eq!(edited, 1, "exactly one message tampered");
    path
}

fn verify_fails(path: &Path, expected: &[&str]) {
    let out = tool(HANDSIM, &["replay", "--verify", path.to_str().unwrap()]);
    let t = text(&out);
    assert_eq!(out.status.code(), Some(2), "{t}");
    for e in expected {
        assert!(t.contains(e), "expected {e:?} in: {t}");
    }
}

#[test]
fn replay_verify_finds_a_tampered_command() {
    // One torque of command 1000, one ulp off.
    let path = tampered(
        &recorded_run().join("run.mcap"),
        "tampered-command",
        keys::COMMAND,
        |data| {
            let mut c: Command = decode(data).unwrap();
            (c.k == 1000).then(|| {
                c.torques_nm[0] = f64::from_bits(c.torques_nm[0].to_bits() + 1);
                encode(&c).unwrap()
            })
        },
    );
    verify_fails(&path, &["DIVERGES", "(step 1001)", "no recorded command for step 1000"]);
}

#[test]
fn replay_verify_finds_a_tampered_state() {
    let path = tampered(
        &recorded_run().join("run.mcap"),
        "tampered-state",
        keys::STATE,
        |data| {
            let mut s: State = decode(data).unwrap();
            (s.k == 500).then(|| {
                s.qdot_rad_per_s[3] += 1e-12;
                encode(&s).unwrap()
            })
        },
    );
    verify_fails(&path, &["DIVERGES", "(step 500)", "qdot_rad_per_s[3]"]);
}

#[test]
fn export_writes_one_csv_per_topic_and_a_foxglove_copy() {
    let dir = temp_dir("export");
    let log = recorded_run().join("run.mcap");
    let foxglove = dir.join("foxglove.mcap");
    let out = tool(
        HANDSIM,
        &[
            "export",
            log.to_str().unwrap(),
            "--csv",
            dir.join("csv").to_str().unwrap(),
            "--foxglove",
            foxglove.to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{}", text(&out));
    let mut reader = csv::Reader::from_path(dir.join("csv/state.csv")).unwrap();
    let headers = reader.headers().unwrap().clone();
    assert_eq!(&headers[0], "log_time_ns");
    // Joints named by the scenario's fingers and their links (`q_rad.<finger>.q<j>`), not by index.
    let scenario: toml::Table = std::fs::read_to_string(repo(&format!("scenarios/{SCENARIO}.toml")))
        .unwrap()
        .parse()
        .unwrap();
    let mut joints = Vec::new();
    for finger in scenario["model"]["fingers"].as_array().unwrap() {
        let name = finger["name"].as_str().unwrap();
        let links = finger["links"].as_array().unwrap().len();
        joints.extend((1..=links).map(|j| format!("{name}.q{j}")));
    }
    assert_eq!(joints.len(), 8);
    for field in ["q_rad", "qdot_rad_per_s"] {
        let named: Vec<String> = joints.iter().map(|j| format!("{field}.{j}")).collect();
        let columns: Vec<&str> = headers.iter().filter(|h| h.starts_with(&format!("{field}."))).collect();
        assert_eq!(columns, named, "{headers:?}");
    }
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(rows.len() as u64, STEPS + 1);
    let k = headers.iter().position(|h| h == "k").unwrap();
    assert_eq!(&rows[1234][k], "1234");
    assert_eq!(&rows[1234][0], (1234 * 500_000).to_string());
    for file in ["command.csv", "ground_truth.csv", "event.csv", "description.csv"] {
        assert!(dir.join("csv").join(file).exists(), "{file}");
    }
    // Foxglove's copy: JSON messages an independent reader decodes.
    let got = python_mcap("full", &foxglove);
    assert_eq!(got["encodings"][topic(keys::STATE)], "json");
    assert_eq!(got["counts"][topic(keys::GROUND_TRUTH)].as_u64(), Some(STEPS + 1));
    assert_eq!(got["first_json"][topic(keys::STATE)]["k"], 0);
    assert_eq!(got["schemas"]["handsim.ground_truth"], "jsonschema");
}

/// The demo grasp lengthened to `duration_s` in `dir`, run as `handsim plant` (outputs in
/// `dir/out`, with `plant_args`) and `handsim controller` processes on a free port of
/// session `session`; returns both and the port.
/// A plant (`plant_args`) and its controller (`controller_args`) as processes on a free port,
/// running the demo grasp lengthened to `duration_s`.
fn plant_and_controller(
    dir: &Path,
    duration_s: f64,
    session: &str,
    plant_args: &[&str],
    controller_args: &[&str],
) -> (Guard, Guard, String) {
    let text_in = std::fs::read_to_string(repo(&format!("scenarios/{SCENARIO}.toml"))).unwrap();
    assert!(text_in.contains("duration_s = 1.0"));
    let scenario = dir.join("lengthened.toml");
    std::fs::write(
        &scenario,
        text_in.replace("duration_s = 1.0", &format!("duration_s = {duration_s:?}")),
    )
    .unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
        .to_string();
    let common = ["--session", session, "--port", &port];
    let plant = Guard(
        Process::new(HANDSIM)
            .arg("plant")
            .arg(&scenario)
            .args(common)
            .arg("--out")
            .arg(dir.join("out"))
            .arg("--quiet")
            .args(plant_args)
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let controller = Guard(
        Process::new(HANDSIM)
            .arg("controller")
            .arg("--scenario")
            .arg(&scenario)
            .args(common)
            .args(controller_args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    (plant, controller, port)
}

#[test]
fn a_plant_killed_mid_run_leaves_a_log_whose_complete_chunks_read() {
    let dir = temp_dir("killed");
    let out = dir.join("out");
    let (plant, _controller, _port) = plant_and_controller(&dir, 600.0, "killed", &[], &[]);
    // Let it run past a few chunk flushes (at least one per second).
    let log = out.join("run.mcap");
    let started = Instant::now();
    while std::fs::metadata(&log).map_or(0, |m| m.len()) < 200_000 || started.elapsed() < Duration::from_secs(3) {
        assert!(started.elapsed() < Duration::from_secs(60), "the plant wrote no log");
        std::thread::sleep(Duration::from_millis(50));
    }
    // Meanwhile: the viewer thread, and the threads Rerun started from it, are in the idle
    // scheduling class; the recorder in the batch class at nice 10 (never starved); the
    // lockstep thread at normal priority.
    let threads = thread_policies(plant.0.id());
    let policy = |name: &str| {
        threads
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no thread {name} in {threads:?}"))
            .1
    };
    const SCHED_OTHER: u32 = 0;
    const SCHED_BATCH: u32 = 3;
    const SCHED_IDLE: u32 = 5;
    assert_eq!(
        policy("handsim-recorde"),
        (SCHED_BATCH, handsim_bus::tap::RECORDER_NICE),
        "{threads:?}"
    );
    assert_eq!(policy("handsim-viewer").0, SCHED_IDLE, "{threads:?}");
    assert_eq!(policy("file_writer").0, SCHED_IDLE, "Rerun's file sink: {threads:?}");
    assert_eq!(policy("handsim"), (SCHED_OTHER, 0), "the lockstep thread: {threads:?}");
    drop(plant); // SIGKILL
    let stream = python_mcap("stream", &log);
    let messages = stream["messages"].as_u64().unwrap();
    assert!(messages > 1000, "{stream}");
    assert!(
        stream["error"].is_string(),
        "a killed writer leaves no footer: {stream}"
    );
    // Our reader agrees, and says the log was cut.
    let read = mcap_log::read(&log).unwrap();
    assert_eq!(read.messages.len() as u64, messages);
    assert!(read.truncated.is_some());
    // What it holds re-simulates bit for bit, and verification says the log ends early (the
    // run has no `run_finished`), with a status of its own.
    let out = tool(HANDSIM, &["replay", "--verify", log.to_str().unwrap()]);
    let t = text(&out);
    assert_eq!(out.status.code(), Some(3), "{t}");
    assert!(
        t.contains(": verified steps 0..") && t.contains("; the log ends early ("),
        "{t}"
    );
}

/// `(name, (scheduling policy, nice))` of every thread of process `pid` (Linux `/proc`, `stat`
/// fields 41 and 19).
fn thread_policies(pid: u32) -> Vec<(String, (u32, i32))> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).unwrap();
    tasks
        .filter_map(|task| {
            let stat = std::fs::read_to_string(task.ok()?.path().join("stat")).ok()?;
            let (head, tail) = stat.rsplit_once(')')?;
            let name = head.split_once('(')?.1.to_string();
            // `tail` starts at field 3 (state).
            let fields: Vec<&str> = tail.split_whitespace().collect();
            let policy = fields.get(41 - 3)?.parse().ok()?;
            let nice = fields.get(19 - 3)?.parse().ok()?;
            Some((name, (policy, nice)))
        })
        .collect()
}

/// `rerun rrd verify` output must say the file verified (it exits 0 even on garbage).
fn assert_rrd_verified(path: &Path) {
    let out = tool("rerun", &["rrd", "verify", path.to_str().unwrap()]);
    let t = text(&out);
    assert!(
        out.status.success() && t.contains("1 file verified"),
        "rerun rrd verify {}: {t}",
        path.display()
    );
}

/// Rerun's own reader's view of an .rrd (tests/support/rrd_summary.py).
fn rrd_entities(path: &Path) -> Value {
    let script = repo("bridge/cli/tests/support/rrd_summary.py");
    let out = tool("python3", &[script.to_str().unwrap(), path.to_str().unwrap()]);
    assert!(out.status.success(), "rrd_summary.py: {}", text(&out));
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["rerun_version"], "0.36.3");
    // Rerun writes entity paths with a leading slash.
    let entities = summary["entities"].as_object().unwrap().iter();
    Value::Object(
        entities
            .map(|(k, v)| (k.trim_start_matches('/').to_string(), v.clone()))
            .collect(),
    )
}

#[test]
fn the_run_leaves_an_rrd_that_rerun_verifies_with_the_scene_and_series() {
    let path = recorded_run().join("run.rrd");
    assert_rrd_verified(&path);
    let entities = rrd_entities(&path);
    // 0.5 ms period at the default 60 Hz view rate: every 34th step, k = 0, 34, …, 1972.
    let logged = STEPS / 34 + 1;
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(recorded_run().join("summary.json")).unwrap()).unwrap();
    let dropped = summary["recording"]["viewer_dropped"].as_u64().unwrap();
    for entity in [
        "scene/fingers/left/links",
        "scene/fingers/right/tip",
        "scene/object",
        "scene/object/mark",
        "scene/contacts/left/normal_force",
        "series/force/left/f",
        "series/alpha/right",
        "series/object/theta_cw",
        "series/energy/total",
        "series/residuals/no_slip",
    ] {
        let rows = entities[entity]["rows"].as_u64();
        assert_eq!(
            rows.map(|r| r + dropped),
            Some(logged),
            "{entity}: {}",
            entities[entity]
        );
    }
    assert!(entities["series/lockstep/round_trip_us"]["rows"].as_u64() > Some(0));
    assert!(entities["events"]["rows"].as_u64() >= Some(2), "{}", entities["events"]);
}

#[test]
fn replay_streams_a_log_into_an_rrd() {
    let out_rrd = temp_dir("replay-rrd").join("replayed.rrd");
    let log = recorded_run().join("run.mcap");
    let out = tool(
        HANDSIM,
        &["replay", log.to_str().unwrap(), "--rrd", out_rrd.to_str().unwrap()],
    );
    assert!(out.status.success(), "{}", text(&out));
    assert_rrd_verified(&out_rrd);
    let entities = rrd_entities(&out_rrd);
    // The replay is not lossy: every 34th step of the log.
    assert_eq!(entities["series/energy/total"]["rows"].as_u64(), Some(STEPS / 34 + 1));
    assert_eq!(
        entities["scene/fingers/left/links"]["rows"].as_u64(),
        Some(STEPS / 34 + 1)
    );
}

#[test]
fn plot_writes_the_papers_figures_from_a_log() {
    let dir = temp_dir("plot");
    let log = recorded_run().join("run.mcap");
    let out = tool(
        HANDSIM,
        &["plot", log.to_str().unwrap(), "--out", dir.to_str().unwrap()],
    );
    assert!(out.status.success(), "{}", text(&out));
    // The demo grasp has a disc and no desired-force signals: raw forces, α, object, energy.
    for figure in ["forces.png", "alpha.png", "object.png", "energy.png"] {
        let size = std::fs::metadata(dir.join(figure)).map(|m| m.len()).unwrap_or(0);
        assert!(size > 10_000, "{figure}: {size} bytes");
    }
}

#[test]
fn handsim_view_attaches_to_a_running_plant_and_records_what_it_saw() {
    let dir = temp_dir("view");
    // A live viewer URL where nobody listens: the view must still finish and write its .rrd.
    let nobody = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("rerun+http://127.0.0.1:{nobody}/proxy");
    // A slow law, as for `handsim record` below: the view attaches mid-run.
    let (mut plant, _controller, port) =
        plant_and_controller(&dir, 4.0, "viewed", &["--no-record"], &["--delay-ms", "1"]);
    let rrd = dir.join("view.rrd");
    let view = tool(
        HANDSIM,
        &[
            "view",
            "--session",
            "viewed",
            "--port",
            &port,
            "--connect",
            &url,
            "--rrd",
            rrd.to_str().unwrap(),
            "--idle-timeout-s",
            "10",
        ],
    );
    assert!(view.status.success(), "handsim view: {}", text(&view));
    let plant_status = plant.0.wait().unwrap();
    assert!(
        plant_status.code().is_some_and(|c| c == 0 || c == 2),
        "plant: {plant_status}"
    );
    assert_rrd_verified(&rrd);
    let entities = rrd_entities(&rrd);
    // It saw the run from when it attached until the end: some of the 8000 steps' frames.
    let rows = entities["series/energy/total"]["rows"].as_u64().unwrap_or(0);
    assert!(rows > 10 && rows <= 8000 / 34 + 1, "{rows} rows");
    assert!(entities["scene/object"]["rows"].as_u64() > Some(10));
}

/// `--viewer` spawns the `rerun` found on `PATH` for the default viewer port, and a viewer
/// that never listens neither stalls nor fails the run. (A stand-in `rerun` that logs its
/// arguments: a real viewer needs a display.)
#[test]
fn run_with_viewer_spawns_rerun_and_completes_when_the_viewer_never_listens() {
    use std::os::unix::fs::PermissionsExt;
    let dir = temp_dir("spawn");
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let calls = dir.join("calls.txt");
    let fake = bin.join("rerun");
    std::fs::write(
        &fake,
        format!(
            "#!/bin/sh\necho \"$@\" >> '{}'\n[ \"$1\" = --version ] && echo 'rerun-cli 0.36.3'\nexit 0\n",
            calls.display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let text_in = std::fs::read_to_string(repo(&format!("scenarios/{SCENARIO}.toml"))).unwrap();
    let scenario = dir.join("short.toml");
    std::fs::write(&scenario, text_in.replace("duration_s = 1.0", "duration_s = 0.2")).unwrap();
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
    let out_dir = dir.join("out");
    let out = Process::new(HANDSIM)
        .arg("run")
        .arg(&scenario)
        .arg("--viewer")
        .arg("--out")
        .arg(&out_dir)
        .arg("--quiet")
        .env("PATH", path)
        .output()
        .unwrap();
    assert!(out.status.code().is_some_and(|c| c == 0 || c == 2), "{}", text(&out));
    let calls = std::fs::read_to_string(&calls).unwrap_or_default();
    let port = viewer::DEFAULT_VIEWER_URL
        .rsplit(':')
        .next()
        .and_then(|p| p.split('/').next())
        .unwrap()
        .to_string();
    assert!(
        calls
            .lines()
            .any(|l| l.split_whitespace().any(|a| a == format!("--port={port}"))),
        "rerun was not spawned for port {port}: {calls:?}"
    );
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"].as_u64(), Some(400), "{summary}");
    assert_rrd_verified(&out_dir.join("run.rrd"));
}

/// Paper 002's m = 7 case through the bus: `handsim run` (plant and controller processes) gives
/// `handsim sim`'s trajectory bit for bit; its MCAP log (read by the Python reader) holds the
/// 3-D ground truth with its schema, `replay --verify` re-simulates it and finds a tampered
/// ground truth; its .rrd has the 3-D scene and series.
#[test]
fn a_3d_run_over_the_bus_is_the_sim_run_and_its_log_and_rrd_read_back() {
    let scenario = repo("scenarios/paper002-4-and-3-dof-fingers-null-motion.toml");
    let dir = temp_dir("spatial");
    for command in ["run", "sim"] {
        let out = tool(
            HANDSIM,
            &[
                command,
                scenario.to_str().unwrap(),
                "--out",
                dir.join(command).to_str().unwrap(),
                "--quiet",
            ],
        );
        assert!(out.status.success(), "handsim {command}: {}", text(&out));
    }
    let trajectory = |run: &str| std::fs::read(dir.join(run).join("trajectory.csv")).unwrap();
    assert!(
        trajectory("run") == trajectory("sim"),
        "the bus run's trajectory differs from sim's"
    );

    let path = dir.join("run/run.mcap");
    let got = python_mcap("full", &path);
    let log = mcap_log::read(&path).unwrap();
    let steps = 2000;
    for suffix in [keys::STATE, keys::COMMAND, keys::GROUND_TRUTH_SPATIAL] {
        assert_eq!(
            got["counts"][log.topic(suffix)].as_u64(),
            Some(steps + 1),
            "{suffix}: {}",
            got["counts"]
        );
    }
    assert_eq!(
        got["counts"].get(log.topic(keys::GROUND_TRUTH)),
        None,
        "no planar ground truth"
    );
    assert_eq!(got["schemas"]["handsim.ground_truth_spatial"], "jsonschema");
    assert_eq!(got["encodings"][log.topic(keys::GROUND_TRUTH_SPATIAL)], "msgpack");

    let out = tool(HANDSIM, &["replay", "--verify", path.to_str().unwrap()]);
    let t = text(&out);
    assert!(out.status.success(), "{t}");
    assert!(
        t.contains(&format!(
            "verified bit for bit: {} states, {} ground truths, {steps} steps",
            steps + 1,
            steps + 1
        )),
        "{t}"
    );
    // The object's orientation at step 700, one ulp off: the re-simulation sees it.
    let tampered = tampered(&path, "spatial-tampered", keys::GROUND_TRUTH_SPATIAL, |data| {
        let mut gt: SpatialGroundTruth = decode(data).unwrap();
        (gt.k == 700).then(|| {
            gt.object.orientation_wxyz[2] = f64::from_bits(gt.object.orientation_wxyz[2].to_bits() + 1);
            encode(&gt).unwrap()
        })
    });
    verify_fails(&tampered, &["DIVERGES", "(step 700)", "object.orientation_wxyz[2]"]);

    let rrd = dir.join("run/run.rrd");
    assert_rrd_verified(&rrd);
    let entities = rrd_entities(&rrd);
    // 1 ms period at 60 Hz: every 17th step, k = 0, 17, …, 1989.
    let logged = steps / 17 + 1;
    for entity in [
        "scene/object",
        "scene/fingers/left/links",
        "scene/fingers/right/tip",
        "scene/contacts/left/frame",
        "scene/contacts/right/normal_force",
        "scene/contacts/right/tangential_force",
        "series/force/left/f_n",
        "series/eta/right/psi",
        "series/residuals/no_spin",
    ] {
        assert_eq!(
            entities[entity]["rows"].as_u64(),
            Some(logged),
            "{entity}: {}",
            entities[entity]
        );
    }
    // The law's signals come with the commands: none at k = 0.
    assert_eq!(entities["series/v_n/1/v_n_d"]["rows"].as_u64(), Some(logged - 1));
    assert!(entities["events"]["rows"].as_u64() >= Some(2), "{}", entities["events"]);
}

/// `handsim record` next to the plant (a peer, no router): it refuses a scenario the plant
/// does not run, naming both; with the right one it records the plant's own messages — the
/// controllers' commands reach it only through a router (the multi-host test).
#[test]
fn handsim_record_checks_the_scenario_and_records_a_running_plant() {
    let dir = temp_dir("record");
    // A slow law (1 ms a step: the 8000 steps last 8 s and more) so that the recorder
    // attaches mid-run even on a loaded machine.
    let (mut plant, _controller, port) =
        plant_and_controller(&dir, 4.0, "recorded", &["--no-record"], &["--delay-ms", "1"]);
    let record = |scenario: &Path, out: &str| {
        let out = dir.join(out);
        let args = [
            "record",
            "--session",
            "recorded",
            "--port",
            &port,
            "--scenario",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--no-rrd",
            "--idle-timeout-s",
            "10",
        ];
        (tool(HANDSIM, &args), out)
    };
    let (wrong, _) = record(&repo("scenarios/demo-finger-swing.toml"), "wrong");
    assert_eq!(wrong.status.code(), Some(1), "{}", text(&wrong));
    assert!(
        text(&wrong).contains(r#"runs scenario "lengthened", not "demo-finger-swing""#),
        "{}",
        text(&wrong)
    );
    let (right, out) = record(&dir.join("lengthened.toml"), "right");
    assert!(right.status.success(), "{}", text(&right));
    let plant_status = plant.0.wait().unwrap();
    assert!(
        plant_status.code().is_some_and(|c| c == 0 || c == 2),
        "plant: {plant_status}"
    );
    let log = mcap_log::read(&out.join("run.mcap")).unwrap();
    assert!(log.truncated.is_none(), "{:?}", log.truncated);
    assert_eq!(log.header.scenario_name, "lengthened");
    let count = |suffix: &str| log.messages.iter().filter(|m| m.topic == log.topic(suffix)).count();
    // Attached mid-run until the end: many states and ground truths, the last one included.
    assert!(
        count(keys::STATE) > 100 && count(keys::GROUND_TRUTH) > 100,
        "{}",
        count(keys::STATE)
    );
    let last_k = log
        .messages
        .iter()
        .filter(|m| m.topic == log.topic(keys::STATE))
        .map(|m| decode::<State>(&m.data).unwrap().k)
        .max();
    assert_eq!(last_k, Some(8000));
    assert_eq!(
        count(keys::COMMAND),
        0,
        "a peer of the plant does not get the controllers' commands"
    );
}
