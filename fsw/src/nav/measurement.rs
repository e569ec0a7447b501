//! Measurement models: each aiding sensor's predicted measurement and its Jacobian with respect to
//! the error state (star tracker, altimeter, TRN lidar, velocimeter, HDA imager).

#![allow(clippy::indexing_slicing)] // Fixed-size matrices indexed by `idx` constants (checked by the const assert in `state`) and loop bounds ≤ N.
use super::state::{Estimate, N, idx};
use interfaces::constants::R_MOON_M;
use interfaces::conventions::{omega_moon_mci, skew};
use interfaces::errmodel::{ErrorParams, apply_errors, e_xi_at};
use interfaces::{Mat3, Quat};
use nalgebra::{SMatrix, SVector};

/// A measurement prediction and its Jacobian with respect to the error state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction<const M: usize> {
    /// Predicted measurement (for the star tracker: unused; see [`star_tracker_model`]).
    pub z: SVector<f64, M>,
    /// ∂z/∂δx.
    pub h: SMatrix<f64, M, N>,
}

fn put_block<const M: usize, const C: usize>(h: &mut SMatrix<f64, M, N>, col: usize, b: &SMatrix<f64, M, C>) {
    h.fixed_view_mut::<M, C>(0, col).copy_from(b);
}

/// Star tracker (`docs/thesis-notes.md`, "Gaps": attitude with alignment error and white noise): the
/// predicted tracker attitude `q̂ · exp(ε̂)`, and the Jacobian of the body-side residual
/// `log((q̂ exp(ε̂))⁻¹ q_meas)` with respect to δθ (`R(ε̂)ᵀ`) and δε (the first-order right
/// Jacobian `I − ½[ε̂×]`).
pub fn star_tracker_model(x: &Estimate) -> (Quat, SMatrix<f64, 3, N>) {
    let pred = x.q * Quat::from_scaled_axis(x.star);
    let mut h = SMatrix::<f64, 3, N>::zeros();
    let r_t = *Quat::from_scaled_axis(-x.star).to_rotation_matrix().matrix();
    put_block(&mut h, idx::ATT, &r_t);
    put_block(&mut h, idx::STAR, &(Mat3::identity() - skew(&x.star) * 0.5));
    (pred, h)
}

/// Altimeter: `(1 + s) h + b + b_terr`, with h the altitude above the mean sphere, or, `near` the
/// site, the height above the estimated site along its vertical.
pub fn altimeter_model(x: &Estimate, near: bool) -> Prediction<1> {
    let [s, b, t] = [x.alt.x, x.alt.y, x.alt.z];
    let mut h = SMatrix::<f64, 1, N>::zeros();
    let height = if near {
        let us = x.r_site.normalize();
        let d = x.r - x.r_site;
        let hgt = d.dot(&us);
        put_block(&mut h, idx::POS, &(us.transpose() * (1.0 + s)));
        // ∂/∂r_site of (r − r_s)·r_s/|r_s| = −û + (I − ûûᵀ)(r − r_s)/|r_s|.
        let ds = -us + (d - us * hgt) / x.r_site.norm();
        put_block(&mut h, idx::SITE, &(ds.transpose() * (1.0 + s)));
        hgt
    } else {
        let ir = x.r.normalize();
        put_block(&mut h, idx::POS, &(ir.transpose() * (1.0 + s)));
        x.r.norm() - R_MOON_M
    };
    h[(0, idx::ALT_SCALE)] = height;
    h[(0, idx::ALT_BIAS)] = 1.0;
    h[(0, idx::TERRAIN)] = 1.0;
    Prediction { z: SVector::<f64, 1>::new((1.0 + s) * height + b + t), h }
}

/// Partial of `e(ρ, ξ̂)` with respect to ρ at the estimate: `T(ε̂) S(ŝ)`.
fn de_dz(xi: &ErrorParams) -> Mat3 {
    interfaces::errmodel::misalignment_dcm(&xi.misalignment) * (Mat3::identity() + Mat3::from_diagonal(&xi.scale))
}

/// TRN lidar: `e(T̂_bi (r̂ − (r̂_site + ê_map)), ξ̂_trn)` (`docs/thesis-notes.md`, "Gaps").
pub fn trn_model(x: &Estimate) -> Prediction<3> {
    let t_bi = *x.q.to_rotation_matrix().matrix();
    let t_bi = t_bi.transpose();
    let rho = t_bi * (x.r - x.r_site - x.map);
    let je = de_dz(&x.trn);
    let mut h = SMatrix::<f64, 3, N>::zeros();
    put_block(&mut h, idx::POS, &(je * t_bi));
    put_block(&mut h, idx::SITE, &(-je * t_bi));
    put_block(&mut h, idx::MAP, &(-je * t_bi));
    put_block(&mut h, idx::ATT, &(je * skew(&rho)));
    put_block(&mut h, idx::TRN, &e_xi_at(&rho, &x.trn));
    Prediction { z: apply_errors(&rho, &x.trn), h }
}

/// HDA imager (thesis section 7.2, Table 7.4): `e(T̂_bi (r̂ − r̂_site), ξ̂_hda)`, the position
/// relative to the site itself. Unlike the TRN's, the prediction has no map error: the imager sees
/// the hazard field, whose reference point *is* the site, so a scan ties the vehicle to the site
/// whatever the site's inertial (map-tie) error.
pub fn hda_model(x: &Estimate) -> Prediction<3> {
    let t_bi = x.q.to_rotation_matrix().matrix().transpose();
    let rho = t_bi * (x.r - x.r_site);
    let je = de_dz(&x.hda);
    let mut h = SMatrix::<f64, 3, N>::zeros();
    put_block(&mut h, idx::POS, &(je * t_bi));
    put_block(&mut h, idx::SITE, &(-je * t_bi));
    put_block(&mut h, idx::ATT, &(je * skew(&rho)));
    put_block(&mut h, idx::HDA, &e_xi_at(&rho, &x.hda));
    Prediction { z: apply_errors(&rho, &x.hda), h }
}

/// Velocimeter: `e(T̂_bi (v̂ − ω_moon × r̂), ξ̂_vel)` (`docs/thesis-notes.md`, "Gaps").
pub fn velocimeter_model(x: &Estimate) -> Prediction<3> {
    let t_bi = x.q.to_rotation_matrix().matrix().transpose();
    let w = omega_moon_mci();
    let rho = t_bi * (x.v - w.cross(&x.r));
    let je = de_dz(&x.velm);
    let mut h = SMatrix::<f64, 3, N>::zeros();
    put_block(&mut h, idx::VEL, &(je * t_bi));
    put_block(&mut h, idx::POS, &(-je * t_bi * skew(&w)));
    put_block(&mut h, idx::ATT, &(je * skew(&rho)));
    put_block(&mut h, idx::VELM, &e_xi_at(&rho, &x.velm));
    Prediction { z: apply_errors(&rho, &x.velm), h }
}
