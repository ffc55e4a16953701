//! Strangers on the bus, against the real binaries: a peer that is neither the plant nor a
//! controller publishes fake states (of another instance, or forged under the plant's own),
//! answers the description query with garbage, answers as the active controller with or
//! without a token of its own, or declares a token under the controller's id before the real
//! controller starts. The controller acts only on its plant's states and uses the plant's
//! description; a stranger without a token cannot bind an id, nor can a token alone block the
//! run (each of these runs is `handsim sim`'s, bit for bit, and `replay --verify` passes on the
//! plant's log); what cannot be prevented on an open bus ends in a clear error, never a silent
//! divergence: a second process with a token that binds the id first makes the real controller
//! exit non-zero naming `duplicate_id`, and a forgery under the plant's instance stops the plant
//! naming the impersonation.
//!
//! Every run goes through its own `handsim router` on a free loopback port (on the loopback bus
//! of `--port` a stranger without the credentials cannot connect at all: `loopback_auth.rs`),
//! with its own session; every child has a bounded wait and is killed (and reaped) when its
//! guard drops.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command as Process, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use common::Guard;
use handsim_bus::zenoh;
use handsim_schemas::{keys, Command, State};
use handsim_wire::codec::{decode, encode};
use zenoh::Wait;

const HANDSIM: &str = env!("CARGO_BIN_EXE_handsim");
/// Simulated duration (0.5 ms a step ⇒ 4000 steps).
const DURATION_S: f64 = 2.0;
/// Joints of the demo grasp.
const JOINTS: usize = 8;

/// A plant, a router on a free port, and a stranger's raw session on the router. On the
/// loopback bus (`--port`) a stranger without the credentials cannot even connect
/// (`loopback_auth.rs`); through a router without access control, as here, anyone who reaches
/// it may publish, and only the instances keep the controller on its plant's states.
struct Run {
    dir: PathBuf,
    scenario: PathBuf,
    out: PathBuf,
    /// The Zenoh config of every process: a client of the router.
    client: PathBuf,
    session: String,
    plant: Guard,
    stranger: zenoh::Session,
    _router: Guard,
}

impl Run {
    fn start(name: &str, plant_args: &[&str]) -> Run {
        let dir = common::temp_dir(&format!("strangers-{name}"));
        let scenario = common::demo_grasp(&dir, DURATION_S);
        let out = dir.join("out");
        let session = format!("strangers{name}");
        let (router, client) = router(&dir);
        let stranger = open_client(&client);
        let plant = Guard(
            Process::new(HANDSIM)
                .arg("plant")
                .arg(&scenario)
                .args(["--session", &session, "--zenoh-config"])
                .arg(&client)
                .args(["--start-timeout-s", "30", "--quiet", "--out"])
                .arg(&out)
                .args(plant_args)
                .stdout(Stdio::null())
                .spawn()
                .expect("spawn handsim plant"),
        );
        Run {
            dir,
            scenario,
            out,
            client,
            session,
            plant,
            stranger,
            _router: router,
        }
    }

    /// The real controller, its stderr kept (its summary and errors), with extra arguments.
    fn controller(&self, args: &[&str]) -> Guard {
        Guard(
            Process::new(HANDSIM)
                .arg("controller")
                .arg("--scenario")
                .arg(&self.scenario)
                .args(["--session", &self.session, "--zenoh-config"])
                .arg(&self.client)
                .args(["--id", "controller"])
                .args(args)
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .expect("spawn handsim controller"),
        )
    }

    fn sim_trajectory(&self) -> Vec<u8> {
        common::sim_trajectory(&self.scenario, &self.dir.join("sim"))
    }

    fn trajectory(&self) -> Vec<u8> {
        std::fs::read(self.out.join("trajectory.csv")).expect("trajectory.csv written")
    }

    fn summary(&self) -> serde_json::Value {
        let text = std::fs::read_to_string(self.out.join("summary.json")).expect("summary.json written");
        serde_json::from_str(&text).expect("summary.json parses")
    }

    /// The plant's log verifies bit for bit ⇒ `replay --verify`'s report.
    fn assert_log_verifies(&self) -> String {
        let verify = replay_verify(&self.out.join("run.mcap"));
        let report = String::from_utf8_lossy(&verify.stdout).into_owned();
        assert!(verify.status.success(), "{report}");
        report
    }

