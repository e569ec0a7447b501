//! The exact linearization of the plant's integrator, for linear covariance analysis: the tangent
//! map of [`crate::dynamics::rk4_step`], obtained by applying the same RK4 stages to the
//! variational equations (the derivative of an RK step is the RK step of the linearized system,
//! evaluated at the same stages), followed by the derivative of the quaternion normalization.
//!
//! Error definitions (those of the onboard filter): additive for position, velocity, rate, ΔV and
//! parameters; body-side for attitude, `q = q̄ · exp(δθ)`. Columns of the Jacobian ([`col`]): the
//! 13 truth-state errors, the commanded thrust acceleration and torque (body), the main-engine and
//! torquer error parameters ξ, the gravity disturbance g_d (MCI) and the translational and
//! angular white accelerations (MCI, body), all held over the frame as the plant holds them.
//! Rows ([`row`]): the 13 truth-state errors after the frame.

use crate::dynamics::{StepInputs, TruthState, Vehicle, point_mass_gravity};
use crate::{Mat3, Vec3};
use interfaces::conventions::skew;
use interfaces::errmodel::{ErrorParams, apply_errors, e_xi_at, misalignment_dcm};
use nalgebra::{Matrix4, Quaternion, SMatrix, SVector, Vector4};

/// Row (and state-column) indices of the truth error state.
pub mod row {
    /// Position, MCI.
    pub const POS: usize = 0;
    /// Velocity, MCI.
    pub const VEL: usize = 3;
    /// Attitude error, body.
    pub const ATT: usize = 6;
    /// Body rate.
    pub const RATE: usize = 9;
    /// ΔV.
    pub const DV: usize = 12;
    /// Size.
    pub const N: usize = 13;
}

/// Column indices.
pub mod col {
    /// The state errors occupy columns `0..13` (see [`super::row`]).
    pub const STATE: usize = 0;
    /// Commanded thrust acceleration, body.
    pub const THRUST_CMD: usize = 13;
    /// Commanded torque, body.
    pub const TORQUE_CMD: usize = 16;
    /// Main-engine scale, misalignment, bias.
    pub const THR: usize = 19;
    /// Torquer scale, misalignment, bias.
    pub const TORQ: usize = 28;
    /// Gravity disturbance, MCI.
    pub const GD: usize = 37;
    /// Translational white acceleration, MCI.
    pub const W_V: usize = 40;
    /// Angular white acceleration, body.
    pub const W_W: usize = 43;
    /// Size.
    pub const N: usize = 46;
}

/// The Jacobian of one plant frame.
pub type FrameJacobian = SMatrix<f64, { row::N }, { col::N }>;

/// Integrator state: r, v, q (w, x, y, z), ω, ΔV.
type Y = SVector<f64, 14>;
/// Tangent of the integrator state with respect to the columns.
type Z = SMatrix<f64, 14, { col::N }>;

const R: usize = 0;
const V: usize = 3;
const Q: usize = 6;
const W: usize = 10;
const DV: usize = 13;

fn quat_of(y: &Y) -> Quaternion<f64> {
    Quaternion::new(y[Q], y[Q + 1], y[Q + 2], y[Q + 3])
}

/// Left multiplication `p ⊗ ·` (Hamilton, order w, x, y, z).
fn left(p: &Quaternion<f64>) -> Matrix4<f64> {
    let (w, x, y, z) = (p.w, p.i, p.j, p.k);
    Matrix4::new(w, -x, -y, -z, x, w, -z, y, y, z, w, -x, z, -y, x, w)
}

/// Right multiplication `· ⊗ p`.
fn right(p: &Quaternion<f64>) -> Matrix4<f64> {
    let (w, x, y, z) = (p.w, p.i, p.j, p.k);
    Matrix4::new(w, -x, -y, -z, x, w, z, -y, y, -z, w, x, z, y, -x, w)
}

/// The rotation the plant applies to the thrust with a (possibly non-unit) stage quaternion:
/// nalgebra's `v + 2w (u × v) + u × (2 u × v)`, and its partials in a and in q = (w, u).
fn rotate(q: &Quaternion<f64>, a: &Vec3) -> (Vec3, Mat3, SMatrix<f64, 3, 4>) {
    let u = q.vector().into_owned();
    let w = q.w;
    let t = u.cross(a) * 2.0;
    let out = a + t * w + u.cross(&t);
    let da = Mat3::identity() + skew(&u) * (2.0 * w) + skew(&u) * skew(&u) * 2.0;
    let mut dq = SMatrix::<f64, 3, 4>::zeros();
    dq.set_column(0, &t);
    let du = -skew(a) * (2.0 * w) - skew(&t) - skew(&u) * skew(a) * 2.0;
    dq.fixed_view_mut::<3, 3>(0, 1).copy_from(&du);
    (out, da, dq)
}

