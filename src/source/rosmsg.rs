//! Deserialisation of the ROS1 message types a RealSense recording uses.
//!
//! ROS1 serialisation is little-endian, packed, with `u32` length prefixes for strings and
//! variable arrays. Decoders take `&[u8]` and return borrowed views where the payload is large
//! (image data), so a frame's pixels are copied once, into the output image. Only the fields the
//! pipeline needs are decoded; trailing bytes are allowed (librealsense appends 4 bytes to every
//! `sensor_msgs/Image`: a float32 depth-units value, flagged by `header.frame_id == "1"`).

/// A decoding failure: what could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct MsgError(pub String);

/// Little-endian cursor over a serialised message.
#[derive(Debug, Clone)]
pub struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    /// Starts at the beginning of `buf`.
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }
    /// Bytes not consumed yet.
    pub fn rest(&self) -> &'a [u8] {
        &self.buf[self.pos..]
    }
    /// Takes `n` bytes.
    pub fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], MsgError> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.buf.len())
            .ok_or_else(|| {
                MsgError(format!(
                    "{what}: needs {n} bytes at offset {}, message has {}",
                    self.pos,
                    self.buf.len()
                ))
            })?;
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], MsgError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N, what)?);
        Ok(a)
    }
    /// Reads a `u8`.
    pub fn u8(&mut self, what: &str) -> Result<u8, MsgError> {
        Ok(self.take(1, what)?[0])
    }
    /// Reads a `u32`.
    pub fn u32(&mut self, what: &str) -> Result<u32, MsgError> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }
    /// Reads an `f32`.
    pub fn f32(&mut self, what: &str) -> Result<f32, MsgError> {
        Ok(f32::from_le_bytes(self.array(what)?))
    }
    /// Reads an `f64`.
    pub fn f64(&mut self, what: &str) -> Result<f64, MsgError> {
        Ok(f64::from_le_bytes(self.array(what)?))
    }
    /// Reads `N` consecutive `f64`.
    pub fn f64s<const N: usize>(&mut self, what: &str) -> Result<[f64; N], MsgError> {
        let mut a = [0.0; N];
        for v in &mut a {
            *v = self.f64(what)?;
        }
        Ok(a)
    }
    /// Reads a length-prefixed byte sequence.
    pub fn bytes(&mut self, what: &str) -> Result<&'a [u8], MsgError> {
        let n = self.u32(what)? as usize;
        self.take(n, what)
    }
    /// Reads a length-prefixed string (invalid UTF-8 replaced).
    pub fn string(&mut self, what: &str) -> Result<String, MsgError> {
        Ok(String::from_utf8_lossy(self.bytes(what)?).into_owned())
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// Sequence number (librealsense: the frame number, per stream).
    pub seq: u32,
    /// Stamp seconds.
    pub sec: u32,
    /// Stamp nanoseconds.
    pub nsec: u32,
    /// Frame id (librealsense writes "1" as a format-version flag).
    pub frame_id: String,
}

impl Header {
    /// Decodes a header.
    pub fn read(c: &mut Cursor<'_>) -> Result<Self, MsgError> {
        Ok(Self {
            seq: c.u32("header.seq")?,
            sec: c.u32("header.stamp.sec")?,
            nsec: c.u32("header.stamp.nsec")?,
            frame_id: c.string("header.frame_id")?,
        })
    }
    /// The SDK's frame timestamp in milliseconds: `(sec + 1e-9 * nsec) * 1000.0` in `f64`,
    /// which reproduces pyrealsense2's `get_timestamp()` bit for bit.
    pub fn timestamp_ms(&self) -> f64 {
        (f64::from(self.sec) + 1e-9 * f64::from(self.nsec)) * 1000.0
    }
}

/// `sensor_msgs/Image`, with the pixel data borrowed.
#[derive(Debug, Clone)]
pub struct Image<'a> {
    /// Header.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Encoding name (`rgb8`, `mono16`, …).
    pub encoding: String,
    /// 1 if multi-byte samples are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// Pixel bytes.
    pub data: &'a [u8],
    /// librealsense's trailer: depth units (metres per unit) if present and flagged.
    pub trailer_depth_units: Option<f32>,
}

impl<'a> Image<'a> {
    /// Decodes an image message (trailing bytes tolerated).
    pub fn read(buf: &'a [u8]) -> Result<Self, MsgError> {
        let mut c = Cursor::new(buf);
        let header = Header::read(&mut c)?;
        let height = c.u32("height")?;
        let width = c.u32("width")?;
        let encoding = c.string("encoding")?;
        let is_bigendian = c.u8("is_bigendian")?;
        let step = c.u32("step")?;
        let data = c.bytes("data")?;
        let rest = c.rest();
        let trailer_depth_units = (header.frame_id == "1" && rest.len() >= 4)
            .then(|| f32::from_le_bytes([rest[0], rest[1], rest[2], rest[3]]));
        Ok(Self {
            header,
            height,
            width,
            encoding,
            is_bigendian,
            step,
            data,
            trailer_depth_units,
        })
    }
}

