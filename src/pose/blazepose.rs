//! MediaPipe BlazePose GHUM (full) landmark model as a single-subject tracker.
//!
//! # Pipeline per frame
//! 1. **Crop.** The crop is a rotated square [`Roi`] warped to 256×256 with OpenCV
//!    `warp_affine` (bilinear, zero border), converted to RGB float in [0, 1].
//! 2. **Inference** (`ort`): `input_1` `[1,256,256,3]` → `Identity` (39 × (x, y, z,
//!    visibility logit, presence logit) in crop pixels) and `Identity_1` (pose presence, a
//!    probability). See `models/README.md`.
//! 3. **Decode.** Landmarks are mapped back through the ROI's affine map to image pixels;
//!    visibility → sigmoid → keypoint confidence; the 33 BlazePose points are mapped to
//!    BODY-25 (`to_body25`). Nothing is reported from a crop whose presence is below
//!    [`BlazePoseConfig::presence_threshold`].
//! 4. **Next ROI** (MediaPipe's `PoseLandmarksToRoi`): the crop for frame t+1 comes from frame
//!    t's auxiliary landmarks — 33 (body centre, at the hips) and 34 (scale/rotation point):
//!    centre = landmark 33, side = 2·|34 − 33| · 1.25, rotated so that 34 is straight up.
//!
//! # Acquisition without a detector
//! MediaPipe finds the first ROI with a separate detector (`pose_detection.tflite`, not
//! bundled, see `models/README.md`). Here the landmark model's own presence output does the
//! search: on the first frame, and whenever presence drops below threshold, the backend runs
//! the model on candidate crops — the whole image letterboxed, then square tiles at
//! [`BlazePoseConfig::search_fractions`] of the shorter image side — and every candidate with
//! presence ≥ threshold is refined by re-cropping from its own auxiliary landmarks
//! ([`BlazePoseConfig::refine_iterations`] times; a candidate whose refined crop loses presence
//! is dropped). Duplicates (same body centre) are merged, candidates much smaller than and
//! inside another candidate's crop are dropped (a tile showing only a face can make the model
//! fit a tiny body onto it), and the
//! [`SubjectSelector`] picks the subject (default: shoulders nearest the image centre,
//! largest; the previous subject's identity is kept when it is found again near where it was).

use std::path::{Path, PathBuf};

use opencv::core::{Mat, Scalar, Size, ToInputArray, Vec3b, BORDER_CONSTANT};
use opencv::imgproc::{warp_affine, INTER_LINEAR, WARP_INVERSE_MAP};
use opencv::prelude::*;
use ort::session::Session;
use ort::value::TensorRef;

use super::body25::{Body25, HandKeypoints, Hands, Joint, Keypoint, Person};
use super::roi::Roi;
use super::select::{SelectionPolicy, SubjectSelector};
use super::{PoseError, PoseModel, RgbImage};

/// File name of the bundled model under `models/`.
pub const MODEL_FILE: &str = "blazepose_landmark_full.onnx";
/// Environment variable that overrides the model path (when the config gives none).
pub const MODEL_ENV: &str = "MANIPULENS_BLAZEPOSE_MODEL";
/// Side of the model's square input, pixels.
pub const INPUT_SIZE: usize = 256;
const NUM_LANDMARKS: usize = 39;
/// During acquisition, a candidate whose crop is smaller than `1 / NESTED_SIDE_RATIO` of
/// another's and whose body centre lies inside that other crop is discarded as a body part.
const NESTED_SIDE_RATIO: f32 = 0.6;
const INPUT_NAME: &str = "input_1";
const LANDMARKS_OUTPUT: &str = "Identity";
const PRESENCE_OUTPUT: &str = "Identity_1";

/// The bundled model: `models/blazepose_landmark_full.onnx` under the crate root.
pub fn bundled_model_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(MODEL_FILE)
}

/// Where the model is loaded from: `override_path` if given, else `$MANIPULENS_BLAZEPOSE_MODEL`
/// if set, else [`bundled_model_path`].
pub fn resolve_model_path(override_path: Option<&Path>) -> PathBuf {
    if let Some(p) = override_path {
        return p.to_path_buf();
    }
    match std::env::var_os(MODEL_ENV) {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => bundled_model_path(),
    }
}