    /// Every state the stranger hears on the state key (the plant's and any other's), as it
    /// hears them (keep the subscriber).
    fn states_heard(&self) -> (zenoh::pubsub::Subscriber<()>, mpsc::Receiver<State>) {
        let (tx, rx) = mpsc::channel::<State>();
        let subscriber = self
            .stranger
            .declare_subscriber(keys::state(&self.session))
            .callback(move |sample| {
                if let Ok(state) = decode::<State>(&sample.payload().to_bytes()) {
                    let _ = tx.send(state);
                }
            })
            .wait()
            .unwrap();
        (subscriber, rx)
    }

    /// A thread of the stranger's that answers, under `controller` and its own instance, every
    /// state addressed to that id, and floods `k = 0` until the first one (so that it answers
    /// state 0 before any real controller could); it stops when the returned flag is set.
    fn answer_as_controller(&self) -> (Arc<AtomicBool>, std::thread::JoinHandle<()>) {
        let command = |k: u64| Command {
            k,
            controller_id: "controller".into(),
            torques_nm: vec![0.0; JOINTS],
            instance: Some("stranger".into()),
            signals: Vec::new(),
        };
        let publisher = common::matched_publisher(&self.stranger, keys::command(&self.session));
        let (tx, rx) = mpsc::channel::<u64>();
        let states = self
            .stranger
            .declare_subscriber(keys::state(&self.session))
            .callback(move |sample| {
                if let Ok(state) = decode::<State>(&sample.payload().to_bytes()) {
                    if state.active_controller == "controller" {
                        let _ = tx.send(state.k);
                    }
                }
            })
            .wait()
            .unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let answering = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let _states = states;
                let mut first = true;
                while !stop.load(Ordering::SeqCst) {
                    match rx.recv_timeout(Duration::from_micros(100)) {
                        Ok(k) => {
                            first = false;
                            publisher.put(encode(&command(k)).unwrap()).wait().unwrap();
                        }
                        Err(mpsc::RecvTimeoutError::Timeout) if first => {
                            publisher.put(encode(&command(0)).unwrap()).wait().unwrap();
                        }
                        Err(mpsc::RecvTimeoutError::Timeout) => {}
                        Err(mpsc::RecvTimeoutError::Disconnected) => break,
                    }
                }
            })
        };
        (stop, answering)
    }
}

/// The rejections of `summary` with reason `kind` of commands under `controller` from
/// instances `of_stranger` (or not).
fn rejections(summary: &serde_json::Value, kind: &str, of_stranger: bool) -> usize {
    summary["lockstep"]["bus_events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"] == "command_rejected" && e["reason"]["kind"] == kind)
        .filter(|e| e["controller_id"] == "controller" && (e["instance"] == "stranger") == of_stranger)
        .count()
}

/// `handsim router` on a free loopback port ⇒ its guard and the client config of that port
/// (in `dir`) that every process of the run uses.
fn router(dir: &Path) -> (Guard, PathBuf) {
    let endpoint = format!("tcp/127.0.0.1:{}", common::free_port());
    let router = Guard(
        Process::new(HANDSIM)
            .args(["router", "--listen", &endpoint])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn handsim router"),
    );
    let client = dir.join("client.json5");
    std::fs::write(
        &client,
        format!(
            r#"{{ mode: "client", connect: {{ endpoints: ["{endpoint}"], timeout_ms: 10000, exit_on_failure: true }},
                 scouting: {{ multicast: {{ enabled: false }} }} }}"#
        ),
    )
    .unwrap();
    (router, client)
}

