//! Projection, deprojection and rigid transforms, reproducing librealsense's `rsutil` functions.
//!
//! Each function follows the SDK's expression order in `f32` (C evaluates `float` expressions in
//! single precision on x86-64 without FMA contraction, and Rust neither contracts nor reorders),
//! and switches to `f64` exactly where the C code calls the `double` `tan`/`atan`. The result is
//! bit-identical to pyrealsense2 on the same inputs, which the fixture tests check.
//!
//! Deprojection of [`DistortionModel::ModifiedBrownConrady`] is undefined in the SDK (an
//! `assert`, compiled out in release builds, which then fall through to the pinhole model); we
//! do the same fall-through rather than fail, and document it here. Likewise the SDK's F-theta
//! deprojection is not the exact inverse of its projection; we keep the SDK's formulas.

use super::intrinsics::{DistortionModel, Extrinsics, Intrinsics};

/// Projects a 3D point (metres, camera frame) with the pinhole part of `intr` only, in f64
/// (librealsense's pixel convention, distortion ignored): for undistorted cameras and where
/// derivatives are taken.
pub fn project_pinhole(intr: &Intrinsics, p: &nalgebra::Vector3<f64>) -> [f64; 2] {
    [
        f64::from(intr.fx) * p.x / p.z + f64::from(intr.ppx),
        f64::from(intr.fy) * p.y / p.z + f64::from(intr.ppy),
    ]
}

/// Projects a 3D point (metres, camera frame) to a pixel, as `rs2_project_point_to_pixel`.
///
/// A point with `z == 0` yields non-finite coordinates, as in the SDK.
pub fn project_point_to_pixel(intr: &Intrinsics, point: [f32; 3]) -> [f32; 2] {
    let c = &intr.coeffs;
    let mut x = point[0] / point[2];
    let mut y = point[1] / point[2];
    match intr.model {
        DistortionModel::ModifiedBrownConrady | DistortionModel::InverseBrownConrady => {
            let r2 = x * x + y * y;
            let f = 1.0 + c[0] * r2 + c[1] * r2 * r2 + c[4] * r2 * r2 * r2;
            x *= f;
            y *= f;
            let dx = x + 2.0 * c[2] * x * y + c[3] * (r2 + 2.0 * x * x);
            let dy = y + 2.0 * c[3] * x * y + c[2] * (r2 + 2.0 * y * y);
            x = dx;
            y = dy;
        }
        DistortionModel::BrownConrady => {
            let r2 = x * x + y * y;
            let f = 1.0 + c[0] * r2 + c[1] * r2 * r2 + c[4] * r2 * r2 * r2;
            let xf = x * f;
            let yf = y * f;
            let dx = xf + 2.0 * c[2] * x * y + c[3] * (r2 + 2.0 * x * x);
            let dy = yf + 2.0 * c[3] * x * y + c[2] * (r2 + 2.0 * y * y);
            x = dx;
            y = dy;
        }
        DistortionModel::FTheta => {
            let r = (x * x + y * y).sqrt().max(f32::EPSILON);
            let half_tan = f64::from(c[0] / 2.0).tan();
            let rd = (f64::from(1.0 / c[0]) * (f64::from(2.0 * r) * half_tan).atan()) as f32;
            x *= rd / r;
            y *= rd / r;
        }
        DistortionModel::KannalaBrandt4 => {
            let r = (x * x + y * y).sqrt().max(f32::EPSILON);
            let theta = f64::from(r).atan() as f32;
            let theta2 = theta * theta;
            let series = 1.0 + theta2 * (c[0] + theta2 * (c[1] + theta2 * (c[2] + theta2 * c[3])));
            let rd = theta * series;
            x *= rd / r;
            y *= rd / r;
        }
        DistortionModel::None => {}
    }
    [x * intr.fx + intr.ppx, y * intr.fy + intr.ppy]
}

