//! The planar plant kind (papers 000 and 001): fingers in the x–y plane with hemispherical
//! tips rolling on a disc, a pivoted body or a slab ([`handsim_plant::Plant`]), the laws of
//! [`handsim_controller`], the columns of [`layout`] and the bus messages of [`wire`].
//!
//! Its sections of a scenario file (the format is in the [crate] doc):
//! `[model]` ([`ModelSpec`]), `[initial]` ([`InitialSpec`]), `[controller]` and
//! `[controllers.<id>]` ([`ControllerSpec`]), `[controller_model]` (the controllers' model
//! knowledge, default `[model]`), `[sensors]`, `[[schedule]]`.

use std::collections::BTreeMap;
use std::path::Path;

use handsim_controller::{Controller, ControllerError, ControllerSpec, LawDoc};
use handsim_plant::{InitError, InitialSpec, Model, ModelError, ModelSpec, Plant};
use handsim_schemas::{Description, Sensors, Space, State};
use serde::Deserialize;

use crate::expect::{validate_expectations, ExpectFile};
use crate::kind::check_finite_start;
use crate::locate::SourceMap;
use crate::timing::{validate_timing, TimingFile};
use crate::{
    leading_key, name_and_description, Law, LawError, PlantKind, Problem, RowLayout, Scenario, ScenarioError,
    ScheduleEntry, SpecError, PRIMARY_CONTROLLER,
};

pub mod layout;
pub mod wire;

pub use layout::Layout;

// ---------------------------------------------------------------------------------------------
// The file as written.

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    /// `"planar"`, the default (read by [`crate::AnyScenario`] to choose the kind).
    #[serde(default)]
    #[allow(dead_code)]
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
    sensors: SensorsFile,
    #[serde(default)]
    expect: Vec<ExpectFile>,
    #[serde(default)]
    controllers: BTreeMap<String, ControllerSpec>,
    #[serde(default)]
    schedule: Vec<ScheduleFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScheduleFile {
    at_s: f64,
    controller: String,
}

/// `[sensors]`: what the controller may measure. Joint angles and velocities are always measured.
#[derive(Debug, Clone, Copy, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct SensorsFile {
    /// Object centre (disc, slab) or pivot position.
    #[serde(default)]
    object_position: bool,
    /// Object angle and angular velocity (vision, paper 001).
    #[serde(default)]
    object_angle: bool,
}

// ---------------------------------------------------------------------------------------------
// The kind.

/// The planar plant kind.
#[derive(Debug, Clone, Copy)]
pub struct Planar;

/// A planar scenario's own sections, as written (validated by loading).
#[derive(Debug, Clone)]
pub struct PlanarSections {
    pub model: ModelSpec,
    pub initial: InitialSpec,
    /// `[controller]`: the controller with id [`PRIMARY_CONTROLLER`].
    pub controller: ControllerSpec,
    /// The controllers' own model knowledge, when it differs from `model`.
    pub controller_model: Option<ModelSpec>,
    /// `[controllers.<id>]`: further controllers a schedule or a swap can activate.
    pub controllers: BTreeMap<String, ControllerSpec>,
}

impl PlanarSections {
    /// The model the controllers are built from: `[controller_model]`, or the plant's `[model]`.
    pub fn controller_knowledge(&self) -> &ModelSpec {
        self.controller_model.as_ref().unwrap_or(&self.model)
    }

    /// The spec of controller `id` ([`PRIMARY_CONTROLLER`] or a key of `[controllers]`).
    pub fn controller_spec(&self, id: &str) -> Option<&ControllerSpec> {
        if id == PRIMARY_CONTROLLER {
            Some(&self.controller)
        } else {
            self.controllers.get(id)
        }
    }
}

impl PlantKind for Planar {
    const NAME: &'static str = "planar";
    type Sections = PlanarSections;
    type ControllerSpec = ControllerSpec;
    const LAWS: &'static [LawDoc] = handsim_controller::LAWS;
    type Plant = Plant;
    type Layout = Layout;

    /// Validation builds the model, the plant at its initial state and every controller, and
    /// runs each controller once on the initial state to learn its signal names (the
    /// `controller.<name>` columns that expectations may use).
    fn load(source: String, path: &Path) -> Result<Scenario<Self>, ScenarioError> {
        let map = SourceMap::new(&source);
        let spec_err = |e: SpecError| ScenarioError::at(path, &map, e.key(), Problem::Spec(e));
        crate::check_kind::<Self>(&source).map_err(spec_err)?;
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
            timing,
            sensors: Sensors {
                object_position: file.sensors.object_position,
                object_angle: file.sensors.object_angle,
            },
            schedule,
            expectations: Vec::new(),
            controller_signals: Vec::new(),
            source: String::new(),
            sections: PlanarSections {
                model: file.model,
                initial: file.initial,
                controller: file.controller,
                controller_model: file.controller_model,
                controllers: file.controllers,
            },
        };

