//! What a scenario says about a 3-D plant, as written by a user (serde, unvalidated).
//!
//! Vectors are lists so that a wrong length is a [`super::ModelError`] naming the key, not a
//! parse error. Unknown keys are rejected.

use serde::{Deserialize, Serialize};

pub use crate::spec::{InconsistentInitial, IntegratorSpec};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// Gravity vector in the world frame (e.g. `[0, 0, -9.81]`).
    pub gravity_in_world_m_per_s2: Vec<f64>,
    #[serde(default)]
    pub fingers: Vec<FingerSpec>,
    pub object: ObjectSpec,
    /// One entry per finger touching the object.
    #[serde(default)]
    pub contacts: Vec<ContactSpec>,
}

/// A serial chain of revolute joints ending in a spherical tip fixed to its last link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingerSpec {
    pub name: String,
    pub joints: Vec<JointSpec>,
    pub tip_radius_m: f64,
    /// Centre of the tip sphere in the last link's frame.
    pub tip_center_in_link_m: Vec<f64>,
}

/// One revolute joint and the link it drives (URDF convention: `origin`, then `axis`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// Translation of the joint frame in the previous link's frame (the world for joint 0).
    pub origin_in_parent_m: Vec<f64>,
    /// Fixed-axis roll, pitch, yaw of the joint frame relative to the previous frame:
    /// `R = Rz(yaw)·Ry(pitch)·Rx(roll)` (URDF `rpy`).
    #[serde(default = "zero3")]
    pub origin_rpy_rad: Vec<f64>,
    /// Rotation axis in the joint frame (normalised on validation).
    pub axis_in_joint: Vec<f64>,
    pub mass_kg: f64,
    /// Centre of mass in the link frame.
    pub com_in_link_m: Vec<f64>,
    /// Inertia about the centre of mass in link axes, `[ixx, iyy, izz, ixy, ixz, iyz]`.
    pub inertia_about_com_kgm2: Vec<f64>,
}

fn zero3() -> Vec<f64> {
    vec![0.0; 3]
}

/// The free rigid object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    pub mass_kg: f64,
    /// Inertia about the centre of mass in object axes, `[ixx, iyy, izz, ixy, ixz, iyz]`.
    pub inertia_about_com_kgm2: Vec<f64>,
    pub surface: SurfaceSpec,
}

/// The object's contact surface, in the object frame (origin at the centre of mass).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SurfaceSpec {
    /// A sphere centred on the centre of mass.
    Sphere { radius_m: f64 },
}

/// A soft-finger contact: no slip, no spin about the normal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    pub finger: String,
    /// Coulomb coefficient μ, used only for the reported friction-cone ratio.
    #[serde(default = "one")]
    pub friction_coefficient: f64,
    /// Torsional coefficient γ (m): the spin moment allowed is `γ·f_N` (reported ratio only).
    #[serde(default = "default_torsional")]
    pub torsional_friction_m: f64,
}

fn one() -> f64 {
    1.0
}

fn default_torsional() -> f64 {
    0.01
}

/// Initial state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    /// Joint angles, one list per finger, in model order.
    #[serde(default)]
    pub q_rad: Vec<Vec<f64>>,
    /// Joint velocities (default zero).
    #[serde(default)]
    pub qdot_rad_per_s: Option<Vec<Vec<f64>>>,
    pub object_position_in_world_m: [f64; 3],
    /// Unit quaternion `[w, x, y, z]` of the object frame in the world (normalised on start;
    /// default identity).
    #[serde(default)]
    pub object_orientation_wxyz: Option<[f64; 4]>,
    #[serde(default)]
    pub object_velocity_in_world_m_per_s: [f64; 3],
    #[serde(default)]
    pub object_angular_velocity_in_world_rad_per_s: [f64; 3],
    /// A start off the contact constraints: `error` (default) or `project` onto them.
    #[serde(default)]
    pub inconsistent: InconsistentInitial,
}
