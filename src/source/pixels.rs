//! Conversion of recorded pixel encodings to [`RgbImage`] / raw depth.
//!
//! Colour encodings rgb8, bgr8, rgba8, bgra8 (alpha dropped), yuyv and uyvy (BT.601 limited
//! range, the SDK's integer formula `(298·(Y−16) + 409·(V−128) + 128) >> 8` …) become RGB8;
//! depth is z16 (`mono16` / `16UC1`), little- or big-endian. Row padding (`step` larger than
//! `width × bytes per pixel`) is removed. Names are matched case-insensitively.

use super::frame::RgbImage;

/// A colour encoding the sources understand.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColorEncoding {
    /// R G B.
    Rgb8,
    /// B G R.
    Bgr8,
    /// R G B A.
    Rgba8,
    /// B G R A.
    Bgra8,
    /// Y0 U Y1 V (4 bytes per 2 pixels).
    Yuyv,
    /// U Y0 V Y1.
    Uyvy,
}

impl ColorEncoding {
    /// Parses an encoding name (`rgb8`, `BGR8`, `yuyv`, `yuv422` (= uyvy, as ROS names it) …).
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name.to_ascii_lowercase().as_str() {
            "rgb8" => Self::Rgb8,
            "bgr8" => Self::Bgr8,
            "rgba8" => Self::Rgba8,
            "bgra8" => Self::Bgra8,
            "yuyv" | "yuy2" | "yuv422_yuy2" => Self::Yuyv,
            "uyvy" | "yuv422" => Self::Uyvy,
            _ => return None,
        })
    }

    /// Bytes per pixel in the stored format.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Rgb8 | Self::Bgr8 => 3,
            Self::Rgba8 | Self::Bgra8 => 4,
            Self::Yuyv | Self::Uyvy => 2,
        }
    }
}

/// Whether `name` is a 16-bit depth encoding.
pub fn is_depth_encoding(name: &str) -> bool {
    matches!(
        name.to_ascii_lowercase().as_str(),
        "mono16" | "16uc1" | "z16"
    )
}

fn rows(
    data: &[u8],
    width: u32,
    height: u32,
    step: u32,
    bpp: usize,
) -> Result<impl Iterator<Item = &[u8]>, String> {
    let row = width as usize * bpp;
    let step = if step == 0 { row } else { step as usize };
    if step < row {
        return Err(format!("step {step} is smaller than a row of {row} bytes"));
    }
    let need = step
        .checked_mul(height.saturating_sub(1) as usize)
        .and_then(|v| v.checked_add(row))
        .ok_or("image size overflows")?;
    if height > 0 && data.len() < need {
        return Err(format!(
            "{width}x{height} image needs {need} bytes, message has {}",
            data.len()
        ));
    }
    Ok((0..height as usize).map(move |y| &data[y * step..y * step + row]))
}

fn clamp8(v: i32) -> u8 {
    v.clamp(0, 255) as u8
}

fn yuv_to_rgb(y: u8, u: u8, v: u8, out: &mut Vec<u8>) {
    let c = i32::from(y) - 16;
    let d = i32::from(u) - 128;
    let e = i32::from(v) - 128;
    out.push(clamp8((298 * c + 409 * e + 128) >> 8));
    out.push(clamp8((298 * c - 100 * d - 208 * e + 128) >> 8));
    out.push(clamp8((298 * c + 516 * d + 128) >> 8));
}

