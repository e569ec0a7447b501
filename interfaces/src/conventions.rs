//! Frame, quaternion and time conventions, written down once for the whole workspace.
//!
//! # Frames
//!
//! * **MCI** (`*_mci`): Moon-centred inertial. z is the Moon's spin axis; x points to the lunar
//!   meridian at the scenario epoch rotated back by `initial_meridian` (so the meridian's inertial
//!   longitude at t = 0 is θ0, Eq. 3.1).
//! * **MCMF** (`*_mcmf`): Moon-centred Moon-fixed, rotating about z at ω_moon (Eq. 3.2):
//!   `r_mci = Rz(θ0 + ω_moon t) r_mcmf` ([`mcmf_to_mci`]).
//! * **Landing frame** (`*_lf`): axes fixed in MCMF at the landing site: x downrange (horizontal,
//!   along the approach azimuth), y crossrange (`up × downrange`, to the left of the track), z up
//!   (along the site's radius). Guidance targets are written in it ([`LandingFrame`]).
//! * **Body** (`*_body`): vehicle axes. The main engine thrusts along the body-fixed unit vector
//!   `engine_axis_body` (scenario), anti-parallel to the plume.
//!
//! # Quaternions
//!
//! The thesis (Eqs. 3.19-3.23) uses a scalar-last quaternion `q = [x y z s]` with the passive
//! direction-cosine matrix `T(q) = cos φ I − sin φ [u×] + (1 − cos φ) u uᵀ`, the product
//! `q₃ = q₁ ⊗ q₂` with `T(q₃) = T(q₁) T(q₂)`, the kinematics `q̇ = ½ ω' ⊗ q` and the attitude error
//! on the body side, `T = (I − [δθ×]) T̄` (Eq. 3.28).
//!
//! The code uses nalgebra's Hamilton [`Quat`] and calls it `q_body_to_mci`: it rotates body-frame
//! components into MCI components, `v_mci = q_body_to_mci * v_body`. The mapping is:
//!
//! * the four numbers are the same: thesis `ᵇᵢq = [x y z s]` is `Quaternion::new(s, x, y, z)`
//!   ([`from_thesis`], [`to_thesis`]);
//! * thesis `T(ᵇᵢq)` (inertial → body) is `q_body_to_mci.to_rotation_matrix().transpose()`;
//! * thesis `q₁ ⊗ q₂` is Hamilton `q₂ * q₁`;
//! * thesis kinematics `½ ω' ⊗ q` is Hamilton `½ q * (0, ω_body)`;
//! * the thesis body-side error `T = (I − [δθ×]) T̄` is `q = q̄ * exp(δθ / 2)`
//!   ([`attitude_error_body`] recovers δθ).
//!
//! Each line is checked in this module's tests against a literal implementation of the thesis
//! equations ([`thesis_dcm`], [`thesis_otimes_matrix`], [`thesis_quat_rate`]).
//!
//! # Time
//!
//! Flight time is an integer count of nanoseconds since the scenario epoch ([`TimeNs`]). Seconds as
//! `f64` are derived from it where an equation needs them, never accumulated.

use crate::constants::OMEGA_MOON_RAD_S;
use crate::{Mat3, Quat, Vec3};
use nalgebra::{Matrix4, Quaternion, Vector4};
use serde::{Deserialize, Serialize};

/// Nanoseconds since the scenario epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[repr(transparent)]
pub struct TimeNs(pub u64);

impl TimeNs {
    /// Nanoseconds per second.
    pub const PER_SECOND: u64 = 1_000_000_000;

    /// Seconds since the epoch, derived (not accumulated) from the integer count.
    pub fn as_secs_f64(self) -> f64 {
        // Split to keep full precision for long runs.
        (self.0 / Self::PER_SECOND) as f64 + (self.0 % Self::PER_SECOND) as f64 * 1e-9
    }

    /// Seconds from `earlier` to `self` (negative if `earlier` is later).
    pub fn secs_since(self, earlier: TimeNs) -> f64 {
        if self.0 >= earlier.0 {
            TimeNs(self.0 - earlier.0).as_secs_f64()
        } else {
            -TimeNs(earlier.0 - self.0).as_secs_f64()
        }
    }

