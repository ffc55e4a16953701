//! Paper 000 (Garcia-Rodriguez & Parra-Vega 2021): two fingers with soft hemispherical tips
//! grasping and turning a circular object, **without measuring the object angle**.
//!
//! Five laws share one implementation ([`Paper000`]):
//!
//! | `law` | paper | structure |
//! |---|---|---|
//! | `paper000_optimal_grasping` | §3.1, eqs. (16)–(20), §4.2.1, Figs. 6–7 | (16) with `ū_θ = 0` |
//! | `paper000_orientation` | eqs. (16)–(20) and (17), §4.2.2, Figs. 8–9, 11–12 | (16) with `ū_θ` from `θ̂` |
//! | `paper000_gravity` | Remark 6 (28)–(29) in Remark 7 (30), §4.2.3, Figs. 13–14 | (30) with `ū_x = ū_y = 0` |
//! | `paper000_synergy` | Remark 7, eq. (30) | (30) with the position terms `ū_x, ū_y` |
//! | `paper000_measured_angle` | Fig. 10's comparison law (see below) | (16) plus a measured-`θ` term |
//!
//! Eq. (16) has no gravity compensation: the paper uses it with `g = 0` (§3.1), and so should a
//! scenario (under gravity the grasp is lost within a fraction of a second); the gravity and
//! synergy forms add `g_i(q_i)` from the controller's model.
//!
//! Remark 8 (Coulomb + viscous joint friction) is a plant setting (`viscous_nms_per_rad`,
//! `coulomb_nm` on the links); the law stays (30).
//!
//! # What is measured
//!
//! Joint angles and velocities, and the object centre `p = (x, y)` (position sensor; without it
//! every law here returns [`ControllerError::MissingSensor`]). The tip centres `O_i = (x_i, y_i)`,
//! their velocities and the tip Jacobians `J_i = ∂O_i/∂q_i` come from the controller's own
//! kinematic model ([`FingerKinematics`]), and `r_i`, `R`, `M`, `g` (and `k` for the force
//! estimate) from its own model of the hand and object. Only `paper000_measured_angle` reads the
//! object angle and angular velocity; the other four never do, even when the sensor is fitted.
//!
//! # Conventions (plant frame: x right, y up, gravity −y)
//!
//! * Finger order: model finger 0 is the paper's `i = 1` (left, normally mirrored), model finger
//!   1 is `i = 2` (right). `(−1)^i` below is −1 for the left finger and +1 for the right.
//! * `α_i = atan(−(y − y_i)/(x − x_i))` (eq. 1; the plant reports the same angle),
//!   `c_i = cos α_i`, `s_i = sin α_i`, `D_i = |p − O_i|`. The tip-into-object normal is
//!   `(c_1, −s_1)` on the left and `(−c_2, s_2)` on the right, so the reaction on finger `i` is
//!   `(−1)^i·f_i·J_iᵀ[c_i; −s_i]` as in eq. (8); the plant's reported `λ_i` (tangential force on
//!   the object along `t_i = s_hand·n⊥_i = −[s_i; c_i]`) has the sign of eqs. (8)–(9).
//! * `e_i` is the joint-space gradient of `−φ_i`, `φ_i = π − (−1)^i·α_i − q_iᵀe_i` (rolling, eq. 4):
//!   all ones for the paper's fingers (left mirrored, right ordinary). For other handedness the
//!   controller uses `e_i = (−1)^i·s_hand·(1, …, 1)` (`s_hand` = −1 for a mirrored finger), the same
//!   gradient written for any finger.
//! * Both papers measure the object angle **clockwise**. `θ̂ = atan((y_1 − y_2)/(x_2 − x_1))` is
//!   computed from plant coordinates and is clockwise by construction; `theta_d_rad` is in the
//!   paper's (clockwise) convention, so a run that reaches `θ = θ_d` shows
//!   `object.angle_rad = −θ_d` in the plant's counter-clockwise report. `paper000_measured_angle`
//!   converts the observation: `θ = −object_angle_rad`, `θ̇ = −object_angular_velocity_rad_per_s`.
//!
//! # The law (eq. 16; eq. 30 for the gravity and synergy forms)
//!
//! ```text
//! τ_i = −K_q·q̇_i [+ g_i(q_i)]                                (g_i: eq. 30 only)
//!       − (−1)^i·F_di·J_iᵀ[c_i; −s_i]                          (ū_f, normal part)
//!       − r_i·(D_i⁻¹·J_iᵀ[s_i; c_i] − e_i)·λ_di                (ū_f, tangential part)
//!       − r_i·D_i⁻¹·J_iᵀ[s_i; c_i]·F_β                         (−ū_ext of (16) = ū_t of (30))
//!       − ū_θi                                                 (eq. 17; not in optimal_grasping)
//!       [+ ū_xi + ū_yi]                                        (synergy only)
//!
//! F_di = f_d/2·(1 + cos Δα)                 [+ (−1)^i·½·M·g·s_i           gravity forms, (28)*]
//! λ_di = −f_d/2·(D_i/r_i)·sin Δα − F_β      [− ½·(D_i/r_i)·M·g·c_i        gravity forms, (29)*]
//! Δα   = α_1 − α_2 (+ θ_d with grasp_target = "printed")
//! F_β  = K_βp·Δβ̄ + K_βv·dβ̄/dt,  Δβ̄ = β̄ − β_d,  β̄ = r_1·α_1 − r_2·α_2 + π,
//!        β_d = π (π − θ_d with grasp_target = "printed")                         (eq. 20)
//! ū_θi = (−1)^(i+1)·β_θ·Δθ̄/D_L·J_iᵀ[y_1 − y_2; x_2 − x_1],  D_L = (x_2 − x_1)² + (y_1 − y_2)²,
//!        Δθ̄ = θ̂ − θ_d,  θ̂ = atan((y_1 − y_2)/(x_2 − x_1))                      (eq. 17)
//! ū_xi = −γ_x/2·(x̄ − x_d)·∂x_i/∂q_i,  ū_yi = −γ_y/2·(ȳ − y_d)·∂y_i/∂q_i,
//!        x̄ = (x_1 + x_2)/2,  ȳ = (y_1 + y_2)/2                                   (eq. 30)
//! ```
//!
//! `ū_θi = β_θ·Δθ̄·∂θ̂/∂q_i`, so `−ū_θi` descends the artificial potential `β_θ/2·Δθ̄²` of the
//! proof (eq. 25); likewise `ū_x, ū_y` descend `γ_x/2·(x̄ − x_d)²` and `γ_y/2·(ȳ − y_d)²`.
//!
//! # Choices where the paper is ambiguous or inconsistent (flagged)
//!
//! * **Gravity signs, (28)–(29)\*.** The paper prints `F_di = … − (−1)^i·½Mg·s_i` and
//!   `λ_di = … + ½·D_i/r_i·Mg·c_i`. They follow from its object model (9) with
//!   `g_0 = [0, −Mg, 0]` on the left-hand side, i.e. a weight pointing **up** (its eq. 12 has the
//!   same sign). In the plant (gravity along −y) the printed signs add the weight instead of
//!   carrying it (closed loop from §4.2's state: the grasp is lost within 0.4 s). With the flipped
//!   signs used here, each finger's feed-forward — `(−1)^i·½Mg·s_i` along its normal and
//!   `−½·(D_i/r_i)·Mg·c_i` tangentially, which the object feels scaled by `r_i/D_i` (eq. 9) — adds
//!   exactly `(0, +½·M·g)` to the force on the object for *any* `α_1, α_2`: the fingers carry the
//!   weight. `gravity_signs = "printed"` (gravity and synergy laws) gives the printed signs, to
//!   test that reading (`scenarios/experiments/`).
//! * **The grasp target: `Δα` and `β_d`.** For `θ_d ≠ 0` the paper offsets both targets,
//!   `Δα = α_1 − α_2 + θ_d` and `β_d = π − θ_d` (§3.1, §4.2). At that target `λ_di → 0` and
//!   `F_di → f_d`, so the object feels two equal normal forces that are *not* opposite (the
//!   normals then make the angle `π − θ_d`): without gravity the object has no equilibrium there,
//!   and in the plant it drifts away (closed loop, `θ_d = ±0.2` from §4.2's and Fig. 11's initial
//!   states: the fingers roll off within seconds or end in a singular grasp). With the radius
//!   weighting of `β̄` the two offset targets also disagree with each other
//!   (`r·(α_1 − α_2) = −θ_d` vs `α_1 − α_2 = −θ_d`). Default here, `grasp_target = "collinear"`:
//!   `Δα = α_1 − α_2`, `β_d = π` (the paper's optimal grasp `α_1 = α_2`), and `θ_d` enters only
//!   the orientation term, which turns the collinear grasp until `θ̂ = θ_d`; from the same initial
//!   states it converges (`α_1 = α_2 = θ_d`, `Δf, λ → 0`). For `θ_d = 0` both targets coincide.
//!   `grasp_target = "printed"` gives the printed law.
//! * **`β̄` weighting.** Eq. (20) weights the angles by the tip radii, `β̄ = r_1α_1 − r_2α_2 + π`
//!   (Fig. 3 draws the unweighted `α_1 − α_2 + π`). The weighted form is kept: it is the one for
//!   which the passivity identity of eq. (25) holds (`Σ r_i·D_i⁻¹·(Ȯ_i − ṗ)·[s_i; c_i] = dβ̄/dt`,
//!   so `F_β·dβ̄/dt` is the power of the `F_β` terms) and it matches the printed unit of `K_βv`
//!   (kg/s); `Δβ̄` is then in m (m·rad) and `K_βp` in N/m, `K_βv` in N·s/m.
//! * **`dβ̄/dt`.** The object velocity is not an observation. `dβ̄/dt = r_1·α̇_1 − r_2·α̇_2` is
//!   evaluated from the exact tip velocities `Ȯ_i = J_i·q̇_i` (controller model) and the object
//!   velocity estimated by a backward difference of the position sensor over the control period
//!   (zero on the first step after a reset).
//! * **`atan`.** `α_i` uses `atan` as printed (Remark 3: `|α_i| ≤ π/2`); `θ̂` uses
//!   `atan2(y_1 − y_2, x_2 − x_1)`, identical while the right tip is right of the left one.
//! * **Rolling model.** The law is derived for paper 000's rolling constraint (plant
//!   `rolling = "paper"`), with which it reaches `f_i = F_di`, `λ_i = λ_di` exactly. Against the
//!   exact no-slip rolling (plant default) it also converges from §4.2's state, more slowly and
//!   to a slightly different grasp, but needs a shorter control period (diverges at 1 ms, fine at
//!   0.5 ms without gravity, 0.2 ms with gravity).
//!
//! # `paper000_measured_angle` (Fig. 10's law of ref. 43, which is not in these papers)
//!
//! Paper 000 compares with a law of its ref. 43 that measures `θ`; that law is not given. The
//! closest law available is used: eq. (16) with `ū_θ = 0` (same `F_d`, `λ_d`, `F_β`, same
//! gains), plus a measured-angle term that is paper 001's eq. (84) written for the disc:
//!
//! ```text
//! u_θi = (−1)^i·(∂φ_ri/∂q_i)ᵀ·κ,   ∂φ_ri/∂q_i = r_i·(D_i⁻¹·J_iᵀ[s_i; c_i] − e_i)ᵀ,
//! κ = (β_θ·Δθ + α_θ·θ̇)/(2R),   Δθ = θ − θ_d   (θ measured, clockwise)
//! ```
//!
//! `∂φ_ri/∂q_i` is the joint gradient of paper 000's rolling constraint (4) (the `λ_i` column of
//! eq. 8), as `∂R_i/∂q_i = J_0iᵀ(sin θ, cos θ)ᵀ − r_i·e_i` is in paper 001's (84) for a flat face.
//! The term equals adding `(−1)^(i+1)·κ` to `λ_di`, so the tangential forces exert
//! `R·(λ_2 − λ_1) = −(β_θ·Δθ + α_θ·θ̇)` more on the object (third row of eq. 9): a PD torque on
//! the measured angle. The `1/(2R)` makes `β_θ` the stiffness of the potential `β_θ/2·Δθ²`
//! (N·m/rad), the measured-angle twin of `P_art = β_θ/2·Δθ̄²` of eq. (25), so the two laws of
//! Fig. 10 can be compared at the same `β_θ`. (Eq. 16 with `Δθ̄` simply replaced by the measured
//! `Δθ` in `ū_θ` was not chosen: `∂θ̂/∂q` is not the gradient of a potential in `θ`, so the energy
//! argument of eq. (25) would not apply.)
//!
//! # Signals
//!
//! Per finger (`left` = `i = 1`, `right` = `i = 2`): `alpha_*_rad`, `d_*_m` (`D_i`),
//! `f_d_*_n` (`F_di`), `lambda_d_*_n` (`λ_di`), and, when the controller's model has a soft
//! contact for the finger, `f_est_*_n` (`k·δ_i²`, `δ_i = r_i + R − D_i` from the controller's own
//! model and the measured `p`) and `delta_f_est_*_n` (`f_est − F_di`, the estimated `Δf_i` of
//! eq. 21). `Δλ_i` is not computable from the controller's knowledge (λ is a constraint force).
//! Common: `delta_alpha_rad`, `beta_bar` (`r_1α_1 − r_2α_2 + π`, m·rad plus π as printed),
//! `delta_beta_bar_m`, `beta_bar_rate_m_per_s`, `f_beta_n`, `theta_hat_rad`,
//! `delta_theta_bar_rad`, `d_l_m2` (`D_L`), `object_velocity_est_{x,y}_m_per_s`. The synergy law
//! adds `x_bar_m`, `y_bar_m`; the measured-angle law adds `theta_rad`, `delta_theta_rad`
//! (clockwise) and `kappa_theta_n` (`κ`).

