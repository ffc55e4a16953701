//! Run outputs: `trajectory.csv` (one row per recorded step, header row) and `summary.json`,
//! plus the short text table printed after a run.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{self, BufWriter, Write as _};
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};

use handsim_scenario::any::Header;
use handsim_scenario::expect::{Outcome, Role};
use handsim_scenario::kind::is_absent;
use handsim_scenario::{ExpectationResult, InitialProjection, ResidualMax};

use crate::digest::EventCounts;
use crate::record::{EnergySummary, EventRecord, Recording, RowSink};

pub const TRAJECTORY_FILE: &str = "trajectory.csv";
pub const SUMMARY_FILE: &str = "summary.json";
/// The MCAP log of the bus (`handsim plant` / `handsim run`).
pub const MCAP_FILE: &str = "run.mcap";
/// The Rerun recording (`handsim plant` / `handsim run`).
pub const RRD_FILE: &str = "run.rrd";

/// Rows to a CSV file. Floats are written as the shortest decimal that reads back to them, laid
/// out as Rust's `{}` lays them out (no exponent; `NaN`, `inf`, `-inf` spelled out), an
/// [`ABSENT`](handsim_scenario::kind::ABSENT) value as an empty cell.
pub struct CsvSink {
    file: BufWriter<File>,
    /// The row being written (reused: no allocation per row).
    line: String,
    digits: zmij::Buffer,
}

impl CsvSink {
    pub fn create(path: &Path) -> io::Result<Self> {
        Ok(Self {
            file: BufWriter::new(File::create(path)?),
            line: String::new(),
            digits: zmij::Buffer::new(),
        })
    }
}

impl RowSink for CsvSink {
    fn write_header(&mut self, columns: &[String]) -> io::Result<()> {
        // The csv crate quotes a column name that needs it; a number cell never does, so the
        // rows are written directly (the crate's per-field scan cost a step as much as its
        // physics). The header stays in the buffer with the first rows.
        let mut header = csv::Writer::from_writer(Vec::new());
        header.write_record(columns)?;
        let header = header.into_inner().map_err(|e| e.into_error())?;
        self.file.write_all(&header)
    }

    fn write_row(&mut self, row: &[f64]) -> io::Result<()> {
        self.line.clear();
        for (i, &v) in row.iter().enumerate() {
            if i > 0 {
                self.line.push(',');
            }
            if !is_absent(v) {
                push_display(&mut self.line, v, &mut self.digits);
            }
        }
        self.line.push('\n');
        self.file.write_all(self.line.as_bytes())
    }

    fn finish(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

/// `(name, value)` pairs serialized as a JSON object in their order (non-finite ⇒ `null`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OrderedValues(pub Vec<(String, f64)>);

impl OrderedValues {
    pub fn get(&self, name: &str) -> Option<f64> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }
}

impl Serialize for OrderedValues {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            map.serialize_entry(k, v)?;
        }
        map.end()
    }
}

/// Everything `summary.json` says about a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub path: String,
    pub description: String,
    /// Control steps taken.
    pub steps: u64,
    /// Control steps the scenario asks for.
    pub planned_steps: u64,
    pub control_period_s: f64,
    pub simulated_time_s: f64,
    pub wall_time_s: f64,
    /// simulated / wall time (`null` when the wall time is 0).
    pub real_time_factor: Option<f64>,
    /// Rows in trajectory.csv.
    pub rows_written: u64,
    /// Last value of every signal (column order).
    pub final_values: OrderedValues,
    pub max_residuals: ResidualMax,
    pub energy: EnergySummary,
    /// The plant's events in order: every one in a short run; in a long one the first and
    /// last [`KEPT_PER_KIND`](crate::digest::KEPT_PER_KIND) of each kind (`event_counts` has
    /// them all).
    pub events: Vec<EventRecord>,
    pub event_counts: EventCounts,
    /// One result per criterion of every `[[expect]]` entry, in file order.
    pub expectations: Vec<ExpectationResult>,
    /// How many of `expectations` are PASS, DEVIATES (as declared) and FAIL.
    pub expectation_counts: ExpectationCounts,
    /// How far `initial.inconsistent = "project"` moved the initial state onto the contact
    /// constraints (zero when it was consistent).
    pub initial_projection: InitialProjection,
    /// Why the run stopped early, if it did.
    pub error: Option<String>,
    /// No error and every expectation's outcome is as declared (PASS or DEVIATES, none FAIL).
    pub passed: bool,
    /// Co-simulation figures (`handsim plant` / `handsim run` only; absent for `handsim sim`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lockstep: Option<Lockstep>,
    /// What the bus recorder wrote (`handsim plant` / `handsim run` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<BusRecording>,
}

