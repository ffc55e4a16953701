//! Runge–Kutta schemes over a state vector `y` with derivative `f(y)` (autonomous: the torques
//! are held over a control period, so time does not appear): explicit RK4 and Dormand–Prince
//! 5(4), and the implicit TR-BDF2 ([`trbdf2`]); the two embedded pairs share the step-size
//! control of [`adaptive_period`].

use nalgebra::DVector;

mod trbdf2;
pub use trbdf2::TrBdf2;

/// Stage buffers of RK4, kept between steps so that a step allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct Rk4 {
    k: [DVector<f64>; 4],
    stage: DVector<f64>,
}

impl Rk4 {
    /// `y` ⇒ `y` one classical RK4 step of size `h` later. `f(y, out)` writes the derivative.
    pub fn step<E>(
        &mut self,
        y: &mut DVector<f64>,
        h: f64,
        f: &mut impl FnMut(&DVector<f64>, &mut DVector<f64>) -> Result<(), E>,
    ) -> Result<(), E> {
        let n = y.len();
        if self.stage.len() != n {
            self.stage = DVector::zeros(n);
            self.k = std::array::from_fn(|_| DVector::zeros(n));
        }
        let [k1, k2, k3, k4] = &mut self.k;
        f(y, k1)?;
        stage_state(&mut self.stage, y, 0.5 * h, k1);
        f(&self.stage, k2)?;
        stage_state(&mut self.stage, y, 0.5 * h, k2);
        f(&self.stage, k3)?;
        stage_state(&mut self.stage, y, h, k3);
        f(&self.stage, k4)?;
        for (i, y_i) in y.as_mut_slice().iter_mut().enumerate() {
            *y_i += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        Ok(())
    }
}

/// `y, h, k ⇒ stage = y + h·k`.
fn stage_state(stage: &mut DVector<f64>, y: &DVector<f64>, h: f64, k: &DVector<f64>) {
    for ((s, y), k) in stage.as_mut_slice().iter_mut().zip(y.as_slice()).zip(k.as_slice()) {
        *s = h * k + y;
    }
}

// Dormand–Prince 5(4) tableau (Hairer, Nørsett & Wanner, Solving ODEs I, Table 5.2); the nodes
// c_i are not needed because the system is autonomous over a control period.
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// Differences between the 5th- and 4th-order weights (error estimate).
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// Stage buffers of the Dormand–Prince pair, kept between attempts so that an attempt
/// allocates only its solution.
#[derive(Debug, Clone, Default)]
pub struct Dopri5 {
    k: [DVector<f64>; 7],
    stage: DVector<f64>,
}

impl Dopri5 {
    /// One attempt of size `h` from `y` ⇒ the 5th-order solution and the scaled error norm
    /// (accept when ≤ 1). `f(y, out)` writes the derivative.
    pub fn attempt<E>(
        &mut self,
        y: &DVector<f64>,
        h: f64,
        relative_tolerance: f64,
        absolute_tolerance: f64,
        f: &mut impl FnMut(&DVector<f64>, &mut DVector<f64>) -> Result<(), E>,
    ) -> Result<(DVector<f64>, f64), E> {
        let n = y.len();
        if self.stage.len() != n {
            self.stage = DVector::zeros(n);
            self.k = std::array::from_fn(|_| DVector::zeros(n));
        }
        let [k1, k2, k3, k4, k5, k6, k7] = &mut self.k;
        let stage = &mut self.stage;
        f(y, k1)?;
        offset_state(stage, y, h, |i| A21 * k1[i]);
        f(stage, k2)?;
        offset_state(stage, y, h, |i| A31 * k1[i] + A32 * k2[i]);
        f(stage, k3)?;
        offset_state(stage, y, h, |i| A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        f(stage, k4)?;
        offset_state(stage, y, h, |i| A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        f(stage, k5)?;
        offset_state(stage, y, h, |i| {
            A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]
        });
        f(stage, k6)?;
        let mut y5 = DVector::zeros(n);
        offset_state(&mut y5, y, h, |i| {
            B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]
        });
        f(&y5, k7)?;
        let sum: f64 = (0..n)
            .map(|i| {
                let e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
                let scale = absolute_tolerance + relative_tolerance * y[i].abs().max(y5[i].abs());
                (e / scale).powi(2)
            })
            .sum();
        Ok((y5, (sum / n as f64).sqrt()))
    }
}

/// `y, h` and an increment per component ⇒ `out = y + h·increment`.
fn offset_state(out: &mut DVector<f64>, y: &DVector<f64>, h: f64, increment: impl Fn(usize) -> f64) {
    for (i, (out_i, y_i)) in out.as_mut_slice().iter_mut().zip(y.as_slice()).enumerate() {
        *out_i = y_i + h * increment(i);
    }
}

/// The embedded pairs [`adaptive_period`] can drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pair {
    /// [`Dopri5`]: explicit, error O(h⁵).
    DormandPrince,
    /// [`TrBdf2`]: implicit (stiff problems), error O(h³).
    TrBdf2,
}

impl Pair {
    /// The exponent of the step-size update: 1 / (order of the local error estimate).
    fn error_exponent(self) -> f64 {
        match self {
            Pair::DormandPrince => 1.0 / 5.0,
            Pair::TrBdf2 => 1.0 / 3.0,
        }
    }
}

