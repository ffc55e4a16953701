//! TR-BDF2 (Matlab's `ode23tb`, `integrator = "trbdf2"`): its order and stiff stability on the
//! Prothero–Robinson problem against its closed-form solution, its step-size control, and on
//! the plant against the explicit integrators (trajectories, energy, constraint residuals).

mod common;

use handsim_plant::integrate::{adaptive_period, AdaptiveSystem, Pair, Rk4, TrBdf2};
use handsim_plant::spec::RollingForm;
use handsim_plant::{IntegratorSpec, Plant, SolverSpec, Stabilization, StepReport};
use nalgebra::DVector;

/// Prothero–Robinson, `u' = λ·(u − g(t)) + g'(t)` with `g = sin`, made autonomous with `t` as
/// the second component. Closed form: `u(t) = g(t) + (u(0) − g(0))·e^{λt}`.
fn prothero_robinson(lambda: f64) -> impl FnMut(&DVector<f64>, &mut DVector<f64>) -> Result<(), ()> {
    move |y, out| {
        let (u, t) = (y[0], y[1]);
        out[0] = lambda * (u - t.sin()) + t.cos();
        out[1] = 1.0;
        Ok(())
    }
}

fn exact(lambda: f64, u0: f64, t: f64) -> f64 {
    t.sin() + u0 * (lambda * t).exp()
}

/// Fixed steps of `h` to t = 1 from `u(0) = u0` ⇒ |u(1) − exact|. Tight tolerances keep
/// Newton's error far below the method's; the error estimate is not used.
fn fixed_step_error(lambda: f64, u0: f64, steps: usize) -> f64 {
    let h = 1.0 / steps as f64;
    let mut f = prothero_robinson(lambda);
    let mut method = TrBdf2::default();
    let mut y = DVector::from_vec(vec![u0, 0.0]);
    for _ in 0..steps {
        let (next, err) = method.attempt(&y, h, 1e-13, 1e-15, &mut f).unwrap();
        assert!(err.is_finite(), "Newton failed at t = {}", y[1]);
        y = next;
    }
    (y[0] - exact(lambda, u0, 1.0)).abs()
}

#[test]
fn second_order_convergence_on_a_smooth_problem() {
    // λ = −1: the error falls fourfold per halving of h (order 2).
    let errors: Vec<f64> = [20, 40, 80].iter().map(|&n| fixed_step_error(-1.0, 1.0, n)).collect();
    for pair in errors.windows(2) {
        let ratio = pair[0] / pair[1];
        assert!((ratio - 4.0).abs() < 0.2, "errors {errors:?}: ratio {ratio}");
    }
}

#[test]
fn stable_and_accurate_far_beyond_the_explicit_limit() {
    // λ = −1e6 and h = 0.01–0.1: λh = −1e4…−1e5. An explicit method is unstable there
    // (RK4 needs |λh| < 2.8): the problem is stiff indeed.
    let lambda = -1e6;
    let mut f = prothero_robinson(lambda);
    let mut rk4 = Rk4::default();
    let mut y = DVector::from_vec(vec![1.0, 0.0]);
    for _ in 0..10 {
        rk4.step(&mut y, 0.01, &mut f).unwrap();
    }
    assert!(y[0].abs() > 1e10, "RK4 at λh = −1e4 stayed bounded: {}", y[0]);
    // TR-BDF2 from off the smooth solution (u(0) − g(0) = 1: an initial layer of 1 µs that no
    // step resolves) lands on it: L-stability damps the layer in one step.
    for steps in [10, 20, 100] {
        let error = fixed_step_error(lambda, 1.0, steps);
        // The smooth solution's own error is O(h²·g''/(λh)) here, far below h².
        assert!(error < 1e-6, "{steps} steps: error {error:e}");
    }
}

/// A derivative `f(y, out)` that cannot fail.
type Rhs = Box<dyn FnMut(&DVector<f64>, &mut DVector<f64>) -> Result<(), ()>>;

