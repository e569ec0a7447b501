//! The error state's transition over the frame and over the covariance interval: one frame's in
//! block form, the exact Jacobian of the frame's propagation ([`frame_transition_blocks`]), and
//! the product of the interval's frame transitions that the filter accumulates.

#![allow(clippy::indexing_slicing)] // Fixed-size matrices indexed by `idx` constants (checked by the const assert in `state`) and loop bounds ≤ N.
use super::markov::{MarkovModel, surface_speed};
use super::propagation::{FrameKinematics, ImuData};
use super::state::{COUPLED, CoreMat, Coupling, Estimate, N, NC, NK, NP, idx};
use crate::Vec3;
use interfaces::Mat3;
use interfaces::conventions::skew;
use interfaces::errmodel::remove_errors_xi;
use nalgebra::{SMatrix, SVector};

/// One frame's core transition `A` (see [`frame_transition`]) in the structure every frame's
/// has: the position and velocity rows follow from the frame's acceleration error
/// `δa = ∂a/∂(r, v) δ(r, v) + ∂a/∂(θ, ω) δ(θ, ω)` (plus the coupled parameters', in
/// the frame's coupling) as `δr' = δr + Δt δv + ½ Δt² δa`, `δv' = δv + Δt δa`; the attitude rows
/// are `δθ' = R(ω̂Δt)ᵀ δθ + J_r(ω̂Δt) Δt δω`; the site turns with the Moon; the rate and ΔV rows
/// are the identity. Kept as the acceleration's two 3 × 6 sensitivities rather than the eight
/// position and velocity blocks of `A`: a product by `A` then costs two 3 × 6 products per
/// column instead of four 3 × 3 ones per row block.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoreTransition {
    /// The frame Δt \[s\].
    h: f64,
    /// `[∂a/∂r  ∂a/∂v]`.
    a_rv: SMatrix<f64, 3, 6>,
    /// `[∂a/∂θ  ∂a/∂ω]`.
    a_tw: SMatrix<f64, 3, 6>,
    /// Attitude ← attitude, less the identity: `R(ω̂Δt)ᵀ − I`.
    tt: Mat3,
    /// Attitude ← rate: `J_r(ω̂Δt) Δt`.
    tw: Mat3,
    /// Site ← site, less the identity: the Moon's rotation over the frame minus `I`.
    ss: Mat3,
}

impl CoreTransition {
    /// `(A − I) m` for a matrix whose rows are core states, by blocks.
    fn delta<const C: usize>(&self, m: &SMatrix<f64, NC, C>) -> SMatrix<f64, NC, C> {
        let (h, h2) = (self.h, 0.5 * self.h * self.h);
        let s = self.a_rv * m.fixed_rows::<6>(idx::POS) + self.a_tw * m.fixed_rows::<6>(idx::ATT);
        let mut out = SMatrix::<f64, NC, C>::zeros();
        out.fixed_rows_mut::<3>(idx::SITE).copy_from(&(self.ss * m.fixed_rows::<3>(idx::SITE)));
        out.fixed_rows_mut::<3>(idx::POS).copy_from(&(s * h2 + m.fixed_rows::<3>(idx::VEL) * h));
        out.fixed_rows_mut::<3>(idx::VEL).copy_from(&(s * h));
        out.fixed_rows_mut::<3>(idx::ATT)
            .copy_from(&(self.tt * m.fixed_rows::<3>(idx::ATT) + self.tw * m.fixed_rows::<3>(idx::RATE)));
        out
    }

    /// `A m`.
    pub fn apply<const C: usize>(&self, m: &SMatrix<f64, NC, C>) -> SMatrix<f64, NC, C> {
        m + self.delta(m)
    }

    /// `A` as a dense matrix.
    pub fn dense(&self) -> CoreMat {
        self.apply(&CoreMat::identity())
    }
}

