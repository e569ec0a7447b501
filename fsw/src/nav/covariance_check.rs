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
/// `l` (stride `m`), in place; a non-positive pivot means not positive definite. Left-looking:
/// column k takes the updates of the columns before it, four at a time, while it stays in the
/// first-level cache, then is scaled by its pivot; each entry receives its updates in the order
/// of the columns, as a right-looking factorization applies them. Columns whose entry in row k
/// is zero are skipped. Bounded: `m` columns, each `k` updates.
fn cholesky_in_place(l: &mut [f64], m: usize) -> Result<(), CovarianceFault> {
    let mut nz = [0usize; N];
    for k in 0..m {
        let (prev, rest) = l.split_at_mut(k * m);
        let col_k = &mut rest[k..m];
        // The earlier columns with a non-zero entry in row k, in order.
        let mut n = 0;
        for j in 0..k {
            if prev[j * m + k] != 0.0 {
                nz[n] = j;
                n += 1;
            }
        }
        let cols = &nz[..n];
        let len = m - k;
        let mut quads = cols.chunks_exact(4);
        for q in quads.by_ref() {
            let c0 = &prev[q[0] * m + k..][..len];
            let c1 = &prev[q[1] * m + k..][..len];
            let c2 = &prev[q[2] * m + k..][..len];
            let c3 = &prev[q[3] * m + k..][..len];
            let x = &mut col_k[..len];
            let (a0, a1, a2, a3) = (c0[0], c1[0], c2[0], c3[0]);
            for i in 0..len {
                x[i] = (((x[i] - a0 * c0[i]) - a1 * c1[i]) - a2 * c2[i]) - a3 * c3[i];
            }
        }
        for &j in quads.remainder() {
            let c = &prev[j * m + k..][..len];
            let a = c[0];
            for (x, &v) in col_k.iter_mut().zip(c) {
                *x -= a * v;
            }
        }
        let d = col_k[0];
        if d.is_nan() || d <= 0.0 {
            return Err(CovarianceFault::NotPositiveDefinite);
        }
        let inv = 1.0 / libm::sqrt(d);
        for c in col_k.iter_mut() {
            *c *= inv;
        }
    }
    Ok(())
}
