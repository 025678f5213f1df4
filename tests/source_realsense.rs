//! RealSense ROS1 bags written by librealsense itself, checked against the values pyrealsense2
//! 2.57.7 and 2.59.1 report for the same files (`fixtures/realsense/*.ref_sdk*.json`).

use std::path::{Path, PathBuf};

use manipulens::camera::{
    deproject_pixel_to_point, project_point_to_pixel, transform_point_to_point, AlignContext,
    AlignMethod, DistortionModel,
};
use manipulens::source::{self, RgbdFrame, Source};
use serde_json::Value;
use sha2::{Digest, Sha256};

const BAGS: [&str; 3] = [
    "d435_scene_640x480_30f_lz4",
    "d435_rot_424x240_10f_nocomp",
    "d435i_imu_424x240_5f_lz4",
];

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/realsense")
        .join(name)
}

fn reference(bag: &str, sdk: &str) -> Value {
    let p = fixture(&format!("{bag}.ref_sdk{sdk}.json"));
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).expect("reference JSON parses")
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("number")
}

fn sha(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn read_all(bag: &str) -> (Box<dyn Source>, Vec<RgbdFrame>) {
    let mut s = source::open(&fixture(&format!("{bag}.bag"))).expect("bag opens");
    let mut frames = Vec::new();
    while let Some(fr) = s.next_frame().expect("no read error") {
        frames.push(fr);
    }
    (s, frames)
}

#[test]
fn intrinsics_and_extrinsics_are_exact() {
    for bag in BAGS {
        let r = reference(bag, "2.57.7");
        let s = source::open(&fixture(&format!("{bag}.bag"))).expect("bag opens");
        let cal = s.calibration();
        for (name, k) in [("depth", &cal.depth), ("color", &cal.color)] {
            let ri = &r["sdk"]["streams"][name]["intrinsics"];
            assert_eq!(
                u64::from(k.width),
                ri["width"].as_u64().expect("w"),
                "{bag} {name}"
            );
            assert_eq!(u64::from(k.height), ri["height"].as_u64().expect("h"));
            assert_eq!(f64::from(k.fx), f(&ri["fx"]), "{bag} {name} fx");
            assert_eq!(f64::from(k.fy), f(&ri["fy"]), "{bag} {name} fy");
            assert_eq!(f64::from(k.ppx), f(&ri["ppx"]), "{bag} {name} ppx");
            assert_eq!(f64::from(k.ppy), f(&ri["ppy"]), "{bag} {name} ppy");
            let model =
                DistortionModel::parse(ri["model"].as_str().expect("model")).expect("known");
            assert_eq!(k.model, model, "{bag} {name}");
            for (a, b) in k
                .coeffs
                .iter()
                .zip(ri["coeffs"].as_array().expect("coeffs"))
            {
                assert_eq!(f64::from(*a), f(b), "{bag} {name} coeffs");
            }
        }
        let e = &r["sdk"]["extrinsics"]["depth_to_color"];
        for (a, b) in cal
            .depth_to_color
            .rotation
            .iter()
            .zip(e["rotation_col_major"].as_array().expect("r"))
        {
            assert_eq!(f64::from(*a), f(b), "{bag} rotation");
        }
        for (a, b) in cal
            .depth_to_color
            .translation
            .iter()
            .zip(e["translation"].as_array().expect("t"))
        {
            assert_eq!(f64::from(*a), f(b), "{bag} translation");
        }
        let inv = cal.depth_to_color.inverse();
        let e = &r["sdk"]["extrinsics"]["color_to_depth"];
        for (a, b) in inv
            .rotation
            .iter()
            .zip(e["rotation_col_major"].as_array().expect("r"))
        {
            assert_eq!(f64::from(*a), f(b), "{bag} inverse rotation");
        }
        for (a, b) in inv
            .translation
            .iter()
            .zip(e["translation"].as_array().expect("t"))
        {
            assert!(
                (f64::from(*a) - f(b)).abs() < 1e-9,
                "{bag} inverse translation {a} vs {b}"
            );
        }
        let units = f(&r["sdk"]["depth_scale"]);
        let (_, frames) = read_all(bag);
        assert!(
            frames.iter().all(|fr| f64::from(fr.depth.scale) == units),
            "{bag} depth units"
        );
    }
}

#[test]
fn timestamps_frame_numbers_and_pixels_are_exact() {
    for bag in BAGS {
        let (s, frames) = read_all(bag);
        for sdk in ["2.57.7", "2.59.1"] {
            let r = reference(bag, sdk);
            let sets = r["sdk"]["framesets"].as_array().expect("framesets");
            assert_eq!(frames.len(), sets.len(), "{bag} {sdk}: frame count");
            for (fr, set) in frames.iter().zip(sets) {
                let (d, c) = (&set["depth"], &set["color"]);
                assert_eq!(
                    fr.depth_frame_number,
                    d["frame_number"].as_u64().expect("n")
                );
                assert_eq!(
                    fr.color_frame_number,
                    c["frame_number"].as_u64().expect("n")
                );
                assert_eq!(
                    fr.depth_timestamp_ms.to_bits(),
                    f(&d["timestamp_ms"]).to_bits(),
                    "{bag} depth ts"
                );
                assert_eq!(
                    fr.color_timestamp_ms.to_bits(),
                    f(&c["timestamp_ms"]).to_bits(),
                    "{bag} colour ts"
                );
                assert_eq!(
                    sha(&fr.depth.to_le_bytes()),
                    d["sha256"].as_str().expect("sha"),
                    "{bag} depth pixels"
                );
                let enc = r["sdk"]["streams"]["color"]["format"]
                    .as_str()
                    .expect("format");
                let stored: Vec<u8> = match enc {
                    "format.rgb8" => fr.color.data.clone(),
                    "format.bgr8" => fr
                        .color
                        .data
                        .chunks_exact(3)
                        .flat_map(|p| [p[2], p[1], p[0]])
                        .collect(),
                    other => panic!("fixture format {other}"),
                };
                assert_eq!(
                    sha(&stored),
                    c["sha256"].as_str().expect("sha"),
                    "{bag} colour pixels"
                );
            }
            assert_eq!(r["sdk"]["unpaired_frames"].as_u64(), Some(0));
        }
        let st = s.stats();
        assert_eq!((st.color.unpaired, st.depth.unpaired), (0, 0), "{bag}");
        assert_eq!((st.color.dropped, st.depth.dropped), (0, 0), "{bag}");
    }
}

#[test]
fn deprojection_and_projection_match_the_sdk() {
    for bag in BAGS {
        let (s, frames) = read_all(bag);
        let cal = s.calibration();
        let r = reference(bag, "2.57.7");
        let entries = r["sdk"]["deprojection"].as_array().expect("deprojection");
        assert!(!entries.is_empty());
        for e in entries {
            let fr = &frames[e["frame"].as_u64().expect("frame") as usize];
            assert_eq!(
                fr.depth_frame_number,
                e["depth_frame_number"].as_u64().expect("n")
            );
            let px = e["pixel"].as_array().expect("pixel");
            let (u, v) = (f(&px[0]) as f32, f(&px[1]) as f32);
            let raw = fr.depth.data[v as usize * fr.depth.width as usize + u as usize];
            assert_eq!(u64::from(raw), e["raw"].as_u64().expect("raw"));
            let z = fr.depth.meters(u as u32, v as u32).expect("inside");
            assert_eq!(f64::from(z), f(&e["depth_m"]), "{bag} metres in f32");
            let p = deproject_pixel_to_point(&cal.depth, [u, v], z);
            let q = transform_point_to_point(&cal.depth_to_color, p);
            let c = project_point_to_pixel(&cal.color, q);
            for (a, b) in p.iter().zip(e["point_depth"].as_array().expect("p")) {
                assert!(
                    (f64::from(*a) - f(b)).abs() <= 1e-6,
                    "{bag} deproject {a} vs {b}"
                );
            }
            for (a, b) in q.iter().zip(e["point_color"].as_array().expect("p")) {
                assert!(
                    (f64::from(*a) - f(b)).abs() <= 1e-6,
                    "{bag} transform {a} vs {b}"
                );
            }
            match e["color_pixel"].as_array() {
                Some(want) => {
                    for (a, b) in c.iter().zip(want) {
                        assert!(
                            (f64::from(*a) - f(b)).abs() <= 1e-3,
                            "{bag} project {a} vs {b}"
                        );
                    }
                }
                // The SDK script records no pixel for zero depth (projection divides by z = 0).
                None => assert!(raw == 0 && !c.iter().all(|v| v.is_finite()), "{bag}: {c:?}"),
            }
        }
    }
}

fn agreement(a: &[u16], b: &[u16]) -> f64 {
    a.iter().zip(b).filter(|(x, y)| x == y).count() as f64 / a.len() as f64
}

#[test]
fn alignment_matches_each_sdk_version() {
    for bag in BAGS {
        let (s, frames) = read_all(bag);
        let cal = s.calibration();
        for (sdk, method) in [
            ("2.57.7", AlignMethod::SdkX86Rounding),
            ("2.59.1", AlignMethod::SdkX86Truncating),
        ] {
            let r = reference(bag, sdk);
            let aligns = r["sdk"]["align"].as_array().expect("align");
            for a in aligns {
                let fr = &frames[a["frame"].as_u64().expect("frame") as usize];
                let ctx = AlignContext::new(
                    cal.depth,
                    cal.color,
                    cal.depth_to_color,
                    fr.depth.scale,
                    method,
                );
                let out = ctx.align(&fr.depth.data).expect("aligns");
                let bytes: Vec<u8> = out.iter().flat_map(|v| v.to_le_bytes()).collect();
                let nonzero = out.iter().filter(|&&v| v != 0).count() as u64;
                assert_eq!(
                    nonzero,
                    a["nonzero"].as_u64().expect("nz"),
                    "{bag} {sdk} frame {} nonzero",
                    a["frame"]
                );
                assert_eq!(
                    sha(&bytes),
                    a["sha256"].as_str().expect("sha"),
                    "{bag} {sdk} frame {} hash",
                    a["frame"]
                );
                for smp in a["samples"].as_array().expect("samples") {
                    let p = smp["pixel"].as_array().expect("pixel");
                    let (u, v) = (
                        p[0].as_i64().expect("u") as i32,
                        p[1].as_i64().expect("v") as i32,
                    );
                    let expect = smp["raw"].as_u64().expect("raw") as u16;
                    assert_eq!(out[(v * cal.color.width as i32 + u) as usize], expect);
                    let got = ctx
                        .depth_at_color_pixel(&fr.depth.data, u, v, 0.1, 10.0)
                        .expect("lookup");
                    assert_eq!(got.unwrap_or(0), expect, "{bag} {sdk} lookup at ({u},{v})");
                }
            }
        }
        // The portable algorithm agrees with at least one SDK at >= 97.5 % of the pixels.
        let fr = &frames[0];
        let make =
            |m| AlignContext::new(cal.depth, cal.color, cal.depth_to_color, fr.depth.scale, m);
        let generic = make(AlignMethod::Generic)
            .align(&fr.depth.data)
            .expect("aligns");
        let r57 = make(AlignMethod::SdkX86Rounding)
            .align(&fr.depth.data)
            .expect("aligns");
        let r59 = make(AlignMethod::SdkX86Truncating)
            .align(&fr.depth.data)
            .expect("aligns");
        let best = agreement(&generic, &r57).max(agreement(&generic, &r59));
        assert!(best >= 0.975, "{bag}: generic align agrees at {best}");
    }
}

#[test]
fn per_pixel_lookup_equals_whole_frame_alignment() {
    for bag in BAGS {
        let (s, frames) = read_all(bag);
        let cal = s.calibration();
        let fr = &frames[frames.len() / 2];
        for method in [
            AlignMethod::Generic,
            AlignMethod::SdkX86Rounding,
            AlignMethod::SdkX86Truncating,
        ] {
            let ctx = AlignContext::new(
                cal.depth,
                cal.color,
                cal.depth_to_color,
                fr.depth.scale,
                method,
            );
            let out = ctx.align(&fr.depth.data).expect("aligns");
            let w = cal.color.width as i32;
            let mut checked = 0;
            for v in (0..cal.color.height as i32).step_by(7) {
                for u in (0..w).step_by(5) {
                    let got = ctx
                        .depth_at_color_pixel(&fr.depth.data, u, v, 0.1, 65.0)
                        .expect("lookup");
                    assert_eq!(
                        got.unwrap_or(0),
                        out[(v * w + u) as usize],
                        "{bag} {method:?} ({u},{v})"
                    );
                    checked += 1;
                }
            }
            assert!(checked > 1000);
        }
    }
}

#[test]
fn accelerometer_samples_match_the_sdk() {
    let bag = "d435i_imu_424x240_5f_lz4";
    let (_, frames) = read_all(bag);
    let r = reference(bag, "2.59.1");
    let want = r["sdk"]["motion"]["accel"].as_array().expect("accel");
    let got: Vec<_> = frames
        .iter()
        .flat_map(|f| f.accel.iter().copied())
        .collect();
    assert!(!got.is_empty());
    // Every sample attached to a frame is the SDK's sample of that frame number, bit for bit,
    // and lies at or before its frame's colour timestamp.
    for fr in &frames {
        for s in &fr.accel {
            assert!(s.timestamp_ms <= fr.color_timestamp_ms);
        }
    }
    for s in &got {
        let w = want
            .iter()
            .find(|w| w["frame_number"].as_u64() == Some(s.frame_number))
            .expect("SDK has this sample");
        assert_eq!(s.timestamp_ms.to_bits(), f(&w["timestamp_ms"]).to_bits());
        for (a, b) in s.xyz.iter().zip(w["xyz"].as_array().expect("xyz")) {
            assert_eq!(f64::from(*a), f(b));
        }
    }
    let last_t = frames.last().expect("frames").color_timestamp_ms;
    let expected = want
        .iter()
        .filter(|w| f(&w["timestamp_ms"]) <= last_t)
        .count();
    assert_eq!(
        got.len(),
        expected,
        "all samples up to the last frame are delivered"
    );
}
