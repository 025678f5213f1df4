//! `manipulens::synth`: protocols and IK against the commanded paths, ground-truth keypoints
//! against the assessment's own angle extraction, and the written captures (bag and image
//! folder) read back through `manipulens::source` against the ground truth.

use manipulens::camera::{deproject_pixel_to_point, transform_point_to_point};
use manipulens::kinematics::Side;
use manipulens::source;
use manipulens::source::realsense_writer::RealSenseBagWriter;
use manipulens::synth::gt::{angles_from_keypoints, keypoints_color};
use manipulens::synth::protocol::{self, minimum_jerk, solve_ik};
use manipulens::synth::{
    self, BodyDims, Degradations, FolderSink, GroundTruth, IkModel, Phase, Protocol, Rig,
    StartConfig, SynthOptions, LEFT_ARM_REST,
};
use nalgebra::Vector3;
use sha2::{Digest, Sha256};

fn small_opts(noise: bool) -> SynthOptions {
    SynthOptions {
        width: 160,
        height: 120,
        tilt_deg: 6.0,
        yaw_deg: -4.0,
        roll_deg: 1.5,
        degradations: if noise {
            Degradations::realsense()
        } else {
            Degradations::none()
        },
        seed: 11,
        ..SynthOptions::default()
    }
}

/// The commanded clock direction, written out independently of the library.
fn clock(h: f64) -> Vector3<f64> {
    let a = (30.0 * h).to_radians();
    Vector3::new(a.cos(), -a.sin(), 0.0)
}

#[test]
fn hand_follows_the_commanded_minimum_jerk_path() {
    let dims = BodyDims::from_height(1.75);
    let arm = dims.arm(Side::Right);
    for cfg in [StartConfig::One, StartConfig::Two] {
        for ik in [IkModel::Reduced, IkModel::Full] {
            let motion = protocol::plan(&Protocol::paper(vec![cfg], ik), &arm, 30).expect("plan");
            // 7 hours × (15 hold + 30 out + 15 hold + 30 back).
            assert_eq!(motion.frames.len(), 7 * 90);
            assert_eq!(motion.segments.len(), 14);
            let q0 = cfg.q();
            let w0 = arm.forward(&q0).1;
            for seg in motion.segments.iter().filter(|s| s.phase == Phase::Out) {
                let nu = clock(seg.hour);
                for (k, f) in motion.frames[seg.start_frame..=seg.end_frame]
                    .iter()
                    .enumerate()
                {
                    let tau = k as f64 / 30.0;
                    let s = 10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5);
                    let want = w0 + nu * (0.1 * s);
                    let got = arm.forward(&f.q_right).1;
                    assert!(
                        (got - want).norm() < 1e-6,
                        "{cfg:?} {ik:?} hour {} frame {k}: {:.3e} m off",
                        seg.hour,
                        (got - want).norm()
                    );
                    if ik == IkModel::Reduced {
                        assert_eq!(f.q_right[2], q0[2], "reduced IK moved q3");
                    }
                }
                let end = arm.forward(&motion.frames[seg.end_frame].q_right).1;
                assert!(
                    ((end - w0).norm() - 0.1).abs() < 1e-9,
                    "stroke is not 10 cm"
                );
            }
            // Every return stroke ends exactly at the start configuration.
            for seg in motion.segments.iter().filter(|s| s.phase == Phase::Back) {
                assert_eq!(motion.frames[seg.end_frame].q_right, q0);
            }
        }
    }
}

#[test]
fn full_ik_takes_the_minimum_norm_step() {
    let dims = BodyDims::from_height(1.75);
    let arm = dims.arm(Side::Right);
    let q0 = StartConfig::Two.q();
    let w0 = arm.forward(&q0).1;
    for h in [3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0] {
        let target = w0 + clock(h) * (0.1 * minimum_jerk(1.0 / 30.0));
        let (qr, er) = solve_ik(&arm, IkModel::Reduced, &q0, &target);
        let (qf, ef) = solve_ik(&arm, IkModel::Full, &q0, &target);
        assert!(er < 1e-12 && ef < 1e-12);
        let norm = |q: &[f64; 4]| (0..4).map(|i| (q[i] - q0[i]).powi(2)).sum::<f64>().sqrt();
        // The reduced solution also solves the 4-joint problem, so the minimum-norm one is
        // never longer; sideways (hours 3, 9) it uses q3 and is strictly shorter, towards the
        // body (hour 6) q3 does not help and both coincide.
        assert!(
            norm(&qf) <= norm(&qr) * (1.0 + 1e-9),
            "hour {h}: {} vs {}",
            norm(&qf),
            norm(&qr)
        );
        if h == 3.0 || h == 9.0 {
            assert!(
                norm(&qf) < norm(&qr) * 0.999,
                "hour {h}: {} vs {}",
                norm(&qf),
                norm(&qr)
            );
            assert!((qf[2] - q0[2]).abs() > 1e-6, "full IK left q3 alone");
        }
    }
}

