//! End-to-end `manipulens assess` on the bundled sample: every frame accounted for in the MCAP
//! log, numbers consistent between channels, Foxglove messages decodable, and the log survives
//! a truncated input, SIGINT and SIGKILL.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use foxglove::messages::{
    CameraCalibration, CompressedImage, FrameTransforms, PointCloud, RawImage, SceneUpdate,
};
use foxglove::Decode;

const SAMPLE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/fixtures/sample/dev_D1_c2_h369.bag"
);
const SAMPLE_FRAMES: u64 = 270;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("manipulens-assess-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn assess(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_manipulens"))
        .arg("assess")
        .args(args)
        .output()
        .unwrap()
}

/// Messages by topic: (log time, payload) in file order.
type Log = BTreeMap<String, Vec<(u64, Vec<u8>)>>;

/// All messages of a (possibly unfinished) MCAP file, and whether it is complete.
fn read_log(path: &Path) -> (Log, bool) {
    let bytes = std::fs::read(path).unwrap();
    let mut by_topic = Log::new();
    let mut complete = true;
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .unwrap();
    for m in stream {
        match m {
            Ok(m) => by_topic
                .entry(m.channel.topic.clone())
                .or_default()
                .push((m.log_time, m.data.into_owned())),
            Err(_) => {
                complete = false;
                break;
            }
        }
    }
    (
        by_topic,
        complete && mcap::Summary::read(&bytes).ok().flatten().is_some(),
    )
}

fn json(data: &[u8]) -> serde_json::Value {
    serde_json::from_slice(data).unwrap()
}

/// The `arm_lengths` of the log's `manipulens.end` record.
fn end_arm_lengths(path: &Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let end = summary
        .metadata_indexes
        .iter()
        .find(|m| m.name == "manipulens.end")
        .expect("end record");
    let end = mcap::read::metadata(&bytes, end).unwrap();
    serde_json::from_str(&end.metadata["arm_lengths"]).unwrap()
}

/// The sample capture's ground truth, written by its renderer.
fn sample_truth() -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(SAMPLE.replace(".bag", ".gt.json")).unwrap()).unwrap()
}

