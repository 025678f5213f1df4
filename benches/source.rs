//! Frames per second reading and decoding every frame of the 640x480 LZ4 fixture
//! (`fixtures/realsense/d435_scene_640x480_30f_lz4.bag`, 30 colour + 30 depth frames).
//! Compare with `scripts/bench_pyrealsense2.py` (pyrealsense2 non-real-time playback).
//! Also depth → colour alignment of the same frames (the SDK's default method): the whole frame,
//! and a subject-sized region on demand with either way of combining overlapping samples.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use manipulens::camera::{AlignContext, AlignMethod, AlignOnDemand, Combine, PixelRect};
use manipulens::source;

fn read_all(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/realsense/d435_scene_640x480_30f_lz4.bag");
    let mut g = c.benchmark_group("source");
    g.throughput(Throughput::Elements(30));
    g.bench_function("realsense_bag_640x480_30f_lz4", |b| {
        b.iter(|| {
            let mut s = source::open(&path).expect("fixture opens");
            let mut n = 0u64;
            while let Some(f) = s.next_frame().expect("reads") {
                n += u64::from(f.depth.data[0]) + u64::from(f.color.data[0]);
            }
            n
        })
    });
    g.finish();
}

fn align(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/realsense/d435_scene_640x480_30f_lz4.bag");
    let mut s = source::open(&path).expect("fixture opens");
    let mut frames = Vec::new();
    while let Some(f) = s.next_frame().expect("reads") {
        frames.push(f);
    }
    let f0 = &frames[0];
    let k = &f0.calibration;
    let ctx = AlignContext::new(
        k.depth,
        k.color,
        k.depth_to_color,
        f0.depth.scale,
        AlignMethod::default(),
    );
    let mut g = c.benchmark_group("align");
    g.throughput(Throughput::Elements(frames.len() as u64));
    g.bench_function("whole_640x480_30f", |b| {
        b.iter(|| {
            frames
                .iter()
                .map(|f| ctx.align(&f.depth.data).expect("sizes")[1000] as u64)
                .sum::<u64>()
        })
    });
    // The arm stage's way: a subject-sized region (a third of the frame each way) aligned a
    // tile at a time as it is read, keeping the nearest of overlapping samples (the SDK's
    // values) or their mean on the nearest surface (what the stage measures on).
    let region = PixelRect {
        x0: 213,
        y0: 160,
        x1: 426,
        y1: 320,
    };
    for (name, combine) in [
        ("on_demand_nearest_213x160_30f", Combine::Nearest),
        ("on_demand_surface_mean_213x160_30f", Combine::SurfaceMean),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut sum = 0u64;
                for f in &frames {
                    let lazy = AlignOnDemand::combining(&ctx, &f.depth.data, region, combine)
                        .expect("sizes");
                    for y in (region.y0..=region.y1).step_by(2) {
                        for x in (region.x0..=region.x1).step_by(2) {
                            sum += lazy.raw(x as u32, y as u32) as u64;
                        }
                    }
                }
                sum
            })
        });
    }
    g.finish();
}

criterion_group!(benches, read_all, align);
criterion_main!(benches);
