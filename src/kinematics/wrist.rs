//! Forearm rotation and wrist angles of the 7-DoF arm (docs/CONVENTIONS.md, "7-DoF arm") from
//! the hand landmarks a pose model marks: the wrist W, the index knuckle I, the pinky knuckle
//! P and the thumb T, in the torso frame B.
//!
//! The hand frame H (in B): `z_H = −normalize((I + P)/2 − W)` (the hand points along −z_H, as
//! the arm does at the zero posture), `x_H` = `I − P` made orthogonal to `z_H`, normalised
//! (the index lies on the thumb side), `y_H = z_H × x_H`. At the zero posture (arm hanging,
//! thumb forward, palm facing the body) H = I for both arms. With R1…R4 of the 4-DoF arm,
//! `R = (R1 R2 R3 R4)ᵀ H = Rz(a) Rx(b) Ry(c)` with `a = −m q5`, `b = −m q6`, `c = −q7`
//! (m = −1 right, +1 left), so
//!
//! ```text
//! b = asin(R[2][1]),  a = atan2(−R[0][1], R[1][1]),  c = atan2(−R[2][0], R[2][2]).
//! ```
//!
//! Held and flagged (the previous frame's value, else 0), like q1 and q3:
//! * all three when the index, pinky or wrist is missing, the hand is degenerate (knuckles
//!   within 1 cm of each other, their midpoint within 2 cm of the wrist, or `I − P` along the
//!   hand's axis), or the thumb lies on the pinky side of the hand (`(T − W)·x_H < 0`: index and
//!   pinky swapped by the model);
//! * all three when the result lies outside the shipped description's joint limits
//!   ([`LIMITS_DEG`]: q5 −90…90°, q6 −80…90°, q7 −40…30°, active ranges widened): no hand
//!   turns that far, so the landmarks are wrong (the pose model's coarse hand points flip the
//!   hand frame);
//! * q5 alone when the wrist is flexed to ±90° (`cos b < 1e-3`): then only `a − c·sin b` is
//!   seen; q5 is held and q7 solved for the held q5, so the hand frame is still reproduced.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::Serialize;

use super::arm::{rx, ry, rz, ArmModel, Side};

/// Below this cosine of the wrist flexion, q5 and q7 turn about the same axis (≈ 0.06° from
/// ±90°).
const SINGULAR_COS: f64 = 1e-3;
/// Knuckles closer than this (m) give no hand width.
const MIN_KNUCKLE_SPAN_M: f64 = 0.01;
/// A knuckle midpoint closer than this (m) to the wrist gives no hand axis.
const MIN_HAND_REACH_M: f64 = 0.02;
/// `I − P` must keep this share of its length once made orthogonal to the hand's axis.
const MIN_ORTHOGONAL_SHARE: f64 = 0.2;

/// Joint limits (degrees) of q5, q6, q7 in the shipped 7-DoF descriptions (both sides).
pub const LIMITS_DEG: [(f64, f64); 3] = [(-90.0, 90.0), (-80.0, 90.0), (-40.0, 30.0)];

/// Why the wrist angles of a frame are held.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WristHold {
    /// A hand landmark (index, pinky) or the wrist is missing or low-confidence.
    MissingLandmark,
    /// The landmarks give no hand frame (coincident or aligned points).
    Degenerate,
    /// The thumb is on the pinky side: index and pinky are not where the model says.
    ThumbMismatch,
    /// The angles found lie outside the joints' limits ([`LIMITS_DEG`]).
    OutOfRange,
    /// Wrist flexion at ±90°: q5 and q7 are not separable (q5 held, q7 solved).
    Singular,
}

impl WristHold {
    /// The name in the log (`missing_landmark`, …).
    pub fn name(self) -> &'static str {
        match self {
            WristHold::MissingLandmark => "missing_landmark",
            WristHold::Degenerate => "degenerate",
            WristHold::ThumbMismatch => "thumb_mismatch",
            WristHold::OutOfRange => "out_of_range",
            WristHold::Singular => "singular",
        }
    }
}

