//! The planar plant's trajectory columns: report + torques + signals ⇒ one row.

use handsim_plant::{Model, StepReport};

use crate::kind::{event_json, joint_columns, put_joints, put_signals, RecordedReport, ResidualMax, RowLayout, ABSENT};

impl RecordedReport for StepReport {
    fn step(&self) -> u64 {
        self.step
    }
    fn time_ns(&self) -> u64 {
        self.time_ns
    }
    fn residuals(&self) -> ResidualMax {
        let r = &self.residuals;
        ResidualMax {
            position_max_m: r.position_max_m,
            velocity_max_m_per_s: r.velocity_max_m_per_s,
            no_slip_max_m_per_s: r.no_slip_max_m_per_s,
            no_spin_max_rad_per_s: None,
        }
    }
    fn total_energy_j(&self) -> f64 {
        self.energy.total_j
    }
    fn energy_balance_error_j(&self) -> f64 {
        self.energy.balance_error_j
    }
    fn events_json(&self) -> Vec<serde_json::Value> {
        self.events.iter().map(event_json).collect()
    }
}

/// The column layout of a planar model + controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    columns: Vec<String>,
    /// Joints per finger, model order.
    joints: Vec<usize>,
    /// There is an object: per-finger link clearance columns.
    clearance: bool,
    /// Finger–finger collisions are on: per-finger clearance and force columns.
    fingers_touch: bool,
    has_object: bool,
    contacts: usize,
    controller_signals: Vec<String>,
}

/// Per-contact columns, in order (prefixed by `<finger>.`).
pub const CONTACT_COLUMNS: [&str; 12] = [
    "in_contact",
    "normal_force_n",
    "tangential_force_n",
    "deformation_m",
    "alpha_rad",
    "distance_m",
    "contact_x_m",
    "contact_y_m",
    "friction_cone_ratio",
    "slip_velocity_m_per_s",
    "mode",
    "friction_work_j",
];

/// Object columns, in order.
pub const OBJECT_COLUMNS: [&str; 6] = [
    "object.x_m",
    "object.y_m",
    "object.theta_rad",
    "object.vx_m_per_s",
    "object.vy_m_per_s",
    "object.omega_rad_per_s",
];

/// Energy columns, in order.
pub const ENERGY_COLUMNS: [&str; 9] = [
    "energy.kinetic_j",
    "energy.gravity_j",
    "energy.elastic_j",
    "energy.total_j",
    "energy.dissipated_j",
    "energy.input_work_j",
    "energy.impact_loss_j",
    "energy.contact_friction_j",
    "energy.balance_error_j",
];

/// Residual columns, in order.
pub const RESIDUAL_COLUMNS: [&str; 3] = [
    "residual.position_max_m",
    "residual.velocity_max_m_per_s",
    "residual.no_slip_max_m_per_s",
];

