//! The error model of a scenario in SI units: every Markov parameter, white noise, operating
//! window and initial-condition uncertainty. Derived once from the scenario and shared by the
//! plant (which draws the truth from it) and the onboard filter (which models it), so the two can
//! only differ where a scenario says they should.

use crate::constants::{ARCSEC_RAD, DEG_RAD, MGAL_M_S2, MICRO_G_M_S2, PPM};
use crate::scenario::{Markov, Scenario};
use crate::{Mat3, Vec3};

/// Covariance of an error that is horizontally isotropic at local axes `e` (columns east, north,
/// up): `h` 1σ on each horizontal axis, `v` 1σ vertical, `e diag(h², h², v²) eᵀ`. The site's and
/// the map's errors (Table 8.1) have this form.
pub fn local_covariance(e: &Mat3, h: f64, v: f64) -> Mat3 {
    e * Mat3::from_diagonal(&Vec3::new(h * h, h * h, v * v)) * e.transpose()
}

/// How a Markov parameter decorrelates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Corr {
    /// Time constant τ \[s\].
    Time(f64),
    /// Correlation distance over the surface \[m\] (Eqs. 3.38-3.42).
    Distance(f64),
    /// A random constant.
    Constant,
}

/// One Markov parameter (same σ on each of its axes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkovSpec {
    /// Steady-state 1σ, SI.
    pub sigma: f64,
    /// Correlation.
    pub corr: Corr,
}

impl MarkovSpec {
    fn time(m: &Markov, unit: f64) -> MarkovSpec {
        MarkovSpec { sigma: m.sigma * unit, corr: Corr::Time(m.tau_s) }
    }

    /// Decay rate λ = 1/τ (or v⊥/d for distance correlation) at surface speed `v_surf` \[1/s\].
    pub fn rate(&self, v_surf_m_s: f64) -> f64 {
        match self.corr {
            Corr::Time(tau) => 1.0 / tau,
            Corr::Distance(d) => v_surf_m_s / d,
            Corr::Constant => 0.0,
        }
    }
}

/// A three-axis device: scale factor, misalignment and bias Markov parameters, white noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeviceSpec {
    /// Scale factor \[-\].
    pub scale: MarkovSpec,
    /// Misalignment \[rad\].
    pub misalignment: MarkovSpec,
    /// Bias, in the device's unit.
    pub bias: MarkovSpec,
    /// White noise: a noise density for the IMU (\[unit·√s\]), otherwise a per-sample 1σ.
    pub noise: f64,
}

impl DeviceSpec {
    /// A device that is not fitted: every σ zero (random constants).
    pub const OFF: DeviceSpec = DeviceSpec {
        scale: MarkovSpec { sigma: 0.0, corr: Corr::Constant },
        misalignment: MarkovSpec { sigma: 0.0, corr: Corr::Constant },
        bias: MarkovSpec { sigma: 0.0, corr: Corr::Constant },
        noise: 0.0,
    };
}

/// What an aiding sensor's operating window bounds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WindowOn {
    /// Altitude above the mean sphere \[m\] (altimeter, TRN, velocimeter).
    Altitude,
    /// Slant range to the landing site \[m\] (the HDA imager).
    SlantRange,
}

/// An aiding sensor's schedule and window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowSpec {
    /// Sample period \[s\].
    pub period_s: f64,
    /// The quantity the window bounds.
    pub on: WindowOn,
    /// Lower edge of the window \[m\].
    pub min_m: f64,
    /// Upper edge of the window \[m\].
    pub max_m: f64,
    /// Sampling phase \[s\]: samples at `phase + k · period` (a time grid from t = 0) if given,
    /// else from the first covariance epoch the window is open on the truth.
    pub phase_s: Option<f64>,
    /// Most samples in a flight; 0: no limit (the HDA's single scan of Table 7.4's Case 1: 1).
    pub max_samples: u32,
}

