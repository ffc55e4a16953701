//! In-process runs, their outputs read back, and the `handsim` command line.

mod common;

use std::path::Path;
use std::process::Command;

use common::{replace_nth, scenarios_dir, temp_dir, BASE};
use handsim_run::{run_in_process, RunError, RunOptions, StepFailure};
use handsim_scenario::PlanarScenario as Scenario;

fn handsim() -> Command {
    Command::new(env!("CARGO_BIN_EXE_handsim"))
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs a scenario in memory (no files).
fn run(src: &str) -> Result<handsim_run::RunResult, RunError> {
    let scenario = Scenario::from_source(src, "test.toml").unwrap();
    run_in_process(&scenario, &RunOptions::default(), |_| {})
}

#[test]
fn demo_scenarios_run_and_pass() {
    for name in ["demo-finger-swing", "demo-disc-grasp-hold"] {
        let scenario = Scenario::load(scenarios_dir().join(format!("{name}.toml"))).unwrap();
        assert_eq!(scenario.name, name);
        let mut calls = 0;
        let result = run_in_process(&scenario, &RunOptions::default(), |p| {
            assert_eq!(p.steps, scenario.timing.steps);
            calls += 1;
        })
        .unwrap();
        let s = &result.summary;
        assert!(result.passed(), "{}", s.table());
        assert!(!s.expectations.is_empty());
        assert!(s.expectations.iter().all(|e| e.passed && e.measured.is_finite()));
        assert_eq!(s.steps, scenario.timing.steps);
        assert_eq!(calls, scenario.timing.steps + 1);
        assert_eq!(s.simulated_time_s, scenario.timing.duration_s);
        assert!(s.error.is_none());
    }
}

#[test]
fn the_grasp_holds_and_balances_energy() {
    let result = run(BASE).unwrap();
    let s = &result.summary;
    assert!(result.passed(), "{}", s.table());
    assert_eq!(s.steps, 100);
    // The measured values are those of the plant, not placeholders.
    assert!(s.max_residuals.no_slip_max_m_per_s < 1e-10);
    assert!(s.energy.max_abs_balance_error_j < 1e-10, "{:?}", s.energy);
    assert!(s.energy.initial_total_j > 0.0);
    // The PD does work on the hand: input work is nonzero and accounted in the balance.
    let work = s.final_values.get("energy.input_work_j").unwrap();
    assert!(work.abs() > 1e-6, "{work}");
    assert_eq!(s.final_values.get("step"), Some(100.0));
    assert_eq!(s.final_values.get("left.in_contact"), Some(1.0));
    assert!(s.final_values.get("left.normal_force_n").unwrap() > 0.0);
}

#[test]
fn a_failing_expectation_fails_the_run() {
    let src = format!("{BASE}\n[[expect]]\nsignal = \"energy.kinetic_j\"\nmax = -1.0\nnote = \"impossible\"\n");
    let result = run(&src).unwrap();
    let s = &result.summary;
    assert!(!result.passed());
    assert!(!s.passed);
    assert!(s.error.is_none());
    let failed: Vec<_> = s.expectations.iter().filter(|e| !e.passed).collect();
    assert_eq!(failed.len(), 1, "{}", s.table());
    let f = failed[0];
    assert_eq!(
        (f.index, f.signal.as_str(), f.criterion),
        (3, "energy.kinetic_j", "max")
    );
    // The worst sample is the largest kinetic energy, ≥ 0.
    assert!(f.measured > 0.0 && f.at_s.is_some(), "{f:?}");
    assert_eq!(f.note.as_deref(), Some("impossible"));
    assert!(s.table().contains("FAIL  energy.kinetic_j max"), "{}", s.table());

    // The command line exits with 2.
    let dir = temp_dir("failing-expectation");
    let path = write(&dir, "failing.toml", &src);
    let out = handsim()
        .args([
            "sim",
            path.to_str().unwrap(),
            "--out",
            dir.join("out").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("FAIL") && stdout.contains("FAILED: 3/4"), "{stdout}");
}

#[test]
fn decay_and_windows_are_evaluated() {
    // The finger swing: kinetic energy starts at 0 and grows, so it does not decay…
    let src = std::fs::read_to_string(scenarios_dir().join("demo-finger-swing.toml")).unwrap();
    let with = |extra: &str| format!("{src}\n[[expect]]\n{extra}\n");
    let r = run(&with(
        "signal = \"energy.kinetic_j\"\nfrom_s = 0.1\nto_s = 0.2\ndecay_factor = 2.0",
    ))
    .unwrap();
    let e = r.summary.expectations.last().unwrap();
    assert_eq!((e.from_s, e.to_s, e.criterion), (0.1, 0.2, "decay_factor"));
    assert!(!e.passed && e.measured.is_finite(), "{e:?}");
    // …while the first joint leaves its start: max over [0, 0] s is the initial value itself.
    let r = run(&with("signal = \"finger.q1_rad\"\nto_s = 0.0\nmin = 0.75\nmax = 0.75")).unwrap();
    assert!(r.passed(), "{}", r.summary.table());
}

#[test]
fn outputs_are_written_and_parse_back() {
    let dir = temp_dir("outputs");
    let scenario = Scenario::from_source(BASE, dir.join("grasp.toml")).unwrap();
    let options = RunOptions {
        out_dir: Some(dir.join("out")),
        record_every: 1,
    };
    let result = run_in_process(&scenario, &options, |_| {}).unwrap();
    let csv_path = result.trajectory_path().unwrap();
    assert_eq!(csv_path, dir.join("out/trajectory.csv"));

    let mut reader = csv::Reader::from_path(&csv_path).unwrap();
    let header: Vec<String> = reader.headers().unwrap().iter().map(str::to_string).collect();
    let expected = [
        "step",
        "t_s",
        "left.q1_rad",
        "left.q4_rad",
        "left.qdot1_rad_per_s",
        "right.qdot4_rad_per_s",
        "left.tau1_nm",
        "left.tip_x_m",
        "right.tip_y_m",
        "object.x_m",
        "object.y_m",
        "object.theta_rad",
        "object.vx_m_per_s",
        "object.vy_m_per_s",
        "object.omega_rad_per_s",
        "left.in_contact",
        "right.normal_force_n",
        "left.tangential_force_n",
        "left.deformation_m",
        "left.alpha_rad",
        "left.distance_m",
        "left.contact_x_m",
        "left.contact_y_m",
        "right.friction_cone_ratio",
        "right.slip_velocity_m_per_s",
        "right.mode",
        "right.friction_work_j",
        "energy.kinetic_j",
        "energy.gravity_j",
        "energy.elastic_j",
        "energy.total_j",
        "energy.dissipated_j",
        "energy.input_work_j",
        "energy.impact_loss_j",
        "energy.contact_friction_j",
        "energy.balance_error_j",
        "residual.position_max_m",
        "residual.velocity_max_m_per_s",
        "residual.no_slip_max_m_per_s",
    ];
    for c in expected {
        assert!(header.iter().any(|h| h == c), "missing column {c}: {header:?}");
    }
    assert_eq!(header.first().map(String::as_str), Some("step"));
    let rows: Vec<Vec<f64>> = reader
        .records()
        .map(|r| r.unwrap().iter().map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    assert_eq!(rows.len() as u64, scenario.timing.steps + 1);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), header.len());
        assert_eq!(row[col("step")], k as f64);
        // t_s = time_ns / 1e9, correctly rounded.
        assert_eq!(row[col("t_s")], (k as f64 * 500_000.0) / 1e9);
    }
    // Step 0 is the initial state as written; the values round-trip exactly.
    assert_eq!(rows[0][col("left.q1_rad")], 0.75);
    assert_eq!(rows[0][col("object.y_m")], 0.21);
    let last = rows.last().unwrap();

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(result.summary_path().unwrap()).unwrap()).unwrap();
    assert_eq!(json["scenario"], "grasp");
    assert_eq!(json["description"], "test grasp");
    assert_eq!(json["steps"], 100);
    assert_eq!(json["passed"], true);
    assert_eq!(json["error"], serde_json::Value::Null);
    assert_eq!(json["simulated_time_s"], 0.05);
    assert!(json["wall_time_s"].as_f64().unwrap() > 0.0);
    assert!(json["real_time_factor"].as_f64().unwrap() > 0.0);
    let finals = json["final_values"].as_object().unwrap();
    assert_eq!(finals.len(), header.len());
    // The summary's final values are the CSV's last row, bit for bit.
    for (name, v) in finals {
        assert_eq!(v.as_f64().unwrap(), last[col(name)], "{name}");
    }
    let expectations = json["expectations"].as_array().unwrap();
    assert_eq!(expectations.len(), 3);
    assert!(expectations.iter().all(|e| e["passed"] == true));
    assert!(json["max_residuals"]["no_slip_max_m_per_s"].as_f64().unwrap() < 1e-10);
    assert!(json["energy"]["max_abs_balance_error_relative"].as_f64().unwrap() < 1e-6);
    assert!(json["events"].as_array().unwrap().is_empty());
}

