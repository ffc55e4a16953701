//! What a plant kind brings: [`PlantKind`] and the two interfaces of what it builds, the plant
//! ([`SimPlant`]) and its laws ([`Law`]).
//!
//! The planar plant of papers 000/001 ([`crate::Planar`]) and the 3-D plant of paper 002
//! ([`crate::Spatial`]) implement them. Everything after loading — the in-process run, the
//! bus services, recording, replay — is written once against these traits; only
//! [`crate::AnyScenario`] picks a kind, from the file's top-level `plant` key.
//!
//! A law answers a bus [`State`] in every run, in process too: what a controller sees is
//! the same value whether it crossed the bus or not, so `handsim sim` and `handsim run` give
//! the same trajectory by construction.

use std::fmt;
use std::path::Path;

use handsim_schemas::{
    Command, Description, Event, FingerDescription, ObjectGeometry, ObjectKind, Sensors, Space, State, SCHEMA_VERSION,
};
use serde::de::DeserializeOwned;
use serde::Serialize;
use thiserror::Error;

use crate::{Scenario, ScenarioError, SpecError};

/// A plant kind: its scenario sections, its plant, its laws, its trajectory columns and its
/// bus messages. Adding a kind is one implementation of this trait (and a scene in the viewer).
pub trait PlantKind: Sized + Send + Sync + 'static {
    /// The value of the top-level `plant` key that selects this kind.
    const NAME: &'static str;
    /// Its sections of a scenario file, validated: model, initial state, controllers.
    type Sections: fmt::Debug + Clone + Send + Sync;
    /// One controller table (`[controller]`, or `--law NAME` with `--gains FILE`).
    type ControllerSpec: DeserializeOwned + Serialize;
    /// Every law of [`PlantKind::ControllerSpec`], documented (`handsim list --laws`).
    const LAWS: &'static [handsim_controller::LawDoc];
    type Plant: SimPlant;
    type Layout: RowLayout<Report = <Self::Plant as SimPlant>::Report>;

    /// Scenario text of this kind ⇒ the validated scenario (`path` names it in errors).
    fn load(source: String, path: &Path) -> Result<Scenario<Self>, ScenarioError>;
    /// A fresh plant at step 0.
    fn build_plant(scenario: &Scenario<Self>) -> Result<Self::Plant, ScenarioError>;
    /// The ids of the controllers the scenario names, [`crate::PRIMARY_CONTROLLER`] first.
    fn controller_ids(scenario: &Scenario<Self>) -> Vec<String>;
    /// The scenario's controller `id` (one of [`PlantKind::controller_ids`]), fresh.
    fn build_law(scenario: &Scenario<Self>, id: &str) -> Result<Box<dyn Law>, ScenarioError>;
    /// A law from an explicit spec, with the scenario's model knowledge.
    fn build_law_from_spec(scenario: &Scenario<Self>, spec: &Self::ControllerSpec) -> Result<Box<dyn Law>, LawError>;
    /// The trajectory columns of `plant` with the scenario's controller signals.
    fn layout(scenario: &Scenario<Self>, plant: &Self::Plant) -> Self::Layout;
    /// What the plant says of itself on the bus.
    fn description(scenario: &Scenario<Self>, plant: &Self::Plant, session: &str) -> Description;
}

/// A plant as the runs see it: step it, report, and say what happened in bus messages.
pub trait SimPlant: Send {
    /// What the plant reports after each step (a row's input).
    type Report: RecordedReport + Clone + Send + 'static;
    /// Its ground-truth message (on [`handsim_schemas::keys::ground_truth_suffix`]`(SPACE)`).
    type Truth: Serialize;
    const SPACE: Space;
    fn joint_count(&self) -> usize;
    /// The report of the current step.
    fn report(&self) -> &Self::Report;
    /// Torques held over `period_ns` ⇒ the next step, or why the plant cannot go on.
    fn advance(&mut self, period_ns: u64, torques_nm: &[f64]) -> Result<(), String>;
    /// How far the initial state was moved onto the constraints.
    fn initial_projection(&self) -> InitialProjection;
    /// Current report ⇒ what a controller may see of it, through `sensors`.
    fn state(&self, sensors: Sensors, active_controller: &str) -> State;
    /// The plant events of the step that led to the current report.
    fn events(&self) -> Vec<Event>;
    /// Current report, the torques held over the step that led to it and the command that
    /// sent them (whose signals are recorded) ⇒ the ground truth.
    fn ground_truth(&self, torques_nm: &[f64], command: Option<&Command>) -> Self::Truth;
}