    /// `self + ns`, saturating at the end of representable time.
    pub fn plus_ns(self, ns: u64) -> TimeNs {
        TimeNs(self.0.saturating_add(ns))
    }
}

/// Skew-symmetric cross-product matrix: `skew(a) * b == a × b` (the thesis' `[a×]`).
pub fn skew(a: &Vec3) -> Mat3 {
    Mat3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// The code quaternion with the same four numbers as thesis `[x y z s]`.
pub fn from_thesis(q_xyzs: [f64; 4]) -> Quat {
    Quat::from_quaternion(Quaternion::new(q_xyzs[3], q_xyzs[0], q_xyzs[1], q_xyzs[2]))
}

/// Thesis `[x y z s]` of a code quaternion.
pub fn to_thesis(q: &Quat) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

/// Thesis Eq. 3.20, literally: `T(q) = cos φ I − sin φ [u×] + (1 − cos φ) u uᵀ`.
pub fn thesis_dcm(q_xyzs: [f64; 4]) -> Mat3 {
    let r = Vec3::new(q_xyzs[0], q_xyzs[1], q_xyzs[2]);
    let s = q_xyzs[3];
    let sin_half = r.norm();
    if sin_half < 1e-300 {
        return Mat3::identity();
    }
    let u = r / sin_half;
    let phi = 2.0 * libm::atan2(sin_half, s);
    Mat3::identity() * libm::cos(phi) - skew(&u) * libm::sin(phi) + u * u.transpose() * (1.0 - libm::cos(phi))
}

/// Thesis Eq. 3.22, literally: the matrix `[q⊗]` with `q₁ ⊗ q₂ = [q₁⊗] q₂`.
pub fn thesis_otimes_matrix(q_xyzs: [f64; 4]) -> Matrix4<f64> {
    let [x, y, z, s] = q_xyzs;
    Matrix4::new(
        s, z, -y, x, //
        -z, s, x, y, //
        y, -x, s, z, //
        -x, -y, -z, s,
    )
}

/// Thesis Eq. 3.21: `q₁ ⊗ q₂`.
pub fn thesis_otimes(q1: [f64; 4], q2: [f64; 4]) -> [f64; 4] {
    let p = thesis_otimes_matrix(q1) * Vector4::from(q2);
    [p[0], p[1], p[2], p[3]]
}

/// Thesis Eq. 3.23: `q̇ = ½ ω' ⊗ q` with `ω' = [ω; 0]`.
pub fn thesis_quat_rate(q_xyzs: [f64; 4], omega_body: &Vec3) -> [f64; 4] {
    let w = [omega_body.x, omega_body.y, omega_body.z, 0.0];
    let p = thesis_otimes(w, q_xyzs);
    [0.5 * p[0], 0.5 * p[1], 0.5 * p[2], 0.5 * p[3]]
}

/// Time derivative of the code quaternion `q_body_to_mci` for body rate `omega_body` \[rad/s\]
/// (the Hamilton form of Eq. 3.23), as raw quaternion components.
pub fn quat_rate(q_body_to_mci: &Quaternion<f64>, omega_body: &Vec3) -> Quaternion<f64> {
    q_body_to_mci * Quaternion::from_parts(0.0, *omega_body) * 0.5
}

/// Inertial-to-body direction-cosine matrix, the thesis' `ᵇᵢT = T(ᵇᵢq)`.
pub fn dcm_mci_to_body(q_body_to_mci: &Quat) -> Mat3 {
    q_body_to_mci.to_rotation_matrix().matrix().transpose()
}

/// Body-side small-angle attitude error δθ of `q` relative to `q_ref` (Eq. 3.28):
/// `T(q) = (I − [δθ×]) T(q_ref)`, i.e. `q = q_ref * exp(δθ/2)`.
pub fn attitude_error_body(q: &Quat, q_ref: &Quat) -> Vec3 {
    let dq = q_ref.inverse() * q;
    let sign = if dq.w < 0.0 { -1.0 } else { 1.0 };
    Vec3::new(dq.i, dq.j, dq.k) * (2.0 * sign)
}

/// Rotation from MCMF to MCI components at `t_s` seconds after the epoch:
/// `Rz(θ0 + ω_moon t)` (Eqs. 3.1-3.2).
pub fn mcmf_to_mci(t_s: f64, initial_meridian_rad: f64) -> Mat3 {
    let a = initial_meridian_rad + OMEGA_MOON_RAD_S * t_s;
    let (s, c) = (libm::sin(a), libm::cos(a));
    Mat3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Moon rotation vector in MCI (and MCMF) components \[rad/s\].
pub fn omega_moon_mci() -> Vec3 {
    Vec3::new(0.0, 0.0, OMEGA_MOON_RAD_S)
}

/// Site position in MCMF for selenocentric latitude and longitude on a sphere of `radius_m` (Eq. 3.1).
pub fn site_mcmf(latitude_rad: f64, longitude_rad: f64, radius_m: f64) -> Vec3 {
    let (sl, cl) = (libm::sin(latitude_rad), libm::cos(latitude_rad));
    let (so, co) = (libm::sin(longitude_rad), libm::cos(longitude_rad));
    Vec3::new(cl * co, cl * so, sl) * radius_m
}

/// Coast attitude: the engine axis `pitch` above the anti-velocity direction toward the radius
/// vector, and the rate at which that direction turns (the orbit rate `r × v / r²`), both MCI.
/// Shared by the flight software (which steers to it) and the plant (which starts there).
pub fn coast_direction(r: &Vec3, v: &Vec3, pitch_rad: f64) -> (Vec3, Vec3) {
    let vn = v.norm();
    let rn = r.norm();
    if vn <= 0.0 || rn <= 0.0 {
        return (Vec3::z(), Vec3::zeros());
    }
    let back = -v / vn;
    let up_perp = r - (v / vn) * r.dot(&(v / vn));
    let upn = up_perp.norm();
    let up = if upn > 0.0 { up_perp / upn } else { r / rn };
    let d = back * libm::cos(pitch_rad) + up * libm::sin(pitch_rad);
    (d, r.cross(v) / (rn * rn))
}

/// LVLH axes of a vehicle state, as columns in MCI: x downrange (horizontal, along the motion),
/// y crossrange (orbit normal), z up.
pub fn lvlh_to_mci(r: &Vec3, v: &Vec3) -> Mat3 {
    let z = r.normalize();
    let y = r.cross(v).normalize();
    let x = y.cross(&z);
    Mat3::from_columns(&[x, y, z])
}

/// Local frame at a surface point, as columns in the components of `up`'s frame: east, north, up.
pub fn enu_axes(up: &Vec3) -> Mat3 {
    let u = up.normalize();
    let east = Vec3::z().cross(&u).normalize();
    let north = u.cross(&east);
    Mat3::from_columns(&[east, north, u])
}

/// The landing frame: axes fixed in MCMF at the site (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LandingFrame {
    /// Columns are the landing-frame axes (downrange, crossrange, up) in MCMF components, so
    /// `v_mcmf = lf_to_mcmf * v_lf`.
    pub lf_to_mcmf: Mat3,
}

impl LandingFrame {
    /// Landing frame at a site with unit radius vector `up_mcmf` and approach azimuth
    /// `azimuth_rad` (from local north toward east). Undefined at the poles; the scenario
    /// validation keeps the site latitude below 89°.
    pub fn new(up_mcmf: &Vec3, azimuth_rad: f64) -> LandingFrame {
        let up = up_mcmf.normalize();
        let east = Vec3::z().cross(&up).normalize();
        let north = up.cross(&east);
        let downrange = north * libm::cos(azimuth_rad) + east * libm::sin(azimuth_rad);
        let crossrange = up.cross(&downrange);
        LandingFrame { lf_to_mcmf: Mat3::from_columns(&[downrange, crossrange, up]) }
    }
}

/// Height above the site along its local vertical \[m\].
pub fn height_above_site(r: &Vec3, r_site: &Vec3) -> f64 {
    (r - r_site).dot(&r_site.normalize())
}

/// Horizontal speed over the rotating surface \[m/s\] (Eq. 3.40/3.76): the rate at which the
/// distance-correlated processes (gravity disturbance, terrain) decorrelate, for the plant's
/// processes and the filter's model alike.
pub fn horizontal_surface_speed(r: &Vec3, v: &Vec3) -> f64 {
    let ir = r.normalize();
    (v - ir * ir.dot(v) - omega_moon_mci().cross(r)).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Mat3, b: &Mat3, tol: f64) -> bool {
        (a - b).abs().max() < tol
    }

    fn sample_quats() -> [[f64; 4]; 4] {
        let mut out = [[0.0; 4]; 4];
        let raw = [[0.1, -0.4, 0.3, 0.8], [-0.7, 0.2, 0.1, 0.3], [0.0, 0.0, 0.6, -0.8], [0.5, 0.5, -0.5, 0.5]];
        for (o, r) in out.iter_mut().zip(raw.iter()) {
            let n = libm::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
            *o = [r[0] / n, r[1] / n, r[2] / n, r[3] / n];
        }
        out
    }

    #[test]
    fn dcm_mapping_matches_eq_3_20() {
        for q in sample_quats() {
            let code = from_thesis(q);
            assert!(close(&thesis_dcm(q), &dcm_mci_to_body(&code), 1e-14));
            assert_eq!(to_thesis(&code), q);
        }
    }

    #[test]
    fn otimes_is_reversed_hamilton_product_and_composes_dcms() {
        let qs = sample_quats();
        for a in qs {
            for b in qs {
                let thesis = thesis_otimes(a, b);
                let code = from_thesis(b) * from_thesis(a);
                let ct = to_thesis(&code);
                for k in 0..4 {
                    assert!((thesis[k] - ct[k]).abs() < 1e-14);
                }
                // T(q1 ⊗ q2) = T(q1) T(q2)  (text after Eq. 3.22).
                assert!(close(&thesis_dcm(thesis), &(thesis_dcm(a) * thesis_dcm(b)), 1e-13));
            }
        }
    }

    #[test]
    fn kinematics_match_eq_3_23() {
        let w = Vec3::new(0.03, -0.2, 0.11);
        for q in sample_quats() {
            let t = thesis_quat_rate(q, &w);
            let c = quat_rate(from_thesis(q).quaternion(), &w);
            let c = [c.i, c.j, c.k, c.w];
            for k in 0..4 {
                assert!((t[k] - c[k]).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn body_side_attitude_error_matches_eq_3_28() {
        let qref = from_thesis(sample_quats()[1]);
        let dtheta = Vec3::new(2e-4, -1e-4, 3e-4);
        let q = qref * Quat::from_scaled_axis(dtheta);
        // T = (I - [δθ×]) T̄ to first order: the residual is second order, |δθ|² ≈ 1.4e-7.
        let lhs = dcm_mci_to_body(&q);
        let rhs = (Mat3::identity() - skew(&dtheta)) * dcm_mci_to_body(&qref);
        assert!(close(&lhs, &rhs, 2e-7));
        assert!((attitude_error_body(&q, &qref) - dtheta).norm() < 1e-11);
    }

    #[test]
    fn landing_frame_is_right_handed_and_points_as_documented() {
        let up = site_mcmf(0.3, 1.1, 1.0);
        let lf = LandingFrame::new(&up, core::f64::consts::FRAC_PI_2); // heading east
        let m = lf.lf_to_mcmf;
        assert!(close(&(m.transpose() * m), &Mat3::identity(), 1e-14));
        assert!((m.determinant() - 1.0).abs() < 1e-14);
        assert!((m.column(2) - up).norm() < 1e-14);
        let east = Vec3::z().cross(&up).normalize();
        assert!((m.column(0) - east).norm() < 1e-14);
    }

    #[test]
    fn time_is_integer_and_exact() {
        let t = TimeNs(3_423_000_000_020);
        assert_eq!(t.as_secs_f64(), 3423.00000002);
        assert_eq!(TimeNs(5).secs_since(TimeNs(10)), -5e-9);
    }
}
