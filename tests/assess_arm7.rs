//! The 7-DoF arm end to end: `synth --wrist` ground truth inverts to its own q1…q7 through the
//! kinematics (the renderer's hand and the documented conventions agree), and `assess --model
//! arm7` logs q5…q7 with their flags, the hand length and a Jacobian equal to the shipped
//! chain's at the logged angles; the other models' messages carry none of it.

use std::path::{Path, PathBuf};

use manipulens::kinematics::chain::builtin::{human_arm, ArmLengths, HumanArm};
use manipulens::kinematics::{ArmAngles, BodyPoints, HandLandmarks, Side, TorsoFrame, WristAngles};
use manipulens::record::field;

use crate::common::manipulens_ok as run;
use nalgebra::Vector3;
use serde_json::Value;

fn tmp(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("assess_arm7_{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn v3(v: &Value) -> Vector3<f64> {
    Vector3::new(
        v[0].as_f64().unwrap(),
        v[1].as_f64().unwrap(),
        v[2].as_f64().unwrap(),
    )
}

fn arm_messages(path: &Path) -> Vec<Value> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == "/arm/right/assessment")
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect()
}

/// A small `--wrist` capture (rendered once per test that needs it).
fn capture(dir: &Path, extra: &[&str]) -> PathBuf {
    let bag = dir.join("w.bag");
    let mut args = vec![
        "synth",
        "-o",
        bag.to_str().unwrap(),
        "--config",
        "2",
        "--width",
        "320",
        "--height",
        "240",
        "--frames",
        "8",
        "--wrist",
    ];
    args.extend_from_slice(extra);
    run(&args);
    bag
}

/// The ground truth's joint centres and hand landmarks give back its q1…q7 (1e-9 rad), through
/// the same torso frame and angle code `assess` uses.
#[test]
fn synth_wrist_ground_truth_inverts_to_its_angles() {
    let dir = tmp("gt");
    let bag = capture(&dir, &["--tilt", "8", "--yaw", "-5"]);
    let gt: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("w.bag.gt.json")).unwrap()).unwrap();
    let up = v3(&gt["gravity"]["up_color"]);
    let frames = gt["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 8);
    for f in frames {
        let k = &f["keypoints_3d_color_m"];
        let p = |n: &str| Some(v3(&k[n]));
        let points = BodyPoints {
            neck: p("Neck"),
            mid_hip: p("MidHip"),
            r_shoulder: p("RShoulder"),
            r_elbow: p("RElbow"),
            r_wrist: p("RWrist"),
            l_shoulder: p("LShoulder"),
            l_elbow: p("LElbow"),
            l_wrist: p("LWrist"),
        };
        let torso = TorsoFrame::new(&points, Side::Right, &up).unwrap();
        let b = |v: Vector3<f64>| torso.to_torso(&v);
        let (s, e, w) = (
            b(p("RShoulder").unwrap()),
            b(p("RElbow").unwrap()),
            b(p("RWrist").unwrap()),
        );
        let arm = ArmAngles::from_keypoints(&s, &e, &w, Side::Right, None).unwrap();
        let q = f["q_right_rad"].as_array().unwrap();
        for (i, (got, want)) in arm.q.iter().zip(q).enumerate() {
            assert!((got - want.as_f64().unwrap()).abs() < 1e-9, "q{}", i + 1);
        }
        let h = &f["hand_right_3d_color_m"];
        let lm = HandLandmarks {
            index: Some(b(v3(&h["index"]))),
            pinky: Some(b(v3(&h["pinky"]))),
            thumb: Some(b(v3(&h["thumb"]))),
        };
        let wa = WristAngles::from_landmarks(Side::Right, &arm.q, &w, &lm, None);
        assert_eq!(wa.hold, None);
        let qw = f["q_right_wrist_rad"].as_array().unwrap();
        for (i, (got, want)) in wa.q.iter().zip(qw).enumerate() {
            assert!(
                (got - want.as_f64().unwrap()).abs() < 1e-9,
                "q{}: {got} vs {want}",
                i + 5
            );
        }
        // The hand centre is the chain's end point at the true angles.
        let chain = human_arm(
            HumanArm::Seven,
            Side::Right,
            ArmLengths {
                upper_arm: (e - s).norm(),
                forearm: (w - e).norm(),
                hand: gt["subject"]["height"].as_f64().unwrap() * 0.0862 / 1.741,
            },
            None,
        )
        .unwrap();
        let all: Vec<f64> = q.iter().chain(qw).map(|v| v.as_f64().unwrap()).collect();
        let end = chain.state(&all).unwrap().end_position();
        assert!((end - (b(v3(&h["centre"])) - s)).norm() < 1e-9);
    }
    drop(bag);
}

