//! `assess --keypoints-json` with the ground truth's 3-D joint centres written as OpenPose JSON
//! (`pose_keypoints_3d`, metres in the colour camera frame): lifting is skipped, so the joint
//! angles must equal the ground truth and r, l at each stroke's start must equal the ground
//! truth's own reference evaluation of the paper's equations (written by the generator of the
//! mannequin set, not by manipulens).

use std::collections::BTreeMap;
use std::process::Command;

use manipulens::pose::openpose_json::{file_name, write_frame, JsonPerson, Keypoint3d};
use manipulens::pose::{Body25, Keypoint, BODY25_LEN, BODY25_NAMES};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/sample/");

#[test]
fn ground_truth_3d_keypoints_reproduce_angles_and_reference_metrics() {
    let gt: serde_json::Value =
        serde_json::from_slice(&std::fs::read(format!("{DIR}dev_D1_c2_h369.gt.json")).unwrap())
            .unwrap();
    let tmp = std::env::temp_dir().join(format!("manipulens-given3d-{}", std::process::id()));
    let json_dir = tmp.join("keypoints");
    std::fs::create_dir_all(&json_dir).unwrap();
    let frames = gt["frames"].as_array().unwrap();
    for f in frames {
        let mut body = Body25::default();
        let mut k3 = [Keypoint3d::default(); BODY25_LEN];
        for (i, name) in BODY25_NAMES.iter().enumerate() {
            if let (Some(p2), Some(p3)) = (
                f["keypoints_2d_color_px"][*name].as_array(),
                f["keypoints_3d_color_m"][*name].as_array(),
            ) {
                let v = |a: &Vec<serde_json::Value>, k: usize| a[k].as_f64().unwrap() as f32;
                body.keypoints[i] = Keypoint::new(v(p2, 0), v(p2, 1), 1.0);
                k3[i] = Keypoint3d {
                    x: v(p3, 0),
                    y: v(p3, 1),
                    z: v(p3, 2),
                    confidence: 1.0,
                };
            }
        }
        let stem = format!("frame_{:06}", f["index"].as_u64().unwrap());
        write_frame(
            &json_dir.join(file_name(&stem)),
            &[JsonPerson {
                person_id: 0,
                body,
                keypoints_3d: Some(k3),
                hands: Default::default(),
            }],
        )
        .unwrap();
    }
    let up: Vec<String> = gt["gravity"]["up_color"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.to_string())
        .collect();
    let out = tmp.join("given.mcap");
    let hours = "3,4,5,6,7,8,9,12";
    let o = Command::new(env!("CARGO_BIN_EXE_manipulens"))
        .arg("assess")
        .arg(format!("{DIR}dev_D1_c2_h369.bag"))
        .args([
            "--keypoints-json",
            json_dir.to_str().unwrap(),
            "--world-up",
            &up.join(","),
            "--lengths",
            "frame",
        ])
        .args([
            "--images",
            "none",
            "--hours",
            hours,
            "-o",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let bytes = std::fs::read(&out).unwrap();
    let mut rec: BTreeMap<u64, serde_json::Value> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/arm/right/assessment" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            assert_eq!(v["status"], "assessed", "{v}");
            assert_eq!(v["elbow_depth"], "given");
            rec.insert(v["frame"].as_u64().unwrap(), v);
        }
    }
    assert_eq!(rec.len(), frames.len());
    let mut worst = 0.0_f64;
    for f in frames {
        let v = &rec[&f["index"].as_u64().unwrap()];
        for k in [0usize, 1, 3] {
            let truth = f["q_right_rad"][k].as_f64().unwrap().to_degrees();
            let got = v[format!("q{}_deg", k + 1)].as_f64().unwrap();
            worst = worst.max((got - truth).abs());
        }
    }
    // The ground truth stores keypoints with 7 decimals (0.1 µm): far below 0.01°.
    eprintln!("worst joint-angle error vs ground truth: {worst:.2e}°");
    assert!(worst < 0.01, "worst joint-angle error {worst}°");
    let mut worst_rel = 0.0_f64;
    for s in gt["segments"].as_array().unwrap() {
        let v = &rec[&s["start_frame"].as_u64().unwrap()];
        let h = s["direction_hour"].as_u64().unwrap();
        let reference = &s["reference_reduced"];
        for (ours, theirs) in [(format!("r_h{h}"), "r"), (format!("l_h{h}"), "l")] {
            let (a, b) = (
                v[&ours].as_f64().unwrap(),
                reference[theirs].as_f64().unwrap(),
            );
            worst_rel = worst_rel.max(((a - b) / b).abs());
            // 7-decimal keypoints → ~1e-6 relative in lengths and angles.
            assert!(
                ((a - b) / b).abs() < 2e-5,
                "segment {s}: {ours} = {a} vs reference {b}"
            );
        }
    }
    eprintln!("worst relative r/l difference vs the reference: {worst_rel:.2e}");
    let _ = std::fs::remove_dir_all(&tmp);
}