impl Layout {
    /// Columns: `step`, `t_s`; per finger `<f>.q<j>_rad`…, `<f>.qdot<j>_rad_per_s`…,
    /// `<f>.tau<j>_nm`… (the torque the controller commanded), `<f>.tip_x_m`, `<f>.tip_y_m`,
    /// `<f>.link_clearance_m` (with an object), `<f>.finger_clearance_m` and
    /// `<f>.finger_force_n` (with finger–finger collisions);
    /// the object (when there is one); per tip contact `<f>.` + [`CONTACT_COLUMNS`], per link
    /// contact `<f>.link<j>.` + [`CONTACT_COLUMNS`] (`j` from 0 at the base), per pair of
    /// fingers `a` before `b` (finger–finger collisions) `<a>.<b>.` + [`CONTACT_COLUMNS`]
    /// (forces of `a` on `b`; `alpha_rad` the normal's angle, `distance_m` the bodies' axis
    /// distance); energies; residuals; `controller.<name>` per controller signal.
    pub fn new(model: &Model, controller_signals: &[String]) -> Self {
        let mut columns = vec!["step".to_string(), "t_s".to_string()];
        let clearance = !matches!(model.object(), handsim_plant::model::Object::None);
        let fingers_touch = model.finger_finger().is_some();
        for f in model.fingers() {
            let n = f.dof();
            columns.extend(joint_columns(&f.name, n));
            columns.push(format!("{}.tip_x_m", f.name));
            columns.push(format!("{}.tip_y_m", f.name));
            if clearance {
                columns.push(format!("{}.link_clearance_m", f.name));
            }
            if fingers_touch {
                columns.push(format!("{}.finger_clearance_m", f.name));
                columns.push(format!("{}.finger_force_n", f.name));
            }
        }
        let has_object = model.object().dof() > 0;
        if has_object {
            columns.extend(OBJECT_COLUMNS.iter().map(|c| c.to_string()));
        }
        for c in 0..model.all_contacts().len() {
            let prefix = model.contact_name(c);
            columns.extend(CONTACT_COLUMNS.iter().map(|k| format!("{prefix}.{k}")));
        }
        columns.extend(ENERGY_COLUMNS.iter().map(|c| c.to_string()));
        columns.extend(RESIDUAL_COLUMNS.iter().map(|c| c.to_string()));
        columns.extend(controller_signals.iter().map(|s| format!("controller.{s}")));
        Self {
            columns,
            joints: model.fingers().iter().map(|f| f.dof()).collect(),
            clearance,
            fingers_touch,
            has_object,
            contacts: model.all_contacts().len(),
            controller_signals: controller_signals.to_vec(),
        }
    }

    pub fn index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }
}

impl RowLayout for Layout {
    type Report = StepReport;

    fn columns(&self) -> &[String] {
        &self.columns
    }

