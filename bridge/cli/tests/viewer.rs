//! The Rerun view, checked with Rerun's own tools: `rerun rrd verify` (CLI) and the Python SDK's
//! `RrdReader` (rerun-sdk 0.36.3, via `tests/support/rrd_summary.py`, and
//! `tests/support/check_view.py` for what a person reads: the active blueprint's views against
//! the entities with data, labels, units, colours, event sentences). Both must be installed: a
//! missing tool fails the test (under CI and elsewhere) with a message saying what to install.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use handsim_schemas::{
    ContactMode, ContactTruth, Description, EnergyTruth, Event, FingerDescription, FinishReason, GroundTruth,
    ObjectGeometry, ObjectKind, ObjectTruth, ResidualTruth, Sensors, TipTruth,
};
use handsim_view::viewer::{FinishReport, RunViewer, ViewerError, ViewerOptions, ViewerSinks};
use serde_json::Value;

const CONTROL_PERIOD_NS: u64 = 1_000_000;
const STEPS: u64 = 400;
const DISC_RADIUS_M: f64 = 0.05;
const TIP_RADIUS_M: f64 = 0.02;
const LINKS_M: [f64; 4] = [0.09, 0.07, 0.04, 0.025];
const FORCE_ARROW_M_PER_N: f64 = 0.01;
/// The round trip of one step is a spike; the series must keep it (window maximum).
const SPIKE_STEP: u64 = 20;
const SPIKE_NS: u64 = 1_000_000;
/// The right tip slips over these steps (sticks otherwise).
const RIGHT_SLIP_STEPS: std::ops::Range<u64> = 100..200;
/// The left tip is off (lost) over these steps.
const LEFT_OFF_STEPS: std::ops::RangeInclusive<u64> = 330..=345;
/// Link `LINK` of the left finger touches the disc over these steps: sticking, then slipping.
const LINK: u32 = 2;
const LINK_STICK_STEPS: std::ops::Range<u64> = 180..240;
const LINK_SLIP_STEPS: std::ops::Range<u64> = 240..300;
/// Expected colours (RGBA) of the contact points.
const TIP_STICK_RGBA: u32 = 0x2ca0_2cff;
const TIP_SLIP_RGBA: u32 = 0xff7f_0eff;
const TIP_OFF_RGBA: u32 = 0xa0a0_a0ff;
const LINK_STICK_RGBA: u32 = 0x0185_71ff;
const LINK_SLIP_RGBA: u32 = 0xca00_20ff;

/// A finger of the synthetic hand: a planar chain on `base`, link `j` along `β0 + s·(q_1+…+q_j)`.
struct Finger {
    name: &'static str,
    base_m: [f64; 2],
    beta0_rad: f64,
    handedness: f64,
    q0_rad: [f64; 4],
    phase_rad: f64,
}

/// Paper 000's posture: the left finger mirrored at the origin, the right one its mirror image.
const FINGERS: [Finger; 2] = [
    Finger {
        name: "left",
        base_m: [0.0, 0.0],
        beta0_rad: std::f64::consts::PI,
        handedness: -1.0,
        q0_rad: [0.75, 1.0, 0.65, 0.2],
        phase_rad: 0.0,
    },
    Finger {
        name: "right",
        base_m: [0.15, 0.0],
        beta0_rad: 0.0,
        handedness: 1.0,
        q0_rad: [0.85, 0.8, 0.8, 0.2],
        phase_rad: 1.0,
    },
];

fn description() -> Description {
    Description {
        schema_version: handsim_schemas::SCHEMA_VERSION,
        session: "viewer-test".into(),
        scenario: "synthetic-disc-grasp".into(),
        control_period_ns: CONTROL_PERIOD_NS,
        fingers: FINGERS
            .iter()
            .map(|f| FingerDescription {
                name: f.name.into(),
                joints: (1..=4).map(|j| format!("{}_q{j}", f.name)).collect(),
                dof: 4,
                tip_radius_m: TIP_RADIUS_M,
            })
            .collect(),
        joint_count: 8,
        object: ObjectKind::Disc,
        object_geometry: ObjectGeometry {
            radius_m: Some(DISC_RADIUS_M),
            faces: vec![],
        },
        sensors: Sensors {
            object_position: true,
            object_angle: false,
        },
        space: handsim_schemas::Space::Planar,
        instance: "test".into(),
    }
}

fn wave(k: u64, period_steps: f64, phase_rad: f64) -> f64 {
    (2.0 * std::f64::consts::PI * k as f64 / period_steps + phase_rad).sin()
}

/// The tip's slip velocity while the right tip slips.
fn right_slip_velocity(k: u64) -> f64 {
    0.02 + 0.01 * wave(k, 80.0, 0.0)
}

