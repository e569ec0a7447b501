//! Validation of a scenario: every field against its allowed range and the cross-field relations,
//! the first violation reported as a [`ScenarioError`] naming the field as written in the file.

use super::{GuidanceLaw, Markov, PhaseConfig, Scenario};

/// A scenario value outside its allowed range, or inconsistent with another.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScenarioError {
    /// Dotted path of the field, as written in the file.
    pub field: &'static str,
    /// The offending value.
    pub value: f64,
    /// What is allowed, in words.
    pub allowed: &'static str,
}

impl core::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "field `{}` = {} is out of range: allowed {}", self.field, self.value, self.allowed)
    }
}

/// Largest magnitude of a σ, noise density or distance (in its field's unit). Squared, it is
/// 1e24; the covariances built from it (times lever arms of the Moon's radius, 1.7e6 m, and
/// flight times of 1e6 s) stay far from the 1.8e308 where a double overflows.
pub const MAX_MAGNITUDE: f64 = 1e12;

/// Smallest white-noise σ of each measurement, in its field's unit: star tracker 1e-3 arcsec,
/// altimeter 1e-3 m (every band), TRN 1e-3 m, velocimeter 1e-3 mm/s, HDA 1e-3 m. A noise-free measurement
/// makes the innovation covariance singular once the covariance has converged, and updates with
/// far smaller noise than the prior leave a covariance that is no longer positive definite in
/// double precision: at 1e-6 of these units the baseline counts covariance faults, at the
/// floors none (`tests/tests/verdict.rs`). The floors are far below any real instrument (the
/// baseline's are 50 arcsec, 2-10 m, 1 m and 60 mm/s).
pub const NOISE_FLOORS: [(&str, f64); 5] =
    [("star_tracker", 1e-3), ("altimeter", 1e-3), ("trn", 1e-3), ("velocimeter", 1e-3), ("hda", 1e-3)];

struct Check;

impl Check {
    fn range(field: &'static str, v: f64, lo: f64, hi: f64, allowed: &'static str) -> Result<(), ScenarioError> {
        if v.is_finite() && v >= lo && v <= hi { Ok(()) } else { Err(ScenarioError { field, value: v, allowed }) }
    }
    /// A standard deviation, a noise density or a distance: finite, `>= 0` and at most
    /// [`MAX_MAGNITUDE`], so that its square and the covariances built from it stay finite.
    fn nonneg(field: &'static str, v: f64) -> Result<(), ScenarioError> {
        Self::range(field, v, 0.0, MAX_MAGNITUDE, "a finite value in 0 ..= 1e12")
    }
    /// A measurement's white-noise σ: at least `floor` (in the field's unit), because the
    /// measurement update divides by the innovation covariance and a noise-free measurement
    /// collapses the covariance onto a singular one (see [`NOISE_FLOORS`]).
    fn noise(field: &'static str, v: f64, floor: f64, allowed: &'static str) -> Result<(), ScenarioError> {
        Self::range(field, v, floor, MAX_MAGNITUDE, allowed)
    }
    fn positive(field: &'static str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(ScenarioError { field, value: v, allowed: "a finite value > 0" })
        }
    }
    fn markov(field_sigma: &'static str, field_tau: &'static str, m: &Markov) -> Result<(), ScenarioError> {
        Self::nonneg(field_sigma, m.sigma)?;
        // The driving noise of the process is 2σ²/τ: a τ near zero would overflow it.
        Self::range(field_tau, m.tau_s, 1e-3, MAX_MAGNITUDE, "1e-3 ..= 1e12 s")
    }
}

macro_rules! markov {
    ($path:literal, $m:expr) => {
        Check::markov(concat!($path, ".sigma"), concat!($path, ".tau_s"), &$m)
    };
}

