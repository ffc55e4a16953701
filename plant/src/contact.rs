//! Contact kinematics: normal, tangent, deformation and the constraint rows of one
//! tip–object contact.
//!
//! # Derivation
//!
//! Let `O` be the tip centre, `β` the tip body's angle (last link), `p, θ` the object's
//! reference point and angle, `n` the unit contact normal from the tip into the object and
//! `n⊥` its +90° rotation. Velocities of material points at the contact point `P`:
//! tip `Ȯ + β̇·(P − O)⊥`, object `ṗ + θ̇·(P − p)⊥`.
//!
//! **Disc of radius R.** `d = p − O`, `D = |d|`, `n = d/D`, `δ = r + R − D`. The object is
//! rigid and the tip soft, so `P = p − R·n` lies on the object's surface: `P − O = (D − R)·n`,
//! `P − p = −R·n`. Writing `γ` for the angle of `n` (`n⊥·ḋ = D·γ̇`), the tangential relative
//! velocity tip − object is
//!
//! ```text
//! w = −n⊥·ḋ + (D − R)·β̇ + R·θ̇  =  (D − R)·(β̇ − γ̇) + R·(θ̇ − γ̇).
//! ```
//!
//! `w = 0` is the exact no-slip condition (`RollingForm::Exact`). It is non-holonomic while
//! `D` varies (soft tip); with a rigid tip `D = r + R` and it integrates to
//! `r·(β − γ) + R·(θ − γ) = C`. Paper 000 eqs. (3)–(4) instead impose
//! `(−1)^i·R·θ̇ + r·φ̇_i = 0`, `φ_i = π − (−1)^i·α_i − Σq_i`, which in this frame (paper 000
//! measures θ clockwise) is `w_paper = r·(β̇ − γ̇) + R·θ̇ = 0` (`RollingForm::Paper`): it uses the
//! undeformed radius and drops the `−R·γ̇` term of the object centre moving around the tip, so
//! the material points slip by `w − w_paper` while the paper's constraint holds.
//!
//! **Flat face** with outward normal `m` (world) at offset `h` from `p`: `e = O − p`,
//! distance of the tip centre from the face `d = m·e − h`, `δ = r − d`, `n = −m`,
//! `P = O − d·m`. Then `m⊥·(P − p)⊥ = m·(P − p) = h` and
//!
//! ```text
//! u = m⊥·(Ȯ − ṗ) − d·β̇ − h·θ̇   (tip − object along m⊥; w = −u along n⊥),
//! ```
//!
//! which for a rigid tip (`d = r`) is the time derivative of `Y − r·(β − θ)`, `Y = m⊥·e`:
//! paper 001 eq. (5), exact on flat faces (so `Paper` and `Exact` coincide there).
//!
//! **Signs reported.** `f` is the normal force the tip exerts on the object along `n`
//! (positive = pushing). The tangent is `t = s·n⊥` with `s` the finger's handedness, and `λ` is
//! the tangential force on the object along `t`: this matches the papers' `λ_i` for the
//! mirrored left finger and the ordinary right finger. Rows are written for
//! `v_t = t·(v_obj − v_tip) = −s·w` so that a row's multiplier is that force
//! (generalised force `λ·Gᵀ`, power `λ·v_t`).

use nalgebra::Vector2;

use crate::kinematics::{perp, FingerKinematics};
use crate::model::{Contact, Surface};
use crate::spec::RollingForm;

/// Object reference point and angle, with rates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObjectState {
    pub position_in_world: Vector2<f64>,
    pub angle_rad: f64,
    pub velocity_in_world: Vector2<f64>,
    pub angular_velocity_rad_per_s: f64,
}

/// One constraint (or force-direction) row over the contact's finger and its second body: the
/// object, `rate = joints·q̇_finger + object·(ẋ, ẏ, θ̇)`, or for a finger–finger contact the
/// other finger, `rate = joints·q̇_finger + other_joints·q̇_other` (`object` then zero); and
/// `bias` = the rate's time derivative when all accelerations are zero.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Row {
    pub joints: Vec<f64>,
    pub object: [f64; 3],
    /// A finger–finger contact's coefficients over the other finger's joints (else empty).
    pub other_joints: Vec<f64>,
    pub bias: f64,
}