/// One frame's coupling of the [`COUPLED`] parameters into the core, in the same structure:
/// the acceleration's sensitivity to them, `∂a/∂ξ` (position rows `½ Δt² ∂a/∂ξ`, velocity rows
/// `Δt ∂a/∂ξ`), and the ΔV row.
///
/// [`COUPLED`]: super::COUPLED
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct FrameCoupling {
    a: SMatrix<f64, 3, NK>,
    dv: SMatrix<f64, 1, NK>,
}

impl FrameCoupling {
    /// The dense coupling `B` of a frame of `h` seconds.
    fn dense(&self, h: f64) -> Coupling {
        let mut b = Coupling::zeros();
        b.fixed_rows_mut::<3>(idx::POS).copy_from(&(self.a * (0.5 * h * h)));
        b.fixed_rows_mut::<3>(idx::VEL).copy_from(&(self.a * h));
        b.fixed_rows_mut::<1>(idx::DV).copy_from(&self.dv);
        b
    }
}

/// Columns of [`IntervalTransition`]'s position and velocity rows: position, velocity, attitude,
/// rate (the core states `POS..POS + 12`), then the coupled parameters.
const PV_COLS: usize = 12 + NK;

/// The product of the frame transitions of the current covariance interval, `Φ = Φ_k ⋯ Φ_1`, kept
/// in the block structure every frame's transition has and every product of them keeps: the core
/// rows of `A` (see [`CoreTransition`]) couple the site to itself, position and velocity to
/// position, velocity, attitude and rate, attitude to attitude and rate; the rate and ΔV rows are
/// the identity; the coupled parameters ([`COUPLED`]) reach position, velocity and ΔV only. The
/// zero blocks are not stored and not multiplied (a third of the work of dense 16 × 16 and 16 × 12
/// products per frame). The position and velocity rows are stored row by row, so that a frame's
/// update runs along rows of 24 contiguous entries.
///
/// [`COUPLED`]: super::COUPLED
#[derive(Clone, Copy, Debug)]
pub(super) struct IntervalTransition {
    /// Site ← site.
    ss: Mat3,
    /// [position; velocity] ← [position, velocity, attitude, rate, coupled parameters], by rows.
    pv: [[f64; PV_COLS]; 6],
    /// Attitude ← attitude.
    w1: Mat3,
    /// Attitude ← rate.
    w2: Mat3,
    /// ΔV ← coupled parameters.
    b_dv: SMatrix<f64, 1, NK>,
}

impl IntervalTransition {
    pub(super) const IDENTITY: IntervalTransition = {
        let mut pv = [[0.0; PV_COLS]; 6];
        let mut k = 0;
        while k < 6 {
            pv[k][k] = 1.0;
            k += 1;
        }
        IntervalTransition {
            ss: Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
            pv,
            w1: Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
            w2: Mat3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            b_dv: SMatrix::<f64, 1, NK>::from_array_storage(nalgebra::ArrayStorage([[0.0; 1]; NK])),
        }
    };

