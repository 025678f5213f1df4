//! Eigensolvers for the small symmetric matrices of this module (n ≤ 6).
//!
//! * 3×3 (the arm models, the hot path): closed form — eigenvalues by the trigonometric
//!   solution of the characteristic cubic, eigenvectors by cross products of the rows of
//!   `A − λI`, orthonormalised. Used only when the eigenvalues are well separated (relative gap
//!   ≥ [`CLOSED_FORM_MIN_GAP`]), where its eigenvector error ε·‖A‖/gap is far below the
//!   orthogonality tolerance; otherwise, and for every other size, the cyclic Jacobi method.
//!
//! Cyclic Jacobi:
//! Chosen over a general tridiagonal QR because for n ≤ 6 it is faster (no allocation, a few
//! sweeps of plane rotations), has no special cases for clustered eigenvalues, and delivers
//! eigenvalues to within a few ε·‖A‖ and orthonormal eigenvectors — what the rank decision
//! needs.

use super::ellipsoid::MAX_DIM;

/// Square storage shared by the callers; only the leading `n×n` block is used.
pub(crate) type Square = [[f64; MAX_DIM]; MAX_DIM];

/// Beyond this many sweeps the matrix is returned as is (convergence is quadratic; 3×3 needs
/// about 4–6 sweeps, 6×6 about 6–9).
const MAX_SWEEPS: usize = 64;

/// Eigen-decomposition of the symmetric leading `n×n` block of `a` (destroyed).
/// Returns the eigenvalues (unsorted) and the eigenvectors as columns `v[row][k]`.
///
/// Dispatches to a size-specialised kernel so that the loops unroll for the common 3×3 case.
pub(crate) fn symmetric_eigen(a: &mut Square, n: usize) -> ([f64; MAX_DIM], Square) {
    if n == 3 {
        if let Some(done) = closed_form3(a) {
            return done;
        }
    }
    match n {
        1 => kernel::<1>(a),
        2 => kernel::<2>(a),
        3 => kernel::<3>(a),
        4 => kernel::<4>(a),
        5 => kernel::<5>(a),
        _ => kernel::<6>(a),
    }
}

// Index loops mirror the (p, q) notation of the rotation formulas.
#[allow(clippy::needless_range_loop)]
fn kernel<const N: usize>(a: &mut Square) -> ([f64; MAX_DIM], Square) {
    let n = N;
    let mut v = [[0.0; MAX_DIM]; MAX_DIM];
    for (i, row) in v.iter_mut().enumerate().take(n) {
        row[i] = 1.0;
    }
    for sweep in 0..MAX_SWEEPS {
        let (mut off, mut diag) = (0.0, 0.0);
        for p in 0..n {
            diag += a[p][p].abs();
            for q in p + 1..n {
                off += a[p][q].abs();
            }
        }
        // Converged once the off-diagonal mass is below rounding of the diagonal: the
        // remaining eigenvalue error is then O(off²/gap), far under ε·‖A‖.
        if off <= 1e-18 * diag || off == 0.0 {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p][q];
                if apq == 0.0 {
                    continue;
                }
                let small = 100.0 * apq.abs();
                // Once an element no longer changes either diagonal entry it is rounding
                // noise: drop it so that the iteration terminates with exact zeros.
                if sweep > 3
                    && a[p][p].abs() + small == a[p][p].abs()
                    && a[q][q].abs() + small == a[q][q].abs()
                {
                    a[p][q] = 0.0;
                    a[q][p] = 0.0;
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                let t = if theta.abs() > 1e150 {
                    0.5 / theta
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                a[p][p] -= t * apq;
                a[q][q] += t * apq;
                a[p][q] = 0.0;
                a[q][p] = 0.0;
                for r in 0..n {
                    if r != p && r != q {
                        let (arp, arq) = (a[r][p], a[r][q]);
                        a[r][p] = c * arp - s * arq;
                        a[p][r] = a[r][p];
                        a[r][q] = s * arp + c * arq;
                        a[q][r] = a[r][q];
                    }
                    let (vrp, vrq) = (v[r][p], v[r][q]);
                    v[r][p] = c * vrp - s * vrq;
                    v[r][q] = s * vrp + c * vrq;
                }
            }
        }
    }
    let mut values = [0.0; MAX_DIM];
    for (i, value) in values.iter_mut().enumerate().take(n) {
        *value = a[i][i];
    }
    (values, v)
}

/// Relative eigenvalue gap below which the 3×3 closed form defers to Jacobi.
pub(crate) const CLOSED_FORM_MIN_GAP: f64 = 1e-4;

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Unit eigenvector of `lambda`: the longest cross product of two rows of `A − λI`.
fn eigenvector3(a: &Square, lambda: f64) -> Option<[f64; 3]> {
    let row = |i: usize| {
        let mut r = [a[i][0], a[i][1], a[i][2]];
        r[i] -= lambda;
        r
    };
    let (r0, r1, r2) = (row(0), row(1), row(2));
    let best = [cross(r0, r1), cross(r0, r2), cross(r1, r2)]
        .into_iter()
        .max_by(|x, y| dot(*x, *x).total_cmp(&dot(*y, *y)))?;
    let n2 = dot(best, best);
    (n2 > 1e-30).then(|| best.map(|v| v / n2.sqrt()))
}