/// Deliberate pipeline faults, for tests that prove the accuracy tests catch such bugs.
/// Only compiled with the `fault-injection` feature (enabled for this crate's own tests).
#[cfg(feature = "fault-injection")]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Faults {
    /// Feed BGR instead of RGB.
    pub swap_rb: bool,
    /// Input value range.
    pub range: FaultRange,
    /// Map crop landmarks back as if the crop were the whole image (ignoring the ROI).
    pub ignore_roi_in_back_mapping: bool,
    /// A pose model slower than the camera: each frame takes this much longer (ms), for the
    /// live source's back-pressure tests.
    pub delay_ms: u64,
}

/// Input value range used under fault injection.
#[cfg(feature = "fault-injection")]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FaultRange {
    /// The correct range, [0, 1].
    #[default]
    ZeroOne,
    /// [-1, 1] (a common normalisation for other models).
    MinusOneOne,
    /// Raw bytes, 0..255 (the division by 255 forgotten).
    Raw255,
}

/// Settings of the BlazePose backend.
#[derive(Debug, Clone)]
pub struct BlazePoseConfig {
    /// Model file; `None` → [`resolve_model_path`]`(None)`.
    pub model_path: Option<PathBuf>,
    /// Minimum pose presence (`Identity_1`, a probability) for a crop to count (MediaPipe: 0.5).
    pub presence_threshold: f32,
    /// Scale-up of the ROI from the auxiliary landmarks (MediaPipe: 1.25).
    pub roi_scale: f32,
    /// Re-crops from a candidate's own landmarks during acquisition.
    pub refine_iterations: usize,
    /// Tile sizes of the acquisition search, as fractions of the shorter image side (after
    /// the whole letterboxed image).
    pub search_fractions: Vec<f32>,
    /// ONNX Runtime threads ([`crate::runtime::Threads::standalone`] by default).
    pub threads: crate::runtime::Threads,
    /// Who is the subject when several people are found.
    pub policy: SelectionPolicy,
    /// Deliberate faults (tests only).
    #[cfg(feature = "fault-injection")]
    pub faults: Faults,
}

impl Default for BlazePoseConfig {
    fn default() -> Self {
        BlazePoseConfig {
            model_path: None,
            presence_threshold: 0.5,
            roi_scale: 1.25,
            refine_iterations: 2,
            search_fractions: vec![1.0, 0.6],
            threads: crate::runtime::Threads::standalone(),
            policy: SelectionPolicy::default(),
            #[cfg(feature = "fault-injection")]
            faults: Faults::default(),
        }
    }
}

/// One run of the landmark model on one ROI, decoded to image coordinates.
#[derive(Debug, Clone)]
struct Estimate {
    roi: Roi,
    presence: f32,
    /// Landmarks in corner-based image pixels.
    points: [[f32; 2]; NUM_LANDMARKS],
    /// sigmoid(visibility logit) per landmark.
    visibility: [f32; NUM_LANDMARKS],
}

impl Estimate {
    /// The ROI for the next frame, from the auxiliary landmarks 33 and 34.
    fn next_roi(&self, scale: f32) -> Option<Roi> {
        Roi::from_alignment(self.points[33], self.points[34], scale)
    }
}

/// One run of the landmark model on one crop ([`BlazePose::estimate_in_roi`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RoiEstimate {
    /// Pose presence in [0, 1].
    pub presence: f32,
    /// The 33 BlazePose landmarks, image pixels (centre convention).
    pub landmarks: Vec<[f32; 2]>,
    /// sigmoid(visibility) of the 33 landmarks.
    pub visibility: Vec<f32>,
    /// The landmarks mapped to BODY-25.
    pub body: Body25,
    /// The crop the tracker would use on the next frame.
    pub next_roi: Option<Roi>,
}

/// The BlazePose backend: crop, infer, decode, track. See the module docs.
pub struct BlazePose {
    session: Session,
    config: BlazePoseConfig,
    model_path: PathBuf,
    /// `blazepose-full` for the bundled model, else names the user's model file, so a log
    /// never credits the bundled model with another model's keypoints.
    name: String,
    selector: SubjectSelector,
    /// ROI and track id of the subject, while tracked.
    track: Option<(Roi, u64)>,
    input: Vec<f32>,
    crop: Mat,
}

