//! A small valid scenario (paper 000's two-finger soft grasp of a disc, 50 ms) and helpers
//! to break it one key at a time.
#![allow(dead_code)]

use std::path::PathBuf;

use handsim_bus::zenoh;

pub mod clients;

pub const BASE: &str = r#"description = "test grasp"

[model]
gravity_m_per_s2 = 0.0

[[model.fingers]]
name = "left"
base_m = [0.0, 0.0]
mirrored = true
tip_radius_m = 0.02

[[model.fingers.links]]
length_m = 0.1
com_m = 0.045
mass_kg = 0.5
inertia_kgm2 = 6.5e-4

[[model.fingers.links]]
length_m = 0.08
com_m = 0.035
mass_kg = 0.3
inertia_kgm2 = 2.5e-4

[[model.fingers.links]]
length_m = 0.06
com_m = 0.025
mass_kg = 0.15
inertia_kgm2 = 5e-5

[[model.fingers.links]]
length_m = 0.03
com_m = 0.01
mass_kg = 0.1
inertia_kgm2 = 2e-6

[[model.fingers]]
name = "right"
base_m = [0.1523, 0.0]
tip_radius_m = 0.02

[[model.fingers.links]]
length_m = 0.1
com_m = 0.045
mass_kg = 0.5
inertia_kgm2 = 6.5e-4

[[model.fingers.links]]
length_m = 0.08
com_m = 0.035
mass_kg = 0.3
inertia_kgm2 = 2.5e-4

[[model.fingers.links]]
length_m = 0.06
com_m = 0.025
mass_kg = 0.15
inertia_kgm2 = 5e-5

[[model.fingers.links]]
length_m = 0.03
com_m = 0.01
mass_kg = 0.1
inertia_kgm2 = 2e-6

[model.object]
kind = "disc"
mass_kg = 0.1
inertia_kgm2 = 2e-3
radius_m = 0.05

[[model.contacts]]
finger = "left"
model = "soft"
stiffness_n_per_m2 = 10000.0

[[model.contacts]]
finger = "right"
model = "soft"
stiffness_n_per_m2 = 10000.0

[initial]
q_rad = [
    [0.75, 1.0, 0.65, 0.2],
    [0.85, 0.8, 0.8, 0.2],
]
object_position_m = [0.075, 0.21]

[controller]
law = "joint_pd"
kp_nm_per_rad = 5.0
kd_nms_per_rad = 0.02

[timing]
control_period_s = 0.0005
duration_s = 0.05
integrator = "rk4"
substeps = 4

[[expect]]
signal = "residual.no_slip_max_m_per_s"
max_abs = 1e-10

[[expect]]
signal = "object.theta_rad"
max_abs = 0.1

[[expect]]
signal = "left.in_contact"
min = 1.0
"#;

/// `src` with the `n`-th (0-based) occurrence of `old` replaced by `new`.
pub fn replace_nth(src: &str, old: &str, new: &str, n: usize) -> String {
    let (start, _) = src
        .match_indices(old)
        .nth(n)
        .unwrap_or_else(|| panic!("{old:?} occurs fewer than {} times", n + 1));
    format!("{}{new}{}", &src[..start], &src[start + old.len()..])
}

/// 1-based line of the `n`-th (0-based) occurrence of `needle`.
pub fn line_of(src: &str, needle: &str, n: usize) -> usize {
    let (start, _) = src
        .match_indices(needle)
        .nth(n)
        .unwrap_or_else(|| panic!("{needle:?} occurs fewer than {} times", n + 1));
    src[..start].matches('\n').count() + 1
}

/// A fresh directory under cargo's per-test-target temporary directory.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("bridge-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The repository's `scenarios/` directory.
pub fn scenarios_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

/// A free loopback TCP port (bound then released: nothing else on this machine takes it
/// before the test's server does, in practice).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A child process killed (SIGKILL) and reaped when dropped, also when a test fails.
pub struct Guard(pub std::process::Child);

