//! The 3-D finger's rigid-body terms against first principles: the mass matrix is the Hessian
//! of a kinetic energy computed from finite-differenced link poses (composed independently of
//! the plant), Coriolis comes from the Lagrangian, gravity is the gradient of the potential;
//! and a chain with parallel z axes restricted to the plane reproduces the planar plant.

mod spatial_support;

use handsim_plant::spatial::chain::ChainKinematics;
use handsim_plant::spatial::model::Finger;
use handsim_plant::spatial::spec::FingerSpec;
use nalgebra::{DMatrix, DVector, SymmetricEigen, Vector3};
use spatial_support::*;

const GRAVITY: [f64; 3] = [0.3, -1.1, -9.81];

fn build(spec: &FingerSpec) -> Finger {
    Finger::from_spec(spec, "finger", 0).expect("valid finger")
}

/// Kinetic energy `Σ ½·m·|ċ|² + ½·ωᵀ·I·ω` with `ċ`, `ω` from poses at `q ± h·q̇`.
fn kinetic_energy_fd(spec: &FingerSpec, q: &[f64], qdot: &[f64]) -> f64 {
    let h = 1e-6;
    let (before, at, after) = (
        link_poses(spec, &advance(q, qdot, -h)),
        link_poses(spec, q),
        link_poses(spec, &advance(q, qdot, h)),
    );
    spec.joints
        .iter()
        .enumerate()
        .map(|(j, joint)| {
            let com = nalgebra::Point3::from_slice(&joint.com_in_link_m);
            let v = (after[j] * com - before[j] * com) / (2.0 * h);
            let w = angular_velocity(
                &before[j].rotation.to_rotation_matrix(),
                &after[j].rotation.to_rotation_matrix(),
                h,
            );
            let r = at[j].rotation.to_rotation_matrix();
            let inertia = r * inertia_matrix(&joint.inertia_about_com_kgm2) * r.transpose();
            0.5 * joint.mass_kg * v.norm_squared() + 0.5 * w.dot(&(inertia * w))
        })
        .sum()
}

fn potential_fd(spec: &FingerSpec, q: &[f64]) -> f64 {
    let g = Vector3::from(GRAVITY);
    link_poses(spec, q)
        .iter()
        .zip(&spec.joints)
        .map(|(pose, joint)| {
            let com = pose * nalgebra::Point3::from_slice(&joint.com_in_link_m);
            -joint.mass_kg * g.dot(&com.coords)
        })
        .sum()
}

/// A 5-joint finger: the 3-joint one plus two more tilted joints (chains of any length).
fn finger5() -> FingerSpec {
    let mut spec = finger3("long", [0.01, -0.02, 0.03], 0.4);
    let mut extra = spec.joints[2].clone();
    extra.origin_rpy_rad = vec![0.3, 0.1, -0.2];
    extra.axis_in_joint = vec![1.0, 0.5, 0.2];
    spec.joints.push(extra.clone());
    extra.origin_rpy_rad = vec![-0.2, 0.4, 0.1];
    extra.axis_in_joint = vec![0.0, 0.3, 1.0];
    spec.joints.push(extra);
    spec
}

fn fingers() -> Vec<FingerSpec> {
    vec![finger3("three", [0.02, 0.01, -0.03], 0.7), finger5()]
}

#[test]
fn tip_centre_matches_independent_poses() {
    let mut rng = Lcg(1);
    for spec in fingers() {
        let finger = build(&spec);
        for _ in 0..5 {
            let q = rng.vec(finger.dof());
            let k = ChainKinematics::at(&finger, &q, &vec![0.0; finger.dof()]);
            let expected = tip_pose(&spec, &q).translation.vector;
            assert!((k.tip_center_in_world_m - expected).norm() < 1e-15, "{}", spec.name);
        }
    }
}

