//! World up: the direction of gravity in the colour camera frame, which the torso and
//! assessment frames are built from (docs/CONVENTIONS.md, "Frames").
//!
//! With an accelerometer in the capture, up is its mean specific force over the first second
//! (at rest it points up), rotated from the depth/IMU axes into the colour camera; without
//! one the camera is taken as upright (up = −y). The estimator decides once, within the first
//! second or 30 frames, and keeps no samples after that.

use nalgebra::Vector3;
use serde::Serialize;
use thiserror::Error;
use tracing::warn;

use crate::camera::Extrinsics;
use crate::record::WorldUpSource;

/// Where the world's up direction comes from (`--world-up`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WorldUp {
    /// Accelerometer when the capture has one, else the camera is assumed upright.
    Auto,
    /// The camera is upright: up = −y of the colour camera.
    CameraUpright,
    /// The recorded accelerometer, averaged over the capture's first second.
    Accelerometer,
    /// Given in the colour camera frame.
    Vector([f64; 3]),
}

/// Up when the camera is upright: −y of the colour camera.
pub const CAMERA_UP: Vector3<f64> = Vector3::new(0.0, -1.0, 0.0);

/// Accelerometer samples averaged for up (ms from the first).
const WINDOW_MS: f64 = 1000.0;
/// Frames after which up is decided even if the samples span less than [`WINDOW_MS`].
const DECIDE_BY_FRAME: u64 = 30;

/// `--world-up accelerometer` on a capture without one.
#[derive(Debug, Clone, Error, PartialEq, Eq)]
#[error("--world-up accelerometer: the capture has no accelerometer stream")]
pub struct NoAccelerometer;

/// Decides world up from the frames of a session, in order.
#[derive(Debug, Clone)]
pub struct WorldUpEstimator {
    mode: WorldUp,
    depth_to_color: Extrinsics,
    decided: Option<(Vector3<f64>, WorldUpSource)>,
    /// Accelerometer samples `(ms, xyz)` until up is decided.
    samples: Vec<(f64, [f32; 3])>,
    frames: u64,
}

impl WorldUpEstimator {
    /// An estimator for `mode`; `depth_to_color` rotates accelerometer (depth) axes into colour.
    pub fn new(mode: WorldUp, depth_to_color: Extrinsics) -> Self {
        let decided = match mode {
            WorldUp::CameraUpright => Some((CAMERA_UP, WorldUpSource::CameraUpright)),
            WorldUp::Vector(v) => Some((Vector3::from(v).normalize(), WorldUpSource::Given)),
            WorldUp::Auto | WorldUp::Accelerometer => None,
        };
        WorldUpEstimator {
            mode,
            depth_to_color,
            decided,
            samples: Vec::new(),
            frames: 0,
        }
    }

    /// Up for the next frame, given that frame's accelerometer samples `(ms, xyz)` (read only
    /// until up is decided). Until then this is the upright camera's.
    pub fn next_frame(
        &mut self,
        accel: impl IntoIterator<Item = (f64, [f32; 3])>,
    ) -> Result<Vector3<f64>, NoAccelerometer> {
        self.frames += 1;
        if self.decided.is_none() {
            self.decide(accel)?;
        }
        Ok(self.decided.map_or(CAMERA_UP, |d| d.0))
    }

    fn decide(
        &mut self,
        accel: impl IntoIterator<Item = (f64, [f32; 3])>,
    ) -> Result<(), NoAccelerometer> {
        let before = self.samples.len();
        self.samples.extend(accel);
        let none_this_frame = self.samples.len() == before;
        let have = !self.samples.is_empty();
        let span = self.samples.last().map_or(0.0, |l| l.0 - self.samples[0].0);
        match (self.mode, have) {
            (WorldUp::Accelerometer | WorldUp::Auto, true)
                if span >= WINDOW_MS || self.frames >= DECIDE_BY_FRAME =>
            {
                self.decided = Some(match accel_up(&self.samples, &self.depth_to_color) {
                    Some(u) => (u, WorldUpSource::Accelerometer),
                    None => {
                        warn!("the accelerometer reads zero: the camera is taken as upright");
                        (CAMERA_UP, WorldUpSource::CameraUpright)
                    }
                });
                self.samples = Vec::new();
            }
            (WorldUp::Auto, false) if self.frames > 1 || none_this_frame => {
                self.decided = Some((CAMERA_UP, WorldUpSource::CameraUpright));
            }
            (WorldUp::Accelerometer, false) if self.frames > 1 => return Err(NoAccelerometer),
            _ => {}
        }
        Ok(())
    }

