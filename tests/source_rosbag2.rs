//! RealSense rosbag2 (`.db3`) recordings written by librealsense 2.59.1, checked against the
//! generator's ground truth for the same frames (`fixtures/realsense/*.gt.json`: SHA-256 of the
//! pixel buffers pushed to the SDK, SDK timestamps and frame numbers, camera parameters).

use std::path::{Path, PathBuf};

use manipulens::source::{self, inspect, CaptureFormat};
use serde_json::Value;
use sha2::{Digest, Sha256};

const DB3: &str = "dev_D1_c2_h369_first15.db3";

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/realsense")
        .join(name)
}

fn gt() -> Value {
    let p = fixture("dev_D1_c2_h369_first15.gt.json");
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).expect("ground truth parses")
}

fn sha(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("number")
}

/// Values in the `.db3` are printed with 6 decimals: half a unit in the last place, plus the
/// `f32` rounding of the parsed value.
fn close6(got: f32, want: f64, what: &str) {
    let tol = 0.5e-6 + f64::from(f32::EPSILON) * want.abs();
    assert!(
        (f64::from(got) - want).abs() <= tol,
        "{what}: {got} vs ground truth {want}"
    );
}

#[test]
fn sniffed_by_content_and_opened() {
    let p = fixture(DB3);
    assert_eq!(source::sniff(&p).expect("sniff"), CaptureFormat::Sqlite);
    // Content, not name: the same bytes under another extension open the same way.
    let dir = tempfile::tempdir().expect("tempdir");
    let renamed = dir.path().join("capture.bin");
    std::fs::copy(&p, &renamed).expect("copy");
    let s = source::open(&renamed).expect("opens");
    assert_eq!(s.format_name(), "RealSense rosbag2 (sqlite)");
}

#[test]
fn pixels_timestamps_and_frame_numbers_match_ground_truth() {
    let gt = gt();
    let want = gt["frames"].as_array().expect("frames");
    let mut s = source::open(&fixture(DB3)).expect("opens");
    let mut n = 0;
    while let Some(fr) = s.next_frame().expect("no read error") {
        let w = &want[n];
        assert_eq!(fr.index, n as u64);
        assert_eq!(
            fr.color_timestamp_ms,
            f(&w["timestamp_ms"]),
            "frame {n} colour timestamp"
        );
        assert_eq!(
            fr.depth_timestamp_ms,
            f(&w["timestamp_ms"]),
            "frame {n} depth timestamp"
        );
        assert_eq!(
            fr.color_frame_number,
            w["color_frame_number"].as_u64().unwrap()
        );
        assert_eq!(
            fr.depth_frame_number,
            w["depth_frame_number"].as_u64().unwrap()
        );
        assert_eq!((fr.color.width, fr.color.height), (424, 240));
        assert_eq!(
            sha(&fr.color.data),
            w["color_sha256"].as_str().unwrap(),
            "frame {n} colour"
        );
        assert_eq!(
            sha(&fr.depth.to_le_bytes()),
            w["depth_sha256"].as_str().unwrap(),
            "frame {n} depth"
        );
        assert_eq!(
            fr.depth.scale,
            gt["camera"]["depth_units"].as_f64().unwrap() as f32
        );
        n += 1;
    }
    assert_eq!(n, want.len(), "all 15 frames");
    let st = s.stats();
    assert_eq!((st.color.paired, st.depth.paired), (15, 15));
    assert_eq!((st.color.dropped, st.depth.dropped), (0, 0));
}

#[test]
fn imu_samples_are_all_delivered() {
    let gt = gt();
    let mut s = source::open(&fixture(DB3)).expect("opens");
    let (mut accel, mut gyro) = (Vec::new(), Vec::new());
    while let Some(fr) = s.next_frame().expect("no read error") {
        accel.extend(fr.accel);
        gyro.extend(fr.gyro);
    }
    // Samples after the last colour frame stay unassigned; all before it are attached, in order.
    let seen = &gt["recorder"];
    assert!(accel.len() as u64 <= seen["accel"].as_u64().unwrap() && !accel.is_empty());
    assert!(gyro.len() as u64 <= seen["gyro"].as_u64().unwrap() && !gyro.is_empty());
    assert!(accel
        .windows(2)
        .all(|w| w[0].timestamp_ms < w[1].timestamp_ms));
    // Gravity dominates the accelerometer: about 9.8 m/s² along -y of the depth camera.
    let g = accel[0].xyz;
    let norm = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    assert!((norm - 9.81).abs() < 0.2 && g[1] < -9.0, "{g:?}");
}

#[test]
fn calibration_matches_ground_truth_within_printing_precision() {
    let gt = gt();
    let cam = &gt["camera"];
    let s = source::open(&fixture(DB3)).expect("opens");
    let cal = s.calibration();
    for (name, k) in [
        ("depth_intrinsics", &cal.depth),
        ("color_intrinsics", &cal.color),
    ] {
        let r = &cam[name];
        assert_eq!(u64::from(k.width), r["width"].as_u64().unwrap());
        assert_eq!(u64::from(k.height), r["height"].as_u64().unwrap());
        close6(k.fx, f(&r["fx"]), "fx");
        close6(k.fy, f(&r["fy"]), "fy");
        close6(k.ppx, f(&r["ppx"]), "ppx");
        close6(k.ppy, f(&r["ppy"]), "ppy");
        for (c, w) in k.coeffs.iter().zip(r["coeffs"].as_array().unwrap()) {
            close6(*c, f(w), "coeff");
        }
    }
    let e = &cal.depth_to_color;
    for (i, w) in cam["depth_to_color"]["rotation_col_major"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        close6(e.rotation[i], f(w), "rotation");
    }
    for (i, w) in cam["depth_to_color"]["translation"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        close6(e.translation[i], f(w), "translation");
    }
    assert!(!cal.depth_aligned_to_color);
}

