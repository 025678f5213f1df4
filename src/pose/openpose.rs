//! OpenPose BODY_25 as a pose backend: the user's own ONNX conversion of
//! `pose_iter_584000.caffemodel` (see `models/README.md`; the weights are under OpenPose's
//! non-commercial licence, so this project never ships or downloads them) run with ONNX
//! Runtime, and OpenPose's pre- and post-processing.
//!
//! # Pipeline per frame (`shared/reference/openpose-body25.md`)
//! 1. **Net size.** [`NetResolution`] (`--net_resolution`, default `-1x368`): a `-1` side is
//!    chosen from the frame's aspect ratio, at most its 16:9 value
//!    (`--net_resolution_dynamic` 1), rounded to the nearest multiple of 16.
//! 2. **Resize.** The RGB frame becomes BGR and is scaled by
//!    `s = min(net_w / w, net_h / h)` with an affine warp anchored at the top-left corner
//!    (source pixel centre `i` → net pixel centre `s·i`), black padding right and bottom,
//!    `INTER_CUBIC` when enlarging and `INTER_AREA` when shrinking, as OpenPose's
//!    `resizeFixedAspectRatio` (OpenCV's `warpAffine` runs `INTER_AREA` as bilinear, exactly
//!    as it does for OpenPose).
//! 3. **Normalise.** `value / 256 − 0.5`, HWC → CHW float (`[1, 3, net_h, net_w]`).
//! 4. **Infer.** The output `[1, 78, net_h/8, net_w/8]` (heatmaps, background, PAFs).
//! 5. **Upsample.** Each channel is resized to the net-input size with bicubic interpolation
//!    (OpenCV `resize`, `INTER_CUBIC`), as OpenPose's `resizeAndMerge` for one scale.
//! 6. **Decode.** [`super::openpose_decode::decode`] (NMS, PAF scoring, assembly, OpenPose's
//!    default thresholds), then net pixels → source pixels by dividing by `s`; a keypoint
//!    that falls in the padding (outside the source frame) is dropped.
//!
//! Persons come out in decreasing score; OpenPose does not track, so `track_id` is the rank in
//! the frame (use [`super::SubjectSelector`] to follow a subject).

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use opencv::core::{Mat, Scalar, Size, Vec3b, BORDER_CONSTANT, CV_32F};
use opencv::imgproc::{self, INTER_AREA, INTER_CUBIC};
use opencv::prelude::*;
use ort::session::Session;
use ort::value::TensorRef;

use super::body25::{Body25, Keypoint, Person};
use super::openpose_decode::{decode, DecodeParams, CHANNELS};
use super::{PoseError, PoseModel, RgbImage};

/// Environment variable naming the ONNX model when the config gives none.
pub const MODEL_ENV: &str = "MANIPULENS_OPENPOSE_MODEL";
/// Output stride of the network.
pub const STRIDE: usize = 8;

/// OpenPose's `--net_resolution` (`WxH`, either side `-1` for "from the aspect ratio") with
/// its `--net_resolution_dynamic` limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetResolution {
    /// Width in pixels, or `None` for `-1`.
    pub width: Option<u32>,
    /// Height in pixels, or `None` for `-1`.
    pub height: Option<u32>,
    /// `--net_resolution_dynamic` (default 1): a `-1` side is at most this many times its
    /// 16:9 value (656 for a height of 368), so frames wider than 16:9 are not given a wider
    /// net; 0 or less removes the limit.
    pub dynamic: f32,
}

impl Default for NetResolution {
    /// `-1x368` with `net_resolution_dynamic` 1, OpenPose's defaults.
    fn default() -> Self {
        NetResolution {
            width: None,
            height: Some(368),
            dynamic: 1.0,
        }
    }
}

impl fmt::Display for NetResolution {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let side = |s: Option<u32>| s.map_or("-1".to_string(), |v| v.to_string());
        write!(f, "{}x{}", side(self.width), side(self.height))
    }
}

/// A `--net_resolution` string that is not `WxH` with multiples of 16 or `-1`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "invalid net resolution {0:?}: expected WxH, each a positive multiple of 16 or -1, not both -1"
)]
pub struct NetResolutionError(pub String);

