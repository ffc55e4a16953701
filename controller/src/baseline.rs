//! Baselines: zero torque, constant torques, joint PD to a posture, gravity compensation.

use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::Model;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::{Controller, ControllerError, Observation};

/// τ = 0.
pub struct Zero;

impl Controller for Zero {
    fn reset(&mut self) {}
    fn step(&mut self, _obs: &Observation, torques_nm: &mut [f64]) -> Result<(), ControllerError> {
        torques_nm.fill(0.0);
        Ok(())
    }
}

/// The torques of [`ConstantTorque`], one list per finger.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstantTorqueGains {
    pub torques_nm: Vec<Vec<f64>>,
}

/// `τ = τ_0`, held whatever the state (an open-loop squeeze or push).
pub struct ConstantTorque {
    torques_nm: Vec<f64>,
}

impl ConstantTorque {
    pub fn new(model: &Model, gains: &ConstantTorqueGains) -> Result<Self, ControllerError> {
        let lists = &gains.torques_nm;
        if lists.len() != model.fingers().len() || lists.iter().zip(model.fingers()).any(|(l, f)| l.len() != f.dof()) {
            return Err(ControllerError::Gains {
                key: "torques_nm".into(),
                problem: format!(
                    "needs one list per finger with one torque per joint (fingers have {:?} joints, given {:?})",
                    model.fingers().iter().map(|f| f.dof()).collect::<Vec<_>>(),
                    lists.iter().map(Vec::len).collect::<Vec<_>>()
                ),
            });
        }
        let torques_nm = lists.concat();
        if let Some(bad) = torques_nm.iter().find(|t| !t.is_finite()) {
            return Err(ControllerError::Gains {
                key: "torques_nm".into(),
                problem: format!("{bad} is not a finite torque"),
            });
        }
        Ok(Self { torques_nm })
    }
}

impl Controller for ConstantTorque {
    fn reset(&mut self) {}
    fn step(&mut self, _obs: &Observation, torques_nm: &mut [f64]) -> Result<(), ControllerError> {
        torques_nm.copy_from_slice(&self.torques_nm);
        Ok(())
    }
}

/// Gains of [`JointPd`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointPdGains {
    pub kp_nm_per_rad: f64,
    pub kd_nms_per_rad: f64,
    /// Target posture, one list per finger; default: the first observed posture.
    #[serde(default)]
    pub target_q_rad: Option<Vec<Vec<f64>>>,
    /// Add the model's gravity torque g(q).
    #[serde(default)]
    pub gravity_compensation: bool,
}

/// Joint PD: `τ = −K_p·(q − q_d) − K_d·q̇ [+ g(q)]`.
pub struct JointPd {
    model: Model,
    gains: JointPdGains,
    target: Option<Vec<f64>>,
    configured_target: Option<Vec<f64>>,
}

impl JointPd {
    pub fn new(model: Model, gains: JointPdGains) -> Result<Self, ControllerError> {
        for (key, v) in [
            ("kp_nm_per_rad", gains.kp_nm_per_rad),
            ("kd_nms_per_rad", gains.kd_nms_per_rad),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ControllerError::Gains {
                    key: key.into(),
                    problem: format!("{v} must be a finite number, 0 or more"),
                });
            }
        }
        let configured_target = match &gains.target_q_rad {
            None => None,
            Some(lists) => {
                if lists.len() != model.fingers().len()
                    || lists.iter().zip(model.fingers()).any(|(l, f)| l.len() != f.dof())
                {
                    return Err(ControllerError::Gains {
                        key: "target_q_rad".into(),
                        problem: "needs one list per finger with one angle per joint".into(),
                    });
                }
                Some(lists.concat())
            }
        };
        Ok(Self {
            model,
            gains,
            target: configured_target.clone(),
            configured_target,
        })
    }
}

impl Controller for JointPd {
    fn reset(&mut self) {
        self.target = self.configured_target.clone();
    }

    fn step(&mut self, obs: &Observation, torques_nm: &mut [f64]) -> Result<(), ControllerError> {
        check_length(&self.model, obs)?;
        let target = self.target.get_or_insert_with(|| obs.q_rad.clone());
        for (i, tau) in torques_nm.iter_mut().enumerate() {
            *tau = -self.gains.kp_nm_per_rad * (obs.q_rad[i] - target[i])
                - self.gains.kd_nms_per_rad * obs.qdot_rad_per_s[i];
        }
        if self.gains.gravity_compensation {
            add_gravity(&self.model, obs, torques_nm);
        }
        Ok(())
    }
}

/// `τ = g(q)`.
pub struct GravityCompensation {
    model: Model,
}

impl GravityCompensation {
    pub fn new(model: Model) -> Self {
        Self { model }
    }
}

impl Controller for GravityCompensation {
    fn reset(&mut self) {}
    fn step(&mut self, obs: &Observation, torques_nm: &mut [f64]) -> Result<(), ControllerError> {
        check_length(&self.model, obs)?;
        torques_nm.fill(0.0);
        add_gravity(&self.model, obs, torques_nm);
        Ok(())
    }
}

pub(crate) fn check_length(model: &Model, obs: &Observation) -> Result<(), ControllerError> {
    let expected = model.joint_count();
    if obs.q_rad.len() != expected || obs.qdot_rad_per_s.len() != expected {
        return Err(ControllerError::ObservationLength {
            expected,
            got: obs.q_rad.len().min(obs.qdot_rad_per_s.len()),
        });
    }
    Ok(())
}

/// Adds the model's generalised gravity `g(q)` (the torque that holds the fingers still).
pub(crate) fn add_gravity(model: &Model, obs: &Observation, torques_nm: &mut [f64]) {
    let mut g = DVector::zeros(model.joint_count());
    for finger in model.fingers() {
        let r = finger.dofs();
        let kin = FingerKinematics::at(finger, &obs.q_rad[r.clone()], &obs.qdot_rad_per_s[r]);
        kin.gravity(finger, model.gravity_m_per_s2(), &mut g, finger.first_dof);
    }
    for (t, gi) in torques_nm.iter_mut().zip(g.iter()) {
        *t += gi;
    }
}