impl Scenario {
    /// Checks every field against its allowed range and the cross-field relations. The first
    /// violation is returned, naming the field as written in the file.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let t = &self.time;
        let hz = t.minor_frame_hz as f64;
        if t.minor_frame_hz == 0 || 1_000_000_000 % t.minor_frame_hz != 0 || t.minor_frame_hz > 1000 {
            return Err(ScenarioError {
                field: "time.minor_frame_hz",
                value: hz,
                allowed: "1..=1000 Hz and a divisor of 1e9",
            });
        }
        Check::range("time.guidance_divider", t.guidance_divider as f64, 1.0, 1000.0, "1..=1000")?;
        Check::range("time.max_flight_time_s", t.max_flight_time_s, 1.0, 1e6, "1 s ..= 1e6 s")?;
        if !(super::UtcEpoch::MIN..=super::UtcEpoch::MAX).contains(&t.epoch_utc) {
            return Err(ScenarioError {
                field: "time.epoch_utc",
                value: t.epoch_utc.0 as f64,
                allowed: "1970-01-01T00:00:00Z ..= 2200-01-01T00:00:00Z (the value shown in seconds since 1970)",
            });
        }
        Check::range("moon.initial_meridian_deg", self.moon.initial_meridian_deg, -360.0, 360.0, "-360 ..= 360 deg")?;
        Check::range(
            "site.latitude_deg",
            self.site.latitude_deg,
            -89.0,
            89.0,
            "-89 ..= 89 deg (the landing frame is undefined at the poles)",
        )?;
        Check::range("site.longitude_deg", self.site.longitude_deg, -360.0, 360.0, "-360 ..= 360 deg")?;
        Check::range("site.approach_azimuth_deg", self.site.approach_azimuth_deg, -360.0, 360.0, "-360 ..= 360 deg")?;

        let o = &self.orbit;
        Check::range("orbit.periapsis_altitude_km", o.periapsis_altitude_km, 1.0, 10_000.0, "1 ..= 10000 km")?;
        Check::range(
            "orbit.apoapsis_altitude_km",
            o.apoapsis_altitude_km,
            o.periapsis_altitude_km,
            10_000.0,
            "periapsis_altitude_km ..= 10000 km",
        )?;
        Check::range("orbit.inclination_deg", o.inclination_deg, 0.0, 180.0, "0 ..= 180 deg")?;
        Check::range("orbit.raan_deg", o.raan_deg, -360.0, 360.0, "-360 ..= 360 deg")?;
        Check::range("orbit.arg_periapsis_deg", o.arg_periapsis_deg, -360.0, 360.0, "-360 ..= 360 deg")?;
        Check::range("orbit.start_true_anomaly_deg", o.start_true_anomaly_deg, -360.0, 360.0, "-360 ..= 360 deg")?;

        if let Some(st) = &self.start {
            start(st)?;
            if self.pdi.trigger != super::PdiTrigger::Time {
                return Err(ScenarioError {
                    field: "pdi.trigger",
                    value: f64::NAN,
                    allowed: "\"time\" when [start] is given (a range trigger arms only on a range seen above its \
                              threshold, which a start on the final approach never shows)",
                });
            }
        }

        let v = &self.vehicle;
        for (i, row) in v.inertia_kg_m2.iter().enumerate() {
            for (j, x) in row.iter().enumerate() {
                Check::range("vehicle.inertia_kg_m2", *x, -1e9, 1e9, "finite entries of magnitude <= 1e9")?;
                if (x - v.inertia_kg_m2[j][i]).abs() > 1e-9 * x.abs().max(1.0) {
                    return Err(ScenarioError {
                        field: "vehicle.inertia_kg_m2",
                        value: *x,
                        allowed: "a symmetric matrix",
                    });
                }
            }
        }
        let i = v.inertia_kg_m2;
        // Positive definiteness by leading principal minors (Sylvester).
        let m1 = i[0][0];
        let m2 = i[0][0] * i[1][1] - i[0][1] * i[1][0];
        let m3 = i[0][0] * (i[1][1] * i[2][2] - i[1][2] * i[2][1]) - i[0][1] * (i[1][0] * i[2][2] - i[1][2] * i[2][0])
            + i[0][2] * (i[1][0] * i[2][1] - i[1][1] * i[2][0]);
        if !(m1 > 0.0 && m2 > 0.0 && m3 > 0.0) {
            return Err(ScenarioError {
                field: "vehicle.inertia_kg_m2",
                value: m3,
                allowed: "a positive-definite matrix",
            });
        }
        let e = v.engine_axis_body;
        let en = libm::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
        Check::range("vehicle.engine_axis_body", en, 1.0 - 1e-9, 1.0 + 1e-9, "a unit vector (norm 1 within 1e-9)")?;

