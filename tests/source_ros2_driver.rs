//! ROS 2 bags as the realsense-ros driver records them, built here (MCAP with the `mcap`
//! writer, sqlite `.db3` with the rosbag2 schema) from known pixels, intrinsics, extrinsics and
//! stamps, read back through `manipulens::source::open`. CDR bytes come from the small writer
//! below (XCDR1 little-endian, alignment counted after the 4-byte encapsulation header), not
//! from the crate's decoder.

use crate::sourcecheck;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use manipulens::camera::{AlignContext, AlignMethod, DistortionModel};
use manipulens::source::{self, inspect, CaptureFormat, RgbdFrame, SourceError};

/// Minimal CDR writer.
pub(crate) struct Cdr(Vec<u8>);

impl Cdr {
    pub(crate) fn new() -> Self {
        Cdr(vec![0, 1, 0, 0])
    }
    pub(crate) fn align(&mut self, n: usize) {
        while !(self.0.len() - 4).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    pub(crate) fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    pub(crate) fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.0.extend(v.to_le_bytes());
        self
    }
    pub(crate) fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.0.extend(v.to_le_bytes());
        self
    }
    pub(crate) fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.0.extend(v.to_le_bytes());
        self
    }
    pub(crate) fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.0.extend(s.as_bytes());
        self.0.push(0);
        self
    }
    pub(crate) fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.u32(b.len() as u32);
        self.0.extend(b);
        self
    }
    pub(crate) fn header(&mut self, sec: i32, nanosec: u32, frame: &str) -> &mut Self {
        self.i32(sec).u32(nanosec).string(frame)
    }
    pub(crate) fn done(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.0)
    }
}

pub(crate) fn image(
    stamp: (i32, u32),
    frame: &str,
    w: u32,
    h: u32,
    enc: &str,
    step: u32,
    data: &[u8],
) -> Vec<u8> {
    Cdr::new()
        .header(stamp.0, stamp.1, frame)
        .u32(h)
        .u32(w)
        .string(enc)
        .u8(0)
        .u32(step)
        .bytes(data)
        .done()
}

pub(crate) struct Cam {
    pub(crate) w: u32,
    pub(crate) h: u32,
    pub(crate) fx: f64,
    pub(crate) fy: f64,
    pub(crate) cx: f64,
    pub(crate) cy: f64,
    pub(crate) d: Vec<f64>,
    pub(crate) model: &'static str,
}

pub(crate) fn camera_info(stamp: (i32, u32), frame: &str, c: &Cam) -> Vec<u8> {
    let mut m = Cdr::new();
    m.header(stamp.0, stamp.1, frame)
        .u32(c.h)
        .u32(c.w)
        .string(c.model)
        .u32(c.d.len() as u32);
    for v in &c.d {
        m.f64(*v);
    }
    for v in [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0] {
        m.f64(v);
    }
    for v in [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] {
        m.f64(v); // R
    }
    for v in [
        c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
    ] {
        m.f64(v); // P
    }
    m.u32(0).u32(0); // binning
    m.u32(0).u32(0).u32(0).u32(0).u8(0); // roi
    m.done()
}

/// (parent, child, translation, quaternion x y z w)
type Tf = (&'static str, &'static str, [f64; 3], [f64; 4]);

fn tf_message(tfs: &[Tf]) -> Vec<u8> {
    let mut m = Cdr::new();
    m.u32(tfs.len() as u32);
    for (parent, child, t, q) in tfs {
        m.header(0, 0, parent).string(child);
        for v in t.iter().chain(q) {
            m.f64(*v);
        }
    }
    m.done()
}

pub(crate) fn imu(stamp: (i32, u32), frame: &str, accel: [f64; 3]) -> Vec<u8> {
    let mut m = Cdr::new();
    m.header(stamp.0, stamp.1, frame);
    for v in [0.0, 0.0, 0.0, 1.0] {
        m.f64(v);
    }
    for _ in 0..9 {
        m.f64(0.0);
    }
    for _ in 0..3 {
        m.f64(0.0); // angular velocity
    }
    for _ in 0..9 {
        m.f64(0.0);
    }
    for v in accel {
        m.f64(v);
    }
    for _ in 0..9 {
        m.f64(0.0);
    }
    m.done()
}

