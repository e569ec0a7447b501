//! The limits a run is judged against: the contact (distance from the site, speed, tilt) and the
//! flight software's health over the run.

use serde::{Deserialize, Serialize};

/// Pass/fail limits of a run. A run passes when it touches down and every limit holds; the
/// verdict names each limit broken (see `harness::verdict`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VerdictConfig {
    /// Largest horizontal distance of the contact point from the true site \[m\].
    pub max_miss_m: f64,
    /// Largest vertical (downward) speed relative to the surface at contact \[m/s\].
    pub max_vertical_speed_m_s: f64,
    /// Largest horizontal speed relative to the surface at contact \[m/s\].
    pub max_horizontal_speed_m_s: f64,
    /// Largest angle between the engine axis (the landing gear's axis) and the local vertical at
    /// contact \[deg\].
    pub max_tilt_deg: f64,
    /// Most covariance faults (failed invariant checks) the flight software may count in a run.
    pub max_covariance_faults: u32,
    /// Most guidance cycles the flight software may refuse (estimate unusable) in a run.
    pub max_guidance_rejects: u32,
}
