//! The loopback bus closed to strangers (Zenoh user/password authentication, no gossip), with
//! real processes:
//!
//! - a stranger without the credentials, or with wrong ones, cannot open a session to the
//!   plant's port; one that keeps trying while publishing commands never gets a peer, and the
//!   run (plant and controller started by hand, with the port's default credentials) writes
//!   the trajectory of `handsim sim`, byte for byte;
//! - a stranger *listening* on another loopback port (gossip and multicast scouting on,
//!   publishing fake states) is never connected to by the controller, nor is a process that
//!   knows the credentials and tells of its own listener by gossip: the plant and controller
//!   gossip nothing;
//! - `handsim run` writes its credentials to a file of mode 0600 and hands its children the
//!   file's path: the user and password are on no child's command line.
//!
//! Every child is killed when its guard drops; every wait is bounded.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command as Process, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::{demo_grasp, free_port, sim_trajectory, temp_dir, Guard};
use handsim_bus::config::port_credentials_path;
use handsim_bus::{zenoh, Credentials};
use handsim_schemas::{keys, Command};
use handsim_wire::codec::encode;
use zenoh::Wait;

const HANDSIM: &str = env!("CARGO_BIN_EXE_handsim");
/// Joints of the demo grasp (two fingers of four).
const JOINTS: usize = 8;

/// A raw peer session config: connect to `connect` (without waiting for it), listen on
/// `listen`, gossip and multicast scouting as Zenoh has them by default (on), and `usrpwd`
/// if given (which the listener then also admits).
fn stranger_config(connect: u16, listen: Option<u16>, usrpwd: Option<(&str, &str)>) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    let mut set = |key: &str, value: String| c.insert_json5(key, &value).unwrap();
    set("mode", "\"peer\"".into());
    set("connect/endpoints", format!("[\"tcp/127.0.0.1:{connect}\"]"));
    set(
        "listen/endpoints",
        match listen {
            Some(port) => format!("[\"tcp/127.0.0.1:{port}\"]"),
            None => "[]".into(),
        },
    );
    if let Some((user, password)) = usrpwd {
        set("transport/auth/usrpwd/user", format!("{user:?}"));
        set("transport/auth/usrpwd/password", format!("{password:?}"));
        // Zenoh reads the dictionary while opening: a file per config, left in cargo's test dir.
        static N: AtomicUsize = AtomicUsize::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let dictionary =
            PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("auth-dictionary-{}-{n}", std::process::id()));
        std::fs::write(&dictionary, format!("{user}:{password}\n")).unwrap();
        set(
            "transport/auth/usrpwd/dictionary_file",
            format!("{:?}", dictionary.display().to_string()),
        );
    }
    set("connect/timeout_ms", "1000".into());
    c
}

/// The raw sessions of this test binary: its tests run at once, and their strangers, with
/// multicast scouting on, find each other. A peer of a stranger that is one of these is not
/// a handsim process.
static RAW_SESSIONS: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());

/// Opens a raw session of this binary (registered in [`RAW_SESSIONS`]).
fn open_raw(config: zenoh::Config) -> zenoh::Session {
    let session = zenoh::open(config).wait().unwrap();
    RAW_SESSIONS.lock().unwrap().push(session.zid().to_string());
    session
}

/// The peers of `session` now, added to `seen`.
fn note_peers(session: &zenoh::Session, seen: &mut std::collections::BTreeSet<String>) {
    seen.extend(session.info().peers_zid().wait().map(|zid| zid.to_string()));
}

/// Of the peers `seen`, those that are no raw session of this binary: handsim processes.
/// (Filtered at the end, so that a raw session seen before it was registered is known.)
fn handsim_peers(seen: &std::collections::BTreeSet<String>) -> Vec<String> {
    let ours = RAW_SESSIONS.lock().unwrap();
    seen.iter().filter(|zid| !ours.contains(zid)).cloned().collect()
}

/// Whether a session that must connect to the plant (or fail) opens.
fn opens(connect: u16, usrpwd: Option<(&str, &str)>) -> bool {
    let mut c = stranger_config(connect, None, usrpwd);
    c.insert_json5("connect/exit_on_failure", "true").unwrap();
    // Registered too: while it lives, other tests' strangers may find it by multicast.
    zenoh::open(c)
        .wait()
        .inspect(|session| RAW_SESSIONS.lock().unwrap().push(session.zid().to_string()))
        .is_ok()
}

/// `handsim plant` on `port`, waiting for its controller, without `--credentials`.
fn plant(scenario: &Path, port: u16, session: &str, out: &Path) -> Guard {
    Guard(
        Process::new(HANDSIM)
            .arg("plant")
            .arg(scenario)
            .args([
                "--port",
                &port.to_string(),
                "--session",
                session,
                "--quiet",
                "--no-record",
            ])
            .args(["--start-timeout-s", "60", "--out"])
            .arg(out)
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    )
}

