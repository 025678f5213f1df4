//! The torso frame's share of the joint angles' covariance.
//!
//! The fit's covariance ([`super::solver`]) covers the arm's own parameters. The torso frame B
//! that the angles are measured in is built from the other shoulder, the neck and the mid-hip
//! as lifted for the frame, and the fit holds those fixed. Their noise still moves B, and
//! every angle with it: 5 mm of the other shoulder's height over a 35 cm shoulder line rolls B
//! by 0.8°, and the abduction with it. On rendered captures with known noise the fit's
//! covariance alone understates the spread of q1 and q2 by a factor of 1.5–1.9.
//!
//! So `Σ_q` gains `G·Σ_t·Gᵀ`, with `G = ∂q/∂t` at the fitted joints: central differences
//! through the same frame and angle code the assessment uses ([`TorsoAnchor::params_of`]).
//! `Σ_t` is each point's noise, independent between points, as three independent one-σ
//! displacements:
//! * its pixel jitters by a 2-D pose model's frame-to-frame spread ([`KEYPOINT_JITTER_SHARE`]
//!   of the image height) along u and along v, and each shift moves the point as the lifting
//!   moves it — measured by lifting the point again one σ to either side: on the sloping edge
//!   of a shoulder a pixel's shift changes the depth read there by more than the shift itself;
//! * its depth has the stereo noise ([`crate::camera::stereo`], D4xx values) of its depth
//!   window's median, along the ray (the other shoulder). The neck and the mid-hip lie on the torso's surface fitted to
//!   hundreds of pixels ([`crate::arm::torso`]), whose own depth noise is negligible.

use nalgebra::Vector3;

use super::model::{TorsoAnchor, Q};
use crate::camera::{stereo, Intrinsics};
use crate::kinematics::{BodyPoints, Side};

/// A pose model's frame-to-frame jitter of a torso keypoint, as a share of the image height
/// (one standard deviation per image axis): about 2 px at 480 px, the spread of BlazePose's
/// and OpenPose's keypoints on a still subject.
pub const KEYPOINT_JITTER_SHARE: f64 = 0.004;
/// Median of n samples: its standard deviation over one sample's, for large n (√(π/2)/√n).
const MEDIAN_EFFICIENCY: f64 = 1.2533;
/// A finite-difference step that moves an angle by more than this (rad) crossed an
/// undefined angle (q3 at a straight elbow, q1 with the arm along x_B): that column is left out.
const MAX_STEP_CHANGE_RAD: f64 = 0.2;

/// One torso point and how noisy it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorsoPointNoise {
    /// Independent one-σ displacements of the point (m, camera frame).
    pub axes: [Vector3<f64>; 3],
}

impl TorsoPointNoise {
    /// The noise of a point lifted at colour pixel `pixel` by `lift` (pixel → point; `None`
    /// where it cannot), seen by `camera`: its pixel's jitter as `lift` turns it into 3-D
    /// (a constant-depth shift where a shifted pixel cannot be lifted), and `depth_samples`
    /// stereo pixels' median along its ray (0: no depth noise of its own).
    pub fn from_lifting(
        camera: &Intrinsics,
        pixel: [f64; 2],
        point: &Vector3<f64>,
        depth_samples: usize,
        lift: impl Fn([f64; 2]) -> Option<Vector3<f64>>,
    ) -> Self {
        let f = camera.fy as f64;
        let jitter_px = KEYPOINT_JITTER_SHARE * camera.height as f64;
        // The pinhole's shift of a point at constant depth, for one σ of pixel jitter.
        let flat = jitter_px * point.z / f;
        let shifted = |axis: usize| {
            let step = |sign: f64| {
                let mut px = pixel;
                px[axis] += sign * jitter_px;
                lift(px)
            };
            match (step(1.0), step(-1.0)) {
                (Some(hi), Some(lo)) => (hi - lo) / 2.0,
                _ => [Vector3::x(), Vector3::y()][axis] * flat,
            }
        };
        let ray = point.try_normalize(1e-9).unwrap_or(Vector3::z());
        let along = match depth_samples {
            0 => 0.0,
            n => {
                stereo::depth_sigma_m(
                    point.z,
                    f,
                    stereo::D4XX_SUBPIXEL_PX,
                    stereo::D4XX_BASELINE_M,
                ) * MEDIAN_EFFICIENCY
                    / (n as f64).sqrt()
            }
        };
        TorsoPointNoise {
            axes: [shifted(0), shifted(1), ray * along],
        }
    }
}

/// The torso points B is built from besides the fitted shoulder, with their noise.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TorsoNoise {
    /// The other arm's shoulder.
    pub other_shoulder: Option<TorsoPointNoise>,
    /// The neck.
    pub neck: Option<TorsoPointNoise>,
    /// The mid-hip.
    pub mid_hip: Option<TorsoPointNoise>,
}