#[test]
fn true_keypoints_give_back_the_true_angles() {
    let opts = small_opts(false);
    let rig = Rig::new(&opts);
    let dims = BodyDims::from_height(opts.subject_height);
    let up = rig.up_color();
    let arm = dims.arm(Side::Right);
    let protocol = Protocol::paper(vec![StartConfig::One, StartConfig::Two], IkModel::Full);
    let motion = protocol::plan(&protocol, &arm, 30).expect("plan");
    for (i, f) in motion.frames.iter().enumerate().step_by(7) {
        let k = keypoints_color(&rig, &dims, &f.q_right, &LEFT_ARM_REST);
        let a = angles_from_keypoints(&k, &up, Side::Right).expect("right angles");
        for j in 0..4 {
            assert!(
                (a.q[j] - f.q_right[j]).abs() < 1e-9,
                "frame {i} q{}: {} vs {}",
                j + 1,
                a.q[j],
                f.q_right[j]
            );
        }
        let l = angles_from_keypoints(&k, &up, Side::Left).expect("left angles");
        for (j, (got, want)) in l.q.iter().zip(LEFT_ARM_REST).enumerate() {
            assert!((got - want).abs() < 1e-9, "left q{}", j + 1);
        }
    }
}

#[test]
fn csv_protocol_interpolates_and_rejects_bad_rows() {
    let p =
        Protocol::parse_csv("t_s,q1,q2,q3,q4\n0,0,0,0,10\n# mid\n1,10,20,30,50\n").expect("csv");
    let arm = BodyDims::from_height(1.7).arm(Side::Right);
    let m = protocol::plan(&p, &arm, 10).expect("plan");
    assert_eq!(m.frames.len(), 11);
    let mid = m.frames[5].q_right.map(f64::to_degrees);
    for (got, want) in mid.iter().zip([5.0, 10.0, 15.0, 30.0]) {
        assert!((got - want).abs() < 1e-9, "{mid:?}");
    }
    assert!(Protocol::parse_csv("0,1,2,3\n").is_err());
    assert!(Protocol::parse_csv("1,0,0,0,0\n0,0,0,0,0\n").is_err());
    assert!(Protocol::parse_csv("# nothing\n").is_err());
}

fn hash(b: &[u8]) -> String {
    Sha256::digest(b)
        .iter()
        .map(|x| format!("{x:02x}"))
        .collect()
}

fn short_protocol() -> Protocol {
    let mut p = Protocol::paper(vec![StartConfig::Two], IkModel::Reduced);
    if let Protocol::Paper { hours, .. } = &mut p {
        *hours = vec![3.0];
    }
    p
}

