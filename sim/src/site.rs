//! The landing site on the rotating Moon (Eqs. 3.1-3.3).

use crate::Vec3;
use interfaces::constants::{DEG_RAD, R_MOON_M};
use interfaces::conventions::{mcmf_to_mci, omega_moon_mci, site_mcmf};
use interfaces::scenario::Scenario;

/// The true landing site: fixed in MCMF, rotating with the Moon in MCI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Site {
    /// Site position, MCMF \[m\].
    pub r_mcmf: Vec3,
    /// θ0 \[rad\].
    pub initial_meridian_rad: f64,
}

impl Site {
    /// The scenario's nominal site on the mean sphere.
    pub fn from_scenario(s: &Scenario) -> Site {
        Site {
            r_mcmf: site_mcmf(s.site.latitude_deg * DEG_RAD, s.site.longitude_deg * DEG_RAD, R_MOON_M),
            initial_meridian_rad: s.moon.initial_meridian_deg * DEG_RAD,
        }
    }

    /// Site position, MCI, at `t_s` (Eq. 3.1 with θ = θ0 + ω t + λ).
    pub fn r_mci(&self, t_s: f64) -> Vec3 {
        mcmf_to_mci(t_s, self.initial_meridian_rad) * self.r_mcmf
    }

    /// Site velocity, MCI (Eq. 3.2).
    pub fn v_mci(&self, t_s: f64) -> Vec3 {
        omega_moon_mci().cross(&self.r_mci(t_s))
    }

    /// Unit local vertical at the site, MCI.
    pub fn up_mci(&self, t_s: f64) -> Vec3 {
        self.r_mci(t_s).normalize()
    }
}
