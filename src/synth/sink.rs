//! Where a synthetic capture goes: a RealSense ROS1 bag ([`RealSenseBagWriter`]) or an image
//! folder in the layout [`crate::source::ImageFolder`] reads (`<n>_color.png`,
//! `<n>_depth.png`, `calibration.toml`; the accelerometer goes to `accel.csv`, which the
//! folder reader ignores).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::{sdk_timestamp_ms, Rig, SynthError};
use crate::source::realsense_writer::RealSenseBagWriter;
use crate::source::rosbag1_writer::BagWriteError;

/// Receives the frames of a capture in time order.
pub trait CaptureSink {
    /// One colour + depth pair with per-stream frame numbers and a common header stamp (ns).
    fn write_pair(
        &mut self,
        color_seq: u32,
        depth_seq: u32,
        stamp_ns: u64,
        rgb: &[u8],
        depth: &[u16],
    ) -> Result<(), SynthError>;
    /// One accelerometer sample (m/s², depth-camera axes).
    fn write_accel(&mut self, seq: u32, stamp_ns: u64, xyz: [f32; 3]) -> Result<(), SynthError>;
}

impl CaptureSink for RealSenseBagWriter {
    fn write_pair(
        &mut self,
        color_seq: u32,
        depth_seq: u32,
        stamp_ns: u64,
        rgb: &[u8],
        depth: &[u16],
    ) -> Result<(), SynthError> {
        // Depth first, as the SDK's recorder usually sees it.
        self.write_depth(depth_seq, stamp_ns, depth)?;
        self.write_color(color_seq, stamp_ns, rgb)?;
        Ok(())
    }
    fn write_accel(&mut self, seq: u32, stamp_ns: u64, xyz: [f32; 3]) -> Result<(), SynthError> {
        RealSenseBagWriter::write_accel(self, seq, stamp_ns, xyz)
            .map_err(|e: BagWriteError| e.into())
    }
}

/// An image-folder capture being written.
#[derive(Debug)]
pub struct FolderSink {
    dir: PathBuf,
    rig: Rig,
    timestamps_ms: Vec<f64>,
    accel_csv: String,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SynthError + '_ {
    move |source| SynthError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl FolderSink {
    /// Creates the folder (it may exist; files of the same names are replaced).
    pub fn create(dir: &Path, rig: &Rig) -> Result<Self, SynthError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            rig: rig.clone(),
            timestamps_ms: Vec::new(),
            accel_csv: "timestamp_ms,frame_number,x,y,z\n".into(),
        })
    }

    fn png(
        &self,
        name: &str,
        w: u32,
        h: u32,
        color: png::ColorType,
        depth: png::BitDepth,
        data: &[u8],
    ) -> Result<(), SynthError> {
        let path = self.dir.join(name);
        let mut out = Vec::with_capacity(data.len() / 2);
        {
            let mut e = png::Encoder::new(&mut out, w, h);
            e.set_color(color);
            e.set_depth(depth);
            e.set_compression(png::Compression::Fast);
            let mut wr = e
                .write_header()
                .map_err(|e| io(&path)(std::io::Error::other(e)))?;
            wr.write_image_data(data)
                .map_err(|e| io(&path)(std::io::Error::other(e)))?;
        }
        std::fs::write(&path, out).map_err(io(&path))
    }

    /// Writes `calibration.toml` and `accel.csv`.
    pub fn finish(self) -> Result<(), SynthError> {
        let c = &self.rig.color.intrinsics;
        let d = &self.rig.depth.intrinsics;
        let r = self.rig.depth_to_color.rotation_row_major();
        let t = self.rig.depth_to_color.translation;
        let mut s = String::from("# Written by manipulens synth.\n");
        let ts: Vec<String> = self
            .timestamps_ms
            .iter()
            .map(|v| format!("{v:?}"))
            .collect();
        let _ = writeln!(s, "timestamps_ms = [{}]", ts.join(", "));
        let _ = writeln!(s, "depth_scale = {:?}", f64::from(self.rig.depth_units));
        let _ = writeln!(s, "depth_aligned_to_color = false");
        for (name, i) in [("color", c), ("depth", d)] {
            let _ = writeln!(s, "\n[{name}]");
            let _ = writeln!(s, "width = {}\nheight = {}", i.width, i.height);
            let _ = writeln!(
                s,
                "fx = {:?}\nfy = {:?}\nppx = {:?}\nppy = {:?}",
                f64::from(i.fx),
                f64::from(i.fy),
                f64::from(i.ppx),
                f64::from(i.ppy)
            );
            let _ = writeln!(s, "model = \"{}\"", i.model.sdk_name());
            let co: Vec<String> = i
                .coeffs
                .iter()
                .map(|v| format!("{:?}", f64::from(*v)))
                .collect();
            let _ = writeln!(s, "coeffs = [{}]", co.join(", "));
        }
        let rot: Vec<String> = r
            .iter()
            .flatten()
            .map(|v| format!("{:?}", f64::from(*v)))
            .collect();
        let tr: Vec<String> = t.iter().map(|v| format!("{:?}", f64::from(*v))).collect();
        let _ = writeln!(
            s,
            "\n[depth_to_color]\nrotation = [{}]\ntranslation = [{}]",
            rot.join(", "),
            tr.join(", ")
        );
        let p = self.dir.join(crate::source::image_folder::CALIBRATION_FILE);
        std::fs::write(&p, s).map_err(io(&p))?;
        let p = self.dir.join("accel.csv");
        std::fs::write(&p, &self.accel_csv).map_err(io(&p))
    }
}

impl CaptureSink for FolderSink {
    fn write_pair(
        &mut self,
        color_seq: u32,
        _depth_seq: u32,
        stamp_ns: u64,
        rgb: &[u8],
        depth: &[u16],
    ) -> Result<(), SynthError> {
        let c = self.rig.color.intrinsics;
        let d = self.rig.depth.intrinsics;
        let stem = format!("{color_seq:06}");
        self.png(
            &format!("{stem}_color.png"),
            c.width,
            c.height,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            rgb,
        )?;
        let be: Vec<u8> = depth.iter().flat_map(|v| v.to_be_bytes()).collect();
        self.png(
            &format!("{stem}_depth.png"),
            d.width,
            d.height,
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
            &be,
        )?;
        self.timestamps_ms.push(sdk_timestamp_ms(stamp_ns));
        Ok(())
    }
    fn write_accel(&mut self, seq: u32, stamp_ns: u64, xyz: [f32; 3]) -> Result<(), SynthError> {
        let _ = writeln!(
            self.accel_csv,
            "{:?},{seq},{:?},{:?},{:?}",
            sdk_timestamp_ms(stamp_ns),
            xyz[0],
            xyz[1],
            xyz[2]
        );
        Ok(())
    }
}