impl FromStr for NetResolution {
    type Err = NetResolutionError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || NetResolutionError(s.to_string());
        let (w, h) = s.trim().split_once(['x', 'X']).ok_or_else(bad)?;
        let side = |v: &str| -> Result<Option<u32>, NetResolutionError> {
            let v = v.trim();
            if v == "-1" {
                return Ok(None);
            }
            match v.parse::<u32>() {
                Ok(n) if n > 0 && n % 16 == 0 => Ok(Some(n)),
                _ => Err(bad()),
            }
        };
        let r = NetResolution {
            width: side(w)?,
            height: side(h)?,
            dynamic: 1.0,
        };
        if r.width.is_none() && r.height.is_none() {
            return Err(bad());
        }
        Ok(r)
    }
}

impl NetResolution {
    /// The net-input size for a `width × height` frame: a `-1` side is the other side times
    /// the aspect ratio — at most [`NetResolution::dynamic`] times its 16:9 value — rounded to
    /// the nearest multiple of 16 (at least 16), as OpenPose's `ScaleAndSizeExtractor`.
    pub fn input_size(&self, width: u32, height: u32) -> (u32, u32) {
        let round16 = |v: f64| ((v / 16.0).round().max(1.0) as u32) * 16;
        let aspect = width as f64 / height.max(1) as f64;
        let dynamic = self.dynamic as f64;
        let limit = |free: f64, cap: f64| if dynamic > 0.0 { free.min(cap) } else { free };
        match (self.width, self.height) {
            (Some(w), Some(h)) => (w, h),
            (None, Some(h)) => {
                let h64 = h as f64;
                (round16(limit(h64 * aspect, h64 * dynamic * 16.0 / 9.0)), h)
            }
            (Some(w), None) => {
                let w64 = w as f64;
                (w, round16(limit(w64 / aspect, w64 * dynamic * 9.0 / 16.0)))
            }
            (None, None) => NetResolution::default().input_size(width, height),
        }
    }
}

/// Settings of the OpenPose backend.
#[derive(Debug, Clone)]
pub struct OpenPoseConfig {
    /// The ONNX model; `None` → `$MANIPULENS_OPENPOSE_MODEL`.
    pub model_path: Option<PathBuf>,
    /// Network input size rule.
    pub net_resolution: NetResolution,
    /// Post-processing thresholds.
    pub decode: DecodeParams,
    /// ONNX Runtime threads ([`crate::runtime::Threads::standalone`] by default).
    pub threads: crate::runtime::Threads,
}

impl Default for OpenPoseConfig {
    fn default() -> Self {
        OpenPoseConfig {
            model_path: None,
            net_resolution: NetResolution::default(),
            decode: DecodeParams::default(),
            threads: crate::runtime::Threads::standalone(),
        }
    }
}

/// The preprocessed network input of one frame.
#[derive(Debug, Clone)]
pub struct NetInput {
    /// `[1, 3, height, width]` BGR, `value / 256 − 0.5`.
    pub data: Vec<f32>,
    /// Net-input width.
    pub width: usize,
    /// Net-input height.
    pub height: usize,
    /// Source → net scale factor `s`.
    pub scale: f64,
}

/// Steps 1–3 of the module docs.
pub fn preprocess(frame: RgbImage<'_>, resolution: &NetResolution) -> Result<NetInput, PoseError> {
    let (w, h) = (frame.width(), frame.height());
    let (nw, nh) = resolution.input_size(w, h);
    let scale = (nw as f64 / w as f64).min(nh as f64 / h as f64);
    let rgb = Mat::new_rows_cols_with_bytes::<Vec3b>(h as i32, w as i32, frame.data())?;
    let mut bgr = Mat::default();
    imgproc::cvt_color_def(&rgb, &mut bgr, imgproc::COLOR_RGB2BGR)?;
    let m = Mat::from_slice_2d(&[[scale, 0.0, 0.0], [0.0, scale, 0.0]])?;
    let mut resized = Mat::default();
    let interpolation = if scale > 1.0 { INTER_CUBIC } else { INTER_AREA };
    imgproc::warp_affine(
        &bgr,
        &mut resized,
        &m,
        Size::new(nw as i32, nh as i32),
        interpolation,
        BORDER_CONSTANT,
        Scalar::default(),
    )?;
    let bytes = resized.data_bytes()?;
    let plane = nw as usize * nh as usize;
    let mut data = vec![0.0f32; 3 * plane];
    for (i, px) in bytes.chunks_exact(3).enumerate() {
        for c in 0..3 {
            data[c * plane + i] = px[c] as f32 / 256.0 - 0.5;
        }
    }
    Ok(NetInput {
        data,
        width: nw as usize,
        height: nh as usize,
        scale,
    })
}

