//! Evaluation of `[[expect]]` entries, streaming: each criterion is a [`Tracker`] fed every
//! recorded sample `(time, value)` of its signal, so nothing but the worst sample is kept.
//!
//! An entry declares its outcome: `outcome = "pass"` (the default: its bounds hold) or
//! `outcome = "deviates"` with a `deviation` note (its bounds do not hold, e.g. because the
//! scenario reproduces an idealised plant that does something physically impossible). Each
//! criterion's result is an [`Outcome`]: PASS (declared `pass`, bound met), DEVIATES (declared
//! `deviates`, and the entry's bounds are indeed not all met) or FAIL (not as declared: a
//! `pass` bound not met, a `deviates` entry whose bounds are all met — a stale declaration —
//! or a `deviates` entry that could not be judged). A scenario passes iff no result is FAIL.

use serde::{Deserialize, Serialize};

use crate::timing::{finite, positive, Timing};
use crate::SpecError;

/// One `[[expect]]` entry as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectFile {
    signal: String,
    #[serde(default)]
    minus: Option<String>,
    #[serde(default)]
    from_s: Option<f64>,
    #[serde(default)]
    to_s: Option<f64>,
    #[serde(default)]
    min: Option<f64>,
    #[serde(default)]
    max: Option<f64>,
    #[serde(default)]
    max_abs: Option<f64>,
    #[serde(default)]
    decay_factor: Option<f64>,
    /// Half-width of the band `|x| ≤ band` of `settles_within_s`, `settles_before` and
    /// `outside_until_s`.
    #[serde(default)]
    band: Option<f64>,
    #[serde(default)]
    settles_within_s: Option<f64>,
    /// The last entry into the band comes later than this ("slower than").
    #[serde(default)]
    settles_after_s: Option<f64>,
    /// Another column that must settle later than this one (into `other_band`, default `band`).
    #[serde(default)]
    settles_before: Option<String>,
    #[serde(default)]
    other_band: Option<f64>,
    /// A column subtracted from the `settles_before` column (as `minus` is from `signal`).
    #[serde(default)]
    other_minus: Option<String>,
    /// Least rate (1/s) of the exponential fitted to `|x|` over the window.
    #[serde(default)]
    rate_at_least: Option<f64>,
    /// Simulation time (s) until which the signal stays outside the band.
    #[serde(default)]
    outside_until_s: Option<f64>,
    #[serde(default)]
    monotone: Option<Direction>,
    #[serde(default)]
    note: Option<String>,
    /// A sentence of a paper that this entry checks, quoted (with `source`).
    #[serde(default)]
    claim: Option<String>,
    /// Where the claim is: paper, section, figure or equation.
    #[serde(default)]
    source: Option<String>,
    /// The entry guards handsim's own behaviour (a residual, the energy balance, a band centred
    /// on handsim's own output), not a statement of a paper.
    #[serde(default)]
    guard: bool,
    #[serde(default)]
    outcome: DeclaredOutcome,
    #[serde(default)]
    deviation: Option<String>,
}

/// What an `[[expect]]` entry declares about its bounds: its `outcome` key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DeclaredOutcome {
    /// `"pass"` (the default): the bounds hold.
    #[default]
    Pass,
    /// `"deviates"`: the bounds do not hold, for the reason the entry's `deviation` note gives
    /// (e.g. an idealised plant that lets a link pass through the object). The entry is
    /// checked to keep failing its bounds, so that the declaration stays true.
    Deviates,
}

/// What an `[[expect]]` entry stands for.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case", tag = "role")]
pub enum Role {
    /// A physical expectation of the scenario (the default).
    #[default]
    Check,
    /// A sentence of a paper (`claim`, `source`): met, it is REPRODUCED.
    Claim { claim: String, source: String },
    /// handsim's own behaviour (`guard = true`): residuals, energy, bands on its own output.
    Guard,
}

/// The verdict on one criterion of an `[[expect]]` entry, against the entry's declared
/// outcome (`"pass"`, `"fail"`, `"deviates"` in JSON).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Declared `pass`, and the bound is met.
    Pass,
    /// Not as declared: a `pass` entry whose bound is not met; a `deviates` entry whose bounds
    /// are all met (the declaration is stale); or a `deviates` entry that could not be judged
    /// (the run stopped before the window ended, a NaN, no sample in the window).
    Fail,
    /// Declared `deviates`, and the entry's bounds are indeed not all met.
    Deviates,
}

impl Outcome {
    /// `PASS`, `FAIL` or `DEVIATES`, as the reports print it.
    pub fn label(self) -> &'static str {
        match self {
            Outcome::Pass => "PASS",
            Outcome::Fail => "FAIL",
            Outcome::Deviates => "DEVIATES",
        }
    }
}

/// One bound of an [`Expectation`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Criterion {
    /// Every sample in the window is ≥ the bound.
    Min(f64),
    /// Every sample in the window is ≤ the bound.
    Max(f64),
    /// Every sample in the window has |x| ≤ the bound.
    MaxAbs(f64),
    /// `|x(to)| ≤ |x(from)| / factor` (first and last samples of the window).
    DecayFactor(f64),
    /// The signal enters the band `|x| ≤ band` for the last time (it stays in it to the
    /// window's end) at most `within_s` after the window starts.
    SettlesWithin { within_s: f64, band: f64 },
    /// The signal settles into `|x| ≤ band` (as for `SettlesWithin`) more than `after_s`
    /// after the window starts, or never: it is slower than that.
    SettlesAfter { after_s: f64, band: f64 },
    /// The signal settles into `|x| ≤ band` (as for `SettlesWithin`) before the entry's
    /// `settles_before` column settles into `|y| ≤ other_band` (a column that never settles in
    /// the window settles after any that does).
    SettlesBefore { band: f64, other_band: f64 },
    /// The least-squares line through `(t, ln|x|)` over the window falls at least this fast
    /// (1/s): an exponential decay at that rate or faster. The fit's residual is reported.
    RateAtLeast(f64),
    /// No sample from the window's start until `until_s` (simulation time) is inside
    /// `|x| ≤ band`: the signal stays outside it that long ("slower", "only after").
    OutsideUntil { until_s: f64, band: f64 },
    /// Every sample of the window is on the direction's side of the one before (non-strict).
    Monotone(Direction),
}

/// A direction of [`Criterion::Monotone`] (`monotone = "increasing" | "decreasing"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    Increasing,
    Decreasing,
}

impl Criterion {
    /// The key that sets it in `[[expect]]`.
    pub fn key(&self) -> &'static str {
        match self {
            Criterion::Min(_) => "min",
            Criterion::Max(_) => "max",
            Criterion::MaxAbs(_) => "max_abs",
            Criterion::DecayFactor(_) => "decay_factor",
            Criterion::SettlesWithin { .. } => "settles_within_s",
            Criterion::SettlesAfter { .. } => "settles_after_s",
            Criterion::SettlesBefore { .. } => "settles_before",
            Criterion::RateAtLeast(_) => "rate_at_least",
            Criterion::OutsideUntil { .. } => "outside_until_s",
            Criterion::Monotone(_) => "monotone",
        }
    }

    /// The number the criterion compares with (0 for `settles_before`, where this signal's
    /// settling time minus the other's must be negative, and for `monotone`, the largest
    /// step against the direction).
    pub fn bound(&self) -> f64 {
        match *self {
            Criterion::Min(v)
            | Criterion::Max(v)
            | Criterion::MaxAbs(v)
            | Criterion::DecayFactor(v)
            | Criterion::RateAtLeast(v)
            | Criterion::SettlesWithin { within_s: v, .. }
            | Criterion::SettlesAfter { after_s: v, .. }
            | Criterion::OutsideUntil { until_s: v, .. } => v,
            Criterion::SettlesBefore { .. } | Criterion::Monotone(_) => 0.0,
        }
    }
}

/// One `[[expect]]` entry, validated; its window is resolved to simulation time.
#[derive(Debug, Clone, PartialEq)]
pub struct Expectation {
    /// Position in the file's `[[expect]]` list (0-based).
    pub index: usize,
    /// A column of `trajectory.csv`.
    pub signal: String,
    /// Another column subtracted from `signal` (e.g. a plant force minus the controller's
    /// desired value).
    pub minus: Option<String>,
    /// The column of [`Criterion::SettlesBefore`].
    pub settles_before: Option<String>,
    /// A column subtracted from `settles_before`.
    pub other_minus: Option<String>,
    pub from_ns: u64,
    /// Window end (default, or clipped to, the end of the run).
    pub to_ns: u64,
    /// In file order: min, max, max_abs, decay_factor, settles_within_s, settles_before,
    /// rate_at_least, outside_until_s, monotone.
    pub criteria: Vec<Criterion>,
    pub note: Option<String>,
    /// A paper's claim, a guard of handsim's own behaviour, or a check.
    pub role: Role,
    /// `outcome`: whether the bounds are declared to hold.
    pub outcome: DeclaredOutcome,
    /// `deviation`: how and why the result deviates (`Some`, non-empty, iff `outcome` is
    /// [`DeclaredOutcome::Deviates`]).
    pub deviation: Option<String>,
}

