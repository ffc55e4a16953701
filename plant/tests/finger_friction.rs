//! Coulomb friction between two fingers (`finger_contact.rs`): the right finger's tip pinches
//! the side of the left finger's distal link. A tangential load inside the static cone sticks,
//! one outside it slips with the kinetic force opposing the slip; the stick ⇒ slip switch is
//! located on the cone; the energy balance counts the friction's work; and the contact's rows
//! are the relative velocity of the two bodies' material points at the contact point,
//! checked against finite differences of those points' positions.

mod common;

use handsim_plant::dynamics::{self, Workspace};
use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::report::{ContactReport, Mode, PlantEvent, StepReport};
use handsim_plant::spec::{CollisionSpec, FingerSpec, FrictionSpec, LinkSpec, ObjectSpec};
use handsim_plant::{InitialSpec, Model, ModelSpec, Plant};
use nalgebra::Vector2;

use common::{link, Rng};

const STIFFNESS: f64 = 1e6;
const MU_STATIC: f64 = 0.5;
const MU_KINETIC: f64 = 0.4;
/// Proximal joint angle of both fingers at the start; the distal joints undo it, so that the
/// distal links stand upright, side by side.
const TILT_RAD: f64 = 0.3;
const PERIOD_NS: u64 = 1_000_000;
/// Extra distal torque pressing the fingers together.
const PRESS_NM: f64 = 0.05;

/// A link with viscous joint damping (the pinch settles).
fn damped(length_m: f64) -> LinkSpec {
    LinkSpec {
        viscous_nms_per_rad: 2e-3,
        ..link(length_m)
    }
}

/// Two two-link fingers pointing up, the right one mirrored, proximal links tilted towards
/// each other and distal links upright: the right distal link (0.04 m) ends, with its tip
/// (r = 8 mm), beside the middle of the left distal link (0.08 m, capsule r = 5 mm), 0.5 mm
/// apart. No object, no gravity.
fn model(friction: FrictionSpec) -> Model {
    let finger = |name: &str, x: f64, mirrored: bool, distal_m: f64| FingerSpec {
        name: name.into(),
        base_m: [x, 0.0],
        base_angle_rad: std::f64::consts::FRAC_PI_2,
        mirrored,
        tip_radius_m: 0.008,
        links: vec![damped(0.06), damped(distal_m)],
    };
    let axis_gap_m = 0.005 + 0.008 + 0.0005;
    let base_x_m = 2.0 * 0.06 * TILT_RAD.sin() + axis_gap_m;
    Model::new(&ModelSpec {
        gravity_m_per_s2: 0.0,
        fingers: vec![finger("left", 0.0, false, 0.08), finger("right", base_x_m, true, 0.04)],
        object: ObjectSpec::None,
        contacts: vec![],
        collisions: CollisionSpec {
            finger_finger: Some(true),
            link_radius_m: 0.005,
            stiffness_n_per_m2: STIFFNESS,
            friction,
            friction_coefficient: MU_STATIC,
            kinetic_friction_coefficient: (friction == FrictionSpec::Coulomb).then_some(MU_KINETIC),
            ..CollisionSpec::default()
        },
    })
    .expect("model")
}

fn initial(qdot: Option<Vec<Vec<f64>>>) -> InitialSpec {
    // Mirrored, the right finger's positive angles turn the other way: the same q tilts it left.
    InitialSpec {
        q_rad: Some(vec![vec![-TILT_RAD, TILT_RAD], vec![-TILT_RAD, TILT_RAD]]),
        qdot_rad_per_s: qdot,
        ..InitialSpec::default()
    }
}

/// Joint PD gains that hold the initial posture.
const STIFFNESS_NM_PER_RAD: f64 = 0.2;
const DAMPING_NMS_PER_RAD: f64 = 0.004;

/// The last report ⇒ torques: a joint PD holding the initial posture, both distal joints
/// pressing the fingers together with `press_nm` more, and the right proximal joint loading the
/// contact tangentially with `load_nm` more (it pushes the right tip along the left link).
fn torques(r: &StepReport, press_nm: f64, load_nm: f64) -> [f64; 4] {
    let target = [-TILT_RAD, TILT_RAD, -TILT_RAD, TILT_RAD];
    let extra = [0.0, -press_nm, load_nm, -press_nm];
    std::array::from_fn(|j| {
        STIFFNESS_NM_PER_RAD * (target[j] - r.q_rad[j]) - DAMPING_NMS_PER_RAD * r.qdot_rad_per_s[j] + extra[j]
    })
}

