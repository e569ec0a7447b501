//! Linearizations of the flight software and plant functions one frame applies, each the
//! derivative of the very function the closed loop calls: the truth integrator's exact tangent map
//! ([`sim::linear`]), the filter's exact frame transition ([`fsw::nav::frame_transition_blocks`]),
//! and central differences of the remaining functions (guidance, thrust command and steering,
//! the IMU and aiding sensor models, the gyro compensation and the filter propagation's response
//! to the accelerometer). Each is checked against finite differences of its function in the tests.

use crate::layout::{loc, nav_local};
use fsw::gnc::Gnc;
use fsw::guidance::GuidanceCmd;
use fsw::nav::{ErrVec, Estimate, ImuData, MarkovModel, N, idx, propagate_state, surface_speed};
use fsw::partition::nav_state;
use interfaces::conventions::TimeNs;
use interfaces::errmodel::ErrorParams;
use interfaces::{Quat, Vec3};
use nalgebra::SMatrix;
use sim::dynamics::TruthState;

/// Rows over the local vector.
pub type LocalRows<const R: usize> = SMatrix<f64, R, { loc::NL }>;

/// Central-difference step for navigation error-state component `i`: small against the state's
/// scale, large against its rounding (position 1e6 m → 1e-10 relative rounding, step 1 m).
pub fn nav_step(i: usize) -> f64 {
    match i {
        _ if (idx::POS..idx::POS + 3).contains(&i) || (idx::SITE..idx::SITE + 3).contains(&i) => 1.0,
        _ if (idx::VEL..idx::VEL + 3).contains(&i) => 1e-3,
        _ if (idx::ATT..idx::ATT + 3).contains(&i) => 1e-6,
        _ if (idx::RATE..idx::RATE + 3).contains(&i) => 1e-7,
        _ => 1e-6,
    }
}

/// Navigation error-state components that guidance and steering read.
pub const GNC_INPUTS: [usize; 27] = {
    let mut out = [0usize; 27];
    let starts = [idx::POS, idx::VEL, idx::ATT, idx::RATE, idx::SITE, idx::GD];
    let mut k = 0;
    while k < 6 {
        out[3 * k] = starts[k];
        out[3 * k + 1] = starts[k] + 1;
        out[3 * k + 2] = starts[k] + 2;
        k += 1;
    }
    let mut j = 0;
    while j < 9 {
        out[18 + j] = idx::THR + j;
        j += 1;
    }
    out
};

fn unit(i: usize, h: f64) -> ErrVec {
    let mut d = ErrVec::zeros();
    d[i] = h;
    d
}

/// Central differences of `f` with respect to the estimate's components read by guidance and
/// steering ([`GNC_INPUTS`]), written into their local columns of `j`.
fn nav_columns<const R: usize>(f: impl Fn(&Estimate) -> SMatrix<f64, R, 1>, x: &Estimate, j: &mut LocalRows<R>) {
    for &i in &GNC_INPUTS {
        let Some(l) = nav_local(i) else { continue };
        let h = nav_step(i);
        let (mut xp, mut xm) = (*x, *x);
        xp.inject(&unit(i, h));
        xm.inject(&unit(i, -h));
        j.set_column(l, &((f(&xp) - f(&xm)) / (2.0 * h)));
    }
}

fn cmd_vec(gnc: &Gnc, x: &Estimate, now: TimeNs, g: &GuidanceCmd) -> SMatrix<f64, 6, 1> {
    let c = gnc.command_at(&nav_state(x, now), g);
    SMatrix::<f64, 6, 1>::from_iterator(c.a_cmd_body.iter().chain(c.torque_body.iter()).copied())
}

/// Thrust command and torque (rows: `a_cmd` body, torque body) with respect to the local vector:
/// the estimate's components read by [`Gnc::command_at`] and the held guidance command.
pub fn command_jacobian(gnc: &Gnc, x: &Estimate, now: TimeNs, g: &GuidanceCmd) -> LocalRows<6> {
    let mut j = LocalRows::<6>::zeros();
    nav_columns(|xx| cmd_vec(gnc, xx, now, g), x, &mut j);
    let held = [g.a_mci, g.jerk_mci];
    let cols = d3(|v| cmd_vec(gnc, x, now, &GuidanceCmd { a_mci: *v, ..*g }), &held[0], 1e-6);
    j.fixed_columns_mut::<3>(loc::M_GA).copy_from(&cols);
    let cols = d3(|v| cmd_vec(gnc, x, now, &GuidanceCmd { jerk_mci: *v, ..*g }), &held[1], 1e-6);
    j.fixed_columns_mut::<3>(loc::M_GJ).copy_from(&cols);
    j
}

fn guid_vec(gnc: &Gnc, x: &Estimate, now: TimeNs, c: &Vec3) -> SMatrix<f64, 6, 1> {
    match gnc.guidance_at(&nav_state(x, now), c) {
        Ok(g) => SMatrix::<f64, 6, 1>::from_iterator(g.a_mci.iter().chain(g.jerk_mci.iter()).copied()),
        Err(_) => SMatrix::<f64, 6, 1>::zeros(),
    }
}

