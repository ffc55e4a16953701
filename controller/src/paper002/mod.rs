//! # Paper 002: simultaneous control of grasp and contact points with rolling contact
//!
//! Nakashima, Nagase & Hayakawa's controller for two fingers of any DoF (`m = m_1 + m_2 ≥ 6`)
//! rolling on a free object: the internal-force decomposition (35)–(41), the velocity
//! decomposition (42)–(48) and the linearizing compensator (49)–(52), which make the closed loop
//! `ω̇_C = u_ω`, `v̇_N = u_v`, `f_N = u_f` (Theorem 3, eq. 53), and linear outer loops for the
//! objectives (A) contact force in the friction cone, (B) rolling velocity, (C) the `m − 6`
//! remaining finger/object motions. Written against the 3-D plant [`handsim_plant::spatial`].
//!
//! * [`decomposition`] — `A_F`, `A_O`, `K_{A_Oᵀ}`, `𝒜`, `𝒜⁻`, `K_𝒜`, `S`, `Ṡ·w`, the rank
//!   conditions and the compensator;
//! * [`contact`] — the tip frame's rate and Montana's rolling map (27) for two spheres;
//! * [`Paper002`] — the outer loops around them, one [`Paper002::step`] per control period;
//! * [`setups`] — closed-loop cases (models, initial grasps, gains) a scenario loader can call.
//!
//! ## What the controller reads
//!
//! A [`SpatialObservation`]: time, joint angles and velocities, the object's pose (position,
//! quaternion) and velocity (linear, angular, in the world). The contact coordinates `η`, the
//! contact frames and normals are computed from these with the controller's model knowledge
//! (its own [`Model`]: chains, tip radii, the object's mass, inertia and sphere) through
//! eqs. (1)–(2) — the paper's controller uses `(θ_F, x_O, η)` and their rates.
//!
//! ## Interpretations of the paper
//!
//! * **Object coordinates.** `ẋ_O = (v_O, ω_O)`, the plant's velocities, so `T_O = I` and
//!   `D_TO = D_O`; `M_O = diag(m·I, I_O)`, `C_O·ẋ_O = (0, ω_O × I_O·ω_O)`, `N_O = (−m·g, 0)`.
//! * **Contact force.** `F_C = [f_x, f_y, f_N, m_N]` per contact: force and moment about the
//!   normal of the finger on the object in `Σ_CF` (`z_f = e_iz`, the normal from the tip into the
//!   object), `f_N > 0` pushing; the plant's multipliers are `λ = −F_C` recombined into world rows.
//! * **Eq. (38).** `p_12 = x_c2 − x_c1` as (38) writes it; the prose ("from the contact point 2 to
//!   1") is the opposite, and with it Lemma 1 (i) fails (the test of Lemma 1 would show it).
//!   `(p_12^)⁺ = −p_12^/|p_12|²`. The garbled `k_2` of (36) is read from Lemma 1's proof:
//!   forces `±y`, `y = (p_12^)⁺·τ_N`, moments `1/(p_12ᵀe_1z)` and `−1/(p_12ᵀe_2z)`. So `f_N1`
//!   is in N (the squeeze along `e_12`) and `f_N2` in N·m² (the moment pair scaled by (37)).
//! * **Pseudo-inverses.** `(A_Oᵀ)⁺` and `𝒜⁺` are Moore–Penrose, computed as right inverses
//!   `Xᵀ(XXᵀ)⁻¹` once the full row rank is checked; `(A_Oᵀ)⁺` weighs N and N·m alike, as the paper
//!   does. `𝒜⁻ = 𝒜̄⁻¹·[I_12; 0]` for any right inverse of `𝒜`, so the choice does not matter.
//! * **Row order of `𝒜`.** `B̄_C = [B_C K_{B_Cᵀ}]`: per contact the 4 rows of (14)
//!   (`v_Cx, v_Cy, v_Cz, ω_Cz` in `Σ_CF`), then the 2 rolling rows (`ω_Cx, ω_Cy`); `Ā_ω_C` (31)
//!   puts `ω_C` on the latter.
//! * **`Ṡ`** is not given by the paper. `𝒜̄·S = [Ā_ω_C 0; 0 I]` is constant for a constant `T_𝒜`,
//!   so `Ṡ·w = −𝒜̄⁻¹·[𝒜̇·ν̇; 0]`, with `𝒜̇·ν̇` from the plant's row bias and the rate of `Σ_CF`.
//!   `Ĉ` is never formed: `Ĉ·w = M̄·Ṡ·w + C̄·ν̇` with the measured `ν̇`, which equals `S·w` on the
//!   constraints (eq. 42 is their general solution).
//! * **`T_𝒜`** is an orthonormal basis of `N(𝒜)` at the first step, then held constant (eq. 47:
//!   `v_N = T_𝒜ᵀ·ν̇`; any constant `T_𝒜` making `𝒜̄` nonsingular would do). `v_N` mixes rad/s and
//!   m/s like `ν̇`.
//! * **Assumption 5 (ii)** `N(A_Oᵀ) ⊂ R((A_Fᵀ)⁺)` is sufficient, not necessary: the proof of
//!   Theorem 3 uses it only to get `rank A_Fᵀ·K_{A_Oᵀ} = 2` (its "`ℝ^m = R((A_Fᵀ)⁺) ⊕ N(A_Fᵀ)`"
//!   is `ℝ⁸`). For `m < 8` it fails at a generic grasp (e.g. two 3-DoF fingers: `R(A_F)` is 6 of
//!   8 dimensions). The controller therefore reports 5 (i) and 5 (ii) in every
//!   [`Command::checks`] and stops with [`Paper002Error::Assumption`] only on those without which
//!   the compensator is undefined or (53) fails: 4 (i), `rank A_Fᵀ·K = 2`, 6, and (45).
//!   Assumption 4 (ii) (an internal force inside the cone) is no rank condition: the plant
//!   reports the cone ratio, the controller the contact force it predicts.
//! * **Eq. (27)** for two spheres, with the third row of `H_i` (garbled) read as
//!   `T_gf·K_R⁻¹·E + T_go·R_ψ·K_R⁻¹·E`, which is what (21)'s second row requires.
//!
//! ## Outer loops
//!
//! * (A) `u_f = (f_N1,d, f_N2,d)`: by (53) the internal force is the command.
//! * (B) the rolling velocity drives two contact coordinates of each contact (`α_f` on the tip
//!   or `α_o` on the object) to targets: `ω_Cd,i = −k_α·B_i⁻¹·(α_i − α_d,i)`, `B_i` the
//!   matching rows of (27), and `u_ω = k_ω·(ω_Cd − ω_C)` — a cascade (`k_ω ≫ k_α`; the
//!   feed-forward `ω̇_Cd` is left out). The other `η` follow by rolling (η has 10 coordinates
//!   and `ω_C` 4: regulating all of them needs Nakashima et al. 2002's trajectories, not given).
//!   At a pole of the chart (`cos u ≈ 0`) the step fails with [`Paper002Error::ChartPole`].
//! * (C) `u_v = v̇_Nd + k_v·(v_Nd − v_N)` with `v_Nd(t) = a·sin(2π·f·t)` per component.
//!
//! The torques are held over a control period (zero-order hold), so (53) holds at the instants
//! they are computed, not in between.
//!
//! The paper's text has no simulation section (it ends with Theorem 3): the closed-loop cases
//! and their pass criteria in [`setups`] and the tests are ours.

