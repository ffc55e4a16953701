//! Per-stage timing of the lockstep (`handsim bench lockstep --breakdown`): what a step costs
//! beyond a raw ping-pong, stage by stage, on each side.
//!
//! Off by default: then no clock is read ([`Breakdown::now`] is `None`). On, each stage adds
//! its wall time to a sum (atomics: decoding runs in Zenoh's callback threads); the report is
//! the mean per occurrence, in µs.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// A timed stage of the lockstep.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The plant: State k built from the plant and encoded.
    EncodeState,
    /// The plant: `put` of State k (with the local subscribers' callbacks it runs: the
    /// recorder tap).
    PublishState,
    /// The plant: the previous step's by-products (plant events, ground truth, the recording
    /// hook: trajectory rows and expectations).
    ByProducts,
    /// The plant: after the by-products, until Command k is dequeued (the wire, the
    /// controller's work, the hand-offs).
    AwaitCommand,
    /// The plant: the control period integrated.
    PlantStep,
    /// Either side: a message's bytes copied out of Zenoh and decoded (in Zenoh's callback).
    Decode,
    /// Either side: from the callback's push to the loop's dequeue (a thread hand-off).
    InboxHandoff,
    /// The controller: the law's answer.
    Law,
    /// The controller: Command k encoded and `put`.
    SendCommand,
}

impl Stage {
    const ALL: [Stage; 9] = [
        Stage::EncodeState,
        Stage::PublishState,
        Stage::ByProducts,
        Stage::AwaitCommand,
        Stage::PlantStep,
        Stage::Decode,
        Stage::InboxHandoff,
        Stage::Law,
        Stage::SendCommand,
    ];

    /// The key of the stage in a report.
    pub fn name(self) -> &'static str {
        match self {
            Stage::EncodeState => "encode_state",
            Stage::PublishState => "publish_state",
            Stage::ByProducts => "by_products",
            Stage::AwaitCommand => "await_command",
            Stage::PlantStep => "plant_step",
            Stage::Decode => "decode",
            Stage::InboxHandoff => "inbox_handoff",
            Stage::Law => "law",
            Stage::SendCommand => "send_command",
        }
    }
}

/// Sums of wall time per [`Stage`], shared by a loop and its callbacks.
#[derive(Debug, Default)]
pub struct Breakdown {
    enabled: bool,
    sums_ns: [AtomicU64; Stage::ALL.len()],
    counts: [AtomicU64; Stage::ALL.len()],
}

impl Breakdown {
    pub fn new(enabled: bool) -> Self {
        Self {
            enabled,
            ..Self::default()
        }
    }

    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// The clock, if timing is on.
    pub fn now(&self) -> Option<Instant> {
        self.enabled.then(Instant::now)
    }

    /// Adds the time since `since` (from [`Self::now`]) to `stage` ⇒ now, the next stage's
    /// start (`None` when timing is off).
    pub fn lap(&self, stage: Stage, since: Option<Instant>) -> Option<Instant> {
        let since = since?;
        let now = Instant::now();
        self.add(stage, now - since);
        Some(now)
    }

    /// Adds `elapsed` to `stage`.
    pub fn add(&self, stage: Stage, elapsed: std::time::Duration) {
        let i = stage as usize;
        self.sums_ns[i].fetch_add(elapsed.as_nanos() as u64, Ordering::Relaxed);
        self.counts[i].fetch_add(1, Ordering::Relaxed);
    }

    /// The mean time per occurrence of each stage that occurred, in µs, by [`Stage::name`]
    /// (empty when timing is off).
    pub fn means_us(&self) -> BTreeMap<String, f64> {
        Stage::ALL
            .iter()
            .filter_map(|&stage| {
                let count = self.counts[stage as usize].load(Ordering::Relaxed);
                let sum = self.sums_ns[stage as usize].load(Ordering::Relaxed);
                (count > 0).then(|| (stage.name().to_string(), sum as f64 / count as f64 / 1e3))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn off_reads_no_clock_and_reports_nothing() {
        let b = Breakdown::new(false);
        assert_eq!(b.now(), None);
        assert_eq!(b.lap(Stage::Law, b.now()), None);
        assert!(b.means_us().is_empty());
    }

    #[test]
    fn on_reports_the_mean_of_each_stage_that_occurred() {
        let b = Breakdown::new(true);
        b.add(Stage::Law, Duration::from_micros(10));
        b.add(Stage::Law, Duration::from_micros(30));
        b.add(Stage::Decode, Duration::from_nanos(500));
        let start = b.now();
        std::thread::sleep(Duration::from_millis(2));
        assert!(b.lap(Stage::PlantStep, start).is_some());
        let means = b.means_us();
        assert_eq!(means.len(), 3, "{means:?}");
        assert_eq!(means["law"], 20.0);
        assert_eq!(means["decode"], 0.5);
        assert!(means["plant_step"] >= 2000.0, "{means:?}");
    }
}
