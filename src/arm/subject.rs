//! The subject model: what the session knows about this person's arms.
//!
//! Segment lengths come from, in order of trust:
//! 1. what the user measured (`--upper-arm`, `--forearm`, metres);
//! 2. the subject's height (`--subject-height`) times published segment proportions: Winter,
//!    *Biomechanics and Motor Control of Human Movement* (4th ed., 2009), Fig. 4.1, after
//!    Drillis & Contini (1966): upper arm 0.186 H, forearm 0.146 H (joint centre to joint
//!    centre). De Leva (1996, J. Biomech. 29:1223) gives 0.16 H for the upper arm from the
//!    glenohumeral centre; the two tables differ in where they put the shoulder, and Winter's
//!    matches the acromial shoulder a BODY-25 model marks;
//! 3. frames where the segment is seen roughly side-on (its depth change at most half its
//!    in-image extent): there an occluding hand or the depth noise cannot bias the measured
//!    |E − S| and |W − E|; five such frames replace the default;
//! 4. the *other* arm's forearm seen side-on: left and right forearms differ by about 1 %
//!    (bilateral asymmetry of the ulna and radius in adults, e.g. Auerbach & Ruff 2006,
//!    Am. J. Phys. Anthropol. 131:466), and in the paper's configuration 2 the assessed forearm
//!    points at the camera for the whole session while the resting arm hangs across the view.
//!    Only the forearm: its ends are the elbow and wrist keypoints, which mark joint centres,
//!    whereas a 2-D model's shoulder keypoint sits between the acromion and the humeral head,
//!    so a keypoint |E − S| is off the joint-centre length by centimetres (measured on the
//!    developer mannequin with the bundled model: the other forearm within 0.5–1.1 cm of the
//!    true length, the other upper arm 1.4–3.8 cm off, where the dense fit's own upper arm is
//!    closer);
//! 5. typical adult lengths ([`DEFAULT_UPPER_ARM`], [`DEFAULT_FOREARM`]), held loosely by the
//!    estimators.
//!
//! The shoulder breadth (joint centre to joint centre), which sizes the shoulder in the dense
//! fit's shape ([`crate::arm::dense::shape`]), is the median distance between the two lifted
//! shoulders over the frames where both were measured in depth: both are surface points seen
//! from the front at about the same depth behind, so their distance is the joint centres'.
//!
//! Nothing here is fitted to a capture: shape and lengths come from the subject.

use nalgebra::Vector3;
use serde::Serialize;

use super::{HandDecision, HandModel};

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
/// Upper arm / stature (Winter 2009, Fig. 4.1, after Drillis & Contini 1966).
pub const UPPER_ARM_PER_HEIGHT: f64 = 0.186;
/// Forearm / stature (same table).
pub const FOREARM_PER_HEIGHT: f64 = 0.146;
/// The other arm's keypoint forearm / upper arm lengths a frame may show for its forearm to be
/// learned. Joint centre to joint centre the ratio is 0.79 (Winter's table above) and the adult
/// brachial index 0.73–0.85; the keypoint shoulder lies nearer the elbow than the joint centre,
/// which raises it (0.83–0.92 on the developer mannequin with the bundled model). An elbow
/// keypoint misplaced along the arm moves the ratio twice over (one segment longer, the other
/// shorter): 15 px towards the shoulder at 640×480 and 2 m makes it about 1.15.
pub const OTHER_FORE_PER_UPPER: (f64, f64) = (0.65, 1.05);
/// Shoulder breadths (m, joint centre to joint centre) a frame may show to be learned: adult
/// biacromial breadths span about 0.30–0.45 m (ANSUR II, 1st to 99th percentile of both
/// sexes), the joint centres a few centimetres less; wider bounds keep a yawed or leaning
/// subject's frames, narrower ones drop keypoints that slid onto the neck or the background.
pub const SHOULDER_BREADTH_RANGE: (f64, f64) = (0.22, 0.50);
/// Statures (m) `--subject-height` accepts.
pub const HEIGHT_RANGE: (f64, f64) = (1.0, 2.3);

/// What the user told about the subject (all optional).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SubjectPriors {
    /// Measured upper-arm length (m), shoulder to elbow joint centre.
    pub upper_arm_m: Option<f64>,
    /// Measured forearm length (m), elbow to wrist joint centre.
    pub forearm_m: Option<f64>,
    /// Stature (m).
    pub height_m: Option<f64>,
}

/// A subject prior outside its plausible range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{what} = {value} m is outside {lo}–{hi} m")]
pub struct ImplausibleSubject {
    /// Which option.
    pub what: &'static str,
    /// The value given.
    pub value: f64,
    /// Lowest accepted.
    pub lo: f64,
    /// Highest accepted.
    pub hi: f64,
}