/// A control law as the runs see it: reset on takeover, one answer per state.
pub trait Law: Send {
    /// The space of the plants it is built for (checked against the plant's description).
    fn space(&self) -> Space;
    /// Called when this controller (re)becomes the active one.
    fn reset(&mut self);
    /// State `k` ⇒ one torque per joint in `torques_nm`, and the law's named signals.
    fn answer(
        &mut self,
        state: &State,
        torques_nm: &mut [f64],
        signals: &mut Vec<(String, f64)>,
    ) -> Result<(), LawError>;
}

/// Why a law gave no torques.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LawError {
    #[error(transparent)]
    Controller(#[from] handsim_controller::ControllerError),
    #[error("paper 002: {0}")]
    Paper002(#[from] handsim_controller::paper002::Paper002Error),
    /// The law's model knowledge is not a valid model.
    #[error("the law's model: {0}")]
    Model(String),
    /// The state lacks what the law needs (e.g. a sensor the plant does not give).
    #[error("{0}")]
    Observation(String),
}

/// What the recorder keeps of a plant report besides its row.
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
    /// (`row.len() == columns().len()`); missing values are [`ABSENT`].
    fn fill_row<S: AsRef<str>>(&self, report: &Self::Report, torques: &[f64], signals: &[(S, f64)], row: &mut [f64]);
}

/// The initial state, as its first row would record it (zero torques, every signal 0) ⇒ an
/// error naming the first value that is not a number, or an energy or residual that is not
/// finite: a magnitude that overflows (a tip radius of 1e300) is refused before any row is
/// written. (Some columns are infinite by meaning — the deformation of a link far from the
/// object, the clearance to nothing — so infinities are checked only where none is meant.)
pub fn check_finite_start<L: RowLayout>(layout: &L, report: &L::Report, joint_count: usize) -> Result<(), SpecError> {
    let columns = layout.columns();
    // Every signal column is `controller.<name>`: give each of them a value.
    let signals: Vec<(&str, f64)> = columns
        .iter()
        .filter_map(|c| c.strip_prefix("controller."))
        .map(|name| (name, 0.0))
        .collect();
    let mut row = vec![0.0; columns.len()];
    layout.fill_row(report, &vec![0.0; joint_count], &signals, &mut row);
    let residuals = report.residuals();
    let named = [
        ("energy.total_j", report.total_energy_j()),
        ("energy.balance_error_j", report.energy_balance_error_j()),
        ("residual.position_max_m", residuals.position_max_m),
        ("residual.velocity_max_m_per_s", residuals.velocity_max_m_per_s),
        ("residual.no_slip_max_m_per_s", residuals.no_slip_max_m_per_s),
    ];
    let first = columns
        .iter()
        .zip(&row)
        .find(|(_, v)| v.is_nan())
        .map(|(c, v)| (c.as_str(), *v))
        .or_else(|| named.into_iter().find(|(_, v)| !v.is_finite()));
    match first {
        Some((column, value)) => Err(SpecError::NonFiniteStart {
            column: column.into(),
            value,
        }),
        None => Ok(()),
    }
}

/// Largest residuals: of one report, or over a run (every recorded step, including step 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct ResidualMax {
    pub position_max_m: f64,
    pub velocity_max_m_per_s: f64,
    pub no_slip_max_m_per_s: f64,
    /// 3-D soft-finger contacts only: largest spin about the normals.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub no_spin_max_rad_per_s: Option<f64>,
}

/// Norms of the change of the generalised positions and velocities made at start.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct InitialProjection {
    pub position_change: f64,
    pub velocity_change: f64,
}

