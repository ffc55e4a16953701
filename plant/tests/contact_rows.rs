//! Contact rows checked by finite differences: every row `G` against the time derivative of
//! its position function (holonomic rows) or against the relative velocity of the material
//! points computed independently (exact rolling), and every bias `Ġ·ν̇` against a central
//! difference of `G(ν)·ν̇` along the motion.

mod common;

use handsim_plant::contact::{self, ContactKinematics, ObjectState};
use handsim_plant::kinematics::{perp, FingerKinematics};
use handsim_plant::model::{Contact, Finger};
use handsim_plant::spec::{CollisionSpec, ContactModelSpec, ContactSpec, FrictionSpec, ObjectSpec, RollingForm};
use handsim_plant::{Model, ModelSpec};
use nalgebra::Vector2;

const Q: [f64; 4] = [0.75, 1.0, 0.65, 0.2];
const QDOT: [f64; 4] = [0.4, -0.3, 0.9, -1.2];

struct Case {
    model: Model,
    position: Vector2<f64>,
    angle: f64,
    velocity: Vector2<f64>,
    omega: f64,
}

fn case(object: ObjectSpec, surface: Option<&str>, law: ContactModelSpec, rolling: RollingForm) -> Case {
    let spec = ModelSpec {
        collisions: CollisionSpec::none(),
        gravity_m_per_s2: 0.0,
        fingers: vec![common::finger("left", [0.0, 0.0], true, 0.02, common::table1_links())],
        object,
        contacts: vec![ContactSpec {
            finger: "left".into(),
            surface: surface.map(str::to_string),
            model: law,
            stiffness_n_per_m2: (law == ContactModelSpec::Soft).then_some(1e4),
            rolling,
            friction: FrictionSpec::Ideal,
            friction_coefficient: 1.0,
            kinetic_friction_coefficient: None,
        }],
    };
    Case {
        model: Model::new(&spec).unwrap(),
        position: Vector2::new(0.075, 0.21),
        angle: 0.3,
        velocity: Vector2::new(0.2, -0.5),
        omega: 0.8,
    }
}

fn disc() -> ObjectSpec {
    ObjectSpec::Disc {
        mass_kg: 0.1,
        inertia_kgm2: 2e-3,
        radius_m: 0.05,
    }
}

fn slab() -> ObjectSpec {
    ObjectSpec::Slab {
        mass_kg: 0.02,
        inertia_kgm2: 7.5e-6,
        left_face_distance_m: 0.015,
        right_face_distance_m: 0.015,
    }
}

fn pivoted() -> ObjectSpec {
    ObjectSpec::Pivoted {
        pivot_m: [0.075, 0.21],
        inertia_kgm2: 1.42e-5,
        face_distance_m: 0.015,
        face_normal_angle_rad: std::f64::consts::PI,
    }
}

impl Case {
    fn finger(&self) -> &Finger {
        &self.model.fingers()[0]
    }
    fn contact(&self) -> &Contact {
        &self.model.contacts()[0]
    }
    fn pivoted(&self) -> bool {
        self.model.object().dof() == 1
    }
    /// State advanced by `s` along the motion (velocities kept).
    fn at(&self, s: f64) -> (FingerKinematics, ObjectState, ContactKinematics) {
        let q: Vec<f64> = Q.iter().zip(QDOT).map(|(q, v)| q + s * v).collect();
        let kin = FingerKinematics::at(self.finger(), &q, &QDOT);
        let v = if self.pivoted() {
            Vector2::zeros()
        } else {
            self.velocity
        };
        let obj = ObjectState {
            position_in_world: self.position + s * v,
            angle_rad: self.angle + s * self.omega,
            velocity_in_world: v,
            angular_velocity_rad_per_s: self.omega,
        };
        let mut ck = ContactKinematics::new(4);
        contact::evaluate(self.contact(), self.finger().tip_radius_m, &kin, &obj, &mut ck);
        (kin, obj, ck)
    }
    fn rate(&self, row: &contact::Row) -> f64 {
        let v = if self.pivoted() {
            Vector2::zeros()
        } else {
            self.velocity
        };
        row.joints.iter().zip(QDOT).map(|(g, q)| g * q).sum::<f64>()
            + row.object[0] * v.x
            + row.object[1] * v.y
            + row.object[2] * self.omega
    }
}

fn central<T: Fn(f64) -> f64>(f: T, eps: f64) -> f64 {
    (f(eps) - f(-eps)) / (2.0 * eps)
}

/// Independent relative tangential velocity `t·(v_obj − v_tip)` at the contact point, with the
/// tip-centre velocity from finite differences of its position.
fn material_slip(c: &Case) -> f64 {
    let (kin, obj, ck) = c.at(0.0);
    let eps = 1e-7;
    let o_dot = (c.at(eps).0.tip_center_in_world - c.at(-eps).0.tip_center_in_world) / (2.0 * eps);
    let beta_dot = kin.sign() * QDOT.iter().sum::<f64>();
    let p = ck.contact_point_in_world;
    let v_tip = o_dot + beta_dot * perp(p - kin.tip_center_in_world);
    let v_obj = obj.velocity_in_world + obj.angular_velocity_rad_per_s * perp(p - obj.position_in_world);
    ck.tangent_in_world.dot(&(v_obj - v_tip))
}

