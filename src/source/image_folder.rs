//! Image folders as a [`Source`]: colour PNG/JPEG + 16-bit depth PNG pairs with a calibration
//! TOML (documented example: `calibration/example.toml`).
//!
//! Layout of a capture folder:
//! * `calibration.toml` — intrinsics, distortion, depth→colour extrinsic, depth scale,
//!   `depth_aligned_to_color`, and frame timing (`fps` or a per-frame `timestamps_ms` list).
//! * `<stem>_color.png` / `<stem>_color.jpg` / `<stem>_color.jpeg` — 8-bit colour.
//! * `<stem>_depth.png` — 16-bit greyscale depth in raw units (metres = raw × `depth_scale`).
//!
//! Pairing rule: a colour and a depth file pair when their stems (the name before `_color` /
//! `_depth`) are identical. Frames are ordered by stem — numerically when every stem is a
//! decimal number (`9` before `10`), otherwise lexicographically. A colour file without a depth
//! file (or the reverse) is counted as unpaired in [`PairingStats`] and skipped; nothing is
//! reused. Frame numbers are the numeric stems (or the position in the order); gaps between
//! numeric stems are counted as dropped frames. Timestamps: frame `i` (position among the
//! colour files) is at `start_ms + i × 1000 / fps`, or `timestamps_ms[i]`.
//!
//! Only file names are listed at open; each [`Source::next_frame`] decodes one pair, and image
//! sizes must match the calibration, which bounds every allocation.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::frame::{Calibration, DepthImage, RgbImage, RgbdFrame};
use super::pairing::PairingStats;
use super::pngdec;
use super::{Source, SourceError};
use crate::camera::{DistortionModel, Extrinsics, Intrinsics};

/// Name of the calibration file inside a capture folder.
pub const CALIBRATION_FILE: &str = "calibration.toml";

/// Largest image file read (bytes).
pub const MAX_FILE_BYTES: u64 = 256 << 20;

/// Timing of the frames.
#[derive(Debug, Clone, PartialEq)]
pub enum Timing {
    /// Constant rate: frame `i` at `start_ms + i * 1000 / fps`.
    Fps {
        /// Frames per second.
        fps: f64,
        /// Timestamp of the first frame (ms).
        start_ms: f64,
    },
    /// One timestamp (ms) per colour frame, in frame order.
    List(Vec<f64>),
}

/// Contents of a folder's calibration TOML.
#[derive(Debug, Clone, PartialEq)]
pub struct FolderCalibration {
    /// Camera calibration.
    pub calibration: Calibration,
    /// Metres per raw depth unit.
    pub depth_scale: f32,
    /// Frame timing.
    pub timing: Timing,
}

fn cal_err(path: &Path, what: String) -> SourceError {
    SourceError::Calibration {
        path: path.to_path_buf(),
        what,
    }
}

/// Typed access to TOML values with errors naming the dotted key.
struct Keys<'a> {
    path: &'a Path,
}

