//! Rendering speed of `manipulens synth`: colour + depth frame pairs per second at 640×480
//! (throughput = pairs), noise-free and with the RealSense degradations, plus the full
//! per-frame cost of writing an LZ4 bag.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use manipulens::source::realsense_writer::RealSenseBagWriter;
use manipulens::synth::{
    self, BodyDims, Degradations, Rig, StartConfig, SynthOptions, LEFT_ARM_REST,
};

fn render(c: &mut Criterion) {
    let opts = SynthOptions::default();
    let rig = Rig::new(&opts);
    let dims = BodyDims::from_height(opts.subject_height);
    let q = StartConfig::Two.q();
    let mut g = c.benchmark_group("synth_640x480");
    g.throughput(Throughput::Elements(1));
    g.sample_size(20);
    for (name, d) in [
        ("clean", Degradations::none()),
        ("realsense", Degradations::realsense()),
    ] {
        g.bench_function(format!("render_pair_{name}"), |b| {
            let mut seed = 0;
            b.iter(|| {
                seed += 1;
                synth::render_pair(&rig, &dims, &q, &LEFT_ARM_REST, &d, seed)
            })
        });
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("bench.bag");
    let pair = synth::render_pair(&rig, &dims, &q, &LEFT_ARM_REST, &Degradations::none(), 0);
    let mut w = RealSenseBagWriter::create(&path, rig.bag_spec(&opts)).expect("bag");
    let mut i = 0u32;
    g.bench_function("write_pair_lz4", |b| {
        b.iter(|| {
            i += 1;
            let t = synth::frame_stamp_ns(i as usize, 30);
            w.write_depth(i, t, &pair.depth).expect("depth");
            w.write_color(i, t, &pair.color).expect("colour");
        })
    });
    g.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