impl From<handsim_plant::simulation::InitialAdjustment> for InitialProjection {
    fn from(a: handsim_plant::simulation::InitialAdjustment) -> Self {
        Self {
            position_change: a.position_change,
            velocity_change: a.velocity_change,
        }
    }
}

/// A plant event ⇒ its JSON object (events are plain serde enums: this cannot fail).
pub fn event_json(event: &impl Serialize) -> serde_json::Value {
    serde_json::to_value(event).unwrap_or(serde_json::Value::Null)
}

/// A row value that is absent (a controller signal not sent at this step, torques of a law
/// that gave none, a list too short): a NaN of a bit pattern of its own, so that
/// `trajectory.csv` writes an empty cell for it and `NaN` for a NaN that was computed.
pub const ABSENT: f64 = f64::from_bits(0x7ff8_0000_0000_a0b5);

/// `value` is [`ABSENT`] (not merely a NaN).
pub fn is_absent(value: f64) -> bool {
    value.to_bits() == ABSENT.to_bits()
}

/// A finger's joint columns: `<f>.q<j>_rad`…, `<f>.qdot<j>_rad_per_s`…, `<f>.tau<j>_nm`… (`j`
/// from 1) — the same in every kind's layout.
pub fn joint_columns(finger: &str, joints: usize) -> impl Iterator<Item = String> + '_ {
    let names = move |pattern: &'static str| (1..=joints).map(move |j| pattern.replace("{j}", &j.to_string()));
    names("q{j}_rad")
        .chain(names("qdot{j}_rad_per_s"))
        .chain(names("tau{j}_nm"))
        .map(move |c| format!("{finger}.{c}"))
}

/// Joints `joints` of `q`, `q̇` and the torques, in [`joint_columns`]' order, to `put`
/// ([`ABSENT`] where a list is short).
pub fn put_joints(joints: std::ops::Range<usize>, [q, qdot, torques]: [&[f64]; 3], put: &mut impl FnMut(f64)) {
    for list in [q, qdot, torques] {
        for j in joints.clone() {
            put(list.get(j).copied().unwrap_or(ABSENT));
        }
    }
}

/// The values of `names` among `signals` ([`ABSENT`] when not sent), in `names`' order, to `put`.
pub fn put_signals<S: AsRef<str>>(names: &[String], signals: &[(S, f64)], mut put: impl FnMut(f64)) {
    // Signals usually come in the same order every step: try the same position first.
    for (n, name) in names.iter().enumerate() {
        let value = match signals.get(n) {
            Some((s, v)) if s.as_ref() == name => *v,
            _ => signals
                .iter()
                .find(|(s, _)| s.as_ref() == name)
                .map_or(ABSENT, |(_, v)| *v),
        };
        put(value);
    }
}

/// Joint `j` (0-based) of finger `finger` ⇒ its name on the bus, `"<finger>.q<j+1>"`.
pub fn joint_name(finger: &str, j: usize) -> String {
    format!("{finger}.q{}", j + 1)
}

/// The description of a plant with these fingers `(name, dof, tip radius)`, in model order,
/// joints named `<finger>.q<j>`; planar, without object (the caller sets what differs).
pub fn describe_fingers<'a>(
    fingers: impl Iterator<Item = (&'a str, usize, f64)>,
    session: &str,
    scenario: &str,
    control_period_ns: u64,
    sensors: Sensors,
) -> Description {
    let fingers: Vec<FingerDescription> = fingers
        .map(|(name, dof, tip_radius_m)| FingerDescription {
            name: name.into(),
            joints: (0..dof).map(|j| joint_name(name, j)).collect(),
            dof: dof as u32,
            tip_radius_m,
        })
        .collect();
    Description {
        schema_version: SCHEMA_VERSION,
        session: session.into(),
        scenario: scenario.into(),
        control_period_ns,
        joint_count: fingers.iter().map(|f| f.dof).sum(),
        fingers,
        object: ObjectKind::None,
        object_geometry: ObjectGeometry::default(),
        sensors,
        space: Space::Planar,
        // Chosen per run by the plant service (the in-process run and replays need none).
        instance: String::new(),
    }
}
