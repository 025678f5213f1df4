//! The frame types every source yields.
//!
//! Depth stays in raw sensor units with its scale (metres per unit, `f32` as the SDK stores
//! it), because the SDK computes metres as `raw as f32 * scale` in single precision and
//! alignment works on raw values; [`DepthImage::meters`] gives the SDK's value. Calibration is
//! shared between frames behind an [`Arc`] since it is constant for a capture.

use std::sync::Arc;

use serde::Serialize;

use crate::camera::{Extrinsics, Intrinsics};

/// An 8-bit RGB image, row-major, 3 bytes per pixel, no padding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width * height * 3` bytes, R G B.
    pub data: Vec<u8>,
}

/// A 16-bit depth image in raw units, row-major, no padding.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width * height` raw values; 0 = no depth.
    pub data: Vec<u16>,
    /// Metres per raw unit (the SDK's `Depth_Units`, a float32).
    pub scale: f32,
}

impl RgbImage {
    /// An image of this size whose pixels were not decoded (a frame only accounted for).
    pub fn without_pixels(width: u32, height: u32) -> Self {
        RgbImage {
            width,
            height,
            data: Vec::new(),
        }
    }
}

impl DepthImage {
    /// A depth image of this size and scale whose values were not decoded.
    pub fn without_pixels(width: u32, height: u32, scale: f32) -> Self {
        DepthImage {
            width,
            height,
            data: Vec::new(),
            scale,
        }
    }

    /// Depth at pixel `(x, y)` in metres as the SDK computes it (`raw * scale` in `f32`);
    /// `None` outside the image, `Some(0.0)` where there is no depth.
    pub fn meters(&self, x: u32, y: u32) -> Option<f32> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let raw = self.data[y as usize * self.width as usize + x as usize];
        Some(f32::from(raw) * self.scale)
    }

    /// Little-endian bytes of the raw values (what recordings store; used for hashing).
    pub fn to_le_bytes(&self) -> Vec<u8> {
        self.data.iter().flat_map(|v| v.to_le_bytes()).collect()
    }
}

/// Calibration of a colour + depth pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    /// Colour camera intrinsics.
    pub color: Intrinsics,
    /// Depth camera intrinsics (equal to `color` when depth is already aligned).
    pub depth: Intrinsics,
    /// Depth → colour extrinsic (`p_color = R p_depth + t`).
    pub depth_to_color: Extrinsics,
    /// True when the depth image is already registered to the colour camera.
    pub depth_aligned_to_color: bool,
}

/// One motion sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ImuSample {
    /// SDK timestamp in milliseconds.
    pub timestamp_ms: f64,
    /// Frame number of the motion stream.
    pub frame_number: u64,
    /// Acceleration (m/s²) or angular velocity (rad/s), camera IMU frame.
    pub xyz: [f32; 3],
}

/// A colour frame paired with the depth frame nearest in time.
#[derive(Debug, Clone)]
pub struct RgbdFrame {
    /// Index of this pair in the output sequence (0, 1, 2 …).
    pub index: u64,
    /// Colour image, converted to RGB8.
    pub color: RgbImage,
    /// Depth image in raw units.
    pub depth: DepthImage,
    /// Camera calibration.
    pub calibration: Arc<Calibration>,
    /// Colour timestamp in milliseconds, as the SDK reports (`frame.get_timestamp()`).
    pub color_timestamp_ms: f64,
    /// Depth timestamp in milliseconds.
    pub depth_timestamp_ms: f64,
    /// Colour frame number (per stream).
    pub color_frame_number: u64,
    /// Depth frame number (per stream).
    pub depth_frame_number: u64,
    /// Accelerometer samples since the previous pair, up to this colour timestamp.
    pub accel: Vec<ImuSample>,
    /// Gyroscope samples since the previous pair, up to this colour timestamp.
    pub gyro: Vec<ImuSample>,
    /// False for a frame the source only accounts for (see [`super::Source::decode_only`]):
    /// its images keep their size and depth scale but hold no pixels.
    pub pixels: bool,
    /// When a live source received it (for the latency); `None` for recordings.
    pub arrived: Option<std::time::Instant>,
    /// Set for a frame that was in damaged data: it holds no pixels, its timestamp is
    /// estimated from the frames around the damage, and its frame numbers are those the
    /// damage cost (see [`super::damage`]).
    pub lost: Option<super::damage::LostFrame>,
}

impl RgbdFrame {
    /// Builds frame `index` from a timestamp-paired colour and depth image, taking the motion
    /// samples recorded up to the colour timestamp out of the readers' queues.
    pub(crate) fn from_pair(
        index: u64,
        color: super::pairing::Pending<RgbImage>,
        depth: super::pairing::Pending<DepthImage>,
        calibration: &Arc<Calibration>,
        accel: &mut std::collections::VecDeque<ImuSample>,
        gyro: &mut std::collections::VecDeque<ImuSample>,
    ) -> RgbdFrame {
        let drain_until = |q: &mut std::collections::VecDeque<ImuSample>, t: f64| {
            let n = q.iter().take_while(|s| s.timestamp_ms <= t).count();
            q.drain(..n).collect()
        };
        RgbdFrame {
            index,
            color_timestamp_ms: color.t,
            depth_timestamp_ms: depth.t,
            color_frame_number: color.frame_number,
            depth_frame_number: depth.frame_number,
            accel: drain_until(accel, color.t),
            gyro: drain_until(gyro, color.t),
            pixels: !(color.item.data.is_empty() || depth.item.data.is_empty()),
            color: color.item,
            depth: depth.item,
            calibration: Arc::clone(calibration),
            arrived: None,
            lost: None,
        }
    }
}