/// q5 (pronation +), q6 (flexion +), q7 (radial deviation +), radians, with their flags.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WristAngles {
    /// q5, q6, q7.
    pub q: [f64; 3],
    /// Which of q5, q6, q7 hold the previous frame's value (or 0).
    pub undefined: [bool; 3],
    /// Why, when any is held.
    pub hold: Option<WristHold>,
}

/// The hand landmarks of one arm in the torso frame B (m); `None` where missing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HandLandmarks {
    /// Index finger knuckle.
    pub index: Option<Vector3<f64>>,
    /// Pinky knuckle.
    pub pinky: Option<Vector3<f64>>,
    /// Thumb.
    pub thumb: Option<Vector3<f64>>,
}

/// The forearm's frame `R1 R2 R3 R4` in B for q1…q4 (docs/CONVENTIONS.md, "Arm model").
pub fn forearm_rotation(side: Side, q: &[f64; 4]) -> Rotation3<f64> {
    let arm = ArmModel {
        side,
        upper: 1.0,
        fore: 1.0,
        hand: crate::kinematics::arm::DEFAULT_HAND_M,
    };
    arm.chain(q)[3]
}

/// The hand frame H in B for q1…q7: `R1 R2 R3 R4 · Rz(−m q5) Rx(−m q6) Ry(−q7)`.
pub fn hand_rotation(side: Side, q: &[f64; 4], wrist: &[f64; 3]) -> Rotation3<f64> {
    let m = side.mirror();
    forearm_rotation(side, q) * rz(-m * wrist[0]) * rx(-m * wrist[1]) * ry(-wrist[2])
}

/// The hand frame H from the wrist, index and pinky (B), or `None` when degenerate.
pub fn hand_frame(
    wrist: &Vector3<f64>,
    index: &Vector3<f64>,
    pinky: &Vector3<f64>,
) -> Option<Rotation3<f64>> {
    let span = index - pinky;
    let reach = (index + pinky) * 0.5 - wrist;
    if !(span.iter().chain(reach.iter()).all(|v| v.is_finite())) {
        return None;
    }
    if span.norm() < MIN_KNUCKLE_SPAN_M || reach.norm() < MIN_HAND_REACH_M {
        return None;
    }
    let z = -reach.normalize();
    let x = span - z * z.dot(&span);
    if x.norm() < MIN_ORTHOGONAL_SHARE * span.norm() {
        return None;
    }
    let x = x.normalize();
    let y = z.cross(&x);
    Some(Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        x, y, z,
    ])))
}

/// Synthetic hand landmarks (B) of a hand whose knuckle midpoint lies `length` from the wrist
/// along −z_H, knuckles `half_width` either side along ±x_H and the thumb at `thumb_h` in H:
/// what [`WristAngles::from_landmarks`] inverts (tests, the synthetic subject).
pub fn landmarks_of(
    wrist: &Vector3<f64>,
    hand: &Rotation3<f64>,
    length: f64,
    half_width: f64,
    thumb_h: &Vector3<f64>,
) -> HandLandmarks {
    let at = |v: Vector3<f64>| wrist + hand * v;
    HandLandmarks {
        index: Some(at(Vector3::new(half_width, 0.0, -length))),
        pinky: Some(at(Vector3::new(-half_width, 0.0, -length))),
        thumb: Some(at(*thumb_h)),
    }
}

impl WristAngles {
    /// Nothing seen yet: zeros, all held.
    fn held(previous: Option<&WristAngles>, hold: WristHold) -> Self {
        WristAngles {
            q: previous.map_or([0.0; 3], |p| p.q),
            undefined: [true; 3],
            hold: Some(hold),
        }
    }

