//! The manipulability math against closed forms, independent evaluations and finite
//! differences.

use approx::assert_relative_eq;
use manipulens::manipulability::{
    paper_sensitivity, unit_sphere, Ellipsoid, ManipulabilityError, Tolerance, Weighting,
};
use nalgebra::{DMatrix, Matrix2, Matrix3, Rotation3, Vector3};

fn rot2(a: f64) -> DMatrix<f64> {
    DMatrix::from_row_slice(2, 2, &[a.cos(), -a.sin(), a.sin(), a.cos()])
}

/// Ellipse with semi-axes a (along angle `alpha`) and b: r(φ) = ab / sqrt(b²cos²ψ + a²sin²ψ),
/// ψ = φ − α (the polar equation of an ellipse about its centre).
#[test]
fn ellipse_radius_matches_polar_equation() {
    let (a, b, alpha) = (0.7, 0.2, 0.4);
    let axes = rot2(alpha);
    let j = &axes * DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![a, b]));
    let e = Ellipsoid::velocity(&j).unwrap();
    assert_relative_eq!(e.radii()[0], a, max_relative = 1e-12);
    assert_relative_eq!(e.radii()[1], b, max_relative = 1e-12);
    for k in 0..72 {
        let phi = k as f64 * 5f64.to_radians();
        let nu = [phi.cos(), phi.sin()];
        let psi = phi - alpha;
        let expect_r = a * b / (b * b * psi.cos().powi(2) + a * a * psi.sin().powi(2)).sqrt();
        let expect_l = (a * a * psi.cos().powi(2) + b * b * psi.sin().powi(2)).sqrt();
        let got = e.radii_along(&nu).unwrap();
        assert_relative_eq!(got.r, expect_r, max_relative = 1e-12);
        assert_relative_eq!(got.l, expect_l, max_relative = 1e-12);
    }
}

#[test]
fn l_is_sqrt_nu_lambda_nu_and_inverse_force_radius() {
    let j = DMatrix::from_row_slice(
        3,
        4,
        &[
            0.3, -0.1, 0.05, 0.2, 0.0, 0.25, -0.3, 0.1, 0.12, 0.02, 0.07, -0.2,
        ],
    );
    let e = Ellipsoid::velocity(&j).unwrap();
    let lambda = &j * j.transpose();
    let force = e.dual().unwrap();
    for k in 0..50 {
        let v = Vector3::new(
            (k as f64 * 0.37).sin(),
            (k as f64 * 1.3).cos(),
            0.3 - k as f64 * 0.01,
        )
        .normalize();
        let l = e.pseudo_radius(v.as_slice()).unwrap();
        let direct = (v.transpose() * &lambda * v)[(0, 0)].sqrt();
        assert_relative_eq!(l, direct, max_relative = 1e-12);
        let r_force = force.radius(v.as_slice()).unwrap();
        assert_relative_eq!(l * r_force, 1.0, max_relative = 1e-12);
        // The ellipsoid radius solves xᵀΛ⁻¹x = 1 for x = r ν (paper eq. "mani").
        let r = e.radius(v.as_slice()).unwrap();
        let x = v * r;
        let q = (x.transpose() * lambda.clone().try_inverse().unwrap() * x)[(0, 0)];
        assert_relative_eq!(q, 1.0, max_relative = 1e-10);
    }
}

#[test]
fn principal_axes_give_l_equal_r_and_bounds() {
    let r = Rotation3::from_euler_angles(0.3, -0.7, 1.1);
    let axes = DMatrix::from_column_slice(3, 3, r.matrix().as_slice());
    let e = Ellipsoid::from_principal(&axes, &[0.05, 0.4, 0.2], Tolerance::default()).unwrap();
    assert_eq!(e.radii(), &[0.4, 0.2, 0.05][..]);
    for i in 0..3 {
        let nu = e.axis(i).to_vec();
        let got = e.radii_along(&nu).unwrap();
        assert_relative_eq!(got.r, e.radii()[i], max_relative = 1e-12);
        assert_relative_eq!(got.l, e.radii()[i], max_relative = 1e-12);
    }
}