#[test]
fn record_every_decimates_rows_but_not_expectations() {
    let dir = temp_dir("decimate");
    // Fails only at step 33 of 100 would be invisible in a decimated file, not to the checks.
    let src = format!("{BASE}\n[[expect]]\nsignal = \"step\"\nmax = 32.0\n");
    let scenario = Scenario::from_source(&src, dir.join("d.toml")).unwrap();
    let options = RunOptions {
        out_dir: Some(dir.clone()),
        record_every: 7,
    };
    let result = run_in_process(&scenario, &options, |_| {}).unwrap();
    let mut reader = csv::Reader::from_path(dir.join("trajectory.csv")).unwrap();
    let steps: Vec<f64> = reader.records().map(|r| r.unwrap()[0].parse().unwrap()).collect();
    let mut expected: Vec<f64> = (0..=100).step_by(7).map(f64::from).collect();
    expected.push(100.0);
    assert_eq!(steps, expected);
    assert_eq!(result.summary.rows_written, expected.len() as u64);
    let step_check = result.summary.expectations.last().unwrap();
    assert!(!step_check.passed);
    assert_eq!(step_check.measured, 100.0);
}

#[test]
fn a_plant_error_mid_run_keeps_what_was_recorded() {
    // kd = 0.1 N·m·s/rad at a 1 ms hold is unstable for the 2e-6 kg·m² distal links: the run
    // diverges within a few tens of steps and the plant stops it.
    let src = BASE
        .replace("kd_nms_per_rad = 0.02", "kd_nms_per_rad = 0.1")
        .replace("control_period_s = 0.0005", "control_period_s = 0.001");
    let src = replace_nth(&src, "duration_s = 0.05", "duration_s = 0.5", 0);
    let dir = temp_dir("plant-error");
    let path = write(&dir, "diverges.toml", &src);
    let scenario = Scenario::load(&path).unwrap();
    let options = RunOptions {
        out_dir: Some(dir.join("out")),
        record_every: 1,
    };
    let err = run_in_process(&scenario, &options, |_| {}).unwrap_err();
    let RunError::Stopped {
        step, failure, result, ..
    } = &err
    else {
        panic!("expected a stopped run, got {err}");
    };
    assert!(matches!(failure, StepFailure::Plant(_)), "{failure}");
    assert!(*step > 0 && *step < 500, "{step}");
    let s = &result.summary;
    assert!(!s.passed);
    assert_eq!(s.steps, *step);
    assert!(s.error.as_deref().is_some_and(|e| e.contains("plant")), "{:?}", s.error);
    assert!(s.expectations.iter().all(|e| !e.passed));
    // Everything recorded so far is on disk: rows 0..=step, and the summary with the error.
    let rows = csv::Reader::from_path(dir.join("out/trajectory.csv"))
        .unwrap()
        .records()
        .count();
    assert_eq!(rows as u64, step + 1);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/summary.json")).unwrap()).unwrap();
    assert_eq!(json["passed"], false);
    assert!(json["error"].as_str().unwrap().contains("plant"));

    // The command line reports it and exits with 1.
    let out = handsim()
        .args([
            "sim",
            path.to_str().unwrap(),
            "--out",
            dir.join("cli").to_str().unwrap(),
            "--quiet",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("the run stopped at step") && stderr.contains("plant"),
        "{stderr}"
    );
    assert!(dir.join("cli/summary.json").is_file());
}

#[test]
fn cli_sim_passes_with_default_outputs() {
    let dir = temp_dir("cli-default");
    let out = handsim()
        .current_dir(&dir)
        .args(["sim", scenarios_dir().join("demo-finger-swing.toml").to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("PASSED") && stdout.contains("energy balance"),
        "{stdout}"
    );
    assert!(dir.join("out/demo-finger-swing/trajectory.csv").is_file());
    assert!(dir.join("out/demo-finger-swing/summary.json").is_file());
    // Not a terminal: no progress bar on stderr.
    assert!(out.stderr.is_empty(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// A 3-D scenario through `handsim sim`: the trajectory read back by the csv crate, the
/// summary by serde_json; and `handsim run` refuses it with the reason (the bus does not
/// carry 3-D plants yet).
#[test]
fn cli_sim_runs_a_3d_scenario_and_planar_laws_are_refused_for_it() {
    let dir = temp_dir("cli-spatial");
    let scenario = scenarios_dir().join("paper002-two-3dof-fingers-rolling.toml");
    let out = handsim()
        .args(["sim", scenario.to_str().unwrap(), "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stdout));
    let mut csv = csv::Reader::from_path(dir.join("out/trajectory.csv")).unwrap();
    let header: Vec<String> = csv.headers().unwrap().iter().map(str::to_string).collect();
    for column in [
        "left.q3_rad",
        "object.qw",
        "right.psi_rad",
        "residual.no_spin_max_rad_per_s",
        "controller.alpha_error_2v_rad",
    ] {
        assert!(header.iter().any(|h| h == column), "{column} missing from {header:?}");
    }
    let rows: Vec<csv::StringRecord> = csv.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 2001);
    let qw = header.iter().position(|h| h == "object.qw").unwrap();
    let (qx, qy, qz) = (qw + 1, qw + 2, qw + 3);
    let last = rows.last().unwrap();
    let norm: f64 = [qw, qx, qy, qz]
        .iter()
        .map(|&i| last[i].parse::<f64>().unwrap().powi(2))
        .sum();
    assert!(
        (norm - 1.0).abs() < 1e-12,
        "the orientation stays a unit quaternion: {norm}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["passed"], true);
    assert_eq!(summary["steps"], 2000);
    let no_spin = summary["max_residuals"]["no_spin_max_rad_per_s"].as_f64().unwrap();
    assert!(no_spin < 1e-12, "{no_spin}");

    // `--law` names a law of the scenario's plant kind: a planar law does not drive a 3-D
    // plant, and that is said (with the 3-D laws) before anything starts.
    let out = handsim()
        .args([
            "controller",
            "--scenario",
            scenario.to_str().unwrap(),
            "--law",
            "joint_pd",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("joint_pd") && stderr.contains("zero") && stderr.contains("paper002"),
        "{stderr}"
    );
}

#[test]
fn cli_reports_an_invalid_scenario_with_its_line() {
    let dir = temp_dir("cli-invalid");
    let src = replace_nth(BASE, "mass_kg = 0.5", "mass_kg = -1.0", 1);
    let path = write(&dir, "bad.toml", &src);
    let out = handsim().args(["sim", path.to_str().unwrap()]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let line = common::line_of(&src, "mass_kg = -1.0", 0);
    assert!(
        stderr.contains(&format!("bad.toml:{line}: model.fingers[1].links[0].mass_kg = -1")),
        "{stderr}"
    );
}

#[test]
fn cli_list_shows_descriptions_and_errors() {
    let dir = temp_dir("cli-list");
    write(&dir, "good.toml", BASE);
    write(
        &dir,
        "broken.toml",
        &BASE.replace("law = \"joint_pd\"", "law = \"nope\""),
    );
    write(&dir, "notes.txt", "not a scenario");
    let out = handsim().args(["list", dir.to_str().unwrap()]).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    // One line per file, then a blank line and what each plant kind models.
    let lines: Vec<&str> = stdout.lines().take_while(|l| !l.is_empty()).collect();
    assert_eq!(lines.len(), 2, "{stdout}");
    assert!(
        stdout.contains("ideal soft-finger contacts") && stdout.contains("Coulomb stick–slip"),
        "{stdout}"
    );
    assert!(lines[0].starts_with("broken") && lines[0].contains("INVALID") && lines[0].contains("controller.law"));
    assert!(
        lines[1].starts_with("good") && lines[1].ends_with("test grasp"),
        "{stdout}"
    );
    assert_eq!(out.status.code(), Some(1));

    // The repository's scenarios all load.
    let out = handsim()
        .args(["list", scenarios_dir().to_str().unwrap()])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    assert!(
        stdout.contains("demo-finger-swing") && stdout.contains("demo-disc-grasp-hold"),
        "{stdout}"
    );
}

#[test]
fn cli_help_explains_every_option() {
    let out = handsim().arg("--help").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("sim") && text.contains("list") && text.contains("Exit status"),
        "{text}"
    );
    let out = handsim().args(["sim", "--help"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    for option in ["--out", "--record-every", "--quiet", "<SCENARIO>", "out/NAME"] {
        assert!(text.contains(option), "{option} missing from:\n{text}");
    }
}
