//! Multi-host: plant, controller, a recorder (`handsim record`) and the router on four
//! "hosts" — Linux network namespaces joined by veth pairs — with plant, controller and
//! recorder in Zenoh client mode connected to a `handsim router` (the plant also records
//! run.mcap in its own process). The run gives the trajectory of `handsim sim`, bit for bit;
//! the remote recorder's run.mcap holds every message the plant's own log holds and passes
//! `replay --verify`, and its .rrd verifies.
//!
//! ```text
//!  ns P (plant)     10.<n>.1.2 ──veth── 10.<n>.1.1  ns R (handsim router, tcp/0.0.0.0:7447)
//!  ns C (ctrl)      10.<n>.2.2 ──veth── 10.<n>.2.1  ns R
//!  ns V (recorder)  10.<n>.3.2 ──veth── 10.<n>.3.1  ns R
//! ```
//!
//! Needs `ip` (iproute2) and the right to create namespaces (root); where either is missing the
//! test says so and passes without running (a machine that cannot have namespaces cannot run
//! this deployment either).

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::Guard;
use handsim_log::mcap_log;
use handsim_schemas::keys;

const HANDSIM: &str = env!("CARGO_BIN_EXE_handsim");

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip").args(args).output().map_err(|e| format!("ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

/// Four namespaces, deleted (with their veth pairs) when dropped.
struct Hosts {
    router: String,
    plant: String,
    controller: String,
    recorder: String,
}

impl Hosts {
    fn create(tag: &str, net: u8) -> Result<Hosts, String> {
        let hosts = Hosts {
            router: format!("{tag}r"),
            plant: format!("{tag}p"),
            controller: format!("{tag}c"),
            recorder: format!("{tag}v"),
        };
        for ns in [&hosts.router, &hosts.plant, &hosts.controller, &hosts.recorder] {
            ip(&["netns", "add", ns])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        for (i, ns) in [(1, &hosts.plant), (2, &hosts.controller), (3, &hosts.recorder)] {
            let (a, b) = (format!("{tag}a{i}"), format!("{tag}b{i}"));
            ip(&[
                "link",
                "add",
                &a,
                "netns",
                &hosts.router,
                "type",
                "veth",
                "peer",
                "name",
                &b,
                "netns",
                ns,
            ])?;
            ip(&[
                "-n",
                &hosts.router,
                "addr",
                "add",
                &format!("10.{net}.{i}.1/24"),
                "dev",
                &a,
            ])?;
            ip(&["-n", ns, "addr", "add", &format!("10.{net}.{i}.2/24"), "dev", &b])?;
            ip(&["-n", &hosts.router, "link", "set", &a, "up"])?;
            ip(&["-n", ns, "link", "set", &b, "up"])?;
        }
        Ok(hosts)
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for ns in [&self.router, &self.plant, &self.controller, &self.recorder] {
            let _ = ip(&["netns", "del", ns]);
        }
    }
}

fn in_ns(ns: &str) -> Command {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", ns, HANDSIM]);
    c
}

/// A client-mode Zenoh config connecting to the router at `router_ip`.
fn client_config(dir: &Path, name: &str, router_ip: &str) -> PathBuf {
    let path = dir.join(format!("{name}.json5"));
    std::fs::write(
        &path,
        format!(
            r#"{{
  mode: "client",
  connect: {{ endpoints: ["tcp/{router_ip}:7447"], timeout_ms: 10000, exit_on_failure: true,
             retry: {{ period_init_ms: 50, period_max_ms: 500, period_increase_factor: 2 }} }},
  scouting: {{ multicast: {{ enabled: false }} }},
}}"#
        ),
    )
    .unwrap();
    path
}

