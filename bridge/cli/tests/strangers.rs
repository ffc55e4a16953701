//! Strangers on the bus, against the real binaries: a peer that is neither the plant nor a
//! controller publishes fake states, answers the description query with garbage, or binds the
//! active controller id with its own instance before the real controller. The controller acts
//! only on its plant's states (the trajectory is `handsim sim`'s, and `replay --verify` passes
//! on the plant's log), uses the plant's description, and is told when its commands are
//! rejected (it exits non-zero naming `duplicate_id`, never a silent "Completed").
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
    let (tx, rx) = mpsc::channel::<State>();
    let _states = run
        .stranger
        .declare_subscriber(keys::state(&run.session))
        .callback(move |sample| {
            if let Ok(state) = decode::<State>(&sample.payload().to_bytes()) {
                let _ = tx.send(state);
            }
        })
        .wait()
        .unwrap();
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
    let (status, stderr) = finish(&mut controller, Duration::from_secs(60));
    assert!(status.success(), "controller: {status:?}\n{stderr}");
    assert!(stderr.contains("finished: Some(Completed)"), "{stderr}");
    assert!(replies.load(Ordering::SeqCst) >= 1, "the stranger was never asked");
    // The garbage came (each time the plant was not up yet, with it otherwise) and was named.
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
fn a_stranger_that_binds_the_active_id_first_makes_the_real_controller_exit_naming_duplicate_id() {
    let mut run = Run::start("bound-first", &["--on-fault", "abort"]);
    let command = |k: u64| Command {
        k,
        controller_id: "controller".into(),
        torques_nm: vec![0.0; JOINTS],
        instance: Some("stranger".into()),
        signals: Vec::new(),
    };
    let publisher = common::matched_publisher(&run.stranger, keys::command(&run.session));
    // The stranger answers every state addressed to the id, in a thread of its own (not in
    // the Zenoh callback), and floods k = 0 until the first state: it binds the id first.
    let (tx, rx) = mpsc::channel::<u64>();
    let _states = run
        .stranger
        .declare_subscriber(keys::state(&run.session))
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
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.out.join("summary.json")).unwrap()).unwrap();
    let real = summary["lockstep"]["bus_events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"] == "command_rejected" && e["reason"]["kind"] == "duplicate_id")
        .filter(|e| e["controller_id"] == "controller" && e["instance"] != "stranger")
        .count();
    assert!(real >= 1, "{summary}");
}
