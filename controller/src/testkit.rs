//! Test support, independent of the laws: the papers' models as specs, tip positions written out
//! as explicit cos/sin sums, central finite differences, observations.

use handsim_plant::spec::{
    CollisionSpec, ContactModelSpec, ContactSpec, FingerSpec, FrictionSpec, LinkSpec, ObjectSpec, RollingForm,
};
use handsim_plant::ModelSpec;

use crate::{Controller, ControllerError, Observation};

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

/// Paper 000 Table 1 link lengths, COM distances and masses.
pub const T1_L: [f64; 4] = [0.1, 0.08, 0.06, 0.03];
pub const T1_LC: [f64; 4] = [0.045, 0.035, 0.025, 0.01];
pub const T1_M: [f64; 4] = [0.5, 0.3, 0.15, 0.1];
pub const RIGHT_BASE_X: f64 = 0.1523;

/// Paper 000 §4.1: two Table 1 fingers, disc M = 0.1 kg, R = 0.05 m, k = 10000, r = 0.02 m.
pub fn paper000_model(gravity: f64) -> ModelSpec {
    let links = || {
        let i = [6.5e-4, 2.5e-4, 5e-5, 2e-6];
        (0..4).map(|j| link(T1_L[j], T1_LC[j], T1_M[j], i[j])).collect()
    };
    ModelSpec {
        collisions: CollisionSpec::none(),
        gravity_m_per_s2: gravity,
        fingers: vec![
            finger("left", [0.0, 0.0], true, 0.02, links()),
            finger("right", [RIGHT_BASE_X, 0.0], false, 0.02, links()),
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
                rolling: RollingForm::Paper,
                friction: FrictionSpec::Ideal,
                friction_coefficient: 1.0,
                kinetic_friction_coefficient: None,
            })
            .collect(),
    }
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

/// Paper 001 Table 1: a 3-link finger (0.04 m links) mirrored at the origin, r = 0.01 m, object
/// pivoted at (0.032, 0.080) with its face at l = 0.015 m.
pub fn paper001_pivot_model() -> ModelSpec {
    let links = vec![
        link(0.04, 0.02, 0.045, 6e-6),
        link(0.04, 0.02, 0.03, 4e-6),
        link(0.04, 0.02, 0.015, 2e-6),
    ];
    ModelSpec {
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
    }
}

/// Paper 001 Table 5: two 2-link fingers (0.04 m links), left mirrored at (0, 0), right at
/// (0.07, 0), r = 0.01 m, slab with l_1 = l_2 = 0.015 m.
pub fn paper001_pinch_model() -> ModelSpec {
    let links = || vec![link(0.04, 0.02, 0.04, 5.3333e-6), link(0.04, 0.02, 0.04, 5.3333e-6)];
    ModelSpec {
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
    }
}

/// Point at distance `along[j]` on link `j` of a planar chain, written out: a mirrored finger
/// (paper 001 eq. A-1) has `x = b_x − Σ L_k·cos(q_1 + … + q_k) − a·cos(…)`,
/// `y = b_y + Σ L_k·sin(…) + a·sin(…)`; an ordinary one `+` in x.
pub fn chain_point(lengths: &[f64], base: [f64; 2], mirrored: bool, q: &[f64], link: usize, along: f64) -> [f64; 2] {
    let sx = if mirrored { -1.0 } else { 1.0 };
    let (mut x, mut y, mut a) = (base[0], base[1], 0.0);
    for j in 0..link {
        a += q[j];
        x += sx * lengths[j] * a.cos();
        y += lengths[j] * a.sin();
    }
    a += q[link];
    [x + sx * along * a.cos(), y + along * a.sin()]
}

/// Tip centre (distal end of the last link).
pub fn tip(lengths: &[f64], base: [f64; 2], mirrored: bool, q: &[f64]) -> [f64; 2] {
    let n = lengths.len();
    chain_point(lengths, base, mirrored, q, n - 1, lengths[n - 1])
}

/// Central finite-difference Jacobian of `f: Rⁿ → R²`: column `m` = `∂f/∂q_m`.
pub fn jacobian(f: impl Fn(&[f64]) -> [f64; 2], q: &[f64]) -> Vec<[f64; 2]> {
    let h = 1e-6;
    (0..q.len())
        .map(|m| {
            let mut a = q.to_vec();
            let mut b = q.to_vec();
            a[m] += h;
            b[m] -= h;
            let (fa, fb) = (f(&a), f(&b));
            [(fa[0] - fb[0]) / (2.0 * h), (fa[1] - fb[1]) / (2.0 * h)]
        })
        .collect()
}

/// Central finite-difference gradient of `f: Rⁿ → R`.
pub fn gradient(f: impl Fn(&[f64]) -> f64, q: &[f64]) -> Vec<f64> {
    let h = 1e-6;
    (0..q.len())
        .map(|m| {
            let mut a = q.to_vec();
            let mut b = q.to_vec();
            a[m] += h;
            b[m] -= h;
            (f(&a) - f(&b)) / (2.0 * h)
        })
        .collect()
}

/// `Jᵀ·v` for a Jacobian stored as columns.
pub fn jt(j: &[[f64; 2]], v: [f64; 2]) -> Vec<f64> {
    j.iter().map(|c| c[0] * v[0] + c[1] * v[1]).collect()
}

pub fn observation(q: &[f64], qdot: &[f64]) -> Observation {
    Observation {
        q_rad: q.to_vec(),
        qdot_rad_per_s: qdot.to_vec(),
        ..Default::default()
    }
}

/// One step ⇒ torques.
pub fn torques(c: &mut dyn Controller, obs: &Observation) -> Result<Vec<f64>, ControllerError> {
    let mut tau = vec![0.0; obs.q_rad.len()];
    c.step(obs, &mut tau)?;
    Ok(tau)
}

pub fn signal(c: &dyn Controller, name: &str) -> f64 {
    c.signals()
        .into_iter()
        .find(|(n, _)| *n == name)
        .unwrap_or_else(|| panic!("no signal {name}"))
        .1
}

pub fn has_signal(c: &dyn Controller, name: &str) -> bool {
    c.signals().iter().any(|(n, _)| *n == name)
}

pub fn assert_close(got: &[f64], expected: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), expected.len(), "{what}: lengths");
    for (k, (g, e)) in got.iter().zip(expected).enumerate() {
        assert!(
            (g - e).abs() <= tol * (1.0 + e.abs()),
            "{what}[{k}]: got {g}, expected {e} (all: {got:?} vs {expected:?})"
        );
    }
}
