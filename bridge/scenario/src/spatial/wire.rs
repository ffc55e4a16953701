//! The 3-D plant and paper 002's controller ⇄ schema messages. Bit-exact copies of `f64`s, as
//! for the planar plant.

use handsim_controller::paper002::SpatialObservation;
use handsim_plant::spatial::chain::ChainKinematics;
use handsim_plant::spatial::report::{ContactReport, ObjectReport};
use handsim_plant::spatial::{Event as PlantEvent, Model, Plant, StepReport};
use handsim_schemas::{
    Command, Description, EnergyTruth, Event, ObjectGeometry, ObjectKind, ObjectState3d, ObjectTruth3d, Sensors, Space,
    SpatialContactTruth, SpatialGroundTruth, SpatialResidualTruth, SpatialTipTruth, State,
};

use crate::kind::describe_fingers;
use crate::{InitialProjection, LawError, SimPlant};

impl SimPlant for Plant {
    type Report = StepReport;
    type Truth = SpatialGroundTruth;
    const SPACE: Space = Space::Spatial;

    fn joint_count(&self) -> usize {
        self.model().joint_count()
    }
    fn report(&self) -> &StepReport {
        Plant::report(self)
    }
    fn advance(&mut self, period_ns: u64, torques_nm: &[f64]) -> Result<(), String> {
        self.step(period_ns, torques_nm).map(|_| ()).map_err(|e| e.to_string())
    }
    fn initial_projection(&self) -> InitialProjection {
        self.data().initial_adjustment.into()
    }
    fn state(&self, sensors: Sensors, active_controller: &str) -> State {
        state(Plant::report(self), sensors, active_controller)
    }
    fn events(&self) -> Vec<Event> {
        Plant::report(self).events.iter().map(event).collect()
    }
    fn ground_truth(&self, torques_nm: &[f64], command: Option<&Command>) -> SpatialGroundTruth {
        ground_truth(self.model(), Plant::report(self), torques_nm, command)
    }
}

/// The 3-D plant's description: fingers and joints (named `<finger>.q<j>` as for planar
/// plants), the sphere's radius, the sensors.
pub fn description(
    model: &Model,
    session: &str,
    scenario: &str,
    control_period_ns: u64,
    sensors: Sensors,
) -> Description {
    let fingers = model
        .fingers()
        .iter()
        .map(|f| (f.name.as_str(), f.dof(), f.tip_radius_m));
    Description {
        object: ObjectKind::Sphere,
        object_geometry: ObjectGeometry {
            radius_m: Some(model.object().surface.radius_m),
            faces: Vec::new(),
        },
        space: Space::Spatial,
        ..describe_fingers(fingers, session, scenario, control_period_ns, sensors)
    }
}

/// What the controller may see of a 3-D report: the joints, and the object through `sensors`
/// (position and linear velocity; orientation and angular velocity).
/// Its `instance` is empty: the plant service stamps its own on what it publishes.
pub fn state(report: &StepReport, sensors: Sensors, active_controller: &str) -> State {
    let o = &report.object;
    let position = |v: [f64; 3]| sensors.object_position.then_some(v);
    let angle = sensors.object_angle;
    State {
        k: report.step,
        time_ns: report.time_ns,
        active_controller: active_controller.into(),
        q_rad: report.q_rad.clone(),
        qdot_rad_per_s: report.qdot_rad_per_s.clone(),
        object_position_m: None,
        object_angle_rad: None,
        object_angular_velocity_rad_per_s: None,
        object_3d: Some(ObjectState3d {
            position_in_world_m: position(o.position_in_world_m),
            velocity_in_world_m_per_s: position(o.velocity_in_world_m_per_s),
            orientation_wxyz: angle.then_some(o.orientation_wxyz),
            angular_velocity_in_world_rad_per_s: angle.then_some(o.angular_velocity_in_world_rad_per_s),
        }),
        instance: String::new(),
    }
}

/// A 3-D state ⇒ paper 002's observation (it needs the object's full motion), or which part
/// the state lacks.
pub fn observation(state: &State) -> Result<SpatialObservation, LawError> {
    let missing = |what: &str| {
        LawError::Observation(format!(
            "state {} has no {what}: paper 002's law needs the object's position, orientation and velocities (a 3-D plant with both object sensors)",
            state.k
        ))
    };
    let o = state.object_3d.as_ref().ok_or_else(|| missing("object_3d"))?;
    Ok(SpatialObservation {
        time_ns: state.time_ns,
        q_rad: state.q_rad.clone(),
        qdot_rad_per_s: state.qdot_rad_per_s.clone(),
        object_position_in_world_m: o.position_in_world_m.ok_or_else(|| missing("object position"))?,
        object_orientation_wxyz: o.orientation_wxyz.ok_or_else(|| missing("object orientation"))?,
        object_velocity_in_world_m_per_s: o.velocity_in_world_m_per_s.ok_or_else(|| missing("object velocity"))?,
        object_angular_velocity_in_world_rad_per_s: o
            .angular_velocity_in_world_rad_per_s
            .ok_or_else(|| missing("object angular velocity"))?,
    })
}

pub fn event(e: &PlantEvent) -> Event {
    match e.clone() {
        PlantEvent::ContactPulling {
            finger,
            time_ns,
            normal_force_n,
        } => Event::ContactPulling {
            finger,
            time_ns,
            normal_force_n,
        },
        PlantEvent::ContactPushing {
            finger,
            time_ns,
            normal_force_n,
        } => Event::ContactPushing {
            finger,
            time_ns,
            normal_force_n,
        },
    }
}

