//! What a controller is allowed to see.

use serde::{Deserialize, Serialize};

use crate::ControllerError;

/// One sample of the scenario's sensors at simulation time `time_ns`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Observation {
    /// Control step index `k`.
    pub step: u64,
    pub time_ns: u64,
    /// All joint angles, finger after finger in model order.
    pub q_rad: Vec<f64>,
    pub qdot_rad_per_s: Vec<f64>,
    /// Object centre (disc, slab) or pivot, when a position sensor is fitted.
    pub object_position_m: Option<[f64; 2]>,
    /// Object angle (counter-clockwise), when an angle sensor is fitted (vision, paper 001).
    pub object_angle_rad: Option<f64>,
    /// Object angular velocity, given with the angle sensor.
    pub object_angular_velocity_rad_per_s: Option<f64>,
}

impl Observation {
    pub fn time_s(&self) -> f64 {
        self.time_ns as f64 * 1e-9
    }

    /// The measured object angle and (when `with_rate`) angular velocity in the papers'
    /// clockwise convention (`θ_paper = −θ_plant`); a missing sensor is an error naming `law`.
    /// Without `with_rate` the rate is 0.
    pub fn clockwise_angle(&self, law: &'static str, with_rate: bool) -> Result<(f64, f64), ControllerError> {
        let theta = self.object_angle_rad.ok_or(ControllerError::MissingSensor {
            law,
            sensor: "object angle",
        })?;
        let rate = if with_rate {
            self.object_angular_velocity_rad_per_s
                .ok_or(ControllerError::MissingSensor {
                    law,
                    sensor: "object angular velocity",
                })?
        } else {
            0.0
        };
        Ok((-theta, -rate))
    }
}
