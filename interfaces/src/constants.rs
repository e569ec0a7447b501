//! Moon constants and unit conversions (`docs/thesis-notes.md`, "Constants"; thesis Eqs. 3.1-3.2, 3.8).
//!
//! All values are SI. Configuration files use the units named in their field names and convert
//! once, at load time, with the factors below.

/// Mean lunar radius R_moon \[m\]. The landing site sits on this sphere (Eq. 3.1).
pub const R_MOON_M: f64 = 1_737_400.0;
/// Lunar gravitational parameter μ \[m³/s²\] (4902.8 km³/s²).
pub const MU_MOON_M3_S2: f64 = 4.9028e12;
/// Lunar sidereal rotation rate about the inertial z axis \[rad/s\] (Eq. 3.2).
pub const OMEGA_MOON_RAD_S: f64 = 2.68063496e-6;
/// Sidereal period 27 d 07 h 43 m 12 s \[s\], the period the rotation rate is derived from.
pub const SIDEREAL_PERIOD_S: f64 = 27.0 * 86_400.0 + 7.0 * 3_600.0 + 43.0 * 60.0 + 12.0;

/// Standard gravity, used only to convert µg \[m/s² per g\].
pub const G0_M_S2: f64 = 9.80665;
/// One milligal \[m/s²\].
pub const MGAL_M_S2: f64 = 1e-5;
/// One micro-g \[m/s²\].
pub const MICRO_G_M_S2: f64 = 1e-6 * G0_M_S2;
/// One part per million \[-\].
pub const PPM: f64 = 1e-6;
/// One arcsecond \[rad\].
pub const ARCSEC_RAD: f64 = core::f64::consts::PI / (180.0 * 3600.0);
/// One degree \[rad\].
pub const DEG_RAD: f64 = core::f64::consts::PI / 180.0;

// Note: the thesis quotes ω = 2.68063496e-6 rad/s "corresponding to" a sidereal period of
// 27 d 07 h 43 m 12 s, but 2π / 2 360 592 s = 2.66170e-6 rad/s; the quoted rate corresponds to a
// 27.13 d period. The project keeps the thesis rate (`docs/thesis-notes.md`, "Constants") so that its numbers
// stay comparable with the thesis; the 0.7 % difference moves the site by ~3 cm/s at the equator.
// `tests::sidereal_period_discrepancy` pins this down so it cannot change silently.

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sidereal_period_discrepancy() {
        let period_from_rate = 2.0 * core::f64::consts::PI / OMEGA_MOON_RAD_S;
        // 2.343932e6 s (27.129 d) versus the quoted 2.360592e6 s (27.322 d).
        assert!((period_from_rate - 2.343_932e6).abs() < 1e3);
        assert!((SIDEREAL_PERIOD_S - 2_360_592.0).abs() < 1e-9);
    }

    #[test]
    fn unit_factors() {
        assert!((ARCSEC_RAD * 3600.0 - DEG_RAD).abs() < 1e-18);
        assert!((MICRO_G_M_S2 - 9.80665e-6).abs() < 1e-20);
    }
}
