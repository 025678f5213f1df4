//! Session statistics: per-direction quantiles, frame-to-frame stability, data quality.
//!
//! Quantiles are linearly interpolated between order statistics (numpy's default, "type 7"):
//! the median of an even count is the mean of the two middle values.

use crate::record::{field, Status, ARM_JOINTS};
use std::collections::{BTreeMap, HashMap};

use serde::Serialize;

use super::read::{ArmLog, Scalar, Session};

/// The `p`-quantile (0 ≤ p ≤ 1) of sorted finite values.
pub fn quantile_sorted(sorted: &[f64], p: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let h = (sorted.len() - 1) as f64 * p.clamp(0.0, 1.0);
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

/// Median, quartiles and range of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Number of values.
    pub n: usize,
    /// Median.
    pub median: f64,
    /// First quartile.
    pub q1: f64,
    /// Third quartile.
    pub q3: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// 95th percentile.
    pub p95: f64,
}

impl Spread {
    /// Of the finite values in `v` (None when there are none).
    pub fn of(v: &[f64]) -> Option<Spread> {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        s.sort_by(f64::total_cmp);
        Some(Spread {
            n: s.len(),
            median: quantile_sorted(&s, 0.5)?,
            q1: quantile_sorted(&s, 0.25)?,
            q3: quantile_sorted(&s, 0.75)?,
            min: s[0],
            max: s[s.len() - 1],
            p95: quantile_sorted(&s, 0.95)?,
        })
    }

    /// Interquartile range.
    pub fn iqr(&self) -> f64 {
        self.q3 - self.q1
    }
}

/// Statistics of one direction of one arm over the assessed frames.
#[derive(Debug, Clone, Serialize)]
pub struct DirectionStats {
    /// Direction label.
    pub label: String,
    /// Clock hour, for clock directions.
    pub hour: Option<f64>,
    /// Ellipsoid radius r (m/rad).
    pub r: Option<Spread>,
    /// Pseudo-ellipsoid radius l (m/rad).
    pub l: Option<Spread>,
    /// δr (deg) over the frames where it is finite.
    pub delta_r_deg: Option<Spread>,
    /// δl (deg).
    pub delta_l_deg: Option<Spread>,
    /// Frames where δr is infinite (r = 0).
    pub delta_r_infinite: usize,
    /// |r − r_prev| between consecutive assessed frames (m/rad).
    pub r_change: Option<Spread>,
    /// |l − l_prev| between consecutive assessed frames (m/rad).
    pub l_change: Option<Spread>,
    /// Median of δr − δl over frames where both are finite (deg): the disagreement of the
    /// classical and the robust estimate.
    pub delta_difference_median_deg: Option<f64>,
}

/// Per-arm time series and statistics.
#[derive(Debug, Clone, Serialize)]
pub struct ArmStats {
    /// `right` / `left`.
    pub side: String,
    /// Arm records in the log.
    pub records: usize,
    /// Records with status `assessed`.
    pub assessed: usize,
    /// Arm status → count.
    pub status_counts: BTreeMap<String, u64>,
    /// "status: reason" → count, for the records that were not assessed.
    pub reasons: BTreeMap<String, u64>,
    /// Keypoint (shoulder/elbow/wrist) → depth source (measured/constrained/…) → count, over
    /// assessed records.
    pub depth_sources: BTreeMap<String, BTreeMap<String, u64>>,
    /// Per direction.
    pub directions: Vec<DirectionStats>,
    /// Joint angles q1…q4 (deg).
    pub angles_deg: BTreeMap<String, Spread>,
}

/// Frame-level data quality.
#[derive(Debug, Clone, Serialize)]
pub struct Quality {
    /// `/frame/status` messages read.
    pub frames_read: usize,
    /// Frames the session says it processed (end record), if known.
    pub frames_in: Option<u64>,
    /// Frame status → count.
    pub status_counts: BTreeMap<String, u64>,
    /// Frames assessed for every arm or some arm (`assessed` + `partial`).
    pub assessed_any: u64,
    /// "status: reason" → count of frames.
    pub reasons: BTreeMap<String, u64>,
    /// Session duration from the first to the last frame (s).
    pub duration_s: f64,
}

