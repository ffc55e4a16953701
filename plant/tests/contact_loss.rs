//! Contact loss: fingers driven open release the disc, the events are reported, rolling is
//! released and the disc then falls freely (ÿ = −g, ẍ = 0, θ̈ = 0).

mod common;

use handsim_plant::kinematics::FingerKinematics;
use handsim_plant::spec::RollingForm;
use handsim_plant::{Plant, PlantEvent};

const PERIOD_NS: u64 = 1_000_000;
const G: f64 = 9.81;

/// Pull every tip away from the object along its last normal, and hold the fingers up
/// against gravity.
fn opening_torques(plant: &Plant, pull_n: f64, normals: &[[f64; 2]]) -> Vec<f64> {
    let model = plant.model();
    let r = plant.report();
    let mut tau = vec![0.0; model.joint_count()];
    for (c, contact) in model.contacts().iter().enumerate() {
        let finger = &model.fingers()[contact.finger];
        let dofs = finger.dofs();
        let kin = FingerKinematics::at(finger, &r.q_rad[dofs.clone()], &r.qdot_rad_per_s[dofs.clone()]);
        let mut g = nalgebra::DVector::zeros(finger.dof());
        kin.gravity(finger, model.gravity_m_per_s2(), &mut g, 0);
        let n = normals[c];
        for (m, i) in dofs.enumerate() {
            let col = kin.tip_jacobian_column(m);
            tau[i] = -pull_n * (col.x * n[0] + col.y * n[1]) + g[m];
        }
    }
    tau
}

#[test]
fn opened_fingers_drop_the_disc_which_then_falls_freely() {
    let mut plant = common::plant(&common::paper000(G, RollingForm::Exact), common::rk4(4));
    let normals: Vec<[f64; 2]> = plant.report().contacts.iter().map(|c| c.normal_in_world).collect();
    let mut lost = Vec::new();
    let mut reports = vec![plant.report().clone()];
    for _ in 0..300 {
        let tau = opening_torques(&plant, 2.0, &normals);
        let r = plant.step(PERIOD_NS, &tau).unwrap().clone();
        for e in &r.events {
            if let PlantEvent::ContactLost { finger, time_ns } = e {
                lost.push((finger.clone(), *time_ns));
            }
            assert!(
                !matches!(e, PlantEvent::ContactRegained { .. }),
                "fingers pulled away must not touch again: {e:?}"
            );
        }
        reports.push(r);
    }
    assert_eq!(lost.len(), 2, "both contacts lost: {lost:?}");
    let released = lost.iter().map(|(_, t)| *t).max().unwrap();
    let after: Vec<_> = reports.iter().filter(|r| r.time_ns > released).collect();
    assert!(after.len() > 100, "free flight observed over {} steps", after.len());
    for r in &after {
        assert!(r
            .contacts
            .iter()
            .all(|c| !c.in_contact && c.normal_force_n == 0.0 && c.tangential_force_n == 0.0));
    }
    let dt = PERIOD_NS as f64 * 1e-9;
    for w in after.windows(2) {
        let (a, b) = (w[0].object.unwrap(), w[1].object.unwrap());
        let ay = (b.velocity_m_per_s[1] - a.velocity_m_per_s[1]) / dt;
        let ax = (b.velocity_m_per_s[0] - a.velocity_m_per_s[0]) / dt;
        let alpha = (b.angular_velocity_rad_per_s - a.angular_velocity_rad_per_s) / dt;
        assert!((ay + G).abs() <= 1e-9, "ÿ = {ay}");
        assert!(ax.abs() <= 1e-9 && alpha.abs() <= 1e-9, "ẍ = {ax}, θ̈ = {alpha}");
    }
}

/// Squeezing the soft tips beyond their radius puts the tip centre (a link end) inside the
/// disc: the plant reports it with `LinkInsideObject` / `LinkClear`, consistent with the
/// reported clearance at every step.
#[test]
fn a_link_inside_the_disc_is_reported() {
    let mut plant = common::plant(&common::paper000(0.0, RollingForm::Exact), common::rk4(4));
    let normals: Vec<[f64; 2]> = plant.report().contacts.iter().map(|c| c.normal_in_world).collect();
    let mut inside = [false; 2];
    let mut entered = 0;
    for k in 0..200 {
        // Push (negative pull) hard for 0.1 s, then release.
        let push = if k < 100 { -6.0 } else { 0.0 };
        let mut tau = opening_torques(&plant, push, &normals);
        for (t, qd) in tau.iter_mut().zip(&plant.report().qdot_rad_per_s) {
            *t -= 0.01 * qd;
        }
        let r = plant.step(PERIOD_NS, &tau).unwrap().clone();
        for e in &r.events {
            match e {
                PlantEvent::LinkInsideObject { finger, .. } => {
                    inside[usize::from(finger == "right")] = true;
                    entered += 1;
                }
                PlantEvent::LinkClear { finger, .. } => inside[usize::from(finger == "right")] = false,
                _ => {}
            }
        }
        for (tip, flag) in r.tips.iter().zip(inside) {
            assert_eq!(
                tip.link_clearance_m < 0.0,
                flag,
                "step {k}: clearance {}",
                tip.link_clearance_m
            );
        }
        for (c, tip) in r.contacts.iter().zip(&r.tips) {
            // The tip centre is a link end: a deformation beyond the tip radius means negative clearance.
            if c.deformation_m > 0.02 + 1e-12 {
                assert!(tip.link_clearance_m < 0.0);
            }
        }
    }
    assert!(
        entered >= 1,
        "a 6 N squeeze on k = 10000 tips must crush them past their radius"
    );
}