/// The Prothero–Robinson problem under [`adaptive_period`], the plants' step-size control.
struct Adaptive {
    f: Rhs,
    y: DVector<f64>,
    method: TrBdf2,
    step_s: f64,
    relative_tolerance: f64,
    absolute_tolerance: f64,
    accepted: usize,
    rejected: usize,
}

impl AdaptiveSystem for Adaptive {
    type Error = ();

    fn pair(&self) -> Pair {
        Pair::TrBdf2
    }

    fn attempt(&mut self, h: f64) -> Result<(DVector<f64>, f64), ()> {
        let result = self.method.attempt(
            &self.y,
            h,
            self.relative_tolerance,
            self.absolute_tolerance,
            &mut self.f,
        )?;
        if result.1 > 1.0 {
            self.rejected += 1;
        }
        Ok(result)
    }

    fn accept(&mut self, next: DVector<f64>, h: f64) -> Result<f64, ()> {
        self.y = next;
        self.accepted += 1;
        Ok(h)
    }

    fn step_s(&mut self) -> &mut f64 {
        &mut self.step_s
    }

    fn underflow(&self, _: f64) {}
}

/// `lambda`, tolerance ⇒ (|u(1) − exact|, accepted steps, rejected steps, Jacobians,
/// derivative evaluations).
fn adaptive_run(lambda: f64, tolerance: f64) -> (f64, usize, usize, u64, u64) {
    let mut system = Adaptive {
        f: Box::new(prothero_robinson(lambda)),
        y: DVector::from_vec(vec![1.0, 0.0]),
        method: TrBdf2::default(),
        // The first step: far too large for the initial layer, so that the control must act.
        step_s: 0.1,
        relative_tolerance: tolerance,
        absolute_tolerance: tolerance,
        accepted: 0,
        rejected: 0,
    };
    adaptive_period(&mut system, 1.0).unwrap();
    assert!((system.y[1] - 1.0).abs() < 1e-12, "ended at t = {}", system.y[1]);
    let error = (system.y[0] - exact(lambda, 1.0, 1.0)).abs();
    let method = &system.method;
    (
        error,
        system.accepted,
        system.rejected,
        method.jacobians,
        method.evaluations,
    )
}

#[test]
fn step_size_control_meets_the_tolerance_and_takes_few_steps_when_stiff() {
    for lambda in [-1.0, -1e6] {
        let mut previous = (f64::INFINITY, 0);
        for tolerance in [1e-4, 1e-6, 1e-8] {
            let (error, accepted, rejected, jacobians, _) = adaptive_run(lambda, tolerance);
            eprintln!("λ = {lambda:e}, tol {tolerance:e}: error {error:.2e}, {accepted} steps, {rejected} rejected, {jacobians} Jacobians");
            // Error per step: each accepted step's local error is within the tolerance, so the
            // global error (on a contracting problem) is within their sum; falling with it.
            assert!(
                error < accepted as f64 * tolerance,
                "λ = {lambda}, tol {tolerance}: error {error:e}"
            );
            assert!(
                error < previous.0 && accepted > previous.1,
                "λ = {lambda}, tol {tolerance}"
            );
            // Order 3 local error: steps ∝ tol^(−1/3), so 100× tighter is ~4.6× the steps; an
            // explicit method would need ≥ 2.8e6 steps on the stiff problem at any tolerance.
            assert!(accepted < 3000, "λ = {lambda}, tol {tolerance}: {accepted} steps");
            // A linear problem: the first Jacobian is exact and never needs refreshing.
            assert_eq!(jacobians, 1, "λ = {lambda}, tol {tolerance}");
            previous = (error, accepted);
        }
    }
    // The initial layer of the stiff problem costs rejections at first, and then no more.
    let (_, accepted, rejected, jacobians, evaluations) = adaptive_run(-1e6, 1e-6);
    assert!((1..20).contains(&rejected), "{rejected} rejections");
    // A linear problem with its exact Jacobian: each stage's Newton iteration converges in two
    // evaluations (the correction, then its confirmation), so an attempt takes 1 + 2 + 2.
    let attempts = (accepted + rejected) as u64;
    let newton = evaluations - 2 * jacobians; // a Jacobian of 2 components: 2 evaluations
    assert!(newton <= 5 * attempts, "{newton} evaluations for {attempts} attempts");
}

