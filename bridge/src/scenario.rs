//! Scenario files (format v1): types, loading and validation.
//!
//! A scenario is one TOML file; every table rejects unknown keys.
//!
//! ```toml
//! description = "one line, shown by `handsim list`"   # required
//! name = "my-run"          # optional, default: the file stem; names the output directory
//! notes = """free text"""  # optional
//!
//! [model]                  # handsim_plant::ModelSpec (fingers, links, object, contacts, gravity)
//! [initial]                # handsim_plant::InitialSpec (q_rad or q_deg, object_position_m, …)
//! [controller]             # handsim_controller::ControllerSpec: law = "…" plus the law's gains
//! [controller_model]       # optional full ModelSpec: the controller's model knowledge (default [model])
//!
//! [timing]
//! control_period_s = 0.001      # required, > 0, a whole number of ns (≥ 1 ns)
//! duration_s = 1.0              # required, > 0; steps = round(duration / period) ≥ 1
//! integrator = "rk4"            # "rk4" (default) | "adaptive"
//! substeps = 4                  # rk4 only, ≥ 1, default 1
//! relative_tolerance = 1e-9     # adaptive only, > 0, default 1e-9
//! absolute_tolerance = 1e-12    # adaptive only, > 0, default 1e-12
//! stabilization = "projection"  # "projection" (default) | "baumgarte" | "none"
//! baumgarte_alpha_per_s = 10.0  # required iff baumgarte, > 0
//! baumgarte_beta_per_s = 10.0   # required iff baumgarte, > 0
//!
//! [sensors]                     # joint angles and velocities are always measured
//! object_position = false       # object centre (or pivot)
//! object_angle = false          # object angle and angular velocity
//!
//! [[expect]]                    # any number
//! signal = "energy.balance_error_j"  # a trajectory.csv column (record::Layout)
//! minus = "controller.f_d_left_n"     # optional: check signal − minus
//! from_s = 0.0                  # window, default [0, end of run]
//! to_s = 1.0
//! min = -1.0                    # one or more of: min, max, max_abs, decay_factor
//! max = 1.0                     #   (decay_factor: |x(to)| ≤ |x(from)| / factor, needs from < to)
//! max_abs = 1e-9
//! decay_factor = 100.0
//! note = "why: e.g. the paper's claim"
//!
//! [controllers.orientation]    # optional extra controllers, by id: each a ControllerSpec
//! law = "paper000_orientation"  #   (the `[controller]` table is the controller with id
//!                               #   "controller", active from step 0)
//!
//! [[schedule]]                  # any number: at the first step boundary with t ≥ at_s,
//! at_s = 5.0                    #   make `controller` the active one (reset on takeover);
//! controller = "orientation"    #   "controller" or a key of [controllers]
//! ```
//!
//! `handsim sim` honours `[[schedule]]` in process (every controller built, only the active one
//! stepped, the new one reset when it takes over); `handsim run` starts one controller process
//! per id (`[controller]` as id "controller", each `[controllers.<id>]` under its id) and the
//! plant service makes the swaps at the same step boundaries, so both give the same trajectory.
//! The controller signals recorded (`controller.<name>` columns) are the union of every
//! controller's, in id order ("controller" first); a signal the active controller does not
//! give is NaN.
//!
//! Keys that do not apply (a tolerance with rk4, a Baumgarte gain without Baumgarte) are
//! errors.
//!
//! Every error names the key path (e.g. `model.fingers[1].links[0].mass_kg`) and, when the
//! key is written in the file, its line: `scenario.toml:12: model.fingers[1]… = -1: must be …`.
//! Validation builds the model, the plant at its initial state and the controller, so an
//! impossible initial grasp or bad gains are reported at load time.

use std::fmt;
use std::path::{Path, PathBuf};

use handsim_controller::{Controller, ControllerError, ControllerSpec, Observation};
use handsim_plant::{
    InitError, InitialSpec, IntegratorSpec, Model, ModelError, ModelSpec, Plant, SolverSpec, Stabilization, StepReport,
};
use serde::Deserialize;
use thiserror::Error;

use crate::expect;
use crate::locate::SourceMap;
use crate::record::{self, RowLayout};
use crate::spatial::SpatialScenario;

// ---------------------------------------------------------------------------------------------
// The file as written.

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    /// `"planar"` (the default); `"spatial"` files are read by [`crate::spatial`].
    #[serde(default)]
    #[allow(dead_code)] // read by `PlantKind::of`
    plant: Option<String>,
    description: String,
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    notes: Option<String>,
    model: ModelSpec,
    initial: InitialSpec,
    controller: ControllerSpec,
    #[serde(default)]
    controller_model: Option<ModelSpec>,
    timing: TimingFile,
    #[serde(default)]
    sensors: Sensors,
    #[serde(default)]
    expect: Vec<ExpectFile>,
    #[serde(default)]
    controllers: std::collections::BTreeMap<String, ControllerSpec>,
    #[serde(default)]
    schedule: Vec<ScheduleFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScheduleFile {
    at_s: f64,
    controller: String,
}

/// The id of the `[controller]` table's controller.
pub const PRIMARY_CONTROLLER: &str = "controller";

/// One `[[schedule]]` entry: at the first step boundary with `time_ns ≥ at_ns`, `controller`
/// becomes the active controller.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScheduleEntry {
    pub at_ns: u64,
    pub controller: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
