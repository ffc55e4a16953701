//! The planar plant ⇄ bus messages: its [`SimPlant`] implementation and the conversions.
//! Pure functions, bit-exact copies of `f64`s (MessagePack float64 is lossless, so a state
//! that crossed the bus is the state the plant reported).

use handsim_controller::Observation;
use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::model::{Face, Object};
use handsim_plant::report::{ContactReport, EnergyReport, Mode, ObjectReport, ResidualReport, TipReport};
use handsim_plant::{Model, Plant, PlantEvent, StepReport};
use handsim_schemas::{
    Command, ContactMode, ContactTruth, Description, EnergyTruth, Event, FaceGeometry, GroundTruth, ObjectGeometry,
    ObjectKind, ObjectTruth, ResidualTruth, Sensors, Space, State, TipTruth,
};

use crate::kind::describe_fingers;
use crate::{InitialProjection, SimPlant};

impl SimPlant for Plant {
    type Report = StepReport;
    type Truth = GroundTruth;
    const SPACE: Space = Space::Planar;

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
        Plant::report(self).events.iter().filter_map(event).collect()
    }
    fn ground_truth(&self, torques_nm: &[f64], command: Option<&Command>) -> GroundTruth {
        let report = Plant::report(self);
        ground_truth(
            report,
            joints_in_world(self.model(), &report.q_rad),
            torques_nm,
            command,
        )
    }
}

pub fn object_kind(object: &Object) -> ObjectKind {
    match object {
        Object::None => ObjectKind::None,
        Object::Disc { .. } => ObjectKind::Disc,
        Object::Pivoted { .. } => ObjectKind::Pivoted,
        Object::Slab { .. } => ObjectKind::Slab,
    }
}

/// The plant's description.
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
        object: object_kind(model.object()),
        object_geometry: object_geometry(model.object()),
        ..describe_fingers(fingers, session, scenario, control_period_ns, sensors)
    }
}

fn object_geometry(object: &Object) -> ObjectGeometry {
    let face = |f: &Face| FaceGeometry {
        normal_in_object: f.normal_in_object.into(),
        offset_m: f.offset_m,
    };
    match object {
        Object::None => ObjectGeometry::default(),
        Object::Disc { radius_m, .. } => ObjectGeometry {
            radius_m: Some(*radius_m),
            faces: vec![],
        },
        Object::Pivoted { face: f, .. } => ObjectGeometry {
            radius_m: None,
            faces: vec![face(f)],
        },
        Object::Slab { faces, .. } => ObjectGeometry {
            radius_m: None,
            faces: faces.iter().map(face).collect(),
        },
    }
}

/// `q` of all fingers ⇒ each finger's joint positions in world, base first.
pub fn joints_in_world(model: &Model, q_rad: &[f64]) -> Vec<Vec<[f64; 2]>> {
    let mut offset = 0;
    model
        .fingers()
        .iter()
        .map(|f| {
            let q = &q_rad[offset..offset + f.dof()];
            offset += f.dof();
            let kinematics = FingerKinematics::at(f, q, &vec![0.0; f.dof()]);
            kinematics.joint_in_world.iter().map(|&p| p.into()).collect()
        })
        .collect()
}

/// What the controller may see of a report: the joints, and the object only through the
/// scenario's sensors.
/// Its `instance` is empty: the plant service stamps its own on what it publishes.
pub fn state(report: &StepReport, sensors: Sensors, active_controller: &str) -> State {
    let object = report.object.as_ref();
    let angle = |f: fn(&ObjectReport) -> f64| object.filter(|_| sensors.object_angle).map(f);
    State {
        k: report.step,
        time_ns: report.time_ns,
        active_controller: active_controller.into(),
        q_rad: report.q_rad.clone(),
        qdot_rad_per_s: report.qdot_rad_per_s.clone(),
        object_position_m: object.filter(|_| sensors.object_position).map(|o| o.position_m),
        object_angle_rad: angle(|o| o.angle_rad),
        object_angular_velocity_rad_per_s: angle(|o| o.angular_velocity_rad_per_s),
        object_3d: None,
        instance: String::new(),
    }
}