/// The finger–finger contact's report.
fn pinch(r: &StepReport) -> &ContactReport {
    r.contacts
        .iter()
        .find(|c| c.other_finger.is_some())
        .expect("a finger–finger contact")
}

/// `steps` control periods, the torques from step `k` and the last report ⇒ the reports.
fn run(plant: &mut Plant, steps: usize, torques: impl Fn(usize, &StepReport) -> [f64; 4]) -> Vec<StepReport> {
    (0..steps)
        .map(|k| {
            let tau = torques(k, plant.report());
            plant.step(PERIOD_NS, &tau).expect("step").clone()
        })
        .collect()
}

#[test]
fn the_contact_is_named_by_both_fingers_and_uses_the_collision_keys() {
    let model = model(FrictionSpec::Coulomb);
    let c = model.first_finger_contact();
    assert_eq!(model.all_contacts().len(), c + 1, "one contact per pair of fingers");
    assert_eq!(model.contact_name(c), "left.right");
    assert_eq!(model.all_contacts()[c].other_finger(), Some(1));
    assert_eq!(
        model.all_contacts()[c].friction,
        handsim_plant::model::Friction::Coulomb {
            static_coefficient: MU_STATIC,
            kinetic_coefficient: MU_KINETIC,
        }
    );
}

#[test]
fn a_load_inside_the_cone_sticks_and_one_outside_it_slips_against_the_kinetic_force() {
    let solver = common::rk4(4);
    // Light: pressed, then held with a small tangential load.
    let mut plant = Plant::new(model(FrictionSpec::Coulomb), solver, &initial(None)).expect("plant");
    let light = run(&mut plant, 600, |_, r| torques(r, PRESS_NM, 0.002));
    // The strike slides and sticks a few times; from 0.2 s on the pinch holds.
    for r in &light[200..] {
        let c = pinch(r);
        assert_eq!(c.mode, Mode::Stick, "t = {} s: {c:?}", r.time_ns as f64 * 1e-9);
        assert!(c.slip_velocity_m_per_s.abs() < 1e-12, "{c:?}");
        assert!(c.normal_force_n > 0.0 && c.friction_cone_ratio < 1.0, "{c:?}");
    }
    assert!(
        pinch(light.last().unwrap()).tangential_force_n.abs() > 1e-3,
        "the load reaches the pinch"
    );

    // Heavy: the same pinch under a load that keeps growing past what the joints' PD and the
    // static cone can hold.
    let mut plant = Plant::new(model(FrictionSpec::Coulomb), solver, &initial(None)).expect("plant");
    let heavy = run(&mut plant, 300, |k, r| torques(r, PRESS_NM, -1e-4 * k as f64));
    let mut slipping = 0;
    for r in &heavy {
        let c = pinch(r);
        if c.mode != Mode::Slip {
            continue;
        }
        slipping += 1;
        let kinetic = MU_KINETIC * c.normal_force_n;
        assert!((c.tangential_force_n.abs() - kinetic).abs() <= 1e-12 * kinetic, "{c:?}");
        assert!(
            c.tangential_force_n * c.slip_velocity_m_per_s < 0.0 || c.slip_velocity_m_per_s.abs() < 1e-12,
            "the kinetic force opposes the slip: {c:?}"
        );
    }
    let modes: Vec<f64> = heavy.iter().map(|r| pinch(r).mode.code()).collect();
    assert!(slipping > 150, "slipped at {slipping} samples only: {modes:?}");
    assert!(!heavy[150..].iter().any(|r| pinch(r).mode == Mode::Stick), "{modes:?}");
    assert!(pinch(heavy.last().unwrap()).friction_work_j > 0.0);
}

#[test]
fn stick_to_slip_is_located_on_the_cone() {
    let solver = common::rk4(4);
    let mut plant = Plant::new(model(FrictionSpec::Coulomb), solver, &initial(None)).expect("plant");
    // Pressed for 0.3 s, then the tangential load grows until the pinch lets go.
    let reports = run(&mut plant, 1200, |k, r| {
        torques(r, PRESS_NM, -1e-5 * k.saturating_sub(300) as f64)
    });
    let mut located = 0;
    for e in reports.iter().flat_map(|r| &r.events) {
        let PlantEvent::SlipStarted {
            friction_cone_ratio: ratio,
            other_finger,
            time_ns,
            ..
        } = e
        else {
            continue;
        };
        assert_eq!(other_finger.as_deref(), Some("right"), "{e:?}");
        if time_ns % PERIOD_NS == 0 {
            // A torque step at a period's start pushed the force out of the cone at once.
            assert!(*ratio >= 1.0 - 1e-9, "{e:?}");
        } else {
            assert!(
                (ratio - 1.0).abs() <= 1e-9,
                "|λ|/(μs·f) = {ratio} at the located switch: {e:?}"
            );
            located += 1;
        }
    }
    assert!(located > 0, "no stick ⇒ slip switch inside a period");
}

