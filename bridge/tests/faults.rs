//! Fault policies of `handsim plant`, driving the real binaries: the active `handsim
//! controller` is killed (SIGKILL) or hung (SIGSTOP) mid-run, and the plant's `--on-fault`
//! policy (`abort`, `pause`, `hold`, `fallback:ID`) or `--deadline-ms` decides what follows.
//!
//! The test watches the states on the bus (a Zenoh subscriber of its own) to strike at a known
//! step, then reads the plant's outputs (`trajectory.csv`, `summary.json`). Every run uses a
//! free loopback port and its own session; every child has a bounded wait and is killed (and
//! reaped) when its guard drops, also on failure.

use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use handsim_bridge::bus::codec::decode;
use handsim_bridge::bus::{BusConfig, Role};
use handsim_schemas::{keys, Event, State};
use zenoh::Wait;

const HANDSIM: &str = env!("CARGO_BIN_EXE_handsim");

/// Simulated duration of the test scenario (0.5 ms period ⇒ 8000 steps).
const DURATION_S: f64 = 4.0;
const STEPS: u64 = 8000;
/// The same for the fallback test, which first waits for a second controller to join.
const LONG_DURATION_S: f64 = 10.0;
const LONG_STEPS: u64 = 20_000;
/// The step at (or after) which the active controller is struck.
const STRIKE_AT: u64 = 1000;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("handsim-faults-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The demo grasp, lengthened to `duration_s`, written into `dir`.
fn scenario(dir: &Path, duration_s: f64) -> PathBuf {
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/demo-disc-grasp-hold.toml");
    let text = std::fs::read_to_string(source).unwrap();
    assert!(text.contains("duration_s = 1.0"));
    let path = dir.join("faults.toml");
    std::fs::write(
        &path,
        text.replace("duration_s = 1.0", &format!("duration_s = {duration_s:?}")),
    )
    .unwrap();
    path
}

/// A child killed (SIGKILL also ends a stopped process) and reaped when dropped.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

impl Guard {
    fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let give_up = Instant::now() + timeout;
        loop {
            if let Some(status) = self.0.try_wait().expect("wait for a child") {
                return status;
            }
            assert!(Instant::now() < give_up, "a child took more than {timeout:?}");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn signal(&self, name: &str) {
        let status = Process::new("kill")
            .arg(format!("-{name}"))
            .arg(self.0.id().to_string())
            .status()
            .expect("run kill");
        assert!(status.success(), "kill -{name}");
    }
}

/// One faulty run: the plant, its controllers and an observer of the states.
struct Run {
    dir: PathBuf,
    scenario: PathBuf,
    out: PathBuf,
    port: u16,
    session: String,
    plant: Guard,
    /// Highest `k` seen in a state (+1; 0: none yet).
    seen: Arc<AtomicU64>,
    /// Ids of the `controller_joined` events seen.
    joined: Arc<Mutex<Vec<String>>>,
    _observer: zenoh::Session,
    _subscribers: [zenoh::pubsub::Subscriber<()>; 2],
}

impl Run {
    fn start(name: &str, duration_s: f64, plant_args: &[&str]) -> Run {
        let dir = temp_dir(name);
        let scenario = scenario(&dir, duration_s);
        let out = dir.join("out");
        let port = free_port();
        let session = format!("faults{name}");
        let plant = Guard(
            Process::new(HANDSIM)
                .arg("plant")
                .arg(&scenario)
                .args(["--port", &port.to_string(), "--session", &session])
                .args(["--start-timeout-s", "20", "--quiet", "--out"])
                .arg(&out)
                .args(plant_args)
                .stdout(Stdio::null())
                .spawn()
                .expect("spawn handsim plant"),
        );
        // The plant listens once it has loaded the scenario: retry until it does.
        let give_up = Instant::now() + Duration::from_secs(15);
        let observer = loop {
            match BusConfig::loopback(port).open(Role::Controller) {
                Ok(session) => break session,
                Err(e) => {
                    assert!(Instant::now() < give_up, "no plant on port {port}: {e}");
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
        };
        let seen = Arc::new(AtomicU64::new(0));
        let subscriber = {
            let seen = seen.clone();
            observer
                .declare_subscriber(keys::state(&session))
                .callback(move |sample| {
                    if let Ok(state) = decode::<State>(&sample.payload().to_bytes()) {
                        seen.fetch_max(state.k + 1, Ordering::SeqCst);
                    }
                })
                .wait()
                .unwrap()
        };
        let joined = Arc::new(Mutex::new(Vec::new()));
        let events = {
            let joined = joined.clone();
            observer
                .declare_subscriber(keys::event(&session))
                .callback(move |sample| {
                    if let Ok(Event::ControllerJoined { controller_id, .. }) =
                        decode::<Event>(&sample.payload().to_bytes())
                    {
                        joined.lock().unwrap().push(controller_id);
                    }
                })
                .wait()
                .unwrap()
        };
        Run {
            dir,
            scenario,
            out,
            port,
            session,
            plant,
            seen,
            joined,
            _observer: observer,
            _subscribers: [subscriber, events],
        }
    }

    fn controller(&self, id: &str) -> Guard {
        Guard(
            Process::new(HANDSIM)
                .arg("controller")
                .arg("--scenario")
                .arg(&self.scenario)
                .args(["--port", &self.port.to_string(), "--session", &self.session, "--id", id])
                .stdout(Stdio::null())
                .spawn()
                .expect("spawn handsim controller"),
        )
    }

    /// Waits until a state with `k ≥ at` was published.
    fn wait_for_step(&self, at: u64) {
        let give_up = Instant::now() + Duration::from_secs(20);
        while self.seen.load(Ordering::SeqCst) <= at {
            assert!(Instant::now() < give_up, "the run did not reach step {at}");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Waits until the plant announced that `id` joined.
    fn wait_for_join(&self, id: &str) {
        let give_up = Instant::now() + Duration::from_secs(20);
        while !self.joined.lock().unwrap().iter().any(|j| j == id) {
            assert!(Instant::now() < give_up, "controller {id} did not join");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn summary(&self) -> serde_json::Value {
        let text = std::fs::read_to_string(self.out.join("summary.json")).expect("summary.json written");
        serde_json::from_str(&text).unwrap()
    }

    /// `trajectory.csv` ⇒ (header, rows).
    fn trajectory(&self) -> (Vec<String>, Vec<Vec<f64>>) {
        let text = std::fs::read_to_string(self.out.join("trajectory.csv")).expect("trajectory.csv written");
        let mut lines = text.lines();
        let header = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines
            .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap_or(f64::NAN)).collect())
            .collect();
        (header, rows)
    }

    /// Asserts that the trajectory has one row per step 0 … `last`, in order (none lost or
    /// doubled).
    fn assert_contiguous(&self, last: u64) {
        let (header, rows) = self.trajectory();
        assert_eq!(header[0], "step");
        let ks: Vec<u64> = rows.iter().map(|r| r[0] as u64).collect();
        assert_eq!(ks.len() as u64, last + 1, "one row per step 0 … {last}");
        assert!(ks.iter().enumerate().all(|(i, &k)| k == i as u64), "steps out of order");
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// The bus events of `summary` as (name, controller id, k).
fn events(summary: &serde_json::Value) -> Vec<(String, String, u64)> {
    summary["lockstep"]["bus_events"]
        .as_array()
        .expect("bus events")
        .iter()
        .map(|e| {
            (
                e["event"].as_str().unwrap().to_string(),
                e["controller_id"].as_str().unwrap_or("").to_string(),
                e["k"].as_u64().unwrap(),
            )
        })
        .collect()
}

/// The step at which the controller `id` left.
fn left_at(events: &[(String, String, u64)], id: &str) -> u64 {
    events
        .iter()
        .find(|(name, c, _)| name == "controller_left" && c == id)
        .unwrap_or_else(|| panic!("controller_left {id} in {events:?}"))
        .2
}

#[test]
fn killed_controller_with_policy_abort_stops_cleanly_with_every_output_written() {
    let mut run = Run::start("abort", DURATION_S, &["--on-fault", "abort"]);
    let mut controller = run.controller("controller");
    run.wait_for_step(STRIKE_AT);
    controller.signal("KILL");
    controller.wait(Duration::from_secs(5));
    let killed = Instant::now();
    let status = run.plant.wait(Duration::from_secs(20));
    // The plant then lingers (≤ 2 s) for controllers to leave: none is left.
    assert!(killed.elapsed() < Duration::from_secs(3), "{:?}", killed.elapsed());
    assert_eq!(status.code(), Some(1), "abort exits with status 1");
    let summary = run.summary();
    let error = summary["error"].as_str().unwrap();
    assert!(error.starts_with("aborted: controller controller left"), "{error}");
    let events = events(&summary);
    let k = left_at(&events, "controller");
    assert!((STRIKE_AT..STEPS).contains(&k), "{events:?}");
    let last = events.last().unwrap();
    assert_eq!((last.0.as_str(), last.2), ("run_finished", k), "{events:?}");
    assert_eq!(
        summary["lockstep"]["bus_events"].as_array().unwrap().last().unwrap()["reason"]["kind"],
        "aborted"
    );
    // Rows 0 … k-1 were answered; state k never was.
    run.assert_contiguous(k - 1);
}

#[test]
fn killed_controller_with_policy_pause_is_taken_over_by_a_new_one_no_step_lost_or_doubled() {
    let mut run = Run::start("pause", DURATION_S, &["--on-fault", "pause"]);
    let mut first = run.controller("controller");
    run.wait_for_step(STRIKE_AT);
    first.signal("KILL");
    first.wait(Duration::from_secs(5));
    std::thread::sleep(Duration::from_millis(200));
    let paused_at = run.seen.load(Ordering::SeqCst);
    let mut second = run.controller("second");
    let status = run.plant.wait(Duration::from_secs(30));
    assert!(second.wait(Duration::from_secs(10)).success());
    assert!(status.code() == Some(0) || status.code() == Some(2), "{status:?}");
    let summary = run.summary();
    assert!(summary["error"].is_null(), "{summary}");
    let events = events(&summary);
    let k = left_at(&events, "controller");
    assert!(paused_at <= k + 1, "the plant did not step while paused");
    let names: Vec<&str> = events.iter().map(|e| e.0.as_str()).collect();
    assert_eq!(
        names,
        [
            "controller_joined",
            "controller_activated",
            "controller_left",
            "run_paused",
            "controller_joined",
            "controller_activated",
            "run_resumed",
            "run_finished"
        ],
        "{events:?}"
    );
    assert_eq!(
        events[5],
        ("controller_activated".into(), "second".into(), k),
        "takeover at the paused step"
    );
    assert_eq!(events[7].2, STEPS);
    run.assert_contiguous(STEPS);
}

#[test]
fn killed_controller_with_policy_hold_keeps_stepping_with_the_last_torque() {
    let mut run = Run::start("hold", DURATION_S, &["--on-fault", "hold"]);
    let mut controller = run.controller("controller");
    run.wait_for_step(STRIKE_AT);
    controller.signal("KILL");
    controller.wait(Duration::from_secs(5));
    let status = run.plant.wait(Duration::from_secs(30));
    assert!(status.code() == Some(0) || status.code() == Some(2), "{status:?}");
    let summary = run.summary();
    assert!(summary["error"].is_null(), "{summary}");
    let events = events(&summary);
    let k = left_at(&events, "controller");
    let paused = summary["lockstep"]["bus_events"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["event"] == "run_paused")
        .expect("run_paused published");
    assert_eq!(paused["k"], k);
    assert!(paused["detail"].as_str().unwrap().contains("holding"), "{paused}");
    assert_eq!(events.last().unwrap(), &("run_finished".into(), String::new(), STEPS));
    run.assert_contiguous(STEPS);
    // From state k on, every row carries the torque that answered state k-1.
    let (header, rows) = run.trajectory();
    let tau: Vec<usize> = (0..header.len()).filter(|&i| header[i].contains(".tau")).collect();
    assert!(!tau.is_empty());
    let held: Vec<u64> = tau.iter().map(|&i| rows[k as usize - 1][i].to_bits()).collect();
    assert!(held.iter().any(|&b| f64::from_bits(b) != 0.0));
    for row in &rows[k as usize..] {
        let torques: Vec<u64> = tau.iter().map(|&i| row[i].to_bits()).collect();
        assert_eq!(torques, held, "step {}", row[0]);
    }
}

#[test]
fn killed_controller_with_policy_fallback_hands_over_to_the_named_standby_at_the_same_step() {
    let mut run = Run::start(
        "fallback",
        LONG_DURATION_S,
        &["--on-fault", "fallback", "--fallback", "standby"],
    );
    let mut first = run.controller("controller");
    run.wait_for_step(10);
    let mut standby = run.controller("standby");
    run.wait_for_join("standby");
    run.wait_for_step(STRIKE_AT);
    assert!(
        run.seen.load(Ordering::SeqCst) < LONG_STEPS - 2000,
        "the run is nearly over before the strike"
    );
    first.signal("KILL");
    first.wait(Duration::from_secs(5));
    let status = run.plant.wait(Duration::from_secs(30));
    assert!(standby.wait(Duration::from_secs(10)).success());
    assert!(status.code() == Some(0) || status.code() == Some(2), "{status:?}");
    let summary = run.summary();
    let events = events(&summary);
    let k = left_at(&events, "controller");
    assert!(
        events.contains(&("controller_activated".into(), "standby".into(), k)),
        "{events:?}"
    );
    assert!(
        events.contains(&("run_resumed".into(), "standby".into(), k)),
        "{events:?}"
    );
    assert_eq!(events.last().unwrap().2, LONG_STEPS);
    run.assert_contiguous(LONG_STEPS);
}

#[test]
fn hung_controller_is_detected_by_the_deadline_and_abort_stops_the_run() {
    let mut run = Run::start("hung", DURATION_S, &["--on-fault", "abort", "--deadline-ms", "300"]);
    let controller = run.controller("controller");
    run.wait_for_step(STRIKE_AT);
    controller.signal("STOP");
    let status = run.plant.wait(Duration::from_secs(20));
    drop(controller); // SIGKILL, reaped
    assert_eq!(status.code(), Some(1), "abort exits with status 1");
    let summary = run.summary();
    let error = summary["error"].as_str().unwrap();
    assert!(error.contains("controller controller missed the deadline"), "{error}");
    let missed = summary["lockstep"]["bus_events"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["event"] == "deadline_missed")
        .expect("deadline_missed published")
        .clone();
    assert_eq!(summary["lockstep"]["deadline_misses"], 1);
    let waited = missed["waited_ns"].as_u64().unwrap();
    assert!((300_000_000..1_000_000_000).contains(&waited), "{missed}");
    let k = missed["k"].as_u64().unwrap();
    assert!((STRIKE_AT..STEPS).contains(&k));
    run.assert_contiguous(k - 1);
}
