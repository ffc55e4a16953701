//! Finger–finger contacts (`finger_contact.rs`) from first principles: the generalised force
//! is minus the gradient of the potential `k·δ³/3` (finite differences at random overlapping
//! poses, tips and links); two fingers swung into each other stop on each other, with force
//! `k·δ²` at the measured `δ`, and the energy balance holds.

mod common;

use handsim_plant::contact::ContactKinematics;
use handsim_plant::finger_contact::{self, FingerTouch};
use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::spec::{CollisionSpec, FingerSpec, ObjectSpec};
use handsim_plant::{InitialSpec, Model, ModelSpec, Plant};

use common::{link, Rng};

const STIFFNESS: f64 = 1e6;

/// Two three-link fingers pointing up, bases 0.12 m apart, no object.
fn model(finger_finger: Option<bool>) -> Model {
    let finger = |name: &str, x: f64, mirrored: bool| FingerSpec {
        name: name.into(),
        base_m: [x, 0.0],
        base_angle_rad: std::f64::consts::FRAC_PI_2,
        mirrored,
        tip_radius_m: 0.01,
        links: vec![link(0.06), link(0.05), link(0.04)],
    };
    Model::new(&ModelSpec {
        gravity_m_per_s2: 0.0,
        fingers: vec![finger("left", 0.0, false), finger("right", 0.12, true)],
        object: ObjectSpec::None,
        contacts: vec![],
        collisions: CollisionSpec {
            finger_finger,
            link_radius_m: 0.005,
            stiffness_n_per_m2: STIFFNESS,
            ..CollisionSpec::default()
        },
    })
    .expect("model")
}

/// Joint angles of both fingers ⇒ their kinematics and the touch between them.
fn touch(model: &Model, q: &[f64]) -> (Vec<FingerKinematics>, FingerTouch) {
    let kins: Vec<FingerKinematics> = model
        .fingers()
        .iter()
        .map(|f| FingerKinematics::at(f, &q[f.dofs()], &[0.0; 3]))
        .collect();
    let mut touches = Vec::new();
    finger_contact::update_touches(model, &kins, &mut Vec::new(), &mut touches);
    assert_eq!(touches.len(), 1, "one pair of fingers");
    (kins, touches[0])
}

fn potential_j(model: &Model, q: &[f64]) -> f64 {
    let (_, t) = touch(model, q);
    STIFFNESS * t.deformation_m().max(0.0).powi(3) / 3.0
}

#[test]
fn the_force_is_minus_the_gradient_of_the_potential() {
    let model = model(None);
    assert!(model.finger_finger().is_some(), "on by default with two fingers");
    let mut rng = Rng(0x51de_f1a9_e2c0_0003);
    let (mut checked, mut tips) = (0, 0);
    for _ in 0..20_000 {
        let q: Vec<f64> = (0..6).map(|_| rng.uniform(-1.5, 1.5)).collect();
        let (kins, t) = touch(&model, &q);
        // Overlapping, but not so deep that the nearest pair is about to change.
        if !(t.deformation_m() > 1e-4 && t.deformation_m() < 4e-3) {
            continue;
        }
        // The generalised force `f·G_nᵀ` along the contact's normal row (both fingers' joints).
        let mut k = ContactKinematics::between(3, 3);
        finger_contact::evaluate_geometry(&model, &kins, &t, &mut k);
        let force: Vec<f64> = k
            .normal
            .joints
            .iter()
            .chain(&k.normal.other_joints)
            .map(|g| t.normal_force_n * g)
            .collect();
        let d: Vec<f64> = (0..6).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let eps = 1e-7;
        let shifted = |s: f64| -> Vec<f64> { q.iter().zip(&d).map(|(x, v)| x + s * eps * v).collect() };
        let slope = (potential_j(&model, &shifted(1.0)) - potential_j(&model, &shifted(-1.0))) / (2.0 * eps);
        let power: f64 = force.iter().zip(&d).map(|(f, v)| f * v).sum();
        assert!(
            (power + slope).abs() <= 1e-6 * slope.abs().max(1e-3),
            "bodies {} and {}: Q·d = {power}, dU/ds = {slope}",
            t.pair.body_a,
            t.pair.body_b
        );
        checked += 1;
        tips += (t.pair.body_a == 3 || t.pair.body_b == 3) as u32;
    }
    assert!(checked > 200 && tips > 20, "{checked} poses checked, {tips} with a tip");
}

/// Both fingers swung towards each other by constant torques: they meet and push each other
/// back instead of passing through; `f = k·δ²` at the reported gap; the energy balance holds.
#[test]
fn fingers_swung_into_each_other_stop_on_each_other() {
    let solver = common::adaptive(1e-10);
    let initial = InitialSpec {
        q_rad: Some(vec![vec![0.0; 3], vec![0.0; 3]]),
        ..InitialSpec::default()
    };
    let torques = [-0.02, 0.0, 0.0, -0.02, 0.0, 0.0];
    let (mut touching, mut deepest_m) = (0, 0.0f64);
    let mut plant = Plant::new(model(None), solver, &initial).expect("plant");
    for _ in 0..400 {
        let r = plant.step(1_000_000, &torques).expect("step");
        let (left, right) = (&r.tips[0], &r.tips[1]);
        assert_eq!(left.finger_clearance_m, right.finger_clearance_m);
        assert_eq!(left.finger_force_n, right.finger_force_n);
        let deformation_m = -left.finger_clearance_m;
        if deformation_m > 0.0 {
            touching += 1;
            deepest_m = deepest_m.max(deformation_m);
            let expected = STIFFNESS * deformation_m * deformation_m;
            assert!((left.finger_force_n - expected).abs() <= 1e-12 * expected, "{left:?}");
        }
        assert!(
            r.energy.balance_error_j.abs() < 1e-8 * r.energy.input_work_j.abs().max(1e-6),
            "{:?}",
            r.energy
        );
    }
    assert!(touching > 10, "the fingers never met ({touching} samples)");
    // Statically these torques press about 0.4 mm in; the strike overshoots that.
    assert!(deepest_m < 5e-3, "the fingers went {deepest_m} m into each other");
    // Without finger–finger collisions the same run passes them through each other.
    let mut ghost = Plant::new(model(Some(false)), solver, &initial).expect("plant");
    let mut crossed = false;
    for _ in 0..400 {
        let r = ghost.step(1_000_000, &torques).expect("step");
        assert!(r.tips[0].finger_clearance_m.is_infinite());
        crossed |= r.tips[0].tip_center_in_world_m[0] > r.tips[1].tip_center_in_world_m[0];
    }
    assert!(crossed, "without collisions the tips pass each other");
}