/// A realistic-looking step: fingers swaying, the disc rolling between them, forces around
/// paper 000's `f_d = 2.5 N`, controller signals from step 1 on (none for step 0, as on the bus).
/// Friction: the right tip slips over [`RIGHT_SLIP_STEPS`], the left tip is off over
/// [`LEFT_OFF_STEPS`]; after both tips come the link contacts (links 1 and 2 of each finger),
/// off except the left finger's link [`LINK`].
fn ground_truth(k: u64) -> GroundTruth {
    let object = ObjectTruth {
        position_m: [0.075 + 0.002 * wave(k, 300.0, 0.0), 0.18 + 0.003 * wave(k, 250.0, 0.5)],
        angle_rad: 0.1 * wave(k, 350.0, 0.2),
        velocity_m_per_s: [0.0, 0.0],
        angular_velocity_rad_per_s: 0.0,
    };
    let mut gt = GroundTruth {
        k,
        time_ns: k * CONTROL_PERIOD_NS,
        qdot_rad_per_s: vec![0.0; 8],
        torques_nm: vec![0.0; 8],
        controller_id: (k > 0).then(|| "law".to_string()),
        object: Some(object),
        energy: EnergyTruth {
            kinetic_j: 1e-3 * (1.0 + wave(k, 100.0, 0.0)),
            gravity_j: 0.2 + 0.01 * wave(k, 300.0, 0.0),
            elastic_j: 5e-3,
            total_j: 0.21,
            contact_friction_j: 1e-5 * k.saturating_sub(RIGHT_SLIP_STEPS.start).min(100) as f64,
            ..Default::default()
        },
        residuals: ResidualTruth {
            position_max_m: 1e-13 * (k % 7) as f64,
            velocity_max_m_per_s: 1e-12,
            no_slip_max_m_per_s: 2e-12,
        },
        ..Default::default()
    };
    let mut link_contacts = Vec::new();
    for finger in &FINGERS {
        let q: Vec<f64> = finger
            .q0_rad
            .iter()
            .enumerate()
            .map(|(j, q0)| q0 + 0.05 * wave(k, 200.0, finger.phase_rad + j as f64))
            .collect();
        let mut joints = vec![finger.base_m];
        let mut angle = finger.beta0_rad;
        for (j, length) in LINKS_M.iter().enumerate() {
            angle += finger.handedness * q[j];
            let p = joints[j];
            joints.push([p[0] + length * angle.cos(), p[1] + length * angle.sin()]);
        }
        let tip = joints.pop().unwrap();
        let d = [object.position_m[0] - tip[0], object.position_m[1] - tip[1]];
        let distance = d[0].hypot(d[1]);
        let n = [d[0] / distance, d[1] / distance];
        let f = 2.5 + 0.5 * wave(k, 150.0, finger.phase_rad);
        let lambda = 0.3 * wave(k, 120.0, finger.phase_rad + 1.0);
        gt.q_rad.extend(&q);
        gt.tips.push(TipTruth {
            joints_in_world_m: joints,
            tip_center_in_world_m: tip,
            tip_angle_rad: angle,
            link_clearance_m: 0.01,
            finger_clearance_m: 0.02,
            finger_force_n: 0.0,
        });
        let slipping = finger.name == "right" && RIGHT_SLIP_STEPS.contains(&k);
        let off = finger.name == "left" && LEFT_OFF_STEPS.contains(&k);
        let mode = match (off, slipping) {
            (true, _) => ContactMode::Off,
            (false, true) => ContactMode::Slip,
            (false, false) => ContactMode::Stick,
        };
        for link in [1, LINK] {
            let touching = finger.name == "left" && link == LINK;
            let mode = match touching {
                true if LINK_STICK_STEPS.contains(&k) => ContactMode::Stick,
                true if LINK_SLIP_STEPS.contains(&k) => ContactMode::Slip,
                _ => ContactMode::Off,
            };
            let joints = &gt.tips.last().expect("just pushed").joints_in_world_m;
            let (a, b) = (joints[link as usize], joints[link as usize + 1]);
            let point = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
            let d = [object.position_m[0] - point[0], object.position_m[1] - point[1]];
            let norm = d[0].hypot(d[1]);
            let in_contact = mode != ContactMode::Off;
            link_contacts.push(ContactTruth {
                finger: finger.name.into(),
                link: Some(link),
                along_link_m: LINKS_M[link as usize] / 2.0,
                in_contact,
                normal_force_n: if in_contact { 0.8 } else { 0.0 },
                tangential_force_n: if in_contact { 0.2 } else { 0.0 },
                contact_point_in_world_m: point,
                normal_in_world: [d[0] / norm, d[1] / norm],
                friction_cone_ratio: if in_contact { 0.2 / (0.8 * 0.8) } else { 0.0 },
                slip_velocity_m_per_s: if mode == ContactMode::Slip { 0.005 } else { 0.0 },
                mode,
                ..Default::default()
            });
        }
        gt.contacts.push(ContactTruth {
            finger: finger.name.into(),
            link: None,
            along_link_m: 0.0,
            in_contact: !off,
            normal_force_n: f,
            tangential_force_n: lambda,
            deformation_m: TIP_RADIUS_M + DISC_RADIUS_M - distance,
            alpha_rad: (-n[1] / n[0]).atan(),
            distance_m: distance,
            contact_point_in_world_m: [
                object.position_m[0] - DISC_RADIUS_M * n[0],
                object.position_m[1] - DISC_RADIUS_M * n[1],
            ],
            normal_in_world: n,
            friction_cone_ratio: if slipping { 0.9 } else { lambda.abs() / (0.8 * f) },
            slip_velocity_m_per_s: if slipping { right_slip_velocity(k) } else { 0.0 },
            mode,
            friction_work_j: 0.0,
        });
    }
    gt.contacts.extend(link_contacts);
    if k > 0 {
        let (o1, o2) = (gt.tips[0].tip_center_in_world_m, gt.tips[1].tip_center_in_world_m);
        let theta_hat = ((o1[1] - o2[1]) / (o2[0] - o1[0])).atan();
        // No `lambda_d_right_n`: a signal that never comes makes no series.
        gt.signals = vec![
            ("f_d_left_n".into(), 2.5 + 0.1 * wave(k, 90.0, 0.0)),
            ("f_d_right_n".into(), 2.5),
            ("lambda_d_left_n".into(), 0.05),
            ("theta_hat_rad".into(), theta_hat),
            ("delta_theta_bar_rad".into(), theta_hat - 0.1),
        ];
    }
    gt
}

fn events() -> Vec<Event> {
    vec![
        Event::ControllerActivated {
            controller_id: "law".into(),
            k: 0,
        },
        Event::ContactLost {
            finger: "right".into(),
            time_ns: 123 * CONTROL_PERIOD_NS + 400_000,
        },
        Event::ContactRegained {
            finger: "right".into(),
            time_ns: 130 * CONTROL_PERIOD_NS,
            impact_loss_j: 1e-4,
        },
        Event::SlipStarted {
            finger: "right".into(),
            link: None,
            time_ns: RIGHT_SLIP_STEPS.start * CONTROL_PERIOD_NS,
            friction_cone_ratio: 1.0,
            normal_force_n: 2.5,
        },
        Event::SlipStopped {
            finger: "right".into(),
            link: None,
            time_ns: RIGHT_SLIP_STEPS.end * CONTROL_PERIOD_NS + 250_000,
        },
        Event::RunFinished {
            k: STEPS - 1,
            reason: FinishReason::Completed,
        },
    ]
}

