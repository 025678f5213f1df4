//! Shared helpers of the integration tests: the sample capture and running the binary, photo
//! loading and the hand annotations.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use manipulens::pose::{Joint, Person};
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};
use serde::Deserialize;

/// A small deterministic generator (xorshift64) for the mutation tests: the same seed gives
/// the same inputs on every machine.
pub struct XorShift(pub u64);

impl XorShift {
    pub fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }

    /// A number in `0..n` (0 for `n` = 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// The arm joints the accuracy tests check.
pub const ARM_JOINTS: [Joint; 6] = [
    Joint::RShoulder,
    Joint::RElbow,
    Joint::RWrist,
    Joint::LShoulder,
    Joint::LElbow,
    Joint::LWrist,
];

/// The bundled sample capture.
pub const SAMPLE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/fixtures/sample/dev_D1_c2_h369.bag"
);

/// Runs the `manipulens` binary with `args` and asserts that it succeeded (its stderr in the
/// failure message).
pub fn manipulens_ok(args: &[&str]) -> std::process::Output {
    manipulens_ok_with(args, &[])
}

/// [`manipulens_ok`] with these environment variables set.
pub fn manipulens_ok_with(args: &[&str], envs: &[(&str, &str)]) -> std::process::Output {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_manipulens"))
        .args(args)
        .envs(envs.iter().copied())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "manipulens {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

pub fn fixture(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(path)
}

/// An RGB8 image loaded with OpenCV (which decodes to BGR; converted here).
pub struct Photo {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

pub fn load_photo(name: &str) -> Photo {
    let path = fixture(&format!("photos/{name}"));
    let bgr = imgcodecs::imread(path.to_str().unwrap(), imgcodecs::IMREAD_COLOR).unwrap();
    assert!(!bgr.empty(), "cannot read {}", path.display());
    let mut rgb = Mat::default();
    imgproc::cvt_color_def(&bgr, &mut rgb, imgproc::COLOR_BGR2RGB).unwrap();
    Photo {
        width: rgb.cols() as u32,
        height: rgb.rows() as u32,
        rgb: rgb.data_bytes().unwrap().to_vec(),
    }
}

#[derive(Debug, Deserialize)]
pub struct Truth {
    pub x: f32,
    pub y: f32,
    pub occluded: bool,
}

#[derive(Debug, Deserialize)]
pub struct ImageTruth {
    pub width: u32,
    pub height: u32,
    pub keypoints: BTreeMap<String, Truth>,
}

#[derive(Debug, Deserialize)]
pub struct Annotations {
    pub tolerance_fraction_of_height: f32,
    pub images: BTreeMap<String, ImageTruth>,
}

pub fn annotations() -> Annotations {
    let text = std::fs::read_to_string(fixture("photos/annotations.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Per arm joint: pixel error of `person` against the annotation (infinite when the joint is
/// missing), and the tolerance in pixels.
pub fn arm_errors(name: &str, person: Option<&Person>) -> (Vec<(Joint, f32)>, f32) {
    let ann = annotations();
    let truth = &ann.images[name];
    let tol = ann.tolerance_fraction_of_height * truth.height as f32;
    let errors = ARM_JOINTS
        .iter()
        .map(|&j| {
            let t = &truth.keypoints[j.name()];
            let e = person
                .and_then(|p| p.body.position(j))
                .map_or(f32::INFINITY, |q| (q[0] - t.x).hypot(q[1] - t.y));
            (j, e)
        })
        .collect();
    (errors, tol)
}