/// `G·Σ_t·Gᵀ`: the covariance of q1…q4 (rad²) that the torso points' noise adds, for the arm
/// with joints `s`, `e`, `w` (camera frame) measured in `anchor`'s frame; zeros where a point
/// is missing or its noise unknown.
pub fn angle_covariance(
    anchor: &TorsoAnchor,
    [s, e, w]: &[Vector3<f64>; 3],
    noise: &TorsoNoise,
) -> [[f64; 4]; 4] {
    let mut cov = [[0.0; 4]; 4];
    let angles = |a: &TorsoAnchor| {
        a.params_of(s, e, w, 0.0, None)
            .map(|x| [x[Q], x[Q + 1], x[Q + 2], x[Q + 3]])
    };
    let Some(q0) = angles(anchor) else {
        return cov;
    };
    type Slot = fn(&mut BodyPoints) -> &mut Option<Vector3<f64>>;
    let other: Slot = match anchor.side {
        Side::Right => |p| &mut p.l_shoulder,
        Side::Left => |p| &mut p.r_shoulder,
    };
    let slots: [(Slot, Option<TorsoPointNoise>); 3] = [
        (other, noise.other_shoulder),
        (|p| &mut p.neck, noise.neck),
        (|p| &mut p.mid_hip, noise.mid_hip),
    ];
    for (slot, point_noise) in slots {
        let mut points = anchor.points;
        let (Some(n), Some(p)) = (point_noise, *slot(&mut points)) else {
            continue;
        };
        for axis in n.axes {
            if axis.norm() <= 0.0 {
                continue;
            }
            // One standard deviation each way: the column is already in units of σ.
            let moved = |sign: f64| {
                let mut a = *anchor;
                *slot(&mut a.points) = Some(p + axis * sign);
                angles(&a)
            };
            let (Some(hi), Some(lo)) = (moved(1.0), moved(-1.0)) else {
                continue;
            };
            let g: [f64; 4] = std::array::from_fn(|i| (hi[i] - lo[i]) / 2.0);
            if (0..4)
                .any(|i| (hi[i] - q0[i]).abs().max((lo[i] - q0[i]).abs()) > MAX_STEP_CHANGE_RAD)
            {
                continue;
            }
            for i in 0..4 {
                for j in 0..4 {
                    cov[i][j] += g[i] * g[j];
                }
            }
        }
    }
    cov
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{ArmAngles, TorsoFrame};

    fn camera() -> Intrinsics {
        Intrinsics::pinhole(640, 480, 600.0)
    }

    /// A subject 2 m in front of the camera, facing it, right arm abducted 30°, flexed 20°,
    /// elbow at 60°.
    fn subject() -> (TorsoAnchor, [Vector3<f64>; 3]) {
        let points = BodyPoints {
            neck: Some(Vector3::new(0.0, -0.25, 2.0)),
            mid_hip: Some(Vector3::new(0.0, 0.22, 2.0)),
            r_shoulder: Some(Vector3::new(-0.18, -0.25, 2.0)),
            l_shoulder: Some(Vector3::new(0.18, -0.25, 2.0)),
            ..Default::default()
        };
        let anchor = TorsoAnchor {
            points,
            side: Side::Right,
            up: Vector3::new(0.0, -1.0, 0.0),
        };
        let s = points.r_shoulder.unwrap();
        let b = TorsoFrame::new(&points, Side::Right, &anchor.up).unwrap();
        let model = crate::kinematics::ArmModel {
            side: Side::Right,
            upper: 0.3,
            fore: 0.25,
            hand: crate::kinematics::arm::DEFAULT_HAND_M,
        };
        let r = f64::to_radians;
        let (eb, wb) = model.forward(&[r(30.0), r(20.0), 0.0, r(60.0)]);
        (anchor, [s, b.rotation * eb + s, b.rotation * wb + s])
    }

    /// The angles of the arm with the torso points moved by `dt` (other shoulder, neck,
    /// mid-hip).
    fn angles_with(
        anchor: &TorsoAnchor,
        j: &[Vector3<f64>; 3],
        dt: &[Vector3<f64>; 3],
    ) -> [f64; 4] {
        let mut p = anchor.points;
        p.l_shoulder = p.l_shoulder.map(|v| v + dt[0]);
        p.neck = p.neck.map(|v| v + dt[1]);
        p.mid_hip = p.mid_hip.map(|v| v + dt[2]);
        let b = TorsoFrame::new(&p, Side::Right, &anchor.up).unwrap();
        let a = ArmAngles::from_keypoints(
            &Vector3::zeros(),
            &b.to_torso(&j[1]),
            &b.to_torso(&j[2]),
            Side::Right,
            None,
        )
        .unwrap();
        a.q
    }

    #[test]
    fn a_points_noise_follows_its_pixel_jitter_through_the_lifting_and_the_stereo_model() {
        let cam = camera();
        // A surface sloping away to the right: z = 2 + 0.5·x (m).
        let lift = |px: [f64; 2]| {
            let (x, y) = ((px[0] - 320.0) / 600.0, (px[1] - 240.0) / 600.0);
            let z = 2.0 / (1.0 - 0.5 * x);
            Some(Vector3::new(x * z, y * z, z))
        };
        let p = lift([320.0, 240.0]).unwrap();
        let n = TorsoPointNoise::from_lifting(&cam, [320.0, 240.0], &p, 25, lift);
        // 0.4 % of 480 px = 1.92 px at f = 600 px and 2 m: 6.4 mm across, and along u the
        // slope adds half of it in depth.
        assert!((n.axes[0].x - 0.0064).abs() < 1e-4, "{:?}", n.axes[0]);
        assert!((n.axes[0].z - 0.0032).abs() < 1e-4, "{:?}", n.axes[0]);
        assert!((n.axes[1].y - 0.0064).abs() < 1e-4 && n.axes[1].z.abs() < 1e-9);
        // 4·0.08/(600·0.05) = 10.7 mm per pixel; the median of 25 pixels: 2.7 mm.
        assert!((n.axes[2].z - 4.0 * 0.08 / 30.0 * 1.2533 / 5.0).abs() < 1e-9);
        // Where the shifted pixels cannot be lifted: the shift at constant depth.
        let n = TorsoPointNoise::from_lifting(&cam, [320.0, 240.0], &p, 0, |_| None);
        assert!((n.axes[0] - Vector3::new(0.0064, 0.0, 0.0)).norm() < 1e-9);
        assert_eq!(n.axes[2], Vector3::zeros());
    }

    /// Against the spread of the angles over random draws of the torso points' noise
    /// (Monte Carlo through the frame and angle code directly, not through `params_of`).
    #[test]
    fn the_added_covariance_matches_the_spread_over_noise_draws() {
        let (anchor, joints) = subject();
        // Each point moved 6 mm sideways and up, the shoulders also 10 mm in depth.
        let point = |along: f64| TorsoPointNoise {
            axes: [
                Vector3::new(0.006, 0.0, 0.0),
                Vector3::new(0.0, 0.006, 0.0),
                Vector3::new(0.0, 0.0, along),
            ],
        };
        let noise = TorsoNoise {
            other_shoulder: Some(point(0.01)),
            neck: Some(point(0.01)),
            mid_hip: Some(point(0.0)),
        };
        let cov = angle_covariance(&anchor, &joints, &noise);
        let mut rng = crate::synth::noise::Rng::new(5);
        let q0 = angles_with(&anchor, &joints, &[Vector3::zeros(); 3]);
        let draws = 4000;
        let mut sum = [[0.0; 4]; 4];
        for _ in 0..draws {
            let mut dt = [Vector3::zeros(); 3];
            for (k, d) in dt.iter_mut().enumerate() {
                let n = [noise.other_shoulder, noise.neck, noise.mid_hip][k].unwrap();
                *d = n.axes.iter().map(|a| a * rng.normal()).sum();
            }
            let q = angles_with(&anchor, &joints, &dt);
            for i in 0..4 {
                for j in 0..4 {
                    sum[i][j] += (q[i] - q0[i]) * (q[j] - q0[j]) / draws as f64;
                }
            }
        }
        for i in [0, 1] {
            let (got, want) = (cov[i][i].sqrt(), sum[i][i].sqrt());
            assert!(
                (got / want - 1.0).abs() < 0.1,
                "q{}: σ {:.4}° propagated, {:.4}° over draws",
                i + 1,
                got.to_degrees(),
                want.to_degrees()
            );
        }
        // The elbow's flexion is the angle between the segments: B does not enter it.
        assert!(cov[3][3].sqrt() < 1e-9 && sum[3][3].sqrt() < 1e-9);
        // The other shoulder's height rolls B: abduction moves by about its share of the
        // shoulder line (6 mm over 36 cm: 1°), not by nothing.
        assert!(
            cov[0][0].sqrt().to_degrees() > 0.5,
            "{}",
            cov[0][0].sqrt().to_degrees()
        );
    }

    #[test]
    fn missing_points_or_no_noise_add_nothing() {
        let (anchor, joints) = subject();
        assert_eq!(
            angle_covariance(&anchor, &joints, &TorsoNoise::default()),
            [[0.0; 4]; 4]
        );
        let mut a = anchor;
        a.points.l_shoulder = None;
        let noise = TorsoNoise {
            other_shoulder: Some(TorsoPointNoise {
                axes: [Vector3::new(0.01, 0.01, 0.01); 3],
            }),
            ..Default::default()
        };
        assert_eq!(angle_covariance(&a, &joints, &noise), [[0.0; 4]; 4]);
    }
}
