//! The bridge loop's timing figures in fixed memory: latency (a joint state published to
//! both commands in) and the period between steps, as histograms of 10 µs bins up to 100 ms,
//! so that a run of any length allocates nothing after start-up.

/// A histogram of durations [µs].
#[derive(Debug, Clone)]
pub struct Histogram {
    bins: Vec<u32>,
    bin_us: f64,
    overflow: u64,
    count: u64,
    sum: f64,
    sum_sq: f64,
    max: f64,
}

impl Histogram {
    /// `range_us` in bins of `bin_us`.
    pub fn new(range_us: f64, bin_us: f64) -> Self {
        Self {
            bins: vec![0; (range_us / bin_us).ceil() as usize],
            bin_us,
            overflow: 0,
            count: 0,
            sum: 0.0,
            sum_sq: 0.0,
            max: f64::NAN,
        }
    }

    pub fn record(&mut self, us: f64) {
        if !us.is_finite() {
            return;
        }
        let i = (us.max(0.0) / self.bin_us) as usize;
        match self.bins.get_mut(i) {
            Some(b) => *b = b.saturating_add(1),
            None => self.overflow += 1,
        }
        self.count += 1;
        self.sum += us;
        self.sum_sq += us * us;
        self.max = if self.max.is_nan() {
            us
        } else {
            self.max.max(us)
        };
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn mean(&self) -> f64 {
        self.sum / self.count as f64
    }

    pub fn std(&self) -> f64 {
        let m = self.mean();
        (self.sum_sq / self.count as f64 - m * m).max(0.0).sqrt()
    }

    pub fn max(&self) -> f64 {
        self.max
    }

    /// The `q` quantile, to the bin's upper edge (NaN when empty; the maximum past the
    /// range).
    pub fn percentile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let target = (q * self.count as f64).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += u64::from(n);
            if seen >= target {
                return (i + 1) as f64 * self.bin_us;
            }
        }
        self.max
    }
}

/// The loop's figures.
#[derive(Debug, Clone)]
pub struct LoopTiming {
    pub latency: Histogram,
    pub period: Histogram,
    pub jitter: Histogram,
    /// Periods over twice the nominal one: how many, and the latest [`SLOW_KEPT`] of them as
    /// (UNIX time at the step's start, period in µs), so a test can tell when they happened.
    pub slow_count: u64,
    slow: std::collections::VecDeque<(f64, f64)>,
    nominal_us: f64,
    last_start: Option<std::time::Instant>,
}

/// How many slow periods [`LoopTiming`] keeps, whatever the run's length.
pub const SLOW_KEPT: usize = 4096;

impl LoopTiming {
    pub fn new(dt: f64) -> Self {
        Self {
            latency: Histogram::new(100_000.0, 10.0),
            period: Histogram::new(100_000.0, 10.0),
            jitter: Histogram::new(100_000.0, 10.0),
            slow_count: 0,
            slow: std::collections::VecDeque::with_capacity(SLOW_KEPT),
            nominal_us: dt * 1e6,
            last_start: None,
        }
    }

    /// A step starts now.
    pub fn step_started(&mut self, now: std::time::Instant) {
        if let Some(prev) = self.last_start {
            let us = (now - prev).as_secs_f64() * 1e6;
            self.period.record(us);
            self.jitter.record((us - self.nominal_us).abs());
            if us > 2.0 * self.nominal_us {
                self.slow_count += 1;
                if self.slow.len() == SLOW_KEPT {
                    self.slow.pop_front();
                }
                let unix = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0.0, |d| d.as_secs_f64());
                self.slow.push_back((unix, us));
            }
        }
        self.last_start = Some(now);
    }

    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "steps_answered": self.latency.count(),
            "latency_us_p50": self.latency.percentile(0.5),
            "latency_us_p99": self.latency.percentile(0.99),
            "latency_us_max": self.latency.max(),
            "period_us_nominal": self.nominal_us,
            "period_us_mean": self.period.mean(),
            "period_us_std": self.period.std(),
            "period_us_max": self.period.max(),
            "period_jitter_us_p99": self.jitter.percentile(0.99),
            "period_jitter_us_max": self.jitter.max(),
            "periods_over_twice_nominal": self.slow_count,
            "slow_periods_unix_us": self.slow.iter().map(|&(t, us)| [t, us]).collect::<Vec<_>>(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_to_the_bin_and_overflow_keeps_the_max() {
        let mut h = Histogram::new(1000.0, 10.0);
        for us in 1..=100 {
            h.record(us as f64 * 5.0); // 5 .. 500 µs
        }
        // The 50th of 100 values is 250 µs, in the bin [250, 260): its upper edge.
        assert_eq!(h.percentile(0.5), 260.0);
        assert_eq!(h.percentile(0.99), 500.0);
        h.record(5000.0);
        assert_eq!(h.percentile(1.0), 5000.0);
        assert_eq!(h.count(), 101);
        assert!(Histogram::new(10.0, 1.0).percentile(0.5).is_nan());
    }

    #[test]
    fn slow_periods_are_counted_and_the_record_stays_bounded() {
        let mut t = LoopTiming::new(0.004);
        let t0 = std::time::Instant::now();
        let ms = |n: u64| t0 + std::time::Duration::from_millis(n);
        // 4 ms steps, then one of 9 ms (over twice nominal), then SLOW_KEPT + 10 of 10 ms.
        let mut at = 0;
        for _ in 0..10 {
            t.step_started(ms(at));
            at += 4;
        }
        at += 5;
        t.step_started(ms(at));
        assert_eq!(t.slow_count, 1);
        for _ in 0..SLOW_KEPT + 10 {
            at += 10;
            t.step_started(ms(at));
        }
        assert_eq!(t.slow_count, SLOW_KEPT as u64 + 11);
        let j = t.to_json();
        assert_eq!(
            j["slow_periods_unix_us"].as_array().unwrap().len(),
            SLOW_KEPT
        );
        assert_eq!(j["periods_over_twice_nominal"], SLOW_KEPT as u64 + 11);
        assert_eq!(j["slow_periods_unix_us"][SLOW_KEPT - 1][1], 10_000.0);
    }
}