impl SubjectPriors {
    /// Nothing was told.
    pub fn is_empty(&self) -> bool {
        *self == SubjectPriors::default()
    }

    /// Checks every given value against its anthropometric range.
    pub fn validate(&self) -> Result<(), ImplausibleSubject> {
        for (what, v, (lo, hi)) in [
            ("--upper-arm", self.upper_arm_m, UPPER_ARM_RANGE),
            ("--forearm", self.forearm_m, FOREARM_RANGE),
            ("--subject-height", self.height_m, HEIGHT_RANGE),
        ] {
            if let Some(value) = v {
                if !(value.is_finite() && (lo..=hi).contains(&value)) {
                    return Err(ImplausibleSubject {
                        what,
                        value,
                        lo,
                        hi,
                    });
                }
            }
        }
        Ok(())
    }
}

/// Where a segment length came from, most trusted first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LengthSource {
    /// Measured by the user.
    Measured,
    /// The subject's height times Winter's proportions.
    Height,
    /// The session's side-on views.
    SideOn,
    /// The session's side-on views of the other arm (forearm only).
    OtherArm,
    /// A typical adult's, not yet calibrated.
    Default,
}

/// What the session knows of one arm of the subject.
#[derive(Debug, Clone, Default)]
pub struct ArmSubject {
    priors: SubjectPriors,
    upper: SegmentLength,
    fore: SegmentLength,
    /// The other arm's forearm, seen side-on.
    other_fore: SegmentLength,
    /// The distance between the two shoulders.
    shoulders: SegmentLength,
    /// The hand model the arm's estimator chose for the session.
    hand: Option<HandDecision>,
}

/// A segment length and where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Length {
    /// Metres.
    pub m: f64,
    /// Its source.
    pub source: LengthSource,
}

impl Length {
    /// True unless it is the default.
    pub fn calibrated(&self) -> bool {
        self.source != LengthSource::Default
    }
}

/// Whether segment `a`–`b` lies within about 27° of the image plane.
fn side_on(a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
    let d = b - a;
    d.z.abs() <= 0.5 * d.x.hypot(d.y)
}

impl ArmSubject {
    /// A subject with what the user told about it.
    pub fn new(priors: SubjectPriors) -> Self {
        ArmSubject {
            priors,
            ..ArmSubject::default()
        }
    }

