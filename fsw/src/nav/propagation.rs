//! One minor frame's propagation of the estimate: the compensated IMU data, the frame's
//! kinematics (shared with the frame's transition) and the state propagation itself.

#![allow(clippy::indexing_slicing)] // Fixed-size matrices indexed by `idx` constants (checked by the const assert in `state`) and loop bounds ≤ N.
use super::markov::MarkovModel;
use super::state::{Estimate, NC, NP, idx};
use crate::Vec3;
use interfaces::errmodel::{ErrorParams, remove_errors};
use interfaces::{Mat3, Quat};
use nalgebra::SVector;

/// Compensated IMU data for one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuData {
    /// Raw average body rate ω̃ = Δθ/Δt \[rad/s\].
    pub omega_raw: Vec3,
    /// Raw average specific force ã = Δv/Δt \[m/s²\].
    pub accel_raw: Vec3,
    /// Whether the main engine was commanded on over the frame. ΔV̂ integrates the corrected
    /// acceleration only then (Eq. 5.15 during powered flight): during the coast the corrected
    /// accelerometer reads bias residual and noise, whose magnitude would otherwise accumulate
    /// (about 1.7 m/s over the baseline's 55-minute coast).
    pub engine_on: bool,
}

/// Two-body gravity −μ r/r³.
fn gravity(r: &Vec3) -> Vec3 {
    crate::control::gravity(r)
}

/// The parts of one frame's propagation that its transition uses too, computed once per frame.
#[derive(Clone, Copy, Debug)]
pub(super) struct FrameKinematics {
    /// Corrected specific force, body.
    pub(super) a_c: Vec3,
    /// `exp(ω̂ Δt/2)`.
    pub(super) q_half: Quat,
    /// `exp(ω̂ Δt)`.
    pub(super) q_step: Quat,
    /// Specific force at the mid-frame attitude, MCI.
    a_i: Vec3,
    /// Midpoint position.
    pub(super) r_mid: Vec3,
}

impl FrameKinematics {
    pub(super) fn new(x: &Estimate, imu: &ImuData, dt: f64) -> FrameKinematics {
        let a_c = remove_errors(&imu.accel_raw, &x.acc);
        let q_half = Quat::from_scaled_axis(x.omega * (dt * 0.5));
        let a_i = (x.q * q_half) * a_c;
        // Midpoint (RK2) translation: gravity at the midpoint position.
        let r_mid = x.r + x.v * (dt * 0.5) + (gravity(&x.r) + x.g_d + a_i) * (dt * dt * 0.125);
        FrameKinematics { a_c, q_half, q_step: Quat::from_scaled_axis(x.omega * dt), a_i, r_mid }
    }
}

/// Propagates the estimate over one frame of `dt` seconds with compensated IMU data (Eqs. 3.49,
/// 3.51-3.57, 3.64, 3.74-3.76, 5.14-5.15). The body rate is the one in the estimate (the gyro
/// correction of Eq. 3.68 is a separate step, [`Filter::gyro_correction`]; Eq. 3.70 holds in
/// between). The surface speed `v_surf` that sets the distance-correlated decay rates is an input
/// evaluated at the frame start (the equivalent time constants of Eq. 3.43), so the parameters'
/// decay does not depend on the state being propagated; that is the function
/// [`frame_transition`] linearizes.
///
/// [`Filter::gyro_correction`]: super::Filter::gyro_correction
/// [`frame_transition`]: super::frame_transition
pub fn propagate_state(x: &mut Estimate, imu: &ImuData, model: &MarkovModel, dt: f64, v_surf: f64) {
    let d = model.decays(v_surf, dt);
    let k = FrameKinematics::new(x, imu, dt);
    propagate_state_decaying(x, imu, dt, &d, &model.moon_rotation(dt), &k);
}

/// [`propagate_state`] with the parameters' decay factors over the frame given (`d[j]` for
/// parameter `j`), the Moon's rotation over the frame `rz` and the frame's kinematics `k` (of
/// `x` as it stands).
pub(super) fn propagate_state_decaying(
    x: &mut Estimate,
    imu: &ImuData,
    dt: f64,
    d: &SVector<f64, NP>,
    rz: &Mat3,
    k: &FrameKinematics,
) {
    let (a_c, a_i) = (k.a_c, k.a_i);
    let v_new = x.v + (a_i + gravity(&k.r_mid) + x.g_d) * dt;
    x.r += (x.v + v_new) * (dt * 0.5);
    x.v = v_new;
    x.q *= k.q_step;
    x.q.renormalize();
    x.r_site = rz * x.r_site;
    if imu.engine_on {
        x.dv += a_c.norm() * dt;
    }
    // Markov parameters decay exactly (Eq. 3.74-3.75).
    let decay = |j: usize| d[j - NC];
    let scale3 = |v: &mut Vec3, i: usize| {
        for k in 0..3 {
            v[k] *= decay(i + k);
        }
    };
    scale3(&mut x.map, idx::MAP);
    let scale_p = |e: &mut ErrorParams, i: usize| {
        for k in 0..3 {
            e.scale[k] *= decay(i + k);
            e.misalignment[k] *= decay(i + 3 + k);
            e.bias[k] *= decay(i + 6 + k);
        }
    };
    scale_p(&mut x.gyro, idx::GYRO);
    scale3(&mut x.star, idx::STAR);
    scale_p(&mut x.torq, idx::TORQ);
    scale_p(&mut x.thr, idx::THR);
    scale_p(&mut x.velm, idx::VELM);
    scale_p(&mut x.trn, idx::TRN);
    scale_p(&mut x.acc, idx::ACC);
    scale3(&mut x.alt, idx::ALT_SCALE);
    scale3(&mut x.g_d, idx::GD);
    scale_p(&mut x.hda, idx::HDA);
}
