//! Assessments per second: one 3×3 Jacobian → Λ, eigen-decomposition, and r and l along the
//! seven clock directions (hours 3…9) of the paper's protocol; and the same for the 7-DoF arm
//! from its chain description, with the velocity and the mobility weighting.
//!
//! `cargo bench --bench manipulability`; one assessment = one iteration of the inner loop, so
//! assessments/s = 1 / (time per element) as criterion reports in its throughput line.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use manipulens::assess::mobility::chain_mobility_ellipsoid;
use manipulens::kinematics::anthropometry::{Sex, Subject};
use manipulens::kinematics::chain::builtin::{human_arm, ArmLengths, HumanArm};
use manipulens::kinematics::Side;
use manipulens::manipulability::{Ellipsoid, Tolerance};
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

    // The 7-DoF arm (models/chains/arm7_right.toml) with the mobility tensor: forward
    // kinematics, the 3×7 Jacobian of the hand centre, M(q) by the composite-rigid-body
    // algorithm over de Leva segments, its Cholesky factor, Λ = J M⁻¹ Jᵀ, the eigen-
    // decomposition, and r and l along the seven clock directions.
    let subject = Subject::new(Some(75.0), Some(1.78), Sex::Male).unwrap();
    let arm7 = human_arm(
        HumanArm::Seven,
        Side::Right,
        ArmLengths {
            upper_arm: 0.31,
            forearm: 0.27,
            hand: 0.088,
        },
        Some(subject),
    )
    .unwrap();
    let qs: Vec<[f64; 7]> = (0..1024)
        .map(|i| {
            let t = i as f64 * 0.618;
            [
                0.4 + 0.3 * t.sin(),
                0.6 + 0.5 * (t * 1.3).cos(),
                0.2 * (t * 0.7).sin(),
                1.2 + 0.4 * (t * 0.9).sin(),
                0.5 * (t * 1.1).cos(),
                0.3 * (t * 0.5).sin(),
                0.2 * (t * 1.9).cos(),
            ]
        })
        .collect();
    let mut group = c.benchmark_group("assessment");
    group.throughput(Throughput::Elements(qs.len() as u64));
    group.bench_function("arm7_mobility_7_directions", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for q in &qs {
                let e = chain_mobility_ellipsoid(&arm7, black_box(q)).unwrap();
                for d in &dirs {
                    let rl = e.radii_along(d.as_slice()).unwrap();
                    acc += rl.r + rl.l;
                }
            }
            black_box(acc)
        })
    });
    group.bench_function("arm7_velocity_7_directions", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for q in &qs {
                let j = arm7
                    .state(black_box(q))
                    .unwrap()
                    .position_jacobian::<7>()
                    .unwrap();
                let e = Ellipsoid::from_static_jacobian(&j, Tolerance::default()).unwrap();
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
