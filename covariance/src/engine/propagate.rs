//! The covariance arithmetic on `C_A`: the structured propagation with an interval's map and its
//! dense reference, the measurement update, covariance shaping at an event, and the
//! positive semi-definiteness check.

use crate::engine::noise::FastQ;
use crate::engine::replay::MapOp;
use crate::layout::{H, LOCAL_TO_AUG, N, NA, T, loc};
use crate::lin::LocalRows;
use fsw::nav::idx;
use interfaces::{Mat3, Vec3};
use nalgebra::{DMatrix, SMatrix};

/// `C[i, j] ← f_i f_j C[i, j]` (exactly symmetric: the factor is one product either way).
pub(crate) fn scale_sym(c: &mut DMatrix<f64>, f: &[f64]) {
    if f.iter().all(|&v| v == 1.0) {
        return;
    }
    let n = c.nrows();
    for (j, col) in c.as_mut_slice().chunks_exact_mut(n).enumerate() {
        let fj = f[j];
        for (v, fi) in col.iter_mut().zip(f) {
            *v *= fi * fj;
        }
    }
}

/// `Zᵀ = C_{:,l} Φᵀ` by the blocked product, over the rows of `C` correlated with some local
/// state (the others' rows of `Zᵀ` are zero: a sensor's parameters before its first use).
fn zt_dense(c: &DMatrix<f64>, phi: &LocalRows<{ loc::NF }>) -> DMatrix<f64> {
    const NF: usize = loc::NF;
    // Columns of C at the local indices (contiguous), then Zᵀ = G Φᵀ, over the rows of C that
    // are correlated with some local state (the others' rows of Zᵀ are zero: a sensor's
    // parameters before its first use, about a third of the states in the coast).
    let mut mag = [0.0f64; NA];
    {
        let cs = c.as_slice();
        for &l in &LOCAL_TO_AUG {
            for (m, v) in mag.iter_mut().zip(&cs[l * NA..(l + 1) * NA]) {
                *m = m.max(v.abs());
            }
        }
    }
    let rows: Vec<usize> = (0..NA).filter(|&a| mag[a] != 0.0).collect();
    let nr = rows.len();
    let mut g = DMatrix::<f64>::zeros(nr, loc::NL);
    {
        let cs = c.as_slice();
        for (gc, &a) in g.as_mut_slice().chunks_exact_mut(nr.max(1)).zip(LOCAL_TO_AUG.iter()) {
            let col = &cs[a * NA..(a + 1) * NA];
            for (v, &i) in gc.iter_mut().zip(&rows) {
                *v = col[i];
            }
        }
    }
    let phi_t = phi.transpose();
    let mut zr = DMatrix::<f64>::zeros(nr, NF);
    zr.gemm(1.0, &g, &phi_t, 0.0);
    let mut zt = DMatrix::<f64>::zeros(NA, NF);
    for (dst, src) in zt.as_mut_slice().chunks_exact_mut(NA).zip(zr.as_slice().chunks_exact(nr.max(1))) {
        for (v, &a) in src.iter().zip(&rows) {
            dst[a] = *v;
        }
    }
    zt
}

