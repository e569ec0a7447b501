//! The filter's measurement update: the innovation covariance and Kalman gain of a measurement,
//! and the gated Joseph-form update of the estimate and covariance.

#![allow(clippy::indexing_slicing)] // Fixed-size matrices indexed by `idx` constants (checked by the const assert in `state`) and loop bounds ≤ N.
use super::Filter;
use crate::nav::state::N;
use nalgebra::{SMatrix, SVector};

/// Outcome of one measurement update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateOutcome {
    /// Residual (measurement minus prediction), zero-padded to 3.
    pub residual: [f64; 3],
    /// Normalized innovation squared.
    pub nis: f64,
    /// Whether the gate accepted (and the state was updated).
    pub accepted: bool,
}

impl Filter {
    /// `P Hᵀ`, the innovation covariance `S = H P Hᵀ + R`, its inverse and the Kalman gain
    /// `K = P Hᵀ S⁻¹` (Eq. 2.45) of a measurement, as [`Filter::update`] computes them; `None` if
    /// `S` is singular. `P Hᵀ` is summed over the columns `H` uses (a measurement sees a few
    /// states), down contiguous columns of `P` (symmetric, so column j is row j).
    #[allow(clippy::type_complexity)]
    fn gain_parts<const M: usize>(
        &mut self,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
    ) -> Option<(SMatrix<f64, N, M>, SMatrix<f64, M, M>, SMatrix<f64, M, M>, SMatrix<f64, N, M>)> {
        self.flush_rate_rows();
        let mut pht = SMatrix::<f64, N, M>::zeros();
        let p = self.p.as_slice();
        for j in 0..N {
            for m in 0..M {
                let hmj = h[(m, j)];
                if hmj != 0.0 {
                    let col = &p[j * N..(j + 1) * N];
                    for (o, &c) in pht.as_mut_slice()[m * N..(m + 1) * N].iter_mut().zip(col.iter()) {
                        *o += hmj * c;
                    }
                }
            }
        }
        let mut s = *r;
        for j in 0..N {
            for a in 0..M {
                let haj = h[(a, j)];
                if haj != 0.0 {
                    for b in 0..M {
                        s[(a, b)] += haj * pht[(j, b)];
                    }
                }
            }
        }
        let s_inv = s.try_inverse()?;
        let k = pht * s_inv;
        Some((pht, s, s_inv, k))
    }

    /// The Kalman gain the next [`Filter::update`] with `h` and `r` would apply (for the covariance
    /// analysis, which applies it to the dispersions).
    pub fn kalman_gain<const M: usize>(
        &mut self,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
    ) -> Option<SMatrix<f64, N, M>> {
        self.gain_parts(h, r).map(|(_, _, _, k)| k)
    }

    /// Joseph-form update (Eq. 2.44) with residual `y`, Jacobian `h`, noise `r`, gated at
    /// `gate` on the normalized innovation squared. `(I − KH) P (I − KH)ᵀ + K R Kᵀ` expands, for
    /// any gain, to `P − K (P Hᵀ)ᵀ − F Kᵀ` with `F = P Hᵀ − K S` (the Joseph form's stabilizing
    /// term, zero for the optimal gain up to rounding, evaluated explicitly). The update is a
    /// symmetric rank-2m correction, computed on the lower triangle down contiguous columns and
    /// mirrored: O(n² m), and symmetric by construction.
    pub fn update<const M: usize>(
        &mut self,
        y: &SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
    ) -> UpdateOutcome {
        self.update_with_gain(y, h, r, gate).0
    }

    /// [`Filter::update`], also returning the Kalman gain it applied (`None` when gated).
    pub fn update_with_gain<const M: usize>(
        &mut self,
        y: &SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
    ) -> (UpdateOutcome, Option<SMatrix<f64, N, M>>) {
        self.flush_rate_rows();
        let mut res = [0.0; 3];
        for (k, slot) in res.iter_mut().enumerate().take(M) {
            *slot = y[k];
        }
        let Some((pht, s, s_inv, k)) = self.gain_parts(h, r) else {
            return (UpdateOutcome { residual: res, nis: f64::INFINITY, accepted: false }, None);
        };
        let nis = (y.transpose() * s_inv * y)[(0, 0)];
        if !(nis.is_finite() && nis <= gate) {
            return (UpdateOutcome { residual: res, nis, accepted: false }, None);
        }
        let dx = k * y;
        let f = pht - k * s;
        let data = self.p.as_mut_slice();
        for j in 0..N {
            let col = &mut data[j * N..(j + 1) * N];
            for m in 0..M {
                let (a, b) = (pht[(j, m)], k[(j, m)]);
                let (kc, fc) = (k.column(m), f.column(m));
                for ((o, &ki), &fi) in col[j..].iter_mut().zip(kc.as_slice()[j..].iter()).zip(fc.as_slice()[j..].iter())
                {
                    *o -= ki * a + fi * b;
                }
            }
        }
        for j in 0..N {
            for i in (j + 1)..N {
                data[i * N + j] = data[j * N + i];
            }
        }
        self.x.inject(&dx);
        self.changed = true;
        (UpdateOutcome { residual: res, nis, accepted: true }, Some(k))
    }
}