enum IntegratorKind {
    #[default]
    Rk4,
    Adaptive,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
enum StabilizationKind {
    #[default]
    Projection,
    Baumgarte,
    None,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TimingFile {
    control_period_s: f64,
    duration_s: f64,
    #[serde(default)]
    integrator: IntegratorKind,
    #[serde(default)]
    substeps: Option<u32>,
    #[serde(default)]
    relative_tolerance: Option<f64>,
    #[serde(default)]
    absolute_tolerance: Option<f64>,
    #[serde(default)]
    stabilization: StabilizationKind,
    #[serde(default)]
    baumgarte_alpha_per_s: Option<f64>,
    #[serde(default)]
    baumgarte_beta_per_s: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ExpectFile {
    signal: String,
    #[serde(default)]
    minus: Option<String>,
    #[serde(default)]
    from_s: Option<f64>,
    #[serde(default)]
    to_s: Option<f64>,
    #[serde(default)]
    min: Option<f64>,
    #[serde(default)]
    max: Option<f64>,
    #[serde(default)]
    max_abs: Option<f64>,
    #[serde(default)]
    decay_factor: Option<f64>,
    #[serde(default)]
    note: Option<String>,
}

// ---------------------------------------------------------------------------------------------
// The validated scenario.

/// Default relative tolerance of the adaptive integrator.
pub const DEFAULT_RELATIVE_TOLERANCE: f64 = 1e-9;
/// Default absolute tolerance of the adaptive integrator.
pub const DEFAULT_ABSOLUTE_TOLERANCE: f64 = 1e-12;

/// `[timing]`, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Control period (zero-order hold of the torques), a whole number of nanoseconds ≥ 1.
    pub control_period_ns: u64,
    /// Duration as written.
    pub duration_s: f64,
    /// `round(duration_s / control_period_s)` control steps, at least 1.
    pub steps: u64,
    pub solver: SolverSpec,
}

impl Timing {
    /// Simulation time at the end of the run (`steps · control_period_ns`).
    pub fn end_ns(&self) -> u64 {
        self.steps * self.control_period_ns
    }

    pub fn control_period_s(&self) -> f64 {
        self.control_period_ns as f64 / 1e9
    }
}

/// `[sensors]`: what the controller may measure. Joint angles and velocities are always measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Sensors {
    /// Object centre (disc, slab) or pivot position.
    #[serde(default)]
    pub object_position: bool,
    /// Object angle and angular velocity (vision, paper 001).
    #[serde(default)]
    pub object_angle: bool,
}

impl Sensors {
    /// A plant report (ground truth) ⇒ what the controller may see of it.
    pub fn observe(&self, report: &StepReport) -> Observation {
        let object = report.object.as_ref();
        Observation {
            step: report.step,
            time_ns: report.time_ns,
            q_rad: report.q_rad.clone(),
            qdot_rad_per_s: report.qdot_rad_per_s.clone(),
            object_position_m: object.filter(|_| self.object_position).map(|o| o.position_m),
            object_angle_rad: object.filter(|_| self.object_angle).map(|o| o.angle_rad),
            object_angular_velocity_rad_per_s: object
                .filter(|_| self.object_angle)
                .map(|o| o.angular_velocity_rad_per_s),
        }
    }
}

/// One bound of an [`Expectation`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Criterion {
    /// Every sample in the window is ≥ the bound.
    Min(f64),
    /// Every sample in the window is ≤ the bound.
    Max(f64),
    /// Every sample in the window has |x| ≤ the bound.
    MaxAbs(f64),
    /// `|x(to)| ≤ |x(from)| / factor` (first and last samples of the window).
    DecayFactor(f64),
}

impl Criterion {
    /// The key that sets it in `[[expect]]`.
    pub fn key(&self) -> &'static str {
        match self {
            Criterion::Min(_) => "min",
            Criterion::Max(_) => "max",
            Criterion::MaxAbs(_) => "max_abs",
            Criterion::DecayFactor(_) => "decay_factor",
        }
    }

    pub fn bound(&self) -> f64 {
        match *self {
            Criterion::Min(v) | Criterion::Max(v) | Criterion::MaxAbs(v) | Criterion::DecayFactor(v) => v,
        }
    }
}

/// One `[[expect]]` entry, validated; its window is resolved to simulation time.
#[derive(Debug, Clone, PartialEq)]
pub struct Expectation {
    /// Position in the file's `[[expect]]` list (0-based).
    pub index: usize,
    /// A column of `trajectory.csv`.
    pub signal: String,
    /// Another column subtracted from `signal` (e.g. a plant force minus the controller's
    /// desired value).
    pub minus: Option<String>,
    pub from_ns: u64,
    /// Window end (default, or clipped to, the end of the run).
    pub to_ns: u64,
    /// In file order: min, max, max_abs, decay_factor.
    pub criteria: Vec<Criterion>,
    pub note: Option<String>,
}

/// A loaded and validated scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// `name`, or the file stem.
    pub name: String,
    pub path: PathBuf,
    pub description: String,
    pub notes: Option<String>,
    pub model: ModelSpec,
    pub initial: InitialSpec,
    pub controller: ControllerSpec,
    /// The controller's own model knowledge, when it differs from `model`.
    pub controller_model: Option<ModelSpec>,
    /// `[controllers.<id>]`: further controllers a schedule can activate.
    pub controllers: std::collections::BTreeMap<String, ControllerSpec>,
    /// `[[schedule]]`, sorted by time.
    pub schedule: Vec<ScheduleEntry>,
    pub timing: Timing,
    pub sensors: Sensors,
    pub expectations: Vec<Expectation>,
    /// Controller signal names seen at step 0 while validating (`controller.<name>` columns).
    pub controller_signals: Vec<String>,
    /// The file's text (to locate keys in later errors).
    pub source: String,
}

