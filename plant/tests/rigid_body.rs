//! Rigid-body terms of a finger checked from first principles: the mass matrix against the
//! Hessian of a kinetic energy computed independently (explicit cos/sin sums and finite
//! differences), the Coriolis term against the Lagrangian, gravity against the potential,
//! and the whole against an independent rigid-body library (Pinocchio's CRBA/RNEA figures
//! in DESIGN-NOTES §1).

mod common;

use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::model::Finger;
use handsim_plant::Model;
use nalgebra::{DMatrix, DVector, Vector2};

const G: f64 = 9.81;
const Q: [f64; 4] = [0.75, 1.0, 0.65, 0.2];
const QDOT: [f64; 4] = [0.3, -0.7, 1.1, 0.5];

fn left_finger() -> Finger {
    let (spec, _) = common::paper000(G, Default::default());
    Model::new(&spec).unwrap().fingers()[0].clone()
}

/// COM positions and link angles written out independently of the plant's recursion:
/// link j of a mirrored finger at the origin points along (−cos Σ_{k≤j} q_k, sin Σ_{k≤j} q_k).
fn coms(f: &Finger, q: &[f64]) -> Vec<(Vector2<f64>, f64)> {
    let mut out = Vec::new();
    for j in 0..q.len() {
        let mut p = Vector2::zeros();
        let mut sum = 0.0;
        for (qk, link) in q.iter().zip(&f.links).take(j) {
            sum += qk;
            p += link.length_m * Vector2::new(-sum.cos(), sum.sin());
        }
        sum += q[j];
        p += f.links[j].com_m * Vector2::new(-sum.cos(), sum.sin());
        out.push((p, -sum)); // absolute angle π − Σq; the constant π drops out of rates
    }
    out
}

/// T(q, q̇) with COM velocities from central differences of `coms` along q̇.
fn kinetic(f: &Finger, q: &[f64], qdot: &[f64]) -> f64 {
    let eps = 1e-6;
    let plus: Vec<f64> = q.iter().zip(qdot).map(|(a, b)| a + eps * b).collect();
    let minus: Vec<f64> = q.iter().zip(qdot).map(|(a, b)| a - eps * b).collect();
    let (cp, cm) = (coms(f, &plus), coms(f, &minus));
    (0..q.len())
        .map(|j| {
            let v = (cp[j].0 - cm[j].0) / (2.0 * eps);
            let w = (cp[j].1 - cm[j].1) / (2.0 * eps);
            0.5 * f.links[j].mass_kg * v.norm_squared() + 0.5 * f.links[j].inertia_kgm2 * w * w
        })
        .sum()
}

fn potential(f: &Finger, q: &[f64]) -> f64 {
    coms(f, q)
        .iter()
        .zip(&f.links)
        .map(|((c, _), l)| l.mass_kg * G * c.y)
        .sum()
}

fn plant_mass(f: &Finger, q: &[f64]) -> DMatrix<f64> {
    let k = FingerKinematics::at(f, q, &[0.0; 4]);
    let mut h = DMatrix::zeros(4, 4);
    k.add_mass_matrix(f, &mut h, 0);
    h
}

#[test]
fn mass_matrix_is_spd_and_the_hessian_of_kinetic_energy() {
    let f = left_finger();
    let h = plant_mass(&f, &Q);
    assert!((&h - h.transpose()).amax() == 0.0, "H must be symmetric");
    let eig = h.clone().symmetric_eigenvalues();
    assert!(eig.min() > 0.0, "H must be positive definite: {eig}");
    // T is quadratic in q̇: H_ab = T(e_a + e_b) − T(e_a) − T(e_b), H_aa = 2·T(e_a).
    let e = |a: usize| {
        let mut v = [0.0; 4];
        v[a] = 1.0;
        v
    };
    for a in 0..4 {
        for b in 0..4 {
            let mut ab = e(a);
            ab[b] += 1.0;
            let fd = if a == b {
                2.0 * kinetic(&f, &Q, &e(a))
            } else {
                kinetic(&f, &Q, &ab) - kinetic(&f, &Q, &e(a)) - kinetic(&f, &Q, &e(b))
            };
            assert!(
                (h[(a, b)] - fd).abs() < 1e-9 * h[(0, 0)],
                "H[{a},{b}] = {} vs {fd}",
                h[(a, b)]
            );
        }
    }
}