    /// q5…q7 of the `side` arm whose q1…q4 are `arm_q`, from the wrist and the hand landmarks
    /// in B. Never fails: what cannot be computed is held from `previous` (else 0) and flagged.
    pub fn from_landmarks(
        side: Side,
        arm_q: &[f64; 4],
        wrist: &Vector3<f64>,
        hand: &HandLandmarks,
        previous: Option<&WristAngles>,
    ) -> Self {
        let (Some(index), Some(pinky)) = (hand.index, hand.pinky) else {
            return Self::held(previous, WristHold::MissingLandmark);
        };
        if !(wrist.iter().all(|v| v.is_finite()) && arm_q.iter().all(|v| v.is_finite())) {
            return Self::held(previous, WristHold::MissingLandmark);
        }
        let Some(h) = hand_frame(wrist, &index, &pinky) else {
            return Self::held(previous, WristHold::Degenerate);
        };
        if let Some(t) = hand.thumb {
            let x = h * Vector3::x();
            if (t - wrist).dot(&x) < 0.0 {
                return Self::held(previous, WristHold::ThumbMismatch);
            }
        }
        let m = side.mirror();
        let r = (forearm_rotation(side, arm_q).inverse() * h).into_inner();
        let b = r[(2, 1)].clamp(-1.0, 1.0).asin();
        let q6 = -m * b;
        if b.cos() < SINGULAR_COS {
            // R = Rz(a) Rx(b) Ry(c): hold a, then Ry(c) = Rx(b)ᵀ Rz(a)ᵀ R.
            let q5 = previous.map_or(0.0, |p| p.q[0]);
            let a = -m * q5;
            let ry_c = (rx(b).inverse() * rz(a).inverse()).into_inner() * r;
            let c = ry_c[(0, 2)].atan2(ry_c[(0, 0)]);
            return WristAngles {
                q: [q5, q6, -c],
                undefined: [true, false, false],
                hold: Some(WristHold::Singular),
            };
        }
        let a = (-r[(0, 1)]).atan2(r[(1, 1)]);
        let c = (-r[(2, 0)]).atan2(r[(2, 2)]);
        let q = [-m * a, q6, -c];
        let inside = q
            .iter()
            .zip(LIMITS_DEG)
            .all(|(v, (lo, hi))| (lo.to_radians()..=hi.to_radians()).contains(v));
        if !inside {
            return Self::held(previous, WristHold::OutOfRange);
        }
        WristAngles {
            q,
            undefined: [false; 3],
            hold: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::chain::builtin::{human_arm, ArmLengths, HumanArm};
    use crate::kinematics::ArmAngles;

    /// A small deterministic generator (xorshift) so the test needs no crate.
    struct Rng(u64);
    impl Rng {
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
        }
    }

    const LENGTHS: ArmLengths = ArmLengths {
        upper_arm: 0.31,
        forearm: 0.26,
        hand: 0.09,
    };
    const THUMB_H: Vector3<f64> = Vector3::new(0.035, 0.015, -0.05);

    /// Random q1…q7 → the shipped chain's FK → landmarks → q1…q4 and q5…q7 back.
    #[test]
    fn angles_round_trip_through_the_shipped_chain_both_sides() {
        let mut rng = Rng(0x9e3779b97f4a7c15);
        for side in [Side::Right, Side::Left] {
            let chain = human_arm(HumanArm::Seven, side, LENGTHS, None).unwrap();
            for _ in 0..500 {
                let q = [
                    rng.uniform(-0.7, 2.5),
                    rng.uniform(-1.2, 1.2),
                    rng.uniform(-1.5, 1.5),
                    rng.uniform(0.2, 2.5),
                    rng.uniform(-1.5, 1.5),
                    rng.uniform(-1.3, 1.3),
                    rng.uniform(-0.6, 0.5),
                ];
                let s = chain.state(&q).unwrap();
                let elbow = s.frame(3).translation.vector;
                let wrist = s.frame(5).translation.vector;
                let h = s.frame(6).rotation.to_rotation_matrix();
                // The chain's hand frame is the documented product.
                let hr = hand_rotation(side, &[q[0], q[1], q[2], q[3]], &[q[4], q[5], q[6]]);
                assert!((h.matrix() - hr.matrix()).abs().max() < 1e-12);
                let lm = landmarks_of(&wrist, &h, LENGTHS.hand, 0.04, &THUMB_H);
                // The knuckle midpoint is the chain's end point.
                let mid = (lm.index.unwrap() + lm.pinky.unwrap()) * 0.5;
                assert!((mid - s.end_position()).norm() < 1e-12);
                let arm = ArmAngles::from_keypoints(&Vector3::zeros(), &elbow, &wrist, side, None)
                    .unwrap();
                for (i, (got, want)) in arm.q.iter().zip(&q).enumerate() {
                    assert!((got - want).abs() < 1e-9, "{side:?} q{}", i + 1);
                }
                let w = WristAngles::from_landmarks(side, &arm.q, &wrist, &lm, None);
                assert_eq!(w.hold, None);
                for (i, (got, want)) in w.q.iter().zip(&q[4..]).enumerate() {
                    assert!(
                        (got - want).abs() < 1e-9,
                        "{side:?} q{}: {got} vs {want}",
                        i + 5
                    );
                }
            }
        }
    }

    /// At the zero posture H is the identity for both arms, and the signs match the table.
    #[test]
    fn zero_posture_and_signs() {
        for side in [Side::Right, Side::Left] {
            assert!(
                (hand_rotation(side, &[0.0; 4], &[0.0; 3]).matrix() - Matrix3::identity())
                    .abs()
                    .max()
                    .lt(&1e-15)
            );
            let m = side.mirror();
            // Pronation (+q5) turns the palm backwards: the thumb (x_H) turns towards the body,
            // which lies at +y_B of the right arm and −y_B of the left (medial = −m·y_B).
            let h = hand_rotation(side, &[0.0; 4], &[0.3, 0.0, 0.0]);
            let thumb = h * Vector3::x();
            assert!(
                thumb.y * (-m) > 0.0,
                "{side:?}: pronation turns the thumb medially"
            );
            // Flexion (+q6) moves the fingers (−z_H) towards the palm: the palm faces the body
            // at zero, i.e. +y for the right arm and −y for the left.
            let h = hand_rotation(side, &[0.0; 4], &[0.0, 0.3, 0.0]);
            let fingers = h * -Vector3::z();
            assert!(
                fingers.y * (-m) > 0.0,
                "{side:?}: flexion moves the fingers medially"
            );
            // Radial deviation (+q7) moves the fingers towards the thumb (forward).
            let h = hand_rotation(side, &[0.0; 4], &[0.0, 0.0, 0.3]);
            let fingers = h * -Vector3::z();
            assert!(
                fingers.x > 0.0,
                "{side:?}: radial deviation moves the fingers forward"
            );
        }
    }

    fn posture(side: Side) -> ([f64; 4], Vector3<f64>, HandLandmarks) {
        let q = [0.3, 0.4, 0.2, 1.2];
        let wq = [0.4, -0.2, 0.1];
        let arm = ArmModel {
            side,
            upper: 0.3,
            fore: 0.26,
            hand: crate::kinematics::arm::DEFAULT_HAND_M,
        };
        let (_, wrist) = arm.forward(&q);
        let h = hand_rotation(side, &q, &wq);
        (q, wrist, landmarks_of(&wrist, &h, 0.09, 0.04, &THUMB_H))
    }

    /// Missing or contradictory landmarks hold the previous values and say why.
    #[test]
    fn missing_or_bad_landmarks_are_held_and_flagged() {
        let side = Side::Right;
        let (q, wrist, lm) = posture(side);
        let good = WristAngles::from_landmarks(side, &q, &wrist, &lm, None);
        assert_eq!(good.hold, None);
        let cases = [
            (
                HandLandmarks { index: None, ..lm },
                WristHold::MissingLandmark,
            ),
            (
                HandLandmarks {
                    pinky: lm.index,
                    ..lm
                },
                WristHold::Degenerate,
            ),
            (
                HandLandmarks {
                    index: lm.pinky,
                    pinky: lm.index,
                    ..lm
                },
                WristHold::ThumbMismatch,
            ),
            (
                HandLandmarks {
                    index: Some(Vector3::new(f64::NAN, 0.0, 0.0)),
                    ..lm
                },
                WristHold::Degenerate,
            ),
        ];
        for (bad, why) in cases {
            let first = WristAngles::from_landmarks(side, &q, &wrist, &bad, None);
            assert_eq!(first.q, [0.0; 3]);
            assert_eq!(first.undefined, [true; 3]);
            assert_eq!(first.hold, Some(why));
            let held = WristAngles::from_landmarks(side, &q, &wrist, &bad, Some(&good));
            assert_eq!(held.q, good.q);
            assert_eq!(held.hold, Some(why));
        }
        // Without a thumb the angles are still computed.
        let no_thumb = HandLandmarks { thumb: None, ..lm };
        let w = WristAngles::from_landmarks(side, &q, &wrist, &no_thumb, None);
        assert_eq!(w, good);
        // A non-finite wrist is held, not a panic.
        let w = WristAngles::from_landmarks(side, &q, &Vector3::repeat(f64::NAN), &lm, None);
        assert_eq!(w.hold, Some(WristHold::MissingLandmark));
    }

    /// The limits are the shipped descriptions', and angles beyond them are held.
    #[test]
    fn angles_beyond_the_limits_are_held() {
        for side in [Side::Right, Side::Left] {
            let chain = human_arm(HumanArm::Seven, side, LENGTHS, None).unwrap();
            for (i, (lo, hi)) in LIMITS_DEG.iter().enumerate() {
                let (a, b) = chain.joints[4 + i].limits.unwrap();
                assert!((a - lo.to_radians()).abs() < 1e-12 && (b - hi.to_radians()).abs() < 1e-12);
            }
            let (q, wrist, _) = posture(side);
            let h = hand_rotation(side, &q, &[0.2, 0.1, -0.9]); // 52° ulnar deviation
            let lm = landmarks_of(&wrist, &h, 0.09, 0.04, &THUMB_H);
            let w = WristAngles::from_landmarks(side, &q, &wrist, &lm, None);
            assert_eq!(w.hold, Some(WristHold::OutOfRange));
            assert_eq!(w.q, [0.0; 3]);
        }
    }

    /// At ±90° flexion q5 is held and q7 solved so that the hand frame is reproduced.
    #[test]
    fn singular_flexion_holds_q5_and_keeps_the_hand_frame() {
        for side in [Side::Right, Side::Left] {
            let q = [0.2, 0.3, 0.1, 1.0];
            let wq = [0.5, std::f64::consts::FRAC_PI_2, 0.2];
            let arm = ArmModel {
                side,
                upper: 0.3,
                fore: 0.26,
                hand: crate::kinematics::arm::DEFAULT_HAND_M,
            };
            let (_, wrist) = arm.forward(&q);
            let h = hand_rotation(side, &q, &wq);
            let lm = landmarks_of(&wrist, &h, 0.09, 0.04, &THUMB_H);
            let previous = WristAngles {
                q: [0.1, 1.4, 0.0],
                undefined: [false; 3],
                hold: None,
            };
            let w = WristAngles::from_landmarks(side, &q, &wrist, &lm, Some(&previous));
            assert_eq!(w.hold, Some(WristHold::Singular));
            assert_eq!(w.undefined, [true, false, false]);
            assert_eq!(w.q[0], 0.1);
            assert!((w.q[1] - wq[1]).abs() < 1e-6);
            let back = hand_rotation(side, &q, &w.q);
            assert!((back.matrix() - h.matrix()).abs().max() < 1e-6, "{side:?}");
        }
    }
}
