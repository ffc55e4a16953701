//! Access control and TLS with the shipped Zenoh configs of `bridge/zenoh/` (a router with
//! mutual TLS and access control; plant, controller and observer clients), copied into a
//! temporary deployment directory with only the port substituted, textually
//! (`localhost:7447` ⇒ `localhost:PORT`), and a CA and certificates generated here. The
//! `handsim` processes run from that directory, as the configs' relative `certs/…` paths want.
//!
//! - An intruder whose certificate is signed by the deployment's CA but whose common name no
//!   rule names publishes well-formed commands for the active controller at the current step,
//!   NaN commands, fake states and a controller liveliness token; the read-only observer
//!   publishes commands too. None of it reaches the plant: nothing of theirs is counted as
//!   rejected, none is in run.mcap, no controller joins, and the trajectory is the one of
//!   `handsim sim`, byte for byte.
//! - A control session with the authorised controller name publishes commands under a wrong
//!   id: every one reaches the plant and is counted (`not_active`), so the path the intruder is
//!   denied is open to authorised senders (the test can fail). Its fake states are dropped:
//!   only the plant may publish states.
//! - A certificate of another CA, even under the authorised controller name, and plain tcp
//!   cannot open a session.
//!
//! Every child is killed when its guard drops; every wait is bounded.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command as Process, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::{matched_publisher, Guard};
use handsim_bus::zenoh;
use handsim_schemas::{keys, Command, Event, State};
use handsim_wire::codec::{decode, encode};
use rcgen::{
    BasicConstraints, CertificateParams, CertifiedIssuer, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair,
    KeyUsagePurpose,
};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

const SESSION: &str = "secure";
/// Simulated duration (0.5 ms a step): long enough for every forgery to land mid-run.
const DURATION_S: f64 = 4.0;
const STEPS: u64 = 8000;
/// Rounds of forged messages, one round per new step seen.
const ROUNDS: u64 = 200;
/// Joints of the demo grasp (two fingers of four).
const JOINTS: usize = 8;
/// A torque and a joint angle no real message carries, to recognise forgeries in the log.
const FORGED: f64 = 1234.5;

/// CN of the controllers' certificate, the one the router's rules name.
const CONTROLLER_CN: &str = "handsim-controller";

/// `bridge/zenoh/NAME`, a shipped config.
fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../zenoh").join(name)
}

/// A self-signed certificate authority.
fn authority(name: &str) -> CertifiedIssuer<'static, KeyPair> {
    let mut params = CertificateParams::new(Vec::new()).unwrap();
    params.distinguished_name.push(DnType::CommonName, name);
    params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::DigitalSignature];
    CertifiedIssuer::self_signed(params, KeyPair::generate().unwrap()).unwrap()
}

/// `certs/ca.pem`, and per identity `certs/ID.pem` + `certs/ID-key.pem`: the roles the shipped
/// configs name, an intruder of the same CA under a name no rule allows, and a stranger of
/// another CA under the controllers' name.
fn write_certificates(certs: &Path) {
    std::fs::create_dir_all(certs).unwrap();
    let ca = authority("handsim test CA");
    let other_ca = authority("another CA");
    std::fs::write(certs.join("ca.pem"), ca.pem()).unwrap();
    for (id, common_name, issuer) in [
        ("router", "handsim-router", &ca),
        ("plant", "handsim-plant", &ca),
        ("controller", CONTROLLER_CN, &ca),
        ("observer", "handsim-observer", &ca),
        ("intruder", "handsim-intruder", &ca),
        ("stranger", CONTROLLER_CN, &other_ca),
    ] {
        let key = KeyPair::generate().unwrap();
        // localhost: the host of the configs' endpoints, which clients verify in the router's.
        let mut params = CertificateParams::new(vec!["localhost".to_string()]).unwrap();
        params.distinguished_name.push(DnType::CommonName, common_name);
        params.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        let cert = params.signed_by(&key, issuer).unwrap();
        std::fs::write(certs.join(format!("{id}.pem")), cert.pem()).unwrap();
        std::fs::write(certs.join(format!("{id}-key.pem")), key.serialize_pem()).unwrap();
    }
}