    /// `Φ ← Φ_k Φ` for a frame with core transition `tr` and coupling `b` (whose columns act on
    /// the coupled parameters as they stand at the frame start, i.e. after the interval's decay
    /// so far, `decayed`).
    pub(super) fn push(&mut self, tr: &CoreTransition, b: &FrameCoupling, decayed: &[f64; NK]) {
        let (h, h2) = (tr.h, 0.5 * tr.h * tr.h);
        // The frame's acceleration error as a function of the interval-start error, column by
        // column of Φ: through its position and velocity rows (`[∂a/∂r ∂a/∂v]` times the column's
        // six entries, summed in row order), plus, on the attitude and rate columns, its attitude
        // rows ([w1 w2]) and rate rows (the identity), and on the parameter columns the decayed
        // parameters' coupling. Then δr' = δr + Δt δv + ½ Δt² δa, δv' = δv + Δt δa, in place: a
        // column's new entries depend on that column's old ones only.
        let a_th = tr.a_tw.fixed_columns::<3>(0);
        let a_w = tr.a_tw.fixed_columns::<3>(3);
        let att = a_th * self.w1;
        let rate = a_th * self.w2 + a_w;
        let mut extra = [[0.0; PV_COLS - 6]; 3];
        for (r, e) in extra.iter_mut().enumerate() {
            for c in 0..3 {
                e[c] = att[(r, c)];
                e[3 + c] = rate[(r, c)];
            }
            for (c, &f) in decayed.iter().enumerate() {
                e[6 + c] = b.a[(r, c)] * f;
            }
        }
        for (c, &f) in decayed.iter().enumerate() {
            self.b_dv[(0, c)] += b.dv[(0, c)] * f;
        }
        let a = &tr.a_rv;
        let [p0, p1, p2, v0, v1, v2] = &mut self.pv;
        // Two columns at a time (a pair of lanes), the three rows' sums together.
        for cc in (0..PV_COLS).step_by(2) {
            let x: [[f64; 2]; 6] = [
                [p0[cc], p0[cc + 1]],
                [p1[cc], p1[cc + 1]],
                [p2[cc], p2[cc + 1]],
                [v0[cc], v0[cc + 1]],
                [v1[cc], v1[cc + 1]],
                [v2[cc], v2[cc + 1]],
            ];
            let mut s = [[0.0; 2]; 3];
            for (r, sr) in s.iter_mut().enumerate() {
                for l in 0..2 {
                    let mut t = a[(r, 0)] * x[0][l];
                    for (k, xk) in x.iter().enumerate().skip(1) {
                        t += a[(r, k)] * xk[l];
                    }
                    sr[l] = t;
                }
                if cc >= 6 {
                    for l in 0..2 {
                        sr[l] += extra[r][cc - 6 + l];
                    }
                }
            }
            for l in 0..2 {
                p0[cc + l] += s[0][l] * h2 + x[3][l] * h;
                p1[cc + l] += s[1][l] * h2 + x[4][l] * h;
                p2[cc + l] += s[2][l] * h2 + x[5][l] * h;
                v0[cc + l] += s[0][l] * h;
                v1[cc + l] += s[1][l] * h;
                v2[cc + l] += s[2][l] * h;
            }
        }
        self.w2 += tr.tt * self.w2 + tr.tw;
        self.w1 += tr.tt * self.w1;
        self.ss += tr.ss * self.ss;
    }

    /// Rows `first..first + K` of the position and velocity rows as a matrix.
    fn pv_block<const K: usize>(&self, first: usize) -> SMatrix<f64, 6, K> {
        SMatrix::<f64, 6, K>::from_fn(|r, c| self.pv[r][first + c])
    }

    /// `A m` for a matrix whose rows are core states, by the blocks `A` has.
    pub(super) fn a_mul<const C: usize>(&self, m: &SMatrix<f64, NC, C>) -> SMatrix<f64, NC, C> {
        let mut out = SMatrix::<f64, NC, C>::zeros();
        out.fixed_rows_mut::<3>(idx::SITE).copy_from(&(self.ss * m.fixed_rows::<3>(idx::SITE)));
        let pv = self.pv_block::<12>(0) * m.fixed_rows::<12>(idx::POS);
        out.fixed_rows_mut::<6>(idx::POS).copy_from(&pv);
        let att = self.w1 * m.fixed_rows::<3>(idx::ATT) + self.w2 * m.fixed_rows::<3>(idx::RATE);
        out.fixed_rows_mut::<3>(idx::ATT).copy_from(&att);
        out.fixed_rows_mut::<4>(idx::RATE).copy_from(&m.fixed_rows::<4>(idx::RATE));
        out
    }

