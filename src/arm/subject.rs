//! The subject model: what the session knows about this person's arms, learned as it goes.
//!
//! Segment lengths are learned only from frames where a segment is seen roughly side-on (its
//! depth change at most half its in-image extent): there an occluding hand or the depth noise
//! cannot bias the measured |E − S| and |W − E|. Until five such frames were seen, typical
//! adult lengths stand in ([`DEFAULT_UPPER_ARM`], [`DEFAULT_FOREARM`]), held loosely by the
//! estimators.

use nalgebra::Vector3;

/// Anthropometric bounds (m) for accepting a measured upper-arm length into the session median.
pub const UPPER_ARM_RANGE: (f64, f64) = (0.18, 0.45);
/// Likewise for the forearm.
pub const FOREARM_RANGE: (f64, f64) = (0.15, 0.40);
/// Default upper-arm length (m) until the session has calibrated its own.
pub const DEFAULT_UPPER_ARM: f64 = 0.30;
/// Default forearm length (m), likewise.
pub const DEFAULT_FOREARM: f64 = 0.26;
/// Side-on views needed before a learned length replaces the default.
pub const MIN_CALIBRATION_SAMPLES: usize = 5;

/// What the session knows of one arm of the subject.
#[derive(Debug, Clone, Default)]
pub struct ArmSubject {
    upper: SegmentLength,
    fore: SegmentLength,
}

/// A segment length and whether the session has calibrated it (else it is the default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Length {
    /// Metres.
    pub m: f64,
    /// Learned from at least [`MIN_CALIBRATION_SAMPLES`] side-on views.
    pub calibrated: bool,
}

impl ArmSubject {
    /// Learns from this frame's measured shoulder, elbow and wrist (camera frame): each segment
    /// seen side-on adds its length.
    pub fn observe(&mut self, shoulder: &Vector3<f64>, elbow: &Vector3<f64>, wrist: &Vector3<f64>) {
        let side_on = |a: &Vector3<f64>, b: &Vector3<f64>| {
            let d = b - a;
            d.z.abs() <= 0.5 * d.x.hypot(d.y)
        };
        if side_on(shoulder, elbow) {
            self.upper.add(
                (elbow - shoulder).norm(),
                UPPER_ARM_RANGE.0,
                UPPER_ARM_RANGE.1,
            );
        }
        if side_on(elbow, wrist) {
            self.fore
                .add((wrist - elbow).norm(), FOREARM_RANGE.0, FOREARM_RANGE.1);
        }
    }

    /// The upper-arm length to use now.
    pub fn upper_arm(&self) -> Length {
        Self::length(&self.upper, DEFAULT_UPPER_ARM)
    }

    /// The forearm length to use now.
    pub fn forearm(&self) -> Length {
        Self::length(&self.fore, DEFAULT_FOREARM)
    }

    fn length(seg: &SegmentLength, default: f64) -> Length {
        match seg.median(MIN_CALIBRATION_SAMPLES) {
            Some(m) => Length {
                m,
                calibrated: true,
            },
            None => Length {
                m: default,
                calibrated: false,
            },
        }
    }

    /// The session medians of the upper arm and forearm, from every side-on view (the
    /// summary's values; `None` when never seen side-on).
    pub fn session_lengths(&self) -> (Option<f64>, Option<f64>) {
        (self.upper.median(1), self.fore.median(1))
    }
}

/// Running per-session estimate of one segment length (median of accepted samples).
///
/// Asked every frame, so it keeps the samples in two heaps (the lower half and the upper
/// half) instead of sorting them all each time: O(log n) per sample, O(1) per query, which
/// keeps hour-long sessions as fast at the end as at the start. Samples are positive finite
/// lengths, whose IEEE-754 bit patterns order like the values, so the heaps hold `u64` bits.
#[derive(Debug, Clone, Default)]
pub struct SegmentLength {
    /// Largest of the lower half on top.
    lower: std::collections::BinaryHeap<u64>,
    /// Smallest of the upper half on top; holds `n - n/2` of the `n` samples.
    upper: std::collections::BinaryHeap<std::cmp::Reverse<u64>>,
}

impl SegmentLength {
    /// Most samples kept: a bound on memory (at 30 fps, 55 minutes of side-on views).
    const MAX_SAMPLES: usize = 100_000;