use std::f64::consts::PI;

use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::model::{ContactLaw, Object};
use handsim_plant::Model;
use nalgebra::{DVector, Vector2};
use serde::{Deserialize, Serialize};

use crate::baseline::check_length;
use crate::gains::{check_all, Rule};
use crate::{Controller, ControllerError, Observation};

/// The grasp that `F_d`, `λ_d` and `F_β` (eqs. 18–20) steer to (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GraspTarget {
    /// `Δα = α_1 − α_2`, `β_d = π`: collinear normals, the only grasp in which the object is at
    /// rest without gravity once `λ_d → 0` (default; identical to `printed` when `θ_d = 0`).
    #[default]
    Collinear,
    /// `Δα = α_1 − α_2 + θ_d`, `β_d = π − θ_d`, as printed (§3.1, §4.2).
    Printed,
}

/// The signs of the gravity terms of (28)–(29) (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GravitySigns {
    /// `+(−1)^i·½Mg·s_i` and `−½·(D_i/r_i)·Mg·c_i`: the fingers carry the weight (default).
    #[default]
    Carrying,
    /// `−(−1)^i·½Mg·s_i` and `+½·(D_i/r_i)·Mg·c_i` as printed (a weight pointing up, eq. 9).
    Printed,
}

fn default_f_d_n() -> f64 {
    2.5
}
fn default_k_q() -> f64 {
    0.05
}
fn default_k_beta_p() -> f64 {
    20.0
}
fn default_k_beta_v() -> f64 {
    8.0
}
fn default_beta_theta() -> f64 {
    0.5
}

/// Gains of `paper000_optimal_grasping`: eqs. (16)–(20) with `ū_θ = 0` (§4.2.1). Defaults: §4.2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimalGraspingGains {
    /// `f_d` (N), desired contact force, > 0.
    #[serde(default = "default_f_d_n")]
    pub f_d_n: f64,
    /// `K_qi = k_q·I` (N·m·s/rad), joint damping, ≥ 0.
    #[serde(default = "default_k_q")]
    pub k_q_nms_per_rad: f64,
    /// `K_βp` (N/m; `β̄` is in m·rad), ≥ 0.
    #[serde(default = "default_k_beta_p")]
    pub k_beta_p_n_per_m: f64,
    /// `K_βv` (N·s/m), ≥ 0.
    #[serde(default = "default_k_beta_v")]
    pub k_beta_v_ns_per_m: f64,
    /// `θ_d` (rad, paper convention: clockwise); here only in `Δα` and `β_d` with
    /// `grasp_target = "printed"` (§4.2.1 uses `θ_d = 0`).
    #[serde(default)]
    pub theta_d_rad: f64,
    #[serde(default)]
    pub grasp_target: GraspTarget,
}

