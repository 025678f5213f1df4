//! OpenPose `--write_json` files: a pose source that replays them, and a writer of that format
//! for the persons of any backend.
//!
//! # Format (`shared/reference/openpose-body25.md`)
//! One file per frame, `<name>_keypoints.json`:
//! `{"version":1.3,"people":[{"person_id":[-1],"pose_keypoints_2d":[x,y,c,…],…}]}`.
//! `pose_keypoints_2d` holds 25 × (x, y, c) in source pixels (`--keypoint_scale 0`);
//! `pose_keypoints_3d` holds 25 × (x, y, z, c) when OpenPose's 3D module ran (else empty), in
//! the units of OpenPose's camera calibration. A missing keypoint is written as zeros; here it
//! becomes [`Keypoint::MISSING`] (confidence 0), never a point at (0, 0). Face arrays are
//! ignored on reading and written empty. Of `hand_left_keypoints_2d` / `hand_right_keypoints_2d`
//! (21 × (x, y, c): 0 wrist, 1–4 thumb, 5–8 index, …, 17–20 pinky) the index knuckle (5), the
//! pinky knuckle (17) and the thumb's MCP (2) are read into [`Hands`]; an empty array means the
//! hand was not estimated. A person with hand landmarks is written with all 21 points, the
//! wrist (0) from the body's wrist and the three landmarks, the other points missing (zeros).
//!
//! On reading, `version` may be a number or a string and `person_id` a number or a one-element
//! array (OpenPose writes `[-1]` when tracking is off); anything else that does not fit is an
//! error naming the file and the person.
//!
//! # Pixel convention
//! OpenPose's 2D coordinates are corner-based: its NMS adds `0.5 / scale` to each peak in net
//! pixels before scaling to the source (`poseExtractorCaffe.cpp`, `nmsOffset`), so the centre of
//! source pixel column `i` is written as `x = i + 0.5`. This crate's convention has that centre
//! at `x = i` (`docs/CONVENTIONS.md`), so reading subtracts [`PIXEL_OFFSET`] from x and y and
//! writing adds it back; the JSON files stay exactly OpenPose's. 3D keypoints are metric and
//! taken as they are.
//!
//! # Source
//! [`OpenPoseJsonSource`] lists the `*_keypoints.json` files of a folder in natural order (so
//! `f2` comes before `f10`, and zero-padded frame numbers sort as numbers) and yields one
//! [`JsonFrame`] per file. It also implements [`PoseModel`], ignoring the pixels it is given:
//! frame `t` of a capture gets the persons of file `t`.

use std::cmp::Ordering;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::body25::{Body25, HandKeypoints, Hands, Keypoint, Person, BODY25_LEN};
use super::{PoseError, PoseModel, RgbImage};

/// File-name suffix of OpenPose's per-frame JSON files.
pub const FILE_SUFFIX: &str = "_keypoints.json";
/// The `version` OpenPose 1.7 writes.
pub const VERSION: f64 = 1.3;
/// OpenPose JSON x/y minus this crate's x/y: OpenPose puts pixel centres at `i + 0.5`.
pub const PIXEL_OFFSET: f32 = 0.5;

/// One 3D keypoint of OpenPose's 3D module; confidence 0 means missing.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Keypoint3d {
    /// X in OpenPose's 3D frame.
    pub x: f32,
    /// Y in OpenPose's 3D frame.
    pub y: f32,
    /// Z in OpenPose's 3D frame.
    pub z: f32,
    /// 1 when triangulated, 0 when missing.
    pub confidence: f32,
}

impl Keypoint3d {
    /// Whether the keypoint was triangulated.
    pub fn is_present(&self) -> bool {
        self.confidence > 0.0
    }
}

/// One person of an OpenPose JSON frame.
#[derive(Debug, Clone, PartialEq)]
pub struct JsonPerson {
    /// OpenPose's `person_id` (−1 when tracking was off).
    pub person_id: i64,
    /// The 2D keypoints (source pixels).
    pub body: Body25,
    /// The 3D keypoints, when the file has them; lets the pipeline skip lifting.
    pub keypoints_3d: Option<[Keypoint3d; BODY25_LEN]>,
    /// The hand landmarks, where the file has hand arrays.
    pub hands: Hands,
}

impl JsonPerson {
    /// The 2D person, with `index` (its position in the file) as identity when OpenPose did
    /// not track (`person_id` < 0), and the mean confidence of its present keypoints as score.
    pub fn to_person(&self, index: usize) -> Person {
        let present: Vec<f32> = self
            .body
            .keypoints
            .iter()
            .filter(|k| k.is_present())
            .map(|k| k.confidence)
            .collect();
        let score = if present.is_empty() {
            0.0
        } else {
            present.iter().sum::<f32>() / present.len() as f32
        };
        Person {
            track_id: u64::try_from(self.person_id).unwrap_or(index as u64),
            score,
            body: self.body.clone(),
            hands: self.hands,
        }
    }
}

