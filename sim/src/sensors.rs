//! The plant's sensor models as pure functions of the truth, the true error parameters and the
//! noise sample: [`crate::plant::Plant`] calls them with its random draws, the covariance analysis
//! differentiates them (the same functions, not a copy). Models (see [`crate::plant`]):
//! star tracker `q_body · exp(ε) · exp(η)`; altimeter `(1 + s) h + b + b_terr + η`; TRN
//! `e(T_bi (r − (r_site + e_map)), ξ_trn) + η`; velocimeter `e(T_bi (v − ω_moon × r), ξ_vel) + η`;
//! HDA imager `e(T_bi (r − r_site), ξ_hda) + η`;
//! IMU increments `e(Δθ/Δt, ξ_gyro) Δt + η_θ` and `e(a_thr, ξ_acc) Δt + η_v`.

use crate::dynamics::TruthState;
use crate::{Mat3, Quat, Vec3};
use interfaces::constants::R_MOON_M;
use interfaces::conventions::{dcm_mci_to_body, omega_moon_mci};
use interfaces::errmodel::{ErrorParams, apply_errors, apply_errors_rotated, misalignment_dcm};

/// Star-tracker attitude: body-to-MCI quaternion seen through the alignment error `align` and
/// the noise `eta` (both small rotation vectors, body).
pub fn star_tracker(x: &TruthState, align: &Vec3, eta: &Vec3) -> Quat {
    x.q_body_to_mci * Quat::from_scaled_axis(*align) * Quat::from_scaled_axis(*eta)
}

/// Altimeter reading \[m\]: far from the site the altitude above the mean sphere with the
/// terrain bias `terrain_m`; `near` the site, the height above the site along its vertical with
/// the near-site terrain constant in `terrain_m`.
pub fn altimeter(x: &TruthState, site_mci: &Vec3, near: bool, scale: f64, bias: f64, terrain_m: f64, eta: f64) -> f64 {
    let h = if near { (x.r_mci - site_mci).dot(&site_mci.normalize()) } else { x.r_mci.norm() - R_MOON_M };
    (1.0 + scale) * h + bias + terrain_m + eta
}

/// TRN: the vehicle's position relative to the mapped site (site plus map error `map_mci`), body.
pub fn trn(x: &TruthState, site_mci: &Vec3, map_mci: &Vec3, xi: &ErrorParams, eta: &Vec3) -> Vec3 {
    let rel = x.r_mci - (site_mci + map_mci);
    apply_errors(&(dcm_mci_to_body(&x.q_body_to_mci) * rel), xi) + eta
}

/// HDA imager: the vehicle's position relative to the site itself (the hazard field's reference
/// point, which the imager sees: no map in between, unlike the TRN), body.
pub fn hda(x: &TruthState, site_mci: &Vec3, xi: &ErrorParams, eta: &Vec3) -> Vec3 {
    let rel = x.r_mci - site_mci;
    apply_errors(&(dcm_mci_to_body(&x.q_body_to_mci) * rel), xi) + eta
}

/// Velocimeter: the surface-relative velocity, body.
pub fn velocimeter(x: &TruthState, xi: &ErrorParams, eta: &Vec3) -> Vec3 {
    let v_surf = x.v_mci - omega_moon_mci().cross(&x.r_mci);
    apply_errors(&(dcm_mci_to_body(&x.q_body_to_mci) * v_surf), xi) + eta
}

/// Gyro increment over a frame from attitude `q0` to `q1` \[rad\].
pub fn imu_delta_theta(q0: &Quat, q1: &Quat, xi: &ErrorParams, dt: f64, arw: &Vec3) -> Vec3 {
    imu_delta_theta_rotated(q0, q1, xi, &misalignment_dcm(&xi.misalignment), dt, arw)
}

/// [`imu_delta_theta`] with `t`, the misalignment's DCM, given.
pub(crate) fn imu_delta_theta_rotated(q0: &Quat, q1: &Quat, xi: &ErrorParams, t: &Mat3, dt: f64, arw: &Vec3) -> Vec3 {
    let dtheta_true = (q0.inverse() * q1).scaled_axis();
    apply_errors_rotated(&(dtheta_true / dt), xi, t) * dt + arw
}

/// Accelerometer increment over a frame of the thrust acceleration `a_thr_body` \[m/s\].
pub fn imu_delta_v(a_thr_body: &Vec3, xi: &ErrorParams, dt: f64, vrw: &Vec3) -> Vec3 {
    imu_delta_v_rotated(a_thr_body, xi, &misalignment_dcm(&xi.misalignment), dt, vrw)
}

/// [`imu_delta_v`] with `t`, the misalignment's DCM, given.
pub(crate) fn imu_delta_v_rotated(a_thr_body: &Vec3, xi: &ErrorParams, t: &Mat3, dt: f64, vrw: &Vec3) -> Vec3 {
    apply_errors_rotated(a_thr_body, xi, t) * dt + vrw
}
