//! The benchmark's assessment loop as a plain binary, for instruction counting
//! (`valgrind --tool=callgrind`) and CPU-time measurements (`/usr/bin/time`) on a shared
//! machine: N assessments (3×3 Jacobian → Λ, eigen-decomposition, r and l along the seven clock
//! directions) over 1024 precomputed, varied Jacobians.
use manipulens::manipulability::Ellipsoid;
use nalgebra::{Matrix3, Vector3};
use std::hint::black_box;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let dirs: Vec<Vector3<f64>> = (3..=9)
        .map(|h| {
            let a = (30.0 * h as f64).to_radians();
            Vector3::new(a.cos(), -a.sin(), 0.0)
        })
        .collect();
    let js: Vec<Matrix3<f64>> = (0..1024)
        .map(|i| {
            let t = i as f64 * 0.618;
            Matrix3::new(
                0.30 * t.cos(),
                -0.25 * (t * 1.3).sin(),
                0.05 * t.sin(),
                0.10 * (t * 0.7).sin(),
                0.28 * t.cos(),
                -0.22 * (t * 0.4).cos(),
                -0.26 * (t * 0.9).sin(),
                0.04 * t.cos(),
                0.2 + 0.1 * (t * 1.7).sin(),
            )
        })
        .collect();
    let mut acc = 0.0;
    let t0 = std::time::Instant::now();
    for i in 0..n {
        let e = Ellipsoid::from_jacobian3(black_box(&js[i % js.len()])).unwrap();
        for d in &dirs {
            let rl = e.radii_along(d.as_slice()).unwrap();
            acc += rl.r + rl.l;
        }
    }
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "{n} assessments in {dt:.3} s wall: {:.0}/s (checksum {:.6})",
        n as f64 / dt,
        black_box(acc)
    );
}
