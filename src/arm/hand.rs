//! The hand landmarks in 3-D: the index and pinky knuckles and the thumb the pose model marks
//! (colour pixels) deprojected with the frame's depth through the colour camera's model, for
//! the 7-DoF arm's forearm and wrist angles ([`crate::kinematics::wrist`]).
//!
//! A landmark's depth is the median of the valid depth in a small window around its pixel
//! (robust to small holes), pushed from the skin to the hand's mid-plane by half the hand's
//! thickness. A landmark is missing when the model's confidence is low, no depth is valid in
//! the window, or its depth disagrees with the arm's (fitted) wrist: more than
//! [`HandLift::max_depth_gap_m`] in depth, or more than [`HandLift::max_reach_m`] from the
//! wrist in 3-D (the window saw past the hand, onto the torso or the wall). Both bounds are a
//! hand's reach, not a few centimetres: a hand pointing at the camera puts its knuckles that
//! much in front of the wrist (BlazePose's index and pinky lie 12–15 cm from the wrist on the
//! synthetic subject), while the torso or wall behind a hand is 25 cm or more away.

use nalgebra::Vector3;
use serde::Serialize;

use super::depth::AlignedDepth;
use super::stage::DepthView;
use crate::pose::{HandKeypoints, Keypoint};

/// How hand landmarks are lifted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HandLift {
    /// Landmarks below this confidence are missing.
    pub min_confidence: f32,
    /// Window half-size in pixels ((2r+1)² pixels).
    pub window_radius: i32,
    /// Largest depth difference (m) from the wrist.
    pub max_depth_gap_m: f64,
    /// Largest distance (m) from the wrist.
    pub max_reach_m: f64,
    /// Skin to the hand's mid-plane along the viewing ray (m).
    pub surface_offset_m: f64,
}

impl Default for HandLift {
    fn default() -> Self {
        HandLift {
            min_confidence: 0.5,
            window_radius: 2,
            max_depth_gap_m: 0.2,
            max_reach_m: 0.22,
            surface_offset_m: 0.012,
        }
    }
}

/// The hand landmarks of one arm in the colour camera frame (m); `None` where missing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Hand3d {
    /// Index knuckle.
    pub index: Option<Vector3<f64>>,
    /// Pinky knuckle.
    pub pinky: Option<Vector3<f64>>,
    /// Thumb.
    pub thumb: Option<Vector3<f64>>,
}

/// The median of the valid depth (m) in the window around pixel `(u, v)`, if any.
pub fn median_depth(depth: &AlignedDepth, u: f64, v: f64, lift: &HandLift) -> Option<f64> {
    if !(u.is_finite() && v.is_finite()) {
        return None;
    }
    let (cu, cv) = (u.round() as i64, v.round() as i64);
    let r = lift.window_radius.max(0) as i64;
    let samples = super::depth::window_samples(depth, cu, cv, r, &super::DepthWindow::default())?;
    Some(samples[samples.len() / 2])
}

/// One landmark lifted next to the wrist `wrist_c` (colour camera frame), or `None`.
pub fn lift_landmark(
    kp: &Keypoint,
    wrist_c: &Vector3<f64>,
    depth: &DepthView,
    lift: &HandLift,
) -> Option<Vector3<f64>> {
    if !(kp.is_present() && kp.confidence >= lift.min_confidence) {
        return None;
    }
    let px = [kp.x as f64, kp.y as f64];
    let d = median_depth(&depth.aligned, px[0], px[1], lift)?;
    let p = Vector3::from(depth.deproject(px, d));
    let n = p.norm();
    if !(n.is_finite() && n > 0.0) {
        return None;
    }
    let p = p * ((n + lift.surface_offset_m) / n);
    let near =
        (p.z - wrist_c.z).abs() <= lift.max_depth_gap_m && (p - wrist_c).norm() <= lift.max_reach_m;
    near.then_some(p)
}

