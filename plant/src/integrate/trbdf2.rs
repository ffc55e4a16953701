//! TR-BDF2, the one-step method of Matlab's `ode23tb` (Bank et al. 1985; Hosea & Shampine,
//! "Analysis and implementation of TR-BDF2", Appl. Numer. Math. 20, 1996), over an autonomous
//! `y' = f(y)`.
//!
//! One step of size `h` from `y_n`, with `γ = 2 − √2` and `d = γ/2`:
//! 1. trapezoidal stage to `t_n + γh`: `z = y_n + d·h·(f(y_n) + f(z))`;
//! 2. BDF2 stage through `y_n`, `z` to `t_n + h`:
//!    `y_{n+1} − d·h·f(y_{n+1}) = (z − (1 − γ)²·y_n) / (γ·(2 − γ))`
//!    (the same `d` on both stages: one iteration matrix `I − d·h·J`).
//!
//! The local error estimate is the leading term `h·Σ b̃_i·f_i` of the embedded third-order
//! formula (`b̃ = ((1 − √2)/3, 1/3, (√2 − 2)/3)` on `f(y_n)`, `f(z)`, `f(y_{n+1})`: weights
//! that annihilate `y'` and `y''` and leave `(4 − 3√2)/6·h³·y'''`, the method's error
//! constant), filtered through `(I − d·h·J)⁻¹` so that stiff components do not inflate it
//! (Shampine's device, as `ode23tb`). It is measured in `ode23tb`'s norm: the largest
//! `|e_i| / max(rtol·max(|y_n,i|, |y_{n+1},i|), atol)`, so an accepted step (norm ≤ 1) has every
//! component within its relative or absolute tolerance.
//!
//! Both stages are solved by simplified Newton iterations with a finite-difference Jacobian
//! of `f`, kept across steps as `ode23tb` does: it is recomputed only when an iteration fails
//! to converge with a Jacobian that is not from the current step's start; a failure with a
//! fresh Jacobian rejects the step.

use nalgebra::{DMatrix, DVector, LU};

/// `γ = 2 − √2`: the trapezoidal stage's fraction of the step (L-stability, equal diagonals).
const GAMMA: f64 = 2.0 - std::f64::consts::SQRT_2;
/// `d = γ/2`: the implicit coefficient of both stages.
const D: f64 = GAMMA / 2.0;
/// Error-estimate weights on `f(y_n)`, `f(z)`, `f(y_{n+1})`.
const E0: f64 = (1.0 - std::f64::consts::SQRT_2) / 3.0;
const E1: f64 = 1.0 / 3.0;
const E2: f64 = (std::f64::consts::SQRT_2 - 2.0) / 3.0;
/// Newton iterations per stage before the iteration counts as failed (`ode23tb`'s `maxit`).
const NEWTON_ITERATIONS: usize = 5;
/// A stage is converged when its estimated remaining error is below this fraction of the
/// tolerance (in the error norm), so that Newton's error is well below the step's.
const NEWTON_TOLERANCE: f64 = 0.03;
/// An iteration contracting slower than this diverges, or converges too slowly to be worth it.
const NEWTON_MAX_RATE: f64 = 0.9;

/// Jacobian, iteration matrix and stage buffers, kept between attempts and steps.
#[derive(Debug, Clone, Default)]
pub struct TrBdf2 {
    /// `∂f/∂y` by forward differences, at `jacobian_at`.
    jacobian: DMatrix<f64>,
    /// The state the Jacobian was taken at (its current step's start while it is fresh).
    jacobian_at: DVector<f64>,
    /// `d·h` and the LU factors of `I − d·h·J` for it.
    iteration: Option<(f64, LU<f64, nalgebra::Dyn, nalgebra::Dyn>)>,
    f_start: DVector<f64>,
    f_stage: DVector<f64>,
    residual: DVector<f64>,
    /// Derivative evaluations (Jacobians' included) and Jacobians so far: the method's cost.
    pub evaluations: u64,
    pub jacobians: u64,
}

