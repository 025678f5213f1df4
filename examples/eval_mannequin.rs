//! Accuracy of `assess` on a mannequin recording with ground truth (issue "assess" acceptance):
//! joint-angle error of q1, q2, q4 (median, 95th percentile) and, per motion segment, δr and δl
//! at the segment's start against the true ‖Δq‖ — once with the bundled pose model and once
//! with the ground-truth 2-D keypoints (which isolates the lifting).
//!
//! `cargo run --release --example eval_mannequin [capture.bag] [capture.gt.json]`
//! (`EVAL_GT_ONLY=1`: only the ground-truth-2-D run, for quick iterations on the lifting;
//! `EVAL_POSE_MODEL=model.onnx`: another BlazePose landmark model instead of the bundled one;
//! `EVAL_ELBOW_SHIFT_PX=15`: the pose model's elbows moved 15 px towards their shoulders;
//! `EVAL_ARM_FIT=rays`: the first arm estimator; `EVAL_SUBJECT_HEIGHT=1.70`: the height prior;
//! `EVAL_UPPER_ARM=0.30`, `EVAL_FOREARM=0.26`: measured lengths). Each run's log stays at
//! `$TMPDIR/eval-<capture>-<pose model>.mcap` for review (e.g. its `/tf` torso frames).

use manipulens::record::field;
use manipulens::sink::topics;
use std::collections::BTreeMap;
use std::path::PathBuf;

use foxglove::messages::FrameTransforms;
use foxglove::Decode;
use manipulens::assess::{AssessOptions, Direction};
use manipulens::kinematics::{ArmAngles, Side};
use manipulens::pipeline::{self, AssessConfig, StopFlag};
use manipulens::pose::{
    BlazePose, BlazePoseConfig, Body25, Joint, Keypoint, Person, PoseError, PoseModel, RgbImage,
    BODY25_NAMES,
};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// Serves the ground truth's 2-D keypoints, frame by frame.
struct GroundTruthPose {
    frames: Vec<serde_json::Value>,
    next: usize,
}

impl PoseModel for GroundTruthPose {
    fn name(&self) -> &str {
        "ground-truth-2d"
    }
    fn estimate(&mut self, _frame: RgbImage<'_>) -> Result<Vec<Person>, PoseError> {
        let f = &self.frames[self.next.min(self.frames.len() - 1)];
        self.next += 1;
        let mut body = Body25::default();
        for (i, name) in BODY25_NAMES.iter().enumerate() {
            if let Some(p) = f["keypoints_2d_color_px"][*name].as_array() {
                body.keypoints[i] = Keypoint::new(
                    p[0].as_f64().unwrap() as f32,
                    p[1].as_f64().unwrap() as f32,
                    1.0,
                );
            }
        }
        Ok(vec![Person {
            track_id: 1,
            score: 1.0,
            body,
            hands: Default::default(),
        }])
    }
}

/// Records the first person's 2-D keypoints of every frame a pose model sees.
struct Recorder<'a> {
    inner: &'a mut dyn PoseModel,
    frames: Vec<Option<Body25>>,
    /// Moves each elbow this many pixels towards its shoulder (`EVAL_ELBOW_SHIFT_PX`): the
    /// issue's test that the depth, not the 2-D guess, decides the elbow.
    elbow_shift_px: f32,
}

impl PoseModel for Recorder<'_> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn estimate(&mut self, frame: RgbImage<'_>) -> Result<Vec<Person>, PoseError> {
        let mut persons = self.inner.estimate(frame)?;
        if self.elbow_shift_px != 0.0 {
            for p in &mut persons {
                for (s, e) in [
                    (Joint::RShoulder, Joint::RElbow),
                    (Joint::LShoulder, Joint::LElbow),
                ] {
                    let (ks, ke) = (p.body[s], p.body[e]);
                    if ks.is_present() && ke.is_present() {
                        let (dx, dy) = (ks.x - ke.x, ks.y - ke.y);
                        let n = dx.hypot(dy).max(1e-6);
                        let k = &mut p.body.keypoints[e.index()];
                        k.x += self.elbow_shift_px * dx / n;
                        k.y += self.elbow_shift_px * dy / n;
                    }
                }
            }
        }
        self.frames.push(persons.first().map(|p| p.body.clone()));
        Ok(persons)
    }
}

