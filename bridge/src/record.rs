//! Recording: each plant report (+ the torques and controller signals that answered it) ⇒ one
//! row of named signals, fed to the expectation trackers, the run statistics and, decimated,
//! a [`RowSink`] (the CSV file).
//!
//! Independent of how the reports arrive: the in-process loop calls [`Recorder::record`]
//! directly; a co-simulation feeds it from bus messages.
//!
//! Row `k` holds the plant state at `t_k` and the controller output computed from the
//! observation at `t_k` (applied over `[t_k, t_k+1)` for `k < steps`).

use std::io;

use handsim_plant::{Model, StepReport};
use serde::Serialize;

use crate::expect::{self, ExpectationResult, Tracker, UnknownSignal};
use crate::scenario::Expectation;

/// Where rows go (the CSV file, memory, …).
pub trait RowSink: Send {
    fn write_header(&mut self, columns: &[String]) -> io::Result<()>;
    fn write_row(&mut self, row: &[f64]) -> io::Result<()>;
    /// Flush everything written.
    fn finish(&mut self) -> io::Result<()>;
}

/// Rows kept in memory (tests, small runs).
#[derive(Debug, Clone, Default)]
pub struct MemorySink {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl RowSink for MemorySink {
    fn write_header(&mut self, columns: &[String]) -> io::Result<()> {
        self.columns = columns.to_vec();
        Ok(())
    }
    fn write_row(&mut self, row: &[f64]) -> io::Result<()> {
        self.rows.push(row.to_vec());
        Ok(())
    }
    fn finish(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// What the recorder keeps of a plant report besides its row (planar and 3-D reports).
pub trait RecordedReport {
    fn step(&self) -> u64;
    fn time_ns(&self) -> u64;
    fn residuals(&self) -> ResidualMax;
    fn total_energy_j(&self) -> f64;
    fn energy_balance_error_j(&self) -> f64;
    /// The step's plant events, as summary.json lists them.
    fn events_json(&self) -> Vec<serde_json::Value>;
}

/// Reports ⇒ rows of named columns: the signal namespace of expectations.
pub trait RowLayout: Send {
    type Report: RecordedReport;
    fn columns(&self) -> &[String];
    /// A report, the torques that answered it and the controller's signals ⇒ `row`
    /// (`row.len() == columns().len()`); missing values are NaN.
    fn fill_row<S: AsRef<str>>(&self, report: &Self::Report, torques: &[f64], signals: &[(S, f64)], row: &mut [f64]);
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

/// A plant event ⇒ its JSON object (events are plain serde enums: this cannot fail).
pub fn event_json(event: &impl Serialize) -> serde_json::Value {
    serde_json::to_value(event).unwrap_or(serde_json::Value::Null)
}

/// The values of `names` among `signals` (NaN when absent), in `names`' order, to `put`.
pub fn put_signals<S: AsRef<str>>(names: &[String], signals: &[(S, f64)], mut put: impl FnMut(f64)) {
    // Signals usually come in the same order every step: try the same position first.
    for (n, name) in names.iter().enumerate() {
        let value = match signals.get(n) {
            Some((s, v)) if s.as_ref() == name => *v,
            _ => signals
                .iter()
                .find(|(s, _)| s.as_ref() == name)
                .map_or(f64::NAN, |(_, v)| *v),
        };
        put(value);
    }
}

/// The column layout of a planar model + controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    columns: Vec<String>,
    /// Joints per finger, model order.
    joints: Vec<usize>,
    /// The object is a disc: per-finger link clearance columns.
    disc: bool,
    has_object: bool,
    contacts: usize,
    controller_signals: Vec<String>,
}

/// Per-contact columns, in order (prefixed by `<finger>.`).
pub const CONTACT_COLUMNS: [&str; 10] = [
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
pub const ENERGY_COLUMNS: [&str; 8] = [
    "energy.kinetic_j",
    "energy.gravity_j",
    "energy.elastic_j",
    "energy.total_j",
    "energy.dissipated_j",
    "energy.input_work_j",
    "energy.impact_loss_j",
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
    /// `<f>.link_clearance_m` (disc objects only);
    /// the object (when there is one); per contact [`CONTACT_COLUMNS`]; energies; residuals;
    /// `controller.<name>` per controller signal.
    pub fn new(model: &Model, controller_signals: &[&str]) -> Self {
        let mut columns = vec!["step".to_string(), "t_s".to_string()];
        let disc = matches!(model.object, handsim_plant::model::Object::Disc { .. });
        for f in &model.fingers {
            let n = f.dof();
            columns.extend((1..=n).map(|j| format!("{}.q{j}_rad", f.name)));
            columns.extend((1..=n).map(|j| format!("{}.qdot{j}_rad_per_s", f.name)));
            columns.extend((1..=n).map(|j| format!("{}.tau{j}_nm", f.name)));
            columns.push(format!("{}.tip_x_m", f.name));
            columns.push(format!("{}.tip_y_m", f.name));
            if disc {
                columns.push(format!("{}.link_clearance_m", f.name));
            }
        }
        let has_object = model.object.dof() > 0;
        if has_object {
            columns.extend(OBJECT_COLUMNS.iter().map(|c| c.to_string()));
        }
        for c in &model.contacts {
            let finger = &model.fingers[c.finger].name;
            columns.extend(CONTACT_COLUMNS.iter().map(|k| format!("{finger}.{k}")));
        }
        columns.extend(ENERGY_COLUMNS.iter().map(|c| c.to_string()));
        columns.extend(RESIDUAL_COLUMNS.iter().map(|c| c.to_string()));
        columns.extend(controller_signals.iter().map(|s| format!("controller.{s}")));
        Self {
            columns,
            joints: model.fingers.iter().map(|f| f.dof()).collect(),
            disc,
            has_object,
            contacts: model.contacts.len(),
            controller_signals: controller_signals.iter().map(|s| s.to_string()).collect(),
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
            let r = first..first + n;
            for list in [&report.q_rad, &report.qdot_rad_per_s] {
                for j in r.clone() {
                    put(list.get(j).copied().unwrap_or(f64::NAN));
                }
            }
            for j in r {
                put(torques.get(j).copied().unwrap_or(f64::NAN));
            }
            let tip = report.tips.get(f);
            let centre = tip.map_or([f64::NAN; 2], |t| t.tip_center_in_world);
            put(centre[0]);
            put(centre[1]);
            if self.disc {
                put(tip.map_or(f64::NAN, |t| t.link_clearance_m));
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
                None => (0..OBJECT_COLUMNS.len()).for_each(|_| put(f64::NAN)),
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
                        k.alpha_rad,
                        k.distance_m,
                        k.contact_point_in_world[0],
                        k.contact_point_in_world[1],
                        k.friction_cone_ratio,
                        k.slip_velocity_m_per_s,
                    ] {
                        put(v);
                    }
                }
                None => (0..CONTACT_COLUMNS.len()).for_each(|_| put(f64::NAN)),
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

/// A plant event with the step and time of the report that carried it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventRecord {
    pub step: u64,
    pub t_s: f64,
    /// The plant event's JSON object (its `event` tag and fields).
    #[serde(flatten)]
    pub event: serde_json::Value,
}

/// Largest values over a run (every recorded step, including step 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct ResidualMax {
    pub position_max_m: f64,
    pub velocity_max_m_per_s: f64,
    pub no_slip_max_m_per_s: f64,
    /// 3-D soft-finger contacts only: largest spin about the normals.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub no_spin_max_rad_per_s: Option<f64>,
}

/// Energy bookkeeping over a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct EnergySummary {
    /// `energy.total_j` at step 0.
    pub initial_total_j: f64,
    /// max |energy.balance_error_j|.
    pub max_abs_balance_error_j: f64,
    /// The same relative to |initial_total_j| (`None` when that is 0).
    pub max_abs_balance_error_relative: Option<f64>,
    /// When the largest error occurred.
    pub max_abs_balance_error_at_s: f64,
}

/// What a finished recording knows.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub columns: Vec<String>,
    /// The last recorded row (all NaN when nothing was recorded).
    pub final_row: Vec<f64>,
    /// Reports recorded (steps + 1 for a complete run).
    pub samples: u64,
    /// Rows written to the sink.
    pub rows_written: u64,
    /// Step index and time of the last report.
    pub last_step: u64,
    pub last_time_ns: u64,
    pub residuals: ResidualMax,
    pub energy: EnergySummary,
    pub events: Vec<EventRecord>,
    pub expectations: Vec<ExpectationResult>,
}

/// Decimation of the rows written (expectations and statistics see every report).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordOptions {
    /// Write the rows of steps that are multiples of this (and always the last one); ≥ 1.
    pub record_every: u64,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self { record_every: 1 }
    }
}