/// `sensor_msgs/CameraInfo` (the fields librealsense fills).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfo {
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Distortion model name.
    pub distortion_model: String,
    /// Distortion coefficients (`f64` holding the SDK's `f32` values).
    pub d: Vec<f64>,
    /// Row-major 3×3 camera matrix.
    pub k: [f64; 9],
}

impl CameraInfo {
    /// Decodes a camera-info message.
    pub fn read(buf: &[u8]) -> Result<Self, MsgError> {
        let mut c = Cursor::new(buf);
        Header::read(&mut c)?;
        let height = c.u32("height")?;
        let width = c.u32("width")?;
        let distortion_model = c.string("distortion_model")?;
        let n = c.u32("D length")? as usize;
        if n > 64 {
            return Err(MsgError(format!("D has {n} coefficients")));
        }
        let mut d = Vec::with_capacity(n);
        for _ in 0..n {
            d.push(c.f64("D")?);
        }
        let k = c.f64s::<9>("K")?;
        Ok(Self {
            height,
            width,
            distortion_model,
            d,
            k,
        })
    }
}

/// `realsense_msgs/StreamInfo`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StreamInfo {
    /// Nominal frame rate.
    pub fps: u32,
    /// Encoding name.
    pub encoding: String,
    /// Whether the profile is the SDK's recommended one.
    pub is_recommended: bool,
}

impl StreamInfo {
    /// Decodes a stream-info message.
    pub fn read(buf: &[u8]) -> Result<Self, MsgError> {
        let mut c = Cursor::new(buf);
        Ok(Self {
            fps: c.u32("fps")?,
            encoding: c.string("encoding")?,
            is_recommended: c.u8("is_recommended")? != 0,
        })
    }
}

/// `diagnostic_msgs/KeyValue`.
pub fn read_key_value(buf: &[u8]) -> Result<(String, String), MsgError> {
    let mut c = Cursor::new(buf);
    Ok((c.string("key")?, c.string("value")?))
}

/// `geometry_msgs/Transform`: translation and quaternion `(x, y, z, w)`.
pub fn read_transform(buf: &[u8]) -> Result<([f64; 3], [f64; 4]), MsgError> {
    let mut c = Cursor::new(buf);
    Ok((c.f64s::<3>("translation")?, c.f64s::<4>("rotation")?))
}

/// `sensor_msgs/Imu`: header, angular velocity and linear acceleration.
#[derive(Debug, Clone, PartialEq)]
pub struct Imu {
    /// Header (seq = frame number).
    pub header: Header,
    /// rad/s.
    pub angular_velocity: [f64; 3],
    /// m/s².
    pub linear_acceleration: [f64; 3],
}

impl Imu {
    /// Decodes an IMU message.
    pub fn read(buf: &[u8]) -> Result<Self, MsgError> {
        let mut c = Cursor::new(buf);
        let header = Header::read(&mut c)?;
        c.f64s::<4>("orientation")?;
        c.f64s::<9>("orientation_covariance")?;
        let angular_velocity = c.f64s::<3>("angular_velocity")?;
        c.f64s::<9>("angular_velocity_covariance")?;
        let linear_acceleration = c.f64s::<3>("linear_acceleration")?;
        Ok(Self {
            header,
            angular_velocity,
            linear_acceleration,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    #[test]
    fn image_with_realsense_trailer() {
        let mut m = Vec::new();
        m.extend(7u32.to_le_bytes());
        m.extend(123u32.to_le_bytes());
        m.extend(490_122_333u32.to_le_bytes());
        m.extend(string("1"));
        m.extend(1u32.to_le_bytes());
        m.extend(2u32.to_le_bytes());
        m.extend(string("mono16"));
        m.push(0);
        m.extend(4u32.to_le_bytes());
        m.extend(4u32.to_le_bytes());
        m.extend([0xdc, 0x05, 0xe8, 0x03]);
        m.extend(0.001f32.to_le_bytes());
        let img = Image::read(&m).expect("valid image");
        assert_eq!(img.header.seq, 7);
        assert_eq!(img.data, &[0xdc, 0x05, 0xe8, 0x03]);
        assert_eq!(img.trailer_depth_units, Some(0.001));
        assert_eq!(img.header.timestamp_ms(), 123490.122333);
        // Cut inside the data: a clear error, no panic.
        let e = Image::read(&m[..m.len() - 6]).expect_err("truncated");
        assert!(e.0.contains("data"), "{e}");
    }
}