/// 2-D keypoint error of the pose model against the ground-truth projections, in pixels and
/// in per cent of the image height, over all frames and split by the ground truth's occlusion
/// flag.
fn pixel_errors(recorded: &[Option<Body25>], gt: &serde_json::Value) {
    let image_h = gt["camera"]["color_intrinsics"]["height"].as_f64().unwrap();
    println!("2-D keypoint error        median px  p95 px  median %H  p95 %H  detected   median du, dv %H");
    // Neck, both arms and the mid-hip: BODY-25 keypoints 1 to 8.
    for (i, occluded) in (1..=8).flat_map(|i| [(i, None), (i, Some(false)), (i, Some(true))]) {
        let name = BODY25_NAMES[i];
        let (mut px, mut pct, mut seen) = (Vec::new(), Vec::new(), 0);
        // Signed offsets (right, down), to tell a model's convention from its noise.
        let (mut du, mut dv) = (Vec::new(), Vec::new());
        for (f, body) in gt["frames"].as_array().unwrap().iter().zip(recorded) {
            let Some(t) = f["keypoints_2d_color_px"][name].as_array() else {
                continue;
            };
            if occluded.is_some_and(|o| f["occluded_color"][name].as_bool() != Some(o)) {
                continue;
            }
            let Some(k) = body
                .as_ref()
                .map(|b| b.keypoints[i])
                .filter(|k| k.is_present())
            else {
                continue;
            };
            seen += 1;
            let e =
                (k.x as f64 - t[0].as_f64().unwrap()).hypot(k.y as f64 - t[1].as_f64().unwrap());
            px.push(e);
            pct.push(100.0 * e / image_h);
            du.push(100.0 * (k.x as f64 - t[0].as_f64().unwrap()) / image_h);
            dv.push(100.0 * (k.y as f64 - t[1].as_f64().unwrap()) / image_h);
        }
        // The split rows only where the joint is occluded in some frames but not all.
        if px.is_empty() || (occluded.is_some() && seen == recorded.len()) {
            continue;
        }
        let label = match occluded {
            None => name.to_string(),
            Some(true) => format!("{name} (occluded)"),
            Some(false) => format!("{name} (visible)"),
        };
        println!(
            "  {label:<22} {:>9.2} {:>7.2} {:>9.2} {:>7.2} {seen:>6}/{}   {:+.2}, {:+.2}",
            percentile(&mut px, 0.5),
            percentile(&mut px, 0.95),
            percentile(&mut pct, 0.5),
            percentile(&mut pct, 0.95),
            recorded.len(),
            percentile(&mut du, 0.5),
            percentile(&mut dv, 0.5),
        );
    }
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// The true torso frame B in the colour camera (columns: B's axes). The mannequin captures give
/// it; a synth capture's upright subject has B equal to its world axes, so B's axes in colour
/// are the rows of its camera-to-world `r_wc`.
fn true_torso_rotation(gt: &serde_json::Value) -> Option<Matrix3<f64>> {
    if let Some(r) = gt["torso"]["R_color_B"].as_array() {
        Some(Matrix3::from_fn(|i, j| {
            r[i][j].as_f64().unwrap_or(f64::NAN)
        }))
    } else {
        let r = gt["camera"]["r_wc"].as_array()?;
        Some(Matrix3::from_fn(|i, j| {
            r[j][i].as_f64().unwrap_or(f64::NAN)
        }))
    }
}

/// How far the logged torso frames B (`/tf`, `torso_right`) are turned from the true one, median
/// over the frames: the tilt of B's z axis (the mid-hip → neck line) forwards (+, towards the
/// chest's front) and to the subject's left (+), and the turn of its y axis (the shoulder line)
/// about z (+ = the left shoulder forwards). q2 (flexion) moves with the forward tilt one for
/// one and q1 (abduction) with the sideways one: a torso line tilted back by 2° reads an arm
/// hanging straight down as extended by 2°. The torso's line is placed from the depth of the
/// front of the torso, so a body whose front is not parallel to its joint line (a belly, a
/// flat chest) tilts it.
fn torso_frame_error(torso: &[Matrix3<f64>], gt: &serde_json::Value) {
    let Some(r_cb) = true_torso_rotation(gt) else {
        return;
    };
    if torso.is_empty() {
        println!("torso frame: none logged");
        return;
    }
    let mut tilt: [Vec<f64>; 3] = Default::default();
    for r in torso {
        // Our B's axes expressed in the true B.
        let m = r_cb.transpose() * r;
        let (z, y) = (m.column(2), m.column(1));
        tilt[0].push(z.x.atan2(z.z).to_degrees());
        tilt[1].push(z.y.atan2(z.z).to_degrees());
        tilt[2].push((-y.x).atan2(y.y).to_degrees());
    }
    let [f, l, t] = tilt.each_mut().map(|v| percentile(v, 0.5));
    println!(
        "torso frame B against the truth [deg, median of {} frames]: z tilted {f:+.2} forwards, \
         {l:+.2} to the left; y turned {t:+.2} about z",
        torso.len()
    );
}

/// Where the joint-angle error comes from: the angles recomputed with the ground truth's torso
/// frame, then with one lifted arm keypoint at a time (and last the shoulder and elbow together)
/// replaced by its true position. The drop from the first row to a later one is that keypoint's
/// share of the error. Also the signed
/// median error of each keypoint along its viewing ray (+ = placed too far from the camera) and
/// along the true torso frame's axes (where a systematic shape mismatch pushes a joint: the
/// skinned body D4's open hand pulls the fitted wrist about 3 cm medially).
fn error_budget(per_frame: &BTreeMap<u64, serde_json::Value>, gt: &serde_json::Value) {
    let Some(r_cb) = true_torso_rotation(gt) else {
        println!("error budget: the ground truth has no torso frame (R_color_B or r_wc)");
        return;
    };
    let vec3 = |v: &serde_json::Value| -> Option<Vector3<f64>> {
        let a = v.as_array()?;
        Some(Vector3::new(a[0].as_f64()?, a[1].as_f64()?, a[2].as_f64()?))
    };
    let rows = [
        "lifted, true torso frame",
        "+ true shoulder",
        "+ true elbow",
        "+ true wrist",
        "+ true shoulder and elbow",
    ];
    let mut err: Vec<[Vec<f64>; 3]> = vec![Default::default(); rows.len()];
    let mut along: [Vec<f64>; 3] = Default::default();
    // Each joint's error in the true torso frame B (x forward, y left, z up), per axis.
    let mut in_b: [[Vec<f64>; 3]; 3] = Default::default();
    for (i, f) in gt["frames"].as_array().unwrap().iter().enumerate() {
        let Some(v) = per_frame.get(&(i as u64)) else {
            continue;
        };
        let k = &f["keypoints_3d_color_m"];
        let names = [
            ("shoulder", "RShoulder"),
            ("elbow", "RElbow"),
            ("wrist", "RWrist"),
        ];
        let (Some(lifted), Some(truth)) = (
            names
                .iter()
                .map(|(n, _)| vec3(&v[format!("{n}_camera_m")]))
                .collect::<Option<Vec<_>>>(),
            names
                .iter()
                .map(|(_, g)| vec3(&k[*g]))
                .collect::<Option<Vec<_>>>(),
        ) else {
            continue;
        };
        for j in 0..3 {
            let ray = lifted[j].normalize();
            along[j].push((lifted[j] - truth[j]).dot(&ray) * 100.0);
            let d = r_cb.transpose() * (lifted[j] - truth[j]) * 100.0;
            for (axis, slot) in in_b[j].iter_mut().enumerate() {
                slot.push(d[axis]);
            }
        }
        let q_true = &f["q_right_rad"];
        for (row, slot) in err.iter_mut().enumerate() {
            let mut p = lifted.clone();
            match row {
                1..=3 => p[row - 1] = truth[row - 1],
                4 => p[..2].copy_from_slice(&truth[..2]),
                _ => {}
            }
            let b: Vec<Vector3<f64>> = p.iter().map(|x| r_cb.transpose() * x).collect();
            let Ok(a) = ArmAngles::from_keypoints(&b[0], &b[1], &b[2], Side::Right, None) else {
                continue;
            };
            for (s, q) in [0usize, 1, 3].iter().enumerate() {
                let t = q_true[*q].as_f64().unwrap();
                slot[s].push((a.q[*q] - t).abs().to_degrees());
            }
        }
    }
    println!("error budget [deg, median]   q1      q2      q4");
    for (label, e) in rows.iter().zip(err.iter_mut()) {
        if e[0].is_empty() {
            continue;
        }
        println!(
            "  {label:<26} {:>6.2}  {:>6.2}  {:>6.2}",
            percentile(&mut e[0], 0.5),
            percentile(&mut e[1], 0.5),
            percentile(&mut e[2], 0.5)
        );
    }
    let [s, e, w] = &mut along;
    if !s.is_empty() {
        println!(
            "  along-ray error [cm, median]: shoulder {:+.2}, elbow {:+.2}, wrist {:+.2}",
            percentile(s, 0.5),
            percentile(e, 0.5),
            percentile(w, 0.5)
        );
        let mut axes = |j: usize| -> String {
            let [x, y, z] = &mut in_b[j];
            format!(
                "({:+.2}, {:+.2}, {:+.2})",
                percentile(x, 0.5),
                percentile(y, 0.5),
                percentile(z, 0.5)
            )
        };
        println!(
            "  error in the true B [cm, median x fwd, y left, z up]: shoulder {}, elbow {}, wrist {}",
            axes(0),
            axes(1),
            axes(2)
        );
    }
}

fn run(label: &str, pose: &mut dyn PoseModel, bag: &std::path::Path, gt: &serde_json::Value) {
    // One log per capture and pose model (kept for review): several evaluations may run side
    // by side.
    let stem = bag
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("capture");
    let out = std::env::temp_dir().join(format!("eval-{stem}-{label}.mcap"));
    let config = AssessConfig {
        // The paper's hours plus every stroke's own direction (12 for the return from hour 6,
        // 10 and 2 for the returns from 4 and 8).
        assess: AssessOptions {
            directions: {
                let mut hours = vec![3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 12.0];
                for s in gt["segments"].as_array().into_iter().flatten() {
                    if let Some(h) = s["direction_hour"].as_f64() {
                        if !hours.contains(&h) {
                            hours.push(h);
                        }
                    }
                }
                hours.iter().map(|&h| Direction::hour(h)).collect()
            },
            ..Default::default()
        },
        // EVAL_SUBJECT_HEIGHT=1.70: the subject's height as the lengths' prior.
        subject: manipulens::arm::SubjectPriors {
            height_m: std::env::var("EVAL_SUBJECT_HEIGHT")
                .ok()
                .and_then(|v| v.parse().ok()),
            // EVAL_UPPER_ARM=0.30, EVAL_FOREARM=0.26: measured lengths (m).
            upper_arm_m: std::env::var("EVAL_UPPER_ARM")
                .ok()
                .and_then(|v| v.parse().ok()),
            forearm_m: std::env::var("EVAL_FOREARM")
                .ok()
                .and_then(|v| v.parse().ok()),
        },
        // EVAL_ARM_FIT=rays: the first method, for comparison.
        arm_fit: match std::env::var("EVAL_ARM_FIT").as_deref() {
            Ok("rays") => manipulens::arm::ArmFit::Rays,
            _ => manipulens::arm::ArmFit::Dense,
        },
        // EVAL_CAUSAL=1: frame-by-frame results, no smoothing over the recording.
        causal: std::env::var_os("EVAL_CAUSAL").is_some(),
        ..AssessConfig::new(bag.to_path_buf(), out.clone(), label)
    };
    let summary =
        pipeline::run_assess(&config, pose, &StopFlag::default(), &mut |_| {}).expect("assess");
    let bytes = std::fs::read(&out).unwrap();
    let mut per_frame: BTreeMap<u64, serde_json::Value> = BTreeMap::new();
    // The right arm's torso frame B of every frame, as logged (colour ← B).
    let mut torso: Vec<Matrix3<f64>> = Vec::new();
    let torso_right = topics::torso_frame(Side::Right.as_str());
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == topics::TRANSFORMS {
            let tf = FrameTransforms::decode(&m.data[..]).expect("/tf decodes");
            for t in tf
                .transforms
                .iter()
                .filter(|t| t.child_frame_id == torso_right)
            {
                if let Some(q) = &t.rotation {
                    let q = UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.x, q.y, q.z));
                    torso.push(q.to_rotation_matrix().into_inner());
                }
            }
        }
        if m.channel.topic == "/arm/right/assessment" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            if v["status"] == "assessed" {
                per_frame.insert(v["frame"].as_u64().unwrap(), v);
            }
        }
    }
    let frames = gt["frames"].as_array().unwrap();
    let (true_lengths, true_breadth) = {
        let k = &frames[0]["keypoints_3d_color_m"];
        let p = |n: &str| -> Vec<f64> {
            k[n].as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        let d = |a: &[f64], b: &[f64]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
        let (s, e, w) = (p("RShoulder"), p("RElbow"), p("RWrist"));
        ((d(&s, &e), d(&e, &w)), d(&s, &p("LShoulder")))
    };
    let mut err: [Vec<f64>; 3] = Default::default();
    // 3-D position error of the lifted arm keypoints, split by how their depth was obtained.
    let mut pos_err: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    // The placed joints projected into the colour image against the true joints' projections,
    // in per cent of the image height.
    let intr = &gt["camera"]["color_intrinsics"];
    let c = |k: &str| intr[k].as_f64().unwrap();
    let (fx, fy, ppx, ppy, height) = (c("fx"), c("fy"), c("ppx"), c("ppy"), c("height"));
    let mut px_err: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    // EVAL_DUMP=file.jsonl: per frame, the placed and the true joints and angles, for analysis.
    let mut dump = std::env::var_os("EVAL_DUMP")
        .map(|p| std::io::BufWriter::new(std::fs::File::create(p).expect("EVAL_DUMP file")));
    for (i, f) in frames.iter().enumerate() {
        let Some(v) = per_frame.get(&(i as u64)) else {
            continue;
        };
        if let Some(out) = dump.as_mut() {
            use std::io::Write;
            let k = &f["keypoints_3d_color_m"];
            let row = serde_json::json!({
                "frame": i,
                "got": [&v["shoulder_camera_m"], &v["elbow_camera_m"], &v["wrist_camera_m"]],
                "truth": [&k["RShoulder"], &k["RElbow"], &k["RWrist"]],
                "truth_2d": [&f["keypoints_2d_color_px"]["RShoulder"], &f["keypoints_2d_color_px"]["RElbow"], &f["keypoints_2d_color_px"]["RWrist"]],
                "q_got": (1..=4).map(|k| v[field::q_deg(k)].clone()).collect::<Vec<_>>(),
                "q_true": (0..4).map(|k| f["q_right_rad"][k].as_f64().map(f64::to_degrees)).collect::<Vec<_>>(),
            });
            writeln!(out, "{row}").unwrap();
        }
        for (name, gt_name) in [
            ("shoulder", "RShoulder"),
            ("elbow", "RElbow"),
            ("wrist", "RWrist"),
        ] {
            let (Some(got), Some(truth)) = (
                v[format!("{name}_camera_m")].as_array(),
                f["keypoints_3d_color_m"][gt_name].as_array(),
            ) else {
                continue;
            };
            let d: f64 = (0..3)
                .map(|k| (got[k].as_f64().unwrap() - truth[k].as_f64().unwrap()).powi(2))
                .sum::<f64>()
                .sqrt();
            if let Some(t2) = f["keypoints_2d_color_px"][gt_name].as_array() {
                let g: Vec<f64> = got.iter().map(|x| x.as_f64().unwrap()).collect();
                let (u, v2) = (fx * g[0] / g[2] + ppx, fy * g[1] / g[2] + ppy);
                let e = (u - t2[0].as_f64().unwrap()).hypot(v2 - t2[1].as_f64().unwrap());
                px_err.entry(name).or_default().push(100.0 * e / height);
            }
            let how = v[field::joint_depth(name)].as_str().unwrap_or("?");
            pos_err
                .entry(format!("{name} ({how})"))
                .or_default()
                .push(d * 100.0);
        }
        for (slot, k) in [0usize, 1, 3].iter().enumerate() {
            let truth = f["q_right_rad"][*k].as_f64().unwrap().to_degrees();
            let got = v[field::q_deg(k + 1)].as_f64().unwrap();
            err[slot].push((got - truth).abs());
        }
    }
    println!(
        "\n== {label}: {} of {} frames assessed, {:.1} frames/s; status {:?}",
        per_frame.len(),
        frames.len(),
        summary.fps,
        summary.status_counts
    );
    if let Some(a) = summary.arms.first() {
        println!(
            "session lengths: upper arm {:?} m, forearm {:?} m (truth {:.3}, {:.3}), shoulder breadth {:?} m (truth {:.3})",
            a.upper_arm_m, a.forearm_m, true_lengths.0, true_lengths.1, a.shoulder_breadth_m, true_breadth
        );
    }
    println!("joint-angle error [deg]   median    p95");
    for (slot, name) in ["q1", "q2", "q4"].iter().enumerate() {
        let mut e = err[slot].clone();
        if e.is_empty() {
            continue;
        }
        println!(
            "  {name:<22} {:>7.2} {:>7.2}",
            percentile(&mut e, 0.5),
            percentile(&mut e, 0.95)
        );
    }
    println!("3-D keypoint error [cm]   median    p95   frames");
    for (k, e) in pos_err.iter_mut() {
        let n = e.len();
        println!(
            "  {k:<22} {:>7.2} {:>7.2} {n:>6}",
            percentile(e, 0.5),
            percentile(e, 0.95)
        );
    }
    println!("projected joint error [% of image height]   median    p95");
    for (k, e) in px_err.iter_mut() {
        println!(
            "  {k:<22} {:>7.2} {:>7.2}",
            percentile(e, 0.5),
            percentile(e, 0.95)
        );
    }
    error_budget(&per_frame, gt);
    torso_frame_error(&torso, gt);
    println!("segment (hour, phase)   true‖Δq‖   δr      δl    [deg]");
    let (mut er, mut el, mut n) = (0.0, 0.0, 0);
    for s in gt["segments"].as_array().unwrap() {
        let start = s["start_frame"].as_u64().unwrap();
        let label = format!("h{}", s["direction_hour"]);
        let truth = s["dq_norm_reduced_deg"].as_f64().unwrap();
        let Some(v) = per_frame.get(&start) else {
            println!(
                "  {:<22} {truth:>7.1}  (not assessed)",
                format!("{} {}", s["hour"], s["phase"])
            );
            continue;
        };
        let dr = v[field::delta_r_deg(&label)]
            .as_f64()
            .unwrap_or(f64::INFINITY);
        let dl = v[field::delta_l_deg(&label)]
            .as_f64()
            .unwrap_or(f64::INFINITY);
        println!(
            "  {:<22} {truth:>7.1} {dr:>7.1} {dl:>7.1}",
            format!("{} {}", s["hour"], s["phase"])
        );
        er += (dr - truth).abs();
        el += (dl - truth).abs();
        n += 1;
    }
    if n > 0 {
        println!(
            "  mean |δr − ‖Δq‖| = {:.2}°, mean |δl − ‖Δq‖| = {:.2}° over {n} segments",
            er / n as f64,
            el / n as f64
        );
    }
    onset_delays(&per_frame, gt);
}