#[test]
fn mobility_weighting_uses_inverse_mass() {
    let j = DMatrix::from_row_slice(2, 3, &[0.3, 0.1, -0.2, 0.05, 0.4, 0.1]);
    let m = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.1, 0.3, 1.5, -0.2, 0.1, -0.2, 0.8]);
    let e = Ellipsoid::from_jacobian(&j, &Weighting::mobility(&m).unwrap(), Tolerance::default())
        .unwrap();
    let lambda = &j * m.clone().try_inverse().unwrap() * j.transpose();
    let eig = lambda.clone().symmetric_eigen();
    let mut expect: Vec<f64> = eig.eigenvalues.iter().map(|l| l.sqrt()).collect();
    expect.sort_by(|a, b| b.total_cmp(a));
    for (got, want) in e.radii().iter().zip(&expect) {
        assert_relative_eq!(*got, *want, max_relative = 1e-12);
    }
    assert_relative_eq!(
        e.core_matrix(),
        lambda,
        max_relative = 1e-12,
        epsilon = 1e-15
    );
    let spd = Ellipsoid::from_jacobian(
        &j,
        &Weighting::spd(m.clone().try_inverse().unwrap()).unwrap(),
        Tolerance::default(),
    )
    .unwrap();
    for (a, b) in spd.radii().iter().zip(e.radii()) {
        assert_relative_eq!(*a, *b, max_relative = 1e-12);
    }
}

#[test]
fn zero_radius_rule() {
    // Rank 1 in the plane: J maps everything onto the x axis.
    let j = DMatrix::from_row_slice(2, 2, &[0.4, 0.3, 0.0, 0.0]);
    let e = Ellipsoid::velocity(&j).unwrap();
    assert_eq!(e.rank(), 1);
    assert_eq!(e.radii()[1], 0.0);
    assert_relative_eq!(e.radius(&[1.0, 0.0]).unwrap(), 0.5, max_relative = 1e-12);
    assert_eq!(e.radius(&[0.0, 1.0]).unwrap(), 0.0);
    let t = 1e-3_f64;
    assert_eq!(e.radius(&[t.cos(), t.sin()]).unwrap(), 0.0);
    // l stays continuous: l(ν) = 0.5·|cos t|.
    assert_relative_eq!(
        e.pseudo_radius(&[t.cos(), t.sin()]).unwrap(),
        0.5 * t.cos(),
        max_relative = 1e-12
    );
    assert_eq!(e.condition_number(), None);
    assert_eq!(e.inverse_condition_number(), 0.0);
    assert!(matches!(
        e.dual(),
        Err(ManipulabilityError::Singular { rank: 1, dim: 2 })
    ));
    // J = 0: everything collapses, nothing is NaN.
    let z = Ellipsoid::velocity(&DMatrix::zeros(3, 3)).unwrap();
    let d = z.radii_along(&[0.0, 0.0, 1.0]).unwrap();
    assert_eq!((d.r, d.l, z.rank()), (0.0, 0.0, 0));
}

#[test]
fn whole_body_measures() {
    let j = DMatrix::from_row_slice(3, 3, &[0.3, -0.1, 0.05, 0.0, 0.25, -0.3, 0.12, 0.02, 0.07]);
    let e = Ellipsoid::velocity(&j).unwrap();
    let w = (&j * j.transpose()).determinant().sqrt();
    assert_relative_eq!(e.yoshikawa().unwrap(), w, max_relative = 1e-12);
    let sv = j.clone().svd(false, false).singular_values;
    let (smax, smin) = (sv.max(), sv.min());
    assert_relative_eq!(
        e.condition_number().unwrap(),
        smax / smin,
        max_relative = 1e-10
    );
    assert_relative_eq!(e.smallest_radius(), smin, max_relative = 1e-10);
    assert_relative_eq!(e.largest_radius(), smax, max_relative = 1e-12);
}