impl Row {
    fn new(n: usize, other: usize) -> Self {
        Self {
            joints: vec![0.0; n],
            object: [0.0; 3],
            other_joints: vec![0.0; other],
            bias: 0.0,
        }
    }
}

/// Everything about one contact at one state.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactKinematics {
    /// `n`: from the tip into the object.
    pub normal_in_world: Vector2<f64>,
    /// `t = s·n⊥`.
    pub tangent_in_world: Vector2<f64>,
    pub contact_point_in_world: Vector2<f64>,
    /// Disc: `D` = tip centre to object centre; face: tip centre to the face.
    pub distance_m: f64,
    /// `δ` (> 0 when pressed in).
    pub deformation_m: f64,
    /// Separation rate `ṡ = −δ̇` (row `G_n`, `ṡ = G_n·ν̇`).
    pub normal: Row,
    /// Rolling row of the contact's rolling form.
    pub rolling: Row,
    /// `t·(v_obj − v_tip)` of the material points at `P` (exact, whatever form is imposed).
    pub slip_velocity_m_per_s: f64,
    /// A link contact's distance along its link from the link's joint (0 for a tip).
    pub along_link_m: f64,
    /// A link contact's link clearance: the gap of the link's bare axis (radius 0) to the
    /// object, whenever its geometry is exact (not for an apart link under
    /// `Precision::Dynamics`); 0 for a tip.
    pub link_axis_gap_m: f64,
    /// Whether the contact point is this contact's (`link_contact.rs`: a link's shared end may
    /// be its neighbour's); always for a tip.
    pub owns_point: bool,
}

/// Paper 000's `α = atan(−n_y/n_x)`, the angle of the normal `n` to the horizontal (for
/// readers of a report: the dynamics never need it).
pub fn alpha_rad(normal_in_world: Vector2<f64>) -> f64 {
    (-normal_in_world.y / normal_in_world.x).atan()
}

impl ContactKinematics {
    /// Paper 000's `α` of this normal ([`alpha_rad`]).
    pub fn alpha_rad(&self) -> f64 {
        alpha_rad(self.normal_in_world)
    }

    pub fn new(finger_dof: usize) -> Self {
        Self::between(finger_dof, 0)
    }

    /// A contact whose rows span a finger (`finger_dof` joints) and another finger
    /// (`other_dof` joints; 0: the object).
    pub fn between(finger_dof: usize, other_dof: usize) -> Self {
        Self {
            normal_in_world: Vector2::zeros(),
            tangent_in_world: Vector2::zeros(),
            contact_point_in_world: Vector2::zeros(),
            distance_m: 0.0,
            deformation_m: 0.0,
            normal: Row::new(finger_dof, other_dof),
            rolling: Row::new(finger_dof, other_dof),
            slip_velocity_m_per_s: 0.0,
            along_link_m: 0.0,
            link_axis_gap_m: 0.0,
            owns_point: true,
        }
    }
}

/// Angles and positions at which a holonomic rolling constraint is zero.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RollingReference {
    pub tip_angle_rad: f64,
    /// Disc: direction of `d` (angle `γ`), stored as a unit vector so that differences unwrap.
    pub normal_in_world: Vector2<f64>,
    pub object_angle_rad: f64,
    /// Face: `Y = m⊥·e`.
    pub tangential_position_m: f64,
}

/// Face normal `m` and `m⊥` in world at object angle `θ`.
fn face_frame(normal_in_object: Vector2<f64>, angle_rad: f64) -> (Vector2<f64>, Vector2<f64>) {
    let (s, c) = angle_rad.sin_cos();
    let m = Vector2::new(
        c * normal_in_object.x - s * normal_in_object.y,
        s * normal_in_object.x + c * normal_in_object.y,
    );
    (m, perp(m))
}

/// Contact spec, finger kinematics and object state ⇒ normal, tangent, deformation, rows.
pub fn evaluate(
    contact: &Contact,
    tip_radius_m: f64,
    kin: &FingerKinematics,
    object: &ObjectState,
    out: &mut ContactKinematics,
) {
    evaluate_geometry(contact, tip_radius_m, kin, object, out);
    evaluate_rates(contact, tip_radius_m, kin, object, out);
}