fn trbdf2(relative_tolerance: f64, absolute_tolerance: f64, stabilization: Stabilization) -> SolverSpec {
    SolverSpec {
        integrator: IntegratorSpec::TrBdf2 {
            relative_tolerance,
            absolute_tolerance,
        },
        stabilization,
    }
}

/// `steps` periods of 1 ms with `torques` ⇒ every report.
fn run(plant: &mut Plant, steps: usize, torques: &[f64]) -> Vec<StepReport> {
    (0..steps)
        .map(|_| plant.step(1_000_000, torques).expect("step").clone())
        .collect()
}

fn max_joint_difference(a: &[StepReport], b: &[StepReport]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(a, b)| a.q_rad.iter().zip(&b.q_rad).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f64::max)
}

/// One case against the Dormand–Prince reference at 1e-13: per tolerance, the largest joint
/// difference, energy balance error and velocity-constraint residual of the run.
fn against_dormand_prince(spec: &(handsim_plant::ModelSpec, handsim_plant::InitialSpec), torques: &[f64]) {
    let reference = run(&mut common::plant(spec, common::adaptive(1e-13)), 300, torques);
    let start = vec![reference[0].clone(); reference.len()];
    let moved = max_joint_difference(&start, &reference);
    assert!(moved > 0.05, "the joints moved {moved} rad only");
    let mut previous = f64::INFINITY;
    for tolerance in [1e-6, 1e-8, 1e-10] {
        let mut plant = common::plant(spec, trbdf2(tolerance, tolerance * 1e-2, Stabilization::Projection));
        let reports = run(&mut plant, 300, torques);
        let difference = max_joint_difference(&reports, &reference);
        let worst = |value: fn(&StepReport) -> f64| reports.iter().map(value).fold(0.0, f64::max);
        let energy = worst(|r| r.energy.balance_error_j.abs());
        let residual = worst(|r| r.residuals.velocity_max_m_per_s);
        eprintln!("tol {tolerance:e}: max |Δq| {difference:.2e} rad, energy {energy:.2e} J, velocity residual {residual:.2e} m/s");
        // Order 2 under error-per-step control: local error O(h³) ≤ tol ⇒ h ∝ tol^(1/3), global
        // error O(h²) ∝ tol^(2/3): 100× tighter is 21.5× closer.
        let ratio = previous / difference;
        assert!(
            previous.is_infinite() || (10.0..45.0).contains(&ratio),
            "tol {tolerance}: |Δq| {difference:e}, {ratio}× closer than at 100× the tolerance"
        );
        assert!(
            difference < tolerance.powf(2.0 / 3.0),
            "tol {tolerance}: |Δq| {difference:e}"
        );
        previous = difference;
        // The energy balance error follows the trajectory's (energies here are 0.01–1 J).
        assert!(
            energy < 0.03 * tolerance.powf(2.0 / 3.0),
            "tol {tolerance}: energy error {energy:e}"
        );
        // Projection after every accepted step, as for the explicit integrators.
        assert!(residual < 1e-12, "tol {tolerance}: velocity residual {residual:e}");
    }
}

#[test]
fn a_lossless_pendulum_agrees_with_dormand_prince_and_keeps_its_energy() {
    // Paper 000's finger falling under gravity, no contact: 0.3 s of a 4-link pendulum.
    against_dormand_prince(&common::single_finger(9.81, 0.0), &[0.0; 4]);
}