    /// `B m` for a matrix whose rows are the coupled parameters (only the position, velocity and
    /// ΔV rows of `B` are non-zero).
    pub(super) fn b_mul<const C: usize>(&self, m: &SMatrix<f64, NK, C>) -> SMatrix<f64, NC, C> {
        let mut out = SMatrix::<f64, NC, C>::zeros();
        out.fixed_rows_mut::<6>(idx::POS).copy_from(&(self.pv_block::<NK>(12) * m));
        out.fixed_rows_mut::<1>(idx::DV).copy_from(&(self.b_dv * m));
        out
    }

    /// `A M + B M_c` for the core rows `M` of the covariance's parameter columns and their
    /// coupled-parameter rows `M_c`, read from the covariance `p` (column-major, so each
    /// parameter column is contiguous): the cross block's propagation, without gathering the
    /// two blocks first. Each entry is summed in the order `a_mul(M) + b_mul(M_c)` sums it
    /// (each product's terms in column order, then the two products added), so the result is
    /// the same bits.
    ///
    /// In place: the core rows of each parameter column are replaced by the product's column (a
    /// column's product reads only that column).
    pub(super) fn cross_mul_in_place(&self, p: &mut [f64]) {
        debug_assert_eq!(p.len(), N * N);
        // The position and velocity rows by column of Φ, so that the six rows' sums run together.
        let mut pvt = [[0.0; 6]; PV_COLS];
        for (r, row) in self.pv.iter().enumerate() {
            for (k, &v) in row.iter().enumerate() {
                pvt[k][r] = v;
            }
        }
        for j in 0..NP {
            let col = &mut p[(NC + j) * N..(NC + j + 1) * N];
            // The column's old core rows and coupled-parameter rows, read before its core rows
            // are written.
            let x: [f64; NC] = core::array::from_fn(|i| col[i]);
            let xc: [f64; NK] = core::array::from_fn(|c| col[COUPLED[c]]);
            let o = &mut col[..NC];
            for r in 0..3 {
                let site = self.ss[(r, 0)] * x[idx::SITE] + self.ss[(r, 1)] * x[idx::SITE + 1];
                o[idx::SITE + r] = (site + self.ss[(r, 2)] * x[idx::SITE + 2]) + 0.0;
                let mut th = self.w1[(r, 0)] * x[idx::ATT];
                let mut w = self.w2[(r, 0)] * x[idx::RATE];
                for k in 1..3 {
                    th += self.w1[(r, k)] * x[idx::ATT + k];
                    w += self.w2[(r, k)] * x[idx::RATE + k];
                }
                o[idx::ATT + r] = (th + w) + 0.0;
                o[idx::RATE + r] = x[idx::RATE + r] + 0.0;
            }
            let mut s1 = [0.0; 6];
            let mut s2 = [0.0; 6];
            for (a, &t) in s1.iter_mut().zip(pvt[0].iter()) {
                *a = t * x[idx::POS];
            }
            for (k, t) in pvt.iter().enumerate().take(12).skip(1) {
                let xk = x[idx::POS + k];
                for (a, &tv) in s1.iter_mut().zip(t.iter()) {
                    *a += tv * xk;
                }
            }
            for (a, &t) in s2.iter_mut().zip(pvt[12].iter()) {
                *a = t * xc[0];
            }
            for (c, t) in pvt.iter().enumerate().skip(13) {
                let xk = xc[c - 12];
                for (a, &tv) in s2.iter_mut().zip(t.iter()) {
                    *a += tv * xk;
                }
            }
            for r in 0..6 {
                o[idx::POS + r] = s1[r] + s2[r];
            }
            let mut dv = self.b_dv[(0, 0)] * xc[0];
            for (c, &v) in xc.iter().enumerate().skip(1) {
                dv += self.b_dv[(0, c)] * v;
            }
            o[idx::DV] = x[idx::DV] + dv;
        }
    }

