//! PDI range trigger: the three range definitions of thesis section 6.2 and their partial
//! derivatives with respect to the estimated vehicle and site positions (Table 6.1, re-derived:
//! the printed great-circle row is garbled, see `docs/thesis-notes.md`, erratum 4), and the trigger itself.

use crate::Vec3;
use interfaces::scenario::PdiTrigger;

/// A range and its gradients.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    /// Range ρ \[m\].
    pub rho_m: f64,
    /// ∂ρ/∂r̂ (vehicle position, MCI) \[-\].
    pub d_r: Vec3,
    /// ∂ρ/∂r̂_site (site position, MCI) \[-\].
    pub d_site: Vec3,
}

/// Central angle α between two position vectors, robust at small angles (atan2 form of Eq. 6.24).
pub fn central_angle(r: &Vec3, r_site: &Vec3) -> f64 {
    libm::atan2(r.cross(r_site).norm(), r.dot(r_site))
}

/// Slant range ρ₁ = ‖r̂_site − r̂‖ (Eqs. 6.21-6.22).
pub fn slant(r: &Vec3, r_site: &Vec3) -> Range {
    let d = r_site - r;
    let rho = d.norm();
    let u = if rho > 0.0 { d / rho } else { Vec3::zeros() };
    Range { rho_m: rho, d_r: -u, d_site: u }
}

/// Great-circle range ρ₂ = R α (Eqs. 6.23-6.26), with R the radius the range is measured on.
///
/// ∂α/∂r̂ = −(1/(r sin α)) î_siteᵀ (I − î_r î_rᵀ) and symmetrically for the site. Near α = 0 the
/// gradient is undefined; it is returned as zero there (the trigger never fires near α = 0
/// because the trigger range is kilometres).
pub fn great_circle(r: &Vec3, r_site: &Vec3, radius_m: f64) -> Range {
    let alpha = central_angle(r, r_site);
    let (rn, sn) = (r.norm(), r_site.norm());
    let sin_a = libm::sin(alpha);
    if sin_a < 1e-12 || rn <= 0.0 || sn <= 0.0 {
        return Range { rho_m: radius_m * alpha, d_r: Vec3::zeros(), d_site: Vec3::zeros() };
    }
    let (ir, is) = (r / rn, r_site / sn);
    let d_r = -(is - ir * ir.dot(&is)) * (radius_m / (rn * sin_a));
    let d_site = -(ir - is * is.dot(&ir)) * (radius_m / (sn * sin_a));
    Range { rho_m: radius_m * alpha, d_r, d_site }
}

/// Site-horizontal range ρ₃ = r̂ sin α (Eqs. 6.27-6.31): the distance from the site's local
/// vertical, measured in its tangent plane.
pub fn horizontal(r: &Vec3, r_site: &Vec3) -> Range {
    let sn = r_site.norm();
    if sn <= 0.0 {
        return Range { rho_m: r.norm(), d_r: Vec3::zeros(), d_site: Vec3::zeros() };
    }
    let is = r_site / sn;
    let pr = r - is * is.dot(r); // (I − î_s î_sᵀ) r̂
    let rho = pr.norm();
    if rho < 1e-9 {
        return Range { rho_m: rho, d_r: Vec3::zeros(), d_site: Vec3::zeros() };
    }
    let d_r = pr / rho; // Eq. 6.29
    let d_site = -pr * (is.dot(r) / (sn * rho)); // Eq. 6.30/6.31
    Range { rho_m: rho, d_r, d_site }
}

/// The selected range alone for a trigger kind \[m\] (`None` for the time trigger): [`range`]'s
/// `rho_m` by the same expressions (so the same bits; tested), without the sine and the
/// gradients, for a sequencer that compares the range with its threshold every frame.
pub fn range_m(kind: PdiTrigger, r: &Vec3, r_site: &Vec3, radius_m: f64) -> Option<f64> {
    match kind {
        PdiTrigger::Slant => Some((r_site - r).norm()),
        PdiTrigger::GreatCircle => Some(great_circle_m(r, r_site, radius_m)),
        PdiTrigger::Horizontal => {
            let sn = r_site.norm();
            if sn <= 0.0 {
                return Some(r.norm());
            }
            let is = r_site / sn;
            Some((r - is * is.dot(r)).norm())
        }
        PdiTrigger::Time => None,
    }
}

/// [`great_circle`]'s range alone \[m\] (the same expression, so the same bits).
pub fn great_circle_m(r: &Vec3, r_site: &Vec3, radius_m: f64) -> f64 {
    radius_m * central_angle(r, r_site)
}

