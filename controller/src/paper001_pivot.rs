//! Paper 001 §2–4 (Arimoto, Bae, Hashiguchi & Ozawa 2004): one redundant finger with a rigid
//! hemispherical tip rolling on the flat face of an object pivoted at `O_m = (x_m, y_m)`.
//!
//! | `law` | paper | what it does |
//! |---|---|---|
//! | `paper001_pivot_stop` | eq. (16), Table 3, Figs. 4–5 | push with `f_d`, stop the rotation (`Y → 0`) |
//! | `paper001_pivot_posture` | eq. (11), Table 4, Figs. 6–8 | the same, and turn the object to `θ_d` |
//!
//! ```text
//! (16)  u = −C·q̇ − (∂Q/∂q)ᵀ·f_d − f_d·Y·e
//! (11)  u = −C·q̇ − (∂Q/∂q)ᵀ·f_d − f_d·Y·e − (∂R/∂q)ᵀ·(β·Δθ + α·θ̇),   Δθ = θ − θ_d
//!
//! Q = −(r + l) + (x_m − x_0)·cos θ − (y_m − y_0)·sin θ        (eq. 2, = 0 in contact)
//! Y = (x_0 − x_m)·sin θ + (y_0 − y_m)·cos θ                    (eq. 4)
//! ∂Q/∂q = −(cos θ, −sin θ)·J_0,   ∂R/∂q = (sin θ, cos θ)·J_0 − r·eᵀ,
//! ∂Q/∂θ = Y,   ∂R/∂θ = −l                                     (eq. 9)
//! ```
//!
//! `C = c·I`, `(x_0, y_0)` the tip centre and `J_0` its Jacobian from the controller's own
//! kinematic model, `r` the tip radius and `l` the face distance (`face_distance_m`) and the pivot
//! from the controller's model of the object.
//!
//! # What is measured
//!
//! Joint angles and velocities, and the object angle (vision, "if a vision sensor can detect
//! the rotation angle θ(t)"): `Y` needs `θ`, so both laws need the angle sensor; eq. (11) also
//! needs the angular velocity. The pivot position is the controller's model knowledge.
//!
//! # Conventions
//!
//! Paper 001 measures `θ` **clockwise**: in eq. (2) the face's outward normal is
//! `(−cos θ, sin θ)`. The plant's angle is counter-clockwise and its face normal at plant angle
//! `θ_plant` has the world angle `face_normal_angle_rad + θ_plant`. The geometry above uses
//! `θ_face = π − face_normal_angle_rad − θ_plant` (so that the normal is `(−cos θ_face, sin θ_face)`
//! for any modelled face direction; `= −θ_plant` for the paper's face, angle π), and the posture
//! error uses the object rotation in the paper's sense, `θ = −θ_plant`, `θ̇ = −θ̇_plant`;
//! `theta_d_rad` is clockwise (Table 4: 5°). `e` is the gradient of `−φ` in joint space
//! (`φ = π + θ − qᵀe`, eq. 4): `(1, 1, 1)` for the paper's mirrored finger; for any finger
//! `e = −s_hand·(1, …, 1)` (the tip body's angle is `β_b + s_hand·Σq`), which is what keeps
//! `R = −c_0 + Y + φ·r` the plant's rolling constraint.
//!
//! # Diagnostics (stability on a manifold, §3–4)
//!
//! With `x = (qᵀ, θ)ᵀ`, `J = ((∂R/∂x)ᵀ, (∂Q/∂x)ᵀ)ᵀ` (eq. 20), `ē = (eᵀ, −1)ᵀ`,
//! `e_θ = (0, …, 0, 1)ᵀ`:
//!
//! * `xi0 = ēᵀ·(I − J⁺J)·ē` (eqs. 27, 46; ≈ 1.4 in Fig. 5),
//! * `xi_e = ēᵀ·P_e·ē`, `P_e = I − A_θ⁺A_θ`, `A_θ = (J; −e_θᵀ)` (eqs. 51, 52, 56),
//! * `xi_theta = e_θᵀ·P_θ·e_θ`, `P_θ = I − A⁺A`, `A = (J; −ēᵀ)` (eqs. 22, 50, 56).
//!
//! `J⁺ = Jᵀ(JJᵀ)⁻¹`; a diagnostic is left out of the signals when its matrix is degenerate.
//!
//! # Signals
//!
//! `y_m` (`Y`), `q_gap_m` (`Q` from the controller's model; ≈ 0 while the model matches),
//! `theta_rad`, `delta_theta_rad` (clockwise), `xi0`, `xi_e`, `xi_theta`.