pub(crate) const NS: &str = "/camera/camera";
const W: u32 = 8;
const H: u32 = 6;
pub(crate) const SEC: i32 = 1_700_000_000;
/// Optical frame rotation of the driver's tf tree (x right, y down, z forward from x forward,
/// y left, z up).
pub(crate) const OPTICAL: [f64; 4] = [-0.5, 0.5, -0.5, 0.5];

pub(crate) fn color_cam() -> Cam {
    Cam {
        w: W,
        h: H,
        fx: 6.5,
        fy: 6.25,
        cx: 3.75,
        cy: 2.5,
        d: vec![0.125, -0.25, 0.0, 0.0, 0.0625],
        model: "plumb_bob",
    }
}

fn depth_cam() -> Cam {
    Cam {
        w: W,
        h: H,
        fx: 5.5,
        fy: 5.5,
        cx: 3.5,
        cy: 2.5,
        d: vec![0.0; 5],
        model: "plumb_bob",
    }
}

pub(crate) fn stamp(i: u32) -> (i32, u32) {
    (SEC, 5_000_000 + i * 33_333_333)
}

pub(crate) fn stamp_ms(s: (i32, u32)) -> f64 {
    f64::from(s.0) * 1000.0 + f64::from(s.1) / 1e6
}

fn rgb_at(i: u32, x: u32, y: u32) -> [u8; 3] {
    [
        (10 * x + i) as u8,
        (20 * y + i) as u8,
        (x * y + 3 * i) as u8,
    ]
}

fn depth_at(i: u32, x: u32, y: u32) -> u16 {
    (1000 + 100 * i + 10 * y + x) as u16
}

#[derive(Clone, Copy, PartialEq)]
enum Depth {
    Aligned,
    RawWithExtrinsicsTopic,
    RawWithTfOnly,
    None,
}

const FRAMES: u32 = 4;
const EXTR_R: [f64; 9] = [
    0.999_9, 0.001_5, -0.002_5, -0.001_5, 0.999_9, 0.000_5, 0.002_5, -0.000_5, 0.999_9,
];
const EXTR_T: [f64; 3] = [0.015, 0.000_25, -0.000_125];

/// The driver's messages in record order: (topic, type, payload).
fn messages(depth: Depth, color_enc: &str) -> Vec<(String, &'static str, Vec<u8>)> {
    messages_in(NS, depth, color_enc)
}

fn messages_in(ns: &str, depth: Depth, color_enc: &str) -> Vec<(String, &'static str, Vec<u8>)> {
    messages_with(ns, depth, color_enc, FRAMES, (W, H))
}

/// An aligned-depth rgb8 bag of `frames` frames of `w`×`h` (the mutation tests' recording).
pub(crate) fn messages_sized(frames: u32, w: u32, h: u32) -> Vec<(String, &'static str, Vec<u8>)> {
    messages_with(NS, Depth::Aligned, "rgb8", frames, (w, h))
}