impl WindowSpec {
    /// A window on altitude, without a sample limit.
    pub fn altitude(period_s: f64, min_m: f64, max_m: f64, phase_s: Option<f64>) -> WindowSpec {
        WindowSpec { period_s, on: WindowOn::Altitude, min_m, max_m, phase_s, max_samples: 0 }
    }

    /// Whether `value_m` (of the quantity [`WindowSpec::on`]) is inside the window.
    pub fn contains(&self, value_m: f64) -> bool {
        value_m >= self.min_m && value_m <= self.max_m
    }

    /// The window's quantity out of the altitude and the slant range to the site \[m\].
    pub fn quantity(&self, altitude_m: f64, slant_range_m: f64) -> f64 {
        match self.on {
            WindowOn::Altitude => altitude_m,
            WindowOn::SlantRange => slant_range_m,
        }
    }
}

/// The whole error model, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorSpec {
    /// Gyro; `noise` is the angle random walk \[rad/√s\].
    pub gyro: DeviceSpec,
    /// Accelerometer; `noise` is the velocity random walk \[m/s/√s\].
    pub accel: DeviceSpec,
    /// Star-tracker alignment \[rad\].
    pub star_tracker_alignment: MarkovSpec,
    /// Star-tracker noise per axis \[rad\].
    pub star_tracker_noise_rad: f64,
    /// Star-tracker schedule (always in its window).
    pub star_tracker: WindowSpec,
    /// Torquer; bias and noise \[N·m\].
    pub torquer: DeviceSpec,
    /// Main engine; bias and noise \[m/s²\].
    pub thrust: DeviceSpec,
    /// Velocimeter; bias and noise \[m/s\].
    pub velocimeter: DeviceSpec,
    /// Velocimeter schedule.
    pub velocimeter_window: WindowSpec,
    /// TRN lidar; bias and noise \[m\].
    pub trn: DeviceSpec,
    /// TRN schedule.
    pub trn_window: WindowSpec,
    /// HDA imager; bias and noise \[m\]. Every σ zero without an imager.
    pub hda: DeviceSpec,
    /// HDA schedule: a window on the slant range to the site, possibly a limited number of scans.
    pub hda_window: WindowSpec,
    /// Altimeter scale factor \[-\].
    pub alt_scale: MarkovSpec,
    /// Altimeter bias \[m\].
    pub alt_bias: MarkovSpec,
    /// Altimeter terrain bias \[m\], distance-correlated.
    pub terrain: MarkovSpec,
    /// Near the site the terrain bias is relative to the site, with this fraction of its σ.
    pub terrain_near_fraction: f64,
    /// Range to the site inside which the altimeter is site-relative \[m\].
    pub altimeter_near_site_range_m: f64,
    /// Altimeter noise above 20 km, 2-20 km, below 2 km \[m\].
    pub alt_noise_bands_m: [f64; 3],
    /// Altimeter schedule.
    pub altimeter_window: WindowSpec,
    /// Gravity disturbance per axis \[m/s²\], distance-correlated.
    pub g_d: MarkovSpec,
    /// Map error far from the site: horizontal, vertical \[m\].
    pub map_far_m: [f64; 2],
    /// Correlation of both maps' errors (in distance along the surface).
    pub map_corr: Corr,
    /// Map error near the site: horizontal, vertical \[m\].
    pub map_near_m: [f64; 2],
    /// Range to the site at which the near map takes over \[m\].
    pub map_switch_range_m: f64,
    /// Random acceleration densities: gravitational, translational actuator \[m/s/√s\].
    pub random_accel_m_s_rtsec: [f64; 2],
    /// Random angular acceleration density \[rad/s/√s\].
    pub random_angular_rad_s_rtsec: f64,
    /// Initial attitude 1σ per axis \[rad\].
    pub ic_attitude_rad: f64,
    /// Initial rate 1σ per axis \[rad/s\].
    pub ic_rate_rad_s: f64,
    /// Initial site error: horizontal, vertical \[m\].
    pub ic_site_m: [f64; 2],
    /// DSN LVLH 1σ: downrange, crossrange, altitude \[m\].
    pub dsn_position_m: [f64; 3],
    /// DSN LVLH 1σ: downrange, crossrange, altitude rates \[m/s\].
    pub dsn_velocity_m_s: [f64; 3],
    /// DSN correlation (DR/ALT-rate, CR/CR-rate, ALT/DR-rate).
    pub dsn_correlation: f64,
}

