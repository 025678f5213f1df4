//! Writes RealSense recordings in the ROS1 bag layout of SDK ≤ 2.57 (what `rs2::recorder`
//! writes), so that librealsense / pyrealsense2 play them back and [`super::RealSenseBag`]
//! reads them.
//!
//! Checked against bags written by the SDK itself (`shared/fixtures/realsense`): the same
//! topics, the same message definitions and md5sums (the texts in `rs_msgdefs/`, copied
//! from those files; librealsense compares md5sums), `/file_version` 4, device and sensor info,
//! the `Depth_Units` and `Frames_Queue_Size` options with their descriptions, `StreamInfo`,
//! `CameraInfo` (K and D as f64 holding the f32 values), a `tf` per video stream (depth the
//! identity, colour the depth→colour extrinsic, quaternion stored as the SDK does), images with
//! `header.frame_id = "1"` and the 4-byte depth-units trailer, per-frame metadata, and
//! `sensor_msgs/Imu` accelerometer samples with their `ImuIntrinsic`. Static topics are
//! recorded at 1 ns; frames at 1 µs + their offset from the first frame, so the record order
//! is the frame order.

use std::path::Path;

use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

use super::rosbag1_writer::{BagWriteError, BagWriter, Compression, ConnectionSpec};
use crate::camera::{Extrinsics, Intrinsics};

/// `/file_version` written by SDK 2.5x.
pub const FILE_VERSION: u32 = 4;
/// The identity as the SDK writes it (w negated).
const IDENTITY_QUATERNION: [f64; 4] = [0.0, 0.0, 0.0, -1.0];
/// Record time of the static topics (ns), as the SDK writes.
const STATIC_TIME_NS: u64 = 1;

const MD5_UINT32: &str = "304a39449588c7f8ce2df6e8001c5fce";
const MD5_STREAM_INFO: &str = "311d7e24eac31bb87271d041bf70ff7d";
const MD5_CAMERA_INFO: &str = "c9a58c1b0b154e0e6da7578cb991d214";
const MD5_IMU_INTRINSIC: &str = "aebdc2f8f9726f1c3ca823ab56e47429";
const MD5_KEY_VALUE: &str = "cf57fdc6617a881a88c16e768132149c";
const MD5_FLOAT32: &str = "73fcbf46b49191e672908e50842a83d4";
const MD5_STRING: &str = "992ce8a1687cec8c8bd883ec73ca41d1";
const MD5_IMAGE: &str = "060021388200f6f0f447d0fcd9c64743";
const MD5_TRANSFORM: &str = "ac9eff44abf714214112b05d54a3cf9b";
const MD5_IMU: &str = "6a62c6daae103f4ff57a132d6f95cec2";

fn conn_spec(topic: &str, msg_type: &str) -> ConnectionSpec {
    let (md5, def) = match msg_type {
        "std_msgs/UInt32" => (MD5_UINT32, include_str!("rs_msgdefs/std_msgs__UInt32.msg")),
        "realsense_msgs/StreamInfo" => (
            MD5_STREAM_INFO,
            include_str!("rs_msgdefs/realsense_msgs__StreamInfo.msg"),
        ),
        "sensor_msgs/CameraInfo" => (
            MD5_CAMERA_INFO,
            include_str!("rs_msgdefs/sensor_msgs__CameraInfo.msg"),
        ),
        "realsense_msgs/ImuIntrinsic" => (
            MD5_IMU_INTRINSIC,
            include_str!("rs_msgdefs/realsense_msgs__ImuIntrinsic.msg"),
        ),
        "diagnostic_msgs/KeyValue" => (
            MD5_KEY_VALUE,
            include_str!("rs_msgdefs/diagnostic_msgs__KeyValue.msg"),
        ),
        "std_msgs/Float32" => (
            MD5_FLOAT32,
            include_str!("rs_msgdefs/std_msgs__Float32.msg"),
        ),
        "std_msgs/String" => (MD5_STRING, include_str!("rs_msgdefs/std_msgs__String.msg")),
        "sensor_msgs/Image" => (MD5_IMAGE, include_str!("rs_msgdefs/sensor_msgs__Image.msg")),
        "geometry_msgs/Transform" => (
            MD5_TRANSFORM,
            include_str!("rs_msgdefs/geometry_msgs__Transform.msg"),
        ),
        "sensor_msgs/Imu" => (MD5_IMU, include_str!("rs_msgdefs/sensor_msgs__Imu.msg")),
        other => unreachable!("no message definition for {other}"),
    };
    ConnectionSpec {
        topic: topic.to_string(),
        msg_type: msg_type.to_string(),
        md5sum: md5.to_string(),
        definition: def.to_string(),
    }
}