/// [`messages_in`] with a frame count and an image size.
fn messages_with(
    ns: &str,
    depth: Depth,
    color_enc: &str,
    frames: u32,
    (w, h): (u32, u32),
) -> Vec<(String, &'static str, Vec<u8>)> {
    let sized = |c: Cam| Cam { w, h, ..c };
    let img = "sensor_msgs/msg/Image";
    let info = "sensor_msgs/msg/CameraInfo";
    let mut out = Vec::new();
    out.push((
        "/tf_static".to_string(),
        "tf2_msgs/msg/TFMessage",
        tf_message(&[
            (
                "camera_link",
                "camera_depth_frame",
                [0.0; 3],
                [0.0, 0.0, 0.0, 1.0],
            ),
            (
                "camera_depth_frame",
                "camera_depth_optical_frame",
                [0.0; 3],
                OPTICAL,
            ),
            (
                "camera_link",
                "camera_color_frame",
                [0.0, 0.015, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ),
            (
                "camera_color_frame",
                "camera_color_optical_frame",
                [0.0; 3],
                OPTICAL,
            ),
        ]),
    ));
    if depth == Depth::RawWithExtrinsicsTopic {
        let mut m = Cdr::new();
        for v in EXTR_R.iter().chain(&EXTR_T) {
            m.f64(*v);
        }
        out.push((
            format!("{ns}/extrinsics/depth_to_color"),
            "realsense2_camera_msgs/msg/Extrinsics",
            m.done(),
        ));
    }
    out.push((
        "/rosout".into(),
        "rcl_interfaces/msg/Log",
        Cdr::new().header(SEC, 0, "x").done(),
    ));
    for i in 0..frames {
        let s = stamp(i);
        let (bpp, order): (usize, &[usize]) = match color_enc {
            "rgb8" => (3, &[0, 1, 2]),
            "8UC3" => (3, &[0, 1, 2]), // not a colour encoding the reader accepts
            "bgr8" => (3, &[2, 1, 0]),
            "rgba8" => (4, &[0, 1, 2]),
            "bgra8" => (4, &[2, 1, 0]),
            other => panic!("{other}"),
        };
        // Rows padded by 4 bytes to check `step`.
        let step = w as usize * bpp + 4;
        let mut px = vec![0xEEu8; step * h as usize];
        for y in 0..h {
            for x in 0..w {
                let c = rgb_at(i, x, y);
                let o = y as usize * step + x as usize * bpp;
                for (k, &ch) in order.iter().enumerate() {
                    px[o + k] = c[ch];
                }
            }
        }
        out.push((
            format!("{ns}/color/image_raw"),
            img,
            image(
                s,
                "camera_color_optical_frame",
                w,
                h,
                color_enc,
                step as u32,
                &px,
            ),
        ));
        out.push((
            format!("{ns}/color/camera_info"),
            info,
            camera_info(s, "camera_color_optical_frame", &sized(color_cam())),
        ));
        let mut d = Vec::new();
        for y in 0..h {
            for x in 0..w {
                d.extend(depth_at(i, x, y).to_le_bytes());
            }
        }
        match depth {
            Depth::Aligned => {
                out.push((
                    format!("{ns}/aligned_depth_to_color/image_raw"),
                    img,
                    image(s, "camera_color_optical_frame", w, h, "16UC1", w * 2, &d),
                ));
                out.push((
                    format!("{ns}/aligned_depth_to_color/camera_info"),
                    info,
                    camera_info(s, "camera_color_optical_frame", &sized(color_cam())),
                ));
            }
            Depth::RawWithExtrinsicsTopic | Depth::RawWithTfOnly => {
                out.push((
                    format!("{ns}/depth/image_rect_raw"),
                    img,
                    image(s, "camera_depth_optical_frame", w, h, "16UC1", w * 2, &d),
                ));
                out.push((
                    format!("{ns}/depth/camera_info"),
                    info,
                    camera_info(s, "camera_depth_optical_frame", &sized(depth_cam())),
                ));
            }
            Depth::None => {}
        }
        out.push((
            format!("{ns}/accel/sample"),
            "sensor_msgs/msg/Imu",
            imu(
                s,
                "camera_accel_optical_frame",
                [0.25, -9.75, 0.5 + f64::from(i)],
            ),
        ));
    }
    out
}

pub(crate) fn write_mcap(
    path: &Path,
    msgs: &[(String, &'static str, Vec<u8>)],
    chunk: Option<u64>,
) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).expect("create"));
    let mut w = mcap::WriteOptions::new()
        .chunk_size(chunk)
        .create(f)
        .expect("writer");
    let mut channels: BTreeMap<String, u16> = BTreeMap::new();
    let mut schemas: BTreeMap<&str, u16> = BTreeMap::new();
    for (seq, (topic, ty, data)) in msgs.iter().enumerate() {
        let schema = *schemas.entry(ty).or_insert_with(|| {
            w.add_schema(ty, "ros2msg", b"# definition")
                .expect("schema")
        });
        let ch = *channels.entry(topic.clone()).or_insert_with(|| {
            w.add_channel(schema, topic, "cdr", &BTreeMap::new())
                .expect("channel")
        });
        let t = 1_000_000 * seq as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq as u32,
                log_time: t,
                publish_time: t,
            },
            data,
        )
        .expect("message");
    }
    w.finish().expect("finish");
}

