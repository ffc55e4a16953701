//! Baselines: zero torque, constant torques, joint PD to a posture, gravity compensation.

use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::{InitialSpec, Model};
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

/// What a [`JointPd`] without `target_q_rad` holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum JointPdTarget {
    /// The posture it observes when it becomes active — its first state, and again after
    /// every takeover (a hold of wherever the fingers are).
    #[default]
    AtTakeover,
    /// The scenario's initial posture (`[initial] q_rad` or `q_deg`), whenever it takes over.
    Initial,
}

/// Gains of [`JointPd`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointPdGains {
    pub kp_nm_per_rad: f64,
    pub kd_nms_per_rad: f64,
    /// Target posture, one list per finger; without it, `target` says which posture.
    #[serde(default)]
    pub target_q_rad: Option<Vec<Vec<f64>>>,
    /// The target without `target_q_rad`.
    #[serde(default)]
    pub target: JointPdTarget,
    /// Add the model's gravity torque g(q).
    #[serde(default)]
    pub gravity_compensation: bool,
}

/// Joint PD: `τ = −K_p·(q − q_d) − K_d·q̇ [+ g(q)]`.
pub struct JointPd {
    model: Model,
    gains: JointPdGains,
    target: Option<Vec<f64>>,
    /// `None`: the posture at takeover.
    configured_target: Option<Vec<f64>>,
}

impl JointPd {
    /// `initial` is the scenario's initial state (the target of [`JointPdTarget::Initial`]).
    pub fn new(model: Model, gains: JointPdGains, initial: &InitialSpec) -> Result<Self, ControllerError> {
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
        let per_finger = |key: &str, lists: &[Vec<f64>]| {
            if lists.len() != model.fingers().len()
                || lists.iter().zip(model.fingers()).any(|(l, f)| l.len() != f.dof())
            {
                return Err(ControllerError::Gains {
                    key: key.into(),
                    problem: "needs one list per finger with one angle per joint".into(),
                });
            }
            Ok(lists.concat())
        };
        let configured_target = match (&gains.target_q_rad, gains.target) {
            (Some(_), JointPdTarget::Initial) => {
                return Err(ControllerError::Gains {
                    key: "target".into(),
                    problem: "target = \"initial\" and target_q_rad are two targets: give one".into(),
                })
            }
            (Some(lists), JointPdTarget::AtTakeover) => Some(per_finger("target_q_rad", lists)?),
            (None, JointPdTarget::Initial) => {
                let lists = initial.joint_angles_rad().map_err(|e| ControllerError::Gains {
                    key: "target".into(),
                    problem: format!("target = \"initial\" needs the scenario's initial posture: {e}"),
                })?;
                Some(per_finger("target", &lists)?)
            }
            (None, JointPdTarget::AtTakeover) => None,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::{observation, paper000_model, torques};

    /// Four joints per finger, in degrees: the plant converts `q_deg`, and so must the target.
    fn initial() -> InitialSpec {
        InitialSpec {
            q_deg: Some(vec![vec![40.0, 60.0, 30.0, 10.0], vec![50.0, 45.0, 45.0, 10.0]]),
            ..Default::default()
        }
    }

    fn joint_pd(target_q_rad: Option<Vec<Vec<f64>>>, target: JointPdTarget) -> Result<JointPd, ControllerError> {
        let gains = JointPdGains {
            kp_nm_per_rad: 2.0,
            kd_nms_per_rad: 0.5,
            target_q_rad,
            target,
            gravity_compensation: false,
        };
        JointPd::new(Model::new(&paper000_model(0.0)).unwrap(), gains, &initial())
    }

    /// `τ_i = −2·(q_i − q_d,i) − 0.5·q̇_i`.
    fn expected(q: &[f64], qdot: &[f64], q_d: &[f64]) -> Vec<f64> {
        (0..q.len()).map(|i| -2.0 * (q[i] - q_d[i]) - 0.5 * qdot[i]).collect()
    }

    #[test]
    fn joint_pd_holds_the_posture_at_each_takeover_by_default() {
        let mut pd = joint_pd(None, JointPdTarget::default()).unwrap();
        let (first, qdot) = (vec![0.1; 8], vec![0.3; 8]);
        assert_eq!(
            torques(&mut pd, &observation(&first, &qdot)).unwrap(),
            expected(&first, &qdot, &first)
        );
        let later = vec![0.4; 8];
        assert_eq!(
            torques(&mut pd, &observation(&later, &qdot)).unwrap(),
            expected(&later, &qdot, &first),
            "the target stays the first posture while active"
        );
        pd.reset();
        assert_eq!(
            torques(&mut pd, &observation(&later, &qdot)).unwrap(),
            expected(&later, &qdot, &later),
            "a takeover retargets to the posture it finds"
        );
    }

    #[test]
    fn joint_pd_with_target_initial_returns_to_the_scenario_initial_posture_after_a_takeover() {
        let mut pd = joint_pd(None, JointPdTarget::Initial).unwrap();
        let q_initial: Vec<f64> = initial()
            .q_deg
            .unwrap()
            .concat()
            .iter()
            .map(|d| d.to_radians())
            .collect();
        let (q, qdot) = (vec![0.4; 8], vec![0.3; 8]);
        for _ in 0..2 {
            assert_eq!(
                torques(&mut pd, &observation(&q, &qdot)).unwrap(),
                expected(&q, &qdot, &q_initial)
            );
            pd.reset();
        }
    }

    #[test]
    fn joint_pd_refuses_two_targets_and_a_target_of_the_wrong_shape() {
        let e = joint_pd(Some(vec![vec![0.0; 4], vec![0.0; 4]]), JointPdTarget::Initial)
            .err()
            .unwrap();
        assert!(
            matches!(&e, ControllerError::Gains { key, .. } if key == "target"),
            "{e}"
        );
        let e = joint_pd(Some(vec![vec![0.0; 4]]), JointPdTarget::AtTakeover)
            .err()
            .unwrap();
        assert!(
            matches!(&e, ControllerError::Gains { key, .. } if key == "target_q_rad"),
            "{e}"
        );
        let gains = JointPdGains {
            kp_nm_per_rad: 1.0,
            kd_nms_per_rad: 0.0,
            target_q_rad: None,
            target: JointPdTarget::Initial,
            gravity_compensation: false,
        };
        let model = Model::new(&paper000_model(0.0)).unwrap();
        let e = JointPd::new(model, gains, &InitialSpec::default()).err().unwrap();
        assert!(e.to_string().contains("joint angles are missing"), "{e}");
    }
}