#[test]
fn the_energy_balance_counts_the_friction_between_fingers() {
    // The fingers swung towards each other strike, then the pinch is loaded by a sawtooth: it
    // sticks, slides, sticks again, for 3 s.
    let qdot = vec![vec![1.0, 0.0], vec![-1.0, 0.0]];
    let mut plant = Plant::new(
        model(FrictionSpec::Coulomb),
        common::adaptive(1e-10),
        &initial(Some(qdot)),
    )
    .expect("plant");
    let initial_j = plant.report().energy.total_j;
    assert!(initial_j > 1e-4, "{:?}", plant.report().energy);
    let reports = run(&mut plant, 3000, |k, r| torques(r, PRESS_NM, -2e-5 * (k % 1000) as f64));
    let (mut slipped, mut stuck) = (false, false);
    for r in &reports {
        assert!(
            r.energy.balance_error_j.abs() <= 1e-9 * initial_j,
            "t = {} s: {:?}",
            r.time_ns as f64 * 1e-9,
            r.energy
        );
        slipped |= pinch(r).mode == Mode::Slip;
        stuck |= pinch(r).mode == Mode::Stick;
    }
    let last = reports.last().unwrap();
    assert!(slipped && stuck, "the pinch slid and stuck");
    let friction_j = pinch(last).friction_work_j;
    assert!(
        friction_j > 0.1 * initial_j,
        "friction took {friction_j} J of {initial_j} J"
    );
    assert_eq!(last.energy.contact_friction_j, friction_j, "the only sliding contact");
}

/// World position, at joint angles `q`, of the material point of finger `kin`'s body `body`
/// that is at `point` when the angles are `q0` (`kin0`): carried rigidly by the body's link.
fn material_point(kin0: &FingerKinematics, kin: &FingerKinematics, body: usize, point: Vector2<f64>) -> Vector2<f64> {
    let link = body.min(kin.dof() - 1);
    let rotate = |v: Vector2<f64>, angle: f64| {
        let (s, c) = angle.sin_cos();
        Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y)
    };
    let local = rotate(point - kin0.joint_in_world[link], -kin0.link_angle_rad[link]);
    kin.joint_in_world[link] + rotate(local, kin.link_angle_rad[link])
}

/// Joint angles about the pinch (±0.1 rad) and rates up to 2 rad/s, both fingers.
fn random_pinch_state(rng: &mut Rng) -> (Vec<f64>, Vec<f64>) {
    let q = [-TILT_RAD, TILT_RAD, -TILT_RAD, TILT_RAD]
        .iter()
        .map(|q| q + rng.uniform(-0.1, 0.1))
        .collect();
    let qdot = (0..4).map(|_| rng.uniform(-2.0, 2.0)).collect();
    (q, qdot)
}