pub mod contact;
pub mod decomposition;
pub mod setups;

use std::f64::consts::TAU;

use handsim_plant::spatial::dynamics::{self, Workspace};
use handsim_plant::spatial::{Model, StepReport};
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::gains::{check, check_all, Rule};
use crate::ControllerError;
pub use decomposition::{Assumption, Compensation, Decomposition, RankCheck};

/// Below this `|cos u|` the chart's longitude is too ill-conditioned to regulate.
const POLE_COSINE: f64 = 1e-3;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum Paper002Error {
    #[error(transparent)]
    Gains(#[from] ControllerError),
    #[error("{assumption} fails: rank {found} found, {needed} needed")]
    Assumption {
        assumption: Assumption,
        found: usize,
        needed: usize,
    },
    #[error("{assumption}: the rank is full but the matrix is numerically singular")]
    NumericallySingular { assumption: Assumption },
    #[error("observation.{key}: {got} values, the controller's model needs {expected}")]
    ObservationLength {
        key: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("contact {contact}: the regulated coordinates are at a pole of their chart (latitude {latitude_rad} rad)")]
    ChartPole { contact: usize, latitude_rad: f64 },
    /// The controller's model is not what the paper is written for.
    #[error("law \"paper002\": {problem}")]
    Knowledge { problem: String },
}

/// What the controller reads at one instant (sensors: encoders and an object tracker).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpatialObservation {
    pub time_ns: u64,
    /// All joints, finger after finger (model order).
    pub q_rad: Vec<f64>,
    pub qdot_rad_per_s: Vec<f64>,
    pub object_position_in_world_m: [f64; 3],
    /// Unit quaternion `[w, x, y, z]`.
    pub object_orientation_wxyz: [f64; 4],
    pub object_velocity_in_world_m_per_s: [f64; 3],
    pub object_angular_velocity_in_world_rad_per_s: [f64; 3],
}

