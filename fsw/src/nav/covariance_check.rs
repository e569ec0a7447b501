//! The covariance invariant check: every entry finite, the matrix symmetric and positive definite
//! (a bounded Cholesky factorization of the correlated states), and the variances-only check the
//! filter runs per frame.

#![allow(clippy::indexing_slicing)] // Fixed-size matrices indexed by `idx` constants (checked by the const assert in `state`) and loop bounds ≤ N.
use super::state::{Cov, N};

/// Whether every variance is finite and positive (branch-free: the same work every call).
pub(super) fn variances_ok(d: &[f64; N]) -> bool {
    d.iter().fold(true, |ok, &v| ok & v.is_finite() & (v > 0.0))
}

/// Result of the covariance invariant check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CovarianceFault {
    /// An entry is NaN or infinite.
    NonFinite,
    /// Not symmetric to 1e-9 relative.
    Asymmetric,
    /// Cholesky factorization failed.
    NotPositiveDefinite,
}

/// Checks that `p` is finite, symmetric and positive definite (Cholesky, bounded: n pivots).
///
/// A state uncorrelated with every other (a zero row off the diagonal: a sensor's parameters
/// before the sensor is first used) is a 1 × 1 diagonal block of `p`, positive definite exactly
/// when its variance is positive; the factorization runs on the other, correlated states only.
/// During the coast about half the states are such blocks, which cuts the factorization to a
/// tenth of the dense one; with every state correlated it is the dense factorization.
pub fn check_covariance(p: &Cov) -> Result<(), CovarianceFault> {
    check_covariance_in(p, &mut Scratch::new())
}

/// Working storage of the factorization in [`check_covariance_in`]: one covariance's worth,
/// kept by its owner so that a check does not clear 66 kB first (the factorization reads only
/// the lower triangle it has gathered; the rest is never read).
#[derive(Clone)]
pub(crate) struct Scratch([f64; N * N]);

impl Scratch {
    /// Zeroed storage.
    pub(crate) const fn new() -> Scratch {
        Scratch([0.0; N * N])
    }
}

impl core::fmt::Debug for Scratch {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("Scratch")
    }
}

/// [`check_covariance`] with the factorization's working storage given.
pub(crate) fn check_covariance_in(p: &Cov, scratch: &mut Scratch) -> Result<(), CovarianceFault> {
    // Finite: no entry has the all-ones exponent of an infinity or a NaN (an integer OR over the
    // storage, without an early exit, so that it vectorizes).
    const EXP: u64 = 0x7ff0_0000_0000_0000;
    let non_finite = p.as_slice().iter().fold(0u64, |acc, c| acc | u64::from(c.to_bits() & EXP == EXP));
    if non_finite != 0 {
        return Err(CovarianceFault::NonFinite);
    }
    // Symmetry: |a − b| ≤ 1e-9 √(p_ii p_jj) for each pair, entry i of column j (column-major
    // storage: column j is contiguous) against entry j of column i. Every writer of the
    // covariance writes it exactly symmetric, so the pass first asks for equality (which meets
    // the bound); the bound, compared squared (no square roots), is evaluated only for a matrix
    // that has an unequal pair.
    let data = p.as_slice();
    let mut all_equal = true;
    for j in 0..N {
        let col = &data[j * N..(j + 1) * N];
        for (i, &a) in col.iter().enumerate().skip(j + 1) {
            all_equal &= a == data[i * N + j];
        }
    }
    // The correlated states: a non-zero entry off the diagonal in the state's row or column. With
    // every pair equal, the row's zeros are the column's: the non-zero entries of each column are
    // counted (contiguous, branch-free).
    let mut correlated = [false; N];
    if all_equal {
        for (j, c) in correlated.iter_mut().enumerate() {
            let col = &data[j * N..(j + 1) * N];
            let nonzero = col.iter().fold(0usize, |n, &v| n + usize::from(v != 0.0));
            *c = nonzero > usize::from(col[j] != 0.0);
        }
    } else {
        for j in 0..N {
            let pjj = data[j * N + j];
            let mut any = false;
            for i in (j + 1)..N {
                let (a, b) = (data[j * N + i], data[i * N + j]);
                let tol2 = 1e-18 * (data[i * N + i] * pjj).max(1e-300);
                if (a - b) * (a - b) > tol2 {
                    return Err(CovarianceFault::Asymmetric);
                }
                let nz = a != 0.0 || b != 0.0;
                correlated[i] |= nz;
                any |= nz;
            }
            correlated[j] |= any;
        }
    }
    // The uncorrelated states: positive variances. The correlated ones, gathered (lower
    // triangle, column-major with stride m) into a copy for the factorization.
    let mut act = [0usize; N];
    let mut m = 0;
    for (i, &c) in correlated.iter().enumerate() {
        let d = data[i * N + i];
        if c {
            act[m] = i;
            m += 1;
        } else if d.is_nan() || d <= 0.0 {
            return Err(CovarianceFault::NotPositiveDefinite);
        }
    }
    let act = &act[..m];
    let buf = &mut scratch.0;
    for (jj, &j) in act.iter().enumerate() {
        let col = &data[j * N..(j + 1) * N];
        for (dst, &i) in buf[jj * m + jj..(jj + 1) * m].iter_mut().zip(&act[jj..]) {
            *dst = col[i];
        }
    }
    cholesky_in_place(&mut buf[..m * m], m)
}

/// Cholesky factorization of the `m × m` matrix whose lower triangle is stored column-major in
/// `l` (stride `m`), in place; a non-positive pivot means not positive definite. Right-looking,
/// so that the inner loops run down contiguous columns. Bounded: `m` pivots.
fn cholesky_in_place(l: &mut [f64], m: usize) -> Result<(), CovarianceFault> {
    for j in 0..m {
        let (left, right) = l.split_at_mut((j + 1) * m);
        let col_j = &mut left[j * m..];
        let d = col_j[j];
        if d.is_nan() || d <= 0.0 {
            return Err(CovarianceFault::NotPositiveDefinite);
        }
        let inv = 1.0 / libm::sqrt(d);
        for c in col_j[j..].iter_mut() {
            *c *= inv;
        }
        let col_j = &*col_j;
        // Trailing update: column k (k > j) of the lower triangle loses l_kj · column j. Two
        // columns per pass share the loads of column j; columns whose l_kj is zero are skipped.
        // Bounded: m/2 passes.
        let mut rest = right;
        let mut k = j + 1;
        while rest.len() >= 2 * m {
            let (pair, tail) = rest.split_at_mut(2 * m);
            let (ck, ck1) = pair.split_at_mut(m);
            let (a, b) = (col_j[k], col_j[k + 1]);
            if a != 0.0 || b != 0.0 {
                ck[k] -= a * col_j[k];
                for ((x, y), &c) in ck[k + 1..].iter_mut().zip(ck1[k + 1..].iter_mut()).zip(col_j[k + 1..].iter()) {
                    *x -= a * c;
                    *y -= b * c;
                }
            }
            rest = tail;
            k += 2;
        }
        if rest.len() == m {
            let a = col_j[k];
            for (x, &c) in rest[k..].iter_mut().zip(col_j[k..].iter()) {
                *x -= a * c;
            }
        }
    }
    Ok(())
}