        let plant = build_plant_with(&scenario, &map)?;
        if plant.model().object().dof() == 0 {
            for (on, key) in [
                (scenario.sensors.object_position, "sensors.object_position"),
                (scenario.sensors.object_angle, "sensors.object_angle"),
            ] {
                if on {
                    return Err(spec_err(SpecError::SensorWithoutObject { key: key.into() }));
                }
            }
        }
        if let Some(knowledge) = &scenario.sections.controller_model {
            let model = Model::new(knowledge).map_err(|e| controller_model_error(path, &map, e))?;
            let (expected, got) = (plant.model().joint_count(), model.joint_count());
            if expected != got {
                return Err(spec_err(SpecError::ControllerJoints { expected, got }));
            }
        }
        let mut torques = vec![0.0; plant.model().joint_count()];
        let mut signals = Vec::new();
        for id in Self::controller_ids(&scenario) {
            let mut law = build_law_with(&scenario, &map, &id)?;
            let state = crate::SimPlant::state(&plant, scenario.sensors, &id);
            law.answer(&state, &mut torques, &mut signals).map_err(|e| match e {
                LawError::Controller(e) => controller_error(path, &map, &scenario, e),
                e => ScenarioError::at(path, &map, "controller.law", Problem::Toml(e.to_string())),
            })?;
            for (n, _) in &signals {
                if !scenario.controller_signals.contains(n) {
                    scenario.controller_signals.push(n.clone());
                }
            }
        }

        let layout = Self::layout(&scenario, &plant);
        check_finite_start(&layout, plant.report(), plant.model().joint_count()).map_err(spec_err)?;
        let columns = layout.columns().to_vec();
        scenario.expectations = validate_expectations(&file.expect, &timing, &columns).map_err(spec_err)?;
        scenario.source = source;
        Ok(scenario)
    }

    fn build_plant(scenario: &Scenario<Self>) -> Result<Plant, ScenarioError> {
        build_plant_with(scenario, &SourceMap::new(&scenario.source))
    }

    /// "controller" (the `[controller]` table), then `[controllers]`'s ids.
    fn controller_ids(scenario: &Scenario<Self>) -> Vec<String> {
        std::iter::once(PRIMARY_CONTROLLER.to_string())
            .chain(scenario.sections.controllers.keys().cloned())
            .collect()
    }

    fn build_law(scenario: &Scenario<Self>, id: &str) -> Result<Box<dyn Law>, ScenarioError> {
        build_law_with(scenario, &SourceMap::new(&scenario.source), id)
    }

    fn build_law_from_spec(scenario: &Scenario<Self>, spec: &ControllerSpec) -> Result<Box<dyn Law>, LawError> {
        let s = &scenario.sections;
        let controller = handsim_controller::build(spec, s.controller_knowledge(), &s.initial)?;
        Ok(Box::new(PlanarLaw(controller)))
    }

    fn layout(scenario: &Scenario<Self>, plant: &Plant) -> Layout {
        Layout::new(plant.model(), &scenario.controller_signals)
    }

    fn description(scenario: &Scenario<Self>, plant: &Plant, session: &str) -> Description {
        wire::description(
            plant.model(),
            session,
            &scenario.name,
            scenario.timing.control_period_ns,
            scenario.sensors,
        )
    }
}

/// A planar [`Controller`] as a [`Law`]: it observes the state as [`wire::observation`].
pub struct PlanarLaw(pub Box<dyn Controller>);

impl Law for PlanarLaw {
    fn space(&self) -> Space {
        Space::Planar
    }
    fn reset(&mut self) {
        self.0.reset();
    }
    fn answer(
        &mut self,
        state: &State,
        torques_nm: &mut [f64],
        signals: &mut Vec<(String, f64)>,
    ) -> Result<(), LawError> {
        self.0.step(&wire::observation(state), torques_nm)?;
        signals.clear();
        signals.extend(self.0.signals().iter().map(|(n, v)| (n.to_string(), *v)));
        Ok(())
    }
}

fn build_plant_with(scenario: &Scenario<Planar>, map: &SourceMap<'_>) -> Result<Plant, ScenarioError> {
    let s = &scenario.sections;
    let model = Model::new(&s.model).map_err(|e| {
        let key = leading_key(&e.to_string()).unwrap_or_else(|| "model".into());
        ScenarioError::at(&scenario.path, map, key, Problem::Model(e))
    })?;
    Plant::new(model, scenario.timing.solver, &s.initial).map_err(|e| {
        let key = initial_key(&e, &s.model, &s.initial);
        ScenarioError::at(&scenario.path, map, key, Problem::Initial(e))
    })
}

fn build_law_with(scenario: &Scenario<Planar>, map: &SourceMap<'_>, id: &str) -> Result<Box<dyn Law>, ScenarioError> {
    let s = &scenario.sections;
    match s.controller_spec(id) {
        Some(spec) => handsim_controller::build(spec, s.controller_knowledge(), &s.initial)
            .map(|c| Box::new(PlanarLaw(c)) as Box<dyn Law>)
            .map_err(|e| controller_error(&scenario.path, map, scenario, e)),
        None => Err(ScenarioError::at(
            &scenario.path,
            map,
            "controllers",
            Problem::Spec(SpecError::ControllerId { id: id.into() }),
        )),
    }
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

fn controller_error(
    path: &Path,
    map: &SourceMap<'_>,
    scenario: &Scenario<Planar>,
    e: ControllerError,
) -> ScenarioError {
    let key = match &e {
        ControllerError::Model(m) => {
            let inner = leading_key(&m.to_string()).unwrap_or_else(|| "model".into());
            if scenario.sections.controller_model.is_some() {
                inner.replacen("model", "controller_model", 1)
            } else {
                inner
            }
        }
        ControllerError::Gains { key, .. } => format!("controller.{key}"),
        ControllerError::MissingSensor { .. } if map.line_of_path("sensors").is_some() => "sensors".into(),
        ControllerError::ObservationLength { .. } if scenario.sections.controller_model.is_some() => {
            "controller_model".into()
        }
        _ => "controller.law".into(),
    };
    ScenarioError::at(path, map, key, Problem::Controller(e))
}
