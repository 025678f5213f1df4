//! A borrowed RGB8 frame, the input of every [`PoseModel`](super::PoseModel).

use super::PoseError;

/// A borrowed, tightly packed RGB8 image (row-major, 3 bytes per pixel, no row padding).
#[derive(Debug, Clone, Copy)]
pub struct RgbImage<'a> {
    width: u32,
    height: u32,
    data: &'a [u8],
}

impl<'a> RgbImage<'a> {
    /// Wraps `data`; fails if the size is zero or `data.len() != width * height * 3`.
    pub fn new(width: u32, height: u32, data: &'a [u8]) -> Result<Self, PoseError> {
        let expected = (width as usize)
            .checked_mul(height as usize)
            .and_then(|n| n.checked_mul(3));
        if width == 0 || height == 0 || expected != Some(data.len()) || width > i32::MAX as u32 {
            return Err(PoseError::InvalidImage {
                width,
                height,
                len: data.len(),
            });
        }
        Ok(RgbImage {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The pixel bytes, `R, G, B` per pixel.
    pub fn data(&self) -> &'a [u8] {
        self.data
    }
}
