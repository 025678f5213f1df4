//! OpenPose BODY_25 costs on this machine.
//!
//! - `openpose/decode_656x368_3people`: the decoder alone (NMS on 25 maps, PAF line integrals,
//!   matching, assembly) on a synthetic 78-channel output at the net-input size of a 16:9
//!   frame at `-1x368` (656×368) with three people — heatmap Gaussians of σ = 5 px, PAF bands
//!   of half-width 6 px, and sub-threshold noise (< 0.04) everywhere, as a real output has.
//!   Target ≤ 5 ms.
//! - `openpose/network_640x480_-1x368`: the whole backend (preprocessing, the full BODY_25
//!   network at 496×368, bicubic upsampling of 78 maps, decoding) on a 640×480 photo, with a
//!   random-weight conversion of the published architecture made at bench time by
//!   `models/openpose_to_onnx.sh` (its outputs are meaningless, its speed is real). Skipped
//!   with a message when the conversion cannot run (no Python with numpy + onnx).
//!
//! `cargo bench --bench openpose`. ONNX Runtime: 2 intra-op threads, graph optimisation
//! level 3.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use manipulens::pose::openpose_decode::{decode, DecodeParams, PAF_OFFSET};
use manipulens::pose::openpose_synth::{render, standing_person, RenderParams};
use manipulens::pose::{OpenPose, OpenPoseConfig, PoseModel, RgbImage};
use opencv::core::{Mat, Size};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn synthetic_output() -> Vec<f32> {
    let (w, h) = (656, 368);
    let people = [
        standing_person([140.3, 60.7], 30.0),
        standing_person([330.6, 62.2], 28.0),
        standing_person([520.9, 70.4], 27.0),
    ];
    let mut maps = render(
        &people,
        w,
        h,
        &RenderParams {
            sigma: 5.0,
            limb_width: 6.0,
            peak: 0.9,
        },
    );
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for v in &mut maps[..PAF_OFFSET * w * h] {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        *v = v.max((state >> 40) as f32 / (1u64 << 24) as f32 * 0.04);
    }
    maps
}

fn random_model() -> Option<PathBuf> {
    let dir = Path::new(ROOT).join("target/tmp/openpose_bench");
    std::fs::create_dir_all(&dir).ok()?;
    let prototxt = Path::new(ROOT).join("fixtures/openpose/pose_deploy.prototxt");
    let caffemodel = dir.join("random_body25.caffemodel");
    let onnx = dir.join("random_body25.onnx");
    if onnx.is_file() {
        return Some(onnx);
    }
    let script = Path::new(ROOT).join("models/openpose_to_onnx.sh");
    let ok = |args: &[&Path]| {
        Command::new("bash")
            .arg(&script)
            .args(args)
            .status()
            .is_ok_and(|s| s.success())
    };
    (ok(&[Path::new("--random"), &prototxt, &caffemodel]) && ok(&[&prototxt, &caffemodel, &onnx]))
        .then_some(onnx)
}

fn photo_640x480() -> (u32, u32, Vec<u8>) {
    let path = Path::new(ROOT).join("fixtures/photos/000000000536.jpg");
    let bgr = imgcodecs::imread(path.to_str().unwrap(), imgcodecs::IMREAD_COLOR).unwrap();
    let mut sized = Mat::default();
    imgproc::resize(
        &bgr,
        &mut sized,
        Size::new(640, 480),
        0.0,
        0.0,
        imgproc::INTER_AREA,
    )
    .unwrap();
    let mut rgb = Mat::default();
    imgproc::cvt_color_def(&sized, &mut rgb, imgproc::COLOR_BGR2RGB).unwrap();
    (640, 480, rgb.data_bytes().unwrap().to_vec())
}

fn bench(c: &mut Criterion) {
    let maps = synthetic_output();
    let params = DecodeParams::default();
    let found = decode(&maps, 656, 368, &params).unwrap();
    assert_eq!(found.len(), 3, "the synthetic output holds three people");
    let mut group = c.benchmark_group("openpose");
    group.sample_size(50);
    group.bench_function("decode_656x368_3people", |b| {
        b.iter(|| decode(black_box(&maps), 656, 368, &params).unwrap())
    });

    match random_model() {
        Some(onnx) => {
            let (w, h, rgb) = photo_640x480();
            let frame = RgbImage::new(w, h, &rgb).unwrap();
            let mut model = OpenPose::new(OpenPoseConfig {
                model_path: Some(onnx),
                ..OpenPoseConfig::default()
            })
            .unwrap();
            model.estimate(frame).unwrap();
            group.sample_size(10);
            group.measurement_time(Duration::from_secs(30));
            group.bench_function("network_640x480_-1x368", |b| {
                b.iter(|| model.estimate(black_box(frame)).unwrap())
            });
        }
        None => eprintln!("openpose/network: skipped (the random-weight model could not be made)"),
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