/// Step 5: bicubic resize of each channel of `[channels, h, w]` to `[channels, height, width]`.
pub fn upsample(
    maps: &[f32],
    channels: usize,
    (h, w): (usize, usize),
    (height, width): (usize, usize),
) -> Result<Vec<f32>, PoseError> {
    let plane = h * w;
    let mut out = vec![0.0f32; channels * height * width];
    let mut dst = Mat::default();
    for c in 0..channels {
        let src = Mat::new_rows_cols_with_data::<f32>(
            h as i32,
            w as i32,
            &maps[c * plane..(c + 1) * plane],
        )?;
        imgproc::resize(
            &src,
            &mut dst,
            Size::new(width as i32, height as i32),
            0.0,
            0.0,
            INTER_CUBIC,
        )?;
        debug_assert_eq!(dst.typ(), CV_32F);
        let values = dst.data_typed::<f32>()?;
        out[c * height * width..(c + 1) * height * width].copy_from_slice(values);
    }
    Ok(out)
}

/// The OpenPose BODY_25 backend. See the module docs.
pub struct OpenPose {
    session: Session,
    input_name: String,
    output_name: String,
    config: OpenPoseConfig,
    model_path: PathBuf,
}

impl fmt::Debug for OpenPose {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("OpenPose")
            .field("model_path", &self.model_path)
            .field("config", &self.config)
            .finish()
    }
}

/// Where the model is loaded from: `override_path`, else `$MANIPULENS_OPENPOSE_MODEL`.
pub fn resolve_model_path(override_path: Option<&Path>) -> Result<PathBuf, PoseError> {
    if let Some(p) = override_path {
        return Ok(p.to_path_buf());
    }
    match std::env::var_os(MODEL_ENV) {
        Some(p) if !p.is_empty() => Ok(PathBuf::from(p)),
        _ => Err(PoseError::ModelNotFound {
            path: PathBuf::from(format!(
                "${MODEL_ENV} (unset; convert your own pose_iter_584000.caffemodel with \
                 models/openpose_to_onnx.sh)"
            )),
        }),
    }
}

impl OpenPose {
    /// Loads the model and checks that it has one image input `[1, 3, H, W]` and an output.
    pub fn new(config: OpenPoseConfig) -> Result<Self, PoseError> {
        let model_path = resolve_model_path(config.model_path.as_deref())?;
        let session = crate::runtime::load_session(&model_path, config.threads)?;
        let bad = |detail: String| PoseError::ModelInterface {
            path: model_path.clone(),
            detail,
        };
        let [input] = session.inputs() else {
            return Err(bad(format!(
                "expected one input, found {}",
                session.inputs().len()
            )));
        };
        let shape: Vec<i64> = input
            .dtype()
            .tensor_shape()
            .map(|s| s.iter().copied().collect())
            .unwrap_or_default();
        if shape.len() != 4 || !(shape[1] == 3 || shape[1] == -1) {
            return Err(bad(format!(
                "input `{}` has shape {shape:?}, expected [1, 3, H, W]",
                input.name()
            )));
        }
        let output = session
            .outputs()
            .first()
            .ok_or_else(|| bad("no output".into()))?;
        let (input_name, output_name) = (input.name().to_string(), output.name().to_string());
        tracing::info!(model = %model_path.display(), input = %input_name,
            output = %output_name, net_resolution = %config.net_resolution,
            "OpenPose BODY_25 model loaded");
        Ok(OpenPose {
            session,
            input_name,
            output_name,
            config,
            model_path,
        })
    }

    /// The model file in use.
    pub fn model_path(&self) -> &Path {
        &self.model_path
    }

    /// The settings in use.
    pub fn config(&self) -> &OpenPoseConfig {
        &self.config
    }

