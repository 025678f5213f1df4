//! Does the bundled pose model see the synthetic subject with left and right correct?
//!
//! Reads a `manipulens synth` capture through `manipulens::source` (so the bag reader is part of
//! the check), runs BlazePose on every `--step`-th colour frame, and compares the detected arm
//! and hip keypoints with the ground-truth 2-D projections: a frame counts as left/right
//! correct when the person is found and each of RShoulder, RElbow, RWrist, RHip is nearer its
//! own ground truth than the mirrored (left) one, and the same for the left side.
//!
//! `cargo run --release --example eval_synth_pose -- capture.bag [step]`

use std::path::PathBuf;

use manipulens::pose::{BlazePose, BlazePoseConfig, PoseModel, RgbImage};
use manipulens::source::{self, Source};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let bag = PathBuf::from(args.get(1).expect("usage: eval_synth_pose CAPTURE [STEP]"));
    let step: usize = args.get(2).map_or(1, |s| s.parse().expect("step"));
    let gt_path = manipulens::synth::GroundTruth::path_for(&bag);
    let gt: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&gt_path).expect("ground truth")).expect("json");
    let frames = gt["frames"].as_array().expect("frames");
    let mut src: Box<dyn Source> = source::open(&bag).expect("open capture");
    let mut pose = BlazePose::new(BlazePoseConfig::default()).expect("bundled model");
    // (right, left) pairs checked.
    let pairs = [(2usize, 5usize), (3, 6), (4, 7), (9, 12)];
    let (mut seen, mut found, mut correct) = (0usize, 0usize, 0usize);
    let mut per_config = std::collections::BTreeMap::<String, (usize, usize)>::new();
    let mut errs = Vec::new();
    let started = std::time::Instant::now();
    while let Some(f) = src.next_frame().expect("frame") {
        let i = f.index as usize;
        if !i.is_multiple_of(step) {
            continue;
        }
        let g = &frames[i]["keypoints_2d_color_px"];
        let at = |k: usize| {
            let p = g[manipulens::pose::BODY25_NAMES[k]].as_array().expect("kp");
            (p[0].as_f64().unwrap(), p[1].as_f64().unwrap())
        };
        let img = RgbImage::new(f.color.width, f.color.height, &f.color.data).expect("image");
        let persons = pose.estimate(img).expect("pose");
        seen += 1;
        let cfg = frames[i]["config"].to_string();
        let e = per_config.entry(cfg).or_default();
        e.0 += 1;
        let Some(p) = persons.first() else { continue };
        found += 1;
        let d = |k: usize, gk: usize| {
            let kp = p.body.keypoints[k];
            if kp.confidence <= 0.0 {
                return f64::INFINITY;
            }
            let (x, y) = at(gk);
            (f64::from(kp.x) - x).hypot(f64::from(kp.y) - y)
        };
        let ok = pairs
            .iter()
            .all(|&(r, l)| d(r, r) < d(r, l) && d(l, l) < d(l, r));
        for &(r, l) in &pairs {
            errs.push(d(r, r));
            errs.push(d(l, l));
        }
        if ok {
            correct += 1;
            e.1 += 1;
        }
    }
    errs.retain(|v| v.is_finite());
    errs.sort_by(f64::total_cmp);
    let med = errs.get(errs.len() / 2).copied().unwrap_or(f64::NAN);
    println!(
        "{}: {seen} frames, person found in {found}, left/right correct in {correct} ({:.1} %); \
         median arm/hip keypoint error {med:.1} px; {:.1} s",
        bag.display(),
        100.0 * correct as f64 / seen.max(1) as f64,
        started.elapsed().as_secs_f64()
    );
    for (cfg, (n, ok)) in per_config {
        println!(
            "  config {cfg}: {ok}/{n} correct ({:.1} %)",
            100.0 * ok as f64 / n.max(1) as f64
        );
    }
}
