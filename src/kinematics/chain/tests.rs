//! Tests of the generic chain against closed forms and finite differences.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, Vector3};

use super::builtin::{self, ArmLengths, HumanArm};
use super::description::ChainDescription;
use super::*;
use crate::kinematics::anthropometry::{Sex, Subject};
use crate::kinematics::{ArmModel, Side};

fn xorshift(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed.max(1);
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn random_q(chain: &Chain, rng: &mut impl FnMut() -> f64) -> Vec<f64> {
    chain
        .joints
        .iter()
        .map(|j| {
            let (lo, hi) = j.limits.unwrap_or((-3.0, 3.0));
            lo + (hi - lo) * rng()
        })
        .collect()
}

const LENGTHS: ArmLengths = ArmLengths {
    upper_arm: 0.31,
    forearm: 0.27,
    hand: 0.085,
};

#[test]
fn shipped_arm_equals_the_analytic_arm_on_both_sides() {
    let mut rng = xorshift(7);
    for side in [Side::Right, Side::Left] {
        let chain = builtin::human_arm(HumanArm::Four, side, LENGTHS, None).unwrap();
        let arm = ArmModel {
            side,
            upper: LENGTHS.upper_arm,
            fore: LENGTHS.forearm,
            hand: LENGTHS.hand,
        };
        let mut worst: f64 = 0.0;
        for _ in 0..10_000 {
            let q: [f64; 4] = std::array::from_fn(|_| -3.2 + 6.4 * rng());
            let s = chain.state(&q).unwrap();
            let (elbow, wrist) = arm.forward(&q);
            assert!((s.end_position() - wrist).norm() < 1e-12);
            assert!((s.pivot(3) - elbow).norm() < 1e-12);
            let generic = s.position_jacobian::<4>().unwrap();
            worst = worst.max((generic - arm.jacobian_full(&q)).amax());
        }
        assert!(worst < 1e-12, "{side:?}: worst |ΔJ| {worst:e}");
    }
}

#[test]
fn left_descriptions_are_the_mirror_of_the_right() {
    for model in [HumanArm::Four, HumanArm::Seven] {
        let right = builtin::human_arm(model, Side::Right, LENGTHS, None).unwrap();
        let left = builtin::human_arm(model, Side::Left, LENGTHS, None).unwrap();
        let mirrored = right.mirrored_y("m").unwrap();
        let mut rng = xorshift(3);
        for _ in 0..200 {
            let q = random_q(&right, &mut rng);
            let a = left.state(&q).unwrap();
            let b = mirrored.state(&q).unwrap();
            let r = right.state(&q).unwrap();
            assert!((a.end_position() - b.end_position()).norm() < 1e-12);
            let p = r.end_position();
            assert!((a.end_position() - Vector3::new(p.x, -p.y, p.z)).norm() < 1e-12);
            assert!(
                (left.position_jacobian(&q).unwrap() - mirrored.position_jacobian(&q).unwrap())
                    .amax()
                    < 1e-12
            );
        }
    }
}

#[test]
fn jacobians_match_central_differences_of_forward_kinematics() {
    let mut rng = xorshift(11);
    for name in ["arm4-right", "arm7-left", "panda"] {
        let chain = builtin::builtin(name).unwrap().chain().unwrap();
        for _ in 0..50 {
            let q = random_q(&chain, &mut rng);
            let j = chain.twist_jacobian(&q).unwrap();
            let h = 1e-6;
            for i in 0..chain.dof() {
                let mut qp = q.clone();
                let mut qm = q.clone();
                qp[i] += h;
                qm[i] -= h;
                let tp = chain.forward(&qp).unwrap();
                let tm = chain.forward(&qm).unwrap();
                let dp = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
                // Angular velocity: vee of Ṙ Rᵀ.
                let r = chain.forward(&q).unwrap().rotation.to_rotation_matrix();
                let rd = (tp.rotation.to_rotation_matrix().into_inner()
                    - tm.rotation.to_rotation_matrix().into_inner())
                    / (2.0 * h);
                let w = rd * r.matrix().transpose();
                let omega = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
                let lin = j.fixed_view::<3, 1>(0, i).into_owned();
                let ang = j.fixed_view::<3, 1>(3, i).into_owned();
                assert!((lin - dp).norm() < 1e-8, "{name} joint {i}: {lin} vs {dp}");
                assert!(
                    (ang - omega).norm() < 1e-8,
                    "{name} joint {i}: {ang} vs {omega}"
                );
            }
            let pos = chain.position_jacobian(&q).unwrap();
            assert_eq!(pos, j.rows(0, 3).into_owned());
        }
    }
}

#[test]
fn standard_and_modified_dh_give_the_planar_two_link_closed_form() {
    let standard = r#"
name = "planar"
[dh]
convention = "standard"
[[dh.link]]
a = 0.4
d = 0.0
alpha = 0.0
[[dh.link]]
a = 0.3
d = 0.0
alpha = 0.0
"#;
    let modified = r#"
name = "planar"
[dh]
convention = "modified"
[[dh.link]]
a = 0.0
d = 0.0
alpha = 0.0
[[dh.link]]
a = 0.4
d = 0.0
alpha = 0.0
[end]
name = "tip"
origin = { xyz = [0.3, 0, 0] }
"#;
    for text in [standard, modified] {
        let chain = ChainDescription::parse(text, "t").unwrap().chain().unwrap();
        let (q1, q2) = (0.7, -1.1);
        let p = chain.forward(&[q1, q2]).unwrap().translation.vector;
        let want = Vector3::new(
            0.4 * q1.cos() + 0.3 * (q1 + q2).cos(),
            0.4 * q1.sin() + 0.3 * (q1 + q2).sin(),
            0.0,
        );
        assert!((p - want).norm() < 1e-14, "{p} vs {want}");
        let j = chain.position_jacobian(&[q1, q2]).unwrap();
        let want_j = DMatrix::from_row_slice(
            3,
            2,
            &[
                -0.4 * q1.sin() - 0.3 * (q1 + q2).sin(),
                -0.3 * (q1 + q2).sin(),
                0.4 * q1.cos() + 0.3 * (q1 + q2).cos(),
                0.3 * (q1 + q2).cos(),
                0.0,
                0.0,
            ],
        );
        assert!((j - want_j).amax() < 1e-14);
    }
}

#[test]
fn panda_at_zero_has_its_published_flange_position() {
    // All joints at 0: x = a4 + a5 + a7... = 0.0825 − 0.0825 + 0.088, z = 0.333 + 0.316 + 0.384
    // − 0.107 (the last three frames point down), the standard home-position check.
    let chain = builtin::builtin("panda").unwrap().chain().unwrap();
    let p = chain.forward(&[0.0; 7]).unwrap().translation.vector;
    assert!((p - Vector3::new(0.088, 0.0, 0.926)).norm() < 1e-12, "{p}");
}

#[test]
fn parameters_and_expressions_bind() {
    let desc = builtin::builtin("arm4-right").unwrap();
    let mut params = BTreeMap::new();
    params.insert("forearm".to_string(), 0.2);
    let chain = desc
        .bind(&description::Bindings {
            parameters: params.clone(),
            subject: None,
        })
        .unwrap();
    let p = chain.forward(&[0.0; 4]).unwrap().translation.vector;
    assert!((p - Vector3::new(0.0, 0.0, -0.5)).norm() < 1e-15);
    params.insert("shin".to_string(), 0.4);
    let e = desc
        .bind(&description::Bindings {
            parameters: params,
            subject: None,
        })
        .unwrap_err();
    assert!(e.to_string().contains("unknown parameter \"shin\""), "{e}");
    let bad = "name = \"x\"\n[[joint]]\nname = \"a\"\naxis = [0, 0, \"2*\"]\n";
    let e = ChainDescription::parse(bad, "bad.toml")
        .unwrap()
        .chain()
        .unwrap_err();
    assert!(e.to_string().contains("bad.toml"), "{e}");
    let sum = "name = \"x\"\n[parameters]\nu = 0.3\nf = 0.2\n[[joint]]\nname = \"a\"\naxis = [1, 0, 0]\n[end]\nname = \"e\"\norigin = { xyz = [\"- u + 0.5*f - 1\", 0, \"-u-f\"] }\n";
    let c = ChainDescription::parse(sum, "s").unwrap().chain().unwrap();
    let p = c.forward(&[0.0]).unwrap().translation.vector;
    assert!((p - Vector3::new(-1.2, 0.0, -0.5)).norm() < 1e-15, "{p}");
}

#[test]
fn bad_descriptions_say_what_is_wrong() {
    let cases = [
        ("name = \"x\"\n", "no [[joint]]"),
        ("name = \"x\"\n[[joint]]\nname = \"a\"\n", "needs an axis"),
        ("name = \"x\"\n[[joint]]\nname = \"a\"\naxis = [0, 0, 0]\n", "axis is zero"),
        (
            "name = \"x\"\n[[joint]]\nname = \"a\"\naxis = [1, 0, 0]\nlimits = [1, -1]\n",
            "not ordered",
        ),
        ("name = \"x\"\n[[joint]]\nname = \"a\"\naxes = [1, 0, 0]\n", "unknown field"),
        (
            "name = \"x\"\n[[joint]]\nname = \"a\"\naxis = [1, 0, 0]\nbody = [{ segment = \"leg\", from = [0,0,0], to = [0,0,1] }]\n",
            "unknown anthropometric segment",
        ),
    ];
    let subject = Subject::new(Some(70.0), None, Sex::Male).unwrap();
    for (text, want) in cases {
        let e = ChainDescription::parse(text, "c.toml").and_then(|d| {
            d.bind(&description::Bindings {
                parameters: BTreeMap::new(),
                subject: Some(subject),
            })
        });
        let msg = e.unwrap_err().to_string();
        assert!(msg.contains(want), "{text:?}: {msg}");
    }
    let chain = builtin::builtin("panda").unwrap().chain().unwrap();
    assert!(matches!(
        chain.state(&[0.0; 6]),
        Err(ChainError::Dof {
            want: 7,
            got: 6,
            ..
        })
    ));
    assert!(matches!(
        chain.state(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]),
        Err(ChainError::NonFinite { index: 2, .. })
    ));
    assert!(matches!(
        chain.mass_matrix(&chain.state(&[0.0; 7]).unwrap()),
        Err(ChainError::NoInertia(_))
    ));
}