    /// Learns from this frame's measured shoulder, elbow and wrist (camera frame): each segment
    /// seen side-on adds its length.
    pub fn observe(&mut self, shoulder: &Vector3<f64>, elbow: &Vector3<f64>, wrist: &Vector3<f64>) {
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

    /// Learns from a fitted arm only when the whole arm lies across the view (both segments
    /// side-on): a forearm pointing at the camera hides the elbow, whose place then comes from
    /// the lengths themselves and must not teach them.
    pub fn observe_spread(
        &mut self,
        shoulder: &Vector3<f64>,
        elbow: &Vector3<f64>,
        wrist: &Vector3<f64>,
    ) {
        if side_on(shoulder, elbow) && side_on(elbow, wrist) {
            self.observe(shoulder, elbow, wrist);
        }
    }

    /// Learns from this frame's lifted shoulder, elbow and wrist of the *other* arm (camera
    /// frame): a forearm seen side-on adds its length to what this arm's forearm may use, unless
    /// its ratio to that arm's upper arm says the elbow keypoint is misplaced along the arm
    /// ([`OTHER_FORE_PER_UPPER`]).
    pub fn observe_other_arm(
        &mut self,
        shoulder: &Vector3<f64>,
        elbow: &Vector3<f64>,
        wrist: &Vector3<f64>,
    ) {
        let (upper, fore) = ((elbow - shoulder).norm(), (wrist - elbow).norm());
        let (lo, hi) = OTHER_FORE_PER_UPPER;
        if side_on(elbow, wrist) && upper > 0.0 && (lo..=hi).contains(&(fore / upper)) {
            self.other_fore.add(fore, FOREARM_RANGE.0, FOREARM_RANGE.1);
        }
    }

    /// Learns from this frame's lifted shoulders (camera frame, both measured in depth).
    pub fn observe_shoulders(&mut self, right: &Vector3<f64>, left: &Vector3<f64>) {
        let (lo, hi) = SHOULDER_BREADTH_RANGE;
        self.shoulders.add((right - left).norm(), lo, hi);
    }

    /// The session's shoulder breadth (m), once seen on enough frames.
    pub fn shoulder_breadth(&self) -> Option<f64> {
        self.shoulders.median(MIN_CALIBRATION_SAMPLES)
    }

    /// The hand model chosen for the session, once chosen.
    pub fn hand_model(&self) -> Option<HandModel> {
        self.hand.map(|h| h.model)
    }

    /// The hand model chosen for the session and the residuals it was chosen from.
    pub fn hand_decision(&self) -> Option<HandDecision> {
        self.hand
    }

    /// Records the hand model the arm's estimator chose.
    pub fn set_hand_decision(&mut self, hand: HandDecision) {
        self.hand = Some(hand);
    }

    /// What the session learned of the upper arm, most trusted first.
    fn upper_learned(&self) -> [(&SegmentLength, LengthSource); 1] {
        [(&self.upper, LengthSource::SideOn)]
    }

    /// What the session learned of the forearm, most trusted first.
    fn fore_learned(&self) -> [(&SegmentLength, LengthSource); 2] {
        [
            (&self.fore, LengthSource::SideOn),
            (&self.other_fore, LengthSource::OtherArm),
        ]
    }

    /// The upper-arm length to use now.
    pub fn upper_arm(&self) -> Length {
        self.length(
            self.priors.upper_arm_m,
            UPPER_ARM_PER_HEIGHT,
            self.upper_learned(),
            DEFAULT_UPPER_ARM,
        )
    }

    /// The forearm length to use now.
    pub fn forearm(&self) -> Length {
        self.length(
            self.priors.forearm_m,
            FOREARM_PER_HEIGHT,
            self.fore_learned(),
            DEFAULT_FOREARM,
        )
    }

    /// The first source that knows the length: measured, height, then the `learned` views in
    /// their order once they have enough samples, then `default`.
    fn length<const N: usize>(
        &self,
        measured: Option<f64>,
        per_height: f64,
        learned: [(&SegmentLength, LengthSource); N],
        default: f64,
    ) -> Length {
        let (m, source) = if let Some(m) = measured {
            (m, LengthSource::Measured)
        } else if let Some(h) = self.priors.height_m {
            (per_height * h, LengthSource::Height)
        } else if let Some((m, source)) = learned
            .iter()
            .find_map(|(seg, src)| seg.median(MIN_CALIBRATION_SAMPLES).map(|m| (m, *src)))
        {
            (m, source)
        } else {
            (default, LengthSource::Default)
        };
        Length { m, source }
    }

    /// The session's upper-arm and forearm lengths for the summary: the user's or the
    /// height's when given, the other arm's when it stands in, else the median of every
    /// side-on view of this arm, else of the other arm (`None` when never seen side-on), each
    /// with its source.
    pub fn session_lengths(&self) -> [(Option<f64>, LengthSource); 2] {
        let summary = |now: Length, learned: &[(&SegmentLength, LengthSource)]| match now.source {
            LengthSource::Measured | LengthSource::Height | LengthSource::OtherArm => {
                (Some(now.m), now.source)
            }
            _ => learned
                .iter()
                .find_map(|(seg, src)| seg.median(1).map(|m| (Some(m), *src)))
                .unwrap_or((None, LengthSource::Default)),
        };
        [
            summary(self.upper_arm(), &self.upper_learned()),
            summary(self.forearm(), &self.fore_learned()),
        ]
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
    /// The shoulder breadth is the median of the frames' lifted shoulder distances once five
    /// agree, and distances outside an adult's range are not learned.
    #[test]
    fn shoulder_breadth_is_learned_from_the_lifted_shoulders() {
        let mut s = ArmSubject::new(SubjectPriors::default());
        let at = |x: f64| Vector3::new(x, -0.2, 2.0);
        for k in 0..4 {
            s.observe_shoulders(&at(-0.17), &at(0.17 + 0.002 * k as f64));
        }
        assert_eq!(s.shoulder_breadth(), None);
        // Keypoints on the neck, or one on the background: not a breadth.
        s.observe_shoulders(&at(-0.05), &at(0.05));
        s.observe_shoulders(&at(-0.17), &at(0.60));
        assert_eq!(s.shoulder_breadth(), None);
        s.observe_shoulders(&at(-0.17), &at(0.19));
        let b = s.shoulder_breadth().unwrap();
        assert!((b - 0.344).abs() < 1e-9, "{b}");
    }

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
            assert_eq!(
                upper.calibrated(),
                n == MIN_CALIBRATION_SAMPLES,
                "after {n}"
            );
            let want = if upper.calibrated() {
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
                source: LengthSource::Default
            }
        );
        let [(u, us), (f, fs)] = arm.session_lengths();
        assert!((u.unwrap() - 0.32).abs() < 1e-12);
        assert_eq!(us, LengthSource::SideOn);
        assert_eq!((f, fs), (None, LengthSource::Default));
        // An implausible length (a mislabelled keypoint) is not learned.
        let mut other = ArmSubject::default();
        other.observe(&s, &(s + Vector3::new(0.0, 0.6, 0.0)), &w);
        assert_eq!(other.session_lengths()[0].0, None);
    }

