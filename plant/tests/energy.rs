//! Energy conservation and balance (paper 000 §2.3): without damping or input the plant is
//! lossless; with joint friction its energy falls by exactly the dissipated work. Also the
//! integrators against each other and RK4's order of convergence.

mod common;

use handsim_plant::spec::RollingForm;
use handsim_plant::{Plant, PlantEvent, StepReport};

const PERIOD_NS: u64 = 1_000_000;

/// Runs `steps` zero-torque periods and returns every report.
fn run(plant: &mut Plant, steps: usize) -> Vec<StepReport> {
    let zero = vec![0.0; plant.model().joint_count()];
    let mut out = vec![plant.report().clone()];
    for _ in 0..steps {
        out.push(plant.step(PERIOD_NS, &zero).expect("step").clone());
    }
    out
}

fn max_relative_drift(reports: &[StepReport]) -> f64 {
    let e0 = reports[0].energy.total_j;
    reports
        .iter()
        .map(|r| ((r.energy.total_j - e0) / e0).abs())
        .fold(0.0, f64::max)
}

/// Index of the first report whose step changed the contact set (or the length).
fn first_contact_change(reports: &[StepReport]) -> usize {
    reports
        .iter()
        .position(|r| {
            r.events
                .iter()
                .any(|e| matches!(e, PlantEvent::ContactLost { .. } | PlantEvent::ContactRegained { .. }))
        })
        .unwrap_or(reports.len())
}

#[test]
fn single_finger_under_gravity_conserves_energy() {
    let spec = common::single_finger(9.81, 0.0);
    let adaptive = run(&mut common::plant(&spec, common::adaptive(1e-12)), 2000);
    let drift = max_relative_drift(&adaptive);
    assert!(drift <= 1e-10, "adaptive drift {drift:e}");
    let rk4 = run(&mut common::plant(&spec, common::rk4(1)), 2000);
    let drift = max_relative_drift(&rk4);
    assert!(drift <= 1e-6, "RK4 1 ms drift {drift:e}");
    // The finger really moved (a 4-link pendulum falling over), so the check is not vacuous.
    let moved = adaptive.last().unwrap().energy.kinetic_j;
    assert!(moved > 0.1, "kinetic energy {moved}");
}