impl ErrorSpec {
    /// The scenario's error model in SI units.
    pub fn from_scenario(s: &Scenario) -> ErrorSpec {
        let sn = &s.sensors;
        let act = &s.actuators;
        let env = &s.environment;
        let ic = &s.initial_conditions;
        let mrad = 1e-3;
        ErrorSpec {
            gyro: DeviceSpec {
                scale: MarkovSpec::time(&sn.gyro.scale_ppm, PPM),
                misalignment: MarkovSpec::time(&sn.gyro.alignment_arcsec, ARCSEC_RAD),
                bias: MarkovSpec::time(&sn.gyro.bias_arcsec_s, ARCSEC_RAD),
                noise: sn.gyro.angle_random_walk_deg_rtsec * DEG_RAD,
            },
            accel: DeviceSpec {
                scale: MarkovSpec::time(&sn.accelerometer.scale_ppm, PPM),
                misalignment: MarkovSpec::time(&sn.accelerometer.alignment_arcsec, ARCSEC_RAD),
                bias: MarkovSpec::time(&sn.accelerometer.bias_ug, MICRO_G_M_S2),
                noise: sn.accelerometer.velocity_random_walk_mm_s_rtsec * 1e-3,
            },
            star_tracker_alignment: MarkovSpec::time(&sn.star_tracker.alignment_arcsec, ARCSEC_RAD),
            star_tracker_noise_rad: sn.star_tracker.noise_arcsec * ARCSEC_RAD,
            // Always in its window: on the time grid from t = 0.
            star_tracker: WindowSpec::altitude(sn.star_tracker.period_s, f64::NEG_INFINITY, f64::INFINITY, Some(0.0)),
            torquer: DeviceSpec {
                scale: MarkovSpec::time(&act.torquer.scale_ppm, PPM),
                misalignment: MarkovSpec::time(&act.torquer.alignment_mrad, mrad),
                bias: MarkovSpec::time(&act.torquer.bias_un_m, 1e-6),
                noise: act.torquer.noise_un_m * 1e-6,
            },
            thrust: DeviceSpec {
                scale: MarkovSpec::time(&act.main_engine.scale_ppm, PPM),
                misalignment: MarkovSpec::time(&act.main_engine.alignment_mrad, mrad),
                bias: MarkovSpec::time(&act.main_engine.bias_mm_s2, 1e-3),
                noise: act.main_engine.noise_mm_s2 * 1e-3,
            },
            velocimeter: DeviceSpec {
                scale: MarkovSpec::time(&sn.velocimeter.scale_pct, 1e-2),
                misalignment: MarkovSpec::time(&sn.velocimeter.alignment_arcsec, ARCSEC_RAD),
                bias: MarkovSpec::time(&sn.velocimeter.bias_mm_s, 1e-3),
                noise: sn.velocimeter.noise_mm_s * 1e-3,
            },
            velocimeter_window: WindowSpec::altitude(
                sn.velocimeter.period_s,
                sn.velocimeter.min_altitude_m,
                sn.velocimeter.max_altitude_m,
                sn.velocimeter.phase_s,
            ),
            trn: DeviceSpec {
                scale: MarkovSpec::time(&sn.trn.scale_ppm, PPM),
                misalignment: MarkovSpec::time(&sn.trn.alignment_arcsec, ARCSEC_RAD),
                bias: MarkovSpec::time(&sn.trn.bias_m, 1.0),
                noise: sn.trn.noise_m,
            },
            trn_window: WindowSpec::altitude(
                sn.trn.period_s,
                sn.trn.min_altitude_km * 1e3,
                sn.trn.max_altitude_km * 1e3,
                sn.trn.phase_s,
            ),
            alt_scale: MarkovSpec::time(&sn.altimeter.scale_pct, 1e-2),
            alt_bias: MarkovSpec::time(&sn.altimeter.bias_m, 1.0),
            terrain: MarkovSpec {
                sigma: sn.altimeter.terrain_bias.sigma_m,
                corr: Corr::Distance(sn.altimeter.terrain_bias.correlation_distance_km * 1e3),
            },
            terrain_near_fraction: sn.altimeter.terrain_bias.near_site_fraction,
            altimeter_near_site_range_m: sn.altimeter.terrain_bias.near_site_range_km * 1e3,
            alt_noise_bands_m: [
                sn.altimeter.noise_above_20km_m,
                sn.altimeter.noise_2_to_20km_m,
                sn.altimeter.noise_below_2km_m,
            ],
            altimeter_window: WindowSpec::altitude(
                sn.altimeter.period_s,
                sn.altimeter.min_altitude_m,
                sn.altimeter.max_altitude_m,
                sn.altimeter.phase_s,
            ),
            hda: match &sn.hda {
                Some(h) => DeviceSpec {
                    scale: MarkovSpec::time(&h.scale_ppm, PPM),
                    misalignment: MarkovSpec::time(&h.alignment_mrad, mrad),
                    bias: MarkovSpec::time(&h.bias_m, 1.0),
                    noise: h.noise_m,
                },
                None => DeviceSpec::OFF,
            },
            hda_window: match &sn.hda {
                Some(h) => WindowSpec {
                    period_s: h.period_s,
                    on: WindowOn::SlantRange,
                    min_m: h.min_slant_range_m,
                    max_m: h.max_slant_range_m,
                    phase_s: None,
                    max_samples: h.max_scans,
                },
                // No imager: a window nothing is ever inside.
                None => WindowSpec {
                    period_s: sn.star_tracker.period_s,
                    on: WindowOn::SlantRange,
                    min_m: f64::INFINITY,
                    max_m: f64::INFINITY,
                    phase_s: None,
                    max_samples: 0,
                },
            },
            g_d: MarkovSpec {
                sigma: env.gravity_disturbance.sigma_mgal * MGAL_M_S2,
                corr: Corr::Distance(env.gravity_disturbance.correlation_distance_km * 1e3),
            },
            map_far_m: [env.map_error.far_horizontal_m, env.map_error.far_vertical_m],
            map_corr: Corr::Distance(env.map_error.correlation_distance_km * 1e3),
            map_near_m: [env.map_error.near_horizontal_m, env.map_error.near_vertical_m],
            map_switch_range_m: env.map_error.switch_range_km * 1e3,
            random_accel_m_s_rtsec: [
                env.random_accel.gravitational_mm_s_rtsec * 1e-3,
                env.random_accel.translational_actuator_mm_s_rtsec * 1e-3,
            ],
            random_angular_rad_s_rtsec: env.random_accel.angular_actuator_urad_s_rtsec * 1e-6,
            ic_attitude_rad: ic.attitude_arcsec * ARCSEC_RAD,
            ic_rate_rad_s: ic.angular_rate_arcsec_s * ARCSEC_RAD,
            ic_site_m: [ic.site_horizontal_m, ic.site_vertical_m],
            dsn_position_m: [ic.dsn.downrange_m, ic.dsn.crossrange_m, ic.dsn.altitude_m],
            dsn_velocity_m_s: [ic.dsn.downrange_rate_m_s, ic.dsn.crossrange_rate_m_s, ic.dsn.altitude_rate_m_s],
            dsn_correlation: ic.dsn.correlation,
        }
    }