#[test]
fn plant_controller_recorder_and_router_on_four_hosts_give_the_trajectory_of_sim() {
    let tag = format!("hs{}", std::process::id() % 100_000);
    let net = 200 + (std::process::id() % 50) as u8;
    let hosts = match Hosts::create(&tag, net) {
        Ok(h) => h,
        // Under CI (which runs as root on a machine that has them) a missing namespace is a
        // failure, not a pass.
        Err(e) if std::env::var_os("CI").is_some() => panic!("CI: cannot create network namespaces ({e})"),
        Err(e) => {
            eprintln!("SKIPPED: cannot create network namespaces here ({e})");
            return;
        }
    };
    let dir = std::env::temp_dir().join(format!("handsim-multihost-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/demo-disc-grasp-hold.toml");
    let scenario = dir.join("multihost.toml");
    // 4 s (8 000 steps).
    let text = std::fs::read_to_string(&source).unwrap();
    assert!(text.contains("duration_s = 1.0"));
    std::fs::write(&scenario, text.replace("duration_s = 1.0", "duration_s = 4.0")).unwrap();

    let _router = Guard(
        in_ns(&hosts.router)
            .args(["router", "--listen", "tcp/0.0.0.0:7447"])
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let plant_config = client_config(&dir, "plant", &format!("10.{net}.1.1"));
    let controller_config = client_config(&dir, "controller", &format!("10.{net}.2.1"));
    let out = dir.join("out");
    let mut plant = Guard(
        in_ns(&hosts.plant)
            .arg("plant")
            .arg(&scenario)
            .args(["--session", "multihost", "--quiet", "--zenoh-config"])
            .arg(&plant_config)
            .arg("--out")
            .arg(&out)
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    // The recorder attaches to the plant from its own host before the controller starts, so
    // that its log holds the whole run.
    let recorder_config = client_config(&dir, "recorder", &format!("10.{net}.3.1"));
    let remote = dir.join("remote");
    let mut recorder = Guard(
        in_ns(&hosts.recorder)
            .args(["record", "--session", "multihost", "--scenario"])
            .arg(&scenario)
            .arg("--out")
            .arg(&remote)
            .args(["--idle-timeout-s", "20", "--zenoh-config"])
            .arg(&recorder_config)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let recorder_stderr = BufReader::new(recorder.0.stderr.take().unwrap());
    let mut lines = recorder_stderr.lines();
    let started = lines.next().and_then(Result::ok).unwrap_or_default();
    assert!(
        started.starts_with("handsim record: recording session multihost"),
        "{started}"
    );
    let _controller = Guard(
        in_ns(&hosts.controller)
            .args(["controller", "--scenario"])
            .arg(&scenario)
            .args(["--session", "multihost", "--zenoh-config"])
            .arg(&controller_config)
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let give_up = Instant::now() + Duration::from_secs(120);
    let status = loop {
        if let Some(status) = plant.0.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < give_up, "the multi-host run took more than 120 s");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(matches!(status.code(), Some(0 | 2)), "plant: {status:?}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["error"].is_null(), "{summary}");
    assert_eq!(summary["lockstep"]["deadline_misses"], 0, "{summary}");

    let sim = dir.join("sim");
    let status = Command::new(HANDSIM)
        .arg("sim")
        .arg(&scenario)
        .arg("--out")
        .arg(&sim)
        .arg("--quiet")
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(matches!(status.code(), Some(0 | 2)), "sim: {status:?}");
    let (a, b) = (
        std::fs::read(out.join("trajectory.csv")).unwrap(),
        std::fs::read(sim.join("trajectory.csv")).unwrap(),
    );
    assert!(!a.is_empty() && a == b, "the multi-host trajectory differs from sim's");
    println!(
        "multi-host run: {} steps at {} steps/s",
        summary["steps"], summary["lockstep"]["steps_per_s"]
    );
    let give_up = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(status) = recorder.0.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < give_up, "the remote recorder did not finish");
        std::thread::sleep(Duration::from_millis(20));
    };
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    assert!(status.success(), "handsim record: {status:?} {rest:?}");
    // Through the router the remote recorder saw every message of the lockstep, the
    // controller's commands included: as many as the plant's own log, and a log that
    // `replay --verify` re-simulates.
    let count = |path: &Path| {
        let log = mcap_log::read(path).unwrap();
        assert!(log.truncated.is_none(), "{}: {:?}", path.display(), log.truncated);
        [keys::STATE, keys::COMMAND, keys::GROUND_TRUTH].map(|suffix| {
            let topic = log.topic(suffix);
            log.messages.iter().filter(|m| m.topic == topic).count()
        })
    };
    let steps = summary["steps"].as_u64().unwrap() as usize;
    assert_eq!(count(&remote.join("run.mcap")), [steps + 1; 3]);
    assert_eq!(count(&remote.join("run.mcap")), count(&out.join("run.mcap")));
    let verify = Command::new(HANDSIM)
        .args(["replay", "--verify"])
        .arg(remote.join("run.mcap"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&verify.stdout);
    assert!(
        verify.status.success() && text.contains("verified bit for bit"),
        "{text}"
    );
    let rrd = remote.join("run.rrd");
    let verify = Command::new("rerun").args(["rrd", "verify"]).arg(&rrd).output();
    match verify {
        Ok(out) => {
            let text = format!(
                "{}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            assert!(text.contains("1 file verified"), "{text}");
        }
        // Without the rerun CLI (`.ci/run` installs it), at least the file must be there.
        Err(_) => assert!(std::fs::metadata(&rrd).map(|m| m.len()).unwrap_or(0) > 1000),
    }
    let _ = std::fs::remove_dir_all(&dir);
}