impl std::fmt::Debug for BlazePose {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BlazePose")
            .field("model_path", &self.model_path)
            .field("config", &self.config)
            .field("track", &self.track)
            .finish()
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl BlazePose {
    /// Loads the model (see [`resolve_model_path`]) and checks its interface.
    pub fn new(config: BlazePoseConfig) -> Result<Self, PoseError> {
        let model_path = resolve_model_path(config.model_path.as_deref());
        let session = crate::runtime::load_session(&model_path, config.threads)?;
        check_interface(&session, &model_path)?;
        tracing::info!(model = %model_path.display(), "BlazePose landmark model loaded");
        let name = if model_path == bundled_model_path() {
            "blazepose-full".to_string()
        } else {
            format!(
                "blazepose ({})",
                model_path.file_name().map_or_else(
                    || model_path.display().to_string(),
                    |f| f.to_string_lossy().into_owned()
                )
            )
        };
        Ok(BlazePose {
            session,
            name,
            selector: SubjectSelector::new(config.policy),
            config,
            model_path,
            track: None,
            input: vec![0.0; INPUT_SIZE * INPUT_SIZE * 3],
            crop: Mat::default(),
        })
    }

    /// The bundled model with default settings.
    pub fn bundled() -> Result<Self, PoseError> {
        BlazePose::new(BlazePoseConfig::default())
    }

    /// The model file in use.
    pub fn model_path(&self) -> &Path {
        &self.model_path
    }

    /// The settings in use.
    pub fn config(&self) -> &BlazePoseConfig {
        &self.config
    }

    /// Whether a subject is currently tracked.
    pub fn is_tracking(&self) -> bool {
        self.track.is_some()
    }

    /// Runs the landmark model once on a given crop, without tracking or acquisition (for an
    /// externally supplied ROI, e.g. from a detector, and for parity tests). Coordinates are
    /// in the public pixel convention. Unlike [`PoseModel::estimate`], this reports the
    /// landmarks whatever the presence; the caller decides.
    pub fn estimate_in_roi(
        &mut self,
        frame: RgbImage<'_>,
        roi: &Roi,
    ) -> Result<RoiEstimate, PoseError> {
        let size = (frame.width(), frame.height());
        let mat =
            Mat::new_rows_cols_with_bytes::<Vec3b>(size.1 as i32, size.0 as i32, frame.data())?;
        let est = self.run_roi(&mat, size, roi)?;
        Ok(RoiEstimate {
            presence: est.presence,
            landmarks: est.points[..33]
                .iter()
                .map(|p| [p[0] - 0.5, p[1] - 0.5])
                .collect(),
            visibility: est.visibility[..33].to_vec(),
            body: to_body25(&est.points, &est.visibility),
            next_roi: est.next_roi(self.config.roi_scale),
        })
    }

    /// Crops `roi` from `frame`, runs the model, decodes to image coordinates.
    fn run_roi(
        &mut self,
        frame: &impl ToInputArray,
        size: (u32, u32),
        roi: &Roi,
    ) -> Result<Estimate, PoseError> {
        let m = roi.crop_index_to_source_index(INPUT_SIZE as f32);
        let m = Mat::from_slice_2d(&m)?;
        let n = INPUT_SIZE as i32;
        warp_affine(
            frame,
            &mut self.crop,
            &m,
            Size::new(n, n),
            INTER_LINEAR | WARP_INVERSE_MAP,
            BORDER_CONSTANT,
            Scalar::default(),
        )?;
        self.fill_input()?;

        let tensor =
            TensorRef::from_array_view(([1usize, INPUT_SIZE, INPUT_SIZE, 3], &self.input[..]))?;
        let mut raw = [0.0f32; NUM_LANDMARKS * 5];
        let presence = {
            let outputs = self.session.run(ort::inputs![INPUT_NAME => tensor])?;
            let (_, lm) = outputs[LANDMARKS_OUTPUT].try_extract_tensor::<f32>()?;
            let (_, presence) = outputs[PRESENCE_OUTPUT].try_extract_tensor::<f32>()?;
            // Lengths were checked against the model's declared shapes at load time.
            let n = lm.len().min(raw.len());
            raw[..n].copy_from_slice(&lm[..n]);
            presence.first().copied().unwrap_or(0.0)
        };

        let mut points = [[0.0f32; 2]; NUM_LANDMARKS];
        let mut visibility = [0.0f32; NUM_LANDMARKS];
        for i in 0..NUM_LANDMARKS {
            let q = [raw[i * 5], raw[i * 5 + 1]];
            points[i] = self.back_map(roi, q, size);
            visibility[i] = sigmoid(raw[i * 5 + 3]);
        }
        Ok(Estimate {
            roi: *roi,
            presence: if presence.is_finite() { presence } else { 0.0 },
            points,
            visibility,
        })
    }

    /// Crop landmark (crop pixels, corner-based) → corner-based image pixels.
    #[cfg_attr(not(feature = "fault-injection"), allow(unused_variables))]
    fn back_map(&self, roi: &Roi, q: [f32; 2], size: (u32, u32)) -> [f32; 2] {
        #[cfg(feature = "fault-injection")]
        if self.config.faults.ignore_roi_in_back_mapping {
            let s = INPUT_SIZE as f32;
            return [q[0] / s * size.0 as f32, q[1] / s * size.1 as f32];
        }
        roi.crop_to_image_corner(q, INPUT_SIZE as f32)
    }

    /// Crop bytes (RGB8) → model input (RGB float in [0, 1]).
    fn fill_input(&mut self) -> Result<(), PoseError> {
        let bytes = self.crop.data_bytes()?;
        #[cfg(feature = "fault-injection")]
        {
            let f = self.config.faults;
            if (Faults { delay_ms: 0, ..f }) != Faults::default() {
                for (px, out) in bytes.chunks_exact(3).zip(self.input.chunks_exact_mut(3)) {
                    let (r, g, b) = if f.swap_rb {
                        (px[2], px[1], px[0])
                    } else {
                        (px[0], px[1], px[2])
                    };
                    for (o, v) in out.iter_mut().zip([r, g, b]) {
                        *o = match f.range {
                            FaultRange::ZeroOne => v as f32 / 255.0,
                            FaultRange::MinusOneOne => v as f32 / 127.5 - 1.0,
                            FaultRange::Raw255 => v as f32,
                        };
                    }
                }
                return Ok(());
            }
        }
        for (o, &v) in self.input.iter_mut().zip(bytes) {
            *o = v as f32 * (1.0 / 255.0);
        }
        Ok(())
    }

    /// Runs on `roi` and re-crops from the result `refine` times; `None` if presence is lost.
    fn refine(
        &mut self,
        frame: &impl ToInputArray,
        size: (u32, u32),
        roi: &Roi,
        refine: usize,
    ) -> Result<Option<Estimate>, PoseError> {
        let mut est = self.run_roi(frame, size, roi)?;
        if est.presence < self.config.presence_threshold {
            return Ok(None);
        }
        for _ in 0..refine {
            let Some(next) = est.next_roi(self.config.roi_scale) else {
                return Ok(None);
            };
            est = self.run_roi(frame, size, &next)?;
            if est.presence < self.config.presence_threshold {
                return Ok(None);
            }
        }
        Ok(Some(est))
    }

    /// Searches candidate crops for people; returns the refined estimates, duplicates merged.
    fn search(
        &mut self,
        frame: &impl ToInputArray,
        size: (u32, u32),
    ) -> Result<Vec<Estimate>, PoseError> {
        let (w, h) = size;
        let mut candidates = vec![Roi::letterbox(w, h)];
        for &f in &self.config.search_fractions.clone() {
            if f < 1.0 || w != h {
                candidates.extend(Roi::tiles(w, h, f));
            }
        }
        let mut found: Vec<Estimate> = Vec::new();
        for roi in &candidates {
            let Some(est) = self.refine(frame, size, roi, self.config.refine_iterations)? else {
                continue;
            };
            tracing::debug!(start = ?roi, refined = ?est.roi, presence = est.presence, lsh = ?est.points[11], rsh = ?est.points[12], "acquisition candidate");
            let dup = found.iter_mut().find(|e| {
                let d = (e.points[33][0] - est.points[33][0])
                    .hypot(e.points[33][1] - est.points[33][1]);
                d < 0.2 * e.roi.side.min(est.roi.side)
            });
            match dup {
                Some(e) if e.presence >= est.presence => {}
                Some(e) => *e = est,
                None => found.push(est),
            }
        }
        // A much smaller "person" whose centre lies inside another's crop is a part of that
        // person taken for a whole body (the model fits a tiny body onto a face or a hand when
        // a tile shows only that); drop it.
        let keep: Vec<bool> = found
            .iter()
            .map(|a| {
                !found.iter().any(|b| {
                    b.roi.side * NESTED_SIDE_RATIO > a.roi.side
                        && b.roi.contains_corner(a.points[33])
                })
            })
            .collect();
        let found: Vec<Estimate> = found
            .into_iter()
            .zip(keep)
            .filter_map(|(e, k)| k.then_some(e))
            .collect();
        tracing::debug!(
            candidates = candidates.len(),
            found = found.len(),
            "acquisition search"
        );
        Ok(found)
    }

    fn person(&self, est: &Estimate, track_id: u64) -> Person {
        Person {
            track_id,
            score: est.presence,
            body: to_body25(&est.points, &est.visibility),
            hands: to_hands(&est.points, &est.visibility),
        }
    }
}

impl PoseModel for BlazePose {
    fn name(&self) -> &str {
        &self.name
    }

