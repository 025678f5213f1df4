//! The colour JPEG of every logged frame, on a 640×427 photo (issue "throughput"): TurboJPEG
//! with RGB in (what the writer uses) against OpenCV's `imencode` with the RGB → BGR
//! conversion it needs (what it used before); both give the same bytes (`sink::images` tests).

use criterion::{criterion_group, criterion_main, Criterion};
use manipulens::sink::images::{opencv_jpeg, JpegEncoder};
use opencv::core::Mat;
use opencv::prelude::*;

fn jpeg(c: &mut Criterion) {
    // A photo of people (COCO 294, 640×427), as RGB.
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/photos/000000000294.jpg"
    );
    let bgr = opencv::imgcodecs::imread(path, opencv::imgcodecs::IMREAD_COLOR).expect("photo");
    let mut rgb_mat = Mat::default();
    opencv::imgproc::cvt_color(&bgr, &mut rgb_mat, opencv::imgproc::COLOR_BGR2RGB, 0).expect("RGB");
    let (w, h) = (rgb_mat.cols() as u32, rgb_mat.rows() as u32);
    let rgb = rgb_mat.data_bytes().expect("pixels").to_vec();
    let mut g = c.benchmark_group(format!("jpeg_{w}x{h}"));
    let mut enc = JpegEncoder::new().expect("TurboJPEG");
    g.bench_function("turbojpeg_rgb", |b| {
        b.iter(|| enc.encode(w, h, &rgb).expect("encode"))
    });
    g.bench_function("opencv_bgr", |b| {
        b.iter(|| opencv_jpeg(w, h, &rgb).expect("encode"))
    });
    g.finish();
}

criterion_group!(benches, jpeg);
criterion_main!(benches);