/// The outcomes of a run's expectations, counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct ExpectationCounts {
    /// Every result (one per criterion of every `[[expect]]` entry).
    pub total: usize,
    /// Declared `pass`, bound met.
    pub pass: usize,
    /// Declared `outcome = "deviates"`, and the bounds indeed not met.
    pub deviates: usize,
    /// Not as declared (a bound not met, or a stale declared deviation).
    pub fail: usize,
    /// Of `pass`, the papers' claims (REPRODUCED).
    pub reproduced: usize,
}

impl ExpectationCounts {
    pub fn of(results: &[ExpectationResult]) -> Self {
        let count = |o: Outcome| results.iter().filter(|r| r.outcome == o).count();
        Self {
            total: results.len(),
            pass: count(Outcome::Pass),
            deviates: count(Outcome::Deviates),
            fail: count(Outcome::Fail),
            reproduced: results.iter().filter(|r| r.label() == "REPRODUCED").count(),
        }
    }

    /// `"27/29 expectations passed, 2 deviate as declared"` (the deviations only when there are).
    pub fn line(&self) -> String {
        let mut out = format!("{}/{} expectations passed", self.pass, self.total);
        if self.reproduced > 0 {
            let _ = write!(out, " ({} of them papers' claims, REPRODUCED)", self.reproduced);
        }
        if self.deviates > 0 {
            let _ = write!(out, ", {} deviate as declared", self.deviates);
        }
        out
    }
}

/// The bus recorder's outputs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BusRecording {
    pub mcap: Option<String>,
    pub rrd: Option<String>,
    /// Bus messages in the MCAP log.
    pub messages_logged: u64,
    /// Steps the Rerun view dropped because it was behind (never dropped from the MCAP log).
    pub viewer_dropped: u64,
}

/// What the lockstep over the bus did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Lockstep {
    /// Control steps per wall-clock second of the lockstep loop.
    pub steps_per_s: f64,
    /// Wall time from publishing State k to receiving the accepted Command k.
    pub round_trip_us: Percentiles,
    /// Rejected commands by reason (`wrong_step`, `wrong_length`, `non_finite`, `not_active`,
    /// `undecodable`, `duplicate_id`).
    pub rejected: std::collections::BTreeMap<String, u64>,
    pub deadline_misses: u64,
    /// Messages other processes published on the plant's own keys (`description`, `state`,
    /// `event`, `ground_truth`), by key; only keys that saw any (empty: none). The recording
    /// keeps them apart under `intrusion/<key>`.
    pub intrusions: std::collections::BTreeMap<String, u64>,
    /// Real-time pacing (`--real-time-factor`), when on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pacing: Option<Pacing>,
    /// Bus events (controllers joined/left/activated, swaps, pauses, rejections) in order,
    /// kept as `events` are (`bus_event_counts` has them all, rejections by reason).
    pub bus_events: Vec<handsim_schemas::Event>,
    pub bus_event_counts: EventCounts,
    /// With `--breakdown`: the mean wall time of each lockstep stage of the plant, µs
    /// (`handsim bench lockstep --breakdown`).
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub breakdown_us: std::collections::BTreeMap<String, f64>,
}

/// How a paced lockstep kept its wall-clock slots.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Pacing {
    /// `--real-time-factor` (the achieved one is the summary's `real_time_factor`).
    pub requested_real_time_factor: f64,
    /// Periods whose state went out after its slot.
    pub late_periods: u64,
    /// Times the run fell more than one period behind and took its pace again from there.
    pub re_anchored: u64,
    /// When each state went out, minus its slot.
    pub slot_error_us: Percentiles,
}

