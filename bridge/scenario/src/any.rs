//! A scenario of any plant kind: the one place that names the kinds. The top-level key
//! `plant` picks one (`"planar"`, the default, or `"spatial"`); everything else reaches the
//! kind through [`AnyScenario::visit`] and is written against [`PlantKind`].

use std::path::Path;

use crate::locate::SourceMap;
use crate::{Planar, PlantKind, Problem, Scenario, ScenarioError, Spatial, Timing};

/// A loaded scenario of any kind.
#[derive(Debug, Clone)]
pub enum AnyScenario {
    Planar(Scenario<Planar>),
    Spatial(Scenario<Spatial>),
}

/// Work done on a scenario of whatever kind it is: [`AnyScenario::visit`] calls
/// [`KindVisitor::visit`] with the concrete kind.
pub trait KindVisitor {
    type Output;
    fn visit<K: PlantKind>(self, scenario: &Scenario<K>) -> Self::Output;
}

/// What every kind's scenario has, by reference.
#[derive(Debug, Clone, Copy)]
pub struct Header<'a> {
    pub name: &'a str,
    pub path: &'a Path,
    pub description: &'a str,
    pub timing: &'a Timing,
    /// The file's text, verbatim.
    pub source: &'a str,
}

impl<'a, K: PlantKind> From<&'a Scenario<K>> for Header<'a> {
    fn from(s: &'a Scenario<K>) -> Self {
        Self {
            name: &s.name,
            path: &s.path,
            description: &s.description,
            timing: &s.timing,
            source: &s.source,
        }
    }
}

impl AnyScenario {
    /// Reads and validates a scenario file of any kind.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        Self::from_source(read_source(path)?, path)
    }

    /// Validates scenario text of any kind; `path` names it in errors.
    pub fn from_source(source: String, path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        check_source_size(&source, path)?;
        let plant = plant_key(&source);
        match plant.as_ref().map(|v| v.as_str()) {
            None => Planar::load(source, path).map(Self::Planar),
            Some(Some(Planar::NAME)) => Planar::load(source, path).map(Self::Planar),
            Some(Some(Spatial::NAME)) => Spatial::load(source, path).map(Self::Spatial),
            _ => Err(ScenarioError::at(
                path,
                &SourceMap::new(&source),
                "plant",
                Problem::Toml(format!(
                    "plant = {}: must be \"{}\" or \"{}\"",
                    plant.unwrap_or(toml::Value::from("")),
                    Planar::NAME,
                    Spatial::NAME
                )),
            )),
        }
    }

    /// Runs `visitor` on the scenario with its concrete kind.
    pub fn visit<V: KindVisitor>(&self, visitor: V) -> V::Output {
        match self {
            Self::Planar(s) => visitor.visit(s),
            Self::Spatial(s) => visitor.visit(s),
        }
    }

    /// The keys every kind has.
    pub fn header(&self) -> Header<'_> {
        match self {
            Self::Planar(s) => s.into(),
            Self::Spatial(s) => s.into(),
        }
    }

    pub fn name(&self) -> &str {
        self.header().name
    }

    pub fn description(&self) -> &str {
        self.header().description
    }

    pub fn timing(&self) -> &Timing {
        self.header().timing
    }

    /// The scenario file's text, verbatim.
    pub fn source(&self) -> &str {
        self.header().source
    }

    /// The ids of the controllers the scenario names.
    pub fn controller_ids(&self) -> Vec<String> {
        struct Ids;
        impl KindVisitor for Ids {
            type Output = Vec<String>;
            fn visit<K: PlantKind>(self, s: &Scenario<K>) -> Vec<String> {
                s.controller_ids()
            }
        }
        self.visit(Ids)
    }
}

/// The top-level `plant` value, if the text parses (a syntax error is the kind's loader's to
/// report, with its line).
pub(crate) fn plant_key(source: &str) -> Option<toml::Value> {
    toml::from_str::<toml::Table>(source)
        .ok()
        .and_then(|t| t.get("plant").cloned())
}

/// The file's text (at most [`MAX_SCENARIO_BYTES`]), or an error naming it.
pub(crate) fn read_source(path: &Path) -> Result<String, ScenarioError> {
    use std::io::Read;
    // Read one byte past the limit rather than trust the file's length (a pipe has none).
    let mut text = String::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(MAX_SCENARIO_BYTES as u64 + 1).read_to_string(&mut text))
        .map_err(|e| ScenarioError {
            file: path.to_path_buf(),
            line: None,
            key: None,
            line_text: None,
            problem: Box::new(Problem::Read(e)),
        })?;
    check_source_size(&text, path)?;
    Ok(text)
}

/// The largest scenario text accepted: the papers' scenarios are ~12 kB; a parser fed
/// hundreds of megabytes would take minutes and gigabytes before its first error.
pub const MAX_SCENARIO_BYTES: usize = 1 << 20;

/// Scenario text ⇒ an error naming `path` past [`MAX_SCENARIO_BYTES`].
pub(crate) fn check_source_size(source: &str, path: &Path) -> Result<(), ScenarioError> {
    if source.len() <= MAX_SCENARIO_BYTES {
        return Ok(());
    }
    Err(ScenarioError {
        file: path.to_path_buf(),
        line: None,
        key: None,
        line_text: None,
        problem: Box::new(Problem::TooLarge {
            limit_bytes: MAX_SCENARIO_BYTES,
        }),
    })
}

/// Every law of every plant kind, documented (`handsim list --laws`).
pub fn laws() -> Result<Vec<crate::laws::LawEntry>, crate::laws::LawDocError> {
    Ok([crate::laws::of_kind::<Planar>()?, crate::laws::of_kind::<Spatial>()?].concat())
}