    /// The DSN initial-condition covariance in LVLH (downrange, crossrange, altitude, then their
    /// rates) with the correlations of Table 8.1 (erratum 2 applied): DR ↔ ALT-rate, CR ↔ CR-rate,
    /// ALT ↔ DR-rate.
    pub fn dsn_covariance_lvlh(&self) -> nalgebra::Matrix6<f64> {
        let [sr, sc, sa] = self.dsn_position_m;
        let [srr, scr, sar] = self.dsn_velocity_m_s;
        let rho = self.dsn_correlation;
        let mut p = nalgebra::Matrix6::<f64>::zeros();
        for (i, s) in [sr, sc, sa, srr, scr, sar].iter().enumerate() {
            p[(i, i)] = s * s;
        }
        for (i, j, c) in [(0, 5, rho * sr * sar), (1, 4, rho * sc * scr), (2, 3, rho * sa * srr)] {
            p[(i, j)] = c;
            p[(j, i)] = c;
        }
        p
    }

    /// Whether, at range `range_m` from the site, the altimeter's terrain is the site's (the
    /// near-site terrain bias, a random constant of [`ErrorSpec::near_terrain_variance`]) rather
    /// than the far terrain. The one rule: the plant applies it to the true range, the filter to
    /// its estimated range.
    pub fn altimeter_site_relative(&self, range_m: f64) -> bool {
        range_m < self.altimeter_near_site_range_m
    }