        let p = &self.pdi;
        Check::range("pdi.range_km", p.range_km, 1.0, 5_000.0, "1 ..= 5000 km")?;
        Check::range("pdi.time_s", p.time_s, 0.0, t.max_flight_time_s, "0 ..= time.max_flight_time_s")?;

        let g = &self.guidance;
        Check::range("guidance.tgo_min_s", g.tgo_min_s, 0.1, 1_000.0, "0.1 ..= 1000 s")?;
        Check::range("guidance.pd_period_s", g.pd_period_s, 1.0, 10_000.0, "1 ..= 10000 s")?;
        Check::range("guidance.pd_damping", g.pd_damping, 0.05, 10.0, "0.05 ..= 10")?;
        phase("guidance.braking", &g.braking, g.tgo_min_s)?;
        phase("guidance.pitch_up", &g.pitch_up, g.tgo_min_s)?;
        phase("guidance.approach", &g.approach, g.tgo_min_s)?;
        let td = &g.terminal;
        if !matches!(td.law, GuidanceLaw::Terminal | GuidanceLaw::Pd) {
            return Err(ScenarioError {
                field: "guidance.terminal.law",
                value: f64::NAN,
                allowed: "\"terminal\" or \"pd\"",
            });
        }
        Check::range("guidance.terminal.descent_rate_m_s", td.descent_rate_m_s, 0.1, 10.0, "0.1 ..= 10 m/s")?;
        Check::range(
            "guidance.terminal.vertical_rate_gain_1_s",
            td.vertical_rate_gain_1_s,
            0.01,
            10.0,
            "0.01 ..= 10 1/s",
        )?;
        Check::range("guidance.terminal.horizontal_period_s", td.horizontal_period_s, 1.0, 10_000.0, "1 ..= 10000 s")?;
        Check::range("guidance.terminal.horizontal_damping", td.horizontal_damping, 0.05, 10.0, "0.05 ..= 10")?;
        Check::range(
            "guidance.terminal.max_horizontal_speed_m_s",
            td.max_horizontal_speed_m_s,
            0.01,
            100.0,
            "0.01 ..= 100 m/s",
        )?;
        Check::range(
            "guidance.terminal.engine_cutoff_height_m",
            td.engine_cutoff_height_m,
            -1000.0,
            10.0,
            "-1000 ..= 10 m",
        )?;

        let c = &self.control;
        Check::range("control.attitude_period_s", c.attitude_period_s, 0.1, 1_000.0, "0.1 ..= 1000 s")?;
        Check::range("control.attitude_damping", c.attitude_damping, 0.05, 10.0, "0.05 ..= 10")?;
        Check::range("control.coast_pitch_deg", c.coast_pitch_deg, -90.0, 90.0, "-90 ..= 90 deg")?;

        let env = &self.environment;
        Check::nonneg("environment.gravity_disturbance.sigma_mgal", env.gravity_disturbance.sigma_mgal)?;
        Check::positive(
            "environment.gravity_disturbance.correlation_distance_km",
            env.gravity_disturbance.correlation_distance_km,
        )?;
        Check::nonneg("environment.random_accel.gravitational_mm_s_rtsec", env.random_accel.gravitational_mm_s_rtsec)?;
        Check::nonneg(
            "environment.random_accel.translational_actuator_mm_s_rtsec",
            env.random_accel.translational_actuator_mm_s_rtsec,
        )?;
        Check::nonneg(
            "environment.random_accel.angular_actuator_urad_s_rtsec",
            env.random_accel.angular_actuator_urad_s_rtsec,
        )?;
        let me = &env.map_error;
        Check::nonneg("environment.map_error.far_horizontal_m", me.far_horizontal_m)?;
        Check::nonneg("environment.map_error.far_vertical_m", me.far_vertical_m)?;
        Check::nonneg("environment.map_error.near_horizontal_m", me.near_horizontal_m)?;
        Check::nonneg("environment.map_error.near_vertical_m", me.near_vertical_m)?;
        Check::nonneg("environment.map_error.switch_range_km", me.switch_range_km)?;
        Check::range(
            "environment.map_error.correlation_distance_km",
            me.correlation_distance_km,
            1e-3,
            1e9,
            "1e-3 ..= 1e9 km (1 m to effectively constant)",
        )?;

