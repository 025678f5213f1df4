//! Intrinsics, distortion models and extrinsics, laid out like `rs2_intrinsics` /
//! `rs2_extrinsics`.
//!
//! The pose algebra ([`Extrinsics::from_ros_transform`], [`Extrinsics::inverse`],
//! [`Extrinsics::relative`]) follows the SDK's playback device: a recording stores, per stream,
//! a `tf` transform from a group's reference point to the stream; the extrinsic between two
//! streams of the same group is `to · from⁻¹`, computed in `f32` with the SDK's summation order,
//! so that the derived depth→colour extrinsic is bit-identical to the one pyrealsense2 reports.

use serde::{Deserialize, Serialize};

use super::CameraError;

/// Lens distortion model, as `rs2_distortion`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistortionModel {
    /// Rectilinear pinhole, no distortion.
    None,
    /// Forward Brown-Conrady (distorts points when projecting); cannot be deprojected exactly.
    ModifiedBrownConrady,
    /// Brown-Conrady whose coefficients undistort; projection applies the polynomial directly.
    InverseBrownConrady,
    /// OpenCV-style Brown-Conrady `[k1, k2, p1, p2, k3]`; deprojection iterates 10 times.
    BrownConrady,
    /// F-theta fisheye with one coefficient (`coeffs[0]` is the field-of-view parameter).
    FTheta,
    /// Four-parameter Kannala-Brandt fisheye `[k1, k2, k3, k4, 0]`.
    KannalaBrandt4,
}

impl DistortionModel {
    /// Parses the names written by librealsense ("Brown Conrady", "Inverse Brown Conrady",
    /// "Modified Brown Conrady", "Ftheta", "Kannala Brandt4", "None"), the `rs2` enum names
    /// ("distortion.brown_conrady") and the ROS names (`plumb_bob`, `rational_polynomial`
    /// → Brown-Conrady, `equidistant` → Kannala-Brandt4). Case, spaces, `_` and `-` are ignored.
    pub fn parse(name: &str) -> Result<Self, CameraError> {
        let base = name.rsplit('.').next().unwrap_or(name);
        let key: String = base
            .chars()
            .filter(|c| !matches!(c, ' ' | '_' | '-'))
            .flat_map(char::to_lowercase)
            .collect();
        Ok(match key.as_str() {
            "none" | "" => Self::None,
            "modifiedbrownconrady" => Self::ModifiedBrownConrady,
            "inversebrownconrady" => Self::InverseBrownConrady,
            "brownconrady" | "plumbbob" | "rationalpolynomial" => Self::BrownConrady,
            "ftheta" => Self::FTheta,
            "kannalabrandt4" | "equidistant" => Self::KannalaBrandt4,
            _ => return Err(CameraError::UnknownDistortion(name.to_string())),
        })
    }

    /// The SDK's display name, as written into ROS1 recordings.
    pub fn sdk_name(self) -> &'static str {
        match self {
            Self::None => "None",
            Self::ModifiedBrownConrady => "Modified Brown Conrady",
            Self::InverseBrownConrady => "Inverse Brown Conrady",
            Self::BrownConrady => "Brown Conrady",
            Self::FTheta => "Ftheta",
            Self::KannalaBrandt4 => "Kannala Brandt4",
        }
    }
}

impl std::fmt::Display for DistortionModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.sdk_name())
    }
}

/// Pinhole intrinsics plus distortion, as `rs2_intrinsics`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, in pixels.
    pub fx: f32,
    /// Focal length along y, in pixels.
    pub fy: f32,
    /// Principal point x, in pixels (pixel centres at integers).
    pub ppx: f32,
    /// Principal point y, in pixels.
    pub ppy: f32,
    /// Distortion model.
    pub model: DistortionModel,
    /// Distortion coefficients, meaning depends on `model`.
    pub coeffs: [f32; 5],
}

impl Intrinsics {
    /// An ideal camera: focal length `f` (px) in both directions, the principal point at the
    /// image centre, no distortion.
    pub fn pinhole(width: u32, height: u32, f: f32) -> Self {
        Intrinsics {
            width,
            height,
            fx: f,
            fy: f,
            ppx: width as f32 / 2.0,
            ppy: height as f32 / 2.0,
            model: DistortionModel::None,
            coeffs: [0.0; 5],
        }
    }

