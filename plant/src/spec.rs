//! What a scenario says about the plant, as written by a user (serde, unvalidated).
//!
//! Conventions (see `ARCHITECTURE.md`, "Physics conventions"): world frame x right, y up,
//! gravity along −y, angles counter-clockwise positive, SI units. Every field name carries
//! its unit. Unknown keys are rejected (`deny_unknown_fields`), so a typo is an error.

use serde::{Deserialize, Serialize};

use crate::integrate::{EmbeddedSpec, Pair};

/// The whole mechanical model: fingers, object, contacts, gravity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// Magnitude of gravity along −y; 0 switches gravity off.
    #[serde(default)]
    pub gravity_m_per_s2: f64,
    pub fingers: Vec<FingerSpec>,
    #[serde(default)]
    pub object: ObjectSpec,
    /// One entry per finger that touches the object.
    #[serde(default)]
    pub contacts: Vec<ContactSpec>,
    /// Which bodies collide besides the fingertips with the object (default: links with the
    /// object, soft and with Coulomb friction).
    #[serde(default)]
    pub collisions: CollisionSpec,
}

/// `[model.collisions]`: contacts of the links, each a capsule (a segment from joint to joint
/// with a radius), with the object, and of the fingers with each other. Link–object contacts
/// are unilateral, soft (`f = k·δ²` on the penetration `δ`) or rigid (`link_contact.rs`),
/// appear anywhere along a link and have stick–slip Coulomb friction like the tips'
/// (`friction.rs`); finger–finger contacts are soft, with the same friction keys
/// (`finger_contact.rs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionSpec {
    /// Links collide with the object (the papers' plant has no such contact: `false` there).
    /// Default: on for a disc, off for a pivoted body or a slab: their models have their
    /// faces only, unbounded lines that a link far along them would cross where the real
    /// body has ended, so a scenario turns them on (`true`) where its links stay near the
    /// faces.
    #[serde(default)]
    pub link_object: Option<bool>,
    /// Fingers collide with each other: every link's capsule and tip's sphere against the other
    /// fingers' (planar fingers share one plane; the papers' plant has no such contact: `false`
    /// there). Default: on when there are two fingers or more.
    #[serde(default)]
    pub finger_finger: Option<bool>,
    /// Capsule radius of every link that does not give its own `radius_m` (0: a segment).
    #[serde(default)]
    pub link_radius_m: f64,
    /// The link–object contacts' normal law: `soft` (default, `k·δ²` with the stiffness below)
    /// or `rigid` (no penetration: a unilateral constraint, touching by an inelastic impact).
    #[serde(default = "default_link_object_model")]
    pub link_object_model: ContactModelSpec,
    /// `k` of the normal force `k·δ²` of the soft link–object contacts and of the finger–finger
    /// contacts (which are soft whatever `link_object_model` says).
    #[serde(default = "default_link_stiffness")]
    pub stiffness_n_per_m2: f64,
    /// The friction law of the link–object and the finger–finger contacts: `coulomb` (default,
    /// stick–slip) or `ideal` (never slips: two fingers touching stick).
    #[serde(default)]
    pub friction: FrictionSpec,
    /// Static coefficient μs of the link–object and finger–finger contacts.
    #[serde(default = "default_mu")]
    pub friction_coefficient: f64,
    /// Kinetic coefficient μk ≤ μs (default: μs).
    #[serde(default)]
    pub kinetic_friction_coefficient: Option<f64>,
}

impl CollisionSpec {
    /// No collisions but the tips' (the papers' idealised plant).
    pub fn none() -> Self {
        Self {
            link_object: Some(false),
            finger_finger: Some(false),
            ..Self::default()
        }
    }
}

impl Default for CollisionSpec {
    fn default() -> Self {
        Self {
            link_object: None,
            finger_finger: None,
            link_radius_m: 0.0,
            link_object_model: default_link_object_model(),
            stiffness_n_per_m2: default_link_stiffness(),
            friction: FrictionSpec::default(),
            friction_coefficient: default_mu(),
            kinetic_friction_coefficient: None,
        }
    }
}

fn default_link_object_model() -> ContactModelSpec {
    ContactModelSpec::Soft
}

fn default_link_stiffness() -> f64 {
    1e6
}