#[test]
fn fast_paths_agree_with_general_path() {
    let j3 = Matrix3::new(0.3, -0.1, 0.05, 0.0, 0.25, -0.3, 0.12, 0.02, 0.07);
    let a = Ellipsoid::from_jacobian3(&j3).unwrap();
    let b = Ellipsoid::velocity(&DMatrix::from_column_slice(3, 3, j3.as_slice())).unwrap();
    for i in 0..3 {
        assert_relative_eq!(a.radii()[i], b.radii()[i], max_relative = 1e-12);
        for k in 0..3 {
            assert_relative_eq!(a.axis(i)[k], b.axis(i)[k], epsilon = 1e-10);
        }
    }
    let j2 = Matrix2::new(0.1, 0.2, -0.3, 0.05);
    let c = Ellipsoid::from_static_jacobian(&j2, Tolerance::default()).unwrap();
    let d = Ellipsoid::velocity(&DMatrix::from_column_slice(2, 2, j2.as_slice())).unwrap();
    assert_relative_eq!(c.radii()[0], d.radii()[0], max_relative = 1e-12);
    assert_relative_eq!(c.radii()[1], d.radii()[1], max_relative = 1e-12);
}

#[test]
fn invalid_input_is_a_typed_error() {
    let j = DMatrix::from_row_slice(2, 2, &[0.4, 0.3, 0.1, 0.2]);
    let e = Ellipsoid::velocity(&j).unwrap();
    assert!(matches!(
        e.radius(&[0.0, 0.0]),
        Err(ManipulabilityError::ZeroDirection)
    ));
    assert!(matches!(
        e.radius(&[1.0, 1.0]),
        Err(ManipulabilityError::NotUnit(_))
    ));
    assert!(matches!(
        e.radius(&[1.0, 0.0, 0.0]),
        Err(ManipulabilityError::SizeMismatch { .. })
    ));
    assert!(matches!(
        e.pseudo_radius(&[f64::NAN, 1.0]),
        Err(ManipulabilityError::NonFinite(_))
    ));
    let nan = DMatrix::from_row_slice(1, 2, &[f64::NAN, 1.0]);
    assert!(matches!(
        Ellipsoid::velocity(&nan),
        Err(ManipulabilityError::NonFinite(_))
    ));
    assert!(matches!(
        Ellipsoid::velocity(&DMatrix::zeros(7, 2)),
        Err(ManipulabilityError::UnsupportedDimension(7))
    ));
    assert!(matches!(
        Ellipsoid::velocity(&DMatrix::zeros(0, 2)),
        Err(ManipulabilityError::Empty { .. })
    ));
    let not_spd = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
    assert!(matches!(
        Weighting::spd(not_spd),
        Err(ManipulabilityError::NotPositiveDefinite(_))
    ));
    let asym = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]);
    assert!(matches!(
        Weighting::mobility(&asym),
        Err(ManipulabilityError::NotSymmetric(_))
    ));
    let w3 = Weighting::spd(DMatrix::identity(3, 3)).unwrap();
    assert!(matches!(
        Ellipsoid::from_jacobian(&j, &w3, Tolerance::default()),
        Err(ManipulabilityError::SizeMismatch { .. })
    ));
    let indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -0.5]);
    assert!(matches!(
        Ellipsoid::from_core(&indefinite, Tolerance::default()),
        Err(ManipulabilityError::NotPositiveSemidefinite(_))
    ));
    assert!(Tolerance::new(0.0, 1e-8).is_err());
}