    /// Number of pixels, `width * height`.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Horizontal and vertical field of view in degrees, as `rs2_fov`.
    pub fn fov_deg(&self) -> [f32; 2] {
        let cx = self.ppx + 0.5;
        let cy = self.ppy + 0.5;
        [
            (cx.atan2(self.fx) + (self.width as f32 - cx).atan2(self.fx)) * 57.295_78_f32,
            (cy.atan2(self.fy) + (self.height as f32 - cy).atan2(self.fy)) * 57.295_78_f32,
        ]
    }

    /// True when all five coefficients are below `f32::EPSILON` in magnitude (the SDK then
    /// skips the undistortion loop).
    pub fn distortion_is_zero(&self) -> bool {
        self.coeffs.iter().all(|c| c.abs() < f32::EPSILON)
    }
}

/// Rigid transform between two camera frames, as `rs2_extrinsics`:
/// `p_to = R · p_from + t`, with `R` stored column-major.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Extrinsics {
    /// Rotation, column-major (`rotation[3*j + i]` is row `i`, column `j`).
    pub rotation: [f32; 9],
    /// Translation in metres.
    pub translation: [f32; 3],
}

impl Default for Extrinsics {
    fn default() -> Self {
        Self::identity()
    }
}

impl Extrinsics {
    /// The rotation as a matrix (f64; `rotation` is column-major, as librealsense stores it).
    pub fn rotation_matrix(&self) -> nalgebra::Matrix3<f64> {
        nalgebra::Matrix3::from_column_slice(&self.rotation.map(|v| v as f64))
    }

