//! Image-folder captures: a folder generated here (PNGs written with the `png` crate) must come
//! back pixel for pixel, with the calibration of `calibration.toml`, pairing by stem, counted
//! gaps, and errors naming the file and the key.

use crate::sourcecheck;

use std::path::Path;

use manipulens::camera::DistortionModel;
use manipulens::source::{self, image_folder::FolderCalibration, CaptureFormat};

const W: u32 = 6;
const H: u32 = 4;

const TOML: &str = r#"
fps = 30.0
start_ms = 1000.0
depth_scale = 0.00025
[color]
width = 6
height = 4
fx = 600.5
fy = 601.25
ppx = 2.5
ppy = 1.75
model = "Inverse Brown Conrady"
coeffs = [0.1, -0.2, 0.001, 0.002, 0.03]
[depth]
width = 6
height = 4
fx = 380.0
fy = 381.0
ppx = 3.0
ppy = 2.0
model = "Brown Conrady"
[depth_to_color]
rotation = [0.0, -1.0, 0.0,  1.0, 0.0, 0.0,  0.0, 0.0, 1.0]
translation = [0.015, 0.0001, -0.0002]
"#;

fn write_png(path: &Path, ct: png::ColorType, bd: png::BitDepth, data: &[u8]) {
    let f = std::fs::File::create(path).expect("create");
    let mut e = png::Encoder::new(std::io::BufWriter::new(f), W, H);
    e.set_color(ct);
    e.set_depth(bd);
    e.write_header()
        .expect("header")
        .write_image_data(data)
        .expect("data");
}

fn color(seed: u8) -> Vec<u8> {
    (0..W * H * 3)
        .map(|i| (i as u8).wrapping_mul(37).wrapping_add(seed))
        .collect()
}

fn depth(seed: u16) -> Vec<u16> {
    (0..W * H)
        .map(|i| (i as u16).wrapping_mul(2503).wrapping_add(seed))
        .collect()
}

fn write_frame(dir: &Path, stem: &str, seed: u8, with_depth: bool) {
    write_png(
        &dir.join(format!("{stem}_color.png")),
        png::ColorType::Rgb,
        png::BitDepth::Eight,
        &color(seed),
    );
    if with_depth {
        let be: Vec<u8> = depth(u16::from(seed) * 1000)
            .iter()
            .flat_map(|v| v.to_be_bytes())
            .collect();
        write_png(
            &dir.join(format!("{stem}_depth.png")),
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
            &be,
        );
    }
}

#[test]
fn decoding_only_a_range_keeps_every_frame() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    std::fs::write(d.join("calibration.toml"), TOML).expect("toml");
    for (i, seed) in (1..=5u8).enumerate() {
        write_frame(d, &i.to_string(), seed, i != 2);
    }
    // Frames 0, 1, 3, 4 (2 has no depth) get indices 0 to 3: only index 2 is loaded.
    let without = sourcecheck::assert_decoding_only_keeps_every_frame(d, 2..3);
    assert_eq!(without, 3);
}