impl From<&Person> for JsonPerson {
    fn from(p: &Person) -> Self {
        JsonPerson {
            person_id: i64::try_from(p.track_id).unwrap_or(-1),
            body: p.body.clone(),
            keypoints_3d: None,
            hands: p.hands,
        }
    }
}

/// One parsed frame file.
#[derive(Debug, Clone, PartialEq)]
pub struct JsonFrame {
    /// The file it came from.
    pub path: PathBuf,
    /// The `version` field as written (number or string), if any.
    pub version: Option<String>,
    /// The people, in file order.
    pub people: Vec<JsonPerson>,
}

#[derive(Deserialize)]
struct RawFrame {
    #[serde(default)]
    version: Option<serde_json::Value>,
    people: Vec<RawPerson>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawId {
    One(i64),
    Many(Vec<i64>),
}

#[derive(Deserialize)]
struct RawPerson {
    #[serde(default)]
    person_id: Option<RawId>,
    #[serde(default)]
    pose_keypoints_2d: Vec<f32>,
    #[serde(default)]
    pose_keypoints_3d: Vec<f32>,
    #[serde(default)]
    hand_left_keypoints_2d: Vec<f32>,
    #[serde(default)]
    hand_right_keypoints_2d: Vec<f32>,
}

/// Number of OpenPose hand keypoints.
pub const HAND_LEN: usize = 21;
/// OpenPose hand keypoint of the wrist, the thumb's MCP, the index MCP and the pinky MCP.
const HAND_WRIST: usize = 0;
const HAND_THUMB: usize = 2;
const HAND_INDEX: usize = 5;
const HAND_PINKY: usize = 17;

/// One hand array of a file: `None` when empty, an error message when of the wrong size.
fn read_hand(values: &[f32]) -> Result<Option<HandKeypoints>, String> {
    match values.len() {
        0 => Ok(None),
        n if n == HAND_LEN * 3 => {
            let kp = |i: usize| {
                let v = &values[3 * i..3 * i + 3];
                Keypoint::new(v[0] - PIXEL_OFFSET, v[1] - PIXEL_OFFSET, v[2])
            };
            Ok(Some(HandKeypoints {
                index: kp(HAND_INDEX),
                pinky: kp(HAND_PINKY),
                thumb: kp(HAND_THUMB),
            }))
        }
        n => Err(format!(
            "has {n} values, expected {} (21 × x, y, c) or none",
            HAND_LEN * 3
        )),
    }
}

/// A hand's 21 OpenPose points (x, y, c): the wrist and the three landmarks, zeros elsewhere.
fn write_hand(hand: Option<&HandKeypoints>, wrist: &Keypoint) -> Vec<f32> {
    let Some(h) = hand else {
        return Vec::new();
    };
    let mut out = vec![0.0; HAND_LEN * 3];
    for (i, k) in [
        (HAND_WRIST, wrist),
        (HAND_THUMB, &h.thumb),
        (HAND_INDEX, &h.index),
        (HAND_PINKY, &h.pinky),
    ] {
        if k.is_present() {
            out[3 * i..3 * i + 3].copy_from_slice(&[
                k.x + PIXEL_OFFSET,
                k.y + PIXEL_OFFSET,
                k.confidence,
            ]);
        }
    }
    out
}

#[derive(Serialize)]
struct OutFrame<'a> {
    version: f64,
    people: Vec<OutPerson<'a>>,
}

#[derive(Serialize)]
struct OutPerson<'a> {
    person_id: [i64; 1],
    pose_keypoints_2d: Vec<f32>,
    face_keypoints_2d: &'a [f32],
    hand_left_keypoints_2d: Vec<f32>,
    hand_right_keypoints_2d: Vec<f32>,
    pose_keypoints_3d: Vec<f32>,
    face_keypoints_3d: &'a [f32],
    hand_left_keypoints_3d: &'a [f32],
    hand_right_keypoints_3d: &'a [f32],
}