#[test]
fn inspect_summarises_the_db3() {
    let info = inspect::inspect(&fixture(DB3)).expect("inspect");
    assert_eq!(info.format, CaptureFormat::Sqlite);
    assert_eq!(info.file_version, Some(4));
    let count = |n: &str| info.streams.iter().find(|s| s.name == n).map(|s| s.frames);
    assert_eq!(count("Depth_0"), Some(15));
    assert_eq!(count("Color_0"), Some(15));
    let seen = &gt()["recorder"];
    assert_eq!(count("Accel_0"), seen["accel"].as_u64());
    assert_eq!(count("Gyro_0"), seen["gyro"].as_u64());
    assert!(info.has_accel && info.has_gyro);
    assert_eq!(info.depth_units, Some(0.001));
    assert_eq!(
        info.device.get("Serial Number").map(String::as_str),
        Some("860885575058")
    );
    let p = info.pairing.expect("pairing");
    assert_eq!((p.color.paired, p.color.unpaired), (15, 0));
    assert!(info.to_string().contains("rosbag2"));
}

#[test]
fn damaged_databases_give_errors_naming_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    // Truncated: the header still says SQLite, the pages are gone.
    let bytes = std::fs::read(fixture(DB3)).expect("read");
    let cut = dir.path().join("cut.db3");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).expect("write");
    let mut err = None;
    match source::open(&cut) {
        Err(e) => err = Some(e.to_string()),
        Ok(mut s) => loop {
            match s.next_frame() {
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(e) => {
                    err = Some(e.to_string());
                    break;
                }
            }
        },
    }
    let err = err.expect("truncation is reported");
    assert!(err.contains("cut.db3"), "{err}");

    // A valid SQLite file that is not a rosbag2.
    let other = dir.path().join("other.sqlite");
    let c = rusqlite::Connection::open(&other).expect("create");
    c.execute_batch("CREATE TABLE t(x INTEGER); INSERT INTO t VALUES (1);")
        .expect("sql");
    drop(c);
    let e = source::open(&other).unwrap_err().to_string();
    assert!(e.contains("other.sqlite") && e.contains("rosbag2"), "{e}");
}

/// A recorder that is still writing (or was killed) leaves a write-ahead-log database: the
/// rows are in `<file>-wal`, not yet in the `.db3` itself. They must be read all the same.
#[test]
fn rows_still_in_the_write_ahead_log_are_read() {
    let dir = std::env::temp_dir().join(format!("manipulens-wal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("recording.db3");
    let _ = std::fs::remove_file(&path);
    let original = rusqlite::Connection::open(fixture(DB3)).unwrap();
    let writer = rusqlite::Connection::open(&path).unwrap();
    let mode: String = writer
        .query_row("PRAGMA journal_mode = wal", [], |r| r.get(0))
        .unwrap();
    assert_eq!(mode, "wal");
    // No checkpoint: the rows stay in the log while this writer is open.
    writer.pragma_update(None, "wal_autocheckpoint", 0).unwrap();
    let schema: Vec<String> = original
        .prepare("SELECT sql FROM sqlite_master WHERE sql IS NOT NULL")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    for sql in &schema {
        writer.execute(sql, []).unwrap();
    }
    writer
        .execute_batch(&format!(
            "ATTACH DATABASE '{}' AS src; \
             BEGIN; \
             INSERT INTO main.topics SELECT * FROM src.topics; \
             INSERT INTO main.messages SELECT * FROM src.messages; \
             {} \
             COMMIT; DETACH DATABASE src;",
            fixture(DB3).display(),
            if schema.iter().any(|s| s.contains("TABLE metadata")) {
                "INSERT INTO main.metadata SELECT * FROM src.metadata;"
            } else {
                ""
            }
        ))
        .unwrap();
    let db_len = std::fs::metadata(&path).unwrap().len();
    let wal_len = std::fs::metadata(dir.join("recording.db3-wal"))
        .unwrap()
        .len();
    assert!(
        wal_len > 10 * db_len,
        "the rows should be in the log: db {db_len} B, wal {wal_len} B"
    );

    let want = gt()["frames"].as_array().unwrap().clone();
    let mut s = source::open(&path).expect("opens");
    let mut n = 0;
    while let Some(fr) = s.next_frame().expect("no read error") {
        assert_eq!(
            sha(&fr.color.data),
            want[n]["color_sha256"].as_str().unwrap()
        );
        assert_eq!(
            sha(&fr.depth.to_le_bytes()),
            want[n]["depth_sha256"].as_str().unwrap()
        );
        n += 1;
    }
    assert_eq!(n, want.len(), "every frame, from the log");
    drop(writer);
    std::fs::remove_dir_all(&dir).ok();
}

/// A damaged byte in the topics table (here a type name, no longer UTF-8) costs at most that
/// topic, not the database: every frame is still read (found by the mutation test).
#[test]
fn a_topic_row_that_is_not_utf8_costs_no_frame() {
    let mut bytes = std::fs::read(fixture(DB3)).expect("fixture");
    let at = bytes
        .windows(19)
        .position(|w| w == b"std_msgs/msg/String")
        .expect("a topic type");
    bytes[at + 2] ^= 0xb1;
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("topic.db3");
    std::fs::write(&p, &bytes).expect("write");
    let mut s = source::open(&p).expect("opens");
    let mut n = 0;
    while let Some(f) = s.next_frame().expect("no read error") {
        assert!(f.lost.is_none(), "frame {}", f.index);
        n += 1;
    }
    assert_eq!(n, 15);
}
