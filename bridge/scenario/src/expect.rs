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
    #[serde(default)]
    note: Option<String>,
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
}

impl Criterion {
    /// The key that sets it in `[[expect]]`.
    pub fn key(&self) -> &'static str {
        match self {
            Criterion::Min(_) => "min",
            Criterion::Max(_) => "max",
            Criterion::MaxAbs(_) => "max_abs",
            Criterion::DecayFactor(_) => "decay_factor",
        }
    }

    pub fn bound(&self) -> f64 {
        match *self {
            Criterion::Min(v) | Criterion::Max(v) | Criterion::MaxAbs(v) | Criterion::DecayFactor(v) => v,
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
    pub from_ns: u64,
    /// Window end (default, or clipped to, the end of the run).
    pub to_ns: u64,
    /// In file order: min, max, max_abs, decay_factor.
    pub criteria: Vec<Criterion>,
    pub note: Option<String>,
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
    for (field, name) in [("signal", Some(&e.signal)), ("minus", e.minus.as_ref())] {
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
        from_ns: ((from_s * 1e9).round() as u64).min(to_ns),
        to_ns,
        criteria,
        note: e.note.clone(),
        outcome: e.outcome,
        deviation,
    })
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
    /// The samples could judge the bound (complete window, no NaN, at least one sample).
    #[serde(skip)]
    judged: bool,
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
    declared: DeclaredOutcome,
    deviation: Option<String>,
    /// Worst `(value, time)`: lowest (min), highest (max), largest |x| (max_abs).
    worst: Option<(f64, u64)>,
    first: Option<(f64, u64)>,
    last: Option<(f64, u64)>,
    nan_at: Option<u64>,
    last_seen_ns: Option<u64>,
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
            declared: expectation.outcome,
            deviation: expectation.deviation.clone(),
            worst: None,
            first: None,
            last: None,
            nan_at: None,
            last_seen_ns: None,
        }
    }

    /// The value this tracker checks in a recorded row.
    pub fn value(&self, row: &[f64]) -> f64 {
        row[self.column] - self.minus_column.map_or(0.0, |m| row[m])
    }

    /// One sample of the signal at `time_ns`.
    pub fn observe(&mut self, time_ns: u64, value: f64) {
        self.last_seen_ns = Some(time_ns);
        if time_ns < self.from_ns || time_ns > self.to_ns {
            return;
        }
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
            Criterion::MaxAbs(_) | Criterion::DecayFactor(_) => new.abs() > old.abs(),
        };
        match self.worst {
            Some((old, _)) if !worse(value, old) => {}
            _ if value.is_nan() => {}
            _ => self.worst = Some((value, time_ns)),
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
        }
        out.judged = true;
        out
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
        out.extend(e.criteria.iter().map(|&c| Tracker::new(e, c, column, minus)));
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
            from_ns,
            to_ns,
            criteria,
            note: None,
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
            from_ns: 0,
            to_ns: 4,
            criteria: criteria.to_vec(),
            note: None,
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