#[test]
fn bag_round_trips_through_the_source_reader() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = dir.path().join("s.bag");
    let opts = SynthOptions {
        max_frames: Some(24),
        wrist: false,
        ..small_opts(true)
    };
    let rig = Rig::new(&opts);
    let mut w = RealSenseBagWriter::create(&bag, rig.bag_spec(&opts)).expect("create");
    let gt = synth::render_capture(&short_protocol(), &opts, &mut w).expect("render");
    w.finish().expect("finish");
    assert_eq!(gt.n_frames, 24);
    let mut src = source::open(&bag).expect("open synth bag");
    let cal = src.calibration().clone();
    assert_eq!(cal.color, gt.camera.color_intrinsics);
    assert_eq!(cal.depth, gt.camera.depth_intrinsics);
    assert_eq!(
        cal.depth_to_color.rotation,
        gt.camera.depth_to_color.rotation_col_major
    );
    assert_eq!(
        cal.depth_to_color.translation,
        gt.camera.depth_to_color.translation
    );
    let mut n = 0;
    let mut accel = Vec::new();
    while let Some(f) = src.next_frame().expect("frame") {
        let g = &gt.frames[n];
        assert_eq!(f.color_timestamp_ms, g.timestamp_ms);
        assert_eq!(f.depth_timestamp_ms, g.timestamp_ms);
        assert_eq!(f.color_frame_number, u64::from(g.color_frame_number));
        assert_eq!(f.depth_frame_number, u64::from(g.depth_frame_number));
        assert_eq!(hash(&f.color.data), g.color_sha256, "colour frame {n}");
        assert_eq!(
            hash(&f.depth.to_le_bytes()),
            g.depth_sha256,
            "depth frame {n}"
        );
        assert_eq!(f.depth.scale, 0.001);
        accel.extend(f.accel.iter().map(|s| s.xyz));
        n += 1;
    }
    assert_eq!(n, 24);
    // Accelerometer: gravity in the depth camera's axes (noisy, so compare the mean).
    assert!(accel.len() >= 70, "{} accel samples", accel.len());
    let mean: Vec<f64> = (0..3)
        .map(|k| accel.iter().map(|v| f64::from(v[k])).sum::<f64>() / accel.len() as f64)
        .collect();
    for k in 0..3 {
        assert!(
            (mean[k] - gt.gravity.accel_expected_mps2[k]).abs() < 0.01,
            "{mean:?} vs {:?}",
            gt.gravity.accel_expected_mps2
        );
    }
    // A tilted camera sees gravity tilted: the noise-free up vector is not −y.
    assert!(
        gt.gravity.up_color[2].abs() > 0.05,
        "{:?}",
        gt.gravity.up_color
    );
}

#[test]
fn written_calibration_describes_the_rendered_depth() {
    // Deproject wall pixels with the camera module (not the renderer's ray math), move them to
    // the colour frame with the written extrinsic and to the world with the ground-truth pose:
    // they must lie on the back wall plane x_W = −1.2 m.
    let opts = small_opts(false);
    let rig = Rig::new(&opts);
    let dims = BodyDims::from_height(opts.subject_height);
    let q = StartConfig::Two.q();
    let pair = synth::render_pair(&rig, &dims, &q, &LEFT_ARM_REST, &Degradations::none(), 0);
    let di = rig.depth.intrinsics;
    let r_wc = rig.color.rotation;
    let mut checked = 0;
    for (x, y) in [(3u32, 3u32), (150, 5), (8, 60), (155, 50)] {
        let raw = pair.depth[(y * di.width + x) as usize];
        assert!(raw > 0, "no depth at ({x}, {y})");
        let p_d = deproject_pixel_to_point(&di, [x as f32, y as f32], f32::from(raw) * 0.001);
        let p_c = transform_point_to_point(&rig.depth_to_color, p_d);
        let p_w = r_wc * Vector3::from(p_c.map(f64::from)) + rig.color.centre;
        assert!((p_w.x + 1.2).abs() < 2e-3, "({x}, {y}) → {p_w:?}");
        checked += 1;
    }
    assert_eq!(checked, 4);
    // And the colour image shows skin at the true right wrist and the face (nose).
    let gt_k = keypoints_color(&rig, &dims, &q, &LEFT_ARM_REST);
    let ci = rig.color.intrinsics;
    for k in [0usize, 4] {
        let [u, v] = rig.color.project(&gt_k[k]);
        let at = ((v.round() as u32 * ci.width + u.round() as u32) * 3) as usize;
        let (r, g, b) = (pair.color[at], pair.color[at + 1], pair.color[at + 2]);
        assert!(
            r > g && g > b && r > 120,
            "keypoint {k} at ({u:.1}, {v:.1}) is ({r}, {g}, {b})"
        );
    }
}