pub(crate) fn write_db3(path: &Path, msgs: &[(String, &'static str, Vec<u8>)]) {
    let c = rusqlite::Connection::open(path).expect("db");
    c.execute_batch(
        "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
         INSERT INTO schema VALUES (4, 'humble');
         CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL);
         CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
             serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
             timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         CREATE INDEX timestamp_idx ON messages (timestamp ASC);",
    )
    .expect("schema");
    let mut ids: BTreeMap<String, i64> = BTreeMap::new();
    for (seq, (topic, ty, data)) in msgs.iter().enumerate() {
        let id = match ids.get(topic) {
            Some(&id) => id,
            None => {
                let id = ids.len() as i64 + 1;
                c.execute(
                    "INSERT INTO topics VALUES (?1, ?2, ?3, 'cdr', '')",
                    rusqlite::params![id, topic, ty],
                )
                .expect("topic");
                ids.insert(topic.clone(), id);
                id
            }
        };
        c.execute(
            "INSERT INTO messages(topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
            rusqlite::params![id, 1_000_000 * seq as i64, data],
        )
        .expect("message");
    }
}

fn read_all(path: &Path) -> (Vec<RgbdFrame>, Option<SourceError>) {
    let mut s = source::open(path).expect("opens");
    let mut frames = Vec::new();
    loop {
        match s.next_frame() {
            Ok(Some(f)) => frames.push(f),
            Ok(None) => return (frames, None),
            Err(e) => {
                assert!(matches!(s.next_frame(), Ok(None)), "error ends the stream");
                return (frames, Some(e));
            }
        }
    }
}

fn check_frames(frames: &[RgbdFrame], n: u32) {
    assert_eq!(frames.len(), n as usize);
    for (i, f) in frames.iter().enumerate() {
        let i = i as u32;
        assert_eq!(f.index, u64::from(i));
        assert_eq!(f.color_timestamp_ms, stamp_ms(stamp(i)), "frame {i}");
        assert_eq!(f.depth_timestamp_ms, stamp_ms(stamp(i)));
        assert_eq!(f.color_frame_number, u64::from(i));
        assert_eq!((f.color.width, f.color.height), (W, H));
        for y in 0..H {
            for x in 0..W {
                let o = 3 * (y * W + x) as usize;
                assert_eq!(
                    f.color.data[o..o + 3],
                    rgb_at(i, x, y),
                    "frame {i} ({x},{y})"
                );
                assert_eq!(f.depth.data[(y * W + x) as usize], depth_at(i, x, y));
            }
        }
        assert_eq!(f.depth.scale, 0.001);
        assert_eq!(
            f.depth.meters(1, 0),
            Some(f32::from(depth_at(i, 1, 0)) * 0.001)
        );
        // The accelerometer sample of frame i has the same stamp: it belongs to this pair.
        assert_eq!(f.accel.len(), 1, "frame {i} accel");
        assert_eq!(f.accel[0].xyz, [0.25, -9.75, 0.5 + i as f32]);
    }
}

fn check_color_intrinsics(k: &manipulens::camera::Intrinsics) {
    assert_eq!((k.width, k.height), (W, H));
    assert_eq!((k.fx, k.fy, k.ppx, k.ppy), (6.5, 6.25, 3.75, 2.5));
    // realsense-ros writes `plumb_bob` for the colour sensor's Inverse Brown-Conrady model.
    assert_eq!(k.model, DistortionModel::InverseBrownConrady);
    assert_eq!(k.coeffs, [0.125, -0.25, 0.0, 0.0, 0.0625]);
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

#[test]
fn aligned_mcap_reads_back_exactly() {
    let dir = tmp();
    // Wrong extension on purpose: detection is by content.
    let p = dir.path().join("capture.db3");
    write_mcap(&p, &messages(Depth::Aligned, "rgb8"), None);
    assert_eq!(source::sniff(&p).expect("sniff"), CaptureFormat::Mcap);
    let s = source::open(&p).expect("opens");
    assert_eq!(s.format_name(), "realsense-ros ROS 2 bag (MCAP)");
    let cal = s.calibration().clone();
    check_color_intrinsics(&cal.color);
    assert_eq!(cal.depth, cal.color);
    assert!(cal.depth_aligned_to_color);
    assert_eq!(
        cal.depth_to_color,
        manipulens::camera::Extrinsics::identity()
    );
    drop(s);
    let (frames, err) = read_all(&p);
    assert!(err.is_none(), "{err:?}");
    check_frames(&frames, FRAMES);
}

#[test]
fn aligned_db3_reads_back_exactly_and_every_colour_encoding() {
    let dir = tmp();
    for enc in ["rgb8", "bgr8", "rgba8", "bgra8"] {
        let p = dir.path().join(format!("{enc}.mcap")); // sqlite despite the name
        write_db3(&p, &messages(Depth::Aligned, enc));
        assert_eq!(source::sniff(&p).expect("sniff"), CaptureFormat::Sqlite);
        let s = source::open(&p).expect("opens");
        assert_eq!(s.format_name(), "realsense-ros ROS 2 bag (sqlite)");
        check_color_intrinsics(&s.calibration().color);
        let (frames, err) = read_all(&p);
        assert!(err.is_none(), "{enc}: {err:?}");
        check_frames(&frames, FRAMES);
    }
}

#[test]
fn raw_depth_uses_the_extrinsics_topic_and_aligns() {
    let dir = tmp();
    let p = dir.path().join("raw.bin");
    write_mcap(
        &p,
        &messages(Depth::RawWithExtrinsicsTopic, "rgb8"),
        Some(4096),
    );
    let (frames, err) = read_all(&p);
    assert!(err.is_none(), "{err:?}");
    check_frames(&frames, FRAMES);
    let cal = &frames[0].calibration;
    assert!(!cal.depth_aligned_to_color);
    let k = cal.depth;
    assert_eq!((k.fx, k.fy, k.ppx, k.ppy), (5.5, 5.5, 3.5, 2.5));
    assert_eq!(k.model, DistortionModel::BrownConrady);
    assert_eq!(cal.depth_to_color.rotation, EXTR_R.map(|v| v as f32));
    assert_eq!(cal.depth_to_color.translation, EXTR_T.map(|v| v as f32));
}

#[test]
fn raw_depth_extrinsic_from_tf_static_then_alignment() {
    let dir = tmp();
    let p = dir.path().join("raw_tf");
    write_db3(&p, &messages(Depth::RawWithTfOnly, "rgb8"));
    let (frames, err) = read_all(&p);
    assert!(err.is_none(), "{err:?}");
    check_frames(&frames, FRAMES);
    let cal = &frames[0].calibration;
    // Colour camera 15 mm to the left (+y of camera_link) of the depth camera: in optical
    // coordinates (x right) a point at the depth origin is at x = +15 mm for the colour camera.
    assert_eq!(
        cal.depth_to_color.rotation,
        [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    );
    assert_eq!(cal.depth_to_color.translation, [0.015, 0.0, 0.0]);

    // Alignment through camera::align: a flat wall at 1 m seen by two undistorted cameras
    // with the same intrinsics and a 20 mm baseline shifts by fx · 0.02 = 2 pixels.
    let mut same = cal.depth;
    same.fx = 100.0;
    same.fy = 100.0;
    same.model = DistortionModel::None;
    let mut e = cal.depth_to_color;
    e.translation = [0.02, 0.0, 0.0];
    let ctx = AlignContext::new(same, same, e, frames[0].depth.scale, AlignMethod::default());
    let wall = vec![1000u16; (W * H) as usize];
    let aligned = ctx.align(&wall).expect("aligns");
    for y in 0..H {
        for x in 0..W {
            let want = if x < 2 { 0 } else { 1000 };
            assert_eq!(aligned[(y * W + x) as usize], want, "({x},{y})");
        }
    }
}

#[test]
fn missing_colour_stream_is_an_error_naming_the_file() {
    let dir = tmp();
    let msgs: Vec<_> = messages(Depth::Aligned, "rgb8")
        .into_iter()
        .filter(|(t, _, _)| !t.contains("/color/"))
        .collect();
    for db3 in [false, true] {
        let p = dir
            .path()
            .join(if db3 { "nocolour_db" } else { "nocolour_mcap" });
        if db3 {
            write_db3(&p, &msgs);
        } else {
            write_mcap(&p, &msgs, None);
        }
        let e = source::open(&p).expect_err("no colour");
        let text = e.to_string();
        assert!(
            matches!(
                e,
                SourceError::MissingStream {
                    stream: "colour",
                    ..
                }
            ),
            "{text}"
        );
        assert!(text.contains(&p.display().to_string()), "{text}");
    }
}

#[test]
fn a_second_camera_in_the_bag_is_ignored() {
    let dir = tmp();
    let a = messages(Depth::Aligned, "rgb8");
    // Same topics under another namespace, with pixels the reader would refuse.
    let b = messages_in("/second", Depth::Aligned, "8UC3");
    let mut both = Vec::new();
    for (x, y) in a.into_iter().zip(b) {
        both.push(x);
        both.push(y);
    }
    let p = dir.path().join("two");
    write_mcap(&p, &both, None);
    let (frames, err) = read_all(&p);
    assert!(err.is_none(), "{err:?}");
    check_frames(&frames, FRAMES);
}

#[test]
fn missing_depth_stream_is_an_error_naming_the_file() {
    let dir = tmp();
    let p = dir.path().join("nodepth");
    write_mcap(&p, &messages(Depth::None, "rgb8"), None);
    let e = source::open(&p).expect_err("no depth");
    let text = e.to_string();
    assert!(
        matches!(
            e,
            SourceError::MissingStream {
                stream: "depth",
                ..
            }
        ),
        "{text}"
    );
    assert!(text.contains(&p.display().to_string()), "{text}");
}

#[test]
fn missing_extrinsic_for_raw_depth_is_an_error() {
    let dir = tmp();
    let msgs: Vec<_> = messages(Depth::RawWithTfOnly, "rgb8")
        .into_iter()
        .filter(|(t, _, _)| t != "/tf_static")
        .collect();
    let p = dir.path().join("noextr");
    write_mcap(&p, &msgs, None);
    let e = source::open(&p).expect_err("no extrinsic").to_string();
    assert!(
        e.contains("extrinsic") && e.contains(&p.display().to_string()),
        "{e}"
    );
}

#[test]
fn inspect_describes_driver_bags() {
    let dir = tmp();
    let p = dir.path().join("x");
    write_mcap(&p, &messages(Depth::Aligned, "rgb8"), None);
    let info = inspect::inspect(&p).expect("inspects");
    assert_eq!(info.format, CaptureFormat::Mcap);
    assert!(info.sdk_hint.contains("realsense-ros"), "{}", info.sdk_hint);
    let color = info
        .streams
        .iter()
        .find(|s| s.name == "/camera/camera/color/image_raw")
        .expect("colour stream");
    assert_eq!(color.frames, u64::from(FRAMES));
    assert_eq!(color.fps, 30);
    assert_eq!(color.first_timestamp_ms, Some(stamp_ms(stamp(0))));
    assert_eq!(color.last_timestamp_ms, Some(stamp_ms(stamp(FRAMES - 1))));
    assert!(info.has_accel);
    assert_eq!(info.depth_units, Some(0.001));
    assert_eq!(
        info.pairing.expect("pairing").color.paired,
        u64::from(FRAMES)
    );
    assert!(info.error.is_none());
    let text = info.to_string();
    assert!(
        text.contains("/camera/camera/aligned_depth_to_color/image_raw"),
        "{text}"
    );
    assert!(text.contains("Inverse Brown Conrady"), "{text}");

    // The same bag cut short: the summary covers what precedes the damage and says so.
    let bytes = std::fs::read(&p).expect("read");
    let cut = dir.path().join("cut");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 4]).expect("write");
    let info = inspect::inspect(&cut).expect("inspects");
    assert!(info.error.is_some(), "{info}");
}

/// Frames read from a damaged copy must equal the first frames of the intact file, and if
/// some are missing an error naming the file must say so.
fn check_truncations(intact: &Path, cuts: &[u64], dir: &Path) -> Vec<usize> {
    let (all, err) = read_all(intact);
    assert!(err.is_none(), "{err:?}");
    let bytes = std::fs::read(intact).expect("read");
    let mut counts = Vec::new();
    for &cut in cuts {
        let p: PathBuf = dir.join(format!("cut_{cut}"));
        std::fs::write(&p, &bytes[..cut as usize]).expect("write");
        let got = match source::open(&p) {
            Err(e) => {
                assert!(e.to_string().contains(&p.display().to_string()), "{e}");
                counts.push(0);
                continue;
            }
            Ok(mut s) => {
                let mut n = 0;
                loop {
                    match s.next_frame() {
                        Ok(Some(f)) => {
                            let want = &all[n];
                            assert_eq!(f.color.data, want.color.data, "cut {cut} frame {n}");
                            assert_eq!(f.depth.data, want.depth.data, "cut {cut} frame {n}");
                            assert_eq!(f.color_timestamp_ms, want.color_timestamp_ms);
                            n += 1;
                        }
                        Ok(None) => {
                            assert_eq!(n, all.len(), "cut {cut}: frames lost without an error");
                            break;
                        }
                        Err(e) => {
                            assert!(
                                e.to_string().contains(&p.display().to_string()),
                                "cut {cut}: {e}"
                            );
                            break;
                        }
                    }
                }
                n
            }
        };
        counts.push(got);
    }
    counts
}

#[test]
fn truncated_mcap_keeps_every_chunk_before_the_cut() {
    let dir = tmp();
    let p = dir.path().join("full.mcap");
    // Small chunks, so a cut loses only the frames of the chunk it falls in.
    write_mcap(&p, &messages(Depth::Aligned, "rgb8"), Some(512));
    let len = std::fs::metadata(&p).expect("meta").len();
    let cuts: Vec<u64> = (1..20).map(|k| len * k / 20 + 7).collect();
    let counts = check_truncations(&p, &cuts, dir.path());
    assert!(counts.windows(2).all(|w| w[0] <= w[1]), "{counts:?}");
    assert!(*counts.last().unwrap() >= FRAMES as usize - 1, "{counts:?}");
}

#[test]
fn truncated_db3_keeps_every_frame_before_the_damage() {
    let dir = tmp();
    let p = dir.path().join("full.db3");
    write_db3(&p, &messages(Depth::Aligned, "rgb8"));
    let len = std::fs::metadata(&p).expect("meta").len();
    let cuts: Vec<u64> = (1..16).map(|k| len * k / 16 + 1000).collect();
    let counts = check_truncations(&p, &cuts, dir.path());
    assert!(counts.iter().all(|&c| c <= FRAMES as usize), "{counts:?}");

    // The SDK's own rosbag2 layout, cut mid-page at several offsets.
    let sdk =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/realsense/dev_D1_c2_h369_first15.db3");
    let len = std::fs::metadata(&sdk).expect("meta").len();
    let cuts: Vec<u64> = (1..12).map(|k| len * k / 12 + 1234).collect();
    let counts = check_truncations(&sdk, &cuts, dir.path());
    assert!(counts.windows(2).all(|w| w[0] <= w[1]), "{counts:?}");
    assert!(
        counts[10] >= 10,
        "a cut at 92% keeps most frames: {counts:?}"
    );
}

#[test]
fn skipping_pixels_keeps_every_frame_in_mcap_and_db3() {
    let dir = tmp();
    for depth in [Depth::Aligned, Depth::RawWithExtrinsicsTopic] {
        let mcap = dir.path().join("skip.mcap");
        write_mcap(&mcap, &messages(depth, "rgb8"), Some(512));
        let db3 = dir.path().join("skip.db3");
        let _ = std::fs::remove_file(&db3);
        write_db3(&db3, &messages(depth, "bgr8"));
        for p in [&mcap, &db3] {
            let without = sourcecheck::assert_decoding_only_keeps_every_frame(p, 1..2);
            assert!(
                without >= 1,
                "{}: {without} frames without pixels",
                p.display()
            );
        }
    }
}

#[test]
fn unknown_depth_encoding_is_named_even_when_pixels_are_skipped() {
    let dir = tmp();
    let p = dir.path().join("badenc.mcap");
    // The last depth image changes to an unknown encoding (opening surveys the first one);
    // same length as "16UC1", so the CDR strings stay aligned. Such a message is damage: it
    // costs its frame, which is lost, and the damage names the encoding.
    let mut msgs = messages(Depth::Aligned, "rgb8");
    let last = msgs
        .iter()
        .rposition(|(topic, _, _)| topic.ends_with("aligned_depth_to_color/image_raw"))
        .expect("a depth image");
    let data = &mut msgs[last].2;
    let at = data
        .windows(5)
        .position(|w| w == b"16UC1")
        .expect("encoding");
    data[at..at + 5].copy_from_slice(b"16XC1");
    write_mcap(&p, &msgs, None);
    for skip in [None, Some(0)] {
        let mut s = source::open(&p).expect("opens");
        if let Some(k) = skip {
            s.decode_only(k..k);
        }
        let mut lost = Vec::new();
        let mut n = 0;
        loop {
            match s.next_frame() {
                Ok(Some(f)) => {
                    if f.lost.is_some() {
                        lost.push(f.index);
                    }
                    n += 1;
                }
                Ok(None) => break,
                Err(e) => panic!("skip {skip:?}: {e}"),
            }
        }
        assert_eq!(n, FRAMES as u64, "skip {skip:?}: every frame has its place");
        assert_eq!(lost, vec![u64::from(FRAMES) - 1], "skip {skip:?}");
        let damage = s.damage();
        assert_eq!(damage.len(), 1, "skip {skip:?}: {damage:?}");
        assert!(
            damage[0].what.contains("16XC1") && damage[0].what.contains("depth"),
            "skip {skip:?}: {damage:?}"
        );
        assert_eq!(damage[0].frames_lost.ranges(), &[[3, 3]]);
    }
}

#[test]
fn yuyv_colour_and_float_depth_in_metres() {
    // 4x2 frames: YUYV row 0 limited-range white, row 1 black; 32FC1 depth in metres.
    let (w, h) = (4u32, 2u32);
    let mut cam = color_cam();
    (cam.w, cam.h) = (w, h);
    let metres: [f32; 8] = [1.0, 0.0015, f32::NAN, -1.0, 70.0, 0.25, f32::INFINITY, 2.0];
    // 1.5 mm rounds to 2; NaN, negative, beyond 65.535 m and infinite are "no depth".
    let want_mm: [u16; 8] = [1000, 2, 0, 0, 0, 250, 0, 2000];
    let mut msgs = Vec::new();
    for i in 0..2 {
        let s = stamp(i);
        let yuyv: Vec<u8> = [[235u8, 128, 235, 128]; 2]
            .concat()
            .into_iter()
            .chain([[16u8, 128, 16, 128]; 2].concat())
            .collect();
        msgs.push((
            format!("{NS}/color/image_raw"),
            "sensor_msgs/msg/Image",
            image(s, "c", w, h, "yuv422_yuy2", w * 2, &yuyv),
        ));
        msgs.push((
            format!("{NS}/color/camera_info"),
            "sensor_msgs/msg/CameraInfo",
            camera_info(s, "c", &cam),
        ));
        let d: Vec<u8> = metres.iter().flat_map(|m| m.to_le_bytes()).collect();
        msgs.push((
            format!("{NS}/aligned_depth_to_color/image_raw"),
            "sensor_msgs/msg/Image",
            image(s, "c", w, h, "32FC1", w * 4, &d),
        ));
    }
    let dir = tmp();
    let p = dir.path().join("yuyv_float");
    write_db3(&p, &msgs);
    let (frames, err) = read_all(&p);
    assert!(err.is_none(), "{err:?}");
    assert_eq!(frames.len(), 2);
    for f in &frames {
        let (top, bottom) = f.color.data.split_at(3 * w as usize);
        assert!(top.iter().all(|&v| v == 255), "{top:?}");
        assert!(bottom.iter().all(|&v| v == 0), "{bottom:?}");
        assert_eq!(f.depth.data, want_mm);
        assert_eq!(f.depth.scale, 0.001);
        // No aligned camera_info: the depth carries the colour intrinsics.
        assert_eq!(f.calibration.depth, f.calibration.color);
    }
}
