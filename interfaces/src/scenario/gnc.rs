//! The flight software's guidance, navigation and control settings: the guidance phases, laws and
//! targets, the attitude steering law, and the navigation filter's rate groups and gates.

use serde::{Deserialize, Serialize};

/// Guidance law of a powered phase.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GuidanceLaw {
    /// Linear acceleration profile, continuous form (Eqs. 2.8, 2.10, 2.12).
    Linear,
    /// Quadratic acceleration profile / Klumpp's E-guidance (Eqs. 2.9, 2.11, 2.13, 2.3).
    Quadratic,
    /// Proportional-derivative correction about the onboard reference (Eqs. 4.17-4.18). The
    /// reference is the trajectory flown with `reference_law`.
    Pd,
    /// Terminal-descent law (Eq. 2.14); only for the terminal phase.
    Terminal,
}

/// One targeted phase (braking, pitch-up, approach).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseConfig {
    /// Law flown in this phase.
    pub law: GuidanceLaw,
    /// Law that generates the onboard reference when `law = "pd"` (linear or quadratic).
    pub reference_law: GuidanceLaw,
    /// Phase duration, counted from the phase start (itself counted from the actual PDI) \[s\].
    pub duration_s: f64,
    /// Time of the target, from the phase start. Placed beyond `duration_s` so that the phase
    /// ends before time-to-go vanishes (Apollo practice, text after Eq. 2.7) \[s\].
    pub target_time_s: f64,
    /// Target position relative to the site, landing frame \[m\].
    pub target_position_lf_m: [f64; 3],
    /// Target velocity relative to the rotating surface, landing frame \[m/s\].
    pub target_velocity_lf_m_s: [f64; 3],
    /// Target total acceleration relative to the rotating surface, landing frame \[m/s²\]
    /// (used by the quadratic law only).
    pub target_acceleration_lf_m_s2: [f64; 3],
}

/// Terminal descent (Eq. 2.14).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerminalConfig {
    /// Law flown: `terminal` (Eq. 2.14) or `pd` about the reference.
    pub law: GuidanceLaw,
    /// Commanded constant descent rate v_t,z (positive down) \[m/s\].
    pub descent_rate_m_s: f64,
    /// Vertical-rate gain K_vz \[1/s\].
    pub vertical_rate_gain_1_s: f64,
    /// Horizontal position-loop period (K_r = ωn², K_v = 2ζωn) \[s\].
    pub horizontal_period_s: f64,
    /// Horizontal position-loop damping ratio \[-\].
    pub horizontal_damping: f64,
    /// Horizontal speed the terminal law may command to null a position error \[m/s\].
    pub max_horizontal_speed_m_s: f64,
    /// The engine is cut when the estimated height above the site falls to this \[m\].
    pub engine_cutoff_height_m: f64,
}

/// Guidance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GuidanceConfig {
    /// Floor on time-to-go (fine count) for the linear and quadratic laws \[s\].
    pub tgo_min_s: f64,
    /// Translational PD gains for `law = "pd"`: period \[s\] (Table 8.3: 30 s).
    pub pd_period_s: f64,
    /// Translational PD damping ratio (Table 8.3: 1).
    pub pd_damping: f64,
    /// Braking phase, from PDI.
    pub braking: PhaseConfig,
    /// Powered pitch-up and throttle-down.
    pub pitch_up: PhaseConfig,
    /// Approach along the glide slope.
    pub approach: PhaseConfig,
    /// Terminal descent to touchdown.
    pub terminal: TerminalConfig,
}

/// Attitude steering law (Eqs. 4.10-4.12, erratum 3).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    /// Rotational loop period (Table 8.3: 10 s); Kθ = ωn² \[s\].
    pub attitude_period_s: f64,
    /// Rotational loop damping ratio (Table 8.3: 1); Kω = 2ζωn.
    pub attitude_damping: f64,
    /// During the coast the engine axis is held at this angle above the anti-velocity direction,
    /// toward the local vertical, ready for PDI \[deg\].
    pub coast_pitch_deg: f64,
}

/// Onboard navigation filter: rate groups, residual editing and input limits.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NavigationConfig {
    /// The covariance is propagated every this many minor frames (the state every frame).
    pub covariance_divider: u32,
    /// Chi-square gate on the star tracker's normalized innovation squared (3 dof).
    pub gate_star_tracker: f64,
    /// Chi-square gate, altimeter (1 dof).
    pub gate_altimeter: f64,
    /// Chi-square gate, TRN (3 dof).
    pub gate_trn: f64,
    /// Chi-square gate, velocimeter (3 dof).
    pub gate_velocimeter: f64,
    /// Chi-square gate, HDA imager (3 dof). Optional: 21.11, the 99.99 % point of χ²(3).
    #[serde(default = "default_gate_hda")]
    pub gate_hda: f64,
    /// IMU samples implying a body rate above this are refused \[deg/s\].
    pub imu_max_rate_deg_s: f64,
    /// IMU samples implying a specific force above this are refused \[m/s²\].
    pub imu_max_accel_m_s2: f64,
    /// An aiding sensor is declared silent after this many of its periods without a sample
    /// while inside its operating window.
    pub silence_periods: u32,
    /// While the IMU is held (its sample missing, malformed or refused, or frames bridged), the
    /// filter's attitude takes this white rate noise \[deg/√s\]: the body rate is not measured.
    pub imu_hold_attitude_noise_deg_rtsec: f64,
    /// While the IMU is held, the filter's velocity takes this white specific-force noise
    /// \[m/s/√s\]: the specific force is not measured.
    pub imu_hold_velocity_noise_m_s_rtsec: f64,
    /// The filter's model of every white noise is the truth's times this
    /// ([`ErrorSpec::with_white_noise_scaled`](crate::errspec::ErrorSpec::with_white_noise_scaled));
    /// 1 is a filter matched to the plant, below 1 an overconfident one.
    pub filter_noise_scale: f64,
}

fn default_gate_hda() -> f64 {
    21.11
}
