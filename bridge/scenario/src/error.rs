//! Scenario errors: what is wrong ([`Problem`], [`SpecError`]) and where ([`ScenarioError`]:
//! file, line, key path).

use std::fmt;
use std::path::{Path, PathBuf};

use handsim_controller::ControllerError;
use handsim_plant::{InitError, ModelError};
use thiserror::Error;

use crate::locate::SourceMap;

/// A scenario value that this crate rejects (the plant and controller errors have their own types).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SpecError {
    #[error("description: must be one non-empty line")]
    Description,
    #[error("plant = {found:?}: a {expected} scenario is needed here (`AnyScenario` loads every kind)")]
    WrongKind { expected: &'static str, found: String },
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
    #[error("{key} = {value}: gives {count} {what}, more than {limit} (set timing.long_run = true to lift the limit)")]
    TooLong {
        key: &'static str,
        value: f64,
        count: f64,
        what: &'static str,
        limit: u64,
    },
    #[error("timing.duration_s = {duration_s}: the run would end past the largest time in nanoseconds (u64)")]
    EndOverflows { duration_s: f64 },
    #[error("the initial state is not finite ({column} = {value}): a magnitude of the model or the initial state is out of range")]
    NonFiniteStart { column: String, value: f64 },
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
    #[error("{key}: needs a window with from_s < to_s (it compares the window's ends or fits a line over it)")]
    DecayWindow { key: String },
    #[error("{key} = {until_s}: must lie in the entry's window [{from_s}, {to_s}] s")]
    UntilOutsideWindow {
        key: String,
        until_s: f64,
        from_s: f64,
        to_s: f64,
    },
}

impl SpecError {
    /// The key path the error is about.
    pub fn key(&self) -> String {
        match self {
            SpecError::Description => "description".into(),
            SpecError::WrongKind { .. } => "plant".into(),
            SpecError::Name { .. } => "name".into(),
            SpecError::Schedule { index, .. } => format!("schedule[{index}]"),
            SpecError::ControllerId { id } => format!("controllers.{id}"),
            SpecError::PeriodNotWholeNs { .. } | SpecError::PeriodBelowNs { .. } => "timing.control_period_s".into(),
            SpecError::NoSteps { .. } => "timing.duration_s".into(),
            SpecError::ZeroSubsteps => "timing.substeps".into(),
            SpecError::TooLong { key, .. } => (*key).into(),
            SpecError::EndOverflows { .. } => "timing.duration_s".into(),
            SpecError::NonFiniteStart { .. } => "model".into(),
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
            | SpecError::DecayWindow { key }
            | SpecError::UntilOutsideWindow { key, .. } => key.clone(),
        }
    }
}

/// What is wrong with a scenario.
#[derive(Debug, Error)]
pub enum Problem {
    #[error("cannot read the file: {0}")]
    Read(std::io::Error),
    #[error("larger than {limit_bytes} bytes: not a scenario")]
    TooLarge { limit_bytes: usize },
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

    pub fn at(file: &Path, map: &SourceMap<'_>, key: impl Into<String>, problem: Problem) -> Self {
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

    pub fn from_toml(file: &Path, map: &SourceMap<'_>, error: toml::de::Error) -> Self {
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
