//! The bundled BlazePose backend on real photos, against hand annotations
//! (`fixtures/photos/annotations.json`), plus its failure modes: broken preprocessing or
//! back-mapping must make the accuracy check fail, and bad model files / frames must give
//! typed errors.

use crate::common::{self, arm_errors, load_photo, Photo};
use manipulens::pose::blazepose::{
    bundled_model_path, BlazePose, BlazePoseConfig, FaultRange, Faults,
};
use manipulens::pose::roi::Roi;
use manipulens::pose::{Person, PoseError, PoseModel, RgbImage};

fn run(config: BlazePoseConfig, photo: &Photo) -> Vec<Person> {
    let mut model = BlazePose::new(config).expect("bundled model loads");
    model
        .estimate(RgbImage::new(photo.width, photo.height, &photo.rgb).unwrap())
        .expect("inference runs")
}

/// Max arm-joint error (px) and the tolerance, printing every joint.
fn worst_error(name: &str, persons: &[Person]) -> (f32, f32) {
    let (errors, tol) = arm_errors(name, persons.first());
    for (j, e) in &errors {
        eprintln!("{name} {:>9}: {e:6.1} px (tolerance {tol:.1})", j.name());
    }
    (errors.iter().map(|e| e.1).fold(0.0, f32::max), tol)
}

fn assert_accurate(name: &str, persons: &[Person]) {
    assert_eq!(persons.len(), 1, "one subject expected in {name}");
    let (worst, tol) = worst_error(name, persons);
    assert!(
        worst <= tol,
        "{name}: worst arm joint {worst:.1} px > {tol:.1} px"
    );
}

#[test]
fn finds_centre_person_in_536() {
    let name = "000000000536.jpg";
    assert_accurate(name, &run(BlazePoseConfig::default(), &load_photo(name)));
}

/// Fails today: the far (left) arm is largely hidden behind the torso and the model places
/// its elbow and wrist 60–90 px off, and the near shoulder ~20 px low (see the report in
/// `models/README.md`). Kept at full strength, not loosened; run with `--ignored`.
#[test]
#[ignore = "known failure: BlazePose misplaces the occluded left arm in photo 294 (errors 60-90 px > 17 px)"]
fn finds_person_in_294() {
    let name = "000000000294.jpg";
    assert_accurate(name, &run(BlazePoseConfig::default(), &load_photo(name)));
}

#[test]
fn tracking_the_next_frame_keeps_identity_and_accuracy() {
    let name = "000000000536.jpg";
    let photo = load_photo(name);
    let mut model = BlazePose::bundled().unwrap();
    let frame = RgbImage::new(photo.width, photo.height, &photo.rgb).unwrap();
    let first = model.estimate(frame).unwrap();
    assert!(model.is_tracking());
    // The second frame is cropped from the first frame's landmarks (no search).
    let second = model.estimate(frame).unwrap();
    assert_eq!(first[0].track_id, second[0].track_id);
    assert_accurate(name, &second);
}

/// A faulty pipeline either finds nobody or puts some arm joint beyond tolerance.
fn assert_fault_detected(faults: Faults) {
    let name = "000000000536.jpg";
    let persons = run(
        BlazePoseConfig {
            faults,
            ..Default::default()
        },
        &load_photo(name),
    );
    let (worst, tol) = worst_error(name, &persons);
    assert!(
        worst > tol,
        "{faults:?}: the accuracy check did not catch the fault (worst {worst:.1} px)"
    );
}

/// The TFLite interpreter's landmarks on an exact (unresampled) 256×256 window of photo 536,
/// `fixtures/photos/tflite_reference_536.json` (made by `make_tflite_reference.py`).
#[derive(serde::Deserialize)]
struct Reference {
    window: Window,
    presence: f32,
    landmarks: Vec<[f32; 2]>,
}

#[derive(serde::Deserialize)]
struct Window {
    x0: f32,
    y0: f32,
    size: f32,
}

/// Largest landmark deviation (px) of the Rust pipeline (with `faults`) from TFLite.
fn parity_deviation(faults: Faults) -> (f32, f32) {
    let text =
        std::fs::read_to_string(common::fixture("photos/tflite_reference_536.json")).unwrap();
    let reference: Reference = serde_json::from_str(&text).unwrap();
    let photo = load_photo("000000000536.jpg");
    let mut model = BlazePose::new(BlazePoseConfig {
        faults,
        ..Default::default()
    })
    .unwrap();
    let w = &reference.window;
    let roi = Roi {
        centre: [w.x0 + w.size / 2.0, w.y0 + w.size / 2.0],
        side: w.size,
        rotation: 0.0,
    };
    let got = model
        .estimate_in_roi(
            RgbImage::new(photo.width, photo.height, &photo.rgb).unwrap(),
            &roi,
        )
        .unwrap();
    let worst = got
        .landmarks
        .iter()
        .zip(&reference.landmarks)
        .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
        .fold(0.0f32, f32::max);
    eprintln!(
        "{faults:?}: max landmark deviation from TFLite {worst:.3} px, presence {:.4} vs {:.4}",
        got.presence, reference.presence
    );
    (worst, (got.presence - reference.presence).abs())
}