    /// Missing values (a controller signal that is absent, torques of the wrong length, a
    /// missing contact) are NaN.
    fn fill_row<S: AsRef<str>>(&self, report: &StepReport, torques: &[f64], signals: &[(S, f64)], row: &mut [f64]) {
        let mut i = 0;
        let mut put = |v: f64| {
            row[i] = v;
            i += 1;
        };
        put(report.step as f64);
        put(report.time_ns as f64 / 1e9);
        let mut first = 0;
        for (f, &n) in self.joints.iter().enumerate() {
            put_joints(
                first..first + n,
                [&report.q_rad, &report.qdot_rad_per_s, torques],
                &mut put,
            );
            let tip = report.tips.get(f);
            let centre = tip.map_or([ABSENT; 2], |t| t.tip_center_in_world_m);
            put(centre[0]);
            put(centre[1]);
            if self.clearance {
                put(tip.map_or(ABSENT, |t| t.link_clearance_m));
            }
            if self.fingers_touch {
                put(tip.map_or(ABSENT, |t| t.finger_clearance_m));
                put(tip.map_or(ABSENT, |t| t.finger_force_n));
            }
            first += n;
        }
        if self.has_object {
            match &report.object {
                Some(o) => {
                    for v in [
                        o.position_m[0],
                        o.position_m[1],
                        o.angle_rad,
                        o.velocity_m_per_s[0],
                        o.velocity_m_per_s[1],
                        o.angular_velocity_rad_per_s,
                    ] {
                        put(v);
                    }
                }
                None => (0..OBJECT_COLUMNS.len()).for_each(|_| put(ABSENT)),
            }
        }
        for c in 0..self.contacts {
            match report.contacts.get(c) {
                Some(k) => {
                    for v in [
                        f64::from(u8::from(k.in_contact)),
                        k.normal_force_n,
                        k.tangential_force_n,
                        k.deformation_m,
                        k.alpha_rad(),
                        k.distance_m,
                        k.contact_point_in_world_m[0],
                        k.contact_point_in_world_m[1],
                        k.friction_cone_ratio,
                        k.slip_velocity_m_per_s,
                        k.mode.code(),
                        k.friction_work_j,
                    ] {
                        put(v);
                    }
                }
                None => (0..CONTACT_COLUMNS.len()).for_each(|_| put(ABSENT)),
            }
        }
        let e = &report.energy;
        for v in [
            e.kinetic_j,
            e.gravity_j,
            e.elastic_j,
            e.total_j,
            e.dissipated_j,
            e.input_work_j,
            e.impact_loss_j,
            e.contact_friction_j,
            e.balance_error_j,
        ] {
            put(v);
        }
        let r = &report.residuals;
        for v in [r.position_max_m, r.velocity_max_m_per_s, r.no_slip_max_m_per_s] {
            put(v);
        }
        put_signals(&self.controller_signals, signals, put);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handsim_plant::{ModelSpec, StepReport};

    const MODEL: &str = r#"
        [[fingers]]
        name = "a"
        base_m = [0.0, 0.0]
        tip_radius_m = 0.01
        links = [{ length_m = 0.1, com_m = 0.05, mass_kg = 0.1, inertia_kgm2 = 1e-4 },
                 { length_m = 0.1, com_m = 0.05, mass_kg = 0.1, inertia_kgm2 = 1e-4 }]
        [[fingers]]
        name = "b"
        base_m = [0.1, 0.0]
        tip_radius_m = 0.01
        links = [{ length_m = 0.1, com_m = 0.05, mass_kg = 0.1, inertia_kgm2 = 1e-4 }]
    "#;

    fn layout(signals: &[&str]) -> Layout {
        let signals: Vec<String> = signals.iter().map(|s| s.to_string()).collect();
        let spec: ModelSpec = toml::from_str(MODEL).unwrap();
        Layout::new(&Model::new(&spec).unwrap(), &signals)
    }

    #[test]
    fn columns_follow_the_model() {
        let l = layout(&["gain_x"]);
        let cols: Vec<&str> = l.columns().iter().map(String::as_str).collect();
        assert_eq!(
            &cols[..20],
            [
                "step",
                "t_s",
                "a.q1_rad",
                "a.q2_rad",
                "a.qdot1_rad_per_s",
                "a.qdot2_rad_per_s",
                "a.tau1_nm",
                "a.tau2_nm",
                "a.tip_x_m",
                "a.tip_y_m",
                "a.finger_clearance_m",
                "a.finger_force_n",
                "b.q1_rad",
                "b.qdot1_rad_per_s",
                "b.tau1_nm",
                "b.tip_x_m",
                "b.tip_y_m",
                "b.finger_clearance_m",
                "b.finger_force_n",
                "a.b.in_contact",
            ]
        );
        // The fingers' contact, named by both, then the energies.
        let energy = l.index("energy.kinetic_j").unwrap();
        let pair: Vec<String> = CONTACT_COLUMNS.iter().map(|c| format!("a.b.{c}")).collect();
        assert_eq!(cols[19..energy], pair);
        // No object, no tip or link contacts: no such columns.
        assert!(l.index("object.x_m").is_none());
        assert!(l.index("a.in_contact").is_none());
        assert_eq!(cols.last(), Some(&"controller.gain_x"));
        assert_eq!(
            cols.len(),
            19 + CONTACT_COLUMNS.len() + ENERGY_COLUMNS.len() + RESIDUAL_COLUMNS.len() + 1
        );
    }

    #[test]
    fn rows_take_values_by_name() {
        let l = layout(&["first", "second"]);
        let report = StepReport {
            step: 3,
            time_ns: 1_500_000,
            q_rad: vec![0.1, 0.2, 0.3],
            qdot_rad_per_s: vec![1.0, 2.0, 3.0],
            ..Default::default()
        };
        let mut row = vec![0.0; l.columns().len()];
        // Signals out of order and one missing: matched by name, the missing one is NaN.
        l.fill_row(
            &report,
            &[-1.0, -2.0, -3.0],
            &[("second", 7.0), ("other", 9.0)],
            &mut row,
        );
        let at = |name: &str| row[l.index(name).unwrap()];
        assert_eq!((at("step"), at("t_s")), (3.0, 0.0015));
        assert_eq!(
            (at("a.q2_rad"), at("b.q1_rad"), at("b.qdot1_rad_per_s")),
            (0.2, 0.3, 3.0)
        );
        assert_eq!((at("a.tau1_nm"), at("b.tau1_nm")), (-1.0, -3.0));
        assert_eq!(at("controller.second"), 7.0);
        assert!(at("controller.first").is_nan());
        // Tips missing from the report: NaN, not a stale value.
        assert!(at("a.tip_x_m").is_nan());
    }
}
