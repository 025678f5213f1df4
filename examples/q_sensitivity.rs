//! How exact must the arm configuration be for the experiment's figures to hold? The issue "the
//! arm from the depth itself" asks that, with the bundled model, the mean |δr − ‖Δq‖| and
//! |δl − ‖Δq‖| over a capture's strokes lie within 1° of the same figures from the exact
//! configuration. This example perturbs the true start configuration of every stroke with
//! Gaussian joint-angle noise (σ per joint, independent per stroke and draw), recomputes δr and
//! δl with the paper's reduced model, and reports how far the figures move: the mean and the
//! 95th percentile of |figure(noisy) − figure(exact)| over the draws, and the share of draws
//! within 1°.
//!
//! The exact δr and δl are checked first against the reference values the ground truth carries
//! (`reference_reduced.delta_r_deg`, written by the mannequin generator, not by manipulens, with
//! the Jacobian at the true q3). The figures then hold q3 at 0 in the Jacobian, as `assess` and
//! `experiment` do with the reduced model, so the exact figures equal `experiment`'s.
//!
//! ```sh
//! cargo run --release --example q_sensitivity -- ../shared/fixtures/mannequin/dev_D2_c1_h369.gt.json
//! ```

use manipulens::kinematics::{ArmModel, Side};
use manipulens::manipulability::Ellipsoid;
use manipulens::synth::noise::Rng;
use nalgebra::Vector3;
use serde_json::Value;

/// One stroke: true start (q1, q2, q4, rad) and q3, direction in B, true ‖Δq‖ (deg), the
/// generator's δr and δl (deg).
struct Stroke {
    q: [f64; 3],
    q3: f64,
    nu: Vector3<f64>,
    dq_deg: f64,
    reference: (f64, f64),
}

/// δr and δl (deg) of a 0.1 m hand displacement at `q` (q1, q2, q4), with the Jacobian's
/// columns of q1, q2, q4 taken at humeral rotation `q3` (manipulens' reduced model: 0).
fn deltas(arm: &ArmModel, q: [f64; 3], q3: f64, nu: &Vector3<f64>) -> Option<(f64, f64)> {
    let full = arm.jacobian_full(&[q[0], q[1], q3, q[2]]);
    let j = nalgebra::Matrix3::from_columns(&[
        full.column(0).into_owned(),
        full.column(1).into_owned(),
        full.column(3).into_owned(),
    ]);
    let e = Ellipsoid::from_jacobian3(&j).ok()?;
    let nu = [nu.x, nu.y, nu.z];
    let (r, l) = (e.radius(&nu).ok()?, e.pseudo_radius(&nu).ok()?);
    Some(((0.1 / r).to_degrees(), (0.1 / l).to_degrees()))
}

/// Mean |δr − ‖Δq‖| and |δl − ‖Δq‖| (deg) over the strokes, at the configurations `qs`.
fn figures(arm: &ArmModel, strokes: &[Stroke], qs: &[[f64; 3]]) -> Option<(f64, f64)> {
    let (mut fr, mut fl) = (0.0, 0.0);
    for (s, q) in strokes.iter().zip(qs) {
        let (dr, dl) = deltas(arm, *q, 0.0, &s.nu)?;
        fr += (dr - s.dq_deg).abs();
        fl += (dl - s.dq_deg).abs();
    }
    let n = strokes.len() as f64;
    Some((fr / n, fl / n))
}

fn quantile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let x = p * (v.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x.fract());
    v[i] + (v[(i + 1).min(v.len() - 1)] - v[i]) * f
}

fn main() {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    assert!(!paths.is_empty(), "usage: q_sensitivity GT.json...");
    let draws = 4000;
    let sigmas_deg: [f64; 5] = [0.25, 0.5, 1.0, 2.0, 3.0];
    for path in &paths {
        let gt: Value = serde_json::from_slice(&std::fs::read(path).expect("read")).expect("json");
        let subject = &gt["spec"]["subject"];
        let (Some(upper), Some(fore)) = (
            subject["upper_arm_m"].as_f64(),
            subject["forearm_m"].as_f64(),
        ) else {
            eprintln!("{path}: not a mannequin ground truth (no spec.subject lengths), skipped");
            continue;
        };
        let arm = ArmModel {
            side: Side::Right,
            upper,
            fore,
            hand: manipulens::kinematics::arm::DEFAULT_HAND_M,
        };
        let strokes: Vec<Stroke> = gt["segments"]
            .as_array()
            .expect("segments")
            .iter()
            .map(|s| {
                let q = |i: usize| s["q_start_rad"][i].as_f64().expect("q_start_rad");
                let nu = |i: usize| s["nu_B"][i].as_f64().expect("nu_B");
                let reference = &s["reference_reduced"];
                Stroke {
                    q: [q(0), q(1), q(3)],
                    q3: q(2),
                    nu: Vector3::new(nu(0), nu(1), nu(2)),
                    dq_deg: s["dq_norm_reduced_deg"].as_f64().expect("dq"),
                    reference: (
                        reference["delta_r_deg"].as_f64().expect("delta_r_deg"),
                        reference["delta_l_deg"].as_f64().expect("delta_l_deg"),
                    ),
                }
            })
            .collect();
        // The exact configuration, with its true q3, must reproduce the generator's own δr and
        // δl; the figures below hold q3 at 0 in the Jacobian, as `assess` and `experiment` do.
        let mut worst = 0.0f64;
        for s in &strokes {
            let (dr, dl) = deltas(&arm, s.q, s.q3, &s.nu).expect("exact configuration assessable");
            worst = worst
                .max((dr - s.reference.0).abs())
                .max((dl - s.reference.1).abs());
        }
        let exact: Vec<[f64; 3]> = strokes.iter().map(|s| s.q).collect();
        let (fr0, fl0) = figures(&arm, &strokes, &exact).expect("exact figures");
        println!(
            "{path}\n  {} strokes, exact: mean |δr − ‖Δq‖| {fr0:.2}°, mean |δl − ‖Δq‖| {fl0:.2}° \
             (δ against the generator's reference: worst {worst:.1e}°)",
            strokes.len()
        );
        println!("  σ_q [deg]   |Δ figure δr| mean / p95 / share ≤ 1°   |Δ figure δl| mean / p95 / share ≤ 1°");
        let mut rng = Rng::new(11);
        for &sigma in &sigmas_deg {
            let (mut dr, mut dl) = (Vec::new(), Vec::new());
            for _ in 0..draws {
                let noisy: Vec<[f64; 3]> = strokes
                    .iter()
                    .map(|s| s.q.map(|q| q + sigma.to_radians() * rng.normal()))
                    .collect();
                if let Some((fr, fl)) = figures(&arm, &strokes, &noisy) {
                    dr.push((fr - fr0).abs());
                    dl.push((fl - fl0).abs());
                }
            }
            let share = |v: &[f64]| v.iter().filter(|&&x| x <= 1.0).count() as f64 / v.len() as f64;
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let (sr, sl) = (share(&dr), share(&dl));
            let (mr, ml) = (mean(&dr), mean(&dl));
            println!(
                "  {sigma:>8.2}   {mr:>8.2} / {:>6.2} / {:>4.0} %                  {ml:>8.2} / {:>6.2} / {:>4.0} %",
                quantile(&mut dr, 0.95),
                sr * 100.0,
                quantile(&mut dl, 0.95),
                sl * 100.0
            );
        }
    }
}
