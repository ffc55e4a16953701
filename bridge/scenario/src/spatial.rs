//! 3-D scenarios (`plant = "spatial"`): the plant of paper 002 ([`handsim_plant::spatial`])
//! and its controllers: the second plant kind, run by every command as the planar one is.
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

use std::path::Path;

use handsim_controller::paper002::{self, Paper002, Paper002Error, Paper002Gains, SpatialObservation};
use handsim_controller::LawDoc;
use handsim_plant::spatial::{InitialSpec, Model, ModelSpec, Plant};
use handsim_plant::Stabilization;
use handsim_schemas::{Description, Sensors, Space, State};
use serde::{Deserialize, Serialize};

use crate::expect::{validate_expectations, ExpectFile};
use crate::kind::check_finite_start;
use crate::locate::SourceMap;
use crate::timing::{validate_timing, TimingFile};
use crate::{
    leading_key, name_and_description, Law, LawError, PlantKind, Problem, RowLayout, Scenario, ScenarioError,
    SpecError, PRIMARY_CONTROLLER,
};

pub mod layout;
pub mod wire;

pub use layout::SpatialLayout;

// ---------------------------------------------------------------------------------------------
// The file as written.

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpatialScenarioFile {
    #[allow(dead_code)] // read by `AnyScenario` to choose this kind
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
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "law", rename_all = "snake_case", deny_unknown_fields)]
pub enum SpatialControllerSpec {
    /// τ = 0 (free motion: energy conservation, gravity).
    Zero,
    /// Paper 002's linearizing compensator with its outer loops.
    Paper002(Paper002Gains),
}

/// Every law of [`SpatialControllerSpec`], in its order (`handsim list --laws`).
pub const LAWS: &[LawDoc] = &[
    LawDoc {
        law: "zero",
        formula: "τ = 0 (free motion: energy conservation, gravity)",
        required: &[],
        optional: &[],
    },
    LawDoc {
        law: "paper002",
        formula: "paper 002 eqs. (35)–(53): τ from the linearizing compensator (49)–(52) of the inputs \
                  u_f = (f_n1_d, f_n2_d), u_ω = k_ω·(ω_Cd − ω_C), ω_Cd = −k_α·B⁻¹·(α − α_d), \
                  u_v = v̇_Nd + k_v·(v_Nd − v_N), v_Nd = a·sin(2π·f·t)",
        required: &[
            ("f_n1_d_n", "1.0"),
            ("k_omega_per_s", "1.0"),
            ("k_alpha_per_s", "1.0"),
            ("alpha_d_rad", "[[0.0, 0.0], [0.0, 0.0]]"),
        ],
        optional: &[],
    },
];

// ---------------------------------------------------------------------------------------------
// The kind.

/// The 3-D plant kind.
#[derive(Debug, Clone, Copy)]
pub struct Spatial;

impl Spatial {
    /// What a 3-D plant shows its controller: the object's full motion (paper 002's law needs
    /// it).
    pub const SENSORS: Sensors = Sensors {
        object_position: true,
        object_angle: true,
    };
}

/// A 3-D scenario's own sections, as written (validated by loading).
#[derive(Debug, Clone)]
pub struct SpatialSections {
    pub model: ModelSpec,
    pub initial: InitialSpec,
    /// The one controller, id [`PRIMARY_CONTROLLER`].
    pub controller: SpatialControllerSpec,
}

impl PlantKind for Spatial {
    const NAME: &'static str = "spatial";
    type Sections = SpatialSections;
    type ControllerSpec = SpatialControllerSpec;
    const LAWS: &'static [LawDoc] = LAWS;
    type Plant = Plant;
    type Layout = SpatialLayout;

    /// Validation builds the model, the plant at its initial state and the controller, and
    /// steps the controller once on the initial state (to learn its signals).
    fn load(source: String, path: &Path) -> Result<Scenario<Self>, ScenarioError> {
        let map = SourceMap::new(&source);
        let spec_err = |e: SpecError| ScenarioError::at(path, &map, e.key(), Problem::Spec(e));
        crate::check_kind::<Self>(&source).map_err(spec_err)?;
        let file: SpatialScenarioFile = toml::from_str(&source).map_err(|e| ScenarioError::from_toml(path, &map, e))?;
        let (name, description) = name_and_description(path, file.name, &file.description).map_err(spec_err)?;
        let timing = validate_timing(&file.timing).map_err(spec_err)?;
        if timing.solver.stabilization != Stabilization::Projection {
            return Err(spec_err(SpecError::NotApplicable {
                key: "timing.stabilization".into(),
                applies: "planar plants",
                chosen: "a 3-D plant (always projected onto its constraints)",
            }));
        }
        let mut scenario = Scenario {
            name,
            path: path.to_path_buf(),
            description,
            notes: file.notes,
            timing,
            sensors: Self::SENSORS,
            schedule: Vec::new(),
            expectations: Vec::new(),
            controller_signals: Vec::new(),
            source: String::new(),
            sections: SpatialSections {
                model: file.model,
                initial: file.initial,
                controller: file.controller,
            },
        };
        let plant = build_plant_with(&scenario, &map)?;
        let mut law = build_law_with(&scenario, &map)?;
        let mut torques = vec![0.0; plant.model().joint_count()];
        let state = crate::SimPlant::state(&plant, scenario.sensors, PRIMARY_CONTROLLER);
        let mut signals = Vec::new();
        law.answer(&state, &mut torques, &mut signals).map_err(|e| match e {
            LawError::Paper002(e) => ScenarioError::at(path, &map, "controller", Problem::Paper002(e)),
            e => ScenarioError::at(path, &map, "controller", Problem::Toml(e.to_string())),
        })?;
        scenario.controller_signals = signals.into_iter().map(|(n, _)| n).collect();
        let layout = Self::layout(&scenario, &plant);
        check_finite_start(&layout, plant.report(), plant.model().joint_count()).map_err(spec_err)?;
        scenario.expectations = validate_expectations(&file.expect, &timing, layout.columns()).map_err(spec_err)?;
        scenario.source = source;
        Ok(scenario)
    }