/// A raw session with the client config `client`, retried until the router listens.
fn open_client(client: &Path) -> zenoh::Session {
    let give_up = Instant::now() + Duration::from_secs(15);
    loop {
        match zenoh::Config::from_file(client).map(zenoh::open) {
            Ok(open) => match open.wait() {
                Ok(session) => return session,
                Err(e) => assert!(Instant::now() < give_up, "no router for {}: {e}", client.display()),
            },
            Err(e) => panic!("{}: {e}", client.display()),
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Waits (bounded) for `child` to exit ⇒ its status and stderr.
fn finish(child: &mut Guard, timeout: Duration) -> (std::process::ExitStatus, String) {
    let status = child.wait(timeout);
    let mut stderr = String::new();
    if let Some(mut pipe) = child.0.stderr.take() {
        std::io::Read::read_to_string(&mut pipe, &mut stderr).unwrap();
    }
    (status, stderr)
}

/// The number before `what` in `text` (`"… 12 states of another instance …"`).
fn count_before(text: &str, what: &str) -> Option<u64> {
    let at = text.find(what)?;
    text[..at].split_whitespace().last()?.parse().ok()
}

fn replay_verify(log: &Path) -> std::process::Output {
    Process::new(HANDSIM)
        .args(["replay", "--verify"])
        .arg(log)
        .output()
        .expect("run handsim replay")
}

#[test]
fn fake_states_of_another_instance_are_ignored_and_the_run_is_the_one_of_sim() {
    let mut run = Run::start("fake-states", &[]);
    let mut controller = run.controller(&[]);
    // For each plant state k, the stranger publishes a fake k+1 with other joint angles,
    // addressed to the active controller: what an answering controller would follow.
    let (_states, rx) = run.states_heard();
    // The plant does not forward between peers: the stranger reaches the controller on a link
    // of their own (gossip), there once the stranger hears the controller's commands.
    let linked = Arc::new(AtomicBool::new(false));
    let _commands = {
        let linked = linked.clone();
        run.stranger
            .declare_subscriber(keys::command(&run.session))
            .callback(move |_| linked.store(true, Ordering::SeqCst))
            .wait()
            .unwrap()
    };
    let publisher = common::matched_publisher(&run.stranger, keys::state(&run.session));
    let mut forged = 0u64;
    let mut plant_instance = None;
    while let Ok(state) = rx.recv_timeout(Duration::from_secs(30)) {
        if state.instance == "stranger" {
            continue;
        }
        assert_eq!(state.q_rad.len(), JOINTS);
        plant_instance.get_or_insert_with(|| state.instance.clone());
        if linked.load(Ordering::SeqCst) && state.k % 2 == 0 && forged < 500 {
            let fake = State {
                k: state.k + 1,
                time_ns: state.time_ns + 500_000,
                q_rad: state.q_rad.iter().map(|q| q + 0.5).collect(),
                instance: "stranger".into(),
                ..state
            };
            publisher.put(encode(&fake).unwrap()).wait().unwrap();
            forged += 1;
        }
        if forged == 500 {
            break;
        }
    }
    assert_eq!(forged, 500, "the run ended before the forgeries did");
    let plant_instance = plant_instance.unwrap();
    assert_eq!(plant_instance.len(), 32, "a random instance per run: {plant_instance}");

    let (status, stderr) = finish(&mut controller, Duration::from_secs(60));
    assert!(status.success(), "controller: {status:?}\n{stderr}");
    assert!(stderr.contains("finished: Some(Completed)"), "{stderr}");
    // Each forged state reached the controller, which ignored and counted it.
    let ignored = count_before(&stderr, "states of another instance");
    assert_eq!(ignored, Some(forged), "{stderr}");
    let (plant_status, _) = finish(&mut run.plant, Duration::from_secs(60));
    assert!(matches!(plant_status.code(), Some(0 | 2)), "plant: {plant_status:?}");
    assert!(
        run.trajectory() == run.sim_trajectory(),
        "the trajectory differs from handsim sim's"
    );
    // The plant counted the forgeries as intrusions on its state key.
    let intrusions = &run.summary()["lockstep"]["intrusions"];
    assert_eq!(intrusions, &serde_json::json!({ "state": forged }), "{intrusions}");

    // The plant's log keeps the forgeries apart from its own states, and verifies.
    let log_path = run.out.join("run.mcap");
    let log = handsim_log::mcap_log::read(&log_path).unwrap();
    let on = |suffix: &str| {
        let topic = log.topic(suffix);
        log.messages.iter().filter(move |m| m.topic == topic)
    };
    let intruding: Vec<State> = on(&keys::intrusion_suffix(keys::STATE))
        .map(|m| decode(&m.data).unwrap())
        .collect();
    assert_eq!(intruding.len() as u64, forged);
    assert!(intruding.iter().all(|s| s.instance == "stranger"));
    assert!(on(keys::STATE)
        .map(|m| decode::<State>(&m.data).unwrap())
        .all(|s| s.instance == plant_instance));
    let verify = replay_verify(&log_path);
    let report = String::from_utf8_lossy(&verify.stdout);
    assert!(verify.status.success(), "{report}");
    assert!(report.contains(&format!("({forged} intrusions ignored)")), "{report}");
}

/// Through a router (which forwards a query to every queryable, as a deployment's does), a
/// stranger's queryable on the description key answers garbage beside the plant.
#[test]
fn a_garbage_description_reply_is_skipped_and_the_controller_runs_to_completion() {
    let dir = common::temp_dir("strangers-garbage-description");
    let scenario = common::demo_grasp(&dir, DURATION_S);
    let out = dir.join("out");
    let session = "strangersgarbage";
    let (_router, client) = router(&dir);
    let stranger = open_client(&client);
    let replies = Arc::new(AtomicU64::new(0));
    let _garbage = {
        let replies = replies.clone();
        let key = keys::description(session);
        stranger
            .declare_queryable(keys::description(session))
            .callback(move |query| {
                replies.fetch_add(1, Ordering::SeqCst);
                let _ = query.reply(key.clone(), b"\xc1 not a description".to_vec()).wait();
            })
            .wait()
            .unwrap()
    };
    let mut controller = Guard(
        Process::new(HANDSIM)
            .arg("controller")
            .arg("--scenario")
            .arg(&scenario)
            .args(["--session", session, "--id", "controller", "--zenoh-config"])
            .arg(&client)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn handsim controller"),
    );
    // The controller asks before the plant is up, so the stranger's garbage is the only reply
    // to at least one query: which of two replies to one query comes first is not fixed.
    let asked_by = Instant::now() + Duration::from_secs(30);
    while replies.load(Ordering::SeqCst) == 0 {
        assert!(Instant::now() < asked_by, "the stranger was never asked");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut plant = Guard(
        Process::new(HANDSIM)
            .arg("plant")
            .arg(&scenario)
            .args([
                "--session",
                session,
                "--start-timeout-s",
                "30",
                "--quiet",
                "--zenoh-config",
            ])
            .arg(&client)
            .arg("--out")
            .arg(&out)
            .stdout(Stdio::null())
            .spawn()
            .expect("spawn handsim plant"),
    );
    let (status, stderr) = finish(&mut controller, Duration::from_secs(60));
    assert!(status.success(), "controller: {status:?}\n{stderr}");
    assert!(stderr.contains("finished: Some(Completed)"), "{stderr}");
    // The garbage came before the plant's description and was named.
    assert!(
        stderr.contains("skipped description reply: undecodable (19 bytes"),
        "{stderr}"
    );
    let (plant_status, _) = finish(&mut plant, Duration::from_secs(60));
    assert!(matches!(plant_status.code(), Some(0 | 2)), "plant: {plant_status:?}");
    let sim = common::sim_trajectory(&scenario, &dir.join("sim"));
    let run = std::fs::read(out.join("trajectory.csv")).expect("trajectory.csv written");
    assert!(run == sim, "the trajectory differs from handsim sim's");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_stranger_with_a_token_that_binds_the_active_id_first_makes_the_real_controller_exit_naming_duplicate_id() {
    let mut run = Run::start("bound-first", &["--on-fault", "abort"]);
    // The stranger holds a token under the id (its own instance), as a second real process
    // would: its first command binds the id, the real controller's are duplicates.
    let _token = run
        .stranger
        .liveliness()
        .declare_token(keys::controller_token(&run.session, "controller", "stranger"))
        .wait()
        .unwrap();
    let (stop, answering) = run.answer_as_controller();
    // The real controller answers 5 ms late, so that the stranger's answer to state 0 is
    // certainly first (its flood usually wins this race anyway).
    let mut controller = run.controller(&["--delay-ms", "5"]);
    let (status, stderr) = finish(&mut controller, Duration::from_secs(60));
    stop.store(true, Ordering::SeqCst);
    answering.join().unwrap();
    assert!(
        !status.success(),
        "the real controller must not succeed: {status:?}\n{stderr}"
    );
    assert!(
        stderr.contains("as duplicate_id: another process has bound this controller id"),
        "{stderr}"
    );
    assert!(!stderr.contains("Completed"), "{stderr}");
    // The plant rejected the real controller's answer (whether the stranger then drove the run
    // to its end or the real controller's exit aborted it is a matter of speed).
    let (plant_status, _) = finish(&mut run.plant, Duration::from_secs(60));
    assert!(matches!(plant_status.code(), Some(0..=2)), "plant: {plant_status:?}");
    assert!(
        rejections(&run.summary(), "duplicate_id", false) >= 1,
        "{}",
        run.summary()
    );
}

#[test]
fn a_stranger_without_a_token_cannot_bind_the_active_id_and_the_run_is_the_one_of_sim() {
    let mut run = Run::start("no-token", &["--on-fault", "abort"]);
    let (stop, answering) = run.answer_as_controller();
    let mut controller = run.controller(&["--delay-ms", "5"]);
    let (status, stderr) = finish(&mut controller, Duration::from_secs(120));
    stop.store(true, Ordering::SeqCst);
    answering.join().unwrap();
    assert!(status.success(), "controller: {status:?}\n{stderr}");
    assert!(stderr.contains("finished: Some(Completed)"), "{stderr}");
    let (plant_status, _) = finish(&mut run.plant, Duration::from_secs(60));
    assert_eq!(plant_status.code(), Some(0), "plant: {plant_status:?}");
    // Every command of the stranger was refused for want of a token; none of the real one's.
    let summary = run.summary();
    assert!(rejections(&summary, "no_token", true) >= 1, "{summary}");
    assert_eq!(rejections(&summary, "duplicate_id", false), 0, "{summary}");
    assert!(
        run.trajectory() == run.sim_trajectory(),
        "the trajectory differs from handsim sim's"
    );
    run.assert_log_verifies();
}

#[test]
fn an_impostor_token_declared_first_cannot_block_the_run() {
    let mut run = Run::start("token-first", &["--on-fault", "abort"]);
    // The impostor's token alone: the plant activates the id and publishes state 0 to it.
    let _token = run
        .stranger
        .liveliness()
        .declare_token(keys::controller_token(&run.session, "controller", "impostor"))
        .wait()
        .unwrap();
    let activated = Arc::new(AtomicBool::new(false));
    let _events = {
        let activated = activated.clone();
        run.stranger
            .declare_subscriber(keys::event(&run.session))
            .callback(move |sample| {
                if let Ok(handsim_schemas::Event::ControllerActivated { .. }) = decode(&sample.payload().to_bytes()) {
                    activated.store(true, Ordering::SeqCst);
                }
            })
            .wait()
            .unwrap()
    };
    let give_up = Instant::now() + Duration::from_secs(30);
    while !activated.load(Ordering::SeqCst) {
        assert!(Instant::now() < give_up, "the plant never activated the impostor's id");
        std::thread::sleep(Duration::from_millis(10));
    }
    // The real controller subscribes after state 0 went out: its token has the state
    // re-published to it, and it binds the id by answering first.
    let mut controller = run.controller(&[]);
    let (status, stderr) = finish(&mut controller, Duration::from_secs(120));
    assert!(status.success(), "controller: {status:?}\n{stderr}");
    assert!(stderr.contains("finished: Some(Completed)"), "{stderr}");
    let (plant_status, _) = finish(&mut run.plant, Duration::from_secs(60));
    assert_eq!(plant_status.code(), Some(0), "plant: {plant_status:?}");
    let summary = run.summary();
    let joined: Vec<&str> = summary["lockstep"]["bus_events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"] == "controller_joined")
        .map(|e| e["instance"].as_str().unwrap())
        .collect();
    assert_eq!(joined.len(), 2, "one join per process: {joined:?}");
    assert_eq!(joined[0], "impostor");
    assert!(
        run.trajectory() == run.sim_trajectory(),
        "the trajectory differs from handsim sim's"
    );
    run.assert_log_verifies();
}

#[test]
fn states_forged_under_the_plants_own_instance_stop_the_plant_naming_the_impersonation() {
    let mut run = Run::start("impersonation", &[]);
    let mut controller = run.controller(&[]);
    let (_states, rx) = run.states_heard();
    let publisher = common::matched_publisher(&run.stranger, keys::state(&run.session));
    // One forgery, a copy of a real state with the plant's instance, one step ahead and other
    // joint angles: what a controller would answer as the plant's.
    let real = loop {
        let state = rx.recv_timeout(Duration::from_secs(30)).expect("the plant's states");
        if state.k >= 100 {
            break state;
        }
    };
    let forged = State {
        k: real.k + 1,
        q_rad: real.q_rad.iter().map(|q| q + 0.5).collect(),
        ..real.clone()
    };
    publisher.put(encode(&forged).unwrap()).wait().unwrap();
    let (plant_status, _) = finish(&mut run.plant, Duration::from_secs(60));
    let _ = finish(&mut controller, Duration::from_secs(30));
    assert_eq!(plant_status.code(), Some(1), "plant: {plant_status:?}");
    let summary = run.summary();
    let error = summary["error"].as_str().unwrap_or_default();
    assert!(
        error.contains("1 state(s) under this plant's instance") && error.contains("impersonation"),
        "{summary}"
    );
    assert_eq!(summary["lockstep"]["intrusions"], serde_json::json!({ "state": 1 }));
    // Every row written is the one of sim, up to the stop (no command answering the forgery
    // was applied or recorded).
    let trajectory = run.trajectory();
    let sim = run.sim_trajectory();
    let rows = trajectory.iter().filter(|b| **b == b'\n').count();
    assert!(rows > 100, "{rows} rows");
    assert!(
        sim.starts_with(&trajectory),
        "the rows written differ from handsim sim's"
    );
    // The plant's log holds its own states on the state channel, the forgery apart.
    let report = run.assert_log_verifies();
    assert!(report.contains("(1 intrusions ignored)"), "{report}");
}
