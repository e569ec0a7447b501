//! The error state's transition over the frame and over the covariance interval: one frame's in
//! block form, the exact Jacobian of the frame's propagation ([`frame_transition_blocks`]), and
//! the product of the interval's frame transitions that the filter accumulates.

#![allow(clippy::indexing_slicing)] // Fixed-size matrices indexed by `idx` constants (checked by the const assert in `state`) and loop bounds ≤ N.
use super::markov::{MarkovModel, surface_speed};
use super::propagation::{FrameKinematics, ImuData};
use super::state::{CoreMat, Coupling, Estimate, NC, NK, NP, idx};
use crate::Vec3;
use interfaces::Mat3;
use interfaces::conventions::skew;
use interfaces::errmodel::remove_errors_xi;
use nalgebra::{SMatrix, SVector};

/// The non-identity 3×3 blocks of one frame's core transition `A` (see [`frame_transition`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoreTransition {
    ss: Mat3,
    pp: Mat3,
    pv: Mat3,
    pa: Mat3,
    pr: Mat3,
    vp: Mat3,
    vv: Mat3,
    va: Mat3,
    vr: Mat3,
    aa: Mat3,
    ar: Mat3,
}

impl CoreTransition {
    /// `(A − I) m` for a matrix whose rows are core states, by blocks.
    fn delta<const C: usize>(&self, m: &SMatrix<f64, NC, C>) -> SMatrix<f64, NC, C> {
        let row = |i: usize| m.fixed_rows::<3>(i).into_owned();
        let (s, p, v, a, r) = (row(idx::SITE), row(idx::POS), row(idx::VEL), row(idx::ATT), row(idx::RATE));
        let mut out = SMatrix::<f64, NC, C>::zeros();
        out.fixed_rows_mut::<3>(idx::SITE).copy_from(&(self.ss * s));
        out.fixed_rows_mut::<3>(idx::POS).copy_from(&(self.pp * p + self.pv * v + self.pa * a + self.pr * r));
        out.fixed_rows_mut::<3>(idx::VEL).copy_from(&(self.vp * p + self.vv * v + self.va * a + self.vr * r));
        out.fixed_rows_mut::<3>(idx::ATT).copy_from(&(self.aa * a + self.ar * r));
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

/// The product of the frame transitions of the current covariance interval, `Φ = Φ_k ⋯ Φ_1`, kept
/// in the block structure every frame's transition has and every product of them keeps: the core
/// rows of `A` (see [`CoreTransition`]) couple the site to itself, position and velocity to
/// position, velocity, attitude and rate, attitude to attitude and rate; the rate and ΔV rows are
/// the identity; the coupled parameters ([`COUPLED`]) reach position, velocity and ΔV only. The
/// zero blocks are not stored and not multiplied (a third of the work of dense 16 × 16 and 16 × 12
/// products per frame).
///
/// [`COUPLED`]: super::COUPLED
#[derive(Clone, Copy, Debug)]
pub(super) struct IntervalTransition {
    /// Site ← site.
    ss: Mat3,
    /// [position; velocity] ← [position; velocity].
    u: SMatrix<f64, 6, 6>,
    /// [position; velocity] ← [attitude; rate].
    v: SMatrix<f64, 6, 6>,
    /// Attitude ← attitude.
    w1: Mat3,
    /// Attitude ← rate.
    w2: Mat3,
    /// [position; velocity] ← coupled parameters.
    b_pv: SMatrix<f64, 6, NK>,
    /// ΔV ← coupled parameters.
    b_dv: SMatrix<f64, 1, NK>,
}

impl IntervalTransition {
    pub(super) const IDENTITY: IntervalTransition = IntervalTransition {
        ss: Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        u: SMatrix::<f64, 6, 6>::from_array_storage(nalgebra::ArrayStorage([
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        ])),
        v: SMatrix::<f64, 6, 6>::from_array_storage(nalgebra::ArrayStorage([[0.0; 6]; 6])),
        w1: Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        w2: Mat3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        b_pv: SMatrix::<f64, 6, NK>::from_array_storage(nalgebra::ArrayStorage([[0.0; 6]; NK])),
        b_dv: SMatrix::<f64, 1, NK>::from_array_storage(nalgebra::ArrayStorage([[0.0; 1]; NK])),
    };

    /// `Φ ← Φ_k Φ` for a frame with core transition `tr` and coupling `b` (whose columns act on
    /// the coupled parameters as they stand at the frame start, i.e. after the interval's decay
    /// so far, `decayed`).
    pub(super) fn push(&mut self, tr: &CoreTransition, b: &Coupling, decayed: &[f64; NK]) {
        let mut x = SMatrix::<f64, 6, 6>::zeros();
        let mut y = SMatrix::<f64, 6, 6>::zeros();
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&tr.pp);
        x.fixed_view_mut::<3, 3>(0, 3).copy_from(&tr.pv);
        x.fixed_view_mut::<3, 3>(3, 0).copy_from(&tr.vp);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&tr.vv);
        y.fixed_view_mut::<3, 3>(0, 0).copy_from(&tr.pa);
        y.fixed_view_mut::<3, 3>(0, 3).copy_from(&tr.pr);
        y.fixed_view_mut::<3, 3>(3, 0).copy_from(&tr.va);
        y.fixed_view_mut::<3, 3>(3, 3).copy_from(&tr.vr);
        let ya = y.fixed_columns::<3>(0);
        let yr = y.fixed_columns::<3>(3);
        let mut yw = SMatrix::<f64, 6, 6>::zeros();
        yw.fixed_columns_mut::<3>(0).copy_from(&(ya * self.w1));
        yw.fixed_columns_mut::<3>(3).copy_from(&(ya * self.w2 + yr));
        self.v += x * self.v + yw;
        self.u += x * self.u;
        self.w2 += tr.aa * self.w2 + tr.ar;
        self.w1 += tr.aa * self.w1;
        self.ss += tr.ss * self.ss;
        let mut bd_pv = SMatrix::<f64, 6, NK>::zeros();
        let mut bd_dv = SMatrix::<f64, 1, NK>::zeros();
        for (c, &f) in decayed.iter().enumerate() {
            for r in 0..3 {
                bd_pv[(r, c)] = b[(idx::POS + r, c)] * f;
                bd_pv[(3 + r, c)] = b[(idx::VEL + r, c)] * f;
            }
            bd_dv[(0, c)] = b[(idx::DV, c)] * f;
        }
        self.b_pv += x * self.b_pv + bd_pv;
        self.b_dv += bd_dv;
    }