fn json_error(path: &Path, message: impl Into<String>) -> PoseError {
    PoseError::Json {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Parses the text of one OpenPose JSON frame; `path` names it in errors.
pub fn parse_frame(text: &str, path: &Path) -> Result<JsonFrame, PoseError> {
    let raw: RawFrame = serde_json::from_str(text).map_err(|e| json_error(path, e.to_string()))?;
    let version = raw.version.map(|v| match v {
        serde_json::Value::String(s) => s,
        other => other.to_string(),
    });
    let mut people = Vec::with_capacity(raw.people.len());
    for (i, p) in raw.people.into_iter().enumerate() {
        let person_id = match p.person_id {
            None => -1,
            Some(RawId::One(id)) => id,
            Some(RawId::Many(ids)) => match ids[..] {
                [id] => id,
                _ => {
                    return Err(json_error(
                        path,
                        format!("person {i}: person_id must hold one id, has {}", ids.len()),
                    ))
                }
            },
        };
        let body = match p.pose_keypoints_2d.len() {
            0 => Body25::default(),
            n if n == BODY25_LEN * 3 => {
                let mut body = Body25::default();
                for (k, v) in body.keypoints.iter_mut().zip(p.pose_keypoints_2d.chunks(3)) {
                    *k = Keypoint::new(v[0] - PIXEL_OFFSET, v[1] - PIXEL_OFFSET, v[2]);
                }
                body
            }
            n => {
                return Err(json_error(
                    path,
                    format!(
                        "person {i}: pose_keypoints_2d has {n} values, expected {} (25 × x, y, c)",
                        BODY25_LEN * 3
                    ),
                ))
            }
        };
        let keypoints_3d = match p.pose_keypoints_3d.len() {
            0 => None,
            n if n == BODY25_LEN * 4 => {
                let mut kp = [Keypoint3d::default(); BODY25_LEN];
                for (k, v) in kp.iter_mut().zip(p.pose_keypoints_3d.chunks(4)) {
                    *k = Keypoint3d {
                        x: v[0],
                        y: v[1],
                        z: v[2],
                        confidence: v[3].max(0.0),
                    };
                }
                Some(kp)
            }
            n => {
                return Err(json_error(
                    path,
                    format!(
                    "person {i}: pose_keypoints_3d has {n} values, expected {} (25 × x, y, z, c)",
                    BODY25_LEN * 4
                ),
                ))
            }
        };
        let hand = |values: &[f32], name: &str| {
            read_hand(values).map_err(|m| json_error(path, format!("person {i}: {name} {m}")))
        };
        let hands = Hands {
            right: hand(&p.hand_right_keypoints_2d, "hand_right_keypoints_2d")?,
            left: hand(&p.hand_left_keypoints_2d, "hand_left_keypoints_2d")?,
        };
        people.push(JsonPerson {
            person_id,
            body,
            keypoints_3d,
            hands,
        });
    }
    Ok(JsonFrame {
        path: path.to_path_buf(),
        version,
        people,
    })
}

/// Reads and parses one OpenPose JSON frame file.
pub fn read_frame(path: &Path) -> Result<JsonFrame, PoseError> {
    let text = std::fs::read_to_string(path).map_err(|source| PoseError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_frame(&text, path)
}

/// The OpenPose JSON text for `people` (missing keypoints as zeros, `pose_keypoints_3d`
/// written when present).
pub fn frame_to_json(people: &[JsonPerson]) -> String {
    let frame = OutFrame {
        version: VERSION,
        people: people
            .iter()
            .map(|p| OutPerson {
                person_id: [p.person_id],
                pose_keypoints_2d: p
                    .body
                    .keypoints
                    .iter()
                    .flat_map(|k| {
                        if k.is_present() {
                            [k.x + PIXEL_OFFSET, k.y + PIXEL_OFFSET, k.confidence]
                        } else {
                            [0.0; 3]
                        }
                    })
                    .collect(),
                face_keypoints_2d: &[],
                hand_left_keypoints_2d: write_hand(
                    p.hands.left.as_ref(),
                    p.body.get(super::Joint::LWrist),
                ),
                hand_right_keypoints_2d: write_hand(
                    p.hands.right.as_ref(),
                    p.body.get(super::Joint::RWrist),
                ),
                pose_keypoints_3d: p
                    .keypoints_3d
                    .iter()
                    .flatten()
                    .flat_map(|k| {
                        if k.is_present() {
                            [k.x, k.y, k.z, k.confidence]
                        } else {
                            [0.0; 4]
                        }
                    })
                    .collect(),
                face_keypoints_3d: &[],
                hand_left_keypoints_3d: &[],
                hand_right_keypoints_3d: &[],
            })
            .collect(),
    };
    // Serialising plain numbers and arrays cannot fail; non-finite floats become null, which
    // only a missing keypoint could hold and those are written as zeros above.
    serde_json::to_string(&frame).unwrap_or_default()
}

/// Writes `people` as an OpenPose JSON frame to `path`.
pub fn write_frame(path: &Path, people: &[JsonPerson]) -> Result<(), PoseError> {
    std::fs::write(path, frame_to_json(people)).map_err(|source| PoseError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The name OpenPose gives the JSON of the frame named `stem` (`<stem>_keypoints.json`).
pub fn file_name(stem: &str) -> String {
    format!("{stem}{FILE_SUFFIX}")
}

/// Orders strings with digit runs compared as numbers (`f2` < `f10`).
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return Ordering::Equal,
            (None, _) => return Ordering::Less,
            (_, None) => return Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let na = a.iter().take_while(|c| c.is_ascii_digit()).count();
                let nb = b.iter().take_while(|c| c.is_ascii_digit()).count();
                let (da, db) = (&a[..na], &b[..nb]);
                let trim = |d: &[u8]| {
                    let z = d.iter().take_while(|&&c| c == b'0').count();
                    d[z..].to_vec()
                };
                let (ta, tb) = (trim(da), trim(db));
                let ord = ta.len().cmp(&tb.len()).then_with(|| ta.cmp(&tb));
                if ord != Ordering::Equal {
                    return ord;
                }
                a = &a[na..];
                b = &b[nb..];
            }
            (Some(x), Some(y)) => {
                if x != y {
                    return x.cmp(y);
                }
                a = &a[1..];
                b = &b[1..];
            }
        }
    }
}

/// Replays a folder of OpenPose JSON frames. See the module docs.
#[derive(Debug, Clone)]
pub struct OpenPoseJsonSource {
    files: Vec<PathBuf>,
    next: usize,
    /// 3D keypoints of the persons of the last estimated frame (metres, colour camera frame).
    last_3d: Vec<Option<[Keypoint3d; BODY25_LEN]>>,
    /// Whether the files' 3D keypoints are served (else only the 2D ones, to be lifted).
    use_3d: bool,
}

impl OpenPoseJsonSource {
    /// Lists the `*_keypoints.json` files of `dir`. An empty folder is an error.
    pub fn open(dir: &Path) -> Result<Self, PoseError> {
        let io = |source| PoseError::Io {
            path: dir.to_path_buf(),
            source,
        };
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(io)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.is_file()
                    && p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.ends_with(FILE_SUFFIX))
            })
            .collect();
        if files.is_empty() {
            return Err(json_error(
                dir,
                format!("no *{FILE_SUFFIX} files in this folder"),
            ));
        }
        files.sort_by(|a, b| natural_cmp(&a.to_string_lossy(), &b.to_string_lossy()));
        tracing::info!(dir = %dir.display(), frames = files.len(), "OpenPose JSON frames found");
        Ok(OpenPoseJsonSource {
            files,
            next: 0,
            last_3d: Vec::new(),
            use_3d: true,
        })
    }

    /// Serve the files' `pose_keypoints_3d` (the default) or only their 2D keypoints.
    pub fn with_3d(mut self, use_3d: bool) -> Self {
        self.use_3d = use_3d;
        self
    }

    /// The frame files, in replay order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether there are no frames (never true for an opened source).
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// Reads frame `index`.
    pub fn frame(&self, index: usize) -> Option<Result<JsonFrame, PoseError>> {
        self.files.get(index).map(|p| read_frame(p))
    }
}