    /// The core transition and the coupling as dense matrices.
    pub(super) fn dense(&self) -> (CoreMat, Coupling) {
        let mut a = CoreMat::zeros();
        a.fixed_view_mut::<3, 3>(idx::SITE, idx::SITE).copy_from(&self.ss);
        a.fixed_view_mut::<6, 12>(idx::POS, idx::POS).copy_from(&self.pv_block::<12>(0));
        a.fixed_view_mut::<3, 3>(idx::ATT, idx::ATT).copy_from(&self.w1);
        a.fixed_view_mut::<3, 3>(idx::ATT, idx::RATE).copy_from(&self.w2);
        for k in 0..3 {
            a[(idx::RATE + k, idx::RATE + k)] = 1.0;
        }
        a[(idx::DV, idx::DV)] = 1.0;
        let mut b = Coupling::zeros();
        b.fixed_rows_mut::<6>(idx::POS).copy_from(&self.pv_block::<NK>(12));
        b.fixed_rows_mut::<1>(idx::DV).copy_from(&self.b_dv);
        (a, b)
    }
}

/// Right Jacobian of the rotation vector: `exp(φ + δ) = exp(φ) exp(J_r(φ) δ)` to first order in δ.
fn right_jacobian(phi: &Vec3) -> Mat3 {
    let t = phi.norm();
    let k = skew(phi);
    if t < 1e-4 {
        // Series to the terms the frame's |φ| ≤ 2e-3 can see (next term ~t⁴/120 ≈ 1e-13).
        return Mat3::identity() - k * 0.5 + k * k * (1.0 / 6.0);
    }
    Mat3::identity() - k * ((1.0 - libm::cos(t)) / (t * t)) + k * k * ((t - libm::sin(t)) / (t * t * t))
}

/// One frame's transition in block form: the exact Jacobian of [`propagate_state`] (the error
/// state after the frame as a function of the error state before it), as `A` (core), `B` (the
/// coupled parameters of [`COUPLED`], taken at the frame start as the propagation uses them) and
/// `D` (the exact Markov factors `exp(−λ_j Δt)` of all 75 parameters).
///
/// The propagation is the midpoint scheme `r_mid = r + v Δt/2 + a Δt²/8`,
/// `a = T̂ R_h â + g(r_mid) + ĝ_d` (thrust applied at the mid-frame attitude `R_h = exp(ω̂ Δt/2)`),
/// `v' = v + a Δt`, `r' = r + v Δt + a Δt²/2`, `q' = q exp(ω̂ Δt)`. Its derivatives are:
/// `∂a_thr/∂δθ = −T̂[(R_h â)×]`, `∂a_thr/∂δω = −T̂ R_h [â×] J_r(ω̂Δt/2) Δt/2`,
/// `∂a_thr/∂ξ̂_acc = T̂ R_h ∂e⁻¹/∂ξ̂`, every one carried through `r_mid` by `G_r(r_mid)`;
/// `δθ' = R(ω̂Δt)ᵀ δθ + J_r(ω̂Δt) Δt δω`; the site rotates exactly with the Moon. These are the
/// thesis' continuous Jacobians (Eqs. 3.4, 3.32-3.34, 3.62-3.63, 3.67, 5.16) integrated exactly
/// over the frame as the flight software integrates them.
///
/// [`propagate_state`]: super::propagate_state
/// [`COUPLED`]: super::COUPLED
pub fn frame_transition_blocks(
    x: &Estimate,
    imu: &ImuData,
    model: &MarkovModel,
    dt: f64,
) -> (CoreTransition, Coupling, SVector<f64, NP>) {
    let (tr, b, d) = frame_transition_with(x, imu, model, dt, &FrameKinematics::new(x, imu, dt));
    (tr, b.dense(dt), d)
}

