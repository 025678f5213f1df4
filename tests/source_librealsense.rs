//! librealsense itself as a source (`--via-sdk`, `--live`), checked against this crate's own
//! readers: the SDK's playback of recordings it wrote must give the same frames (pixels,
//! timestamps, frame numbers, intrinsics, extrinsics, depth scale) bit for bit, and a
//! librealsense software device fed with a recording must give the same assessments as the
//! causal assessment of the file. Without the SDK (`scripts/bootstrap.sh` installs it) each
//! test says SKIPPED on stderr and checks only that the error names what to install.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use manipulens::report::read::{read_session, Session};
use manipulens::source::librealsense::{ffi, LiveSpec, RealSenseError};
use manipulens::source::{self, RgbdFrame, Source};

use crate::common::{manipulens_ok, manipulens_ok_with, SAMPLE};

/// Whether the SDK loads; if not, why, printed as a skip (a broken, present library fails).
fn sdk_or_skip(test: &str) -> bool {
    match ffi::api() {
        Ok(_) => true,
        Err(e @ RealSenseError::Missing { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains("bootstrap.sh") && msg.contains("libpython3.11"),
                "{msg}"
            );
            eprintln!("SKIPPED {test}: {msg}");
            false
        }
        Err(e) => panic!("librealsense is present but does not load: {e}"),
    }
}

fn read_all(mut s: Box<dyn Source>) -> Vec<RgbdFrame> {
    let mut frames = Vec::new();
    while let Some(f) = s.next_frame().expect("no read error") {
        frames.push(f);
    }
    frames
}

/// Recordings written by librealsense: the project's fixtures, and the shared ones if present.
fn sdk_recordings() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut out = Vec::new();
    for dir in [
        root.join("fixtures/realsense"),
        root.join("../shared/fixtures/realsense"),
        root.join("../shared/fixtures/mannequin"),
    ] {
        let Ok(rd) = std::fs::read_dir(&dir) else {
            eprintln!("note: {} not present", dir.display());
            continue;
        };
        let mut bags: Vec<_> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "bag"))
            .collect();
        bags.sort();
        out.extend(bags);
    }
    out.push(PathBuf::from(SAMPLE));
    out
}