/// A state ⇒ the controller's observation (the same numbers, bit for bit).
pub fn observation(state: &State) -> Observation {
    Observation {
        step: state.k,
        time_ns: state.time_ns,
        q_rad: state.q_rad.clone(),
        qdot_rad_per_s: state.qdot_rad_per_s.clone(),
        object_position_m: state.object_position_m,
        object_angle_rad: state.object_angle_rad,
        object_angular_velocity_rad_per_s: state.object_angular_velocity_rad_per_s,
    }
}

/// A plant event ⇒ its bus event; `None` for a finger–finger contact's slip events, which the
/// bus schema cannot name yet (its `slip_started`/`slip_stopped` know a tip or a link only).
pub fn event(e: &PlantEvent) -> Option<Event> {
    Some(match e.clone() {
        PlantEvent::ContactLost { finger, time_ns } => Event::ContactLost { finger, time_ns },
        PlantEvent::ContactRegained {
            finger,
            time_ns,
            impact_loss_j,
        } => Event::ContactRegained {
            finger,
            time_ns,
            impact_loss_j,
        },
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
        PlantEvent::LinkInsideObject {
            finger,
            time_ns,
            link_clearance_m,
        } => Event::LinkInsideObject {
            finger,
            time_ns,
            link_clearance_m,
        },
        PlantEvent::LinkClear { finger, time_ns } => Event::LinkClear { finger, time_ns },
        PlantEvent::SlipStarted {
            other_finger: Some(_), ..
        }
        | PlantEvent::SlipStopped {
            other_finger: Some(_), ..
        } => return None,
        PlantEvent::SlipStarted {
            finger,
            link,
            time_ns,
            friction_cone_ratio,
            normal_force_n,
            other_finger: None,
        } => Event::SlipStarted {
            finger,
            link: link.map(|l| l as u32),
            time_ns,
            friction_cone_ratio,
            normal_force_n,
        },
        PlantEvent::SlipStopped {
            finger,
            link,
            time_ns,
            other_finger: None,
        } => Event::SlipStopped {
            finger,
            link: link.map(|l| l as u32),
            time_ns,
        },
        PlantEvent::LinkContactStarted {
            finger,
            link,
            time_ns,
            along_link_m,
        } => Event::LinkContactStarted {
            finger,
            link: link as u32,
            time_ns,
            along_link_m,
        },
        PlantEvent::LinkContactEnded { finger, link, time_ns } => Event::LinkContactEnded {
            finger,
            link: link as u32,
            time_ns,
        },
    })
}

/// What the plant applied and reached over one step ⇒ its ground truth. `joints_in_world_m` is
/// [`joints_in_world`] of the report's `q`; `command` is the one whose signals are recorded (the
/// torques may be held ones).
pub fn ground_truth(
    report: &StepReport,
    joints_in_world_m: Vec<Vec<[f64; 2]>>,
    torques_nm: &[f64],
    command: Option<&Command>,
) -> GroundTruth {
    GroundTruth {
        k: report.step,
        time_ns: report.time_ns,
        q_rad: report.q_rad.clone(),
        qdot_rad_per_s: report.qdot_rad_per_s.clone(),
        torques_nm: torques_nm.to_vec(),
        controller_id: command.map(|c| c.controller_id.clone()),
        object: report.object.as_ref().map(object_truth),
        tips: report.tips.iter().zip(joints_in_world_m).map(tip_truth).collect(),
        contacts: report.contacts.iter().filter_map(contact_truth).collect(),
        energy: energy_truth(&report.energy),
        residuals: residual_truth(&report.residuals),
        events: report.events.iter().filter_map(event).collect(),
        signals: command.map(|c| c.signals.clone()).unwrap_or_default(),
    }
}

fn object_truth(o: &ObjectReport) -> ObjectTruth {
    ObjectTruth {
        position_m: o.position_m,
        angle_rad: o.angle_rad,
        velocity_m_per_s: o.velocity_m_per_s,
        angular_velocity_rad_per_s: o.angular_velocity_rad_per_s,
    }
}