impl Keys<'_> {
    fn err(&self, key: &str, what: impl std::fmt::Display) -> SourceError {
        cal_err(self.path, format!("key `{key}`: {what}"))
    }

    fn get<'t>(
        &self,
        t: &'t toml::Table,
        key: &str,
        full: &str,
    ) -> Result<&'t toml::Value, SourceError> {
        t.get(key).ok_or_else(|| self.err(full, "missing"))
    }

    fn table<'t>(&self, t: &'t toml::Table, key: &str) -> Result<&'t toml::Table, SourceError> {
        self.get(t, key, key)?
            .as_table()
            .ok_or_else(|| self.err(key, "expected a table"))
    }

    fn number(&self, v: &toml::Value, full: &str) -> Result<f64, SourceError> {
        match v {
            toml::Value::Float(f) if f.is_finite() => Ok(*f),
            toml::Value::Integer(i) => Ok(*i as f64),
            other => Err(self.err(full, format!("expected a finite number, found {other}"))),
        }
    }

    fn f64_at(&self, t: &toml::Table, key: &str, full: &str) -> Result<f64, SourceError> {
        self.number(self.get(t, key, full)?, full)
    }

    fn u32_at(&self, t: &toml::Table, key: &str, full: &str) -> Result<u32, SourceError> {
        match self.get(t, key, full)? {
            toml::Value::Integer(i) if (1..=65_535).contains(i) => Ok(*i as u32),
            other => Err(self.err(
                full,
                format!("expected an integer 1..=65535, found {other}"),
            )),
        }
    }

    fn array<const N: usize>(&self, v: &toml::Value, full: &str) -> Result<[f64; N], SourceError> {
        let a = v
            .as_array()
            .ok_or_else(|| self.err(full, format!("expected an array of {N} numbers")))?;
        if a.len() != N {
            return Err(self.err(full, format!("expected {N} numbers, found {}", a.len())));
        }
        let mut out = [0f64; N];
        for (i, (o, x)) in out.iter_mut().zip(a).enumerate() {
            *o = self.number(x, &format!("{full}[{i}]"))?;
        }
        Ok(out)
    }

    fn intrinsics(&self, root: &toml::Table, name: &str) -> Result<Intrinsics, SourceError> {
        let t = self.table(root, name)?;
        let k = |key: &str| format!("{name}.{key}");
        let model = match t.get("model") {
            None => DistortionModel::None,
            Some(toml::Value::String(s)) => {
                DistortionModel::parse(s).map_err(|e| self.err(&k("model"), e))?
            }
            Some(other) => {
                return Err(self.err(&k("model"), format!("expected a string, found {other}")))
            }
        };
        let coeffs = match t.get("coeffs") {
            None => [0.0; 5],
            Some(v) => self.array::<5>(v, &k("coeffs"))?,
        };
        let positive = |key: &str| -> Result<f32, SourceError> {
            let v = self.f64_at(t, key, &k(key))?;
            if v > 0.0 {
                Ok(v as f32)
            } else {
                Err(self.err(&k(key), format!("must be positive, found {v}")))
            }
        };
        Ok(Intrinsics {
            width: self.u32_at(t, "width", &k("width"))?,
            height: self.u32_at(t, "height", &k("height"))?,
            fx: positive("fx")?,
            fy: positive("fy")?,
            ppx: self.f64_at(t, "ppx", &k("ppx"))? as f32,
            ppy: self.f64_at(t, "ppy", &k("ppy"))? as f32,
            model,
            coeffs: coeffs.map(|c| c as f32),
        })
    }
}

