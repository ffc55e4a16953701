//! # handsim-controller
//!
//! Control laws: a [`Controller`] maps simulation time and an [`Observation`] (only what the
//! scenario's sensors give) to joint torques. Pure computation: no I/O, no clock — time comes
//! in the observation.
//!
//! A law is chosen by a [`ControllerSpec`] (the scenario's `[controller]` table, tagged by
//! `law`) and built with [`build`] from the controller's own model knowledge, which defaults to
//! the plant's model (so that a model-mismatch study changes only the controller's copy).

pub mod baseline;
pub mod observation;

use handsim_plant::{Model, ModelError, ModelSpec};
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use observation::Observation;

/// A control law with its state.
pub trait Controller: Send {
    /// Forget any internal state (a controller that takes over mid-run is reset first).
    fn reset(&mut self);
    /// Observation at time `obs.time_ns` ⇒ one torque per joint (all fingers, model order),
    /// written into `torques_nm` (whose length is the joint count).
    fn step(&mut self, obs: &Observation, torques_nm: &mut [f64]) -> Result<(), ControllerError>;
    /// The law's internal quantities after the last `step` (desired forces, errors, estimates,
    /// diagnostics), as `(name, value)` pairs with units in the names; recorded beside the
    /// plant's outputs and usable by scenario expectations as `controller.<name>`.
    fn signals(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
}

/// The scenario's `[controller]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "law", rename_all = "snake_case", deny_unknown_fields)]
pub enum ControllerSpec {
    /// τ = 0.
    Zero,
    /// τ = −K_p·(q − q_d) − K_d·q̇ (+ g(q) when `gravity_compensation`); q_d defaults to the
    /// first observed posture (a hold).
    JointPd(baseline::JointPdGains),
    /// τ = g(q): the fingers float under gravity.
    GravityCompensation,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControllerError {
    #[error("controller model knowledge: {0}")]
    Model(#[from] ModelError),
    #[error("controller.{key}: {problem}")]
    Gains { key: String, problem: String },
    #[error("law {law:?} needs the {sensor} sensor, which this scenario does not provide")]
    MissingSensor { law: &'static str, sensor: &'static str },
    #[error("observation has {got} joint values, the controller's model has {expected} joints")]
    ObservationLength { expected: usize, got: usize },
}

/// Spec and model knowledge ⇒ a ready controller.
pub fn build(spec: &ControllerSpec, knowledge: &ModelSpec) -> Result<Box<dyn Controller>, ControllerError> {
    let model = Model::new(knowledge)?;
    Ok(match spec {
        ControllerSpec::Zero => Box::new(baseline::Zero),
        ControllerSpec::JointPd(gains) => Box::new(baseline::JointPd::new(model, gains.clone())?),
        ControllerSpec::GravityCompensation => Box::new(baseline::GravityCompensation::new(model)),
    })
}
