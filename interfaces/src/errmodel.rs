//! The error-introduction function e(z, ξ) and the flight computer's correction e⁻¹
//! (thesis Eqs. 3.10-3.14, 3.25, 3.54-3.60).
//!
//! The plant applies [`apply_errors`] to every actuator command and sensor reading that has a
//! scale factor, misalignment and bias; the flight software applies [`remove_errors`] with its
//! estimate of those parameters. With the true parameters, `remove_errors(apply_errors(z, ξ), ξ)`
//! returns `z` to first order in ξ (the correction is linearized, Eq. 3.57).

use crate::conventions::skew;
use crate::{Mat3, Vec3};
use nalgebra::SMatrix;

/// Error parameters ξ = (s, ε, b) of one three-axis device (Table 3.1 ordering).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorParams {
    /// Scale-factor errors s, one per axis \[-\].
    pub scale: Vec3,
    /// Misalignment rotation vector ε \[rad\].
    pub misalignment: Vec3,
    /// Bias b, in the units of z.
    pub bias: Vec3,
}

impl ErrorParams {
    /// All-zero parameters: e and e⁻¹ are then the identity.
    pub const ZERO: ErrorParams = ErrorParams {
        scale: Vec3::new(0.0, 0.0, 0.0),
        misalignment: Vec3::new(0.0, 0.0, 0.0),
        bias: Vec3::new(0.0, 0.0, 0.0),
    };
}

/// The misalignment transformation `T(ε)` of Eq. 3.12 (exact, passive).
pub fn misalignment_dcm(eps: &Vec3) -> Mat3 {
    let a2 = eps.norm_squared();
    if a2 < 1e-24 {
        // Second-order expansion; the omitted terms are O(ε³) < 1e-36.
        return Mat3::identity() - skew(eps) + (eps * eps.transpose() - Mat3::identity() * a2) * 0.5;
    }
    if a2 < 1e-4 {
        // Below 0.01 rad (every misalignment the error models draw), the three coefficients by
        // their Taylor series to the sixth power: the first omitted term is below a⁸/8! < 3e-21
        // of the leading one, far under the last bit of a double, so this is the closed form
        // below to rounding, without a square root, a sine or a cosine.
        let c = 1.0 - a2 * (0.5 - a2 * (1.0 / 24.0 - a2 * (1.0 / 720.0)));
        let s_a = 1.0 - a2 * (1.0 / 6.0 - a2 * (1.0 / 120.0 - a2 * (1.0 / 5040.0)));
        let k = 0.5 - a2 * (1.0 / 24.0 - a2 * (1.0 / 720.0 - a2 * (1.0 / 40320.0)));
        return Mat3::identity() * c - skew(eps) * s_a + eps * eps.transpose() * k;
    }
    let angle = libm::sqrt(a2);
    Mat3::identity() * libm::cos(angle) - skew(eps) * (libm::sin(angle) / angle)
        + eps * eps.transpose() * ((1.0 - libm::cos(angle)) / a2)
}

/// Eq. 3.10 with Eqs. 3.11-3.12: `z' = T(ε) [S z + b]`, `S = I + diag(s)`.
pub fn apply_errors(z: &Vec3, xi: &ErrorParams) -> Vec3 {
    apply_errors_rotated(z, xi, &misalignment_dcm(&xi.misalignment))
}

/// [`apply_errors`] with `t`, the [`misalignment_dcm`] of `xi.misalignment`, given (a caller
/// whose misalignment is held over many samples forms it once): the same arithmetic.
pub fn apply_errors_rotated(z: &Vec3, xi: &ErrorParams, t: &Mat3) -> Vec3 {
    let scaled = z + z.component_mul(&xi.scale) + xi.bias;
    t * scaled
}

/// Eq. 3.57: `ẑ = (I − diag(ŝ)) {(I + [ε̂×]) z' − b̂}`, the linearized correction the flight
/// computer applies.
pub fn remove_errors(z_prime: &Vec3, xi_hat: &ErrorParams) -> Vec3 {
    let unrotated = z_prime + skew(&xi_hat.misalignment) * z_prime - xi_hat.bias;
    unrotated - unrotated.component_mul(&xi_hat.scale)
}

/// Eq. 3.25: `E_ξ(z̄) = [diag(z̄)  [z̄×]  I]`, the partial of e with respect to ξ = (s, ε, b) at
/// ξ = 0. By Eq. 3.60 the partial of e⁻¹ with respect to ξ̂ is `−E_ξ(z̄)`.
pub fn e_xi(z_bar: &Vec3) -> SMatrix<f64, 3, 9> {
    let mut m = SMatrix::<f64, 3, 9>::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&Mat3::from_diagonal(z_bar));
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&skew(z_bar));
    m.fixed_view_mut::<3, 3>(0, 6).copy_from(&Mat3::identity());
    m
}

/// The exact partial of the correction e⁻¹(z', ξ̂) (Eq. 3.57) with respect to ξ̂ = (s, ε, b):
/// `[−diag(u)   −(I − diag ŝ)[z'×]   −(I − diag ŝ)]` with `u = (I + [ε̂×]) z' − b̂`. At ξ̂ = 0
/// it is −E_ξ(z') (Eq. 3.60).
pub fn remove_errors_xi(z_prime: &Vec3, xi_hat: &ErrorParams) -> SMatrix<f64, 3, 9> {
    let u = z_prime + skew(&xi_hat.misalignment) * z_prime - xi_hat.bias;
    let s_inv = Mat3::identity() - Mat3::from_diagonal(&xi_hat.scale);
    let mut m = SMatrix::<f64, 3, 9>::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-Mat3::from_diagonal(&u)));
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-s_inv * skew(z_prime)));
    m.fixed_view_mut::<3, 3>(0, 6).copy_from(&(-s_inv));
    m
}

