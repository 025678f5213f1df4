//! Tight loop for instruction-count profiling (`valgrind --tool=callgrind`): N assessments of
//! a 3×3 Jacobian along the seven clock directions.
use manipulens::manipulability::Ellipsoid;
use nalgebra::{Matrix3, Vector3};
fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let dirs: Vec<Vector3<f64>> = (3..=9)
        .map(|h| {
            let a = (30.0 * h as f64).to_radians();
            Vector3::new(a.cos(), -a.sin(), 0.0)
        })
        .collect();
    let mut acc = 0.0;
    let t0 = std::time::Instant::now();
    for i in 0..n {
        let t = i as f64 * 0.618;
        let j = Matrix3::new(
            0.30 * t.cos(),
            -0.25 * (t * 1.3).sin(),
            0.05 * t.sin(),
            0.10 * (t * 0.7).sin(),
            0.28 * t.cos(),
            -0.22 * (t * 0.4).cos(),
            -0.26 * (t * 0.9).sin(),
            0.04 * t.cos(),
            0.2 + 0.1 * (t * 1.7).sin(),
        );
        let e = Ellipsoid::from_jacobian3(&j).unwrap();
        for d in &dirs {
            let rl = e.radii_along(d.as_slice()).unwrap();
            acc += rl.r + rl.l;
        }
    }
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "{n} assessments in {dt:.3} s: {:.0}/s (checksum {acc:.6})",
        n as f64 / dt
    );
}
