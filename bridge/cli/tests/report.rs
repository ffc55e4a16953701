//! `handsim report` end to end: a fixture directory of tiny scenarios (the 50 ms test grasp)
//! with claims, the report written and read back.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{temp_dir, BASE};

/// A claim that holds (its text with a `|` and a line break), one declared to deviate, and a
/// guard, on top of the grasp's three checks.
const CLAIMS: &str = r#"
[[expect]]
signal = "object.theta_rad"
max_abs = 0.1
claim = """the disc | stays
still"""
source = "Fig. 1, §4"

[[expect]]
signal = "left.in_contact"
max = 0.5
claim = "the left tip lets go"
source = "Fig. 2"
outcome = "deviates"
deviation = "the tiny grasp holds: the tip stays in contact"

[[expect]]
signal = "residual.position_max_m"
max_abs = 1e-9
guard = true
"#;

/// A claim that does not hold and is not declared to deviate.
const FAILING_CLAIM: &str = r#"
[[expect]]
signal = "left.in_contact"
max = 0.5
claim = "the left tip lets go"
source = "Fig. 3"
"#;

fn handsim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_handsim")).args(args).output().unwrap()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, text).unwrap();
    path
}

/// `handsim report DIR --out OUT [extra]` ⇒ its exit code, stderr and the report's text.
fn report(dir: &Path, out: &Path, extra: &[&str]) -> (Option<i32>, String, String) {
    let mut args = vec!["report", dir.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend(extra);
    let output = handsim(&args);
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    let text = std::fs::read_to_string(out).unwrap_or_else(|e| panic!("{}: {e}\n{stderr}", out.display()));
    (output.status.code(), stderr, text)
}

/// The data rows of the first table after `heading`, as trimmed cells (escaped pipes kept).
fn table_after(text: &str, heading: &str) -> Vec<Vec<String>> {
    let start = text
        .find(heading)
        .unwrap_or_else(|| panic!("no {heading:?} in\n{text}"));
    text[start..]
        .lines()
        .skip_while(|l| !l.starts_with("|---"))
        .skip(1)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            l.replace("\\|", "\u{0}")
                .trim_matches('|')
                .split('|')
                .map(|c| c.trim().replace('\u{0}', "\\|"))
                .collect()
        })
        .collect()
}

#[test]
fn report_runs_the_paper_scenarios_and_tables_their_claims() {
    let dir = temp_dir("report");
    let scenarios = dir.join("fixture");
    let tiny = write(&scenarios, "paper900-tiny.toml", &format!("{BASE}{CLAIMS}"));
    write(&scenarios, "paper901-checks.toml", BASE);
    // Neither a demo nor a paper file in a subfolder is run: their failing claims would fail
    // the report.
    write(&scenarios, "demo-fails.toml", &format!("{BASE}{FAILING_CLAIM}"));
    write(
        &scenarios,
        "experiments/paper900-variant.toml",
        &format!("{BASE}{FAILING_CLAIM}"),
    );

    let out = dir.join("REPORT.md");
    let (code, stderr, text) = report(&scenarios, &out, &["--jobs", "2"]);
    assert_eq!(code, Some(0), "{stderr}\n{text}");
    assert!(stderr.contains("running 2 paper scenarios"), "{stderr}");
    for n in ["[1/2] ", "[2/2] "] {
        assert!(stderr.contains(n), "{stderr}");
    }
    assert!(stderr.contains("paper900-tiny: PASSED"), "{stderr}");
    assert!(!text.contains("demo-fails") && !text.contains("variant"), "{text}");
    assert!(
        text.contains("Written by `handsim report fixture --out REPORT.md`"),
        "{text}"
    );

    assert_eq!(
        table_after(&text, "| paper |"),
        [
            ["Paper 900", "1", "2", "1", "1", "0", "1", "3"],
            ["Paper 901", "1", "0", "0", "0", "0", "0", "3"],
            ["all", "2", "2", "1", "1", "0", "1", "6"],
        ]
    );
    assert!(
        text.contains("## Paper 900\n\n2 claims: 1 REPRODUCED, 1 DEVIATES.\n"),
        "{text}"
    );
    assert!(
        text.contains("## Paper 901\n\nNo claim of this paper is encoded in its scenarios.\n"),
        "{text}"
    );
    let rows = table_after(&text, "## Paper 900");
    assert_eq!(rows.len(), 2, "{text}");
    assert_eq!(
        rows[0][..5],
        [
            "Fig. 1, §4",
            "“the disc \\| stays still”",
            "paper900-tiny (expect[3])",
            "REPRODUCED",
            "object.theta_rad: max_abs 0.1 over [0, 0.05] s",
        ]
    );
    assert_eq!(rows[0][6], "");
    assert_eq!(
        rows[1][..4],
        [
            "Fig. 2",
            "“the left tip lets go”",
            "paper900-tiny (expect[4])",
            "DEVIATES"
        ]
    );
    assert_eq!(rows[1][6], "the tiny grasp holds: the tip stays in contact");

    // The measured cells are the summary's messages of the same run (`handsim sim`).
    let sim_out = dir.join("sim");
    let sim = handsim(&["sim", tiny.to_str().unwrap(), "--out", sim_out.to_str().unwrap(), "-q"]);
    assert_eq!(sim.status.code(), Some(0), "{}", String::from_utf8_lossy(&sim.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sim_out.join("summary.json")).unwrap()).unwrap();
    let message = |i: usize| {
        let m = summary["expectations"][i]["message"].as_str().unwrap();
        assert!(m.contains("over [0, 0.05] s"), "{m}");
        m.replace('|', "\\|")
    };
    assert_eq!((rows[0][5].clone(), rows[1][5].clone()), (message(3), message(4)));

    // Byte for byte the same on one thread, written elsewhere under the same name.
    std::fs::create_dir_all(dir.join("elsewhere")).unwrap();
    let (code, _, again) = report(&scenarios, &dir.join("elsewhere").join("REPORT.md"), &["-j", "1"]);
    assert_eq!(code, Some(0));
    assert_eq!(again, text);
}

#[test]
fn a_claim_not_as_declared_fails_the_report_and_a_broken_scenario_is_named() {
    let dir = temp_dir("report-fails");
    let scenarios = dir.join("scenarios");
    write(&scenarios, "paper900-fails.toml", &format!("{BASE}{FAILING_CLAIM}"));
    let out = dir.join("REPRODUCTION.md");
    let (code, stderr, text) = report(&scenarios, &out, &[]);
    assert_eq!(code, Some(2), "{stderr}\n{text}");
    assert!(stderr.contains("paper900-fails: FAILED"), "{stderr}");
    assert_eq!(table_after(&text, "## Paper 900")[0][3], "FAIL", "{text}");
    assert!(
        text.contains("1 claim: 0 REPRODUCED, 0 DEVIATES, 1 FAIL (not as declared)."),
        "{text}"
    );

    write(
        &scenarios,
        "paper901-broken.toml",
        &BASE.replace("duration_s = 0.05", "duration_s = -1.0"),
    );
    let (code, stderr, text) = report(&scenarios, &out, &[]);
    assert_eq!(code, Some(1), "{stderr}\n{text}");
    assert!(stderr.contains("paper901-broken.toml: INVALID"), "{stderr}");
    assert!(text.contains("**paper901-broken** did not run to its end: "), "{text}");
    assert!(text.contains("duration_s"), "{text}");

    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let output = handsim(&["report", empty.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&output.stderr).contains("no paper scenarios (paper*.toml)"),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}
