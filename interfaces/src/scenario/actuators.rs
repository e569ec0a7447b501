//! The actuators and their error processes (Table 8.2): the attitude-control torquer and the main
//! engine.

use super::Markov;
use serde::{Deserialize, Serialize};

/// Attitude-control torquer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorquerConfig {
    /// Scale factor \[PPM\].
    pub scale_ppm: Markov,
    /// Alignment \[mrad\].
    pub alignment_mrad: Markov,
    /// Bias per axis \[µN·m\].
    pub bias_un_m: Markov,
    /// White noise 1σ per axis \[µN·m\].
    pub noise_un_m: f64,
}

/// Main engine (thrust acceleration).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MainEngineConfig {
    /// Scale factor \[PPM\].
    pub scale_ppm: Markov,
    /// Alignment \[mrad\].
    pub alignment_mrad: Markov,
    /// Bias per axis \[mm/s²\].
    pub bias_mm_s2: Markov,
    /// White noise 1σ per axis \[mm/s²\].
    pub noise_mm_s2: f64,
}

/// Actuators.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorsConfig {
    /// Attitude-control torquer.
    pub torquer: TorquerConfig,
    /// Main engine.
    pub main_engine: MainEngineConfig,
}