    /// Whether, at range `range_m` from the site, the near map (covariance
    /// [`ErrorSpec::near_map_covariance`]) has taken over from the far one. The one rule: the
    /// plant applies it to the true range, the filter to its estimated range.
    pub fn near_map(&self, range_m: f64) -> bool {
        range_m < self.map_switch_range_m
    }

    /// Variance of the near-site terrain bias \[m²\]: the terrain's σ times the near-site fraction.
    pub fn near_terrain_variance(&self) -> f64 {
        let s = self.terrain.sigma * self.terrain_near_fraction;
        s * s
    }

    /// Covariance of the far map's error in the site's local axes `e` (columns east, north, up).
    pub fn far_map_covariance(&self, e: &Mat3) -> Mat3 {
        local_covariance(e, self.map_far_m[0], self.map_far_m[1])
    }

    /// Covariance of the near map's error in the site's local axes `e` (columns east, north, up).
    pub fn near_map_covariance(&self, e: &Mat3) -> Mat3 {
        local_covariance(e, self.map_near_m[0], self.map_near_m[1])
    }

    /// The model with every white noise (IMU angle and velocity random walks, the star
    /// tracker's, altimeter's, TRN's, velocimeter's and HDA's measurement noise, the thrust and torque
    /// noise, the random accelerations) times `k`; the Markov parameters, the initial errors and
    /// the schedules as they are. `k = 1` is the model itself, exactly.
    #[must_use]
    pub fn with_white_noise_scaled(mut self, k: f64) -> ErrorSpec {
        for n in [
            &mut self.gyro.noise,
            &mut self.accel.noise,
            &mut self.star_tracker_noise_rad,
            &mut self.torquer.noise,
            &mut self.thrust.noise,
            &mut self.velocimeter.noise,
            &mut self.trn.noise,
            &mut self.hda.noise,
            &mut self.random_angular_rad_s_rtsec,
        ] {
            *n *= k;
        }
        self.alt_noise_bands_m = self.alt_noise_bands_m.map(|n| n * k);
        self.random_accel_m_s_rtsec = self.random_accel_m_s_rtsec.map(|n| n * k);
        self
    }

    /// Altimeter noise 1σ at `altitude_m` (altitude bands of Table 8.2).
    pub fn altimeter_noise_m(&self, altitude_m: f64) -> f64 {
        if altitude_m > 20_000.0 {
            self.alt_noise_bands_m[0]
        } else if altitude_m > 2_000.0 {
            self.alt_noise_bands_m[1]
        } else {
            self.alt_noise_bands_m[2]
        }
    }
}
