//! `handsim replay --verify` through the binary: its exit statuses on a recorded run, on the
//! same log cut short, and with a byte of a chunk flipped (the tampering itself is tested in
//! `bridge/log/tests/verify.rs`).

use std::path::{Path, PathBuf};
use std::process::{Command as Process, Output, Stdio};

const HANDSIM: &str = env!("CARGO_BIN_EXE_handsim");
/// 500 steps.
const SCENARIO: &str = "demo-pinch-hold-or-drop-drop";

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("handsim-verify-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `handsim replay --verify LOG` ⇒ its exit code and stdout + stderr.
fn verify(log: &Path) -> (Option<i32>, String) {
    let out: Output = Process::new(HANDSIM)
        .args(["replay", "--verify"])
        .arg(log)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code(), text)
}

#[test]
fn replay_verify_exits_0_on_a_complete_log_3_on_a_cut_one_and_4_on_a_corrupt_one() {
    let dir = temp_dir("statuses");
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{SCENARIO}.toml"));
    let status = Process::new(HANDSIM)
        .arg("run")
        .arg(&scenario)
        .arg("--out")
        .arg(dir.join("run"))
        .arg("--quiet")
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "handsim run: {status}");
    let log = dir.join("run/run.mcap");
    let (code, text) = verify(&log);
    assert_eq!(code, Some(0), "{text}");
    assert!(
        text.contains("verified bit for bit: 501 states, 501 ground truths, 500 steps re-simulated"),
        "{text}"
    );

    // A killed recorder: the file cut in its middle.
    let bytes = std::fs::read(&log).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let (code, text) = verify(&cut);
    assert_eq!(code, Some(3), "{text}");
    assert!(text.contains("; the log ends early ("), "{text}");

    // One bit flipped in the middle of the file: inside a chunk of messages.
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 2] ^= 0x10;
    let corrupt = dir.join("corrupt.mcap");
    std::fs::write(&corrupt, &flipped).unwrap();
    let (code, text) = verify(&corrupt);
    assert_eq!(code, Some(4), "{text}");
    assert!(
        text.contains("partial: ") && text.contains(" unreadable (the record at byte "),
        "{text}"
    );
}
