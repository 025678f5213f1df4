//! Minimal CDR (OMG XCDR1, as ROS 2 serialises messages) decoder for the few message types a
//! RealSense rosbag2 recording uses.
//!
//! A serialised message starts with a 4-byte encapsulation header (`00 01` = little-endian
//! CDR, `00 00` = big-endian) and two option bytes. Primitive values are aligned to their own
//! size, counted from the end of the encapsulation header; padding bytes are skipped without
//! looking at them (the SDK leaves garbage in them). Strings are a `u32` length including the
//! terminating NUL, then the bytes; sequences are a `u32` element count, then the elements.
//!
//! Every read is bounds-checked against the message, so a length field can never make the
//! decoder allocate more than the message holds; errors carry the byte offset.

use std::fmt;

/// A decoding failure: what was being read and where.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("CDR: {what} at byte {offset}: {reason}")]
pub struct CdrError {
    /// The field being read.
    pub what: String,
    /// Byte offset in the message (including the encapsulation header).
    pub offset: usize,
    /// What is wrong.
    pub reason: String,
}

/// Cursor over one CDR-encoded message.
pub struct CdrReader<'a> {
    buf: &'a [u8],
    /// Position in `buf` (which includes the 4-byte encapsulation header).
    pos: usize,
    big_endian: bool,
}

impl fmt::Debug for CdrReader<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("CdrReader")
            .field("len", &self.buf.len())
            .field("pos", &self.pos)
            .field("big_endian", &self.big_endian)
            .finish()
    }
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header and positions the cursor on the first field.
    pub fn new(buf: &'a [u8]) -> Result<Self, CdrError> {
        let err = |reason: String| CdrError {
            what: "encapsulation header".into(),
            offset: 0,
            reason,
        };
        if buf.len() < 4 {
            return Err(err(format!("message has only {} bytes", buf.len())));
        }
        let big_endian = match (buf[0], buf[1]) {
            (0, 1) => false,
            (0, 0) => true,
            (a, b) => return Err(err(format!("unsupported encapsulation {a:02x} {b:02x}"))),
        };
        Ok(Self {
            buf,
            pos: 4,
            big_endian,
        })
    }

    fn fail(&self, what: &str, reason: String) -> CdrError {
        CdrError {
            what: what.into(),
            offset: self.pos,
            reason,
        }
    }

    /// Skips padding so that the next read is aligned to `n` bytes (relative to the body).
    fn align(&mut self, n: usize, what: &str) -> Result<(), CdrError> {
        let body = self.pos - 4;
        let pad = (n - body % n) % n;
        if self.pos + pad > self.buf.len() {
            return Err(self.fail(what, "message ends inside alignment padding".into()));
        }
        self.pos += pad;
        Ok(())
    }

    /// Takes `n` raw bytes.
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], CdrError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        match end {
            Some(end) => {
                let s = &self.buf[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            None => Err(self.fail(
                what,
                format!(
                    "needs {n} bytes, only {} left",
                    self.buf.len().saturating_sub(self.pos)
                ),
            )),
        }
    }

    fn fixed<const N: usize>(&mut self, what: &str) -> Result<[u8; N], CdrError> {
        self.align(N, what)?;
        let s = self.take(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if self.big_endian {
            a.reverse();
        }
        Ok(a)
    }

    /// Reads a `uint32`.
    pub fn u32(&mut self, what: &str) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.fixed::<4>(what)?))
    }

    /// Reads an `int32`.
    pub fn i32(&mut self, what: &str) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.fixed::<4>(what)?))
    }

    /// Reads a `float64`.
    pub fn f64(&mut self, what: &str) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.fixed::<8>(what)?))
    }

    /// Reads `N` consecutive `float64`s (a fixed-size array).
    pub fn f64s<const N: usize>(&mut self, what: &str) -> Result<[f64; N], CdrError> {
        let mut out = [0f64; N];
        for v in &mut out {
            *v = self.f64(what)?;
        }
        Ok(out)
    }

    /// Reads an `octet` / `uint8` / `bool`.
    pub fn u8(&mut self, what: &str) -> Result<u8, CdrError> {
        Ok(self.take(1, what)?[0])
    }

    /// Reads a `sequence<float64>`; the count is checked against the bytes left before
    /// anything is allocated.
    pub fn f64_seq(&mut self, what: &str) -> Result<Vec<f64>, CdrError> {
        let n = self.u32(what)? as usize;
        if n.saturating_mul(8) > self.buf.len() - self.pos {
            return Err(self.fail(what, format!("sequence of {n} float64 runs past the end")));
        }
        (0..n).map(|_| self.f64(what)).collect()
    }

    /// Bytes left after the cursor.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// Reads a `sequence<uint8>` as a borrowed slice.
    pub fn bytes(&mut self, what: &str) -> Result<&'a [u8], CdrError> {
        let n = self.u32(what)? as usize;
        self.take(n, what)
    }

    /// Reads a `string` (length includes the NUL terminator, which is dropped). Invalid UTF-8
    /// is replaced rather than rejected: the strings are names and `key=value` lists.
    pub fn string(&mut self, what: &str) -> Result<String, CdrError> {
        let b = self.bytes(what)?;
        let b = b.strip_suffix(&[0]).unwrap_or(b);
        Ok(String::from_utf8_lossy(b).into_owned())
    }
}