// ---------------------------------------------------------------------------------------------
// Errors.

/// A scenario value that this crate rejects (the plant and controller errors have their own types).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SpecError {
    #[error("description: must be one non-empty line")]
    Description,
    #[error("plant = \"spatial\": a planar scenario is needed here (`AnyScenario` loads both kinds)")]
    NotPlanar,
    #[error("name = {name:?}: must be non-empty and made of letters, digits, '-', '_' and '.' (it names the output directory)")]
    Name { name: String },
    #[error("schedule[{index}].{detail}")]
    Schedule { index: usize, detail: String },
    #[error("controllers.{id}: not a valid controller id (letters, digits, '-', '_')")]
    ControllerId { id: String },
    #[error("{key} = {value}: must be a finite number greater than 0")]
    NotPositive { key: String, value: f64 },
    #[error("{key} = {value}: must be a finite number, 0 or more")]
    Negative { key: String, value: f64 },
    #[error("{key} = {value}: must be a finite number")]
    NotFinite { key: String, value: f64 },
    #[error("timing.control_period_s = {value}: is {ns} ns, not a whole number of nanoseconds")]
    PeriodNotWholeNs { value: f64, ns: f64 },
    #[error("timing.control_period_s = {value}: shorter than 1 ns")]
    PeriodBelowNs { value: f64 },
    #[error("timing.duration_s = {duration_s}: shorter than half a control period ({period_s} s), so no step would be taken")]
    NoSteps { duration_s: f64, period_s: f64 },
    #[error("timing.substeps = 0: must be 1 or more")]
    ZeroSubsteps,
    #[error("{key}: applies only with {applies}, and this scenario has {chosen}")]
    NotApplicable {
        key: String,
        applies: &'static str,
        chosen: &'static str,
    },
    #[error("{key}: required with stabilization = \"baumgarte\"")]
    MissingBaumgarte { key: String },
    #[error("{key} = true: the model has no object to measure")]
    SensorWithoutObject { key: String },
    #[error("controller_model: {got} joints, but the plant has {expected} (the controller must drive every joint)")]
    ControllerJoints { expected: usize, got: usize },
    #[error("{key} = {signal:?}: no such signal{hint}")]
    UnknownSignal { key: String, signal: String, hint: String },
    #[error("{key}: give at least one of min, max, max_abs, decay_factor")]
    NoCriterion { key: String },
    #[error("{key}: min = {min} is greater than max = {max}")]
    MinAboveMax { key: String, min: f64, max: f64 },
    #[error("{key}: the window [{from_s}, {to_s}] s must satisfy 0 ≤ from_s ≤ to_s ≤ duration_s = {duration_s}")]
    Window {
        key: String,
        from_s: f64,
        to_s: f64,
        duration_s: f64,
    },
    #[error("{key}: decay_factor needs a window with from_s < to_s (it compares the two ends)")]
    DecayWindow { key: String },
}

impl SpecError {
    /// The key path the error is about.
    pub fn key(&self) -> String {
        match self {
            SpecError::Description => "description".into(),
            SpecError::NotPlanar => "plant".into(),
            SpecError::Name { .. } => "name".into(),
            SpecError::Schedule { index, .. } => format!("schedule[{index}]"),
            SpecError::ControllerId { id } => format!("controllers.{id}"),
            SpecError::PeriodNotWholeNs { .. } | SpecError::PeriodBelowNs { .. } => "timing.control_period_s".into(),
            SpecError::NoSteps { .. } => "timing.duration_s".into(),
            SpecError::ZeroSubsteps => "timing.substeps".into(),
            SpecError::ControllerJoints { .. } => "controller_model".into(),
            SpecError::NotPositive { key, .. }
            | SpecError::Negative { key, .. }
            | SpecError::NotFinite { key, .. }
            | SpecError::NotApplicable { key, .. }
            | SpecError::MissingBaumgarte { key }
            | SpecError::SensorWithoutObject { key }
            | SpecError::UnknownSignal { key, .. }
            | SpecError::NoCriterion { key }
            | SpecError::MinAboveMax { key, .. }
            | SpecError::Window { key, .. }
            | SpecError::DecayWindow { key } => key.clone(),
        }
    }
}

/// What is wrong with a scenario.
#[derive(Debug, Error)]
pub enum Problem {
    #[error("cannot read the file: {0}")]
    Read(std::io::Error),
    /// Syntax, type or unknown-key errors (from the TOML parser and serde).
    #[error("{0}")]
    Toml(String),
    #[error(transparent)]
    Model(ModelError),
    #[error(transparent)]
    Initial(InitError),
    #[error(transparent)]
    Controller(ControllerError),
    #[error(transparent)]
    Spec(SpecError),
    #[error(transparent)]
    SpatialModel(handsim_plant::spatial::ModelError),
    #[error(transparent)]
    SpatialInitial(handsim_plant::spatial::InitError),
    #[error(transparent)]
    Paper002(handsim_controller::paper002::Paper002Error),
}

/// A scenario error located in its file: `FILE:LINE: KEY: problem`.
#[derive(Debug)]
pub struct ScenarioError {
    pub file: PathBuf,
    /// 1-based line of the key (or of its nearest written ancestor), when known.
    pub line: Option<usize>,
    /// Key path of the offending value, when known.
    pub key: Option<String>,
    /// The text of `line`.
    pub line_text: Option<String>,
    pub problem: Box<Problem>,
}