#[test]
fn capture_is_deterministic_for_a_seed() {
    let dims = BodyDims::from_height(1.75);
    let opts = small_opts(true);
    let rig = Rig::new(&opts);
    let q = StartConfig::One.q();
    let d = Degradations::realsense();
    let a = synth::render_pair(&rig, &dims, &q, &LEFT_ARM_REST, &d, 5);
    let b = synth::render_pair(&rig, &dims, &q, &LEFT_ARM_REST, &d, 5);
    let c = synth::render_pair(&rig, &dims, &q, &LEFT_ARM_REST, &d, 6);
    let clean = synth::render_pair(&rig, &dims, &q, &LEFT_ARM_REST, &Degradations::none(), 5);
    assert_eq!(a, b);
    assert_ne!(a.color, c.color);
    assert_ne!(a.depth, c.depth);
    // Degradations invalidate some depth and perturb the rest.
    let holes = |p: &synth::FramePair| p.depth.iter().filter(|&&v| v == 0).count();
    assert!(
        holes(&a) > holes(&clean) + 50,
        "{} vs {}",
        holes(&a),
        holes(&clean)
    );
    let changed = a
        .depth
        .iter()
        .zip(&clean.depth)
        .filter(|(x, y)| x != y)
        .count();
    assert!(changed > a.depth.len() / 4);
}

#[test]
fn image_folder_round_trips_through_the_source_reader() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("cap");
    let opts = SynthOptions {
        max_frames: Some(5),
        wrist: false,
        ..small_opts(false)
    };
    let rig = Rig::new(&opts);
    let mut sink = FolderSink::create(&out, &rig).expect("folder");
    let gt: GroundTruth =
        synth::render_capture(&short_protocol(), &opts, &mut sink).expect("render");
    sink.finish().expect("finish");
    let mut src = source::open(&out).expect("open folder");
    assert_eq!(src.calibration().color, gt.camera.color_intrinsics);
    let mut n = 0;
    while let Some(f) = src.next_frame().expect("frame") {
        assert_eq!(hash(&f.color.data), gt.frames[n].color_sha256);
        assert_eq!(hash(&f.depth.to_le_bytes()), gt.frames[n].depth_sha256);
        assert_eq!(f.color_timestamp_ms, gt.frames[n].timestamp_ms);
        n += 1;
    }
    assert_eq!(n, 5);
}

#[test]
fn written_extrinsic_is_the_intended_rotation() {
    // The quaternion written to the bag must describe R itself (not Rᵀ): read back through the
    // SDK's formula it matches the rig's f64 rotation to f32 precision.
    let rig = Rig::new(&SynthOptions::default());
    let back = rig.depth_to_color.rotation_row_major();
    let want = rig.depth_to_color_rotation;
    let off = want - want.transpose();
    assert!(off.amax() > 1e-3, "test needs a non-symmetric rotation");
    for i in 0..3 {
        for j in 0..3 {
            assert!(
                (f64::from(back[i][j]) - want[(i, j)]).abs() < 1e-6,
                "R[{i}][{j}]: {} vs {}",
                back[i][j],
                want[(i, j)]
            );
        }
    }
    for (got, want) in rig
        .depth_to_color
        .translation
        .iter()
        .zip(rig.depth_to_color_translation)
    {
        assert!((f64::from(*got) - want).abs() < 1e-7);
    }
}

#[test]
fn cli_writes_the_same_bag_for_the_same_seed() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = |name: &str, seed: &str| {
        let out = dir.path().join(name);
        let st = std::process::Command::new(env!("CARGO_BIN_EXE_manipulens"))
            .args(["synth", "--config", "1", "--hours", "6", "--frames", "6"])
            .args([
                "--width",
                "96",
                "--height",
                "72",
                "--noise",
                "realsense",
                "--seed",
                seed,
            ])
            .arg("-o")
            .arg(&out)
            .output()
            .expect("run manipulens synth");
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        let gt: serde_json::Value = serde_json::from_slice(
            &std::fs::read(GroundTruth::path_for(&out)).expect("gt written"),
        )
        .expect("gt json");
        assert_eq!(gt["n_frames"], 6);
        assert_eq!(
            gt["frames"][0]["keypoints_2d_color_px"]
                .as_object()
                .map(|m| m.len()),
            Some(25)
        );
        assert!(gt["frames"][0]["keypoints_2d_color_px"]["RWrist"].is_array());
        std::fs::read(&out).expect("bag written")
    };
    let a = run("a.bag", "5");
    let b = run("b.bag", "5");
    let c = run("c.bag", "6");
    assert!(a == b, "same seed, different bags");
    assert!(a != c, "different seeds, same bag");
}