#[test]
fn mass_matrix_is_spd_and_the_hessian_of_the_kinetic_energy() {
    let mut rng = Lcg(2);
    for spec in fingers() {
        let finger = build(&spec);
        let n = finger.dof();
        for _ in 0..5 {
            let q = rng.vec(n);
            let h = ChainKinematics::at(&finger, &q, &vec![0.0; n]).mass_matrix(&finger);
            assert_eq!(h, h.transpose());
            let min = SymmetricEigen::new(h.clone()).eigenvalues.min();
            assert!(min > 0.0, "smallest eigenvalue {min}");
            let unit = |a: usize| (0..n).map(|i| f64::from(u8::from(i == a))).collect::<Vec<_>>();
            let mut worst: f64 = 0.0;
            for a in 0..n {
                for b in 0..n {
                    // Polarisation of the quadratic form T(q̇) = ½·q̇ᵀ·H·q̇.
                    let both: Vec<f64> = unit(a).iter().zip(unit(b)).map(|(x, y)| x + y).collect();
                    let hab = if a == b {
                        2.0 * kinetic_energy_fd(&spec, &q, &unit(a))
                    } else {
                        kinetic_energy_fd(&spec, &q, &both)
                            - kinetic_energy_fd(&spec, &q, &unit(a))
                            - kinetic_energy_fd(&spec, &q, &unit(b))
                    };
                    worst = worst.max((hab - h[(a, b)]).abs());
                }
            }
            let rel = worst / h.amax();
            println!("{}: H vs Hessian of T: {rel:.2e}", spec.name);
            assert!(
                rel < 1e-7,
                "{}: mass matrix vs Hessian of T, relative error {rel:e}",
                spec.name
            );
        }
    }
}

#[test]
fn coriolis_follows_from_the_lagrangian_and_h_dot_minus_2c_is_skew() {
    let mut rng = Lcg(3);
    for spec in fingers() {
        let finger = build(&spec);
        let n = finger.dof();
        let zero = vec![0.0; n];
        let mass = |q: &[f64]| ChainKinematics::at(&finger, q, &zero).mass_matrix(&finger);
        for _ in 0..5 {
            let q = rng.vec(n);
            let qdot: Vec<f64> = rng.vec(n).iter().map(|v| 3.0 * v).collect();
            let v = DVector::from_column_slice(&qdot);
            let e = 1e-6;
            let h_dot = (mass(&advance(&q, &qdot, e)) - mass(&advance(&q, &qdot, -e))) / (2.0 * e);
            // d/dt(∂T/∂q̇) − ∂T/∂q at q̈ = 0: Ḣ·q̇ − ½·∇_q(q̇ᵀ·H·q̇).
            let grad = DVector::from_fn(n, |k, _| {
                let mut plus = q.clone();
                let mut minus = q.clone();
                plus[k] += e;
                minus[k] -= e;
                (v.dot(&(mass(&plus) * &v)) - v.dot(&(mass(&minus) * &v))) / (2.0 * e)
            });
            let expected = &h_dot * &v - 0.5 * grad;
            let c = ChainKinematics::at(&finger, &q, &qdot).coriolis(&finger);
            let rel = (&c - &expected).amax() / expected.amax();
            println!("{}: C·q̇ vs Lagrangian: {rel:.2e}, skew {:.2e}", spec.name, {
                let s = v.dot(&(&h_dot * &v)) - 2.0 * v.dot(&c);
                s.abs() / v.dot(&(&h_dot * &v)).abs()
            });
            assert!(
                rel < 1e-7,
                "{}: Coriolis vs Lagrangian, relative error {rel:e}",
                spec.name
            );
            let skew = v.dot(&(&h_dot * &v)) - 2.0 * v.dot(&c);
            let scale = v.dot(&(&h_dot * &v)).abs();
            assert!(skew.abs() < 1e-7 * scale, "q̇ᵀ(Ḣ − 2C)q̇ = {skew:e} (scale {scale:e})");
        }
    }
}

#[test]
fn gravity_is_the_gradient_of_the_potential() {
    let mut rng = Lcg(4);
    let g = Vector3::from(GRAVITY);
    for spec in fingers() {
        let finger = build(&spec);
        let n = finger.dof();
        for _ in 0..5 {
            let q = rng.vec(n);
            let k = ChainKinematics::at(&finger, &q, &vec![0.0; n]);
            let e = 1e-6;
            let expected = DVector::from_fn(n, |i, _| {
                let mut plus = q.clone();
                let mut minus = q.clone();
                plus[i] += e;
                minus[i] -= e;
                (potential_fd(&spec, &plus) - potential_fd(&spec, &minus)) / (2.0 * e)
            });
            let got = k.gravity(&finger, &g);
            let rel = (&got - &expected).amax() / expected.amax();
            println!("{}: N vs ∇V: {rel:.2e}", spec.name);
            assert!(rel < 1e-8, "{}: gravity vs ∇V, relative error {rel:e}", spec.name);
            assert!((k.gravity_energy_j(&finger, &g) - potential_fd(&spec, &q)).abs() < 1e-15);
        }
    }
}

