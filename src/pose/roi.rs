//! Rotated square regions of interest and the crop ↔ image affine maps.
//!
//! A [`Roi`] is a square of side `side` pixels centred at `centre`, rotated by `rotation`
//! radians (image axes, y down, so a positive angle turns the square clockwise on screen).
//! Positions here use *corner* coordinates: pixel column `i` spans `[i, i + 1]`, as MediaPipe's
//! normalised coordinates do. The public keypoints use the librealsense *centre* convention
//! (`u = i` at the centre of column `i`), so [`Roi::crop_to_image`] subtracts half a pixel.
//!
//! The crop is a `size × size` image (256 for BlazePose). A crop point `q` (corner coordinates
//! in `[0, size]²`) maps to the image as
//!
//! ```text
//! p = centre + side · R(rotation) · (q / size − ½)
//! ```
//!
//! which puts the crop's "up" (−y) along `(sin θ, −cos θ)` in the image.

/// A rotated square region in corner-based image coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Roi {
    /// Centre, corner-based image pixels.
    pub centre: [f32; 2],
    /// Side length, pixels.
    pub side: f32,
    /// Rotation, radians (clockwise on screen).
    pub rotation: f32,
}

impl Roi {
    /// The whole image, letterboxed into a square (side = the longer image side).
    pub fn letterbox(width: u32, height: u32) -> Roi {
        Roi {
            centre: [width as f32 * 0.5, height as f32 * 0.5],
            side: width.max(height) as f32,
            rotation: 0.0,
        }
    }

    /// Axis-aligned square tiles of side `fraction · min(width, height)` that cover the image,
    /// overlapping by at least a third of a tile.
    pub fn tiles(width: u32, height: u32, fraction: f32) -> Vec<Roi> {
        let (w, h) = (width as f32, height as f32);
        let side = fraction * w.min(h);
        if side <= 0.0 || !side.is_finite() {
            return Vec::new();
        }
        let centres = |extent: f32| -> Vec<f32> {
            if extent <= side {
                return vec![extent * 0.5];
            }
            let stride = side * 2.0 / 3.0;
            let n = ((extent - side) / stride).ceil() as usize + 1;
            let step = (extent - side) / (n - 1) as f32;
            (0..n).map(|k| side * 0.5 + k as f32 * step).collect()
        };
        let mut out = Vec::new();
        for cy in centres(h) {
            for cx in centres(w) {
                out.push(Roi {
                    centre: [cx, cy],
                    side,
                    rotation: 0.0,
                });
            }
        }
        out
    }

    /// MediaPipe-style ROI from two alignment points (corner-based image pixels): `centre` is
    /// the body centre (BlazePose's auxiliary landmark 33, at the hips) and `scale_point`
    /// (auxiliary landmark 34) lies half a box side from it in the direction of the head. The
    /// square has side `2 · |scale_point − centre| · scale` and is rotated so that
    /// `scale_point` is straight up in the crop. Returns `None` for degenerate points.
    pub fn from_alignment(centre: [f32; 2], scale_point: [f32; 2], scale: f32) -> Option<Roi> {
        let dx = scale_point[0] - centre[0];
        let dy = scale_point[1] - centre[1];
        let half = dx.hypot(dy);
        if !(half.is_finite() && half > 1e-3 && centre[0].is_finite() && centre[1].is_finite()) {
            return None;
        }
        Some(Roi {
            centre,
            side: 2.0 * half * scale,
            // R(θ)·(0, −1) = (sin θ, −cos θ) must point along (dx, dy).
            rotation: dx.atan2(-dy),
        })
    }

    /// Whether a corner-based image point lies inside the (rotated) square.
    pub fn contains_corner(&self, p: [f32; 2]) -> bool {
        let (s, c) = self.rotation.sin_cos();
        let (dx, dy) = (p[0] - self.centre[0], p[1] - self.centre[1]);
        // Rotate back into the square's frame: Rᵀ·d.
        let u = c * dx + s * dy;
        let v = -s * dx + c * dy;
        u.abs() <= self.side * 0.5 && v.abs() <= self.side * 0.5
    }