    /// `A m` for a matrix whose rows are core states, by the blocks `A` has.
    pub(super) fn a_mul<const C: usize>(&self, m: &SMatrix<f64, NC, C>) -> SMatrix<f64, NC, C> {
        let mut out = SMatrix::<f64, NC, C>::zeros();
        out.fixed_rows_mut::<3>(idx::SITE).copy_from(&(self.ss * m.fixed_rows::<3>(idx::SITE)));
        let pv = self.u * m.fixed_rows::<6>(idx::POS) + self.v * m.fixed_rows::<6>(idx::ATT);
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
        out.fixed_rows_mut::<6>(idx::POS).copy_from(&(self.b_pv * m));
        out.fixed_rows_mut::<1>(idx::DV).copy_from(&(self.b_dv * m));
        out
    }

    /// The core transition and the coupling as dense matrices.
    pub(super) fn dense(&self) -> (CoreMat, Coupling) {
        let mut a = CoreMat::zeros();
        a.fixed_view_mut::<3, 3>(idx::SITE, idx::SITE).copy_from(&self.ss);
        a.fixed_view_mut::<3, 3>(idx::POS, idx::POS).copy_from(&self.u.fixed_view::<3, 3>(0, 0));
        a.fixed_view_mut::<3, 3>(idx::POS, idx::VEL).copy_from(&self.u.fixed_view::<3, 3>(0, 3));
        a.fixed_view_mut::<3, 3>(idx::VEL, idx::POS).copy_from(&self.u.fixed_view::<3, 3>(3, 0));
        a.fixed_view_mut::<3, 3>(idx::VEL, idx::VEL).copy_from(&self.u.fixed_view::<3, 3>(3, 3));
        a.fixed_view_mut::<3, 3>(idx::POS, idx::ATT).copy_from(&self.v.fixed_view::<3, 3>(0, 0));
        a.fixed_view_mut::<3, 3>(idx::POS, idx::RATE).copy_from(&self.v.fixed_view::<3, 3>(0, 3));
        a.fixed_view_mut::<3, 3>(idx::VEL, idx::ATT).copy_from(&self.v.fixed_view::<3, 3>(3, 0));
        a.fixed_view_mut::<3, 3>(idx::VEL, idx::RATE).copy_from(&self.v.fixed_view::<3, 3>(3, 3));
        a.fixed_view_mut::<3, 3>(idx::ATT, idx::ATT).copy_from(&self.w1);
        a.fixed_view_mut::<3, 3>(idx::ATT, idx::RATE).copy_from(&self.w2);
        for k in 0..3 {
            a[(idx::RATE + k, idx::RATE + k)] = 1.0;
        }
        a[(idx::DV, idx::DV)] = 1.0;
        let mut b = Coupling::zeros();
        b.fixed_rows_mut::<3>(idx::POS).copy_from(&self.b_pv.fixed_rows::<3>(0));
        b.fixed_rows_mut::<3>(idx::VEL).copy_from(&self.b_pv.fixed_rows::<3>(3));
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
    frame_transition_with(x, imu, model, dt, &FrameKinematics::new(x, imu, dt))
}

/// [`frame_transition_blocks`] from the frame's kinematics.
pub(super) fn frame_transition_with(
    x: &Estimate,
    imu: &ImuData,
    model: &MarkovModel,
    dt: f64,
    kin: &FrameKinematics,
) -> (CoreTransition, Coupling, SVector<f64, NP>) {
    let a_c = kin.a_c;
    let t_ib = *x.q.to_rotation_matrix().matrix();
    let half = x.omega * (dt * 0.5);
    let r_h = *kin.q_half.to_rotation_matrix().matrix();
    let a_h = r_h * a_c;
    let r_mid = kin.r_mid;
    let gm = crate::control::gravity_gradient(&r_mid);
    let g0 = crate::control::gravity_gradient(&x.r);
    let i3 = Mat3::identity();
    // ∂a/∂(·) through r_mid: the thrust and g_d terms also move r_mid by Δt²/8.
    let through = i3 + gm * (dt * dt * 0.125);
    let m_theta = through * (-t_ib * skew(&a_h));
    let m_omega = through * (-t_ib * r_h * skew(&a_c) * right_jacobian(&half) * (dt * 0.5));
    let dadr = gm * (i3 + g0 * (dt * dt * 0.125));
    let dadv = gm * (dt * 0.5);
    let (h, h2) = (dt, dt * dt * 0.5);
    let rz = model.moon_rotation(dt);
    let step = x.omega * dt;
    let r_step = *kin.q_step.to_rotation_matrix().matrix();
    let tr = CoreTransition {
        ss: rz - i3,
        pp: dadr * h2,
        pv: i3 * h + dadv * h2,
        pa: m_theta * h2,
        pr: m_omega * h2,
        vp: dadr * h,
        vv: dadv * h,
        va: m_theta * h,
        vr: m_omega * h,
        aa: r_step.transpose() - i3,
        ar: right_jacobian(&step) * h,
    };
    let v_surf = surface_speed(&x.r, &x.v);
    let d = model.decays(v_surf, dt);
    let e_acc = remove_errors_xi(&imu.accel_raw, &x.acc);
    let k_acc = through * t_ib * r_h * e_acc;
    let an = a_c.norm();
    let dv_row =
        if imu.engine_on && an > 1e-9 { (a_c / an).transpose() * e_acc * dt } else { SMatrix::<f64, 1, 9>::zeros() };
    let mut b = Coupling::zeros();
    for col in 0..NK {
        for k in 0..3 {
            let (kv, kp) = if col < 9 {
                (k_acc[(k, col)], k_acc[(k, col)])
            } else {
                (through[(k, col - 9)], through[(k, col - 9)])
            };
            b[(idx::VEL + k, col)] = kv * h;
            b[(idx::POS + k, col)] = kp * h2;
        }
        if col < 9 {
            b[(idx::DV, col)] = dv_row[(0, col)];
        }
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