        let ic = &self.initial_conditions;
        Check::nonneg("initial_conditions.attitude_arcsec", ic.attitude_arcsec)?;
        Check::nonneg("initial_conditions.angular_rate_arcsec_s", ic.angular_rate_arcsec_s)?;
        Check::nonneg("initial_conditions.site_horizontal_m", ic.site_horizontal_m)?;
        Check::nonneg("initial_conditions.site_vertical_m", ic.site_vertical_m)?;
        let d = &ic.dsn;
        Check::nonneg("initial_conditions.dsn.downrange_m", d.downrange_m)?;
        Check::nonneg("initial_conditions.dsn.crossrange_m", d.crossrange_m)?;
        Check::nonneg("initial_conditions.dsn.altitude_m", d.altitude_m)?;
        Check::nonneg("initial_conditions.dsn.downrange_rate_m_s", d.downrange_rate_m_s)?;
        Check::nonneg("initial_conditions.dsn.crossrange_rate_m_s", d.crossrange_rate_m_s)?;
        Check::nonneg("initial_conditions.dsn.altitude_rate_m_s", d.altitude_rate_m_s)?;
        // |ρ| < 1 keeps the 6×6 covariance positive definite (each correlated pair is 2×2).
        Check::range("initial_conditions.dsn.correlation", d.correlation, -0.999, 0.999, "-0.999 ..= 0.999")?;

