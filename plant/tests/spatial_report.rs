//! What the 3-D plant reports: contact forces that move the object by Newton–Euler, pulling
//! events, and contact coordinates that evolve by Montana's rolling equations (paper 002
//! eq. 19).

mod spatial_support;

use handsim_plant::spatial::spec::{InconsistentInitial, IntegratorSpec};
use handsim_plant::spatial::{Event, Model, Plant, StepReport};
use nalgebra::{Matrix2, Vector2, Vector3};
use spatial_support::*;

fn moving_grasp() -> Plant {
    let (spec, mut initial) = two_finger_grasp(9.81);
    let mut rng = Lcg(31);
    initial.qdot_rad_per_s = Some(vec![rng.vec(3), rng.vec(3)]);
    initial.object_angular_velocity_in_world_rad_per_s = [0.5, -0.8, 0.3];
    initial.inconsistent = InconsistentInitial::Project;
    let integrator = IntegratorSpec::Adaptive {
        relative_tolerance: 1e-12,
        absolute_tolerance: 1e-14,
    };
    Plant::new(Model::new(&spec).unwrap(), integrator, &initial).unwrap()
}

/// Reports `k − 1, k, k + 1` around `t` with steps of `h_ns`.
fn around(plant: &mut Plant, steps_before: usize, h_ns: u64) -> [StepReport; 3] {
    let zero = vec![0.0; plant.model().joint_count()];
    for _ in 0..steps_before {
        plant.step(1_000_000, &zero).unwrap();
    }
    let a = plant.report().clone();
    let b = plant.step(h_ns, &zero).unwrap().clone();
    let c = plant.step(h_ns, &zero).unwrap().clone();
    [a, b, c]
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::from(a)
}

/// `m·a = m·g + Σ F` and `I·α + ω × I·ω = Σ (x_c − p_O) × F + m_N·n` with `a`, `α` from
/// finite differences of the reported velocities and `F = f_x·x_f + f_y·y_f + f_N·n`.
#[test]
fn reported_contact_forces_move_the_object_by_newton_euler() {
    let mut plant = moving_grasp();
    let h_ns = 10_000;
    let [before, at, after] = around(&mut plant, 50, h_ns);
    let h = h_ns as f64 * 1e-9;
    let o = &at.object;
    let accel = (v3(after.object.velocity_in_world_m_per_s) - v3(before.object.velocity_in_world_m_per_s)) / (2.0 * h);
    let alpha = (v3(after.object.angular_velocity_in_world_rad_per_s)
        - v3(before.object.angular_velocity_in_world_rad_per_s))
        / (2.0 * h);
    let spec = &plant.model().spec().object;
    let mut force = spec.mass_kg * Vector3::new(0.0, 0.0, -9.81);
    let mut torque = Vector3::zeros();
    for c in &at.contacts {
        let (n, x) = (v3(c.normal_in_world), v3(c.contact_frame_x_in_world));
        let f = c.tangential_force_n[0] * x + c.tangential_force_n[1] * n.cross(&x) + c.normal_force_n * n;
        force += f;
        torque += (v3(c.contact_point_in_world_m) - v3(o.position_in_world_m)).cross(&f) + c.spin_moment_nm * n;
    }
    let q = o.orientation_wxyz;
    let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
        .to_rotation_matrix()
        .into_inner();
    let inertia = r * inertia_matrix(&spec.inertia_about_com_kgm2) * r.transpose();
    let w = v3(o.angular_velocity_in_world_rad_per_s);
    let linear = (spec.mass_kg * accel - force).norm() / force.norm();
    let angular = (inertia * alpha + w.cross(&(inertia * w)) - torque).norm() / torque.norm();
    println!("Newton–Euler with reported forces: linear {linear:.1e}, angular {angular:.1e} relative");
    assert!(at
        .contacts
        .iter()
        .all(|c| c.spin_moment_nm != 0.0 && c.tangential_force_n[0] != 0.0));
    assert!(linear < 1e-6 && angular < 1e-6, "{linear:e} {angular:e}");
}

