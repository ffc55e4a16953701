//! Paper 001 §5: two multi-DoF fingers with rigid hemispherical tips pinching an object with
//! two parallel flat faces (a slab).
//!
//! | `law` | paper | what it does |
//! |---|---|---|
//! | `paper001_pinch_grasp` | eq. (62), Table 7, Fig. 10 | stable grasp: `Y_1 − Y_2 → 0` |
//! | `paper001_pinch_orientation` | eq. (84), Table 8, Fig. 11 | stable grasp and `θ → θ_d` |
//!
//! ```text
//! (62)  u_si = −c_i·q̇_i − (−1)^i·J_0iᵀ(cos θ, −sin θ)ᵀ·f_d + (−1)^i·r_i·f_d/(r_1 + r_2)·(Y_1 − Y_2)·e_i
//! (84)  u_i = u_si + (−1)^i·{J_0iᵀ(sin θ, cos θ)ᵀ − r_i·e_i}·(α·θ̇ + β·Δθ),   Δθ = θ − θ_d
//! (63)  Y_1 − Y_2 = (x_01 − x_02)·sin θ + (y_01 − y_02)·cos θ
//! ```
//!
//! `i = 1` is the finger touching the slab's `left` face, `i = 2` the one touching the `right`
//! face (the controller's model says which). `(x_0i, y_0i)` and `J_0i` are the tip centres and
//! Jacobians from the controller's own kinematic model. `e_i = (1, …, 1)` for the paper's fingers
//! (left mirrored, right ordinary); for any finger `e_i = (−1)^i·s_hand·(1, …, 1)`, the gradient
//! of `−φ_i` in `R_i = Y_i − c_0i + r_i·{π − (−1)^i·θ − q_iᵀe_i}` (eq. 65).
//!
//! # What is measured
//!
//! Joint angles and velocities, and the object angle `θ` (vision, "Y_1 − Y_2 can be calculated
//! in real-time on the basis of measured data on θ(t) and q_i(t)"); (84) also needs `θ̇`. Eq. (62)
//! does not need the object position. The individual `Y_i` and the `ζ` diagnostics do; they are
//! reported only when the position sensor is fitted.
//!
//! # Conventions
//!
//! Paper 001 measures `θ` **clockwise** (eq. 65: the left face's normal is `(−cos θ, sin θ)`);
//! the plant's slab faces are at `π` (left) and `0` (right) in the object frame, angle
//! counter-clockwise, so `θ = −object_angle_rad`, `θ̇ = −object_angular_velocity_rad_per_s`, and
//! `theta_d_rad` is clockwise (Table 8: 5°).
//!
//! # Diagnostics (eqs. 70–71, 79, 86, 88)
//!
//! `x = (q_1ᵀ, q_2ᵀ, x̄, ȳ, θ)ᵀ` with the paper's scaled object coordinates `x̄ = x/ρ`, `ȳ = y/ρ`,
//! `ρ = 10⁻² m` (eq. 67; the paper writes `r`), and the 4 × (n_1 + n_2 + 3) matrix `J` whose
//! transpose is eq. (71):
//!
//! ```text
//! row Q_1: ( (−1)·J_01ᵀ(cos θ, −sin θ)ᵀ,  0,  ρ cos θ, −ρ sin θ,  Y_1 )
//! row Q_2: ( 0,  J_02ᵀ(cos θ, −sin θ)ᵀ,     −ρ cos θ,  ρ sin θ, −Y_2 )
//! row R_1: ( J_01ᵀ(sin θ, cos θ)ᵀ − r_1e_1, 0, −ρ sin θ, −ρ cos θ, −l_1 )
//! row R_2: ( 0, J_02ᵀ(sin θ, cos θ)ᵀ − r_2e_2, −ρ sin θ, −ρ cos θ,  l_2 )
//! e   = (−r_1/(r_1+r_2)·e_1, r_2/(r_1+r_2)·e_2, 0, 0, 1),   e_θ = (0, …, 0, 1)
//! ```
//!
//! `zeta0 = eᵀ(I − J⁺J)e` (eq. 79; > 1.24 in Fig. 10), `zeta_e = eᵀ·P_e·e` with
//! `P_e = I − B_θ⁺B_θ`, `B_θ = (J; −e_θᵀ)`, and `zeta_theta = e_θᵀ·P_θ·e_θ` with `P_θ = I − B⁺B`,
//! `B = (J; −eᵀ)` (eqs. 86, 88; `zeta_e` ≈ 0.012 in Fig. 11).
//!
//! # Signals
//!
//! `y1_minus_y2_m`, `theta_rad`, `delta_theta_rad` (clockwise); with the position sensor also
//! `y_left_m`, `y_right_m`, `zeta0`, `zeta_e`, `zeta_theta`.