fn round_trip_ns(k: u64) -> u64 {
    if k == SPIKE_STEP {
        SPIKE_NS
    } else {
        50_000 + 10 * k
    }
}

fn test_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("viewer-tests").join(name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn rrd_sink(path: &Path) -> ViewerSinks {
    ViewerSinks {
        rrd: Some(path.to_path_buf()),
        ..Default::default()
    }
}

fn options(scene_rate_hz: f64) -> ViewerOptions {
    ViewerOptions {
        scene_rate_hz,
        force_arrow_m_per_n: FORCE_ARROW_M_PER_N,
        recording_name: "viewer-test".into(),
        ..Default::default()
    }
}

/// Runs a tool of the Rerun install; analytics off for the child (Rerun skips them under `CI`).
fn run_tool(program: &str, args: &[&str]) -> std::process::Output {
    Command::new(program)
        .args(args)
        .env("CI", "1")
        .output()
        .unwrap_or_else(|err| {
            panic!(
                "cannot run `{program}` ({err}): install python3 and the wheel rerun-sdk==0.36.3 (it provides `rerun`)"
            )
        })
}

/// `rerun rrd verify` exits 0 even on files it could not read: only its text says.
fn rrd_verified(path: &Path) -> (bool, String) {
    let out = run_tool("rerun", &["rrd", "verify", path.to_str().unwrap()]);
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (text.contains("1 file verified without error"), text)
}

fn rrd_summary(path: &Path, values: &[&str]) -> Value {
    let mut args = vec![path.to_str().unwrap()];
    args.extend(values);
    run_summary(&args)
}

/// For what `rerun --save` writes (a stream without footer).
fn rrd_summary_without_footer(path: &Path) -> Value {
    run_summary(&["--no-footer", path.to_str().unwrap()])
}

fn run_summary(summary_args: &[&str]) -> Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/support/rrd_summary.py");
    let mut args = vec![script];
    args.extend(summary_args);
    let out = run_tool("python3", &args);
    assert!(
        out.status.success(),
        "rrd_summary.py failed (is rerun-sdk==0.36.3 installed for python3?):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("rrd_summary.py prints JSON")
}

fn logged_steps(viewer: &RunViewer) -> Vec<u64> {
    (0..STEPS).filter(|&k| viewer.wants(k)).collect()
}

/// Logs the synthetic run (every step offered, as a caller may) and closes the file.
fn write_run(path: &Path) -> Vec<u64> {
    let mut viewer = RunViewer::new(&description(), &rrd_sink(path), &options(60.0)).unwrap();
    let logged = logged_steps(&viewer);
    for event in events() {
        viewer.log_event(&event).unwrap();
    }
    for k in 0..STEPS {
        viewer.log_ground_truth(&ground_truth(k)).unwrap();
        viewer
            .log_round_trip(k, k * CONTROL_PERIOD_NS, round_trip_ns(k))
            .unwrap();
    }
    let report = viewer.finish(Duration::from_secs(30)).unwrap();
    assert_eq!(report, FinishReport::default(), "no live viewer, nothing dropped");
    logged
}

/// serde_json's default float parsing may be one ulp off the value written.
fn assert_close(got: &[f64], expected: &[f64], what: &str) {
    assert_eq!(got.len(), expected.len(), "{what}");
    for (g, e) in got.iter().zip(expected) {
        assert!(
            (g - e).abs() <= 1e-12 * e.abs().max(1.0),
            "{what}: {got:?} vs {expected:?}"
        );
    }
}

fn as_f64s(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

fn as_u64s(v: &Value) -> Vec<u64> {
    v.as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect()
}

#[test]
fn the_rrd_verifies_and_holds_the_scene_and_series() {
    let dir = test_dir("run");
    let path = dir.join("run.rrd");
    let logged = write_run(&path);
    assert_eq!(logged.len(), 24, "1 ms steps at 60 Hz: every 17th of 400");

    let (verified, text) = rrd_verified(&path);
    assert!(verified, "rerun rrd verify:\n{text}");
    // The same check refuses an unfinished file (no footer) and garbage.
    let bytes = std::fs::read(&path).unwrap();
    let truncated = dir.join("truncated.rrd");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let garbage = dir.join("garbage.rrd");
    std::fs::write(
        &garbage,
        (0..4096u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect::<Vec<_>>(),
    )
    .unwrap();
    for bad in [&truncated, &garbage] {
        let (verified, text) = rrd_verified(bad);
        assert!(!verified, "{} verified:\n{text}", bad.display());
    }

    let summary = rrd_summary(
        &path,
        &[
            "/series/force/left/f:Scalars:scalars",
            "/series/lockstep/round_trip_us:Scalars:scalars",
            "/series/object/theta_cw:Scalars:scalars",
            "/scene/contacts/left/tangential_force:Arrows2D:vectors",
            "/scene/contacts/right/tangential_force:Arrows2D:vectors",
            "/scene/contacts/left/normal_force:Arrows2D:origins",
            "/events:TextLog:text",
            "/scene/contacts/left/mode:Points2D:colors",
            "/scene/contacts/left/mode:Points2D:labels",
            "/scene/contacts/right/mode:Points2D:colors",
            "/scene/contacts/right/mode:Points2D:positions",
            "/scene/contacts/right/normal_force:Arrows2D:colors",
            "/series/contact_mode/left:Scalars:scalars",
            "/series/contact_mode/right:Scalars:scalars",
            "/series/slip_velocity/right:Scalars:scalars",
            "/series/friction_cone/right:Scalars:scalars",
            "/series/energy/contact_friction:Scalars:scalars",
            "/scene/link_contacts/left/2:Points2D:colors",
            "/scene/link_contacts/left/2:Points2D:labels",
            "/scene/link_contacts/left/2:Points2D:positions",
            "/scene/link_contacts/left/2:Clear:is_recursive",
            "/scene/link_contacts/left/2/normal_force:Arrows2D:vectors",
            "/series/contact_mode/left/link_2:Scalars:scalars",
            "/series/slip_velocity/left/link_2:Scalars:scalars",
        ],
    );
    assert_eq!(summary["rerun_version"], "0.36.3");
    assert_eq!(summary["recordings"], 1);
    assert_eq!(
        summary["blueprints"], 2,
        "the blueprints travel in the file: the first with the views every step fills, the \
         second adds the orientation error and the round trips once they have data"
    );
    let report = check_view(&path);
    assert_readable(&report);
    assert_eq!(report["recording_name"], "viewer-test");
    let origins = view_origins(&report);
    for origin in [
        "series/orientation_error",
        "series/lockstep",
        "series/object",
        "scene",
        "events",
    ] {
        assert!(origins.contains(&origin.to_string()), "{origin} missing: {origins:?}");
    }
    let entities = summary["entities"].as_object().unwrap();
    let rows = |path: &str| {
        let entity = entities
            .get(path)
            .unwrap_or_else(|| panic!("{path} missing; have {:?}", entities.keys()));
        entity["rows"].as_u64().unwrap()
    };
    let n = logged.len() as u64;
    for finger in ["left", "right"] {
        for path in [
            format!("/scene/fingers/{finger}/links"),
            format!("/scene/fingers/{finger}/joints"),
            format!("/scene/fingers/{finger}/tip"),
            format!("/scene/contacts/{finger}/normal_force"),
            format!("/scene/contacts/{finger}/tangential_force"),
            format!("/series/force/{finger}/f"),
            format!("/series/tangential/{finger}/lambda"),
            format!("/series/alpha/{finger}"),
            format!("/series/friction_cone/{finger}"),
            format!("/scene/contacts/{finger}/mode"),
            format!("/series/contact_mode/{finger}"),
            format!("/series/slip_velocity/{finger}"),
        ] {
            assert_eq!(rows(&path), n, "{path}");
        }
        // Signals start at step 1.
        assert_eq!(rows(&format!("/series/force/{finger}/f_d")), n - 1, "{finger} f_d");
    }
    assert_eq!(rows("/series/tangential/left/lambda_d"), n - 1);
    assert!(
        !entities.contains_key("/series/tangential/right/lambda_d"),
        "a signal never sent makes no series"
    );
    for path in [
        "/scene/object",
        "/scene/object/mark",
        "/scene/theta_hat",
        "/series/object/theta_cw",
        "/series/energy/kinetic",
        "/series/energy/gravity",
        "/series/energy/elastic",
        "/series/energy/total",
        "/series/energy/contact_friction",
        "/series/residuals/position",
        "/series/residuals/velocity",
        "/series/residuals/no_slip",
        "/series/lockstep/round_trip_us",
    ] {
        assert_eq!(rows(path), n, "{path}");
    }
    for path in [
        "/series/object/theta_hat_cw",
        "/series/orientation_error/delta_theta_bar_cw",
    ] {
        assert_eq!(rows(path), n - 1, "{path}");
    }
    assert_eq!(rows("/events"), events().len() as u64);
    let series = &entities["/series/force/left/f"];
    assert_eq!(series["static_rows"], 1, "one SeriesLines style");
    for timeline in ["step", "sim_time"] {
        assert!(
            series["timelines"].as_array().unwrap().iter().any(|t| t == timeline),
            "{series}"
        );
    }

    // Values at the right steps and times.
    let f = &summary["values"]["/series/force/left/f:Scalars:scalars"];
    assert_eq!(as_u64s(&f["step"]), logged);
    assert_eq!(
        as_u64s(&f["sim_time_ns"]),
        logged.iter().map(|k| k * CONTROL_PERIOD_NS).collect::<Vec<_>>()
    );
    let f_values: Vec<f64> = f["values"].as_array().unwrap().iter().flat_map(as_f64s).collect();
    let f_expected: Vec<f64> = logged
        .iter()
        .map(|&k| ground_truth(k).contacts[0].normal_force_n)
        .collect();
    assert_close(&f_values, &f_expected, "f");
    let theta = &summary["values"]["/series/object/theta_cw:Scalars:scalars"]["values"];
    let theta: Vec<f64> = theta.as_array().unwrap().iter().flat_map(as_f64s).collect();
    let theta_expected: Vec<f64> = logged
        .iter()
        .map(|&k| -ground_truth(k).object.unwrap().angle_rad)
        .collect();
    assert_close(&theta, &theta_expected, "clockwise θ");
    // The spike at step 20 shows at the next logged step, 34.
    let rt = &summary["values"]["/series/lockstep/round_trip_us:Scalars:scalars"];
    let rt_values: Vec<f64> = rt["values"].as_array().unwrap().iter().flat_map(as_f64s).collect();
    let at_34 = as_u64s(&rt["step"]).iter().position(|&k| k == 34).unwrap();
    assert_eq!(rt_values[at_34], SPIKE_NS as f64 / 1e3);
    assert_eq!(
        rt_values[at_34 + 1],
        round_trip_ns(51) as f64 / 1e3,
        "the window restarts"
    );

    // Tangential arrows along t = s·n⊥ with each finger's own handedness (inferred by the
    // viewer), scaled and drawn with y negated; normal arrows start at the contact point.
    for (i, finger) in FINGERS.iter().enumerate() {
        let key = format!("/scene/contacts/{}/tangential_force:Arrows2D:vectors", finger.name);
        let arrows = &summary["values"][key.as_str()];
        assert_eq!(as_u64s(&arrows["step"]), logged, "{key}");
        for (value, &k) in arrows["values"].as_array().unwrap().iter().zip(&logged) {
            let c = &ground_truth(k).contacts[i];
            if !c.in_contact {
                assert_eq!(value.as_array().map(Vec::len), Some(0), "{key} k={k}: off, no arrow");
                continue;
            }
            let n = c.normal_in_world;
            let t = [-finger.handedness * n[1], finger.handedness * n[0]];
            let expected = [
                FORCE_ARROW_M_PER_N * c.tangential_force_n * t[0],
                -FORCE_ARROW_M_PER_N * c.tangential_force_n * t[1],
            ];
            let got = as_f64s(&value[0]);
            assert!(
                (got[0] - expected[0]).abs() < 1e-6 && (got[1] - expected[1]).abs() < 1e-6,
                "{key} k={k}: {got:?} vs {expected:?}"
            );
        }
    }
    let origins = &summary["values"]["/scene/contacts/left/normal_force:Arrows2D:origins"]["values"][0][0];
    let p = ground_truth(0).contacts[0].contact_point_in_world_m;
    let got = as_f64s(origins);
    assert!(
        (got[0] - p[0]).abs() < 1e-6 && (got[1] + p[1]).abs() < 1e-6,
        "{got:?} vs {p:?}"
    );

    // Events at their own steps: `contact_lost` at 123.4 ms is step 123.
    let text = &summary["values"]["/events:TextLog:text"];
    assert_eq!(as_u64s(&text["step"]), [0, 100, 123, 130, 200, STEPS - 1]);
    // As sentences with their time and units.
    let sentences: Vec<String> = text["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v[0].as_str().unwrap().to_string())
        .collect();
    assert_eq!(
        sentences[1],
        "t = 0.1000 s: right tip starts to slip (|λ|/(μs·f) = 1.000, normal force 2.500 N)"
    );
    assert_eq!(
        sentences[2],
        "t = 0.1234 s: right tip lost contact with the object (no deformation left)"
    );
    assert!(
        sentences[4].starts_with("t = 0.200") && sentences[4].ends_with(" s: right tip sticks again"),
        "{sentences:?}"
    );

    assert_friction_entities(&summary, &logged);
}

/// The values of one logged column, one entry per row (a row's instances as an array).
fn column<'s>(summary: &'s Value, key: &str) -> (Vec<u64>, &'s Vec<Value>) {
    let column = &summary["values"][key];
    let values = column["values"]
        .as_array()
        .unwrap_or_else(|| panic!("{key}: not requested"));
    (as_u64s(&column["step"]), values)
}

/// One scalar per row.
fn scalars(summary: &Value, key: &str) -> (Vec<u64>, Vec<f64>) {
    let (steps, values) = column(summary, key);
    (steps, values.iter().flat_map(as_f64s).collect())
}

/// Stick, slip and off: the contact points coloured by mode, the mode, slip-velocity and
/// friction series, and the link contact drawn only while it touches (then cleared).
fn assert_friction_entities(summary: &Value, logged: &[u64]) {
    let entities = summary["entities"].as_object().unwrap();
    let mode_value = |c: &ContactTruth| match (c.in_contact, c.mode) {
        (false, _) | (true, ContactMode::Off) => 0.0,
        (true, ContactMode::Stick) => 1.0,
        (true, ContactMode::Slip) => 2.0,
    };
    for (i, finger) in ["left", "right"].into_iter().enumerate() {
        let (steps, modes) = scalars(summary, &format!("/series/contact_mode/{finger}:Scalars:scalars"));
        assert_eq!(steps, logged, "{finger} mode");
        let expected: Vec<f64> = logged
            .iter()
            .map(|&k| mode_value(&ground_truth(k).contacts[i]))
            .collect();
        assert_eq!(modes, expected, "{finger} mode: 0 off, 1 stick, 2 slip");
    }
    // The right tip slips at the logged steps 102…187, the left one is off at 340.
    let (_, right_modes) = scalars(summary, "/series/contact_mode/right:Scalars:scalars");
    assert_eq!(right_modes.iter().filter(|&&m| m == 2.0).count(), 6, "{right_modes:?}");
    let (_, left_modes) = scalars(summary, "/series/contact_mode/left:Scalars:scalars");
    assert_eq!(left_modes.iter().filter(|&&m| m == 0.0).count(), 1, "{left_modes:?}");

    let (steps, slip) = scalars(summary, "/series/slip_velocity/right:Scalars:scalars");
    assert_eq!(steps, logged);
    let expected: Vec<f64> = logged
        .iter()
        .map(|&k| ground_truth(k).contacts[1].slip_velocity_m_per_s)
        .collect();
    assert_close(&slip, &expected, "right slip velocity");
    assert!(slip.iter().any(|&v| v > 0.01), "{slip:?}");
    let (_, cone) = scalars(summary, "/series/friction_cone/right:Scalars:scalars");
    let expected: Vec<f64> = logged
        .iter()
        .map(|&k| ground_truth(k).contacts[1].friction_cone_ratio)
        .collect();
    assert_close(&cone, &expected, "right friction-cone ratio");
    let (_, work) = scalars(summary, "/series/energy/contact_friction:Scalars:scalars");
    let expected: Vec<f64> = logged
        .iter()
        .map(|&k| ground_truth(k).energy.contact_friction_j)
        .collect();
    assert_close(&work, &expected, "contact friction work");

    // Tip points: green sticking, orange slipping, grey off, labelled by mode.
    let tip_rgba = |c: &ContactTruth| match mode_value(c) {
        0.0 => TIP_OFF_RGBA,
        1.0 => TIP_STICK_RGBA,
        _ => TIP_SLIP_RGBA,
    };
    for (i, finger) in ["left", "right"].into_iter().enumerate() {
        let (steps, colors) = column(summary, &format!("/scene/contacts/{finger}/mode:Points2D:colors"));
        assert_eq!(steps, logged);
        let got: Vec<u64> = colors.iter().map(|c| as_u64s(c)[0]).collect();
        let expected: Vec<u64> = logged
            .iter()
            .map(|&k| tip_rgba(&ground_truth(k).contacts[i]).into())
            .collect();
        assert_eq!(got, expected, "{finger} contact point colours");
    }
    let (steps, labels) = column(summary, "/scene/contacts/left/mode:Points2D:labels");
    let at_340 = steps.iter().position(|&k| k == 340).unwrap();
    assert_eq!(labels[at_340], serde_json::json!(["left tip: off"]));
    assert_eq!(labels[0], serde_json::json!(["left tip: stick"]));
    let (steps, positions) = column(summary, "/scene/contacts/right/mode:Points2D:positions");
    let at_102 = steps.iter().position(|&k| k == 102).unwrap();
    let p = ground_truth(102).contacts[1].contact_point_in_world_m;
    let got = as_f64s(&positions[at_102][0]);
    assert!(
        (got[0] - p[0]).abs() < 1e-6 && (got[1] + p[1]).abs() < 1e-6,
        "{got:?} vs {p:?}"
    );
    // The force arrows take the mode's colours too: the right normal force differs slipping.
    let (steps, colors) = column(summary, "/scene/contacts/right/normal_force:Arrows2D:colors");
    let color_at = |k: u64| colors[steps.iter().position(|&s| s == k).unwrap()].clone();
    assert_ne!(color_at(102), color_at(85), "slip vs stick normal-force arrow colour");
    assert_eq!(color_at(85), color_at(204), "stick, before and after the slip");

    // The touching link: drawn from its first logged step in contact (187) to its last (289),
    // cleared at 306; its mode series from 187 on, its slip velocity while in contact.
    let touching: Vec<u64> = logged
        .iter()
        .copied()
        .filter(|k| LINK_STICK_STEPS.contains(k) || LINK_SLIP_STEPS.contains(k))
        .collect();
    assert_eq!(touching, [187, 204, 221, 238, 255, 272, 289]);
    let link = format!("/scene/link_contacts/left/{LINK}");
    let (steps, labels) = column(summary, &format!("{link}:Points2D:labels"));
    assert_eq!(steps, touching);
    let expected: Vec<Value> = touching
        .iter()
        .map(|k| match LINK_SLIP_STEPS.contains(k) {
            true => serde_json::json!(["left link 2: slip"]),
            false => serde_json::json!(["left link 2: stick"]),
        })
        .collect();
    assert_eq!(*labels, expected);
    let (_, colors) = column(summary, &format!("{link}:Points2D:colors"));
    let got: Vec<u32> = colors.iter().map(|c| as_u64s(c)[0] as u32).collect();
    let expected: Vec<u32> = touching
        .iter()
        .map(|k| {
            if LINK_SLIP_STEPS.contains(k) {
                LINK_SLIP_RGBA
            } else {
                LINK_STICK_RGBA
            }
        })
        .collect();
    assert_eq!(got, expected, "link contact colours");
    let (_, positions) = column(summary, &format!("{link}:Points2D:positions"));
    let c = ground_truth(204)
        .contacts
        .into_iter()
        .find(|c| c.finger == "left" && c.link == Some(LINK))
        .unwrap();
    let got = as_f64s(&positions[1][0]);
    let p = c.contact_point_in_world_m;
    assert!(
        (got[0] - p[0]).abs() < 1e-6 && (got[1] + p[1]).abs() < 1e-6,
        "{got:?} vs {p:?}"
    );
    let (steps, _) = column(summary, &format!("{link}:Clear:is_recursive"));
    assert_eq!(steps, [306], "cleared once, when the link leaves the disc");
    let (steps, _) = column(summary, &format!("{link}/normal_force:Arrows2D:vectors"));
    assert_eq!(steps, touching);
    let (steps, modes) = scalars(
        summary,
        &format!("/series/contact_mode/left/link_{LINK}:Scalars:scalars"),
    );
    assert_eq!(steps, logged[logged.iter().position(|&k| k == 187).unwrap()..]);
    assert_eq!(modes[..8], [1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 0.0]);
    assert!(modes[7..].iter().all(|&m| m == 0.0), "{modes:?}");
    let (steps, slip) = scalars(
        summary,
        &format!("/series/slip_velocity/left/link_{LINK}:Scalars:scalars"),
    );
    assert_eq!(steps, touching);
    assert_eq!(slip, [0.0, 0.0, 0.0, 0.0, 0.005, 0.005, 0.005]);
    assert_eq!(entities[&format!("/series/friction_cone/left/link_{LINK}")]["rows"], 7);
    // Links never in contact draw nothing and make no series; tip entities get one row a step
    // (link contacts do not land on them).
    for path in entities.keys() {
        assert!(
            !path.starts_with("/scene/link_contacts/right") && !path.contains("link_1"),
            "{path}: a link that never touches"
        );
        assert!(!path.starts_with("/scene/link_contacts/left/1"), "{path}");
    }
}

#[test]
fn wants_decimates_from_the_control_period_and_the_scene_rate() {
    let dir = test_dir("wants");
    // (control period, scene rate, expected stride)
    let cases = [
        (1_000_000, 60.0, 17),  // 16.7 steps per frame: rounded up, ≤ 60 Hz
        (1_000_000, 100.0, 10), // exact ratio stays exact
        (1_000_000, 1000.0, 1), // one step per frame
        (20_000_000, 60.0, 1),  // slower than the scene rate: every step
        (1_000_000, 0.5, 2000), // a frame every two simulated seconds
        (333_333, 30.0, 101),   // 100.0001 steps per frame
    ];
    for (i, &(control_period_ns, scene_rate_hz, stride)) in cases.iter().enumerate() {
        let description = Description {
            control_period_ns,
            ..description()
        };
        let path = dir.join(format!("wants-{i}.rrd"));
        let viewer = RunViewer::new(&description, &rrd_sink(&path), &options(scene_rate_hz)).unwrap();
        assert_eq!(
            viewer.stride_steps(),
            stride,
            "{control_period_ns} ns at {scene_rate_hz} Hz"
        );
        assert!(viewer.wants(0));
        assert!(viewer.wants(stride) && viewer.wants(7 * stride));
        if stride > 1 {
            assert!(!viewer.wants(1) && !viewer.wants(stride - 1) && !viewer.wants(stride + 1));
        }
        viewer.finish(Duration::from_secs(10)).unwrap();
    }
}

#[test]
fn bad_settings_are_refused_with_their_values() {
    let dir = test_dir("errors");
    let path = dir.join("unused.rrd");
    for rate in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        match RunViewer::new(&description(), &rrd_sink(&path), &options(rate)) {
            Err(ViewerError::InvalidSceneRate { scene_rate_hz }) => {
                assert!(scene_rate_hz.to_bits() == rate.to_bits())
            }
            other => panic!("rate {rate}: {:?}", other.err()),
        }
    }
    let no_period = Description {
        control_period_ns: 0,
        ..description()
    };
    assert!(matches!(
        RunViewer::new(&no_period, &rrd_sink(&path), &options(60.0)),
        Err(ViewerError::InvalidControlPeriod { control_period_ns: 0 })
    ));
    assert!(matches!(
        RunViewer::new(&description(), &ViewerSinks::default(), &options(60.0)),
        Err(ViewerError::NoSink)
    ));
    let url_sinks = |url: &str| ViewerSinks {
        connect_url: Some(url.into()),
        ..rrd_sink(&path)
    };
    for url in ["not a url", "rerun+http://127.0.0.1:9876/catalog"] {
        match RunViewer::new(&description(), &url_sinks(url), &options(60.0)) {
            Err(err @ ViewerError::InvalidUrl { .. }) => assert!(err.to_string().contains(url), "{err}"),
            other => panic!("{url}: {:?}", other.err()),
        }
    }
    let unwritable = dir.join("no-such-dir").join("run.rrd");
    match RunViewer::new(&description(), &rrd_sink(&unwritable), &options(60.0)) {
        Err(err @ ViewerError::CreateRrd { .. }) => {
            assert!(err.to_string().contains(&unwritable.display().to_string()), "{err}")
        }
        other => panic!("{:?}", other.err()),
    }
}

#[test]
fn a_missing_viewer_never_stalls_logging_nor_finish() {
    // A port where nothing listens: bound once to get a free one, then released.
    let port = free_port();
    let dir = test_dir("no-viewer");
    let path = dir.join("run.rrd");
    let sinks = ViewerSinks {
        connect_url: Some(format!("rerun+http://127.0.0.1:{port}/proxy")),
        ..rrd_sink(&path)
    };
    let started = Instant::now();
    // Every step logged: the worst case for the live link.
    let mut viewer = RunViewer::new(&description(), &sinks, &options(1e9)).unwrap();
    assert_eq!(viewer.stride_steps(), 1);
    let steps: Vec<GroundTruth> = (0..1000).map(ground_truth).collect();
    let logging = Instant::now();
    let mut slowest = Duration::ZERO;
    for gt in &steps {
        let call = Instant::now();
        viewer.log_ground_truth(gt).unwrap();
        slowest = slowest.max(call.elapsed());
    }
    let logging = logging.elapsed();
    let finishing = Instant::now();
    let timeout = Duration::from_secs(1);
    let report = viewer.finish(timeout).unwrap();
    let finishing = finishing.elapsed();
    eprintln!(
        "no viewer: 1000 log_ground_truth in {logging:?} ({:.1} µs/call, slowest {slowest:?}), finish in \
         {finishing:?}, {report:?}",
        logging.as_secs_f64() * 1e3
    );
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "took {:?}",
        started.elapsed()
    );
    assert!(
        finishing < timeout + Duration::from_millis(500),
        "finish took {finishing:?}"
    );
    assert_eq!(report.live_flushed, Some(false), "nothing listens: {report:?}");
    assert!(report.live_messages_dropped > 0, "{report:?}");
    // The file did not suffer.
    let (verified, text) = rrd_verified(&path);
    assert!(verified, "{text}");
    let summary = rrd_summary(&path, &[]);
    assert_eq!(summary["entities"]["/series/force/left/f"]["rows"], 1000);
}

/// A `rerun --save` receiver: a headless viewer endpoint that writes what it gets to a file.
/// Stopped (by its pid) when dropped, so that a failing test leaves no process behind.
struct Receiver(std::process::Child);

impl Receiver {
    fn start(port: u16, save: &Path) -> Self {
        let child = Command::new("rerun")
            .args(["--port", &port.to_string(), "--save", save.to_str().unwrap()])
            .env("CI", "1")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap_or_else(|err| panic!("cannot run `rerun` ({err}): install the wheel rerun-sdk==0.36.3"));
        let receiver = Self(child);
        let deadline = Instant::now() + Duration::from_secs(30);
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                Instant::now() < deadline,
                "`rerun --port {port} --save` does not listen"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        receiver
    }

    /// SIGINT (Rerun's own way out, which lets it finish writing), SIGKILL if it lingers.
    fn stop(&mut self) {
        if matches!(self.0.try_wait(), Ok(Some(_))) {
            return;
        }
        Command::new("kill")
            .args(["-INT", &self.0.id().to_string()])
            .status()
            .ok();
        let deadline = Instant::now() + Duration::from_secs(10);
        while matches!(self.0.try_wait(), Ok(None)) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(50));
        }
        self.0.kill().ok();
        self.0.wait().ok();
    }
}

