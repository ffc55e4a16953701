//! Recording: each plant report (+ the torques and controller signals that answered it) ⇒ one
//! row of named signals, fed to the expectation trackers, the run statistics and, decimated,
//! a [`RowSink`] (the CSV file).
//!
//! Independent of how the reports arrive: the in-process loop calls [`Recorder::record`]
//! directly; a co-simulation feeds it from bus messages.
//!
//! Row `k` holds the plant state at `t_k` and the controller output computed from the
//! observation at `t_k` (applied over `[t_k, t_k+1)` for `k < steps`).

use std::io;

use handsim_scenario::expect::{self, ExpectationResult, Tracker, UnknownSignal};
use handsim_scenario::{Expectation, RecordedReport, ResidualMax, RowLayout};
use serde::Serialize;

use crate::digest::{kind_of, EventDigest};

/// Where rows go (the CSV file, memory, …).
pub trait RowSink: Send {
    fn write_header(&mut self, columns: &[String]) -> io::Result<()>;
    fn write_row(&mut self, row: &[f64]) -> io::Result<()>;
    /// Flush everything written.
    fn finish(&mut self) -> io::Result<()>;
}

/// Rows kept in memory (tests, small runs).
#[derive(Debug, Clone, Default)]
pub struct MemorySink {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl RowSink for MemorySink {
    fn write_header(&mut self, columns: &[String]) -> io::Result<()> {
        self.columns = columns.to_vec();
        Ok(())
    }
    fn write_row(&mut self, row: &[f64]) -> io::Result<()> {
        self.rows.push(row.to_vec());
        Ok(())
    }
    fn finish(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// A plant event with the step and time of the report that carried it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventRecord {
    pub step: u64,
    pub t_s: f64,
    /// The plant event's JSON object (its `event` tag and fields).
    #[serde(flatten)]
    pub event: serde_json::Value,
}

/// Energy bookkeeping over a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct EnergySummary {
    /// `energy.total_j` at step 0.
    pub initial_total_j: f64,
    /// max |energy.balance_error_j|.
    pub max_abs_balance_error_j: f64,
    /// The same relative to |initial_total_j| (`None` when that is 0).
    pub max_abs_balance_error_relative: Option<f64>,
    /// When the largest error occurred.
    pub max_abs_balance_error_at_s: f64,
}

/// What a finished recording knows.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub columns: Vec<String>,
    /// The last recorded row (all NaN when nothing was recorded).
    pub final_row: Vec<f64>,
    /// Reports recorded (steps + 1 for a complete run).
    pub samples: u64,
    /// Rows written to the sink.
    pub rows_written: u64,
    /// Step index and time of the last report.
    pub last_step: u64,
    pub last_time_ns: u64,
    pub residuals: ResidualMax,
    pub energy: EnergySummary,
    /// The plant's events: counted by kind, the first and last of each kept.
    pub events: EventDigest<EventRecord>,
    pub expectations: Vec<ExpectationResult>,
}

/// Decimation of the rows written (expectations and statistics see every report).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordOptions {
    /// Write the rows of steps that are multiples of this (and always the last one); ≥ 1.
    pub record_every: u64,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self { record_every: 1 }
    }
}

/// Turns reports into rows and keeps what the expectations and the summary need.
pub struct Recorder<L: RowLayout> {
    layout: L,
    row: Vec<f64>,
    sink: Option<Box<dyn RowSink>>,
    record_every: u64,
    last_row_written: bool,
    samples: u64,
    rows_written: u64,
    last_step: u64,
    last_time_ns: u64,
    trackers: Vec<Tracker>,
    residuals: ResidualMax,
    energy: EnergySummary,
    events: EventDigest<EventRecord>,
}