use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::model::{Object, Surface};
use handsim_plant::Model;
use nalgebra::{DMatrix, DVector, Vector2};
use serde::{Deserialize, Serialize};

use crate::baseline::check_length;
use crate::gains::{check_all, Rule};
use crate::manifold::{projected_square, with_row};
use crate::{Controller, ControllerError, Observation};

/// Paper 001 eq. (67): the length scale of the object coordinates in the diagnostics.
pub const DIAGNOSTIC_SCALE_M: f64 = 1e-2;

fn default_c() -> f64 {
    0.003
}
fn default_f_d() -> f64 {
    0.5
}
fn default_beta() -> f64 {
    5.0
}
fn default_alpha() -> f64 {
    0.03
}
fn default_theta_d() -> f64 {
    5f64.to_radians()
}

/// Gains of `paper001_pinch_grasp`, eq. (62). Defaults: Table 7.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PinchGraspGains {
    /// `c_1 = c_2 = c` (N·m·s/rad), joint damping, ≥ 0.
    #[serde(default = "default_c")]
    pub c_damping_nms_per_rad: f64,
    /// `f_d` (N), desired pinching force, > 0.
    #[serde(default = "default_f_d")]
    pub f_d_n: f64,
}

impl Default for PinchGraspGains {
    fn default() -> Self {
        Self {
            c_damping_nms_per_rad: default_c(),
            f_d_n: default_f_d(),
        }
    }
}

/// Gains of `paper001_pinch_orientation`, eq. (84). Defaults: Table 8.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PinchOrientationGains {
    #[serde(default = "default_c")]
    pub c_damping_nms_per_rad: f64,
    #[serde(default = "default_f_d")]
    pub f_d_n: f64,
    /// `β` (N/rad), orientation stiffness, ≥ 0.
    #[serde(default = "default_beta")]
    pub beta_n_per_rad: f64,
    /// `α` (N·s/rad), orientation damping, ≥ 0.
    #[serde(default = "default_alpha")]
    pub alpha_ns_per_rad: f64,
    /// `θ_d` (rad, clockwise as in the paper; Table 8: 5°).
    #[serde(default = "default_theta_d")]
    pub theta_d_rad: f64,
}

