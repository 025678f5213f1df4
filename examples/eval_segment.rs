//! How well `arm::segment` finds the arm's depth pixels on a capture with ground truth: per
//! frame and arm, the share of found points within 7 cm of the true arm's axis (upper arm,
//! forearm, and the hand continuing it), and how many points there are — with the bundled
//! pose model's 2-D keypoints, as `assess` would use them.
//!
//! `cargo run --release --example eval_segment capture.bag capture.gt.json [frames]`

use std::path::PathBuf;

use manipulens::arm::segment::{arm_points, SegmentOptions};
use manipulens::arm::{AlignedDepth, ArmJoints, DepthView, DepthWindow};
use manipulens::camera::{AlignContext, AlignMethod, PixelRect};
use manipulens::experiment::truth::Truth;
use manipulens::kinematics::Side;
use manipulens::pose::{BlazePose, BlazePoseConfig, Detection, PoseStage};
use nalgebra::Vector3;

fn to_segment(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared().max(1e-12)).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let capture = PathBuf::from(&args[0]);
    let truth = Truth::read(&PathBuf::from(&args[1])).expect("ground truth");
    let max_frames: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(u64::MAX);
    let mut src = manipulens::source::open(&capture).expect("capture");
    let calib = src.calibration().clone();
    let mut model = BlazePose::new(BlazePoseConfig::default()).expect("model");
    let mut pose = PoseStage::new(&mut model, None, None);
    let mut align: Option<AlignContext> = None;
    // SEG_BAND_M, SEG_GROW, SEG_TORSO_MARGIN_M override the defaults, for tuning.
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let d = SegmentOptions::default();
    let opts = SegmentOptions {
        band_m: env("SEG_BAND_M").unwrap_or(d.band_m),
        grow: env("SEG_GROW").unwrap_or(d.grow),
        torso_margin_m: env("SEG_TORSO_MARGIN_M").unwrap_or(d.torso_margin_m),
        ..d
    };
    let (mut shares, mut counts) = (Vec::new(), Vec::new());
    while let Some(frame) = src.next_frame().expect("frame") {
        if frame.index >= max_frames {
            break;
        }
        let Ok(Detection::Subject { body, .. }) = pose.detect(&frame) else {
            continue;
        };
        if align.is_none() && !calib.depth_aligned_to_color {
            align = Some(AlignContext::new(
                calib.depth,
                calib.color,
                calib.depth_to_color,
                frame.depth.scale,
                AlignMethod::default(),
            ));
        }
        let data = match &align {
            Some(a) => a.align(&frame.depth.data).expect("align"),
            None => frame.depth.data.clone(),
        };
        let view = DepthView {
            aligned: AlignedDepth {
                width: frame.color.width,
                height: frame.color.height,
                data: (&data).into(),
                scale: frame.depth.scale,
                valid: PixelRect::whole(frame.color.width, frame.color.height),
            },
            intrinsics: frame.calibration.color,
            window: DepthWindow::default(),
        };
        let Some(k) = truth.keypoints.get(frame.index as usize) else {
            continue;
        };
        let j = ArmJoints::of(Side::Right);
        let get = |i: usize| k.get(i).copied().flatten().map(Vector3::from);
        let (Some(s), Some(e), Some(w)) = (
            get(j.shoulder.index()),
            get(j.elbow.index()),
            get(j.wrist.index()),
        ) else {
            continue;
        };
        let hand = w + (w - e).normalize() * 0.15;
        let Ok(pts) = arm_points(&view, &body, Side::Right, &opts) else {
            continue;
        };
        if pts.points.is_empty() {
            counts.push(0.0);
            continue;
        }
        let near = pts
            .points
            .iter()
            .filter(|p| {
                let p = Vector3::from(**p);
                [
                    to_segment(&p, &s, &e),
                    to_segment(&p, &e, &w),
                    to_segment(&p, &w, &hand),
                ]
                .into_iter()
                .fold(f64::MAX, f64::min)
                    <= 0.07
            })
            .count();
        shares.push(near as f64 / pts.points.len() as f64);
        counts.push(pts.points.len() as f64);
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let p10 = |v: &Vec<f64>| v.get(v.len() / 10).copied().unwrap_or(f64::NAN);
    let n = shares.len();
    let (ms, mc) = (median(&mut shares), median(&mut counts));
    println!(
        "{}: {n} frames; right arm points within 7 cm of the true arm: median {:.1} %, 10th percentile {:.1} %; points per frame: median {mc}",
        capture.display(),
        100.0 * ms,
        100.0 * p10(&shares)
    );
}