#[test]
fn rk4_error_falls_sixteenfold_when_the_step_halves() {
    let spec = common::single_finger(9.81, 0.0);
    let steps = 300;
    let reference = run(&mut common::plant(&spec, common::adaptive(1e-13)), steps);
    let q_ref = &reference.last().unwrap().q_rad;
    let error = |substeps: u32| {
        let r = run(&mut common::plant(&spec, common::rk4(substeps)), steps);
        r.last()
            .unwrap()
            .q_rad
            .iter()
            .zip(q_ref)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    let (e1, e2, e4) = (error(1), error(2), error(4));
    let (r1, r2) = (e1 / e2, e2 / e4);
    assert!(
        (12.0..20.0).contains(&r1) && (12.0..20.0).contains(&r2),
        "errors {e1:e} {e2:e} {e4:e}, ratios {r1} {r2}"
    );
}

#[test]
fn two_fingers_and_disc_are_lossless_with_residuals_at_round_off() {
    let spec = common::paper000(9.81, RollingForm::Exact);
    let reports = run(&mut common::plant(&spec, common::adaptive(1e-12)), 2000);
    let e0 = reports[0].energy.total_j;
    // Strictly conserved while the contact set is unchanged…
    let first = first_contact_change(&reports);
    assert!(
        first > 50,
        "contacts must hold for a while (first change at step {first})"
    );
    let drift = max_relative_drift(&reports[..first]);
    assert!(drift <= 1e-9, "drift before the first contact change {drift:e}");
    // …and over the whole 2 s once the kinetic energy taken by rolling re-established on
    // regained contacts (an inelastic tangential impact) is accounted.
    for r in &reports {
        let balance = (r.energy.total_j + r.energy.impact_loss_j - e0) / e0;
        assert!(balance.abs() <= 1e-9, "t = {} ns: balance {balance:e}", r.time_ns);
        assert!(
            r.residuals.position_max_m <= 1e-12,
            "position residual {:e}",
            r.residuals.position_max_m
        );
        assert!(
            r.residuals.velocity_max_m_per_s <= 1e-12,
            "velocity residual {:e}",
            r.residuals.velocity_max_m_per_s
        );
        assert!(
            r.residuals.no_slip_max_m_per_s <= 1e-10,
            "no-slip residual {:e}",
            r.residuals.no_slip_max_m_per_s
        );
    }
    // The contacts carried real forces.
    let f = reports[10].contacts[0].normal_force_n;
    let lambda = reports[10].contacts[0].tangential_force_n;
    assert!(f > 0.1 && lambda.abs() > 1e-3, "f = {f}, λ = {lambda}");
}

#[test]
fn paper_rolling_form_is_lossless_too() {
    // The paper's constraint is holonomic with workless multipliers: energy is conserved, but
    // the material points slip.
    let spec = common::paper000(9.81, RollingForm::Paper);
    let reports = run(&mut common::plant(&spec, common::adaptive(1e-12)), 100);
    let first = first_contact_change(&reports);
    let drift = max_relative_drift(&reports[..first]);
    assert!(drift <= 1e-9, "drift {drift:e}");
    let max_pos = reports.iter().map(|r| r.residuals.position_max_m).fold(0.0, f64::max);
    assert!(max_pos <= 1e-12, "holonomic residual {max_pos:e}");
    let slip = reports[..first]
        .iter()
        .map(|r| r.residuals.no_slip_max_m_per_s)
        .fold(0.0, f64::max);
    assert!(
        slip > 1e-6,
        "the paper's form lets the material points slip ({slip:e} m/s)"
    );
}

#[test]
fn joint_friction_dissipates_exactly_the_energy_lost() {
    let mut spec = common::paper000(9.81, RollingForm::Exact);
    for finger in &mut spec.0.fingers {
        for link in &mut finger.links {
            link.viscous_nms_per_rad = 0.01;
            link.coulomb_nm = 0.002;
            link.coulomb_gain_s_per_rad = 50.0;
        }
    }
    let reports = run(&mut common::plant(&spec, common::adaptive(1e-12)), 2000);
    let e0 = reports[0].energy.total_j;
    let last = reports.last().unwrap();
    let lost = e0 - last.energy.total_j - last.energy.impact_loss_j;
    let dissipated = last.energy.dissipated_j;
    assert!(dissipated > 1e-3, "friction must have worked ({dissipated} J)");
    assert!(
        ((lost - dissipated) / dissipated).abs() <= 1e-8,
        "lost {lost} J vs dissipated {dissipated} J"
    );
    // Dissipated work only grows.
    assert!(reports
        .windows(2)
        .all(|w| w[1].energy.dissipated_j >= w[0].energy.dissipated_j));
}

#[test]
fn rk4_and_adaptive_agree_at_tight_tolerance() {
    let spec = common::paper000(9.81, RollingForm::Exact);
    let steps = 80; // before the contacts change
    let a = run(&mut common::plant(&spec, common::adaptive(1e-12)), steps);
    let b = run(&mut common::plant(&spec, common::rk4(8)), steps);
    let (ra, rb) = (a.last().unwrap(), b.last().unwrap());
    for (x, y) in ra.q_rad.iter().zip(&rb.q_rad) {
        assert!((x - y).abs() < 1e-9, "q {x} vs {y}");
    }
    let (oa, ob) = (ra.object.unwrap(), rb.object.unwrap());
    assert!((oa.position_m[0] - ob.position_m[0]).abs() < 1e-10);
    assert!((oa.position_m[1] - ob.position_m[1]).abs() < 1e-10);
    assert!((oa.angle_rad - ob.angle_rad).abs() < 1e-9);
    assert!((ra.contacts[0].tangential_force_n - rb.contacts[0].tangential_force_n).abs() < 1e-6);
}
