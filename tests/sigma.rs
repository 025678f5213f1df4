//! The logged σ_r and σ_l end to end: a rendered subject holds one of the paper's start
//! configurations while the same capture is rendered again and again with fresh
//! RealSense-like depth noise (the synth's stereo model) and assessed with the true 2-D
//! keypoints plus pixel noise of a known spread (the jitter the σ model assumes,
//! `arm::dense::torso_noise::KEYPOINT_JITTER_SHARE`). Frame by frame, every draw sees the
//! same pose, so the spread of r and l over the draws is the independent expectation the
//! logged σ (the fit's covariance, the torso points' noise and the smoother) is held to.

use std::collections::BTreeMap;
use std::path::Path;

use manipulens::arm::dense::torso_noise::KEYPOINT_JITTER_SHARE;
use manipulens::assess::{Direction, DEFAULT_HOURS};
use manipulens::experiment::{KeypointNoise, NoisyTruthPose, Truth};
use manipulens::pipeline::{self, AssessConfig, StopFlag, WorldUp};
use manipulens::record::field;
use manipulens::report::read::{read_session, ArmLog};
use manipulens::synth::{write_bag, Degradations, Protocol, StartConfig, SynthOptions};

/// Noise draws per configuration, and frames per draw (the first ones, before the smoother
/// and the subject's calibration settle, are left out).
const DRAWS: u64 = 10;
const FRAMES: f64 = 1.5;
const SETTLED: u64 = 10;

/// Per frame and direction: (r, l, σ_r, σ_l) of every draw.
type Draws = BTreeMap<(u64, usize), Vec<[f64; 4]>>;

fn assess_draws(dir: &Path, config: StartConfig) -> Draws {
    let q = config.q();
    let protocol = Protocol::Joints(vec![(0.0, q), (FRAMES, q)]);
    let labels: Vec<String> = DEFAULT_HOURS
        .iter()
        .map(|&h| Direction::hour(h).label)
        .collect();
    let mut draws = Draws::new();
    for seed in 1..=DRAWS {
        let bag = dir.join(format!("c{}_{seed}.bag", config.number()));
        let opts = SynthOptions {
            width: 640,
            height: 480,
            subject_height: 1.75,
            degradations: Degradations::realsense(),
            seed,
            ..SynthOptions::default()
        };
        write_bag(&bag, &protocol, &opts, None).unwrap();
        let truth = Truth::read(&manipulens::experiment::ground_truth_path(&bag)).unwrap();
        let noise = KeypointNoise {
            pixel_sigma: KEYPOINT_JITTER_SHARE * truth.color.height as f64,
            depth_sigma_m: 0.0,
        };
        let mut pose = NoisyTruthPose::new(truth.color, truth.keypoints.clone(), noise, seed, true);
        let log = dir.join(format!("c{}_{seed}.mcap", config.number()));
        let run = AssessConfig {
            world_up: WorldUp::Vector(truth.up_color),
            ..AssessConfig::new(bag.clone(), log.clone(), "truth")
        };
        pipeline::run_assess(&run, &mut pose, &StopFlag::default(), &mut |_| {}).unwrap();
        let session = read_session(&log).unwrap();
        let arm = session.arm("right").unwrap();
        for rec in arm
            .records
            .iter()
            .filter(|r| r.assessed() && r.frame >= SETTLED)
        {
            for (d, label) in labels.iter().enumerate() {
                let num = |key: String| ArmLog::num(rec, arm.column_index(&key));
                let (Some(r), Some(l), Some(sr), Some(sl)) = (
                    num(field::r(label)),
                    num(field::l(label)),
                    num(field::sigma_r(label)),
                    num(field::sigma_l(label)),
                ) else {
                    continue;
                };
                draws
                    .entry((rec.frame, d))
                    .or_default()
                    .push([r, l, sr, sl]);
            }
        }
    }
    draws
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Logged σ over the spread across draws, for r (0) and l (1): the median logged σ over the
/// median spread, frames and directions together.
fn ratios(draws: &Draws) -> [f64; 2] {
    let full: Vec<&Vec<[f64; 4]>> = draws
        .values()
        .filter(|v| v.len() == DRAWS as usize)
        .collect();
    assert!(
        full.len() > 100,
        "only {} frame-directions assessed in every draw",
        full.len()
    );
    [0, 1].map(|k| {
        let spread = full.iter().map(|v| {
            let m = v.iter().map(|x| x[k]).sum::<f64>() / v.len() as f64;
            (v.iter().map(|x| (x[k] - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
        });
        let logged = full
            .iter()
            .map(|v| median(v.iter().map(|x| x[k + 2]).collect()));
        median(logged.collect()) / median(spread.collect())
    })
}

/// Configuration 2 (the paper's: elbow at 85°, forearm towards the camera): the logged σ of r
/// and l within 30 % of their spread over the draws. Configuration 1 (arm forward at 60°,
/// elbow at 25°): within a factor of two. There the abduction, weakly seen by the
/// foreshortened upper arm, scatters more than the linearised fit says (the σ of l is about
/// half its spread); before the fit's covariance was scaled by its residuals, every σ was
/// 1.5–2.5 times its spread.
#[test]
fn logged_sigmas_match_the_spread_of_r_and_l_over_noise_draws() {
    let dir = tempfile::tempdir().unwrap();
    let [r2, l2] = ratios(&assess_draws(dir.path(), StartConfig::Two));
    assert!(
        (r2 - 1.0).abs() < 0.3 && (l2 - 1.0).abs() < 0.3,
        "config 2: σ/spread r {r2:.2}, l {l2:.2}"
    );
    let [r1, l1] = ratios(&assess_draws(dir.path(), StartConfig::One));
    println!("σ/spread: config 2 r {r2:.2} l {l2:.2}; config 1 r {r1:.2} l {l1:.2}");
    assert!(
        (0.5..2.0).contains(&r1) && (0.5..2.0).contains(&l1),
        "config 1: σ/spread r {r1:.2}, l {l1:.2}"
    );
}