impl std::error::Error for ScenarioError {}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        let message = self.problem.to_string();
        match &self.key {
            Some(key) if !message.starts_with(key.as_str()) => write!(f, ": {key}: {message}"),
            _ => write!(f, ": {message}"),
        }
    }
}

impl ScenarioError {
    /// The offending line, rustc style (`  12 | mass_kg = -1`), for terminals.
    pub fn snippet(&self) -> Option<String> {
        let (line, text) = (self.line?, self.line_text.as_ref()?);
        Some(format!("{line:>5} | {text}"))
    }

    pub(crate) fn at(file: &Path, map: &SourceMap<'_>, key: impl Into<String>, problem: Problem) -> Self {
        let key = key.into();
        let line = map.line_of_path(&key);
        Self {
            file: file.to_path_buf(),
            line,
            line_text: line.and_then(|l| map.line_text(l)).map(str::to_string),
            key: Some(key),
            problem: Box::new(problem),
        }
    }

    pub(crate) fn from_toml(file: &Path, map: &SourceMap<'_>, error: toml::de::Error) -> Self {
        let message = error.message().trim().to_string();
        let mut key = None;
        let mut offset = error.span().map(|s| s.start);
        if let Some(start) = offset {
            key = map.path_at(start);
            // `unknown field `x`` is reported at the enclosing table's header: point at `x`.
            if let Some(field) = backticked_after(&message, "unknown field ") {
                let table = key.clone().unwrap_or_default();
                if map.has_key(&table, field) {
                    let full = if table.is_empty() {
                        field.to_string()
                    } else {
                        format!("{table}.{field}")
                    };
                    offset = map.span_of(&full).map(|s| s.start).or(offset);
                    key = Some(full);
                }
            }
        }
        let line = offset.map(|o| map.line_of(o));
        Self {
            file: file.to_path_buf(),
            line,
            line_text: line.and_then(|l| map.line_text(l)).map(str::to_string),
            key,
            problem: Box::new(Problem::Toml(message)),
        }
    }
}

/// `"unknown field `abc`, expected …"`, `"unknown field "` ⇒ `Some("abc")`.
fn backticked_after<'m>(message: &'m str, prefix: &str) -> Option<&'m str> {
    let rest = message.strip_prefix(prefix)?.strip_prefix('`')?;
    rest.find('`').map(|end| &rest[..end])
}

// ---------------------------------------------------------------------------------------------
// Loading.

/// A scenario of either plant: the top-level key `plant` chooses (`"planar"`, the default,
/// or `"spatial"`).
#[derive(Debug, Clone)]
pub enum AnyScenario {
    Planar(Scenario),
    Spatial(SpatialScenario),
}

impl AnyScenario {
    /// Reads and validates a scenario file of either plant.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        Self::from_source(read_source(path)?, path)
    }

    pub fn from_source(source: String, path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let map = SourceMap::new(&source);
        let plant = plant_key(&source);
        match plant.as_ref().map(|v| v.as_str()) {
            None | Some(Some("planar")) => Scenario::from_source(source, path).map(Self::Planar),
            Some(Some("spatial")) => SpatialScenario::from_source(source, path).map(Self::Spatial),
            _ => Err(ScenarioError::at(
                path,
                &map,
                "plant",
                Problem::Toml(format!(
                    "plant = {}: must be \"planar\" or \"spatial\"",
                    plant.unwrap_or(toml::Value::from(""))
                )),
            )),
        }
    }

    pub fn name(&self) -> &str {
        match self {
            Self::Planar(s) => &s.name,
            Self::Spatial(s) => &s.name,
        }
    }

    pub fn description(&self) -> &str {
        match self {
            Self::Planar(s) => &s.description,
            Self::Spatial(s) => &s.description,
        }
    }

    pub fn timing(&self) -> &Timing {
        match self {
            Self::Planar(s) => &s.timing,
            Self::Spatial(s) => &s.timing,
        }
    }

    /// The scenario file's text, verbatim.
    pub fn source(&self) -> &str {
        match self {
            Self::Planar(s) => &s.source,
            Self::Spatial(s) => &s.source,
        }
    }

    /// The ids of the controllers the scenario names (a 3-D scenario has one).
    pub fn controller_ids(&self) -> Vec<String> {
        match self {
            Self::Planar(s) => s.controller_ids(),
            Self::Spatial(_) => vec![PRIMARY_CONTROLLER.to_string()],
        }
    }

    /// Plant and controller in this process ([`crate::run_in_process`] or
    /// [`crate::spatial::run_spatial_in_process`]).
    pub fn run_in_process<F: FnMut(&crate::Progress)>(
        &self,
        options: &crate::RunOptions,
        progress: F,
    ) -> Result<crate::RunResult, crate::RunError> {
        match self {
            Self::Planar(s) => crate::run_in_process(s, options, progress),
            Self::Spatial(s) => crate::spatial::run_spatial_in_process(s, options, progress),
        }
    }
}

/// The top-level `plant` value, if the text parses (a syntax error is the planar loader's to
/// report, with its line).
fn plant_key(source: &str) -> Option<toml::Value> {
    toml::from_str::<toml::Table>(source)
        .ok()
        .and_then(|t| t.get("plant").cloned())
}

fn read_source(path: &Path) -> Result<String, ScenarioError> {
    std::fs::read_to_string(path).map_err(|e| ScenarioError {
        file: path.to_path_buf(),
        line: None,
        key: None,
        line_text: None,
        problem: Box::new(Problem::Read(e)),
    })
}