        let s = &self.sensors;
        Check::positive("sensors.star_tracker.period_s", s.star_tracker.period_s)?;
        markov!("sensors.star_tracker.alignment_arcsec", s.star_tracker.alignment_arcsec)?;
        Check::noise(
            "sensors.star_tracker.noise_arcsec",
            s.star_tracker.noise_arcsec,
            NOISE_FLOORS[0].1,
            "1e-3 ..= 1e12 arcsec",
        )?;
        markov!("sensors.gyro.scale_ppm", s.gyro.scale_ppm)?;
        markov!("sensors.gyro.alignment_arcsec", s.gyro.alignment_arcsec)?;
        markov!("sensors.gyro.bias_arcsec_s", s.gyro.bias_arcsec_s)?;
        Check::nonneg("sensors.gyro.angle_random_walk_deg_rtsec", s.gyro.angle_random_walk_deg_rtsec)?;
        markov!("sensors.accelerometer.scale_ppm", s.accelerometer.scale_ppm)?;
        markov!("sensors.accelerometer.alignment_arcsec", s.accelerometer.alignment_arcsec)?;
        markov!("sensors.accelerometer.bias_ug", s.accelerometer.bias_ug)?;
        Check::nonneg(
            "sensors.accelerometer.velocity_random_walk_mm_s_rtsec",
            s.accelerometer.velocity_random_walk_mm_s_rtsec,
        )?;
        let a = &s.altimeter;
        Check::positive("sensors.altimeter.period_s", a.period_s)?;
        Check::nonneg("sensors.altimeter.min_altitude_m", a.min_altitude_m)?;
        Check::range(
            "sensors.altimeter.max_altitude_m",
            a.max_altitude_m,
            a.min_altitude_m,
            1e7,
            ">= sensors.altimeter.min_altitude_m",
        )?;
        markov!("sensors.altimeter.scale_pct", a.scale_pct)?;
        markov!("sensors.altimeter.bias_m", a.bias_m)?;
        Check::nonneg("sensors.altimeter.terrain_bias.sigma_m", a.terrain_bias.sigma_m)?;
        Check::positive(
            "sensors.altimeter.terrain_bias.correlation_distance_km",
            a.terrain_bias.correlation_distance_km,
        )?;
        Check::range(
            "sensors.altimeter.terrain_bias.near_site_fraction",
            a.terrain_bias.near_site_fraction,
            0.0,
            1.0,
            "0 ..= 1",
        )?;
        Check::nonneg("sensors.altimeter.terrain_bias.near_site_range_km", a.terrain_bias.near_site_range_km)?;
        Check::noise(
            "sensors.altimeter.noise_above_20km_m",
            a.noise_above_20km_m,
            NOISE_FLOORS[1].1,
            "1e-3 ..= 1e12 m",
        )?;
        Check::noise("sensors.altimeter.noise_2_to_20km_m", a.noise_2_to_20km_m, NOISE_FLOORS[1].1, "1e-3 ..= 1e12 m")?;
        Check::noise("sensors.altimeter.noise_below_2km_m", a.noise_below_2km_m, NOISE_FLOORS[1].1, "1e-3 ..= 1e12 m")?;
        let trn = &s.trn;
        Check::positive("sensors.trn.period_s", trn.period_s)?;
        Check::nonneg("sensors.trn.min_altitude_km", trn.min_altitude_km)?;
        Check::range(
            "sensors.trn.max_altitude_km",
            trn.max_altitude_km,
            trn.min_altitude_km,
            1e4,
            ">= sensors.trn.min_altitude_km",
        )?;
        markov!("sensors.trn.scale_ppm", trn.scale_ppm)?;
        markov!("sensors.trn.alignment_arcsec", trn.alignment_arcsec)?;
        markov!("sensors.trn.bias_m", trn.bias_m)?;
        Check::noise("sensors.trn.noise_m", trn.noise_m, NOISE_FLOORS[2].1, "1e-3 ..= 1e12 m")?;
        let vm = &s.velocimeter;
        Check::positive("sensors.velocimeter.period_s", vm.period_s)?;
        Check::nonneg("sensors.velocimeter.min_altitude_m", vm.min_altitude_m)?;
        Check::range(
            "sensors.velocimeter.max_altitude_m",
            vm.max_altitude_m,
            vm.min_altitude_m,
            1e7,
            ">= sensors.velocimeter.min_altitude_m",
        )?;
        markov!("sensors.velocimeter.scale_pct", vm.scale_pct)?;
        markov!("sensors.velocimeter.alignment_arcsec", vm.alignment_arcsec)?;
        markov!("sensors.velocimeter.bias_mm_s", vm.bias_mm_s)?;
        Check::noise("sensors.velocimeter.noise_mm_s", vm.noise_mm_s, NOISE_FLOORS[3].1, "1e-3 ..= 1e12 mm/s")?;
        if let Some(h) = &s.hda {
            Check::positive("sensors.hda.period_s", h.period_s)?;
            Check::nonneg("sensors.hda.min_slant_range_m", h.min_slant_range_m)?;
            Check::range(
                "sensors.hda.max_slant_range_m",
                h.max_slant_range_m,
                h.min_slant_range_m,
                1e7,
                ">= sensors.hda.min_slant_range_m, at most 1e7 m",
            )?;
            markov!("sensors.hda.scale_ppm", h.scale_ppm)?;
            markov!("sensors.hda.alignment_mrad", h.alignment_mrad)?;
            markov!("sensors.hda.bias_m", h.bias_m)?;
            Check::noise("sensors.hda.noise_m", h.noise_m, NOISE_FLOORS[4].1, "1e-3 ..= 1e12 m")?;
        }

        let act = &self.actuators;
        markov!("actuators.torquer.scale_ppm", act.torquer.scale_ppm)?;
        markov!("actuators.torquer.alignment_mrad", act.torquer.alignment_mrad)?;
        markov!("actuators.torquer.bias_un_m", act.torquer.bias_un_m)?;
        Check::nonneg("actuators.torquer.noise_un_m", act.torquer.noise_un_m)?;
        markov!("actuators.main_engine.scale_ppm", act.main_engine.scale_ppm)?;
        markov!("actuators.main_engine.alignment_mrad", act.main_engine.alignment_mrad)?;
        markov!("actuators.main_engine.bias_mm_s2", act.main_engine.bias_mm_s2)?;
        Check::nonneg("actuators.main_engine.noise_mm_s2", act.main_engine.noise_mm_s2)?;