#[test]
fn round_trips_pixels_and_calibration() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    std::fs::write(d.join("calibration.toml"), TOML).expect("toml");
    // Numeric stems, deliberately not in lexicographic order (9 < 10), with a colour frame
    // whose depth is missing (11) and a missing number (13).
    write_frame(d, "9", 1, true);
    write_frame(d, "10", 2, true);
    write_frame(d, "11", 3, false);
    write_frame(d, "12", 4, true);
    write_frame(d, "14", 5, true);
    std::fs::write(d.join("notes.txt"), "ignored").expect("other file");

    assert_eq!(source::sniff(d).expect("sniff"), CaptureFormat::Directory);
    let mut s = source::open(d).expect("opens");
    let cal = s.calibration().clone();
    assert_eq!(cal.color.fx, 600.5);
    assert_eq!(cal.color.fy, 601.25);
    assert_eq!(cal.color.model, DistortionModel::InverseBrownConrady);
    assert_eq!(cal.color.coeffs, [0.1, -0.2, 0.001, 0.002, 0.03]);
    assert_eq!(cal.depth.model, DistortionModel::BrownConrady);
    assert_eq!(cal.depth.coeffs, [0.0; 5]);
    // Row-major in the TOML, column-major in rs2 layout.
    assert_eq!(
        cal.depth_to_color.rotation_row_major(),
        [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    );
    assert_eq!(cal.depth_to_color.translation, [0.015, 0.0001, -0.0002]);
    assert!(!cal.depth_aligned_to_color);

    let mut got = Vec::new();
    while let Some(fr) = s.next_frame().expect("no error") {
        got.push(fr);
    }
    // (stem, seed, colour-frame position for the timestamp)
    let want = [(9u64, 1u8, 0u32), (10, 2, 1), (12, 4, 3), (14, 5, 4)];
    assert_eq!(got.len(), want.len());
    for (fr, (stem, seed, pos)) in got.iter().zip(want) {
        assert_eq!(fr.color_frame_number, stem);
        assert_eq!(fr.depth_frame_number, stem);
        assert_eq!(fr.color.data, color(seed), "colour of {stem}");
        assert_eq!(
            fr.depth.data,
            depth(u16::from(seed) * 1000),
            "depth of {stem}"
        );
        assert_eq!(fr.depth.scale, 0.00025);
        let t = 1000.0 + f64::from(pos) * 1000.0 / 30.0;
        assert_eq!(fr.color_timestamp_ms, t);
        assert_eq!(fr.depth_timestamp_ms, t);
    }
    let st = s.stats();
    assert_eq!(st.color.received, 5);
    assert_eq!(st.color.paired, 4);
    assert_eq!(st.color.unpaired, 1, "colour 11 has no depth");
    assert_eq!(st.depth.unpaired, 0);
    assert_eq!(st.color.dropped, 1, "number 13 is missing");

    let info = source::inspect::inspect(d).expect("inspect");
    assert_eq!(info.format, CaptureFormat::Directory);
    let p = info.pairing.expect("pairing");
    assert_eq!(
        (p.color.paired, p.color.unpaired, p.color.dropped),
        (4, 1, 1)
    );
    assert_eq!(info.streams[0].frames, 5);
    assert_eq!(info.depth_units, Some(0.00025));
}

#[test]
fn aligned_depth_and_timestamp_list() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let toml = r#"
timestamps_ms = [5.0, 40.5]
depth_scale = 0.001
depth_aligned_to_color = true
[color]
width = 6
height = 4
fx = 100
fy = 100
ppx = 3
ppy = 2
"#;
    std::fs::write(d.join("calibration.toml"), toml).expect("toml");
    write_frame(d, "a", 1, true);
    write_frame(d, "b", 2, true);
    let mut s = source::open(d).expect("opens");
    assert!(s.calibration().depth_aligned_to_color);
    assert_eq!(s.calibration().depth, s.calibration().color);
    let a = s.next_frame().expect("ok").expect("frame a");
    let b = s.next_frame().expect("ok").expect("frame b");
    assert_eq!((a.color_timestamp_ms, b.color_timestamp_ms), (5.0, 40.5));
    assert_eq!(b.color.data, color(2));
    assert!(s.next_frame().expect("ok").is_none());
}

