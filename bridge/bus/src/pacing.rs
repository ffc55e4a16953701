//! Real-time pacing of the lockstep (`--real-time-factor X`): state `k` goes out no earlier
//! than its wall-clock slot, `origin + k·period/X`, for hardware in the loop and for watching
//! a run at its real speed.
//!
//! A period is *late* when the plant reaches its slot after the slot (the controller, the
//! plant step or the transport took longer than `period/X`). A run that falls behind by more
//! than one scaled period (a pause, a hung controller) is re-anchored at the late state, so
//! that it keeps its pace from there instead of rushing to catch up. The slot error (when the
//! state went out, minus its slot) is kept as percentiles.

use std::time::{Duration, Instant};

use crate::stats::LatencyRecord;

/// Holds each period to its slot.
#[derive(Debug)]
pub struct Pacer {
    /// Wall-clock length of one control period: `control_period / real_time_factor`.
    slot_ns: f64,
    real_time_factor: f64,
    /// Where slot `origin_k` lies; `None` before the first state.
    origin: Option<(Instant, u64)>,
    late_periods: u64,
    re_anchored: u64,
    slot_errors: LatencyRecord,
}

/// What the pacing did over a run.
#[derive(Debug, Clone)]
pub struct PacingSummary {
    pub real_time_factor: f64,
    /// Periods whose state went out after its slot.
    pub late_periods: u64,
    /// Times the run fell behind by more than one period and was re-anchored.
    pub re_anchored: u64,
    /// State publication minus its slot, over every state.
    pub slot_errors: LatencyRecord,
}

impl Pacer {
    /// `real_time_factor` > 0 and finite (2: twice real time), `control_period_ns` > 0.
    pub fn new(control_period_ns: u64, real_time_factor: f64) -> Self {
        Self {
            slot_ns: control_period_ns as f64 / real_time_factor,
            real_time_factor,
            origin: None,
            late_periods: 0,
            re_anchored: 0,
            slot_errors: LatencyRecord::default(),
        }
    }

    /// Waits (sleeping) until the slot of state `k`, then notes how far from it the state goes.
    pub fn wait_for_slot(&mut self, k: u64) {
        let now = Instant::now();
        let (origin, origin_k) = *self.origin.get_or_insert((now, k));
        let slot = origin + Duration::from_secs_f64(k.saturating_sub(origin_k) as f64 * self.slot_ns * 1e-9);
        if now <= slot {
            std::thread::sleep(slot - now);
        } else {
            self.late_periods += 1;
            if (now - slot).as_secs_f64() * 1e9 > self.slot_ns {
                self.origin = Some((now, k));
                self.re_anchored += 1;
            }
        }
        self.slot_errors
            .record(Instant::now().saturating_duration_since(slot).as_nanos() as u64);
    }

    pub fn summary(&self) -> PacingSummary {
        PacingSummary {
            real_time_factor: self.real_time_factor,
            late_periods: self.late_periods,
            re_anchored: self.re_anchored,
            slot_errors: self.slot_errors.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_go_out_no_earlier_than_their_slots() {
        // 2 ms periods at twice real time: a slot every millisecond.
        let mut pacer = Pacer::new(2_000_000, 2.0);
        let start = Instant::now();
        for k in 0..=20 {
            pacer.wait_for_slot(k);
            assert!(start.elapsed() >= Duration::from_millis(k), "state {k} before its slot");
        }
        let summary = pacer.summary();
        assert_eq!(summary.slot_errors.len(), 21);
        assert_eq!(summary.real_time_factor, 2.0);
    }

    #[test]
    fn a_run_that_falls_behind_is_late_and_re_anchored_not_rushed() {
        let mut pacer = Pacer::new(1_000_000, 1.0);
        pacer.wait_for_slot(0);
        std::thread::sleep(Duration::from_millis(20));
        // 20 periods behind: late, re-anchored here, so state 2 waits a whole period again.
        pacer.wait_for_slot(1);
        let behind = Instant::now();
        pacer.wait_for_slot(2);
        assert!(behind.elapsed() >= Duration::from_micros(900));
        let summary = pacer.summary();
        assert_eq!((summary.late_periods, summary.re_anchored), (1, 1));
    }
}