impl FolderCalibration {
    /// Reads and validates a calibration TOML; errors name the file and the key.
    pub fn read(path: &Path) -> Result<Self, SourceError> {
        let meta = std::fs::metadata(path).map_err(|source| SourceError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        if meta.len() > 1 << 20 {
            return Err(cal_err(
                path,
                format!("{} bytes is too large for a calibration file", meta.len()),
            ));
        }
        let text = std::fs::read_to_string(path).map_err(|source| SourceError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses calibration TOML text; `path` names the file in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, SourceError> {
        let root: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            cal_err(
                path,
                format!("invalid TOML: {}", e.message().trim())
                    + &e.span()
                        .map(|s| {
                            let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
                            format!(" (line {line})")
                        })
                        .unwrap_or_default(),
            )
        })?;
        let keys = Keys { path };
        let aligned = match root.get("depth_aligned_to_color") {
            None => false,
            Some(toml::Value::Boolean(b)) => *b,
            Some(other) => {
                return Err(keys.err(
                    "depth_aligned_to_color",
                    format!("expected true or false, found {other}"),
                ))
            }
        };
        let color = keys.intrinsics(&root, "color")?;
        let depth = if aligned && !root.contains_key("depth") {
            color
        } else {
            keys.intrinsics(&root, "depth")?
        };
        if aligned && (depth.width, depth.height) != (color.width, color.height) {
            return Err(keys.err(
                "depth",
                "depth_aligned_to_color needs depth and colour of the same size",
            ));
        }
        let depth_to_color = match root.get("depth_to_color") {
            None if aligned => Extrinsics::identity(),
            None => {
                return Err(keys.err(
                    "depth_to_color",
                    "missing (required unless depth_aligned_to_color = true)",
                ))
            }
            Some(v) => {
                let t = v
                    .as_table()
                    .ok_or_else(|| keys.err("depth_to_color", "expected a table"))?;
                let r = keys.array::<9>(
                    keys.get(t, "rotation", "depth_to_color.rotation")?,
                    "depth_to_color.rotation",
                )?;
                let tr = keys.array::<3>(
                    keys.get(t, "translation", "depth_to_color.translation")?,
                    "depth_to_color.translation",
                )?;
                // The TOML holds the rotation row-major (as written on paper); rs2 stores it
                // column-major.
                Extrinsics {
                    rotation: [r[0], r[3], r[6], r[1], r[4], r[7], r[2], r[5], r[8]]
                        .map(|v| v as f32),
                    translation: tr.map(|v| v as f32),
                }
            }
        };
        let depth_scale = keys.f64_at(&root, "depth_scale", "depth_scale")?;
        if depth_scale <= 0.0 {
            return Err(keys.err(
                "depth_scale",
                format!("must be positive, found {depth_scale}"),
            ));
        }
        let timing = match (root.get("fps"), root.get("timestamps_ms")) {
            (Some(_), Some(_)) => {
                return Err(keys.err(
                    "timestamps_ms",
                    "give either fps or timestamps_ms, not both",
                ))
            }
            (Some(v), None) => {
                let fps = keys.number(v, "fps")?;
                if fps <= 0.0 {
                    return Err(keys.err("fps", format!("must be positive, found {fps}")));
                }
                let start_ms = match root.get("start_ms") {
                    None => 0.0,
                    Some(v) => keys.number(v, "start_ms")?,
                };
                Timing::Fps { fps, start_ms }
            }
            (None, Some(v)) => {
                let a = v
                    .as_array()
                    .ok_or_else(|| keys.err("timestamps_ms", "expected an array of numbers"))?;
                let mut ts = Vec::with_capacity(a.len());
                for (i, x) in a.iter().enumerate() {
                    let t = keys.number(x, &format!("timestamps_ms[{i}]"))?;
                    if ts.last().is_some_and(|&l: &f64| t <= l) {
                        return Err(
                            keys.err(&format!("timestamps_ms[{i}]"), "timestamps must increase")
                        );
                    }
                    ts.push(t);
                }
                Timing::List(ts)
            }
            (None, None) => return Err(keys.err("fps", "missing (or give timestamps_ms)")),
        };
        Ok(Self {
            calibration: Calibration {
                color,
                depth,
                depth_to_color,
                depth_aligned_to_color: aligned,
            },
            depth_scale: depth_scale as f32,
            timing,
        })
    }
}

/// One stem's files.
#[derive(Debug, Default, Clone)]
struct Entry {
    color: Option<PathBuf>,
    depth: Option<PathBuf>,
}

/// An image folder as a stream of paired frames.
#[derive(Debug)]
pub struct ImageFolder {
    path: PathBuf,
    calibration: Arc<Calibration>,
    depth_scale: f32,
    timing: Timing,
    /// `(frame number, entry)` in frame order.
    entries: Vec<(u64, Entry)>,
    pos: usize,
    color_index: usize,
    next_index: u64,
    stats: PairingStats,
    /// Only frames with an index in this range are loaded (see [`Source::decode_only`]).
    decode: Option<std::ops::Range<u64>>,
}

fn classify_name(name: &str) -> Option<(&str, bool)> {
    let lower = name.to_ascii_lowercase();
    let (base, ext) = lower.rsplit_once('.')?;
    let stem_len = |suffix: &str| base.strip_suffix(suffix).map(str::len);
    if let Some(n) = stem_len("_color") {
        if matches!(ext, "png" | "jpg" | "jpeg") {
            return Some((&name[..n], true));
        }
    }
    if let Some(n) = stem_len("_depth") {
        if ext == "png" {
            return Some((&name[..n], false));
        }
    }
    None
}

fn read_limited(path: &Path) -> Result<Vec<u8>, SourceError> {
    let io = |source| SourceError::Io {
        path: path.to_path_buf(),
        source,
    };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_FILE_BYTES {
        return Err(SourceError::Message {
            path: path.to_path_buf(),
            topic: "image".into(),
            reason: format!("{len} bytes exceeds the {MAX_FILE_BYTES}-byte limit"),
        });
    }
    std::fs::read(path).map_err(io)
}

fn decode_jpeg(data: &[u8]) -> Result<RgbImage, String> {
    use opencv::core::{Mat, Vector};
    use opencv::prelude::*;
    let buf = Vector::<u8>::from_slice(data);
    let mat: Mat = opencv::imgcodecs::imdecode(&buf, opencv::imgcodecs::IMREAD_COLOR)
        .map_err(|e| format!("JPEG: {e}"))?;
    if mat.empty() {
        return Err("JPEG: not decodable".into());
    }
    let (w, h) = (mat.cols() as u32, mat.rows() as u32);
    let bgr = mat.data_bytes().map_err(|e| format!("JPEG: {e}"))?;
    let mut out = Vec::with_capacity(bgr.len());
    for p in bgr.chunks_exact(3) {
        out.extend_from_slice(&[p[2], p[1], p[0]]);
    }
    Ok(RgbImage {
        width: w,
        height: h,
        data: out,
    })
}

impl ImageFolder {
    /// Opens a folder: reads `calibration.toml` and lists the image files.
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        let cal_path = path.join(CALIBRATION_FILE);
        if !cal_path.is_file() {
            // The commonest mistake: a folder of photos or of an export without its camera.
            return Err(SourceError::UnknownFormat {
                path: path.to_path_buf(),
                what: format!(
                    "a folder capture needs {CALIBRATION_FILE} (intrinsics, depth→colour \
                     extrinsic, depth scale) beside its colour and depth images; see the README's \
                     \"Capture formats\" (`manipulens synth --format folder` writes an example). \
                     For 2-D keypoints of photos alone use `manipulens pose`"
                ),
            });
        }
        let cal = FolderCalibration::read(&cal_path)?;
        let io = |source| SourceError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut by_stem: BTreeMap<String, Entry> = BTreeMap::new();
        for e in std::fs::read_dir(path).map_err(io)? {
            let e = e.map_err(io)?;
            let name = e.file_name();
            let Some(name) = name.to_str() else { continue };
            let Some((stem, is_color)) = classify_name(name) else {
                continue;
            };
            let entry = by_stem.entry(stem.to_string()).or_default();
            let slot = if is_color {
                &mut entry.color
            } else {
                &mut entry.depth
            };
            if let Some(prev) = slot {
                return Err(SourceError::UnknownFormat {
                    path: path.to_path_buf(),
                    what: format!(
                        "two {} files for frame {stem:?}: {} and {name}",
                        if is_color { "colour" } else { "depth" },
                        prev.display()
                    ),
                });
            }
            *slot = Some(e.path());
        }
        let numeric: Option<Vec<u64>> = by_stem.keys().map(|s| s.parse().ok()).collect();
        let is_numeric = numeric.is_some();
        let mut entries: Vec<(u64, Entry)> = match numeric {
            Some(nums) => nums.into_iter().zip(by_stem.into_values()).collect(),
            None => (0u64..).zip(by_stem.into_values()).collect(),
        };
        entries.sort_by_key(|(n, _)| *n);
        let n_color = entries.iter().filter(|(_, e)| e.color.is_some()).count();
        if let Timing::List(ts) = &cal.timing {
            if ts.len() != n_color {
                return Err(cal_err(
                    &path.join(CALIBRATION_FILE),
                    format!(
                        "key `timestamps_ms`: {} timestamps for {n_color} colour frames",
                        ts.len()
                    ),
                ));
            }
        }
        let mut stats = PairingStats::default();
        for (_, e) in &entries {
            match (&e.color, &e.depth) {
                (Some(_), Some(_)) => {}
                (Some(_), None) => stats.color.unpaired += 1,
                (None, Some(_)) => stats.depth.unpaired += 1,
                (None, None) => {}
            }
            stats.color.received += u64::from(e.color.is_some());
            stats.depth.received += u64::from(e.depth.is_some());
        }
        if is_numeric {
            // A number missing between two stems has neither file: dropped in both streams.
            let gaps: u64 = entries
                .windows(2)
                .map(|w| w[1].0.saturating_sub(w[0].0 + 1))
                .sum();
            stats.color.dropped = gaps;
            stats.depth.dropped = gaps;
        }
        Ok(Self {
            path: path.to_path_buf(),
            calibration: Arc::new(cal.calibration),
            depth_scale: cal.depth_scale,
            timing: cal.timing,
            entries,
            pos: 0,
            color_index: 0,
            next_index: 0,
            decode: None,
            stats,
        })
    }