/// `C ← Φ C Φᵀ + Q` for a map whose fast rows are `phi` (over the local vector), whose slow rows
/// are the diagonal factors `slow` (sites excepted) and the site rotations, and whose white noise
/// `q` reaches the fast states (its kinds weighted by `weights`: see [`Replay::q_weights`]).
///
/// `C` is symmetric, so its columns at the local indices are its local rows: `Zᵀ = C_{:,l} Φᵀ`
/// (`NA × 35`) gives the new fast columns, `Φ Zᵀ_l + Q` the new fast block; the slow-slow block
/// is only scaled and rotated. Only the fast block is symmetrized: every other entry is written
/// from the same operands on both sides.
pub(crate) fn propagate(c: &mut DMatrix<f64>, m: &MapOp, weights: &[f64]) {
    const NF: usize = loc::NF;
    let (phi, q, slow, rot_t, rot_h) = (&m.phi, &m.q, &m.slow, &m.rot_t, &m.rot_h);
    let fast = &LOCAL_TO_AUG[..NF];
    let mut is_fast = [false; NA];
    for &a in fast {
        is_fast[a] = true;
    }
    let sites = [(T + idx::SITE, rot_t), (H + idx::SITE, rot_h)];
    let mut is_site = [false; NA];
    for (b, _) in sites {
        is_site[b..b + 3].fill(true);
    }
    let mut zt = match &m.sparse {
        Some(cols) => zt_sparse(c, phi, cols),
        None => zt_dense(c, phi),
    };
    // New fast block: Φ Zᵀ_l + Q, symmetrized.
    let zt_l = SMatrix::<f64, { loc::NL }, NF>::from_fn(|l, i| zt[(LOCAL_TO_AUG[l], i)]);
    let mut cff = crate::mm::mul(phi, &zt_l);
    add_noise(&mut cff, q, weights);
    // Slow-slow block: D C D with the sites rotated (rows, then columns).
    let f: Vec<f64> = (0..NA).map(|a| if is_fast[a] || is_site[a] { 1.0 } else { slow[a] }).collect();
    // (The fast rows and columns, whose factor is one, are rewritten below.)
    scale_sym(c, &f);
    rotate_sites_slow(c, &sites, &is_fast);
    symmetrize_sites(c, &sites);
    // New fast columns and rows: the slow rows of Zᵀ scaled or rotated, the fast block.
    fast_columns(&mut zt, fast, &f, &sites, &cff);
    write_fast(c, &zt, fast);
}

/// `Zᵀ = C_{:,l} Φᵀ` from the nonzeros of `Φ` by local column (`cols`): `Zᵀ[:, i] = Σ_l Φ[i, l]
/// C[:, l]`, an axpy down a column of `C` per nonzero of `Φ`.
fn zt_sparse(c: &DMatrix<f64>, phi: &LocalRows<{ loc::NF }>, cols: &[(usize, Vec<usize>)]) -> DMatrix<f64> {
    const NF: usize = loc::NF;
    let mut zt = DMatrix::<f64>::zeros(NA, NF);
    let cs = c.as_slice();
    let zs = zt.as_mut_slice();
    for (l, rows) in cols {
        let a = LOCAL_TO_AUG[*l];
        let col = &cs[a * NA..(a + 1) * NA];
        for &i in rows {
            let f = phi[(i, *l)];
            for (z, v) in zs[i * NA..(i + 1) * NA].iter_mut().zip(col) {
                *z += f * v;
            }
        }
    }
    zt
}

/// Rotates the slow rows, then the slow columns, of `C` at each site block by its rotation.
fn rotate_sites_slow(c: &mut DMatrix<f64>, sites: &[(usize, &Mat3); 2], is_fast: &[bool; NA]) {
    for &(base, rot) in sites {
        for j in 0..NA {
            if is_fast[j] {
                continue;
            }
            let v = rot * Vec3::new(c[(base, j)], c[(base + 1, j)], c[(base + 2, j)]);
            for k in 0..3 {
                c[(base + k, j)] = v[k];
            }
        }
        for i in 0..NA {
            if is_fast[i] {
                continue;
            }
            let v = rot * Vec3::new(c[(i, base)], c[(i, base + 1)], c[(i, base + 2)]);
            for k in 0..3 {
                c[(i, base + k)] = v[k];
            }
        }
    }
}

/// Symmetrizes the site-site blocks of `C` (both sites' rows and columns).
fn symmetrize_sites(c: &mut DMatrix<f64>, sites: &[(usize, &Mat3); 2]) {
    for &(b1, _) in sites {
        for &(b2, _) in sites {
            for i in b1..b1 + 3 {
                for j in b2..b2 + 3 {
                    if (i, j) < (j, i) {
                        let m = 0.5 * (c[(i, j)] + c[(j, i)]);
                        c[(i, j)] = m;
                        c[(j, i)] = m;
                    }
                }
            }
        }
    }
}

/// The new fast columns in `Zᵀ`: its slow rows scaled by `f` or rotated at the sites, its fast
/// rows (`fast`) the symmetrized fast block `cff`.
fn fast_columns(zt: &mut DMatrix<f64>, fast: &[usize], f: &[f64], sites: &[(usize, &Mat3); 2], cff: &FastQ) {
    const NF: usize = loc::NF;
    for col in zt.as_mut_slice().chunks_exact_mut(NA) {
        for (v, fa) in col.iter_mut().zip(f) {
            *v *= fa;
        }
    }
    for &(base, rot) in sites {
        for i in 0..NF {
            let v = rot * Vec3::new(zt[(base, i)], zt[(base + 1, i)], zt[(base + 2, i)]);
            for k in 0..3 {
                zt[(base + k, i)] = v[k];
            }
        }
    }
    for i in 0..NF {
        for (j, &b) in fast.iter().enumerate() {
            zt[(b, i)] = 0.5 * (cff[(j, i)] + cff[(i, j)]);
        }
    }
}