fn check_rows(c: &Case) {
    let (kin, obj, ck) = c.at(0.0);
    let eps = 1e-6;
    // Normal row: ṡ = −δ̇.
    let fd = central(|s| -c.at(s).2.deformation_m, eps);
    assert!(
        (c.rate(&ck.normal) - fd).abs() < 1e-8,
        "normal rate {} vs {fd}",
        c.rate(&ck.normal)
    );
    // Normal bias: d/dt(G(ν))·ν̇.
    let fd = central(|s| c.rate(&c.at(s).2.normal), eps);
    assert!(
        (ck.normal.bias - fd).abs() < 1e-6,
        "normal bias {} vs {fd}",
        ck.normal.bias
    );
    // Rolling bias.
    let fd = central(|s| c.rate(&c.at(s).2.rolling), eps);
    assert!(
        (ck.rolling.bias - fd).abs() < 1e-6,
        "rolling bias {} vs {fd}",
        ck.rolling.bias
    );
    // Slip velocity reported = independent material-point slip.
    let slip = material_slip(c);
    assert!(
        (ck.slip_velocity_m_per_s - slip).abs() < 1e-8,
        "slip {} vs {slip}",
        ck.slip_velocity_m_per_s
    );
    // The exact row measures the material slip (on a soft tip it is non-holonomic).
    if c.contact().rolling == RollingForm::Exact {
        assert!(
            (c.rate(&ck.rolling) - slip).abs() < 1e-8,
            "exact rolling row {} vs slip {slip}",
            c.rate(&ck.rolling)
        );
    }
    let holonomic = c.contact().rolling_is_holonomic();
    if holonomic {
        let reference = contact::rolling_reference(c.contact(), &kin, &obj, &ck);
        let pos = |s: f64| {
            let (k, o, g) = c.at(s);
            contact::rolling_position(c.contact(), c.finger().tip_radius_m, &k, &o, &g, &reference)
        };
        assert!(pos(0.0).abs() < 1e-15);
        let fd = central(pos, eps);
        let expected = if c.contact().rolling == RollingForm::Exact {
            // Rigid contact: the position function uses r where the row uses the actual
            // distance, so off the surface (δ ≠ 0) they differ by −s·δ·(β̇ − γ̇), γ̇ the turning
            // rate of the normal; on the surface they coincide.
            let n_dot = (c.at(eps).2.normal_in_world - c.at(-eps).2.normal_in_world) / (2.0 * eps);
            let gamma_dot = perp(ck.normal_in_world).dot(&n_dot);
            c.rate(&ck.rolling) - kin.sign() * ck.deformation_m * (kin.tip_rate_rad_per_s() - gamma_dot)
        } else {
            c.rate(&ck.rolling)
        };
        assert!(
            (expected - fd).abs() < 1e-8,
            "d/dt rolling position {fd} vs row {expected}"
        );
    }
}

#[test]
fn soft_disc_exact_rolling() {
    check_rows(&case(disc(), None, ContactModelSpec::Soft, RollingForm::Exact));
}

#[test]
fn soft_disc_paper_rolling() {
    let c = case(disc(), None, ContactModelSpec::Soft, RollingForm::Paper);
    check_rows(&c);
    // The paper's row is not the material slip: it omits the object centre moving around the tip.
    let (_, _, ck) = c.at(0.0);
    assert!((c.rate(&ck.rolling) - ck.slip_velocity_m_per_s).abs() > 1e-3);
}

#[test]
fn rigid_disc() {
    check_rows(&case(disc(), None, ContactModelSpec::Rigid, RollingForm::Exact));
}

#[test]
fn rigid_pivoted_face() {
    check_rows(&case(pivoted(), None, ContactModelSpec::Rigid, RollingForm::Exact));
}

#[test]
fn rigid_slab_faces() {
    check_rows(&case(slab(), Some("left"), ContactModelSpec::Rigid, RollingForm::Exact));
    check_rows(&case(
        slab(),
        Some("right"),
        ContactModelSpec::Rigid,
        RollingForm::Exact,
    ));
}

#[test]
fn soft_slab_face() {
    check_rows(&case(slab(), Some("left"), ContactModelSpec::Soft, RollingForm::Exact));
}

/// The check pinned down in DESIGN-NOTES §1: tip centre, D and paper 000's α.
#[test]
fn paper000_initial_geometry() {
    let c = case(disc(), None, ContactModelSpec::Soft, RollingForm::Exact);
    let kin = FingerKinematics::at(c.finger(), &Q, &[0.0; 4]);
    let obj = ObjectState {
        position_in_world: Vector2::new(0.075, 0.21),
        ..Default::default()
    };
    let mut ck = ContactKinematics::new(4);
    contact::evaluate(c.contact(), 0.02, &kin, &obj, &mut ck);
    assert!((kin.tip_center_in_world - Vector2::new(0.011041, 0.202876)).norm() < 1e-6);
    assert!((ck.distance_m - 0.064354).abs() < 1e-6);
    assert!((ck.alpha_rad() - -0.11093).abs() < 1e-5);
}
