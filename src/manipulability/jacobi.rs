//! Cyclic Jacobi eigensolver for the small symmetric matrices of this module (n ≤ 6).
//!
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

    #[test]
    fn handles_repeated_and_zero_eigenvalues() {
        let mut a = [[0.0; MAX_DIM]; MAX_DIM];
        a[0][0] = 1.0;
        a[1][1] = 1.0;
        let (w, _) = symmetric_eigen(&mut a, 4);
        assert_eq!(&w[..4], &[1.0, 1.0, 0.0, 0.0]);
    }
}