/// Tolerance of the parity test: OpenCV's and PIL's JPEG decoders may differ by a grey level
/// here and there; everything else is the same arithmetic.
const PARITY_TOLERANCE_PX: f32 = 0.5;

#[test]
fn matches_tflite_on_an_exact_window() {
    let (worst, dp) = parity_deviation(Faults::default());
    assert!(worst <= PARITY_TOLERANCE_PX, "deviation {worst:.3} px");
    assert!(dp <= 0.01, "presence differs by {dp}");
}

#[test]
fn swapped_rgb_bgr_fails_parity() {
    let (worst, _) = parity_deviation(Faults {
        swap_rb: true,
        ..Default::default()
    });
    assert!(worst > PARITY_TOLERANCE_PX, "BGR not caught: {worst:.3} px");
}

#[test]
fn minus_one_one_normalisation_fails_parity() {
    let (worst, _) = parity_deviation(Faults {
        range: FaultRange::MinusOneOne,
        ..Default::default()
    });
    assert!(
        worst > PARITY_TOLERANCE_PX,
        "[-1,1] not caught: {worst:.3} px"
    );
}

#[test]
fn missing_division_by_255_fails_parity_and_accuracy() {
    let (worst, _) = parity_deviation(Faults {
        range: FaultRange::Raw255,
        ..Default::default()
    });
    assert!(
        worst > PARITY_TOLERANCE_PX,
        "/255 missing not caught: {worst:.3} px"
    );
    assert_fault_detected(Faults {
        range: FaultRange::Raw255,
        ..Default::default()
    });
}

#[test]
fn back_mapping_without_roi_fails_parity() {
    let (worst, _) = parity_deviation(Faults {
        ignore_roi_in_back_mapping: true,
        ..Default::default()
    });
    assert!(
        worst > PARITY_TOLERANCE_PX,
        "back-mapping fault not caught: {worst:.3} px"
    );
}

#[test]
fn back_mapping_without_roi_fails_accuracy() {
    assert_fault_detected(Faults {
        ignore_roi_in_back_mapping: true,
        ..Default::default()
    });
}

#[test]
fn empty_scene_reports_nobody() {
    // A flat grey frame: no crop reaches the presence threshold, so nothing is reported.
    let (w, h) = (320u32, 240u32);
    let grey = vec![128u8; (w * h * 3) as usize];
    let mut model = BlazePose::bundled().unwrap();
    let persons = model.estimate(RgbImage::new(w, h, &grey).unwrap()).unwrap();
    assert!(persons.is_empty(), "found {persons:?}");
    assert!(!model.is_tracking());
}

#[test]
fn bundled_model_is_found_from_the_crate_root() {
    let path = bundled_model_path();
    assert!(path.is_file(), "{}", path.display());
    assert_eq!(BlazePose::bundled().unwrap().model_path(), path.as_path());
}

#[test]
fn a_user_model_is_named_in_the_backend_label() {
    assert_eq!(BlazePose::bundled().unwrap().name(), "blazepose-full");
    // The same network under another file name stands for a user's own conversion.
    let dir = std::env::temp_dir().join(format!("manipulens-label-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("my_landmarks.onnx");
    std::fs::copy(bundled_model_path(), &path).unwrap();
    let model = BlazePose::new(BlazePoseConfig {
        model_path: Some(path),
        ..Default::default()
    })
    .unwrap();
    assert_eq!(model.name(), "blazepose (my_landmarks.onnx)");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn missing_model_is_a_typed_error() {
    let err = BlazePose::new(BlazePoseConfig {
        model_path: Some("/nonexistent/blazepose.onnx".into()),
        ..Default::default()
    })
    .unwrap_err();
    assert!(matches!(err, PoseError::ModelNotFound { .. }), "{err}");
}

#[test]
fn garbage_model_file_is_a_typed_error() {
    let dir = std::env::temp_dir().join(format!("manipulens-pose-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("not-a-model.onnx");
    std::fs::write(&path, b"this is not an ONNX model").unwrap();
    let err = BlazePose::new(BlazePoseConfig {
        model_path: Some(path),
        ..Default::default()
    })
    .unwrap_err();
    assert!(matches!(err, PoseError::ModelLoad { .. }), "{err}");
}

#[test]
fn model_with_the_wrong_interface_is_a_typed_error() {
    let err = BlazePose::new(BlazePoseConfig {
        model_path: Some(common::fixture("smoke/affine.onnx")),
        ..Default::default()
    })
    .unwrap_err();
    assert!(matches!(err, PoseError::ModelInterface { .. }), "{err}");
}

#[test]
fn frame_of_the_wrong_size_is_a_typed_error() {
    let err = RgbImage::new(10, 10, &[0u8; 299]).unwrap_err();
    assert!(matches!(err, PoseError::InvalidImage { .. }));
    assert!(RgbImage::new(0, 10, &[]).is_err());
}
