//! The frame's images as the log carries them: colour as JPEG, depth as 16UC1 millimetres.

use bytes::Bytes;

/// Raw depth units → millimetres as little-endian 16UC1 bytes, in one pass (the pixels as
/// they are when the scale is 1 mm, as on RealSense D400).
pub fn depth_to_mm_le(raw: &[u16], scale: f32) -> Bytes {
    let scale_mm = scale as f64 * 1000.0;
    let mut out = vec![0u8; raw.len() * 2];
    if (scale_mm - 1.0).abs() * 65535.0 < 0.5 {
        for (o, &v) in out.chunks_exact_mut(2).zip(raw) {
            o.copy_from_slice(&v.to_le_bytes());
        }
    } else {
        for (o, &v) in out.chunks_exact_mut(2).zip(raw) {
            let mm = (v as f64 * scale_mm).round().clamp(0.0, 65535.0) as u16;
            o.copy_from_slice(&mm.to_le_bytes());
        }
    }
    out.into()
}

/// RGB8 pixels → JPEG at quality 85 (OpenCV's encoder).
pub fn encode_jpeg(w: u32, h: u32, rgb: &[u8]) -> Result<Vec<u8>, opencv::Error> {
    use opencv::core::{Mat, Vector};
    use opencv::prelude::*;
    let mat = Mat::new_rows_cols_with_bytes::<opencv::core::Vec3b>(h as i32, w as i32, rgb)?;
    let mut bgr = Mat::default();
    opencv::imgproc::cvt_color(&mat, &mut bgr, opencv::imgproc::COLOR_RGB2BGR, 0)?;
    let mut buf = Vector::<u8>::new();
    let params = Vector::<i32>::from_slice(&[opencv::imgcodecs::IMWRITE_JPEG_QUALITY, 85]);
    opencv::imgcodecs::imencode(".jpg", &bgr, &mut buf, &params)?;
    Ok(buf.to_vec())
}

#[cfg(test)]
mod tests {
    use super::depth_to_mm_le;

    fn values(le: &[u8]) -> Vec<u16> {
        le.chunks_exact(2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
            .collect()
    }

    #[test]
    fn depth_is_logged_in_millimetres() {
        let raw = [0u16, 1, 1234, 65535];
        // D400: 1 mm units, the pixels as they are.
        assert_eq!(values(&depth_to_mm_le(&raw, 0.001)), raw);
        // D405: 0.1 mm units (0.0001 as f32, a hair under), rounded to the nearest millimetre.
        assert_eq!(
            values(&depth_to_mm_le(&[0, 4, 6, 12344, 12346], 0.0001)),
            [0, 0, 1, 1234, 1235]
        );
        // 1 cm units: beyond 65.535 m saturates.
        assert_eq!(values(&depth_to_mm_le(&[7, 7000], 0.01)), [70, 65535]);
    }

    #[test]
    fn jpeg_decodes_to_the_image() {
        use opencv::prelude::*;
        // A smooth gradient survives JPEG within a few levels.
        let (w, h) = (64u32, 48u32);
        let rgb: Vec<u8> = (0..w * h)
            .flat_map(|i| {
                let (x, y) = (i % w, i / w);
                [(x * 4) as u8, (y * 5) as u8, 128]
            })
            .collect();
        let jpeg = super::encode_jpeg(w, h, &rgb).unwrap();
        assert_eq!(&jpeg[..2], &[0xff, 0xd8], "JPEG start of image");
        let buf = opencv::core::Vector::<u8>::from_slice(&jpeg);
        let bgr = opencv::imgcodecs::imdecode(&buf, opencv::imgcodecs::IMREAD_COLOR).unwrap();
        assert_eq!((bgr.cols(), bgr.rows()), (w as i32, h as i32));
        let px = bgr.at_2d::<opencv::core::Vec3b>(20, 30).unwrap();
        let want = [128u8, 100, 120]; // B, G, R at x = 30, y = 20
        for c in 0..3 {
            assert!(
                (px[c] as i32 - want[c] as i32).abs() <= 6,
                "{px:?} vs {want:?}"
            );
        }
    }
}
