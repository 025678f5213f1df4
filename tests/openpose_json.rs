//! OpenPose `--write_json` files: writer/reader round trips, OpenPose's own layout (3D
//! keypoints, `person_id: [-1]`), malformed files, folder replay, and `pose::run_on_images`.

use std::path::{Path, PathBuf};

use manipulens::pose::openpose_json::{
    file_name, frame_to_json, parse_frame, read_frame, write_frame, JsonPerson,
};
use manipulens::pose::{
    run_on_images, Body25, HandKeypoints, Hands, Joint, Keypoint, OpenPoseJsonSource, Person,
    PoseError, PoseModel, RgbImage,
};
use opencv::core::Vec3b;
use opencv::imgcodecs;
use opencv::prelude::*;

fn tmp(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("openpose_json_{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Keypoint-wise equality: present keypoints bit-identical, missing ones missing (a missing
/// keypoint holds NaN, which `==` never matches).
fn assert_same_body(got: &Body25, want: &Body25, what: &str) {
    for (i, (g, w)) in got.keypoints.iter().zip(&want.keypoints).enumerate() {
        assert_eq!(g.position(), w.position(), "{what}: keypoint {i} position");
        assert_eq!(
            g.confidence, w.confidence,
            "{what}: keypoint {i} confidence"
        );
    }
}

fn person(track_id: u64, dx: f32) -> Person {
    let mut body = Body25::default();
    for (i, k) in body.keypoints.iter_mut().enumerate() {
        *k = Keypoint::new(
            100.25 + dx + i as f32 * 3.5,
            50.125 + i as f32 * 7.75,
            0.5 + i as f32 / 60.0,
        );
    }
    body.set(Joint::LWrist, Keypoint::MISSING);
    body.set(Joint::RHeel, Keypoint::MISSING);
    Person {
        track_id,
        score: 0.9,
        body,
        hands: Default::default(),
    }
}

/// Hand landmarks travel through `hand_*_keypoints_2d` (21 points: 0 wrist, 2 thumb, 5 index,
/// 17 pinky); a person without hands is written with empty hand arrays and read back without.
#[test]
fn hand_landmarks_round_trip_through_the_hand_arrays() {
    let dir = tmp("hands");
    let mut with = person(3, 0.0);
    with.hands = Hands {
        right: Some(HandKeypoints {
            index: Keypoint::new(310.25, 200.5, 0.8),
            pinky: Keypoint::new(300.0, 205.75, 0.6),
            thumb: Keypoint::MISSING,
        }),
        left: None,
    };
    let without = person(4, 100.0);
    let path = dir.join(file_name("frame_000002"));
    let people: Vec<JsonPerson> = [&with, &without].map(JsonPerson::from).to_vec();
    write_frame(&path, &people).unwrap();
    let frame = read_frame(&path).unwrap();
    let got = frame.people[0].to_person(0).hands;
    let (g, w) = (got.right.unwrap(), with.hands.right.unwrap());
    assert_eq!(g.index.position(), w.index.position());
    assert_eq!(g.index.confidence, w.index.confidence);
    assert_eq!(g.pinky.position(), w.pinky.position());
    assert!(!g.thumb.is_present());
    assert_eq!(got.left, None);
    assert_eq!(frame.people[1].hands, Hands::default());
    let raw: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let hand = raw["people"][0]["hand_right_keypoints_2d"]
        .as_array()
        .unwrap();
    assert_eq!(hand.len(), 63);
    let rw = with.body.get(Joint::RWrist);
    assert_eq!(
        hand[0].as_f64().unwrap() as f32,
        rw.x + 0.5,
        "the wrist is point 0"
    );
    assert_eq!(
        hand[15].as_f64().unwrap() as f32,
        310.25 + 0.5,
        "index MCP is point 5"
    );
    assert_eq!(
        hand[51].as_f64().unwrap() as f32,
        300.5,
        "pinky MCP is point 17"
    );
    assert_eq!(hand[6].as_f64().unwrap(), 0.0, "a missing thumb is zeros");
    assert!(raw["people"][0]["hand_left_keypoints_2d"]
        .as_array()
        .unwrap()
        .is_empty());
    // A hand array of the wrong size is an error naming it.
    let bad =
        r#"{"version":1.3,"people":[{"pose_keypoints_2d":[],"hand_left_keypoints_2d":[1,2,3]}]}"#;
    let e = parse_frame(bad, Path::new("x.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("hand_left_keypoints_2d"), "{e}");
}

#[test]
fn written_frames_read_back_identically() {
    let dir = tmp("roundtrip");
    let persons = [person(0, 0.0), person(7, 200.0)];
    let path = dir.join(file_name("frame_000001"));
    let people: Vec<JsonPerson> = persons.iter().map(JsonPerson::from).collect();
    write_frame(&path, &people).unwrap();
    assert!(path.ends_with("frame_000001_keypoints.json"));

    let frame = read_frame(&path).unwrap();
    assert_eq!(frame.version.as_deref(), Some("1.3"));
    assert_eq!(frame.people.len(), 2);
    for (orig, got) in persons.iter().zip(&frame.people) {
        assert_eq!(got.person_id, orig.track_id as i64);
        assert_same_body(&got.body, &orig.body, "round trip");
        assert!(got.keypoints_3d.is_none());
        assert!(!got.body.get(Joint::LWrist).is_present());
    }
    // The raw layout is OpenPose's: zeros for a missing keypoint, 75 numbers per person.
    let raw: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(raw["version"], serde_json::json!(1.3));
    let kp = raw["people"][0]["pose_keypoints_2d"].as_array().unwrap();
    assert_eq!(kp.len(), 75);
    // Present keypoints in OpenPose's corner-based pixels (+0.5).
    let nose = persons[0].body.get(Joint::Nose);
    assert_eq!(kp[0].as_f64().unwrap() as f32, nose.x + 0.5);
    assert_eq!(kp[1].as_f64().unwrap() as f32, nose.y + 0.5);
    let w = Joint::LWrist.index() * 3;
    assert_eq!(
        &kp[w..w + 3],
        &[
            serde_json::json!(0.0),
            serde_json::json!(0.0),
            serde_json::json!(0.0)
        ]
    );
    assert_eq!(raw["people"][1]["person_id"], serde_json::json!([7]));
    assert_eq!(raw["people"][0]["face_keypoints_2d"], serde_json::json!([]));
}

/// A frame in OpenPose's own layout, with the 3D module's output.
fn openpose_text() -> String {
    let mut kp2 = Vec::new();
    let mut kp3 = Vec::new();
    for i in 0..25 {
        if i == 4 {
            kp2.extend([0.0, 0.0, 0.0]);
            kp3.extend([0.0, 0.0, 0.0, 0.0]);
        } else {
            kp2.extend([10.0 + i as f64, 20.0 + i as f64, 0.75]);
            kp3.extend([0.1 * i as f64, -0.2, 2.5 + 0.01 * i as f64, 1.0]);
        }
    }
    serde_json::json!({
        "version": 1.3,
        "people": [{
            "person_id": [-1],
            "pose_keypoints_2d": kp2,
            "face_keypoints_2d": [], "hand_left_keypoints_2d": [], "hand_right_keypoints_2d": [],
            "pose_keypoints_3d": kp3,
            "face_keypoints_3d": [], "hand_left_keypoints_3d": [], "hand_right_keypoints_3d": []
        }]
    })
    .to_string()
}

#[test]
fn openpose_layout_with_3d_keypoints_is_exposed() {
    let frame = parse_frame(&openpose_text(), Path::new("x_keypoints.json")).unwrap();
    let p = &frame.people[0];
    assert_eq!(p.person_id, -1);
    assert!(
        !p.body.get(Joint::RWrist).is_present(),
        "0,0,0 is missing, not a point at 0,0"
    );
    // OpenPose writes pixel centres at i + 0.5; this crate has them at i.
    assert_eq!(p.body.get(Joint::Neck).position(), Some([10.5, 20.5]));
    let kp3 = p.keypoints_3d.expect("3D keypoints");
    assert!(!kp3[4].is_present());
    assert!(kp3[1].is_present());
    assert!((kp3[1].x - 0.1).abs() < 1e-6 && (kp3[1].z - 2.51).abs() < 1e-6);
    // No tracking → identity is the index in the file; score is the mean confidence.
    let person = p.to_person(3);
    assert_eq!(person.track_id, 3);
    assert!((person.score - 0.75).abs() < 1e-6);
    // Writing keeps the 3D block.
    let again = parse_frame(&frame_to_json(&frame.people), Path::new("y")).unwrap();
    assert_eq!(again.people[0].keypoints_3d, p.keypoints_3d);
    assert_same_body(&again.people[0].body, &p.body, "3D round trip");
}

#[test]
fn malformed_files_are_errors_naming_the_file() {
    let dir = tmp("malformed");
    let seventy_four = format!(
        "{{\"version\":1.3,\"people\":[{{\"person_id\":[-1],\"pose_keypoints_2d\":[{}]}}]}}",
        vec!["1.0"; 74].join(",")
    );
    let cases = [
        (
            "truncated",
            "{\"version\":1.3,\"people\":[".to_string(),
            "EOF",
        ),
        ("no_people", "{\"version\":1.3}".to_string(), "people"),
        ("short", seventy_four, "74 values"),
        (
            "two_ids",
            "{\"people\":[{\"person_id\":[1,2],\"pose_keypoints_2d\":[]}]}".to_string(),
            "person_id",
        ),
        (
            "text_value",
            "{\"people\":[{\"pose_keypoints_2d\":[\"a\"]}]}".to_string(),
            "invalid type",
        ),
        (
            "bad_3d",
            "{\"people\":[{\"pose_keypoints_3d\":[1,2,3]}]}".to_string(),
            "pose_keypoints_3d has 3 values",
        ),
    ];
    for (name, text, needle) in cases {
        let path = dir.join(file_name(name));
        std::fs::write(&path, text).unwrap();
        let err = read_frame(&path).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, PoseError::Json { .. }), "{name}: {err:?}");
        assert!(msg.contains(&path.display().to_string()), "{name}: {msg}");
        assert!(msg.contains(needle), "{name}: {msg} lacks {needle:?}");
    }
    let missing = read_frame(&dir.join("nope_keypoints.json")).unwrap_err();
    assert!(matches!(missing, PoseError::Io { .. }));
    assert!(missing.to_string().contains("nope_keypoints.json"));
}

#[test]
fn a_folder_replays_in_frame_order_as_a_pose_source() {
    let dir = tmp("folder");
    for (n, dx) in [(10, 10.0), (2, 2.0), (1, 1.0)] {
        let people = [JsonPerson::from(&person(n, dx))];
        write_frame(&dir.join(file_name(&format!("cam_{n}"))), &people).unwrap();
    }
    std::fs::write(dir.join("notes.txt"), "not a frame").unwrap();

    let mut source = OpenPoseJsonSource::open(&dir).unwrap();
    assert_eq!(source.len(), 3);
    let names: Vec<_> = source
        .files()
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "cam_1_keypoints.json",
            "cam_2_keypoints.json",
            "cam_10_keypoints.json"
        ]
    );

    let px = [0u8; 3];
    let frame = RgbImage::new(1, 1, &px).unwrap();
    for n in [1u64, 2, 10] {
        let persons = source.estimate(frame).unwrap();
        assert_eq!(persons.len(), 1);
        assert_eq!(persons[0].track_id, n);
        assert_same_body(&persons[0].body, &person(n, n as f32).body, "replay");
    }
    assert!(matches!(
        source.estimate(frame),
        Err(PoseError::SourceExhausted { frames: 3 })
    ));
    source.reset();
    assert_eq!(source.estimate(frame).unwrap()[0].track_id, 1);

    let empty = tmp("folder_empty");
    let err = OpenPoseJsonSource::open(&empty).unwrap_err();
    assert!(err.to_string().contains("no *_keypoints.json"), "{err}");
}