/// A planar serial chain of revolute joints ending in a hemispherical tip.
///
/// Link `j` points along the absolute angle `β_j = β_b + s·(q_1 + … + q_j)`, with
/// `β_b = base_angle_rad, s = +1` for an ordinary finger and `β_b = π − base_angle_rad, s = −1`
/// for a mirrored one (the mirror image about the vertical line through the base), so that a
/// mirrored finger with base angle 0 has its tip at `b + Σ L_j·(−cos Σq, sin Σq)` (paper 001, A-1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingerSpec {
    pub name: String,
    pub base_m: [f64; 2],
    #[serde(default)]
    pub base_angle_rad: f64,
    #[serde(default)]
    pub mirrored: bool,
    /// Radius of the hemispherical tip; its centre is the distal end of the last link.
    pub tip_radius_m: f64,
    pub links: Vec<LinkSpec>,
}

/// One link and the joint that drives it (joint `j` sits at the proximal end of link `j`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkSpec {
    pub length_m: f64,
    /// Distance of the link's centre of mass from its proximal joint, along the link.
    pub com_m: f64,
    pub mass_kg: f64,
    /// Moment of inertia about the link's centre of mass.
    pub inertia_kgm2: f64,
    /// Viscous joint friction `b·q̇` (paper 000 Remark 8, `B_c`).
    #[serde(default)]
    pub viscous_nms_per_rad: f64,
    /// Coulomb joint friction level `C` in `C·tanh(D·q̇)` (paper 000 Remark 8).
    #[serde(default)]
    pub coulomb_nm: f64,
    /// Smoothing gain `D` in `C·tanh(D·q̇)`.
    #[serde(default = "default_coulomb_gain")]
    pub coulomb_gain_s_per_rad: f64,
    /// Capsule radius for link collisions (default: `model.collisions.link_radius_m`); less
    /// than the tip radius, so that the tip's hemisphere, not the last link, touches first.
    #[serde(default)]
    pub radius_m: Option<f64>,
}

fn default_coulomb_gain() -> f64 {
    100.0
}

/// The grasped object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObjectSpec {
    /// Fingers alone.
    #[default]
    None,
    /// A free rigid disc, coordinates (x, y, θ) (paper 000).
    Disc {
        mass_kg: f64,
        inertia_kgm2: f64,
        radius_m: f64,
    },
    /// A body turning about a fixed pivot with one flat face at `face_distance_m` from it
    /// (paper 001 §2). Coordinate θ. Its centre of mass is at the pivot (no gravity torque).
    Pivoted {
        pivot_m: [f64; 2],
        /// Moment of inertia about the pivot.
        inertia_kgm2: f64,
        face_distance_m: f64,
        /// Direction of the face's outward normal at θ = 0, in the object frame
        /// (default π: the face looks towards −x, as in paper 001 Fig. 1).
        #[serde(default = "default_pivot_face_angle")]
        face_normal_angle_rad: f64,
    },
    /// A free body with two parallel flat faces (paper 001 §5), coordinates (x, y, θ) of its
    /// centre of mass. The `left` face looks towards −x and the `right` face towards +x at θ = 0.
    Slab {
        mass_kg: f64,
        inertia_kgm2: f64,
        /// Distance from the centre of mass to the left face (`l_1`).
        left_face_distance_m: f64,
        /// Distance from the centre of mass to the right face (`l_2`).
        right_face_distance_m: f64,
    },
}

fn default_pivot_face_angle() -> f64 {
    std::f64::consts::PI
}

/// A fingertip touching the object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// Name of the finger whose tip makes this contact.
    pub finger: String,
    /// Which surface of the object: `"disc"`, `"face"` (pivoted), `"left"` / `"right"` (slab).
    /// Optional when the object has a single surface.
    #[serde(default)]
    pub surface: Option<String>,
    pub model: ContactModelSpec,
    /// Stiffness `k` of a soft tip, normal force `f = k·δ²`; required for `model = "soft"`.
    #[serde(default)]
    pub stiffness_n_per_m2: Option<f64>,
    #[serde(default)]
    pub rolling: RollingForm,
    /// Tangential law: `coulomb` (default: stick and slip, `friction.rs`) or `ideal` (the
    /// papers' contact that never slips).
    #[serde(default)]
    pub friction: FrictionSpec,
    /// Static Coulomb coefficient μs; with `ideal` friction it only scales the reported cone
    /// ratio |λ|/(μ·f).
    #[serde(default = "default_mu")]
    pub friction_coefficient: f64,
    /// Kinetic coefficient μk ≤ μs (default: μs); `coulomb` friction only.
    #[serde(default)]
    pub kinetic_friction_coefficient: Option<f64>,
}