/// When each outgoing stroke starts, in the estimate against the truth: the first frame whose
/// joint angles (q1, q2, q4) have moved more than 3° from the stroke's start (the estimate's
/// start: its median over the 10 frames before). Positive = the estimate starts later.
fn onset_delays(per_frame: &BTreeMap<u64, serde_json::Value>, gt: &serde_json::Value) {
    const MOVED_DEG: f64 = 3.0;
    let frames = gt["frames"].as_array().unwrap();
    let truth_q = |i: usize| -> [f64; 3] {
        let q = &frames[i]["q_right_rad"];
        [0, 1, 3].map(|k| q[k].as_f64().unwrap().to_degrees())
    };
    let est_q = |i: usize| -> Option<[f64; 3]> {
        let v = per_frame.get(&(i as u64))?;
        Some([1, 2, 4].map(|k| v[field::q_deg(k)].as_f64().unwrap_or(f64::NAN)))
    };
    let dist =
        |a: &[f64; 3], b: &[f64; 3]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
    let mut delays = Vec::new();
    for s in gt["segments"].as_array().unwrap() {
        if s["phase"] != "out" {
            continue;
        }
        let (start, end) = (
            s["start_frame"].as_u64().unwrap() as usize,
            s["end_frame"].as_u64().unwrap() as usize,
        );
        let t0 = truth_q(start);
        let Some(true_onset) = (start..end).find(|&i| dist(&truth_q(i), &t0) > MOVED_DEG) else {
            continue;
        };
        let before: Vec<[f64; 3]> = (start.saturating_sub(10)..=start)
            .filter_map(est_q)
            .collect();
        if before.is_empty() {
            continue;
        }
        let mut base = [0.0; 3];
        for (k, b) in base.iter_mut().enumerate() {
            let mut v: Vec<f64> = before.iter().map(|q| q[k]).collect();
            *b = percentile(&mut v, 0.5);
        }
        if let Some(est_onset) =
            (start..end).find(|&i| est_q(i).is_some_and(|q| dist(&q, &base) > MOVED_DEG))
        {
            delays.push(est_onset as f64 - true_onset as f64);
        }
    }
    if !delays.is_empty() {
        let text: Vec<String> = delays.iter().map(|d| format!("{d:+}")).collect();
        println!(
            "stroke onset delay [frames] (moved > {MOVED_DEG}°): median {:+}, per stroke {}",
            percentile(&mut delays.clone(), 0.5),
            text.join(" ")
        );
    }
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let args: Vec<String> = std::env::args().collect();
    let bag = args
        .get(1)
        .map(PathBuf::from)
        .unwrap_or(root.join("fixtures/sample/dev_D1_c2_h369.bag"));
    let gt_path = args
        .get(2)
        .map(PathBuf::from)
        .unwrap_or(root.join("fixtures/sample/dev_D1_c2_h369.gt.json"));
    let gt: serde_json::Value = serde_json::from_slice(&std::fs::read(gt_path).unwrap()).unwrap();
    let mut gt_pose = GroundTruthPose {
        frames: gt["frames"].as_array().unwrap().clone(),
        next: 0,
    };
    run("ground-truth-2d", &mut gt_pose, &bag, &gt);
    if std::env::var_os("EVAL_GT_ONLY").is_some() {
        return;
    }
    // `EVAL_POSE_MODEL`: another BlazePose landmark model (e.g. a lite or heavy conversion).
    let model_path = std::env::var_os("EVAL_POSE_MODEL").map(PathBuf::from);
    let mut blaze = BlazePose::new(BlazePoseConfig {
        model_path,
        ..Default::default()
    })
    .expect("pose model");
    let mut recorder = Recorder {
        inner: &mut blaze,
        frames: Vec::new(),
        elbow_shift_px: std::env::var("EVAL_ELBOW_SHIFT_PX")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.0),
    };
    run("blazepose", &mut recorder, &bag, &gt);
    pixel_errors(&recorder.frames, &gt);
}