/// `assess --model arm7` on the capture: every assessed frame logs q5…q7, their flags, the hand
/// length and its source, and a 3×7 Jacobian equal to the chain's at the logged angles and
/// lengths; `--subject-height` gives the hand from the stature; `--model full` logs none of it.
#[test]
fn assess_arm7_logs_the_wrist_and_the_chains_jacobian() {
    let dir = tmp("assess");
    let bag = capture(&dir, &[]);
    let bag_s = bag.to_str().unwrap();
    let log7 = dir.join("arm7.mcap");
    let log4 = dir.join("full.mcap");
    let logh = dir.join("arm7_height.mcap");
    let common = ["--images", "none", "--threads", "2"];
    for (log, extra) in [
        (&log7, vec!["--model", "arm7"]),
        (&log4, vec!["--model", "full"]),
        (&logh, vec!["--model", "arm7", "--subject-height", "1.75"]),
    ] {
        let mut args = vec!["assess", bag_s, "-o", log.to_str().unwrap()];
        args.extend(extra);
        args.extend(common);
        run(&args);
    }
    let msgs = arm_messages(&log7);
    let assessed: Vec<&Value> = msgs.iter().filter(|m| m["status"] == "assessed").collect();
    assert!(
        assessed.len() >= 6,
        "{} of {} assessed",
        assessed.len(),
        msgs.len()
    );
    let mut computed = 0;
    for m in &assessed {
        assert_eq!(m[field::MODEL], "arm7");
        let q: Vec<f64> = (1..=7)
            .map(|i| m[field::q_rad(i)].as_f64().expect("q1…q7 logged"))
            .collect();
        for i in 5..=7 {
            assert!(m[field::q_undefined(i)].is_boolean());
            let deg = m[field::q_deg(i)].as_f64().unwrap();
            assert!((deg - q[i - 1].to_degrees()).abs() < 1e-9);
        }
        let hand = m[field::HAND_M].as_f64().unwrap();
        assert!(["measured", "default"].contains(&m[field::HAND_SOURCE].as_str().unwrap()));
        if m.get(field::WRIST_HOLD).is_none() {
            computed += 1;
            assert!(m[field::joint_camera_m("index")].is_array());
        }
        let chain = human_arm(
            HumanArm::Seven,
            Side::Right,
            ArmLengths {
                upper_arm: m[field::UPPER_ARM_M].as_f64().unwrap(),
                forearm: m[field::FOREARM_M].as_f64().unwrap(),
                hand,
            },
            None,
        )
        .unwrap();
        let j = chain.state(&q).unwrap().position_jacobian::<7>().unwrap();
        let logged = m[field::JACOBIAN_B].as_array().unwrap();
        assert_eq!(logged.len(), 21);
        for r in 0..3 {
            for c in 0..7 {
                let got = logged[7 * r + c].as_f64().unwrap();
                assert!((got - j[(r, c)]).abs() < 1e-12, "J[{r},{c}]");
            }
        }
    }
    assert!(computed > 0, "the hand landmarks were found in some frame");
    for m in arm_messages(&logh)
        .iter()
        .filter(|m| m["status"] == "assessed")
    {
        assert_eq!(m[field::HAND_SOURCE], "height");
        let want = 0.0862 * 1.75 / 1.741;
        assert!((m[field::HAND_M].as_f64().unwrap() - want).abs() < 1e-12);
    }
    for m in arm_messages(&log4)
        .iter()
        .filter(|m| m["status"] == "assessed")
    {
        assert_eq!(m[field::MODEL], "full");
        assert_eq!(m[field::JACOBIAN_B].as_array().unwrap().len(), 12);
        for name in [
            field::q_rad(5),
            field::HAND_M.into(),
            field::WRIST_HOLD.into(),
        ] {
            assert!(m.get(&name).is_none(), "{name} in a full-model message");
        }
    }
}

/// 2-D keypoints from OpenPose JSON without hand arrays: the 7-DoF arm is still assessed, its
/// q5…q7 held at 0 and flagged `missing_landmark` in every frame (no panic, no failed frame).
#[test]
fn keypoints_without_hands_hold_and_flag_the_wrist() {
    use manipulens::pose::openpose_json::{file_name, write_frame, JsonPerson};
    use manipulens::pose::{Body25, Keypoint, BODY25_NAMES};
    let dir = tmp("nohands");
    let bag = capture(&dir, &[]);
    let gt: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("w.bag.gt.json")).unwrap()).unwrap();
    let json_dir = dir.join("json");
    std::fs::create_dir_all(&json_dir).unwrap();
    for f in gt["frames"].as_array().unwrap() {
        let mut body = Body25::default();
        for (i, name) in BODY25_NAMES.iter().enumerate() {
            let p = &f["keypoints_2d_color_px"][*name];
            body.keypoints[i] = Keypoint::new(
                p[0].as_f64().unwrap() as f32,
                p[1].as_f64().unwrap() as f32,
                1.0,
            );
        }
        let stem = format!("frame_{:06}", f["index"].as_u64().unwrap());
        let person = JsonPerson {
            person_id: 0,
            body,
            keypoints_3d: None,
            hands: Default::default(),
        };
        write_frame(&json_dir.join(file_name(&stem)), &[person]).unwrap();
    }
    let log = dir.join("nohands.mcap");
    run(&[
        "assess",
        bag.to_str().unwrap(),
        "--keypoints-json",
        json_dir.to_str().unwrap(),
        "--model",
        "arm7",
        "--images",
        "none",
        "-o",
        log.to_str().unwrap(),
    ]);
    let msgs = arm_messages(&log);
    assert_eq!(msgs.len(), 8);
    for m in &msgs {
        assert_eq!(m["status"], "assessed", "{m}");
        assert_eq!(m[field::WRIST_HOLD], "missing_landmark");
        for i in 5..=7 {
            assert_eq!(m[field::q_rad(i)].as_f64(), Some(0.0));
            assert_eq!(m[field::q_undefined(i)], true);
        }
        assert!(m.get(field::joint_camera_m("index")).is_none());
        assert_eq!(m[field::HAND_SOURCE], "default");
    }
}
