//! Install smoke tests: ONNX Runtime loads and runs a model, OpenCV decodes a PNG. Both
//! fixtures were written by `fixtures/smoke/make_smoke_fixtures.py`, not by manipulens.

use std::path::Path;

use manipulens::runtime;
use ort::value::Tensor;

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/smoke")
        .join(name)
}

#[test]
fn onnxruntime_runs_the_affine_model() {
    let mut session = runtime::load_session(&fixture("affine.onnx"), runtime::Threads::pipelined())
        .expect("ONNX Runtime and model load");
    let x = Tensor::from_array(([1usize, 4], vec![0.0f32, 1.0, -2.5, 10.0])).unwrap();
    let outputs = session.run(ort::inputs!["x" => x]).unwrap();
    let (shape, y) = outputs["y"].try_extract_tensor::<f32>().unwrap();
    assert_eq!(&shape[..], &[1, 4]);
    assert_eq!(y, &[1.0, 3.0, -4.0, 21.0]);
}

#[test]
fn a_missing_model_is_a_clear_error() {
    let err =
        runtime::load_session(&fixture("nope.onnx"), runtime::Threads::pipelined()).unwrap_err();
    assert!(err.to_string().contains("nope.onnx"), "{err}");
    let not_onnx =
        runtime::load_session(&fixture("gradient.png"), runtime::Threads::pipelined()).unwrap_err();
    assert!(
        matches!(not_onnx, runtime::RuntimeError::ModelInvalid { .. }),
        "{not_onnx}"
    );
}

#[test]
fn opencv_decodes_the_png() {
    use opencv::prelude::*;
    let bytes = std::fs::read(fixture("gradient.png")).unwrap();
    let buf = opencv::core::Vector::<u8>::from_slice(&bytes);
    let img = opencv::imgcodecs::imdecode(&buf, opencv::imgcodecs::IMREAD_COLOR).unwrap();
    assert_eq!((img.cols(), img.rows(), img.channels()), (8, 4, 3));
    for r in 0..4 {
        for c in 0..8 {
            let px = img.at_2d::<opencv::core::Vec3b>(r, c).unwrap();
            // OpenCV decodes to BGR; the file holds RGB = (32c, 64r, 255 − 32c).
            let rgb = [(32 * c) as u8, (64 * r) as u8, (255 - 32 * c) as u8];
            assert_eq!([px[2], px[1], px[0]], rgb, "pixel ({c}, {r})");
        }
    }
}
