//! 3-D scenarios (`plant = "spatial"`): the plant of paper 002 ([`handsim_plant::spatial`])
//! and its controllers, run in process by `handsim sim`.
//!
//! ```toml
//! plant = "spatial"                  # required: selects this format
//! description = "one line"           # name, notes: as for planar scenarios
//!
//! [model]      # handsim_plant::spatial::ModelSpec: gravity_in_world_m_per_s2, fingers
//!              # (joints in URDF convention, tip sphere), object (mass, inertia, surface),
//!              # contacts (soft finger: friction_coefficient, torsional_friction_m)
//! [initial]    # handsim_plant::spatial::InitialSpec: q_rad per finger, the object's pose
//!              # and velocities, inconsistent = "error" | "project"
//! [controller] # law = "zero" | "paper002" (+ handsim_controller::paper002::Paper002Gains)
//! [timing]     # as for planar scenarios; stabilization is always projection
//! [[expect]]   # any column of trajectory.csv (SpatialLayout)
//! ```
//!
//! The controller sees the joints and the object's pose and velocity
//! ([`SpatialObservation`]): paper 002's compensator needs both.

use std::path::{Path, PathBuf};
use std::time::Instant;

use handsim_controller::paper002::{self, Paper002, Paper002Error, Paper002Gains, SpatialObservation};
use handsim_plant::spatial::{InitialSpec, Model, ModelSpec, Plant, StepReport};
use handsim_plant::Stabilization;
use handsim_schemas::{Sensors, Space, State};
use serde::Deserialize;

use crate::bus::controller_service::BusLaw;
use crate::bus::{convert, BusError};
use crate::locate::SourceMap;
use crate::record::{self, RecordedReport, ResidualMax, RowLayout};
use crate::run::{self, Progress, RunError, RunOptions, RunResult, StepFailure};
use crate::scenario::{self, ExpectFile, Expectation, Problem, ScenarioError, SpecError, Timing, TimingFile};

// ---------------------------------------------------------------------------------------------
// The file and the validated scenario.

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpatialScenarioFile {
    #[allow(dead_code)] // read by `scenario::PlantKind::of` to choose this format
    plant: String,
    description: String,
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    notes: Option<String>,
    model: ModelSpec,
    initial: InitialSpec,
    controller: SpatialControllerSpec,
    timing: TimingFile,
    #[serde(default)]
    expect: Vec<ExpectFile>,
}

/// The `[controller]` table of a 3-D scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "law", rename_all = "snake_case", deny_unknown_fields)]
pub enum SpatialControllerSpec {
    /// τ = 0 (free motion: energy conservation, gravity).
    Zero,
    /// Paper 002's linearizing compensator with its outer loops.
    Paper002(Paper002Gains),
}

/// A loaded and validated 3-D scenario.
#[derive(Debug, Clone)]
pub struct SpatialScenario {
    pub name: String,
    pub path: PathBuf,
    pub description: String,
    pub notes: Option<String>,
    pub model: ModelSpec,
    pub initial: InitialSpec,
    pub controller: SpatialControllerSpec,
    pub timing: Timing,
    pub expectations: Vec<Expectation>,
    /// Controller signal names (`controller.<name>` columns).
    pub controller_signals: Vec<String>,
    pub source: String,
}

impl<'a> From<&'a SpatialScenario> for crate::output::RunHeader<'a> {
    fn from(s: &'a SpatialScenario) -> Self {
        Self {
            name: &s.name,
            path: &s.path,
            description: &s.description,
            timing: &s.timing,
        }
    }
}

impl SpatialScenario {
    /// What a 3-D plant shows its controller on the bus: the object's full motion (paper 002's
    /// law needs it).
    pub const SENSORS: Sensors = Sensors {
        object_position: true,
        object_angle: true,
    };

    /// Validates 3-D scenario text (`plant = "spatial"`); `path` names it in errors.
    ///
    /// Validation builds the model, the plant at its initial state and the controller, and
    /// steps the controller once on the initial observation (to learn its signals).
    pub fn from_source(source: String, path: &Path) -> Result<Self, ScenarioError> {
        let map = SourceMap::new(&source);
        let spec_err = |e: SpecError| ScenarioError::at(path, &map, e.key(), Problem::Spec(e));
        let file: SpatialScenarioFile = toml::from_str(&source).map_err(|e| ScenarioError::from_toml(path, &map, e))?;
        let (name, description) =
            scenario::name_and_description(path, file.name, &file.description).map_err(spec_err)?;
        let timing = scenario::validate_timing(&file.timing).map_err(spec_err)?;
        if timing.solver.stabilization != Stabilization::Projection {
            return Err(spec_err(SpecError::NotApplicable {
                key: "timing.stabilization".into(),
                applies: "planar plants",
                chosen: "a 3-D plant (always projected onto its constraints)",
            }));
        }
        let mut scenario = SpatialScenario {
            name,
            path: path.to_path_buf(),
            description,
            notes: file.notes,
            model: file.model,
            initial: file.initial,
            controller: file.controller,
            timing,
            expectations: Vec::new(),
            controller_signals: Vec::new(),
            source: String::new(),
        };
        let plant = scenario.build_plant_with(&map)?;
        let mut controller = scenario.build_controller_with(&map)?;
        let mut torques = vec![0.0; plant.model().joint_count];
        let signals = controller
            .step(&SpatialObservation::from_report(plant.report()), &mut torques)
            .map_err(|e| ScenarioError::at(path, &map, "controller", Problem::Paper002(e)))?;
        scenario.controller_signals = signals.into_iter().map(|(n, _)| n).collect();
        let layout = SpatialLayout::new(plant.model(), &scenario.controller_signals);
        scenario.expectations = file
            .expect
            .iter()
            .enumerate()
            .map(|(i, e)| scenario::validate_expectation(i, e, &timing, layout.columns()))
            .collect::<Result<_, _>>()
            .map_err(spec_err)?;
        scenario.source = source;
        Ok(scenario)
    }

