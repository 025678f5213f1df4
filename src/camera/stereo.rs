//! The stereo depth noise of D4xx-class cameras: `σ_z = z²·s/(f·b)`, Intel's depth RMS error
//! model (subpixel disparity error `s` in pixels, focal length `f` in pixels, baseline `b`).
//! One model for what the synth renders into its depth and for what the arm stage assumes of a
//! recording's depth.

/// Stereo matching's subpixel disparity error (px), D4xx cameras' typical RMS indoors.
pub const D4XX_SUBPIXEL_PX: f64 = 0.08;
/// Stereo baseline (m) of the D415/D435 class.
pub const D4XX_BASELINE_M: f64 = 0.05;

/// One depth pixel's standard deviation (m) at depth `z` (m), for focal length `f_px`,
/// subpixel disparity error `subpixel_px` and baseline `baseline_m`.
pub fn depth_sigma_m(z: f64, f_px: f64, subpixel_px: f64, baseline_m: f64) -> f64 {
    z * z * subpixel_px / (f_px * baseline_m)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_error_grows_with_the_square_of_the_depth() {
        // 2 m, f = 600 px: 4·0.08/30 = 10.7 mm; twice as far, four times that.
        let s = |z| super::depth_sigma_m(z, 600.0, super::D4XX_SUBPIXEL_PX, super::D4XX_BASELINE_M);
        assert!((s(2.0) - 4.0 * 0.08 / 30.0).abs() < 1e-15);
        assert!((s(4.0) / s(2.0) - 4.0).abs() < 1e-12);
    }
}