#[test]
fn the_rows_are_the_relative_velocity_of_the_material_points() {
    let model = model(FrictionSpec::Coulomb);
    let c = model.first_finger_contact();
    let mut ws = Workspace::new(&model);
    let mut rng = Rng(0x0ff1_c0de_2026_1217);
    let mut checked = 0;
    for _ in 0..5000 {
        let (q, qdot) = random_pinch_state(&mut rng);
        dynamics::update_kinematics(&model, &q, &qdot, &mut ws);
        let k = &ws.contacts[c];
        let touch = ws.finger_touches[0];
        if k.deformation_m <= 0.0 {
            continue;
        }
        // The rows' rates.
        let rate = |row: &handsim_plant::contact::Row| {
            let a: f64 = row.joints.iter().zip(&qdot[..2]).map(|(g, v)| g * v).sum();
            a + row.other_joints.iter().zip(&qdot[2..]).map(|(g, v)| g * v).sum::<f64>()
        };
        let (normal_rate, tangential_rate) = (rate(&k.normal), rate(&k.rolling));
        assert_eq!(k.slip_velocity_m_per_s, tangential_rate);
        // The material points at P, moved along q̇ both ways.
        let p = k.contact_point_in_world;
        let eps = 1e-6;
        let kin = |f: usize, s: f64| {
            let finger = &model.fingers()[f];
            let range = finger.dofs();
            let q: Vec<f64> = q[range.clone()]
                .iter()
                .zip(&qdot[range])
                .map(|(q, v)| q + s * v)
                .collect();
            FingerKinematics::at(finger, &q, &[0.0; 2])
        };
        let velocity = |f: usize, body: usize| {
            let kin0 = kin(f, 0.0);
            (material_point(&kin0, &kin(f, eps), body, p) - material_point(&kin0, &kin(f, -eps), body, p)) / (2.0 * eps)
        };
        let relative = velocity(1, touch.pair.body_b) - velocity(0, touch.pair.body_a);
        let n = k.normal_in_world;
        let t = Vector2::new(-n.y, n.x);
        let scale = relative.norm().max(1e-3);
        assert!(
            (tangential_rate - t.dot(&relative)).abs() <= 1e-8 * scale,
            "{tangential_rate} vs {}",
            t.dot(&relative)
        );
        assert!(
            (normal_rate - n.dot(&relative)).abs() <= 1e-8 * scale,
            "{normal_rate} vs {}",
            n.dot(&relative)
        );
        // P is the middle of the two bodies' surfaces along the normal.
        let radii = &model.finger_finger().unwrap().body_radii_m;
        let segments = touch.pair.segments;
        let surfaces =
            segments.point_on_first_in_world + radii[0][touch.pair.body_a] * n + segments.point_on_second_in_world
                - radii[1][touch.pair.body_b] * n;
        assert!((p - 0.5 * surfaces).norm() < 1e-15, "{p:?}");
        checked += 1;
    }
    assert!(checked > 500, "{checked} touching poses");
}

#[test]
fn the_tangential_bias_is_the_rate_of_the_slip_velocity_at_zero_acceleration() {
    let model = model(FrictionSpec::Coulomb);
    let c = model.first_finger_contact();
    let mut ws = Workspace::new(&model);
    let mut rng = Rng(0x0b1a_5000_2026_1217);
    let mut checked = 0;
    for _ in 0..2000 {
        let (q, qdot) = random_pinch_state(&mut rng);
        dynamics::update_kinematics(&model, &q, &qdot, &mut ws);
        let (bias, pair) = (ws.contacts[c].rolling.bias, ws.finger_touches[0].pair);
        if ws.contacts[c].deformation_m <= 1e-4 {
            continue;
        }
        // v_t along the motion at zero acceleration (q̇ held), over a step 100× the plant's.
        let h = 1e-4 / 2.0;
        let slip_at = |s: f64, ws: &mut Workspace| {
            let q: Vec<f64> = q.iter().zip(&qdot).map(|(q, v)| q + s * h * v).collect();
            dynamics::update_kinematics(&model, &q, &qdot, ws);
            (ws.contacts[c].slip_velocity_m_per_s, ws.finger_touches[0].pair)
        };
        let ((ahead, pair_ahead), (behind, pair_behind)) = (slip_at(1.0, &mut ws), slip_at(-1.0, &mut ws));
        let same = |p: handsim_plant::collision::BodyPair| (p.body_a, p.body_b) == (pair.body_a, pair.body_b);
        if !(same(pair_ahead) && same(pair_behind)) {
            continue;
        }
        let expected = (ahead - behind) / (2.0 * h);
        assert!(
            (bias - expected).abs() <= 1e-5 * expected.abs().max(1e-2),
            "{bias} vs {expected}"
        );
        checked += 1;
    }
    assert!(checked > 200, "{checked} touching poses");
}

#[test]
fn ideal_friction_between_fingers_always_sticks_while_touching() {
    let mut plant = Plant::new(model(FrictionSpec::Ideal), common::rk4(4), &initial(None)).expect("plant");
    let reports = run(&mut plant, 300, |_, r| torques(r, PRESS_NM, -0.01));
    let touching: Vec<&ContactReport> = reports.iter().map(pinch).filter(|c| c.deformation_m > 0.0).collect();
    assert!(touching.len() > 100, "{} touching samples", touching.len());
    for c in touching {
        assert_eq!(c.mode, Mode::Stick, "{c:?}");
        assert!(c.slip_velocity_m_per_s.abs() < 1e-12, "{c:?}");
    }
}