/// Deprojects a pixel with its depth (metres along z) to a 3D point, as
/// `rs2_deproject_pixel_to_point`.
pub fn deproject_pixel_to_point(intr: &Intrinsics, pixel: [f32; 2], depth: f32) -> [f32; 3] {
    let c = &intr.coeffs;
    let mut x = (pixel[0] - intr.ppx) / intr.fx;
    let mut y = (pixel[1] - intr.ppy) / intr.fy;
    let xo = x;
    let yo = y;
    if !intr.distortion_is_zero() {
        match intr.model {
            DistortionModel::InverseBrownConrady => {
                for _ in 0..10 {
                    let r2 = x * x + y * y;
                    let icdist = 1.0 / (1.0 + ((c[4] * r2 + c[1]) * r2 + c[0]) * r2);
                    let xq = x / icdist;
                    let yq = y / icdist;
                    let delta_x = 2.0 * c[2] * xq * yq + c[3] * (r2 + 2.0 * xq * xq);
                    let delta_y = 2.0 * c[3] * xq * yq + c[2] * (r2 + 2.0 * yq * yq);
                    x = (xo - delta_x) * icdist;
                    y = (yo - delta_y) * icdist;
                }
            }
            DistortionModel::BrownConrady => {
                for _ in 0..10 {
                    let r2 = x * x + y * y;
                    let icdist = 1.0 / (1.0 + ((c[4] * r2 + c[1]) * r2 + c[0]) * r2);
                    let delta_x = 2.0 * c[2] * x * y + c[3] * (r2 + 2.0 * x * x);
                    let delta_y = 2.0 * c[3] * x * y + c[2] * (r2 + 2.0 * y * y);
                    x = (xo - delta_x) * icdist;
                    y = (yo - delta_y) * icdist;
                }
            }
            _ => {}
        }
    }
    match intr.model {
        DistortionModel::KannalaBrandt4 => {
            let rd = (x * x + y * y).sqrt().max(f32::EPSILON);
            let mut theta = rd;
            let mut theta2 = rd * rd;
            for _ in 0..4 {
                let f = theta
                    * (1.0 + theta2 * (c[0] + theta2 * (c[1] + theta2 * (c[2] + theta2 * c[3]))))
                    - rd;
                if f.abs() < f32::EPSILON {
                    break;
                }
                let df = 1.0
                    + theta2
                        * (3.0 * c[0]
                            + theta2 * (5.0 * c[1] + theta2 * (7.0 * c[2] + 9.0 * theta2 * c[3])));
                theta -= f / df;
                theta2 = theta * theta;
            }
            let r = f64::from(theta).tan() as f32;
            x *= r / rd;
            y *= r / rd;
        }
        DistortionModel::FTheta => {
            let rd = (x * x + y * y).sqrt().max(f32::EPSILON);
            let r = if c[0].abs() < f32::EPSILON {
                0.0
            } else {
                (f64::from(c[0] * rd).tan() / (2.0 * f64::from(c[0] / 2.0).tan()).atan()) as f32
            };
            x *= r / rd;
            y *= r / rd;
        }
        _ => {}
    }
    [depth * x, depth * y, depth]
}

