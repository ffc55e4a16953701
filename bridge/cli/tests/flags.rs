//! Every command-line option that takes a number, given `inf`, `nan`, `-1`, `0` and `1e300`:
//! each value has its expected outcome — refused with an error naming the option, or
//! accepted with its documented meaning — and none makes `handsim` panic.
//!
//! An accepted value is shown accepted by the command going on to its next check: every
//! case names a file that does not exist (a scenario, a log, or `view`'s Zenoh config), so an
//! accepted option ends in the error that names that file (the options are converted
//! before the file is read).

use std::process::Command;

const VALUES: [&str; 5] = ["inf", "nan", "-1", "0", "1e300"];

/// What `handsim` must do with one value of one option.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Outcome {
    /// A usage error (status 1) naming the option.
    Refused,
    /// Parsed: the command goes on and stops at the missing scenario.
    Accepted,
}
use Outcome::{Accepted, Refused};

/// `(the command line before the option, the option, the outcome of each of VALUES)`.
fn cases() -> Vec<(Vec<&'static str>, &'static str, [Outcome; 5])> {
    let seconds = [Refused, Refused, Refused, Accepted, Refused]; // 0 = do not wait
    let positive_integer = [Refused; 5];
    let rate = [Refused, Refused, Refused, Refused, Accepted]; // any finite rate > 0
    let milliseconds = [Refused, Refused, Refused, Accepted, Refused]; // 0 = no delay
    vec![
        (vec!["sim", "missing.toml"], "--record-every", positive_integer),
        (vec!["plant", "missing.toml"], "--start-timeout-s", seconds),
        (vec!["plant", "missing.toml"], "--pause-timeout-s", seconds),
        (vec!["plant", "missing.toml"], "--deadline-ms", positive_integer),
        (vec!["plant", "missing.toml"], "--view-rate-hz", rate),
        (vec!["plant", "missing.toml"], "--record-every", positive_integer),
        (vec!["plant", "missing.toml"], "--port", positive_integer),
        (vec!["plant", "missing.toml"], "--real-time-factor", rate),
        (vec!["run", "missing.toml"], "--deadline-ms", positive_integer),
        (vec!["run", "missing.toml"], "--pause-timeout-s", seconds),
        (vec!["run", "missing.toml"], "--view-rate-hz", rate),
        (vec!["run", "missing.toml"], "--real-time-factor", rate),
        (
            vec!["controller", "--scenario", "missing.toml"],
            "--delay-ms",
            milliseconds,
        ),
        (
            vec!["controller", "--scenario", "missing.toml"],
            "--port",
            positive_integer,
        ),
        (
            vec!["record", "--scenario", "missing.toml", "--out", "unused"],
            "--idle-timeout-s",
            seconds,
        ),
        (
            vec!["record", "--scenario", "missing.toml", "--out", "unused"],
            "--view-rate-hz",
            rate,
        ),
        // `view` reads no scenario: a missing Zenoh config stops it before any viewer starts.
        (
            vec!["view", "--zenoh-config", "missing.toml"],
            "--idle-timeout-s",
            seconds,
        ),
        (vec!["view", "--zenoh-config", "missing.toml"], "--view-rate-hz", rate),
        (
            vec!["swap", "--to", "pd", "--zenoh-config", "missing.toml"],
            "--answer-timeout-s",
            seconds,
        ),
        (vec!["replay", "missing.mcap", "--verify"], "--view-rate-hz", rate),
        (vec!["bench", "lockstep"], "--steps", positive_integer),
        (vec!["bench", "lockstep"], "--pings", positive_integer),
        (vec!["bench", "soak"], "--steps", positive_integer),
        (vec!["bench", "soak"], "--sample-s", [Refused; 5]),
        (vec!["bench", "soak"], "--record-every", positive_integer),
        (
            vec!["conformance", "--scenario", "missing.toml"],
            "--steps",
            [Refused; 5],
        ), // ≥ 10
        (
            vec!["conformance", "--scenario", "missing.toml"],
            "--deadline-ms",
            positive_integer,
        ),
        (
            vec!["conformance", "--scenario", "missing.toml"],
            "--start-timeout-s",
            seconds,
        ),
    ]
}

/// What comes after the option: `conformance` takes the controller under test last.
fn trailing(command: &[&str]) -> &'static [&'static str] {
    match command.first() {
        Some(&"conformance") => &["--", "true"],
        _ => &[],
    }
}

#[test]
fn every_numeric_option_refuses_or_accepts_each_extreme_value_as_documented_and_never_panics() {
    let mut wrong = Vec::new();
    for (command, option, outcomes) in cases() {
        for (value, expected) in VALUES.iter().zip(outcomes) {
            let mut args: Vec<&str> = command.clone();
            args.extend([option, value]);
            args.extend(trailing(&command));
            let out = Command::new(env!("CARGO_BIN_EXE_handsim"))
                .args(&args)
                .current_dir(std::env::temp_dir())
                .output()
                .expect("run handsim");
            let stderr = String::from_utf8_lossy(&out.stderr);
            let refused = stderr.contains(&format!("invalid value '{value}' for '{option}"));
            let got = if stderr.contains("panicked") {
                Err("a panic")
            } else if out.status.code() == Some(1) && refused {
                Ok(Refused)
            } else if out.status.code() == Some(1) && !stderr.contains("Usage:") && stderr.contains("missing.") {
                Ok(Accepted)
            } else {
                Err("neither a usage error naming the option nor the missing scenario")
            };
            if got != Ok(expected) {
                wrong.push(format!(
                    "handsim {}: expected {expected:?}, got {got:?} (status {:?}):\n{stderr}",
                    args.join(" "),
                    out.status.code()
                ));
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}