    /// Measured beats height beats side-on beats the default, per segment.
    #[test]
    fn calibration_precedence() {
        let s = Vector3::new(0.0, 0.0, 2.0);
        let e = s + Vector3::new(0.0, 0.30, 0.0);
        let w = e + Vector3::new(0.25, 0.0, 0.0);
        let side_on = |priors| {
            let mut a = ArmSubject::new(priors);
            for _ in 0..MIN_CALIBRATION_SAMPLES {
                a.observe(&s, &e, &w);
            }
            a
        };
        let seen = side_on(SubjectPriors::default());
        assert_eq!(seen.upper_arm().source, LengthSource::SideOn);
        assert!((seen.forearm().m - 0.25).abs() < 1e-12);
        let tall = side_on(SubjectPriors {
            height_m: Some(1.80),
            ..Default::default()
        });
        let u = tall.upper_arm();
        assert_eq!(u.source, LengthSource::Height);
        assert!((u.m - 0.186 * 1.80).abs() < 1e-12, "{u:?}");
        assert!((tall.forearm().m - 0.146 * 1.80).abs() < 1e-12);
        let measured = side_on(SubjectPriors {
            upper_arm_m: Some(0.33),
            forearm_m: None,
            height_m: Some(1.80),
        });
        assert_eq!(
            measured.upper_arm(),
            Length {
                m: 0.33,
                source: LengthSource::Measured
            }
        );
        assert_eq!(measured.forearm().source, LengthSource::Height);
        assert_eq!(
            measured.session_lengths(),
            [
                (Some(0.33), LengthSource::Measured),
                (Some(0.146 * 1.80), LengthSource::Height)
            ]
        );
        assert!(SubjectPriors {
            height_m: Some(0.4),
            ..Default::default()
        }
        .validate()
        .is_err());
        assert!(SubjectPriors {
            upper_arm_m: Some(f64::NAN),
            ..Default::default()
        }
        .validate()
        .is_err());
    }

    /// The other arm's side-on forearm stands in for this arm's until this arm is seen
    /// side-on itself; its foreshortened views and its upper arm teach nothing, and what the
    /// user told wins.
    #[test]
    fn the_other_arms_forearm_stands_in_for_an_unseen_one() {
        let e = Vector3::new(0.2, 0.3, 2.0);
        let s = e - Vector3::new(0.0, 0.29, 0.01);
        let across = e + Vector3::new(0.02, 0.24, 0.03); // 0.2427 m, side-on
        let towards = e + Vector3::new(0.0, 0.05, -0.25); // pointing at the camera
        let mut arm = ArmSubject::default();
        for _ in 0..20 {
            arm.observe_other_arm(&s, &e, &towards);
        }
        assert_eq!(arm.forearm().source, LengthSource::Default);
        // An elbow keypoint 5 cm up the arm: forearm / upper arm 1.23, not learned.
        let high = e - Vector3::new(0.0, 0.05, 0.0);
        for _ in 0..20 {
            arm.observe_other_arm(&s, &high, &across);
        }
        assert_eq!(arm.forearm().source, LengthSource::Default);
        for n in 1..=MIN_CALIBRATION_SAMPLES {
            arm.observe_other_arm(&s, &e, &across);
            let f = arm.forearm();
            assert_eq!(
                f.source == LengthSource::OtherArm,
                n == MIN_CALIBRATION_SAMPLES
            );
        }
        let f = arm.forearm();
        assert!((f.m - (across - e).norm()).abs() < 1e-12, "{f:?}");
        assert_eq!(arm.upper_arm().source, LengthSource::Default);
        assert_eq!(
            arm.session_lengths(),
            [
                (None, LengthSource::Default),
                (Some((across - e).norm()), LengthSource::OtherArm)
            ]
        );
        // One side-on view of this arm is not enough to replace the other arm's, in use or in
        // the summary.
        let w = e + Vector3::new(0.26, 0.0, 0.0);
        arm.observe(&s, &e, &w);
        assert_eq!(arm.forearm().source, LengthSource::OtherArm);
        assert_eq!(arm.session_lengths()[1].1, LengthSource::OtherArm);
        // This arm's own side-on views take over.
        for _ in 1..MIN_CALIBRATION_SAMPLES {
            arm.observe(&s, &e, &w);
        }
        assert_eq!(
            arm.forearm(),
            Length {
                m: (w - e).norm(),
                source: LengthSource::SideOn
            }
        );
        // The height beats both.
        let mut tall = ArmSubject::new(SubjectPriors {
            height_m: Some(1.80),
            ..Default::default()
        });
        for _ in 0..MIN_CALIBRATION_SAMPLES {
            tall.observe_other_arm(&s, &e, &across);
        }
        assert_eq!(tall.forearm().source, LengthSource::Height);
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