/// Derivative of the integrator state and its Jacobian with respect to the state (14×14), with
/// the constant inputs (true thrust, torque, g_d, white accelerations).
fn f_and_jac(
    veh: &Vehicle,
    y: &Y,
    a_thr: &Vec3,
    torque: &Vec3,
    g_d: &Vec3,
    w_v: &Vec3,
    w_w: &Vec3,
) -> (Y, SMatrix<f64, 14, 14>, Mat3) {
    let r = Vec3::new(y[R], y[R + 1], y[R + 2]);
    let v = Vec3::new(y[V], y[V + 1], y[V + 2]);
    let q = quat_of(y);
    let w = Vec3::new(y[W], y[W + 1], y[W + 2]);
    let (a_i, da, dq) = rotate(&q, a_thr);
    let i = veh.inertia;
    let ii = veh.inertia_inv;
    let mut out = Y::zeros();
    out.fixed_rows_mut::<3>(R).copy_from(&v);
    out.fixed_rows_mut::<3>(V).copy_from(&(point_mass_gravity(&r) + g_d + a_i + w_v));
    let qd = q * Quaternion::from_parts(0.0, w) * 0.5;
    out.fixed_rows_mut::<4>(Q).copy_from(&Vector4::new(qd.w, qd.i, qd.j, qd.k));
    out.fixed_rows_mut::<3>(W).copy_from(&(ii * (torque - w.cross(&(i * w))) + w_w));
    out[DV] = a_thr.norm();
    let mut j = SMatrix::<f64, 14, 14>::zeros();
    j.fixed_view_mut::<3, 3>(R, V).copy_from(&Mat3::identity());
    let g = interfaces::gravity::gradient(&r);
    j.fixed_view_mut::<3, 3>(V, R).copy_from(&g);
    j.fixed_view_mut::<3, 4>(V, Q).copy_from(&dq);
    j.fixed_view_mut::<4, 4>(Q, Q).copy_from(&(right(&Quaternion::from_parts(0.0, w)) * 0.5));
    j.fixed_view_mut::<4, 3>(Q, W).copy_from(&(left(&q).fixed_view::<4, 3>(0, 1) * 0.5));
    j.fixed_view_mut::<3, 3>(W, W).copy_from(&(-ii * (skew(&w) * i - skew(&(i * w)))));
    (out, j, da)
}