/// Closed-form eigen-decomposition of a symmetric 3×3 block; `None` when the eigenvalues are
/// too close for it to be accurate.
fn closed_form3(a: &Square) -> Option<([f64; MAX_DIM], Square)> {
    let p1 = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    let q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    let (d0, d1, d2) = (a[0][0] - q, a[1][1] - q, a[2][2] - q);
    let p2 = d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1;
    if p1 == 0.0 || p2 <= 0.0 {
        return None; // diagonal or scalar: Jacobi returns it exactly
    }
    let p = (p2 / 6.0).sqrt();
    let b = |i: usize, j: usize| (a[i][j] - if i == j { q } else { 0.0 }) / p;
    let det_b = b(0, 0) * (b(1, 1) * b(2, 2) - b(1, 2) * b(2, 1))
        - b(0, 1) * (b(1, 0) * b(2, 2) - b(1, 2) * b(2, 0))
        + b(0, 2) * (b(1, 0) * b(2, 1) - b(1, 1) * b(2, 0));
    let phi = (det_b / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
    let e1 = q + 2.0 * p * phi.cos();
    let e3 = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    let e2 = 3.0 * q - e1 - e3;
    let scale = e1.abs().max(e3.abs());
    if (e1 - e2).min(e2 - e3) < CLOSED_FORM_MIN_GAP * scale {
        return None;
    }
    let v1 = eigenvector3(a, e1)?;
    let v3 = eigenvector3(a, e3)?;
    // Orthonormal triple: v3 ⟂ v1, v2 = v3 × v1.
    let c = dot(v3, v1);
    let v3 = [v3[0] - c * v1[0], v3[1] - c * v1[1], v3[2] - c * v1[2]];
    let n3 = dot(v3, v3).sqrt();
    if n3 < 0.5 {
        return None;
    }
    let v3 = v3.map(|v| v / n3);
    let v2 = cross(v3, v1);
    let mut values = [0.0; MAX_DIM];
    values[..3].copy_from_slice(&[e1, e2, e3]);
    let mut vectors = [[0.0; MAX_DIM]; MAX_DIM];
    for r in 0..3 {
        vectors[r][0] = v1[r];
        vectors[r][1] = v2[r];
        vectors[r][2] = v3[r];
    }
    Some((values, vectors))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reconstructs_the_matrix_and_is_orthonormal() {
        let m = [[4.0, 1.0, -2.0], [1.0, 2.0, 0.5], [-2.0, 0.5, 3.0]];
        let mut a = [[0.0; MAX_DIM]; MAX_DIM];
        for i in 0..3 {
            a[i][..3].copy_from_slice(&m[i]);
        }
        let (w, v) = symmetric_eigen(&mut a, 3);
        for i in 0..3 {
            for j in 0..3 {
                let rec: f64 = (0..3).map(|k| v[i][k] * w[k] * v[j][k]).sum();
                assert!((rec - m[i][j]).abs() < 1e-14, "A[{i}][{j}]");
                let dot: f64 = (0..3).map(|k| v[k][i] * v[k][j]).sum();
                assert!((dot - if i == j { 1.0 } else { 0.0 }).abs() < 1e-14);
            }
        }
        // Trace and determinant are invariants.
        assert!((w[0] + w[1] + w[2] - 9.0).abs() < 1e-13);
        let det = 4.0 * (2.0 * 3.0 - 0.25) - 1.0 * (3.0 + 1.0) + -2.0 * (0.5 + 4.0);
        assert!((w[0] * w[1] * w[2] - det).abs() < 1e-12);
    }

    /// The closed form and Jacobi agree on well-separated spectra.
    #[test]
    fn closed_form_matches_jacobi() {
        let mut used = 0;
        for k in 0..200 {
            let t = k as f64 * 0.37;
            let m = [
                [1.0 + t.sin(), 0.3 * t.cos(), -0.2 * (2.0 * t).sin()],
                [0.3 * t.cos(), 0.5 + 0.4 * (1.3 * t).cos(), 0.1 * t.sin()],
                [
                    -0.2 * (2.0 * t).sin(),
                    0.1 * t.sin(),
                    0.2 + 0.1 * (0.7 * t).sin(),
                ],
            ];
            let mut a = [[0.0; MAX_DIM]; MAX_DIM];
            for i in 0..3 {
                a[i][..3].copy_from_slice(&m[i]);
            }
            let Some((wc, vc)) = closed_form3(&a) else {
                continue;
            };
            used += 1;
            let (wj, _) = kernel::<3>(&mut a.clone());
            let mut wj: Vec<f64> = wj[..3].to_vec();
            wj.sort_by(|x, y| y.total_cmp(x));
            for i in 0..3 {
                assert!((wc[i] - wj[i]).abs() < 1e-13, "eigenvalue {i} at k={k}");
                // A v = λ v
                for r in 0..3 {
                    let av: f64 = (0..3).map(|c| m[r][c] * vc[c][i]).sum();
                    assert!((av - wc[i] * vc[r][i]).abs() < 1e-11, "k={k} i={i}");
                }
            }
        }
        assert!(
            used > 150,
            "the closed form handled only {used} of 200 spectra"
        );
    }

    #[test]
    fn handles_repeated_and_zero_eigenvalues() {
        let mut a = [[0.0; MAX_DIM]; MAX_DIM];
        a[0][0] = 1.0;
        a[1][1] = 1.0;
        let (w, _) = symmetric_eigen(&mut a, 4);
        assert_eq!(&w[..4], &[1.0, 1.0, 0.0, 0.0]);
    }
}