impl Scenario {
    /// Reads and validates a planar scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        Self::from_source(read_source(path)?, path)
    }

    /// Validates scenario text; `path` names it in errors and gives the default name.
    ///
    /// Validation builds the model, the plant at its initial state and the controller, and runs
    /// the controller once on the initial observation to learn its signal names (the
    /// `controller.<name>` columns that expectations may use).
    pub fn from_source(source: impl Into<String>, path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let source = source.into();
        let path = path.as_ref();
        let map = SourceMap::new(&source);
        let spec_err = |e: SpecError| ScenarioError::at(path, &map, e.key(), Problem::Spec(e));
        if plant_key(&source).is_some_and(|p| p.as_str() != Some("planar")) {
            return Err(spec_err(SpecError::NotPlanar));
        }
        let file: ScenarioFile = toml::from_str(&source).map_err(|e| ScenarioError::from_toml(path, &map, e))?;

        let (name, description) = name_and_description(path, file.name, &file.description).map_err(spec_err)?;
        let timing = validate_timing(&file.timing).map_err(spec_err)?;
        for id in file.controllers.keys() {
            if !handsim_schemas::keys::is_valid_name(id) || id == PRIMARY_CONTROLLER {
                return Err(spec_err(SpecError::ControllerId { id: id.clone() }));
            }
        }
        let mut schedule = Vec::new();
        for (index, e) in file.schedule.iter().enumerate() {
            let err = |detail: String| spec_err(SpecError::Schedule { index, detail });
            if !(e.at_s.is_finite() && e.at_s >= 0.0 && e.at_s <= timing.duration_s) {
                return Err(err(format!("at_s = {}: must be in [0, duration_s]", e.at_s)));
            }
            if e.controller != PRIMARY_CONTROLLER && !file.controllers.contains_key(&e.controller) {
                return Err(err(format!(
                    "controller = {:?}: not \"{PRIMARY_CONTROLLER}\" nor a [controllers.<id>] table",
                    e.controller
                )));
            }
            schedule.push(ScheduleEntry {
                at_ns: (e.at_s * 1e9).round() as u64,
                controller: e.controller.clone(),
            });
        }
        schedule.sort_by_key(|e| e.at_ns);

        let mut scenario = Scenario {
            name,
            path: path.to_path_buf(),
            description,
            notes: file.notes,
            model: file.model,
            initial: file.initial,
            controller: file.controller,
            controller_model: file.controller_model,
            controllers: file.controllers,
            schedule,
            timing,
            sensors: file.sensors,
            expectations: Vec::new(),
            controller_signals: Vec::new(),
            source: String::new(),
        };

        let plant = scenario.build_plant_with(&map)?;
        if plant.model().object.dof() == 0 {
            for (on, key) in [
                (scenario.sensors.object_position, "sensors.object_position"),
                (scenario.sensors.object_angle, "sensors.object_angle"),
            ] {
                if on {
                    return Err(spec_err(SpecError::SensorWithoutObject { key: key.into() }));
                }
            }
        }
        if let Some(knowledge) = &scenario.controller_model {
            let model = Model::new(knowledge).map_err(|e| controller_model_error(path, &map, e))?;
            let (expected, got) = (plant.model().joint_count(), model.joint_count());
            if expected != got {
                return Err(spec_err(SpecError::ControllerJoints { expected, got }));
            }
        }
        let mut torques = vec![0.0; plant.model().joint_count()];
        for id in scenario.controller_ids() {
            let mut controller = scenario.build_controller_by_id_with(&map, &id)?;
            controller
                .step(&scenario.sensors.observe(plant.report()), &mut torques)
                .map_err(|e| controller_error(path, &map, &scenario, e))?;
            for (n, _) in controller.signals() {
                if !scenario.controller_signals.iter().any(|s| s == n) {
                    scenario.controller_signals.push(n.to_string());
                }
            }
        }

        let names: Vec<&str> = scenario.controller_signals.iter().map(String::as_str).collect();
        let columns = record::Layout::new(plant.model(), &names).columns().to_vec();
        scenario.expectations = file
            .expect
            .iter()
            .enumerate()
            .map(|(i, e)| validate_expectation(i, e, &timing, &columns))
            .collect::<Result<_, _>>()
            .map_err(spec_err)?;
        scenario.source = source.clone();
        Ok(scenario)
    }

    /// The model the controller is built from: `[controller_model]`, or the plant's `[model]`.
    pub fn controller_knowledge(&self) -> &ModelSpec {
        self.controller_model.as_ref().unwrap_or(&self.model)
    }

    /// A fresh plant at step 0.
    pub fn build_plant(&self) -> Result<Plant, ScenarioError> {
        self.build_plant_with(&SourceMap::new(&self.source))
    }

    /// A fresh controller (not yet stepped).
    pub fn build_controller(&self) -> Result<Box<dyn Controller>, ScenarioError> {
        self.build_controller_with(&SourceMap::new(&self.source))
    }

    fn build_plant_with(&self, map: &SourceMap<'_>) -> Result<Plant, ScenarioError> {
        let model = Model::new(&self.model).map_err(|e| {
            let key = leading_key(&e.to_string()).unwrap_or_else(|| "model".into());
            ScenarioError::at(&self.path, map, key, Problem::Model(e))
        })?;
        Plant::new(model, self.timing.solver, &self.initial).map_err(|e| {
            let key = initial_key(&e, &self.model, &self.initial);
            ScenarioError::at(&self.path, map, key, Problem::Initial(e))
        })
    }

    fn build_controller_with(&self, map: &SourceMap<'_>) -> Result<Box<dyn Controller>, ScenarioError> {
        handsim_controller::build(&self.controller, self.controller_knowledge())
            .map_err(|e| controller_error(&self.path, map, self, e))
    }

    /// Every controller id: "controller" (the `[controller]` table), then `[controllers]`'s.
    pub fn controller_ids(&self) -> Vec<String> {
        std::iter::once(PRIMARY_CONTROLLER.to_string())
            .chain(self.controllers.keys().cloned())
            .collect()
    }

    /// The spec of controller `id` ("controller" or a key of `[controllers]`).
    pub fn controller_spec(&self, id: &str) -> Option<&ControllerSpec> {
        if id == PRIMARY_CONTROLLER {
            Some(&self.controller)
        } else {
            self.controllers.get(id)
        }
    }

    /// A fresh controller `id`, built from the scenario's model knowledge.
    pub fn build_controller_by_id(&self, id: &str) -> Result<Box<dyn Controller>, ScenarioError> {
        self.build_controller_by_id_with(&SourceMap::new(&self.source), id)
    }

    fn build_controller_by_id_with(&self, map: &SourceMap<'_>, id: &str) -> Result<Box<dyn Controller>, ScenarioError> {
        match self.controller_spec(id) {
            Some(spec) => handsim_controller::build(spec, self.controller_knowledge())
                .map_err(|e| controller_error(&self.path, map, self, e)),
            None => Err(ScenarioError::at(
                &self.path,
                map,
                "controllers",
                Problem::Spec(SpecError::ControllerId { id: id.into() }),
            )),
        }
    }
}