/// Advances the truth state like [`crate::dynamics::rk4_step`] and returns, with it, the exact
/// Jacobian of that step (see the module docs).
pub fn rk4_step_with_jacobian(
    veh: &Vehicle,
    x: &TruthState,
    inputs: &StepInputs,
    dt: f64,
) -> (TruthState, FrameJacobian) {
    let xi_t = &inputs.thrust_errors;
    let a_thr = apply_errors(&inputs.thrust_cmd_body, xi_t) + inputs.thrust_noise_body;
    let torque = apply_errors(&inputs.torque_cmd_body, &inputs.torque_errors);
    // ∂(true thrust, torque)/∂(command, ξ), constant over the frame.
    let de_dz =
        |xi: &ErrorParams| misalignment_dcm(&xi.misalignment) * (Mat3::identity() + Mat3::from_diagonal(&xi.scale));
    let mut da_thr = SMatrix::<f64, 3, { col::N }>::zeros();
    da_thr.fixed_view_mut::<3, 3>(0, col::THRUST_CMD).copy_from(&de_dz(xi_t));
    da_thr.fixed_view_mut::<3, 9>(0, col::THR).copy_from(&e_xi_at(&inputs.thrust_cmd_body, xi_t));
    let mut dtorque = SMatrix::<f64, 3, { col::N }>::zeros();
    dtorque.fixed_view_mut::<3, 3>(0, col::TORQUE_CMD).copy_from(&de_dz(&inputs.torque_errors));
    dtorque.fixed_view_mut::<3, 9>(0, col::TORQ).copy_from(&e_xi_at(&inputs.torque_cmd_body, &inputs.torque_errors));
    let q0 = x.q_body_to_mci.quaternion();
    let mut y0 = Y::zeros();
    y0.fixed_rows_mut::<3>(R).copy_from(&x.r_mci);
    y0.fixed_rows_mut::<3>(V).copy_from(&x.v_mci);
    y0.fixed_rows_mut::<4>(Q).copy_from(&Vector4::new(q0.w, q0.i, q0.j, q0.k));
    y0.fixed_rows_mut::<3>(W).copy_from(&x.omega_body);
    y0[DV] = x.dv_m_s;
    // Initial tangent: identity on r, v, ω, ΔV; δq = ½ q ⊗ (0, δθ).
    let mut z0 = Z::zeros();
    for k in 0..3 {
        z0[(R + k, row::POS + k)] = 1.0;
        z0[(V + k, row::VEL + k)] = 1.0;
        z0[(W + k, row::RATE + k)] = 1.0;
    }
    z0[(DV, row::DV)] = 1.0;
    z0.fixed_view_mut::<4, 3>(Q, row::ATT).copy_from(&(left(q0).fixed_view::<4, 3>(0, 1) * 0.5));
    // Input tangent of f: through the true thrust (velocity, ΔV), torque (rate), g_d and noise.
    let input_tangent = |y: &Y| -> Z {
        let q = quat_of(y);
        let (_, da, _) = rotate(&q, &a_thr);
        let mut b = Z::zeros();
        b.fixed_view_mut::<3, { col::N }>(V, 0).copy_from(&(da * da_thr));
        for k in 0..3 {
            b[(V + k, col::GD + k)] = 1.0;
            b[(V + k, col::W_V + k)] = 1.0;
            b[(W + k, col::W_W + k)] = 1.0;
        }
        let torque_rows = b.fixed_view::<3, { col::N }>(W, 0) + veh.inertia_inv * dtorque;
        b.fixed_view_mut::<3, { col::N }>(W, 0).copy_from(&torque_rows);
        let an = a_thr.norm();
        if an > 0.0 {
            b.fixed_view_mut::<1, { col::N }>(DV, 0).copy_from(&((a_thr / an).transpose() * da_thr));
        }
        b
    };
    let stage = |y: &Y, z: &Z| -> (Y, Z) {
        let (k, j, _) =
            f_and_jac(veh, y, &a_thr, &torque, &inputs.g_d_mci, &inputs.accel_noise_mci, &inputs.angular_noise_body);
        (k, j * z + input_tangent(y))
    };
    let h2 = dt / 2.0;
    let (k1, kz1) = stage(&y0, &z0);
    let (k2, kz2) = stage(&(y0 + k1 * h2), &(z0 + kz1 * h2));
    let (k3, kz3) = stage(&(y0 + k2 * h2), &(z0 + kz2 * h2));
    let (k4, kz4) = stage(&(y0 + k3 * dt), &(z0 + kz3 * dt));
    let s = dt / 6.0;
    let y1 = y0 + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * s;
    let z1 = z0 + (kz1 + kz2 * 2.0 + kz3 * 2.0 + kz4) * s;
    let q_raw = quat_of(&y1);
    let q1 = q_raw.normalize();
    // Normalization, then δθ' = 2 vec(q'* ⊗ δq') (its radial part carries no rotation).
    let qn = Vector4::new(q1.w, q1.i, q1.j, q1.k);
    let dnorm = (Matrix4::identity() - qn * qn.transpose()) / q_raw.norm();
    let conj = left(&q1.conjugate());
    let dtheta = conj.fixed_view::<3, 4>(1, 0) * dnorm * 2.0;
    let mut jac = FrameJacobian::zeros();
    jac.fixed_view_mut::<3, { col::N }>(row::POS, 0).copy_from(&z1.fixed_view::<3, { col::N }>(R, 0));
    jac.fixed_view_mut::<3, { col::N }>(row::VEL, 0).copy_from(&z1.fixed_view::<3, { col::N }>(V, 0));
    jac.fixed_view_mut::<3, { col::N }>(row::ATT, 0).copy_from(&(dtheta * z1.fixed_view::<4, { col::N }>(Q, 0)));
    jac.fixed_view_mut::<3, { col::N }>(row::RATE, 0).copy_from(&z1.fixed_view::<3, { col::N }>(W, 0));
    jac.fixed_view_mut::<1, { col::N }>(row::DV, 0).copy_from(&z1.fixed_view::<1, { col::N }>(DV, 0));
    let next = TruthState {
        r_mci: Vec3::new(y1[R], y1[R + 1], y1[R + 2]),
        v_mci: Vec3::new(y1[V], y1[V + 1], y1[V + 2]),
        q_body_to_mci: crate::Quat::from_quaternion(q_raw),
        omega_body: Vec3::new(y1[W], y1[W + 1], y1[W + 2]),
        dv_m_s: y1[DV],
    };
    (next, jac)
}