/// A backend that reports fixed persons, and counts resets.
struct Fixed {
    persons: Vec<Person>,
    resets: usize,
    sizes: Vec<(u32, u32)>,
}

impl PoseModel for Fixed {
    fn name(&self) -> &str {
        "fixed"
    }
    fn estimate(&mut self, frame: RgbImage<'_>) -> Result<Vec<Person>, PoseError> {
        self.sizes.push((frame.width(), frame.height()));
        Ok(self.persons.clone())
    }
    fn reset(&mut self) {
        self.resets += 1;
    }
}

#[test]
fn run_on_images_writes_json_and_overlay_per_image() {
    let photos = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/photos");
    let mut first: Vec<PathBuf> = std::fs::read_dir(&photos)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "jpg"))
        .collect();
    first.sort();
    let image = first[0].clone();
    let img_dir = tmp("run_inputs");
    std::fs::copy(&image, img_dir.join("b.jpg")).unwrap();
    std::fs::copy(&image, img_dir.join("a.JPG")).unwrap();
    std::fs::write(img_dir.join("readme.txt"), "skip me").unwrap();

    let out = tmp("run_out");
    let mut backend = Fixed {
        persons: vec![person(0, 0.0)],
        resets: 0,
        sizes: vec![],
    };
    let results = run_on_images(std::slice::from_ref(&img_dir), &mut backend, &out).unwrap();
    assert_eq!(results.len(), 2);
    assert_eq!(backend.resets, 2, "every image is an independent frame");
    let original = imgcodecs::imread_def(&image).unwrap();
    assert_eq!(
        backend.sizes[0],
        (original.cols() as u32, original.rows() as u32)
    );
    for (r, stem) in results.iter().zip(["a", "b"]) {
        assert_eq!(r.json, out.join(format!("{stem}_keypoints.json")));
        let frame = read_frame(&r.json).unwrap();
        assert_same_body(
            &frame.people[0].body,
            &person(0, 0.0).body,
            "run_on_images JSON",
        );
        let png = imgcodecs::imread_def(&r.overlay).unwrap();
        assert_eq!((png.cols(), png.rows()), (original.cols(), original.rows()));
        // The skeleton is drawn: the Neck keypoint's pixel changed to the person's colour.
        let neck = person(0, 0.0).body.get(Joint::Neck).position().unwrap();
        let (x, y) = (neck[0].round() as i32, neck[1].round() as i32);
        let drawn = *png.at_2d::<Vec3b>(y, x).unwrap();
        assert_eq!(drawn, Vec3b::from([0, 0, 255]), "first person is red (BGR)");
    }

    // Same stem twice: refused instead of overwriting.
    let err = run_on_images(
        &[img_dir.join("b.jpg"), img_dir.join("b.jpg")],
        &mut backend,
        &out,
    )
    .unwrap_err();
    assert!(err.to_string().contains("also named"), "{err}");
    // A missing input is an error naming it.
    let err = run_on_images(&[img_dir.join("none.png")], &mut backend, &out).unwrap_err();
    assert!(err.to_string().contains("none.png"), "{err}");
}
