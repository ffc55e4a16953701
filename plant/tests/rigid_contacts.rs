//! Rigid contacts of paper 001 (normal contact and rolling both constraints): residuals at
//! round-off over 2 s while the fingers push, multipliers reported and physically consistent.

mod common;

use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::{Plant, PlantEvent, StepReport};

const PERIOD_NS: u64 = 1_000_000;

/// Torques pushing every tip into the object with `push_n` along its contact normal
/// (τ = J_Oᵀ·f·n), plus a little joint damping so the motion settles.
fn pushing_torques(plant: &Plant, push_n: f64) -> Vec<f64> {
    let model = plant.model();
    let r = plant.report();
    let mut tau = vec![0.0; model.joint_count()];
    for (c, contact) in model.contacts().iter().enumerate() {
        let finger = &model.fingers()[contact.finger];
        let dofs = finger.dofs();
        let kin = FingerKinematics::at(finger, &r.q_rad[dofs.clone()], &r.qdot_rad_per_s[dofs.clone()]);
        let n = r.contacts[c].normal_in_world;
        for (m, i) in dofs.enumerate() {
            let col = kin.tip_jacobian_column(m);
            tau[i] = push_n * (col.x * n[0] + col.y * n[1]) - 0.002 * r.qdot_rad_per_s[i];
        }
    }
    tau
}

fn run_pushing(plant: &mut Plant, push_n: f64, steps: usize) -> Vec<StepReport> {
    let mut out = vec![plant.report().clone()];
    for _ in 0..steps {
        let tau = pushing_torques(plant, push_n);
        out.push(plant.step(PERIOD_NS, &tau).expect("step").clone());
    }
    out
}

fn check(reports: &[StepReport]) {
    for r in reports {
        assert!(
            r.residuals.position_max_m <= 1e-12,
            "t {} ns: position residual {:e}",
            r.time_ns,
            r.residuals.position_max_m
        );
        assert!(
            r.residuals.velocity_max_m_per_s <= 1e-12,
            "velocity residual {:e}",
            r.residuals.velocity_max_m_per_s
        );
        assert!(
            r.residuals.no_slip_max_m_per_s <= 1e-12,
            "no-slip residual {:e}",
            r.residuals.no_slip_max_m_per_s
        );
        for c in &r.contacts {
            assert!(
                c.in_contact && c.deformation_m.abs() <= 1e-12,
                "rigid contact left the surface: δ {}",
                c.deformation_m
            );
        }
    }
    // The object moved and the contacts carried force.
    let last = reports.last().unwrap();
    assert!(
        last.contacts.iter().all(|c| c.normal_force_n.abs() > 1e-3),
        "{:?}",
        last.contacts
    );
    // Every pulling episode is reported, and only those.
    let mut pulling = vec![false; last.contacts.len()];
    for r in reports {
        for e in &r.events {
            match e {
                PlantEvent::ContactPulling { finger, .. } => {
                    pulling[r.contacts.iter().position(|c| &c.finger == finger).unwrap()] = true
                }
                PlantEvent::ContactPushing { finger, .. } => {
                    pulling[r.contacts.iter().position(|c| &c.finger == finger).unwrap()] = false
                }
                _ => {}
            }
        }
        for (c, p) in r.contacts.iter().zip(&pulling) {
            assert_eq!(
                c.normal_force_n < 0.0,
                *p,
                "t {} ns: f = {} but pulling flag {p}",
                r.time_ns,
                c.normal_force_n
            );
        }
    }
}

#[test]
fn pivoted_object_tables_1_and_2() {
    let mut plant = common::plant(&common::paper001_pivoted(), common::rk4(1));
    // Table 2 is printed to 1e-4 degree: the projection moved the tip onto the face by little.
    let adj = plant.data().initial_adjustment;
    assert!(adj.position_change > 0.0 && adj.position_change < 1e-4, "{adj:?}");
    let tip = plant.report().tips[0].tip_center_in_world_m;
    assert!(
        (tip[0] - 0.007).abs() < 1e-5 && (tip[1] - 0.082).abs() < 1e-5,
        "tip {tip:?}"
    );
    let reports = run_pushing(&mut plant, 0.5, 2000);
    check(&reports);
    let theta = reports.last().unwrap().object.unwrap().angle_rad;
    assert!(theta.abs() > 1e-4, "the push turned the object (θ = {theta})");
    // A push along the normal gives a pushing multiplier of the same order.
    let f = reports.last().unwrap().contacts[0].normal_force_n;
    assert!(f > 0.05, "f = {f}");
}

#[test]
fn pinching_tables_5_and_6() {
    let mut plant = common::plant(&common::paper001_pinching(), common::rk4(1));
    let r0 = plant.report().clone();
    // DESIGN-NOTES §1: tips at (0.0100, 0.0560) and (0.0600, 0.0590).
    let (t1, t2) = (r0.tips[0].tip_center_in_world_m, r0.tips[1].tip_center_in_world_m);
    assert!((t1[0] - 0.0100).abs() < 1e-5 && (t1[1] - 0.0560).abs() < 1e-5, "{t1:?}");
    assert!((t2[0] - 0.0600).abs() < 1e-5 && (t2[1] - 0.0590).abs() < 1e-5, "{t2:?}");
    let reports = run_pushing(&mut plant, 0.5, 2000);
    check(&reports);
    let last = reports.last().unwrap();
    assert!(
        last.contacts.iter().all(|c| c.normal_force_n > 0.05),
        "{:?}",
        last.contacts
    );
}