/// Turns reports into rows and keeps what the expectations and the summary need.
pub struct Recorder<L: RowLayout = Layout> {
    layout: L,
    row: Vec<f64>,
    sink: Option<Box<dyn RowSink>>,
    record_every: u64,
    last_row_written: bool,
    samples: u64,
    rows_written: u64,
    last_step: u64,
    last_time_ns: u64,
    trackers: Vec<Tracker>,
    residuals: ResidualMax,
    energy: EnergySummary,
    events: Vec<EventRecord>,
}

/// A recorder could not start.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    #[error(transparent)]
    UnknownSignal(#[from] UnknownSignal),
    #[error("writing the trajectory header: {0}")]
    Io(#[from] io::Error),
}

impl<L: RowLayout> Recorder<L> {
    /// A recorder for `layout` checking `expectations`, writing its header to `sink`.
    pub fn new(
        layout: L,
        expectations: &[Expectation],
        options: RecordOptions,
        mut sink: Option<Box<dyn RowSink>>,
    ) -> Result<Self, RecorderError> {
        let trackers = expect::trackers(expectations, layout.columns())?;
        if let Some(s) = sink.as_mut() {
            s.write_header(layout.columns())?;
        }
        Ok(Self {
            row: vec![f64::NAN; layout.columns().len()],
            layout,
            sink,
            record_every: options.record_every.max(1),
            last_row_written: false,
            samples: 0,
            rows_written: 0,
            last_step: 0,
            last_time_ns: 0,
            trackers,
            residuals: ResidualMax::default(),
            energy: EnergySummary::default(),
            events: Vec::new(),
        })
    }

    pub fn layout(&self) -> &L {
        &self.layout
    }

    /// The most recent row.
    pub fn row(&self) -> &[f64] {
        &self.row
    }

    /// One report, the torques computed from it and the controller's signals.
    pub fn record<S: AsRef<str>>(
        &mut self,
        report: &L::Report,
        torques: &[f64],
        signals: &[(S, f64)],
    ) -> io::Result<()> {
        let (step, time_ns) = (report.step(), report.time_ns());
        self.layout.fill_row(report, torques, signals, &mut self.row);
        for t in &mut self.trackers {
            t.observe(time_ns, t.value(&self.row));
        }
        let t_s = time_ns as f64 / 1e9;
        let r = report.residuals();
        let m = &mut self.residuals;
        m.position_max_m = nan_max(m.position_max_m, r.position_max_m);
        m.velocity_max_m_per_s = nan_max(m.velocity_max_m_per_s, r.velocity_max_m_per_s);
        m.no_slip_max_m_per_s = nan_max(m.no_slip_max_m_per_s, r.no_slip_max_m_per_s);
        m.no_spin_max_rad_per_s = r
            .no_spin_max_rad_per_s
            .map(|v| m.no_spin_max_rad_per_s.map_or(v, |max| nan_max(max, v)));
        if self.samples == 0 {
            self.energy.initial_total_j = report.total_energy_j();
        }
        let balance = report.energy_balance_error_j().abs();
        let max = self.energy.max_abs_balance_error_j;
        if balance > max || (balance.is_nan() && !max.is_nan()) {
            self.energy.max_abs_balance_error_j = balance;
            self.energy.max_abs_balance_error_at_s = t_s;
        }
        self.events.extend(
            report
                .events_json()
                .into_iter()
                .map(|event| EventRecord { step, t_s, event }),
        );
        self.samples += 1;
        self.last_step = step;
        self.last_time_ns = time_ns;
        self.last_row_written = false;
        if step.is_multiple_of(self.record_every) {
            self.write_current()?;
        }
        Ok(())
    }

    fn write_current(&mut self) -> io::Result<()> {
        if let Some(s) = self.sink.as_mut() {
            s.write_row(&self.row)?;
            self.rows_written += 1;
        }
        self.last_row_written = true;
        Ok(())
    }

    /// Writes the last row if decimation skipped it, flushes the sink, evaluates expectations.
    pub fn finish(mut self) -> io::Result<Recording> {
        if self.samples > 0 && !self.last_row_written {
            self.write_current()?;
        }
        if let Some(s) = self.sink.as_mut() {
            s.finish()?;
        }
        let e0 = self.energy.initial_total_j;
        self.energy.max_abs_balance_error_relative =
            (e0 != 0.0 && e0.is_finite()).then(|| self.energy.max_abs_balance_error_j / e0.abs());
        Ok(Recording {
            columns: self.layout.columns().to_vec(),
            final_row: self.row,
            samples: self.samples,
            rows_written: self.rows_written,
            last_step: self.last_step,
            last_time_ns: self.last_time_ns,
            residuals: self.residuals,
            energy: self.energy,
            events: self.events,
            expectations: self.trackers.iter().map(Tracker::result).collect(),
        })
    }
}

/// max that keeps NaN (a NaN residual must not be hidden).
fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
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
        let spec: ModelSpec = toml::from_str(MODEL).unwrap();
        Layout::new(&Model::new(&spec).unwrap(), signals)
    }

    #[test]
    fn columns_follow_the_model() {
        let l = layout(&["gain_x"]);
        let cols: Vec<&str> = l.columns().iter().map(String::as_str).collect();
        assert_eq!(
            &cols[..16],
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
                "b.q1_rad",
                "b.qdot1_rad_per_s",
                "b.tau1_nm",
                "b.tip_x_m",
                "b.tip_y_m",
                "energy.kinetic_j",
            ]
        );
        // No object, no contacts: no such columns.
        assert!(l.index("object.x_m").is_none());
        assert!(l.index("a.in_contact").is_none());
        assert_eq!(cols.last(), Some(&"controller.gain_x"));
        assert_eq!(cols.len(), 15 + ENERGY_COLUMNS.len() + RESIDUAL_COLUMNS.len() + 1);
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

    #[test]
    fn recorder_decimates_and_keeps_statistics() {
        let l = layout(&[]);
        let mut rec = Recorder::new(
            l,
            &[],
            RecordOptions { record_every: 2 },
            Some(Box::new(MemorySink::default())),
        )
        .unwrap();
        for step in 0..=5u64 {
            let mut report = StepReport {
                step,
                time_ns: step * 1000,
                q_rad: vec![0.0; 3],
                qdot_rad_per_s: vec![0.0; 3],
                ..Default::default()
            };
            report.energy.total_j = 2.0;
            report.energy.balance_error_j = if step == 3 { -0.5 } else { 0.1 };
            report.residuals.position_max_m = step as f64;
            rec.record(&report, &[0.0; 3], &[] as &[(&str, f64)]).unwrap();
        }
        let r = rec.finish().unwrap();
        // Steps 0, 2, 4 and the last one, 5.
        assert_eq!((r.samples, r.rows_written), (6, 4));
        assert_eq!(r.residuals.position_max_m, 5.0);
        assert_eq!(r.energy.max_abs_balance_error_j, 0.5);
        assert_eq!(r.energy.max_abs_balance_error_at_s, 3e-6);
        assert_eq!(r.energy.max_abs_balance_error_relative, Some(0.25));
        assert_eq!(r.last_step, 5);
    }
}