fn tip_truth((t, joints_in_world_m): (&TipReport, Vec<[f64; 2]>)) -> TipTruth {
    TipTruth {
        joints_in_world_m,
        tip_center_in_world_m: t.tip_center_in_world_m,
        tip_angle_rad: t.tip_angle_rad,
        link_clearance_m: t.link_clearance_m,
        finger_clearance_m: t.finger_clearance_m,
        finger_force_n: t.finger_force_n,
    }
}

/// A contact's report ⇒ its ground truth; `None` for a finger–finger contact, which the bus
/// schema's `ContactTruth` (a finger and a link) cannot name yet (the fingers' clearance and
/// force are in the tips' truth).
fn contact_truth(c: &ContactReport) -> Option<ContactTruth> {
    if c.other_finger.is_some() {
        return None;
    }
    Some(ContactTruth {
        finger: c.finger.clone(),
        link: c.link.map(|l| l as u32),
        along_link_m: c.along_link_m,
        in_contact: c.in_contact,
        normal_force_n: c.normal_force_n,
        tangential_force_n: c.tangential_force_n,
        deformation_m: c.deformation_m,
        alpha_rad: c.alpha_rad(),
        distance_m: c.distance_m,
        contact_point_in_world_m: c.contact_point_in_world_m,
        normal_in_world: c.normal_in_world,
        friction_cone_ratio: c.friction_cone_ratio,
        slip_velocity_m_per_s: c.slip_velocity_m_per_s,
        mode: match c.mode {
            Mode::Stick => ContactMode::Stick,
            Mode::Slip => ContactMode::Slip,
            Mode::Off => ContactMode::Off,
        },
        friction_work_j: c.friction_work_j,
    })
}

fn energy_truth(e: &EnergyReport) -> EnergyTruth {
    EnergyTruth {
        kinetic_j: e.kinetic_j,
        gravity_j: e.gravity_j,
        elastic_j: e.elastic_j,
        total_j: e.total_j,
        dissipated_j: e.dissipated_j,
        input_work_j: e.input_work_j,
        impact_loss_j: e.impact_loss_j,
        contact_friction_j: e.contact_friction_j,
        balance_error_j: e.balance_error_j,
    }
}