/// `description` (one non-empty line) and `name` (default: the file stem), validated.
pub(crate) fn name_and_description(
    path: &Path,
    name: Option<String>,
    description: &str,
) -> Result<(String, String), SpecError> {
    let description = description.trim().to_string();
    if description.is_empty() || description.contains('\n') {
        return Err(SpecError::Description);
    }
    let name = name.unwrap_or_else(|| {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    });
    if !valid_name(&name) {
        return Err(SpecError::Name { name });
    }
    Ok((name, description))
}

fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name != "."
        && name != ".."
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// `"model.fingers[1].links[0].mass_kg = -1: …"` ⇒ `"model.fingers[1].links[0].mass_kg"`.
pub(crate) fn leading_key(message: &str) -> Option<String> {
    let end = message
        .find(|c: char| c.is_whitespace() || c == ':')
        .unwrap_or(message.len());
    let key = &message[..end];
    (key.starts_with("model") || key.starts_with("initial")).then(|| key.to_string())
}

/// The key path of an initial-state error.
fn initial_key(e: &InitError, model: &ModelSpec, initial: &InitialSpec) -> String {
    let q_key = if initial.q_rad.is_none() && initial.q_deg.is_some() {
        "q_deg"
    } else {
        "q_rad"
    };
    let finger_index = |name: &str| model.fingers.iter().position(|f| f.name == name);
    match e {
        InitError::FingerCount { .. } => {
            let q_len = initial.q_rad.as_ref().or(initial.q_deg.as_ref()).map(Vec::len);
            if q_len != Some(model.fingers.len()) {
                format!("initial.{q_key}")
            } else {
                "initial.qdot_rad_per_s".into()
            }
        }
        InitError::JointCount { key, finger_index, .. } => format!("initial.{key}[{finger_index}]"),
        InitError::RadAndDeg { deg, .. } => format!("initial.{deg}"),
        InitError::MissingJointAngles => "initial.q_rad".into(),
        InitError::MissingObjectPosition => "initial.object_position_m".into(),
        InitError::NotFinite { key, .. } if key == "object_angle" => {
            if initial.object_angle_deg.is_some() {
                "initial.object_angle_deg".into()
            } else {
                "initial.object_angle_rad".into()
            }
        }
        InitError::NotFinite { key, .. } => format!("initial.{key}"),
        InitError::NoDeformation { finger, .. } | InitError::OffSurface { finger, .. } => match finger_index(finger) {
            Some(i) => format!("initial.{q_key}[{i}]"),
            None => "initial".into(),
        },
        InitError::InconsistentVelocity { .. } => "initial.qdot_rad_per_s".into(),
        _ => "initial".into(),
    }
}

fn controller_model_error(path: &Path, map: &SourceMap<'_>, e: ModelError) -> ScenarioError {
    let key = leading_key(&e.to_string())
        .map(|k| k.replacen("model", "controller_model", 1))
        .unwrap_or_else(|| "controller_model".into());
    ScenarioError::at(path, map, key, Problem::Model(e))
}

fn controller_error(path: &Path, map: &SourceMap<'_>, scenario: &Scenario, e: ControllerError) -> ScenarioError {
    let key = match &e {
        ControllerError::Model(m) => {
            let inner = leading_key(&m.to_string()).unwrap_or_else(|| "model".into());
            if scenario.controller_model.is_some() {
                inner.replacen("model", "controller_model", 1)
            } else {
                inner
            }
        }
        ControllerError::Gains { key, .. } => format!("controller.{key}"),
        ControllerError::MissingSensor { .. } if map.line_of_path("sensors").is_some() => "sensors".into(),
        ControllerError::ObservationLength { .. } if scenario.controller_model.is_some() => "controller_model".into(),
        _ => "controller.law".into(),
    };
    ScenarioError::at(path, map, key, Problem::Controller(e))
}

fn positive(key: &str, value: f64) -> Result<f64, SpecError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(SpecError::NotPositive { key: key.into(), value })
    }
}

