//! The experiment's comparison on the bundled mannequin sample (ground truth by another tool).

use std::path::Path;

use manipulens::experiment::{run_capture, KeypointChoice, KeypointNoise, Truth};
use manipulens::kinematics::ArmModelKind;

fn sample() -> (std::path::PathBuf, Truth) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sample");
    let truth = Truth::read(&root.join("dev_D1_c2_h369.gt.json")).unwrap();
    (root.join("dev_D1_c2_h369.bag"), truth)
}

#[test]
fn exact_keypoints_give_the_true_delta_r() {
    let (bag, truth) = sample();
    let dir = tempfile::tempdir().unwrap();
    let run = run_capture(
        &bag,
        &truth,
        KeypointChoice::Truth {
            noise: KeypointNoise::default(),
            seed: 1,
            lift: false,
        },
        ArmModelKind::Reduced,
        None,
        &dir.path().join("truth.mcap"),
    )
    .unwrap();
    assert_eq!(run.assessed, (270, 270));
    assert_eq!(run.segments.len(), 6);
    for s in &run.segments {
        let (got, want) = (s.delta_r_deg.unwrap(), s.delta_r_true_deg.unwrap());
        // The mannequin's keypoints are written with 7 decimals (0.1 µm).
        assert!(
            ((got - want) / want).abs() < 1e-6,
            "hour {} {}: δr {got} vs true {want}",
            s.hour,
            s.phase
        );
    }
    let (r, l, n) = run.mean_abs_errors(None);
    println!("exact keypoints: mean |δr−‖Δq‖| {r:?}°, |δl−‖Δq‖| {l:?}° over {n}");
}

#[test]
fn deviations_grow_with_the_injected_noise() {
    let (bag, truth) = sample();
    let dir = tempfile::tempdir().unwrap();
    let mean_dev = |sigma: f64| {
        let mut dr = 0.0;
        let mut dl = 0.0;
        let exact = run_capture(
            &bag,
            &truth,
            KeypointChoice::Truth {
                noise: KeypointNoise::default(),
                seed: 1,
                lift: false,
            },
            ArmModelKind::Reduced,
            None,
            &dir.path().join("exact.mcap"),
        )
        .unwrap();
        let noisy = run_capture(
            &bag,
            &truth,
            KeypointChoice::Truth {
                noise: KeypointNoise {
                    pixel_sigma: sigma,
                    depth_sigma_m: 0.0,
                },
                seed: 3,
                lift: false,
            },
            ArmModelKind::Reduced,
            None,
            &dir.path().join("noisy.mcap"),
        )
        .unwrap();
        for (a, b) in exact.segments.iter().zip(&noisy.segments) {
            dr += (a.delta_r_deg.unwrap() - b.delta_r_deg.unwrap()).abs();
            dl += (a.delta_l_deg.unwrap() - b.delta_l_deg.unwrap()).abs();
        }
        (dr / 6.0, dl / 6.0)
    };
    let (r1, l1) = mean_dev(0.5);
    let (r4, l4) = mean_dev(4.0);
    println!("mean |Δδr|, |Δδl|: 0.5 px {r1:.3}°, {l1:.3}°; 4 px {r4:.3}°, {l4:.3}°");
    assert!(r1 > 0.0 && l1 > 0.0, "noise must change the result");
    assert!(
        r4 > 2.0 * r1 && l4 > 2.0 * l1,
        "deviations must grow with the noise"
    );
}

/// A small synthetic capture of configuration 1 (near the reduced model's singularity).
fn synth_config1(dir: &Path) -> (std::path::PathBuf, Truth) {
    use manipulens::synth::{
        write_bag, Degradations, IkModel, Protocol, StartConfig, SynthOptions,
    };
    let mut protocol = Protocol::paper(vec![StartConfig::One], IkModel::Reduced);
    if let Protocol::Paper { hours, .. } = &mut protocol {
        *hours = vec![3.0, 6.0, 9.0];
    }
    let opts = SynthOptions {
        width: 320,
        height: 240,
        degradations: Degradations::none(),
        seed: 5,
        ..SynthOptions::default()
    };
    let bag = dir.join("c1.bag");
    write_bag(&bag, &protocol, &opts, None).unwrap();
    let truth = Truth::read(&manipulens::experiment::ground_truth_path(&bag)).unwrap();
    (bag, truth)
}