        let n = &self.navigation;
        Check::range("navigation.covariance_divider", n.covariance_divider as f64, 1.0, 1000.0, "1 ..= 1000 frames")?;
        let frac = |x: f64| (x - libm::round(x)).abs();
        let div = n.covariance_divider as f64;
        if frac(self.sensors.star_tracker.period_s * hz / div) > 1e-9
            || frac(self.sensors.altimeter.period_s * hz / div) > 1e-9
            || frac(self.sensors.trn.period_s * hz / div) > 1e-9
            || frac(self.sensors.velocimeter.period_s * hz / div) > 1e-9
            || self.sensors.hda.is_some_and(|h| frac(h.period_s * hz / div) > 1e-9)
        {
            return Err(ScenarioError {
                field: "navigation.covariance_divider",
                value: n.covariance_divider as f64,
                allowed: "a divisor of every sensor period in frames (updates fall on covariance epochs)",
            });
        }
        for (field, phase) in [
            ("sensors.altimeter.phase_s", self.sensors.altimeter.phase_s),
            ("sensors.trn.phase_s", self.sensors.trn.phase_s),
            ("sensors.velocimeter.phase_s", self.sensors.velocimeter.phase_s),
        ] {
            if let Some(p) = phase {
                Check::range(field, p, 0.0, 1e7, "0 ..= 1e7 s, a multiple of the covariance interval")?;
                if frac(p * hz / div) > 1e-9 {
                    return Err(ScenarioError {
                        field,
                        value: p,
                        allowed: "a multiple of the covariance interval (updates fall on covariance epochs)",
                    });
                }
            }
        }
        Check::range("navigation.gate_star_tracker", n.gate_star_tracker, 1.0, 1e6, "1 ..= 1e6")?;
        Check::range("navigation.gate_altimeter", n.gate_altimeter, 1.0, 1e6, "1 ..= 1e6")?;
        Check::range("navigation.gate_trn", n.gate_trn, 1.0, 1e6, "1 ..= 1e6")?;
        Check::range("navigation.gate_velocimeter", n.gate_velocimeter, 1.0, 1e6, "1 ..= 1e6")?;
        Check::range("navigation.gate_hda", n.gate_hda, 1.0, 1e6, "1 ..= 1e6")?;
        Check::range("navigation.imu_max_rate_deg_s", n.imu_max_rate_deg_s, 1.0, 3600.0, "1 ..= 3600 deg/s")?;
        Check::range("navigation.imu_max_accel_m_s2", n.imu_max_accel_m_s2, 1.0, 1000.0, "1 ..= 1000 m/s²")?;
        Check::range("navigation.silence_periods", n.silence_periods as f64, 1.0, 1000.0, "1 ..= 1000")?;
        Check::range(
            "navigation.imu_hold_attitude_noise_deg_rtsec",
            n.imu_hold_attitude_noise_deg_rtsec,
            0.0,
            10.0,
            "0 ..= 10 deg/√s",
        )?;
        Check::range(
            "navigation.imu_hold_velocity_noise_m_s_rtsec",
            n.imu_hold_velocity_noise_m_s_rtsec,
            0.0,
            10.0,
            "0 ..= 10 m/s/√s",
        )?;
        Check::range("navigation.filter_noise_scale", n.filter_noise_scale, 0.1, 10.0, "0.1 ..= 10")?;

        let vd = &self.verdict;
        Check::range("verdict.max_miss_m", vd.max_miss_m, 0.01, 1e7, "0.01 ..= 1e7 m")?;
        Check::range("verdict.max_vertical_speed_m_s", vd.max_vertical_speed_m_s, 0.01, 1e4, "0.01 ..= 1e4 m/s")?;
        Check::range("verdict.max_horizontal_speed_m_s", vd.max_horizontal_speed_m_s, 0.01, 1e4, "0.01 ..= 1e4 m/s")?;
        Check::range("verdict.max_tilt_deg", vd.max_tilt_deg, 0.1, 180.0, "0.1 ..= 180 deg")?;
        Ok(())
    }
}