/// Guidance output (rows: acceleration, jerk, MCI) with respect to the local vector: the
/// estimate's components read by [`Gnc::guidance_at`] and the previous thrust command.
pub fn guidance_jacobian(gnc: &Gnc, x: &Estimate, now: TimeNs, c_prev: &Vec3) -> LocalRows<6> {
    let mut j = LocalRows::<6>::zeros();
    nav_columns(|xx| guid_vec(gnc, xx, now, c_prev), x, &mut j);
    let cols = d3(|c| guid_vec(gnc, x, now, c), c_prev, 1e-6);
    j.fixed_columns_mut::<3>(loc::M_CMD).copy_from(&cols);
    j
}

/// Central difference of a vector function of a 3-vector.
pub fn d3<const R: usize>(f: impl Fn(&Vec3) -> SMatrix<f64, R, 1>, at: &Vec3, h: f64) -> SMatrix<f64, R, 3> {
    let mut j = SMatrix::<f64, R, 3>::zeros();
    for k in 0..3 {
        let (mut p, mut m) = (*at, *at);
        p[k] += h;
        m[k] -= h;
        j.set_column(k, &((f(&p) - f(&m)) / (2.0 * h)));
    }
    j
}

/// Central difference with respect to an error-parameter triple (scale, misalignment, bias).
pub fn d_xi<const R: usize>(f: impl Fn(&ErrorParams) -> SMatrix<f64, R, 1>, at: &ErrorParams) -> SMatrix<f64, R, 9> {
    let mut j = SMatrix::<f64, R, 9>::zeros();
    let h = 1e-6;
    for k in 0..9 {
        let (mut p, mut m) = (*at, *at);
        let (vp, vm) = match k / 3 {
            0 => (&mut p.scale, &mut m.scale),
            1 => (&mut p.misalignment, &mut m.misalignment),
            _ => (&mut p.bias, &mut m.bias),
        };
        vp[k % 3] += h;
        vm[k % 3] -= h;
        j.set_column(k, &((f(&p) - f(&m)) / (2.0 * h)));
    }
    j
}

/// `q · exp(δθ)`.
pub fn rotate_body(q: &Quat, d: &Vec3) -> Quat {
    q * Quat::from_scaled_axis(*d)
}

/// The truth state moved by a 13-component error (position, velocity, body-side attitude, rate,
/// ΔV: the layout of [`sim::linear::row`]).
pub fn truth_plus(x: &TruthState, d: &[f64; 13]) -> TruthState {
    TruthState {
        r_mci: x.r_mci + Vec3::new(d[0], d[1], d[2]),
        v_mci: x.v_mci + Vec3::new(d[3], d[4], d[5]),
        q_body_to_mci: rotate_body(&x.q_body_to_mci, &Vec3::new(d[6], d[7], d[8])),
        omega_body: x.omega_body + Vec3::new(d[9], d[10], d[11]),
        dv_m_s: x.dv_m_s + d[12],
    }
}

/// Central-difference step of truth error component `k` (layout of [`truth_plus`]).
pub fn truth_step(k: usize) -> f64 {
    match k {
        0..3 => 1.0,
        3..6 => 1e-3,
        6..9 => 1e-6,
        9..12 => 1e-7,
        _ => 1e-3,
    }
}

/// Derivative of a function of the truth state with respect to the 13 truth error components.
pub fn d_truth<const R: usize>(f: impl Fn(&TruthState) -> SMatrix<f64, R, 1>, x: &TruthState) -> SMatrix<f64, R, 13> {
    let mut j = SMatrix::<f64, R, 13>::zeros();
    for k in 0..13 {
        let h = truth_step(k);
        let mut d = [0.0; 13];
        d[k] = h;
        let p = f(&truth_plus(x, &d));
        d[k] = -h;
        let m = f(&truth_plus(x, &d));
        j.set_column(k, &((p - m) / (2.0 * h)));
    }
    j
}

/// The filter propagation's response to the accelerometer input: ∂(estimate after the frame)/∂
/// (specific force `accel_raw`), rows in the navigation error-state layout.
pub fn propagation_accel_jacobian(x: &Estimate, imu: &ImuData, model: &MarkovModel, dt: f64) -> SMatrix<f64, N, 3> {
    let v_surf = surface_speed(&x.r, &x.v);
    let mut base = *x;
    propagate_state(&mut base, imu, model, dt, v_surf);
    let mut j = SMatrix::<f64, N, 3>::zeros();
    let h = 1e-5;
    for k in 0..3 {
        let mut out = [ErrVec::zeros(); 2];
        for (s, o) in [1.0, -1.0].iter().zip(out.iter_mut()) {
            let mut im = *imu;
            im.accel_raw[k] += s * h;
            let mut xx = *x;
            propagate_state(&mut xx, &im, model, dt, v_surf);
            *o = xx.minus(&base);
        }
        j.set_column(k, &((out[0] - out[1]) / (2.0 * h)));
    }
    j
}
