//! Models of the papers, built in code for the physics tests.
#![allow(dead_code)]

use handsim_plant::spec::{ContactModelSpec, ContactSpec, FingerSpec, LinkSpec, ObjectSpec, RollingForm};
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
                friction_coefficient: 1.0,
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