/// Latency figures (nearest-rank percentiles, in µs; NaN, i.e. `null`, without samples).
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Percentiles {
    pub count: usize,
    pub mean_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

impl Summary {
    pub fn new(scenario: Header<'_>, recording: &Recording, wall: Duration, error: Option<String>) -> Self {
        let simulated_time_s = recording.last_time_ns as f64 / 1e9;
        let wall_time_s = wall.as_secs_f64();
        let passed = error.is_none() && recording.expectations.iter().all(|e| e.outcome != Outcome::Fail);
        Self {
            scenario: scenario.name.to_string(),
            path: scenario.path.display().to_string(),
            description: scenario.description.to_string(),
            steps: recording.samples.saturating_sub(1),
            planned_steps: scenario.timing.steps,
            control_period_s: scenario.timing.control_period_s(),
            simulated_time_s,
            wall_time_s,
            real_time_factor: (wall_time_s > 0.0).then(|| simulated_time_s / wall_time_s),
            rows_written: recording.rows_written,
            final_values: OrderedValues(
                recording
                    .columns
                    .iter()
                    .cloned()
                    .zip(recording.final_row.iter().copied())
                    .collect(),
            ),
            max_residuals: recording.residuals,
            energy: recording.energy,
            events: recording.events.examples(),
            event_counts: recording.events.counts(),
            expectations: recording.expectations.clone(),
            expectation_counts: ExpectationCounts::of(&recording.expectations),
            initial_projection: InitialProjection::default(),
            error,
            passed,
            lockstep: None,
            recording: None,
        }
    }

    /// The short text report printed after a run.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let rtf = self
            .real_time_factor
            .map_or(String::new(), |r| format!(", {r:.3}× real time"));
        let _ = writeln!(
            out,
            "{}: {} of {} steps, {} s simulated in {:.3} s{rtf}",
            self.scenario, self.steps, self.planned_steps, self.simulated_time_s, self.wall_time_s
        );
        let keys: Vec<&(String, f64)> = self
            .final_values
            .0
            .iter()
            .filter(|(k, _)| {
                k.starts_with("object.") && ["x_m", "y_m", "theta_rad"].iter().any(|s| k.ends_with(s))
                    || ["in_contact", "normal_force_n", "deformation_m", "friction_cone_ratio"]
                        .iter()
                        .any(|s| k.ends_with(&format!(".{s}")))
                    || k == "energy.total_j"
            })
            .collect();
        let keys: Vec<&(String, f64)> = if keys.len() > 1 {
            keys
        } else {
            // No object or contacts: show the fingertips.
            self.final_values
                .0
                .iter()
                .filter(|(k, _)| k.ends_with(".tip_x_m") || k.ends_with(".tip_y_m") || k == "energy.total_j")
                .collect()
        };
        let width = keys.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
        let _ = writeln!(out, "final values (t = {} s):", self.simulated_time_s);
        for (k, v) in keys {
            let _ = writeln!(out, "  {k:<width$}  {v:.6e}");
        }
        let r = &self.max_residuals;
        let _ = writeln!(
            out,
            "max residuals: position {:.3e} m, velocity {:.3e} m/s, no-slip {:.3e} m/s",
            r.position_max_m, r.velocity_max_m_per_s, r.no_slip_max_m_per_s
        );
        let e = &self.energy;
        let relative = e
            .max_abs_balance_error_relative
            .map_or(String::new(), |x| format!(" ({x:.3e} of |initial total|)"));
        let _ = writeln!(
            out,
            "energy balance: max |error| {:.3e} J at t = {} s{relative}; initial total {:.6e} J",
            e.max_abs_balance_error_j, e.max_abs_balance_error_at_s, e.initial_total_j
        );
        if let Some(friction_j) = self.final_values.get("energy.contact_friction_j").filter(|w| *w > 0.0) {
            let share = self
                .final_values
                .get("energy.input_work_j")
                .filter(|w| *w > 0.0)
                .map_or(String::new(), |w| {
                    format!(" ({:.1} % of the input work)", 100.0 * friction_j / w)
                });
            let _ = writeln!(out, "contact friction: sliding took {friction_j:.3e} J{share}");
        }
        let p = self.initial_projection;
        if p.position_change != 0.0 || p.velocity_change != 0.0 {
            let _ = writeln!(
                out,
                "initial state projected onto the contacts: |Δν| = {:.3e}, |Δν̇| = {:.3e}",
                p.position_change, p.velocity_change
            );
        }
        if !self.events.is_empty() {
            let _ = writeln!(out, "events: {}", self.event_counts.total);
            for ev in self.events.iter().take(10) {
                let text = serde_json::to_string(&ev.event).unwrap_or_default();
                let _ = writeln!(out, "  t = {} s  {text}", ev.t_s);
            }
            if self.event_counts.total > 10 {
                let _ = writeln!(
                    out,
                    "  … {} more (summary.json: counts by kind, the first and last of each)",
                    self.event_counts.total - 10
                );
            }
        }
        if !self.expectations.is_empty() {
            let _ = writeln!(out, "expectations:");
            for x in &self.expectations {
                let _ = writeln!(
                    out,
                    "  {}  {} {} {:e}: {}",
                    x.label(),
                    x.signal,
                    x.criterion,
                    x.bound,
                    x.message
                );
                if let Role::Claim { claim, source } = &x.role {
                    let _ = writeln!(out, "      claim ({source}): “{claim}”");
                }
                if let (Outcome::Deviates, Some(deviation)) = (x.outcome, &x.deviation) {
                    let _ = writeln!(out, "      deviation: {deviation}");
                }
            }
        }
        if let Some(l) = &self.lockstep {
            let r = &l.round_trip_us;
            let rejected: u64 = l.rejected.values().sum();
            let _ = writeln!(
                out,
                "lockstep: {:.0} steps/s, round trip p50 {:.1} µs, p90 {:.1} µs, p99 {:.1} µs; {rejected} commands rejected {:?}, {} deadline misses",
                l.steps_per_s, r.p50_us, r.p90_us, r.p99_us, l.rejected, l.deadline_misses
            );
        }
        if let Some(err) = &self.error {
            let _ = writeln!(out, "error: {err}");
        }
        let _ = writeln!(
            out,
            "{}: {}",
            if self.passed { "PASSED" } else { "FAILED" },
            self.expectation_counts.line()
        );
        out
    }
}

