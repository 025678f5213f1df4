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
    // Bare model: colour frames decoded up front, only `estimate` timed.
    let mut src = source::open(&capture).expect("capture");
    let mut frames = Vec::new();
    while let Some(f) = src.next_frame().expect("frame") {
        frames.push((f.color.width, f.color.height, f.color.data));
    }
    let (w, h) = (frames[0].0, frames[0].1);
    // The machine may be shared (a VM with stolen time): alternate the two measurements and
    // report every round and the best of each.
    let rounds: usize = std::env::var("MANIPULENS_BENCH_ROUNDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let (mut best_bare, mut best_whole) = (0.0f64, 0.0f64);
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
    for round in 1..=rounds {
        // The bare model at its fastest: every core, spinning (`Threads::standalone`).
        let mut model = BlazePose::bundled().expect("bundled model");
        let t = Instant::now();
        for (w, h, rgb) in &frames {
            model.estimate(RgbImage::new(*w, *h, rgb).unwrap()).unwrap();
        }
        let bare = frames.len() as f64 / t.elapsed().as_secs_f64();

        let mut model = BlazePose::new(manipulens::pose::BlazePoseConfig {
            threads: manipulens::runtime::Threads::pipelined(),
            ..Default::default()
        })
        .expect("bundled model");
        let t = Instant::now();
        let summary =
            pipeline::run_assess(&config, &mut model, &StopFlag::default()).expect("assess");
        let whole = summary.frames_in as f64 / t.elapsed().as_secs_f64();
        let log_mb = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0) as f64 / 1e6;
        let _ = std::fs::remove_file(&out);
        println!(
            "round {round}: bare BlazePose {bare:.1} frames/s, whole assess (jpeg images) \
             {whole:.1} frames/s = {:.0} % of bare; log {log_mb:.1} MB",
            100.0 * whole / bare
        );
        best_bare = best_bare.max(bare);
        best_whole = best_whole.max(whole);
    }
    println!(
        "{} ({w}×{h}, {} frames), best of {rounds}: bare BlazePose {best_bare:.1} frames/s, \
         whole assess (jpeg images) {best_whole:.1} frames/s = {:.0} % of bare",
        capture.display(),
        frames.len(),
        100.0 * best_whole / best_bare
    );
}