/// Every `[[expect]]` entry, validated against the trajectory's `columns`.
pub fn validate_expectations(
    entries: &[ExpectFile],
    timing: &Timing,
    columns: &[String],
) -> Result<Vec<Expectation>, SpecError> {
    entries
        .iter()
        .enumerate()
        .map(|(i, e)| validate_expectation(i, e, timing, columns))
        .collect()
}

/// One `[[expect]]` entry (`index` in the file), validated.
pub fn validate_expectation(
    index: usize,
    e: &ExpectFile,
    timing: &Timing,
    columns: &[String],
) -> Result<Expectation, SpecError> {
    let key = format!("expect[{index}]");
    for (field, name) in [
        ("signal", Some(&e.signal)),
        ("minus", e.minus.as_ref()),
        ("settles_before", e.settles_before.as_ref()),
        ("other_minus", e.other_minus.as_ref()),
    ] {
        let Some(name) = name else { continue };
        if !columns.iter().any(|c| c == name) {
            let close = close_names(name, columns);
            let hint = if close.is_empty() {
                String::new()
            } else {
                format!("; close names: {}", close.join(", "))
            };
            return Err(SpecError::UnknownSignal {
                key: format!("{key}.{field}"),
                signal: name.clone(),
                hint,
            });
        }
    }
    let from_s = finite(&format!("{key}.from_s"), e.from_s.unwrap_or(0.0))?;
    let end_s = timing.end_ns() as f64 / 1e9;
    let to_s = finite(&format!("{key}.to_s"), e.to_s.unwrap_or(end_s))?;
    // Slack of a nanosecond for a duration that is not a multiple of the period.
    let limit_s = timing.duration_s.max(end_s) + 1e-9;
    if from_s < 0.0 || to_s < from_s || to_s > limit_s {
        let bad = if from_s < 0.0 && e.from_s.is_some() {
            "from_s"
        } else {
            "to_s"
        };
        return Err(SpecError::Window {
            key: format!("{key}.{bad}"),
            from_s,
            to_s,
            duration_s: timing.duration_s,
        });
    }
    let mut criteria = Vec::new();
    if let Some(v) = e.min {
        criteria.push(Criterion::Min(finite(&format!("{key}.min"), v)?));
    }
    if let Some(v) = e.max {
        criteria.push(Criterion::Max(finite(&format!("{key}.max"), v)?));
    }
    if let (Some(min), Some(max)) = (e.min, e.max) {
        if min > max {
            return Err(SpecError::MinAboveMax {
                key: format!("{key}.min"),
                min,
                max,
            });
        }
    }
    if let Some(v) = e.max_abs {
        let k = format!("{key}.max_abs");
        if !(v.is_finite() && v >= 0.0) {
            return Err(SpecError::Negative { key: k, value: v });
        }
        criteria.push(Criterion::MaxAbs(v));
    }
    if let Some(v) = e.decay_factor {
        criteria.push(Criterion::DecayFactor(positive(&format!("{key}.decay_factor"), v)?));
        if from_s >= to_s {
            return Err(SpecError::DecayWindow {
                key: format!("{key}.decay_factor"),
            });
        }
    }
    criteria.extend(shape_criteria(&key, e, from_s, to_s)?);
    let role = role(&key, e)?;
    if criteria.is_empty() {
        return Err(SpecError::NoCriterion { key });
    }
    let deviation = match (e.outcome, &e.deviation) {
        (DeclaredOutcome::Pass, None) => None,
        (DeclaredOutcome::Pass, Some(_)) => {
            return Err(SpecError::NotApplicable {
                key: format!("{key}.deviation"),
                applies: "outcome = \"deviates\"",
                chosen: "outcome = \"pass\" (the default)",
            })
        }
        (DeclaredOutcome::Deviates, Some(d)) if !d.trim().is_empty() => Some(d.trim().to_string()),
        (DeclaredOutcome::Deviates, _) => {
            return Err(SpecError::NotApplicable {
                key: format!("{key}.outcome"),
                applies: "deviation = \"…\" (required with outcome = \"deviates\": a note saying how and \
                          why the result deviates from the physical expectation)",
                chosen: "no deviation note (or an empty one)",
            })
        }
    };
    let to_ns = ((to_s * 1e9).round() as u64).min(timing.end_ns());
    Ok(Expectation {
        index,
        signal: e.signal.clone(),
        minus: e.minus.clone(),
        settles_before: e.settles_before.clone(),
        other_minus: e.other_minus.clone(),
        from_ns: ((from_s * 1e9).round() as u64).min(to_ns),
        to_ns,
        criteria,
        note: e.note.clone(),
        role,
        outcome: e.outcome,
        deviation,
    })
}

/// An entry's `claim`, `source` and `guard` keys ⇒ its role.
fn role(key: &str, e: &ExpectFile) -> Result<Role, SpecError> {
    let text = |field: &str, v: &Option<String>| match v.as_deref().map(str::trim) {
        Some("") => Err(SpecError::NotApplicable {
            key: format!("{key}.{field}"),
            applies: "a non-empty text",
            chosen: "an empty one",
        }),
        other => Ok(other.map(str::to_string)),
    };
    match (text("claim", &e.claim)?, text("source", &e.source)?, e.guard) {
        (None, None, false) => Ok(Role::Check),
        (None, None, true) => Ok(Role::Guard),
        (Some(claim), Some(source), false) => Ok(Role::Claim { claim, source }),
        (Some(_), Some(_), true) => Err(SpecError::NotApplicable {
            key: format!("{key}.guard"),
            applies: "an entry that is no paper's claim",
            chosen: "claim = \"…\" (a claim is the paper's statement, not a guard of handsim's behaviour)",
        }),
        (Some(_), None, _) => Err(SpecError::NotApplicable {
            key: format!("{key}.claim"),
            applies: "source = \"…\" (the paper, figure or equation the sentence is from)",
            chosen: "no source",
        }),
        (None, Some(_), _) => Err(SpecError::NotApplicable {
            key: format!("{key}.source"),
            applies: "claim = \"…\" (the sentence it is the source of)",
            chosen: "no claim",
        }),
    }
}

/// An entry's order-and-shape keys (`band` and what uses it, `rate_at_least`, `monotone`),
/// validated, in file order; its window is `[from_s, to_s]`.
fn shape_criteria(key: &str, e: &ExpectFile, from_s: f64, to_s: f64) -> Result<Vec<Criterion>, SpecError> {
    let band = |field: &str, band: Option<f64>, users: &'static str| match band {
        Some(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Some(v) => Err(SpecError::Negative {
            key: format!("{key}.{field}"),
            value: v,
        }),
        None => Err(SpecError::NotApplicable {
            key: format!("{key}.{users}"),
            applies: "band = … (the half-width of the band |x| ≤ band it uses)",
            chosen: "no band",
        }),
    };
    let duration = |name: &str, v: f64| {
        let d = finite(&format!("{key}.{name}"), v)?;
        if d < 0.0 {
            return Err(SpecError::Negative {
                key: format!("{key}.{name}"),
                value: d,
            });
        }
        Ok(d)
    };
    let mut out = Vec::new();
    if let Some(v) = e.settles_within_s {
        out.push(Criterion::SettlesWithin {
            within_s: duration("settles_within_s", v)?,
            band: band("band", e.band, "settles_within_s")?,
        });
    }
    if let Some(v) = e.settles_after_s {
        out.push(Criterion::SettlesAfter {
            after_s: duration("settles_after_s", v)?,
            band: band("band", e.band, "settles_after_s")?,
        });
    }
    if e.settles_before.is_some() {
        let own = band("band", e.band, "settles_before")?;
        out.push(Criterion::SettlesBefore {
            band: own,
            other_band: band("other_band", e.other_band.or(Some(own)), "settles_before")?,
        });
    } else if let Some(other_key) = [
        ("other_band", e.other_band.is_some()),
        ("other_minus", e.other_minus.is_some()),
    ]
    .into_iter()
    .find_map(|(k, set)| set.then_some(k))
    {
        return Err(SpecError::NotApplicable {
            key: format!("{key}.{other_key}"),
            applies: "settles_before = \"column\"",
            chosen: "no settles_before",
        });
    }
    if let Some(v) = e.rate_at_least {
        out.push(Criterion::RateAtLeast(finite(&format!("{key}.rate_at_least"), v)?));
        if from_s >= to_s {
            return Err(SpecError::DecayWindow {
                key: format!("{key}.rate_at_least"),
            });
        }
    }
    if let Some(v) = e.outside_until_s {
        let until_s = finite(&format!("{key}.outside_until_s"), v)?;
        if !(from_s..=to_s).contains(&until_s) {
            return Err(SpecError::UntilOutsideWindow {
                key: format!("{key}.outside_until_s"),
                until_s,
                from_s,
                to_s,
            });
        }
        out.push(Criterion::OutsideUntil {
            until_s,
            band: band("band", e.band, "outside_until_s")?,
        });
    }
    if let Some(direction) = e.monotone {
        out.push(Criterion::Monotone(direction));
    }
    let uses_band = e.settles_within_s.is_some()
        || e.settles_after_s.is_some()
        || e.settles_before.is_some()
        || e.outside_until_s.is_some();
    if e.band.is_some() && !uses_band {
        return Err(SpecError::NotApplicable {
            key: format!("{key}.band"),
            applies: "settles_within_s, settles_after_s, settles_before or outside_until_s",
            chosen: "none of them",
        });
    }
    Ok(out)
}

