//! The 3-D plant's trajectory columns: report + torques + signals ⇒ one row.

use handsim_plant::spatial::{Model, StepReport};

use crate::kind::{event_json, joint_columns, put_joints, put_signals, RecordedReport, ResidualMax, RowLayout, ABSENT};

/// Per-contact columns of a 3-D plant, in order (prefixed by `<finger>.`): forces in the
/// tip's contact frame, the cone ratio, Montana's `η = (u_f, v_f, u_o, v_o, ψ)`, the normal
/// constraint's value and the contact point.
pub const SPATIAL_CONTACT_COLUMNS: [&str; 14] = [
    "normal_force_n",
    "tangential_x_n",
    "tangential_y_n",
    "spin_moment_nm",
    "friction_cone_ratio",
    "u_f_rad",
    "v_f_rad",
    "u_o_rad",
    "v_o_rad",
    "psi_rad",
    "penetration_m",
    "contact_x_m",
    "contact_y_m",
    "contact_z_m",
];

/// Object columns of a 3-D plant, in order.
pub const SPATIAL_OBJECT_COLUMNS: [&str; 13] = [
    "object.x_m",
    "object.y_m",
    "object.z_m",
    "object.qw",
    "object.qx",
    "object.qy",
    "object.qz",
    "object.vx_m_per_s",
    "object.vy_m_per_s",
    "object.vz_m_per_s",
    "object.wx_rad_per_s",
    "object.wy_rad_per_s",
    "object.wz_rad_per_s",
];

/// Energy and residual columns of a 3-D plant, in order.
pub const SPATIAL_TOTAL_COLUMNS: [&str; 9] = [
    "energy.kinetic_j",
    "energy.gravity_j",
    "energy.total_j",
    "energy.input_work_j",
    "energy.balance_error_j",
    "residual.position_max_m",
    "residual.velocity_max_m_or_rad_per_s",
    "residual.no_slip_max_m_per_s",
    "residual.no_spin_max_rad_per_s",
];

/// The columns of a 3-D model + controller.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialLayout {
    columns: Vec<String>,
    joints: Vec<usize>,
    contacts: usize,
    controller_signals: Vec<String>,
}

impl SpatialLayout {
    /// Columns: `step`, `t_s`; per finger `<f>.q<j>_rad`…, `<f>.qdot<j>_rad_per_s`…,
    /// `<f>.tau<j>_nm`…, `<f>.tip_{x,y,z}_m`; [`SPATIAL_OBJECT_COLUMNS`]; per contact
    /// [`SPATIAL_CONTACT_COLUMNS`]; [`SPATIAL_TOTAL_COLUMNS`]; `controller.<name>` per signal.
    pub fn new(model: &Model, controller_signals: &[String]) -> Self {
        let mut columns = vec!["step".to_string(), "t_s".to_string()];
        for f in model.fingers() {
            let n = f.joints.len();
            columns.extend(joint_columns(&f.name, n));
            columns.extend(["x", "y", "z"].map(|a| format!("{}.tip_{a}_m", f.name)));
        }
        columns.extend(SPATIAL_OBJECT_COLUMNS.iter().map(|c| c.to_string()));
        for c in model.contacts() {
            let finger = &model.fingers()[c.finger].name;
            columns.extend(SPATIAL_CONTACT_COLUMNS.iter().map(|k| format!("{finger}.{k}")));
        }
        columns.extend(SPATIAL_TOTAL_COLUMNS.iter().map(|c| c.to_string()));
        columns.extend(controller_signals.iter().map(|s| format!("controller.{s}")));
        Self {
            columns,
            joints: model.fingers().iter().map(|f| f.joints.len()).collect(),
            contacts: model.contacts().len(),
            controller_signals: controller_signals.to_vec(),
        }
    }
}

impl RowLayout for SpatialLayout {
    type Report = StepReport;

    fn columns(&self) -> &[String] {
        &self.columns
    }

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
            let tip = report.tip_center_in_world_m.get(f).copied().unwrap_or([ABSENT; 3]);
            tip.into_iter().for_each(&mut put);
            first += n;
        }
        let o = &report.object;
        o.position_in_world_m
            .into_iter()
            .chain(o.orientation_wxyz)
            .chain(o.velocity_in_world_m_per_s)
            .chain(o.angular_velocity_in_world_rad_per_s)
            .for_each(&mut put);
        for c in 0..self.contacts {
            match report.contacts.get(c) {
                Some(k) => [
                    k.normal_force_n,
                    k.tangential_force_n[0],
                    k.tangential_force_n[1],
                    k.spin_moment_nm,
                    k.friction_cone_ratio,
                ]
                .into_iter()
                .chain(k.eta_rad)
                .chain([k.penetration_m])
                .chain(k.contact_point_in_world_m)
                .for_each(&mut put),
                None => (0..SPATIAL_CONTACT_COLUMNS.len()).for_each(|_| put(ABSENT)),
            }
        }
        let (e, r) = (&report.energy, &report.residuals);
        for v in [
            e.kinetic_j,
            e.gravity_j,
            e.total_j,
            e.input_work_j,
            e.balance_error_j,
            r.position_max_m,
            r.velocity_max_m_or_rad_per_s,
            r.no_slip_max_m_per_s,
            r.no_spin_max_rad_per_s,
        ] {
            put(v);
        }
        put_signals(&self.controller_signals, signals, put);
    }
}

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
            // Rows of `G·ν̇` in m/s (translation) and rad/s (spin).
            velocity_max_m_per_s: r.velocity_max_m_or_rad_per_s,
            no_slip_max_m_per_s: r.no_slip_max_m_per_s,
            no_spin_max_rad_per_s: Some(r.no_spin_max_rad_per_s),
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

#[cfg(test)]
mod tests {
    use super::*;
    use handsim_controller::paper002::setups;
    use handsim_plant::spatial::Plant;

    #[test]
    fn columns_follow_the_model_and_rows_fill_every_column() {
        let setup = setups::four_and_three_dof_fingers().unwrap();
        let plant = Plant::new(Model::new(&setup.model).unwrap(), setup.integrator, &setup.initial).unwrap();
        let signals = vec!["a".to_string()];
        let layout = SpatialLayout::new(plant.model(), &signals);
        let columns = layout.columns();
        // 2 + (4 + 3)·3 joint columns + 2·3 tips + 13 object + 2·14 contacts + 9 + 1 signal.
        assert_eq!(columns.len(), 2 + 21 + 6 + 13 + 28 + 9 + 1);
        assert_eq!(columns[2], "left.q1_rad");
        assert_eq!(columns.last().unwrap(), "controller.a");
        let mut row = vec![f64::NAN; columns.len()];
        let torques: Vec<f64> = (0..7).map(f64::from).collect();
        layout.fill_row(plant.report(), &torques, &[("a", 7.5)], &mut row);
        let at = |name: &str| row[columns.iter().position(|c| c == name).unwrap()];
        // Every column filled (the cone ratio is infinite here: gravity pulls at t = 0).
        assert!(row.iter().all(|v| !v.is_nan()), "{row:?}");
        assert_eq!(at("right.tau2_nm"), 5.0);
        assert_eq!(at("right.q3_rad"), plant.report().q_rad[6]);
        assert_eq!(at("object.qw"), plant.report().object.orientation_wxyz[0]);
        assert_eq!(at("right.psi_rad"), plant.report().contacts[1].eta_rad[4]);
        assert_eq!(at("controller.a"), 7.5);
    }
}