/// The weighted max norm of `v`: `max |v_i| / max(rtol·max(|a_i|, |b_i|), atol)`.
fn scaled_norm(v: &DVector<f64>, a: &DVector<f64>, b: &DVector<f64>, rtol: f64, atol: f64) -> f64 {
    v.iter()
        .zip(a.iter().zip(b.iter()))
        .map(|(v, (a, b))| v.abs() / (rtol * a.abs().max(b.abs())).max(atol))
        .fold(0.0, f64::max)
}

/// How a stage's Newton iteration ended.
enum Newton {
    Converged,
    Failed,
}

impl TrBdf2 {
    /// One attempt of size `h` from `y` ⇒ the solution at `t + h` and the scaled error norm
    /// (accept when ≤ 1; `∞` when Newton failed with a fresh Jacobian, so that the caller
    /// shrinks the step). `f(y, out)` writes the derivative.
    pub fn attempt<E>(
        &mut self,
        y: &DVector<f64>,
        h: f64,
        relative_tolerance: f64,
        absolute_tolerance: f64,
        f: &mut impl FnMut(&DVector<f64>, &mut DVector<f64>) -> Result<(), E>,
    ) -> Result<(DVector<f64>, f64), E> {
        let n = y.len();
        let (rtol, atol) = (relative_tolerance, absolute_tolerance);
        if self.f_start.len() != n {
            *self = Self {
                f_start: DVector::zeros(n),
                f_stage: DVector::zeros(n),
                residual: DVector::zeros(n),
                ..Self::default()
            };
        }
        let mut f_start = std::mem::take(&mut self.f_start);
        f(y, &mut f_start)?;
        self.evaluations += 1;
        if self.jacobian.nrows() != n {
            self.update_jacobian(y, &f_start, rtol, atol, f)?;
        }
        let result = loop {
            let fresh = self.jacobian_at == *y;
            let dh = D * h;
            if self.iteration.as_ref().is_none_or(|(at, _)| *at != dh) {
                let matrix = DMatrix::identity(n, n) - &self.jacobian * dh;
                self.iteration = Some((dh, matrix.lu()));
            }
            // Trapezoidal stage: z − d·h·f(z) = y + d·h·f(y), from the explicit Euler guess.
            let rhs_z = y + &f_start * dh;
            let mut z = y + &f_start * (GAMMA * h);
            let stage = match self.newton(&mut z, &rhs_z, dh, y, rtol, atol, f)? {
                Newton::Failed => None,
                Newton::Converged => {
                    // The stage derivatives from the stage equations themselves (consistent
                    // with the solved values, no extra evaluation).
                    let f_z = (&z - &rhs_z) / dh;
                    // BDF2 stage, from the linear extrapolation of y and z to t + h.
                    let rhs_y = (&z - y * (1.0 - GAMMA).powi(2)) / (GAMMA * (2.0 - GAMMA));
                    let mut y1 = y + (&z - y) / GAMMA;
                    match self.newton(&mut y1, &rhs_y, dh, y, rtol, atol, f)? {
                        Newton::Failed => None,
                        Newton::Converged => {
                            let f_end = (&y1 - rhs_y) / dh;
                            Some((y1, f_z, f_end))
                        }
                    }
                }
            };
            match stage {
                Some((y1, f_z, f_end)) => {
                    let estimate = (&f_start * E0 + &f_z * E1 + &f_end * E2) * h;
                    let err = self
                        .solve(estimate)
                        .map_or(f64::INFINITY, |filtered| scaled_norm(&filtered, y, &y1, rtol, atol));
                    break (y1, err);
                }
                None if !fresh => self.update_jacobian(y, &f_start, rtol, atol, f)?,
                None => break (y.clone(), f64::INFINITY),
            }
        };
        self.f_start = f_start;
        Ok(result)
    }