/// The partial of e(z, ξ) with respect to ξ = (s, ε, b) at a non-zero `xi` (the flight
/// software's estimate), to first order in the right Jacobian of the misalignment:
/// `[T(ε) diag(z)   [(T(ε) y)×] (I − ½[ε×])   T(ε)]` with `y = S z + b`. At ξ = 0 it is Eq. 3.25.
pub fn e_xi_at(z: &Vec3, xi: &ErrorParams) -> SMatrix<f64, 3, 9> {
    let t = misalignment_dcm(&xi.misalignment);
    let y = z + z.component_mul(&xi.scale) + xi.bias;
    let mut m = SMatrix::<f64, 3, 9>::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(t * Mat3::from_diagonal(z)));
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(skew(&(t * y)) * (Mat3::identity() - skew(&xi.misalignment) * 0.5)));
    m.fixed_view_mut::<3, 3>(0, 6).copy_from(&t);
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed form of the misalignment DCM, as the series branch must reproduce it.
    fn dcm_closed_form(eps: &Vec3) -> Mat3 {
        let angle = eps.norm();
        Mat3::identity() * angle.cos() - skew(eps) * (angle.sin() / angle)
            + eps * eps.transpose() * ((1.0 - angle.cos()) / (angle * angle))
    }

    #[test]
    fn the_small_angle_dcm_is_the_closed_form_to_rounding() {
        // Across the series branch (1e-12 to 1e-2 rad) and on both sides of its edge: every entry
        // within 4 ulp of 1 (the entries are at most 1) of the closed form, and orthonormal to
        // the same level. A series term missing or wrong would show at 1e-9 or worse.
        for &a in &[1e-11, 3e-8, 1e-6, 2e-4, 1e-3, 4e-3, 9.99e-3, 1.001e-2, 0.05] {
            let eps = Vec3::new(0.6, -0.48, 0.64) * a;
            let (m, r) = (misalignment_dcm(&eps), dcm_closed_form(&eps));
            assert!((m - r).abs().max() < 4.0 * f64::EPSILON, "angle {a}: {}", (m - r).abs().max());
            assert!((m * m.transpose() - Mat3::identity()).abs().max() < 4.0 * f64::EPSILON, "angle {a}");
        }
    }

    fn xi(k: f64) -> ErrorParams {
        ErrorParams {
            scale: Vec3::new(3e-4, -2e-4, 1e-4) * k,
            misalignment: Vec3::new(-1e-4, 2e-4, 3e-4) * k,
            bias: Vec3::new(2e-3, 1e-3, -3e-3) * k,
        }
    }

    #[test]
    fn inverse_recovers_z_to_first_order() {
        // The round-trip residual must shrink like |ξ|²: halving ξ quarters it.
        let z = Vec3::new(1.2, -3.4, 2.5);
        let r1 = (remove_errors(&apply_errors(&z, &xi(1.0)), &xi(1.0)) - z).norm();
        let r2 = (remove_errors(&apply_errors(&z, &xi(0.5)), &xi(0.5)) - z).norm();
        let r4 = (remove_errors(&apply_errors(&z, &xi(0.25)), &xi(0.25)) - z).norm();
        assert!(r1 < 1e-6, "residual {r1}");
        assert!((r1 / r2 - 4.0).abs() < 0.1 && (r2 / r4 - 4.0).abs() < 0.1, "{r1} {r2} {r4}");
        // The errors themselves are first order: e(z, ξ) − z is ~1e-3, four orders above r1.
        assert!((apply_errors(&z, &xi(1.0)) - z).norm() > 1e-3);
    }

    #[test]
    fn e_xi_matches_central_differences_of_apply_errors() {
        let z = Vec3::new(1.2, -3.4, 2.5);
        let j = e_xi(&z);
        let h = 1e-6;
        for k in 0..9 {
            let mut p = [0.0; 9];
            p[k] = h;
            let mk = |sgn: f64| ErrorParams {
                scale: Vec3::new(p[0], p[1], p[2]) * sgn,
                misalignment: Vec3::new(p[3], p[4], p[5]) * sgn,
                bias: Vec3::new(p[6], p[7], p[8]) * sgn,
            };
            let fd = (apply_errors(&z, &mk(1.0)) - apply_errors(&z, &mk(-1.0))) / (2.0 * h);
            // Central differences: truncation O(h²|z|) ~ 1e-11, rounding ~ 1e-16|z|/h ~ 1e-9.
            assert!((fd - j.column(k)).norm() < 1e-8, "column {k}");
        }
    }

    #[test]
    fn exact_misalignment_is_a_rotation() {
        let m = misalignment_dcm(&Vec3::new(0.3, -0.2, 0.5));
        assert!((m.transpose() * m - Mat3::identity()).abs().max() < 1e-15);
        let small = Vec3::new(1e-13, -2e-13, 5e-14);
        assert!((misalignment_dcm(&small) - (Mat3::identity() - skew(&small))).abs().max() < 1e-20);
    }
}