/// `handsim controller` for `scenario`'s "controller" on `port`, without `--credentials`.
fn controller(scenario: &Path, port: u16, session: &str) -> Guard {
    Guard(
        Process::new(HANDSIM)
            .args(["controller", "--scenario"])
            .arg(scenario)
            .args(["--port", &port.to_string(), "--session", session, "--id", "controller"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    )
}

/// The plant's trajectory is `handsim sim`'s, and it rejected no command.
fn assert_undisturbed(scenario: &Path, out: &Path, dir: &Path) {
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["error"].is_null(), "{summary}");
    assert_eq!(summary["lockstep"]["rejected"], serde_json::json!({}), "{summary}");
    let bus = std::fs::read(out.join("trajectory.csv")).unwrap();
    assert!(
        bus == sim_trajectory(scenario, &dir.join("sim")),
        "the bus run's trajectory differs from sim's"
    );
}

#[test]
fn a_stranger_without_the_credentials_cannot_reach_the_plant() {
    let dir = temp_dir("auth-stranger");
    let scenario = demo_grasp(&dir, 2.0);
    let out = dir.join("bus");
    let port = free_port();
    let session = "authstranger";
    let mut plant = plant(&scenario, port, session, &out);
    // The plant waits for its controller: meanwhile, strangers knock.
    let path = port_credentials_path(port).unwrap();
    let credentials = Credentials::wait_for(&path, Duration::from_secs(20)).unwrap();
    assert!(!opens(port, None), "a session without credentials opened");
    assert!(
        !opens(port, Some(("handsim-guess", "guess"))),
        "a session with made-up credentials opened"
    );
    assert!(
        !opens(port, Some((&credentials.user, "wrong-password"))),
        "a session with the right user and a wrong password opened"
    );
    // The control of the test: the right credentials open a session.
    assert!(opens(port, Some((&credentials.user, &credentials.password))));

    // A stranger that keeps trying, publishing commands for the active controller at every
    // step, for the whole run.
    let stranger = open_raw(stranger_config(port, None, None));
    let stop = Arc::new(AtomicBool::new(false));
    let peers_seen = Arc::new(std::sync::Mutex::new(std::collections::BTreeSet::new()));
    let forger = {
        let (stop, peers_seen) = (stop.clone(), peers_seen.clone());
        let publisher = stranger.declare_publisher(keys::command(session)).wait().unwrap();
        let stranger = stranger.clone();
        std::thread::spawn(move || {
            let mut k = 0;
            let mut sent = 0u64;
            while !stop.load(Ordering::Relaxed) {
                note_peers(&stranger, &mut peers_seen.lock().unwrap());
                let command = Command {
                    controller_id: "controller".into(),
                    k,
                    torques_nm: vec![50.0; JOINTS],
                    ..Command::default()
                };
                publisher.put(encode(&command).unwrap()).wait().unwrap();
                sent += 1;
                k = (k + 1) % 4000;
                std::thread::sleep(Duration::from_micros(200));
            }
            sent
        })
    };
    let mut controller = controller(&scenario, port, session);
    let status = plant.wait(Duration::from_secs(120));
    assert!(matches!(status.code(), Some(0 | 2)), "plant: {status:?}");
    assert!(controller.wait(Duration::from_secs(20)).success());
    stop.store(true, Ordering::Relaxed);
    assert!(forger.join().unwrap() > 100, "the stranger sent next to nothing");
    let peers = handsim_peers(&peers_seen.lock().unwrap());
    assert!(peers.is_empty(), "the stranger got a peer: {peers:?}");
    assert_undisturbed(&scenario, &out, &dir);
}

#[test]
fn the_controller_connects_to_no_listener_it_is_told_of() {
    let dir = temp_dir("auth-gossip");
    let scenario = demo_grasp(&dir, 2.0);
    let out = dir.join("bus");
    let port = free_port();
    let session = "authgossip";
    let mut plant = plant(&scenario, port, session, &out);
    let credentials = Credentials::wait_for(&port_credentials_path(port).unwrap(), Duration::from_secs(20)).unwrap();

    // A stranger listening on its own port, without credentials, publishing fake states.
    let stranger = open_raw(stranger_config(port, Some(free_port()), None));
    // A process of this user that read the credentials: admitted by the plant, it tells of its
    // own listener (which admits the same user) by gossip, which the controller would follow
    // if the plant relayed it. (The stranger's listener would be refused anyway: a session
    // with credentials does not complete a handshake with a listener that asks none.)
    let insider = open_raw(stranger_config(
        port,
        Some(free_port()),
        Some((&credentials.user, &credentials.password)),
    ));
    let give_up = Instant::now() + Duration::from_secs(20);
    let mut insider_seen = std::collections::BTreeSet::new();
    while {
        note_peers(&insider, &mut insider_seen);
        handsim_peers(&insider_seen).is_empty()
    } {
        assert!(Instant::now() < give_up, "the insider never reached the plant");
        std::thread::sleep(Duration::from_millis(10));
    }
    let stop = Arc::new(AtomicBool::new(false));
    let watcher = {
        let stop = stop.clone();
        let (stranger, insider) = (stranger.clone(), insider.clone());
        let publisher = stranger.declare_publisher(keys::state(session)).wait().unwrap();
        std::thread::spawn(move || {
            let (mut stranger_peers, mut insider_peers) = (Default::default(), insider_seen);
            let mut k = 0u64;
            while !stop.load(Ordering::Relaxed) {
                note_peers(&stranger, &mut stranger_peers);
                note_peers(&insider, &mut insider_peers);
                // Not a valid State: whoever decoded it would fail, which the run would show.
                publisher.put(format!("fake state {k}")).wait().unwrap();
                k += 1;
                std::thread::sleep(Duration::from_millis(1));
            }
            (stranger_peers, insider_peers)
        })
    };
    let mut controller = controller(&scenario, port, session);
    let status = plant.wait(Duration::from_secs(120));
    assert!(matches!(status.code(), Some(0 | 2)), "plant: {status:?}");
    assert!(controller.wait(Duration::from_secs(20)).success());
    stop.store(true, Ordering::Relaxed);
    let (stranger_peers, insider_peers) = watcher.join().unwrap();
    // The controller's zid is the instance of its token (the plant's controller_joined): what
    // must be among neither listener's peers. (Other sessions on the machine that scout by
    // multicast may reach the stranger's listener; they are not what this test is about.)
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let controllers: Vec<String> = summary["lockstep"]["bus_events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"] == "controller_joined")
        .map(|e| e["instance"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(controllers.len(), 1, "{summary}");
    for (listener, peers) in [("stranger", &stranger_peers), ("insider", &insider_peers)] {
        assert!(
            !peers.contains(&controllers[0]),
            "the controller connected to the {listener}'s listener: {peers:?}"
        );
    }
    let insider_peers = handsim_peers(&insider_peers);
    assert_eq!(
        insider_peers.len(),
        1,
        "a peer other than the plant connected to the insider's listener: {insider_peers:?}"
    );
    assert_undisturbed(&scenario, &out, &dir);
}

/// The value after `--credentials` in `args`.
fn credentials_arg(args: &[String]) -> Option<PathBuf> {
    let at = args.iter().position(|a| a == "--credentials")?;
    args.get(at + 1).map(PathBuf::from)
}

#[test]
fn run_hands_its_children_a_private_file_not_the_credentials() {
    use std::os::unix::fs::PermissionsExt;
    let dir = temp_dir("auth-run");
    let scenario = demo_grasp(&dir, 3.0);
    let out = dir.join("run");
    let mut run = Guard(
        Process::new(HANDSIM)
            .arg("run")
            .arg(&scenario)
            .args(["--no-record", "--quiet", "--out"])
            .arg(&out)
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    // Plant and controller, both seen while the run goes.
    let give_up = Instant::now() + Duration::from_secs(60);
    let children = loop {
        let children = common::children(run.0.id());
        let of = |word: &str| children.iter().any(|(_, args)| args.iter().any(|a| a == word));
        if of("plant") && of("controller") {
            break children;
        }
        assert!(
            run.0.try_wait().unwrap().is_none(),
            "the run ended before both children were seen"
        );
        assert!(Instant::now() < give_up, "the run's children never appeared");
        std::thread::sleep(Duration::from_millis(5));
    };
    let paths: Vec<PathBuf> = children.iter().filter_map(|(_, args)| credentials_arg(args)).collect();
    assert_eq!(
        paths.len(),
        children.len(),
        "a child without --credentials: {children:?}"
    );
    assert!(
        paths.iter().all(|p| p == &out.join("bus-credentials.toml")),
        "{paths:?}"
    );
    let mode = std::fs::metadata(&paths[0]).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600, "{}", paths[0].display());
    let credentials = Credentials::load(&paths[0]).unwrap();
    for (pid, args) in &children {
        let line = args.join(" ");
        assert!(
            !line.contains(&credentials.user) && !line.contains(&credentials.password),
            "the credentials are on the command line of {pid}: {line}"
        );
    }
    let status = run.wait(Duration::from_secs(120));
    assert!(matches!(status.code(), Some(0 | 2)), "run: {status:?}");
    // The plant's Zenoh dictionary (user:password) is not left behind.
    let plant = children
        .iter()
        .find(|(_, args)| args.iter().any(|a| a == "plant"))
        .unwrap()
        .0;
    let private = handsim_bus::config::private_dir().unwrap();
    let left: Vec<_> = std::fs::read_dir(&private)
        .unwrap()
        .flatten()
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with(&format!("dictionary-{plant}-"))
        })
        .collect();
    assert!(left.is_empty(), "{left:?}");
    assert_undisturbed(&scenario, &out, &dir);
}