impl Iterator for OpenPoseJsonSource {
    type Item = Result<JsonFrame, PoseError>;

    fn next(&mut self) -> Option<Self::Item> {
        let f = self.frame(self.next)?;
        self.next += 1;
        Some(f)
    }
}

impl PoseModel for OpenPoseJsonSource {
    fn name(&self) -> &str {
        "openpose-json"
    }

    /// The persons of the next file (the pixels are not looked at); an error once all files
    /// have been replayed.
    fn estimate(&mut self, _frame: RgbImage<'_>) -> Result<Vec<Person>, PoseError> {
        match self.next() {
            Some(frame) => {
                let frame = frame?;
                self.last_3d = frame.people.iter().map(|p| p.keypoints_3d).collect();
                Ok(frame
                    .people
                    .iter()
                    .enumerate()
                    .map(|(i, p)| p.to_person(i))
                    .collect())
            }
            None => Err(PoseError::SourceExhausted {
                frames: self.files.len(),
            }),
        }
    }

    fn reset(&mut self) {
        self.next = 0;
        self.last_3d.clear();
    }

    /// `pose_keypoints_3d` of the file, read as metres in the colour camera frame.
    fn keypoints_3d(&self, person: usize) -> Option<Vec<Option<[f64; 3]>>> {
        if !self.use_3d {
            return None;
        }
        let k = self.last_3d.get(person)?.as_ref()?;
        Some(
            k.iter()
                .map(|p| {
                    p.is_present()
                        .then_some([p.x as f64, p.y as f64, p.z as f64])
                })
                .collect(),
        )
    }
}
