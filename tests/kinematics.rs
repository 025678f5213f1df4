//! Arm kinematics against CONVENTIONS.md: round trips, the meaning of each joint's sign, the
//! left/right mirror, and the analytic Jacobians against finite differences.

use approx::assert_relative_eq;
use manipulens::kinematics::{ArmAngles, ArmModel, AssessmentFrame, BodyPoints, Side, TorsoFrame};
use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;

fn model(side: Side) -> ArmModel {
    ArmModel {
        side,
        upper: 0.3,
        fore: 0.26,
        hand: manipulens::kinematics::arm::DEFAULT_HAND_M,
    }
}

#[test]
fn zero_posture_hangs_along_minus_z() {
    for side in [Side::Right, Side::Left] {
        let (e, w) = model(side).forward(&[0.0; 4]);
        assert_relative_eq!(e, Vector3::new(0.0, 0.0, -0.3), epsilon = 1e-15);
        assert_relative_eq!(w, Vector3::new(0.0, 0.0, -0.56), epsilon = 1e-15);
    }
}

#[test]
fn joint_signs_mean_what_the_conventions_say() {
    let d = 30f64.to_radians();
    let r = model(Side::Right);
    // q1 > 0: the right arm moves away from the body, to the subject's right (−y_B).
    assert!(r.forward(&[d, 0.0, 0.0, 0.0]).0.y < -0.1);
    assert!(model(Side::Left).forward(&[d, 0.0, 0.0, 0.0]).0.y > 0.1);
    // q2 > 0: the arm moves forward (+x_B).
    assert!(r.forward(&[0.0, d, 0.0, 0.0]).0.x > 0.1);
    // q4 > 0: the forearm folds forward from a hanging arm.
    let (e, w) = r.forward(&[0.0, 0.0, 0.0, 90f64.to_radians()]);
    assert_relative_eq!(w - e, Vector3::new(0.26, 0.0, 0.0), epsilon = 1e-12);
    // q3 > 0 (internal rotation) turns that forearm across the body, towards +y for the right arm.
    let (e, w) = r.forward(&[0.0, 0.0, 90f64.to_radians(), 90f64.to_radians()]);
    assert_relative_eq!(w - e, Vector3::new(0.0, 0.26, 0.0), epsilon = 1e-12);
}

proptest! {
    #[test]
    fn keypoints_round_trip_to_the_same_angles(
        q1 in -170f64..170.0, q2 in -85f64..85.0, q3 in -170f64..170.0, q4 in 2f64..178.0, left in any::<bool>()
    ) {
        let side = if left { Side::Left } else { Side::Right };
        let q = [q1.to_radians(), q2.to_radians(), q3.to_radians(), q4.to_radians()];
        let (e, w) = model(side).forward(&q);
        let a = ArmAngles::from_keypoints(&Vector3::zeros(), &e, &w, side, None).unwrap();
        for (k, (got, want)) in a.q.iter().zip(&q).enumerate() {
            prop_assert!((got - want).abs() < 1e-9, "q{} = {} vs {}", k + 1, got, want);
        }
        prop_assert!(!a.q1_undefined && !a.q3_undefined);
        // The left arm is the mirror image of the right one for the same joint values.
        let (er, wr) = model(Side::Right).forward(&q);
        let (el, wl) = model(Side::Left).forward(&q);
        let mirror = |v: Vector3<f64>| Vector3::new(v.x, -v.y, v.z);
        prop_assert!((mirror(er) - el).norm() < 1e-12 && (mirror(wr) - wl).norm() < 1e-12);
    }

    #[test]
    fn jacobians_match_finite_differences(
        q in proptest::array::uniform4(-2.5f64..2.5), left in any::<bool>()
    ) {
        let m = model(if left { Side::Left } else { Side::Right });
        let j = m.jacobian_full(&q);
        let h = 1e-6;
        for i in 0..4 {
            let (mut p, mut n) = (q, q);
            p[i] += h;
            n[i] -= h;
            let fd = (m.forward(&p).1 - m.forward(&n).1) / (2.0 * h);
            prop_assert!((j.column(i) - fd).norm() < 1e-8, "column {}", i);
        }
        let red = m.jacobian_reduced(q[0], q[1], q[3]);
        let full0 = m.jacobian_full(&[q[0], q[1], 0.0, q[3]]);
        for (c, k) in [(0, 0), (1, 1), (2, 3)] {
            prop_assert!((red.column(c) - full0.column(k)).norm() < 1e-15);
        }
    }
}