/// `assess --frames <range> --json` on the sample into `name`: the summary, and the log read
/// back (which must be complete) with every input frame accounted for in the summary.
fn assess_range(name: &str, range: &str) -> (serde_json::Value, Log) {
    let out = tmp(name);
    let o = assess(&[
        SAMPLE,
        "-o",
        out.to_str().unwrap(),
        "--frames",
        range,
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(summary["frames_in"], SAMPLE_FRAMES);
    let (log, complete) = read_log(&out);
    assert!(complete, "finished file has a summary");
    (summary, log)
}

#[test]
fn every_frame_is_accounted_for_and_channels_agree() {
    let (summary, log) = assess_range("sample.mcap", "0:24");
    let counts = summary["status_counts"].as_object().unwrap();
    assert_eq!(
        counts.values().map(|v| v.as_u64().unwrap()).sum::<u64>(),
        SAMPLE_FRAMES
    );
    assert_eq!(counts["skipped"], SAMPLE_FRAMES - 24);
    assert!(
        counts.get("assessed").and_then(|v| v.as_u64()).unwrap_or(0) >= 20,
        "{counts:?}"
    );
    assert_eq!(summary["world_up_source"], "accelerometer");

    let status = &log["/frame/status"];
    assert_eq!(status.len() as u64, SAMPLE_FRAMES);
    let frames: Vec<u64> = status
        .iter()
        .map(|(_, d)| json(d)["frame"].as_u64().unwrap())
        .collect();
    assert_eq!(frames, (0..SAMPLE_FRAMES).collect::<Vec<_>>());

    // Per-arm records: finite numbers, the paper's bound, δ = d / radius.
    let arm = &log["/arm/right/assessment"];
    let mut assessed_times = Vec::new();
    for (t, d) in arm {
        let v = json(d);
        if v["status"] != "assessed" {
            continue;
        }
        assessed_times.push(*t);
        let (r1, r3) = (
            v["radius_1"].as_f64().unwrap(),
            v["radius_3"].as_f64().unwrap(),
        );
        for h in 3..=9 {
            let l = v[format!("l_h{h}")].as_f64().unwrap();
            let r = v[format!("r_h{h}")].as_f64().unwrap();
            assert!(r3 * (1.0 - 1e-9) <= l && l <= r1 * (1.0 + 1e-9));
            let dl = v[format!("delta_l_h{h}_rad")].as_f64().unwrap();
            assert!((dl - 0.1 / l).abs() < 1e-12 * dl.max(1.0));
            if r > 0.0 {
                let dr = v[format!("delta_r_h{h}_deg")].as_f64().unwrap();
                assert!((dr - (0.1 / r).to_degrees()).abs() < 1e-9 * dr.max(1.0));
            }
        }
    }
    assert!(assessed_times.len() >= 20);
    // The summary's per-direction medians (kept in bounded memory) against the exact median
    // (mean of the two middle values for an even count) of the logged per-frame values.
    let exact_median = |field: &str| {
        let mut v: Vec<f64> = arm
            .iter()
            .map(|(_, d)| json(d))
            .filter(|v| v["status"] == "assessed")
            .map(|v| v[field].as_f64().unwrap())
            .collect();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        0.5 * (v[(n - 1) / 2] + v[n / 2])
    };
    let directions = summary["arms"][0]["directions"].as_array().unwrap();
    assert_eq!(directions.len(), 7);
    for (d, h) in directions.iter().zip(3..=9) {
        assert_eq!(d["label"], format!("h{h}"));
        // Every frame has r > 0 here, so δr's median is over the same frames as the others.
        assert_eq!(d["r_zero_frames"], 0);
        for (key, field) in [
            ("r_median", format!("r_h{h}")),
            ("l_median", format!("l_h{h}")),
            ("delta_r_median_deg", format!("delta_r_h{h}_deg")),
            ("delta_l_median_deg", format!("delta_l_h{h}_deg")),
        ] {
            let (got, exact) = (d[key].as_f64().unwrap(), exact_median(&field));
            assert!(
                (got - exact).abs() <= 1e-4 * exact,
                "{key} of h{h}: summary {got}, logged frames {exact}"
            );
        }
    }
    // The ellipsoid scene at the same timestamps: sphere diameters = 2·rᵢ.
    let scenes: BTreeMap<u64, SceneUpdate> = log["/arm/right/ellipsoid"]
        .iter()
        .map(|(t, d)| (*t, SceneUpdate::decode(&d[..]).unwrap()))
        .collect();
    for (t, d) in arm.iter().filter(|(_, d)| json(d)["status"] == "assessed") {
        let v = json(d);
        let sphere = &scenes[t].entities[0].spheres[0];
        let size = sphere.size.unwrap();
        assert!((size.x - 2.0 * v["radius_1"].as_f64().unwrap()).abs() < 1e-12);
        assert!((size.z - 2.0 * v["radius_3"].as_f64().unwrap()).abs() < 1e-12);
    }
    // Images carry the frame's timestamp and decode as JPEG; frames outside `--frames` are
    // accounted for by their status alone, without images.
    let in_range: Vec<u64> = status
        .iter()
        .filter(|(_, d)| json(d)["status"] != "skipped")
        .map(|s| s.0)
        .collect();
    assert_eq!(in_range.len(), 24);
    for topic in ["/camera/color/image", "/camera/depth/image"] {
        let images = &log[topic];
        assert_eq!(
            images.iter().map(|i| i.0).collect::<Vec<_>>(),
            in_range,
            "{topic}"
        );
    }
    let img = CompressedImage::decode(&log["/camera/color/image"][0].1[..]).unwrap();
    assert_eq!(img.format, "jpeg");
    assert_eq!(&img.data[..2], &[0xFF, 0xD8]);
}

/// A range in the middle of the capture: the frames before it are read without decoding their
/// pixels (all but the pairing look-ahead), yet every frame is accounted for, and the frames in
/// the range are assessed from real pixels (a person found in each) with their images logged.
#[test]
fn a_range_in_the_middle_is_assessed_and_the_rest_accounted_for() {
    let (summary, log) = assess_range("middle.mcap", "200:210");
    assert_eq!(summary["status_counts"]["skipped"], SAMPLE_FRAMES - 10);
    assert_eq!(summary["status_counts"]["assessed"], 10);
    let status: Vec<serde_json::Value> = log["/frame/status"].iter().map(|s| json(&s.1)).collect();
    assert_eq!(status.len() as u64, SAMPLE_FRAMES);
    let mut in_range = Vec::new();
    for ((t, _), s) in log["/frame/status"].iter().zip(&status) {
        let i = s["frame"].as_u64().unwrap();
        if (200..210).contains(&i) {
            assert_eq!(s["status"], "assessed", "frame {i}");
            in_range.push(*t);
        } else {
            assert_eq!(s["status"], "skipped", "frame {i}");
        }
    }
    for topic in ["/camera/color/image", "/camera/depth/image"] {
        let times: Vec<u64> = log[topic].iter().map(|i| i.0).collect();
        assert_eq!(times, in_range, "{topic}");
    }
}

/// The default log holds depth as recorded, in its own frame, and the lifting aligns depth to
/// colour only around the subject; `--depth-image aligned` aligns whole frames. Every number
/// derived from depth must be the same either way (the region alignment is exact there), and
/// the raw image must be the recording's own pixels with the recording's calibration.
#[test]
fn raw_depth_logging_gives_the_same_numbers_as_whole_frame_alignment() {
    let raw_out = tmp("depth_raw.mcap");
    let aligned_out = tmp("depth_aligned.mcap");
    for (out, mode) in [(&raw_out, "raw"), (&aligned_out, "aligned")] {
        let o = assess(&[
            SAMPLE,
            "-o",
            out.to_str().unwrap(),
            "--frames",
            "0:60",
            "--arm",
            "both",
            "--depth-image",
            mode,
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (raw, _) = read_log(&raw_out);
    let (aligned, _) = read_log(&aligned_out);
    let mut assessed = 0;
    for topic in [
        "/arm/right/assessment",
        "/arm/left/assessment",
        "/arm/right/ellipsoid",
        "/body/skeleton",
        "/frame/status",
    ] {
        assert_eq!(raw[topic].len(), aligned[topic].len(), "{topic}");
        for (a, b) in raw[topic].iter().zip(&aligned[topic]) {
            assert_eq!(a, b, "{topic} differs at t = {}", a.0);
            if topic == "/arm/right/assessment" && json(&a.1)["status"] == "assessed" {
                assessed += 1;
            }
        }
    }
    assert!(assessed >= 40, "only {assessed} frames assessed");

    // Raw: the recording's depth pixels (1 mm units), frame camera_depth, its calibration and
    // the depth → colour extrinsic as the camera_color → camera_depth transform.
    let mut src = manipulens::source::open(Path::new(SAMPLE)).unwrap();
    let calib = src.calibration().clone();
    let first = src.next_frame().unwrap().unwrap();
    let img = RawImage::decode(&raw["/camera/depth/image"][0].1[..]).unwrap();
    assert_eq!(img.frame_id, "camera_depth");
    assert_eq!(
        (img.width, img.height),
        (calib.depth.width, calib.depth.height)
    );
    let px: Vec<u16> = img
        .data
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
        .collect();
    assert_eq!(px, first.depth.data);
    let cal = CameraCalibration::decode(&raw["/camera/depth/calibration"][0].1[..]).unwrap();
    assert_eq!(cal.frame_id, "camera_depth");
    assert_eq!(cal.k[0], calib.depth.fx as f64);
    assert_eq!(cal.k[2], calib.depth.ppx as f64);
    let tf = FrameTransforms::decode(&raw["/tf"][0].1[..]).unwrap();
    let t = tf
        .transforms
        .iter()
        .find(|t| t.child_frame_id == "camera_depth")
        .expect("depth frame transform");
    assert_eq!(t.parent_frame_id, "camera_color");
    let tr = t.translation.as_ref().unwrap();
    let e = calib.depth_to_color.translation;
    assert_eq!([tr.x, tr.y, tr.z], e.map(|v| v as f64));
    // Aligned: colour-sized, in the colour frame, no depth calibration.
    let img = RawImage::decode(&aligned["/camera/depth/image"][0].1[..]).unwrap();
    assert_eq!(img.frame_id, "camera_color");
    assert_eq!(
        (img.width, img.height),
        (calib.color.width, calib.color.height)
    );
    assert!(!aligned.contains_key("/camera/depth/calibration"));
}

#[test]
fn a_truncated_input_keeps_every_frame_before_the_cut() {
    let bytes = std::fs::read(SAMPLE).unwrap();
    let cut = tmp("cut.bag");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 5]).unwrap();
    // What the reader itself yields before the damage.
    let mut src = manipulens::source::open(&cut).unwrap();
    let mut readable = 0u64;
    while let Ok(Some(_)) = src.next_frame() {
        readable += 1;
    }
    assert!(readable > 50 && readable < SAMPLE_FRAMES);
    let out = tmp("cut.mcap");
    let o = assess(&[
        cut.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--frames",
        "0:2",
        "--images",
        "none",
    ]);
    assert!(!o.status.success(), "a damaged input is an error");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("cut.bag"), "{err}");
    let (log, complete) = read_log(&out);
    assert!(complete);
    assert_eq!(log["/frame/status"].len() as u64, readable);
}

fn wait_for_size(path: &Path, min: u64, limit: Duration) {
    let t0 = Instant::now();
    while std::fs::metadata(path).map(|m| m.len()).unwrap_or(0) < min {
        assert!(t0.elapsed() < limit, "output never grew past {min} bytes");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn sigint_and_sigkill_leave_readable_logs() {
    for signal in ["-INT", "-KILL"] {
        let out = tmp(&format!("killed{signal}.mcap"));
        let _ = std::fs::remove_file(&out);
        let mut child = Command::new(env!("CARGO_BIN_EXE_manipulens"))
            .args([
                "assess",
                SAMPLE,
                "-o",
                out.to_str().unwrap(),
                "--images",
                "raw",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // Wait for at least one flushed chunk (every 30 frames), then signal.
        wait_for_size(&out, 100_000, Duration::from_secs(60));
        let status = Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
        let exit = child.wait().unwrap();
        let (log, complete) = read_log(&out);
        let frames: Vec<u64> = log["/frame/status"]
            .iter()
            .map(|(_, d)| json(d)["frame"].as_u64().unwrap())
            .collect();
        assert!(
            !frames.is_empty(),
            "{signal}: frames before the signal are in the log"
        );
        assert_eq!(
            frames,
            (0..frames.len() as u64).collect::<Vec<_>>(),
            "{signal}: a gap-free prefix"
        );
        assert!(
            (frames.len() as u64) < SAMPLE_FRAMES,
            "{signal} arrived mid-run"
        );
        assert!(
            !exit.success(),
            "{signal}: an interrupted run does not report success"
        );
        if signal == "-INT" {
            assert!(complete, "SIGINT finishes the file (summary and footer)");
        }
    }
}

/// The schema of each JSON channel comes from the record type, not from the channel's first
/// message: a session that opens with nobody in view still registers every numeric field of
/// `manipulens.ArmAssessment` (before, its schema held only frame, side, status and reason).
#[test]
fn a_session_opening_without_a_person_registers_the_full_arm_schema() {
    let dir = tmp("nobody-json");
    std::fs::create_dir_all(&dir).unwrap();
    for i in 0..3 {
        std::fs::write(
            dir.join(format!("frame_{i:012}_keypoints.json")),
            r#"{"version": 1.3, "people": []}"#,
        )
        .unwrap();
    }
    let out = tmp("nobody.mcap");
    let o = assess(&[
        SAMPLE,
        "-o",
        out.to_str().unwrap(),
        "--keypoints-json",
        dir.to_str().unwrap(),
        "--frames",
        "0:3",
        "--images",
        "none",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&out).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let channel = summary
        .channels
        .values()
        .find(|c| c.topic == "/arm/right/assessment")
        .expect("arm channel");
    let schema = channel.schema.as_ref().unwrap();
    assert_eq!(schema.name, "manipulens.ArmAssessment");
    let schema: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
    let props = schema["properties"].as_object().unwrap();
    for field in [
        "q2_deg",
        "r_h3",
        "l_h9",
        "delta_l_h6_deg",
        "elbow_depth",
        "yoshikawa",
    ] {
        assert!(props.contains_key(field), "{field} missing from {props:?}");
    }
    // Every message of the session is a no-person record.
    let (log, _) = read_log(&out);
    let msgs = &log["/arm/right/assessment"];
    assert_eq!(msgs.len(), 3);
    assert!(msgs.iter().all(|(_, d)| json(d)["status"] == "no_person"));
}

/// What the user measured beats the height, which beats the session's side-on views; the
/// summary and the log's end record say which source each length came from, and an
/// implausible value is refused before anything runs.
#[test]
fn subject_lengths_come_with_their_source() {
    let out = tmp("subject.mcap");
    let o = assess(&[
        SAMPLE,
        "-o",
        out.to_str().unwrap(),
        "--frames",
        "0:20",
        "--images",
        "none",
        "--upper-arm",
        "0.33",
        "--subject-height",
        "1.70",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let arm = &summary["arms"][0];
    assert_eq!(arm["upper_arm_m"], 0.33);
    assert_eq!(arm["upper_arm_source"], "measured");
    assert_eq!(arm["forearm_source"], "height");
    assert!((arm["forearm_m"].as_f64().unwrap() - 0.146 * 1.70).abs() < 1e-12);
    let lengths = end_arm_lengths(&out);
    assert_eq!(lengths[0]["upper_arm_source"], "measured");
    assert_eq!(lengths[0]["side"], "right");

    let bad = assess(&[
        SAMPLE,
        "-o",
        out.to_str().unwrap(),
        "--subject-height",
        "0.3",
    ]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("--subject-height = 0.3 m is outside"), "{err}");
}

/// In configuration 2 the assessed forearm points at the camera all session; the resting left
/// arm hangs across the view, so its forearm stands in, and it lands within 1.5 cm of the
/// length the sample's renderer built the subject with (its ground truth, both arms alike).
#[test]
fn the_other_arms_forearm_stands_in_for_one_pointing_at_the_camera() {
    let (summary, _) = assess_range("other-arm.mcap", "0:60");
    let arm = &summary["arms"][0];
    assert_eq!(arm["forearm_source"], "other_arm", "{arm}");
    let gt = sample_truth();
    let truth = gt["spec"]["subject"]["forearm_m"].as_f64().unwrap();
    let got = arm["forearm_m"].as_f64().unwrap();
    assert!(
        (got - truth).abs() < 0.015,
        "forearm {got} m, truth {truth} m"
    );
}

/// The shoulder breadth that sizes the dense fit's shoulder is learned from the lifted
/// shoulders over the session and lands within 1.5 cm of the distance between the renderer's
/// shoulder joint centres (its ground truth); it is in the summary and in the end record.
#[test]
fn the_shoulder_breadth_is_measured_from_the_subject() {
    let (summary, _) = assess_range("breadth.mcap", "0:270");
    let gt = sample_truth();
    let truth = 2.0
        * gt["spec"]["subject"]["shoulder_half_width_m"]
            .as_f64()
            .unwrap();
    let got = summary["arms"][0]["shoulder_breadth_m"].as_f64().unwrap();
    assert!(
        (got - truth).abs() < 0.015,
        "shoulder breadth {got} m, truth {truth} m"
    );
    let lengths = end_arm_lengths(&tmp("breadth.mcap"));
    assert_eq!(lengths[0]["shoulder_breadth_m"].as_f64(), Some(got));
    // The sample's mannequin has fists: the session keeps the round hand, and says so.
    assert_eq!(
        summary["arms"][0]["hand_model"], "round",
        "{}",
        summary["arms"][0]
    );
    assert_eq!(lengths[0]["hand_model"], "round");
    // With what chose it: the flat hand did not fit better by more than its freedom buys.
    for arm in [&summary["arms"][0], &lengths[0]] {
        let ratio = arm["hand_residual_ratio"].as_f64().expect("ratio");
        let threshold = arm["hand_flat_threshold"].as_f64().expect("threshold");
        assert!(
            ratio >= threshold && threshold > 0.9 && threshold < 1.0,
            "round hand with ratio {ratio} against {threshold}"
        );
    }
    assert_eq!(
        summary["arms"][0]["hand_residual_ratio"],
        lengths[0]["hand_residual_ratio"]
    );
}

/// The dense fit logs what it saw: a point cloud per assessed arm, in the colour camera frame,
/// with every point coloured as one of the three segments and lying in front of the camera near
/// the arm's logged joints; the first-order σ of r and l per direction; and how far the depth
/// departed from the fitted model.
#[test]
fn the_dense_fit_logs_its_points_by_segment_the_sigmas_of_r_and_l_and_its_residual() {
    use manipulens::arm::segment::ArmSegment;
    use manipulens::sink::foxglove_msgs::segment_color;
    let (_, log) = assess_range("cloud.mcap", "0:12");
    let clouds = &log["/arm/right/points"];
    let assessed: Vec<serde_json::Value> = log["/arm/right/assessment"]
        .iter()
        .map(|(_, d)| json(d))
        .filter(|a| a["status"] == "assessed")
        .collect();
    assert!(!clouds.is_empty() && clouds.len() <= 12);
    let colours = [ArmSegment::UpperArm, ArmSegment::Forearm, ArmSegment::Hand].map(segment_color);
    for (_, data) in clouds {
        let c = PointCloud::decode(&data[..]).unwrap();
        assert_eq!(c.frame_id, "camera_color");
        assert_eq!(c.point_stride, 16);
        let n = c.data.len() / 16;
        assert!((30..=200).contains(&n), "{n} points");
        for p in c.data.chunks_exact(16) {
            let f = |i: usize| f32::from_le_bytes(p[i..i + 4].try_into().unwrap());
            assert!(f(8) > 0.2 && f(8) < 10.0, "depth {}", f(8));
            assert!(colours.contains(&[p[12], p[13], p[14], p[15]]));
        }
    }
    for a in &assessed {
        assert_eq!(a["elbow_depth"], "fitted");
        // Real depth departs from capsules by less than the energy's tolerances, but not by
        // nothing (the sample's 270 frames: 0.41–0.71, median 0.52).
        let s = a["fit_residual"].as_f64();
        assert!(
            s.is_some_and(|s| (0.05..2.0).contains(&s)),
            "fit_residual {s:?}"
        );
        for h in [3, 6, 9] {
            let (sr, sl) = (&a[format!("sigma_r_h{h}")], &a[format!("sigma_l_h{h}")]);
            assert!(
                sl.as_f64().is_some_and(|v| v.is_finite() && v >= 0.0),
                "{a}"
            );
            assert!(sr.is_null() || sr.as_f64().is_some_and(|v| v >= 0.0));
        }
    }
}

/// Without `--causal` the joint angles are smoothed over the recording: the same frames and
/// joints as frame by frame, the angles moved by a fraction of a degree to a few degrees
/// (the fit's noise), never the frame's whole configuration.
#[test]
fn two_pass_smoothing_moves_the_angles_only_within_the_fits_noise() {
    let (smooth_out, causal_out) = (tmp("smoothed.mcap"), tmp("causal.mcap"));
    for (out, extra) in [(&smooth_out, None), (&causal_out, Some("--causal"))] {
        let mut args = vec![SAMPLE, "-o", out.to_str().unwrap(), "--frames", "0:60"];
        args.extend(extra);
        let o = assess(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (s, _) = read_log(&smooth_out);
    let (c, _) = read_log(&causal_out);
    let topic = "/arm/right/assessment";
    assert_eq!(s[topic].len(), c[topic].len());
    let mut moved = Vec::new();
    for ((ts, a), (tc, b)) in s[topic].iter().zip(&c[topic]) {
        assert_eq!(ts, tc);
        let (a, b) = (json(a), json(b));
        assert_eq!(a["status"], b["status"]);
        if a["status"] != "assessed" {
            continue;
        }
        assert_eq!(
            a["elbow_camera_m"], b["elbow_camera_m"],
            "joints are the fit's"
        );
        for q in ["q1_deg", "q2_deg", "q4_deg"] {
            moved.push((a[q].as_f64().unwrap() - b[q].as_f64().unwrap()).abs());
        }
    }
    moved.sort_by(f64::total_cmp);
    assert!(moved.len() >= 120, "{} angles", moved.len());
    let median = moved[moved.len() / 2];
    let max = moved[moved.len() - 1];
    assert!(median > 1e-6, "smoothing changed nothing");
    assert!(
        median < 2.0 && max < 10.0,
        "moved by {median}° (median), {max}° (max)"
    );
}

/// `--weighting mobility` adds the mobility ellipsoid beside the velocity one: its radii are
/// the square roots of the eigenvalues of `J M⁻¹ Jᵀ`, recomputed here from the logged Jacobian
/// and an `M(q)` of the shipped arm description bound to the logged lengths and the subject;
/// every r lies between the smallest and largest radius and below l; the velocity fields are
/// those of a run without the option.
#[test]
fn the_mobility_weighting_logs_its_own_fields_from_the_arm_inertia() {
    use manipulens::kinematics::anthropometry::{Segment, Sex, Subject};
    use manipulens::kinematics::chain::builtin::{human_arm, ArmLengths, HumanArm};
    use manipulens::kinematics::Side;
    use nalgebra::DMatrix;

    let run = |name: &str, extra: &[&str]| {
        let out = tmp(name);
        let mut args = vec![
            SAMPLE,
            "-o",
            out.to_str().unwrap(),
            "--frames",
            "0:12",
            "--images",
            "none",
            "--hours",
            "3,6,9",
        ];
        args.extend_from_slice(extra);
        let o = assess(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        read_log(&out).0
    };
    let mobility = run(
        "mobility.mcap",
        &[
            "--weighting",
            "mobility",
            "--subject-mass",
            "80",
            "--subject-sex",
            "female",
        ],
    );
    let velocity = run("velocity.mcap", &[]);
    let subject = Subject::new(Some(80.0), None, Sex::Female).unwrap();
    let topic = "/arm/right/assessment";
    let mut checked = 0;
    for ((_, m), (_, v)) in mobility[topic].iter().zip(&velocity[topic]) {
        let (m, v) = (json(m), json(v));
        if m["status"] != "assessed" {
            continue;
        }
        for key in ["r_h3", "l_h6", "radius_1", "q2_rad", "delta_r_h9_rad"] {
            assert_eq!(m[key], v[key], "{key}");
        }
        assert!(v.get("r_mobility_h3").is_none());
        let q: Vec<f64> = (1..=4)
            .map(|i| m[format!("q{i}_rad")].as_f64().unwrap())
            .collect();
        let lengths = ArmLengths {
            upper_arm: m["upper_arm_m"].as_f64().unwrap(),
            forearm: m["forearm_m"].as_f64().unwrap(),
            hand: subject.segment_length(Segment::Hand),
        };
        let chain = human_arm(HumanArm::Four, Side::Right, lengths, Some(subject)).unwrap();
        let mm = chain
            .mass_matrix(&chain.state(&q).unwrap())
            .unwrap()
            .to_dmatrix();
        let keep = [0, 1, 3];
        let m3 = DMatrix::from_fn(3, 3, |r, c| mm[(keep[r], keep[c])]);
        let jb: Vec<f64> = m["jacobian_b"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let j = DMatrix::from_row_slice(3, 3, &jb);
        let core = &j * m3.try_inverse().unwrap() * j.transpose();
        let mut eig: Vec<f64> = core
            .symmetric_eigen()
            .eigenvalues
            .iter()
            .map(|e| e.sqrt())
            .collect();
        eig.sort_by(|a, b| b.partial_cmp(a).unwrap());
        for (i, want) in eig.iter().enumerate() {
            let got = m[format!("radius_mobility_{}", i + 1)].as_f64().unwrap();
            assert!(
                (got - want).abs() < 1e-9 * want,
                "radius {i}: {got} vs {want}"
            );
        }
        let (rmin, rmax) = (eig[2], eig[0]);
        for h in ["h3", "h6", "h9"] {
            let r = m[format!("r_mobility_{h}")].as_f64().unwrap();
            let l = m[format!("l_mobility_{h}")].as_f64().unwrap();
            assert!(
                rmin * (1.0 - 1e-12) <= r && r <= l * (1.0 + 1e-12) && l <= rmax * (1.0 + 1e-12)
            );
            let dr = m[format!("delta_r_mobility_{h}")].as_f64().unwrap();
            assert!((dr - 0.1 / r).abs() < 1e-12 * dr);
        }
        checked += 1;
    }
    assert!(checked >= 10, "only {checked} assessed frames");
    // The mass belongs to the mobility weighting only.
    let o = assess(&[
        SAMPLE,
        "-o",
        tmp("x.mcap").to_str().unwrap(),
        "--subject-mass",
        "80",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--weighting mobility"));
}

/// `-o` into folders that do not exist yet creates them.
#[test]
fn the_output_folder_is_created() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("new/nested/session.mcap");
    let o = assess(&[
        SAMPLE,
        "-o",
        out.to_str().unwrap(),
        "--frames",
        "0:3",
        "--images",
        "none",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (_, complete) = read_log(&out);
    assert!(complete);
}