/// Applies an extrinsic to a point, as `rs2_transform_point_to_point`.
pub fn transform_point_to_point(extr: &Extrinsics, p: [f32; 3]) -> [f32; 3] {
    let r = &extr.rotation;
    let t = &extr.translation;
    [
        r[0] * p[0] + r[3] * p[1] + r[6] * p[2] + t[0],
        r[1] * p[0] + r[4] * p[1] + r[7] * p[2] + t[1],
        r[2] * p[0] + r[5] * p[1] + r[8] * p[2] + t[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn intr(model: DistortionModel, coeffs: [f32; 5]) -> Intrinsics {
        Intrinsics {
            width: 640,
            height: 480,
            fx: 600.0,
            fy: 601.5,
            ppx: 321.25,
            ppy: 239.75,
            model,
            coeffs,
        }
    }

    #[test]
    fn pinhole_closed_form() {
        let k = intr(DistortionModel::None, [0.0; 5]);
        let p = deproject_pixel_to_point(&k, [421.25, 139.5], 2.0);
        // x = (421.25 - 321.25) / 600 * 2, y = (139.5 - 239.75) / 601.5 * 2
        assert!((p[0] - 100.0 / 600.0 * 2.0).abs() < 1e-7);
        assert!((p[1] - (-100.25 / 601.5 * 2.0)).abs() < 1e-7);
        assert_eq!(p[2], 2.0);
        let px = project_point_to_pixel(&k, p);
        assert!((px[0] - 421.25).abs() < 1e-4 && (px[1] - 139.5).abs() < 1e-4);
    }

    #[test]
    fn brown_conrady_roundtrip_and_inverse_pair() {
        // Brown-Conrady: project distorts, deproject iterates back.
        let coeffs = [0.05, -0.1, 0.001, -0.0005, 0.02];
        let k = intr(DistortionModel::BrownConrady, coeffs);
        for &(u, v) in &[
            (10.0, 20.0),
            (320.0, 240.0),
            (600.0, 450.0),
            (100.5, 400.25),
        ] {
            let p = deproject_pixel_to_point(&k, [u, v], 1.3);
            let q = project_point_to_pixel(&k, p);
            assert!(
                (q[0] - u).abs() < 1e-3 && (q[1] - v).abs() < 1e-3,
                "{u},{v} → {q:?}"
            );
        }
        // Inverse Brown-Conrady with small coefficients: deprojection undoes projection.
        let k = intr(
            DistortionModel::InverseBrownConrady,
            [0.01, -0.005, 0.0, 0.0, 0.0],
        );
        let p = [0.2_f32, -0.1, 1.0];
        let px = project_point_to_pixel(&k, p);
        let back = deproject_pixel_to_point(&k, px, 1.0);
        assert!(
            (back[0] - 0.2).abs() < 1e-5 && (back[1] + 0.1).abs() < 1e-5,
            "{back:?}"
        );
    }

    #[test]
    fn kannala_brandt_closed_form_and_roundtrip() {
        // With zero coefficients KB4 is the equidistant model: r_d = atan(r).
        let k = intr(DistortionModel::KannalaBrandt4, [0.0; 5]);
        let p = [0.5_f32, 0.0, 1.0];
        let px = project_point_to_pixel(&k, p);
        let expect = 0.5_f64.atan() * 600.0 + 321.25;
        assert!((px[0] as f64 - expect).abs() < 1e-3, "{px:?} vs {expect}");
        let k = intr(
            DistortionModel::KannalaBrandt4,
            [-0.01, 0.03, -0.02, 0.004, 0.0],
        );
        for &(x, y) in &[(0.3_f32, -0.2_f32), (0.9, 0.7), (0.0, 0.0), (-0.6, 0.1)] {
            let px = project_point_to_pixel(&k, [x, y, 1.0]);
            let b = deproject_pixel_to_point(&k, px, 1.0);
            assert!(
                (b[0] - x).abs() < 1e-4 && (b[1] - y).abs() < 1e-4,
                "{x},{y} → {b:?}"
            );
        }
    }

    #[test]
    fn ftheta_closed_forms() {
        // Projection: r_d = atan(2 r tan(w/2)) / w. The SDK's deprojection uses
        // r = tan(w r_d) / atan(2 tan(w/2)), which is *not* the inverse of its projection
        // (the exact inverse divides by 2 tan(w/2)); we reproduce the SDK, quirk included.
        let w = 0.9_f32;
        let k = intr(DistortionModel::FTheta, [w, 0.0, 0.0, 0.0, 0.0]);
        let px = project_point_to_pixel(&k, [0.4, 0.0, 1.0]);
        let rd = (1.0 / w as f64) * (2.0 * 0.4 * (w as f64 / 2.0).tan()).atan();
        assert!((px[0] as f64 - (rd * 600.0 + 321.25)).abs() < 1e-3);
        let b = deproject_pixel_to_point(&k, [321.25 + 0.3 * 600.0, 239.75], 1.0);
        let r = (w as f64 * 0.3).tan() / (2.0 * (w as f64 / 2.0).tan()).atan();
        assert!(
            (b[0] as f64 - r).abs() < 1e-6 && b[1].abs() < 1e-7,
            "{b:?} vs {r}"
        );
    }

    #[test]
    fn modified_brown_conrady_deprojects_as_pinhole() {
        let k = intr(
            DistortionModel::ModifiedBrownConrady,
            [0.1, 0.0, 0.0, 0.0, 0.0],
        );
        let p = deproject_pixel_to_point(&k, [921.25, 239.75], 1.0);
        assert_eq!(p, [1.0, 0.0, 1.0]);
        // Projection applies the forward polynomial: r2 = 1, f = 1.1.
        let px = project_point_to_pixel(&k, [1.0, 0.0, 1.0]);
        assert!((px[0] - (1.1 * 600.0 + 321.25)).abs() < 1e-3);
    }

    #[test]
    fn transform_matches_matrix_product() {
        let e = Extrinsics {
            rotation: [0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0], // 90° about z
            translation: [0.1, 0.2, 0.3],
        };
        let q = transform_point_to_point(&e, [1.0, 2.0, 3.0]);
        assert_eq!(q, [-2.0 + 0.1, 1.0 + 0.2, 3.0 + 0.3]);
    }
}