impl Default for OptimalGraspingGains {
    fn default() -> Self {
        Self {
            f_d_n: default_f_d_n(),
            k_q_nms_per_rad: default_k_q(),
            k_beta_p_n_per_m: default_k_beta_p(),
            k_beta_v_ns_per_m: default_k_beta_v(),
            theta_d_rad: 0.0,
            grasp_target: GraspTarget::default(),
        }
    }
}

/// Gains of `paper000_orientation`: eqs. (16)–(20) with `ū_θ` of eq. (17) (§4.2.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrientationGains {
    #[serde(default = "default_f_d_n")]
    pub f_d_n: f64,
    #[serde(default = "default_k_q")]
    pub k_q_nms_per_rad: f64,
    #[serde(default = "default_k_beta_p")]
    pub k_beta_p_n_per_m: f64,
    #[serde(default = "default_k_beta_v")]
    pub k_beta_v_ns_per_m: f64,
    /// `θ_d` (rad, clockwise): target of the orientation term (and, with
    /// `grasp_target = "printed"`, offset of `Δα` and `β_d`).
    #[serde(default)]
    pub theta_d_rad: f64,
    #[serde(default)]
    pub grasp_target: GraspTarget,
    /// `β_θ` (N·m/rad), stiffness of `β_θ/2·Δθ̄²`, ≥ 0 (paper: 0.5).
    #[serde(default = "default_beta_theta")]
    pub beta_theta_nm_per_rad: f64,
    /// The signs of (28)–(29)'s gravity terms (`paper000_gravity` only).
    #[serde(default)]
    pub gravity_signs: GravitySigns,
}

impl Default for OrientationGains {
    fn default() -> Self {
        Self {
            f_d_n: default_f_d_n(),
            k_q_nms_per_rad: default_k_q(),
            k_beta_p_n_per_m: default_k_beta_p(),
            k_beta_v_ns_per_m: default_k_beta_v(),
            theta_d_rad: 0.0,
            grasp_target: GraspTarget::default(),
            beta_theta_nm_per_rad: default_beta_theta(),
            gravity_signs: GravitySigns::default(),
        }
    }
}

/// Gains of `paper000_gravity`: eq. (30) with (28)–(29) and `ū_x = ū_y = 0` (§4.2.3).
pub type GravityGains = OrientationGains;

/// Gains of `paper000_synergy`: eq. (30) with (28)–(29) and the position terms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynergyGains {
    #[serde(default = "default_f_d_n")]
    pub f_d_n: f64,
    #[serde(default = "default_k_q")]
    pub k_q_nms_per_rad: f64,
    #[serde(default = "default_k_beta_p")]
    pub k_beta_p_n_per_m: f64,
    #[serde(default = "default_k_beta_v")]
    pub k_beta_v_ns_per_m: f64,
    /// `θ_d` (rad, clockwise): target of the orientation term (and, with
    /// `grasp_target = "printed"`, offset of `Δα` and `β_d`).
    #[serde(default)]
    pub theta_d_rad: f64,
    #[serde(default)]
    pub grasp_target: GraspTarget,
    #[serde(default = "default_beta_theta")]
    pub beta_theta_nm_per_rad: f64,
    /// `γ_x` (N/m), ≥ 0 (no paper value: required).
    pub gamma_x_n_per_m: f64,
    /// `γ_y` (N/m), ≥ 0 (required).
    pub gamma_y_n_per_m: f64,
    /// `x_d` (m), desired `x̄` (required).
    pub x_d_m: f64,
    /// `y_d` (m), desired `ȳ` (required).
    pub y_d_m: f64,
    /// The signs of (28)–(29)'s gravity terms.
    #[serde(default)]
    pub gravity_signs: GravitySigns,
}

/// Gains of `paper000_measured_angle` (Fig. 10's comparison law; see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredAngleGains {
    #[serde(default = "default_f_d_n")]
    pub f_d_n: f64,
    #[serde(default = "default_k_q")]
    pub k_q_nms_per_rad: f64,
    #[serde(default = "default_k_beta_p")]
    pub k_beta_p_n_per_m: f64,
    #[serde(default = "default_k_beta_v")]
    pub k_beta_v_ns_per_m: f64,
    /// `θ_d` (rad, clockwise): target of the orientation term (and, with
    /// `grasp_target = "printed"`, offset of `Δα` and `β_d`).
    #[serde(default)]
    pub theta_d_rad: f64,
    #[serde(default)]
    pub grasp_target: GraspTarget,
    /// `β_θ` (N·m/rad), stiffness on the measured `Δθ`, ≥ 0.
    #[serde(default = "default_beta_theta")]
    pub beta_theta_nm_per_rad: f64,
    /// `α_θ` (N·m·s/rad), damping on the measured `θ̇`, ≥ 0.
    #[serde(default)]
    pub alpha_theta_nms_per_rad: f64,
}

impl Default for MeasuredAngleGains {
    fn default() -> Self {
        Self {
            f_d_n: default_f_d_n(),
            k_q_nms_per_rad: default_k_q(),
            k_beta_p_n_per_m: default_k_beta_p(),
            k_beta_v_ns_per_m: default_k_beta_v(),
            theta_d_rad: 0.0,
            grasp_target: GraspTarget::default(),
            beta_theta_nm_per_rad: default_beta_theta(),
            alpha_theta_nms_per_rad: 0.0,
        }
    }
}