impl SpatialObservation {
    /// The sensed part of a plant report.
    pub fn from_report(report: &StepReport) -> Self {
        let o = &report.object;
        Self {
            time_ns: report.time_ns,
            q_rad: report.q_rad.clone(),
            qdot_rad_per_s: report.qdot_rad_per_s.clone(),
            object_position_in_world_m: o.position_in_world_m,
            object_orientation_wxyz: o.orientation_wxyz,
            object_velocity_in_world_m_per_s: o.velocity_in_world_m_per_s,
            object_angular_velocity_in_world_rad_per_s: o.angular_velocity_in_world_rad_per_s,
        }
    }
}

/// Which two of a contact's coordinates `η_i = (α_f, α_o, ψ)` objective (B) regulates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RegulatedPoint {
    /// `α_f`: where on the fingertip the contact is.
    Tip,
    /// `α_o`: where on the object the contact is.
    #[default]
    Object,
}

impl RegulatedPoint {
    /// First row of the pair in `η_i`.
    fn offset(self) -> usize {
        match self {
            Self::Tip => 0,
            Self::Object => 2,
        }
    }
}

/// Gains and targets (the scenario's `[controller]` table for this law).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Paper002Gains {
    /// `u_f_N1`: the squeeze along the line of the contacts (N).
    pub f_n1_d_n: f64,
    /// `u_f_N2`: the moment pair about the normals, in the units of eq. (37) (N·m²).
    #[serde(default)]
    pub f_n2_d_nm2: f64,
    /// Rolling-velocity loop `u_ω = k_ω·(ω_Cd − ω_C)`.
    pub k_omega_per_s: f64,
    /// Contact-point loop `ω_Cd = −k_α·B⁻¹·(α − α_d)`.
    pub k_alpha_per_s: f64,
    #[serde(default)]
    pub regulated: RegulatedPoint,
    /// Targets `α_d = (u, v)` per contact (rad), of the side `regulated` names.
    pub alpha_d_rad: [[f64; 2]; 2],
    /// Null-motion loop `u_v = v̇_Nd + k_v·(v_Nd − v_N)`.
    #[serde(default)]
    pub k_v_per_s: f64,
    /// `a` of `v_Nd = a·sin(2π·f·t)`, one per component of `v_N` (m − 6 values; units of `ν̇`).
    #[serde(default)]
    pub v_n_amplitude: Vec<f64>,
    #[serde(default)]
    pub v_n_frequency_hz: f64,
}

/// One control step's output.
#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    pub torques_nm: Vec<f64>,
    /// The new inputs of Theorem 3.
    pub u_omega_rad_per_s2: DVector<f64>,
    pub u_v: DVector<f64>,
    pub u_f: DVector<f64>,
    /// Measured `ω_C`, its target `ω_Cd`, and `v_N`, `v_Nd`.
    pub omega_c_rad_per_s: DVector<f64>,
    pub omega_c_d_rad_per_s: DVector<f64>,
    pub v_n: DVector<f64>,
    pub v_n_d: DVector<f64>,
    /// `α − α_d` of the regulated coordinates (rad), contact after contact.
    pub alpha_error_rad: [f64; 4],
    /// The contact force (35) the torques produce, `[f_x, f_y, f_N, m_N]` per contact.
    pub predicted_contact_force: DVector<f64>,
    /// Every rank condition at this state (the non-essential ones may fail).
    pub checks: Vec<RankCheck>,
}