impl Default for PinchOrientationGains {
    fn default() -> Self {
        Self {
            c_damping_nms_per_rad: default_c(),
            f_d_n: default_f_d(),
            beta_n_per_rad: default_beta(),
            alpha_ns_per_rad: default_alpha(),
            theta_d_rad: default_theta_d(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Orientation {
    beta: f64,
    alpha: f64,
    theta_d: f64,
}

#[derive(Debug, Clone, Default)]
struct Last {
    y1_minus_y2: f64,
    theta: f64,
    delta_theta: f64,
    y: Option<[f64; 2]>,
    zeta0: Option<f64>,
    zeta_e: Option<f64>,
    zeta_theta: Option<f64>,
}

/// Both pinching laws; `orientation = None` is eq. (62).
pub struct Paper001Pinch {
    law: &'static str,
    model: Model,
    /// Model finger index of the paper's `i = 1` (left face) and `i = 2` (right face).
    fingers: [usize; 2],
    r: [f64; 2],
    /// `l_1, l_2`: face distances from the centre of mass.
    l: [f64; 2],
    e_sign: [f64; 2],
    c: f64,
    f_d: f64,
    orientation: Option<Orientation>,
    last: Last,
}

impl Paper001Pinch {
    fn new(
        law: &'static str,
        model: Model,
        c: f64,
        f_d: f64,
        orientation: Option<Orientation>,
    ) -> Result<Self, ControllerError> {
        let faces = match model.object() {
            Object::Slab { faces, .. } => *faces,
            _ => {
                return Err(ControllerError::Knowledge {
                    law,
                    problem: "needs a slab object (model.object.kind = \"slab\")".into(),
                })
            }
        };
        // Which finger touches which face: match the contact's face against the slab's two.
        let mut fingers = [None, None];
        for contact in model.contacts() {
            if let Surface::Face(face) = contact.surface {
                let side = if face == faces[0] { 0 } else { 1 };
                fingers[side] = Some(contact.finger);
            }
        }
        let [Some(left), Some(right)] = fingers else {
            return Err(ControllerError::Knowledge {
                law,
                problem: "needs one finger in contact with the slab's left face and one with its right face".into(),
            });
        };
        if left == right {
            return Err(ControllerError::Knowledge {
                law,
                problem: "the left and right faces must be touched by two different fingers".into(),
            });
        }
        let f = model.fingers();
        Ok(Self {
            law,
            fingers: [left, right],
            r: [f[left].tip_radius_m, f[right].tip_radius_m],
            l: [faces[0].offset_m, faces[1].offset_m],
            // e_i = (−1)^i·s_hand.
            e_sign: [-f[left].sign, f[right].sign],
            c,
            f_d,
            orientation,
            last: Last::default(),
            model,
        })
    }

    pub(crate) fn grasp(model: Model, g: &PinchGraspGains) -> Result<Self, ControllerError> {
        check_all(&[
            ("c_damping_nms_per_rad", g.c_damping_nms_per_rad, Rule::NonNegative),
            ("f_d_n", g.f_d_n, Rule::Positive),
        ])?;
        Self::new("paper001_pinch_grasp", model, g.c_damping_nms_per_rad, g.f_d_n, None)
    }

    pub(crate) fn orientation(model: Model, g: &PinchOrientationGains) -> Result<Self, ControllerError> {
        check_all(&[
            ("c_damping_nms_per_rad", g.c_damping_nms_per_rad, Rule::NonNegative),
            ("f_d_n", g.f_d_n, Rule::Positive),
            ("beta_n_per_rad", g.beta_n_per_rad, Rule::NonNegative),
            ("alpha_ns_per_rad", g.alpha_ns_per_rad, Rule::NonNegative),
            ("theta_d_rad", g.theta_d_rad, Rule::Finite),
        ])?;
        let o = Orientation {
            beta: g.beta_n_per_rad,
            alpha: g.alpha_ns_per_rad,
            theta_d: g.theta_d_rad,
        };
        Self::new(
            "paper001_pinch_orientation",
            model,
            g.c_damping_nms_per_rad,
            g.f_d_n,
            Some(o),
        )
    }
}

impl Controller for Paper001Pinch {
    fn reset(&mut self) {
        self.last = Last::default();
    }

    fn step(&mut self, obs: &Observation, torques_nm: &mut [f64]) -> Result<(), ControllerError> {
        let law = self.law;
        check_length(&self.model, obs)?;
        let (theta, theta_rate) = obs.clockwise_angle(law, self.orientation.is_some())?;
        let (sin, cos) = theta.sin_cos();

        let kin: Vec<FingerKinematics> = self
            .fingers
            .iter()
            .map(|&f| {
                let finger = &self.model.fingers()[f];
                let r = finger.dofs();
                FingerKinematics::at(finger, &obs.q_rad[r.clone()], &obs.qdot_rad_per_s[r])
            })
            .collect();
        let o = [kin[0].tip_center_in_world, kin[1].tip_center_in_world];
        let y1_minus_y2 = (o[0].x - o[1].x) * sin + (o[0].y - o[1].y) * cos;
        let (delta_theta, kappa) = match self.orientation {
            Some(p) => {
                let dt = theta - p.theta_d;
                (dt, p.alpha * theta_rate + p.beta * dt)
            }
            None => (0.0, 0.0),
        };
        let r_sum = self.r[0] + self.r[1];
        let normal = Vector2::new(cos, -sin);
        let tangent = Vector2::new(sin, cos);

        torques_nm.fill(0.0);
        // ∂Q_i/∂q_i and ∂R_i/∂q_i, kept for the diagnostics.
        let mut dq: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
        let mut dr: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
        for i in 0..2 {
            let sign_i = if i == 0 { -1.0 } else { 1.0 }; // (−1)^i, paper i = 1, 2
            let finger = &self.model.fingers()[self.fingers[i]];
            let e = self.e_sign[i];
            for m in 0..finger.dof() {
                let j = finger.first_dof + m;
                let col = kin[i].tip_jacobian_column(m);
                let rolling = col.dot(&tangent) - self.r[i] * e; // ∂R_i/∂q_im
                dq[i].push(sign_i * col.dot(&normal));
                dr[i].push(rolling);
                torques_nm[j] = -self.c * obs.qdot_rad_per_s[j] - sign_i * col.dot(&normal) * self.f_d
                    + sign_i * self.r[i] * self.f_d / r_sum * y1_minus_y2 * e
                    + sign_i * rolling * kappa;
            }
        }

        // Diagnostics need Y_1, Y_2, hence the object position.
        let mut last = Last {
            y1_minus_y2,
            theta,
            delta_theta,
            ..Last::default()
        };
        if let Some(p) = obs.object_position_m {
            let y = [0, 1].map(|i| (o[i].x - p[0]) * sin + (o[i].y - p[1]) * cos);
            let (n1, n2) = (dq[0].len(), dq[1].len());
            let n = n1 + n2 + 3;
            let rho = DIAGNOSTIC_SCALE_M;
            let mut jac = DMatrix::zeros(4, n);
            for m in 0..n1 {
                jac[(0, m)] = dq[0][m];
                jac[(2, m)] = dr[0][m];
            }
            for m in 0..n2 {
                jac[(1, n1 + m)] = dq[1][m];
                jac[(3, n1 + m)] = dr[1][m];
            }
            let (xs, ys, ts) = (n1 + n2, n1 + n2 + 1, n1 + n2 + 2);
            jac[(0, xs)] = rho * cos;
            jac[(0, ys)] = -rho * sin;
            jac[(0, ts)] = y[0];
            jac[(1, xs)] = -rho * cos;
            jac[(1, ys)] = rho * sin;
            jac[(1, ts)] = -y[1];
            for row in [2, 3] {
                jac[(row, xs)] = -rho * sin;
                jac[(row, ys)] = -rho * cos;
            }
            jac[(2, ts)] = -self.l[0];
            jac[(3, ts)] = self.l[1];
            let mut e = DVector::zeros(n);
            for m in 0..n1 {
                e[m] = -self.r[0] / r_sum * self.e_sign[0];
            }
            for m in 0..n2 {
                e[n1 + m] = self.r[1] / r_sum * self.e_sign[1];
            }
            e[ts] = 1.0;
            let mut e_theta = DVector::zeros(n);
            e_theta[ts] = 1.0;
            last.y = Some(y);
            last.zeta0 = projected_square(&jac, &e);
            last.zeta_e = projected_square(&with_row(&jac, &(-&e_theta)), &e);
            last.zeta_theta = projected_square(&with_row(&jac, &(-&e)), &e_theta);
        }
        self.last = last;
        Ok(())
    }

    fn signals(&self) -> Vec<(&'static str, f64)> {
        let l = &self.last;
        let mut out = vec![
            ("y1_minus_y2_m", l.y1_minus_y2),
            ("theta_rad", l.theta),
            ("delta_theta_rad", l.delta_theta),
        ];
        if let Some(y) = l.y {
            out.extend([("y_left_m", y[0]), ("y_right_m", y[1])]);
        }
        for (name, v) in [("zeta0", l.zeta0), ("zeta_e", l.zeta_e), ("zeta_theta", l.zeta_theta)] {
            if let Some(v) = v {
                out.push((name, v));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    //! Eqs. (62) and (84) at one state against the paper's formulas written out here, the
    //! gradients of `Q_i`, `R_i` (eq. 65) by central differences, the diagnostics with an SVD
    //! pseudo-inverse, and against Figs. 10–11 (`ζ_0 > 1.24`, `ζ_e ≈ 0.012`).

    use super::*;
    use crate::testkit::*;
    use crate::{build, ControllerSpec};
    use handsim_plant::InitialSpec;
    use std::f64::consts::PI;

    const L: [f64; 2] = [0.04, 0.04];
    const R: f64 = 0.010;
    const FACE: f64 = 0.015;
    const QDOT: [f64; 4] = [0.3, -0.5, 0.7, 0.2];
    const P: [f64; 2] = [0.035, 0.060];

    fn q_table6() -> Vec<f64> {
        [55.4469f64, 89.3554, 58.0387, 83.1619]
            .iter()
            .map(|d| d.to_radians())
            .collect()
    }
    fn o(i: usize, q: &[f64]) -> [f64; 2] {
        if i == 0 {
            tip(&L, [0.0, 0.0], true, q)
        } else {
            tip(&L, [0.07, 0.0], false, q)
        }
    }
    fn pm(i: usize) -> f64 {
        if i == 0 {
            -1.0
        } else {
            1.0
        }
    }
    /// Eq. (65): `Q_i` and `R_i` (without `c_0i`) of finger `i` at `(q_i, x, y, θ)`.
    fn q_i(i: usize, q: &[f64], x: f64, y: f64, th: f64) -> f64 {
        let o = o(i, q);
        pm(i) * ((o[0] - x) * th.cos() - (o[1] - y) * th.sin()) - R - FACE
    }
    fn y_i(i: usize, q: &[f64], x: f64, y: f64, th: f64) -> f64 {
        let o = o(i, q);
        (o[0] - x) * th.sin() + (o[1] - y) * th.cos()
    }
    fn r_i(i: usize, q: &[f64], x: f64, y: f64, th: f64) -> f64 {
        y_i(i, q, x, y, th) + R * (PI - pm(i) * th - q[0] - q[1])
    }

    /// Eq. (84) (`orientation = None`: eq. 62), θ and θ̇ in the paper's convention.
    fn reference(q: &[f64], th: f64, th_rate: f64, c: f64, f_d: f64, orientation: Option<[f64; 3]>) -> Vec<f64> {
        let y12 = {
            let (a, b) = (o(0, &q[..2]), o(1, &q[2..]));
            (a[0] - b[0]) * th.sin() + (a[1] - b[1]) * th.cos()
        };
        let kappa = orientation.map_or(0.0, |[beta, alpha, th_d]| alpha * th_rate + beta * (th - th_d));
        let mut tau = Vec::new();
        for i in 0..2 {
            let qi = &q[2 * i..2 * i + 2];
            let j = jacobian(|q| o(i, q), qi);
            let normal = jt(&j, [th.cos(), -th.sin()]);
            let rolling: Vec<f64> = jt(&j, [th.sin(), th.cos()]).iter().map(|v| v - R).collect();
            // Eq. (65) holds for the written-out constraints.
            let dq = gradient(|q| q_i(i, q, P[0], P[1], th), qi);
            let dr = gradient(|q| r_i(i, q, P[0], P[1], th), qi);
            assert_close(
                &dq,
                &normal.iter().map(|v| pm(i) * v).collect::<Vec<_>>(),
                1e-7,
                "∂Q_i/∂q_i",
            );
            assert_close(&dr, &rolling, 1e-7, "∂R_i/∂q_i");
            for m in 0..2 {
                tau.push(
                    -c * QDOT[2 * i + m] - pm(i) * normal[m] * f_d
                        + pm(i) * R * f_d / (2.0 * R) * y12
                        + pm(i) * rolling[m] * kappa,
                );
            }
        }
        tau
    }

    fn obs(q: &[f64], theta_plant: Option<f64>, rate_plant: Option<f64>, position: bool) -> Observation {
        let mut o = observation(q, &QDOT);
        o.object_angle_rad = theta_plant;
        o.object_angular_velocity_rad_per_s = rate_plant;
        o.object_position_m = position.then_some(P);
        o
    }

    #[test]
    fn grasp_torque_is_eq_62() {
        let q = vec![0.95, 1.5, 1.0, 1.45];
        let g = PinchGraspGains {
            c_damping_nms_per_rad: 0.004,
            f_d_n: 0.7,
        };
        let mut c = build(
            &ControllerSpec::Paper001PinchGrasp(g),
            &paper001_pinch_model(),
            &InitialSpec::default(),
        )
        .unwrap();
        let tau = torques(c.as_mut(), &obs(&q, Some(-0.05), None, false)).unwrap();
        assert_close(&tau, &reference(&q, 0.05, 0.0, 0.004, 0.7, None), 1e-6, "eq. 62");
        let (a, b) = (o(0, &q[..2]), o(1, &q[2..]));
        let y12 = (a[0] - b[0]) * 0.05f64.sin() + (a[1] - b[1]) * 0.05f64.cos();
        assert!((signal(c.as_ref(), "y1_minus_y2_m") - y12).abs() < 1e-12);
        // Without the position sensor there are no Y_i and no ζ.
        assert!(!has_signal(c.as_ref(), "zeta0") && !has_signal(c.as_ref(), "y_left_m"));
        // The wrong angle convention gives another torque (the test can fail).
        assert!(tau
            .iter()
            .zip(reference(&q, -0.05, 0.0, 0.004, 0.7, None))
            .any(|(a, b)| (a - b).abs() > 1e-5));
    }

    #[test]
    fn orientation_torque_is_eq_84() {
        let q = vec![0.95, 1.5, 1.0, 1.45];
        let g = PinchOrientationGains {
            c_damping_nms_per_rad: 0.004,
            f_d_n: 0.7,
            beta_n_per_rad: 4.0,
            alpha_ns_per_rad: 0.05,
            theta_d_rad: 0.1,
        };
        let mut c = build(
            &ControllerSpec::Paper001PinchOrientation(g),
            &paper001_pinch_model(),
            &InitialSpec::default(),
        )
        .unwrap();
        let tau = torques(c.as_mut(), &obs(&q, Some(-0.05), Some(0.8), true)).unwrap();
        let expected = reference(&q, 0.05, -0.8, 0.004, 0.7, Some([4.0, 0.05, 0.1]));
        assert_close(&tau, &expected, 1e-6, "eq. 84");
        assert!((signal(c.as_ref(), "delta_theta_rad") - (0.05 - 0.1)).abs() < 1e-15);
        for (i, side) in ["left", "right"].iter().enumerate() {
            let qi = &q[2 * i..2 * i + 2];
            let y = y_i(i, qi, P[0], P[1], 0.05);
            assert!((signal(c.as_ref(), &format!("y_{side}_m")) - y).abs() < 1e-12);
        }
    }

    fn projected(a: &DMatrix<f64>, v: &DVector<f64>) -> f64 {
        let pinv = a.clone().pseudo_inverse(1e-12).unwrap();
        let p = DMatrix::identity(a.ncols(), a.ncols()) - pinv * a;
        (v.transpose() * p * v)[(0, 0)]
    }

    #[test]
    fn diagnostics_match_the_projectors_and_figs_10_11() {
        let q = q_table6();
        let mut c = build(
            &ControllerSpec::Paper001PinchOrientation(Default::default()),
            &paper001_pinch_model(),
            &InitialSpec::default(),
        )
        .unwrap();
        torques(c.as_mut(), &obs(&q, Some(0.0), Some(0.0), true)).unwrap();
        // Table 6: both tips on the faces, Y_1 − Y_2 = −3 mm.
        for i in 0..2 {
            assert!(q_i(i, &q[2 * i..2 * i + 2], P[0], P[1], 0.0).abs() < 1e-6);
        }
        assert!((signal(c.as_ref(), "y1_minus_y2_m") + 0.003).abs() < 1e-6);
        // J: rows Q_1, Q_2, R_1, R_2 over x = (q_1, q_2, x/ρ, y/ρ, θ), by central differences.
        let rho = DIAGNOSTIC_SCALE_M;
        type Row<'a> = &'a dyn Fn(&[f64]) -> f64;
        let rows: [Row; 4] = [
            &|x| q_i(0, &x[0..2], rho * x[4], rho * x[5], x[6]),
            &|x| q_i(1, &x[2..4], rho * x[4], rho * x[5], x[6]),
            &|x| r_i(0, &x[0..2], rho * x[4], rho * x[5], x[6]),
            &|x| r_i(1, &x[2..4], rho * x[4], rho * x[5], x[6]),
        ];
        let mut x = q.clone();
        x.extend([P[0] / rho, P[1] / rho, 0.0]);
        let grads: Vec<Vec<f64>> = rows.iter().map(|f| gradient(f, &x)).collect();
        let j = DMatrix::from_fn(4, 7, |r, k| grads[r][k]);
        let h = 0.5; // r_1/(r_1 + r_2)
        let e = DVector::from_row_slice(&[-h, -h, h, h, 0.0, 0.0, 1.0]);
        let e_theta = DVector::from_row_slice(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let zeta0 = projected(&j, &e);
        let zeta_e = projected(&with_row(&j, &(-&e_theta)), &e);
        let zeta_theta = projected(&with_row(&j, &(-&e)), &e_theta);
        assert!((signal(c.as_ref(), "zeta0") - zeta0).abs() < 1e-6, "{zeta0}");
        assert!((signal(c.as_ref(), "zeta_e") - zeta_e).abs() < 1e-6, "{zeta_e}");
        assert!(
            (signal(c.as_ref(), "zeta_theta") - zeta_theta).abs() < 1e-6,
            "{zeta_theta}"
        );
        // Fig. 10: ζ_0 > 1.24; Fig. 11: ζ_e around 0.012, about 1/100 of ζ_0.
        assert!((1.24..1.26).contains(&zeta0), "ζ0 = {zeta0}");
        assert!((0.010..0.014).contains(&zeta_e), "ζe = {zeta_e}");
    }

    #[test]
    fn angle_sensors_are_required_position_is_not() {
        let q = q_table6();
        let grasp = ControllerSpec::Paper001PinchGrasp(Default::default());
        let orient = ControllerSpec::Paper001PinchOrientation(Default::default());
        for spec in [&grasp, &orient] {
            let mut c = build(spec, &paper001_pinch_model(), &InitialSpec::default()).unwrap();
            let e = torques(c.as_mut(), &obs(&q, None, Some(0.0), true)).unwrap_err();
            assert!(
                matches!(
                    e,
                    ControllerError::MissingSensor {
                        sensor: "object angle",
                        ..
                    }
                ),
                "{e}"
            );
        }
        let mut c = build(&grasp, &paper001_pinch_model(), &InitialSpec::default()).unwrap();
        assert!(torques(c.as_mut(), &obs(&q, Some(0.0), None, false)).is_ok());
        let mut c = build(&orient, &paper001_pinch_model(), &InitialSpec::default()).unwrap();
        let e = torques(c.as_mut(), &obs(&q, Some(0.0), None, true)).unwrap_err();
        assert!(
            matches!(
                e,
                ControllerError::MissingSensor {
                    law: "paper001_pinch_orientation",
                    sensor: "object angular velocity"
                }
            ),
            "{e}"
        );
        // The torque itself does not depend on the position sensor.
        let mut a = build(&orient, &paper001_pinch_model(), &InitialSpec::default()).unwrap();
        let mut b = build(&orient, &paper001_pinch_model(), &InitialSpec::default()).unwrap();
        assert_eq!(
            torques(a.as_mut(), &obs(&q, Some(0.02), Some(0.1), true)).unwrap(),
            torques(b.as_mut(), &obs(&q, Some(0.02), Some(0.1), false)).unwrap()
        );
    }

    #[test]
    fn fingers_are_matched_to_faces_not_to_model_order() {
        let q = vec![0.95, 1.5, 1.0, 1.45];
        let mut swapped = paper001_pinch_model();
        swapped.fingers.swap(0, 1);
        let spec = ControllerSpec::Paper001PinchGrasp(Default::default());
        let mut a = build(&spec, &paper001_pinch_model(), &InitialSpec::default()).unwrap();
        let mut b = build(&spec, &swapped, &InitialSpec::default()).unwrap();
        let ta = torques(a.as_mut(), &obs(&q, Some(-0.05), None, false)).unwrap();
        let q_swapped = [q[2], q[3], q[0], q[1]];
        let mut o = obs(&q_swapped, Some(-0.05), None, false);
        o.qdot_rad_per_s = vec![QDOT[2], QDOT[3], QDOT[0], QDOT[1]];
        let tb = torques(b.as_mut(), &o).unwrap();
        assert_close(&[tb[2], tb[3], tb[0], tb[1]], &ta, 1e-12, "swapped model order");
    }

    #[test]
    fn gain_errors_name_the_key() {
        let model = paper001_pinch_model();
        let d = PinchOrientationGains::default();
        let cases = [
            (
                PinchOrientationGains {
                    c_damping_nms_per_rad: f64::NAN,
                    ..d.clone()
                },
                "c_damping_nms_per_rad",
            ),
            (
                PinchOrientationGains {
                    f_d_n: -0.5,
                    ..d.clone()
                },
                "f_d_n",
            ),
            (
                PinchOrientationGains {
                    beta_n_per_rad: -5.0,
                    ..d.clone()
                },
                "beta_n_per_rad",
            ),
            (
                PinchOrientationGains {
                    alpha_ns_per_rad: -0.03,
                    ..d.clone()
                },
                "alpha_ns_per_rad",
            ),
            (
                PinchOrientationGains {
                    theta_d_rad: f64::NAN,
                    ..d.clone()
                },
                "theta_d_rad",
            ),
        ];
        for (g, key) in cases {
            let err = build(
                &ControllerSpec::Paper001PinchOrientation(g),
                &model,
                &InitialSpec::default(),
            )
            .err()
            .unwrap();
            assert!(
                matches!(&err, ControllerError::Gains { key: k, .. } if k == key),
                "{err}"
            );
            assert!(err.to_string().contains(&format!("controller.{key}")), "{err}");
        }
        let err = build(
            &ControllerSpec::Paper001PinchGrasp(Default::default()),
            &paper001_pivot_model(),
            &InitialSpec::default(),
        )
        .err()
        .unwrap();
        assert!(err.to_string().contains("slab"), "{err}");
        let mut one_face = paper001_pinch_model();
        one_face.contacts.pop();
        let err = build(
            &ControllerSpec::Paper001PinchGrasp(Default::default()),
            &one_face,
            &InitialSpec::default(),
        )
        .err()
        .unwrap();
        assert!(err.to_string().contains("right face"), "{err}");
    }
}