#[test]
fn a_pinch_under_torques_agrees_with_dormand_prince_on_its_constraints() {
    // Paper 001's pinch: four holonomic contact rows, pushed by constant torques.
    against_dormand_prince(&common::paper001_pinching(), &[0.004, -0.002, -0.004, 0.002]);
}

#[test]
fn a_grasp_with_coulomb_contacts_runs_through_its_stick_slip_switches() {
    // Paper 000's grasp with Coulomb tips of low friction under gravity: the tips slip and
    // the switches are located inside TR-BDF2 steps as inside Dormand–Prince ones.
    let (mut model, initial) = common::paper000(9.81, RollingForm::Exact);
    for c in &mut model.contacts {
        c.friction = handsim_plant::FrictionSpec::Coulomb;
        c.friction_coefficient = 0.3;
    }
    let spec = (model, initial);
    let events = |solver: SolverSpec| {
        let reports = run(&mut common::plant(&spec, solver), 100, &[0.0; 8]);
        let switches = reports.iter().map(|r| r.events.len()).sum::<usize>();
        (switches, reports.last().unwrap().q_rad.clone())
    };
    let (dp_events, dp_q) = events(common::adaptive(1e-10));
    let (tb_events, tb_q) = events(trbdf2(1e-8, 1e-10, Stabilization::Projection));
    let difference = dp_q.iter().zip(&tb_q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    eprintln!("events: Dormand–Prince {dp_events}, TR-BDF2 {tb_events}; final |Δq| {difference:.2e} rad");
    assert!(dp_events > 0, "no stick–slip event: the case tests nothing");
    assert_eq!(tb_events, dp_events);
    assert!(difference < 1e-4, "final |Δq| {difference:e}");
}

#[test]
fn with_baumgarte_the_constraint_drift_is_the_integration_error_bounded_at_the_papers_tolerance() {
    // Paper 001's pinch (four holonomic rows) pushed by constant torques, paper 000's numerics:
    // ode23tb's default relative tolerance 1e-3 with absolute tolerance 1e-4, Baumgarte, no
    // projection.
    let baumgarte = Stabilization::Baumgarte {
        alpha_per_s: 20.0,
        beta_per_s: 20.0,
    };
    let tau = [0.004, -0.002, -0.004, 0.002];
    let residual = |solver: SolverSpec| {
        let mut plant = common::plant(&common::paper001_pinching(), solver);
        let reports = run(&mut plant, 2000, &tau);
        reports.iter().map(|r| r.residuals.position_max_m).fold(0.0, f64::max)
    };
    let loose = residual(trbdf2(1e-3, 1e-4, baumgarte));
    let tight = residual(trbdf2(1e-9, 1e-11, baumgarte));
    let reference = residual(SolverSpec {
        stabilization: baumgarte,
        ..common::adaptive(1e-11)
    });
    let none = residual(trbdf2(1e-9, 1e-11, Stabilization::None));
    eprintln!(
        "max position residual: Dormand–Prince {reference:.2e}, \
         TR-BDF2 1e-4 {loose:.2e}, 1e-11 {tight:.2e}, unstabilised {none:.2e} m"
    );
    // Started on the constraints, the Baumgarte ODE stays on them: what drifts is integration
    // error (the 5th-order reference shows it nil), so TR-BDF2's residual follows its tolerance.
    assert!(reference < 1e-10, "Dormand–Prince {reference:e}");
    assert!(
        tight < 1e-6 && loose > 100.0 * tight,
        "TR-BDF2 {tight:e} at 1e-11, {loose:e} at 1e-4"
    );
    // Baumgarte is what holds it down: without stabilisation the same run drifts far more.
    assert!(none > 100.0 * tight, "unstabilised {none:e} vs Baumgarte {tight:e}");
    // At the paper's tolerance the drift stays below a millimetre (the fingers are 0.1 m).
    assert!(loose < 1e-3, "at the paper's tolerance: {loose:e} m");
}