use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::model::Object;
use handsim_plant::Model;
use nalgebra::{DMatrix, DVector, Vector2};
use serde::{Deserialize, Serialize};

use crate::baseline::check_length;
use crate::gains::{check_all, Rule};
use crate::manifold::{projected_square, with_row};
use crate::{Controller, ControllerError, Observation};

fn default_c() -> f64 {
    0.003
}
fn default_f_d() -> f64 {
    0.5
}
fn default_beta() -> f64 {
    3.0
}
fn default_alpha() -> f64 {
    0.03
}
fn default_theta_d() -> f64 {
    5f64.to_radians()
}

/// Gains of `paper001_pivot_stop`, eq. (16). Defaults: Table 3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PivotStopGains {
    /// `c` (N·m·s/rad), joint damping `C = c·I`, ≥ 0.
    #[serde(default = "default_c")]
    pub c_damping_nms_per_rad: f64,
    /// `f_d` (N), desired pushing force, > 0.
    #[serde(default = "default_f_d")]
    pub f_d_n: f64,
}

impl Default for PivotStopGains {
    fn default() -> Self {
        Self {
            c_damping_nms_per_rad: default_c(),
            f_d_n: default_f_d(),
        }
    }
}

/// Gains of `paper001_pivot_posture`, eq. (11). Defaults: Table 4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PivotPostureGains {
    #[serde(default = "default_c")]
    pub c_damping_nms_per_rad: f64,
    #[serde(default = "default_f_d")]
    pub f_d_n: f64,
    /// `β` (N/rad), posture stiffness, ≥ 0.
    #[serde(default = "default_beta")]
    pub beta_n_per_rad: f64,
    /// `α` (N·s/rad), posture damping, ≥ 0.
    #[serde(default = "default_alpha")]
    pub alpha_ns_per_rad: f64,
    /// `θ_d` (rad, clockwise as in the paper; Table 4: 5°).
    #[serde(default = "default_theta_d")]
    pub theta_d_rad: f64,
}

impl Default for PivotPostureGains {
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
struct Posture {
    beta: f64,
    alpha: f64,
    theta_d: f64,
}

#[derive(Debug, Clone, Default)]
struct Last {
    y: f64,
    q_gap: f64,
    theta: f64,
    delta_theta: f64,
    xi0: Option<f64>,
    xi_e: Option<f64>,
    xi_theta: Option<f64>,
}

/// Both pivoted-object laws; `posture = None` is eq. (16).
pub struct Paper001Pivot {
    law: &'static str,
    model: Model,
    finger: usize,
    r: f64,
    l: f64,
    pivot: Vector2<f64>,
    face_normal_angle: f64,
    e_sign: f64,
    c: f64,
    f_d: f64,
    posture: Option<Posture>,
    last: Last,
}

impl Paper001Pivot {
    fn new(
        law: &'static str,
        model: Model,
        c: f64,
        f_d: f64,
        posture: Option<Posture>,
    ) -> Result<Self, ControllerError> {
        let (pivot, face) = match model.object() {
            Object::Pivoted {
                pivot_in_world, face, ..
            } => (*pivot_in_world, *face),
            _ => {
                return Err(ControllerError::Knowledge {
                    law,
                    problem: "needs a pivoted object (model.object.kind = \"pivoted\")".into(),
                })
            }
        };
        if model.contacts().len() != 1 {
            return Err(ControllerError::Knowledge {
                law,
                problem: format!(
                    "needs exactly one finger in contact with the face, the model has {} contacts",
                    model.contacts().len()
                ),
            });
        }
        let finger = model.contacts()[0].finger;
        let f = &model.fingers()[finger];
        Ok(Self {
            law,
            finger,
            r: f.tip_radius_m,
            l: face.offset_m,
            pivot,
            face_normal_angle: face.normal_in_object.y.atan2(face.normal_in_object.x),
            e_sign: -f.sign,
            c,
            f_d,
            posture,
            last: Last::default(),
            model,
        })
    }

