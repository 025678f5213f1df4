//! `Source::decode_only` (what a `--frames` range uses) on recordings written by the RealSense
//! SDK: every frame is still delivered with its timing and motion samples; only the pixels
//! outside the range are not decoded.

use crate::sourcecheck;

use std::path::{Path, PathBuf};

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(rel)
}

#[test]
fn ros1_bag_with_motion_streams() {
    let path = fixture("sample/dev_D1_c2_h369.bag");
    let without = sourcecheck::assert_decoding_only_keeps_every_frame(&path, 0..24);
    // 270 frames: at most a pairer's worth past 24 keep their pixels.
    assert!(without >= 270 - 24 - 16, "{without} frames without pixels");
}

#[test]
fn ros1_bag_range_in_the_middle() {
    let path = fixture("sample/dev_D1_c2_h369.bag");
    let without = sourcecheck::assert_decoding_only_keeps_every_frame(&path, 200..210);
    // Before the range, all but the pairing look-ahead (18 frames) are skipped; after it, all
    // but a pairer's worth (16).
    assert!(
        without >= (200 - 18) + (270 - 210 - 16),
        "{without} frames without pixels"
    );
}

#[test]
fn rosbag2_db3() {
    let path = fixture("realsense/dev_D1_c2_h369_first15.db3");
    let without = sourcecheck::assert_decoding_only_keeps_every_frame(&path, 3..5);
    assert!(without >= 1, "{without} frames without pixels");
}

#[test]
fn lz4_bag_from_the_start() {
    let path = fixture("realsense/d435_scene_640x480_30f_lz4.bag");
    let without = sourcecheck::assert_decoding_only_keeps_every_frame(&path, 0..0);
    assert!(without >= 30 - 16, "{without} frames without pixels");
}
