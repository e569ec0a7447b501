//! The sensors and their error processes (Table 8.2): star tracker, gyro, accelerometer,
//! altimeter, TRN lidar, velocimeter; and the final approach's hazard-detection imager
//! (Table 7.4).

use super::Markov;
use serde::{Deserialize, Serialize};

/// Star tracker.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StarTrackerConfig {
    /// Measurement period \[s\].
    pub period_s: f64,
    /// Alignment, per axis \[arcsec\].
    pub alignment_arcsec: Markov,
    /// White noise 1σ per axis \[arcsec\].
    pub noise_arcsec: f64,
}

/// Gyro (Eqs. 3.44-3.48).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GyroConfig {
    /// Scale factor \[PPM\].
    pub scale_ppm: Markov,
    /// Alignment \[arcsec\].
    pub alignment_arcsec: Markov,
    /// Bias \[arcsec/s\].
    pub bias_arcsec_s: Markov,
    /// Angular random walk \[deg/√s\].
    pub angle_random_walk_deg_rtsec: f64,
}

/// Accelerometer (Eqs. 3.44-3.48).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelerometerConfig {
    /// Scale factor \[PPM\].
    pub scale_ppm: Markov,
    /// Alignment \[arcsec\].
    pub alignment_arcsec: Markov,
    /// Bias \[µg\].
    pub bias_ug: Markov,
    /// Velocity random walk \[mm/s/√s\].
    pub velocity_random_walk_mm_s_rtsec: f64,
}

/// Altimeter terrain bias: distance-correlated, cut near the site (`docs/thesis-notes.md`, "Gaps").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainBiasConfig {
    /// 1σ \[m\].
    pub sigma_m: f64,
    /// Correlation distance \[km\].
    pub correlation_distance_km: f64,
    /// Inside `near_site_range_km` the bias is relative to the site and scaled by this \[-\].
    pub near_site_fraction: f64,
    /// Range to the site inside which the altimeter measures relative to the site \[km\].
    pub near_site_range_km: f64,
}

/// Altimeter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AltimeterConfig {
    /// Measurement period \[s\].
    pub period_s: f64,
    /// Lowest operating altitude \[m\].
    pub min_altitude_m: f64,
    /// Highest operating altitude \[m\].
    pub max_altitude_m: f64,
    /// Sampling phase \[s\], optional: if given, the sensor samples at t = phase + k·period
    /// while its window is open (a time grid from t = 0); if absent (the default) its first
    /// sample is at the first covariance epoch its window is open on the truth, then one per
    /// period. A multiple of the covariance interval.
    #[serde(default)]
    pub phase_s: Option<f64>,
    /// Scale factor \[%\].
    pub scale_pct: Markov,
    /// Bias \[m\]. Table 8.2 prints "0.1 m/s" (erratum 5): read as a length, 0.1 m.
    pub bias_m: Markov,
    /// Terrain bias.
    pub terrain_bias: TerrainBiasConfig,
    /// Noise 1σ above 20 km altitude \[m\].
    pub noise_above_20km_m: f64,
    /// Noise 1σ between 2 km and 20 km \[m\].
    pub noise_2_to_20km_m: f64,
    /// Noise 1σ below 2 km \[m\].
    pub noise_below_2km_m: f64,
}

/// Terrain-relative-navigation lidar.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrnConfig {
    /// Measurement period \[s\] (Table 8.2: 10 s; erratum 6).
    pub period_s: f64,
    /// Lowest operating altitude \[km\].
    pub min_altitude_km: f64,
    /// Highest operating altitude \[km\].
    pub max_altitude_km: f64,
    /// Sampling phase \[s\], optional: if given, the sensor samples at t = phase + k·period
    /// while its window is open (a time grid from t = 0); if absent (the default) its first
    /// sample is at the first covariance epoch its window is open on the truth, then one per
    /// period. A multiple of the covariance interval.
    #[serde(default)]
    pub phase_s: Option<f64>,
    /// Scale factor \[PPM\]. Not given by the thesis: chosen small.
    pub scale_ppm: Markov,
    /// Alignment \[arcsec\]. Not given by the thesis: chosen small.
    pub alignment_arcsec: Markov,
    /// Bias per axis \[m\].
    pub bias_m: Markov,
    /// Noise 1σ per axis \[m\].
    pub noise_m: f64,
}

/// Velocimeter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VelocimeterConfig {
    /// Measurement period \[s\].
    pub period_s: f64,
    /// Lowest operating altitude \[m\].
    pub min_altitude_m: f64,
    /// Highest operating altitude \[m\].
    pub max_altitude_m: f64,
    /// Sampling phase \[s\], optional: if given, the sensor samples at t = phase + k·period
    /// while its window is open (a time grid from t = 0); if absent (the default) its first
    /// sample is at the first covariance epoch its window is open on the truth, then one per
    /// period. A multiple of the covariance interval.
    #[serde(default)]
    pub phase_s: Option<f64>,
    /// Scale factor \[%\].
    pub scale_pct: Markov,
    /// Alignment \[arcsec\]. Table 8.2 prints "1/3 µrad" (erratum 5): read as 1/3 mrad.
    pub alignment_arcsec: Markov,
    /// Bias per axis \[mm/s\].
    pub bias_mm_s: Markov,
    /// Noise 1σ per axis \[mm/s\].
    pub noise_mm_s: f64,
}

/// Hazard detection and avoidance (HDA) imager (thesis section 7.2, Table 7.4): the vehicle's
/// position relative to the landing site (the hazard field's reference point) in imager (body)
/// axes, `e(T_bi (r − r_site), ξ_hda) + η`, scanned inside a window on the slant range to the site.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HdaConfig {
    /// Scan period \[s\] (Table 7.4, Case 2: 10 s).
    pub period_s: f64,
    /// Lowest slant range to the site at which the imager scans \[m\].
    pub min_slant_range_m: f64,
    /// Highest slant range to the site at which the imager scans \[m\].
    pub max_slant_range_m: f64,
    /// Most scans in a flight; 0 (the default): no limit. Table 7.4's Case 1 scans once, at the
    /// first step inside the window.
    #[serde(default)]
    pub max_scans: u32,
    /// Scale factor \[PPM\].
    pub scale_ppm: Markov,
    /// Alignment per axis \[mrad\].
    pub alignment_mrad: Markov,
    /// Bias per axis \[m\].
    pub bias_m: Markov,
    /// Noise 1σ per axis \[m\].
    pub noise_m: f64,
}

/// Sensors.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorsConfig {
    /// Star tracker.
    pub star_tracker: StarTrackerConfig,
    /// Gyro.
    pub gyro: GyroConfig,
    /// Accelerometer.
    pub accelerometer: AccelerometerConfig,
    /// Altimeter.
    pub altimeter: AltimeterConfig,
    /// TRN lidar.
    pub trn: TrnConfig,
    /// Velocimeter.
    pub velocimeter: VelocimeterConfig,
    /// HDA imager; absent (the default): not fitted.
    #[serde(default)]
    pub hda: Option<HdaConfig>,
}