impl Drop for Guard {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

impl Guard {
    /// Waits for the child to exit; panics after `timeout`.
    pub fn wait(&mut self, timeout: std::time::Duration) -> std::process::ExitStatus {
        let give_up = std::time::Instant::now() + timeout;
        loop {
            if let Some(status) = self.0.try_wait().expect("wait for a child") {
                return status;
            }
            assert!(
                std::time::Instant::now() < give_up,
                "a child took more than {timeout:?}"
            );
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }

    /// Sends signal `name` (e.g. `STOP`, `CONT`) to the child.
    pub fn signal(&self, name: &str) {
        let status = std::process::Command::new("kill")
            .arg(format!("-{name}"))
            .arg(self.0.id().to_string())
            .status()
            .expect("run kill");
        assert!(status.success(), "kill -{name}");
    }
}

/// A publisher on `key` that blocks rather than drops under congestion, returned once a
/// subscriber matches it (so that what the test sends is received; panics after 20 s).
pub fn matched_publisher(session: &zenoh::Session, key: String) -> zenoh::pubsub::Publisher<'static> {
    use zenoh::Wait;
    let publisher = session
        .declare_publisher(key)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .unwrap();
    let give_up = std::time::Instant::now() + std::time::Duration::from_secs(20);
    while !publisher.matching_status().wait().unwrap().matching() {
        assert!(
            std::time::Instant::now() < give_up,
            "no subscriber matched {}",
            publisher.key_expr()
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    publisher
}

/// `trajectory.csv` of `handsim sim SCENARIO` (written under `out`).
pub fn sim_trajectory(scenario: &std::path::Path, out: &std::path::Path) -> Vec<u8> {
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_handsim"))
        .arg("sim")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .stdout(std::process::Stdio::null())
        .status()
        .expect("run handsim sim");
    // 2: an expectation failed, which changes nothing to the trajectory.
    assert!(matches!(status.code(), Some(0 | 2)), "handsim sim: {status:?}");
    std::fs::read(out.join("trajectory.csv")).unwrap()
}

/// `scenarios/demo-disc-grasp-hold.toml` lengthened to `duration_s` (0.5 ms a step), written
/// into `dir`.
pub fn demo_grasp(dir: &std::path::Path, duration_s: f64) -> PathBuf {
    let text = std::fs::read_to_string(scenarios_dir().join("demo-disc-grasp-hold.toml")).unwrap();
    assert!(text.contains("duration_s = 1.0"));
    let path = dir.join("demo-grasp.toml");
    std::fs::write(
        &path,
        text.replace("duration_s = 1.0", &format!("duration_s = {duration_s:?}")),
    )
    .unwrap();
    path
}

/// The living children of process `parent`, each with its command line (split at its NULs),
/// from `/proc`.
pub fn children(parent: u32) -> Vec<(u32, Vec<String>)> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // pid (comm) state ppid …: comm may hold spaces, so split after its ')'.
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().nth(1));
        if ppid == Some(&parent.to_string()) {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let args = String::from_utf8_lossy(&cmdline)
                .split('\0')
                .map(String::from)
                .collect();
            found.push((pid, args));
        }
    }
    found
}

/// Of the children of process `parent`, the pids of those with `word` among their arguments.
pub fn children_with(parent: u32, word: &str) -> Vec<u32> {
    children(parent)
        .into_iter()
        .filter(|(_, args)| args.iter().any(|a| a == word))
        .map(|(pid, _)| pid)
        .collect()
}

/// `scenarios/<name>.toml` cut to `duration_s` without its expectations (they hold over the
/// full run), written into `dir`.
pub fn shortened(name: &str, dir: &std::path::Path, duration_s: f64) -> PathBuf {
    let text = std::fs::read_to_string(scenarios_dir().join(format!("{name}.toml"))).unwrap();
    let body = text.split("[[expect]]").next().unwrap();
    let (before, after) = body.split_once("duration_s = ").expect("a [timing] duration_s");
    let rest = after.split_once('\n').map_or("", |(_, rest)| rest);
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, format!("{before}duration_s = {duration_s:?}\n{rest}")).unwrap();
    path
}
