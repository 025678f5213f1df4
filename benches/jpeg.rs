//! The colour JPEG of every logged frame at 640×480 (issue "throughput"): TurboJPEG with RGB in
//! (what the writer uses) against OpenCV's `imencode` with the RGB → BGR conversion it needs
//! (what it used before); both give the same bytes (`sink::images` tests).

use criterion::{criterion_group, criterion_main, Criterion};
use manipulens::sink::images::JpegEncoder;
use manipulens::synth::{self, BodyDims, Degradations, Rig, StartConfig, SynthOptions};
use opencv::core::{Mat, Vector};
use opencv::prelude::*;

fn jpeg(c: &mut Criterion) {
    let opts = SynthOptions::default();
    let rig = Rig::new(&opts);
    let dims = BodyDims::from_height(opts.subject_height);
    let q = StartConfig::Two.q();
    let pair = synth::render_pair(
        &rig,
        &dims,
        &q,
        &synth::LEFT_ARM_REST,
        &Degradations::realsense(),
        7,
    );
    let (w, h) = (opts.width, opts.height);
    let rgb = pair.color;
    let mut g = c.benchmark_group(format!("jpeg_{w}x{h}"));
    let mut enc = JpegEncoder::new().expect("TurboJPEG");
    g.bench_function("turbojpeg_rgb", |b| {
        b.iter(|| enc.encode(w, h, &rgb).expect("encode"))
    });
    g.bench_function("opencv_bgr", |b| {
        b.iter(|| {
            let mat =
                Mat::new_rows_cols_with_bytes::<opencv::core::Vec3b>(h as i32, w as i32, &rgb)
                    .unwrap();
            let mut bgr = Mat::default();
            opencv::imgproc::cvt_color(&mat, &mut bgr, opencv::imgproc::COLOR_RGB2BGR, 0).unwrap();
            let mut buf = Vector::<u8>::new();
            let params = Vector::<i32>::from_slice(&[opencv::imgcodecs::IMWRITE_JPEG_QUALITY, 85]);
            opencv::imgcodecs::imencode(".jpg", &bgr, &mut buf, &params).unwrap();
            buf.to_vec()
        })
    });
    g.finish();
}

criterion_group!(benches, jpeg);
criterion_main!(benches);
