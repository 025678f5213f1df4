//! End-to-end `manipulens assess` on the bundled sample: every frame accounted for in the MCAP
//! log, numbers consistent between channels, Foxglove messages decodable, and the log survives
//! a truncated input, SIGINT and SIGKILL.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use foxglove::messages::{CompressedImage, SceneUpdate};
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

#[test]
fn every_frame_is_accounted_for_and_channels_agree() {
    let out = tmp("sample.mcap");
    let o = assess(&[
        SAMPLE,
        "-o",
        out.to_str().unwrap(),
        "--frames",
        "0:24",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(summary["frames_in"], SAMPLE_FRAMES);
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

    let (log, complete) = read_log(&out);
    assert!(complete, "finished file has a summary");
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
    // Images carry the frame's timestamp and decode as JPEG.
    let images = &log["/camera/color/image"];
    assert_eq!(images.len() as u64, SAMPLE_FRAMES);
    let img = CompressedImage::decode(&images[0].1[..]).unwrap();
    assert_eq!(img.format, "jpeg");
    assert_eq!(&img.data[..2], &[0xFF, 0xD8]);
    assert_eq!(
        images.iter().map(|i| i.0).collect::<Vec<_>>(),
        status.iter().map(|s| s.0).collect::<Vec<_>>()
    );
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
