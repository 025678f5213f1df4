//! Ground truth of a capture as the experiment needs it, read from the JSON written next to a
//! capture — by `manipulens synth` (keypoints as arrays in `keypoint_names` order) or by the
//! mannequin generator of the shared fixtures (keypoints as objects keyed by name).

use std::path::Path;

use serde_json::Value;

use crate::camera::Intrinsics;
use crate::pose::{BODY25_LEN, BODY25_NAMES};

use super::ExperimentError;

/// One motion stroke of the protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct TrueSegment {
    /// Start configuration (1 or 2), when the protocol has one.
    pub config: Option<u8>,
    /// Clock hour of the hand's direction (a return stroke points the opposite way).
    pub hour: f64,
    /// Clock hour of the stroke pair this belongs to (the outgoing direction).
    pub stroke_hour: f64,
    /// `out` or `back`.
    pub phase: String,
    /// Last frame before the motion: where δr and δl are read.
    pub start_frame: u64,
    /// True ‖Δq‖ over q1, q2, q4 (rad).
    pub dq_reduced_rad: f64,
    /// True ‖Δq‖ over q1…q4 (rad).
    pub dq_all_rad: f64,
    /// True δr (rad) of the reduced model at the start, when the ground truth gives it.
    pub delta_r_reduced_rad: Option<f64>,
    /// True δl (rad) of the reduced model at the start.
    pub delta_l_reduced_rad: Option<f64>,
    /// True δr (rad) of the full model at the start.
    pub delta_r_full_rad: Option<f64>,
    /// True δl (rad) of the full model at the start.
    pub delta_l_full_rad: Option<f64>,
    /// True q1…q4 (rad) at the start and at the end of the stroke, when given.
    pub q_start_end_rad: Option<([f64; 4], [f64; 4])>,
}

/// What is true about a capture.
#[derive(Debug, Clone)]
pub struct Truth {
    /// Colour intrinsics.
    pub color: Intrinsics,
    /// World up in the colour camera frame (unit).
    pub up_color: [f64; 3],
    /// Per frame, BODY-25 joint centres in the colour camera frame (m); `None` = not given.
    pub keypoints: Vec<Vec<Option<[f64; 3]>>>,
    /// Per frame, the right arm's true q1…q4 (rad), when given.
    pub q_right: Vec<Option<[f64; 4]>>,
    /// Strokes.
    pub segments: Vec<TrueSegment>,
}

fn num(v: &Value) -> Option<f64> {
    v.as_f64().filter(|x| x.is_finite())
}

fn quad(v: &Value) -> Option<[f64; 4]> {
    match v.as_array()?.as_slice() {
        [a, b, c, d] => Some([num(a)?, num(b)?, num(c)?, num(d)?]),
        _ => None,
    }
}

fn triple(v: &Value) -> Option<[f64; 3]> {
    let a = v.as_array()?;
    match a.as_slice() {
        [x, y, z] => Some([num(x)?, num(y)?, num(z)?]),
        _ => None,
    }
}

impl Truth {
    /// Reads a ground-truth JSON file.
    pub fn read(path: &Path) -> Result<Self, ExperimentError> {
        let bad = |what: String| ExperimentError::Truth {
            path: path.to_path_buf(),
            what,
        };
        let text = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
        let v: Value = serde_json::from_slice(&text).map_err(|e| bad(e.to_string()))?;
        Self::from_json(&v).map_err(bad)
    }