/// A deployment directory (certificates, the shipped configs on a free port) and its router.
struct Deployment {
    dir: PathBuf,
    _router: Guard,
}

impl Deployment {
    fn start(name: &str) -> Deployment {
        let dir = common::temp_dir(&format!("security-{name}"));
        write_certificates(&dir.join("certs"));
        let port = common::free_port();
        for config in ["router", "plant", "controller", "observer"] {
            let text = std::fs::read_to_string(shipped(&format!("{config}.json5"))).unwrap();
            assert!(text.contains("localhost:7447"), "{config}.json5");
            let text = text.replace("localhost:7447", &format!("localhost:{port}"));
            std::fs::write(dir.join(format!("{config}.json5")), text).unwrap();
        }
        let router = Guard(
            Process::new(env!("CARGO_BIN_EXE_handsim"))
                .current_dir(&dir)
                .args(["router", "--zenoh-config", "router.json5"])
                .stderr(Stdio::null())
                .spawn()
                .expect("spawn handsim router"),
        );
        Deployment { dir, _router: router }
    }

    /// `handsim` run from the deployment directory.
    fn handsim(&self) -> Process {
        let mut process = Process::new(env!("CARGO_BIN_EXE_handsim"));
        process.current_dir(&self.dir).stdout(Stdio::null());
        process
    }

    /// The text of the shipped client config `config` (plant, controller or observer) for a
    /// session of this test process: with the certificate of `identity`, and absolute
    /// certificate paths (the test does not run from the deployment directory).
    fn client_config(&self, config: &str, identity: &str) -> String {
        let text = std::fs::read_to_string(self.dir.join(format!("{config}.json5"))).unwrap();
        let own = format!("\"certs/{config}");
        assert!(text.contains(&own), "{config}.json5 names no certs/{config}…");
        text.replace(&own, &format!("\"certs/{identity}"))
            .replace("\"certs/", &format!("\"{}/certs/", self.dir.display()))
    }
}

/// Opens a session of config text `config`. Bounded: the shipped configs give up connecting
/// after 10 s, and a thread of its own guards against a hang.
fn open(config: String) -> Result<zenoh::Session, String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let result = zenoh::Config::from_json5(&config)
            .and_then(|c| zenoh::open(c).wait())
            .map_err(|e| e.to_string());
        let _ = tx.send(result);
    });
    rx.recv_timeout(Duration::from_secs(40))
        .expect("opening a session took more than 40 s")
}

/// A put that waits rather than drops under congestion: a forgery is really sent.
fn put(session: &zenoh::Session, key: String, message: &impl serde::Serialize) {
    session
        .put(key, encode(message).unwrap())
        .congestion_control(CongestionControl::Block)
        .wait()
        .unwrap();
}

fn command(controller_id: &str, torques_nm: Vec<f64>, k: u64) -> Command {
    Command {
        k,
        controller_id: controller_id.into(),
        torques_nm,
        ..Command::default()
    }
}

fn forged_state(k: u64) -> State {
    State {
        k,
        active_controller: "controller".into(),
        q_rad: vec![FORGED; JOINTS],
        qdot_rad_per_s: vec![0.0; JOINTS],
        ..State::default()
    }
}

