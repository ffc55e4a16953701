//! Co-simulation over real Zenoh: `handsim run` (plant and controllers as separate processes of
//! the built binary) against `handsim sim`, and bad commands injected on the bus.
//!
//! These tests live in the bridge crate because `CARGO_BIN_EXE_handsim` is only defined for
//! the crate that builds the binary. Every run uses a free loopback port (`handsim run` picks
//! its own; the in-test plant binds 127.0.0.1:0 first), every child has a bounded wait and is
//! killed on failure.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use handsim_bus::client::ClientOptions;
use handsim_bus::controller_service::{self, ControllerOptions};
use handsim_bus::services::{self as cosim, PlantRunOptions};
use handsim_bus::zenoh;
use handsim_bus::{BusConfig, Role};
use handsim_scenario::PlanarScenario as Scenario;
use handsim_scenario::{Law, LawError};
use handsim_schemas::{keys, Command};
use handsim_schemas::{Space, State};
use handsim_wire::codec::encode;
use zenoh::Wait;

const HANDSIM: &str = env!("CARGO_BIN_EXE_handsim");

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(format!("{name}.toml"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("handsim-cosim-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A child killed (and reaped) when dropped.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

/// Runs `handsim ARGS…` to completion within `timeout` (killed otherwise).
fn handsim(args: &[&str], out: &Path, timeout: Duration) -> ExitStatus {
    let child = Process::new(HANDSIM)
        .args(args)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn handsim");
    let mut guard = Guard(child);
    let give_up = Instant::now() + timeout;
    loop {
        if let Some(status) = guard.0.try_wait().expect("wait for handsim") {
            return status;
        }
        assert!(Instant::now() < give_up, "handsim {args:?} took more than {timeout:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `handsim sim` and `handsim run` of `name` ⇒ their output directories (both runs passed).
fn sim_and_run(name: &str) -> (PathBuf, PathBuf) {
    sim_and_run_with(name, &[])
}

/// `handsim sim` and `handsim run RUN_ARGS…` of `name` ⇒ their output directories (both runs
/// passed, their trajectories the same bytes).
fn sim_and_run_with(name: &str, run_args: &[&str]) -> (PathBuf, PathBuf) {
    let path = scenario_path(name);
    let path = path.to_str().unwrap();
    let tag = run_args.join("");
    let sim = temp_dir(&format!("{name}-sim{tag}"));
    let run = temp_dir(&format!("{name}-run{tag}"));
    assert!(
        handsim(&["sim", path], &sim, Duration::from_secs(20)).success(),
        "sim {name}"
    );
    let mut args = vec!["run", path];
    args.extend(run_args);
    assert!(
        handsim(&args, &run, Duration::from_secs(40)).success(),
        "run {name} {run_args:?}"
    );
    let a = std::fs::read(sim.join("trajectory.csv")).unwrap();
    let b = std::fs::read(run.join("trajectory.csv")).unwrap();
    assert!(!a.is_empty());
    assert!(
        a == b,
        "{name}: the co-simulated trajectory differs from the in-process one"
    );
    (sim, run)
}

fn lockstep_of(dir: &Path) -> serde_json::Value {
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    summary["lockstep"].clone()
}

#[test]
fn run_of_a_paper001_scenario_and_the_demo_grasp_is_byte_identical_to_sim() {
    for name in ["paper001-fig04-05-pivot-stop", "demo-disc-grasp-hold"] {
        let (sim, run) = sim_and_run(name);
        let lockstep = lockstep_of(&run);
        assert!(lockstep["steps_per_s"].as_f64().unwrap() > 0.0, "{lockstep}");
        assert_eq!(lockstep["rejected"], serde_json::json!({}), "{lockstep}");
        assert!(lockstep_of(&sim).is_null(), "sim has no lockstep figures");
        let _ = std::fs::remove_dir_all(sim);
        let _ = std::fs::remove_dir_all(run);
    }
}

#[test]
fn runs_over_the_unix_socket_and_shared_memory_are_byte_identical_to_sim() {
    for transport in ["unix", "shm"] {
        for wait in ["block", "spin"] {
            let (sim, run) = sim_and_run_with("demo-disc-grasp-hold", &["--transport", transport, "--wait", wait]);
            let lockstep = lockstep_of(&run);
            assert!(lockstep["steps_per_s"].as_f64().unwrap() > 0.0, "{lockstep}");
            assert_eq!(lockstep["rejected"], serde_json::json!({}), "{lockstep}");
            let _ = std::fs::remove_dir_all(sim);
            let _ = std::fs::remove_dir_all(run);
        }
    }
}

#[test]
fn a_paced_run_keeps_to_its_wall_clock_slots_and_its_trajectory_is_the_one_of_sim() {
    let name = "demo-disc-grasp-hold";
    let path = scenario_path(name);
    let path = path.to_str().unwrap();
    let (sim, run) = (temp_dir("paced-sim"), temp_dir("paced-run"));
    assert!(handsim(&["sim", path], &sim, Duration::from_secs(20)).success());
    // Real time (unpaced, this scenario runs several times faster): the lockstep cannot end
    // before its simulated time has passed.
    let args = ["run", path, "--no-record", "--real-time-factor", "1"];
    assert!(handsim(&args, &run, Duration::from_secs(60)).success());
    let trajectory = |dir: &Path| std::fs::read(dir.join("trajectory.csv")).unwrap();
    assert!(trajectory(&sim) == trajectory(&run), "pacing changed the trajectory");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let pacing = &summary["lockstep"]["pacing"];
    assert_eq!(pacing["requested_real_time_factor"], 1.0, "{pacing}");
    let steps_per_s = summary["lockstep"]["steps_per_s"].as_f64().unwrap();
    let simulated_s = summary["simulated_time_s"].as_f64().unwrap();
    let lockstep_s = summary["steps"].as_f64().unwrap() / steps_per_s;
    assert!(
        lockstep_s >= simulated_s * 0.999,
        "{lockstep_s} s of lockstep for {simulated_s} s simulated in real time"
    );
    let states = pacing["slot_error_us"]["count"].as_u64().unwrap();
    assert!(
        states > 0 && pacing["late_periods"].as_u64().unwrap() <= states,
        "{pacing}"
    );
    assert!(lockstep_of(&sim).is_null() && lockstep_of(&run)["pacing"].is_object());
    let _ = std::fs::remove_dir_all(sim);
    let _ = std::fs::remove_dir_all(run);
}

#[test]
fn the_swap_scenario_under_run_swaps_at_5_s_and_matches_sim() {
    let (sim, run) = sim_and_run("paper000-swap-grasping-to-orientation");
    let lockstep = lockstep_of(&run);
    let activated: Vec<(String, u64)> = lockstep["bus_events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["event"] == "controller_activated")
        .map(|e| {
            (
                e["controller_id"].as_str().unwrap().to_string(),
                e["k"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        activated,
        vec![("controller".to_string(), 0), ("orientation".to_string(), 10_000)],
        "{lockstep}"
    );
    let _ = std::fs::remove_dir_all(sim);
    let _ = std::fs::remove_dir_all(run);
}

/// A bad command, as [`Injecting`] publishes it.
#[derive(Clone, Copy)]
enum Bad {
    /// Under another id.
    Intruder,
    /// For a step 1000 ahead.
    FutureStep,
    /// One torque short.
    Short,
    /// A NaN torque.
    Nan,
    /// Infinite torques.
    Infinite,
    /// Not MessagePack.
    Garbage,
}

/// Wraps the scenario's law and, at every 100th state (from state 50), publishes bad commands
/// on the same session just before the service publishes the real one (same link: ordered
/// before it), under the controller's own instance.
struct Injecting {
    inner: Box<dyn Law>,
    publisher: zenoh::pubsub::Publisher<'static>,
    id: String,
    instance: String,
    joints: usize,
    bad: &'static [Bad],
    injected: u64,
}

impl Injecting {
    fn payload(&self, bad: Bad, k: u64) -> Vec<u8> {
        let n = self.joints;
        let command = |k, id: &str, torques: Vec<f64>| {
            encode(&Command {
                k,
                controller_id: id.into(),
                torques_nm: torques,
                instance: Some(self.instance.clone()),
                signals: Vec::new(),
            })
            .unwrap()
        };
        let mut nan = vec![0.0; n];
        nan[1] = f64::NAN;
        match bad {
            Bad::Intruder => command(k, "intruder", vec![0.0; n]),
            Bad::FutureStep => command(k + 1000, &self.id, vec![0.0; n]),
            Bad::Short => command(k, &self.id, vec![0.0; n - 1]),
            Bad::Nan => command(k, &self.id, nan),
            Bad::Infinite => command(k, &self.id, vec![f64::INFINITY; n]),
            Bad::Garbage => b"\xc1 not msgpack".to_vec(),
        }
    }
}

impl Law for Injecting {
    fn space(&self) -> Space {
        self.inner.space()
    }
    fn reset(&mut self) {
        self.inner.reset()
    }
    fn answer(
        &mut self,
        state: &State,
        torques_nm: &mut [f64],
        signals: &mut Vec<(String, f64)>,
    ) -> Result<(), LawError> {
        self.inner.answer(state, torques_nm, signals)?;
        if state.k % 100 == 50 {
            for bad in self.bad {
                self.publisher.put(self.payload(*bad, state.k)).wait().unwrap();
            }
            self.injected += 1;
        }
        Ok(())
    }
}

/// What a run of the demo grasp with `bad` commands injected gave.
struct Injected {
    scenario: Scenario,
    /// The controller service's outcome: states answered, or why it stopped.
    answered: Result<u64, handsim_bus::BusError>,
    injected: u64,
    plant: handsim_run::RunResult,
    out: PathBuf,
}

/// The demo grasp over the loopback bus, the controller `pd` injecting `bad` (policy `abort`).
fn run_injecting(name: &str, bad: &'static [Bad]) -> Injected {
    let path = scenario_path("demo-disc-grasp-hold");
    let scenario = Scenario::load(&path).unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let session_name = name.replace('-', "");
    let out = temp_dir(name);
    let plant = {
        let scenario = scenario.clone();
        let options = PlantRunOptions {
            bus: BusConfig::loopback(port),
            session: session_name.clone(),
            on_fault: handsim_bus::plant_service::FaultPolicy::Abort,
            start_timeout: Duration::from_secs(20),
            out_dir: Some(out.clone()),
            ..PlantRunOptions::default()
        };
        std::thread::spawn(move || cosim::run_plant(&scenario, &options, &|_| Ok(Default::default())))
    };
    let session = BusConfig::loopback(port).open(Role::Controller).unwrap();
    let publisher = session
        .declare_publisher(keys::command(&session_name))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .unwrap();
    let joints = scenario.build_plant().unwrap().model().joint_count();
    let mut law = Injecting {
        inner: scenario.build_law("controller").unwrap(),
        publisher,
        id: "pd".into(),
        instance: session.zid().to_string(),
        joints,
        bad,
        injected: 0,
    };
    let options = ControllerOptions {
        client: ClientOptions {
            session: session_name,
            id: "pd".into(),
            start_timeout: Duration::from_secs(20),
            ..ClientOptions::default()
        },
        idle_timeout: Some(Duration::from_secs(20)),
        ..ControllerOptions::default()
    };
    let answered = controller_service::run(&session, &mut law, joints, &options).map(|c| c.answered);
    session.close().wait().unwrap();
    let plant = plant.join().unwrap().unwrap();
    Injected {
        scenario,
        answered,
        injected: law.injected,
        plant,
        out,
    }
}

#[test]
fn bad_commands_are_rejected_counted_and_never_applied() {
    let run = run_injecting("bad-commands", &[Bad::Intruder, Bad::FutureStep, Bad::Garbage]);
    let steps = run.scenario.timing.steps;
    assert_eq!(run.answered.unwrap(), steps + 1, "states 0 … steps answered");
    let n = run.injected;
    assert_eq!(n, steps.div_ceil(100));
    let lockstep = run.plant.summary.lockstep.clone().unwrap();
    let expected: std::collections::BTreeMap<String, u64> = [("undecodable", n), ("not_active", n), ("wrong_step", n)]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
    assert_eq!(lockstep.rejected, expected);
    let rejected_events = lockstep
        .bus_events
        .iter()
        .filter(|e| matches!(e, handsim_schemas::Event::CommandRejected { .. }))
        .count() as u64;
    assert_eq!(rejected_events, 3 * n);
    assert!(run.plant.summary.passed, "{}", run.plant.summary.table());

    // Nothing bad was ever applied: the trajectory is the in-process one, byte for byte.
    let reference = handsim_run::run_in_process(
        &run.scenario,
        &handsim_run::RunOptions {
            out_dir: Some(temp_dir("bad-commands-reference")),
            record_every: 1,
        },
        |_| {},
    )
    .unwrap();
    let a = std::fs::read(reference.trajectory_path().unwrap()).unwrap();
    let b = std::fs::read(run.out.join("trajectory.csv")).unwrap();
    assert!(a == b, "a rejected command changed the trajectory");
    let _ = std::fs::remove_dir_all(run.out);
    let _ = std::fs::remove_dir_all(reference.out_dir.unwrap());
}

#[test]
fn a_malformed_command_of_the_controllers_own_is_rejected_and_stops_it_naming_the_reason() {
    for (bad, reason, why) in [
        (&[Bad::Short], "wrong_length", "7 torques where the plant has 8 joints"),
        (&[Bad::Nan], "non_finite", "torque 1 is not finite"),
        (&[Bad::Infinite], "non_finite", "torque 0 is not finite"),
    ] {
        let run = run_injecting(&format!("own-{reason}"), bad);
        let error = run.answered.expect_err("the controller must stop").to_string();
        assert!(
            error.contains(&format!("as {reason}: {why}")) && error.contains("command 50 of controller \"pd\""),
            "{error}"
        );
        // Rejected, never applied; the controller's exit then aborted the run (policy abort).
        let lockstep = run.plant.summary.lockstep.clone().unwrap();
        assert_eq!(lockstep.rejected, [(reason.to_string(), 1)].into(), "{reason}");
        let aborted = run.plant.summary.error.clone().unwrap_or_default();
        assert!(aborted.contains("controller pd left"), "{aborted}");
        let _ = std::fs::remove_dir_all(run.out);
    }
}

#[test]
fn a_failing_controller_child_of_run_has_its_stderr_shown() {
    // The plant is killed mid-run: its controller sees the plant's token go, says so on its
    // stderr and exits non-zero; `handsim run` shows that message instead of discarding it.
    let out = temp_dir("controller-stderr");
    let path = scenario_path("paper000-fig08-09-orientation");
    let child = Process::new(HANDSIM)
        .args(["run", path.to_str().unwrap(), "--no-record", "--quiet", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn handsim run");
    let run_pid = child.id();
    let guard = Guard(child);
    let give_up = Instant::now() + Duration::from_secs(30);
    // Kill the plant once the run is under way (its trajectory has rows).
    let plant = loop {
        let plants = common::children_with(run_pid, "plant");
        let started = std::fs::read_to_string(out.join("trajectory.csv")).is_ok_and(|t| t.lines().count() > 100);
        if let (Some(&pid), true) = (plants.first(), started) {
            break pid;
        }
        assert!(Instant::now() < give_up, "the plant of handsim run never started");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(Process::new("kill")
        .args(["-9", &plant.to_string()])
        .status()
        .unwrap()
        .success());
    let mut child = guard;
    while child.0.try_wait().unwrap().is_none() {
        assert!(
            Instant::now() < give_up,
            "handsim run did not end after its plant was killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut stderr = String::new();
    std::io::Read::read_to_string(child.0.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    let status = child.0.wait().unwrap();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("the plant process ended with"), "{stderr}");
    assert!(stderr.contains("controller controller exited with"), "{stderr}");
    // The controller's own words, relayed.
    assert!(stderr.contains("the plant is gone"), "{stderr}");
    let _ = std::fs::remove_dir_all(out);
}