    pub(crate) fn stop(model: Model, g: &PivotStopGains) -> Result<Self, ControllerError> {
        check_all(&[
            ("c_damping_nms_per_rad", g.c_damping_nms_per_rad, Rule::NonNegative),
            ("f_d_n", g.f_d_n, Rule::Positive),
        ])?;
        Self::new("paper001_pivot_stop", model, g.c_damping_nms_per_rad, g.f_d_n, None)
    }

    pub(crate) fn posture(model: Model, g: &PivotPostureGains) -> Result<Self, ControllerError> {
        check_all(&[
            ("c_damping_nms_per_rad", g.c_damping_nms_per_rad, Rule::NonNegative),
            ("f_d_n", g.f_d_n, Rule::Positive),
            ("beta_n_per_rad", g.beta_n_per_rad, Rule::NonNegative),
            ("alpha_ns_per_rad", g.alpha_ns_per_rad, Rule::NonNegative),
            ("theta_d_rad", g.theta_d_rad, Rule::Finite),
        ])?;
        let posture = Posture {
            beta: g.beta_n_per_rad,
            alpha: g.alpha_ns_per_rad,
            theta_d: g.theta_d_rad,
        };
        Self::new(
            "paper001_pivot_posture",
            model,
            g.c_damping_nms_per_rad,
            g.f_d_n,
            Some(posture),
        )
    }
}

impl Controller for Paper001Pivot {
    fn reset(&mut self) {
        self.last = Last::default();
    }

    fn step(&mut self, obs: &Observation, torques_nm: &mut [f64]) -> Result<(), ControllerError> {
        let law = self.law;
        check_length(&self.model, obs)?;
        let (theta, theta_rate) = obs.clockwise_angle(law, self.posture.is_some())?;
        let th = std::f64::consts::PI - self.face_normal_angle + theta; // θ of eqs. (2)–(9)
        let (sin, cos) = th.sin_cos();

        let finger = &self.model.fingers()[self.finger];
        let dofs = finger.dofs();
        let kin = FingerKinematics::at(finger, &obs.q_rad[dofs.clone()], &obs.qdot_rad_per_s[dofs.clone()]);
        let o = kin.tip_center_in_world;
        let (xm, ym) = (self.pivot.x, self.pivot.y);
        let y = (o.x - xm) * sin + (o.y - ym) * cos;
        let q_gap = -(self.r + self.l) + (xm - o.x) * cos - (ym - o.y) * sin;
        let n = finger.dof();
        let e = self.e_sign;
        let mut dq = DVector::zeros(n); // ∂Q/∂q
        let mut dr = DVector::zeros(n); // ∂R/∂q
        for m in 0..n {
            let col = kin.tip_jacobian_column(m);
            dq[m] = -(cos * col.x - sin * col.y);
            dr[m] = sin * col.x + cos * col.y - self.r * e;
        }
        let (delta_theta, kappa) = match self.posture {
            Some(p) => {
                let dt = theta - p.theta_d;
                (dt, p.beta * dt + p.alpha * theta_rate)
            }
            None => (0.0, 0.0),
        };
        torques_nm.fill(0.0);
        for m in 0..n {
            let j = finger.first_dof + m;
            torques_nm[j] = -self.c * obs.qdot_rad_per_s[j] - dq[m] * self.f_d - self.f_d * y * e - dr[m] * kappa;
        }

        // Diagnostics on x = (q, θ).
        let mut jac = DMatrix::zeros(2, n + 1);
        for m in 0..n {
            jac[(0, m)] = dr[m];
            jac[(1, m)] = dq[m];
        }
        jac[(0, n)] = -self.l;
        jac[(1, n)] = y;
        let mut e_bar = DVector::from_element(n + 1, e);
        e_bar[n] = -1.0;
        let mut e_theta = DVector::zeros(n + 1);
        e_theta[n] = 1.0;
        let a = with_row(&jac, &(-&e_bar));
        let a_theta = with_row(&jac, &(-&e_theta));
        self.last = Last {
            y,
            q_gap,
            theta,
            delta_theta,
            xi0: projected_square(&jac, &e_bar),
            xi_e: projected_square(&a_theta, &e_bar),
            xi_theta: projected_square(&a, &e_theta),
        };
        Ok(())
    }