    /// A fresh plant at step 0.
    pub fn build_plant(&self) -> Result<Plant, ScenarioError> {
        self.build_plant_with(&SourceMap::new(&self.source))
    }

    /// A fresh controller.
    pub fn build_controller(&self) -> Result<SpatialController, ScenarioError> {
        self.build_controller_with(&SourceMap::new(&self.source))
    }

    fn build_plant_with(&self, map: &SourceMap<'_>) -> Result<Plant, ScenarioError> {
        let model = Model::new(&self.model).map_err(|e| {
            let key = scenario::leading_key(&e.to_string()).unwrap_or_else(|| "model".into());
            ScenarioError::at(&self.path, map, key, Problem::SpatialModel(e))
        })?;
        Plant::new(model, self.timing.solver.integrator, &self.initial).map_err(|e| {
            let key = scenario::leading_key(&e.to_string()).unwrap_or_else(|| "initial".into());
            ScenarioError::at(&self.path, map, key, Problem::SpatialInitial(e))
        })
    }

    fn build_controller_with(&self, map: &SourceMap<'_>) -> Result<SpatialController, ScenarioError> {
        let err = |key: &str, e| ScenarioError::at(&self.path, map, key, Problem::Paper002(e));
        match &self.controller {
            SpatialControllerSpec::Zero => Ok(SpatialController::Zero),
            SpatialControllerSpec::Paper002(gains) => {
                // The model was validated with the plant: the controller knows the plant exactly.
                let model = Model::new(&self.model)
                    .map_err(|e| ScenarioError::at(&self.path, map, "model", Problem::SpatialModel(e)))?;
                let key = |e: &Paper002Error| match e {
                    Paper002Error::Gains(handsim_controller::ControllerError::Gains { key, .. }) => {
                        format!("controller.{key}")
                    }
                    _ => "controller.law".into(),
                };
                Paper002::new(model, gains.clone())
                    .map(|c| SpatialController::Paper002(Box::new(c)))
                    .map_err(|e| err(&key(&e), e))
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Controllers.

/// A built 3-D controller.
pub enum SpatialController {
    Zero,
    Paper002(Box<Paper002>),
}

impl SpatialController {
    /// Observation ⇒ `torques` and the law's named signals, or why the law is undefined here.
    pub fn step(&mut self, obs: &SpatialObservation, torques: &mut [f64]) -> Result<Vec<(String, f64)>, Paper002Error> {
        match self {
            SpatialController::Zero => {
                torques.fill(0.0);
                Ok(Vec::new())
            }
            SpatialController::Paper002(law) => {
                let command = law.step(obs)?;
                torques.copy_from_slice(&command.torques_nm);
                Ok(paper002_signals(&command))
            }
        }
    }
}

/// What paper 002's law computed, as named signals: the regulated contact-coordinate errors,
/// `ω_C` and its target, `v_N` and `v_Nd`, the commanded internal force, the predicted normal
/// forces and how many rank conditions fail.
fn paper002_signals(c: &paper002::Command) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    for (i, e) in c.alpha_error_rad.iter().enumerate() {
        out.push((format!("alpha_error_{}{}_rad", i / 2 + 1, ["u", "v"][i % 2]), *e));
    }
    for (i, (w, wd)) in c.omega_c_rad_per_s.iter().zip(c.omega_c_d_rad_per_s.iter()).enumerate() {
        out.push((format!("omega_c_{}_rad_per_s", i + 1), *w));
        out.push((format!("omega_c_d_{}_rad_per_s", i + 1), *wd));
    }
    for (i, (v, vd)) in c.v_n.iter().zip(c.v_n_d.iter()).enumerate() {
        out.push((format!("v_n_{}", i + 1), *v));
        out.push((format!("v_n_d_{}", i + 1), *vd));
    }
    out.push(("u_f_1_n".into(), c.u_f[0]));
    out.push(("u_f_2_nm2".into(), c.u_f[1]));
    for contact in 0..2 {
        let f_n = c
            .predicted_contact_force
            .get(4 * contact + 2)
            .copied()
            .unwrap_or(f64::NAN);
        out.push((format!("predicted_normal_force_{}_n", contact + 1), f_n));
    }
    let failing = c.checks.iter().filter(|r| !r.holds()).count();
    out.push(("rank_conditions_failing".into(), failing as f64));
    out
}

impl BusLaw for SpatialController {
    fn space(&self) -> Space {
        Space::Spatial
    }
    fn reset(&mut self) {
        match self {
            SpatialController::Zero => {}
            SpatialController::Paper002(law) => law.reset(),
        }
    }
    fn answer(
        &mut self,
        state: &State,
        torques_nm: &mut [f64],
        signals: &mut Vec<(String, f64)>,
    ) -> Result<(), BusError> {
        let observation = convert::spatial::observation(state)?;
        *signals = self.step(&observation, torques_nm)?;
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Recording.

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
    "residual.velocity_max",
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
        for f in &model.fingers {
            let n = f.joints.len();
            columns.extend((1..=n).map(|j| format!("{}.q{j}_rad", f.name)));
            columns.extend((1..=n).map(|j| format!("{}.qdot{j}_rad_per_s", f.name)));
            columns.extend((1..=n).map(|j| format!("{}.tau{j}_nm", f.name)));
            columns.extend(["x", "y", "z"].map(|a| format!("{}.tip_{a}_m", f.name)));
        }
        columns.extend(SPATIAL_OBJECT_COLUMNS.iter().map(|c| c.to_string()));
        for c in &model.contacts {
            let finger = &model.fingers[c.finger].name;
            columns.extend(SPATIAL_CONTACT_COLUMNS.iter().map(|k| format!("{finger}.{k}")));
        }
        columns.extend(SPATIAL_TOTAL_COLUMNS.iter().map(|c| c.to_string()));
        columns.extend(controller_signals.iter().map(|s| format!("controller.{s}")));
        Self {
            columns,
            joints: model.fingers.iter().map(|f| f.joints.len()).collect(),
            contacts: model.contacts.len(),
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
            for list in [&report.q_rad[..], &report.qdot_rad_per_s[..], torques] {
                for j in first..first + n {
                    put(list.get(j).copied().unwrap_or(f64::NAN));
                }
            }
            let tip = report.tip_center_in_world_m.get(f).copied().unwrap_or([f64::NAN; 3]);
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
                .chain(k.eta)
                .chain([k.penetration_m])
                .chain(k.contact_point_in_world_m)
                .for_each(&mut put),
                None => (0..SPATIAL_CONTACT_COLUMNS.len()).for_each(|_| put(f64::NAN)),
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
            r.velocity_max,
            r.no_slip_max_m_per_s,
            r.no_spin_max_rad_per_s,
        ] {
            put(v);
        }
        record::put_signals(&self.controller_signals, signals, put);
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
            velocity_max_m_per_s: r.velocity_max,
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
        self.events.iter().map(record::event_json).collect()
    }
}

// ---------------------------------------------------------------------------------------------
// The in-process run.

/// Runs a 3-D scenario with plant and controller in this process: for `k = 0 … steps`,
/// observe report `k` ⇒ controller ⇒ torques; record row `k`; advance one control period.
pub fn run_spatial_in_process<F: FnMut(&Progress)>(
    scenario: &SpatialScenario,
    options: &RunOptions,
    mut progress: F,
) -> Result<RunResult, RunError> {
    let mut plant = scenario.build_plant()?;
    let mut controller = scenario.build_controller()?;
    let layout = SpatialLayout::new(plant.model(), &scenario.controller_signals);
    let mut recorder = run::start_recorder(layout, &scenario.expectations, options)?;
    let steps = scenario.timing.steps;
    let period_ns = scenario.timing.control_period_ns;
    let mut torques = vec![0.0; plant.model().joint_count];
    let mut failure = None;
    let start = Instant::now();
    for k in 0..=steps {
        let report = plant.report();
        let time_ns = report.time_ns;
        let control = controller.step(&SpatialObservation::from_report(report), &mut torques);
        let signals = control.as_ref().cloned().unwrap_or_else(|_| {
            torques.fill(f64::NAN);
            Vec::new()
        });
        recorder
            .record(report, &torques, &signals)
            .map_err(run::output_error(options))?;
        progress(&Progress {
            step: k,
            steps,
            time_ns,
        });
        if let Err(e) = control {
            failure = Some((k, time_ns, StepFailure::Paper002(e)));
            break;
        }
        if k == steps {
            break;
        }
        if let Err(e) = plant.step(period_ns, &torques) {
            failure = Some((k, time_ns, StepFailure::Plant(e)));
            break;
        }
    }
    let projection = plant.data().initial_adjustment.into();
    run::finish(scenario, recorder, start.elapsed(), failure, projection, options)
}

#[cfg(test)]
mod tests {
    use super::*;
    use handsim_controller::paper002::setups;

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
        assert_eq!(at("right.psi_rad"), plant.report().contacts[1].eta[4]);
        assert_eq!(at("controller.a"), 7.5);
    }
}