/// ∂r/∂rᵢ and ∂l/∂rᵢ against central differences of the real implementation (radii perturbed,
/// axes fixed).
#[test]
fn radius_sensitivities_match_finite_differences() {
    let rot = Rotation3::from_euler_angles(0.2, 0.5, -0.4);
    let axes = DMatrix::from_column_slice(3, 3, rot.matrix().as_slice());
    let radii = [0.5, 0.2, 0.03];
    let nu = Vector3::new(0.3, -0.5, 0.8).normalize();
    let base = Ellipsoid::from_principal(&axes, &radii, Tolerance::default()).unwrap();
    let s = base.sensitivity(nu.as_slice()).unwrap();
    let (dr, dl) = (s.dr_dradius.unwrap(), s.dl_dradius.unwrap());
    let h = 1e-6;
    for i in 0..3 {
        let at = |d: f64| {
            let mut rr = radii;
            rr[i] += d;
            Ellipsoid::from_principal(&axes, &rr, Tolerance::default())
                .unwrap()
                .radii_along(nu.as_slice())
                .unwrap()
        };
        let (p, m) = (at(h), at(-h));
        // `base.radii()` is sorted; find the slot holding radius i.
        let slot = base.radii().iter().position(|&r| r == radii[i]).unwrap();
        // Central differences carry ~ε·r/h of rounding noise: an absolute floor of 1e-9.
        assert_relative_eq!(
            dr[slot],
            (p.r - m.r) / (2.0 * h),
            max_relative = 1e-6,
            epsilon = 1e-9
        );
        assert_relative_eq!(
            dl[slot],
            (p.l - m.l) / (2.0 * h),
            max_relative = 1e-6,
            epsilon = 1e-9
        );
    }
}