    fn signals(&self) -> Vec<(&'static str, f64)> {
        let l = &self.last;
        let mut out = vec![
            ("y_m", l.y),
            ("q_gap_m", l.q_gap),
            ("theta_rad", l.theta),
            ("delta_theta_rad", l.delta_theta),
        ];
        for (name, v) in [("xi0", l.xi0), ("xi_e", l.xi_e), ("xi_theta", l.xi_theta)] {
            if let Some(v) = v {
                out.push((name, v));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    //! Eqs. (16) and (11) at one state against the paper's formulas written out here; the
    //! gradients of `Q` and `R` by central differences of eqs. (2), (4), (5); the diagnostics
    //! with an SVD pseudo-inverse, and against the paper's Fig. 5 (`ξ_0 ≈ 1.4`).

    use super::*;
    use crate::testkit::*;
    use crate::{build, ControllerSpec};
    use handsim_plant::InitialSpec;
    use std::f64::consts::PI;

    const L: [f64; 3] = [0.04, 0.04, 0.04];
    const R: f64 = 0.010;
    const FACE: f64 = 0.015;
    const PIVOT: [f64; 2] = [0.032, 0.080];
    const QDOT: [f64; 3] = [0.4, -0.3, 0.9];

    /// Table 2 posture.
    fn q_table2() -> Vec<f64> {
        [45.0f64, 41.7508, 73.0979].iter().map(|d| d.to_radians()).collect()
    }

    fn o(q: &[f64]) -> [f64; 2] {
        tip(&L, [0.0, 0.0], true, q)
    }
    /// Eq. (2).
    fn q_gap(q: &[f64], th: f64) -> f64 {
        let o = o(q);
        -(R + FACE) + (PIVOT[0] - o[0]) * th.cos() - (PIVOT[1] - o[1]) * th.sin()
    }
    /// Eq. (4).
    fn y_of(q: &[f64], th: f64) -> f64 {
        let o = o(q);
        (o[0] - PIVOT[0]) * th.sin() + (o[1] - PIVOT[1]) * th.cos()
    }
    /// Eq. (5) without the constant: `R = Y + φ·r`, `φ = π + θ − Σq`.
    fn rolling(q: &[f64], th: f64) -> f64 {
        y_of(q, th) + (PI + th - q.iter().sum::<f64>()) * R
    }

    /// Eq. (11) (`posture = None`: eq. 16), θ and θ̇ in the paper's convention.
    fn reference(q: &[f64], th: f64, th_rate: f64, c: f64, f_d: f64, posture: Option<[f64; 3]>) -> Vec<f64> {
        let dq = gradient(|q| q_gap(q, th), q);
        let dr = gradient(|q| rolling(q, th), q);
        // Eq. (9) holds for the written-out constraints.
        let j = jacobian(o, q);
        let dq9 = jt(&j, [-th.cos(), th.sin()]);
        let dr9: Vec<f64> = jt(&j, [th.sin(), th.cos()]).iter().map(|v| v - R).collect();
        assert_close(&dq, &dq9, 1e-7, "∂Q/∂q vs eq. 9");
        assert_close(&dr, &dr9, 1e-7, "∂R/∂q vs eq. 9");
        let y = y_of(q, th);
        let kappa = posture.map_or(0.0, |[beta, alpha, th_d]| beta * (th - th_d) + alpha * th_rate);
        (0..3)
            .map(|m| -c * QDOT[m] - dq[m] * f_d - f_d * y - dr[m] * kappa)
            .collect()
    }

    fn obs(q: &[f64], theta_plant: Option<f64>, rate_plant: Option<f64>) -> Observation {
        let mut o = observation(q, &QDOT);
        o.object_angle_rad = theta_plant;
        o.object_angular_velocity_rad_per_s = rate_plant;
        o.object_position_m = Some(PIVOT);
        o
    }

    #[test]
    fn stop_torque_is_eq_16() {
        let q = vec![0.8, 0.7, 1.2];
        let g = PivotStopGains {
            c_damping_nms_per_rad: 0.004,
            f_d_n: 0.7,
        };
        let mut c = build(
            &ControllerSpec::Paper001PivotStop(g),
            &paper001_pivot_model(),
            &InitialSpec::default(),
        )
        .unwrap();
        // Plant angle −0.1 (counter-clockwise) = paper θ = +0.1 (clockwise).
        let tau = torques(c.as_mut(), &obs(&q, Some(-0.1), None)).unwrap();
        assert_close(&tau, &reference(&q, 0.1, 0.0, 0.004, 0.7, None), 1e-6, "eq. 16");
        assert!((signal(c.as_ref(), "y_m") - y_of(&q, 0.1)).abs() < 1e-12);
        assert!((signal(c.as_ref(), "q_gap_m") - q_gap(&q, 0.1)).abs() < 1e-12);
        assert!((signal(c.as_ref(), "theta_rad") - 0.1).abs() < 1e-15);
        // With the wrong angle convention the torque would differ (the test can fail).
        assert!(tau
            .iter()
            .zip(reference(&q, -0.1, 0.0, 0.004, 0.7, None))
            .any(|(a, b)| (a - b).abs() > 1e-4));
    }

    #[test]
    fn posture_torque_is_eq_11() {
        let q = vec![0.8, 0.7, 1.2];
        let g = PivotPostureGains {
            c_damping_nms_per_rad: 0.004,
            f_d_n: 0.7,
            beta_n_per_rad: 2.5,
            alpha_ns_per_rad: 0.05,
            theta_d_rad: 0.2,
        };
        let mut c = build(
            &ControllerSpec::Paper001PivotPosture(g),
            &paper001_pivot_model(),
            &InitialSpec::default(),
        )
        .unwrap();
        let tau = torques(c.as_mut(), &obs(&q, Some(-0.1), Some(0.6))).unwrap();
        let expected = reference(&q, 0.1, -0.6, 0.004, 0.7, Some([2.5, 0.05, 0.2]));
        assert_close(&tau, &expected, 1e-6, "eq. 11");
        assert!((signal(c.as_ref(), "delta_theta_rad") - (0.1 - 0.2)).abs() < 1e-15);
    }

    /// `vᵀ(I − A⁺A)v` with an SVD pseudo-inverse.
    fn projected(a: &DMatrix<f64>, v: &DVector<f64>) -> f64 {
        let pinv = a.clone().pseudo_inverse(1e-12).unwrap();
        let p = DMatrix::identity(a.ncols(), a.ncols()) - pinv * a;
        (v.transpose() * p * v)[(0, 0)]
    }

    #[test]
    fn diagnostics_match_the_projectors_and_fig_5() {
        let q = q_table2();
        let mut c = build(
            &ControllerSpec::Paper001PivotStop(Default::default()),
            &paper001_pivot_model(),
            &InitialSpec::default(),
        )
        .unwrap();
        torques(c.as_mut(), &obs(&q, Some(0.0), None)).unwrap();
        // Table 2's state is in contact with Y(0) = 2 mm.
        assert!(q_gap(&q, 0.0).abs() < 1e-6);
        assert!((signal(c.as_ref(), "y_m") - 0.002).abs() < 1e-6);
        // J = (∂R/∂x; ∂Q/∂x) over x = (q, θ), from the written-out constraints.
        let x_grad = |f: &dyn Fn(&[f64], f64) -> f64| {
            let mut x = q.clone();
            x.push(0.0);
            gradient(|x| f(&x[..3], x[3]), &x)
        };
        let dr = x_grad(&rolling);
        let dq = x_grad(&q_gap);
        assert!((dr[3] + FACE).abs() < 1e-6, "∂R/∂θ = −l on the manifold: {}", dr[3]);
        let j = DMatrix::from_fn(2, 4, |r, k| if r == 0 { dr[k] } else { dq[k] });
        let e = DVector::from_row_slice(&[1.0, 1.0, 1.0, -1.0]);
        let e_theta = DVector::from_row_slice(&[0.0, 0.0, 0.0, 1.0]);
        let xi0 = projected(&j, &e);
        let xi_e = projected(&with_row(&j, &(-&e_theta)), &e);
        let xi_theta = projected(&with_row(&j, &(-&e)), &e_theta);
        assert!((signal(c.as_ref(), "xi0") - xi0).abs() < 1e-6, "{xi0}");
        assert!((signal(c.as_ref(), "xi_e") - xi_e).abs() < 1e-6, "{xi_e}");
        assert!((signal(c.as_ref(), "xi_theta") - xi_theta).abs() < 1e-6, "{xi_theta}");
        // Paper 001 Fig. 5: ξ_0 stays around 1.4.
        assert!((1.35..1.45).contains(&xi0), "ξ0 = {xi0}");
        // ξ_e is "fairly smaller than ξ_0" (Fig. 8).
        assert!(xi_e < 0.2 * xi0, "ξe = {xi_e}");
    }

    #[test]
    fn angle_sensors_are_required() {
        let q = q_table2();
        let stop = ControllerSpec::Paper001PivotStop(Default::default());
        let posture = ControllerSpec::Paper001PivotPosture(Default::default());
        for spec in [&stop, &posture] {
            let mut c = build(spec, &paper001_pivot_model(), &InitialSpec::default()).unwrap();
            let e = torques(c.as_mut(), &obs(&q, None, Some(0.0))).unwrap_err();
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
        // Eq. (16) does not use θ̇; eq. (11) does.
        let mut c = build(&stop, &paper001_pivot_model(), &InitialSpec::default()).unwrap();
        assert!(torques(c.as_mut(), &obs(&q, Some(0.0), None)).is_ok());
        let mut c = build(&posture, &paper001_pivot_model(), &InitialSpec::default()).unwrap();
        let e = torques(c.as_mut(), &obs(&q, Some(0.0), None)).unwrap_err();
        assert!(
            matches!(
                e,
                ControllerError::MissingSensor {
                    law: "paper001_pivot_posture",
                    sensor: "object angular velocity"
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn gain_errors_name_the_key() {
        let model = paper001_pivot_model();
        let d = PivotPostureGains::default();
        let cases = [
            (
                PivotPostureGains {
                    c_damping_nms_per_rad: -1.0,
                    ..d.clone()
                },
                "c_damping_nms_per_rad",
            ),
            (
                PivotPostureGains {
                    f_d_n: 0.0,
                    ..d.clone()
                },
                "f_d_n",
            ),
            (
                PivotPostureGains {
                    beta_n_per_rad: -3.0,
                    ..d.clone()
                },
                "beta_n_per_rad",
            ),
            (
                PivotPostureGains {
                    alpha_ns_per_rad: f64::NAN,
                    ..d.clone()
                },
                "alpha_ns_per_rad",
            ),
            (
                PivotPostureGains {
                    theta_d_rad: f64::INFINITY,
                    ..d.clone()
                },
                "theta_d_rad",
            ),
        ];
        for (g, key) in cases {
            let err = build(
                &ControllerSpec::Paper001PivotPosture(g),
                &model,
                &InitialSpec::default(),
            )
            .err()
            .unwrap();
            assert!(
                matches!(&err, ControllerError::Gains { key: k, .. } if k == key),
                "{err}"
            );
        }
        let err = build(
            &ControllerSpec::Paper001PivotStop(PivotStopGains {
                f_d_n: -0.5,
                ..Default::default()
            }),
            &model,
            &InitialSpec::default(),
        )
        .err()
        .unwrap();
        assert!(err.to_string().contains("controller.f_d_n"), "{err}");
        let err = build(
            &ControllerSpec::Paper001PivotStop(Default::default()),
            &paper000_model(0.0),
            &InitialSpec::default(),
        )
        .err()
        .unwrap();
        assert!(err.to_string().contains("pivoted"), "{err}");
    }
}