/// Writes the new fast columns `Zᵀ` into `C` as its fast columns and rows.
fn write_fast(c: &mut DMatrix<f64>, zt: &DMatrix<f64>, fast: &[usize]) {
    for (i, &a) in fast.iter().enumerate() {
        c.column_mut(a).copy_from(&zt.column(i));
    }
    for (i, &a) in fast.iter().enumerate() {
        for r in 0..NA {
            c[(a, r)] = zt[(r, i)];
        }
    }
}

/// `out += Σ_k w_k q_k`: a kind of weight one added as it is and one of weight zero not at all
/// (a run with some kinds off adds none of theirs).
fn add_noise(out: &mut FastQ, q: &[FastQ], weights: &[f64]) {
    assert_eq!(q.len(), weights.len(), "a map's noise kinds and the replay's weights differ");
    for (qg, &w) in q.iter().zip(weights) {
        if w == 1.0 {
            *out += qg;
        } else if w != 0.0 {
            *out += qg * w;
        }
    }
}

/// `C ← Φ C Φᵀ + Q` with the interval's map formed as a full transition matrix (the dense
/// reference implementation).
pub(crate) fn propagate_dense(c: &mut DMatrix<f64>, m: &MapOp, weights: &[f64]) {
    let mut phi = DMatrix::<f64>::zeros(NA, NA);
    for a in 0..NA {
        phi[(a, a)] = m.slow[a];
    }
    for (base, rot) in [(T + idx::SITE, m.rot_t), (H + idx::SITE, m.rot_h)] {
        for i in 0..3 {
            for j in 0..3 {
                phi[(base + i, base + j)] = rot[(i, j)];
            }
        }
    }
    let mut qf = FastQ::zeros();
    add_noise(&mut qf, &m.q, weights);
    let mut q = DMatrix::<f64>::zeros(NA, NA);
    for i in 0..loc::NF {
        let a = LOCAL_TO_AUG[i];
        for col in 0..NA {
            phi[(a, col)] = 0.0;
        }
        for (l, &b) in LOCAL_TO_AUG.iter().enumerate() {
            phi[(a, b)] = m.phi[(i, l)];
        }
        for j in 0..loc::NF {
            q[(a, LOCAL_TO_AUG[j])] = qf[(i, j)];
        }
    }
    let out = &phi * &*c * phi.transpose() + q;
    *c = out;
    symmetrize(c);
}

fn symmetrize(c: &mut DMatrix<f64>) {
    let n = c.nrows();
    for i in 0..n {
        for j in 0..i {
            let m = 0.5 * (c[(i, j)] + c[(j, i)]);
            c[(i, j)] = m;
            c[(j, i)] = m;
        }
    }
}

/// Zeroes rows and columns `first..first+k` and sets their block to `block`.
pub(crate) fn reset_block(c: &mut DMatrix<f64>, first: usize, k: usize, block: &DMatrix<f64>) {
    for i in first..first + k {
        c.row_mut(i).fill(0.0);
        c.column_mut(i).fill(0.0);
    }
    for i in 0..k {
        for j in 0..k {
            c[(first + i, first + j)] = block[(i, j)];
        }
    }
}

/// Covariance of `W X` for a sparse `W` given as rows of (augmented index, coefficient).
pub(crate) fn quad(c: &DMatrix<f64>, w: &[Vec<(usize, f64)>]) -> DMatrix<f64> {
    let n = w.len();
    let mut out = DMatrix::<f64>::zeros(n, n);
    for (i, wi) in w.iter().enumerate() {
        for (j, wj) in w.iter().enumerate() {
            let mut s = 0.0;
            for &(a, ca) in wi {
                for &(b, cb) in wj {
                    s += ca * cb * c[(a, b)];
                }
            }
            out[(i, j)] = s;
        }
    }
    out
}

