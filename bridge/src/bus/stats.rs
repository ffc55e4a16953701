//! Latency figures (nearest-rank percentiles).

use serde::Serialize;

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Percentiles {
    pub count: usize,
    pub mean_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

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

#[cfg(test)]
mod tests {
    #[test]
    fn nearest_rank() {
        let p = super::percentiles(&(1..=100).map(|x| x * 1000).collect::<Vec<_>>());
        assert_eq!(
            (p.p50_us, p.p90_us, p.p99_us, p.max_us, p.mean_us),
            (50.0, 90.0, 99.0, 100.0, 50.5)
        );
    }
}
