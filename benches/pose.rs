//! End-to-end cost of the bundled BlazePose backend (crop, inference, decode) per frame.
//!
//! - `blazepose/tracked_frame`: sustained tracking — every frame is cropped from the
//!   previous frame's landmarks (the steady state of a capture).
//! - `blazepose/acquire_frame`: a single frame with no track (reset before each frame), i.e.
//!   the candidate-crop search plus refinement.
//!
//! `cargo bench --bench pose`. ONNX Runtime: 2 intra-op threads, graph optimisation level 3.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use manipulens::pose::{BlazePose, PoseModel, RgbImage};
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};

fn photo() -> (u32, u32, Vec<u8>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/photos/000000000536.jpg");
    let bgr = imgcodecs::imread(path.to_str().unwrap(), imgcodecs::IMREAD_COLOR).unwrap();
    let mut rgb = Mat::default();
    imgproc::cvt_color_def(&bgr, &mut rgb, imgproc::COLOR_BGR2RGB).unwrap();
    (
        rgb.cols() as u32,
        rgb.rows() as u32,
        rgb.data_bytes().unwrap().to_vec(),
    )
}

fn bench(c: &mut Criterion) {
    let (w, h, rgb) = photo();
    let frame = RgbImage::new(w, h, &rgb).unwrap();
    let mut model = BlazePose::bundled().expect("bundled model");
    let mut group = c.benchmark_group("blazepose");
    group.sample_size(30);
    group.bench_function("tracked_frame", |b| {
        model.estimate(frame).unwrap();
        b.iter(|| {
            let persons = model.estimate(frame).unwrap();
            assert_eq!(persons.len(), 1);
        })
    });
    group.sample_size(10);
    group.bench_function("acquire_frame", |b| {
        b.iter(|| {
            model.reset();
            model.estimate(frame).unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
