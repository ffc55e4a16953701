//! `handsim conformance` against the controller of every client — the Rust `handsim controller`,
//! the C library's joint PD, the Python client's and the Octave client's paper 000 orientation
//! law — each of which must pass every rule its law can be judged on, and against deliberately
//! broken controllers (`tests/support/broken_controller.py`), each of which must fail the rule of
//! its bug, by name, with a non-zero exit.
//!
//! The C, Octave and Python controllers need a compiler, Octave and a Python 3 with the client's
//! dependencies: without them those tests say so and pass, except under `CI=true`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::clients::{self, JOINT_PD_GAINS};
use common::{scenarios_dir, temp_dir};

const HANDSIM: &str = env!("CARGO_BIN_EXE_handsim");

/// Every rule, in the order the report prints them (PROTOCOL.md's, as the check names them).
const RULES: [&str; 19] = [
    "joins",
    "token-before-command",
    "encoding",
    "answers-each-state",
    "torque-length",
    "finite-torques",
    "final-state",
    "exit-on-finish",
    "sensors-none",
    "sensors-position",
    "sensors-angle",
    "sensors-position-angle",
    "standby",
    "takeover",
    "reset-on-takeover",
    "law-reference",
    "restart",
    "duplicate-id",
    "plant-gone",
];

/// Paper 000's orientation law reads the object position: without it the law cannot run.
const NEEDS_POSITION: [&str; 2] = ["sensors-none", "sensors-angle"];

/// What `handsim conformance` printed and how it ended.
#[derive(Debug)]
struct Report {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Report {
    /// The line of `rule` ⇒ (its outcome, the line).
    fn rule(&self, rule: &str) -> (&str, &str) {
        let line = self
            .stdout
            .lines()
            .find(|l| l.split_whitespace().nth(1) == Some(rule))
            .unwrap_or_else(|| panic!("no line for rule {rule}:\n{self}"));
        (line.split_whitespace().next().unwrap(), line)
    }

    /// Every rule has its line, in order; those of `skipped` are SKIP, every other one PASS;
    /// the exit status is 0.
    fn assert_passes(&self, skipped: &[&str]) {
        let rules: Vec<&str> = self
            .stdout
            .lines()
            .filter_map(|l| l.split_whitespace().nth(1))
            .filter(|r| RULES.contains(r))
            .collect();
        assert_eq!(rules, RULES, "{self}");
        for rule in RULES {
            let expected = if skipped.contains(&rule) { "SKIP" } else { "PASS" };
            let (outcome, line) = self.rule(rule);
            assert_eq!(outcome, expected, "{line}\n{self}");
        }
        assert_eq!(self.code, Some(0), "{self}");
    }

    /// `rule` fails saying `saw`, and the exit status says a rule failed (2).
    fn assert_fails(&self, rule: &str, saw: &str) {
        let (outcome, line) = self.rule(rule);
        assert_eq!(outcome, "FAIL", "{self}");
        assert!(line.contains(saw), "{line}\n{self}");
        assert_eq!(self.code, Some(2), "{self}");
    }
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "exit {:?}\nstdout:\n{}\nstderr:\n{}",
            self.code, self.stdout, self.stderr
        )
    }
}