#[test]
fn synthetic_configuration_1_exact_keypoints_recover_delta_r_and_noise_hits_r_harder() {
    let dir = tempfile::tempdir().unwrap();
    let (bag, truth) = synth_config1(dir.path());
    let run = |noise: KeypointNoise, seed: u64, name: &str| {
        run_capture(
            &bag,
            &truth,
            KeypointChoice::Truth {
                noise,
                seed,
                lift: false,
            },
            ArmModelKind::Reduced,
            None,
            &dir.path().join(name),
        )
        .unwrap()
    };
    let exact = run(KeypointNoise::default(), 1, "exact.mcap");
    assert_eq!(exact.assessed.0, exact.assessed.1);
    assert_eq!(exact.segments.len(), 6);
    for s in &exact.segments {
        let (got, want) = (s.delta_r_deg.unwrap(), s.delta_r_true_deg.unwrap());
        assert!(
            ((got - want) / want).abs() < 1e-6,
            "hour {} {}: δr {got} vs true {want}",
            s.hour,
            s.phase
        );
    }
    // The paper's claim near the singularity: the same keypoint noise moves δr more than δl.
    let (mut dr, mut dl) = (0.0, 0.0);
    for seed in 2..5 {
        let noisy = run(
            KeypointNoise {
                pixel_sigma: 2.0,
                depth_sigma_m: 0.0,
            },
            seed,
            "noisy.mcap",
        );
        for (a, b) in exact.segments.iter().zip(&noisy.segments) {
            dr += (a.delta_r_deg.unwrap() - b.delta_r_deg.unwrap()).abs();
            dl += (a.delta_l_deg.unwrap() - b.delta_l_deg.unwrap()).abs();
        }
    }
    println!("configuration 1, 2 px: summed |Δδr| {dr:.2}°, |Δδl| {dl:.2}°");
    assert!(dr > 1.5 * dl, "δr moved {dr:.2}°, δl {dl:.2}°");
}

/// With the mobility weighting and exact keypoints, d/r_M at a stroke's start is 0.1/r of the
/// mobility ellipsoid at the true configuration (recomputed here with the general weighted
/// ellipsoid from the chain's M), and it tracks the true inertia-weighted joint motion
/// ‖Δq‖_M of the stroke within 10 % on average (the paper's δr ≈ ‖Δq‖, in the M-norm).
#[test]
fn exact_keypoints_give_the_true_mobility_delta() {
    use manipulens::kinematics::anthropometry::{Segment, Sex, Subject};
    use manipulens::kinematics::chain::builtin::{human_arm, ArmLengths, HumanArm};
    use manipulens::kinematics::Side;
    use manipulens::manipulability::{Ellipsoid, Tolerance, Weighting};
    use nalgebra::{DMatrix, Vector3};

    let (bag, truth) = sample();
    let dir = tempfile::tempdir().unwrap();
    let subject = Subject::new(Some(70.0), None, Sex::Male).unwrap();
    let run = run_capture(
        &bag,
        &truth,
        KeypointChoice::Truth {
            noise: KeypointNoise::default(),
            seed: 1,
            lift: false,
        },
        ArmModelKind::Reduced,
        Some(&subject),
        &dir.path().join("mobility.mcap"),
    )
    .unwrap();
    let gt: serde_json::Value = serde_json::from_slice(
        &std::fs::read(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sample/dev_D1_c2_h369.gt.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let (mut err, mut total) = (0.0, 0.0);
    for (i, (s, t)) in run.segments.iter().zip(&truth.segments).enumerate() {
        let m = s.mobility.as_ref().unwrap();
        let (q0, _) = t.q_start_end_rad.unwrap();
        let k = &truth.keypoints[t.start_frame as usize];
        let d = |a: [f64; 3], b: [f64; 3]| (Vector3::from(a) - Vector3::from(b)).norm();
        let lengths = ArmLengths {
            upper_arm: d(k[2].unwrap(), k[3].unwrap()),
            forearm: d(k[3].unwrap(), k[4].unwrap()),
            hand: subject.segment_length(Segment::Hand),
        };
        let chain = human_arm(HumanArm::Four, Side::Right, lengths, Some(subject)).unwrap();
        let q = [q0[0], q0[1], 0.0, q0[3]];
        let state = chain.state(&q).unwrap();
        let full = chain.mass_matrix(&state).unwrap().to_dmatrix();
        let keep = [0, 1, 3];
        let m3 = DMatrix::from_fn(3, 3, |r, c| full[(keep[r], keep[c])]);
        let j4 = chain.position_jacobian(&q).unwrap();
        let j = DMatrix::from_fn(3, 3, |r, c| j4[(r, keep[c])]);
        let e =
            Ellipsoid::from_jacobian(&j, &Weighting::mobility(&m3).unwrap(), Tolerance::default())
                .unwrap();
        // The stroke's direction in B, as the ground truth gives it.
        let nu: Vec<f64> = gt["segments"][i]["nu_B"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let want = 0.1 / e.radius(&nu).unwrap();
        let got = m.delta_r.unwrap();
        assert!(
            ((got - want) / want).abs() < 1e-6,
            "hour {} {}: d/r_M {got} vs {want}",
            s.hour,
            s.phase
        );
        err += (got - m.dq_true.unwrap()).abs();
        total += m.dq_true.unwrap();
    }
    assert!(err < 0.1 * total, "mean |d/r_M − ‖Δq‖_M| {err} of {total}");
}
