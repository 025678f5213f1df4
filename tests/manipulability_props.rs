//! Property tests over random Jacobians, weightings and directions: the paper's bounds, the
//! identities of the pseudo-ellipsoid, the zero-radius rule, and finiteness for any finite input.

use manipulens::manipulability::{Ellipsoid, Tolerance, Weighting};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

/// A Jacobian m×n with entries spread over many orders of magnitude (scale 10^e).
fn jacobian() -> impl Strategy<Value = DMatrix<f64>> {
    (1usize..=6, 1usize..=7, -150i32..150).prop_flat_map(|(m, n, e)| {
        proptest::collection::vec(-1.0f64..1.0, m * n)
            .prop_map(move |v| DMatrix::from_vec(m, n, v) * 10f64.powi(e))
    })
}

fn unit(m: usize) -> impl Strategy<Value = Vec<f64>> {
    proptest::collection::vec(-1.0f64..1.0, m)
        .prop_filter("non-zero", |v| v.iter().map(|x| x * x).sum::<f64>() > 1e-6)
        .prop_map(|v| {
            let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            v.into_iter().map(|x| x / n).collect()
        })
}

fn spd(n: usize) -> impl Strategy<Value = DMatrix<f64>> {
    proptest::collection::vec(-1.0f64..1.0, n * n).prop_map(move |v| {
        let a = DMatrix::from_vec(n, n, v);
        &a * a.transpose() + DMatrix::identity(n, n) * 0.05
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn bounds_identities_and_finiteness(
        (j, nu) in jacobian().prop_flat_map(|j| { let m = j.nrows(); (Just(j), unit(m)) })
    ) {
        let e = Ellipsoid::velocity(&j).unwrap();
        let d = e.radii_along(&nu).unwrap();
        prop_assert!(d.r.is_finite() && d.l.is_finite() && d.r >= 0.0 && d.l >= 0.0);
        let (rmin, rmax) = (e.smallest_radius(), e.largest_radius());
        let slack = 1e-12 * rmax;
        prop_assert!(rmin - slack <= d.l && d.l <= rmax + slack, "l={} not in [{}, {}]", d.l, rmin, rmax);
        prop_assert!(d.r <= rmax + slack);
        if d.r > 0.0 {
            let smallest_nonzero = e.radii()[e.rank() - 1];
            prop_assert!(d.r >= smallest_nonzero * (1.0 - 1e-12));
        }
        // l = sqrt(νᵀΛν), evaluated on the scaled Jacobian so Λ itself cannot overflow.
        let s = j.amax();
        if s > 0.0 {
            let js = &j / s;
            let v = DVector::from_vec(nu.clone());
            let direct = s * (v.transpose() * &js * js.transpose() * &v)[(0, 0)].max(0.0).sqrt();
            prop_assert!((d.l - direct).abs() <= 1e-10 * rmax + 1e-300, "l={} direct={}", d.l, direct);
        }
        if !e.is_singular() {
            if let Ok(force) = e.dual() {
                let rf = force.radius(&nu).unwrap();
                prop_assert!((d.l * rf - 1.0).abs() < 1e-9);
            }
        }
        let sens = e.sensitivity(&nu).unwrap();
        for v in [&sens.dr_dradius, &sens.dl_dradius, &sens.dr_dangle, &sens.dl_dangle].into_iter().flatten() {
            prop_assert!(v.iter().all(|x| x.is_finite()), "non-finite sensitivity {:?}", v);
        }
        for i in 0..e.dim() {
            let on_axis = e.radii_along(e.axis(i)).unwrap();
            prop_assert!((on_axis.l - e.radii()[i]).abs() <= 1e-10 * rmax);
            if e.radii()[i] > 0.0 {
                prop_assert!((on_axis.r - e.radii()[i]).abs() <= 1e-10 * rmax);
            } else {
                prop_assert_eq!(on_axis.r, 0.0);
            }
        }
    }

    #[test]
    fn weighted_ellipsoids_keep_the_bounds(
        (j, u, nu) in (1usize..=6, 1usize..=6).prop_flat_map(|(m, n)| (
            proptest::collection::vec(-1.0f64..1.0, m * n).prop_map(move |v| DMatrix::from_vec(m, n, v)),
            spd(n),
            unit(m),
        ))
    ) {
        let w = Weighting::spd(u.clone()).unwrap();
        let e = Ellipsoid::from_jacobian(&j, &w, Tolerance::default()).unwrap();
        let d = e.radii_along(&nu).unwrap();
        let slack = 1e-12 * e.largest_radius();
        prop_assert!(e.smallest_radius() - slack <= d.l && d.l <= e.largest_radius() + slack);
        let v = DVector::from_vec(nu);
        let direct = (v.transpose() * &j * &u * j.transpose() * &v)[(0, 0)].max(0.0).sqrt();
        prop_assert!((d.l - direct).abs() <= 1e-10 * e.largest_radius().max(1e-300));
    }

    /// J = U·diag(s)·Vᵀ with some s = 0: r = 0 unless ν ⟂ the null axes; never NaN.
    #[test]
    fn zero_radius_rule_on_constructed_singular_jacobians(
        m in 2usize..=6, zeros in 1usize..=5, seed in proptest::collection::vec(-1.0f64..1.0, 36),
        coeffs in proptest::collection::vec(-1.0f64..1.0, 6), lean in 1e-6f64..1.0,
    ) {
        let zeros = zeros.min(m - 1);
        let q = DMatrix::from_vec(6, 6, seed).qr().q();
        let u = q.view((0, 0), (m, m)).into_owned().qr().q();
        let s: Vec<f64> = (0..m).map(|i| if i < m - zeros { 0.1 + 0.1 * i as f64 } else { 0.0 }).collect();
        let j = &u * DMatrix::from_diagonal(&DVector::from_vec(s));
        let e = Ellipsoid::velocity(&j).unwrap();
        prop_assert_eq!(e.rank(), m - zeros);
        // A direction inside the range of J: r > 0 and finite.
        let mut in_range = DVector::zeros(m);
        for (i, c) in coeffs.iter().enumerate().take(m - zeros) { in_range += u.column(i) * (c + 1.5); }
        let in_range = in_range.normalize();
        let r = e.radius(in_range.as_slice()).unwrap();
        prop_assert!(r > 0.0 && r.is_finite());
        // Leaning on a null axis by more than the tolerance: r = 0, l stays finite and positive.
        let leaned = (&in_range * (1.0 - lean) + u.column(m - 1) * lean).normalize();
        let d = e.radii_along(leaned.as_slice()).unwrap();
        prop_assert_eq!(d.r, 0.0);
        prop_assert!(d.l > 0.0 && d.l.is_finite());
    }
}