/// The orientation term of a law.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Orientation {
    None,
    /// Eq. (17) with `θ̂` from the tip centres.
    Estimated {
        beta_theta: f64,
    },
    /// The measured-angle term of `paper000_measured_angle`.
    Measured {
        beta_theta: f64,
        alpha_theta: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Position {
    gamma_x: f64,
    gamma_y: f64,
    x_d: f64,
    y_d: f64,
}

/// Everything that selects and tunes one of the five laws.
#[derive(Debug, Clone, PartialEq)]
struct Config {
    law: &'static str,
    f_d: f64,
    k_q: f64,
    k_beta_p: f64,
    k_beta_v: f64,
    theta_d: f64,
    /// `Δα = α_1 − α_2 + delta_alpha_offset`.
    delta_alpha_offset: f64,
    beta_d: f64,
    orientation: Orientation,
    /// Eq. (30): `+g_i(q_i)` and the gravity terms of (28)–(29), with these signs.
    gravity: Option<GravitySigns>,
    position: Option<Position>,
}

/// Common gains ⇒ validated base config (orientation, gravity and position set by the caller).
#[allow(clippy::too_many_arguments)]
fn base_config(
    law: &'static str,
    f_d: f64,
    k_q: f64,
    k_beta_p: f64,
    k_beta_v: f64,
    theta_d: f64,
    target: GraspTarget,
) -> Result<Config, ControllerError> {
    check_all(&[
        ("f_d_n", f_d, Rule::Positive),
        ("k_q_nms_per_rad", k_q, Rule::NonNegative),
        ("k_beta_p_n_per_m", k_beta_p, Rule::NonNegative),
        ("k_beta_v_ns_per_m", k_beta_v, Rule::NonNegative),
        ("theta_d_rad", theta_d, Rule::Finite),
    ])?;
    let offset = match target {
        GraspTarget::Collinear => 0.0,
        GraspTarget::Printed => theta_d,
    };
    Ok(Config {
        law,
        f_d,
        k_q,
        k_beta_p,
        k_beta_v,
        theta_d,
        delta_alpha_offset: offset,
        beta_d: PI - offset,
        orientation: Orientation::None,
        gravity: None,
        position: None,
    })
}

impl OptimalGraspingGains {
    fn config(&self) -> Result<Config, ControllerError> {
        base_config(
            "paper000_optimal_grasping",
            self.f_d_n,
            self.k_q_nms_per_rad,
            self.k_beta_p_n_per_m,
            self.k_beta_v_ns_per_m,
            self.theta_d_rad,
            self.grasp_target,
        )
    }
}

impl OrientationGains {
    fn config(&self, law: &'static str, gravity: bool) -> Result<Config, ControllerError> {
        let mut c = base_config(
            law,
            self.f_d_n,
            self.k_q_nms_per_rad,
            self.k_beta_p_n_per_m,
            self.k_beta_v_ns_per_m,
            self.theta_d_rad,
            self.grasp_target,
        )?;
        check_all(&[("beta_theta_nm_per_rad", self.beta_theta_nm_per_rad, Rule::NonNegative)])?;
        c.orientation = Orientation::Estimated {
            beta_theta: self.beta_theta_nm_per_rad,
        };
        c.gravity = match (gravity, self.gravity_signs) {
            (true, signs) => Some(signs),
            (false, GravitySigns::Carrying) => None,
            (false, GravitySigns::Printed) => {
                return Err(ControllerError::Gains {
                    key: "gravity_signs".into(),
                    problem: format!("applies to paper000_gravity only ({law} has no gravity terms)"),
                })
            }
        };
        Ok(c)
    }
}

impl SynergyGains {
    fn config(&self) -> Result<Config, ControllerError> {
        let mut c = base_config(
            "paper000_synergy",
            self.f_d_n,
            self.k_q_nms_per_rad,
            self.k_beta_p_n_per_m,
            self.k_beta_v_ns_per_m,
            self.theta_d_rad,
            self.grasp_target,
        )?;
        check_all(&[
            ("beta_theta_nm_per_rad", self.beta_theta_nm_per_rad, Rule::NonNegative),
            ("gamma_x_n_per_m", self.gamma_x_n_per_m, Rule::NonNegative),
            ("gamma_y_n_per_m", self.gamma_y_n_per_m, Rule::NonNegative),
            ("x_d_m", self.x_d_m, Rule::Finite),
            ("y_d_m", self.y_d_m, Rule::Finite),
        ])?;
        c.orientation = Orientation::Estimated {
            beta_theta: self.beta_theta_nm_per_rad,
        };
        c.gravity = Some(self.gravity_signs);
        c.position = Some(Position {
            gamma_x: self.gamma_x_n_per_m,
            gamma_y: self.gamma_y_n_per_m,
            x_d: self.x_d_m,
            y_d: self.y_d_m,
        });
        Ok(c)
    }
}

impl MeasuredAngleGains {
    fn config(&self) -> Result<Config, ControllerError> {
        let mut c = base_config(
            "paper000_measured_angle",
            self.f_d_n,
            self.k_q_nms_per_rad,
            self.k_beta_p_n_per_m,
            self.k_beta_v_ns_per_m,
            self.theta_d_rad,
            self.grasp_target,
        )?;
        check_all(&[
            ("beta_theta_nm_per_rad", self.beta_theta_nm_per_rad, Rule::NonNegative),
            (
                "alpha_theta_nms_per_rad",
                self.alpha_theta_nms_per_rad,
                Rule::NonNegative,
            ),
        ])?;
        c.orientation = Orientation::Measured {
            beta_theta: self.beta_theta_nm_per_rad,
            alpha_theta: self.alpha_theta_nms_per_rad,
        };
        Ok(c)
    }
}

/// What the last step computed (the law's signals).
#[derive(Debug, Clone, Default)]
struct Last {
    alpha: [f64; 2],
    d: [f64; 2],
    f_d: [f64; 2],
    lambda_d: [f64; 2],
    f_est: [Option<f64>; 2],
    delta_alpha: f64,
    beta_bar: f64,
    delta_beta_bar: f64,
    beta_bar_rate: f64,
    f_beta: f64,
    theta_hat: f64,
    delta_theta_bar: f64,
    d_l: f64,
    object_velocity: [f64; 2],
    x_bar: [f64; 2],
    theta: f64,
    delta_theta: f64,
    kappa: f64,
}

/// The paper 000 laws (see the module docs). Built by [`crate::build`].
pub struct Paper000 {
    model: Model,
    cfg: Config,
    /// `r_i`.
    tip_radius: [f64; 2],
    /// Sign of `e_i` (+1 for the paper's fingers).
    e_sign: [f64; 2],
    /// `R`, `M`.
    object_radius: f64,
    object_mass: f64,
    /// Soft-contact stiffness `k` of each finger in the controller's model, if any.
    stiffness: [Option<f64>; 2],
    /// Last position sample `(time_ns, p)` for the velocity estimate.
    previous: Option<(u64, Vector2<f64>)>,
    velocity: Vector2<f64>,
    last: Last,
}

impl Paper000 {
    fn new(model: Model, cfg: Config) -> Result<Self, ControllerError> {
        let law = cfg.law;
        let (object_radius, object_mass) = match *model.object() {
            Object::Disc { radius_m, mass_kg, .. } => (radius_m, mass_kg),
            _ => {
                return Err(ControllerError::Knowledge {
                    law,
                    problem: "needs a disc object (model.object.kind = \"disc\")".into(),
                })
            }
        };
        if model.fingers().len() != 2 {
            return Err(ControllerError::Knowledge {
                law,
                problem: format!(
                    "needs exactly two fingers (left = paper's i = 1, right = i = 2), the model has {}",
                    model.fingers().len()
                ),
            });
        }
        let mut stiffness = [None; 2];
        for c in model.contacts() {
            if let ContactLaw::Soft { stiffness_n_per_m2 } = c.law {
                stiffness[c.finger] = Some(stiffness_n_per_m2);
            }
        }
        let f = model.fingers();
        Ok(Self {
            tip_radius: [f[0].tip_radius_m, f[1].tip_radius_m],
            // e_i = (−1)^i·s_hand: left (i = 1) −s, right (i = 2) +s.
            e_sign: [-f[0].sign, f[1].sign],
            object_radius,
            object_mass,
            stiffness,
            previous: None,
            velocity: Vector2::zeros(),
            last: Last::default(),
            model,
            cfg,
        })
    }

    pub(crate) fn optimal_grasping(model: Model, g: &OptimalGraspingGains) -> Result<Self, ControllerError> {
        Self::new(model, g.config()?)
    }

    pub(crate) fn orientation(model: Model, g: &OrientationGains) -> Result<Self, ControllerError> {
        Self::new(model, g.config("paper000_orientation", false)?)
    }

    pub(crate) fn gravity(model: Model, g: &GravityGains) -> Result<Self, ControllerError> {
        Self::new(model, g.config("paper000_gravity", true)?)
    }

    pub(crate) fn synergy(model: Model, g: &SynergyGains) -> Result<Self, ControllerError> {
        Self::new(model, g.config()?)
    }

    pub(crate) fn measured_angle(model: Model, g: &MeasuredAngleGains) -> Result<Self, ControllerError> {
        Self::new(model, g.config()?)
    }

    /// Position sample ⇒ backward-difference object velocity (zero until two samples exist).
    fn estimate_velocity(&mut self, time_ns: u64, p: Vector2<f64>) -> Vector2<f64> {
        if let Some((t0, p0)) = self.previous {
            if time_ns > t0 {
                self.velocity = (p - p0) / ((time_ns - t0) as f64 * 1e-9);
            }
        }
        self.previous = Some((time_ns, p));
        self.velocity
    }
}

impl Controller for Paper000 {
    fn reset(&mut self) {
        self.previous = None;
        self.velocity = Vector2::zeros();
        self.last = Last::default();
    }

    fn step(&mut self, obs: &Observation, torques_nm: &mut [f64]) -> Result<(), ControllerError> {
        let law = self.cfg.law;
        check_length(&self.model, obs)?;
        let p = obs.object_position_m.ok_or(ControllerError::MissingSensor {
            law,
            sensor: "object position",
        })?;
        let p = Vector2::new(p[0], p[1]);
        // θ, θ̇ in the paper's (clockwise) convention, read only by the measured-angle law.
        let measured = match self.cfg.orientation {
            Orientation::Measured { .. } => Some(obs.clockwise_angle(law, true)?),
            _ => None,
        };
        let p_dot = self.estimate_velocity(obs.time_ns, p);
        let cfg = self.cfg.clone();

        let kin: Vec<FingerKinematics> = self
            .model
            .fingers()
            .iter()
            .map(|f| {
                let r = f.dofs();
                FingerKinematics::at(f, &obs.q_rad[r.clone()], &obs.qdot_rad_per_s[r])
            })
            .collect();
        let o = [kin[0].tip_center_in_world, kin[1].tip_center_in_world];
        let o_dot = [kin[0].tip_velocity, kin[1].tip_velocity];

        // α_i, c_i, s_i, D_i and α̇_i (exact derivative of atan(−(y − y_i)/(x − x_i))).
        let mut alpha = [0.0; 2];
        let mut alpha_rate = [0.0; 2];
        let mut d = [0.0; 2];
        for i in 0..2 {
            let dx = p.x - o[i].x;
            let dy = p.y - o[i].y;
            alpha[i] = (-dy / dx).atan();
            d[i] = (dx * dx + dy * dy).sqrt();
            let rel = p_dot - o_dot[i];
            alpha_rate[i] = (dy * rel.x - dx * rel.y) / (d[i] * d[i]);
        }
        let (c, s) = (alpha.map(f64::cos), alpha.map(f64::sin));
        let r = self.tip_radius;

        // Eq. (18)–(20) (and 28–29).
        let delta_alpha = alpha[0] - alpha[1] + cfg.delta_alpha_offset;
        let beta_bar = r[0] * alpha[0] - r[1] * alpha[1] + PI;
        let beta_bar_rate = r[0] * alpha_rate[0] - r[1] * alpha_rate[1];
        let delta_beta_bar = beta_bar - cfg.beta_d;
        let f_beta = cfg.k_beta_p * delta_beta_bar + cfg.k_beta_v * beta_bar_rate;
        let mg = self.object_mass * self.model.gravity_m_per_s2();
        let mut f_d = [0.0; 2];
        let mut lambda_d = [0.0; 2];
        for i in 0..2 {
            let sign_i = if i == 0 { -1.0 } else { 1.0 }; // (−1)^i, paper i = 1, 2
            f_d[i] = cfg.f_d / 2.0 * (1.0 + delta_alpha.cos());
            lambda_d[i] = -cfg.f_d / 2.0 * (d[i] / r[i]) * delta_alpha.sin() - f_beta;
            if let Some(signs) = cfg.gravity {
                let carrying = match signs {
                    GravitySigns::Carrying => 1.0,
                    GravitySigns::Printed => -1.0,
                };
                f_d[i] += carrying * sign_i * 0.5 * mg * s[i];
                lambda_d[i] -= carrying * 0.5 * (d[i] / r[i]) * mg * c[i];
            }
        }

        // Eq. (17): θ̂ and its gradient direction [y_1 − y_2; x_2 − x_1]/D_L.
        let theta_hat = (o[0].y - o[1].y).atan2(o[1].x - o[0].x);
        let delta_theta_bar = theta_hat - cfg.theta_d;
        let d_l = (o[1].x - o[0].x).powi(2) + (o[0].y - o[1].y).powi(2);
        let grad_dir = Vector2::new(o[0].y - o[1].y, o[1].x - o[0].x);
        let x_bar = (o[0] + o[1]) / 2.0;

        let mut kappa = 0.0;
        let mut delta_theta = 0.0;
        if let (
            Orientation::Measured {
                beta_theta,
                alpha_theta,
            },
            Some((theta, rate)),
        ) = (cfg.orientation, measured)
        {
            delta_theta = theta - cfg.theta_d;
            kappa = (beta_theta * delta_theta + alpha_theta * rate) / (2.0 * self.object_radius);
        }

        let mut gravity = DVector::zeros(self.model.joint_count());
        if cfg.gravity.is_some() {
            for (f, k) in self.model.fingers().iter().zip(&kin) {
                k.gravity(f, self.model.gravity_m_per_s2(), &mut gravity, f.first_dof);
            }
        }

        for (i, (finger, k)) in self.model.fingers().iter().zip(&kin).enumerate() {
            let sign_i = if i == 0 { -1.0 } else { 1.0 };
            let normal = Vector2::new(c[i], -s[i]);
            let tangent = Vector2::new(s[i], c[i]);
            let e = self.e_sign[i];
            for m in 0..finger.dof() {
                let j = finger.first_dof + m;
                let col = k.tip_jacobian_column(m);
                let jt_normal = col.dot(&normal);
                let jt_tangent = col.dot(&tangent);
                let rolling = r[i] * (jt_tangent / d[i] - e); // ∂φ_ri/∂q_im
                let mut tau = -cfg.k_q * obs.qdot_rad_per_s[j] + gravity[j]
                    - sign_i * f_d[i] * jt_normal
                    - rolling * lambda_d[i]
                    - r[i] / d[i] * jt_tangent * f_beta;
                match cfg.orientation {
                    Orientation::Estimated { beta_theta } => {
                        tau -= -sign_i * beta_theta * delta_theta_bar / d_l * col.dot(&grad_dir);
                    }
                    Orientation::Measured { .. } => tau += sign_i * rolling * kappa,
                    Orientation::None => {}
                }
                if let Some(pos) = cfg.position {
                    tau += -pos.gamma_x / 2.0 * (x_bar.x - pos.x_d) * col.x;
                    tau += -pos.gamma_y / 2.0 * (x_bar.y - pos.y_d) * col.y;
                }
                torques_nm[j] = tau;
            }
        }
        // Fingers beyond the two of the grasp do not exist (checked at build).

        let mut f_est = [None; 2];
        for i in 0..2 {
            f_est[i] = self.stiffness[i].map(|k| {
                let delta = r[i] + self.object_radius - d[i];
                if delta > 0.0 {
                    k * delta * delta
                } else {
                    0.0
                }
            });
        }
        let (theta, _) = measured.unwrap_or((0.0, 0.0));
        self.last = Last {
            alpha,
            d,
            f_d,
            lambda_d,
            f_est,
            delta_alpha,
            beta_bar,
            delta_beta_bar,
            beta_bar_rate,
            f_beta,
            theta_hat,
            delta_theta_bar,
            d_l,
            object_velocity: [p_dot.x, p_dot.y],
            x_bar: [x_bar.x, x_bar.y],
            theta,
            delta_theta,
            kappa,
        };
        Ok(())
    }

    fn signals(&self) -> Vec<(&'static str, f64)> {
        let l = &self.last;
        let mut out = vec![
            ("alpha_left_rad", l.alpha[0]),
            ("alpha_right_rad", l.alpha[1]),
            ("d_left_m", l.d[0]),
            ("d_right_m", l.d[1]),
            ("f_d_left_n", l.f_d[0]),
            ("f_d_right_n", l.f_d[1]),
            ("lambda_d_left_n", l.lambda_d[0]),
            ("lambda_d_right_n", l.lambda_d[1]),
        ];
        let names = [
            ("f_est_left_n", "delta_f_est_left_n"),
            ("f_est_right_n", "delta_f_est_right_n"),
        ];
        for (i, (f, df)) in names.iter().enumerate() {
            if let Some(v) = l.f_est[i] {
                out.push((f, v));
                out.push((df, v - l.f_d[i]));
            }
        }
        out.extend([
            ("delta_alpha_rad", l.delta_alpha),
            ("beta_bar", l.beta_bar),
            ("delta_beta_bar_m", l.delta_beta_bar),
            ("beta_bar_rate_m_per_s", l.beta_bar_rate),
            ("f_beta_n", l.f_beta),
            ("theta_hat_rad", l.theta_hat),
            ("delta_theta_bar_rad", l.delta_theta_bar),
            ("d_l_m2", l.d_l),
            ("object_velocity_est_x_m_per_s", l.object_velocity[0]),
            ("object_velocity_est_y_m_per_s", l.object_velocity[1]),
        ]);
        if self.cfg.position.is_some() {
            out.extend([("x_bar_m", l.x_bar[0]), ("y_bar_m", l.x_bar[1])]);
        }
        if matches!(self.cfg.orientation, Orientation::Measured { .. }) {
            out.extend([
                ("theta_rad", l.theta),
                ("delta_theta_rad", l.delta_theta),
                ("kappa_theta_n", l.kappa),
            ]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    //! Each law's torque at one state against eqs. (16)–(20), (17), (28)–(30) written out here
    //! from the paper, with tip centres from explicit cos/sin sums and Jacobians, `α̇` and `g(q)`
    //! by central finite differences (nothing from the law's own code).

    use super::*;
    use crate::testkit::*;
    use crate::{build, ControllerSpec};
    use handsim_plant::InitialSpec;

    const Q: [f64; 8] = [0.75, 1.0, 0.65, 0.2, 0.85, 0.8, 0.8, 0.2];
    const QDOT: [f64; 8] = [0.3, -0.2, 0.5, 1.0, -0.4, 0.25, -0.6, 0.8];
    const P: [f64; 2] = [0.075, 0.21];
    const P_DOT: [f64; 2] = [0.01, -0.02];
    const DT_NS: u64 = 1_000_000;
    const R_TIP: f64 = 0.02;
    const R_OBJ: f64 = 0.05;
    const MASS: f64 = 0.1;

    /// The gains used below (deliberately not the defaults).
    #[derive(Clone, Copy)]
    struct Params {
        f_d: f64,
        k_q: f64,
        k_bp: f64,
        k_bv: f64,
        theta_d: f64,
        printed: bool,
        beta_theta: Option<f64>,
        gravity: f64,
        position: Option<[f64; 4]>,
        /// `(β_θ, α_θ, θ, θ̇)` in the paper's convention.
        measured: Option<[f64; 4]>,
    }

    const BASE: Params = Params {
        f_d: 2.0,
        k_q: 0.07,
        k_bp: 15.0,
        k_bv: 5.0,
        theta_d: 0.1,
        printed: false,
        beta_theta: None,
        gravity: 0.0,
        position: None,
        measured: None,
    };

    fn o1(q: &[f64]) -> [f64; 2] {
        tip(&T1_L, [0.0, 0.0], true, q)
    }
    fn o2(q: &[f64]) -> [f64; 2] {
        tip(&T1_L, [RIGHT_BASE_X, 0.0], false, q)
    }
    fn alpha(o: [f64; 2], p: [f64; 2]) -> f64 {
        (-(p[1] - o[1]) / (p[0] - o[0])).atan()
    }

    /// Paper 000's law at (Q, QDOT, P, P_DOT), written out.
    fn reference(k: Params) -> Vec<f64> {
        let (q1, q2) = (&Q[..4], &Q[4..]);
        let (o_1, o_2) = (o1(q1), o2(q2));
        let j = [jacobian(o1, q1), jacobian(o2, q2)];
        let (a1, a2) = (alpha(o_1, P), alpha(o_2, P));
        // α̇ along the motion (q̇, ṗ), by central differences in time.
        let at = |t: f64| {
            let qa: Vec<f64> = (0..4).map(|m| q1[m] + QDOT[m] * t).collect();
            let qb: Vec<f64> = (0..4).map(|m| q2[m] + QDOT[4 + m] * t).collect();
            let p = [P[0] + P_DOT[0] * t, P[1] + P_DOT[1] * t];
            (alpha(o1(&qa), p), alpha(o2(&qb), p))
        };
        let h = 1e-6;
        let (ap, am) = (at(h), at(-h));
        let a1_rate = (ap.0 - am.0) / (2.0 * h);
        let a2_rate = (ap.1 - am.1) / (2.0 * h);
        let offset = if k.printed { k.theta_d } else { 0.0 };
        let beta_bar = R_TIP * a1 - R_TIP * a2 + PI;
        let beta_d = PI - offset;
        let f_beta = k.k_bp * (beta_bar - beta_d) + k.k_bv * (R_TIP * a1_rate - R_TIP * a2_rate);
        let d_alpha = a1 - a2 + offset;
        let o = [o_1, o_2];
        let a = [a1, a2];
        let theta_hat = ((o_1[1] - o_2[1]) / (o_2[0] - o_1[0])).atan();
        let d_l = (o_2[0] - o_1[0]).powi(2) + (o_1[1] - o_2[1]).powi(2);
        let mut tau = Vec::new();
        for i in 0..2 {
            let pm = if i == 0 { -1.0 } else { 1.0 }; // (−1)^i
            let (c, s) = (a[i].cos(), a[i].sin());
            let d = ((P[0] - o[i][0]).powi(2) + (P[1] - o[i][1]).powi(2)).sqrt();
            let mg = MASS * k.gravity;
            let f_d = k.f_d / 2.0 * (1.0 + d_alpha.cos()) + pm * 0.5 * mg * s;
            let lambda_d = -k.f_d / 2.0 * d / R_TIP * d_alpha.sin() - 0.5 * d / R_TIP * mg * c - f_beta;
            let jn = jt(&j[i], [c, -s]);
            let js = jt(&j[i], [s, c]);
            let ju = jt(&j[i], [o_1[1] - o_2[1], o_2[0] - o_1[0]]);
            let qi = &Q[4 * i..4 * i + 4];
            let base = if i == 0 { [0.0, 0.0] } else { [RIGHT_BASE_X, 0.0] };
            let potential = |q: &[f64]| {
                (0..4)
                    .map(|l| T1_M[l] * k.gravity * chain_point(&T1_L, base, i == 0, q, l, T1_LC[l])[1])
                    .sum::<f64>()
            };
            let g = gradient(potential, qi);
            for m in 0..4 {
                let mut t = -k.k_q * QDOT[4 * i + m]
                    - pm * f_d * jn[m]
                    - R_TIP * (js[m] / d - 1.0) * lambda_d
                    - R_TIP / d * js[m] * f_beta;
                if k.gravity > 0.0 {
                    t += g[m];
                }
                if let Some(bt) = k.beta_theta {
                    let u_theta = -pm * bt * (theta_hat - k.theta_d) / d_l * ju[m]; // (−1)^(i+1)
                    t -= u_theta;
                }
                if let Some([gx, gy, xd, yd]) = k.position {
                    let (xb, yb) = ((o_1[0] + o_2[0]) / 2.0, (o_1[1] + o_2[1]) / 2.0);
                    t += -gx / 2.0 * (xb - xd) * j[i][m][0] - gy / 2.0 * (yb - yd) * j[i][m][1];
                }
                if let Some([bt, at, th, th_rate]) = k.measured {
                    let kappa = (bt * (th - k.theta_d) + at * th_rate) / (2.0 * R_OBJ);
                    t += pm * R_TIP * (js[m] / d - 1.0) * kappa;
                }
                tau.push(t);
            }
        }
        tau
    }

    /// Two position samples one period apart (so that ṗ = P_DOT), then the state above.
    fn run(c: &mut dyn Controller, angle: Option<(f64, f64)>) -> Result<Vec<f64>, ControllerError> {
        let mut first = observation(&Q, &QDOT);
        first.object_position_m = Some([P[0] - P_DOT[0] * 1e-3, P[1] - P_DOT[1] * 1e-3]);
        let mut obs = observation(&Q, &QDOT);
        obs.step = 1;
        obs.time_ns = DT_NS;
        obs.object_position_m = Some(P);
        if let Some((th, rate)) = angle {
            for o in [&mut first, &mut obs] {
                o.object_angle_rad = Some(th);
                o.object_angular_velocity_rad_per_s = Some(rate);
            }
        }
        torques(c, &first)?;
        torques(c, &obs)
    }

    fn law(spec: &ControllerSpec, gravity: f64) -> Box<dyn Controller> {
        build(spec, &paper000_model(gravity), &InitialSpec::default()).unwrap()
    }

    fn grasp_gains(k: Params) -> OptimalGraspingGains {
        OptimalGraspingGains {
            f_d_n: k.f_d,
            k_q_nms_per_rad: k.k_q,
            k_beta_p_n_per_m: k.k_bp,
            k_beta_v_ns_per_m: k.k_bv,
            theta_d_rad: k.theta_d,
            grasp_target: if k.printed {
                GraspTarget::Printed
            } else {
                GraspTarget::Collinear
            },
        }
    }

    fn orientation_gains(k: Params) -> OrientationGains {
        let g = grasp_gains(k);
        OrientationGains {
            f_d_n: g.f_d_n,
            k_q_nms_per_rad: g.k_q_nms_per_rad,
            k_beta_p_n_per_m: g.k_beta_p_n_per_m,
            k_beta_v_ns_per_m: g.k_beta_v_ns_per_m,
            theta_d_rad: g.theta_d_rad,
            grasp_target: g.grasp_target,
            beta_theta_nm_per_rad: k.beta_theta.unwrap(),
            gravity_signs: GravitySigns::Carrying,
        }
    }

    #[test]
    fn optimal_grasping_torque_is_eqs_16_to_20() {
        for printed in [false, true] {
            let k = Params { printed, ..BASE };
            let mut c = law(&ControllerSpec::Paper000OptimalGrasping(grasp_gains(k)), 0.0);
            let tau = run(c.as_mut(), None).unwrap();
            assert_close(&tau, &reference(k), 1e-6, "eq. 16, ū_θ = 0");
        }
    }

    #[test]
    fn orientation_torque_adds_eq_17() {
        for printed in [false, true] {
            let k = Params {
                printed,
                beta_theta: Some(0.4),
                ..BASE
            };
            let mut c = law(&ControllerSpec::Paper000Orientation(orientation_gains(k)), 0.0);
            let tau = run(c.as_mut(), None).unwrap();
            assert_close(&tau, &reference(k), 1e-6, "eqs. 16–17");
            // The orientation term is really there (the test can fail).
            let without = reference(Params { beta_theta: None, ..k });
            assert!(tau.iter().zip(&without).any(|(a, b)| (a - b).abs() > 1e-3));
            let theta_hat = signal(c.as_ref(), "theta_hat_rad");
            let (a, b) = (o1(&Q[..4]), o2(&Q[4..]));
            assert!((theta_hat - ((a[1] - b[1]) / (b[0] - a[0])).atan()).abs() < 1e-12);
            assert!((signal(c.as_ref(), "delta_theta_bar_rad") - (theta_hat - 0.1)).abs() < 1e-12);
        }
    }

    #[test]
    fn gravity_torque_is_eq_30_with_28_29() {
        let k = Params {
            beta_theta: Some(0.4),
            gravity: 9.81,
            ..BASE
        };
        let mut c = law(&ControllerSpec::Paper000Gravity(orientation_gains(k)), 9.81);
        let tau = run(c.as_mut(), None).unwrap();
        assert_close(&tau, &reference(k), 1e-6, "eq. 30 with (28)–(29)");
    }

    #[test]
    fn synergy_torque_is_eq_30_with_position_terms() {
        let k = Params {
            beta_theta: Some(0.4),
            gravity: 9.81,
            position: Some([12.0, 7.0, 0.09, 0.22]),
            ..BASE
        };
        let o = orientation_gains(k);
        let g = SynergyGains {
            f_d_n: o.f_d_n,
            k_q_nms_per_rad: o.k_q_nms_per_rad,
            k_beta_p_n_per_m: o.k_beta_p_n_per_m,
            k_beta_v_ns_per_m: o.k_beta_v_ns_per_m,
            theta_d_rad: o.theta_d_rad,
            grasp_target: o.grasp_target,
            beta_theta_nm_per_rad: o.beta_theta_nm_per_rad,
            gamma_x_n_per_m: 12.0,
            gamma_y_n_per_m: 7.0,
            x_d_m: 0.09,
            y_d_m: 0.22,
            gravity_signs: GravitySigns::Carrying,
        };
        let mut c = law(&ControllerSpec::Paper000Synergy(g), 9.81);
        let tau = run(c.as_mut(), None).unwrap();
        assert_close(&tau, &reference(k), 1e-6, "eq. 30 with ū_x, ū_y");
        let (a, b) = (o1(&Q[..4]), o2(&Q[4..]));
        assert!((signal(c.as_ref(), "x_bar_m") - (a[0] + b[0]) / 2.0).abs() < 1e-12);
        assert!((signal(c.as_ref(), "y_bar_m") - (a[1] + b[1]) / 2.0).abs() < 1e-12);
    }

    #[test]
    fn measured_angle_torque_and_its_sign_convention() {
        // Plant angle −0.3 rad (counter-clockwise) is θ = +0.3 rad in the paper's convention.
        let (theta_plant, rate_plant) = (-0.3, 0.7);
        let k = Params {
            measured: Some([0.4, 0.02, -theta_plant, -rate_plant]),
            ..BASE
        };
        let g = MeasuredAngleGains {
            beta_theta_nm_per_rad: 0.4,
            alpha_theta_nms_per_rad: 0.02,
            ..MeasuredAngleGains {
                f_d_n: k.f_d,
                k_q_nms_per_rad: k.k_q,
                k_beta_p_n_per_m: k.k_bp,
                k_beta_v_ns_per_m: k.k_bv,
                theta_d_rad: k.theta_d,
                ..Default::default()
            }
        };
        let mut c = law(&ControllerSpec::Paper000MeasuredAngle(g), 0.0);
        let tau = run(c.as_mut(), Some((theta_plant, rate_plant))).unwrap();
        assert_close(&tau, &reference(k), 1e-6, "eq. 16 + measured-angle term");
        assert!((signal(c.as_ref(), "theta_rad") - 0.3).abs() < 1e-15);
        assert!((signal(c.as_ref(), "delta_theta_rad") - 0.2).abs() < 1e-15);
        // The term is the same as adding (−1)^(i+1)·κ to λ_di.
        let kappa = signal(c.as_ref(), "kappa_theta_n");
        assert!((kappa - (0.4 * 0.2 + 0.02 * -0.7) / (2.0 * R_OBJ)).abs() < 1e-12);
    }

    #[test]
    fn signals_report_the_desired_and_estimated_forces() {
        let k = BASE;
        let mut c = law(&ControllerSpec::Paper000OptimalGrasping(grasp_gains(k)), 0.0);
        run(c.as_mut(), None).unwrap();
        let c = c.as_ref();
        let (a1, a2) = (alpha(o1(&Q[..4]), P), alpha(o2(&Q[4..]), P));
        assert!((signal(c, "alpha_left_rad") - a1).abs() < 1e-12);
        assert!((signal(c, "alpha_right_rad") - a2).abs() < 1e-12);
        let da = a1 - a2;
        assert!((signal(c, "delta_alpha_rad") - da).abs() < 1e-12);
        assert!((signal(c, "f_d_left_n") - k.f_d / 2.0 * (1.0 + da.cos())).abs() < 1e-12);
        assert!((signal(c, "delta_beta_bar_m") - R_TIP * da).abs() < 1e-12);
        for (i, side) in ["left", "right"].iter().enumerate() {
            let o = if i == 0 { o1(&Q[..4]) } else { o2(&Q[4..]) };
            let d = ((P[0] - o[0]).powi(2) + (P[1] - o[1]).powi(2)).sqrt();
            let delta = R_TIP + R_OBJ - d;
            assert!(delta > 0.0);
            let f_est = 10000.0 * delta * delta;
            assert!((signal(c, &format!("d_{side}_m")) - d).abs() < 1e-12);
            assert!((signal(c, &format!("f_est_{side}_n")) - f_est).abs() < 1e-9);
            let f_d = signal(c, &format!("f_d_{side}_n"));
            assert!((signal(c, &format!("delta_f_est_{side}_n")) - (f_est - f_d)).abs() < 1e-9);
        }
        // Velocity estimate: the backward difference of the two position samples.
        assert!((signal(c, "object_velocity_est_x_m_per_s") - P_DOT[0]).abs() < 1e-9);
        assert!((signal(c, "object_velocity_est_y_m_per_s") - P_DOT[1]).abs() < 1e-9);
        // Without a soft contact in the controller's model there is no force estimate.
        let mut model = paper000_model(0.0);
        model.contacts.clear();
        let mut bare = build(
            &ControllerSpec::Paper000OptimalGrasping(grasp_gains(k)),
            &model,
            &InitialSpec::default(),
        )
        .unwrap();
        run(bare.as_mut(), None).unwrap();
        assert!(!has_signal(bare.as_ref(), "f_est_left_n"));
    }

    #[test]
    fn gravity_feedforward_carries_the_weight_unless_printed() {
        // Δα = 0 and F_β = 0 isolate (28)–(29): each finger's feed-forward force on the object,
        // normal F_d·n_i plus tangential (r/D)·λ_d·t_i with t_i = −[s_i; c_i] (eq. 9), must be
        // (0, ½·M·g) more than without gravity, whatever α_i.
        let k = Params {
            beta_theta: Some(0.0),
            k_bp: 0.0,
            k_bv: 0.0,
            ..BASE
        };
        // As printed, (28)–(29) push the other way: (0, −½·M·g) (the weight taken as pointing up).
        for (signs, expected_y) in [(GravitySigns::Carrying, 1.0), (GravitySigns::Printed, -1.0)] {
            let gains = OrientationGains {
                gravity_signs: signs,
                ..orientation_gains(k)
            };
            gravity_feedforward_force_is(&gains, expected_y * 0.5 * MASS * 9.81);
        }
    }

    /// The feed-forward of `gains` under gravity minus that without, as a force on the object
    /// ⇒ `(0, y_n)` for each finger.
    fn gravity_feedforward_force_is(gains: &OrientationGains, y_n: f64) {
        let mut with = law(&ControllerSpec::Paper000Gravity(gains.clone()), 9.81);
        let mut without = law(&ControllerSpec::Paper000Gravity(gains.clone()), 0.0);
        run(with.as_mut(), None).unwrap();
        run(without.as_mut(), None).unwrap();
        for side in ["left", "right"] {
            let a = signal(with.as_ref(), &format!("alpha_{side}_rad"));
            let d = signal(with.as_ref(), &format!("d_{side}_m"));
            let (c, s) = (a.cos(), a.sin());
            let n = if side == "left" { [c, -s] } else { [-c, s] };
            let t = [-s, -c];
            let df =
                signal(with.as_ref(), &format!("f_d_{side}_n")) - signal(without.as_ref(), &format!("f_d_{side}_n"));
            let dl = signal(with.as_ref(), &format!("lambda_d_{side}_n"))
                - signal(without.as_ref(), &format!("lambda_d_{side}_n"));
            let force = [df * n[0] + R_TIP / d * dl * t[0], df * n[1] + R_TIP / d * dl * t[1]];
            assert!(force[0].abs() < 1e-12, "{side}: {force:?}");
            assert!((force[1] - y_n).abs() < 1e-12, "{side}: {force:?}");
        }
    }

    fn all_laws() -> Vec<ControllerSpec> {
        vec![
            ControllerSpec::Paper000OptimalGrasping(Default::default()),
            ControllerSpec::Paper000Orientation(Default::default()),
            ControllerSpec::Paper000Gravity(Default::default()),
            ControllerSpec::Paper000Synergy(SynergyGains {
                f_d_n: 2.5,
                k_q_nms_per_rad: 0.05,
                k_beta_p_n_per_m: 20.0,
                k_beta_v_ns_per_m: 8.0,
                theta_d_rad: 0.0,
                grasp_target: GraspTarget::Collinear,
                beta_theta_nm_per_rad: 0.5,
                gamma_x_n_per_m: 10.0,
                gamma_y_n_per_m: 10.0,
                x_d_m: 0.09,
                y_d_m: 0.22,
                gravity_signs: GravitySigns::Carrying,
            }),
            ControllerSpec::Paper000MeasuredAngle(Default::default()),
        ]
    }

    #[test]
    fn angle_free_laws_never_read_the_angle() {
        for spec in all_laws() {
            if matches!(spec, ControllerSpec::Paper000MeasuredAngle(_)) {
                continue;
            }
            let blind = run(law(&spec, 9.81).as_mut(), None).unwrap();
            let seeing = run(law(&spec, 9.81).as_mut(), Some((0.4, -2.0))).unwrap();
            assert_eq!(blind, seeing, "{spec:?}");
            let other = run(law(&spec, 9.81).as_mut(), Some((-1.0, 3.0))).unwrap();
            assert_eq!(blind, other, "{spec:?}");
        }
    }

    #[test]
    fn missing_sensors_are_reported() {
        for spec in all_laws() {
            let mut c = law(&spec, 9.81);
            let obs = observation(&Q, &QDOT);
            let e = torques(c.as_mut(), &obs).unwrap_err();
            assert!(
                matches!(
                    e,
                    ControllerError::MissingSensor {
                        sensor: "object position",
                        ..
                    }
                ),
                "{spec:?}: {e}"
            );
        }
        let spec = ControllerSpec::Paper000MeasuredAngle(Default::default());
        let mut c = law(&spec, 0.0);
        let mut obs = observation(&Q, &QDOT);
        obs.object_position_m = Some(P);
        let e = torques(c.as_mut(), &obs).unwrap_err();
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
        obs.object_angle_rad = Some(0.1);
        let e = torques(c.as_mut(), &obs).unwrap_err();
        assert!(
            matches!(
                e,
                ControllerError::MissingSensor {
                    law: "paper000_measured_angle",
                    sensor: "object angular velocity"
                }
            ),
            "{e}"
        );
        obs.object_angular_velocity_rad_per_s = Some(0.0);
        assert!(torques(c.as_mut(), &obs).is_ok());
    }

    #[test]
    fn reset_forgets_the_velocity_estimate() {
        let spec = ControllerSpec::Paper000OptimalGrasping(Default::default());
        let mut c = law(&spec, 0.0);
        let fresh = {
            let mut obs = observation(&Q, &QDOT);
            obs.time_ns = DT_NS;
            obs.object_position_m = Some(P);
            torques(law(&spec, 0.0).as_mut(), &obs).unwrap()
        };
        run(c.as_mut(), None).unwrap();
        assert!(signal(c.as_ref(), "object_velocity_est_x_m_per_s") != 0.0);
        c.reset();
        let mut obs = observation(&Q, &QDOT);
        obs.time_ns = DT_NS;
        obs.object_position_m = Some(P);
        assert_eq!(torques(c.as_mut(), &obs).unwrap(), fresh);
        assert_eq!(signal(c.as_ref(), "object_velocity_est_x_m_per_s"), 0.0);
    }

    #[test]
    fn gain_errors_name_the_key() {
        let cases: Vec<(ControllerSpec, &str)> = vec![
            (
                ControllerSpec::Paper000OptimalGrasping(OptimalGraspingGains {
                    f_d_n: 0.0,
                    ..Default::default()
                }),
                "f_d_n",
            ),
            (
                ControllerSpec::Paper000OptimalGrasping(OptimalGraspingGains {
                    k_q_nms_per_rad: -0.1,
                    ..Default::default()
                }),
                "k_q_nms_per_rad",
            ),
            (
                ControllerSpec::Paper000Orientation(OrientationGains {
                    k_beta_p_n_per_m: f64::NAN,
                    ..Default::default()
                }),
                "k_beta_p_n_per_m",
            ),
            (
                ControllerSpec::Paper000Gravity(OrientationGains {
                    k_beta_v_ns_per_m: -8.0,
                    ..Default::default()
                }),
                "k_beta_v_ns_per_m",
            ),
            (
                ControllerSpec::Paper000Orientation(OrientationGains {
                    theta_d_rad: f64::INFINITY,
                    ..Default::default()
                }),
                "theta_d_rad",
            ),
            (
                ControllerSpec::Paper000Orientation(OrientationGains {
                    beta_theta_nm_per_rad: -0.5,
                    ..Default::default()
                }),
                "beta_theta_nm_per_rad",
            ),
            (
                ControllerSpec::Paper000Orientation(OrientationGains {
                    gravity_signs: GravitySigns::Printed,
                    ..Default::default()
                }),
                "gravity_signs",
            ),
            (
                ControllerSpec::Paper000MeasuredAngle(MeasuredAngleGains {
                    alpha_theta_nms_per_rad: -1.0,
                    ..Default::default()
                }),
                "alpha_theta_nms_per_rad",
            ),
        ];
        let mut synergy = match &all_laws()[3] {
            ControllerSpec::Paper000Synergy(g) => g.clone(),
            _ => unreachable!(),
        };
        let mut cases = cases;
        for key in ["gamma_x_n_per_m", "gamma_y_n_per_m", "x_d_m", "y_d_m"] {
            let mut g = synergy.clone();
            match key {
                "gamma_x_n_per_m" => g.gamma_x_n_per_m = -1.0,
                "gamma_y_n_per_m" => g.gamma_y_n_per_m = -1.0,
                "x_d_m" => g.x_d_m = f64::NAN,
                _ => g.y_d_m = f64::NEG_INFINITY,
            }
            cases.push((ControllerSpec::Paper000Synergy(g), key));
        }
        synergy.gamma_x_n_per_m = 0.0;
        assert!(build(
            &ControllerSpec::Paper000Synergy(synergy),
            &paper000_model(0.0),
            &InitialSpec::default()
        )
        .is_ok());
        for (spec, key) in cases {
            let err = build(&spec, &paper000_model(0.0), &InitialSpec::default())
                .err()
                .expect("must fail");
            match &err {
                ControllerError::Gains { key: k, .. } => assert_eq!(k, key, "{err}"),
                other => panic!("{key}: {other}"),
            }
            assert!(err.to_string().contains(&format!("controller.{key}")), "{err}");
        }
    }

    #[test]
    fn knowledge_must_be_a_two_finger_disc_grasp() {
        let spec = ControllerSpec::Paper000OptimalGrasping(Default::default());
        let e = build(&spec, &paper001_pinch_model(), &InitialSpec::default())
            .err()
            .unwrap();
        assert!(matches!(e, ControllerError::Knowledge { .. }), "{e}");
        assert!(e.to_string().contains("disc"), "{e}");
        let mut one = paper000_model(0.0);
        one.fingers.pop();
        one.contacts.pop();
        let e = build(&spec, &one, &InitialSpec::default()).err().unwrap();
        assert!(e.to_string().contains("two fingers"), "{e}");
    }
}