/// A numeric time series: (seconds since the first frame, frame index, value).
pub type Series = Vec<(f64, u64, f64)>;

/// One arm's series of a field over its assessed records.
pub fn series(s: &Session, arm: &ArmLog, field: &str) -> Series {
    let t0 = s.t0_ns();
    let col = arm.column_index(field);
    arm.records
        .iter()
        .filter(|r| r.assessed())
        .filter_map(|r| {
            ArmLog::num(r, col).map(|v| ((r.time_ns.saturating_sub(t0)) as f64 * 1e-9, r.frame, v))
        })
        .collect()
}

/// The series of every field the report plots (q1…q4 in degrees; r, l, δr, δl per direction)
/// of one arm, gathered in one pass over the records (one pass per field would walk the
/// scattered records dozens of times).
#[derive(Debug, Clone, Default)]
pub struct ArmSeries(HashMap<String, Series>);

impl ArmSeries {
    /// Gathers the series of `arm`.
    pub fn gather(s: &Session, arm: &ArmLog) -> ArmSeries {
        let mut fields: Vec<String> = (1..=4).map(field::q_deg).collect();
        for d in &s.directions {
            let l = &d.label;
            fields.extend([
                field::r(l),
                field::l(l),
                field::delta_r_deg(l),
                field::delta_l_deg(l),
                field::sigma_r(l),
                field::sigma_l(l),
            ]);
        }
        let cols: Vec<Option<u32>> = fields.iter().map(|f| arm.column_index(f)).collect();
        let mut out: Vec<Series> = vec![Vec::new(); fields.len()];
        let t0 = s.t0_ns();
        for r in arm.records.iter().filter(|r| r.assessed()) {
            let t = r.time_ns.saturating_sub(t0) as f64 * 1e-9;
            for (c, o) in cols.iter().zip(out.iter_mut()) {
                if let Some(v) = ArmLog::num(r, *c) {
                    o.push((t, r.frame, v));
                }
            }
        }
        ArmSeries(fields.into_iter().zip(out).collect())
    }

    /// The series of `field` (empty when the arm has none).
    pub fn get(&self, field: &str) -> &Series {
        static EMPTY: Series = Vec::new();
        self.0.get(field).unwrap_or(&EMPTY)
    }
}

/// |v(k) − v(k−1)| for consecutive frames (frame index k − 1 also assessed).
pub fn changes(series: &Series) -> Series {
    series
        .windows(2)
        .filter(|w| w[1].1 == w[0].1 + 1)
        .map(|w| (w[1].0, w[1].1, (w[1].2 - w[0].2).abs()))
        .collect()
}

fn values(s: &Series) -> Vec<f64> {
    s.iter().map(|x| x.2).collect()
}

fn bump(m: &mut BTreeMap<String, u64>, k: String) {
    *m.entry(k).or_default() += 1;
}