/// The tangential law of a contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FrictionSpec {
    /// Stick while the tangential force is inside the static cone, slip with the kinetic
    /// force outside it (the physical default).
    #[default]
    Coulomb,
    /// Rolling never slips, whatever the tangential force (the papers' idealisation).
    Ideal,
}

fn default_mu() -> f64 {
    1.0
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactModelSpec {
    /// Paper 000: normal force `k·δ²` from the tip's deformation, rolling as a constraint.
    Soft,
    /// Paper 001: normal contact and rolling both constraints with multipliers.
    Rigid,
}

/// Which rolling condition the plant enforces (derivation in `contact.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RollingForm {
    /// No slip of the material points at the contact point (default).
    #[default]
    Exact,
    /// The papers' literal constraint (paper 000 eqs. 3–4). Identical to `exact` on flat faces.
    Paper,
}

/// Initial state. Angles may be given in radians or degrees (exactly one of each pair).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    /// Joint angles, one list per finger, in model order.
    #[serde(default)]
    pub q_rad: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    pub q_deg: Option<Vec<Vec<f64>>>,
    /// Joint velocities (default zero).
    #[serde(default)]
    pub qdot_rad_per_s: Option<Vec<Vec<f64>>>,
    /// Object centre (disc, slab). Not used for a pivoted object.
    #[serde(default)]
    pub object_position_m: Option<[f64; 2]>,
    #[serde(default)]
    pub object_angle_rad: Option<f64>,
    #[serde(default)]
    pub object_angle_deg: Option<f64>,
    #[serde(default)]
    pub object_velocity_m_per_s: Option<[f64; 2]>,
    #[serde(default)]
    pub object_angular_velocity_rad_per_s: Option<f64>,
    /// What to do with an initial state off the constraint manifold (a rigid contact not on
    /// the surface, or a velocity that violates rolling): `error` (default) or `project`
    /// (move it onto the manifold and report by how much).
    #[serde(default)]
    pub inconsistent: InconsistentInitial,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum InconsistentInitial {
    #[default]
    Error,
    Project,
}

/// How the plant integrates one control period.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SolverSpec {
    pub integrator: IntegratorSpec,
    pub stabilization: Stabilization,
}

impl Default for SolverSpec {
    fn default() -> Self {
        Self {
            integrator: IntegratorSpec::Rk4 { substeps: 1 },
            stabilization: Stabilization::Projection,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum IntegratorSpec {
    /// Classical explicit Runge–Kutta 4 with a fixed number of substeps per control period.
    Rk4 { substeps: u32 },
    /// Dormand–Prince 5(4) embedded pair with step-size control.
    Adaptive {
        relative_tolerance: f64,
        absolute_tolerance: f64,
    },
    /// TR-BDF2 (Matlab's `ode23tb`): implicit, L-stable, with step-size control.
    TrBdf2 {
        relative_tolerance: f64,
        absolute_tolerance: f64,
    },
}

impl IntegratorSpec {
    /// The embedded pair and tolerances of an adaptive integrator (`None`: RK4).
    pub fn embedded(self) -> Option<EmbeddedSpec> {
        let (pair, relative_tolerance, absolute_tolerance) = match self {
            IntegratorSpec::Rk4 { .. } => return None,
            IntegratorSpec::Adaptive {
                relative_tolerance,
                absolute_tolerance,
            } => (Pair::DormandPrince, relative_tolerance, absolute_tolerance),
            IntegratorSpec::TrBdf2 {
                relative_tolerance,
                absolute_tolerance,
            } => (Pair::TrBdf2, relative_tolerance, absolute_tolerance),
        };
        Some(EmbeddedSpec {
            pair,
            relative_tolerance,
            absolute_tolerance,
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Stabilization {
    /// Project positions and velocities onto the constraint manifold after every step.
    Projection,
    /// Baumgarte's method (paper 000's choice): `c̈ + 2α·ċ + β²·c = 0`, no projection.
    Baumgarte { alpha_per_s: f64, beta_per_s: f64 },
    /// Neither (to measure drift).
    None,
}