    fn estimate(&mut self, frame: RgbImage<'_>) -> Result<Vec<Person>, PoseError> {
        #[cfg(feature = "fault-injection")]
        if self.config.faults.delay_ms > 0 {
            std::thread::sleep(std::time::Duration::from_millis(
                self.config.faults.delay_ms,
            ));
        }
        let size = (frame.width(), frame.height());
        let mat =
            Mat::new_rows_cols_with_bytes::<Vec3b>(size.1 as i32, size.0 as i32, frame.data())?;

        if let Some((roi, id)) = self.track {
            let est = self.run_roi(&mat, size, &roi)?;
            if est.presence >= self.config.presence_threshold {
                let person = self.person(&est, id);
                self.selector.update(id, &person.body);
                self.track = est.next_roi(self.config.roi_scale).map(|r| (r, id));
                return Ok(vec![person]);
            }
            tracing::info!(
                presence = est.presence,
                track_id = id,
                "subject lost; re-acquiring"
            );
            self.track = None;
        }

        let found = self.search(&mat, size)?;
        let bodies: Vec<Body25> = found
            .iter()
            .map(|e| to_body25(&e.points, &e.visibility))
            .collect();
        let Some((i, id)) = self.selector.select(&bodies, size.0, size.1) else {
            return Ok(Vec::new());
        };
        let est = &found[i];
        tracing::info!(
            track_id = id,
            presence = est.presence,
            people = found.len(),
            "subject acquired"
        );
        self.track = est.next_roi(self.config.roi_scale).map(|r| (r, id));
        Ok(vec![self.person(est, id)])
    }

