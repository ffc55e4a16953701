//! Models of the papers, built in code for the physics tests.
#![allow(dead_code)]

use handsim_plant::spec::{
    CollisionSpec, ContactModelSpec, ContactSpec, FingerSpec, FrictionSpec, LinkSpec, ObjectSpec, RollingForm,
};
use handsim_plant::{InitialSpec, ModelSpec};

/// Paper 000 Table 1: one 4-link finger.
pub fn table1_links() -> Vec<LinkSpec> {
    let l = [0.1, 0.08, 0.06, 0.03];
    let lc = [0.045, 0.035, 0.025, 0.01];
    let m = [0.5, 0.3, 0.15, 0.1];
    let i = [6.5e-4, 2.5e-4, 5e-5, 2e-6];
    (0..4)
        .map(|j| LinkSpec {
            length_m: l[j],
            com_m: lc[j],
            mass_kg: m[j],
            inertia_kgm2: i[j],
            viscous_nms_per_rad: 0.0,
            coulomb_nm: 0.0,
            coulomb_gain_s_per_rad: 100.0,
            radius_m: None,
        })
        .collect()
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

/// Base of the right finger that makes both soft contacts equally deep at paper 000's §4.2
/// initial state (the paper does not print it).
pub const PAPER000_RIGHT_BASE_X_M: f64 = 0.152_3;

/// Paper 000 §4.1–4.2: two Table 1 fingers, disc M = 0.1 kg, I = 2e-3, R = 0.05, soft tips
/// k = 10000, r = 0.02.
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

/// One Table 1 finger of paper 000 hanging from the origin (base angle −π/2), released from a
/// bent posture: a 4-link pendulum, no object.
pub fn single_finger(gravity: f64, viscous: f64) -> (ModelSpec, InitialSpec) {
    let mut links = table1_links();
    for l in &mut links {
        l.viscous_nms_per_rad = viscous;
    }
    let model = ModelSpec {
        collisions: CollisionSpec::none(),
        gravity_m_per_s2: gravity,
        fingers: vec![FingerSpec {
            base_angle_rad: -std::f64::consts::FRAC_PI_2,
            ..finger("finger", [0.0, 0.0], false, 0.02, links)
        }],
        object: ObjectSpec::None,
        contacts: vec![],
    };
    let initial = InitialSpec {
        q_rad: Some(vec![vec![0.9, 0.4, 0.3, 0.2]]),
        ..Default::default()
    };
    (model, initial)
}

/// Uniform rods: paper 001's tables give I = m·L²/12, i.e. the COM at mid-link.
fn rods(lengths: &[f64], masses: &[f64]) -> Vec<LinkSpec> {
    lengths
        .iter()
        .zip(masses)
        .map(|(&l, &m)| LinkSpec {
            length_m: l,
            com_m: l / 2.0,
            mass_kg: m,
            inertia_kgm2: m * l * l / 12.0,
            viscous_nms_per_rad: 0.0,
            coulomb_nm: 0.0,
            coulomb_gain_s_per_rad: 100.0,
            radius_m: None,
        })
        .collect()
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

/// Paper 001 §2, Tables 1–2: a 3-DoF finger on a pivoted object with a flat face.
pub fn paper001_pivoted() -> (ModelSpec, InitialSpec) {
    let model = ModelSpec {
        collisions: CollisionSpec::none(),
        gravity_m_per_s2: 0.0,
        fingers: vec![finger(
            "finger",
            [0.0, 0.0],
            true,
            0.010,
            rods(&[0.04; 3], &[0.045, 0.030, 0.015]),
        )],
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
        object_angle_deg: Some(0.0),
        inconsistent: handsim_plant::spec::InconsistentInitial::Project,
        ..Default::default()
    };
    (model, initial)
}

/// Paper 001 §5, Tables 5–6: two 2-DoF fingers pinching a slab of width 0.03 m.
pub fn paper001_pinching() -> (ModelSpec, InitialSpec) {
    let model = ModelSpec {
        collisions: CollisionSpec::none(),
        gravity_m_per_s2: 0.0,
        fingers: vec![
            finger("left", [0.0, 0.0], true, 0.010, rods(&[0.04; 2], &[0.04; 2])),
            finger("right", [0.07, 0.0], false, 0.010, rods(&[0.04; 2], &[0.04; 2])),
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
        object_angle_deg: Some(0.0),
        inconsistent: handsim_plant::spec::InconsistentInitial::Project,
        ..Default::default()
    };
    (model, initial)
}

pub fn rk4(substeps: u32) -> handsim_plant::SolverSpec {
    handsim_plant::SolverSpec {
        integrator: handsim_plant::IntegratorSpec::Rk4 { substeps },
        stabilization: handsim_plant::Stabilization::Projection,
    }
}

pub fn adaptive(tol: f64) -> handsim_plant::SolverSpec {
    handsim_plant::SolverSpec {
        integrator: handsim_plant::IntegratorSpec::Adaptive {
            relative_tolerance: tol,
            absolute_tolerance: tol * 1e-2,
        },
        stabilization: handsim_plant::Stabilization::Projection,
    }
}

pub fn plant(spec: &(ModelSpec, InitialSpec), solver: handsim_plant::SolverSpec) -> handsim_plant::Plant {
    let model = handsim_plant::Model::new(&spec.0).expect("valid model");
    handsim_plant::Plant::new(model, solver, &spec.1).expect("consistent initial state")
}

/// xorshift64*: deterministic poses without a dependency.
pub struct Rng(pub u64);

impl Rng {
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let bits = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11;
        lo + (hi - lo) * (bits as f64 / (1u64 << 53) as f64)
    }
}

/// A uniform, undamped link of `length_m` (50 g, COM at its middle).
pub fn link(length_m: f64) -> LinkSpec {
    LinkSpec {
        length_m,
        com_m: length_m / 2.0,
        mass_kg: 0.05,
        inertia_kgm2: 0.05 * length_m * length_m / 12.0,
        viscous_nms_per_rad: 0.0,
        coulomb_nm: 0.0,
        coulomb_gain_s_per_rad: 100.0,
        radius_m: None,
    }
}
