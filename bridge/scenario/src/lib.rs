//! # handsim-scenario
//!
//! Scenario files (format v1): the format, its validation, the expectations, and the plant
//! kinds that run them.
//!
//! * [`PlantKind`] ([`kind`]) — what a plant kind brings: its sections of the file, its plant
//!   ([`SimPlant`]), its laws ([`Law`]), its trajectory columns ([`RowLayout`]) and its bus
//!   messages. [`Planar`] (papers 000/001, [`planar`]) and [`Spatial`] (paper 002,
//!   [`spatial`]) implement it;
//! * [`AnyScenario`] ([`any`]) — a file of any kind, picked by its top-level `plant` key (the
//!   one place that names the kinds);
//! * [`Scenario`] — a validated scenario of one kind: the common keys, and the kind's sections;
//! * [`timing`], [`expect`] — `[timing]` and `[[expect]]` (criteria, streaming trackers);
//! * [`error`] — errors that name the file, the line and the key path.
//!
//! A scenario is one TOML file; every table rejects unknown keys. A planar one (the default;
//! `plant = "spatial"` selects the 3-D format documented in [`spatial`]):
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
//! integrator = "rk4"            # "rk4" (default) | "adaptive" (Dormand–Prince 5(4))
//!                               #   | "trbdf2" (implicit TR-BDF2, Matlab's ode23tb)
//! substeps = 4                  # rk4 only, ≥ 1, default 1
//! relative_tolerance = 1e-9     # adaptive and trbdf2, > 0, default 1e-9 (trbdf2: 1e-3)
//! absolute_tolerance = 1e-12    # adaptive and trbdf2, > 0, default 1e-12 (trbdf2: 1e-6)
//! stabilization = "projection"  # "projection" (default) | "baumgarte" | "none"
//! baumgarte_alpha_per_s = 10.0  # required iff baumgarte, > 0
//! baumgarte_beta_per_s = 10.0   # required iff baumgarte, > 0
//!
//! [sensors]                     # joint angles and velocities are always measured
//! object_position = false       # object centre (or pivot)
//! object_angle = false          # object angle and angular velocity
//!
//! [[expect]]                    # any number
//! signal = "energy.balance_error_j"  # a trajectory.csv column (the kind's RowLayout)
//! minus = "controller.f_d_left_n"     # optional: check signal − minus
//! from_s = 0.0                  # window, default [0, end of run]
//! to_s = 1.0
//! min = -1.0                    # one or more of: min, max, max_abs, decay_factor
//! max = 1.0                     #   (decay_factor: |x(to)| ≤ |x(from)| / factor, needs from < to)
//! max_abs = 1e-9
//! decay_factor = 100.0
//! note = "why: e.g. the paper's claim"
//! outcome = "pass"              # "pass" (default) | "deviates": the bounds must NOT all hold
//!                               #   (an idealised plant doing something physically impossible,
//!                               #   e.g. a link passing through the object): DEVIATES if so,
//!                               #   FAIL (a stale declaration) if they all hold
//! deviation = "how and why"     # required iff outcome = "deviates": how and why the result
//!                               #   deviates from the physical expectation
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
use std::path::{Path, PathBuf};

use handsim_schemas::Sensors;

pub mod any;
pub mod error;
pub mod expect;
pub mod kind;
pub mod laws;
mod locate;
pub mod planar;
pub mod spatial;
pub mod timing;

pub use any::{AnyScenario, KindVisitor};
pub use error::{Problem, ScenarioError, SpecError};
pub use expect::{Criterion, Expectation, ExpectationResult};
pub use kind::{InitialProjection, Law, LawError, PlantKind, RecordedReport, ResidualMax, RowLayout, SimPlant};
pub use planar::Planar;
pub use spatial::Spatial;
pub use timing::Timing;

/// The id of the `[controller]` table's controller.
pub const PRIMARY_CONTROLLER: &str = "controller";

/// One `[[schedule]]` entry: at the first step boundary with `time_ns ≥ at_ns`, `controller`
/// becomes the active controller.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScheduleEntry {
    pub at_ns: u64,
    pub controller: String,
}

/// A loaded and validated scenario of plant kind `K`.
#[derive(Debug, Clone)]
pub struct Scenario<K: PlantKind> {
    /// `name`, or the file stem.
    pub name: String,
    pub path: PathBuf,
    pub description: String,
    pub notes: Option<String>,
    pub timing: Timing,
    /// What a controller may measure besides its joints.
    pub sensors: Sensors,
    /// `[[schedule]]`, sorted by time.
    pub schedule: Vec<ScheduleEntry>,
    pub expectations: Vec<Expectation>,
    /// Controller signal names seen at step 0 while validating (`controller.<name>` columns).
    pub controller_signals: Vec<String>,
    /// The file's text, verbatim (to locate keys in later errors; attached to logs).
    pub source: String,
    /// The kind's own sections: model, initial state, controllers.
    pub sections: K::Sections,
}

/// A planar scenario (papers 000 and 001).
pub type PlanarScenario = Scenario<Planar>;
/// A 3-D scenario (paper 002).
pub type SpatialScenario = Scenario<Spatial>;

impl<K: PlantKind> Scenario<K> {
    /// Reads and validates a scenario file of kind `K` (a file of another kind is an error
    /// naming its `plant` key; [`AnyScenario::load`] takes every kind).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        K::load(any::read_source(path)?, path)
    }

    /// Validates scenario text of kind `K`; `path` names it in errors.
    pub fn from_source(source: impl Into<String>, path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let source = source.into();
        any::check_source_size(&source, path.as_ref())?;
        K::load(source, path.as_ref())
    }

    /// A fresh plant at step 0.
    pub fn build_plant(&self) -> Result<K::Plant, ScenarioError> {
        K::build_plant(self)
    }

    /// The ids of the controllers the scenario names, [`PRIMARY_CONTROLLER`] first.
    pub fn controller_ids(&self) -> Vec<String> {
        K::controller_ids(self)
    }

    /// The scenario's controller `id`, fresh.
    pub fn build_law(&self, id: &str) -> Result<Box<dyn Law>, ScenarioError> {
        K::build_law(self, id)
    }

    /// The trajectory columns of `plant` with this scenario's controller signals.
    pub fn layout(&self, plant: &K::Plant) -> K::Layout {
        K::layout(self, plant)
    }
}

/// The file's `plant` key names kind `K` (no key: `"planar"`), or the error that says which
/// kind the file is.
pub(crate) fn check_kind<K: PlantKind>(source: &str) -> Result<(), SpecError> {
    let found = any::plant_key(source).map_or_else(
        || Planar::NAME.to_string(),
        |p| p.as_str().map_or_else(|| p.to_string(), str::to_string),
    );
    if found == K::NAME {
        Ok(())
    } else {
        Err(SpecError::WrongKind {
            expected: K::NAME,
            found,
        })
    }
}

/// `description` (one non-empty line) and `name` (default: the file stem), validated.
pub fn name_and_description(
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
pub fn leading_key(message: &str) -> Option<String> {
    let end = message
        .find(|c: char| c.is_whitespace() || c == ':')
        .unwrap_or(message.len());
    let key = &message[..end];
    (key.starts_with("model") || key.starts_with("initial")).then(|| key.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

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