/// Rows `rot · (Σ_k coeff_k · x_{base_k..base_k+3})`.
pub(crate) fn rows3(rot: &Mat3, terms: &[(usize, f64)]) -> Vec<Vec<(usize, f64)>> {
    (0..3)
        .map(|i| {
            let mut row = Vec::new();
            for &(base, coeff) in terms {
                for j in 0..3 {
                    let v = rot[(i, j)] * coeff;
                    if v != 0.0 {
                        row.push((base + j, v));
                    }
                }
            }
            row
        })
        .collect()
}

pub(crate) fn mat3_of(d: &DMatrix<f64>) -> Mat3 {
    Mat3::from_fn(|i, j| d[(i, j)])
}

/// `C_A` update (Eq. 2.59) with gain `k`, truth sensitivity `ht`, filter sensitivity `hh` and
/// noise covariance `r` (masked by the sources).
///
/// With `W = [H_t, −Ĥ]` the residual's sensitivity and `U = [0; K; 0]` the gain's embedding,
/// `C ← (I + U W) C (I + U W)ᵀ + U R Uᵀ = C + U Yᵀ + Y Uᵀ` with `V = C Wᵀ`, `S = W V + R` and
/// `Y = V + ½ U S`: a symmetric rank-2m correction of the navigation rows and columns, written
/// from the same terms on both sides (exactly symmetric).
pub(crate) fn update_ca<const R: usize>(
    c: &mut DMatrix<f64>,
    k: &SMatrix<f64, N, R>,
    ht: &[(usize, SMatrix<f64, R, 1>)],
    hh: &SMatrix<f64, R, N>,
    r: &SMatrix<f64, R, R>,
) {
    // W as sparse columns: (augmented index, column of W).
    let mut w: Vec<(usize, SMatrix<f64, R, 1>)> = ht.to_vec();
    for j in 0..N {
        let col = -hh.column(j);
        if col.iter().any(|v| *v != 0.0) {
            w.push((H + j, col.into_owned()));
        }
    }
    // V = C Wᵀ (NA × m), from the columns of C (C symmetric).
    let mut v = DMatrix::<f64>::zeros(NA, R);
    for (a, wc) in &w {
        let ca = c.column(*a);
        for i in 0..R {
            if wc[i] != 0.0 {
                v.column_mut(i).axpy(wc[i], &ca, 1.0);
            }
        }
    }
    // S = W V + R.
    let mut sm = *r;
    for (a, wc) in &w {
        for i in 0..R {
            for j in 0..R {
                sm[(i, j)] += wc[i] * v[(*a, j)];
            }
        }
    }
    // Y = V + ½ U S (U nonzero in the navigation rows only).
    let ks = k * sm * 0.5;
    let mut y = v;
    for i in 0..N {
        for j in 0..R {
            y[(H + i, j)] += ks[(i, j)];
        }
    }
    // Column by column: d = K y[col, :]ᵀ + Y_H u[col, :]ᵀ (contiguous down the navigation rows).
    let yh = SMatrix::<f64, N, R>::from_fn(|i, j| y[(H + i, j)]);
    let cn = c.nrows();
    let cs = c.as_mut_slice();
    let mut d = [0.0; N];
    for col in 0..NA {
        d.fill(0.0);
        for j in 0..R {
            let a = y[(col, j)];
            let b = if (H..H + N).contains(&col) { k[(col - H, j)] } else { 0.0 };
            let kj = &k.as_slice()[j * N..(j + 1) * N];
            let hj = &yh.as_slice()[j * N..(j + 1) * N];
            for ((di, ki), hi) in d.iter_mut().zip(kj).zip(hj) {
                *di += ki * a + hi * b;
            }
        }
        for (i, di) in d.iter().enumerate() {
            cs[col * cn + H + i] += di;
        }
        if !(H..H + N).contains(&col) {
            for (i, di) in d.iter().enumerate() {
                cs[(H + i) * cn + col] += di;
            }
        }
    }
}

/// Tolerance of the positive semi-definiteness check: the smallest eigenvalue of the covariance
/// scaled to unit diagonal may be this far below zero (round-off of ~1e5 operations on entries of
/// order one is ~1e-11; a real loss of definiteness from a wrong transition is of order one).
pub const PSD_TOL: f64 = 1e-9;