fn residual_truth(r: &ResidualReport) -> ResidualTruth {
    ResidualTruth {
        position_max_m: r.position_max_m,
        velocity_max_m_per_s: r.velocity_max_m_per_s,
        no_slip_max_m_per_s: r.no_slip_max_m_per_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handsim_plant::report::ContactReport;

    fn report() -> StepReport {
        StepReport {
            step: 3,
            time_ns: 3_000_000,
            q_rad: vec![0.1, 0.2],
            qdot_rad_per_s: vec![0.3, 0.4],
            object: Some(ObjectReport {
                position_m: [0.075, 0.21],
                angle_rad: 0.5,
                velocity_m_per_s: [0.0, 0.1],
                angular_velocity_rad_per_s: 0.6,
            }),
            tips: vec![TipReport::default()],
            contacts: vec![ContactReport {
                finger: "left".into(),
                friction_cone_ratio: f64::INFINITY,
                ..ContactReport::default()
            }],
            energy: EnergyReport {
                total_j: 1.5,
                ..EnergyReport::default()
            },
            residuals: ResidualReport::default(),
            events: vec![PlantEvent::ContactLost {
                finger: "left".into(),
                time_ns: 3_000_000,
            }],
        }
    }

    #[test]
    fn state_shows_only_what_the_sensors_give() {
        let r = report();
        let none = state(&r, Sensors::default(), "pd");
        assert_eq!((none.object_position_m, none.object_angle_rad), (None, None));
        let pos = state(
            &r,
            Sensors {
                object_position: true,
                object_angle: false,
            },
            "pd",
        );
        assert_eq!(pos.object_position_m, Some([0.075, 0.21]));
        assert_eq!(pos.object_angle_rad, None);
        let all = state(
            &r,
            Sensors {
                object_position: true,
                object_angle: true,
            },
            "pd",
        );
        assert_eq!(all.object_angle_rad, Some(0.5));
        assert_eq!(all.object_angular_velocity_rad_per_s, Some(0.6));
        let obs = observation(&all);
        assert_eq!(
            (obs.step, obs.time_ns, obs.q_rad.clone()),
            (3, 3_000_000, vec![0.1, 0.2])
        );
        assert_eq!(obs.object_angle_rad, Some(0.5));
    }

    /// The bus schema names a contact by a finger and a link: a finger–finger contact and its
    /// slip events stay off the bus, the tip's contact and events go on.
    #[test]
    fn ground_truth_leaves_out_the_contacts_between_fingers() {
        let mut r = report();
        r.contacts.push(ContactReport {
            finger: "left".into(),
            other_finger: Some("right".into()),
            ..ContactReport::default()
        });
        let slip = |other_finger: Option<&str>| PlantEvent::SlipStarted {
            finger: "left".into(),
            link: None,
            other_finger: other_finger.map(str::to_string),
            time_ns: 3_000_000,
            friction_cone_ratio: 1.0,
            normal_force_n: 2.0,
        };
        r.events = vec![slip(Some("right")), slip(None)];
        let gt = ground_truth(&r, vec![vec![[0.0, 0.0]]], &[0.0, 0.0], None);
        assert_eq!(gt.contacts.len(), 1);
        assert_eq!(gt.contacts[0].finger, "left");
        assert_eq!(gt.events.len(), 1);
        assert!(matches!(&gt.events[0], Event::SlipStarted { finger, link: None, .. } if finger == "left"));
    }

    #[test]
    fn ground_truth_copies_every_field() {
        let command = Command {
            controller_id: "pd".into(),
            signals: vec![("f_d_left_n".into(), 2.5)],
            ..Command::default()
        };
        let joints = vec![vec![[0.0, 0.0], [0.1, 0.0]]];
        let gt = ground_truth(&report(), joints.clone(), &[1.0, 2.0], Some(&command));
        assert_eq!(gt.k, 3);
        assert_eq!(gt.controller_id.as_deref(), Some("pd"));
        assert_eq!(gt.signals, command.signals);
        assert_eq!(gt.tips[0].joints_in_world_m, joints[0]);
        assert_eq!(gt.torques_nm, vec![1.0, 2.0]);
        assert_eq!(gt.object.unwrap().angular_velocity_rad_per_s, 0.6);
        assert_eq!(gt.contacts[0].friction_cone_ratio, f64::INFINITY);
        assert_eq!(gt.energy.total_j, 1.5);
        assert!(matches!(&gt.events[0], Event::ContactLost { finger, .. } if finger == "left"));
        // The schema's field set mirrors the report's: same JSON keys for the shared parts.
        let report_json = serde_json::to_value(report().contacts[0].clone()).unwrap();
        let truth_json = serde_json::to_value(gt.contacts[0].clone()).unwrap();
        let keys = |v: &serde_json::Value| v.as_object().unwrap().keys().cloned().collect::<Vec<_>>();
        // `alpha_rad` is the report's derived `ContactReport::alpha_rad()`, a field on the bus.
        let mut contact_keys = keys(&report_json);
        contact_keys.push("alpha_rad".into());
        contact_keys.sort();
        assert_eq!(contact_keys, keys(&truth_json));
        // (bit for bit: the fixture's zero normal makes it NaN.)
        assert_eq!(
            gt.contacts[0].alpha_rad.to_bits(),
            report().contacts[0].alpha_rad().to_bits()
        );
        let mut tip_keys = keys(&serde_json::to_value(report().tips[0]).unwrap());
        tip_keys.push("joints_in_world_m".into());
        tip_keys.sort();
        assert_eq!(tip_keys, keys(&serde_json::to_value(&gt.tips[0]).unwrap()));
        let e = |v: serde_json::Value| v.as_object().unwrap().keys().cloned().collect::<Vec<_>>();
        assert_eq!(
            e(serde_json::to_value(report().energy).unwrap()),
            e(serde_json::to_value(gt.energy).unwrap())
        );
    }
}
