//! Products of the fixed-size blocks of the per-frame composition through nalgebra's dynamic
//! `gemm`, which runs the blocked `matrixmultiply` kernel: on these 35 × 107 blocks it is several
//! times faster than the unrolled fixed-size product.

use nalgebra::{DMatrixView, DMatrixViewMut, SMatrix};

/// `c ← alpha · a · b + beta · c`.
pub fn gemm<const M: usize, const K: usize, const N: usize>(
    alpha: f64,
    a: &SMatrix<f64, M, K>,
    b: &SMatrix<f64, K, N>,
    beta: f64,
    c: &mut SMatrix<f64, M, N>,
) {
    let av = DMatrixView::from_slice(a.as_slice(), M, K);
    let bv = DMatrixView::from_slice(b.as_slice(), K, N);
    let mut cv = DMatrixViewMut::from_slice(c.as_mut_slice(), M, N);
    cv.gemm(alpha, &av, &bv, beta);
}

/// `a · b`.
pub fn mul<const M: usize, const K: usize, const N: usize>(
    a: &SMatrix<f64, M, K>,
    b: &SMatrix<f64, K, N>,
) -> SMatrix<f64, M, N> {
    let mut c = SMatrix::<f64, M, N>::zeros();
    gemm(1.0, a, b, 0.0, &mut c);
    c
}

/// Columns `first..first + K` of `m`, copied as one contiguous run of the column-major storage
/// (nalgebra's `fixed_columns(..).into_owned()` copies element by element through an iterator).
pub fn columns<const R: usize, const C: usize, const K: usize>(
    m: &SMatrix<f64, R, C>,
    first: usize,
) -> SMatrix<f64, R, K> {
    SMatrix::<f64, R, K>::from_column_slice(&m.as_slice()[first * R..(first + K) * R])
}

/// `a · q · aᵀ` for a symmetric `q`.
pub fn sandwich<const M: usize>(a: &SMatrix<f64, M, M>, q: &SMatrix<f64, M, M>) -> SMatrix<f64, M, M> {
    // q aᵀ = (a q)ᵀ for symmetric q.
    let w = mul(a, q).transpose();
    mul(a, &w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_match_nalgebra() {
        let a = SMatrix::<f64, 5, 3>::from_fn(|i, j| (i * 3 + j) as f64 * 0.1 - 0.4);
        let b = SMatrix::<f64, 3, 4>::from_fn(|i, j| (i + 2 * j) as f64 * 0.3 - 1.0);
        assert!((mul(&a, &b) - a * b).abs().max() < 1e-14);
        let g = SMatrix::<f64, 5, 5>::from_fn(|i, j| ((i + 2 * j) % 3) as f64);
        let q = g * g.transpose();
        let s = SMatrix::<f64, 5, 5>::from_fn(|i, j| (i as f64 - j as f64) * 0.2);
        assert!((sandwich(&s, &q) - s * q * s.transpose()).abs().max() < 1e-12);
        assert_eq!(columns::<5, 3, 2>(&a, 1), a.fixed_columns::<2>(1).into_owned());
    }
}