#[test]
fn sdk_playback_gives_the_readers_frames_bit_for_bit() {
    if !sdk_or_skip("sdk_playback_gives_the_readers_frames_bit_for_bit") {
        return;
    }
    let mut compared = 0;
    for bag in sdk_recordings() {
        let ours = read_all(source::open(&bag).expect("reader opens"));
        let sdk_source = LiveSpec::Playback(bag.clone())
            .open()
            .expect("SDK playback opens");
        let sdk_calib = sdk_source.calibration().clone();
        let sdk = read_all(Box::new(sdk_source));
        let name = bag.display();
        assert_eq!(*sdk_calib, *ours[0].calibration, "{name}: calibration");
        let by_color: BTreeMap<u64, &RgbdFrame> =
            ours.iter().map(|f| (f.color_frame_number, f)).collect();
        let by_depth: BTreeMap<u64, &RgbdFrame> =
            ours.iter().map(|f| (f.depth_frame_number, f)).collect();
        let pairs = |v: &[RgbdFrame]| -> Vec<(u64, u64, f64, f64)> {
            v.iter()
                .map(|f| {
                    (
                        f.color_frame_number,
                        f.depth_frame_number,
                        f.color_timestamp_ms,
                        f.depth_timestamp_ms,
                    )
                })
                .collect()
        };
        // The SDK's pipeline leaves out the first frameset (its syncer starting; on a loaded
        // machine seen to be the first two of the IMU capture), nothing after its first.
        let first = sdk.first().map_or(u64::MAX, |f| f.color_frame_number);
        let skipped = ours
            .iter()
            .take_while(|f| f.color_frame_number < first)
            .count();
        assert!(
            skipped <= 2 && sdk.len() == ours.len() - skipped,
            "{name}: {} SDK frames, {} read\nSDK {:?}\nours {:?}",
            sdk.len(),
            ours.len(),
            pairs(&sdk),
            pairs(&ours)
        );
        for f in &sdk {
            let c = by_color
                .get(&f.color_frame_number)
                .unwrap_or_else(|| panic!("{name}: colour frame {}", f.color_frame_number));
            let d = by_depth
                .get(&f.depth_frame_number)
                .unwrap_or_else(|| panic!("{name}: depth frame {}", f.depth_frame_number));
            let n = f.color_frame_number;
            assert_eq!(
                f.color_timestamp_ms.to_bits(),
                c.color_timestamp_ms.to_bits(),
                "{name} {n}"
            );
            assert_eq!(
                f.depth_timestamp_ms.to_bits(),
                d.depth_timestamp_ms.to_bits(),
                "{name} {n}"
            );
            assert!(f.color == c.color, "{name}: colour pixels of frame {n}");
            assert!(
                f.depth == d.depth,
                "{name}: depth pixels / scale of frame {n}"
            );
            compared += 1;
        }
    }
    eprintln!("{compared} frames compared bit for bit");
    assert!(compared > 300, "only {compared} frames compared");
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("manipulens-live-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Every arm record by (side, colour time): status and logged values.
fn assessments(s: &Session) -> BTreeMap<(String, u64), (String, Vec<String>)> {
    let mut out = BTreeMap::new();
    for arm in &s.arms {
        for r in &arm.records {
            let values = r.values.iter().map(|(k, v)| format!("{k}={v:?}")).collect();
            out.insert((arm.side.clone(), r.time_ns), (r.status.clone(), values));
        }
    }
    out
}

#[test]
fn live_software_device_assesses_as_the_causal_file_run() {
    if !sdk_or_skip("live_software_device_assesses_as_the_causal_file_run") {
        return;
    }
    let frames = "0:45";
    let file_log = tmp("file.mcap");
    let live_log = tmp("live.mcap");
    let common = ["--frames", frames, "--images", "none", "--threads", "2"];
    let mut a = vec![
        "assess",
        SAMPLE,
        "--causal",
        "-o",
        file_log.to_str().unwrap(),
    ];
    a.extend(common);
    manipulens_ok(&a);
    let live = format!("software:{SAMPLE}");
    let mut b = vec!["assess", "--live", &live, "-o", live_log.to_str().unwrap()];
    b.extend(common);
    manipulens_ok_with(&b, &[("MANIPULENS_SOFTWARE_LOCKSTEP", "1")]);
    let (f, l) = (
        read_session(&file_log).unwrap(),
        read_session(&live_log).unwrap(),
    );
    assert_eq!(f.frames.len(), 270);
    assert_eq!(
        l.frames.len(),
        f.frames.len(),
        "every frame delivered in lock step"
    );
    for (a, b) in f.frames.iter().zip(&l.frames) {
        assert_eq!(
            (a.frame, a.time_ns, &a.status),
            (b.frame, b.time_ns, &b.status)
        );
    }
    let (fa, la) = (assessments(&f), assessments(&l));
    let assessed = fa.values().filter(|(s, _)| s == "assessed").count();
    assert!(assessed >= 40, "only {assessed} arm records assessed");
    assert_eq!(fa.len(), la.len());
    let mut differing = 0;
    for (k, v) in &fa {
        if la.get(k) != Some(v) {
            differing += 1;
            eprintln!("{k:?}: file {v:?}\n live {:?}", la.get(k));
        }
    }
    assert_eq!(
        differing, 0,
        "arm records that differ between live and file"
    );
    eprintln!(
        "{} arm records ({assessed} assessed) identical live and from the file",
        fa.len()
    );
}

#[test]
fn a_slow_consumer_drops_frames_at_the_source_and_accounts_for_every_one() {
    if !sdk_or_skip("a_slow_consumer_drops_frames_at_the_source_and_accounts_for_every_one") {
        return;
    }
    let spec = LiveSpec::Software {
        path: PathBuf::from(SAMPLE),
        lockstep: false,
    };
    let mut live = spec.open().expect("software device opens");
    let mut delivered = Vec::new();
    let started = std::time::Instant::now();
    while let Some(f) = live.next_frame().expect("no stream error") {
        assert_eq!(
            f.index,
            delivered.len() as u64,
            "indices count delivered pairs"
        );
        delivered.push(f.color_frame_number);
        // A pipeline at a third of the camera's 30 frames/s.
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let counts = live.counts();
    let stats = live.stats();
    let file: Vec<u64> = read_all(source::open(Path::new(SAMPLE)).unwrap())
        .iter()
        .map(|f| f.color_frame_number)
        .collect();
    eprintln!(
        "{} pairs from the camera in {:.1} s: {} delivered, {} dropped, at most {} waiting",
        counts.pairs,
        started.elapsed().as_secs_f64(),
        counts.delivered,
        counts.dropped,
        counts.max_waiting
    );
    // Every pair the camera delivered was either handed on or dropped, never both.
    assert_eq!(
        counts.pairs,
        file.len() as u64,
        "the device delivers the file's pairs"
    );
    assert_eq!(counts.delivered + counts.dropped, counts.pairs);
    assert_eq!(counts.delivered, delivered.len() as u64);
    assert_eq!(stats.backpressure_dropped, counts.dropped);
    let mut all: Vec<u64> = delivered
        .iter()
        .chain(&counts.dropped_color_numbers)
        .copied()
        .collect();
    all.sort_unstable();
    assert_eq!(
        all, file,
        "delivered ∪ dropped = the capture's pairs, each once"
    );
    // Real time: most pairs dropped, memory bounded by the queue.
    assert!(counts.dropped > counts.pairs / 2, "{counts:?}");
    assert!(counts.max_waiting <= live.queue_capacity(), "{counts:?}");
    // The delivered frames are spread over the whole capture (the newest, not the first).
    assert!(delivered.last() >= file.iter().rev().nth(2));
}

#[test]
fn a_slowed_pose_model_drops_at_the_source_and_logs_every_delivered_frame() {
    use manipulens::pipeline::{self, AssessConfig, StopFlag};
    use manipulens::pose::blazepose::Faults;
    use manipulens::pose::{BlazePose, BlazePoseConfig};
    if !sdk_or_skip("a_slowed_pose_model_drops_at_the_source_and_logs_every_delivered_frame") {
        return;
    }
    let out = tmp("slow.mcap");
    let spec = LiveSpec::Software {
        path: PathBuf::from(SAMPLE),
        lockstep: false,
    };
    let input = spec.display_path();
    let config = AssessConfig {
        crash_safe: true,
        causal: true,
        live: Some(spec),
        ..AssessConfig::new(input, out.clone(), "blazepose (slowed)")
    };
    let mut model = BlazePose::new(BlazePoseConfig {
        faults: Faults {
            delay_ms: 120,
            ..Faults::default()
        },
        ..Default::default()
    })
    .expect("bundled model");
    let mut latencies = Vec::new();
    let summary = pipeline::run_assess(&config, &mut model, &StopFlag::default(), &mut |p| {
        latencies.extend(p.latency_ms)
    })
    .expect("live run");
    let s = &summary.source_stats;
    let dropped = s["backpressure_dropped"].as_u64().expect("drops counted");
    let pairs = s["color"]["paired"].as_u64().unwrap();
    latencies.sort_by(f64::total_cmp);
    eprintln!(
        "{pairs} pairs: {} frames in, {dropped} dropped; latency median {:.0} ms",
        summary.frames_in,
        latencies
            .get(latencies.len() / 2)
            .copied()
            .unwrap_or(f64::NAN)
    );
    assert_eq!(pairs, 270);
    assert_eq!(summary.frames_in + dropped, pairs);
    assert!(
        dropped > 100,
        "a 120 ms pose model at 30 frames/s drops most pairs"
    );
    assert_eq!(
        latencies.len() as u64,
        summary.frames_in,
        "a latency per frame"
    );
    let log = read_session(&out).unwrap();
    assert!(log.complete());
    assert_eq!(
        log.frames.len() as u64,
        summary.frames_in,
        "one status per delivered frame"
    );
    for (k, f) in log.frames.iter().enumerate() {
        assert_eq!(f.frame, k as u64);
    }
}

#[test]
fn without_the_sdk_live_commands_name_what_to_install_and_files_still_work() {
    let missing = [("MANIPULENS_REALSENSE_LIB", "/nonexistent/librealsense.so")];
    for args in [
        vec!["devices"],
        vec!["assess", "--live", "-o", "/nonexistent/x.mcap"],
        vec!["assess", SAMPLE, "--via-sdk", "-o", "/nonexistent/x.mcap"],
    ] {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_manipulens"))
            .args(&args)
            .envs(missing)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success(),
            "{args:?} succeeded without librealsense"
        );
        assert!(
            err.contains("librealsense is not available")
                && err.contains("scripts/bootstrap.sh")
                && err.contains("libpython3.11"),
            "{args:?}: {err}"
        );
    }
    // The file readers do not need it.
    let log = tmp("no-sdk.mcap");
    let args = ["assess", SAMPLE, "--frames", "0:3", "--images", "none"];
    let mut a = args.to_vec();
    a.extend(["-o", log.to_str().unwrap()]);
    manipulens_ok_with(&a, &missing);
    assert_eq!(read_session(&log).unwrap().frames.len(), 270);
}

#[test]
fn devices_lists_what_the_sdk_finds() {
    if !sdk_or_skip("devices_lists_what_the_sdk_finds") {
        return;
    }
    let json = manipulens_ok(&["devices", "--json"]);
    let list: Vec<serde_json::Value> = serde_json::from_slice(&json.stdout).unwrap();
    let text = manipulens_ok(&["devices"]);
    let text = String::from_utf8_lossy(&text.stdout);
    if list.is_empty() {
        // The usual case on test machines: no camera, and the command says so.
        assert_eq!(
            text.trim(),
            "no RealSense camera connected (librealsense found none)"
        );
    } else {
        assert_eq!(text.lines().count(), list.len(), "{text}");
        for (line, d) in text.lines().zip(&list) {
            let serial = d["serial"].as_str().unwrap();
            assert!(line.contains(&format!("serial {serial}")), "{line}");
        }
    }
}

#[test]
fn ctrl_c_ends_a_live_session_cleanly() {
    if !sdk_or_skip("ctrl_c_ends_a_live_session_cleanly") {
        return;
    }
    let out = tmp("interrupted.mcap");
    let live = format!("software:{SAMPLE}");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_manipulens"))
        .args(["assess", "--live", &live, "--images", "none", "-o"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The device plays the 9 s capture in real time: interrupt it in the middle.
    std::thread::sleep(std::time::Duration::from_secs(4));
    let kill = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "Ctrl-C is how a live session ends: {err}"
    );
    assert!(err.contains("stopped after"), "{err}");
    let log = read_session(&out).unwrap();
    // Finished (summary, footer); the report notes only that it was stopped.
    assert_eq!(log.problems, ["the run was interrupted (Ctrl-C)"]);
    let n = log.frames.len();
    assert!(
        n > 0 && n < 200,
        "{n} frames: the run was stopped in the middle"
    );
}