#[test]
fn a_pulling_contact_is_an_event() {
    let mut plant = moving_grasp();
    let zero = vec![0.0; plant.model().joint_count()];
    let mut pulls = 0;
    let mut pulling = [false; 2];
    for _ in 0..500 {
        let report = plant.step(1_000_000, &zero).unwrap();
        for e in &report.events {
            match e {
                Event::ContactPulling {
                    finger, normal_force_n, ..
                } => {
                    assert!(*normal_force_n < 0.0);
                    let c = usize::from(finger == "right");
                    assert!(!pulling[c]);
                    pulling[c] = true;
                    pulls += 1;
                }
                Event::ContactPushing {
                    finger, normal_force_n, ..
                } => {
                    assert!(*normal_force_n >= 0.0);
                    pulling[usize::from(finger == "right")] = false;
                }
            }
        }
        for (c, contact) in report.contacts.iter().enumerate() {
            assert_eq!(pulling[c], contact.normal_force_n < 0.0);
            if contact.normal_force_n < 0.0 {
                assert_eq!(contact.friction_cone_ratio, f64::INFINITY);
            }
        }
    }
    // Zero torques: the unpowered fingers let go of the falling sphere.
    assert!(pulls > 0);
}

/// Paper 002 eq. (19) for two spheres with the chart `c(u, v) = ρ·(cos u cos v, −cos u sin v,
/// sin u)`: metric `M = diag(ρ, ρ·cos u)`, torsion `T = [0, −tan u / ρ]`; rolling without spin
/// makes `−M_f·α̇_f + R_ψ·M_o·α̇_o = 0` and `ψ̇ = T_f·M_f·α̇_f + T_o·M_o·α̇_o`, with `η̇` from
/// finite differences of the reported η.
#[test]
fn contact_coordinates_follow_montanas_rolling_equations() {
    let mut plant = moving_grasp();
    let h_ns = 10_000;
    let [before, at, after] = around(&mut plant, 30, h_ns);
    let h = h_ns as f64 * 1e-9;
    let radii = [TIP_RADIUS_M, OBJECT_RADIUS_M];
    for c in 0..2 {
        let eta = at.contacts[c].eta_rad;
        let rate: Vec<f64> = (0..5)
            .map(|i| (after.contacts[c].eta_rad[i] - before.contacts[c].eta_rad[i]) / (2.0 * h))
            .collect();
        let metric = |rho: f64, u: f64| Matrix2::new(rho, 0.0, 0.0, rho * u.cos());
        let torsion = |rho: f64, u: f64| Vector2::new(0.0, -u.tan() / rho);
        let (m_f, m_o) = (metric(radii[0], eta[0]), metric(radii[1], eta[2]));
        let (a_f, a_o) = (Vector2::new(rate[0], rate[1]), Vector2::new(rate[2], rate[3]));
        let (s, co) = eta[4].sin_cos();
        let r_psi = Matrix2::new(co, -s, -s, -co);
        let first = -m_f * a_f + r_psi * m_o * a_o;
        let second =
            rate[4] - torsion(radii[0], eta[0]).dot(&(m_f * a_f)) - torsion(radii[1], eta[2]).dot(&(m_o * a_o));
        let scale = (m_f * a_f).norm();
        let turning =
            torsion(radii[0], eta[0]).dot(&(m_f * a_f)).abs() + torsion(radii[1], eta[2]).dot(&(m_o * a_o)).abs();
        println!(
            "eq. (19), contact {c}: {:.1e} {:.1e} (contact point speed {scale:.2e} m/s, torsion terms {turning:.2e} rad/s)",
            first.norm(),
            second.abs()
        );
        // The contact point must move and the torsion terms matter, for the test to mean something.
        assert!(scale > 1e-3 && turning > 0.1, "{scale} {turning}");
        assert!(
            first.norm() < 1e-6 * scale && second.abs() < 1e-6 * rate[4].abs().max(1.0),
            "{first} {second}"
        );
    }
}