/// ∂r/∂θᵢ and ∂l/∂θᵢ: the paper's closed forms against differences of U_r / U_l written out
/// independently, with each θᵢ perturbed alone as in the paper's derivation.
#[test]
fn angle_sensitivities_match_finite_differences() {
    let radii = [0.6_f64, 0.25, 0.08];
    let theta = [1.1_f64, 0.7, 1.9];
    let r_of = |t: &[f64; 3]| {
        1.0 / (0..3)
            .map(|i| t[i].cos().powi(2) / radii[i].powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let l_of = |t: &[f64; 3]| {
        (0..3)
            .map(|i| radii[i].powi(2) * t[i].cos().powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let cos: Vec<f64> = theta.iter().map(|t| t.cos()).collect();
    let s = paper_sensitivity(&radii, &cos, r_of(&theta), l_of(&theta));
    let h = 1e-6;
    for i in 0..3 {
        let (mut p, mut m) = (theta, theta);
        p[i] += h;
        m[i] -= h;
        // θ ∈ [0, π], where the closed forms use sin θ = +sqrt(1 − cos²θ).
        assert_relative_eq!(
            s.dr_dangle.as_ref().unwrap()[i],
            (r_of(&p) - r_of(&m)) / (2.0 * h),
            max_relative = 1e-6
        );
        assert_relative_eq!(
            s.dl_dangle.as_ref().unwrap()[i],
            (l_of(&p) - l_of(&m)) / (2.0 * h),
            max_relative = 1e-6
        );
    }
}

/// Rotating a real ellipse by δ moves every θᵢ; the chain rule through the paper's ∂/∂θᵢ must
/// reproduce the change of the implementation's r and l.
#[test]
fn rotating_the_ellipse_follows_the_angle_sensitivities() {
    let (a, b, alpha) = (0.5, 0.1, 0.3);
    let nu = [0.8_f64.cos(), 0.8_f64.sin()];
    let make =
        |ang: f64| Ellipsoid::from_principal(&rot2(ang), &[a, b], Tolerance::default()).unwrap();
    let thetas = |e: &Ellipsoid| -> Vec<f64> {
        (0..2)
            .map(|i| {
                (e.axis(i)[0] * nu[0] + e.axis(i)[1] * nu[1])
                    .clamp(-1.0, 1.0)
                    .acos()
            })
            .collect()
    };
    let h = 1e-6;
    let (e0, ep, em) = (make(alpha), make(alpha + h), make(alpha - h));
    let s = e0.sensitivity(&nu).unwrap();
    let (tp, tm) = (thetas(&ep), thetas(&em));
    let chain = |d: &[f64]| {
        (0..2)
            .map(|i| d[i] * (tp[i] - tm[i]) / (2.0 * h))
            .sum::<f64>()
    };
    let fd_r = (ep.radius(&nu).unwrap() - em.radius(&nu).unwrap()) / (2.0 * h);
    let fd_l = (ep.pseudo_radius(&nu).unwrap() - em.pseudo_radius(&nu).unwrap()) / (2.0 * h);
    assert_relative_eq!(
        chain(s.dr_dangle.as_ref().unwrap()),
        fd_r,
        max_relative = 1e-5
    );
    assert_relative_eq!(
        chain(s.dl_dangle.as_ref().unwrap()),
        fd_l,
        max_relative = 1e-5
    );
}

#[test]
fn sensitivity_is_undefined_where_r_is_zero() {
    let j = DMatrix::from_row_slice(2, 2, &[0.4, 0.3, 0.0, 0.0]);
    let e = Ellipsoid::velocity(&j).unwrap();
    let s = e.sensitivity(&[0.0, 1.0]).unwrap();
    assert!(s.dr_dradius.is_none() && s.dr_dangle.is_none());
    assert!(s.dl_dradius.is_none(), "l = 0 along the collapsed axis");
    let s = e.sensitivity(&[0.6, 0.8]).unwrap();
    assert!(s.dr_dradius.is_none());
    assert!(s.dl_dradius.is_some());
}

fn edge_counts(tris: &[[u32; 3]]) -> std::collections::HashMap<(u32, u32), i32> {
    let mut m = std::collections::HashMap::new();
    for t in tris {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            // +1 for a→b, −1 for b→a: a closed, consistently oriented mesh sums to 0 per edge.
            *m.entry((a.min(b), a.max(b))).or_insert(0) += if a < b { 1 } else { -1 };
        }
    }
    m
}

#[test]
fn meshes_are_closed_outward_and_on_the_surfaces() {
    let sphere = unit_sphere(8).unwrap();
    assert_eq!(sphere.vertices.len(), 2 + 7 * 16);
    assert!(edge_counts(&sphere.triangles).values().all(|&v| v == 0));
    let j = DMatrix::from_row_slice(3, 3, &[0.3, -0.1, 0.05, 0.0, 0.25, -0.3, 0.12, 0.02, 0.07]);
    let e = Ellipsoid::velocity(&j).unwrap();
    let c = [0.1, -0.2, 0.3];
    let inv = (&j * j.transpose()).try_inverse().unwrap();
    let ell = e.mesh(12, c).unwrap();
    for v in &ell.vertices {
        let x = nalgebra::DVector::from_vec(vec![v[0] - c[0], v[1] - c[1], v[2] - c[2]]);
        assert_relative_eq!(
            (x.transpose() * &inv * &x)[(0, 0)],
            1.0,
            max_relative = 1e-10
        );
    }
    let pseudo = e.pseudo_mesh(12, c).unwrap();
    for v in &pseudo.vertices {
        let x = Vector3::new(v[0] - c[0], v[1] - c[1], v[2] - c[2]);
        let l = e.pseudo_radius(x.normalize().as_slice()).unwrap();
        assert_relative_eq!(x.norm(), l, max_relative = 1e-10);
    }
    for mesh in [&ell, &pseudo] {
        assert_eq!(mesh.triangles, unit_sphere(12).unwrap().triangles);
        for t in &mesh.triangles {
            let p = |i: u32| Vector3::from(mesh.vertices[i as usize]) - Vector3::from(c);
            let n = (p(t[1]) - p(t[0])).cross(&(p(t[2]) - p(t[0])));
            let centroid = (p(t[0]) + p(t[1]) + p(t[2])) / 3.0;
            assert!(n.dot(&centroid) > 0.0, "triangle {t:?} faces inwards");
        }
    }
    assert!(unit_sphere(2).is_err());
    let e2 = Ellipsoid::velocity(&DMatrix::identity(2, 2)).unwrap();
    assert!(e2.mesh(8, [0.0; 3]).is_err());
}