    /// Number of colour frames and the timestamps (ms) of the first and last one.
    pub fn color_span(&self) -> (usize, Option<(f64, f64)>) {
        let n = self
            .entries
            .iter()
            .filter(|(_, e)| e.color.is_some())
            .count();
        let span = (n > 0).then(|| (self.timestamp(0), self.timestamp(n - 1)));
        (n, span)
    }

    /// Metres per raw depth unit.
    pub fn depth_scale(&self) -> f32 {
        self.depth_scale
    }

    /// Nominal frame rate, when the calibration gives one.
    pub fn fps(&self) -> Option<f64> {
        match self.timing {
            Timing::Fps { fps, .. } => Some(fps),
            Timing::List(_) => None,
        }
    }

    fn timestamp(&self, i: usize) -> f64 {
        match &self.timing {
            Timing::Fps { fps, start_ms } => start_ms + i as f64 * 1000.0 / fps,
            Timing::List(ts) => ts[i],
        }
    }

    fn load(&self, color: &Path, depth: &Path) -> Result<(RgbImage, DepthImage), SourceError> {
        let cal = &self.calibration;
        let bad = |p: &Path, reason: String| SourceError::Message {
            path: p.to_path_buf(),
            topic: "image".into(),
            reason,
        };
        let cbytes = read_limited(color)?;
        let max_c = u64::from(cal.color.width) * u64::from(cal.color.height);
        let rgb = if cbytes.starts_with(b"\x89PNG") {
            pngdec::decode_rgb(&cbytes, max_c)
        } else {
            decode_jpeg(&cbytes)
        }
        .map_err(|e| bad(color, e))?;
        if (rgb.width, rgb.height) != (cal.color.width, cal.color.height) {
            return Err(bad(
                color,
                format!(
                    "image is {}x{}, calibration says {}x{}",
                    rgb.width, rgb.height, cal.color.width, cal.color.height
                ),
            ));
        }
        let dbytes = read_limited(depth)?;
        let max_d = u64::from(cal.depth.width) * u64::from(cal.depth.height);
        let d = pngdec::decode_depth(&dbytes, max_d).map_err(|e| bad(depth, e))?;
        if (d.width, d.height) != (cal.depth.width, cal.depth.height) {
            return Err(bad(
                depth,
                format!(
                    "image is {}x{}, calibration says {}x{}",
                    d.width, d.height, cal.depth.width, cal.depth.height
                ),
            ));
        }
        Ok((
            rgb,
            DepthImage {
                width: d.width,
                height: d.height,
                data: d.data,
                scale: self.depth_scale,
            },
        ))
    }
}

