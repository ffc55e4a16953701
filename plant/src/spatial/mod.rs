//! # The 3-D plant of paper 002
//!
//! Fingers as 3-D serial chains of revolute joints with spherical tips, grasping a free rigid
//! object (6 DoF) through soft-finger contacts: no slip and no spin about the normal (paper
//! 002, Nakashima, Nagase & Hayakawa, eqs. 13–18), solved for accelerations and contact
//! forces at every evaluation, integrated explicitly (RK4 or Dormand–Prince 5(4)) and
//! projected back onto the constraints after every accepted step.
//!
//! ## Conventions
//! * World frame: any right-handed frame; gravity is the vector `gravity_in_world_m_per_s2`.
//!   SI units, angles in radians.
//! * **Finger** (URDF subset): joint `j` has a fixed transform from the previous frame (the
//!   world for joint 0) — translation `origin_in_parent_m`, then rotation `origin_rpy_rad`
//!   (fixed-axis roll-pitch-yaw, `R = Rz(yaw)·Ry(pitch)·Rx(roll)`) — and then turns by `q_j`
//!   about the unit `axis_in_joint`; the result is link `j`'s frame. Link `j` has its mass,
//!   centre of mass and inertia about the centre of mass in that frame
//!   (`[ixx, iyy, izz, ixy, ixz, iyz]`). The tip sphere (radius, centre) is fixed to the last link.
//! * **Object**: position `p_O` of its centre of mass and unit quaternion `q_O = [w, x, y, z]`
//!   (object axes in the world, no Euler singularity); velocities `v_O` and `ω_O` in the
//!   world; `q̇_O = ½·(0, ω_O)⊗q_O`, renormalised after every accepted step.
//! * Generalised velocities `ν̇ = [θ̇_1, …, θ̇_F, v_O, ω_O]`; state
//!   `[θ, p_O, q_O, θ̇, v_O, ω_O, input work]`.
//! * **Contact** (see [`contact`]): normal `n` from the tip into the object, force on the
//!   object `F_C = [f_x, f_y, f_N, m_N]` in the tip's contact frame `Σ_CF`, `f_N > 0` pushing.
//! * **Friction cone**: the soft-finger model of Murray, Li & Sastry, *A Mathematical
//!   Introduction to Robotic Manipulation* (1994), §5.2: `√(f_x² + f_y²) ≤ μ·f_N`,
//!   `|m_N| ≤ γ·f_N`; the report gives `max(|f_t|/(μ·f_N), |m_N|/(γ·f_N))` (> 1: would slip).
//!
//! ## Not (yet) modelled
//! Contacts are bilateral: a pulling contact (`f_N < 0`) is reported as an event, it does not
//! separate, and the friction cone is reported, not enforced (no slip model). No joint
//! friction. The object's surface is a sphere (other surfaces implement
//! [`surface::ObjectSurface`]). Specs follow URDF's joint convention but URDF files are not
//! read. Scenarios and the bus do not know this plant yet.
//!
//! ## Modules
//! * [`spec`] (serde) ⇒ [`model`] (validated, immutable; [`ModelError`] names the key);
//! * [`chain`], [`surface`], [`contact`], [`dynamics`] — the stages of one evaluation;
//! * [`plant`] — [`Plant`]: model + data, one control period per [`Plant::step`];
//! * [`report`] — what every step reports.

pub mod chain;
pub mod contact;
pub mod dynamics;
pub mod model;
pub mod plant;
pub mod report;
pub mod spec;
pub mod surface;

pub use model::{Model, ModelError};
pub use plant::{InitError, Plant};
pub use report::{Event, StepReport};
pub use spec::{InitialSpec, ModelSpec};
