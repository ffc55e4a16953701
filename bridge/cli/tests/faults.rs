//! Fault policies of `handsim plant`, driving the real binaries: the active `handsim
//! controller` is killed (SIGKILL), hung (SIGSTOP) or slow (`--delay-ms`) mid-run, or a second
//! process claims its id, and the plant's `--on-fault` policy (`abort`, `pause`, `hold`,
//! `fallback:ID`) or `--deadline-ms` decides what follows; `handsim run` passes those options
//! to its plant process.
//!
//! The test watches the states on the bus (a Zenoh subscriber of its own) to strike at a known
//! step, then reads the plant's outputs (`trajectory.csv`, `summary.json`). Every run uses a
//! free loopback port and its own session; every child has a bounded wait and is killed (and
//! reaped) when its guard drops, also on failure.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command as Process, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::Guard;
use handsim_bus::zenoh;
use handsim_bus::{BusConfig, Role};
use handsim_schemas::{keys, Event, RejectReason, State};
use handsim_wire::codec::{decode, encode};
use zenoh::Wait;

const HANDSIM: &str = env!("CARGO_BIN_EXE_handsim");

/// Simulated duration of the test scenario (0.5 ms period ⇒ 8000 steps).
const DURATION_S: f64 = 4.0;
const STEPS: u64 = 8000;
/// The same for the fallback test, which first waits for a second controller to join.
const LONG_DURATION_S: f64 = 10.0;
const LONG_STEPS: u64 = 20_000;
/// How long a plant may publish no step before its test fails: longer than every pause
/// timeout and deadline the tests set.
const STALL: Duration = Duration::from_secs(40);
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

/// The demo grasp, lengthened to `duration_s`, without finger–finger contact, written into
/// `dir`. A torque held for seconds (`--on-fault hold`, from a step that timing picks) can
/// press the two fingers together until their Coulomb contact chatters (a Zeno plant error):
/// physics these bus tests are not about.
fn scenario(dir: &Path, duration_s: f64) -> PathBuf {
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/demo-disc-grasp-hold.toml");
    let text = std::fs::read_to_string(source).unwrap();
    assert!(text.contains("duration_s = 1.0"));
    assert!(!text.contains("[model.collisions]"));
    let path = dir.join("faults.toml");
    std::fs::write(
        &path,
        text.replace("duration_s = 1.0", &format!("duration_s = {duration_s:?}"))
            + "\n[model.collisions]\nfinger_finger = false\n",
    )
    .unwrap();
    path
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
    /// `command_rejected` events with reason `duplicate_id` seen.
    duplicates: Arc<AtomicU64>,
    /// `controller_activated` events seen: (id, k).
    activated: Arc<Mutex<Vec<(String, u64)>>>,
    /// `controller_left` events seen: (id, when the observer received it).
    left: Arc<Mutex<Vec<(String, Instant)>>>,
    _observer: zenoh::Session,
    _subscribers: [zenoh::pubsub::Subscriber<()>; 2],
}

impl Run {
    fn start(name: &str, duration_s: f64, plant_args: &[&str]) -> Run {
        Self::start_with(name, duration_s, plant_args, "")
    }

