//! Joint-angle errors of `assess` logs against a `synth` capture's ground truth, side by side:
//! q1…q4 (shoulder and elbow) of every log, q5…q7 (forearm and wrist) of `--model arm7` logs,
//! and the 3-D error of the hand landmarks the 7-DoF arm used — median and 95th percentile of
//! the absolute error (degrees, mm) over the right arm's assessed frames.
//!
//! ```sh
//! manipulens synth -o c2.bag --config 2 --frames 150 --noise realsense --seed 11 --wrist
//! for m in reduced full arm7; do manipulens assess c2.bag -o c2_$m.mcap --model $m --images none; done
//! cargo run --release --example eval_arm7 -- c2.bag.gt.json reduced=c2_reduced.mcap \
//!     full=c2_full.mcap arm7=c2_arm7.mcap
//! ```
//!
//! Quantiles interpolate linearly (numpy's default). q3 is compared only for logs whose model
//! estimates it (not `reduced`, which holds it at 0). Wrist angles held by the 7-DoF arm (a
//! landmark missing, …) are counted and included in the errors (they are what the log holds).

use std::path::Path;

use manipulens::record::field;
use serde_json::Value;

/// The right arm's assessment messages of a log (JSON), in log order.
fn arm_messages(path: &Path) -> Vec<Value> {
    let bytes = std::fs::read(path).unwrap();
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/arm/right/assessment" {
            out.push(serde_json::from_slice(&m.data).unwrap());
        }
    }
    out
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let pos = q * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
}

fn cell(v: &mut [f64]) -> String {
    if v.is_empty() {
        return "–".into();
    }
    format!("{:.2} ({:.2})", quantile(v, 0.5), quantile(v, 0.95))
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        eprintln!("usage: eval_arm7 capture.gt.json label=log.mcap [label=log.mcap…]");
        std::process::exit(2);
    }
    let gt: Value = serde_json::from_str(&std::fs::read_to_string(&args[0]).unwrap()).unwrap();
    let frames = gt["frames"].as_array().unwrap();
    println!("ground truth: {} ({} frames)\n", args[0], frames.len());
    println!(
        "| log | model | frames | q1 | q2 | q3 | q4 | q5 | q6 | q7 | wrist held | index mm | pinky mm | thumb mm |"
    );
    println!("|---|---|---:|---|---|---|---|---|---|---|---:|---|---|---|");
    for spec in &args[1..] {
        let (label, path) = spec
            .split_once('=')
            .unwrap_or((spec.as_str(), spec.as_str()));
        let records = arm_messages(Path::new(path));
        let mut err: Vec<Vec<f64>> = vec![Vec::new(); 7];
        let mut lm_err: Vec<Vec<f64>> = vec![Vec::new(); 3];
        let (mut n, mut held) = (0usize, 0usize);
        let mut model = String::new();
        for rec in records.iter().filter(|r| r[field::STATUS] == "assessed") {
            let Some(f) = rec[field::FRAME]
                .as_u64()
                .and_then(|i| frames.get(i as usize))
            else {
                continue;
            };
            n += 1;
            if let Some(m) = rec[field::MODEL].as_str() {
                model = m.to_string();
            }
            let q4: Vec<f64> = f["q_right_rad"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let qw: Option<Vec<f64>> = f["q_right_wrist_rad"]
                .as_array()
                .map(|a| a.iter().map(|v| v.as_f64().unwrap()).collect());
            for (i, e) in err.iter_mut().enumerate() {
                let truth = if i < 4 {
                    Some(q4[i])
                } else {
                    qw.as_ref().map(|w| w[i - 4])
                };
                if i == 2 && model == "reduced" {
                    continue;
                }
                if let (Some(t), Some(got)) = (truth, rec[field::q_rad(i + 1)].as_f64()) {
                    e.push(wrap(got - t).abs().to_degrees());
                }
            }
            if rec.get(field::WRIST_HOLD).is_some() {
                held += 1;
            }
            for (k, name) in field::HAND_LANDMARKS.iter().enumerate() {
                let truth = f["hand_right_3d_color_m"][name].as_array();
                let got = rec[field::joint_camera_m(name)].as_array();
                if let (Some(t), Some(g)) = (truth, got) {
                    let d: f64 = (0..3)
                        .map(|j| (g[j].as_f64().unwrap() - t[j].as_f64().unwrap()).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    lm_err[k].push(d * 1000.0);
                }
            }
        }
        let mut row = format!("| {label} | {model} | {n} |");
        for e in err.iter_mut() {
            row.push_str(&format!(" {} |", cell(e)));
        }
        row.push_str(&format!(" {held} |"));
        for e in lm_err.iter_mut() {
            row.push_str(&format!(" {} |", cell(e)));
        }
        println!("{row}");
    }
    println!("\nmedian (95th percentile) of the absolute error, degrees; landmarks: mm in 3-D");
}