    fn build_plant(scenario: &Scenario<Self>) -> Result<Plant, ScenarioError> {
        build_plant_with(scenario, &SourceMap::new(&scenario.source))
    }

    /// One controller: [`PRIMARY_CONTROLLER`].
    fn controller_ids(_: &Scenario<Self>) -> Vec<String> {
        vec![PRIMARY_CONTROLLER.to_string()]
    }

    fn build_law(scenario: &Scenario<Self>, id: &str) -> Result<Box<dyn Law>, ScenarioError> {
        let map = SourceMap::new(&scenario.source);
        if id != PRIMARY_CONTROLLER {
            return Err(ScenarioError::at(
                &scenario.path,
                &map,
                "controller",
                Problem::Spec(SpecError::ControllerId { id: id.into() }),
            ));
        }
        build_law_with(scenario, &map).map(|law| Box::new(law) as Box<dyn Law>)
    }

    fn build_law_from_spec(scenario: &Scenario<Self>, spec: &SpatialControllerSpec) -> Result<Box<dyn Law>, LawError> {
        Ok(Box::new(SpatialController::new(&scenario.sections.model, spec)?))
    }

    fn layout(scenario: &Scenario<Self>, plant: &Plant) -> SpatialLayout {
        SpatialLayout::new(plant.model(), &scenario.controller_signals)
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

fn build_plant_with(scenario: &Scenario<Spatial>, map: &SourceMap<'_>) -> Result<Plant, ScenarioError> {
    let s = &scenario.sections;
    let model = Model::new(&s.model).map_err(|e| {
        let key = leading_key(&e.to_string()).unwrap_or_else(|| "model".into());
        ScenarioError::at(&scenario.path, map, key, Problem::SpatialModel(e))
    })?;
    Plant::new(model, scenario.timing.solver.integrator, &s.initial).map_err(|e| {
        let key = leading_key(&e.to_string()).unwrap_or_else(|| "initial".into());
        ScenarioError::at(&scenario.path, map, key, Problem::SpatialInitial(e))
    })
}

fn build_law_with(scenario: &Scenario<Spatial>, map: &SourceMap<'_>) -> Result<SpatialController, ScenarioError> {
    let s = &scenario.sections;
    SpatialController::new(&s.model, &s.controller).map_err(|e| {
        let key = match &e {
            LawError::Paper002(Paper002Error::Gains(handsim_controller::ControllerError::Gains { key, .. })) => {
                format!("controller.{key}")
            }
            LawError::Model(_) => "model".into(),
            _ => "controller.law".into(),
        };
        let problem = match e {
            LawError::Paper002(e) => Problem::Paper002(e),
            e => Problem::Toml(e.to_string()),
        };
        ScenarioError::at(&scenario.path, map, key, problem)
    })
}

// ---------------------------------------------------------------------------------------------
// Controllers.

/// A built 3-D controller.
pub enum SpatialController {
    Zero,
    Paper002(Box<Paper002>),
}

impl SpatialController {
    /// The law of `spec`; paper 002's knows the plant's model exactly.
    pub fn new(model: &ModelSpec, spec: &SpatialControllerSpec) -> Result<Self, LawError> {
        match spec {
            SpatialControllerSpec::Zero => Ok(Self::Zero),
            SpatialControllerSpec::Paper002(gains) => {
                let model = Model::new(model).map_err(|e| LawError::Model(e.to_string()))?;
                Ok(Self::Paper002(Box::new(Paper002::new(model, gains.clone())?)))
            }
        }
    }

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
        out.push((format!("v_n_{}_m_or_rad_per_s", i + 1), *v));
        out.push((format!("v_n_d_{}_m_or_rad_per_s", i + 1), *vd));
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

impl Law for SpatialController {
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
    ) -> Result<(), LawError> {
        let observation = wire::observation(state)?;
        *signals = self.step(&observation, torques_nm)?;
        Ok(())
    }
}