    fn reset(&mut self) {
        self.track = None;
        self.selector.reset();
    }
}

fn check_interface(session: &Session, path: &Path) -> Result<(), PoseError> {
    let bad = |detail: String| PoseError::ModelInterface {
        path: path.to_path_buf(),
        detail,
    };
    let input = session
        .inputs()
        .iter()
        .find(|i| i.name() == INPUT_NAME)
        .ok_or_else(|| bad(format!("no input named `{INPUT_NAME}`")))?;
    let shape: Vec<i64> = input
        .dtype()
        .tensor_shape()
        .map(|s| s.iter().copied().collect())
        .unwrap_or_default();
    let want = [1, INPUT_SIZE as i64, INPUT_SIZE as i64, 3];
    if shape.len() != 4 || shape.iter().zip(want).any(|(&d, w)| d != w && d != -1) {
        return Err(bad(format!(
            "input `{INPUT_NAME}` has shape {shape:?}, expected {want:?}"
        )));
    }
    for (name, len) in [(LANDMARKS_OUTPUT, NUM_LANDMARKS * 5), (PRESENCE_OUTPUT, 1)] {
        let out = session
            .outputs()
            .iter()
            .find(|o| o.name() == name)
            .ok_or_else(|| bad(format!("no output named `{name}`")))?;
        let n: i64 = out
            .dtype()
            .tensor_shape()
            .map(|s| s.iter().map(|&d| d.max(1)).product())
            .unwrap_or(0);
        if n != len as i64 {
            return Err(bad(format!(
                "output `{name}` has {n} values, expected {len}"
            )));
        }
    }
    // ONNX Runtime computes every output on every call; an unpruned conversion still works
    // but pays for the segmentation and heatmap decoders (about 3x the inference time).
    let unused: Vec<&str> = session
        .outputs()
        .iter()
        .map(|o| o.name())
        .filter(|n| *n != LANDMARKS_OUTPUT && *n != PRESENCE_OUTPUT)
        .collect();
    if !unused.is_empty() {
        tracing::warn!(
            model = %path.display(),
            ?unused,
            "the model computes outputs manipulens does not read; prune it with \
             models/prune_blazepose.py for about 3x faster inference"
        );
    }
    Ok(())
}

/// BlazePose landmark index for each BODY-25 keypoint taken directly (see `models/README.md`).
const DIRECT: [(Joint, usize); 21] = [
    (Joint::Nose, 0),
    (Joint::RShoulder, 12),
    (Joint::RElbow, 14),
    (Joint::RWrist, 16),
    (Joint::LShoulder, 11),
    (Joint::LElbow, 13),
    (Joint::LWrist, 15),
    (Joint::RHip, 24),
    (Joint::RKnee, 26),
    (Joint::RAnkle, 28),
    (Joint::LHip, 23),
    (Joint::LKnee, 25),
    (Joint::LAnkle, 27),
    (Joint::REye, 5),
    (Joint::LEye, 2),
    (Joint::REar, 8),
    (Joint::LEar, 7),
    (Joint::LBigToe, 31),
    (Joint::LHeel, 29),
    (Joint::RBigToe, 32),
    (Joint::RHeel, 30),
];

/// Maps BlazePose landmarks (corner-based image pixels, sigmoid visibilities) to BODY-25 in the
/// public pixel convention. Neck = mid-shoulders, MidHip = mid-hips (confidence = the smaller
/// of the two); heels and big toes from BlazePose's heel / foot-index; small toes missing.
fn to_body25(points: &[[f32; 2]; NUM_LANDMARKS], vis: &[f32; NUM_LANDMARKS]) -> Body25 {
    let kp = |i: usize| Keypoint::new(points[i][0] - 0.5, points[i][1] - 0.5, vis[i]);
    let mid = |a: usize, b: usize| {
        Keypoint::new(
            (points[a][0] + points[b][0]) * 0.5 - 0.5,
            (points[a][1] + points[b][1]) * 0.5 - 0.5,
            vis[a].min(vis[b]),
        )
    };
    let mut body = Body25::default();
    for (joint, i) in DIRECT {
        body.set(joint, kp(i));
    }
    body.set(Joint::Neck, mid(11, 12));
    body.set(Joint::MidHip, mid(23, 24));
    body
}

/// BlazePose's hand landmarks (pinky, index, thumb of each side: 17…22) in the public pixel
/// convention, with their visibilities as confidences.
fn to_hands(points: &[[f32; 2]; NUM_LANDMARKS], vis: &[f32; NUM_LANDMARKS]) -> Hands {
    let kp = |i: usize| Keypoint::new(points[i][0] - 0.5, points[i][1] - 0.5, vis[i]);
    let hand = |pinky: usize, index: usize, thumb: usize| HandKeypoints {
        index: kp(index),
        pinky: kp(pinky),
        thumb: kp(thumb),
    };
    Hands {
        right: Some(hand(18, 20, 22)),
        left: Some(hand(17, 19, 21)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_landmarks_are_kept_per_side() {
        let mut points = [[0.0f32; 2]; NUM_LANDMARKS];
        for (i, p) in points.iter_mut().enumerate() {
            *p = [i as f32 + 0.5, 100.0 + i as f32 + 0.5];
        }
        let mut vis = [0.9f32; NUM_LANDMARKS];
        vis[21] = 0.0;
        let h = to_hands(&points, &vis);
        let r = h.right.unwrap();
        assert_eq!(r.pinky.position(), Some([18.0, 118.0]));
        assert_eq!(r.index.position(), Some([20.0, 120.0]));
        assert_eq!(r.thumb.position(), Some([22.0, 122.0]));
        let l = h.left.unwrap();
        assert_eq!(l.pinky.position(), Some([17.0, 117.0]));
        assert_eq!(l.index.position(), Some([19.0, 119.0]));
        assert!(!l.thumb.is_present(), "visibility 0 is missing");
        assert_eq!(r.index.confidence, 0.9);
    }

    #[test]
    fn mapping_covers_body25_except_small_toes() {
        let mut points = [[0.0f32; 2]; NUM_LANDMARKS];
        for (i, p) in points.iter_mut().enumerate() {
            *p = [i as f32 + 0.5, 100.0 + i as f32 + 0.5];
        }
        let vis = [0.9f32; NUM_LANDMARKS];
        let b = to_body25(&points, &vis);
        assert_eq!(b.position(Joint::RShoulder), Some([12.0, 112.0]));
        assert_eq!(b.position(Joint::LWrist), Some([15.0, 115.0]));
        assert_eq!(b.position(Joint::Neck), Some([11.5, 111.5]));
        assert_eq!(b.position(Joint::MidHip), Some([23.5, 123.5]));
        assert_eq!(b.position(Joint::RBigToe), Some([32.0, 132.0]));
        assert!(!b.get(Joint::LSmallToe).is_present());
        assert!(!b.get(Joint::RSmallToe).is_present());
        let present = b.keypoints.iter().filter(|k| k.is_present()).count();
        assert_eq!(present, 23);
    }
}
