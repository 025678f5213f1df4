//! OpenPose JSON from captures: `assess --write-json` writes the subject's keypoints of every
//! frame in OpenPose's format, `pose` does the same from the pose model alone, and replaying the
//! files with `--keypoints-json --ignore-3d` reproduces every logged number of the assessment
//! (the files hold exactly what the arm stage used).

use std::path::Path;
use std::process::Command;

use crate::common::{manipulens_ok as run, SAMPLE};

/// `/arm/right/assessment` messages by log time.
fn arm_messages(path: &Path) -> Vec<(u64, serde_json::Value)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/arm/right/assessment")
        .map(|m| (m.log_time, serde_json::from_slice(&m.data).unwrap()))
        .collect()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn written_keypoints_replay_to_the_same_assessment() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n);
    let (a, b, kp) = (d("a.mcap"), d("b.mcap"), d("json"));
    let common = ["--frames", "0:30", "--images", "none", "--model", "arm7"];
    let mut args = vec!["assess", SAMPLE, "-o", a.to_str().unwrap()];
    args.extend_from_slice(&common);
    args.extend_from_slice(&["--write-json", kp.to_str().unwrap()]);
    run(&args);

    // One file per frame of the range, named after the capture and the frame.
    let mut names: Vec<String> = std::fs::read_dir(&kp)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names.len(), 30);
    assert_eq!(names[0], "dev_D1_c2_h369_000000000000_keypoints.json");
    assert_eq!(names[29], "dev_D1_c2_h369_000000000029_keypoints.json");

    // The 3-D keypoints are the logged joints (metres, colour camera frame), to f32 rounding.
    let logged = arm_messages(&a);
    let assessed: Vec<_> = logged
        .iter()
        .filter(|(_, m)| m["status"] == "assessed")
        .collect();
    assert!(assessed.len() >= 25, "{} assessed", assessed.len());
    for (_, m) in &assessed {
        let frame = m["frame"].as_u64().unwrap();
        let f = json(&kp.join(format!("dev_D1_c2_h369_{frame:012}_keypoints.json")));
        let person = &f["people"][0];
        let k3 = person["pose_keypoints_3d"].as_array().unwrap();
        assert_eq!(k3.len(), 25 * 4);
        for (joint, slot) in [("shoulder", 2), ("elbow", 3), ("wrist", 4)] {
            let want = m[format!("{joint}_camera_m")].as_array().unwrap();
            for c in 0..3 {
                let got = k3[4 * slot + c].as_f64().unwrap();
                let w = want[c].as_f64().unwrap();
                assert!(
                    (got - w).abs() < 1e-6,
                    "frame {frame} {joint}: {got} vs {w}"
                );
            }
            assert_eq!(k3[4 * slot + 3].as_f64(), Some(1.0));
        }
        // The hand landmarks the 7-DoF arm used travel in OpenPose's hand array.
        assert_eq!(
            person["hand_right_keypoints_2d"].as_array().unwrap().len(),
            21 * 3
        );
    }

    // Replayed from the files' 2-D keypoints: every field of every message is the same.
    let mut args = vec!["assess", SAMPLE, "-o", b.to_str().unwrap()];
    args.extend_from_slice(&common);
    args.extend_from_slice(&["--keypoints-json", kp.to_str().unwrap(), "--ignore-3d"]);
    run(&args);
    let replayed = arm_messages(&b);
    assert_eq!(logged.len(), replayed.len());
    for ((ta, ma), (tb, mb)) in logged.iter().zip(&replayed) {
        assert_eq!(ta, tb);
        assert_eq!(ma, mb, "frame {}", ma["frame"]);
    }

    // `pose` on the capture writes the pose model's own 2-D keypoints: the same as assess's.
    let pose_dir = d("pose");
    run(&[
        "pose",
        SAMPLE,
        "--frames",
        "0:30",
        "-o",
        pose_dir.to_str().unwrap(),
    ]);
    for frame in [0u64, 14, 29] {
        let name = format!("dev_D1_c2_h369_{frame:012}_keypoints.json");
        let p = json(&pose_dir.join(&name));
        let w = json(&kp.join(&name));
        assert_eq!(
            p["people"][0]["pose_keypoints_2d"], w["people"][0]["pose_keypoints_2d"],
            "{name}"
        );
        assert_eq!(p["people"][0]["pose_keypoints_3d"], serde_json::json!([]));
    }
}

#[test]
fn frames_is_for_captures_and_ignore_3d_needs_keypoints_json() {
    let dir = tempfile::tempdir().unwrap();
    let photo = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/photos");
    let o = Command::new(env!("CARGO_BIN_EXE_manipulens"))
        .args(["pose", photo, "--frames", "0:3", "-o"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--frames is for captures"));
    let o = Command::new(env!("CARGO_BIN_EXE_manipulens"))
        .args(["assess", SAMPLE, "--ignore-3d", "-o"])
        .arg(dir.path().join("x.mcap"))
        .output()
        .unwrap();
    assert!(!o.status.success());
}