/// ROS serialisation helpers (little-endian, `u32`-prefixed strings and arrays).
#[derive(Default)]
struct Ser(Vec<u8>);

impl Ser {
    fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f32(&mut self, v: f32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f64s(&mut self, v: &[f64]) -> &mut Self {
        for x in v {
            self.f64(*x);
        }
        self
    }
    fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32);
        self.0.extend_from_slice(s.as_bytes());
        self
    }
    fn header(&mut self, seq: u32, stamp_ns: u64, frame_id: &str) -> &mut Self {
        let (sec, nsec) = split_ns(stamp_ns);
        self.u32(seq).u32(sec).u32(nsec).string(frame_id)
    }
}

fn split_ns(ns: u64) -> (u32, u32) {
    ((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

/// The frame timestamp (ms) librealsense reports for a header stamp of `ns` nanoseconds:
/// `(sec + 1e-9·nsec)·1000` in f64, bit for bit.
pub fn sdk_timestamp_ms(ns: u64) -> f64 {
    let (sec, nsec) = split_ns(ns);
    (f64::from(sec) + 1e-9 * f64::from(nsec)) * 1000.0
}

/// The quaternion `(x, y, z, w)` librealsense stores for a rotation `r` (row-major, p' = r·p),
/// rounded to f32 as the SDK does, with the sign chosen so that `w ≤ 0` (identity is written as
/// `(0, 0, 0, −1)`, as in SDK recordings). [`Extrinsics::from_ros_transform`] reads it back.
pub fn sdk_quaternion(r: &Matrix3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let (x, y, z, w) = (q.i, q.j, q.k, q.w);
    // q and −q are the same rotation; the sign only mimics the SDK's files.
    let s = if w > 0.0 { -1.0 } else { 1.0 };
    [x * s, y * s, z * s, w * s].map(|v| f64::from(v as f32))
}

/// What a recording declares.
#[derive(Debug, Clone)]
pub struct RealSenseBagSpec {
    /// Colour stream intrinsics (rgb8).
    pub color: Intrinsics,
    /// Depth stream intrinsics (z16).
    pub depth: Intrinsics,
    /// Depth → colour rotation (row-major, `p_color = R·p_depth + t`).
    pub depth_to_color_rotation: Matrix3<f64>,
    /// Depth → colour translation (metres).
    pub depth_to_color_translation: [f64; 3],
    /// Metres per depth unit.
    pub depth_units: f32,
    /// Frame rate of both video streams.
    pub fps: u32,
    /// Accelerometer rate, or `None` for no motion module.
    pub accel_fps: Option<u32>,
    /// Chunk compression.
    pub compression: Compression,
    /// Device name written to `/device_0/info`.
    pub device_name: String,
    /// Serial number written to `/device_0/info`.
    pub serial: String,
}

impl RealSenseBagSpec {
    /// The depth→colour extrinsic exactly as the SDK (and [`super::RealSenseBag`]) will read it
    /// back from the written `tf` messages (f32, quaternion-derived).
    pub fn sdk_depth_to_color(&self) -> Extrinsics {
        let t = self.depth_to_color_translation.map(|v| f64::from(v as f32));
        let color =
            Extrinsics::from_ros_transform(t, sdk_quaternion(&self.depth_to_color_rotation));
        let depth = Extrinsics::from_ros_transform([0.0; 3], IDENTITY_QUATERNION);
        // The SDK composes the two registrations (f32), which can move the translation by an
        // ulp: use its formula, not the written values.
        super::realsense_bag::depth_to_color_from_tf(Some((0, depth)), Some((0, color)))
            .expect("same group")
    }
}

/// Connection ids of the per-frame topics.
#[derive(Debug, Clone, Copy)]
struct Conns {
    depth: u32,
    depth_meta: u32,
    color: u32,
    color_meta: u32,
    accel: Option<(u32, u32)>,
}

/// A RealSense bag being written (see the module docs).
#[derive(Debug)]
pub struct RealSenseBagWriter {
    bag: BagWriter,
    spec: RealSenseBagSpec,
    conns: Conns,
    t0_ns: Option<u64>,
}

impl RealSenseBagWriter {
    /// Creates the file and writes the static topics.
    pub fn create(path: &Path, spec: RealSenseBagSpec) -> Result<Self, BagWriteError> {
        let mut bag = BagWriter::create(path, spec.compression)?;
        let t = STATIC_TIME_NS;
        let put = |bag: &mut BagWriter, topic: &str, ty: &str, data: &[u8]| {
            let c = bag.add_connection(conn_spec(topic, ty));
            bag.write_message(c, t, data).map(|_| c)
        };
        put(
            &mut bag,
            "/file_version",
            "std_msgs/UInt32",
            &Ser::default().u32(FILE_VERSION).0,
        )?;
        let stream_info = |fps: u32, enc: &str| Ser::default().u32(fps).string(enc).u8(1).0.clone();
        put(
            &mut bag,
            "/device_0/sensor_0/Depth_0/info",
            "realsense_msgs/StreamInfo",
            &stream_info(spec.fps, "mono16"),
        )?;
        put(
            &mut bag,
            "/device_0/sensor_0/Depth_0/info/camera_info",
            "sensor_msgs/CameraInfo",
            &camera_info(&spec.depth),
        )?;
        put(
            &mut bag,
            "/device_0/sensor_1/Color_0/info",
            "realsense_msgs/StreamInfo",
            &stream_info(spec.fps, "rgb8"),
        )?;
        put(
            &mut bag,
            "/device_0/sensor_1/Color_0/info/camera_info",
            "sensor_msgs/CameraInfo",
            &camera_info(&spec.color),
        )?;
        if let Some(fps) = spec.accel_fps {
            put(
                &mut bag,
                "/device_0/sensor_2/Accel_0/info",
                "realsense_msgs/StreamInfo",
                &stream_info(fps, "MOTION_XYZ32F"),
            )?;
            let mut s = Ser::default();
            for v in [1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0.] {
                s.f32(v);
            }
            for _ in 0..6 {
                s.f32(0.0);
            }
            put(
                &mut bag,
                "/device_0/sensor_2/Accel_0/imu_intrinsic",
                "realsense_msgs/ImuIntrinsic",
                &s.0,
            )?;
        }
        let kv = |k: &str, v: &str| Ser::default().string(k).string(v).0.clone();
        let dev = bag.add_connection(conn_spec("/device_0/info", "diagnostic_msgs/KeyValue"));
        for (k, v) in [
            ("Name", spec.device_name.as_str()),
            ("Serial Number", spec.serial.as_str()),
            ("Firmware Version", "0.0.0.0"),
            ("Product Line", "D400"),
        ] {
            bag.write_message(dev, t, &kv(k, v))?;
        }
        let mut sensors = vec![(0, "Stereo Module"), (1, "RGB Camera")];
        if spec.accel_fps.is_some() {
            sensors.push((2, "Motion Module"));
        }
        for (i, name) in sensors {
            let p = format!("/device_0/sensor_{i}");
            put(
                &mut bag,
                &format!("{p}/info"),
                "diagnostic_msgs/KeyValue",
                &kv("Name", name),
            )?;
            let mut options = vec![(
                "Frames_Queue_Size",
                16.0f32,
                "Max number of frames you can hold at a given time. Increasing this number \
                 will reduce frame drops but increase latency, and vice versa",
            )];
            if i == 0 {
                options.push((
                    "Depth_Units",
                    spec.depth_units,
                    "Number of meters represented by a single depth unit",
                ));
            }
            for (name, value, desc) in options {
                put(
                    &mut bag,
                    &format!("{p}/option/{name}/value"),
                    "std_msgs/Float32",
                    &Ser::default().f32(value).0,
                )?;
                put(
                    &mut bag,
                    &format!("{p}/option/{name}/description"),
                    "std_msgs/String",
                    &Ser::default().string(desc).0,
                )?;
            }
        }
        // Extrinsics: depth is the reference of group 0; colour holds depth→colour.
        let tf = |t: [f64; 3], q: [f64; 4]| Ser::default().f64s(&t).f64s(&q).0.clone();
        put(
            &mut bag,
            "/device_0/sensor_0/Depth_0/tf/0",
            "geometry_msgs/Transform",
            &tf([0.0; 3], IDENTITY_QUATERNION),
        )?;
        put(
            &mut bag,
            "/device_0/sensor_1/Color_0/tf/0",
            "geometry_msgs/Transform",
            &tf(
                spec.depth_to_color_translation.map(|v| f64::from(v as f32)),
                sdk_quaternion(&spec.depth_to_color_rotation),
            ),
        )?;
        let conns = Conns {
            depth: bag.add_connection(conn_spec(
                "/device_0/sensor_0/Depth_0/image/data",
                "sensor_msgs/Image",
            )),
            depth_meta: bag.add_connection(conn_spec(
                "/device_0/sensor_0/Depth_0/image/metadata",
                "diagnostic_msgs/KeyValue",
            )),
            color: bag.add_connection(conn_spec(
                "/device_0/sensor_1/Color_0/image/data",
                "sensor_msgs/Image",
            )),
            color_meta: bag.add_connection(conn_spec(
                "/device_0/sensor_1/Color_0/image/metadata",
                "diagnostic_msgs/KeyValue",
            )),
            accel: spec.accel_fps.map(|_| {
                (
                    bag.add_connection(conn_spec(
                        "/device_0/sensor_2/Accel_0/imu/data",
                        "sensor_msgs/Imu",
                    )),
                    bag.add_connection(conn_spec(
                        "/device_0/sensor_2/Accel_0/imu/metadata",
                        "diagnostic_msgs/KeyValue",
                    )),
                )
            }),
        };
        Ok(Self {
            bag,
            spec,
            conns,
            t0_ns: None,
        })
    }

    /// What the recording declares.
    pub fn spec(&self) -> &RealSenseBagSpec {
        &self.spec
    }

    fn record_time(&mut self, stamp_ns: u64) -> u64 {
        let t0 = *self.t0_ns.get_or_insert(stamp_ns);
        1_000 + stamp_ns.saturating_sub(t0)
    }

    fn metadata(
        &mut self,
        conn: u32,
        t: u64,
        seq: u32,
        stamp_ns: u64,
    ) -> Result<(), BagWriteError> {
        let us = stamp_ns / 1_000;
        for (k, v) in [
            ("system_time", "0.000000".to_string()),
            ("timestamp_domain", "Global Time".to_string()),
            ("Frame Counter", seq.to_string()),
            ("Frame Timestamp", us.to_string()),
        ] {
            self.bag
                .write_message(conn, t, &Ser::default().string(k).string(&v).0)?;
        }
        Ok(())
    }

    /// Writes a depth frame (z16, `width·height` values) with frame number `seq` and header
    /// stamp `stamp_ns` (frame timestamp = [`sdk_timestamp_ms`]).
    pub fn write_depth(
        &mut self,
        seq: u32,
        stamp_ns: u64,
        depth: &[u16],
    ) -> Result<(), BagWriteError> {
        let intr = self.spec.depth;
        assert_eq!(depth.len(), intr.pixel_count(), "depth image size");
        let mut bytes = Vec::with_capacity(depth.len() * 2);
        for v in depth {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let t = self.record_time(stamp_ns);
        let msg = image_msg(
            seq,
            stamp_ns,
            &intr,
            "mono16",
            2,
            &bytes,
            self.spec.depth_units,
        );
        self.bag.write_message(self.conns.depth, t, &msg)?;
        self.metadata(self.conns.depth_meta, t, seq, stamp_ns)
    }

    /// Writes a colour frame (rgb8, `width·height·3` bytes).
    pub fn write_color(
        &mut self,
        seq: u32,
        stamp_ns: u64,
        rgb: &[u8],
    ) -> Result<(), BagWriteError> {
        let intr = self.spec.color;
        assert_eq!(rgb.len(), intr.pixel_count() * 3, "colour image size");
        let t = self.record_time(stamp_ns);
        let msg = image_msg(seq, stamp_ns, &intr, "rgb8", 3, rgb, 0.0);
        self.bag.write_message(self.conns.color, t, &msg)?;
        self.metadata(self.conns.color_meta, t, seq, stamp_ns)
    }

    /// Writes an accelerometer sample (m/s², depth-camera axes). No-op without a motion module.
    pub fn write_accel(
        &mut self,
        seq: u32,
        stamp_ns: u64,
        xyz: [f32; 3],
    ) -> Result<(), BagWriteError> {
        let Some((data, meta)) = self.conns.accel else {
            return Ok(());
        };
        let t = self.record_time(stamp_ns);
        let mut s = Ser::default();
        s.header(seq, stamp_ns, "1");
        s.f64s(&[0.0; 4]).f64s(&[0.0; 9]);
        s.f64s(&[0.0; 3]).f64s(&[0.0; 9]);
        s.f64s(&xyz.map(f64::from)).f64s(&[0.0; 9]);
        self.bag.write_message(data, t, &s.0)?;
        for (k, v) in [
            ("system_time", "0.000000"),
            ("timestamp_domain", "Global Time"),
        ] {
            self.bag
                .write_message(meta, t, &Ser::default().string(k).string(v).0)?;
        }
        Ok(())
    }

    /// Writes the index and closes the file; returns its size in bytes.
    pub fn finish(self) -> Result<u64, BagWriteError> {
        self.bag.finish()
    }
}

fn camera_info(i: &Intrinsics) -> Vec<u8> {
    let mut s = Ser::default();
    s.header(0, 0, "");
    s.u32(i.height).u32(i.width).string(i.model.sdk_name());
    s.u32(5).f64s(&i.coeffs.map(f64::from));
    let (fx, fy, ppx, ppy) = (
        f64::from(i.fx),
        f64::from(i.fy),
        f64::from(i.ppx),
        f64::from(i.ppy),
    );
    s.f64s(&[fx, 0.0, ppx, 0.0, fy, ppy, 0.0, 0.0, 1.0]);
    s.f64s(&[0.0; 9]).f64s(&[0.0; 12]);
    s.u32(0).u32(0); // binning
    s.u32(0).u32(0).u32(0).u32(0).u8(0); // roi
    s.0
}

fn image_msg(
    seq: u32,
    stamp_ns: u64,
    intr: &Intrinsics,
    encoding: &str,
    bpp: u32,
    data: &[u8],
    depth_units: f32,
) -> Vec<u8> {
    let mut s = Ser(Vec::with_capacity(data.len() + 64));
    s.header(seq, stamp_ns, "1");
    s.u32(intr.height).u32(intr.width).string(encoding).u8(0);
    s.u32(intr.width * bpp).u32(data.len() as u32);
    s.0.extend_from_slice(data);
    s.f32(depth_units);
    s.0
}