    /// Where up came from; the upright camera when it was never decided (a session of one
    /// frame, or none).
    pub fn source(&self) -> WorldUpSource {
        self.decided.map_or(WorldUpSource::CameraUpright, |d| d.1)
    }
}

/// Up in the colour frame: the mean specific force of the first [`WINDOW_MS`], rotated from the
/// depth/IMU axes into the colour camera.
fn accel_up(samples: &[(f64, [f32; 3])], depth_to_color: &Extrinsics) -> Option<Vector3<f64>> {
    let t0 = samples.first()?.0;
    let mut sum = Vector3::zeros();
    let mut n = 0;
    for (_, a) in samples.iter().filter(|(t, _)| *t - t0 <= WINDOW_MS) {
        sum += Vector3::new(a[0] as f64, a[1] as f64, a[2] as f64);
        n += 1;
    }
    if n == 0 || sum.norm() < 1e-6 {
        return None;
    }
    Some((depth_to_color.rotation_matrix() * (sum / n as f64)).normalize())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn identity() -> Extrinsics {
        Extrinsics {
            rotation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            translation: [0.0; 3],
        }
    }

    /// A camera pitched by `pitch` rad about x at rest: the specific force is up, +g.
    fn at_rest(pitch: f64) -> [f32; 3] {
        let up = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), pitch) * CAMERA_UP;
        (up * 9.81).map(|v| v as f32).into()
    }

    #[test]
    fn accelerometer_up_is_the_mean_of_the_first_second() {
        let mut est = WorldUpEstimator::new(WorldUp::Auto, identity());
        let pitch = 0.15;
        let mut up = CAMERA_UP;
        // 30 fps frames with 200 Hz samples: undecided (upright) until the 30th frame, which
        // comes a little before a whole second of samples.
        for f in 0..40u64 {
            let t = f as f64 * 33.3;
            let s: Vec<_> = (0..7)
                .map(|k| (t + k as f64 * 5.0, at_rest(pitch)))
                .collect();
            up = est.next_frame(s.iter().copied()).unwrap();
            assert_eq!(up == CAMERA_UP, f + 1 < DECIDE_BY_FRAME, "frame {f}: {up}");
        }
        let truth = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), pitch) * CAMERA_UP;
        assert!((up - truth).norm() < 1e-6, "{up} vs {truth}");
        assert_eq!(est.source(), WorldUpSource::Accelerometer);
        assert!(est.samples.is_empty(), "samples are dropped once decided");
    }

    #[test]
    fn accelerometer_axes_are_rotated_into_colour() {
        // Depth axes turned 90° about z from colour (column-major, as librealsense stores it).
        let e = Extrinsics {
            rotation: [0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            translation: [0.0; 3],
        };
        let mut est = WorldUpEstimator::new(WorldUp::Accelerometer, e);
        let s: Vec<_> = (0..300)
            .map(|k| (k as f64 * 5.0, [9.81f32, 0.0, 0.0]))
            .collect();
        let up = est.next_frame(s.iter().copied()).unwrap();
        // R·(1,0,0) = first column = (0,1,0).
        assert!((up - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-9, "{up}");
    }

    #[test]
    fn without_an_accelerometer() {
        let mut auto = WorldUpEstimator::new(WorldUp::Auto, identity());
        assert_eq!(auto.next_frame([]).unwrap(), CAMERA_UP);
        assert_eq!(auto.source(), WorldUpSource::CameraUpright);
        let mut accel = WorldUpEstimator::new(WorldUp::Accelerometer, identity());
        assert_eq!(
            accel.next_frame([]),
            Ok(CAMERA_UP),
            "the first frame may lack samples"
        );
        assert_eq!(accel.next_frame([]), Err(NoAccelerometer));
    }

    #[test]
    fn zero_readings_and_given_up() {
        let mut est = WorldUpEstimator::new(WorldUp::Auto, identity());
        let s: Vec<_> = (0..300).map(|k| (k as f64 * 5.0, [0.0f32; 3])).collect();
        assert_eq!(est.next_frame(s.iter().copied()).unwrap(), CAMERA_UP);
        assert_eq!(est.source(), WorldUpSource::CameraUpright);
        let mut given = WorldUpEstimator::new(WorldUp::Vector([0.0, 0.0, 2.0]), identity());
        assert_eq!(given.next_frame([]).unwrap(), Vector3::new(0.0, 0.0, 1.0));
        assert_eq!(given.source(), WorldUpSource::Given);
    }
}