/// The hand's landmarks lifted next to the wrist `wrist_c` (colour camera frame).
pub fn lift_hand(
    hand: &HandKeypoints,
    wrist_c: &Vector3<f64>,
    depth: &DepthView,
    lift: &HandLift,
) -> Hand3d {
    if !wrist_c.iter().all(|v| v.is_finite()) {
        return Hand3d::default();
    }
    let one = |k: &Keypoint| lift_landmark(k, wrist_c, depth, lift);
    Hand3d {
        index: one(&hand.index),
        pinky: one(&hand.pinky),
        thumb: one(&hand.thumb),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;

    const W: u32 = 64;
    const H: u32 = 48;

    fn view(data: &[u16]) -> DepthView<'_> {
        DepthView::whole(W, H, data, Intrinsics::pinhole(W, H, 60.0))
    }

    fn at(data: &mut [u16], x: i64, y: i64, mm: u16) {
        data[(y * W as i64 + x) as usize] = mm;
    }

    /// A hand plane at 1.5 m with holes: the landmark is deprojected through the camera model
    /// at the window's median depth plus the surface offset; a window without depth, a low
    /// confidence or a point far behind the wrist is missing.
    #[test]
    fn landmarks_take_the_window_median_and_reject_what_is_not_the_hand() {
        let mut data = vec![2500u16; (W * H) as usize];
        for y in 10..30 {
            for x in 10..40 {
                at(&mut data, x, y, 1500);
            }
        }
        // Holes at the index landmark's own pixel and beside it, and one odd sample.
        at(&mut data, 20, 20, 0);
        at(&mut data, 21, 20, 0);
        at(&mut data, 19, 21, 1530);
        // No depth at all around the pinky landmark.
        for y in 23..=27 {
            for x in 28..=32 {
                at(&mut data, x, y, 0);
            }
        }
        let v = view(&data);
        let lift = HandLift::default();
        let wrist = Vector3::from(v.deproject([14.0, 14.0], 1.51));
        let hand = HandKeypoints {
            index: Keypoint::new(20.0, 20.0, 0.9),
            pinky: Keypoint::new(30.0, 25.0, 0.9),
            thumb: Keypoint::new(12.0, 12.0, 0.2),
        };
        let h = lift_hand(&hand, &wrist, &v, &lift);
        // The SDK's f32 depth: raw × scale in f32.
        let d = (1500.0f32 * 0.001f32) as f64;
        let want = Vector3::from(v.deproject([20.0, 20.0], d));
        let want = want * ((want.norm() + lift.surface_offset_m) / want.norm());
        assert!((h.index.unwrap() - want).norm() < 1e-9, "{:?}", h.index);
        assert_eq!(h.pinky, None, "no valid depth in the window");
        assert_eq!(h.thumb, None, "low confidence");
        // A landmark off the hand, on the wall 1 m behind the wrist, is rejected.
        let off = Keypoint::new(50.0, 40.0, 0.9);
        assert_eq!(lift_landmark(&off, &wrist, &v, &lift), None);
        // Zero depth everywhere, a missing keypoint or a non-finite wrist: missing, no panic.
        let zeros = vec![0u16; (W * H) as usize];
        let z = view(&zeros);
        assert_eq!(lift_hand(&hand, &wrist, &z, &lift), Hand3d::default());
        let missing = HandKeypoints::default();
        assert_eq!(lift_hand(&missing, &wrist, &v, &lift), Hand3d::default());
        let nan = Vector3::repeat(f64::NAN);
        assert_eq!(lift_hand(&hand, &nan, &v, &lift), Hand3d::default());
        // Landmarks at the image border read what exists of the window.
        let corner = Keypoint::new(0.0, 0.0, 0.9);
        let far_wrist = Vector3::from(v.deproject([0.0, 0.0], 2.5));
        assert!(lift_landmark(&corner, &far_wrist, &v, &lift).is_some());
    }
}
