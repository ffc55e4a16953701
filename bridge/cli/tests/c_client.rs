//! The C library (`clients/c`) end to end: its examples compiled with the system compiler
//! (`cc`, `c++`, `-Wall -Werror`) against the `libhandsim_c.so` cargo built for this test (a
//! dev-dependency of this crate, so `cargo test` builds its cdylib first), each run as the
//! controller of a real `handsim plant` on a free port with a credentials file, its
//! `trajectory.csv` compared byte for byte with `handsim sim` of the same scenario and law.
//!
//! Without a compiler the tests say so and pass, except under `CI=true`, where they fail with
//! the reason.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::clients::{self, JOINT_PD_GAINS};
use common::{free_port, scenarios_dir, sim_trajectory, temp_dir, Guard};

const HANDSIM: &str = env!("CARGO_BIN_EXE_handsim");

/// `examples/joint_pd.c` compiled into a fresh directory for `test` ⇒ (the directory, the
/// executable), or `None` without a C compiler outside CI.
fn joint_pd(test: &str) -> Option<(PathBuf, PathBuf)> {
    let dir = temp_dir(test);
    clients::joint_pd(&dir).map(|exe| (dir, exe))
}

const SESSION: &str = "c-client";

/// `handsim plant SCENARIO` on a free port of session [`SESSION`], with a new credentials file
/// and its outputs in `dir/plant`.
struct Plant {
    process: Guard,
    endpoint: String,
    credentials: PathBuf,
    out: PathBuf,
}

impl Plant {
    fn start(scenario: &Path, dir: &Path) -> Self {
        let port = free_port();
        let credentials = dir.join("bus-credentials.toml");
        let out = dir.join("plant");
        let process = Guard(
            Command::new(HANDSIM)
                .arg("plant")
                .arg(scenario)
                .args(["--port", &port.to_string(), "--session", SESSION, "--credentials"])
                .arg(&credentials)
                .args(["--no-record", "--quiet", "--start-timeout-s", "60", "--out"])
                .arg(&out)
                .stdout(Stdio::null())
                .spawn()
                .unwrap(),
        );
        Self {
            process,
            endpoint: format!("tcp/127.0.0.1:{port}"),
            credentials,
            out,
        }
    }

    /// `controller` (an example: `ENDPOINT SESSION ID CREDENTIALS` then `args`) as controller `id`.
    fn controller(&self, controller: &Path, id: &str, args: &[&str]) -> Guard {
        Guard(
            Command::new(controller)
                .args([self.endpoint.as_str(), SESSION, id])
                .arg(&self.credentials)
                .args(args)
                .stderr(Stdio::piped())
                .spawn()
                .unwrap(),
        )
    }

    /// Waits for the plant to finish ⇒ its trajectory.csv.
    fn trajectory(mut self) -> Vec<u8> {
        // 2: an expectation failed, which changes nothing to the trajectory.
        let status = self.process.wait(Duration::from_secs(60));
        assert!(matches!(status.code(), Some(0 | 2)), "handsim plant: {status:?}");
        std::fs::read(self.out.join("trajectory.csv")).unwrap()
    }
}

/// Waits for a controller ⇒ whether it succeeded, and its stderr.
fn finish(mut controller: Guard) -> (bool, String) {
    let status = controller.wait(Duration::from_secs(120));
    let mut stderr = String::new();
    std::io::Read::read_to_string(controller.0.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    (status.success(), stderr)
}

/// The plant's trajectory.csv with `controller` (given `args`) as its only controller.
fn plant_with(scenario: &Path, controller: &Path, args: &[&str], dir: &Path) -> Vec<u8> {
    let plant = Plant::start(scenario, dir);
    let (ok, stderr) = finish(plant.controller(controller, "controller", args));
    assert!(ok, "{}:\n{stderr}", controller.display());
    plant.trajectory()
}

/// `scenarios/NAME.toml` with `duration_s = FROM` made `TO` and without its expectations (their
/// windows are the full run's), written into `dir`.
fn shortened(dir: &Path, name: &str, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(scenarios_dir().join(format!("{name}.toml"))).unwrap();
    let needle = format!("duration_s = {from}\n");
    assert!(text.contains(&needle), "{name} has no {needle:?}");
    let sections = text.split("\n[[expect]]").next().unwrap();
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, sections.replace(&needle, &format!("duration_s = {to}\n"))).unwrap();
    path
}

/// Whether two trajectories are the same bytes; otherwise the first row that differs.
fn assert_same_trajectory(bus: &[u8], sim: &[u8], what: &str) {
    if bus == sim {
        return;
    }
    let (bus, sim) = (String::from_utf8_lossy(bus), String::from_utf8_lossy(sim));
    let row = bus.lines().zip(sim.lines()).position(|(a, b)| a != b);
    panic!(
        "{what}: trajectory.csv differs from handsim sim's ({} and {} rows; first differing row {row:?}):\n  bus: {}\n  sim: {}",
        bus.lines().count(),
        sim.lines().count(),
        row.and_then(|r| bus.lines().nth(r)).unwrap_or(""),
        row.and_then(|r| sim.lines().nth(r)).unwrap_or("")
    );
}