fn phase(prefix: &'static str, p: &PhaseConfig, tgo_min_s: f64) -> Result<(), ScenarioError> {
    // Paths are spelled out per phase so that the message names the field exactly.
    let (law, rlaw, dur, tt, pos, vel, acc) = match prefix {
        "guidance.braking" => (
            "guidance.braking.law",
            "guidance.braking.reference_law",
            "guidance.braking.duration_s",
            "guidance.braking.target_time_s",
            "guidance.braking.target_position_lf_m",
            "guidance.braking.target_velocity_lf_m_s",
            "guidance.braking.target_acceleration_lf_m_s2",
        ),
        "guidance.pitch_up" => (
            "guidance.pitch_up.law",
            "guidance.pitch_up.reference_law",
            "guidance.pitch_up.duration_s",
            "guidance.pitch_up.target_time_s",
            "guidance.pitch_up.target_position_lf_m",
            "guidance.pitch_up.target_velocity_lf_m_s",
            "guidance.pitch_up.target_acceleration_lf_m_s2",
        ),
        _ => (
            "guidance.approach.law",
            "guidance.approach.reference_law",
            "guidance.approach.duration_s",
            "guidance.approach.target_time_s",
            "guidance.approach.target_position_lf_m",
            "guidance.approach.target_velocity_lf_m_s",
            "guidance.approach.target_acceleration_lf_m_s2",
        ),
    };
    if matches!(p.law, GuidanceLaw::Terminal) {
        return Err(ScenarioError { field: law, value: f64::NAN, allowed: "\"linear\", \"quadratic\" or \"pd\"" });
    }
    if !matches!(p.reference_law, GuidanceLaw::Linear | GuidanceLaw::Quadratic) {
        return Err(ScenarioError { field: rlaw, value: f64::NAN, allowed: "\"linear\" or \"quadratic\"" });
    }
    Check::range(dur, p.duration_s, 1.0, 10_000.0, "1 ..= 10000 s")?;
    // The target must lie beyond the phase switch by at least the fine-count floor, so that
    // time-to-go never reaches the floor inside the phase.
    Check::range(
        tt,
        p.target_time_s,
        p.duration_s + tgo_min_s,
        20_000.0,
        "duration_s + guidance.tgo_min_s ..= 20000 s",
    )?;
    for x in p.target_position_lf_m {
        Check::range(pos, x, -5e6, 5e6, "finite, |x| <= 5e6 m")?;
    }
    for x in p.target_velocity_lf_m_s {
        Check::range(vel, x, -1e4, 1e4, "finite, |x| <= 1e4 m/s")?;
    }
    for x in p.target_acceleration_lf_m_s2 {
        Check::range(acc, x, -100.0, 100.0, "finite, |x| <= 100 m/s²")?;
    }
    Ok(())
}

/// Largest height above the site of a `[start]` \[m\]: 100 km, far above any final approach
/// (section 7.2 starts at most 2 km from the site) and below the descent orbit's perilune class.
pub const MAX_START_HEIGHT_M: f64 = 100_000.0;

/// Largest horizontal offset from the site of a `[start]`, per axis \[m\] (the same 100 km).
pub const MAX_START_HORIZONTAL_M: f64 = 100_000.0;

/// Largest speed over the surface of a `[start]` \[m/s\]: about the circular orbital speed
/// (1.68 km/s at the surface), rounded up.
pub const MAX_START_SPEED_M_S: f64 = 2_000.0;

fn start(st: &super::StartConfig) -> Result<(), ScenarioError> {
    let [x, y, z] = st.position_lf_m;
    for c in [x, y] {
        Check::range(
            "start.position_lf_m",
            c,
            -MAX_START_HORIZONTAL_M,
            MAX_START_HORIZONTAL_M,
            "finite, |x|, |y| <= 1e5 m",
        )?;
    }
    // On the sphere through the site the height above the site's horizontal plane, z, is a lower
    // bound of the altitude: z > 0 puts the start above the surface.
    if !(z.is_finite() && z > 0.0 && z <= MAX_START_HEIGHT_M) {
        return Err(ScenarioError {
            field: "start.position_lf_m",
            value: z,
            allowed: "a height above the site (z) in 0 < z <= 1e5 m",
        });
    }
    let v = st.velocity_lf_m_s;
    for c in v {
        Check::range("start.velocity_lf_m_s", c, -MAX_START_SPEED_M_S, MAX_START_SPEED_M_S, "finite, |v| <= 2000 m/s")?;
    }
    let speed = libm::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    Check::range("start.velocity_lf_m_s", speed, 0.0, MAX_START_SPEED_M_S, "finite, |v| <= 2000 m/s")?;
    let e = st.engine_axis_lf;
    let en = libm::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    Check::range("start.engine_axis_lf", en, 1.0 - 1e-6, 1.0 + 1e-6, "a unit vector (norm 1 within 1e-6)")?;
    Ok(())
}