/// An embedded pair and its tolerances: what an adaptive integrator spec says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmbeddedSpec {
    pub pair: Pair,
    pub relative_tolerance: f64,
    pub absolute_tolerance: f64,
}

/// The buffers of every embedded pair, so that a plant holds one field whichever it runs.
#[derive(Debug, Clone, Default)]
pub struct Embedded {
    dopri5: Dopri5,
    trbdf2: TrBdf2,
}

impl Embedded {
    /// One attempt of `spec`'s pair of size `h` from `y` ⇒ candidate, scaled error norm.
    pub fn attempt<E>(
        &mut self,
        spec: EmbeddedSpec,
        y: &DVector<f64>,
        h: f64,
        f: &mut impl FnMut(&DVector<f64>, &mut DVector<f64>) -> Result<(), E>,
    ) -> Result<(DVector<f64>, f64), E> {
        let EmbeddedSpec {
            pair,
            relative_tolerance,
            absolute_tolerance,
        } = spec;
        match pair {
            Pair::DormandPrince => self.dopri5.attempt(y, h, relative_tolerance, absolute_tolerance, f),
            Pair::TrBdf2 => self.trbdf2.attempt(y, h, relative_tolerance, absolute_tolerance, f),
        }
    }
}

/// A system that [`adaptive_period`] integrates over one control period.
pub trait AdaptiveSystem {
    type Error;
    /// The pair its attempts use (it sets the step-size update).
    fn pair(&self) -> Pair;
    /// One attempt of size `h` from the current state ⇒ candidate, error norm.
    fn attempt(&mut self, h: f64) -> Result<(DVector<f64>, f64), Self::Error>;
    /// An accepted candidate `h` ahead ⇒ the current state (projection, contact set, …);
    /// returns the time actually advanced (less than `h` when an event cut the step short).
    fn accept(&mut self, next: DVector<f64>, h: f64) -> Result<f64, Self::Error>;
    /// The last accepted step size, kept across periods (≤ 0: none yet).
    fn step_s(&mut self) -> &mut f64;
    /// The error of a step size that fell below `dt_s · 1e-12`.
    fn underflow(&self, step_s: f64) -> Self::Error;
}

/// Current state, `dt_s` ⇒ the state `dt_s` later, in adaptive steps (the first one a tenth of
/// the period when there is no previous step size).
pub fn adaptive_period<S: AdaptiveSystem>(system: &mut S, dt_s: f64) -> Result<(), S::Error> {
    let mut done_s = 0.0;
    if *system.step_s() <= 0.0 {
        *system.step_s() = dt_s * 0.1;
    }
    while dt_s - done_s > dt_s * 1e-12 {
        let step_s = *system.step_s();
        let h = step_s.min(dt_s - done_s);
        let (next, err) = system.attempt(h)?;
        let proposal = next_step_size(h, err, system.pair().error_exponent());
        if err <= 1.0 {
            done_s += system.accept(next, h)?;
            // Clipping to the period end must not shrink the step for the next period.
            if h == step_s || proposal > step_s {
                *system.step_s() = proposal;
            }
        } else {
            *system.step_s() = proposal;
            if proposal < dt_s * 1e-12 {
                return Err(system.underflow(proposal));
            }
        }
    }
    Ok(())
}

/// Step-size update after an attempt with error norm `err` (`∞`: a failed attempt, the
/// largest cut), for a local error of order `1/exponent`.
fn next_step_size(h: f64, err: f64, exponent: f64) -> f64 {
    let factor = if err == 0.0 {
        5.0
    } else {
        (0.9 * err.powf(-exponent)).clamp(0.2, 5.0)
    };
    h * factor
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y' = −y: RK4's local error is O(h⁵), so its global error falls 16× per halving.
    #[test]
    fn rk4_is_fourth_order() {
        let mut f = |y: &DVector<f64>, out: &mut DVector<f64>| -> Result<(), ()> {
            out.copy_from(&-y);
            Ok(())
        };
        let mut rk4 = Rk4::default();
        let mut err = |steps: usize| {
            let h = 1.0 / steps as f64;
            let mut y = DVector::from_element(1, 1.0);
            for _ in 0..steps {
                rk4.step(&mut y, h, &mut f).unwrap();
            }
            (y[0] - (-1.0f64).exp()).abs()
        };
        let ratio = err(20) / err(40);
        assert!((ratio - 16.0).abs() < 0.5, "ratio {ratio}");
    }

    /// The embedded pair's 5th-order solution on y' = −y matches exp(−h) to O(h⁶).
    #[test]
    fn dopri5_accuracy_and_error_estimate() {
        let mut f = |y: &DVector<f64>, out: &mut DVector<f64>| -> Result<(), ()> {
            out.copy_from(&-y);
            Ok(())
        };
        let y = DVector::from_element(1, 1.0);
        let mut dopri5 = Dopri5::default();
        let (y5, err) = dopri5.attempt(&y, 0.1, 1e-12, 1e-12, &mut f).unwrap();
        assert!((y5[0] - (-0.1f64).exp()).abs() < 1e-9);
        assert!(
            err > 1.0,
            "an h = 0.1 step must be rejected at 1e-12 tolerance, err {err}"
        );
        let (_, err_small) = dopri5.attempt(&y, 1e-3, 1e-12, 1e-12, &mut f).unwrap();
        assert!(err_small < 1.0, "err {err_small}");
    }
}