fn finite(key: &str, value: f64) -> Result<f64, SpecError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(SpecError::NotFinite { key: key.into(), value })
    }
}

pub(crate) fn validate_timing(t: &TimingFile) -> Result<Timing, SpecError> {
    let period_s = positive("timing.control_period_s", t.control_period_s)?;
    let ns = period_s * 1e9;
    if ns.round() < 1.0 {
        return Err(SpecError::PeriodBelowNs { value: period_s });
    }
    // Sub-picosecond slack absorbs the decimal-to-binary rounding of e.g. 0.001.
    if (ns - ns.round()).abs() > 1e-3 {
        return Err(SpecError::PeriodNotWholeNs { value: period_s, ns });
    }
    let control_period_ns = ns.round() as u64;
    let duration_s = positive("timing.duration_s", t.duration_s)?;
    let steps = (duration_s * 1e9 / control_period_ns as f64).round();
    if steps < 1.0 {
        return Err(SpecError::NoSteps { duration_s, period_s });
    }

    let not_applicable = |key: &str, applies, chosen| SpecError::NotApplicable {
        key: format!("timing.{key}"),
        applies,
        chosen,
    };
    let integrator = match t.integrator {
        IntegratorKind::Rk4 => {
            for (key, given) in [
                ("relative_tolerance", t.relative_tolerance.is_some()),
                ("absolute_tolerance", t.absolute_tolerance.is_some()),
            ] {
                if given {
                    return Err(not_applicable(key, "integrator = \"adaptive\"", "integrator = \"rk4\""));
                }
            }
            let substeps = t.substeps.unwrap_or(1);
            if substeps == 0 {
                return Err(SpecError::ZeroSubsteps);
            }
            IntegratorSpec::Rk4 { substeps }
        }
        IntegratorKind::Adaptive => {
            if t.substeps.is_some() {
                return Err(not_applicable(
                    "substeps",
                    "integrator = \"rk4\"",
                    "integrator = \"adaptive\"",
                ));
            }
            IntegratorSpec::Adaptive {
                relative_tolerance: positive(
                    "timing.relative_tolerance",
                    t.relative_tolerance.unwrap_or(DEFAULT_RELATIVE_TOLERANCE),
                )?,
                absolute_tolerance: positive(
                    "timing.absolute_tolerance",
                    t.absolute_tolerance.unwrap_or(DEFAULT_ABSOLUTE_TOLERANCE),
                )?,
            }
        }
    };
    let stabilization = match t.stabilization {
        StabilizationKind::Baumgarte => {
            let get = |key: &str, v: Option<f64>| match v {
                Some(v) => positive(&format!("timing.{key}"), v),
                None => Err(SpecError::MissingBaumgarte {
                    key: format!("timing.{key}"),
                }),
            };
            Stabilization::Baumgarte {
                alpha_per_s: get("baumgarte_alpha_per_s", t.baumgarte_alpha_per_s)?,
                beta_per_s: get("baumgarte_beta_per_s", t.baumgarte_beta_per_s)?,
            }
        }
        kind => {
            let chosen = if kind == StabilizationKind::None {
                "stabilization = \"none\""
            } else {
                "stabilization = \"projection\""
            };
            for (key, given) in [
                ("baumgarte_alpha_per_s", t.baumgarte_alpha_per_s.is_some()),
                ("baumgarte_beta_per_s", t.baumgarte_beta_per_s.is_some()),
            ] {
                if given {
                    return Err(not_applicable(key, "stabilization = \"baumgarte\"", chosen));
                }
            }
            if kind == StabilizationKind::None {
                Stabilization::None
            } else {
                Stabilization::Projection
            }
        }
    };
    Ok(Timing {
        control_period_ns,
        duration_s,
        steps: steps as u64,
        solver: SolverSpec {
            integrator,
            stabilization,
        },
    })
}

