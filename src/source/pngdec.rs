//! PNG decoding for the sources that store images as PNG (rosbag2 recordings of SDK ≥ 2.58.1,
//! image folders).
//!
//! Colour PNGs (8-bit RGB, RGBA, grey, grey+alpha, or palette) become RGB8; depth PNGs must be
//! 16-bit greyscale, whose samples PNG stores big-endian, and become raw `u16` depth units.
//! The decoder's allocation limit is derived from the pixel count the caller accepts, so a
//! forged header cannot make it allocate more than one frame of the expected size.

use super::frame::RgbImage;

/// Most pixels an image may have when the caller gives no better bound (8K × 8K).
pub const DEFAULT_MAX_PIXELS: u64 = 8192 * 8192;

fn decoder(data: &[u8], max_pixels: u64) -> png::Decoder<std::io::Cursor<&[u8]>> {
    // 8 bytes per pixel covers the widest format (RGBA16) plus decoder scratch space.
    let bytes =
        usize::try_from(max_pixels.saturating_mul(8).saturating_add(1 << 20)).unwrap_or(usize::MAX);
    let mut d = png::Decoder::new_with_limits(std::io::Cursor::new(data), png::Limits { bytes });
    d.set_transformations(png::Transformations::EXPAND);
    d
}

/// Decodes the first frame; returns `(width, height, colour type, bit depth, bytes)`.
fn decode(
    data: &[u8],
    max_pixels: u64,
) -> Result<(u32, u32, png::ColorType, png::BitDepth, Vec<u8>), String> {
    let mut reader = decoder(data, max_pixels)
        .read_info()
        .map_err(|e| format!("PNG: {e}"))?;
    let (w, h) = (reader.info().width, reader.info().height);
    if u64::from(w) * u64::from(h) > max_pixels {
        return Err(format!(
            "PNG is {w}x{h}, more than the {max_pixels} pixels expected"
        ));
    }
    let size = reader
        .output_buffer_size()
        .ok_or("PNG output size overflows")?;
    let mut buf = vec![0u8; size];
    let out = reader
        .next_frame(&mut buf)
        .map_err(|e| format!("PNG: {e}"))?;
    buf.truncate(out.buffer_size());
    Ok((out.width, out.height, out.color_type, out.bit_depth, buf))
}

/// Decodes a colour PNG to RGB8 (alpha dropped, grey replicated, 16-bit reduced to the high
/// byte).
pub fn decode_rgb(data: &[u8], max_pixels: u64) -> Result<RgbImage, String> {
    use png::ColorType as C;
    let (width, height, ct, bd, buf) = decode(data, max_pixels)?;
    let bps = if bd == png::BitDepth::Sixteen { 2 } else { 1 };
    let channels = match ct {
        C::Grayscale => 1,
        C::GrayscaleAlpha => 2,
        C::Rgb => 3,
        C::Rgba => 4,
        C::Indexed => return Err("PNG palette was not expanded".into()),
    };
    if bd != png::BitDepth::Eight && bd != png::BitDepth::Sixteen {
        return Err(format!("PNG colour bit depth {bd:?} is not supported"));
    }
    let px = bps * channels;
    let n = width as usize * height as usize;
    if buf.len() < n * px {
        return Err(format!(
            "PNG frame has {} bytes, needs {}",
            buf.len(),
            n * px
        ));
    }
    let mut out = Vec::with_capacity(n * 3);
    for p in buf.chunks_exact(px).take(n) {
        // First byte of each sample: the value (8-bit) or its high byte (16-bit big-endian).
        let s = |i: usize| p[i * bps];
        match channels {
            1 | 2 => out.extend_from_slice(&[s(0), s(0), s(0)]),
            _ => out.extend_from_slice(&[s(0), s(1), s(2)]),
        }
    }
    Ok(RgbImage {
        width,
        height,
        data: out,
    })
}

/// A decoded 16-bit depth PNG.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DepthPng {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Raw depth values, row-major.
    pub data: Vec<u16>,
}

/// Decodes a 16-bit greyscale PNG to raw depth values (PNG samples are big-endian).
pub fn decode_depth(data: &[u8], max_pixels: u64) -> Result<DepthPng, String> {
    let (width, height, ct, bd, buf) = decode(data, max_pixels)?;
    if ct != png::ColorType::Grayscale || bd != png::BitDepth::Sixteen {
        return Err(format!(
            "depth PNG must be 16-bit greyscale, found {ct:?} {bd:?}"
        ));
    }
    let n = width as usize * height as usize;
    if buf.len() < 2 * n {
        return Err(format!(
            "PNG frame has {} bytes, needs {}",
            buf.len(),
            2 * n
        ));
    }
    let data = buf
        .chunks_exact(2)
        .take(n)
        .map(|b| u16::from_be_bytes([b[0], b[1]]))
        .collect();
    Ok(DepthPng {
        width,
        height,
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encode(w: u32, h: u32, ct: png::ColorType, bd: png::BitDepth, data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut e = png::Encoder::new(&mut out, w, h);
            e.set_color(ct);
            e.set_depth(bd);
            let mut wr = e.write_header().expect("header");
            wr.write_image_data(data).expect("data");
        }
        out
    }

    #[test]
    fn round_trips_depth_and_colour() {
        let depth: Vec<u16> = vec![0, 1, 1500, 65535, 258, 7];
        let be: Vec<u8> = depth.iter().flat_map(|v| v.to_be_bytes()).collect();
        let png16 = encode(3, 2, png::ColorType::Grayscale, png::BitDepth::Sixteen, &be);
        let d = decode_depth(&png16, 100).expect("depth");
        assert_eq!((d.width, d.height), (3, 2));
        assert_eq!(d.data, depth);
        let rgb = [1u8, 2, 3, 4, 5, 6];
        let png8 = encode(2, 1, png::ColorType::Rgb, png::BitDepth::Eight, &rgb);
        assert_eq!(decode_rgb(&png8, 100).expect("rgb").data, rgb);
        assert!(decode_depth(&png8, 100).is_err(), "8-bit is not depth");
        assert!(decode_rgb(&png8, 1).unwrap_err().contains("pixels"));
        assert!(decode_rgb(&png8[..20], 100).is_err());
    }
}