/// Waits until a state with `k > after` was seen (`seen` holds the highest `k` + 1).
fn wait_for_step(seen: &AtomicU64, after: u64) -> u64 {
    let give_up = Instant::now() + Duration::from_secs(30);
    loop {
        let k = seen.load(Ordering::SeqCst);
        if k > after + 1 {
            return k - 1;
        }
        assert!(Instant::now() < give_up, "the run did not pass step {after}");
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn only_authorised_certificates_reach_the_plant_and_the_run_is_the_one_of_sim() {
    let deployment = Deployment::start("acl");
    let scenario = common::demo_grasp(&deployment.dir, DURATION_S);
    let out = deployment.dir.join("out");
    let mut plant = Guard(
        deployment
            .handsim()
            .arg("plant")
            .arg(&scenario)
            .args(["--session", SESSION, "--quiet", "--start-timeout-s", "30"])
            .args(["--zenoh-config", "plant.json5", "--out"])
            .arg(&out)
            .spawn()
            .expect("spawn handsim plant"),
    );
    let observer = open(deployment.client_config("observer", "observer")).expect("the observer opens");
    // Same CA, so the TLS link opens: only the access control stands in the way.
    let intruder = open(deployment.client_config("controller", "intruder")).expect("the intruder's link opens");
    let _intruder_token = intruder
        .liveliness()
        .declare_token(keys::controller_token(SESSION, "intruder", &intruder.zid().to_string()))
        .wait()
        .unwrap();
    let control = open(deployment.client_config("controller", "controller")).expect("the control session opens");

    // Before the controller starts, the control session's wrong-id commands, one at a time
    // (each waits for the plant's command_rejected), with the observer's and the intruder's
    // beside them. Not mid-run: Zenoh 1.10's TLS link reads and writes one rustls connection
    // concurrently (eclipse-zenoh/zenoh#2557), and commands the router writes to the plant
    // while the plant's states stream in have broken the plant's link ("TX task failed:
    // handshake not complete").
    // Senders of the commands the plant rejected, as its events name them.
    let rejected = Arc::new(Mutex::new(Vec::<String>::new()));
    let rejections = {
        let rejected = rejected.clone();
        control
            .declare_subscriber(keys::event(SESSION))
            .callback(move |sample| {
                if let Ok(Event::CommandRejected { controller_id, .. }) = decode::<Event>(&sample.payload().to_bytes())
                {
                    rejected.lock().unwrap().push(controller_id.unwrap_or_default());
                }
            })
            .wait()
            .unwrap()
    };
    let control_commands = matched_publisher(&control, keys::command(SESSION));
    for sent in 1..=ROUNDS {
        put(
            &intruder,
            keys::command(SESSION),
            &command("controller", vec![FORGED; JOINTS], 0),
        );
        put(
            &observer,
            keys::command(SESSION),
            &command("observer", vec![FORGED; JOINTS], 0),
        );
        control_commands
            .put(encode(&command("not-the-controller", vec![0.0; JOINTS], 0)).unwrap())
            .wait()
            .unwrap();
        let give_up = Instant::now() + Duration::from_secs(10);
        while (rejected.lock().unwrap().len() as u64) < sent {
            assert!(
                Instant::now() < give_up,
                "command {sent} of the control session was not rejected"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    assert!(
        rejected.lock().unwrap().iter().all(|id| id == "not-the-controller"),
        "another sender's command reached the plant"
    );
    // From here on the router writes nothing to the test's sessions but states to the
    // observer, which only reads.
    drop(rejections);

    let _controller = Guard(
        deployment
            .handsim()
            .args(["controller", "--scenario"])
            .arg(&scenario)
            .args(["--session", SESSION, "--zenoh-config", "controller.json5"])
            .spawn()
            .expect("spawn handsim controller"),
    );
    // The observer follows the steps, so that forgeries answer the current one.
    let seen = Arc::new(AtomicU64::new(0));
    let _states = {
        let seen = seen.clone();
        observer
            .declare_subscriber(keys::state(SESSION))
            .callback(move |sample| {
                if let Ok(state) = decode::<State>(&sample.payload().to_bytes()) {
                    seen.fetch_max(state.k + 1, Ordering::SeqCst);
                }
            })
            .wait()
            .unwrap()
    };
    let mut k = wait_for_step(&seen, 500);
    let first = k;
    for _ in 0..ROUNDS {
        put(
            &intruder,
            keys::command(SESSION),
            &command("controller", vec![FORGED; JOINTS], k),
        );
        put(
            &intruder,
            keys::command(SESSION),
            &command("controller", vec![f64::NAN; JOINTS], k),
        );
        put(&intruder, keys::state(SESSION), &forged_state(k + 1));
        put(&control, keys::state(SESSION), &forged_state(k + 1));
        k = wait_for_step(&seen, k);
    }
    assert!(
        k < STEPS - 1000,
        "the run nearly ended before the forgeries did: lengthen it"
    );
    println!(
        "before the run: control session {ROUNDS} wrong-id commands (all rejected), intruder and observer \
         {ROUNDS} commands each; during steps {first}…{k}: intruder {ROUNDS} commands for the active id, \
         {ROUNDS} NaN commands, {ROUNDS} states and a token, control session {ROUNDS} states"
    );

    let status = plant.wait(Duration::from_secs(120));
    assert!(matches!(status.code(), Some(0 | 2)), "plant: {status:?}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["error"].is_null(), "{summary}");
    assert_eq!(summary["steps"], STEPS, "{summary}");
    // Exactly the control session's commands reached the plant, none of the others'.
    assert_eq!(
        summary["lockstep"]["rejected"],
        serde_json::json!({ "not_active": ROUNDS }),
        "{summary}"
    );
    let events = summary["lockstep"]["bus_events"].as_array().expect("bus events");
    let joined: Vec<&str> = events
        .iter()
        .filter(|e| e["event"] == "controller_joined")
        .map(|e| e["controller_id"].as_str().unwrap())
        .collect();
    assert_eq!(joined, ["controller"], "{events:?}");

    let sim = common::sim_trajectory(&scenario, &deployment.dir.join("sim"));
    let run = std::fs::read(out.join("trajectory.csv")).unwrap();
    assert!(
        !sim.is_empty() && sim == run,
        "the trajectory differs from handsim sim's"
    );

    // The plant's log holds every message that reached it: its own states, the controller's
    // commands and the control session's, nothing forged.
    let log = handsim_log::mcap_log::read(&out.join("run.mcap")).unwrap();
    assert!(log.truncated.is_none(), "{:?}", log.truncated);
    let on = |suffix: &str| {
        let topic = log.topic(suffix);
        log.messages
            .iter()
            .filter(move |m| m.topic == topic)
            .map(|m| m.data.as_slice())
    };
    let states: Vec<State> = on(keys::STATE).map(|d| decode(d).unwrap()).collect();
    assert_eq!(states.len() as u64, STEPS + 1);
    assert!(states
        .iter()
        .enumerate()
        .all(|(i, s)| s.k == i as u64 && !s.q_rad.contains(&FORGED)));
    let commands: Vec<Command> = on(keys::COMMAND).map(|d| decode(d).unwrap()).collect();
    let ks_of = |id: &str| {
        commands
            .iter()
            .filter(|c| c.controller_id == id)
            .map(|c| c.k)
            .collect::<Vec<_>>()
    };
    // The controller answers every state, the last one too (that answer is not applied).
    assert_eq!(ks_of("controller"), (0..=STEPS).collect::<Vec<_>>());
    assert_eq!(ks_of("not-the-controller").len() as u64, ROUNDS);
    assert_eq!(
        commands.len() as u64,
        STEPS + 1 + ROUNDS,
        "nothing from the intruder or the observer"
    );
    assert!(commands
        .iter()
        .all(|c| c.torques_nm.iter().all(|t| t.is_finite() && *t != FORGED)));
}

#[test]
fn a_certificate_of_another_ca_and_plain_tcp_cannot_open_a_session() {
    let deployment = Deployment::start("links");
    // The same shipped config with a certificate of the deployment's CA opens: the failures
    // below are the certificate's and the transport's.
    let _observer = open(deployment.client_config("observer", "observer")).expect("the observer opens");
    let stranger_config = deployment.client_config("controller", "stranger");
    let tls_config = deployment.client_config("observer", "observer");
    let plain_config = tls_config.replace("\"tls/localhost", "\"tcp/localhost");
    assert_ne!(plain_config, tls_config);
    let started = Instant::now();
    let stranger = std::thread::spawn(move || open(stranger_config));
    let plain = std::thread::spawn(move || open(plain_config));
    for (what, attempt) in [("another CA's certificate", stranger), ("plain tcp", plain)] {
        match attempt.join().unwrap() {
            Ok(_) => panic!("a session with {what} opened"),
            Err(e) => println!("{what}: refused after {:?}: {e}", started.elapsed()),
        }
    }
}