/// `std_msgs/msg/Header` (ROS 2): stamp and frame id.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// `stamp.sec`.
    pub sec: i32,
    /// `stamp.nanosec`.
    pub nanosec: u32,
    /// `frame_id`.
    pub frame_id: String,
}

impl Header {
    /// Reads a header.
    pub fn read(c: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            sec: c.i32("header.stamp.sec")?,
            nanosec: c.u32("header.stamp.nanosec")?,
            frame_id: c.string("header.frame_id")?,
        })
    }
}

/// Decodes a `std_msgs/msg/String`.
pub fn read_string(buf: &[u8]) -> Result<String, CdrError> {
    CdrReader::new(buf)?.string("data")
}

/// Decodes a `std_msgs/msg/UInt32`.
pub fn read_u32(buf: &[u8]) -> Result<u32, CdrError> {
    CdrReader::new(buf)?.u32("data")
}

/// `sensor_msgs/msg/CompressedImage`, borrowing the payload.
#[derive(Debug, Clone)]
pub struct CompressedImage<'a> {
    /// Header (the SDK stores the record time here, not the frame timestamp).
    pub header: Header,
    /// Format string, e.g. `rgb8; png compressed bgr8` or `16UC1; compressedDepth png`.
    pub format: String,
    /// Compressed bytes.
    pub data: &'a [u8],
}

impl<'a> CompressedImage<'a> {
    /// Decodes the message.
    pub fn read(buf: &'a [u8]) -> Result<Self, CdrError> {
        let mut c = CdrReader::new(buf)?;
        Ok(Self {
            header: Header::read(&mut c)?,
            format: c.string("format")?,
            data: c.bytes("data")?,
        })
    }
}

/// The vector parts of a `sensor_msgs/msg/Imu`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Imu {
    /// Angular velocity (rad/s).
    pub angular_velocity: [f64; 3],
    /// Linear acceleration (m/s²).
    pub linear_acceleration: [f64; 3],
}

impl Imu {
    /// Decodes the message (orientation and covariances are read and discarded).
    pub fn read(buf: &[u8]) -> Result<Self, CdrError> {
        let mut c = CdrReader::new(buf)?;
        Header::read(&mut c)?;
        c.f64s::<4>("orientation")?;
        c.f64s::<9>("orientation_covariance")?;
        let angular_velocity = c.f64s::<3>("angular_velocity")?;
        c.f64s::<9>("angular_velocity_covariance")?;
        let linear_acceleration = c.f64s::<3>("linear_acceleration")?;
        Ok(Self {
            angular_velocity,
            linear_acceleration,
        })
    }
}

/// `sensor_msgs/msg/Image`, borrowing the pixels.
#[derive(Debug, Clone)]
pub struct Image<'a> {
    /// Header (realsense-ros: the frame timestamp and the optical frame id).
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`rgb8`, `16UC1`, …).
    pub encoding: String,
    /// Non-zero when multi-byte values are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// Pixel bytes.
    pub data: &'a [u8],
}

impl<'a> Image<'a> {
    /// Decodes the message.
    pub fn read(buf: &'a [u8]) -> Result<Self, CdrError> {
        let mut c = CdrReader::new(buf)?;
        Ok(Self {
            header: Header::read(&mut c)?,
            height: c.u32("height")?,
            width: c.u32("width")?,
            encoding: c.string("encoding")?,
            is_bigendian: c.u8("is_bigendian")?,
            step: c.u32("step")?,
            data: c.bytes("data")?,
        })
    }
}

/// The calibration fields of a `sensor_msgs/msg/CameraInfo` (R, P, binning and ROI are read
/// past only as far as needed: they follow K and are not used).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfo {
    /// Header.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// `plumb_bob`, `rational_polynomial`, `equidistant`, …
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Row-major camera matrix `[fx 0 cx; 0 fy cy; 0 0 1]`.
    pub k: [f64; 9],
}