    /// `(I − d·h·J)⁻¹·v` with the factors of the current `d·h`; `None` when singular.
    fn solve(&self, mut v: DVector<f64>) -> Option<DVector<f64>> {
        let (_, lu) = self.iteration.as_ref()?;
        lu.solve_mut(&mut v).then_some(v)
    }

    /// Simplified Newton on `x − d·h·f(x) = rhs` from the guess in `x`.
    #[allow(clippy::too_many_arguments)]
    fn newton<E>(
        &mut self,
        x: &mut DVector<f64>,
        rhs: &DVector<f64>,
        dh: f64,
        y: &DVector<f64>,
        rtol: f64,
        atol: f64,
        f: &mut impl FnMut(&DVector<f64>, &mut DVector<f64>) -> Result<(), E>,
    ) -> Result<Newton, E> {
        let mut previous_norm = f64::INFINITY;
        for iteration in 0..NEWTON_ITERATIONS {
            let mut f_x = std::mem::take(&mut self.f_stage);
            let evaluated = f(x, &mut f_x);
            self.evaluations += 1;
            self.f_stage = f_x;
            evaluated?;
            // residual = rhs − x + d·h·f(x); the correction solves (I − d·h·J)·Δ = residual.
            self.residual.copy_from(rhs);
            self.residual -= &*x;
            self.residual.axpy(dh, &self.f_stage, 1.0);
            let Some(correction) = self
                .solve(self.residual.clone())
                .filter(|c| c.iter().all(|v| v.is_finite()))
            else {
                return Ok(Newton::Failed);
            };
            *x += &correction;
            let norm = scaled_norm(&correction, y, x, rtol, atol);
            if norm == 0.0 {
                return Ok(Newton::Converged);
            }
            let rate = norm / previous_norm;
            if iteration > 0 && rate > NEWTON_MAX_RATE {
                return Ok(Newton::Failed);
            }
            // Remaining error of a contraction at `rate`: norm·rate/(1 − rate); before a rate
            // is known, the correction itself.
            let remaining = if iteration > 0 {
                norm * rate / (1.0 - rate)
            } else {
                norm
            };
            if remaining <= NEWTON_TOLERANCE {
                return Ok(Newton::Converged);
            }
            previous_norm = norm;
        }
        Ok(Newton::Failed)
    }