/// Creates `dir` (and parents).
pub fn create_out_dir(dir: &Path) -> io::Result<()> {
    std::fs::create_dir_all(dir)
}

/// Writes `dir/summary.json` (pretty) ⇒ its path.
pub fn write_summary(dir: &Path, summary: &Summary) -> io::Result<PathBuf> {
    let path = dir.join(SUMMARY_FILE);
    let mut w = BufWriter::new(File::create(&path)?);
    serde_json::to_writer_pretty(&mut w, summary)?;
    io::Write::write_all(&mut w, b"\n")?;
    io::Write::flush(&mut w)?;
    Ok(path)
}

/// Appends `v` laid out as `format!("{v}")` writes it, from zmij's shortest round-trip digits
/// (`{}` costs a lockstep step more than its physics over a row of ~190 cells). The text is
/// `{}`'s but for an exact tie between two shortest decimals, where zmij rounds the last digit
/// to even and `{}` up: either reads back to `v`.
fn push_display(out: &mut String, v: f64, digits: &mut zmij::Buffer) {
    if !v.is_finite() {
        // Writing to a String cannot fail.
        let _ = write!(out, "{v}");
        return;
    }
    // zmij writes `[-]int.frac` (`{}`'s layout, but `.0` for a whole number) or, far from 1,
    // `[-]mantissa e[-]exp`, which `{}` writes out in full.
    let text = digits.format_finite(v);
    match text.split_once('e') {
        None => out.push_str(text.strip_suffix(".0").unwrap_or(text)),
        Some((mantissa, exponent)) => {
            let exponent: i64 = exponent.parse().expect("zmij writes an integer exponent");
            push_expanded(out, mantissa, exponent);
        }
    }
}