impl Source for ImageFolder {
    fn next_frame(&mut self) -> Result<Option<RgbdFrame>, SourceError> {
        while self.pos < self.entries.len() {
            let (number, entry) = self.entries[self.pos].clone();
            self.pos += 1;
            let Some(color) = entry.color else { continue };
            let ci = self.color_index;
            self.color_index += 1;
            let Some(depth) = entry.depth else { continue };
            let pixels = self
                .decode
                .as_ref()
                .is_none_or(|r| r.contains(&self.next_index));
            let (rgb, depth_img) = if pixels {
                self.load(&color, &depth)?
            } else {
                let cal = &self.calibration;
                (
                    RgbImage::without_pixels(cal.color.width, cal.color.height),
                    DepthImage::without_pixels(cal.depth.width, cal.depth.height, self.depth_scale),
                )
            };
            self.stats.color.paired += 1;
            self.stats.depth.paired += 1;
            let t = self.timestamp(ci);
            let frame = RgbdFrame {
                index: self.next_index,
                color: rgb,
                depth: depth_img,
                calibration: Arc::clone(&self.calibration),
                color_timestamp_ms: t,
                depth_timestamp_ms: t,
                color_frame_number: number,
                depth_frame_number: number,
                accel: Vec::new(),
                gyro: Vec::new(),
                pixels,
                arrived: None,
                lost: None,
            };
            self.next_index += 1;
            return Ok(Some(frame));
        }
        Ok(None)
    }

    fn calibration(&self) -> &Arc<Calibration> {
        &self.calibration
    }

    fn stats(&self) -> PairingStats {
        self.stats
    }

    fn path(&self) -> &Path {
        &self.path
    }

    fn format_name(&self) -> &'static str {
        "image folder"
    }

    fn progress(&self) -> Option<f64> {
        (!self.entries.is_empty()).then(|| self.pos as f64 / self.entries.len() as f64)
    }

    fn decode_only(&mut self, range: std::ops::Range<u64>) {
        self.decode = Some(range);
    }
}