const URDF: &str = r#"<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="0.2 0 0" rpy="0 0 0"/><mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="0.15 0 0" rpy="0 0 0.3"/><mass value="1.0"/>
      <inertia ixx="0.004" ixy="0.001" ixz="0" iyy="0.005" iyz="0" izz="0.006"/></inertial>
  </link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="tip" type="fixed"><parent link="l2"/><child link="tool"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/></joint>
</robot>"#;

#[test]
fn urdf_planar_chain_and_its_mass_matrix_closed_form() {
    let chain = urdf::parse(URDF, "two.urdf", None).unwrap();
    assert_eq!(chain.joint_names(), ["j1", "j2"]);
    assert_eq!(chain.end_name, "tool");
    assert_eq!(chain.joints[0].limits, Some((-2.0, 2.0)));
    let (q1, q2) = (0.4, 0.9);
    let p = chain.forward(&[q1, q2]).unwrap().translation.vector;
    let want = Vector3::new(
        0.4 * q1.cos() + 0.3 * (q1 + q2).cos(),
        0.4 * q1.sin() + 0.3 * (q1 + q2).sin(),
        0.1,
    );
    assert!((p - want).norm() < 1e-14);
    // Planar two-link closed form (about z): M11 = I1 + I2 + m1 c1² + m2 (l1² + c2² + 2 l1 c2 cos q2),
    // M12 = I2 + m2 (c2² + l1 c2 cos q2), M22 = I2 + m2 c2²; I_k the z-inertia about the centre.
    let s = chain.state(&[q1, q2]).unwrap();
    let m = chain.mass_matrix(&s).unwrap();
    let (m1, m2, c1, c2, l1) = (2.0, 1.0, 0.2, 0.15, 0.4);
    let (i1, i2) = (0.03, 0.006);
    let m11 = i1 + i2 + m1 * c1 * c1 + m2 * (l1 * l1 + c2 * c2 + 2.0 * l1 * c2 * q2.cos());
    let m12 = i2 + m2 * (c2 * c2 + l1 * c2 * q2.cos());
    let m22 = i2 + m2 * c2 * c2;
    assert!(
        (m.get(0, 0) - m11).abs() < 1e-14,
        "{} vs {m11}",
        m.get(0, 0)
    );
    assert!((m.get(0, 1) - m12).abs() < 1e-14);
    assert!((m.get(1, 0) - m12).abs() < 1e-14);
    assert!((m.get(1, 1) - m22).abs() < 1e-14);
}