/// Appends `mantissa`·10^`exponent` (zmij's `[-]d[.ddd]`) without an exponent.
fn push_expanded(out: &mut String, mantissa: &str, exponent: i64) {
    let (negative, mantissa) = match mantissa.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, mantissa),
    };
    let (int, frac) = mantissa.split_once('.').unwrap_or((mantissa, ""));
    // zmij's mantissa has one non-zero digit before its point.
    let digits = int.len() + frac.len();
    let point = int.len() as i64 + exponent;
    if negative {
        out.push('-');
    }
    if point <= 0 {
        out.push_str("0.");
        out.extend(std::iter::repeat_n('0', (-point) as usize));
        out.push_str(int);
        out.push_str(frac);
    } else {
        // A whole number: zmij uses an exponent only beyond 16 digits, more than it has.
        out.push_str(int);
        out.push_str(frac);
        out.extend(std::iter::repeat_n('0', point as usize - digits));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handsim_scenario::kind::ABSENT;

    /// `push_display` gives `{}`'s text, or at an exact tie the other shortest decimal (the
    /// last digit differs, both read back to the value): across every binary exponent (random
    /// bit patterns), short decimals, integers, powers of ten, signed zeros, subnormals and the
    /// extremes.
    #[test]
    fn cells_are_written_as_display_writes_them() {
        let mut values = vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            100.0,
            1e15,
            1e16,
            1e17,
            1e-5,
            1e-7,
            1.5e-300,
            123456789012345680.0,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::EPSILON,
            5e-324,
            -f64::from_bits(0x000f_ffff_ffff_ffff), // the largest subnormal
        ];
        // A fixed-seed xorshift: the same values every run.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..300_000 {
            let bits = next();
            values.push(f64::from_bits(bits));
            values.push((bits % 2_000_001) as f64 / 1000.0 - 1000.0);
            values.push((bits >> 11) as f64 * 10f64.powi((bits % 40) as i32 - 20));
        }
        for e in -320..=308 {
            values.push(10f64.powi(e));
            values.push(-3.0 * 10f64.powi(e));
        }
        let (mut out, mut digits, mut ties) = (String::new(), zmij::Buffer::new(), 0);
        for v in values.into_iter().filter(|v| v.is_finite()) {
            out.clear();
            push_display(&mut out, v, &mut digits);
            let display = format!("{v}");
            if out != display {
                let (ours, theirs) = (out.split_at(out.len() - 1), display.split_at(display.len() - 1));
                assert_eq!(ours.0, theirs.0, "bits {:#x}: {out} against {display}", v.to_bits());
                assert_eq!(out.parse::<f64>().unwrap().to_bits(), v.to_bits(), "{out}");
                ties += 1;
            }
        }
        // Ties are rare: a value halfway between two shortest decimals.
        assert!(ties < 1000, "{ties} cells differ from {{}}");
    }

    #[test]
    fn an_absent_value_is_an_empty_cell_and_non_finite_values_are_spelled_out() {
        let path = std::env::temp_dir().join(format!("handsim-csv-{}.csv", std::process::id()));
        let mut sink = CsvSink::create(&path).unwrap();
        sink.write_header(&["a", "b", "c", "d", "e"].map(String::from)).unwrap();
        sink.write_row(&[ABSENT, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 0.1])
            .unwrap();
        sink.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(text, "a,b,c,d,e\n,NaN,inf,-inf,0.1\n");
        // What a CSV reader makes of them: Rust's own parser reads every spelled-out value.
        let cells: Vec<&str> = text.lines().nth(1).unwrap().split(',').collect();
        assert!(cells[0].parse::<f64>().is_err());
        assert!(cells[1].parse::<f64>().unwrap().is_nan());
        assert_eq!(cells[2].parse::<f64>().unwrap(), f64::INFINITY);
        assert_eq!(cells[3].parse::<f64>().unwrap(), f64::NEG_INFINITY);
    }
}