#[test]
fn broken_toml_names_file_and_key() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let file = d.join("calibration.toml");
    for (bad, key) in [
        (TOML.replace("fx = 600.5", "fx = \"wide\""), "color.fx"),
        (TOML.replace("ppy = 1.75\n", ""), "color.ppy"),
        (
            TOML.replace("depth_scale = 0.00025", "depth_scale = -1"),
            "depth_scale",
        ),
        (
            TOML.replace("coeffs = [0.1, -0.2, 0.001, 0.002, 0.03]", "coeffs = [0.1]"),
            "color.coeffs",
        ),
        (
            TOML.replace("model = \"Brown Conrady\"", "model = \"Fisheye9\""),
            "depth.model",
        ),
        (
            TOML.replace("translation = [0.015, 0.0001, -0.0002]", ""),
            "depth_to_color.translation",
        ),
    ] {
        std::fs::write(&file, &bad).expect("write");
        let e = source::open(d).unwrap_err().to_string();
        assert!(e.contains("calibration.toml"), "{e}");
        assert!(e.contains(&format!("`{key}`")), "expected key {key}: {e}");
    }
    // Syntax errors name the file and the line.
    std::fs::write(&file, "fps = 30\n[color\nwidth = 6\n").expect("write");
    let e = source::open(d).unwrap_err().to_string();
    assert!(
        e.contains("calibration.toml") && e.contains("line 2"),
        "{e}"
    );
    // No calibration at all: says what a folder capture needs, and where photos belong.
    std::fs::remove_file(&file).expect("rm");
    let e = source::open(d).unwrap_err().to_string();
    assert!(e.contains("calibration.toml"), "{e}");
    assert!(
        e.contains("needs") && e.contains("Capture formats") && e.contains("manipulens pose"),
        "{e}"
    );
}

#[test]
fn the_documented_example_parses() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("calibration/example.toml");
    let c = FolderCalibration::read(&p).expect("example parses");
    assert_eq!(c.calibration.color.width, 640);
    assert_eq!(c.calibration.depth.model, DistortionModel::BrownConrady);
    assert_eq!(c.depth_scale, 0.001);
}

#[test]
fn wrong_image_size_and_corrupt_png_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    std::fs::write(
        d.join("calibration.toml"),
        TOML.replace(
            "width = 6\nheight = 4\nfx = 600.5",
            "width = 7\nheight = 4\nfx = 600.5",
        ),
    )
    .expect("toml");
    write_frame(d, "1", 1, true);
    let mut s = source::open(d).expect("opens");
    let e = s.next_frame().unwrap_err().to_string();
    assert!(e.contains("1_color.png") && e.contains("6x4"), "{e}");

    std::fs::write(d.join("calibration.toml"), TOML).expect("toml");
    std::fs::write(d.join("1_depth.png"), b"\x89PNG\r\n\x1a\nnot really").expect("corrupt");
    let mut s = source::open(d).expect("opens");
    let e = s.next_frame().unwrap_err().to_string();
    assert!(e.contains("1_depth.png"), "{e}");
}

#[test]
fn jpeg_colour_is_decoded_as_rgb() {
    use opencv::core::{Mat, Scalar, Vector, CV_8UC3};
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    std::fs::write(d.join("calibration.toml"), TOML).expect("toml");
    write_frame(d, "1", 1, true);
    std::fs::remove_file(d.join("1_color.png")).expect("rm png");
    // A uniform image survives JPEG almost exactly; OpenCV takes BGR: (B, G, R) = (30, 120, 200).
    let img = Mat::new_rows_cols_with_default(
        H as i32,
        W as i32,
        CV_8UC3,
        Scalar::new(30.0, 120.0, 200.0, 0.0),
    )
    .expect("mat");
    let mut buf = Vector::<u8>::new();
    let params = Vector::<i32>::from_slice(&[opencv::imgcodecs::IMWRITE_JPEG_QUALITY, 100]);
    opencv::imgcodecs::imencode(".jpg", &img, &mut buf, &params).expect("encode");
    std::fs::write(d.join("1_color.jpg"), buf.as_slice()).expect("write jpg");
    let mut s = source::open(d).expect("opens");
    let fr = s.next_frame().expect("ok").expect("frame");
    for p in fr.color.data.chunks_exact(3) {
        let close = |a: u8, b: u8| (i16::from(a) - i16::from(b)).abs() <= 3;
        assert!(
            close(p[0], 200) && close(p[1], 120) && close(p[2], 30),
            "{p:?}"
        );
    }
}