/// Paper 000's Table 1 finger as a planar finger and as a 3-D chain of z axes in the z = 0
/// plane (mirrored: axes along −z and base angle π − β): same H, C·q̇ and gravity.
#[test]
fn planar_chain_matches_the_planar_plant() {
    use handsim_plant::kinematics::FingerKinematics;
    use handsim_plant::spatial::spec::JointSpec;
    use handsim_plant::spec::{FingerSpec as PlanarFinger, LinkSpec, ModelSpec as PlanarModel, ObjectSpec};

    let l = [0.1, 0.08, 0.06, 0.03];
    let lc = [0.045, 0.035, 0.025, 0.01];
    let m = [0.5, 0.3, 0.15, 0.1];
    let inertia = [6.5e-4, 2.5e-4, 5e-5, 2e-6];
    let g = 9.81;
    for (mirrored, base_angle) in [(false, 0.3), (true, 0.2)] {
        let planar_spec = PlanarModel {
            gravity_m_per_s2: g,
            fingers: vec![PlanarFinger {
                name: "f".into(),
                base_m: [0.03, -0.01],
                base_angle_rad: base_angle,
                mirrored,
                tip_radius_m: 0.02,
                links: (0..4)
                    .map(|j| LinkSpec {
                        length_m: l[j],
                        com_m: lc[j],
                        mass_kg: m[j],
                        inertia_kgm2: inertia[j],
                        viscous_nms_per_rad: 0.0,
                        coulomb_nm: 0.0,
                        coulomb_gain_s_per_rad: 100.0,
                        radius_m: None,
                    })
                    .collect(),
            }],
            object: ObjectSpec::None,
            contacts: vec![],
            collisions: handsim_plant::spec::CollisionSpec::none(),
        };
        let planar = handsim_plant::Model::new(&planar_spec).unwrap();
        let (sign, base_link_angle) = if mirrored {
            (-1.0, std::f64::consts::PI - base_angle)
        } else {
            (1.0, base_angle)
        };
        let spec = FingerSpec {
            name: "f".into(),
            joints: (0..4)
                .map(|j| JointSpec {
                    origin_in_parent_m: if j == 0 {
                        vec![0.03, -0.01, 0.0]
                    } else {
                        vec![l[j - 1], 0.0, 0.0]
                    },
                    origin_rpy_rad: vec![0.0, 0.0, if j == 0 { base_link_angle } else { 0.0 }],
                    axis_in_joint: vec![0.0, 0.0, sign],
                    mass_kg: m[j],
                    com_in_link_m: vec![lc[j], 0.0, 0.0],
                    // The in-plane motion only sees izz; the others are arbitrary.
                    inertia_about_com_kgm2: vec![1e-5, 2e-5, inertia[j], 0.0, 0.0, 0.0],
                })
                .collect(),
            tip_radius_m: 0.02,
            tip_center_in_link_m: vec![l[3], 0.0, 0.0],
        };
        let finger = build(&spec);
        let mut rng = Lcg(5);
        for _ in 0..5 {
            let q = rng.vec(4);
            let qdot: Vec<f64> = rng.vec(4).iter().map(|v| 2.0 * v).collect();
            let flat = FingerKinematics::at(&planar.fingers()[0], &q, &qdot);
            let mut h_planar = DMatrix::zeros(4, 4);
            flat.add_mass_matrix(&planar.fingers()[0], &mut h_planar, 0);
            let mut c_planar = DVector::zeros(4);
            flat.coriolis(&planar.fingers()[0], &mut c_planar, 0);
            let mut g_planar = DVector::zeros(4);
            flat.gravity(&planar.fingers()[0], g, &mut g_planar, 0);

            let k = ChainKinematics::at(&finger, &q, &qdot);
            let tip = k.tip_center_in_world_m;
            assert!((tip.xy() - flat.tip_center_in_world).norm() < 1e-15 && tip.z == 0.0);
            let h = k.mass_matrix(&finger);
            assert!(
                (&h - &h_planar).amax() < 1e-15 * h.amax().max(1.0),
                "H: {h} vs {h_planar}"
            );
            let c = k.coriolis(&finger);
            assert!(
                (&c - &c_planar).amax() < 1e-14 * c.amax().max(1.0),
                "C: {c} vs {c_planar}"
            );
            let grav = k.gravity(&finger, &Vector3::new(0.0, -g, 0.0));
            assert!((&grav - &g_planar).amax() < 1e-14, "N: {grav} vs {g_planar}");
        }
    }
}