#[test]
fn the_c_joint_pd_gives_the_trajectory_of_handsim_sim_bit_for_bit() {
    let Some((dir, exe)) = joint_pd("c-joint-pd") else {
        return;
    };
    // 2 000 steps of a joint PD hold of the disc; the C example takes the scenario's gains.
    let scenario = scenarios_dir().join("demo-disc-grasp-hold.toml");
    let text = std::fs::read_to_string(&scenario).unwrap();
    assert!(
        text.contains("kp_nm_per_rad = 5.0\nkd_nms_per_rad = 0.02\n"),
        "the scenario's gains changed"
    );
    let bus = plant_with(&scenario, &exe, &JOINT_PD_GAINS, &dir);
    let sim = sim_trajectory(&scenario, &dir.join("sim"));
    assert_eq!(
        String::from_utf8_lossy(&sim).lines().count(),
        2002,
        "header + k = 0 … 2000"
    );
    assert_same_trajectory(&bus, &sim, "joint_pd.c");
}

#[test]
fn the_cpp_paper000_orientation_law_gives_the_trajectory_of_handsim_sim_bit_for_bit() {
    let dir = temp_dir("cpp-paper000");
    let Some(exe) = clients::compile("c++", "paper000_orientation.cpp", "c++17", &dir) else {
        return;
    };
    // Figs. 8–9's run, 0.5 s (2 000 steps of 0.25 ms): the law's signals are columns too.
    let scenario = shortened(&dir, "paper000-fig08-09-orientation", "15.0", "0.5");
    let bus = plant_with(&scenario, &exe, &[], &dir);
    let sim = sim_trajectory(&scenario, &dir.join("sim"));
    let header = String::from_utf8_lossy(&sim).lines().next().unwrap().to_string();
    assert!(
        header.contains("controller.theta_hat_rad") && header.contains("controller.f_est_left_n"),
        "{header}"
    );
    assert_same_trajectory(&bus, &sim, "paper000_orientation.cpp");
}

#[test]
fn the_octave_paper000_orientation_law_gives_the_trajectory_of_handsim_sim_bit_for_bit() {
    let dir = temp_dir("octave-paper000");
    let Some(()) = clients::octave_mex(&dir.join("mex")) else {
        return;
    };
    // Figs. 8–9's run, 0.1 s (400 steps of 0.25 ms): the Octave interpreter is the slow part.
    let scenario = shortened(&dir, "paper000-fig08-09-orientation", "15.0", "0.1");
    let plant = Plant::start(&scenario, &dir);
    let argv = clients::octave_paper000(
        &dir.join("mex"),
        &plant.endpoint,
        SESSION,
        "controller",
        &plant.credentials.display().to_string(),
    );
    let octave = Guard(
        Command::new(&argv[0])
            .args(&argv[1..])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let (ok, stderr) = finish(octave);
    assert!(ok, "octave run_paper000_orientation:\n{stderr}");
    let bus = plant.trajectory();
    let sim = sim_trajectory(&scenario, &dir.join("sim"));
    assert_eq!(
        String::from_utf8_lossy(&sim).lines().count(),
        402,
        "header + k = 0 … 400"
    );
    assert_same_trajectory(&bus, &sim, "paper000_orientation.m under Octave");
}

#[test]
fn a_second_c_controller_under_the_same_id_is_rejected_and_the_run_is_undisturbed() {
    let Some((dir, exe)) = joint_pd("c-duplicate-id") else {
        return;
    };
    let scenario = scenarios_dir().join("demo-disc-grasp-hold.toml");
    let plant = Plant::start(&scenario, &dir);
    let twins = [
        plant.controller(&exe, "pd", &JOINT_PD_GAINS),
        plant.controller(&exe, "pd", &JOINT_PD_GAINS),
    ];
    let outcomes = twins.map(finish);
    // The process whose first valid command came with its token is bound; the other one's
    // first answer is rejected as duplicate_id, which ends it with HANDSIM_STATUS_REJECTED.
    let (bound, refused): (Vec<_>, Vec<_>) = outcomes.iter().partition(|(ok, _)| *ok);
    assert_eq!((bound.len(), refused.len()), (1, 1), "{outcomes:#?}");
    let message = &refused[0].1;
    assert!(
        message.contains("joint_pd: run: rejected: rejected: the plant rejected command")
            && message.contains("as duplicate_id: another process has bound this controller id"),
        "{message}"
    );
    let sim = sim_trajectory(&scenario, &dir.join("sim"));
    assert_same_trajectory(&plant.trajectory(), &sim, "the bound joint_pd.c");
}

#[test]
fn a_c_controller_whose_plant_is_killed_says_the_plant_is_gone() {
    let Some((dir, exe)) = joint_pd("c-plant-gone") else {
        return;
    };
    // 100 s of simulated time: the plant is killed long before the end.
    let scenario = common::demo_grasp(&dir, 100.0);
    let mut plant = Plant::start(&scenario, &dir);
    let controller = plant.controller(&exe, "controller", &JOINT_PD_GAINS);
    // Killed once the lockstep runs (its first rows are written).
    let rows = plant.out.join("trajectory.csv");
    let give_up = std::time::Instant::now() + Duration::from_secs(30);
    while std::fs::metadata(&rows).map_or(true, |m| m.len() < 100_000) {
        assert!(std::time::Instant::now() < give_up, "the run never started");
        std::thread::sleep(Duration::from_millis(20));
    }
    plant.process.0.kill().unwrap();
    let (ok, message) = finish(controller);
    assert!(!ok, "{message}");
    assert!(
        message.contains("joint_pd: run: plant_gone: the plant is gone: the plant of session \"c-client\" left"),
        "{message}"
    );
}