#[test]
fn mass_matrix_and_gravity_match_pinocchio() {
    // DESIGN-NOTES §1: Pinocchio's CRBA/RNEA for this finger and q.
    let f = left_finger();
    let h = plant_mass(&f, &Q);
    assert!((h[(0, 0)] - 1.44473e-2).abs() < 1e-6, "H00 {}", h[(0, 0)]);
    assert!((h[(3, 3)] - 1.2e-5).abs() < 1e-12, "H33 {}", h[(3, 3)]);
    let k = FingerKinematics::at(&f, &Q, &[0.0; 4]);
    let mut g = DVector::zeros(4);
    k.gravity(&f, G, &mut g, 0);
    for (got, want) in g.iter().zip([0.42402, -0.13227, -0.07894, -0.00841]) {
        assert!((got - want).abs() < 1e-5, "g {got} vs {want}");
    }
    // and the tip centre of DESIGN-NOTES §1
    assert!((k.tip_center_in_world - Vector2::new(0.011041, 0.202876)).norm() < 1e-6);
}

#[test]
fn gravity_is_the_gradient_of_the_potential() {
    let f = left_finger();
    let k = FingerKinematics::at(&f, &Q, &[0.0; 4]);
    let mut g = DVector::zeros(4);
    k.gravity(&f, G, &mut g, 0);
    for a in 0..4 {
        let eps = 1e-6;
        let (mut p, mut m) = (Q, Q);
        p[a] += eps;
        m[a] -= eps;
        let fd = (potential(&f, &p) - potential(&f, &m)) / (2.0 * eps);
        assert!((g[a] - fd).abs() < 1e-8, "g[{a}] {} vs {fd}", g[a]);
    }
    assert!((k.gravity_energy_j(&f, G) - potential(&f, &Q)).abs() < 1e-14);
}

/// Lagrange: C(q,q̇)·q̇ = Ḣ·q̇ − ∂T/∂q, with Ḣ and ∂T/∂q by central differences.
#[test]
fn coriolis_term_follows_from_the_lagrangian() {
    let f = left_finger();
    let k = FingerKinematics::at(&f, &Q, &QDOT);
    let mut c = DVector::zeros(4);
    k.coriolis(&f, &mut c, 0);
    let eps = 1e-6;
    let shift = |s: f64| -> [f64; 4] { std::array::from_fn(|i| Q[i] + s * QDOT[i]) };
    let h_dot = (plant_mass(&f, &shift(eps)) - plant_mass(&f, &shift(-eps))) / (2.0 * eps);
    let qdot = DVector::from_row_slice(&QDOT);
    let hdot_qdot = h_dot * &qdot;
    let h = plant_mass(&f, &Q);
    for a in 0..4 {
        let (mut p, mut m) = (Q, Q);
        p[a] += eps;
        m[a] -= eps;
        let t = |q: &[f64; 4]| 0.5 * qdot.dot(&(plant_mass(&f, q) * &qdot));
        let dt_dq = (t(&p) - t(&m)) / (2.0 * eps);
        let want = hdot_qdot[a] - dt_dq;
        assert!((c[a] - want).abs() < 1e-8 * h[(0, 0)], "C·q̇[{a}] = {} vs {want}", c[a]);
    }
    // Ḣ − 2C is skew ⇔ q̇ᵀ(Ḣ − 2C)q̇ = 0 (power identity).
    let power = qdot.dot(&hdot_qdot) - 2.0 * qdot.dot(&c);
    assert!(power.abs() < 1e-8, "q̇ᵀ(Ḣ − 2C)q̇ = {power}");
}

#[test]
fn tip_jacobian_and_bias_acceleration_match_finite_differences() {
    let f = left_finger();
    let k = FingerKinematics::at(&f, &Q, &QDOT);
    let tip = |q: &[f64; 4]| FingerKinematics::at(&f, q, &[0.0; 4]).tip_center_in_world;
    let eps = 1e-6;
    for m in 0..4 {
        let (mut p, mut n) = (Q, Q);
        p[m] += eps;
        n[m] -= eps;
        let fd = (tip(&p) - tip(&n)) / (2.0 * eps);
        assert!((k.tip_jacobian_column(m) - fd).norm() < 1e-9);
    }
    // Ö at q̈ = 0: second difference of O along q̇.
    let shift = |s: f64| -> [f64; 4] { std::array::from_fn(|i| Q[i] + s * QDOT[i]) };
    let e = 1e-4;
    let fd = (tip(&shift(e)) - 2.0 * tip(&Q) + tip(&shift(-e))) / (e * e);
    assert!((k.tip_bias_accel - fd).norm() < 1e-6, "{} vs {fd}", k.tip_bias_accel);
    let fd_v = (tip(&shift(eps)) - tip(&shift(-eps))) / (2.0 * eps);
    assert!((k.tip_velocity - fd_v).norm() < 1e-9);
}
