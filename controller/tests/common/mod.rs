//! Paper models built in code, and a closed loop plant ⇄ controller for the tests.
#![allow(dead_code)]

use handsim_controller::{build, Controller, ControllerSpec, Observation};
use handsim_plant::spec::{
    CollisionSpec, ContactModelSpec, ContactSpec, FingerSpec, FrictionSpec, InconsistentInitial, LinkSpec, ObjectSpec,
    RollingForm,
};
use handsim_plant::{InitialSpec, Model, ModelSpec, Plant, SolverSpec, StepReport};

pub fn link(length_m: f64, com_m: f64, mass_kg: f64, inertia_kgm2: f64) -> LinkSpec {
    LinkSpec {
        length_m,
        com_m,
        mass_kg,
        inertia_kgm2,
        viscous_nms_per_rad: 0.0,
        coulomb_nm: 0.0,
        coulomb_gain_s_per_rad: 100.0,
        radius_m: None,
    }
}

pub fn finger(name: &str, base: [f64; 2], mirrored: bool, tip_radius_m: f64, links: Vec<LinkSpec>) -> FingerSpec {
    FingerSpec {
        name: name.into(),
        base_m: base,
        base_angle_rad: 0.0,
        mirrored,
        tip_radius_m,
        links,
    }
}

/// Paper 000 Table 1.
pub fn table1_links() -> Vec<LinkSpec> {
    let l = [0.1, 0.08, 0.06, 0.03];
    let lc = [0.045, 0.035, 0.025, 0.01];
    let m = [0.5, 0.3, 0.15, 0.1];
    let i = [6.5e-4, 2.5e-4, 5e-5, 2e-6];
    (0..4).map(|j| link(l[j], lc[j], m[j], i[j])).collect()
}

/// Base x of the right finger that makes both soft contacts equally deep at §4.2's initial state
/// (the paper does not print it; same choice as the plant's tests).
pub const PAPER000_RIGHT_BASE_X_M: f64 = 0.152_3;

/// Paper 000 §4.1–4.2: two Table 1 fingers, disc M = 0.1 kg, I = 2e-3, R = 0.05, k = 10000, r = 0.02.
pub fn paper000(gravity: f64, rolling: RollingForm) -> (ModelSpec, InitialSpec) {
    let model = ModelSpec {
        collisions: CollisionSpec::none(),
        gravity_m_per_s2: gravity,
        fingers: vec![
            finger("left", [0.0, 0.0], true, 0.02, table1_links()),
            finger("right", [PAPER000_RIGHT_BASE_X_M, 0.0], false, 0.02, table1_links()),
        ],
        object: ObjectSpec::Disc {
            mass_kg: 0.1,
            inertia_kgm2: 2e-3,
            radius_m: 0.05,
        },
        contacts: ["left", "right"]
            .iter()
            .map(|f| ContactSpec {
                finger: f.to_string(),
                surface: None,
                model: ContactModelSpec::Soft,
                stiffness_n_per_m2: Some(10000.0),
                rolling,
                friction: FrictionSpec::Ideal,
                friction_coefficient: 1.0,
                kinetic_friction_coefficient: None,
            })
            .collect(),
    };
    let initial = InitialSpec {
        q_rad: Some(vec![vec![0.75, 1.0, 0.65, 0.2], vec![0.85, 0.8, 0.8, 0.2]]),
        object_position_m: Some([0.075, 0.21]),
        object_angle_rad: Some(0.0),
        ..Default::default()
    };
    (model, initial)
}

fn rigid(finger: &str, surface: Option<&str>) -> ContactSpec {
    ContactSpec {
        finger: finger.into(),
        surface: surface.map(str::to_string),
        model: ContactModelSpec::Rigid,
        stiffness_n_per_m2: None,
        rolling: RollingForm::Exact,
        friction: FrictionSpec::Ideal,
        friction_coefficient: 1.0,
        kinetic_friction_coefficient: None,
    }
}

/// Paper 001 Tables 1–2: a 3-DoF finger mirrored at the origin, object pivoted at (0.032, 0.080).
/// Link centres of mass are not printed: mid-link.
pub fn paper001_pivot() -> (ModelSpec, InitialSpec) {
    let links = vec![
        link(0.04, 0.02, 0.045, 6e-6),
        link(0.04, 0.02, 0.03, 4e-6),
        link(0.04, 0.02, 0.015, 2e-6),
    ];
    let model = ModelSpec {
        collisions: CollisionSpec::none(),
        gravity_m_per_s2: 0.0,
        fingers: vec![finger("finger", [0.0, 0.0], true, 0.010, links)],
        object: ObjectSpec::Pivoted {
            pivot_m: [0.032, 0.080],
            inertia_kgm2: 1.42e-5,
            face_distance_m: 0.015,
            face_normal_angle_rad: std::f64::consts::PI,
        },
        contacts: vec![rigid("finger", None)],
    };
    let initial = InitialSpec {
        q_deg: Some(vec![vec![45.0, 41.7508, 73.0979]]),
        object_angle_rad: Some(0.0),
        inconsistent: InconsistentInitial::Project,
        ..Default::default()
    };
    (model, initial)
}

