//! The environment's error processes (gravity disturbance, random accelerations, map error) and
//! the initial-condition uncertainties (Table 8.1).

use serde::{Deserialize, Serialize};

/// Gravity disturbance g_d: distance-correlated Markov process (Table 8.1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GravityDisturbanceConfig {
    /// Steady-state 1σ per axis (2 "improved", 20 "unimproved") \[mGal\].
    pub sigma_mgal: f64,
    /// Correlation distance d_corr \[km\].
    pub correlation_distance_km: f64,
}

/// Random (white) accelerations, as noise strengths (Table 8.1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomAccelConfig {
    /// Gravitational, w_grav \[mm/s/√s\].
    pub gravitational_mm_s_rtsec: f64,
    /// Translational actuator, w_v,actuator \[mm/s/√s\].
    pub translational_actuator_mm_s_rtsec: f64,
    /// Angular actuator, w_ω,actuator \[µrad/s/√s\].
    pub angular_actuator_urad_s_rtsec: f64,
}

/// Map error e_map (Table 8.1, partly unreadable; values from `docs/thesis-notes.md`, "Gaps"): a
/// Markov process in the distance travelled over the surface (thesis section 3, Eqs. 3.38-3.39),
/// horizontal/vertical in the site's local axes; the far map's above `switch_range_km` of range
/// to the site, an independent finer map's inside.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapErrorConfig {
    /// Horizontal 1σ while the range to the site exceeds `switch_range_km` \[m\].
    pub far_horizontal_m: f64,
    /// Vertical 1σ while the range to the site exceeds `switch_range_km` \[m\].
    pub far_vertical_m: f64,
    /// Horizontal 1σ inside `switch_range_km` (finer local map) \[m\].
    pub near_horizontal_m: f64,
    /// Vertical 1σ inside `switch_range_km` \[m\].
    pub near_vertical_m: f64,
    /// Range to the site at which the finer map takes over \[km\].
    pub switch_range_km: f64,
    /// Correlation distance d_corr of both maps' errors along the surface track \[km\].
    pub correlation_distance_km: f64,
}

/// Environment error processes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentConfig {
    /// Mass-concentration gravity disturbance.
    pub gravity_disturbance: GravityDisturbanceConfig,
    /// Random accelerations.
    pub random_accel: RandomAccelConfig,
    /// Map error.
    pub map_error: MapErrorConfig,
}

/// DSN translational initial condition, LVLH (Table 8.1 with erratum 2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DsnConfig {
    /// Label of the quality level these numbers come from (high, medium, low) — informational.
    pub quality: heapless::String<16>,
    /// Downrange 1σ \[m\].
    pub downrange_m: f64,
    /// Crossrange 1σ \[m\].
    pub crossrange_m: f64,
    /// Altitude 1σ \[m\].
    pub altitude_m: f64,
    /// Downrange-rate 1σ \[m/s\].
    pub downrange_rate_m_s: f64,
    /// Crossrange-rate 1σ \[m/s\].
    pub crossrange_rate_m_s: f64,
    /// Altitude-rate 1σ \[m/s\].
    pub altitude_rate_m_s: f64,
    /// Correlation between DR and ALT-rate, CR and CR-rate, ALT and DR-rate \[-\].
    pub correlation: f64,
}

/// Initial-condition uncertainties.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConditionsConfig {
    /// Attitude 1σ per axis \[arcsec\].
    pub attitude_arcsec: f64,
    /// Angular-rate 1σ per axis \[arcsec/s\].
    pub angular_rate_arcsec_s: f64,
    /// Landing-site inertial position, horizontal 1σ (4 arcsec map tie) \[m\].
    pub site_horizontal_m: f64,
    /// Landing-site inertial position, vertical 1σ \[m\].
    pub site_vertical_m: f64,
    /// Vehicle translational state from the DSN update.
    pub dsn: DsnConfig,
}