/// The outcome of one criterion of one `[[expect]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExpectationResult {
    /// Position of the entry in the file's `[[expect]]` list (0-based).
    pub index: usize,
    pub signal: String,
    /// `min`, `max`, `max_abs` or `decay_factor`.
    pub criterion: &'static str,
    pub bound: f64,
    pub from_s: f64,
    pub to_s: f64,
    /// The worst sample (`min`, `max`), the largest |x| (`max_abs`) or the achieved factor
    /// |x(from)|/|x(to)| (`decay_factor`). `null` in JSON when not finite.
    pub measured: f64,
    /// Time of the worst sample (`None` for `decay_factor` or without samples).
    pub at_s: Option<f64>,
    /// The outcome is as declared (PASS or DEVIATES); a scenario passes iff every result has it.
    pub passed: bool,
    /// PASS, FAIL or DEVIATES.
    pub outcome: Outcome,
    /// This criterion's bound held over the whole window (false too when it could not be
    /// judged: the run stopped before the window ended, a NaN, no sample).
    pub bounds_met: bool,
    /// The entry's `outcome` key.
    pub declared: DeclaredOutcome,
    pub message: String,
    pub note: Option<String>,
    /// The entry's `deviation` note (with `outcome = "deviates"`).
    pub deviation: Option<String>,
    /// The entry's role (`"role": "check" | "claim" | "guard"`, a claim with its text and source).
    #[serde(flatten)]
    pub role: Role,
    /// The samples could judge the bound (complete window, no NaN, at least one sample).
    #[serde(skip)]
    judged: bool,
}

impl ExpectationResult {
    /// `PASS`, `FAIL` or `DEVIATES`; a claim that holds is `REPRODUCED`.
    pub fn label(&self) -> &'static str {
        match (&self.role, self.outcome) {
            (Role::Claim { .. }, Outcome::Pass) => "REPRODUCED",
            (_, outcome) => outcome.label(),
        }
    }
}

/// Streaming evaluation of one criterion.
#[derive(Debug, Clone)]
pub struct Tracker {
    index: usize,
    signal: String,
    column: usize,
    minus_column: Option<usize>,
    from_ns: u64,
    to_ns: u64,
    criterion: Criterion,
    note: Option<String>,
    role: Role,
    declared: DeclaredOutcome,
    deviation: Option<String>,
    /// Worst `(value, time)`: lowest (min), highest (max), largest |x| (max_abs).
    worst: Option<(f64, u64)>,
    first: Option<(f64, u64)>,
    last: Option<(f64, u64)>,
    nan_at: Option<u64>,
    last_seen_ns: Option<u64>,
    /// The column of `settles_before`, the column subtracted from it, and its name.
    other_column: Option<usize>,
    other_minus_column: Option<usize>,
    other_name: Option<String>,
    settling: Settling,
    other_settling: Settling,
    fit: LogFit,
    /// First sample inside the band, up to `outside_until_s`.
    first_inside_ns: Option<u64>,
    previous: Option<f64>,
    /// Largest step against `monotone`'s direction and its time.
    against: Option<(f64, u64)>,
}

/// When a signal last entered a band and stayed in it: the time of the first sample of its
/// final run inside `|x| ≤ band` (`None` while outside).
#[derive(Debug, Clone, Copy, Default)]
struct Settling {
    entered_ns: Option<u64>,
}

impl Settling {
    fn observe(&mut self, time_ns: u64, value: f64, band: f64) {
        if value.abs() <= band {
            self.entered_ns.get_or_insert(time_ns);
        } else {
            self.entered_ns = None;
        }
    }
}

/// Streaming least squares of `y = ln|x|` on `t` (Welford's updates: no cancellation over
/// long windows).
#[derive(Debug, Clone, Copy, Default)]
struct LogFit {
    n: f64,
    mean_t: f64,
    mean_y: f64,
    m_tt: f64,
    m_ty: f64,
    m_yy: f64,
    /// A sample with `x = 0`, where `ln|x|` is undefined.
    zero_at: Option<u64>,
}

impl LogFit {
    fn observe(&mut self, time_ns: u64, t_s: f64, value: f64) {
        if value == 0.0 {
            self.zero_at.get_or_insert(time_ns);
            return;
        }
        let y = value.abs().ln();
        self.n += 1.0;
        let (dt, dy) = (t_s - self.mean_t, y - self.mean_y);
        self.mean_t += dt / self.n;
        self.mean_y += dy / self.n;
        self.m_tt += dt * (t_s - self.mean_t);
        self.m_ty += dt * (y - self.mean_y);
        self.m_yy += dy * (y - self.mean_y);
    }

    /// The fitted slope of `ln|x|` (1/s) and the RMS residual of the fit (in `ln` units).
    fn slope_and_residual(&self) -> (f64, f64) {
        let slope = self.m_ty / self.m_tt;
        (slope, ((self.m_yy - slope * self.m_ty).max(0.0) / self.n).sqrt())
    }
}

impl Tracker {
    /// One tracker for criterion `criterion` of `expectation`, reading column `column`
    /// (minus column `minus_column`).
    pub fn new(expectation: &Expectation, criterion: Criterion, column: usize, minus_column: Option<usize>) -> Self {
        let signal = match &expectation.minus {
            Some(minus) => format!("{} − {minus}", expectation.signal),
            None => expectation.signal.clone(),
        };
        Self {
            index: expectation.index,
            signal,
            column,
            minus_column,
            from_ns: expectation.from_ns,
            to_ns: expectation.to_ns,
            criterion,
            note: expectation.note.clone(),
            role: expectation.role.clone(),
            declared: expectation.outcome,
            deviation: expectation.deviation.clone(),
            worst: None,
            first: None,
            last: None,
            nan_at: None,
            last_seen_ns: None,
            other_column: None,
            other_minus_column: None,
            other_name: expectation
                .settles_before
                .as_ref()
                .map(|other| match &expectation.other_minus {
                    Some(minus) => format!("{other} − {minus}"),
                    None => other.clone(),
                }),
            settling: Settling::default(),
            other_settling: Settling::default(),
            fit: LogFit::default(),
            first_inside_ns: None,
            previous: None,
            against: None,
        }
    }

    /// The value this tracker checks in a recorded row.
    pub fn value(&self, row: &[f64]) -> f64 {
        row[self.column] - self.minus_column.map_or(0.0, |m| row[m])
    }

    /// One recorded row at `time_ns` (the signal, and the `settles_before` column).
    pub fn observe_row(&mut self, time_ns: u64, row: &[f64]) {
        let other = self
            .other_column
            .map(|c| row[c] - self.other_minus_column.map_or(0.0, |m| row[m]));
        self.observe_with(time_ns, self.value(row), other);
    }

    /// One sample of the signal at `time_ns` (a tracker without another column).
    pub fn observe(&mut self, time_ns: u64, value: f64) {
        self.observe_with(time_ns, value, None);
    }

