//! Assessments per second: one 3×3 Jacobian → Λ, eigen-decomposition, and r and l along the
//! seven clock directions (hours 3…9) of the paper's protocol.
//!
//! `cargo bench --bench manipulability`; one assessment = one iteration of the inner loop, so
//! assessments/s = 1 / (time per element) as criterion reports in its throughput line.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use manipulens::manipulability::Ellipsoid;
use nalgebra::{Matrix3, Vector3};
use std::hint::black_box;

fn clock_directions() -> [Vector3<f64>; 7] {
    // ν(h) = cos(30°h)·x − sin(30°h)·y in the assessment frame (CONVENTIONS.md).
    std::array::from_fn(|k| {
        let a = (30.0 * (3 + k) as f64).to_radians();
        Vector3::new(a.cos(), -a.sin(), 0.0)
    })
}

/// Jacobian-like matrices of a 0.3 m / 0.25 m arm over varied postures, so the eigensolver
/// sees realistic, changing inputs.
fn jacobians(n: usize) -> Vec<Matrix3<f64>> {
    (0..n)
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
        .collect()
}

fn bench(c: &mut Criterion) {
    let dirs = clock_directions();
    let js = jacobians(1024);
    let mut group = c.benchmark_group("assessment");
    group.throughput(Throughput::Elements(js.len() as u64));
    group.bench_function("3x3_jacobian_7_directions", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for j in &js {
                let e = Ellipsoid::from_jacobian3(black_box(j)).unwrap();
                for d in &dirs {
                    let rl = e.radii_along(d.as_slice()).unwrap();
                    acc += rl.r + rl.l;
                }
            }
            black_box(acc)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