/// The selected range for a trigger kind (`None` for the time trigger).
pub fn range(kind: PdiTrigger, r: &Vec3, r_site: &Vec3, radius_m: f64) -> Option<Range> {
    match kind {
        PdiTrigger::Slant => Some(slant(r, r_site)),
        PdiTrigger::GreatCircle => Some(great_circle(r, r_site, radius_m)),
        PdiTrigger::Horizontal => Some(horizontal(r, r_site)),
        PdiTrigger::Time => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::constants::R_MOON_M;

    type F = fn(&Vec3, &Vec3) -> Range;

    fn check(f: F, r: Vec3, s: Vec3) {
        let g = f(&r, &s);
        let h = 1.0; // metres; ranges are ~1e5 m, curvature terms ~1/ρ, so truncation ~h²/ρ² ≪ 1e-7
        for k in 0..3 {
            let mut e = Vec3::zeros();
            e[k] = h;
            let fd_r = (f(&(r + e), &s).rho_m - f(&(r - e), &s).rho_m) / (2.0 * h);
            let fd_s = (f(&r, &(s + e)).rho_m - f(&r, &(s - e)).rho_m) / (2.0 * h);
            // Tolerance: round-off of ranges ~1e6 m is ~1e-10 m, /2h → 1e-10; truncation
            // h²ρ'''/6 with ρ''' ~ 1/ρ² ~ 1e-10. 1e-7 leaves margin and still catches a wrong term
            // (every gradient entry here is ≥ 1e-3 in magnitude or exactly zero).
            assert!((fd_r - g.d_r[k]).abs() < 1e-7, "d_r[{k}] analytic {} fd {}", g.d_r[k], fd_r);
            assert!((fd_s - g.d_site[k]).abs() < 1e-7, "d_site[{k}] analytic {} fd {}", g.d_site[k], fd_s);
        }
    }

    fn cases() -> [(Vec3, Vec3); 3] {
        let site = Vec3::new(0.3, 0.9, 0.2).normalize() * R_MOON_M;
        [
            (Vec3::new(0.5, 0.8, 0.1).normalize() * (R_MOON_M + 22_650.0), site),
            (Vec3::new(0.31, 0.9, 0.19).normalize() * (R_MOON_M + 2_000.0), site),
            (Vec3::new(-0.2, 0.95, 0.3).normalize() * (R_MOON_M + 100_000.0), site),
        ]
    }

    #[test]
    fn slant_partials_match_central_differences() {
        for (r, s) in cases() {
            check(slant, r, s);
        }
    }

    #[test]
    fn great_circle_partials_match_central_differences() {
        for (r, s) in cases() {
            check(|r, s| great_circle(r, s, R_MOON_M), r, s);
        }
    }

    #[test]
    fn horizontal_partials_match_central_differences() {
        for (r, s) in cases() {
            check(horizontal, r, s);
        }
    }

    #[test]
    fn the_range_alone_is_the_range_with_gradients_bit_for_bit() {
        let kinds = [PdiTrigger::Slant, PdiTrigger::GreatCircle, PdiTrigger::Horizontal, PdiTrigger::Time];
        let mut all = cases().to_vec();
        // The degenerate branches: a zero site, the vehicle over the site.
        all.push((Vec3::new(1.0, 2.0, 3.0) * 1e5, Vec3::zeros()));
        all.push((Vec3::new(0.0, 0.0, R_MOON_M + 10.0), Vec3::new(0.0, 0.0, R_MOON_M)));
        for (r, s) in all {
            for kind in kinds {
                let full = range(kind, &r, &s, R_MOON_M).map(|g| g.rho_m.to_bits());
                assert_eq!(range_m(kind, &r, &s, R_MOON_M).map(f64::to_bits), full, "{kind:?} at {r:?}, {s:?}");
            }
            assert_eq!(great_circle_m(&r, &s, R_MOON_M).to_bits(), great_circle(&r, &s, R_MOON_M).rho_m.to_bits());
        }
    }

    #[test]
    fn ranges_agree_geometrically() {
        // Vehicle 500 km of arc ahead of the site in the equatorial plane at 22.65 km altitude.
        let alpha = 500_000.0 / R_MOON_M;
        let site = Vec3::new(R_MOON_M, 0.0, 0.0);
        let r = Vec3::new(libm::cos(alpha), libm::sin(alpha), 0.0) * (R_MOON_M + 22_650.0);
        assert!((great_circle(&r, &site, R_MOON_M).rho_m - 500_000.0).abs() < 1e-6);
        assert!((horizontal(&r, &site).rho_m - r.norm() * libm::sin(alpha)).abs() < 1e-6);
        let chord = (r - site).norm();
        assert!((slant(&r, &site).rho_m - chord).abs() < 1e-9);
        // Ordering for a vehicle above the surface far from the site: ρ3 < ρ2 < ρ1 here.
        assert!(horizontal(&r, &site).rho_m < 500_000.0 && chord > 500_000.0);
    }
}
