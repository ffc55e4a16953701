//! `[timing]`: the control period, the duration, the integrator and the stabilization.

use handsim_plant::{IntegratorSpec, SolverSpec, Stabilization};
use serde::Deserialize;

use crate::SpecError;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
enum IntegratorKind {
    #[default]
    Rk4,
    Adaptive,
    Trbdf2,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
enum StabilizationKind {
    #[default]
    Projection,
    Baumgarte,
    None,
}

/// `[timing]` as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingFile {
    control_period_s: f64,
    duration_s: f64,
    #[serde(default)]
    integrator: IntegratorKind,
    #[serde(default)]
    substeps: Option<u32>,
    #[serde(default)]
    relative_tolerance: Option<f64>,
    #[serde(default)]
    absolute_tolerance: Option<f64>,
    #[serde(default)]
    stabilization: StabilizationKind,
    #[serde(default)]
    baumgarte_alpha_per_s: Option<f64>,
    #[serde(default)]
    baumgarte_beta_per_s: Option<f64>,
    /// Lifts [`MAX_STEPS`] and [`MAX_SUBSTEPS`] (a run of hours, or an expensive integration, on purpose).
    #[serde(default)]
    long_run: bool,
}

/// The most control steps a scenario may ask for without `long_run = true` (10⁷: 2.8 h at 1 ms,
/// a trajectory of gigabytes): beyond it a typo in `duration_s` would run for days.
pub const MAX_STEPS: u64 = 10_000_000;
/// The most RK4 substeps per control period without `long_run = true`.
pub const MAX_SUBSTEPS: u32 = 1_000;

/// Default relative tolerance of the adaptive integrator.
pub const DEFAULT_RELATIVE_TOLERANCE: f64 = 1e-9;
/// Default absolute tolerance of the adaptive integrator.
pub const DEFAULT_ABSOLUTE_TOLERANCE: f64 = 1e-12;
/// Default relative tolerance of TR-BDF2: Matlab's `ode23tb` default.
pub const DEFAULT_TRBDF2_RELATIVE_TOLERANCE: f64 = 1e-3;
/// Default absolute tolerance of TR-BDF2: Matlab's `ode23tb` default.
pub const DEFAULT_TRBDF2_ABSOLUTE_TOLERANCE: f64 = 1e-6;

/// `[timing]`, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Control period (zero-order hold of the torques), a whole number of nanoseconds ≥ 1.
    pub control_period_ns: u64,
    /// Duration as written.
    pub duration_s: f64,
    /// `round(duration_s / control_period_s)` control steps, at least 1.
    pub steps: u64,
    pub solver: SolverSpec,
}

impl Timing {
    /// Simulation time at the end of the run (`steps · control_period_ns`).
    pub fn end_ns(&self) -> u64 {
        self.steps * self.control_period_ns
    }

    pub fn control_period_s(&self) -> f64 {
        self.control_period_ns as f64 / 1e9
    }
}

pub(crate) fn positive(key: &str, value: f64) -> Result<f64, SpecError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(SpecError::NotPositive { key: key.into(), value })
    }
}

pub(crate) fn finite(key: &str, value: f64) -> Result<f64, SpecError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(SpecError::NotFinite { key: key.into(), value })
    }
}