    /// Steps 1–5: the upsampled `[78, net_h, net_w]` maps of `frame` and its [`NetInput`]
    /// geometry (the `data` of the returned input is the network input).
    pub fn maps(&mut self, frame: RgbImage<'_>) -> Result<(Vec<f32>, NetInput), PoseError> {
        let input = preprocess(frame, &self.config.net_resolution)?;
        let tensor =
            TensorRef::from_array_view(([1usize, 3, input.height, input.width], &input.data[..]))?;
        let outputs = self
            .session
            .run(ort::inputs![self.input_name.as_str() => tensor])?;
        let (shape, raw) = outputs[self.output_name.as_str()].try_extract_tensor::<f32>()?;
        let dims: Vec<usize> = shape.iter().map(|&d| d.max(0) as usize).collect();
        if dims.len() != 4 || dims[0] != 1 || dims[1] != CHANNELS {
            return Err(PoseError::ModelInterface {
                path: self.model_path.clone(),
                detail: format!("output has shape {dims:?}, expected [1, {CHANNELS}, h, w]"),
            });
        }
        let maps = upsample(
            raw,
            CHANNELS,
            (dims[2], dims[3]),
            (input.height, input.width),
        )?;
        Ok((maps, input))
    }
}

/// Step 6's back-mapping: decoded persons in net pixels → [`Person`]s in the pixels of a
/// `width × height` source frame. A keypoint that lands outside the frame (in the padding of
/// the net input) is reported missing: it cannot belong to the image.
pub fn to_persons(
    decoded: &[super::openpose_decode::DecodedPerson],
    scale: f64,
    (width, height): (u32, u32),
) -> Vec<Person> {
    let inside = |x: f64, y: f64| {
        (-0.5..width as f64 - 0.5).contains(&x) && (-0.5..height as f64 - 0.5).contains(&y)
    };
    decoded
        .iter()
        .enumerate()
        .map(|(rank, d)| {
            let mut body = Body25::default();
            for (k, part) in body.keypoints.iter_mut().zip(&d.parts) {
                if let Some(p) = part {
                    let (x, y) = (p.x as f64 / scale, p.y as f64 / scale);
                    if inside(x, y) {
                        *k = Keypoint::new(x as f32, y as f32, p.score);
                    }
                }
            }
            Person {
                track_id: rank as u64,
                score: d.score(),
                body,
                hands: Default::default(),
            }
        })
        .collect()
}

impl PoseModel for OpenPose {
    fn name(&self) -> &str {
        "openpose"
    }

