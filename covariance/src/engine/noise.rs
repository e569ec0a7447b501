//! The white process noise of the frame maps: its inputs ([`NW`]), their kinds and error-source
//! groups ([`NOISE_KINDS`]), their intensities at a scenario's levels and the weights that let a
//! recording's maps serve other levels ([`kind_weights`]).

use crate::layout::loc;
use crate::sources::{Group, Sources};
use interfaces::errspec::ErrorSpec;
use nalgebra::SMatrix;

/// White noise inputs of one frame: thrust noise, torque noise (body), random translational
/// acceleration (MCI), random angular acceleration (body), gyro and accelerometer random walk.
pub(super) const NW: usize = 18;

/// The kinds of white noise input, three axes each in the order of [`NW`], and their error-source
/// groups: thrust and torque noise (actuators), random translational and angular accelerations
/// (gravity), angle and velocity random walk (IMU). With [`Numerics::split_noise`](super::Numerics::split_noise) the maps carry
/// each kind's noise apart.
pub(super) const NOISE_KINDS: [Group; 6] =
    [Group::Actuators, Group::Actuators, Group::Gravity, Group::Gravity, Group::Imu, Group::Imu];

/// The white noise intensities of one frame, per input ([`NW`]), at the levels of `spec` with
/// `src` on.
pub(super) fn noise_intensities(spec: &ErrorSpec, src: Sources, dt: f64) -> [f64; NW] {
    let [wg, wa] = spec.random_accel_m_s_rtsec;
    let thr = spec.thrust.noise.powi(2) * src.factor(Group::Actuators);
    let trq = spec.torquer.noise.powi(2) * src.factor(Group::Actuators);
    let wv = (wg * wg + wa * wa) / dt * src.factor(Group::Gravity);
    let ww = spec.random_angular_rad_s_rtsec.powi(2) / dt * src.factor(Group::Gravity);
    let arw = spec.gyro.noise.powi(2) * dt * src.factor(Group::Imu);
    let vrw = spec.accel.noise.powi(2) * dt * src.factor(Group::Imu);
    let mut w = [0.0; NW];
    for k in 0..3 {
        w[k] = thr;
        w[3 + k] = trq;
        w[6 + k] = wv;
        w[9 + k] = ww;
        w[12 + k] = arw;
        w[15 + k] = vrw;
    }
    w
}

/// The weights of a split-noise map's kinds ([`NOISE_KINDS`]) for a run at the levels of `spec`
/// with `src` on, on maps made at the levels of `recorded`: each kind's intensity relative to the
/// recorded one (exactly one at the same level, zero for a group off); `None` if a kind the run
/// has is not in the maps (recorded at zero).
pub(super) fn kind_weights(spec: &ErrorSpec, src: Sources, recorded: &ErrorSpec, dt: f64) -> Option<Vec<f64>> {
    let (w, r) = (noise_intensities(spec, src, dt), noise_intensities(recorded, Sources::all(), dt));
    let per = NW / NOISE_KINDS.len();
    (0..NOISE_KINDS.len())
        .map(|k| {
            let (wk, rk) = (w[k * per], r[k * per]);
            if wk == 0.0 {
                Some(0.0)
            } else if wk == rk {
                Some(1.0)
            } else if rk > 0.0 {
                Some(wk / rk)
            } else {
                None
            }
        })
        .collect()
}

/// The fast states' white-noise covariance of a map (per noise kind with
/// [`Numerics::split_noise`](super::Numerics::split_noise), else one, the sum).
pub(super) type FastQ = SMatrix<f64, { loc::NF }, { loc::NF }>;