/// Positions of the tip and the object ⇒ normal, tangent, contact point, distance,
/// deformation and the rows' coefficients (everything but the rates' terms).
pub fn evaluate_geometry(
    contact: &Contact,
    tip_radius_m: f64,
    kin: &FingerKinematics,
    object: &ObjectState,
    out: &mut ContactKinematics,
) {
    let s = kin.sign();
    let o = kin.tip_center_in_world;
    // `w` rows (tip − object along n⊥) are built first, then scaled by −s into `v_t` rows.
    match contact.surface {
        Surface::Disc { radius_m: big_r } => {
            let d = object.position_in_world - o;
            let dist = d.norm();
            let n = d / dist;
            let np = perp(n);
            out.normal_in_world = n;
            out.distance_m = dist;
            out.deformation_m = tip_radius_m + big_r - dist;
            out.contact_point_in_world = object.position_in_world - big_r * n;
            // ṡ = n·(ṗ − Ȯ)
            for (g, column) in out.normal.joints.iter_mut().zip(kin.tip_jacobian_columns()) {
                *g = -n.dot(&column);
            }
            out.normal.object = [n.x, n.y, 0.0];

            let rho_tip = dist - big_r;
            let r = &mut out.rolling;
            match contact.rolling {
                RollingForm::Exact => {
                    for (g, column) in r.joints.iter_mut().zip(kin.tip_jacobian_columns()) {
                        *g = np.dot(&column) + rho_tip * s;
                    }
                    r.object = [-np.x, -np.y, big_r];
                }
                RollingForm::Paper => {
                    let k = tip_radius_m / dist;
                    for (g, column) in r.joints.iter_mut().zip(kin.tip_jacobian_columns()) {
                        *g = k * np.dot(&column) + tip_radius_m * s;
                    }
                    r.object = [-k * np.x, -k * np.y, big_r];
                }
            }
        }
        Surface::Face(face) => {
            let (m_w, mp) = face_frame(face.normal_in_object, object.angle_rad);
            let e = o - object.position_in_world;
            let dist = m_w.dot(&e) - face.offset_m;
            out.normal_in_world = -m_w;
            out.distance_m = dist;
            out.deformation_m = tip_radius_m - dist;
            out.contact_point_in_world = o - dist * m_w;
            // ṡ = ḋ = θ̇·m⊥·e + m·(Ȯ − ṗ)
            for (g, column) in out.normal.joints.iter_mut().zip(kin.tip_jacobian_columns()) {
                *g = m_w.dot(&column);
            }
            out.normal.object = [-m_w.x, -m_w.y, mp.dot(&e)];

            // u = m⊥·(Ȯ − ṗ) − d·β̇ − h·θ̇; w = −u.
            let r = &mut out.rolling;
            for (g, column) in r.joints.iter_mut().zip(kin.tip_jacobian_columns()) {
                *g = -(mp.dot(&column) - dist * s);
            }
            r.object = [mp.x, mp.y, face.offset_m];
        }
    }
    // w rows ⇒ v_t rows.
    let r = &mut out.rolling;
    for c in r.joints.iter_mut() {
        *c *= -s;
    }
    for c in r.object.iter_mut() {
        *c *= -s;
    }
    out.tangent_in_world = s * perp(out.normal_in_world);
}