/// Converts stored colour pixels to RGB8.
pub fn to_rgb(
    enc: ColorEncoding,
    data: &[u8],
    width: u32,
    height: u32,
    step: u32,
) -> Result<RgbImage, String> {
    if matches!(enc, ColorEncoding::Yuyv | ColorEncoding::Uyvy) && width % 2 == 1 {
        return Err(format!("{enc:?} image with odd width {width}"));
    }
    let mut out = Vec::with_capacity(width as usize * height as usize * 3);
    for row in rows(data, width, height, step, enc.bytes_per_pixel())? {
        match enc {
            ColorEncoding::Rgb8 => out.extend_from_slice(row),
            ColorEncoding::Bgr8 => {
                for p in row.chunks_exact(3) {
                    out.extend_from_slice(&[p[2], p[1], p[0]]);
                }
            }
            ColorEncoding::Rgba8 => {
                for p in row.chunks_exact(4) {
                    out.extend_from_slice(&p[..3]);
                }
            }
            ColorEncoding::Bgra8 => {
                for p in row.chunks_exact(4) {
                    out.extend_from_slice(&[p[2], p[1], p[0]]);
                }
            }
            ColorEncoding::Yuyv => {
                for p in row.chunks_exact(4) {
                    yuv_to_rgb(p[0], p[1], p[3], &mut out);
                    yuv_to_rgb(p[2], p[1], p[3], &mut out);
                }
            }
            ColorEncoding::Uyvy => {
                for p in row.chunks_exact(4) {
                    yuv_to_rgb(p[1], p[0], p[2], &mut out);
                    yuv_to_rgb(p[3], p[0], p[2], &mut out);
                }
            }
        }
    }
    Ok(RgbImage {
        width,
        height,
        data: out,
    })
}

/// Converts stored z16 bytes to raw depth values.
pub fn to_depth(
    data: &[u8],
    width: u32,
    height: u32,
    step: u32,
    big_endian: bool,
) -> Result<Vec<u16>, String> {
    let mut out = Vec::with_capacity(width as usize * height as usize);
    for row in rows(data, width, height, step, 2)? {
        out.extend(row.chunks_exact(2).map(|b| {
            if big_endian {
                u16::from_be_bytes([b[0], b[1]])
            } else {
                u16::from_le_bytes([b[0], b[1]])
            }
        }));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_orders() {
        let px = [10u8, 20, 30, 40, 50, 60];
        assert_eq!(
            to_rgb(ColorEncoding::Bgr8, &px, 2, 1, 6).map(|i| i.data),
            Ok(vec![30, 20, 10, 60, 50, 40])
        );
        let px4 = [1u8, 2, 3, 255, 4, 5, 6, 255];
        assert_eq!(
            to_rgb(ColorEncoding::Rgba8, &px4, 2, 1, 8).map(|i| i.data),
            Ok(vec![1, 2, 3, 4, 5, 6])
        );
        assert_eq!(
            to_rgb(ColorEncoding::Bgra8, &px4, 2, 1, 8).map(|i| i.data),
            Ok(vec![3, 2, 1, 6, 5, 4])
        );
    }

    #[test]
    fn yuyv_reference_colours() {
        // Limited-range white, black and pure red (BT.601: Y=81, U=90, V=240).
        let white = to_rgb(ColorEncoding::Yuyv, &[235, 128, 235, 128], 2, 1, 4).expect("ok");
        assert_eq!(white.data, vec![255; 6]);
        let black = to_rgb(ColorEncoding::Yuyv, &[16, 128, 16, 128], 2, 1, 4).expect("ok");
        assert_eq!(black.data, vec![0; 6]);
        let red = to_rgb(ColorEncoding::Uyvy, &[90, 81, 240, 81], 2, 1, 4).expect("ok");
        assert!(
            red.data[0] >= 250 && red.data[1] <= 3 && red.data[2] <= 3,
            "{:?}",
            red.data
        );
    }

    #[test]
    fn padding_and_short_buffers() {
        let d = to_depth(&[1, 0, 2, 0, 9, 9, 3, 0, 4, 0, 9, 9], 2, 2, 6, false).expect("ok");
        assert_eq!(d, vec![1, 2, 3, 4]);
        assert_eq!(to_depth(&[0, 1], 1, 1, 2, true), Ok(vec![1]));
        assert!(to_depth(&[0; 7], 2, 2, 4, false).is_err());
        assert!(to_rgb(ColorEncoding::Rgb8, &[0; 5], 2, 1, 4).is_err());
    }
}