impl CameraInfo {
    /// Decodes the message.
    pub fn read(buf: &[u8]) -> Result<Self, CdrError> {
        let mut c = CdrReader::new(buf)?;
        Ok(Self {
            header: Header::read(&mut c)?,
            height: c.u32("height")?,
            width: c.u32("width")?,
            distortion_model: c.string("distortion_model")?,
            d: c.f64_seq("d")?,
            k: c.f64s::<9>("k")?,
        })
    }
}

/// One `geometry_msgs/msg/TransformStamped`: `p_parent = R(rotation) · p_child + translation`.
#[derive(Debug, Clone, PartialEq)]
pub struct TransformStamped {
    /// Header; `frame_id` is the parent frame.
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// Translation (m).
    pub translation: [f64; 3],
    /// Rotation quaternion `x, y, z, w`.
    pub rotation: [f64; 4],
}

/// Decodes a `tf2_msgs/msg/TFMessage`.
pub fn read_tf_message(buf: &[u8]) -> Result<Vec<TransformStamped>, CdrError> {
    let mut c = CdrReader::new(buf)?;
    let n = c.u32("transforms")? as usize;
    // Each element takes at least 80 bytes: no allocation beyond what the message can hold.
    let mut out = Vec::with_capacity(n.min(c.remaining() / 80));
    for _ in 0..n {
        out.push(TransformStamped {
            header: Header::read(&mut c)?,
            child_frame_id: c.string("child_frame_id")?,
            translation: c.f64s::<3>("transform.translation")?,
            rotation: c.f64s::<4>("transform.rotation")?,
        });
    }
    Ok(out)
}

/// Decodes a `realsense2_camera_msgs/msg/Extrinsics` (ROS 2: no header): the SDK's
/// `rs2_extrinsics` as `float64`, rotation column-major, translation in metres.
pub fn read_extrinsics(buf: &[u8]) -> Result<([f64; 9], [f64; 3]), CdrError> {
    let mut c = CdrReader::new(buf)?;
    Ok((c.f64s::<9>("rotation")?, c.f64s::<3>("translation")?))
}

/// Splits a librealsense `key=value;key=value;` string into pairs (keys and values trimmed;
/// empty items skipped; an item without `=` gets an empty value).
pub fn key_values(s: &str) -> Vec<(String, String)> {
    s.split(';')
        .map(str::trim)
        .filter(|item| !item.is_empty())
        .map(|item| match item.split_once('=') {
            Some((k, v)) => (k.trim().to_string(), v.trim().to_string()),
            None => (item.to_string(), String::new()),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_aligned_fields_and_skips_garbage_padding() {
        // header {sec 0, nanosec 865, "Depth"}, format "ab", data [1,2,3]; padding bytes 0xEE.
        let mut m = vec![0, 1, 0, 0];
        m.extend(0i32.to_le_bytes());
        m.extend(865u32.to_le_bytes());
        m.extend(6u32.to_le_bytes());
        m.extend(b"Depth\0");
        m.extend([0xEE, 0xEE]); // align to 4
        m.extend(3u32.to_le_bytes());
        m.extend(b"ab\0");
        m.push(0xEE);
        m.extend(3u32.to_le_bytes());
        m.extend([1, 2, 3]);
        let img = CompressedImage::read(&m).expect("decodes");
        assert_eq!(img.header.nanosec, 865);
        assert_eq!(img.header.frame_id, "Depth");
        assert_eq!(img.format, "ab");
        assert_eq!(img.data, &[1, 2, 3]);
    }

    #[test]
    fn rejects_lengths_past_the_end() {
        let mut m = vec![0, 1, 0, 0];
        m.extend(u32::MAX.to_le_bytes());
        let e = read_string(&m).unwrap_err();
        assert_eq!(e.offset, 8);
        assert!(e.reason.contains("needs"), "{e}");
        assert!(CdrReader::new(&[0, 1]).is_err());
        assert!(CdrReader::new(&[9, 9, 0, 0]).is_err());
    }

    #[test]
    fn big_endian_encapsulation() {
        let mut m = vec![0, 0, 0, 0];
        m.extend(7u32.to_be_bytes());
        assert_eq!(read_u32(&m), Ok(7));
    }

    #[test]
    fn splits_key_values() {
        assert_eq!(
            key_values("encoding=Z16;fps=30;"),
            vec![
                ("encoding".to_string(), "Z16".to_string()),
                ("fps".to_string(), "30".to_string())
            ]
        );
    }
}
