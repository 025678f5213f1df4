//! The Caffe → ONNX conversion path (`models/openpose_to_onnx.sh`) on the published BODY_25
//! architecture (`fixtures/openpose/pose_deploy.prototxt`) with random weights: the converted
//! ONNX model run by ONNX Runtime must match OpenCV DNN running the Caffe files themselves.
//! The random caffemodel (~100 MB) is generated into Cargo's test temp dir, never committed.
//! Then the OpenPose backend runs end to end on a real photo with that model.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use manipulens::pose::openpose::NetResolution;
use manipulens::pose::{OpenPose, OpenPoseConfig, PoseModel, RgbImage};
use opencv::core::{Mat, Scalar};
use opencv::prelude::*;
use opencv::{dnn, imgcodecs, imgproc};
use ort::value::TensorRef;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn prototxt() -> PathBuf {
    Path::new(ROOT).join("fixtures/openpose/pose_deploy.prototxt")
}

fn run_script(args: &[&Path]) {
    let out = Command::new("bash")
        .arg(Path::new(ROOT).join("models/openpose_to_onnx.sh"))
        .args(args)
        .output()
        .expect("run models/openpose_to_onnx.sh");
    assert!(
        out.status.success(),
        "openpose_to_onnx.sh {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// (caffemodel, onnx) with random weights, made once per test binary.
fn random_model() -> &'static (PathBuf, PathBuf) {
    static MODEL: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    MODEL.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("openpose_conversion");
        std::fs::create_dir_all(&dir).unwrap();
        let caffemodel = dir.join("random_body25.caffemodel");
        let onnx = dir.join("random_body25.onnx");
        run_script(&[
            Path::new("--random"),
            &prototxt(),
            &caffemodel,
            Path::new("7"),
        ]);
        run_script(&[&prototxt(), &caffemodel, &onnx]);
        (caffemodel, onnx)
    })
}

/// Deterministic pseudo-random input in [−0.5, 0.5), as the preprocessing produces.
fn input(len: usize) -> Vec<f32> {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    (0..len)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        })
        .collect()
}

#[test]
fn fixture_prototxt_is_what_its_generator_writes() {
    let out = Command::new("python3")
        .arg(Path::new(ROOT).join("fixtures/openpose/make_body25_prototxt.py"))
        .output()
        .expect("run python3");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let committed = std::fs::read(prototxt()).unwrap();
    assert!(
        out.stdout == committed,
        "regenerate fixtures/openpose/pose_deploy.prototxt"
    );
    // 261 layers, ending in the 78-channel `net_output` concat of heatmaps then PAFs.
    let text = String::from_utf8(committed).unwrap();
    assert_eq!(text.matches("layer {").count(), 261);
    let tail = &text[text.rfind("layer {").unwrap()..];
    assert!(tail.contains("name: \"net_output\""));
    let bottoms: Vec<&str> = tail.lines().filter(|l| l.contains("bottom:")).collect();
    assert_eq!(
        bottoms,
        [
            "  bottom: \"Mconv7_stage1_L1\"",
            "  bottom: \"Mconv7_stage3_L2\""
        ]
    );
}

#[test]
fn converted_onnx_matches_opencv_dnn_on_the_caffe_model() {
    let (caffemodel, onnx) = random_model();
    let (h, w) = (64usize, 96usize); // reduced input size; any multiple of 8 works
    let data = input(3 * h * w);

    // OpenCV DNN on the Caffe files.
    let mut net =
        dnn::read_net_from_caffe(prototxt().to_str().unwrap(), caffemodel.to_str().unwrap())
            .unwrap();
    let blob = Mat::from_slice(&data)
        .unwrap()
        .reshape_nd(1, &[1, 3, h as i32, w as i32])
        .unwrap()
        .try_clone()
        .unwrap();
    net.set_input(&blob, "", 1.0, Scalar::default()).unwrap();
    let cv_out = net.forward_single("net_output").unwrap();
    let cv_shape: Vec<i32> = cv_out.mat_size().iter().copied().collect();
    assert_eq!(cv_shape, [1, 78, (h / 8) as i32, (w / 8) as i32]);
    let cv_values = cv_out.data_typed::<f32>().unwrap().to_vec();

    // ONNX Runtime on the conversion.
    let mut session =
        manipulens::runtime::load_session(onnx, manipulens::runtime::Threads::standalone())
            .unwrap();
    let tensor = TensorRef::from_array_view(([1usize, 3, h, w], &data[..])).unwrap();
    let outputs = session.run(ort::inputs!["image" => tensor]).unwrap();
    let (shape, ort_values) = outputs["net_output"].try_extract_tensor::<f32>().unwrap();
    assert_eq!(&shape[..], &[1, 78, (h / 8) as i64, (w / 8) as i64]);

    let max_diff = cv_values
        .iter()
        .zip(ort_values)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    let rms = (cv_values.iter().map(|v| v * v).sum::<f32>() / cv_values.len() as f32).sqrt();
    eprintln!("ONNX vs OpenCV DNN: max |diff| = {max_diff:e}, output RMS = {rms}");
    // The comparison is not vacuous: random weights give outputs of order one.
    assert!(rms > 0.05, "output RMS {rms}");
    assert!(cv_values.iter().all(|v| v.is_finite()));
    assert!(max_diff <= 1e-4, "max |ONNX − OpenCV DNN| = {max_diff}");
}

#[test]
fn openpose_backend_runs_the_converted_model_on_a_photo() {
    let (_, onnx) = random_model();
    let photo = Path::new(ROOT).join("fixtures/photos/000000000536.jpg");
    let bgr = imgcodecs::imread_def(&photo).unwrap();
    let mut rgb = Mat::default();
    imgproc::cvt_color_def(&bgr, &mut rgb, imgproc::COLOR_BGR2RGB).unwrap();
    let frame = RgbImage::new(
        rgb.cols() as u32,
        rgb.rows() as u32,
        rgb.data_bytes().unwrap(),
    )
    .unwrap();

    let resolution: NetResolution = "-1x128".parse().unwrap();
    let mut model = OpenPose::new(OpenPoseConfig {
        model_path: Some(onnx.clone()),
        net_resolution: resolution,
        ..OpenPoseConfig::default()
    })
    .unwrap();
    let (maps, input) = model.maps(frame).unwrap();
    let (nw, nh) = resolution.input_size(frame.width(), frame.height());
    assert_eq!((input.width, input.height), (nw as usize, nh as usize));
    assert_eq!(
        maps.len(),
        78 * input.width * input.height,
        "upsampled to net-input size"
    );
    assert!(maps.iter().all(|v| v.is_finite()));
    // Random weights find random "people"; the point is that the whole path runs and that
    // whatever is found lies in the source image (not in the net input's padding).
    let persons = model.estimate(frame).unwrap();
    for p in &persons {
        for k in p.body.keypoints.iter().filter(|k| k.is_present()) {
            assert!(k.x >= -0.5 && k.x < frame.width() as f32 - 0.5, "{k:?}");
            assert!(k.y >= -0.5 && k.y < frame.height() as f32 - 0.5, "{k:?}");
        }
    }

    // A model file that is not there is a typed error, not a panic.
    let err = OpenPose::new(OpenPoseConfig {
        model_path: Some(PathBuf::from("/nonexistent/body25.onnx")),
        ..OpenPoseConfig::default()
    })
    .unwrap_err();
    assert!(
        err.to_string().contains("/nonexistent/body25.onnx"),
        "{err}"
    );
}
