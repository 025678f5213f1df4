//! Whole `assess` pipeline against the bare pose model on the same frames (issue "assess"
//! acceptance: pipeline ≥ 75 % of the bare model's throughput with jpeg images on).
//!
//! `cargo bench --bench pipeline [-- capture.bag]` (default: the bundled sample). Both runs use
//! a fresh BlazePose instance, so both pay the first-frame acquisition once. Peak memory of the
//! command itself: `/usr/bin/time -v manipulens assess …` (this process also holds the decoded
//! frames of the bare run).

use std::path::PathBuf;
use std::time::Instant;

use manipulens::assess::{AssessOptions, Direction};
use manipulens::kinematics::Side;
use manipulens::pipeline::{
    self, AssessConfig, DepthImage, ImageLogging, Lengths, StopFlag, WorldUp,
};
use manipulens::pose::{BlazePose, PoseModel, RgbImage};
use manipulens::source;

fn main() {
    let capture = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-'))
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sample/dev_D1_c2_h369.bag")
        });
    // Bare model: frames decoded up front, only `estimate` timed.
    let mut src = source::open(&capture).expect("capture");
    let mut frames = Vec::new();
    while let Some(f) = src.next_frame().expect("frame") {
        frames.push(f);
    }
    let (w, h) = (frames[0].color.width, frames[0].color.height);
    let mut model = BlazePose::bundled().expect("bundled model");
    let t = Instant::now();
    for f in &frames {
        let image = RgbImage::new(f.color.width, f.color.height, &f.color.data).unwrap();
        model.estimate(image).unwrap();
    }
    let bare = frames.len() as f64 / t.elapsed().as_secs_f64();
    drop(frames);

    let out = std::env::temp_dir().join("manipulens-bench-pipeline.mcap");
    let config = AssessConfig {
        input: capture.clone(),
        output: out.clone(),
        arms: vec![Side::Right],
        assess: AssessOptions {
            directions: (3..=9).map(|h| Direction::hour(h as f64)).collect(),
            ..Default::default()
        },
        frames: None,
        world_up: WorldUp::Auto,
        images: ImageLogging::Jpeg,
        depth_image: DepthImage::Raw,
        lengths: Lengths::Session,
        crash_safe: true,
        pose_backend: "blazepose-full".into(),
        smoothing: None,
    };
    let mut model = BlazePose::bundled().expect("bundled model");
    let t = Instant::now();
    let summary = pipeline::run_assess(&config, &mut model, &StopFlag::default()).expect("assess");
    let whole = summary.frames_in as f64 / t.elapsed().as_secs_f64();
    let log_mb = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0) as f64 / 1e6;
    let _ = std::fs::remove_file(&out);
    println!(
        "{} ({w}×{h}, {} frames): bare BlazePose {bare:.1} frames/s, whole assess (jpeg images) \
         {whole:.1} frames/s = {:.0} % of bare; log {log_mb:.1} MB",
        capture.display(),
        summary.frames_in,
        100.0 * whole / bare
    );
}
