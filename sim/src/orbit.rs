//! Keplerian orbits: the scenario's initial state and an analytic two-body propagation, used to
//! check the integrator on the coast arc.

use crate::{Mat3, Vec3};
use interfaces::constants::{DEG_RAD, MU_MOON_M3_S2, R_MOON_M};
use interfaces::scenario::OrbitConfig;

/// Classical elements.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Elements {
    /// Semi-major axis \[m\].
    pub a_m: f64,
    /// Eccentricity \[-\].
    pub e: f64,
    /// Inclination \[rad\].
    pub inc_rad: f64,
    /// RAAN \[rad\].
    pub raan_rad: f64,
    /// Argument of periapsis \[rad\].
    pub argp_rad: f64,
}

impl Elements {
    /// Elements of the scenario orbit.
    pub fn from_config(o: &OrbitConfig) -> Elements {
        let rp = R_MOON_M + o.periapsis_altitude_km * 1e3;
        let ra = R_MOON_M + o.apoapsis_altitude_km * 1e3;
        Elements {
            a_m: 0.5 * (rp + ra),
            e: (ra - rp) / (ra + rp),
            inc_rad: o.inclination_deg * DEG_RAD,
            raan_rad: o.raan_deg * DEG_RAD,
            argp_rad: o.arg_periapsis_deg * DEG_RAD,
        }
    }

    /// Perifocal → MCI rotation `Rz(Ω) Rx(i) Rz(ω)`.
    pub fn perifocal_to_mci(&self) -> Mat3 {
        let rz = |a: f64| Mat3::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0);
        let i = self.inc_rad;
        let rx = Mat3::new(1.0, 0.0, 0.0, 0.0, i.cos(), -i.sin(), 0.0, i.sin(), i.cos());
        rz(self.raan_rad) * rx * rz(self.argp_rad)
    }

    /// Position and velocity, MCI, at true anomaly `nu_rad`.
    pub fn state_at_true_anomaly(&self, nu_rad: f64) -> (Vec3, Vec3) {
        let p = self.a_m * (1.0 - self.e * self.e);
        let r = p / (1.0 + self.e * nu_rad.cos());
        let h = (MU_MOON_M3_S2 * p).sqrt();
        let r_pf = Vec3::new(r * nu_rad.cos(), r * nu_rad.sin(), 0.0);
        let v_pf = Vec3::new(-MU_MOON_M3_S2 / h * nu_rad.sin(), MU_MOON_M3_S2 / h * (self.e + nu_rad.cos()), 0.0);
        let m = self.perifocal_to_mci();
        (m * r_pf, m * v_pf)
    }

    /// Mean motion \[rad/s\].
    pub fn mean_motion(&self) -> f64 {
        (MU_MOON_M3_S2 / self.a_m.powi(3)).sqrt()
    }

    /// True anomaly `dt_s` after true anomaly `nu0_rad`, by Kepler's equation (Newton, bounded).
    pub fn propagate_true_anomaly(&self, nu0_rad: f64, dt_s: f64) -> f64 {
        let e = self.e;
        let ecc_anom = |nu: f64| 2.0 * (((1.0 - e) / (1.0 + e)).sqrt() * (nu / 2.0).tan()).atan();
        let e0 = ecc_anom(nu0_rad);
        let m = e0 - e * e0.sin() + self.mean_motion() * dt_s;
        let mut ea = m;
        for _ in 0..50 {
            let f = ea - e * ea.sin() - m;
            let step = f / (1.0 - e * ea.cos());
            ea -= step;
            if step.abs() < 1e-15 {
                break;
            }
        }
        2.0 * (((1.0 + e) / (1.0 - e)).sqrt() * (ea / 2.0).tan()).atan()
    }
}