/// Statistics of one arm.
pub fn arm_stats(s: &Session, arm: &ArmLog) -> ArmStats {
    let mut status_counts = BTreeMap::new();
    let mut reasons = BTreeMap::new();
    let mut depth_sources: BTreeMap<String, BTreeMap<String, u64>> = BTreeMap::new();
    let depth_cols: Vec<(&str, Option<u32>)> = ARM_JOINTS
        .iter()
        .map(|k| (*k, arm.column_index(&field::joint_depth(k))))
        .collect();
    for r in &arm.records {
        bump(&mut status_counts, r.status.clone());
        if !r.assessed() {
            bump(&mut reasons, format!("{}: {}", r.status, r.reason));
            continue;
        }
        for (k, c) in &depth_cols {
            if let Some(Scalar::Str(src)) = ArmLog::get(r, *c) {
                bump(depth_sources.entry(k.to_string()).or_default(), src.clone());
            }
        }
    }
    let all = ArmSeries::gather(s, arm);
    let directions = s
        .directions
        .iter()
        .map(|d| {
            let l = &d.label;
            let r = all.get(&field::r(l));
            let lv = all.get(&field::l(l));
            let dr = all.get(&field::delta_r_deg(l));
            let dl = all.get(&field::delta_l_deg(l));
            let inf_col = arm.column_index(&field::delta_r_infinite(l));
            let delta_r_infinite = arm
                .records
                .iter()
                .filter(|x| x.assessed())
                .filter(|x| ArmLog::get(x, inf_col) == Some(&Scalar::Bool(true)))
                .count();
            let dl_by_frame: BTreeMap<u64, f64> = dl.iter().map(|x| (x.1, x.2)).collect();
            let diff: Vec<f64> = dr
                .iter()
                .filter_map(|x| dl_by_frame.get(&x.1).map(|v| x.2 - v))
                .collect();
            DirectionStats {
                label: l.clone(),
                hour: d.hour,
                r: Spread::of(&values(r)),
                l: Spread::of(&values(lv)),
                delta_r_deg: Spread::of(&values(dr)),
                delta_l_deg: Spread::of(&values(dl)),
                delta_r_infinite,
                r_change: Spread::of(&values(&changes(r))),
                l_change: Spread::of(&values(&changes(lv))),
                delta_difference_median_deg: Spread::of(&diff).map(|x| x.median),
            }
        })
        .collect();
    let angles_deg = (1..=4)
        .filter_map(|i| {
            let name = field::q_deg(i);
            Spread::of(&values(all.get(&name))).map(|sp| (name, sp))
        })
        .collect();
    ArmStats {
        side: arm.side.clone(),
        records: arm.records.len(),
        assessed: arm.records.iter().filter(|r| r.assessed()).count(),
        status_counts,
        reasons,
        depth_sources,
        directions,
        angles_deg,
    }
}

/// Frame-level quality of a session.
pub fn quality(s: &Session) -> Quality {
    let mut status_counts = BTreeMap::new();
    let mut reasons = BTreeMap::new();
    for f in &s.frames {
        bump(&mut status_counts, f.status.clone());
        if f.status != Status::Assessed.name() {
            bump(&mut reasons, format!("{}: {}", f.status, f.reason));
        }
    }
    let assessed_any = status_counts
        .get(Status::Assessed.name())
        .copied()
        .unwrap_or(0)
        + status_counts
            .get(Status::Partial.name())
            .copied()
            .unwrap_or(0);
    let t = s.frames.iter().map(|f| f.time_ns);
    let duration_s = match (t.clone().min(), t.max()) {
        (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
        _ => 0.0,
    };
    Quality {
        frames_read: s.frames.len(),
        frames_in: s
            .end
            .as_ref()
            .and_then(|e| e.get("frames_in"))
            .and_then(|v| v.parse().ok()),
        status_counts,
        assessed_any,
        reasons,
        duration_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_linearly() {
        let s = Spread::of(&[4.0, 1.0, 3.0, 2.0, f64::NAN]).unwrap();
        assert_eq!((s.n, s.median, s.min, s.max), (4, 2.5, 1.0, 4.0));
        assert_eq!((s.q1, s.q3), (1.75, 3.25));
        assert_eq!(Spread::of(&[7.0]).unwrap().iqr(), 0.0);
        assert!(Spread::of(&[]).is_none());
    }

    #[test]
    fn changes_only_between_consecutive_frames() {
        let s: Series = vec![(0.0, 0, 1.0), (0.1, 1, 1.5), (0.3, 3, 9.0), (0.4, 4, 8.0)];
        let c = changes(&s);
        assert_eq!(c, vec![(0.1, 1, 0.5), (0.4, 4, 1.0)]);
    }
}
