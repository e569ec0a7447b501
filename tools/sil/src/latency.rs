//! Latency statistics: the median, 99th percentile and largest of a set of wall-clock samples,
//! as the plant reports its round trips and the host its step times.

/// Median, 99th percentile and largest of `v` (sorted in place) \[µs, from ns\].
pub fn percentiles_us(v: &mut [u64]) -> Latency {
    if v.is_empty() {
        return Latency { samples: 0, median_us: f64::NAN, p99_us: f64::NAN, max_us: f64::NAN };
    }
    v.sort_unstable();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 * 1e-3;
    Latency { samples: v.len() as u64, median_us: at(0.5), p99_us: at(0.99), max_us: at(1.0) }
}

/// A latency distribution.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Latency {
    /// Samples.
    pub samples: u64,
    /// Median \[µs\].
    pub median_us: f64,
    /// 99th percentile \[µs\].
    pub p99_us: f64,
    /// Largest \[µs\].
    pub max_us: f64,
}
