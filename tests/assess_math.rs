//! The per-arm assessment against an independent evaluation: the Jacobian by finite
//! differences of the forward kinematics, radii and axes by SVD, r and l by the paper's
//! equations written out, directions rotated by hand.

use manipulens::assess::{assess_arm, AssessOptions, Direction};
use manipulens::kinematics::{
    ArmAngles, ArmModel, ArmModelKind, AssessmentFrame, BodyPoints, Side, TorsoFrame,
};
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};

fn scene(q: [f64; 4], side: Side) -> (BodyPoints, Vector3<f64>, ArmModel) {
    // Camera tilted a little; the torso leans forward 10° so B and A differ.
    let cam = Rotation3::from_euler_angles(0.15, -0.05, 0.1)
        * Rotation3::from_matrix_unchecked(Matrix3::new(
            0.0, 1.0, 0.0, 0.0, 0.0, -1.0, -1.0, 0.0, 0.0,
        ));
    let lean = Rotation3::from_axis_angle(&Vector3::y_axis(), 10f64.to_radians());
    let place = |v: Vector3<f64>| cam * v + Vector3::new(0.0, 0.0, 2.2);
    let arm = ArmModel {
        side,
        upper: 0.31,
        fore: 0.27,
        hand: manipulens::kinematics::arm::DEFAULT_HAND_M,
    };
    let sh_y = if side == Side::Right { -0.2 } else { 0.2 };
    let shoulder = lean * Vector3::new(0.0, sh_y, 0.5);
    let (e, w) = arm.forward(&q);
    let mut p = BodyPoints {
        neck: Some(place(lean * Vector3::new(0.0, 0.0, 0.55))),
        mid_hip: Some(place(Vector3::zeros())),
        r_shoulder: Some(place(lean * Vector3::new(0.0, -0.2, 0.5))),
        l_shoulder: Some(place(lean * Vector3::new(0.0, 0.2, 0.5))),
        ..Default::default()
    };
    let (ec, wc) = (place(shoulder + lean * e), place(shoulder + lean * w));
    match side {
        Side::Right => (p.r_elbow, p.r_wrist) = (Some(ec), Some(wc)),
        Side::Left => (p.l_elbow, p.l_wrist) = (Some(ec), Some(wc)),
    }
    (p, cam * Vector3::z(), arm)
}

fn independent(j: &DMatrix<f64>, nu: &DVector<f64>) -> (f64, f64) {
    let svd = j.clone().svd(true, false);
    let u = svd.u.unwrap();
    let s = &svd.singular_values;
    let r = 1.0
        / (0..3)
            .map(|i| (u.column(i).dot(nu) / s[i]).powi(2))
            .sum::<f64>()
            .sqrt();
    let l = (nu.transpose() * j * j.transpose() * nu)[(0, 0)].sqrt();
    (r, l)
}

#[test]
fn r_and_l_match_an_independent_evaluation() {
    for (side, kind) in [
        (Side::Right, ArmModelKind::Reduced),
        (Side::Left, ArmModelKind::Reduced),
        (Side::Right, ArmModelKind::Full),
    ] {
        let q = [
            0.3,
            0.5,
            if kind == ArmModelKind::Full { 0.4 } else { 0.0 },
            1.2,
        ];
        let (pts, up, arm) = scene(q, side);
        let torso = TorsoFrame::new(&pts, side, &up).unwrap();
        let frame_a = AssessmentFrame::new(&pts, &up).unwrap();
        let [s, e, w] = pts.arm(side).map(|p| torso.to_torso(&p.unwrap()));
        let angles = ArmAngles::from_keypoints(&s, &e, &w, side, None).unwrap();
        for k in [0, 1, 3] {
            assert!((angles.q[k] - q[k]).abs() < 1e-9, "q{} recovered", k + 1);
        }
        let opts = AssessOptions {
            model: kind,
            ..Default::default()
        };
        let out = assess_arm(&torso, &frame_a, &angles, &arm, &opts).unwrap();
        // Jacobian by central differences of the forward model, joints of the chosen model.
        let joints: Vec<usize> = match kind {
            ArmModelKind::Reduced => vec![0, 1, 3],
            ArmModelKind::Full => vec![0, 1, 2, 3],
            ArmModelKind::Arm7 => unreachable!("the 7-DoF arm is tested in assess_arm7"),
        };
        let mut qm = angles.q;
        if kind == ArmModelKind::Reduced {
            qm[2] = 0.0;
        }
        let h = 1e-6;
        let j = DMatrix::from_fn(3, joints.len(), |r, c| {
            let (mut p, mut n) = (qm, qm);
            p[joints[c]] += h;
            n[joints[c]] -= h;
            (arm.forward(&p).1[r] - arm.forward(&n).1[r]) / (2.0 * h)
        });
        for (dir, res) in opts.directions.iter().zip(&out.directions) {
            // A → C → B by hand.
            let nu_c = frame_a.rotation * Vector3::from(dir.vector_a);
            let nu_b = torso.rotation.inverse() * nu_c;
            let (r, l) = independent(&j, &DVector::from_column_slice(nu_b.as_slice()));
            assert!(
                ((res.r - r) / r).abs() < 1e-8,
                "{side:?} {kind:?} {}: r {} vs {}",
                dir.label,
                res.r,
                r
            );
            assert!(
                ((res.l - l) / l).abs() < 1e-8,
                "{side:?} {kind:?} {}: l {} vs {}",
                dir.label,
                res.l,
                l
            );
            assert!((res.delta_r.unwrap() - 0.1 / r).abs() < 1e-7 * (0.1 / r));
            assert!((res.delta_l.unwrap() - 0.1 / l).abs() < 1e-7 * (0.1 / l));
            assert!(res.l >= out.radii[2] * (1.0 - 1e-12) && res.l <= out.radii[0] * (1.0 + 1e-12));
        }
        let sv = j.clone().svd(false, false).singular_values;
        let w_ind: f64 = if kind == ArmModelKind::Reduced {
            sv.iter().product()
        } else {
            (&j * j.transpose()).determinant().sqrt()
        };
        assert!(((out.yoshikawa - w_ind) / w_ind).abs() < 1e-8);
        let axes = Matrix3::from_columns(&out.axes_a.map(Vector3::from));
        assert!(
            (axes.determinant() - 1.0).abs() < 1e-12,
            "axes form a rotation"
        );
    }
}

#[test]
fn clock_labels_and_custom_directions() {
    let set = Direction::paper_set();
    assert_eq!(
        set.iter().map(|d| d.label.as_str()).collect::<Vec<_>>(),
        ["h3", "h4", "h5", "h6", "h7", "h8", "h9"]
    );
    let v = Direction::vector(0, [0.0, 0.0, 2.0]).unwrap();
    assert_eq!(v.vector_a, [0.0, 0.0, 1.0]);
    assert!(Direction::vector(1, [0.0; 3]).is_err());
    assert!(Direction::vector(1, [f64::NAN, 0.0, 1.0]).is_err());
}
