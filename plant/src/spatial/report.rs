//! What the 3-D plant reports after every control step.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct StepReport {
    /// Control steps taken so far (0 = the initial state).
    pub step: u64,
    pub time_ns: u64,
    /// All joint angles, finger after finger.
    pub q_rad: Vec<f64>,
    pub qdot_rad_per_s: Vec<f64>,
    pub object: ObjectReport,
    /// Tip centres, one per finger.
    pub tip_center_in_world_m: Vec<[f64; 3]>,
    /// One per contact, in model order.
    pub contacts: Vec<ContactReport>,
    pub energy: EnergyReport,
    pub residuals: ResidualReport,
    /// Events of the step that led to this state.
    pub events: Vec<Event>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct ObjectReport {
    pub position_in_world_m: [f64; 3],
    /// Unit quaternion `[w, x, y, z]`.
    pub orientation_wxyz: [f64; 4],
    pub velocity_in_world_m_per_s: [f64; 3],
    pub angular_velocity_in_world_rad_per_s: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ContactReport {
    pub finger: String,
    /// `f_N`: force of the tip on the object along `n` (positive = pushing).
    pub normal_force_n: f64,
    /// Tangential force of the tip on the object along `x_f, y_f` of `Σ_CF`.
    pub tangential_force_n: [f64; 2],
    /// `x_f`, first axis of the tip's contact frame `Σ_CF` (`y_f = n × x_f`).
    pub contact_frame_x_in_world: [f64; 3],
    /// Moment of the tip on the object about `n`.
    pub spin_moment_nm: f64,
    /// Soft-finger cone ratio `max(|f_t|/(μ·f_N), |m_N|/(γ·f_N))`: above 1 a real contact
    /// would slip or twist; infinite when `f_N ≤ 0` with a non-zero force.
    pub friction_cone_ratio: f64,
    pub contact_point_in_world_m: [f64; 3],
    /// From the tip into the object.
    pub normal_in_world: [f64; 3],
    /// Montana's `η_i = (u_f, v_f, u_o, v_o, ψ)`.
    pub eta_rad: [f64; 5],
    /// `δ`: the holonomic normal constraint's value (0 on the manifold).
    pub penetration_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct EnergyReport {
    pub kinetic_j: f64,
    pub gravity_j: f64,
    pub total_j: f64,
    /// Work of the joint torques since the start.
    pub input_work_j: f64,
    /// `total − (total(0) + input work)`: zero for an exact integration.
    pub balance_error_j: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct ResidualReport {
    /// Largest `|δ|` (holonomic normal constraints).
    pub position_max_m: f64,
    /// Largest `|G·ν̇|` over all rows: m/s for the three translational rows of a contact,
    /// rad/s for its spin row, so the maximum mixes the two units.
    pub velocity_max_m_or_rad_per_s: f64,
    /// Largest `|Δv|` at a contact point (translational slip, normal included).
    pub no_slip_max_m_per_s: f64,
    /// Largest `|nᵀ·(ω_F − ω_O)|`.
    pub no_spin_max_rad_per_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// A contact's normal force became negative: a real contact would separate.
    ContactPulling {
        finger: String,
        time_ns: u64,
        normal_force_n: f64,
    },
    /// A pulling contact pushes again.
    ContactPushing {
        finger: String,
        time_ns: u64,
        normal_force_n: f64,
    },
}
