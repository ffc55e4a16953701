//! Latency figures (nearest-rank percentiles).

pub use handsim_run::output::Percentiles;

/// Nearest-rank percentiles (NaN when there are no samples; serialised as `null`) of nanosecond samples, in µs.
pub fn percentiles(samples_ns: &[u64]) -> Percentiles {
    let mut s = samples_ns.to_vec();
    s.sort_unstable();
    let at = |p: f64| {
        if s.is_empty() {
            return f64::NAN;
        }
        let rank = ((p / 100.0) * s.len() as f64).ceil() as usize;
        s[rank.clamp(1, s.len()) - 1] as f64 / 1e3
    };
    Percentiles {
        count: s.len(),
        mean_us: if s.is_empty() {
            f64::NAN
        } else {
            s.iter().map(|&x| x as f64).sum::<f64>() / s.len() as f64 / 1e3
        },
        p50_us: at(50.0),
        p90_us: at(90.0),
        p99_us: at(99.0),
        max_us: s.last().map_or(f64::NAN, |&x| x as f64 / 1e3),
    }
}

/// Latencies recorded in constant memory however long the run (an HDR histogram: values to
/// 3 significant digits, i.e. percentiles within 0.1 %).
#[derive(Debug, Clone)]
pub struct LatencyRecord {
    histogram: hdrhistogram::Histogram<u64>,
}

impl Default for LatencyRecord {
    fn default() -> Self {
        Self {
            histogram: hdrhistogram::Histogram::new(3).expect("3 significant digits are supported"),
        }
    }
}

impl LatencyRecord {
    pub fn record(&mut self, ns: u64) {
        // `record` grows the (auto-resizing) histogram; `saturating_record` would clamp to its
        // current range instead. It fails only beyond the largest trackable value.
        if self.histogram.record(ns).is_err() {
            self.histogram.saturating_record(ns);
        }
    }

    pub fn len(&self) -> u64 {
        self.histogram.len()
    }

    pub fn is_empty(&self) -> bool {
        self.histogram.is_empty()
    }

    /// The same figures as [`percentiles`] (NaN when empty).
    pub fn percentiles(&self) -> Percentiles {
        let h = &self.histogram;
        let us = |ns: u64| if h.is_empty() { f64::NAN } else { ns as f64 / 1e3 };
        Percentiles {
            count: h.len() as usize,
            mean_us: if h.is_empty() { f64::NAN } else { h.mean() / 1e3 },
            p50_us: us(h.value_at_quantile(0.5)),
            p90_us: us(h.value_at_quantile(0.9)),
            p99_us: us(h.value_at_quantile(0.99)),
            max_us: us(h.max()),
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_latency_record_agrees_with_nearest_rank_to_its_resolution() {
        let samples: Vec<u64> = (1..=10_000u64).map(|x| x * 1_337 % 1_000_003 + 20_000).collect();
        let exact = super::percentiles(&samples);
        let mut record = super::LatencyRecord::default();
        samples.iter().for_each(|&s| record.record(s));
        let approx = record.percentiles();
        assert_eq!(approx.count, exact.count);
        for (a, e) in [
            (approx.p50_us, exact.p50_us),
            (approx.p90_us, exact.p90_us),
            (approx.p99_us, exact.p99_us),
            (approx.max_us, exact.max_us),
            (approx.mean_us, exact.mean_us),
        ] {
            assert!((a - e).abs() <= 1e-3 * e, "{a} vs {e}");
        }
        assert!(super::LatencyRecord::default().percentiles().p50_us.is_nan());
    }

    #[test]
    fn nearest_rank() {
        let p = super::percentiles(&(1..=100).map(|x| x * 1000).collect::<Vec<_>>());
        assert_eq!(
            (p.p50_us, p.p90_us, p.p99_us, p.max_us, p.mean_us),
            (50.0, 90.0, 99.0, 100.0, 50.5)
        );
    }
}