/// Whether `c` is symmetric positive semi-definite to `tol`: with every state scaled by its
/// natural standard deviation (`scale`: its initial or steady-state variance, so that metres,
/// radians and parts per million weigh alike), `S C S + tol · max diag(S C S) · I` has a Cholesky
/// factorization and `S C S` is symmetric to `tol`. States that carry no variance (error sources
/// switched off in a budget) are covered: their round-off is measured on the same scale.
pub fn psd_within(c: &DMatrix<f64>, scale: &[f64], tol: f64) -> bool {
    let n = c.nrows();
    if !c.iter().all(|v| v.is_finite()) {
        return false;
    }
    let s: Vec<f64> = (0..n).map(|i| 1.0 / scale.get(i).copied().unwrap_or(1.0).max(1e-30).sqrt()).collect();
    let dmax = (0..n).map(|i| c[(i, i)] * s[i] * s[i]).fold(0.0f64, f64::max).max(1e-300);
    // Symmetric, and which states are correlated with another.
    let mut coupled = vec![false; n];
    for j in 0..n {
        for i in 0..j {
            let (a, b) = (c[(i, j)], c[(j, i)]);
            if ((a - b) * s[i] * s[j]).abs() > tol * dmax {
                return false;
            }
            if a != 0.0 || b != 0.0 {
                coupled[i] = true;
                coupled[j] = true;
            }
        }
    }
    // A state correlated with no other is its own 1 × 1 block of the (permuted) block-diagonal
    // matrix; the others are factorized together.
    let shift = tol * dmax;
    if (0..n).any(|i| !coupled[i] && c[(i, i)] * s[i] * s[i] + shift <= 0.0) {
        return false;
    }
    let k: Vec<usize> = (0..n).filter(|&i| coupled[i]).collect();
    let m = k.len();
    let mut scaled = DMatrix::<f64>::from_fn(m, m, |i, j| c[(k[i], k[j])] * s[k[i]] * s[k[j]]);
    for i in 0..m {
        scaled[(i, i)] += shift;
    }
    scaled.cholesky().is_some()
}

/// Smallest eigenvalue of `c` scaled by the states' natural variances, relative to the largest
/// scaled diagonal element.
pub(crate) fn min_rel_eig(c: &DMatrix<f64>, scale: &[f64]) -> f64 {
    let n = c.nrows();
    let s: Vec<f64> = (0..n).map(|i| 1.0 / scale.get(i).copied().unwrap_or(1.0).max(1e-30).sqrt()).collect();
    let cs = DMatrix::<f64>::from_fn(n, n, |i, j| c[(i, j)] * s[i] * s[j]);
    let dmax = (0..n).map(|i| cs[(i, i)]).fold(0.0f64, f64::max).max(1e-300);
    cs.symmetric_eigenvalues().iter().copied().fold(f64::INFINITY, f64::min) / dmax
}

/// Covariance shaping at an event whose condition `kᵀ x = 0` has the rate `kᵀ ẋ` (Eqs. 6.1-6.11,
/// β = 0): the dispersions at the dispersed event time, `C − u kᵀC − Ck uᵀ + u uᵀ (kᵀCk)` with
/// `u = ẋ / kᵀẋ`, and the 1σ time slip `√(kᵀCk) / |kᵀẋ|`; `None` if the condition does not move.
pub(crate) fn shape(c: &DMatrix<f64>, kv: &[(usize, f64)], xd: &[(usize, f64)]) -> Option<(DMatrix<f64>, f64)> {
    let kvm = sparse_col(kv);
    let xdm = sparse_col(xd);
    let kxf = (kvm.transpose() * &xdm)[(0, 0)];
    (kxf.abs() > 0.0).then(|| {
        let u = &xdm / kxf;
        let kc = kvm.transpose() * c; // 1 × NA
        let kck = (&kc * &kvm)[(0, 0)];
        let mut out = c - &u * &kc - kc.transpose() * u.transpose() + &u * u.transpose() * kck;
        symmetrize(&mut out);
        (out, kck.max(0.0).sqrt() / kxf.abs())
    })
}

fn sparse_col(v: &[(usize, f64)]) -> DMatrix<f64> {
    let mut m = DMatrix::<f64>::zeros(NA, 1);
    for &(a, x) in v {
        m[(a, 0)] += x;
    }
    m
}

pub(crate) fn dense_entries(m: &DMatrix<f64>) -> Vec<(usize, f64)> {
    m.iter().enumerate().filter(|(_, v)| **v != 0.0).map(|(i, v)| (i, *v)).collect()
}
