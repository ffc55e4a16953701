//! Paper 002's closed-loop cases against the 3-D plant (the paper has no simulation section:
//! the criteria are ours). Everything asserted is read from the plant — contact coordinates
//! and forces from its report and multipliers, `v_N = T_𝒜ᵀ·ν̇` from its velocities — and
//! compared with targets written here.

mod paper002_support;

use std::f64::consts::TAU;

use handsim_controller::paper002::setups::{self, Setup};
use handsim_controller::paper002::RegulatedPoint;
use handsim_plant::spatial::Event;
use nalgebra::DVector;
use paper002_support::*;

/// What a run measured on the plant.
#[derive(Debug, Default)]
struct Run {
    /// `max |α − α_d|` over the regulated coordinates at the first step and from `t` on.
    initial_error_rad: f64,
    error_after_0_5_s_rad: f64,
    error_after_1_5_s_rad: f64,
    /// `max |f_N − f_N,d|` (N, N·m²) from the plant's multipliers at the end of each period.
    internal_force_error: [f64; 2],
    largest_cone_ratio: f64,
    smallest_normal_force_n: f64,
    pulling_events: usize,
    /// `max |v_N − v_Nd|` from 0.5 s on.
    v_n_error_after_0_5_s: f64,
    largest_v_n_d: f64,
}

fn run(setup: &Setup) -> Run {
    let mut lp = Loop::new(setup);
    let g = &setup.gains;
    let first = match g.regulated {
        RegulatedPoint::Tip => 0,
        RegulatedPoint::Object => 2,
    };
    let error = |eta: &[[f64; 5]]| {
        let mut worst: f64 = 0.0;
        for (c, e) in eta.iter().enumerate() {
            for i in 0..2 {
                worst = worst.max((e[first + i] - g.alpha_d_rad[c][i]).abs());
            }
        }
        worst
    };
    let eta = |r: &handsim_plant::spatial::StepReport| r.contacts.iter().map(|c| c.eta_rad).collect::<Vec<_>>();
    let mut out = Run {
        initial_error_rad: error(&eta(lp.plant.report())),
        smallest_normal_force_n: f64::INFINITY,
        ..Run::default()
    };
    let steps = (setup.duration_s * 1e9 / setup.period_ns as f64).round() as usize;
    let model = lp.plant.model().clone();
    let m = model.joint_count();
    for _ in 0..steps {
        let command = lp.command();
        let report = lp.apply(&command);
        let t_s = report.time_ns as f64 * 1e-9;
        let e = error(&eta(&report));
        if t_s >= 0.5 {
            out.error_after_0_5_s_rad = out.error_after_0_5_s_rad.max(e);
        }
        if t_s >= 1.5 {
            out.error_after_1_5_s_rad = out.error_after_1_5_s_rad.max(e);
        }
        let f = internal_forces(lp.plant.workspace());
        let target = [g.f_n1_d_n, g.f_n2_d_nm2];
        for i in 0..2 {
            out.internal_force_error[i] = out.internal_force_error[i].max((f[i] - target[i]).abs());
        }
        for c in &report.contacts {
            out.largest_cone_ratio = out.largest_cone_ratio.max(c.friction_cone_ratio);
            out.smallest_normal_force_n = out.smallest_normal_force_n.min(c.normal_force_n);
        }
        let pulling = |e: &&Event| matches!(e, Event::ContactPulling { .. });
        out.pulling_events += report.events.iter().filter(pulling).count();
        if m > 6 {
            let velocity: DVector<f64> = DVector::from_iterator(
                m + 6,
                report
                    .qdot_rad_per_s
                    .iter()
                    .chain(&report.object.velocity_in_world_m_per_s)
                    .chain(&report.object.angular_velocity_in_world_rad_per_s)
                    .copied(),
            );
            let v_n = lp.controller.velocity_complement().unwrap().transpose() * velocity;
            for (i, v) in v_n.iter().enumerate() {
                let v_n_d = g.v_n_amplitude[i] * (TAU * g.v_n_frequency_hz * t_s).sin();
                out.largest_v_n_d = out.largest_v_n_d.max(v_n_d.abs());
                if t_s >= 0.5 {
                    out.v_n_error_after_0_5_s = out.v_n_error_after_0_5_s.max((v - v_n_d).abs());
                }
            }
        }
    }
    out
}

fn assert_grasp_and_rolling(r: &Run) {
    // α: from 0.1 rad to 1/10 by 0.5 s (k_α = 4/s: e^{−2} ≈ 0.14) and below 1 mrad by 1.5 s.
    assert!((r.initial_error_rad - 0.1).abs() < 1e-9, "{r:?}");
    assert!(
        r.error_after_0_5_s_rad < 0.02 && r.error_after_1_5_s_rad < 1e-3,
        "{r:?}"
    );
    // Objective (A): inside the cone (soft finger, μ = 0.8, γ = 0.01 m), never pulling.
    assert!(
        r.largest_cone_ratio < 0.8 && r.smallest_normal_force_n > 0.5 && r.pulling_events == 0,
        "{r:?}"
    );
    // The torque is held for a 1 ms period: f_N = u_f at its start, close to it at its end.
    assert!(
        r.internal_force_error[0] < 1e-3 && r.internal_force_error[1] < 1e-6,
        "{r:?}"
    );
}

#[test]
fn two_3_dof_fingers_roll_the_contacts_to_their_targets_with_the_grasp_held() {
    let r = run(&setups::two_three_dof_fingers().unwrap());
    println!("m = 6: {r:#?}");
    assert_grasp_and_rolling(&r);
}

#[test]
fn a_4_and_a_3_dof_finger_also_track_the_null_motion_v_n() {
    let r = run(&setups::four_and_three_dof_fingers().unwrap());
    println!("m = 7: {r:#?}");
    assert_grasp_and_rolling(&r);
    assert!(r.largest_v_n_d > 0.049 && r.v_n_error_after_0_5_s < 2e-3, "{r:?}");
}

/// The `v_N` error left is the zero-order hold's: within a period the state moves under a
/// held torque. A period 4 times shorter leaves about a quarter of it.
#[test]
fn two_4_dof_fingers_track_a_two_component_null_motion() {
    let mut setup = setups::two_four_dof_fingers().unwrap();
    let r = run(&setup);
    println!("m = 8: {r:#?}");
    assert_grasp_and_rolling(&r);
    assert!(r.largest_v_n_d > 0.049 && r.v_n_error_after_0_5_s < 3e-3, "{r:?}");
    setup.period_ns /= 4;
    let shorter = run(&setup);
    let ratio = shorter.v_n_error_after_0_5_s / r.v_n_error_after_0_5_s;
    println!(
        "period 0.25 ms: v_N error {:.2e} ({ratio:.3} of 1 ms)",
        shorter.v_n_error_after_0_5_s
    );
    assert!((0.2..0.3).contains(&ratio), "{ratio}");
}