    fn estimate(&mut self, frame: RgbImage<'_>) -> Result<Vec<Person>, PoseError> {
        let (maps, input) = self.maps(frame)?;
        let decoded = decode(&maps, input.width, input.height, &self.config.decode)?;
        tracing::debug!(
            people = decoded.len(),
            net_w = input.width,
            net_h = input.height,
            "OpenPose frame"
        );
        Ok(to_persons(
            &decoded,
            input.scale,
            (frame.width(), frame.height()),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn net_resolution_parsing_and_sizes() {
        let r: NetResolution = "-1x368".parse().unwrap();
        assert_eq!(r, NetResolution::default());
        assert_eq!(r.to_string(), "-1x368");
        // OpenPose: "-1x368 is equivalent to 656x368 in 16:9".
        assert_eq!(r.input_size(1920, 1080), (656, 368));
        assert_eq!(r.input_size(640, 480), (496, 368)); // 490.7 → 496
        let fixed: NetResolution = "656x368".parse().unwrap();
        assert_eq!(fixed.input_size(1, 1), (656, 368));
        // Wider than 16:9: net_resolution_dynamic 1 caps the free width at its 16:9 value
        // (min(368·16/9, 368·2) = 654.2 → 656); without the limit it follows the frame.
        assert_eq!(r.input_size(1000, 500), (656, 368));
        let free = NetResolution { dynamic: 0.0, ..r };
        assert_eq!(free.input_size(1000, 500), (736, 368));
        // A free height is capped at 9/16 of the width, as OpenPose's code does (so a 4:3
        // frame at 320x-1 gets min(180, 240) = 180 → 176; with the limit off, 240).
        let by_width: NetResolution = "320x-1".parse().unwrap();
        assert_eq!(by_width.input_size(640, 480), (320, 176));
        let by_width_free = NetResolution {
            dynamic: 0.0,
            ..by_width
        };
        assert_eq!(by_width_free.input_size(640, 480), (320, 240));
        for bad in ["", "368", "-1x-1", "650x368", "0x368", "axb", "-2x368"] {
            assert!(bad.parse::<NetResolution>().is_err(), "{bad}");
        }
    }

    #[test]
    fn preprocessing_is_bgr_top_left_scaled_and_padded() {
        // A uniform 8×4 frame into a 32x32 input: scale min(32/8, 32/4) = 4, the image covers
        // the top 16 rows (source pixel centre i → net pixel centre 4·i), black below.
        let data: Vec<u8> = [200u8, 100, 0].repeat(8 * 4);
        let frame = RgbImage::new(8, 4, &data).unwrap();
        let res: NetResolution = "32x32".parse().unwrap();
        let input = preprocess(frame, &res).unwrap();
        assert_eq!((input.width, input.height), (32, 32));
        assert!((input.scale - 4.0).abs() < 1e-12);
        let plane = 32 * 32;
        let at = |c: usize, x: usize, y: usize| input.data[c * plane + y * 32 + x];
        // Net pixel (12, 4) is source pixel (3, 1): B, G, R = 0, 100, 200 → v/256 − 0.5.
        for (c, v) in [(0, 0.0), (1, 100.0), (2, 200.0)] {
            assert!(
                (at(c, 12, 4) - (v / 256.0 - 0.5)).abs() < 1e-6,
                "channel {c}"
            );
            // Far below the image: padding, black → −0.5.
            assert_eq!(at(c, 12, 30), -0.5);
        }
    }

    #[test]
    fn decoded_persons_map_back_to_source_pixels_without_padding() {
        use crate::pose::openpose_decode::{DecodedPerson, Peak};
        let mut parts = [None; 25];
        parts[1] = Some(Peak {
            x: 100.5,
            y: 40.25,
            score: 0.8,
        });
        parts[2] = Some(Peak {
            x: 300.0,
            y: 40.0,
            score: 0.7,
        }); // source x 600: inside
        parts[3] = Some(Peak {
            x: 330.0,
            y: 40.0,
            score: 0.7,
        }); // x 660: in the padding
        let d = DecodedPerson {
            parts,
            raw_score: 4.5,
            part_count: 3,
        };
        // Source 640×480 at scale 0.5 (net 320×240 plus padding to the right).
        let persons = to_persons(&[d], 0.5, (640, 480));
        let body = &persons[0].body;
        assert_eq!(body.keypoints[1].position(), Some([201.0, 80.5]));
        assert_eq!(body.keypoints[1].confidence, 0.8);
        assert_eq!(body.keypoints[2].position(), Some([600.0, 80.0]));
        assert!(!body.keypoints[3].is_present());
        assert!(!body.keypoints[0].is_present());
        assert!((persons[0].score - 0.9).abs() < 1e-6); // 4.5 / (2·3 − 1)
    }

    #[test]
    fn upsampling_is_per_channel_bicubic_to_the_net_input_size() {
        // Two 2×8 channels: a constant and a horizontal ramp 0, 1, …, 7.
        let ramp: Vec<f32> = (0..16).map(|i| (i % 8) as f32).collect();
        let maps = [vec![0.7f32; 16], ramp].concat();
        let up = upsample(&maps, 2, (2, 8), (16, 64)).unwrap();
        assert_eq!(up.len(), 2 * 16 * 64);
        let plane = 16 * 64;
        assert!(
            up[..plane].iter().all(|v| (v - 0.7).abs() < 1e-5),
            "constant stays constant"
        );
        // OpenCV's half-pixel mapping, output column j samples input x = (j + 0.5)/8 − 0.5,
        // with the cubic convolution kernel of a = −0.75 and replicated borders.
        let a = -0.75f32;
        let kernel = |t: f32| {
            let w0 = ((a * (t + 1.0) - 5.0 * a) * (t + 1.0) + 8.0 * a) * (t + 1.0) - 4.0 * a;
            let w1 = ((a + 2.0) * t - (a + 3.0)) * t * t + 1.0;
            let u = 1.0 - t;
            let w2 = ((a + 2.0) * u - (a + 3.0)) * u * u + 1.0;
            [w0, w1, w2, 1.0 - w0 - w1 - w2]
        };
        let ramp = &up[plane..];
        for j in 0..64 {
            let x = (j as f32 + 0.5) / 8.0 - 0.5;
            let (i, t) = (x.floor() as i32, x - x.floor());
            let want: f32 = kernel(t)
                .iter()
                .enumerate()
                .map(|(k, w)| w * (i - 1 + k as i32).clamp(0, 7) as f32)
                .sum();
            let v = ramp[5 * 64 + j];
            assert!((v - want).abs() < 1e-4, "column {j}: {v}, want {want}");
        }
    }
}