    fn observe_with(&mut self, time_ns: u64, value: f64, other: Option<f64>) {
        self.last_seen_ns = Some(time_ns);
        if time_ns < self.from_ns || time_ns > self.to_ns {
            return;
        }
        self.observe_shape(time_ns, value, other);
        if value.is_nan() {
            self.nan_at.get_or_insert(time_ns);
        }
        if self.first.is_none() {
            self.first = Some((value, time_ns));
        }
        self.last = Some((value, time_ns));
        let worse = |new: f64, old: f64| match self.criterion {
            Criterion::Min(_) => new < old,
            Criterion::Max(_) => new > old,
            _ => new.abs() > old.abs(),
        };
        match self.worst {
            Some((old, _)) if !worse(value, old) => {}
            _ if value.is_nan() => {}
            _ => self.worst = Some((value, time_ns)),
        }
    }

    /// A sample in the window ⇒ the state of an order-and-shape criterion.
    fn observe_shape(&mut self, time_ns: u64, value: f64, other: Option<f64>) {
        match self.criterion {
            Criterion::SettlesWithin { band, .. } | Criterion::SettlesAfter { band, .. } => {
                self.settling.observe(time_ns, value, band)
            }
            Criterion::SettlesBefore { band, other_band } => {
                self.settling.observe(time_ns, value, band);
                self.other_settling
                    .observe(time_ns, other.unwrap_or(f64::NAN), other_band);
            }
            Criterion::RateAtLeast(_) => {
                let t_s = (time_ns - self.from_ns) as f64 / 1e9;
                self.fit.observe(time_ns, t_s, value);
            }
            Criterion::OutsideUntil { until_s, band } => {
                if value.abs() <= band && time_ns as f64 / 1e9 <= until_s {
                    self.first_inside_ns.get_or_insert(time_ns);
                }
            }
            Criterion::Monotone(direction) => {
                if let Some(previous) = self.previous {
                    let step = match direction {
                        Direction::Increasing => previous - value,
                        Direction::Decreasing => value - previous,
                    };
                    if self.against.is_none_or(|(worst, _)| step > worst) {
                        self.against = Some((step, time_ns));
                    }
                }
                self.previous = Some(value);
            }
            Criterion::Min(_) | Criterion::Max(_) | Criterion::MaxAbs(_) | Criterion::DecayFactor(_) => {}
        }
    }

    /// The verdict on the samples seen so far, as if this criterion were its entry's only one
    /// ([`results`] judges the criteria of an entry together).
    pub fn result(&self) -> ExpectationResult {
        let mut out = self.measure();
        settle(std::slice::from_mut(&mut out));
        out
    }

    /// Whether the bound held (`bounds_met`, `judged`, `message`), before the declared
    /// outcome is taken into account ([`settle`] sets `outcome` and `passed`).
    fn measure(&self) -> ExpectationResult {
        let s = |ns: u64| ns as f64 / 1e9;
        let bound = self.criterion.bound();
        let mut out = ExpectationResult {
            index: self.index,
            signal: self.signal.clone(),
            criterion: self.criterion.key(),
            bound,
            from_s: s(self.from_ns),
            to_s: s(self.to_ns),
            measured: f64::NAN,
            at_s: None,
            passed: false,
            outcome: Outcome::Fail,
            bounds_met: false,
            declared: self.declared,
            message: String::new(),
            note: self.note.clone(),
            deviation: self.deviation.clone(),
            role: self.role.clone(),
            judged: false,
        };
        let window = format!("over [{}, {}] s", out.from_s, out.to_s);
        if self.last_seen_ns.is_none_or(|t| t < self.to_ns) {
            let stopped = self
                .last_seen_ns
                .map_or("before the first sample".to_string(), |t| format!("at t = {} s", s(t)));
            out.message = format!("the run stopped {stopped}, before the window {window} ended");
            if let Some((v, t)) = self.worst {
                out.measured = v;
                out.at_s = Some(s(t));
            }
            return out;
        }
        if let Some(t) = self.nan_at {
            out.at_s = Some(s(t));
            out.message = format!("{} is NaN at t = {} s", self.signal, s(t));
            return out;
        }
        let Some((worst, worst_t)) = self.worst else {
            out.message = format!("no sample of {} {window}", self.signal);
            return out;
        };
        match self.criterion {
            Criterion::Min(b) | Criterion::Max(b) | Criterion::MaxAbs(b) => {
                let (measured, passed, relation, name) = match self.criterion {
                    Criterion::Min(_) => (worst, worst >= b, "≥", "min"),
                    Criterion::Max(_) => (worst, worst <= b, "≤", "max"),
                    _ => (worst.abs(), worst.abs() <= b, "≤", "max |x|"),
                };
                out.measured = measured;
                out.at_s = Some(s(worst_t));
                out.bounds_met = passed;
                out.message = format!(
                    "{name} {window} = {measured:.4e} at t = {} s, needed {relation} {b:e}",
                    s(worst_t)
                );
            }
            Criterion::DecayFactor(factor) => {
                let ((x0, t0), (x1, t1)) = (self.first.unwrap_or_default(), self.last.unwrap_or_default());
                let achieved = x0.abs() / x1.abs();
                out.measured = achieved;
                out.bounds_met = x1.abs() * factor <= x0.abs();
                out.message = format!(
                    "|x| went from {:.4e} (t = {} s) to {:.4e} (t = {} s): decay ×{achieved:.4e}, needed ×{factor:e}",
                    x0.abs(),
                    s(t0),
                    x1.abs(),
                    s(t1)
                );
            }
            Criterion::SettlesWithin { within_s, band } => {
                let Some(entered) = self.settling.entered_ns else {
                    out.measured = f64::INFINITY;
                    out.message = format!("never settles into |x| ≤ {band:e} {window}: outside it at the end");
                    out.judged = true;
                    return out;
                };
                let settle_s = (entered - self.from_ns) as f64 / 1e9;
                out.measured = settle_s;
                out.at_s = Some(s(entered));
                out.bounds_met = settle_s <= within_s;
                out.message = format!(
                    "settles into |x| ≤ {band:e} at t = {} s, {settle_s} s into the window, needed within {within_s} s",
                    s(entered)
                );
            }
            Criterion::SettlesAfter { after_s, band } => {
                out.judged = true;
                let Some(entered) = self.settling.entered_ns else {
                    out.measured = f64::INFINITY;
                    out.bounds_met = true;
                    out.message = format!("never settles into |x| ≤ {band:e} {window}: outside it at the end");
                    return out;
                };
                let settle_s = (entered - self.from_ns) as f64 / 1e9;
                out.measured = settle_s;
                out.at_s = Some(s(entered));
                out.bounds_met = settle_s > after_s;
                out.message = format!(
                    "settles into |x| ≤ {band:e} at t = {} s, {settle_s} s into the window, needed later than {after_s} s",
                    s(entered)
                );
            }
            Criterion::SettlesBefore { band, other_band } => {
                let other = self.expectation_other();
                let (own, theirs) = (self.settling.entered_ns, self.other_settling.entered_ns);
                let at = |t: Option<u64>| t.map_or("never".to_string(), |t| format!("at t = {} s", s(t)));
                out.measured = match (own, theirs) {
                    (Some(a), Some(b)) => s(a) - s(b),
                    (Some(_), None) => f64::NEG_INFINITY,
                    (None, _) => f64::INFINITY,
                };
                out.at_s = own.map(s);
                out.bounds_met = out.measured < 0.0;
                out.message = format!(
                    "settles into |x| ≤ {band:e} {}, {other} into |y| ≤ {other_band:e} {} {window}: needed first",
                    at(own),
                    at(theirs)
                );
            }
            Criterion::RateAtLeast(rate) => {
                if let Some(t) = self.fit.zero_at {
                    out.at_s = Some(s(t));
                    out.message = format!("{} = 0 at t = {} s: ln|x| is undefined there", self.signal, s(t));
                    return out;
                }
                if self.fit.n < 2.0 {
                    out.message = format!("fewer than two samples {window}: no rate can be fitted");
                    return out;
                }
                let (slope, residual) = self.fit.slope_and_residual();
                out.measured = -slope;
                out.bounds_met = -slope >= rate;
                out.message = format!(
                    "ln|x| falls at {:.4e} /s {window} (least squares over {} samples, RMS residual {residual:.3e}, \
                     i.e. within ×{:.4}), needed ≥ {rate:e} /s",
                    -slope,
                    self.fit.n,
                    residual.exp()
                );
            }
            Criterion::OutsideUntil { until_s, band } => {
                out.measured = self.first_inside_ns.map_or(f64::INFINITY, s);
                out.at_s = self.first_inside_ns.map(s);
                out.bounds_met = self.first_inside_ns.is_none();
                out.message = match self.first_inside_ns {
                    Some(t) => format!(
                        "inside |x| ≤ {band:e} at t = {} s, needed outside until {until_s} s",
                        s(t)
                    ),
                    None => format!("outside |x| ≤ {band:e} from {} s until {until_s} s", out.from_s),
                };
            }
            Criterion::Monotone(direction) => {
                let (step, at) = self.against.unwrap_or((0.0, self.from_ns));
                out.measured = step.max(0.0);
                out.at_s = Some(s(at));
                out.bounds_met = step <= 0.0;
                let word = match direction {
                    Direction::Increasing => "increasing",
                    Direction::Decreasing => "decreasing",
                };
                out.message = format!(
                    "{word} {window}: largest step against it {:.4e} at t = {} s, needed 0",
                    step.max(0.0),
                    s(at)
                );
            }
        }
        out.judged = true;
        out
    }