/// A recorder could not start.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    #[error(transparent)]
    UnknownSignal(#[from] UnknownSignal),
    #[error("writing the trajectory header: {0}")]
    Io(#[from] io::Error),
}

impl<L: RowLayout> Recorder<L> {
    /// A recorder for `layout` checking `expectations`, writing its header to `sink`.
    pub fn new(
        layout: L,
        expectations: &[Expectation],
        options: RecordOptions,
        mut sink: Option<Box<dyn RowSink>>,
    ) -> Result<Self, RecorderError> {
        let trackers = expect::trackers(expectations, layout.columns())?;
        if let Some(s) = sink.as_mut() {
            s.write_header(layout.columns())?;
        }
        Ok(Self {
            row: vec![f64::NAN; layout.columns().len()],
            layout,
            sink,
            record_every: options.record_every.max(1),
            last_row_written: false,
            samples: 0,
            rows_written: 0,
            last_step: 0,
            last_time_ns: 0,
            trackers,
            residuals: ResidualMax::default(),
            energy: EnergySummary::default(),
            events: EventDigest::default(),
        })
    }

    pub fn layout(&self) -> &L {
        &self.layout
    }

    /// The most recent row.
    pub fn row(&self) -> &[f64] {
        &self.row
    }

    /// One report, the torques computed from it and the controller's signals.
    pub fn record<S: AsRef<str>>(
        &mut self,
        report: &L::Report,
        torques: &[f64],
        signals: &[(S, f64)],
    ) -> io::Result<()> {
        let (step, time_ns) = (report.step(), report.time_ns());
        self.layout.fill_row(report, torques, signals, &mut self.row);
        for t in &mut self.trackers {
            t.observe_row(time_ns, &self.row);
        }
        let t_s = time_ns as f64 / 1e9;
        let r = report.residuals();
        let m = &mut self.residuals;
        m.position_max_m = nan_max(m.position_max_m, r.position_max_m);
        m.velocity_max_m_per_s = nan_max(m.velocity_max_m_per_s, r.velocity_max_m_per_s);
        m.no_slip_max_m_per_s = nan_max(m.no_slip_max_m_per_s, r.no_slip_max_m_per_s);
        m.no_spin_max_rad_per_s = r
            .no_spin_max_rad_per_s
            .map(|v| m.no_spin_max_rad_per_s.map_or(v, |max| nan_max(max, v)));
        if self.samples == 0 {
            self.energy.initial_total_j = report.total_energy_j();
        }
        let balance = report.energy_balance_error_j().abs();
        let max = self.energy.max_abs_balance_error_j;
        if balance > max || (balance.is_nan() && !max.is_nan()) {
            self.energy.max_abs_balance_error_j = balance;
            self.energy.max_abs_balance_error_at_s = t_s;
        }
        for event in report.events_json() {
            self.events.push(&kind_of(&event), EventRecord { step, t_s, event });
        }
        self.samples += 1;
        self.last_step = step;
        self.last_time_ns = time_ns;
        self.last_row_written = false;
        if step.is_multiple_of(self.record_every) {
            self.write_current()?;
        }
        Ok(())
    }

    fn write_current(&mut self) -> io::Result<()> {
        if let Some(s) = self.sink.as_mut() {
            s.write_row(&self.row)?;
            self.rows_written += 1;
        }
        self.last_row_written = true;
        Ok(())
    }

    /// Writes the last row if decimation skipped it, flushes the sink, evaluates expectations.
    pub fn finish(mut self) -> io::Result<Recording> {
        if self.samples > 0 && !self.last_row_written {
            self.write_current()?;
        }
        if let Some(s) = self.sink.as_mut() {
            s.finish()?;
        }
        let e0 = self.energy.initial_total_j;
        self.energy.max_abs_balance_error_relative =
            (e0 != 0.0 && e0.is_finite()).then(|| self.energy.max_abs_balance_error_j / e0.abs());
        Ok(Recording {
            columns: self.layout.columns().to_vec(),
            final_row: self.row,
            samples: self.samples,
            rows_written: self.rows_written,
            last_step: self.last_step,
            last_time_ns: self.last_time_ns,
            residuals: self.residuals,
            energy: self.energy,
            events: self.events,
            expectations: expect::results(&self.trackers),
        })
    }
}

/// max that keeps NaN (a NaN residual must not be hidden).
fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A report of one signal, and the layout that records it: the recorder alone under test.
    #[derive(Clone, Default)]
    struct Report {
        step: u64,
        time_ns: u64,
        position_residual_m: f64,
        total_j: f64,
        balance_error_j: f64,
    }

    impl RecordedReport for Report {
        fn step(&self) -> u64 {
            self.step
        }
        fn time_ns(&self) -> u64 {
            self.time_ns
        }
        fn residuals(&self) -> ResidualMax {
            ResidualMax {
                position_max_m: self.position_residual_m,
                ..ResidualMax::default()
            }
        }
        fn total_energy_j(&self) -> f64 {
            self.total_j
        }
        fn energy_balance_error_j(&self) -> f64 {
            self.balance_error_j
        }
        fn events_json(&self) -> Vec<serde_json::Value> {
            Vec::new()
        }
    }

    struct OneColumn(Vec<String>);

    impl RowLayout for OneColumn {
        type Report = Report;
        fn columns(&self) -> &[String] {
            &self.0
        }
        fn fill_row<S: AsRef<str>>(&self, report: &Report, _: &[f64], _: &[(S, f64)], row: &mut [f64]) {
            row[0] = report.step as f64;
        }
    }

    #[test]
    fn recorder_decimates_and_keeps_statistics() {
        let mut rec = Recorder::new(
            OneColumn(vec!["step".into()]),
            &[],
            RecordOptions { record_every: 2 },
            Some(Box::new(MemorySink::default())),
        )
        .unwrap();
        for step in 0..=5u64 {
            let report = Report {
                step,
                time_ns: step * 1000,
                position_residual_m: step as f64,
                total_j: 2.0,
                balance_error_j: if step == 3 { -0.5 } else { 0.1 },
            };
            rec.record(&report, &[], &[] as &[(&str, f64)]).unwrap();
        }
        let r = rec.finish().unwrap();
        // Steps 0, 2, 4 and the last one, 5.
        assert_eq!((r.samples, r.rows_written), (6, 4));
        assert_eq!(r.residuals.position_max_m, 5.0);
        assert_eq!(r.energy.max_abs_balance_error_j, 0.5);
        assert_eq!(r.energy.max_abs_balance_error_at_s, 3e-6);
        assert_eq!(r.energy.max_abs_balance_error_relative, Some(0.25));
        assert_eq!(r.last_step, 5);
    }
}
