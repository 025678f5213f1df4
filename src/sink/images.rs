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

/// A JPEG encoder on libjpeg-turbo's TurboJPEG API, taking RGB8 as it is.
pub struct JpegEncoder {
    handle: std::ptr::NonNull<std::ffi::c_void>,
}

// A TurboJPEG handle may move between threads; it is only ever used by one at a time (`&mut`).
unsafe impl Send for JpegEncoder {}

impl JpegEncoder {
    /// A compressor instance.
    pub fn new() -> Result<Self, String> {
        // SAFETY: no arguments; a null handle is an error, checked below.
        let handle = unsafe { turbojpeg_sys::tjInitCompress() };
        std::ptr::NonNull::new(handle)
            .map(|handle| JpegEncoder { handle })
            .ok_or_else(|| tj_error(std::ptr::null_mut()))
    }

    /// RGB8 pixels (`w × h`, rows packed) → JPEG, quality 85, 4:2:0, the accurate DCT.
    pub fn encode(&mut self, w: u32, h: u32, rgb: &[u8]) -> Result<Vec<u8>, String> {
        let need = w as usize * h as usize * 3;
        if rgb.len() != need || w == 0 || h == 0 {
            return Err(format!("{} bytes for a {w}×{h} RGB image", rgb.len()));
        }
        let mut buf: *mut u8 = std::ptr::null_mut();
        let mut size: std::ffi::c_ulong = 0;
        // SAFETY: `rgb` holds `h` packed rows of `3 w` bytes; TurboJPEG allocates `buf`, which is
        // copied out and freed with tjFree below whatever the result.
        let rc = unsafe {
            turbojpeg_sys::tjCompress2(
                self.handle.as_ptr(),
                rgb.as_ptr(),
                w as i32,
                (w * 3) as i32,
                h as i32,
                turbojpeg_sys::TJPF_TJPF_RGB,
                &mut buf,
                &mut size,
                turbojpeg_sys::TJSAMP_TJSAMP_420 as i32,
                85,
                turbojpeg_sys::TJFLAG_ACCURATEDCT as i32,
            )
        };
        let out = (rc == 0 && !buf.is_null())
            // SAFETY: on success `buf` holds `size` bytes.
            .then(|| unsafe { std::slice::from_raw_parts(buf, size as usize) }.to_vec());
        if !buf.is_null() {
            // SAFETY: allocated by TurboJPEG for this call.
            unsafe { turbojpeg_sys::tjFree(buf) };
        }
        out.ok_or_else(|| tj_error(self.handle.as_ptr()))
    }
}

impl Drop for JpegEncoder {
    fn drop(&mut self) {
        // SAFETY: the handle came from tjInitCompress and is destroyed once.
        unsafe { turbojpeg_sys::tjDestroy(self.handle.as_ptr()) };
    }
}

fn tj_error(handle: *mut std::ffi::c_void) -> String {
    // SAFETY: TurboJPEG returns a static, NUL-terminated message (for this handle or the
    // last error of the thread when null).
    unsafe { std::ffi::CStr::from_ptr(turbojpeg_sys::tjGetErrorStr2(handle)) }
        .to_string_lossy()
        .into_owned()
}

/// RGB8 pixels → JPEG at quality 85 by OpenCV's `imencode` (BGR in): the encoder the log
/// used before [`JpegEncoder`], which writes the same bytes; the reference of its test and of
/// `cargo bench --bench jpeg`.
pub fn opencv_jpeg(w: u32, h: u32, rgb: &[u8]) -> Result<Vec<u8>, opencv::Error> {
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
    use super::{depth_to_mm_le, opencv_jpeg, JpegEncoder};

    /// Photos of people: TurboJPEG with RGB in writes the very bytes OpenCV's encoder (BGR in,
    /// the same libjpeg-turbo, quality 85, 4:2:0, accurate DCT) writes, without the two
    /// colour-order conversions.
    #[test]
    fn turbojpeg_writes_the_bytes_opencv_writes() {
        use opencv::prelude::*;
        let mut enc = JpegEncoder::new().unwrap();
        for f in ["000000000294.jpg", "000000000536.jpg"] {
            let path = format!("{}/fixtures/photos/{f}", env!("CARGO_MANIFEST_DIR"));
            let bgr = opencv::imgcodecs::imread(&path, opencv::imgcodecs::IMREAD_COLOR).unwrap();
            let mut rgb = opencv::core::Mat::default();
            opencv::imgproc::cvt_color(&bgr, &mut rgb, opencv::imgproc::COLOR_BGR2RGB, 0).unwrap();
            let (w, h) = (rgb.cols() as u32, rgb.rows() as u32);
            let px = rgb.data_bytes().unwrap();
            let ours = enc.encode(w, h, px).unwrap();
            assert!(ours == opencv_jpeg(w, h, px).unwrap(), "{f}: bytes differ");
        }
        // A buffer of the wrong size is refused, not read past.
        assert!(enc.encode(4, 4, &[0; 47]).is_err());
        assert!(enc.encode(0, 4, &[]).is_err());
    }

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
        let jpeg = JpegEncoder::new().unwrap().encode(w, h, &rgb).unwrap();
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
