//! Bounded-memory statistics of a whole session, for the run's summary table.
//!
//! A session's summary gives, per arm and direction, the median of r, l, δr and δl over every
//! assessed frame. Keeping every value would grow the process by ~450 bytes per frame with both
//! arms assessed (≈ 0.4 GB after five hours at 30 fps), against the promise of a bounded peak
//! memory for any capture length. [`SessionMedian`] instead counts the values in logarithmic
//! bins: its memory is bounded by the *range* of the values (≈ 23 000 bins per decade at most),
//! not by their number, and its median is within [`SessionMedian::RELATIVE_ERROR`] of the
//! exact one.

use std::collections::BTreeMap;

/// The median of a stream of non-negative values, to a fixed relative precision.
///
/// The median is the report's convention ([`crate::report::stats::quantile_sorted`] at 0.5):
/// for an even count, the mean of the two middle values.
#[derive(Debug, Clone, Default)]
pub struct SessionMedian {
    /// Count per logarithmic bin `b`, which holds values in `[γ^b, γ^(b+1))`, γ = 1 + 2ε.
    bins: BTreeMap<i32, u64>,
    /// Exact zeros (below every bin).
    zeros: u64,
    /// Values counted.
    n: u64,
}

impl SessionMedian {
    /// Largest relative error of [`SessionMedian::median`] against the exact median.
    pub const RELATIVE_ERROR: f64 = 5e-5;

    /// ln γ, the width of one bin in log space.
    fn log_gamma() -> f64 {
        (2.0 * Self::RELATIVE_ERROR).ln_1p()
    }

    /// Counts `v`. Negative and non-finite values are not counted (the summary's quantities
    /// are non-negative by construction; δr of a zero radius is counted apart by the caller).
    pub fn add(&mut self, v: f64) {
        if !(v.is_finite() && v >= 0.0) {
            return;
        }
        self.n += 1;
        if v == 0.0 {
            self.zeros += 1;
            return;
        }
        // ln of a positive finite f64 lies in [-745, 710]: the bin fits an i32 comfortably.
        let b = (v.ln() / Self::log_gamma()).floor() as i32;
        *self.bins.entry(b).or_insert(0) += 1;
    }

    /// Values counted.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// Occupied bins: the memory in use, in entries.
    pub fn bins(&self) -> usize {
        self.bins.len()
    }

    /// The median, `None` before the first value.
    pub fn median(&self) -> Option<f64> {
        if self.n == 0 {
            return None;
        }
        let lo = (self.n - 1) / 2;
        let hi = self.n / 2;
        Some(0.5 * (self.order_statistic(lo) + self.order_statistic(hi)))
    }

    /// The `k`-th smallest value (0-based, `k < n`), as its bin's geometric centre: within
    /// ε relative of the value itself.
    fn order_statistic(&self, k: u64) -> f64 {
        if k < self.zeros {
            return 0.0;
        }
        let mut seen = self.zeros;
        for (&b, &count) in &self.bins {
            seen += count;
            if k < seen {
                return ((b as f64 + 0.5) * Self::log_gamma()).exp();
            }
        }
        unreachable!("k < n by construction")
    }
}

#[cfg(test)]
mod tests {
    use super::SessionMedian;
    use crate::report::stats::quantile_sorted;

    /// A small deterministic generator (xorshift64*), so the test needs no RNG crate.
    fn uniform(state: &mut u64) -> f64 {
        *state ^= *state >> 12;
        *state ^= *state << 25;
        *state ^= *state >> 27;
        (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Against the exact type-7 median of the same values, after every value, for odd and
    /// even counts, with zeros and values the median must ignore mixed in.
    #[test]
    fn median_is_within_the_stated_precision_of_the_exact_one() {
        let mut state = 0x9E37_79B9_7F4A_7C15;
        let mut m = SessionMedian::default();
        let mut kept = Vec::new();
        assert_eq!(m.median(), None);
        for i in 0..3000 {
            let v = match i % 97 {
                0 => 0.0,
                1 => f64::NAN,
                2 => -0.3,
                3 => f64::INFINITY,
                // r and l in metres span about a decade: 0.03 to 0.6.
                _ => 0.03 * 20f64.powf(uniform(&mut state)),
            };
            m.add(v);
            if v.is_finite() && v >= 0.0 {
                kept.push(v);
            }
            let mut sorted = kept.clone();
            sorted.sort_by(f64::total_cmp);
            let exact = quantile_sorted(&sorted, 0.5).unwrap();
            let got = m.median().unwrap();
            assert_eq!(m.count(), kept.len() as u64);
            assert!(
                (got - exact).abs() <= SessionMedian::RELATIVE_ERROR * exact,
                "after {} values: {got} vs exact {exact}",
                kept.len()
            );
        }
    }

    #[test]
    fn small_counts_and_zeros_are_exact() {
        let mut m = SessionMedian::default();
        m.add(0.0);
        assert_eq!(m.median(), Some(0.0));
        m.add(0.0);
        m.add(2.0);
        // [0, 0, 2]: the middle value, 0.
        assert_eq!(m.median(), Some(0.0));
        m.add(4.0);
        // [0, 0, 2, 4]: the mean of 0 and 2, to the stated precision.
        let got = m.median().unwrap();
        assert!((got - 1.0).abs() <= SessionMedian::RELATIVE_ERROR);
    }

    /// Memory follows the values' range, not their count: a million values over a decade
    /// occupy at most ln(10)/ln(1 + 2ε) ≈ 23 000 bins.
    #[test]
    fn memory_is_bounded_by_the_range_not_the_count() {
        let mut state = 7;
        let mut m = SessionMedian::default();
        for _ in 0..1_000_000 {
            m.add(0.05 * 10f64.powf(uniform(&mut state)));
        }
        let bound = (10f64.ln() / (2.0 * SessionMedian::RELATIVE_ERROR).ln_1p()).ceil() as usize;
        assert_eq!(m.count(), 1_000_000);
        assert!(m.bins() <= bound + 1, "{} bins > {bound}", m.bins());
        // Most of the decade is occupied: the bound is the real size, not a loose one.
        assert!(m.bins() > bound * 9 / 10, "{} bins", m.bins());
    }
}