    /// The `settles_before` column's name, for messages.
    fn expectation_other(&self) -> &str {
        self.other_name.as_deref().unwrap_or("the other column")
    }
}

/// The verdicts of `trackers` on the samples seen so far, the criteria of each entry judged
/// together: a `deviates` entry deviates as declared when at least one of its bounds is not
/// met (each of its criteria is then DEVIATES), and is stale (FAIL) when all are met.
pub fn results(trackers: &[Tracker]) -> Vec<ExpectationResult> {
    let mut out: Vec<ExpectationResult> = trackers.iter().map(Tracker::measure).collect();
    settle(&mut out);
    out
}

/// Sets `outcome`, `passed` and the message's verdict of measured results, entry by entry.
fn settle(results: &mut [ExpectationResult]) {
    let mut entries: Vec<usize> = results.iter().map(|r| r.index).collect();
    entries.sort_unstable();
    entries.dedup();
    for index in entries {
        // The entry's criteria that were judged and not met.
        let violated: Vec<&'static str> = results
            .iter()
            .filter(|r| r.index == index && r.judged && !r.bounds_met)
            .map(|r| r.criterion)
            .collect();
        let all_judged = results.iter().filter(|r| r.index == index).all(|r| r.judged);
        for r in results.iter_mut().filter(|r| r.index == index) {
            r.outcome = match r.declared {
                DeclaredOutcome::Pass if r.bounds_met => Outcome::Pass,
                DeclaredOutcome::Pass => Outcome::Fail,
                DeclaredOutcome::Deviates if !r.judged => {
                    r.message += "; a declared deviation is confirmed only by finite samples over the whole window";
                    Outcome::Fail
                }
                DeclaredOutcome::Deviates if !r.bounds_met => {
                    r.message += "; deviates as declared";
                    Outcome::Deviates
                }
                DeclaredOutcome::Deviates if !violated.is_empty() => {
                    r.message += &format!(
                        "; this bound is met, the entry deviates as declared through its {}",
                        violated.join(", ")
                    );
                    Outcome::Deviates
                }
                DeclaredOutcome::Deviates if all_judged => {
                    r.message += ": declared to deviate but met its bounds: \
                                  remove outcome = \"deviates\" or fix the scenario";
                    Outcome::Fail
                }
                DeclaredOutcome::Deviates => {
                    r.message += "; declared to deviate, but no judged bound of the entry is violated";
                    Outcome::Fail
                }
            };
            r.passed = r.outcome != Outcome::Fail;
        }
    }
}

/// Expectations and the recorded columns ⇒ one tracker per criterion, or the unknown signal.
pub fn trackers(expectations: &[Expectation], columns: &[String]) -> Result<Vec<Tracker>, UnknownSignal> {
    let mut out = Vec::new();
    let find = |name: &String| {
        columns.iter().position(|c| c == name).ok_or_else(|| UnknownSignal {
            signal: name.clone(),
            close: close_names(name, columns),
        })
    };
    for e in expectations {
        let column = find(&e.signal)?;
        let minus = e.minus.as_ref().map(find).transpose()?;
        let other = e.settles_before.as_ref().map(find).transpose()?;
        let other_minus = e.other_minus.as_ref().map(find).transpose()?;
        out.extend(e.criteria.iter().map(|&c| Tracker {
            other_column: other,
            other_minus_column: other_minus,
            ..Tracker::new(e, c, column, minus)
        }));
    }
    Ok(out)
}

/// An expectation names a signal that is not recorded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("no signal {signal:?} is recorded (close names: {})", close.join(", "))]
pub struct UnknownSignal {
    pub signal: String,
    pub close: Vec<String>,
}

/// Names in `candidates` close to `name` (edit distance, then shared prefix), best first, ≤ 5.
pub fn close_names(name: &str, candidates: &[String]) -> Vec<String> {
    let limit = (name.chars().count() / 3).max(2);
    let mut scored: Vec<(usize, &String)> = candidates
        .iter()
        .map(|c| (edit_distance(name, c), c))
        .filter(|(d, _)| *d <= limit)
        .collect();
    scored.sort_by_key(|(d, _)| *d);
    let mut out: Vec<String> = scored.into_iter().take(5).map(|(_, c)| c.clone()).collect();
    if out.is_empty() {
        // Same group (`left.`, `energy.`, …): list what it offers.
        if let Some(prefix) = name.split_once('.').map(|(p, _)| format!("{p}.")) {
            out = candidates
                .iter()
                .filter(|c| c.starts_with(&prefix))
                .take(8)
                .cloned()
                .collect();
        }
    }
    out
}

