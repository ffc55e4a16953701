//! The lossless grasp (paper 002's two fingers holding a sphere, no friction, gravity on, zero
//! torques): energy is conserved, constraints stay at round-off after projection, RK4 converges
//! at order 4 and agrees with the adaptive pair.

mod spatial_support;

use handsim_plant::spatial::spec::{InconsistentInitial, IntegratorSpec};
use handsim_plant::spatial::{Model, Plant, StepReport};
use spatial_support::*;

const PERIOD_NS: u64 = 1_000_000;

/// The grasp with a random initial velocity made consistent by the plant's projection.
fn grasp(integrator: IntegratorSpec) -> Plant {
    let (spec, mut initial) = two_finger_grasp(9.81);
    let mut rng = Lcg(21);
    initial.qdot_rad_per_s = Some(vec![rng.vec(3), rng.vec(3)]);
    initial.object_velocity_in_world_m_per_s = [0.02, -0.01, 0.03];
    initial.object_angular_velocity_in_world_rad_per_s = [0.5, -0.8, 0.3];
    initial.inconsistent = InconsistentInitial::Project;
    Plant::new(Model::new(&spec).unwrap(), integrator, &initial).unwrap()
}

fn run(plant: &mut Plant, period_ns: u64, steps: usize) -> Vec<StepReport> {
    let zero = vec![0.0; plant.model().joint_count()];
    let mut out = vec![plant.report().clone()];
    for _ in 0..steps {
        out.push(plant.step(period_ns, &zero).expect("step").clone());
    }
    out
}

const ADAPTIVE: IntegratorSpec = IntegratorSpec::Adaptive {
    relative_tolerance: 1e-11,
    absolute_tolerance: 1e-13,
};

/// Largest relative deviation of the total energy, against its initial value and against the
/// largest kinetic energy of the run (the stricter scale: gravity's datum is arbitrary).
fn energy_drift(reports: &[StepReport]) -> (f64, f64) {
    let e0 = reports[0].energy.total_j;
    let k_max = reports.iter().map(|r| r.energy.kinetic_j).fold(0.0, f64::max);
    let dev = reports
        .iter()
        .map(|r| (r.energy.total_j - e0).abs())
        .fold(0.0, f64::max);
    (dev / e0.abs(), dev / k_max)
}

#[test]
fn lossless_grasp_conserves_energy_and_stays_on_the_constraints() {
    let mut plant = grasp(ADAPTIVE);
    let reports = run(&mut plant, PERIOD_NS, 1000);
    let (vs_total, vs_kinetic) = energy_drift(&reports);
    let worst = |f: fn(&StepReport) -> f64| reports.iter().map(f).fold(0.0, f64::max);
    let position = worst(|r| r.residuals.position_max_m);
    let velocity = worst(|r| r.residuals.velocity_max_m_or_rad_per_s);
    let slip = worst(|r| r.residuals.no_slip_max_m_per_s);
    let spin = worst(|r| r.residuals.no_spin_max_rad_per_s);
    let balance = worst(|r| r.energy.balance_error_j.abs());
    println!(
        "1 s adaptive: energy drift {vs_total:.2e} of E0, {vs_kinetic:.2e} of max K; residuals: \
         position {position:.1e} m, velocity {velocity:.1e}, slip {slip:.1e} m/s, spin {spin:.1e} rad/s"
    );
    // The motion is not trivial: the grasp tumbles and the object falls several centimetres.
    let dz = reports[0].object.position_in_world_m[2] - reports.last().unwrap().object.position_in_world_m[2];
    assert!(
        dz > 0.02 && reports.iter().any(|r| r.energy.kinetic_j > 0.05),
        "dz {dz}"
    );
    assert!(vs_total < 1e-9 && vs_kinetic < 1e-9, "{vs_total:e} {vs_kinetic:e}");
    assert!(balance < 1e-9 * reports[0].energy.total_j);
    for (name, value) in [
        ("position", position),
        ("velocity", velocity),
        ("slip", slip),
        ("spin", spin),
    ] {
        assert!(value <= 1e-12, "{name} residual {value:e}");
    }
}

/// The state after `periods` 4 ms periods with RK4 at `substeps` per period.
fn rk4_state(substeps: u32, periods: usize) -> nalgebra::DVector<f64> {
    let mut plant = grasp(IntegratorSpec::Rk4 { substeps });
    run(&mut plant, 4 * PERIOD_NS, periods);
    plant.data().state.clone()
}

#[test]
fn rk4_converges_at_order_four_and_agrees_with_the_adaptive_pair() {
    let periods = 50; // 0.2 s
    let mut plant = grasp(IntegratorSpec::Adaptive {
        relative_tolerance: 1e-13,
        absolute_tolerance: 1e-15,
    });
    run(&mut plant, 4 * PERIOD_NS, periods);
    let reference = plant.data().state.clone();
    let errors: Vec<f64> = [2, 4, 8, 16]
        .iter()
        .map(|&n| (rk4_state(n, periods) - &reference).amax())
        .collect();
    let ratios: Vec<f64> = errors.windows(2).map(|w| w[0] / w[1]).collect();
    let fine = (rk4_state(64, periods) - &reference).amax();
    let shown: Vec<String> = errors.iter().map(|e| format!("{e:.2e}")).collect();
    println!("RK4 errors at h = 2, 1, 0.5, 0.25 ms: {shown:?}; ratios {ratios:.2?}; at 62.5 µs {fine:.2e}");
    for r in &ratios {
        assert!((12.0..20.0).contains(r), "ratio {r}");
    }
    assert!(fine < 1e-9, "RK4 (62.5 µs) vs adaptive: {fine:e}");
}

/// Held joint torques do work `∫τ·θ̇`: the energy changes by exactly that.
#[test]
fn energy_changes_by_the_work_of_the_torques() {
    let mut plant = grasp(ADAPTIVE);
    let torques = [0.004, -0.003, 0.002, -0.002, 0.003, 0.001];
    let mut reports = vec![plant.report().clone()];
    for _ in 0..300 {
        reports.push(plant.step(PERIOD_NS, &torques).expect("step").clone());
    }
    let last = reports.last().unwrap();
    let balance = reports
        .iter()
        .map(|r| r.energy.balance_error_j.abs())
        .fold(0.0, f64::max);
    println!(
        "input work {:.4e} J, largest balance error {balance:.2e} J",
        last.energy.input_work_j
    );
    assert!(last.energy.input_work_j.abs() > 1e-4);
    assert!(balance < 1e-9 * last.energy.input_work_j.abs(), "{balance:e}");
}