    /// Maps a crop point (corner coordinates in `[0, size]²`) to corner-based image coordinates.
    pub fn crop_to_image_corner(&self, q: [f32; 2], size: f32) -> [f32; 2] {
        let (s, c) = self.rotation.sin_cos();
        let nx = (q[0] / size - 0.5) * self.side;
        let ny = (q[1] / size - 0.5) * self.side;
        [
            self.centre[0] + c * nx - s * ny,
            self.centre[1] + s * nx + c * ny,
        ]
    }

    /// Maps a crop point to the public pixel convention (centre of column `i` at `u = i`).
    pub fn crop_to_image(&self, q: [f32; 2], size: f32) -> [f32; 2] {
        let p = self.crop_to_image_corner(q, size);
        [p[0] - 0.5, p[1] - 0.5]
    }

    /// The 2×3 affine matrix (row-major) taking a *crop pixel index* `(a, b)` to the *source
    /// pixel index* it samples, both in OpenCV's centre convention — the matrix to pass to
    /// `warp_affine` with `WARP_INVERSE_MAP` for a `size × size` crop.
    pub fn crop_index_to_source_index(&self, size: f32) -> [[f64; 3]; 2] {
        let (s, c) = (self.rotation as f64).sin_cos();
        let k = self.side as f64 / size as f64;
        // index a ↦ corner coordinate a + ½ in the crop; p = centre + k·R·(a + ½ − size/2);
        // source index = p − ½.
        let off = 0.5 - size as f64 * 0.5;
        let tx = self.centre[0] as f64 + k * (c * off - s * off) - 0.5;
        let ty = self.centre[1] as f64 + k * (s * off + c * off) - 0.5;
        [[k * c, -k * s, tx], [k * s, k * c, ty]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn affine_matrix_agrees_with_point_map() {
        let roi = Roi {
            centre: [210.3, 140.7],
            side: 180.0,
            rotation: 0.4,
        };
        let m = roi.crop_index_to_source_index(256.0);
        for &(a, b) in &[
            (0.0f32, 0.0f32),
            (255.0, 0.0),
            (17.0, 200.0),
            (128.0, 128.0),
        ] {
            let p = roi.crop_to_image([a + 0.5, b + 0.5], 256.0);
            let x = m[0][0] * a as f64 + m[0][1] * b as f64 + m[0][2];
            let y = m[1][0] * a as f64 + m[1][1] * b as f64 + m[1][2];
            assert_relative_eq!(p[0] as f64, x, epsilon = 1e-3);
            assert_relative_eq!(p[1] as f64, y, epsilon = 1e-3);
        }
    }

    #[test]
    fn alignment_puts_scale_point_up_in_crop() {
        // Body lying to the right: head direction = +x in the image.
        let roi = Roi::from_alignment([100.0, 100.0], [150.0, 100.0], 1.0).unwrap();
        assert_relative_eq!(roi.side, 100.0);
        // Crop top-centre (128, 0) is half a side "up" from the centre: should land on the
        // scale point.
        let p = roi.crop_to_image_corner([128.0, 0.0], 256.0);
        assert_relative_eq!(p[0], 150.0, epsilon = 1e-3);
        assert_relative_eq!(p[1], 100.0, epsilon = 1e-3);
        // Upright body: scale point above the centre → no rotation.
        let up = Roi::from_alignment([50.0, 80.0], [50.0, 30.0], 1.25).unwrap();
        assert_relative_eq!(up.rotation, 0.0);
        assert_relative_eq!(up.side, 125.0);
        assert!(Roi::from_alignment([1.0, 1.0], [1.0, 1.0], 1.25).is_none());
        // Containment follows the rotation: the scale point is inside, a point beyond it not.
        assert!(roi.contains_corner([149.0, 100.0]));
        assert!(!roi.contains_corner([151.0, 100.0]));
        assert!(roi.contains_corner([100.0, 149.0]));
    }

    #[test]
    fn tiles_cover_the_image() {
        let tiles = Roi::tiles(448, 336, 0.6);
        let side = 0.6 * 336.0;
        for &(x, y) in &[(0.0, 0.0), (447.0, 335.0), (224.0, 168.0), (447.0, 0.0)] {
            assert!(tiles.iter().any(|t| {
                (t.centre[0] - x).abs() <= side / 2.0 && (t.centre[1] - y).abs() <= side / 2.0
            }));
        }
        assert_eq!(Roi::tiles(100, 100, 1.0).len(), 1);
    }
}