/// The controller of paper 002 with its state (`T_𝒜`, fixed at the first step).
pub struct Paper002 {
    model: Model,
    gains: Paper002Gains,
    ws: Workspace,
    velocity_complement: Option<DMatrix<f64>>,
}

impl Paper002 {
    /// Model knowledge and gains ⇒ the controller, or what is missing or invalid.
    pub fn new(model: Model, gains: Paper002Gains) -> Result<Self, Paper002Error> {
        if model.contacts().len() != 2 {
            return Err(Paper002Error::Knowledge {
                problem: format!("two contacts needed, the model has {}", model.contacts().len()),
            });
        }
        let m = model.joint_count();
        if m < 6 {
            return Err(Paper002Error::Knowledge {
                problem: format!("m = {m} joints: ω_C needs m ≥ 6 (Theorem 2)"),
            });
        }
        check_all(&[
            ("f_n1_d_n", gains.f_n1_d_n, Rule::Positive),
            ("f_n2_d_nm2", gains.f_n2_d_nm2, Rule::Finite),
            ("k_omega_per_s", gains.k_omega_per_s, Rule::NonNegative),
            ("k_alpha_per_s", gains.k_alpha_per_s, Rule::NonNegative),
            ("k_v_per_s", gains.k_v_per_s, Rule::NonNegative),
            ("v_n_frequency_hz", gains.v_n_frequency_hz, Rule::NonNegative),
        ])?;
        for (c, pair) in gains.alpha_d_rad.iter().enumerate() {
            for (i, v) in pair.iter().enumerate() {
                check(&format!("alpha_d_rad[{c}][{i}]"), *v, Rule::Finite)?;
            }
        }
        let amplitude = &gains.v_n_amplitude;
        if !amplitude.is_empty() && amplitude.len() != m - 6 {
            return Err(ControllerError::Gains {
                key: "v_n_amplitude".into(),
                problem: format!("{} values given, v_N has m − 6 = {} components", amplitude.len(), m - 6),
            }
            .into());
        }
        for (i, v) in amplitude.iter().enumerate() {
            check(&format!("v_n_amplitude[{i}]"), *v, Rule::Finite)?;
        }
        Ok(Self {
            ws: Workspace::new(&model),
            model,
            gains,
            velocity_complement: None,
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Forget `T_𝒜` (the next step chooses it again).
    pub fn reset(&mut self) {
        self.velocity_complement = None;
    }

    /// `T_𝒜` in use, once chosen.
    pub fn velocity_complement(&self) -> Option<&DMatrix<f64>> {
        self.velocity_complement.as_ref()
    }

    /// The workspace refreshed at the last observation (the controller's model of the state).
    pub fn workspace(&self) -> &Workspace {
        &self.ws
    }

    /// Observation ⇒ torques and what the control law computed, or a failed essential rank
    /// condition (the torques are then undefined).
    pub fn step(&mut self, obs: &SpatialObservation) -> Result<Command, Paper002Error> {
        let velocity = self.refresh(obs)?;
        let model = &self.model;
        let t_a = self
            .velocity_complement
            .get_or_insert_with(|| decomposition::null_space_basis(&decomposition::rolling_matrix(model, &self.ws)));
        let d = Decomposition::new(model, &self.ws, &velocity, t_a)?;
        let g = &self.gains;

        let u_f = DVector::from_column_slice(&[g.f_n1_d_n, g.f_n2_d_nm2]);
        let (omega_c_d, alpha_error_rad) = self.rolling_target()?;
        let u_omega = (&omega_c_d - &d.omega_c_rad_per_s) * g.k_omega_per_s;
        let t_s = obs.time_ns as f64 * 1e-9;
        let phase = TAU * g.v_n_frequency_hz * t_s;
        let amplitude = DVector::from_fn(model.joint_count() - 6, |i, _| {
            g.v_n_amplitude.get(i).copied().unwrap_or(0.0)
        });
        let v_n_d = &amplitude * phase.sin();
        let v_n_d_rate = &amplitude * (TAU * g.v_n_frequency_hz * phase.cos());
        let u_v = v_n_d_rate + (&v_n_d - &d.v_n) * g.k_v_per_s;
        let compensation = d.compensate(&self.ws, &u_omega, &u_v, &u_f);
        Ok(Command {
            torques_nm: compensation.torques_nm.iter().copied().collect(),
            u_omega_rad_per_s2: u_omega,
            u_v,
            u_f,
            omega_c_rad_per_s: d.omega_c_rad_per_s,
            omega_c_d_rad_per_s: omega_c_d,
            v_n: d.v_n,
            v_n_d,
            alpha_error_rad,
            predicted_contact_force: compensation.contact_force,
            checks: d.checks,
        })
    }

    /// Observation ⇒ the workspace at that state (kinematics, `H`, rows, `−(C·ν̇ + N)`) and `ν̇`.
    fn refresh(&mut self, obs: &SpatialObservation) -> Result<DVector<f64>, Paper002Error> {
        let m = self.model.joint_count();
        for (key, got) in [("q_rad", obs.q_rad.len()), ("qdot_rad_per_s", obs.qdot_rad_per_s.len())] {
            if got != m {
                return Err(Paper002Error::ObservationLength { key, expected: m, got });
            }
        }
        let position: Vec<f64> = obs
            .q_rad
            .iter()
            .chain(&obs.object_position_in_world_m)
            .chain(&obs.object_orientation_wxyz)
            .copied()
            .collect();
        let velocity: Vec<f64> = obs
            .qdot_rad_per_s
            .iter()
            .chain(&obs.object_velocity_in_world_m_per_s)
            .chain(&obs.object_angular_velocity_in_world_rad_per_s)
            .copied()
            .collect();
        dynamics::update_kinematics(&self.model, &position, &velocity, &mut self.ws);
        dynamics::update_mass_and_rows(&self.model, &mut self.ws);
        dynamics::update_forces(&self.model, &vec![0.0; m], &mut self.ws);
        Ok(DVector::from_vec(velocity))
    }

    /// Objective (B): `ω_Cd` driving the regulated coordinates to `α_d`, and their errors, or
    /// the contact whose coordinates are at a pole of their chart (the longitude undefined).
    fn rolling_target(&self) -> Result<(DVector<f64>, [f64; 4]), Paper002Error> {
        let g = &self.gains;
        let offset = g.regulated.offset();
        let mut omega = DVector::zeros(4);
        let mut errors = [0.0; 4];
        for (c, (contact, kin)) in self.model.contacts().iter().zip(&self.ws.contacts).enumerate() {
            let tip_radius_m = self.model.fingers()[contact.finger].tip_radius_m;
            let map = contact::rolling_map(&kin.eta, tip_radius_m, self.model.object().surface.radius_m);
            let b: Matrix2<f64> = map.fixed_view::<2, 2>(offset, 0).into_owned();
            let eta = [kin.eta.tip_rad, kin.eta.object_rad][offset / 2];
            let error = Vector2::new(
                wrap_angle(eta.x - g.alpha_d_rad[c][0]),
                wrap_angle(eta.y - g.alpha_d_rad[c][1]),
            );
            let inverse =
                b.try_inverse()
                    .filter(|_| eta.x.cos().abs() > POLE_COSINE)
                    .ok_or(Paper002Error::ChartPole {
                        contact: c,
                        latitude_rad: eta.x,
                    })?;
            let rate = inverse * error * -g.k_alpha_per_s;
            omega.fixed_rows_mut::<2>(2 * c).copy_from(&rate);
            errors[2 * c] = error.x;
            errors[2 * c + 1] = error.y;
        }
        Ok((omega, errors))
    }
}

/// An angle difference ⇒ the same angle in (−π, π].
fn wrap_angle(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w > std::f64::consts::PI {
        w - TAU
    } else {
        w
    }
}