/// `handsim conformance OPTIONS -- COMMAND` (its runs kept in `dir/runs`), with `PYTHONPATH`
/// naming this checkout's Python client.
fn conformance(dir: &Path, options: &[&str], command: &[String]) -> Report {
    let output = Command::new(HANDSIM)
        .arg("conformance")
        .args(options)
        .arg("--keep")
        .arg(dir.join("runs"))
        .arg("--")
        .args(command)
        .env("PYTHONPATH", clients::python_path())
        .output()
        .unwrap();
    Report {
        code: output.status.code(),
        stdout: String::from_utf8_lossy(&output.stdout).into(),
        stderr: String::from_utf8_lossy(&output.stderr).into(),
    }
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

fn paper000() -> PathBuf {
    scenarios_dir().join("paper000-fig08-09-orientation.toml")
}

#[test]
fn the_rust_controller_passes_every_rule() {
    let dir = temp_dir("conformance-rust");
    let command = strings(&[
        HANDSIM,
        "controller",
        "--scenario",
        "{scenario}",
        "--port",
        "{port}",
        "--session",
        "{session}",
        "--credentials",
        "{credentials}",
    ]);
    conformance(&dir, &["--law-reference"], &command).assert_passes(&[]);
}

#[test]
fn the_c_joint_pd_passes_every_rule() {
    let dir = temp_dir("conformance-c");
    let Some(exe) = clients::joint_pd(&dir) else {
        return;
    };
    let mut command = vec![exe.display().to_string()];
    command.extend(strings(&["{endpoint}", "{session}", "controller", "{credentials}"]));
    command.extend(strings(&JOINT_PD_GAINS));
    conformance(&dir, &["--law-reference"], &command).assert_passes(&[]);
}

#[test]
fn the_python_paper000_orientation_law_passes_every_rule_its_law_runs_under() {
    let dir = temp_dir("conformance-python");
    let Some(python) = clients::python() else {
        return;
    };
    let example = clients::clients_python().join("examples/paper000_orientation.py");
    let command = vec![
        python.to_string(),
        example.display().to_string(),
        "{scenario}".into(),
        "--endpoint".into(),
        "{endpoint}".into(),
        "--session".into(),
        "{session}".into(),
        "--credentials".into(),
        "{credentials}".into(),
    ];
    let scenario = paper000().display().to_string();
    conformance(&dir, &["--scenario", &scenario, "--law-reference"], &command).assert_passes(&NEEDS_POSITION);
}

#[test]
fn the_octave_paper000_orientation_law_passes_every_rule_its_law_runs_under() {
    let dir = temp_dir("conformance-octave");
    let mex = dir.join("mex");
    let Some(()) = clients::octave_mex(&mex) else {
        return;
    };
    let command = clients::octave_paper000(&mex, "{endpoint}", "{session}", "controller", "{credentials}");
    let scenario = paper000().display().to_string();
    conformance(&dir, &["--scenario", &scenario, "--law-reference"], &command).assert_passes(&NEEDS_POSITION);
}

/// `handsim conformance` of `broken_controller.py --bug BUG`, with short runs and timeouts.
fn broken(bug: &str) -> Option<Report> {
    let python = clients::python()?;
    let dir = temp_dir(&format!("conformance-broken-{bug}"));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/broken_controller.py");
    let command = vec![
        python.to_string(),
        script.display().to_string(),
        "--bug".into(),
        bug.into(),
        "{endpoint}".into(),
        "{session}".into(),
        "{credentials}".into(),
    ];
    let options = ["--steps", "20", "--deadline-ms", "1000", "--start-timeout-s", "20"];
    Some(conformance(&dir, &options, &command))
}

/// The runs after the first are made only when it completes.
fn assert_later_runs_skipped(report: &Report) {
    for rule in ["takeover", "restart", "duplicate-id", "plant-gone"] {
        let (outcome, line) = report.rule(rule);
        assert_eq!(outcome, "SKIP", "{line}\n{report}");
    }
}

#[test]
fn a_controller_answering_the_wrong_k_fails_answers_each_state() {
    let Some(report) = broken("wrong-k") else {
        return;
    };
    report.assert_fails(
        "answers-each-state",
        r#"rejected {"kind":"wrong_step","expected":0,"got":1}"#,
    );
    // Its commands are otherwise well formed.
    for rule in [
        "joins",
        "token-before-command",
        "encoding",
        "torque-length",
        "finite-torques",
    ] {
        assert_eq!(report.rule(rule).0, "PASS", "{report}");
    }
    assert_later_runs_skipped(&report);
}

#[test]
fn a_controller_sending_too_few_torques_fails_torque_length() {
    let Some(report) = broken("wrong-length") else {
        return;
    };
    // The demo grasp's hand: two fingers of four joints.
    report.assert_fails(
        "torque-length",
        r#"rejected {"kind":"wrong_length","expected":8,"got":7}"#,
    );
    assert_eq!(report.rule("token-before-command").0, "PASS", "{report}");
    assert_later_runs_skipped(&report);
}

#[test]
fn a_controller_whose_token_names_another_process_fails_token_before_command() {
    let Some(report) = broken("no-token") else {
        return;
    };
    report.assert_fails("token-before-command", r#"rejected {"kind":"no_token"}"#);
    assert_later_runs_skipped(&report);
}

#[test]
fn a_joint_pd_that_keeps_its_first_target_fails_reset_on_takeover() {
    // `target = "initial"`: the scenario's initial posture at every takeover, where the scenario's
    // joint PD (`at_takeover`, the default) holds the posture at takeover, i.e. is reset.
    let dir = temp_dir("conformance-no-reset");
    let gains = dir.join("gains.toml");
    std::fs::write(
        &gains,
        "kp_nm_per_rad = 5.0\nkd_nms_per_rad = 0.02\ntarget = \"initial\"\n",
    )
    .unwrap();
    let mut command = strings(&[
        HANDSIM,
        "controller",
        "--scenario",
        "{scenario}",
        "--law",
        "joint_pd",
        "--gains",
    ]);
    command.push(gains.display().to_string());
    command.extend(strings(&[
        "--port",
        "{port}",
        "--session",
        "{session}",
        "--credentials",
        "{credentials}",
    ]));
    let report = conformance(&dir, &["--law-reference"], &command);
    // The swap back to it (at 2N/3 of 200 states) is where its target differs.
    report.assert_fails("reset-on-takeover", "differs from the in-process run's from step 133");
    // Before any takeover but the first, it is the scenario's law.
    assert_eq!(report.rule("law-reference").0, "PASS", "{report}");
}
