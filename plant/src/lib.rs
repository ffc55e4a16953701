//! # handsim-plant
//!
//! The fingers + object physics of papers 000 (soft hemispherical tips rolling on a disc) and
//! 001 (rigid tips rolling on flat faces): planar serial-chain fingers, a grasped object, and
//! contacts whose rolling is enforced as a constraint, integrated exactly (constrained
//! equations solved for accelerations and multipliers, explicit Runge–Kutta, projection onto
//! the constraint manifold).
//!
//! Pure computation: no I/O, no clock (time is an input in integer nanoseconds), no async.
//!
//! * [`spec`] — what a scenario says (serde); [`model`] — the validated, immutable model;
//! * [`kinematics`], [`contact`], [`dynamics`] — the stages of one evaluation;
//! * [`friction`], [`collision`], [`link_contact`], [`finger_contact`] — stick–slip, link and
//!   finger–finger contacts of the physical plant; [`clearance`] — the bound that settles
//!   apart ones cheaply;
//! * [`integrate`] — RK4, Dormand–Prince 5(4) and TR-BDF2;
//! * [`simulation`] — [`Plant`]: model + data, one control period per [`Plant::step`];
//! * [`report`] — what every step reports.

pub mod clearance;
pub mod collision;
pub mod contact;
pub mod dynamics;
pub mod finger_contact;
pub mod friction;
pub mod integrate;
pub mod kinematics;
pub mod link_contact;
pub mod model;
pub mod report;
pub mod simulation;
pub mod spatial;
pub mod spec;

pub use model::{Model, ModelError};
pub use report::{PlantEvent, StepReport};
pub use simulation::{InitError, Plant, StepError};
pub use spec::{FrictionSpec, InitialSpec, IntegratorSpec, ModelSpec, SolverSpec, Stabilization};
