//! `manipulens simulate planar` against an independent implementation of the paper's equations:
//! the 2×2 core matrix is diagonalised in closed form (trace/determinant), and r, l follow
//! eqs. R and l written out directly.

use std::process::Command;

fn closed_form_radii(q1: f64, q2: f64, nu: (f64, f64)) -> (f64, f64) {
    let (l1, l2) = (0.3, 0.3);
    let (a, b) = (-l1 * q1.sin() - l2 * (q1 + q2).sin(), -l2 * (q1 + q2).sin());
    let (c, d) = (l1 * q1.cos() + l2 * (q1 + q2).cos(), l2 * (q1 + q2).cos());
    // Λ = J Jᵀ = [[p, s], [s, t]]
    let (p, s, t) = (a * a + b * b, a * c + b * d, c * c + d * d);
    let mean = (p + t) / 2.0;
    let disc = (((p - t) / 2.0).powi(2) + s * s).sqrt();
    let (lam1, lam2) = (mean + disc, (mean - disc).max(0.0));
    // Eigenvector of λ₁: angle φ with tan 2φ = 2s / (p − t).
    let phi = 0.5 * (2.0 * s).atan2(p - t);
    let c1 = phi.cos() * nu.0 + phi.sin() * nu.1;
    let c2 = -phi.sin() * nu.0 + phi.cos() * nu.1;
    let l = (lam1 * c1 * c1 + lam2 * c2 * c2).sqrt();
    let r = if lam2 <= 1e-12 * lam1 {
        if c2.abs() > 1e-8 {
            0.0
        } else {
            lam1.sqrt()
        }
    } else {
        1.0 / (c1 * c1 / lam1 + c2 * c2 / lam2).sqrt()
    };
    (r, l)
}

fn independent_max(q_deg: (f64, f64)) -> (f64, f64) {
    let dirs: Vec<(f64, f64)> = (0..360)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / 360.0;
            (t.cos(), t.sin())
        })
        .collect();
    let (q1, q2) = (q_deg.0.to_radians(), q_deg.1.to_radians());
    let truth: Vec<_> = dirs.iter().map(|&d| closed_form_radii(q1, q2, d)).collect();
    let (mut dr, mut dl) = (0.0_f64, 0.0_f64);
    for i in -10..=10 {
        for j in -10..=10 {
            let (e1, e2) = (
                q1 + (0.5 * i as f64).to_radians(),
                q2 + (0.5 * j as f64).to_radians(),
            );
            for (d, t) in dirs.iter().zip(&truth) {
                let (r, l) = closed_form_radii(e1, e2, *d);
                dr = dr.max((t.0 - r).abs());
                dl = dl.max((t.1 - l).abs());
            }
        }
    }
    (dr, dl)
}

#[test]
fn printed_maxima_match_an_independent_implementation() {
    let out_dir = std::env::temp_dir().join(format!("manipulens-planar-{}", std::process::id()));
    let output = Command::new(env!("CARGO_BIN_EXE_manipulens"))
        .args(["simulate", "planar", "--json", "-o"])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let summary = doc["summary"].as_array().unwrap();
    let expected = [(45.0, 5.0), (45.0, 30.0), (45.0, 90.0)];
    assert_eq!(summary.len(), 3);
    for (s, q) in summary.iter().zip(expected) {
        assert_eq!(
            (s["q1_deg"].as_f64().unwrap(), s["q2_deg"].as_f64().unwrap()),
            q
        );
        let (dr, dl) = independent_max(q);
        let (got_dr, got_dl) = (
            s["max_abs_dr"].as_f64().unwrap(),
            s["max_abs_dl"].as_f64().unwrap(),
        );
        assert!(
            (got_dr - dr).abs() < 1e-6,
            "{q:?}: max|Δr| {got_dr} vs {dr}"
        );
        assert!(
            (got_dl - dl).abs() < 1e-6,
            "{q:?}: max|Δl| {got_dl} vs {dl}"
        );
        // The paper's claim: near the singularity r deviates far more than l.
        if q.1 == 5.0 {
            assert!(got_dr > 5.0 * got_dl);
        }
        let stem = format!("planar_q1_{}_q2_{}", q.0, q.1);
        let csv = std::fs::read_to_string(out_dir.join(format!("{stem}.csv"))).unwrap();
        let rows: Vec<&str> = csv.lines().collect();
        assert_eq!(rows.len(), 1 + 21 * 21);
        assert_eq!(rows[1].split(',').take(2).collect::<Vec<_>>(), ["-5", "-5"]);
        let csv_max = rows[1..]
            .iter()
            .map(|r| r.split(',').nth(4).unwrap().parse::<f64>().unwrap())
            .fold(0.0_f64, f64::max);
        assert!((csv_max - got_dr).abs() < 1e-9);
        let png = opencv::imgcodecs::imread(
            out_dir.join(format!("{stem}.png")).to_str().unwrap(),
            opencv::imgcodecs::IMREAD_COLOR,
        )
        .unwrap();
        use opencv::prelude::*;
        assert!(png.cols() > 800 && png.rows() > 400, "heatmap PNG decodes");
    }
    let _ = std::fs::remove_dir_all(&out_dir);
}

#[test]
fn bad_arguments_are_reported() {
    let output = Command::new(env!("CARGO_BIN_EXE_manipulens"))
        .args([
            "simulate",
            "planar",
            "--step",
            "0",
            "-o",
            "/tmp/manipulens-never",
        ])
        .output()
        .unwrap();
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("step"));
}