#[test]
fn undefined_angles_keep_the_previous_value_and_are_flagged() {
    let m = model(Side::Right);
    let prev = ArmAngles {
        q: [0.2, 0.1, 0.7, 0.5],
        q1_undefined: false,
        q3_undefined: false,
        wrist: None,
    };
    let (e, w) = m.forward(&[0.3, 0.2, 0.0, 0.0]); // straight elbow: q3 undefined
    let a = ArmAngles::from_keypoints(&Vector3::zeros(), &e, &w, Side::Right, Some(&prev)).unwrap();
    assert!(a.q3_undefined && !a.q1_undefined);
    assert_eq!(a.q[2], 0.7);
    assert_relative_eq!(a.q[0], 0.3, epsilon = 1e-9);
    // Arm straight forward along x_B: q1 undefined.
    let a = ArmAngles::from_keypoints(
        &Vector3::zeros(),
        &Vector3::new(0.3, 0.0, 0.0),
        &Vector3::new(0.3, 0.0, -0.2),
        Side::Right,
        Some(&prev),
    )
    .unwrap();
    assert!(a.q1_undefined);
    assert_eq!(a.q[0], 0.2);
    assert!(ArmAngles::from_keypoints(
        &Vector3::zeros(),
        &Vector3::zeros(),
        &Vector3::x(),
        Side::Right,
        None
    )
    .is_err());
}

/// A subject standing 2 m in front of the camera, facing it, the camera rolled and pitched.
fn subject(cam_from_world: &Rotation3<f64>) -> (BodyPoints, Vector3<f64>) {
    // World: x towards the camera (the subject's forward), y to the subject's left, z up.
    let place = |x: f64, y: f64, z: f64| {
        cam_from_world * Vector3::new(x, y, z) + Vector3::new(0.0, 0.0, 2.0)
    };
    let pts = BodyPoints {
        neck: Some(place(0.0, 0.0, 1.5)),
        mid_hip: Some(place(0.0, 0.0, 1.0)),
        r_shoulder: Some(place(0.0, -0.2, 1.45)),
        l_shoulder: Some(place(0.0, 0.2, 1.45)),
        r_elbow: Some(place(0.0, -0.2, 1.15)),
        r_wrist: Some(place(0.25, -0.2, 1.15)),
        l_elbow: None,
        l_wrist: None,
    };
    (pts, cam_from_world * Vector3::z())
}

#[test]
fn torso_and_assessment_frames_follow_the_subject() {
    // World → camera: the camera looks along −x_world (at the subject), then tilt it.
    let look = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        0.0, 1.0, 0.0, // x_C (right in the image) = the subject's left (+y_world)
        0.0, 0.0, -1.0, // y_C (down) = −z_world
        -1.0, 0.0, 0.0, // z_C (forward) = −x_world
    ));
    let tilt = Rotation3::from_euler_angles(0.2, -0.1, 0.05);
    let cam = tilt * look;
    let (pts, up) = subject(&cam);
    let b = TorsoFrame::new(&pts, Side::Right, &up).unwrap();
    assert_relative_eq!(
        b.rotation * Vector3::x(),
        cam * Vector3::x(),
        epsilon = 1e-12
    );
    assert_relative_eq!(
        b.rotation * Vector3::z(),
        cam * Vector3::z(),
        epsilon = 1e-12
    );
    let e = b.to_torso(&pts.r_elbow.unwrap());
    let w = b.to_torso(&pts.r_wrist.unwrap());
    let a = ArmAngles::from_keypoints(&Vector3::zeros(), &e, &w, Side::Right, None).unwrap();
    assert_relative_eq!(a.q[1], 0.0, epsilon = 1e-12);
    assert_relative_eq!(a.q[3], std::f64::consts::FRAC_PI_2, epsilon = 1e-12);
    let frame_a = AssessmentFrame::new(&pts, &up).unwrap();
    // Hour 3 points to the subject's right (−y_world), 12 forward (+x_world), 6 towards them.
    assert_relative_eq!(
        frame_a.to_camera(&AssessmentFrame::clock_direction(3.0)),
        cam * -Vector3::y(),
        epsilon = 1e-12
    );
    assert_relative_eq!(
        frame_a.to_camera(&AssessmentFrame::clock_direction(12.0)),
        cam * Vector3::x(),
        epsilon = 1e-12
    );
    assert_relative_eq!(
        frame_a.to_camera(&AssessmentFrame::clock_direction(6.0)),
        cam * -Vector3::x(),
        epsilon = 1e-12
    );
    // Without MidHip, z_B falls back to the world up, and says so.
    let mut no_hip = pts;
    no_hip.mid_hip = None;
    assert!(
        TorsoFrame::new(&no_hip, Side::Right, &up)
            .unwrap()
            .z_from_world_up
    );
    let mut no_neck = pts;
    no_neck.neck = None;
    assert!(TorsoFrame::new(&no_neck, Side::Right, &up).is_err());
}