pub fn validate_timing(t: &TimingFile) -> Result<Timing, SpecError> {
    let period_s = positive("timing.control_period_s", t.control_period_s)?;
    let ns = period_s * 1e9;
    if ns.round() < 1.0 {
        return Err(SpecError::PeriodBelowNs { value: period_s });
    }
    // Sub-picosecond slack absorbs the decimal-to-binary rounding of e.g. 0.001.
    if (ns - ns.round()).abs() > 1e-3 {
        return Err(SpecError::PeriodNotWholeNs { value: period_s, ns });
    }
    let control_period_ns = ns.round() as u64;
    let duration_s = positive("timing.duration_s", t.duration_s)?;
    let steps = (duration_s * 1e9 / control_period_ns as f64).round();
    if steps < 1.0 {
        return Err(SpecError::NoSteps { duration_s, period_s });
    }
    if !t.long_run && steps > MAX_STEPS as f64 {
        return Err(SpecError::TooLong {
            key: "timing.duration_s",
            value: duration_s,
            count: steps,
            what: "control steps",
            limit: MAX_STEPS,
        });
    }
    // Simulation time is counted in u64 nanoseconds: the end of the run must be one.
    let steps = steps as u64; // saturates: an f64 past u64::MAX fails the check below
    if steps.checked_mul(control_period_ns).is_none() || steps == u64::MAX {
        return Err(SpecError::EndOverflows { duration_s });
    }

    let not_applicable = |key: &str, applies, chosen| SpecError::NotApplicable {
        key: format!("timing.{key}"),
        applies,
        chosen,
    };
    let integrator = match t.integrator {
        IntegratorKind::Rk4 => {
            for (key, given) in [
                ("relative_tolerance", t.relative_tolerance.is_some()),
                ("absolute_tolerance", t.absolute_tolerance.is_some()),
            ] {
                if given {
                    return Err(not_applicable(
                        key,
                        "integrator = \"adaptive\" or \"trbdf2\"",
                        "integrator = \"rk4\"",
                    ));
                }
            }
            let substeps = t.substeps.unwrap_or(1);
            if substeps == 0 {
                return Err(SpecError::ZeroSubsteps);
            }
            if !t.long_run && substeps > MAX_SUBSTEPS {
                return Err(SpecError::TooLong {
                    key: "timing.substeps",
                    value: substeps.into(),
                    count: substeps.into(),
                    what: "substeps per control period",
                    limit: MAX_SUBSTEPS.into(),
                });
            }
            IntegratorSpec::Rk4 { substeps }
        }
        kind @ (IntegratorKind::Adaptive | IntegratorKind::Trbdf2) => {
            let (chosen, default_relative, default_absolute) = if kind == IntegratorKind::Adaptive {
                (
                    "integrator = \"adaptive\"",
                    DEFAULT_RELATIVE_TOLERANCE,
                    DEFAULT_ABSOLUTE_TOLERANCE,
                )
            } else {
                (
                    "integrator = \"trbdf2\"",
                    DEFAULT_TRBDF2_RELATIVE_TOLERANCE,
                    DEFAULT_TRBDF2_ABSOLUTE_TOLERANCE,
                )
            };
            if t.substeps.is_some() {
                return Err(not_applicable("substeps", "integrator = \"rk4\"", chosen));
            }
            let relative_tolerance = positive(
                "timing.relative_tolerance",
                t.relative_tolerance.unwrap_or(default_relative),
            )?;
            let absolute_tolerance = positive(
                "timing.absolute_tolerance",
                t.absolute_tolerance.unwrap_or(default_absolute),
            )?;
            if kind == IntegratorKind::Adaptive {
                IntegratorSpec::Adaptive {
                    relative_tolerance,
                    absolute_tolerance,
                }
            } else {
                IntegratorSpec::TrBdf2 {
                    relative_tolerance,
                    absolute_tolerance,
                }
            }
        }
    };
    let stabilization = match t.stabilization {
        StabilizationKind::Baumgarte => {
            let get = |key: &str, v: Option<f64>| match v {
                Some(v) => positive(&format!("timing.{key}"), v),
                None => Err(SpecError::MissingBaumgarte {
                    key: format!("timing.{key}"),
                }),
            };
            Stabilization::Baumgarte {
                alpha_per_s: get("baumgarte_alpha_per_s", t.baumgarte_alpha_per_s)?,
                beta_per_s: get("baumgarte_beta_per_s", t.baumgarte_beta_per_s)?,
            }
        }
        kind => {
            let chosen = if kind == StabilizationKind::None {
                "stabilization = \"none\""
            } else {
                "stabilization = \"projection\""
            };
            for (key, given) in [
                ("baumgarte_alpha_per_s", t.baumgarte_alpha_per_s.is_some()),
                ("baumgarte_beta_per_s", t.baumgarte_beta_per_s.is_some()),
            ] {
                if given {
                    return Err(not_applicable(key, "stabilization = \"baumgarte\"", chosen));
                }
            }
            if kind == StabilizationKind::None {
                Stabilization::None
            } else {
                Stabilization::Projection
            }
        }
    };
    Ok(Timing {
        control_period_ns,
        duration_s,
        steps,
        solver: SolverSpec {
            integrator,
            stabilization,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn timing(extra: &str) -> Result<Timing, SpecError> {
        let src = format!("control_period_s = 0.001\nduration_s = 0.5\n{extra}");
        validate_timing(&toml::from_str(&src).unwrap())
    }

    #[test]
    fn timing_defaults_and_conversion() {
        let t = timing("").unwrap();
        assert_eq!(t.control_period_ns, 1_000_000);
        assert_eq!(t.steps, 500);
        assert_eq!(t.solver, SolverSpec::default());
        let t = timing("integrator = \"adaptive\"\nstabilization = \"baumgarte\"\nbaumgarte_alpha_per_s = 5.0\nbaumgarte_beta_per_s = 7.0").unwrap();
        assert_eq!(
            t.solver.integrator,
            IntegratorSpec::Adaptive {
                relative_tolerance: 1e-9,
                absolute_tolerance: 1e-12
            }
        );
        assert_eq!(
            t.solver.stabilization,
            Stabilization::Baumgarte {
                alpha_per_s: 5.0,
                beta_per_s: 7.0
            }
        );
    }

    #[test]
    fn trbdf2_takes_the_tolerance_keys_with_ode23tb_defaults() {
        assert_eq!(
            timing("integrator = \"trbdf2\"").unwrap().solver.integrator,
            IntegratorSpec::TrBdf2 {
                relative_tolerance: 1e-3,
                absolute_tolerance: 1e-6
            }
        );
        assert_eq!(
            timing("integrator = \"trbdf2\"\nabsolute_tolerance = 1e-4\nrelative_tolerance = 1e-5")
                .unwrap()
                .solver
                .integrator,
            IntegratorSpec::TrBdf2 {
                relative_tolerance: 1e-5,
                absolute_tolerance: 1e-4
            }
        );
        assert!(matches!(
            timing("integrator = \"trbdf2\"\nabsolute_tolerance = -1.0"),
            Err(SpecError::NotPositive { key, value }) if key == "timing.absolute_tolerance" && value == -1.0
        ));
    }

    #[test]
    fn runs_past_the_limits_need_long_run_and_an_end_that_fits_in_nanoseconds() {
        let too_long = |e: Result<Timing, SpecError>, key: &str| {
            assert!(
                matches!(&e, Err(SpecError::TooLong { key: k, .. }) if *k == key),
                "{e:?}"
            );
            let message = e.unwrap_err().to_string();
            assert!(message.contains("long_run = true"), "{message}");
        };
        let src =
            |duration_s: &str, extra: &str| format!("control_period_s = 0.001\nduration_s = {duration_s}\n{extra}");
        let parse = |src: String| validate_timing(&toml::from_str(&src).unwrap());
        // 10⁷ steps pass, one more does not.
        assert_eq!(parse(src("1e4", "")).unwrap().steps, MAX_STEPS);
        too_long(parse(src("10000.001", "")), "timing.duration_s");
        too_long(parse(src("1e12", "")), "timing.duration_s");
        too_long(timing("substeps = 1000000000"), "timing.substeps");
        assert_eq!(
            timing("substeps = 1000").unwrap().solver.integrator,
            IntegratorSpec::Rk4 { substeps: 1000 }
        );
        // Lifted: a day at 1 ms and 10⁹ substeps are accepted as asked.
        assert_eq!(parse(src("86400", "long_run = true")).unwrap().steps, 86_400_000);
        assert_eq!(
            timing("substeps = 1000000000\nlong_run = true")
                .unwrap()
                .solver
                .integrator,
            IntegratorSpec::Rk4 {
                substeps: 1_000_000_000
            }
        );
        // Never past u64 nanoseconds (1.8e19 ns ≈ 585 years), lifted or not.
        for d in ["1e12", "1e300"] {
            assert!(
                matches!(parse(src(d, "long_run = true")), Err(SpecError::EndOverflows { .. })),
                "duration_s = {d}"
            );
        }
    }

    #[test]
    fn timing_rejects_what_does_not_apply() {
        assert!(matches!(timing("substeps = 0"), Err(SpecError::ZeroSubsteps)));
        assert!(matches!(
            timing("relative_tolerance = 1e-6"),
            Err(SpecError::NotApplicable { key, .. }) if key == "timing.relative_tolerance"
        ));
        for integrator in ["adaptive", "trbdf2"] {
            assert!(matches!(
                timing(&format!("integrator = \"{integrator}\"\nsubsteps = 2")),
                Err(SpecError::NotApplicable { key, chosen, .. })
                    if key == "timing.substeps" && chosen.contains(integrator)
            ));
        }
        assert!(matches!(
            timing("stabilization = \"baumgarte\"\nbaumgarte_alpha_per_s = 1.0"),
            Err(SpecError::MissingBaumgarte { key }) if key == "timing.baumgarte_beta_per_s"
        ));
        let src = "control_period_s = 1.5e-9\nduration_s = 1.0";
        assert!(matches!(
            validate_timing(&toml::from_str(src).unwrap()),
            Err(SpecError::PeriodNotWholeNs { .. })
        ));
        let src = "control_period_s = 1e-10\nduration_s = 1.0";
        assert!(matches!(
            validate_timing(&toml::from_str(src).unwrap()),
            Err(SpecError::PeriodBelowNs { .. })
        ));
    }
}