    /// `J = ∂f/∂y` at `y` by forward differences (`f(y)` given), increments
    /// `√ε·max(|y_j|, atol/rtol)`; the iteration matrix is refactored at the next use.
    fn update_jacobian<E>(
        &mut self,
        y: &DVector<f64>,
        f_y: &DVector<f64>,
        rtol: f64,
        atol: f64,
        f: &mut impl FnMut(&DVector<f64>, &mut DVector<f64>) -> Result<(), E>,
    ) -> Result<(), E> {
        let n = y.len();
        let threshold = atol / rtol;
        let mut jacobian = DMatrix::zeros(n, n);
        let mut shifted = y.clone();
        let mut f_shifted = DVector::zeros(n);
        for j in 0..n {
            let increment = f64::EPSILON.sqrt() * y[j].abs().max(threshold);
            // The increment actually represented in floating point.
            shifted[j] = y[j] + increment;
            let increment = shifted[j] - y[j];
            f(&shifted, &mut f_shifted)?;
            self.evaluations += 1;
            jacobian.set_column(j, &((&f_shifted - f_y) / increment));
            shifted[j] = y[j];
        }
        self.jacobian = jacobian;
        self.jacobian_at = y.clone();
        self.jacobians += 1;
        self.iteration = None;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type Rhs = dyn FnMut(&DVector<f64>, &mut DVector<f64>) -> Result<(), ()>;

    /// `y' = λ·y`, one step, tolerances loose enough that Newton's error is nil.
    fn linear_step(lambda: f64, h: f64) -> (f64, f64) {
        let mut f = move |y: &DVector<f64>, out: &mut DVector<f64>| -> Result<(), ()> {
            out[0] = lambda * y[0];
            Ok(())
        };
        let y = DVector::from_element(1, 1.0);
        let (y1, err) = TrBdf2::default().attempt(&y, h, 1e-3, 1e-6, &mut f).unwrap();
        (y1[0], err)
    }

    /// The stability function of TR-BDF2 at `z = λh`, written out independently:
    /// `R(z) = (1 + (1 − √2/2)·z·(√2 − 1)·…)` is messy, so it is composed from the two stages:
    /// trapezoid `r1 = (1 + d z)/(1 − d z)`, BDF2 `(r1 − (1 − γ)²)/(γ(2 − γ))/(1 − d z)`.
    fn stability(z: f64) -> f64 {
        let d = 1.0 - std::f64::consts::SQRT_2 / 2.0;
        let g = 2.0 - std::f64::consts::SQRT_2;
        let r1 = (1.0 + d * z) / (1.0 - d * z);
        (r1 - (1.0 - g).powi(2)) / (g * (2.0 - g)) / (1.0 - d * z)
    }

    #[test]
    fn one_step_on_a_linear_problem_is_the_stability_function() {
        for (lambda, h) in [(-1.0, 0.1), (-1e6, 0.1), (3.0, 0.01)] {
            let (y1, _) = linear_step(lambda, h);
            let expected = stability(lambda * h);
            assert!(
                (y1 - expected).abs() <= 1e-12 * expected.abs().max(1e-12),
                "λh = {}: {y1} vs {expected}",
                lambda * h
            );
        }
    }

    #[test]
    fn l_stable_the_stiff_limit_is_damped() {
        // |R(z)| → 0 as z → −∞ (the trapezoidal rule alone would give −1).
        let (y1, _) = linear_step(-1e12, 1.0);
        assert!(y1.abs() < 1e-6, "R(−1e12) = {y1}");
    }

    #[test]
    fn error_estimate_matches_the_true_local_error_on_a_smooth_problem() {
        // y' = −y, h small: the estimate is the leading term of the local error.
        let h = 1e-2;
        let (y1, err) = linear_step(-1.0, h);
        let true_error = (y1 - (-h).exp()).abs();
        // err is scaled by max(rtol·|y|, atol) = 1e-3 here.
        let estimate = err * 1e-3;
        assert!(
            (estimate / true_error - 1.0).abs() < 0.05,
            "estimate {estimate:e}, true {true_error:e}"
        );
    }

    #[test]
    fn a_jacobian_kept_across_steps_still_converges_on_a_nonlinear_problem() {
        // y' = −y³ is nonlinear: the first step's Jacobian is stale at every later start, and
        // the simplified Newton iteration still converges with it (or refreshes it).
        let mut f: Box<Rhs> = Box::new(|y, out| {
            out[0] = -y[0].powi(3);
            Ok(())
        });
        let mut method = TrBdf2::default();
        let mut y = DVector::from_element(1, 1.0);
        let h = 0.05;
        for _ in 0..20 {
            let (next, err) = method.attempt(&y, h, 1e-3, 1e-6, &mut f).unwrap();
            assert!(err.is_finite());
            y = next;
        }
        // Exact: y = 1/√(1 + 2t); the error of order 2 at h = 0.05 is ~h²/10.
        let exact = 1.0 / (1.0f64 + 2.0).sqrt();
        assert!((y[0] - exact).abs() < 3e-4, "{} vs {exact}", y[0]);
        assert!(method.jacobians < 20, "{} Jacobians for 20 steps", method.jacobians);
    }

    #[test]
    fn a_derivative_error_is_passed_on() {
        let mut f = |_: &DVector<f64>, _: &mut DVector<f64>| -> Result<(), &'static str> { Err("singular") };
        let y = DVector::from_element(2, 1.0);
        assert_eq!(
            TrBdf2::default().attempt(&y, 0.1, 1e-3, 1e-6, &mut f).unwrap_err(),
            "singular"
        );
    }
}