    /// The translation (m, f64).
    pub fn translation_vector(&self) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::from(self.translation.map(|v| v as f64))
    }

    /// The identity transform.
    pub const fn identity() -> Self {
        Self {
            rotation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            translation: [0.0; 3],
        }
    }

    /// Builds the extrinsic from a `geometry_msgs/Transform` as librealsense writes it
    /// (quaternion `x, y, z, w` in `f64`; the SDK negates `w` on write, which is the same
    /// rotation as the conventional reading used here since `q` and `-q` coincide).
    /// The matrix entries are evaluated in `f64` and rounded to `f32`, like the SDK.
    pub fn from_ros_transform(translation: [f64; 3], q: [f64; 4]) -> Self {
        let [x, y, z, w] = q;
        let m = [
            1.0 - 2.0 * y * y - 2.0 * z * z,
            2.0 * x * y + 2.0 * z * w,
            2.0 * x * z - 2.0 * y * w,
            2.0 * x * y - 2.0 * z * w,
            1.0 - 2.0 * x * x - 2.0 * z * z,
            2.0 * y * z + 2.0 * x * w,
            2.0 * x * z + 2.0 * y * w,
            2.0 * y * z - 2.0 * x * w,
            1.0 - 2.0 * x * x - 2.0 * y * y,
        ];
        Self {
            rotation: m.map(|v| v as f32),
            translation: translation.map(|v| v as f32),
        }
    }

    /// Row-major 3×3 rotation (for callers that think in `R[i][j]`).
    pub fn rotation_row_major(&self) -> [[f32; 3]; 3] {
        let r = &self.rotation;
        [[r[0], r[3], r[6]], [r[1], r[4], r[7]], [r[2], r[5], r[8]]]
    }

    /// `R · v` with the SDK's summation order `(c0·v0 + c1·v1) + c2·v2`.
    fn rotate(&self, v: [f32; 3]) -> [f32; 3] {
        let r = &self.rotation;
        [
            r[0] * v[0] + r[3] * v[1] + r[6] * v[2],
            r[1] * v[0] + r[4] * v[1] + r[7] * v[2],
            r[2] * v[0] + r[5] * v[1] + r[8] * v[2],
        ]
    }

    /// The inverse transform `(Rᵀ, −Rᵀ t)`, in `f32`.
    pub fn inverse(&self) -> Self {
        let r = &self.rotation;
        let rt = Self {
            rotation: [r[0], r[3], r[6], r[1], r[4], r[7], r[2], r[5], r[8]],
            translation: [0.0; 3],
        };
        let t = rt.rotate(self.translation).map(|v| -v);
        Self {
            rotation: rt.rotation,
            translation: t,
        }
    }

    /// Composition `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Self) -> Self {
        let col = |j: usize| {
            self.rotate([
                other.rotation[3 * j],
                other.rotation[3 * j + 1],
                other.rotation[3 * j + 2],
            ])
        };
        let (c0, c1, c2) = (col(0), col(1), col(2));
        let rt = self.rotate(other.translation);
        Self {
            rotation: [
                c0[0], c0[1], c0[2], c1[0], c1[1], c1[2], c2[0], c2[1], c2[2],
            ],
            translation: [
                rt[0] + self.translation[0],
                rt[1] + self.translation[1],
                rt[2] + self.translation[2],
            ],
        }
    }

    /// Extrinsic from stream A to stream B when both are given relative to a common reference
    /// (`ref_to_a`, `ref_to_b`): `ref_to_b ∘ ref_to_a⁻¹`, as the SDK's playback device computes.
    pub fn relative(ref_to_a: &Self, ref_to_b: &Self) -> Self {
        ref_to_b.compose(&ref_to_a.inverse())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_sdk_and_ros_names() {
        assert_eq!(
            DistortionModel::parse("Inverse Brown Conrady"),
            Ok(DistortionModel::InverseBrownConrady)
        );
        assert_eq!(
            DistortionModel::parse("distortion.kannala_brandt4"),
            Ok(DistortionModel::KannalaBrandt4)
        );
        assert_eq!(
            DistortionModel::parse("plumb_bob"),
            Ok(DistortionModel::BrownConrady)
        );
        assert_eq!(
            DistortionModel::parse("F-Theta"),
            Ok(DistortionModel::FTheta)
        );
        assert!(DistortionModel::parse("fisheye624").is_err());
        for m in [
            DistortionModel::None,
            DistortionModel::ModifiedBrownConrady,
            DistortionModel::InverseBrownConrady,
            DistortionModel::BrownConrady,
            DistortionModel::FTheta,
            DistortionModel::KannalaBrandt4,
        ] {
            assert_eq!(DistortionModel::parse(m.sdk_name()), Ok(m));
        }
    }

    #[test]
    fn identity_quaternion_with_negated_w_is_identity() {
        let e = Extrinsics::from_ros_transform([0.015, 0.0, 0.0], [0.0, 0.0, 0.0, -1.0]);
        assert_eq!(e.rotation, Extrinsics::identity().rotation);
        assert_eq!(e.translation, [0.015_f32, 0.0, 0.0]);
    }

    #[test]
    fn rotation_about_y_matches_closed_form() {
        // 2 degrees about +y: q = (0, sin 1°, 0, cos 1°); stored negated as the SDK does.
        let h = 1.0_f64.to_radians();
        let e = Extrinsics::from_ros_transform([0.0; 3], [0.0, -h.sin(), 0.0, -h.cos()]);
        let a = 2.0_f64.to_radians();
        let r = e.rotation_row_major();
        assert!((r[0][0] as f64 - a.cos()).abs() < 1e-7);
        assert!((r[0][2] as f64 - a.sin()).abs() < 1e-7);
        assert!((r[2][0] as f64 + a.sin()).abs() < 1e-7);
        assert_eq!(r[1][1], 1.0);
    }

    #[test]
    fn inverse_composes_to_identity() {
        let h = 0.3_f64;
        let e = Extrinsics::from_ros_transform(
            [0.015, -0.002, 0.001],
            [0.6 * h.sin(), 0.8 * h.sin(), 0.0, h.cos()],
        );
        let i = e.compose(&e.inverse());
        for (a, b) in i.rotation.iter().zip(Extrinsics::identity().rotation) {
            assert!((a - b).abs() < 1e-6);
        }
        for t in i.translation {
            assert!(t.abs() < 1e-7);
        }
        let rel = Extrinsics::relative(&Extrinsics::identity(), &e);
        assert_eq!(rel.rotation, e.rotation);
    }

    #[test]
    fn fov_of_symmetric_camera() {
        let k = Intrinsics {
            width: 640,
            height: 480,
            fx: 320.0,
            fy: 240.0,
            ppx: 319.5,
            ppy: 239.5,
            model: DistortionModel::None,
            coeffs: [0.0; 5],
        };
        let fov = k.fov_deg();
        assert!((fov[0] - 90.0).abs() < 1e-3, "{fov:?}");
        assert!((fov[1] - 90.0).abs() < 1e-3, "{fov:?}");
    }
}