    /// Adds a measured length if it is anthropometrically plausible (`[lo, hi]` m, `lo > 0`).
    pub fn add(&mut self, length: f64, lo: f64, hi: f64) {
        if !(length.is_finite() && length > 0.0 && (lo..=hi).contains(&length))
            || self.count() >= Self::MAX_SAMPLES
        {
            return;
        }
        let bits = length.to_bits();
        match self.upper.peek() {
            Some(&std::cmp::Reverse(min_upper)) if bits < min_upper => self.lower.push(bits),
            _ => self.upper.push(std::cmp::Reverse(bits)),
        }
        // Rebalance so that the upper half holds `n - n/2` samples.
        let n = self.count();
        while self.upper.len() > n - n / 2 {
            let std::cmp::Reverse(b) = self.upper.pop().expect("non-empty");
            self.lower.push(b);
        }
        while self.upper.len() < n - n / 2 {
            let b = self.lower.pop().expect("non-empty");
            self.upper.push(std::cmp::Reverse(b));
        }
    }

    /// The median so far (the upper one, `sorted[n / 2]`, for an even count), if at least
    /// `min_samples` were accepted.
    pub fn median(&self, min_samples: usize) -> Option<f64> {
        if self.count() < min_samples.max(1) {
            return None;
        }
        self.upper.peek().map(|r| f64::from_bits(r.0))
    }

    /// Number of accepted samples.
    pub fn count(&self) -> usize {
        self.lower.len() + self.upper.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Lengths are learned only side-on, and replace the defaults after five such views.
    #[test]
    fn the_subject_calibrates_from_side_on_views_only() {
        let mut arm = ArmSubject::default();
        let s = Vector3::new(0.0, 0.0, 2.0);
        // Upper arm 0.32 m straight down (side-on); forearm 0.25 m towards the camera.
        let e = s + Vector3::new(0.0, 0.32, 0.0);
        let w = e + Vector3::new(0.0, 0.05, -0.245);
        for n in 1..=MIN_CALIBRATION_SAMPLES {
            arm.observe(&s, &e, &w);
            let upper = arm.upper_arm();
            assert_eq!(upper.calibrated, n == MIN_CALIBRATION_SAMPLES, "after {n}");
            let want = if upper.calibrated {
                0.32
            } else {
                DEFAULT_UPPER_ARM
            };
            assert!((upper.m - want).abs() < 1e-12, "{upper:?}");
        }
        // The foreshortened forearm taught nothing.
        assert_eq!(
            arm.forearm(),
            Length {
                m: DEFAULT_FOREARM,
                calibrated: false
            }
        );
        let (u, f) = arm.session_lengths();
        assert!((u.unwrap() - 0.32).abs() < 1e-12);
        assert_eq!(f, None);
        // An implausible length (a mislabelled keypoint) is not learned.
        let mut other = ArmSubject::default();
        other.observe(&s, &(s + Vector3::new(0.0, 0.6, 0.0)), &w);
        assert_eq!(other.session_lengths().0, None);
    }

    /// The running median equals `sorted[n / 2]` of the accepted samples after every sample,
    /// with repeats and rejected values mixed in.
    #[test]
    fn running_median_equals_the_sorted_middle() {
        let mut seg = SegmentLength::default();
        let mut accepted: Vec<f64> = Vec::new();
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        for i in 0..2000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            // 0.10 … 0.50 m in 1 mm steps: repeats, and values outside [0.18, 0.45].
            let v = 0.10 + (x % 401) as f64 * 1e-3;
            let v = if i % 97 == 0 { f64::NAN } else { v };
            seg.add(v, 0.18, 0.45);
            if v.is_finite() && (0.18..=0.45).contains(&v) {
                accepted.push(v);
            }
            assert_eq!(seg.count(), accepted.len());
            let mut sorted = accepted.clone();
            sorted.sort_by(f64::total_cmp);
            assert_eq!(
                seg.median(1),
                sorted.get(sorted.len() / 2).copied(),
                "after {i}"
            );
        }
        assert!(accepted.len() > 1000);
        assert_eq!(seg.median(accepted.len() + 1), None);
    }
}