pub(crate) fn validate_expectation(
    index: usize,
    e: &ExpectFile,
    timing: &Timing,
    columns: &[String],
) -> Result<Expectation, SpecError> {
    let key = format!("expect[{index}]");
    for (field, name) in [("signal", Some(&e.signal)), ("minus", e.minus.as_ref())] {
        let Some(name) = name else { continue };
        if !columns.iter().any(|c| c == name) {
            let close = expect::close_names(name, columns);
            let hint = if close.is_empty() {
                String::new()
            } else {
                format!("; close names: {}", close.join(", "))
            };
            return Err(SpecError::UnknownSignal {
                key: format!("{key}.{field}"),
                signal: name.clone(),
                hint,
            });
        }
    }
    let from_s = finite(&format!("{key}.from_s"), e.from_s.unwrap_or(0.0))?;
    let end_s = timing.end_ns() as f64 / 1e9;
    let to_s = finite(&format!("{key}.to_s"), e.to_s.unwrap_or(end_s))?;
    // Slack of a nanosecond for a duration that is not a multiple of the period.
    let limit_s = timing.duration_s.max(end_s) + 1e-9;
    if from_s < 0.0 || to_s < from_s || to_s > limit_s {
        let bad = if from_s < 0.0 && e.from_s.is_some() {
            "from_s"
        } else {
            "to_s"
        };
        return Err(SpecError::Window {
            key: format!("{key}.{bad}"),
            from_s,
            to_s,
            duration_s: timing.duration_s,
        });
    }
    let mut criteria = Vec::new();
    if let Some(v) = e.min {
        criteria.push(Criterion::Min(finite(&format!("{key}.min"), v)?));
    }
    if let Some(v) = e.max {
        criteria.push(Criterion::Max(finite(&format!("{key}.max"), v)?));
    }
    if let (Some(min), Some(max)) = (e.min, e.max) {
        if min > max {
            return Err(SpecError::MinAboveMax {
                key: format!("{key}.min"),
                min,
                max,
            });
        }
    }
    if let Some(v) = e.max_abs {
        let k = format!("{key}.max_abs");
        if !(v.is_finite() && v >= 0.0) {
            return Err(SpecError::Negative { key: k, value: v });
        }
        criteria.push(Criterion::MaxAbs(v));
    }
    if let Some(v) = e.decay_factor {
        criteria.push(Criterion::DecayFactor(positive(&format!("{key}.decay_factor"), v)?));
        if from_s >= to_s {
            return Err(SpecError::DecayWindow {
                key: format!("{key}.decay_factor"),
            });
        }
    }
    if criteria.is_empty() {
        return Err(SpecError::NoCriterion { key });
    }
    let to_ns = ((to_s * 1e9).round() as u64).min(timing.end_ns());
    Ok(Expectation {
        index,
        signal: e.signal.clone(),
        minus: e.minus.clone(),
        from_ns: ((from_s * 1e9).round() as u64).min(to_ns),
        to_ns,
        criteria,
        note: e.note.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn timing(extra: &str) -> Result<Timing, SpecError> {
        let src = format!("control_period_s = 0.001\nduration_s = 0.5\n{extra}");
        validate_timing(&toml::from_str(&src).unwrap())
    }

    #[test]
    fn timing_defaults_and_conversion() {
        let t = timing("").unwrap();
        assert_eq!(t.control_period_ns, 1_000_000);
        assert_eq!(t.steps, 500);
        assert_eq!(t.solver, SolverSpec::default());
        let t = timing("integrator = \"adaptive\"\nstabilization = \"baumgarte\"\nbaumgarte_alpha_per_s = 5.0\nbaumgarte_beta_per_s = 7.0").unwrap();
        assert_eq!(
            t.solver.integrator,
            IntegratorSpec::Adaptive {
                relative_tolerance: 1e-9,
                absolute_tolerance: 1e-12
            }
        );
        assert_eq!(
            t.solver.stabilization,
            Stabilization::Baumgarte {
                alpha_per_s: 5.0,
                beta_per_s: 7.0
            }
        );
    }

    #[test]
    fn timing_rejects_what_does_not_apply() {
        assert!(matches!(timing("substeps = 0"), Err(SpecError::ZeroSubsteps)));
        assert!(matches!(
            timing("relative_tolerance = 1e-6"),
            Err(SpecError::NotApplicable { key, .. }) if key == "timing.relative_tolerance"
        ));
        assert!(matches!(
            timing("integrator = \"adaptive\"\nsubsteps = 2"),
            Err(SpecError::NotApplicable { key, .. }) if key == "timing.substeps"
        ));
        assert!(matches!(
            timing("stabilization = \"baumgarte\"\nbaumgarte_alpha_per_s = 1.0"),
            Err(SpecError::MissingBaumgarte { key }) if key == "timing.baumgarte_beta_per_s"
        ));
        let src = "control_period_s = 1.5e-9\nduration_s = 1.0";
        assert!(matches!(
            validate_timing(&toml::from_str(src).unwrap()),
            Err(SpecError::PeriodNotWholeNs { .. })
        ));
        let src = "control_period_s = 1e-10\nduration_s = 1.0";
        assert!(matches!(
            validate_timing(&toml::from_str(src).unwrap()),
            Err(SpecError::PeriodBelowNs { .. })
        ));
    }

    #[test]
    fn leading_keys() {
        assert_eq!(
            leading_key("model.fingers[1].links[0].mass_kg = -1: must be").as_deref(),
            Some("model.fingers[1].links[0].mass_kg")
        );
        assert_eq!(leading_key("model.fingers: a model").as_deref(), Some("model.fingers"));
        assert_eq!(leading_key("finger \"left\": x"), None);
    }
}

#[cfg(test)]
mod sensor_tests {
    use super::*;
    use handsim_plant::report::ObjectReport;

    #[test]
    fn observations_hold_only_what_the_sensors_allow() {
        let report = StepReport {
            step: 2,
            time_ns: 7,
            q_rad: vec![0.5],
            qdot_rad_per_s: vec![-0.5],
            object: Some(ObjectReport {
                position_m: [1.0, 2.0],
                angle_rad: 0.3,
                velocity_m_per_s: [0.0, 0.0],
                angular_velocity_rad_per_s: 4.0,
            }),
            ..Default::default()
        };
        let none = Sensors::default().observe(&report);
        assert_eq!((none.step, none.time_ns, none.q_rad.as_slice()), (2, 7, &[0.5][..]));
        assert_eq!(none.qdot_rad_per_s, vec![-0.5]);
        assert_eq!(
            (
                none.object_position_m,
                none.object_angle_rad,
                none.object_angular_velocity_rad_per_s
            ),
            (None, None, None)
        );
        let position = Sensors {
            object_position: true,
            object_angle: false,
        }
        .observe(&report);
        assert_eq!(position.object_position_m, Some([1.0, 2.0]));
        assert_eq!(position.object_angle_rad, None);
        let angle = Sensors {
            object_position: false,
            object_angle: true,
        }
        .observe(&report);
        assert_eq!(angle.object_position_m, None);
        assert_eq!(
            (angle.object_angle_rad, angle.object_angular_velocity_rad_per_s),
            (Some(0.3), Some(4.0))
        );
    }
}