    /// [`Run::start`] with `extra` TOML appended to the scenario.
    fn start_with(name: &str, duration_s: f64, plant_args: &[&str], extra: &str) -> Run {
        let dir = temp_dir(name);
        let scenario = scenario(&dir, duration_s);
        if !extra.is_empty() {
            let text = std::fs::read_to_string(&scenario).unwrap();
            std::fs::write(&scenario, format!("{text}\n{extra}")).unwrap();
        }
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
        let duplicates = Arc::new(AtomicU64::new(0));
        let activated = Arc::new(Mutex::new(Vec::new()));
        let left = Arc::new(Mutex::new(Vec::new()));
        let events = {
            let joined = joined.clone();
            let duplicates = duplicates.clone();
            let activated = activated.clone();
            let left = left.clone();
            observer
                .declare_subscriber(keys::event(&session))
                .callback(move |sample| match decode::<Event>(&sample.payload().to_bytes()) {
                    Ok(Event::ControllerJoined { controller_id, .. }) => joined.lock().unwrap().push(controller_id),
                    Ok(Event::ControllerActivated { controller_id, k }) => {
                        activated.lock().unwrap().push((controller_id, k))
                    }
                    Ok(Event::ControllerLeft { controller_id, .. }) => {
                        left.lock().unwrap().push((controller_id, Instant::now()))
                    }
                    Ok(Event::CommandRejected {
                        reason: RejectReason::DuplicateId,
                        ..
                    }) => {
                        duplicates.fetch_add(1, Ordering::SeqCst);
                    }
                    _ => {}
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
            duplicates,
            activated,
            left,
            _observer: observer,
            _subscribers: [subscriber, events],
        }
    }

    fn controller(&self, id: &str) -> Guard {
        self.controller_with(id, &[])
    }

    /// A controller with extra arguments (e.g. `--delay-ms`).
    fn controller_with(&self, id: &str, args: &[&str]) -> Guard {
        Guard(
            Process::new(HANDSIM)
                .arg("controller")
                .arg("--scenario")
                .arg(&self.scenario)
                .args(["--port", &self.port.to_string(), "--session", &self.session, "--id", id])
                .args(args)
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

    /// Waits for the plant to exit; fails only when no new step was published for [`STALL`]
    /// (a liveness guard: on a loaded machine a long run is slow, not stuck).
    fn wait_plant(&mut self) -> std::process::ExitStatus {
        let mut last = (self.seen.load(Ordering::SeqCst), Instant::now());
        loop {
            if let Some(status) = self.plant.0.try_wait().expect("wait for the plant") {
                return status;
            }
            let seen = self.seen.load(Ordering::SeqCst);
            if seen != last.0 {
                last = (seen, Instant::now());
            }
            assert!(
                last.1.elapsed() < STALL,
                "the plant published no step for {STALL:?} (last: {})",
                last.0
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// A blocking publisher of the observer on `key`, once the plant's subscriber matches it
    /// (a put before that may go nowhere).
    fn publisher(&self, key: String) -> zenoh::pubsub::Publisher<'static> {
        common::matched_publisher(&self._observer, key)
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

    /// Asserts that `trajectory.csv` is the one `handsim sim` writes for the same scenario, byte
    /// for byte (nothing lost, doubled or taken from another controller).
    fn assert_same_as_sim(&self) {
        let out = self.dir.join("sim");
        let status = Process::new(HANDSIM)
            .arg("sim")
            .arg(&self.scenario)
            .arg("--out")
            .arg(&out)
            .arg("--quiet")
            .stdout(Stdio::null())
            .status()
            .expect("run handsim sim");
        assert!(status.code() == Some(0) || status.code() == Some(2), "{status:?}");
        let sim = std::fs::read(out.join("trajectory.csv")).unwrap();
        let run = std::fs::read(self.out.join("trajectory.csv")).unwrap();
        assert!(
            !sim.is_empty() && sim == run,
            "the trajectory differs from handsim sim's"
        );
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
    let status = run.wait_plant();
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
    // At a random step (printed, to reproduce a failure).
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos() as u64;
    let strike_at = 200 + nanos % (STEPS / 2);
    println!("killing the controller at step {strike_at} or just after");
    run.wait_for_step(strike_at);
    first.signal("KILL");
    let killed = Instant::now();
    first.wait(Duration::from_secs(5));
    // Detected (the plant publishes controller_left) within 0.5 s.
    let give_up = Instant::now() + Duration::from_secs(5);
    let detected = loop {
        if let Some((_, at)) = run.left.lock().unwrap().iter().find(|(id, _)| id == "controller") {
            break at.duration_since(killed);
        }
        assert!(Instant::now() < give_up, "the kill was not detected");
        std::thread::sleep(Duration::from_millis(1));
    };
    assert!(detected < Duration::from_millis(500), "detected after {detected:?}");
    println!("killed controller detected after {detected:?}");
    std::thread::sleep(Duration::from_millis(200));
    let paused_at = run.seen.load(Ordering::SeqCst);
    let mut second = run.controller("second");
    let status = run.wait_plant();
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
    // The MCAP log is complete across the fault and the takeover, and re-simulates bit for bit.
    let log_path = run.out.join("run.mcap");
    let log = handsim_log::mcap_log::read(&log_path).unwrap();
    assert!(log.truncated.is_none(), "{:?}", log.truncated);
    let (state_topic, gt_topic) = (log.topic(keys::STATE), log.topic(keys::GROUND_TRUTH));
    let mut ks: Vec<u64> = log
        .messages
        .iter()
        .filter(|m| m.topic == state_topic)
        .map(|m| decode::<State>(&m.data).unwrap().k)
        .collect();
    ks.dedup(); // the paused state is published again for the new controller
    assert_eq!(ks, (0..=STEPS).collect::<Vec<_>>());
    assert_eq!(
        log.messages.iter().filter(|m| m.topic == gt_topic).count() as u64,
        STEPS + 1
    );
    let verify = Process::new(HANDSIM)
        .args(["replay", "--verify"])
        .arg(&log_path)
        .output()
        .unwrap();
    assert!(verify.status.success(), "{}", String::from_utf8_lossy(&verify.stdout));
}

#[test]
fn killed_controller_with_policy_hold_keeps_stepping_with_the_last_torque() {
    let mut run = Run::start("hold", DURATION_S, &["--on-fault", "hold"]);
    let mut controller = run.controller("controller");
    run.wait_for_step(STRIKE_AT);
    controller.signal("KILL");
    controller.wait(Duration::from_secs(5));
    let status = run.wait_plant();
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
    let status = run.wait_plant();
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
    let status = run.wait_plant();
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
    // Within the configured deadline + 0.1 s.
    assert!((300_000_000..400_000_000).contains(&waited), "{missed}");
    let k = missed["k"].as_u64().unwrap();
    assert!((STRIKE_AT..STEPS).contains(&k));
    run.assert_contiguous(k - 1);
}

/// A short run for the slow controllers: 0.01 s at 0.5 ms ⇒ 20 steps (states 0 … 20).
const SHORT_DURATION_S: f64 = 0.01;
const SHORT_STEPS: u64 = 20;

#[test]
fn controller_slower_than_the_deadline_misses_it_at_every_step_and_pause_loses_nothing() {
    // Every answer comes 150 ms after its state; the deadline is 50 ms.
    let plant_args = ["--on-fault", "pause", "--deadline-ms", "50", "--pause-timeout-s", "10"];
    let mut run = Run::start("slow", SHORT_DURATION_S, &plant_args);
    let mut controller = run.controller_with("controller", &["--delay-ms", "150"]);
    let status = run.wait_plant();
    assert!(controller.wait(Duration::from_secs(10)).success());
    assert!(status.code() == Some(0) || status.code() == Some(2), "{status:?}");
    let summary = run.summary();
    assert!(summary["error"].is_null(), "{summary}");
    assert_eq!(summary["steps"], SHORT_STEPS);
    let lockstep = &summary["lockstep"];
    assert_eq!(lockstep["deadline_misses"], SHORT_STEPS + 1, "{lockstep}");
    assert_eq!(lockstep["rejected"], serde_json::json!({}), "{lockstep}");
    // Each state: missed (after 50 ms, before the answer), paused, resumed by the late answer.
    let mut expected = vec![
        ("controller_joined".to_string(), "controller".to_string(), 0),
        ("controller_activated".into(), "controller".into(), 0),
    ];
    for k in 0..=SHORT_STEPS {
        expected.push(("deadline_missed".into(), "controller".into(), k));
        expected.push(("run_paused".into(), String::new(), k));
        expected.push(("run_resumed".into(), "controller".into(), k));
    }
    expected.push(("run_finished".into(), String::new(), SHORT_STEPS));
    assert_eq!(events(&summary), expected);
    for missed in lockstep["bus_events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"] == "deadline_missed")
    {
        let waited = missed["waited_ns"].as_u64().unwrap();
        assert!((50_000_000..150_000_000).contains(&waited), "{missed}");
    }
    run.assert_contiguous(SHORT_STEPS);
    run.assert_same_as_sim();
}

#[test]
fn controller_slower_than_real_time_but_within_the_deadline_only_slows_the_run() {
    // 30 ms per answer (60 times the 0.5 ms period) against a 1 s deadline; abort would end
    // the run at the first miss.
    let plant_args = ["--on-fault", "abort", "--deadline-ms", "1000"];
    let mut run = Run::start("slowok", SHORT_DURATION_S, &plant_args);
    let mut controller = run.controller_with("controller", &["--delay-ms", "30"]);
    let status = run.wait_plant();
    assert!(controller.wait(Duration::from_secs(10)).success());
    assert!(status.code() == Some(0) || status.code() == Some(2), "{status:?}");
    let summary = run.summary();
    assert!(summary["error"].is_null(), "{summary}");
    let lockstep = &summary["lockstep"];
    assert_eq!(lockstep["deadline_misses"], 0, "{lockstep}");
    assert_eq!(lockstep["rejected"], serde_json::json!({}), "{lockstep}");
    let names: Vec<String> = events(&summary).into_iter().map(|e| e.0).collect();
    assert_eq!(names, ["controller_joined", "controller_activated", "run_finished"]);
    // Every one of the 21 round trips took the controller's 30 ms, and the rate shows it.
    let rt = &lockstep["round_trip_us"];
    assert_eq!(rt["count"], SHORT_STEPS + 1, "{rt}");
    assert!(rt["p50_us"].as_f64().unwrap() >= 30_000.0, "{rt}");
    let steps_per_s = lockstep["steps_per_s"].as_f64().unwrap();
    assert!(steps_per_s > 0.0 && steps_per_s < 1000.0 / 30.0, "{steps_per_s}");
    run.assert_contiguous(SHORT_STEPS);
    run.assert_same_as_sim();
}

/// The `command_rejected` events of `summary`, as (controller id, reason kind).
fn rejections(summary: &serde_json::Value) -> Vec<(String, String)> {
    summary["lockstep"]["bus_events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"] == "command_rejected")
        .map(|e| {
            (
                e["controller_id"].as_str().unwrap_or("").to_string(),
                e["reason"]["kind"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// Starts a second process with the active id once the first is bound, and waits until the
/// plant has rejected one of its commands.
fn start_impostor(run: &Run) -> Guard {
    run.wait_for_step(STRIKE_AT);
    let impostor = run.controller("controller");
    let give_up = Instant::now() + Duration::from_secs(20);
    while run.duplicates.load(Ordering::SeqCst) < 1 {
        assert!(Instant::now() < give_up, "the impostor's commands never arrived");
        std::thread::sleep(Duration::from_millis(1));
    }
    impostor
}

#[test]
fn a_second_process_with_the_active_id_is_rejected_as_duplicate_and_told_so_and_its_exit_is_no_fault() {
    let mut run = Run::start("dupid", DURATION_S, &["--on-fault", "abort"]);
    let mut first = run.controller("controller");
    let mut impostor = start_impostor(&run);
    // The impostor sees its own command rejected as duplicate_id and exits non-zero; its token is
    // its own (one per process), so the plant sees it join and leave, and knows it is not the
    // bound process.
    assert!(
        !impostor.wait(Duration::from_secs(10)).success(),
        "the impostor must fail"
    );
    let status = run.wait_plant();
    assert!(first.wait(Duration::from_secs(10)).success());
    assert!(status.code() == Some(0) || status.code() == Some(2), "{status:?}");
    let summary = run.summary();
    assert!(summary["error"].is_null(), "{summary}");
    let rejected = summary["lockstep"]["rejected"].as_object().unwrap();
    assert_eq!(rejected.keys().collect::<Vec<_>>(), ["duplicate_id"], "{rejected:?}");
    let duplicates = rejected["duplicate_id"].as_u64().unwrap();
    assert!(duplicates >= 1, "{duplicates}");
    let rejections = rejections(&summary);
    assert_eq!(rejections.len() as u64, duplicates);
    assert!(rejections
        .iter()
        .all(|r| r == &("controller".into(), "duplicate_id".into())));
    // The impostor's join and leave, no fault: the first process drove every step.
    let names: Vec<String> = events(&summary)
        .into_iter()
        .map(|e| e.0)
        .filter(|n| n != "command_rejected")
        .collect();
    assert_eq!(
        names,
        [
            "controller_joined",
            "controller_activated",
            "controller_joined",
            "controller_left",
            "run_finished"
        ]
    );
    run.assert_contiguous(STEPS);
    // The impostor's law was reset at its late start (another PD target): had one of its
    // commands been applied, the trajectory would differ.
    run.assert_same_as_sim();
}

#[test]
fn the_bound_process_killed_while_an_impostor_holds_its_id_is_caught_by_its_own_token_leaving() {
    let mut run = Run::start("dupkill", DURATION_S, &["--on-fault", "abort", "--deadline-ms", "300"]);
    let mut first = run.controller("controller");
    run.wait_for_step(STRIKE_AT);
    // A raw impostor (a real controller would exit on its first rejection): the id's token,
    // and commands for it under another instance.
    let _impostor_token = run
        ._observer
        .liveliness()
        .declare_token(keys::controller_token(&run.session, "controller", "impostor"))
        .wait()
        .unwrap();
    let publisher = run.publisher(keys::command(&run.session));
    let give_up = Instant::now() + Duration::from_secs(20);
    while run.duplicates.load(Ordering::SeqCst) < 100 {
        assert!(Instant::now() < give_up, "the impostor's commands were not rejected");
        let command = handsim_schemas::Command {
            k: run.seen.load(Ordering::SeqCst),
            controller_id: "controller".into(),
            torques_nm: vec![0.0; 8],
            instance: Some("impostor".into()),
            signals: Vec::new(),
        };
        publisher.put(encode(&command).unwrap()).wait().unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    first.signal("KILL");
    first.wait(Duration::from_secs(5));
    let status = run.wait_plant();
    assert_eq!(status.code(), Some(1), "abort exits with status 1");
    let summary = run.summary();
    let error = summary["error"].as_str().unwrap();
    // One token per process: the bound one's leaving is the fault, though the impostor's keeps
    // the id live (and the plant never hands the id to the impostor by itself).
    assert!(error.contains("controller controller left"), "{error}");
    let events = events(&summary);
    assert!(!events.iter().any(|e| e.0 == "deadline_missed"), "{events:?}");
    let left = events
        .iter()
        .find(|e| e.0 == "controller_left")
        .expect("controller_left");
    let k = left.2;
    assert_eq!(events.last().unwrap(), &("run_finished".into(), String::new(), k));
    let rejected = summary["lockstep"]["rejected"].as_object().unwrap();
    assert_eq!(rejected.keys().collect::<Vec<_>>(), ["duplicate_id"], "{rejected:?}");
    run.assert_contiguous(k - 1);
}

/// SIGKILLs a process by pid when dropped (a grandchild the test stopped).
struct KillOnDrop(u32);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = Process::new("kill")
            .args(["-KILL", &self.0.to_string()])
            .stderr(Stdio::null())
            .status();
    }
}

#[test]
fn run_passes_on_fault_and_deadline_to_its_plant_process() {
    // With run's own defaults (pause, 1 s deadline, 20 s pause timeout) a hung controller
    // would be seen after 1 s and end the run 20 s later, not abort it after 300 ms.
    let dir = temp_dir("run");
    let scenario = scenario(&dir, DURATION_S);
    let out = dir.join("out");
    let mut run = Guard(
        Process::new(HANDSIM)
            .arg("run")
            .arg(&scenario)
            .arg("--out")
            .arg(&out)
            .args(["--quiet", "--on-fault", "abort", "--deadline-ms", "300"])
            .stdout(Stdio::null())
            .spawn()
            .expect("spawn handsim run"),
    );
    // Lockstep is under way once rows reach trajectory.csv (a line after the header's).
    let trajectory = out.join("trajectory.csv");
    let give_up = Instant::now() + Duration::from_secs(20);
    let lines = || std::fs::read(&trajectory).map_or(0, |b| b.iter().filter(|&&c| c == b'\n').count());
    while lines() < 2 {
        assert!(Instant::now() < give_up, "handsim run did not start stepping");
        std::thread::sleep(Duration::from_millis(5));
    }
    let controllers = common::children_with(run.0.id(), "controller");
    assert_eq!(controllers.len(), 1, "one controller process: {controllers:?}");
    let controller = KillOnDrop(controllers[0]);
    let stopped = Process::new("kill")
        .args(["-STOP", &controller.0.to_string()])
        .status()
        .unwrap();
    assert!(stopped.success());
    let status = run.wait(Duration::from_secs(30));
    assert_eq!(status.code(), Some(1), "abort: exit status 1");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let error = summary["error"].as_str().unwrap();
    assert!(
        error.contains("controller controller missed the deadline (fault policy abort)"),
        "{error}"
    );
    assert_eq!(summary["lockstep"]["deadline_misses"], 1);
    let missed = summary["lockstep"]["bus_events"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["event"] == "deadline_missed")
        .expect("deadline_missed published")
        .clone();
    let waited = missed["waited_ns"].as_u64().unwrap();
    // Within the configured deadline + 0.1 s.
    assert!((300_000_000..400_000_000).contains(&waited), "{missed}");
    drop(controller);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The joint PD of the test scenario again, as a second controller id, holding the initial
/// posture too (by default a joint PD holds the first posture it sees: a swap would move the
/// target and could shake the grasp loose).
const SECOND_CONTROLLER: &str = "[controllers.second]\nlaw = \"joint_pd\"\nkp_nm_per_rad = 5.0\nkd_nms_per_rad = 0.02\ntarget_q_rad = [[0.75, 1.0, 0.65, 0.2], [0.85, 0.8, 0.8, 0.2]]\n";

/// 100 swaps scheduled in the scenario: `handsim plant` with two controller processes makes
/// them at the same step boundaries as `handsim sim`, so the trajectory is the same, byte for
/// byte (no step lost, doubled or answered by the wrong controller).
#[test]
fn a_storm_of_100_scheduled_swaps_gives_the_trajectory_of_sim() {
    let mut extra = SECOND_CONTROLLER.to_string();
    for i in 0..100 {
        let to = if i % 2 == 0 { "second" } else { "controller" };
        // Every 0.035 s (70 steps) from 0.02 s on.
        extra.push_str(&format!(
            "\n[[schedule]]\nat_s = {:?}\ncontroller = \"{to}\"\n",
            0.02 + 0.035 * i as f64
        ));
    }
    let mut run = Run::start_with("storm", DURATION_S, &[], &extra);
    let _first = run.controller("controller");
    let _second = run.controller("second");
    let status = run.wait_plant();
    assert!(status.code() == Some(0) || status.code() == Some(2), "{status:?}");
    let summary = run.summary();
    assert!(summary["error"].is_null(), "{summary}");
    let activations: Vec<(String, String, u64)> = events(&summary)
        .into_iter()
        .filter(|e| e.0 == "controller_activated")
        .collect();
    assert_eq!(
        activations.len(),
        101,
        "the first activation and 100 swaps: {activations:?}"
    );
    assert!(
        activations.windows(2).all(|w| w[0].1 != w[1].1 && w[0].2 < w[1].2),
        "{activations:?}"
    );
    run.assert_contiguous(STEPS);
    run.assert_same_as_sim();
}

/// 100 swap requests sent at run time (each once the previous one took effect): every one is
/// carried out at a step boundary, and the trajectory has every step once.
#[test]
fn a_storm_of_100_runtime_swaps_loses_and_doubles_no_step() {
    let mut run = Run::start_with("runtime-storm", LONG_DURATION_S, &[], SECOND_CONTROLLER);
    let _first = run.controller("controller");
    let _second = run.controller("second");
    // Both live before the first request: a swap to a controller that has not joined yet is
    // refused (on a loaded machine either may join second).
    run.wait_for_join("controller");
    run.wait_for_join("second");
    run.wait_for_step(100);
    let publisher = run.publisher(keys::control_active(&run.session));
    let give_up = Instant::now() + Duration::from_secs(10);
    while run.activated.lock().unwrap().is_empty() {
        assert!(Instant::now() < give_up, "the first activation was not seen");
        std::thread::sleep(Duration::from_millis(1));
    }
    for i in 0..100 {
        // Whichever controller joined first was activated first: always ask for the other one.
        let active = run.activated.lock().unwrap().last().unwrap().0.clone();
        let to = if active == "controller" { "second" } else { "controller" };
        let request = handsim_schemas::ActivateRequest {
            controller_id: to.into(),
        };
        publisher.put(encode(&request).unwrap()).wait().unwrap();
        let give_up = Instant::now() + Duration::from_secs(10);
        while run.activated.lock().unwrap().len() < i + 2 {
            assert!(Instant::now() < give_up, "swap {i} to {to} was not carried out");
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    assert!(
        run.seen.load(Ordering::SeqCst) < LONG_STEPS,
        "the run ended before the storm did: lengthen it"
    );
    let status = run.wait_plant();
    assert!(status.code() == Some(0) || status.code() == Some(2), "{status:?}");
    let activated = run.activated.lock().unwrap().clone();
    assert_eq!(activated.len(), 101, "{activated:?}");
    assert!(
        activated.windows(2).all(|w| w[0].0 != w[1].0 && w[0].1 < w[1].1),
        "{activated:?}"
    );
    let summary = run.summary();
    assert!(summary["error"].is_null(), "{summary}");
    assert_eq!(summary["lockstep"]["deadline_misses"], 0, "{summary}");
    run.assert_contiguous(LONG_STEPS);
}

/// A deterministic byte stream (xorshift) for the flood.
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

/// Garbage on the command key while a run proceeds — random bytes, truncated commands, wrong
/// `k`, wrong lengths, NaN and infinite torques, under another id and under the active one (a
/// process that is not the bound instance): the run completes with the trajectory of `handsim
/// sim`, and every flooded message is rejected and counted under the reason the plant's first
/// failing check gives (undecodable; not_active; duplicate_id before k, length and finiteness).
#[test]
fn a_garbage_flood_on_the_command_key_changes_nothing_and_every_message_is_counted() {
    let mut run = Run::start("flood", LONG_DURATION_S, &[]);
    let _controller = run.controller("controller");
    run.wait_for_step(500);
    let publisher = run.publisher(keys::command(&run.session));
    let mut noise = Noise(0x9e37_79b9_7f4a_7c15);
    let mut sent: std::collections::BTreeMap<&str, u64> = Default::default();
    for i in 0..3000u64 {
        let k = run.seen.load(Ordering::SeqCst);
        let command = |id: &str, torques: Vec<f64>, k: u64| handsim_schemas::Command {
            k,
            controller_id: id.into(),
            torques_nm: torques,
            instance: None,
            signals: Vec::new(),
        };
        let payload = match i % 8 {
            0 => {
                let n = 1 + (noise.next() % 300) as usize;
                noise.bytes(n)
            }
            1 => {
                let mut bytes = encode(&command("controller", vec![0.0; 8], k)).unwrap();
                bytes.truncate(bytes.len() / 2);
                bytes
            }
            2 => encode(&command("controller", vec![0.0; 8], k + 7)).unwrap(),
            3 => encode(&command("controller", vec![0.0; 3], k)).unwrap(),
            4 => encode(&command("controller", vec![f64::NAN; 8], k)).unwrap(),
            5 => encode(&command("controller", vec![f64::INFINITY; 8], k)).unwrap(),
            6 => encode(&command("intruder", vec![0.0; 8], k)).unwrap(),
            _ => encode(&command("", noise.bytes(8).iter().map(|&b| f64::from(b)).collect(), k)).unwrap(),
        };
        // What the plant must answer, by the same decoder and the order of its checks.
        let reason = match decode::<handsim_schemas::Command>(&payload) {
            Err(_) => "undecodable",
            Ok(c) if c.controller_id != "controller" => "not_active",
            Ok(_) => "duplicate_id",
        };
        *sent.entry(reason).or_default() += 1;
        publisher.put(payload).wait().unwrap();
    }
    assert!(
        run.seen.load(Ordering::SeqCst) < LONG_STEPS,
        "the run ended before the flood did: lengthen it"
    );
    let status = run.wait_plant();
    assert!(status.code() == Some(0) || status.code() == Some(2), "{status:?}");
    let summary = run.summary();
    assert!(summary["error"].is_null(), "{summary}");
    let rejected: std::collections::BTreeMap<&str, u64> = summary["lockstep"]["rejected"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.as_str(), v.as_u64().unwrap()))
        .collect();
    assert_eq!(rejected, sent, "rejected by the plant vs sent");
    assert_eq!(sent.values().sum::<u64>(), 3000);
    assert!(sent.len() == 3, "all three reasons exercised: {sent:?}");
    // The summary counts every rejection by reason but keeps only the first and last few
    // of each (it must not grow with a flood).
    let counts = &summary["lockstep"]["bus_event_counts"]["by_kind"];
    for (reason, n) in &sent {
        assert_eq!(
            counts[format!("command_rejected.{reason}")].as_u64(),
            Some(*n),
            "{counts}"
        );
    }
    let kept = summary["lockstep"]["bus_events"].as_array().unwrap().len();
    assert!(kept <= 3 * 2 * 64 + 10, "{kept} bus events kept in summary.json");
    run.assert_same_as_sim();
}

/// The plant killed (SIGKILL) mid-run: its controller notices within 0.5 s (the plant's
/// liveliness token disappears) and exits non-zero saying why, and so does a remote recorder
/// (`handsim view`), keeping the .rrd of what it saw; the plant's MCAP log reads up to its last
/// flushed chunk, which holds every state published more than a second before the kill.
#[test]
fn a_killed_plant_is_noticed_by_its_controller_and_recorder_and_its_log_loses_at_most_the_last_second() {
    let run = Run::start("plant-killed", LONG_DURATION_S, &[]);
    let mut controller = Guard(
        Process::new(HANDSIM)
            .arg("controller")
            .arg("--scenario")
            .arg(&run.scenario)
            .args(["--port", &run.port.to_string(), "--session", &run.session])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn handsim controller"),
    );
    // A remote recorder attached to the plant (`handsim view`, an .rrd and a live URL where
    // nobody listens).
    let rrd = run.dir.join("view.rrd");
    let mut view = Guard(
        Process::new(HANDSIM)
            .args(["view", "--session", &run.session, "--port", &run.port.to_string()])
            .args(["--connect", "rerun+http://127.0.0.1:1/proxy", "--rrd"])
            .arg(&rrd)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn handsim view"),
    );
    run.wait_for_step(2000);
    let published_a_second_before = run.seen.load(Ordering::SeqCst);
    std::thread::sleep(Duration::from_millis(1000));
    assert!(
        run.seen.load(Ordering::SeqCst) < LONG_STEPS,
        "the run ended too early: lengthen it"
    );
    run.plant.signal("KILL");
    let killed = Instant::now();
    let status = controller.wait(Duration::from_secs(5));
    let noticed = killed.elapsed();
    let mut stderr = String::new();
    std::io::Read::read_to_string(controller.0.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert!(!status.success(), "the controller must fail: {status:?} {stderr}");
    assert!(stderr.contains("the plant is gone"), "{stderr}");
    assert!(noticed < Duration::from_millis(500), "noticed after {noticed:?}");
    println!("controller noticed the killed plant after {noticed:?}");
    // The recorder notices too, says so, and keeps what it saw.
    let status = view.wait(Duration::from_secs(10));
    let mut stderr = String::new();
    std::io::Read::read_to_string(view.0.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert!(
        !status.success() && stderr.contains("the plant is gone"),
        "{status:?} {stderr}"
    );
    let rrd_bytes = std::fs::metadata(&rrd).map(|m| m.len()).unwrap_or(0);
    assert!(
        rrd_bytes > 10_000,
        "the view's .rrd holds what it saw: {rrd_bytes} bytes"
    );

    let log = handsim_log::mcap_log::read(&run.out.join("run.mcap")).unwrap();
    assert!(log.truncated.is_some(), "a killed writer leaves no footer");
    let state_topic = log.topic(keys::STATE);
    let states = log.messages.iter().filter(|m| m.topic == state_topic).count() as u64;
    assert!(
        states >= published_a_second_before,
        "{states} states readable, {published_a_second_before} were published more than 1 s before the kill"
    );
    println!("states readable: {states} (≥ {published_a_second_before} published ≥ 1 s before the kill)");
    // `replay --verify` re-simulates that prefix and says the log ends early (status 3).
    let verify = Process::new(HANDSIM)
        .args(["replay", "--verify"])
        .arg(run.out.join("run.mcap"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&verify.stdout);
    assert_eq!(verify.status.code(), Some(3), "{text}");
    let verified: u64 = text
        .split_once("verified steps 0..")
        .and_then(|(_, rest)| rest.split_once(';'))
        .and_then(|(k, rest)| rest.starts_with(" the log ends early").then(|| k.parse().ok())?)
        .unwrap_or_else(|| panic!("no verified prefix in {text}"));
    assert!(
        verified + 2 >= published_a_second_before,
        "steps 0..{verified} verified, {published_a_second_before} states published more than 1 s before the kill"
    );
}

/// SIGSTOP the active controller under `--on-fault hold`: the deadline fires within its time
/// plus 0.1 s and the plant steps on with the last torque. SIGCONT: the controller's late
/// answer, for a step long gone, is rejected (counted) and never applied; the run completes
/// with every step, the held torque to the end.
#[test]
fn a_controller_resumed_by_sigcont_after_a_missed_deadline_injects_no_stale_command() {
    let mut run = Run::start(
        "sigcont",
        LONG_DURATION_S,
        &["--on-fault", "hold", "--deadline-ms", "200"],
    );
    let controller = run.controller("controller");
    run.wait_for_step(STRIKE_AT);
    controller.signal("STOP");
    // Past the deadline, into the held steps, but well before the end of the run.
    std::thread::sleep(Duration::from_millis(400));
    controller.signal("CONT");
    assert!(
        run.seen.load(Ordering::SeqCst) < LONG_STEPS / 2,
        "the run went too far: lengthen it"
    );
    let status = run.wait_plant();
    assert!(status.code() == Some(0) || status.code() == Some(2), "{status:?}");
    let summary = run.summary();
    assert!(summary["error"].is_null(), "{summary}");
    let lockstep = &summary["lockstep"];
    assert_eq!(lockstep["deadline_misses"], 1, "{lockstep}");
    let missed = lockstep["bus_events"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["event"] == "deadline_missed")
        .expect("deadline_missed published")
        .clone();
    let waited = missed["waited_ns"].as_u64().unwrap();
    assert!((200_000_000..300_000_000).contains(&waited), "{missed}");
    let k = missed["k"].as_u64().unwrap();
    // The late answer to state k arrives after SIGCONT, when nobody is active any more.
    assert_eq!(lockstep["rejected"], serde_json::json!({"not_active": 1}), "{lockstep}");
    run.assert_contiguous(LONG_STEPS);
    let (header, rows) = run.trajectory();
    let tau: Vec<usize> = (0..header.len()).filter(|&i| header[i].contains(".tau")).collect();
    let held: Vec<u64> = tau.iter().map(|&i| rows[k as usize - 1][i].to_bits()).collect();
    for row in &rows[k as usize..] {
        let torques: Vec<u64> = tau.iter().map(|&i| row[i].to_bits()).collect();
        assert_eq!(torques, held, "step {}: a stale command was applied", row[0]);
    }
}

/// `handsim swap` reports the plant's answer: an accepted swap prints the step the plant's
/// `controller_activated` names (exit 0), as does a swap to the controller already active; a
/// swap to an id that is not live is refused with the plant's reason (exit 1); and a request
/// the plant leaves unanswered — a paused plant ignores one for a controller that is not live —
/// is an error once `--answer-timeout-s` is over, after which a swap to the live standby
/// resumes the run.
#[test]
fn handsim_swap_reports_the_plant_answer_accepted_at_a_step_or_refused_with_its_reason() {
    let run = Run::start_with("swap-cli", LONG_DURATION_S, &["--on-fault", "pause"], SECOND_CONTROLLER);
    let mut guards = [
        ("controller", run.controller("controller")),
        ("second", run.controller("second")),
    ];
    run.wait_for_join("controller");
    run.wait_for_join("second");
    run.wait_for_step(100);
    let swap = |to: &str, timeout_s: &str| {
        let out = Process::new(HANDSIM)
            .arg("swap")
            .args(["--port", &run.port.to_string(), "--session", &run.session, "--to", to])
            .args(["--answer-timeout-s", timeout_s])
            .output()
            .expect("run handsim swap");
        let text = |bytes: &[u8]| String::from_utf8_lossy(bytes).trim().to_string();
        (out.status.code(), text(&out.stdout), text(&out.stderr))
    };
    let active = run.activated.lock().unwrap()[0].0.clone();
    let to = if active == "controller" { "second" } else { "controller" };
    let assert_refused = |to: &str| {
        let (code, stdout, stderr) = swap(to, "5");
        assert_eq!(code, Some(1), "{stdout}\n{stderr}");
        assert!(
            stderr.contains(&format!("refused: the plant did not activate {to} at step"))
                && stderr.contains(&format!("no live controller {to:?}")),
            "{stderr}"
        );
    };

    let (code, stdout, stderr) = swap(to, "5");
    assert_eq!(code, Some(0), "{stdout}\n{stderr}");
    let k = run.activated.lock().unwrap().last().cloned().unwrap();
    assert_eq!(k.0, to);
    assert_eq!(stdout, format!("accepted: {to} active from step {}", k.1));

    let (code, stdout, _) = swap(to, "5");
    assert_eq!(code, Some(0), "already active: {stdout}");
    assert!(
        stdout.starts_with(&format!("accepted: {to} active from step ")),
        "{stdout}"
    );

    assert_refused("nobody");

    let (_, active_guard) = guards.iter_mut().find(|(id, _)| *id == to).unwrap();
    active_guard.signal("KILL");
    active_guard.wait(Duration::from_secs(5));
    let give_up = Instant::now() + Duration::from_secs(5);
    while !run.left.lock().unwrap().iter().any(|(id, _)| id == to) {
        assert!(Instant::now() < give_up, "the kill of {to} was not seen");
        std::thread::sleep(Duration::from_millis(1));
    }
    // Paused: a swap to an id that is not live is refused there too (not left unanswered).
    assert_refused("nobody");

    let (code, stdout, stderr) = swap(&active, "5");
    assert_eq!(code, Some(0), "{stdout}\n{stderr}");
    assert!(
        stdout.starts_with(&format!("accepted: {active} active from step ")),
        "{stdout}"
    );
    assert!(
        run.seen.load(Ordering::SeqCst) < LONG_STEPS,
        "the run ended before the swaps did: lengthen it"
    );
}