impl Drop for Receiver {
    fn drop(&mut self) {
        self.stop();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn a_listening_viewer_gets_the_run_and_its_blueprint() {
    let dir = test_dir("live");
    let live = dir.join("live.rrd");
    std::fs::remove_file(&live).ok();
    let port = free_port();
    let mut receiver = Receiver::start(port, &live);
    let sinks = ViewerSinks {
        connect_url: Some(format!("rerun+http://127.0.0.1:{port}/proxy")),
        ..rrd_sink(&dir.join("run.rrd"))
    };
    let mut viewer = RunViewer::new(&description(), &sinks, &options(60.0)).unwrap();
    let logged = logged_steps(&viewer);
    for k in 0..STEPS {
        viewer.log_ground_truth(&ground_truth(k)).unwrap();
    }
    let report = viewer.finish(Duration::from_secs(20)).unwrap();
    receiver.stop();
    assert_eq!(
        report,
        FinishReport {
            live_messages_dropped: 0,
            live_flushed: Some(true)
        }
    );
    let summary = rrd_summary_without_footer(&live);
    assert_eq!(
        summary["blueprints"], 2,
        "the first and the one with the law's signals: {summary}"
    );
    assert_eq!(
        summary["entities"]["/series/force/left/f"]["rows"],
        logged.len() as u64,
        "{summary}"
    );
    assert_eq!(
        summary["entities"]["/scene/fingers/right/tip"]["rows"],
        logged.len() as u64,
        "{summary}"
    );
}

/// `tests/support/check_view.py` on an .rrd: the report of what a person sees.
fn check_view(path: &Path) -> Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/support/check_view.py");
    let out = run_tool("python3", &[script, path.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "check_view.py failed (is rerun-sdk==0.36.3 installed for python3?):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("check_view.py prints JSON")
}

fn assert_readable(report: &Value) {
    assert_eq!(report["rerun_version"], "0.36.3");
    let problems = report["problems"].as_array().unwrap();
    assert!(problems.is_empty(), "{:#?}", problems);
}

fn view_origins(report: &Value) -> Vec<String> {
    report["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["origin"].as_str().unwrap().to_string())
        .collect()
}

/// `scenarios/<name>.toml` with its `duration_s` cut to `duration_s` and without its
/// expectations (their windows may lie beyond the cut), written into `dir` under the same name
/// (a scenario is named after its file).
fn cut_scenario(dir: &Path, name: &str, duration_s: f64) -> PathBuf {
    let text = std::fs::read_to_string(common::scenarios_dir().join(format!("{name}.toml"))).unwrap();
    let mut in_expect = false;
    let mut cut = String::new();
    let mut durations = 0;
    for line in text.lines() {
        if line.starts_with('[') {
            in_expect = line.trim() == "[[expect]]";
        }
        if in_expect {
            continue;
        }
        if line.starts_with("duration_s = ") {
            durations += 1;
            cut += &format!("duration_s = {duration_s:?}\n");
        } else {
            cut += line;
            cut.push('\n');
        }
    }
    assert_eq!(durations, 1, "{name}: one duration_s");
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, cut).unwrap();
    path
}

/// `handsim ARGS…` ⇒ its stdout; exit 0, or 2 (an expectation of the cut scenario failed).
fn handsim(args: &[&std::ffi::OsStr]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_handsim"))
        .args(args)
        .output()
        .expect("run handsim");
    assert!(
        matches!(out.status.code(), Some(0 | 2)),
        "handsim {args:?}: {:?}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// A scenario cut to `duration_s` run as a co-simulation (plant and controller processes)
/// ⇒ its output directory (run.rrd, run.mcap).
fn co_simulate(name: &str, duration_s: f64) -> PathBuf {
    let dir = common::temp_dir(&format!("view-{name}"));
    let scenario = cut_scenario(&dir, name, duration_s);
    let out = dir.join("out");
    handsim(&[
        "run".as_ref(),
        scenario.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    out
}

#[test]
fn the_view_check_reports_every_kind_of_problem() {
    let dir = test_dir("check-self-test");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/support/check_view.py");
    let out = run_tool("python3", &[script, "--self-test", dir.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "check_view.py --self-test:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_planar_paper_run_and_its_replay_read_as_a_person_reads_them() {
    let name = "paper000-fig08-09-orientation";
    // 0.25 ms steps: 200 steps, 12 view frames at 60 Hz.
    let out = co_simulate(name, 0.05);
    let run = check_view(&out.join("run.rrd"));
    assert_readable(&run);
    assert_eq!(run["recording_name"], name);
    let origins = view_origins(&run);
    for origin in [
        "scene",
        "series/force",
        "series/object",
        "series/orientation_error",
        "series/residuals",
        "series/lockstep",
        "events",
    ] {
        assert!(origins.contains(&origin.to_string()), "{origin}: {origins:?}");
    }

    let replay_rrd = out.join("replay.rrd");
    let said = handsim(&[
        "replay".as_ref(),
        out.join("run.mcap").as_os_str(),
        "--rrd".as_ref(),
        replay_rrd.as_os_str(),
    ]);
    // Steps 0 to 200 of 0.05 s / 0.25 ms, however many the view draws.
    assert!(
        said.contains(&format!(": 201 simulation steps of {name} streamed into")),
        "{said}"
    );
    let replay = check_view(&replay_rrd);
    assert_readable(&replay);
    assert_eq!(
        replay["recording_name"], name,
        "named after the scenario in a replay too"
    );
    let replay_origins = view_origins(&replay);
    assert!(
        !replay_origins.contains(&"series/lockstep".to_string()),
        "a log has no round trips, so no lockstep view: {replay_origins:?}"
    );
    let without_lockstep: Vec<&String> = origins.iter().filter(|o| *o != "series/lockstep").collect();
    assert_eq!(replay_origins.iter().collect::<Vec<_>>(), without_lockstep);
}

#[test]
fn three_d_paper_runs_read_as_a_person_reads_them() {
    // With null motion (m = 8): v_N and its target have a view.
    let null_motion = co_simulate("paper002-two-4dof-fingers-null-motion", 0.05);
    let report = check_view(&null_motion.join("run.rrd"));
    assert_readable(&report);
    assert_eq!(report["recording_name"], "paper002-two-4dof-fingers-null-motion");
    let origins = view_origins(&report);
    for origin in [
        "scene",
        "series/force",
        "series/eta/left",
        "series/eta/right",
        "series/alpha_error",
        "series/omega_c/left",
        "series/omega_c/right",
        "series/v_n",
        "series/residuals",
        "series/lockstep",
    ] {
        assert!(origins.contains(&origin.to_string()), "{origin}: {origins:?}");
    }
    // The measured ω_C and its target, both axes, in the left contact's view.
    let omega = report["views"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["origin"] == "series/omega_c/left")
        .unwrap();
    assert_eq!(
        omega["entities"],
        serde_json::json!([
            "series/omega_c/left/x",
            "series/omega_c/left/x_d",
            "series/omega_c/left/y",
            "series/omega_c/left/y_d"
        ])
    );

    // Without (m = 6): no v_N view, the rest as above.
    let rolling = co_simulate("paper002-two-3dof-fingers-rolling", 0.05);
    let report = check_view(&rolling.join("run.rrd"));
    assert_readable(&report);
    let rolling_origins = view_origins(&report);
    assert!(
        !rolling_origins.contains(&"series/v_n".to_string()),
        "{rolling_origins:?}"
    );
    let expected: Vec<&String> = origins.iter().filter(|o| *o != "series/v_n").collect();
    assert_eq!(rolling_origins.iter().collect::<Vec<_>>(), expected);
}