/// Geometry from [`evaluate_geometry`] at these positions, tip and object rates ⇒ the rows'
/// biases (rates' time derivatives at zero acceleration) and the slip velocity.
pub fn evaluate_rates(
    contact: &Contact,
    tip_radius_m: f64,
    kin: &FingerKinematics,
    object: &ObjectState,
    out: &mut ContactKinematics,
) {
    let s = kin.sign();
    let beta_rate = kin.tip_rate_rad_per_s();
    let o_dot = kin.tip_velocity;
    let a_o = kin.tip_bias_accel;
    let theta_rate = object.angular_velocity_rad_per_s;
    let dist = out.distance_m;
    // `w` biases first, then scaled by −s into `v_t` biases.
    let w_bias = match contact.surface {
        Surface::Disc { radius_m: big_r } => {
            let n = out.normal_in_world;
            let np = perp(n);
            let d_dot = object.velocity_in_world - o_dot;
            let dist_rate = n.dot(&d_dot);
            let gamma_rate = np.dot(&d_dot) / dist;
            out.normal.bias = dist * gamma_rate * gamma_rate - n.dot(&a_o);

            let rho_tip = dist - big_r;
            let w_exact = -np.dot(&d_dot) + rho_tip * beta_rate + big_r * theta_rate;
            out.slip_velocity_m_per_s = -s * w_exact;
            match contact.rolling {
                RollingForm::Exact => dist_rate * (gamma_rate + beta_rate) + np.dot(&a_o),
                RollingForm::Paper => {
                    let k = tip_radius_m / dist;
                    k * (2.0 * gamma_rate * dist_rate + np.dot(&a_o))
                }
            }
        }
        Surface::Face(face) => {
            let m_w = -out.normal_in_world;
            let mp = perp(m_w);
            let e = kin.tip_center_in_world - object.position_in_world;
            let e_dot = o_dot - object.velocity_in_world;
            let dist_rate = theta_rate * mp.dot(&e) + m_w.dot(&e_dot);
            out.normal.bias =
                -theta_rate * theta_rate * m_w.dot(&e) + 2.0 * theta_rate * mp.dot(&e_dot) + m_w.dot(&a_o);

            // u = m⊥·(Ȯ − ṗ) − d·β̇ − h·θ̇; w = −u.
            let u = mp.dot(&e_dot) - dist * beta_rate - face.offset_m * theta_rate;
            out.slip_velocity_m_per_s = s * u;
            -(-theta_rate * m_w.dot(&e_dot) + mp.dot(&a_o) - dist_rate * beta_rate)
        }
    };
    out.rolling.bias = -s * w_bias;
}

/// Current geometry ⇒ the reference that makes the holonomic rolling constraint zero now.
pub fn rolling_reference(
    contact: &Contact,
    kin: &FingerKinematics,
    object: &ObjectState,
    geometry: &ContactKinematics,
) -> RollingReference {
    let tangential_position_m = match contact.surface {
        Surface::Disc { .. } => 0.0,
        Surface::Face(face) => {
            let (_, mp) = face_frame(face.normal_in_object, object.angle_rad);
            mp.dot(&(kin.tip_center_in_world - object.position_in_world))
        }
    };
    RollingReference {
        tip_angle_rad: kin.tip_angle_rad(),
        normal_in_world: geometry.normal_in_world,
        object_angle_rad: object.angle_rad,
        tangential_position_m,
    }
}

/// Position-level value of a holonomic rolling constraint (zero at the reference); its
/// gradient is the `v_t` row on the constraint manifold.
pub fn rolling_position(
    contact: &Contact,
    tip_radius_m: f64,
    kin: &FingerKinematics,
    object: &ObjectState,
    geometry: &ContactKinematics,
    reference: &RollingReference,
) -> f64 {
    let s = kin.sign();
    let d_beta = kin.tip_angle_rad() - reference.tip_angle_rad;
    let d_theta = object.angle_rad - reference.object_angle_rad;
    let n0 = reference.normal_in_world;
    let n = geometry.normal_in_world;
    // Unwrapped γ − γ_ref.
    let d_gamma = (n0.x * n.y - n0.y * n.x).atan2(n0.dot(&n));
    let r = tip_radius_m;
    let w = match contact.surface {
        Surface::Disc { radius_m } => match contact.rolling {
            RollingForm::Paper => r * (d_beta - d_gamma) + radius_m * d_theta,
            RollingForm::Exact => r * d_beta - (r + radius_m) * d_gamma + radius_m * d_theta,
        },
        Surface::Face(face) => {
            let (_, mp) = face_frame(face.normal_in_object, object.angle_rad);
            let y = mp.dot(&(kin.tip_center_in_world - object.position_in_world));
            -((y - reference.tangential_position_m) - r * (d_beta - d_theta))
        }
    };
    -s * w
}