/// Levenshtein distance over chars.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, ca) in a.chars().enumerate() {
        cur[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substitution = prev[j] + usize::from(ca != cb);
            cur[j + 1] = substitution.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn expectation(criteria: Vec<Criterion>, from_ns: u64, to_ns: u64) -> Expectation {
        Expectation {
            index: 0,
            signal: "x".into(),
            minus: None,
            settles_before: None,
            other_minus: None,
            from_ns,
            to_ns,
            criteria,
            note: None,
            role: Role::Check,
            outcome: DeclaredOutcome::Pass,
            deviation: None,
        }
    }

    fn run(c: Criterion, from_ns: u64, to_ns: u64, samples: &[(u64, f64)]) -> ExpectationResult {
        let mut t = Tracker::new(&expectation(vec![c], from_ns, to_ns), c, 0, None);
        for &(time, v) in samples {
            t.observe(time, v);
        }
        t.result()
    }

    const SAMPLES: [(u64, f64); 5] = [(0, 5.0), (1, -2.0), (2, 1.0), (3, 0.1), (4, -0.04)];

    #[test]
    fn bounds_report_the_worst_sample() {
        let r = run(Criterion::Min(-1.0), 0, 4, &SAMPLES);
        assert!(!r.passed);
        assert_eq!((r.measured, r.at_s), (-2.0, Some(1e-9)));
        let r = run(Criterion::Min(-1.0), 2, 4, &SAMPLES);
        assert!(r.passed, "{}", r.message);
        assert_eq!(r.measured, -0.04);
        let r = run(Criterion::Max(4.0), 0, 4, &SAMPLES);
        assert!(!r.passed);
        assert_eq!(r.measured, 5.0);
        let r = run(Criterion::MaxAbs(2.0), 1, 4, &SAMPLES);
        assert!(r.passed);
        assert_eq!(r.measured, 2.0);
    }

    #[test]
    fn decay_compares_the_window_ends() {
        let r = run(Criterion::DecayFactor(100.0), 0, 4, &SAMPLES);
        assert!(r.passed, "{}", r.message);
        assert!((r.measured - 125.0).abs() < 1e-9);
        let r = run(Criterion::DecayFactor(100.0), 1, 3, &SAMPLES);
        assert!(!r.passed);
        assert!((r.measured - 20.0).abs() < 1e-9);
    }

    #[test]
    fn nan_and_short_runs_fail() {
        let r = run(Criterion::MaxAbs(1e9), 0, 2, &[(0, 1.0), (1, f64::NAN), (2, 0.0)]);
        assert!(!r.passed);
        assert!(r.message.contains("NaN"), "{}", r.message);
        let r = run(Criterion::MaxAbs(1e9), 0, 10, &SAMPLES);
        assert!(!r.passed);
        assert!(r.message.contains("stopped"), "{}", r.message);
    }

    #[test]
    fn close_names_suggest_typos() {
        let cols: Vec<String> = ["object.theta_rad", "object.x_m", "energy.total_j", "energy.kinetic_j"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(close_names("object.thetaa_rad", &cols), vec!["object.theta_rad"]);
        assert_eq!(
            close_names("energy.nothing_like_it", &cols),
            vec!["energy.total_j", "energy.kinetic_j"]
        );
    }

    #[test]
    fn minus_checks_the_difference_of_two_columns() {
        let mut e = expectation(vec![Criterion::MaxAbs(0.1)], 0, 10);
        e.minus = Some("y".into());
        let columns = vec!["x".to_string(), "y".to_string()];
        let all = trackers(&[e], &columns).unwrap();
        let (mut ok, mut bad) = (all[0].clone(), all[0].clone());
        assert_eq!(ok.value(&[5.0, 4.95]), 5.0 - 4.95);
        for t in [0, 10] {
            ok.observe(t, ok.value(&[5.0, 4.95]));
            bad.observe(t, bad.value(&[5.0, 4.0]));
        }
        assert!(ok.result().passed, "{:?}", ok.result());
        let r = bad.result();
        assert!(!r.passed && r.signal == "x − y" && r.measured == 1.0, "{r:?}");
    }
}

/// `outcome = "pass" | "deviates"`: the three outcomes, and the validation of the keys.
#[cfg(test)]
mod outcome_tests {
    use super::*;
    use crate::PlanarScenario;

    /// Entry 0 on column 0 over [0, 4] ns, declared `declared`.
    fn expectation(criteria: &[Criterion], declared: DeclaredOutcome) -> Expectation {
        Expectation {
            index: 0,
            signal: "x".into(),
            minus: None,
            settles_before: None,
            other_minus: None,
            from_ns: 0,
            to_ns: 4,
            criteria: criteria.to_vec(),
            note: None,
            role: Role::Check,
            outcome: declared,
            deviation: (declared == DeclaredOutcome::Deviates).then(|| "the link passes through the disc".into()),
        }
    }

    /// [`expectation`] evaluated over `samples`, its criteria together.
    fn entry(criteria: &[Criterion], declared: DeclaredOutcome, samples: &[(u64, f64)]) -> Vec<ExpectationResult> {
        let mut all = trackers(&[expectation(criteria, declared)], &["x".to_string()]).unwrap();
        for &(t, v) in samples {
            for tracker in &mut all {
                tracker.observe(t, v);
            }
        }
        results(&all)
    }

    const SWING: [(u64, f64); 5] = [(0, 0.75), (1, 0.5), (2, 0.0), (3, -0.5), (4, -0.75)];

    #[test]
    fn a_pass_entry_that_fails_its_bound_is_fail() {
        let [r] = &entry(&[Criterion::Max(0.0)], DeclaredOutcome::Pass, &SWING)[..] else {
            panic!()
        };
        assert_eq!(
            (r.outcome, r.bounds_met, r.passed),
            (Outcome::Fail, false, false),
            "{r:?}"
        );
        assert_eq!((r.declared, r.deviation.as_deref()), (DeclaredOutcome::Pass, None));
        let [r] = &entry(&[Criterion::MaxAbs(1.0)], DeclaredOutcome::Pass, &SWING)[..] else {
            panic!()
        };
        assert_eq!(
            (r.outcome, r.bounds_met, r.passed),
            (Outcome::Pass, true, true),
            "{r:?}"
        );
    }

    #[test]
    fn a_deviates_entry_that_fails_its_bound_deviates_as_declared() {
        let [r] = &entry(&[Criterion::Max(0.0)], DeclaredOutcome::Deviates, &SWING)[..] else {
            panic!()
        };
        assert_eq!(
            (r.outcome, r.bounds_met, r.passed),
            (Outcome::Deviates, false, true),
            "{r:?}"
        );
        assert_eq!(r.declared, DeclaredOutcome::Deviates);
        assert_eq!(r.deviation.as_deref(), Some("the link passes through the disc"));
        assert!(r.message.ends_with("deviates as declared"), "{}", r.message);
        // Tracker::result alone agrees for a one-criterion entry.
        let e = expectation(&[Criterion::Max(0.0)], DeclaredOutcome::Deviates);
        let mut t = Tracker::new(&e, Criterion::Max(0.0), 0, None);
        for (time, v) in SWING {
            t.observe(time, v);
        }
        assert_eq!(t.result().outcome, Outcome::Deviates);
    }

    #[test]
    fn a_deviates_entry_that_meets_its_bounds_is_stale_and_fails() {
        let all = entry(
            &[Criterion::Min(-1.0), Criterion::Max(1.0)],
            DeclaredOutcome::Deviates,
            &SWING,
        );
        assert_eq!(all.len(), 2);
        for r in &all {
            assert_eq!(
                (r.outcome, r.bounds_met, r.passed),
                (Outcome::Fail, true, false),
                "{r:?}"
            );
            assert!(
                r.message.contains(
                    "declared to deviate but met its bounds: remove outcome = \"deviates\" or fix the scenario"
                ),
                "{}",
                r.message
            );
        }
    }

    #[test]
    fn an_entry_deviates_when_one_of_its_bounds_is_not_met() {
        // min holds, max does not: the entry deviates, and both of its criteria say so.
        let all = entry(
            &[Criterion::Min(-1.0), Criterion::Max(0.0)],
            DeclaredOutcome::Deviates,
            &SWING,
        );
        assert!(
            all.iter().all(|r| r.outcome == Outcome::Deviates && r.passed),
            "{all:?}"
        );
        assert_eq!(all.iter().map(|r| r.bounds_met).collect::<Vec<_>>(), [true, false]);
        assert!(
            all[0].message.contains("deviates as declared through its max"),
            "{}",
            all[0].message
        );
        // Declared `pass`, the same samples: min passes, max fails.
        let all = entry(
            &[Criterion::Min(-1.0), Criterion::Max(0.0)],
            DeclaredOutcome::Pass,
            &SWING,
        );
        assert_eq!(
            all.iter().map(|r| r.outcome).collect::<Vec<_>>(),
            [Outcome::Pass, Outcome::Fail]
        );
    }

    #[test]
    fn a_deviation_is_not_confirmed_by_nan_or_a_short_run() {
        let nan = [(0, 0.75), (1, f64::NAN), (2, 0.0), (3, 0.0), (4, 0.0)];
        let [r] = &entry(&[Criterion::Max(0.0)], DeclaredOutcome::Deviates, &nan)[..] else {
            panic!()
        };
        assert_eq!((r.outcome, r.passed), (Outcome::Fail, false), "{r:?}");
        assert!(r.message.contains("NaN"), "{}", r.message);
        let [r] = &entry(&[Criterion::Max(0.0)], DeclaredOutcome::Deviates, &SWING[..3])[..] else {
            panic!()
        };
        assert_eq!((r.outcome, r.passed), (Outcome::Fail, false), "{r:?}");
        assert!(r.message.contains("the run stopped"), "{}", r.message);
    }

    #[test]
    fn outcomes_serialize_as_lowercase_words() {
        let [r] = &entry(&[Criterion::Max(0.0)], DeclaredOutcome::Deviates, &SWING)[..] else {
            panic!()
        };
        let json = serde_json::to_value(r).unwrap();
        assert_eq!(json["outcome"], "deviates");
        assert_eq!(json["declared"], "deviates");
        assert_eq!(json["bounds_met"], false);
        assert_eq!(json["passed"], true);
        assert_eq!(json["deviation"], "the link passes through the disc");
        assert!(json.get("judged").is_none());
        assert_eq!(serde_json::to_value(Outcome::Fail).unwrap(), "fail");
        assert_eq!(serde_json::to_value(Outcome::Pass).unwrap(), "pass");
    }

    /// A one-link pendulum swinging down from q1 = 0.75 rad under zero torque.
    const PENDULUM: &str = r#"description = "one-link pendulum"

[model]
gravity_m_per_s2 = 9.81

[[model.fingers]]
name = "finger"
base_m = [0.0, 0.0]
tip_radius_m = 0.02

[[model.fingers.links]]
length_m = 0.1
com_m = 0.045
mass_kg = 0.5
inertia_kgm2 = 6.5e-4

[initial]
q_rad = [[0.75]]

[controller]
law = "zero"

[timing]
control_period_s = 0.001
duration_s = 0.01

[[expect]]
signal = "energy.input_work_j"
max_abs = 1e-12
"#;

    /// The pendulum with a second `[[expect]]` entry (`expect[1]`) made of `keys`.
    fn with_entry(keys: &str) -> String {
        format!("{PENDULUM}\n[[expect]]\nsignal = \"finger.q1_rad\"\nmax = 0.0\n{keys}\n")
    }

    fn load_err(src: &str) -> crate::ScenarioError {
        PlanarScenario::from_source(src, "s.toml").expect_err("the scenario should be rejected")
    }

    #[test]
    fn outcome_and_deviation_are_read() {
        let s = PlanarScenario::from_source(with_entry(""), "s.toml").unwrap();
        assert_eq!(
            (s.expectations[1].outcome, s.expectations[1].deviation.as_deref()),
            (DeclaredOutcome::Pass, None)
        );
        let s = PlanarScenario::from_source(with_entry("outcome = \"pass\""), "s.toml").unwrap();
        assert_eq!(s.expectations[1].outcome, DeclaredOutcome::Pass);
        let s = PlanarScenario::from_source(
            with_entry("outcome = \"deviates\"\ndeviation = \"  the link passes through the disc \""),
            "s.toml",
        )
        .unwrap();
        let e = &s.expectations[1];
        assert_eq!(e.outcome, DeclaredOutcome::Deviates);
        assert_eq!(e.deviation.as_deref(), Some("the link passes through the disc"));
    }

    #[test]
    fn a_deviates_entry_without_a_deviation_note_is_an_error() {
        for keys in ["outcome = \"deviates\"", "outcome = \"deviates\"\ndeviation = \" \""] {
            let src = with_entry(keys);
            let e = load_err(&src);
            let text = e.to_string();
            assert_eq!(e.key.as_deref(), Some("expect[1].outcome"), "{text}");
            let line = src.lines().position(|l| l.starts_with("outcome")).unwrap() + 1;
            assert_eq!(e.line, Some(line), "{text}");
            assert!(
                text.contains(
                    "expect[1].outcome: applies only with deviation = \"…\" (required with outcome = \"deviates\""
                ),
                "{text}"
            );
        }
    }

    #[test]
    fn a_deviation_note_without_outcome_deviates_is_an_error() {
        for keys in ["deviation = \"why\"", "outcome = \"pass\"\ndeviation = \"why\""] {
            let src = with_entry(keys);
            let e = load_err(&src);
            let text = e.to_string();
            assert_eq!(e.key.as_deref(), Some("expect[1].deviation"), "{text}");
            let line = src.lines().position(|l| l.starts_with("deviation")).unwrap() + 1;
            assert_eq!(e.line, Some(line), "{text}");
            assert!(
                text.contains("expect[1].deviation: applies only with outcome = \"deviates\""),
                "{text}"
            );
        }
    }

    #[test]
    fn shape_keys_are_validated_naming_the_key() {
        for (keys, key, says) in [
            ("settles_within_s = 0.5", "expect[1].settles_within_s", "band = …"),
            (
                "band = 0.1",
                "expect[1].band",
                "settles_within_s, settles_after_s, settles_before or outside_until_s",
            ),
            ("band = -0.1\nsettles_within_s = 0.5", "expect[1].band", "-0.1"),
            ("other_band = 0.1", "expect[1].other_band", "settles_before"),
            (
                "other_minus = \"finger.q1_rad\"",
                "expect[1].other_minus",
                "settles_before",
            ),
            (
                "band = 0.1\nsettles_before = \"finger.q1_radd\"",
                "expect[1].settles_before",
                "finger.q1_rad",
            ),
            (
                "band = 0.1\noutside_until_s = 0.5",
                "expect[1].outside_until_s",
                "[0, 0.01]",
            ),
            (
                "monotone = \"upwards\"",
                "expect[1].monotone",
                "`increasing` or `decreasing`",
            ),
        ] {
            let e = load_err(&with_entry(keys));
            let text = e.to_string();
            assert_eq!(e.key.as_deref(), Some(key), "{keys}: {text}");
            assert!(text.contains(says), "{keys}: {text}");
        }
        let s = PlanarScenario::from_source(
            with_entry(
                "band = 0.1\nsettles_before = \"finger.q1_rad\"\nrate_at_least = 1.0\nmonotone = \"decreasing\"",
            ),
            "s.toml",
        )
        .unwrap();
        assert_eq!(
            s.expectations[1]
                .criteria
                .iter()
                .map(Criterion::key)
                .collect::<Vec<_>>(),
            ["max", "settles_before", "rate_at_least", "monotone"]
        );
    }

    #[test]
    fn a_claim_that_holds_is_reproduced_and_one_declared_to_deviate_deviates() {
        let claim = Role::Claim {
            claim: "the angle converges to zero".into(),
            source: "paper 000, Fig. 9".into(),
        };
        for (declared, criterion, label) in [
            (DeclaredOutcome::Pass, Criterion::MaxAbs(1.0), "REPRODUCED"),
            (DeclaredOutcome::Pass, Criterion::Max(0.0), "FAIL"),
            (DeclaredOutcome::Deviates, Criterion::Max(0.0), "DEVIATES"),
            (DeclaredOutcome::Deviates, Criterion::MaxAbs(1.0), "FAIL"),
        ] {
            let e = Expectation {
                role: claim.clone(),
                ..expectation(&[criterion], declared)
            };
            let mut all = trackers(&[e], &["x".to_string()]).unwrap();
            for (t, v) in SWING {
                all[0].observe(t, v);
            }
            let [r] = &results(&all)[..] else { panic!() };
            assert_eq!(r.label(), label, "{declared:?} {criterion:?}: {r:?}");
            let json = serde_json::to_value(r).unwrap();
            assert_eq!(json["role"], "claim");
            assert_eq!(json["source"], "paper 000, Fig. 9");
        }
        // Checks and guards keep PASS.
        let [r] = &entry(&[Criterion::MaxAbs(1.0)], DeclaredOutcome::Pass, &SWING)[..] else {
            panic!()
        };
        assert_eq!(
            (r.label(), serde_json::to_value(r).unwrap()["role"].clone()),
            ("PASS", "check".into())
        );
    }

    #[test]
    fn claim_source_and_guard_are_read_and_checked() {
        let s = PlanarScenario::from_source(
            with_entry("claim = \" the angle converges \"\nsource = \"paper 000, Fig. 9\""),
            "s.toml",
        )
        .unwrap();
        assert_eq!(
            s.expectations[1].role,
            Role::Claim {
                claim: "the angle converges".into(),
                source: "paper 000, Fig. 9".into()
            }
        );
        let s = PlanarScenario::from_source(with_entry("guard = true"), "s.toml").unwrap();
        assert_eq!(
            (s.expectations[0].role.clone(), s.expectations[1].role.clone()),
            (Role::Check, Role::Guard)
        );
        for (keys, key, says) in [
            ("claim = \"it converges\"", "expect[1].claim", "source = \"…\""),
            ("source = \"Fig. 9\"", "expect[1].source", "claim = \"…\""),
            ("claim = \" \"\nsource = \"Fig. 9\"", "expect[1].claim", "non-empty"),
            (
                "claim = \"it converges\"\nsource = \"Fig. 9\"\nguard = true",
                "expect[1].guard",
                "no paper's claim",
            ),
        ] {
            let e = load_err(&with_entry(keys));
            let text = e.to_string();
            assert_eq!(e.key.as_deref(), Some(key), "{keys}: {text}");
            assert!(text.contains(says), "{keys}: {text}");
        }
    }

    #[test]
    fn an_unknown_outcome_is_an_error_naming_the_key_and_the_values() {
        let src = with_entry("outcome = \"deviate\"\ndeviation = \"why\"");
        let e = load_err(&src);
        let text = e.to_string();
        assert_eq!(e.key.as_deref(), Some("expect[1].outcome"), "{text}");
        assert!(
            text.contains("unknown variant `deviate`, expected `pass` or `deviates`"),
            "{text}"
        );
    }
}

/// The order-and-shape criteria on synthetic signals: each where it must pass and where it must
/// fail, with the measured value it reports.
#[cfg(test)]
mod shape_tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn expectation(criteria: &[Criterion], from_ns: u64, to_ns: u64, before: Option<&str>) -> Expectation {
        Expectation {
            index: 0,
            signal: "x".into(),
            minus: None,
            settles_before: before.map(str::to_string),
            other_minus: None,
            from_ns,
            to_ns,
            criteria: criteria.to_vec(),
            note: None,
            role: Role::Check,
            outcome: DeclaredOutcome::Pass,
            deviation: None,
        }
    }

    /// `criterion` on columns `x = f(t)` (and `y = g(t)`) sampled every millisecond over
    /// [0, `end_ms`] ms.
    fn judge(
        criterion: Criterion,
        end_ms: u64,
        f: impl Fn(f64) -> f64,
        g: Option<&dyn Fn(f64) -> f64>,
    ) -> ExpectationResult {
        let e = expectation(&[criterion], 0, end_ms * MS, g.map(|_| "y"));
        let columns = ["x".to_string(), "y".to_string()];
        let mut all = trackers(&[e], &columns).unwrap();
        for k in 0..=end_ms {
            let t_s = k as f64 * 1e-3;
            let row = [f(t_s), g.map_or(0.0, |g| g(t_s))];
            all[0].observe_row(k * MS, &row);
        }
        all[0].result()
    }

    #[test]
    fn settling_time_is_the_last_entry_into_the_band() {
        // e^{−5t} enters |x| ≤ 0.01 at ln(100)/5 = 0.921 s.
        let decay = |t: f64| (-5.0 * t).exp();
        let r = judge(
            Criterion::SettlesWithin {
                within_s: 1.0,
                band: 0.01,
            },
            2000,
            decay,
            None,
        );
        assert!(r.passed, "{}", r.message);
        assert!((r.measured - 100f64.ln() / 5.0).abs() < 1e-3, "{}", r.message);
        let r = judge(
            Criterion::SettlesWithin {
                within_s: 0.9,
                band: 0.01,
            },
            2000,
            decay,
            None,
        );
        assert!(!r.passed, "{}", r.message);
        // In the band early, out again at 1 s, back at 1.5 s: the last entry counts.
        let bump = |t: f64| if (1.0..1.5).contains(&t) { 1.0 } else { 0.0 };
        let r = judge(
            Criterion::SettlesWithin {
                within_s: 1.6,
                band: 0.01,
            },
            2000,
            bump,
            None,
        );
        assert!(r.passed && (r.measured - 1.5).abs() < 1e-9, "{}", r.message);
        let r = judge(
            Criterion::SettlesWithin {
                within_s: 1.2,
                band: 0.01,
            },
            2000,
            bump,
            None,
        );
        assert!(!r.passed, "{}", r.message);
        // Outside at the end: never settled.
        let r = judge(
            Criterion::SettlesWithin {
                within_s: 5.0,
                band: 0.01,
            },
            2000,
            |t| t,
            None,
        );
        assert!(!r.passed && r.measured == f64::INFINITY, "{}", r.message);
    }

    #[test]
    fn settles_after_is_met_by_a_late_or_no_settling_and_sees_through_crossings() {
        // e^{−5t} enters |x| ≤ 0.01 at ln(100)/5 = 0.921 s; a cosine decaying as e^{−t/2}
        // crosses the band every half period long before it stays in (ln(100)·2 ≈ 9.2 s).
        let band = 0.01;
        let judge_after =
            |after_s, f: &dyn Fn(f64) -> f64| judge(Criterion::SettlesAfter { after_s, band }, 12_000, f, None);
        let decay = |t: f64| (-5.0 * t).exp();
        let r = judge_after(0.9, &decay);
        assert!(r.passed && (r.measured - 0.921).abs() < 2e-3, "{}", r.message);
        let r = judge_after(1.0, &decay);
        assert!(!r.passed, "{}", r.message);
        assert!(r.message.contains("needed later than 1 s"), "{}", r.message);
        let ringing = |t: f64| (-0.5 * t).exp() * (10.0 * t).cos();
        let r = judge_after(8.0, &ringing);
        assert!(r.passed && r.measured > 8.0, "{}", r.message);
        // Never settling is slower than any bound.
        let r = judge_after(100.0, &|_| 1.0);
        assert!(r.passed && r.measured.is_infinite(), "{}", r.message);
    }

    #[test]
    fn settles_before_compares_two_settling_times() {
        let fast = |t: f64| (-10.0 * t).exp();
        let slow = |t: f64| (-2.0 * t).exp();
        let c = Criterion::SettlesBefore {
            band: 0.01,
            other_band: 0.01,
        };
        let r = judge(c, 3000, fast, Some(&slow));
        assert!(r.passed, "{}", r.message);
        // ln(100)·(1/10 − 1/2) s
        assert!((r.measured - 100f64.ln() * (0.1 - 0.5)).abs() < 2e-3, "{}", r.message);
        let r = judge(c, 3000, slow, Some(&fast));
        assert!(!r.passed && r.measured > 0.0, "{}", r.message);
        assert!(r.message.contains("y into"), "{}", r.message);
        // The other never settles in the window: this one is first.
        let r = judge(c, 3000, fast, Some(&|_| 1.0));
        assert!(r.passed, "{}", r.message);
        // This one never settles: not first, even if neither does.
        let r = judge(c, 3000, |_| 1.0, Some(&|_| 1.0));
        assert!(!r.passed, "{}", r.message);
    }

    #[test]
    fn settles_before_subtracts_other_minus_from_the_other_column() {
        // y = 1 + e^{−2t} settles to 1 only after the shift: y − 1 settles later than e^{−10t}
        // (pass); y alone never enters |y| ≤ 0.01, which settles_before counts as later still.
        let c = Criterion::SettlesBefore {
            band: 0.01,
            other_band: 0.01,
        };
        let columns = ["x".to_string(), "y".to_string(), "one".to_string()];
        let e = Expectation {
            other_minus: Some("one".into()),
            ..expectation(&[c], 0, 3000 * MS, Some("y"))
        };
        let run = |e: Expectation, x: &dyn Fn(f64) -> f64| {
            let mut all = trackers(&[e], &columns).unwrap();
            for k in 0..=3000u64 {
                let t_s = k as f64 * 1e-3;
                all[0].observe_row(k * MS, &[x(t_s), 1.0 + (-2.0 * t_s).exp(), 1.0]);
            }
            all[0].result()
        };
        let r = run(e.clone(), &|t| (-10.0 * t).exp());
        assert!(r.passed, "{}", r.message);
        assert!((r.measured - 100f64.ln() * (0.1 - 0.5)).abs() < 2e-3, "{}", r.message);
        assert!(r.message.contains("y − one into"), "{}", r.message);
        // x settles at ln(100)/1 = 4.6 s, never within the window: not first.
        let r = run(e, &|t| (-t).exp());
        assert!(!r.passed, "{}", r.message);
    }

    #[test]
    fn the_rate_is_the_slope_of_ln_x_and_tells_exponential_from_linear() {
        let exponential = |t: f64| 3.0 * (-4.0 * t).exp() * (1.0 + 0.01 * (50.0 * t).sin());
        let r = judge(Criterion::RateAtLeast(3.9), 1000, exponential, None);
        assert!(r.passed && (r.measured - 4.0).abs() < 0.02, "{}", r.message);
        assert!(!judge(Criterion::RateAtLeast(4.1), 1000, exponential, None).passed);
        // A linear fall from 1 to 0.02 over [0, 0.98] s also ends 50 times lower than it began,
        // which is all that decay_factor could see; its log-slope is steep only at the end,
        // and its fit's residual says it is no exponential.
        let linear = |t: f64| 1.0 - t;
        let r = judge(Criterion::RateAtLeast(3.9), 980, linear, None);
        assert!(!r.passed, "{}", r.message);
        let residual = |m: &str| -> f64 {
            let after = m.split("RMS residual ").nth(1).unwrap();
            after.split(',').next().unwrap().parse().unwrap()
        };
        assert!(residual(&r.message) > 0.3, "{}", r.message);
        let r = judge(Criterion::RateAtLeast(3.9), 1000, exponential, None);
        assert!(residual(&r.message) < 0.01, "{}", r.message);
        // ln 0 is undefined: not judged, so not passed.
        let r = judge(
            Criterion::RateAtLeast(0.0),
            100,
            |t| if t > 0.05 { 0.0 } else { 1.0 },
            None,
        );
        assert!(!r.passed && r.message.contains("undefined"), "{}", r.message);
    }

    #[test]
    fn outside_until_fails_at_the_first_sample_inside_the_band() {
        // e^{−t} enters |x| ≤ 0.5 at ln 2 = 0.693 s.
        let decay = |t: f64| (-t).exp();
        let r = judge(
            Criterion::OutsideUntil {
                until_s: 0.6,
                band: 0.5,
            },
            1000,
            decay,
            None,
        );
        assert!(r.passed, "{}", r.message);
        let r = judge(
            Criterion::OutsideUntil {
                until_s: 0.8,
                band: 0.5,
            },
            1000,
            decay,
            None,
        );
        assert!(!r.passed && (r.measured - 0.694).abs() < 1e-9, "{}", r.message);
    }

    #[test]
    fn monotone_reports_the_largest_step_against_its_direction() {
        let decay = |t: f64| (-t).exp();
        let r = judge(Criterion::Monotone(Direction::Decreasing), 1000, decay, None);
        assert!(r.passed && r.measured == 0.0, "{}", r.message);
        assert!(!judge(Criterion::Monotone(Direction::Increasing), 1000, decay, None).passed);
        let bumped = |t: f64| (-t).exp() + if t >= 0.5 { 0.01 } else { 0.0 };
        let r = judge(Criterion::Monotone(Direction::Decreasing), 1000, bumped, None);
        let step = 0.01 - ((-0.499f64).exp() - (-0.5f64).exp());
        assert!(!r.passed && (r.measured - step).abs() < 1e-12, "{}", r.message);
        assert_eq!(r.at_s, Some(0.5));
    }
}