/// What the 3-D plant applied and reached over one step ⇒ its ground truth (joint origins
/// from the chains' kinematics at the report's `q`).
pub fn ground_truth(
    model: &Model,
    report: &StepReport,
    torques_nm: &[f64],
    command: Option<&Command>,
) -> SpatialGroundTruth {
    let tips = model
        .fingers()
        .iter()
        .zip(&report.tip_center_in_world_m)
        .map(|(f, tip)| {
            let q = &report.q_rad[f.dofs()];
            let kinematics = ChainKinematics::at(f, q, &vec![0.0; f.dof()]);
            SpatialTipTruth {
                joints_in_world_m: kinematics.joint_in_world_m.iter().map(|&p| p.into()).collect(),
                tip_center_in_world_m: *tip,
            }
        })
        .collect();
    let e = &report.energy;
    let r = &report.residuals;
    SpatialGroundTruth {
        k: report.step,
        time_ns: report.time_ns,
        q_rad: report.q_rad.clone(),
        qdot_rad_per_s: report.qdot_rad_per_s.clone(),
        torques_nm: torques_nm.to_vec(),
        controller_id: command.map(|c| c.controller_id.clone()),
        object: object_truth(&report.object),
        tips,
        contacts: report.contacts.iter().map(contact_truth).collect(),
        energy: EnergyTruth {
            kinetic_j: e.kinetic_j,
            gravity_j: e.gravity_j,
            elastic_j: 0.0,
            total_j: e.total_j,
            dissipated_j: 0.0,
            input_work_j: e.input_work_j,
            impact_loss_j: 0.0,
            contact_friction_j: 0.0,
            balance_error_j: e.balance_error_j,
        },
        residuals: SpatialResidualTruth {
            position_max_m: r.position_max_m,
            velocity_max_m_or_rad_per_s: r.velocity_max_m_or_rad_per_s,
            no_slip_max_m_per_s: r.no_slip_max_m_per_s,
            no_spin_max_rad_per_s: r.no_spin_max_rad_per_s,
        },
        events: report.events.iter().map(event).collect(),
        signals: command.map(|c| c.signals.clone()).unwrap_or_default(),
    }
}

fn object_truth(o: &ObjectReport) -> ObjectTruth3d {
    ObjectTruth3d {
        position_in_world_m: o.position_in_world_m,
        orientation_wxyz: o.orientation_wxyz,
        velocity_in_world_m_per_s: o.velocity_in_world_m_per_s,
        angular_velocity_in_world_rad_per_s: o.angular_velocity_in_world_rad_per_s,
    }
}

fn contact_truth(c: &ContactReport) -> SpatialContactTruth {
    SpatialContactTruth {
        finger: c.finger.clone(),
        normal_force_n: c.normal_force_n,
        tangential_force_n: c.tangential_force_n,
        contact_frame_x_in_world: c.contact_frame_x_in_world,
        spin_moment_nm: c.spin_moment_nm,
        friction_cone_ratio: c.friction_cone_ratio,
        contact_point_in_world_m: c.contact_point_in_world_m,
        normal_in_world: c.normal_in_world,
        eta_rad: c.eta_rad,
        penetration_m: c.penetration_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handsim_controller::paper002::setups;

    #[test]
    fn state_carries_the_observation_bit_for_bit_and_sensors_hide_parts() {
        let setup = setups::four_and_three_dof_fingers().unwrap();
        let plant = Plant::new(Model::new(&setup.model).unwrap(), setup.integrator, &setup.initial).unwrap();
        let all = Sensors {
            object_position: true,
            object_angle: true,
        };
        let state = state(plant.report(), all, "c");
        let bytes = handsim_wire::codec::encode(&state).unwrap();
        let decoded: State = handsim_wire::codec::decode(&bytes).unwrap();
        let obs = observation(&decoded).unwrap();
        let direct = SpatialObservation::from_report(plant.report());
        assert_eq!(obs.q_rad, direct.q_rad);
        assert_eq!(obs.object_orientation_wxyz, direct.object_orientation_wxyz);
        assert_eq!(
            obs.object_angular_velocity_in_world_rad_per_s,
            direct.object_angular_velocity_in_world_rad_per_s
        );
        assert_eq!(obs.object_position_in_world_m, direct.object_position_in_world_m);

        let blind = Sensors {
            object_position: true,
            object_angle: false,
        };
        let err = observation(&super::state(plant.report(), blind, "c")).unwrap_err();
        assert!(err.to_string().contains("no object orientation"), "{err}");
    }

    #[test]
    fn ground_truth_chains_start_at_the_bases_and_end_next_to_the_tips() {
        let setup = setups::two_three_dof_fingers().unwrap();
        let model = Model::new(&setup.model).unwrap();
        let plant = Plant::new(model.clone(), setup.integrator, &setup.initial).unwrap();
        let gt = plant.ground_truth(&[0.0; 6], None);
        assert_eq!(gt.tips.len(), 2);
        for (f, tip) in model.fingers().iter().zip(&gt.tips) {
            assert_eq!(tip.joints_in_world_m.len(), f.dof());
            // The last link runs from the last joint to the tip centre: a non-zero length.
            let last = tip.joints_in_world_m[f.dof() - 1];
            let d: f64 = (0..3).map(|i| (tip.tip_center_in_world_m[i] - last[i]).powi(2)).sum();
            assert!(d.sqrt() > 1e-3, "{tip:?}");
        }
        assert_eq!(gt.contacts.len(), 2);
        assert_eq!(
            gt.residuals.no_spin_max_rad_per_s,
            plant.report().residuals.no_spin_max_rad_per_s
        );
    }
}
