//! Frame pairs per second of the synthetic renderer at 640×480 and the share of each stage
//! (ray casting, degradations), measured over `N` frames (default 60) of the paper protocol.
//!
//! `cargo run --release --example synth_speed [N]`

use std::time::Instant;

use manipulens::synth::{self, noise, render, BodyDims, Degradations, Rig, SynthOptions};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map_or(60, |s| s.parse().expect("N"));
    let opts = SynthOptions::default();
    let rig = Rig::new(&opts);
    let dims = BodyDims::from_height(opts.subject_height);
    let q = synth::StartConfig::Two.q();
    let d = Degradations::realsense();
    let k = synth::body::keypoints(&dims, &q, &synth::LEFT_ARM_REST);
    let scene = synth::scene_for(&dims, &k);
    let (mut t_color, mut t_depth, mut t_noise) = (0.0, 0.0, 0.0);
    let cpu0 = cpu_seconds();
    let wall = Instant::now();
    for i in 0..n {
        let t = Instant::now();
        let mut c = render::render_color(&scene, &rig.color);
        t_color += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut z = render::render_depth_m(&scene, &rig.depth);
        t_depth += t.elapsed().as_secs_f64();
        let t = Instant::now();
        noise::degrade_color(&mut c, 640, &d, i as u64);
        noise::degrade_depth(
            &mut z,
            640,
            f64::from(rig.depth.intrinsics.fx),
            &d,
            i as u64,
        );
        t_noise += t.elapsed().as_secs_f64();
        std::hint::black_box((c, z));
    }
    let w = wall.elapsed().as_secs_f64();
    let cpu = cpu_seconds() - cpu0;
    println!(
        "640x480, {n} pairs: {:.1} pairs/s clean, {:.1} pairs/s with degradations \
         (colour {:.1} ms, depth {:.1} ms, degradations {:.1} ms per pair; {:.2} CPU s per pair on {} threads)",
        n as f64 / (t_color + t_depth),
        n as f64 / w,
        1e3 * t_color / n as f64,
        1e3 * t_depth / n as f64,
        1e3 * t_noise / n as f64,
        cpu / n as f64,
        std::thread::available_parallelism().map_or(1, |v| v.get()),
    );
}

/// User + system CPU time of this process (Linux `/proc/self/stat`), 0 elsewhere.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}