    /// Interprets a parsed ground-truth document.
    pub fn from_json(v: &Value) -> Result<Self, String> {
        let color: Intrinsics = serde_json::from_value(v["camera"]["color_intrinsics"].clone())
            .map_err(|e| format!("camera.color_intrinsics: {e}"))?;
        let up = triple(&v["gravity"]["up_color"]).ok_or("gravity.up_color missing")?;
        let n = (up[0] * up[0] + up[1] * up[1] + up[2] * up[2]).sqrt();
        if n.is_nan() || n <= 0.5 {
            return Err("gravity.up_color is not a direction".into());
        }
        let up_color = [up[0] / n, up[1] / n, up[2] / n];
        let names: Vec<String> = match v["keypoint_names"].as_array() {
            Some(a) => a
                .iter()
                .map(|s| s.as_str().map(str::to_string).ok_or("keypoint_names"))
                .collect::<Result<_, _>>()?,
            None => BODY25_NAMES.iter().map(|s| s.to_string()).collect(),
        };
        let frames = v["frames"].as_array().ok_or("no frames")?;
        let mut keypoints = Vec::with_capacity(frames.len());
        let mut q_right = Vec::with_capacity(frames.len());
        for (i, f) in frames.iter().enumerate() {
            q_right.push(
                f["q_right_rad"]
                    .as_array()
                    .and_then(|a| match a.as_slice() {
                        [a, b, c, d] => Some([num(a)?, num(b)?, num(c)?, num(d)?]),
                        _ => None,
                    }),
            );
            let mut k = vec![None; BODY25_LEN];
            let kp = &f["keypoints_3d_color_m"];
            for (slot, name) in BODY25_NAMES.iter().enumerate() {
                k[slot] = match kp {
                    Value::Object(m) => m.get(*name).and_then(triple),
                    Value::Array(a) => names
                        .iter()
                        .position(|n| n == name)
                        .and_then(|j| a.get(j))
                        .and_then(triple),
                    _ => return Err(format!("frame {i}: keypoints_3d_color_m missing")),
                };
            }
            keypoints.push(k);
        }
        let mut segments = Vec::new();
        for (i, s) in v["segments"].as_array().into_iter().flatten().enumerate() {
            let field = |k: &str| num(&s[k]).ok_or(format!("segment {i}: {k} missing"));
            let reference = |model: &str, key: &str| num(&s[format!("reference_{model}")][key]);
            segments.push(TrueSegment {
                config: s["config"].as_u64().map(|c| c as u8),
                hour: num(&s["direction_hour"])
                    .or(num(&s["hour"]))
                    .ok_or(format!("segment {i}: hour missing"))?,
                stroke_hour: num(&s["hour"])
                    .or(num(&s["direction_hour"]))
                    .ok_or(format!("segment {i}: hour missing"))?,
                phase: s["phase"].as_str().unwrap_or("").to_string(),
                start_frame: field("start_frame")? as u64,
                dq_reduced_rad: field("dq_norm_reduced_rad")?,
                dq_all_rad: field("dq_norm_all_rad")?,
                delta_r_reduced_rad: reference("reduced", "delta_r_rad"),
                delta_l_reduced_rad: reference("reduced", "delta_l_rad"),
                delta_r_full_rad: reference("full", "delta_r_rad"),
                delta_l_full_rad: reference("full", "delta_l_rad"),
                q_start_end_rad: match (quad(&s["q_start_rad"]), quad(&s["q_end_rad"])) {
                    (Some(a), Some(b)) => Some((a, b)),
                    _ => None,
                },
            });
        }
        Ok(Truth {
            color,
            up_color,
            keypoints,
            q_right,
            segments,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_mannequin_ground_truth() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sample/dev_D1_c2_h369.gt.json");
        let t = Truth::read(&path).unwrap();
        assert_eq!(t.keypoints.len(), 270);
        assert_eq!(t.segments.len(), 6);
        // Frame 0's right elbow, as in the file.
        assert_eq!(t.keypoints[0][3], Some([-0.2480256, 0.1200606, 2.0636647]));
        assert_eq!(t.keypoints[0][15], None, "the mannequin has no eyes");
        assert_eq!(t.q_right[0].unwrap()[3], 1.4835298641951802);
        let s = &t.segments[0];
        assert_eq!((s.hour, s.start_frame, s.config), (3.0, 14, Some(2)));
        assert_eq!((t.segments[1].stroke_hour, t.segments[1].hour), (3.0, 9.0));
        assert!((s.dq_reduced_rad - 0.3204426755522609).abs() < 1e-15);
        assert_eq!(s.delta_r_reduced_rad, Some(0.32162647556067925));
        assert!((t.up_color[1] + 0.997412116423).abs() < 1e-9);
    }
}