/// Paper 001 Tables 5–6: two 2-DoF fingers, left mirrored at (0, 0), right at (0.07, 0), slab
/// 0.030 m wide (l_1 = l_2 = 0.015) at (0.035, 0.060).
pub fn paper001_pinch() -> (ModelSpec, InitialSpec) {
    let links = || vec![link(0.04, 0.02, 0.04, 5.3333e-6), link(0.04, 0.02, 0.04, 5.3333e-6)];
    let model = ModelSpec {
        collisions: CollisionSpec::none(),
        gravity_m_per_s2: 0.0,
        fingers: vec![
            finger("left", [0.0, 0.0], true, 0.010, links()),
            finger("right", [0.07, 0.0], false, 0.010, links()),
        ],
        object: ObjectSpec::Slab {
            mass_kg: 0.02,
            inertia_kgm2: 7.5e-6,
            left_face_distance_m: 0.015,
            right_face_distance_m: 0.015,
        },
        contacts: vec![rigid("left", Some("left")), rigid("right", Some("right"))],
    };
    let initial = InitialSpec {
        q_deg: Some(vec![vec![55.4469, 89.3554], vec![58.0387, 83.1619]]),
        object_position_m: Some([0.035, 0.060]),
        object_angle_rad: Some(0.0),
        inconsistent: InconsistentInitial::Project,
        ..Default::default()
    };
    (model, initial)
}

/// Every sensor of the report.
pub fn observe(report: &StepReport) -> Observation {
    Observation {
        step: report.step,
        time_ns: report.time_ns,
        q_rad: report.q_rad.clone(),
        qdot_rad_per_s: report.qdot_rad_per_s.clone(),
        object_position_m: report.object.map(|o| o.position_m),
        object_angle_rad: report.object.map(|o| o.angle_rad),
        object_angular_velocity_rad_per_s: report.object.map(|o| o.angular_velocity_rad_per_s),
    }
}

pub struct Sample {
    pub report: StepReport,
    pub signals: Vec<(&'static str, f64)>,
}

impl Sample {
    pub fn signal(&self, name: &str) -> f64 {
        self.signals
            .iter()
            .find(|(n, _)| *n == name)
            .unwrap_or_else(|| panic!("no signal {name}"))
            .1
    }
}

/// Closed loop (RK4, one substep per period, projection) for `duration_s` at control period
/// `dt_s`, every sensor fitted; `every` decimates the returned samples (the last is always kept).
pub fn run(
    model: &ModelSpec,
    initial: &InitialSpec,
    spec: &ControllerSpec,
    dt_s: f64,
    duration_s: f64,
    every: usize,
) -> Result<Vec<Sample>, String> {
    run_with_knowledge(model, model, initial, spec, dt_s, duration_s, every)
}

/// [`run`] with a controller whose model knowledge differs from the plant's model.
pub fn run_with_knowledge(
    model: &ModelSpec,
    knowledge: &ModelSpec,
    initial: &InitialSpec,
    spec: &ControllerSpec,
    dt_s: f64,
    duration_s: f64,
    every: usize,
) -> Result<Vec<Sample>, String> {
    let mut plant =
        Plant::new(Model::new(model).unwrap(), SolverSpec::default(), initial).map_err(|e| e.to_string())?;
    let mut controller: Box<dyn Controller> = build(spec, knowledge, initial).map_err(|e| e.to_string())?;
    let dt_ns = (dt_s * 1e9).round() as u64;
    let steps = (duration_s / dt_s).round() as usize;
    let mut tau = vec![0.0; plant.model().joint_count()];
    let mut out = Vec::new();
    for k in 0..=steps {
        let obs = observe(plant.report());
        controller.step(&obs, &mut tau).map_err(|e| e.to_string())?;
        if k % every == 0 || k == steps {
            out.push(Sample {
                report: plant.report().clone(),
                signals: controller.signals(),
            });
        }
        if k == steps {
            break;
        }
        plant
            .step(dt_ns, &tau)
            .map_err(|e| format!("t = {:.4} s: {e}", k as f64 * dt_s))?;
    }
    Ok(out)
}