/// [`frame_transition_blocks`] from the frame's kinematics, with the coupling in its compact
/// form. Inlined into the filter's frame (its two callers), so that its 1.5 kB of results are
/// built where they are used rather than returned by copy.
#[inline(always)]
pub(super) fn frame_transition_with(
    x: &Estimate,
    imu: &ImuData,
    model: &MarkovModel,
    dt: f64,
    kin: &FrameKinematics,
) -> (CoreTransition, FrameCoupling, SVector<f64, NP>) {
    let a_c = kin.a_c;
    let t_ib = *x.q.to_rotation_matrix().matrix();
    let half = x.omega * (dt * 0.5);
    let r_h = *kin.q_half.to_rotation_matrix().matrix();
    // Body to MCI at the mid-frame attitude.
    let t_h = t_ib * r_h;
    let a_h = r_h * a_c;
    let r_mid = kin.r_mid;
    let gm = crate::control::gravity_gradient(&r_mid);
    let g0 = crate::control::gravity_gradient(&x.r);
    let i3 = Mat3::identity();
    // ∂a/∂(·) through r_mid: the thrust and g_d terms also move r_mid by Δt²/8.
    let through = i3 + gm * (dt * dt * 0.125);
    let mut a_rv = SMatrix::<f64, 3, 6>::zeros();
    a_rv.fixed_columns_mut::<3>(0).copy_from(&(gm * (i3 + g0 * (dt * dt * 0.125))));
    a_rv.fixed_columns_mut::<3>(3).copy_from(&(gm * (dt * 0.5)));
    let mut a_tw = SMatrix::<f64, 3, 6>::zeros();
    a_tw.fixed_columns_mut::<3>(0).copy_from(&(through * (-t_ib * skew(&a_h))));
    a_tw.fixed_columns_mut::<3>(3).copy_from(&(through * (-t_h * skew(&a_c) * right_jacobian(&half) * (dt * 0.5))));
    let step = x.omega * dt;
    let r_step = *kin.q_step.to_rotation_matrix().matrix();
    let tr = CoreTransition {
        h: dt,
        a_rv,
        a_tw,
        tt: r_step.transpose() - i3,
        tw: right_jacobian(&step) * dt,
        ss: model.moon_rotation(dt) - i3,
    };
    let v_surf = surface_speed(&x.r, &x.v);
    let d = model.decays(v_surf, dt);
    let e_acc = remove_errors_xi(&imu.accel_raw, &x.acc);
    let mut b = FrameCoupling { a: SMatrix::<f64, 3, NK>::zeros(), dv: SMatrix::<f64, 1, NK>::zeros() };
    b.a.fixed_columns_mut::<9>(0).copy_from(&(through * t_h * e_acc));
    b.a.fixed_columns_mut::<3>(9).copy_from(&through);
    let an = a_c.norm();
    if imu.engine_on && an > 1e-9 {
        b.dv.fixed_columns_mut::<9>(0).copy_from(&((a_c / an).transpose() * e_acc * dt));
    }
    (tr, b, d)
}

/// [`frame_transition_blocks`] with the core transition as a dense matrix.
pub fn frame_transition(
    x: &Estimate,
    imu: &ImuData,
    model: &MarkovModel,
    dt: f64,
) -> (CoreMat, Coupling, SVector<f64, NP>) {
    let (tr, b, d) = frame_transition_blocks(x, imu, model, dt);
    (tr.dense(), b, d)
}

#[cfg(test)]
mod tests {
    use super::right_jacobian;
    use crate::Vec3;
    use interfaces::Quat;

    #[test]
    fn right_jacobian_series_and_closed_form_agree() {
        let a = right_jacobian(&Vec3::new(0.99e-4, 0.0, 0.0));
        let b = right_jacobian(&Vec3::new(1.01e-4, 0.0, 0.0));
        assert!((a - b).abs().max() < 1e-5);
        // exp(φ + δ) = exp(φ) exp(J_r δ) to first order.
        let phi = Vec3::new(0.3, -0.2, 0.5);
        let d = Vec3::new(1e-7, -2e-7, 3e-7);
        let lhs = Quat::from_scaled_axis(phi + d);
        let rhs = Quat::from_scaled_axis(phi) * Quat::from_scaled_axis(right_jacobian(&phi) * d);
        assert!((lhs.inverse() * rhs).scaled_axis().norm() < 1e-12);
    }
}