#[test]
fn urdf_errors_are_clear() {
    let prismatic = URDF.replace("type=\"continuous\"", "type=\"prismatic\"");
    let e = urdf::parse(&prismatic, "p.urdf", None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("prismatic"), "{e}");
    let e = urdf::parse(URDF, "p.urdf", Some("nope"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no link named"), "{e}");
    let e = urdf::parse("<robot", "p.urdf", None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not XML"), "{e}");
    // Shorter chain by naming an inner tip.
    let c = urdf::parse(URDF, "p.urdf", Some("l1")).unwrap();
    assert_eq!(c.dof(), 1);
}

/// Kinetic energy summed over bodies, their velocities propagated joint by joint (angular
/// velocity accumulates aᵢq̇ᵢ; a point's velocity is the previous pivot's plus ω × lever).
fn kinetic_energy(chain: &Chain, q: &[f64], qd: &[f64]) -> f64 {
    let s = chain.state(q).unwrap();
    let mut omega = Vector3::zeros();
    let mut v_pivot = Vector3::zeros();
    let mut prev_pivot = s.pivot(0);
    let mut t = 0.0;
    for (k, joint) in chain.joints.iter().enumerate() {
        v_pivot += omega.cross(&(s.pivot(k) - prev_pivot));
        prev_pivot = s.pivot(k);
        omega += s.axis(k) * qd[k];
        let frame = s.frame(k);
        let r = frame.rotation.to_rotation_matrix();
        for b in &joint.bodies {
            let c = (frame * nalgebra::Point3::from(b.com)).coords;
            let v = v_pivot + omega.cross(&(c - s.pivot(k)));
            let i_world = r.matrix() * b.inertia * r.matrix().transpose();
            t += 0.5 * b.mass * v.norm_squared() + 0.5 * omega.dot(&(i_world * omega));
        }
    }
    t
}

#[test]
fn mass_matrix_matches_kinetic_energy_and_is_spd() {
    let subject = Subject::new(Some(78.0), Some(1.8), Sex::Female).unwrap();
    let mut rng = xorshift(5);
    let mut chains = vec![urdf::parse(URDF, "two.urdf", None).unwrap()];
    for model in [HumanArm::Four, HumanArm::Seven] {
        for side in [Side::Right, Side::Left] {
            chains.push(builtin::human_arm(model, side, LENGTHS, Some(subject)).unwrap());
        }
    }
    for chain in &chains {
        for _ in 0..500 {
            let q = random_q(chain, &mut rng);
            let qd: Vec<f64> = (0..chain.dof()).map(|_| -2.0 + 4.0 * rng()).collect();
            let s = chain.state(&q).unwrap();
            let m = chain.mass_matrix(&s).unwrap().to_dmatrix();
            let qdv = nalgebra::DVector::from_vec(qd.clone());
            let from_m = 0.5 * qdv.dot(&(&m * &qdv));
            let direct = kinetic_energy(chain, &q, &qd);
            assert!(
                (from_m - direct).abs() <= 1e-9 * direct.max(1e-3),
                "{}: ½q̇ᵀMq̇ = {from_m}, Σ bodies = {direct}",
                chain.name
            );
            assert!((&m - m.transpose()).amax() < 1e-15);
            // Positive definite wherever the joints' twists are independent: the 4- and 7-DoF
            // arms lose that only on the gimbal set q2 = ±90° (q1 and q3 axes aligned).
            if (q[0..2].len() < 2) || (q[1].abs() - std::f64::consts::FRAC_PI_2).abs() > 1e-3 {
                assert!(
                    m.clone().cholesky().is_some(),
                    "{}: not SPD at {q:?}",
                    chain.name
                );
            }
        }
    }
}
