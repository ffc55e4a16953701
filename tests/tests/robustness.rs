//! The physical plant under abuse. The disc grasp of `demo-disc-grasp-hold.toml` with its
//! controller swapped at random steps between two joint PDs that each hold the first posture
//! they see: every swap moves the target, the grasp is shaken loose, the fingers swing wildly
//! and the disc is thrown against the links. With Coulomb link contacts, and with Coulomb tips
//! too, every such run goes to its end: no stick–slip chattering, no singular grasp, whatever
//! the contacts do. (The co-simulation's swap-storm test found these failures first.)

use std::path::Path;

use handsim_run::RunOptions;
use handsim_scenario::AnyScenario;

/// xorshift64: deterministic swap times without a dependency.
struct Rng(u64);

impl Rng {
    fn below(&mut self, n: u64) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0 % n
    }
}

/// The demo grasp over `duration_s`, tips `friction`, with a second joint PD and `swaps`
/// swaps 1 to `max_gap` control periods apart from 0.05 s on; both PDs have `target`.
fn storm(seed: u64, friction: &str, duration_s: f64, swaps: usize, max_gap: u64, target: &str) -> AnyScenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/demo-disc-grasp-hold.toml");
    let text = std::fs::read_to_string(&path).expect("the demo grasp");
    let gains = "kd_nms_per_rad = 0.02\n";
    assert!(text.contains("duration_s = 1.0") && text.contains("friction = \"ideal\""));
    assert_eq!(text.matches(gains).count(), 1, "one joint PD");
    let gains_and_target = format!("{gains}target = \"{target}\"\n");
    let mut text = text
        .replace("duration_s = 1.0", &format!("duration_s = {duration_s:?}"))
        .replace("friction = \"ideal\"", &format!("friction = \"{friction}\""))
        .replace(gains, &gains_and_target);
    text.push_str("\n[controllers.second]\nlaw = \"joint_pd\"\nkp_nm_per_rad = 5.0\n");
    text.push_str(&gains_and_target);
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ seed.wrapping_mul(0x2545_f491_4f6c_dd1d));
    let mut step = 100;
    for i in 0..swaps {
        step += 1 + rng.below(max_gap);
        let to = if i % 2 == 0 { "second" } else { "controller" };
        text.push_str(&format!(
            "\n[[schedule]]\nat_s = {:?}\ncontroller = \"{to}\"\n",
            step as f64 * 0.0005
        ));
    }
    AnyScenario::from_source(text, &path).expect("a valid storm")
}

/// Storms (ideal tips) that stopped earlier versions: stick–slip chattering of a link at the
/// cone's edge (144, 271), a tip grazing the disc (183, 275), a link and the tip it ends at
/// pressing at one point (207, 226), and one that never ended (291).
const STORMS_THAT_BROKE_EARLIER_VERSIONS: [u64; 7] = [144, 183, 207, 226, 271, 275, 291];

#[test]
fn swap_storms_that_throw_the_disc_around_run_to_their_end() {
    let options = RunOptions {
        out_dir: None,
        record_every: 1,
    };
    let runs = (0..20)
        .flat_map(|seed| [("ideal", seed), ("coulomb", seed)])
        .chain(STORMS_THAT_BROKE_EARLIER_VERSIONS.map(|seed| ("ideal", seed)));
    let (mut failures, mut thrown, mut count) = (Vec::new(), 0, 0);
    for (friction, seed) in runs {
        count += 1;
        match handsim_run::run_any(&storm(seed, friction, 2.0, 100, 40, "at_takeover"), &options, |_| {}) {
            // The storm really shakes the grasp: links strike the disc.
            Ok(result) => {
                let events = &result.summary.events;
                thrown += events.iter().any(|e| e.event["event"] == "link_contact_started") as usize;
            }
            Err(e) => failures.push(format!("tips {friction}, seed {seed}: {e}")),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(
        thrown * 5 >= count,
        "only {thrown} of {count} storms threw the disc against a link"
    );
}

/// `target = "initial"`: a joint PD pulls towards the scenario's initial posture whenever it
/// takes over, so swaps between two such PDs with equal gains change nothing — the trajectory
/// is the one without swaps, byte for byte — whereas PDs holding their posture at takeover
/// (the default) retarget at every swap.
#[test]
fn swaps_between_joint_pds_that_target_the_initial_posture_leave_the_trajectory_unchanged() {
    let trajectory = |swaps: usize, target: &str| {
        let out = std::env::temp_dir().join(format!("handsim-robustness-{}-{swaps}-{target}", std::process::id()));
        let options = RunOptions {
            out_dir: Some(out.clone()),
            record_every: 1,
        };
        handsim_run::run_any(&storm(7, "ideal", 0.5, swaps, 40, target), &options, |_| {}).expect("the run");
        let csv = std::fs::read(out.join("trajectory.csv")).expect("trajectory.csv");
        let _ = std::fs::remove_dir_all(&out);
        csv
    };
    let unswapped = trajectory(0, "initial");
    assert_eq!(trajectory(20, "initial"), unswapped);
    assert_eq!(
        trajectory(0, "at_takeover"),
        unswapped,
        "both hold the initial posture from k = 0"
    );
    assert_ne!(trajectory(20, "at_takeover"), unswapped, "a takeover retargets");
}
