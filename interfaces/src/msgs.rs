//! Message payloads that cross a boundary. Fixed size, `Copy`, `#[repr(C)]`, no pointers; vectors
//! as plain arrays so that their serialized form does not depend on a linear-algebra crate.
//! Every field names its frame and unit.

use crate::conventions::TimeNs;
use serde::{Deserialize, Serialize};

/// Descent phase, as sequenced by the flight software.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Phase {
    /// Unpowered coast on the descent orbit, waiting for the PDI trigger.
    #[default]
    Coast = 0,
    /// Braking phase: most of the orbital energy is removed.
    Braking = 1,
    /// Powered pitch-up and throttle-down.
    PitchUp = 2,
    /// Approach along the glide slope.
    Approach = 3,
    /// Terminal (vertical) descent at constant rate.
    TerminalDescent = 4,
    /// Engine cut off on the surface.
    Touchdown = 5,
}

impl Phase {
    /// All phases in flight order.
    pub const ALL: [Phase; 6] =
        [Phase::Coast, Phase::Braking, Phase::PitchUp, Phase::Approach, Phase::TerminalDescent, Phase::Touchdown];

    /// Short lower-case name, used in tables and logs.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Coast => "coast",
            Phase::Braking => "braking",
            Phase::PitchUp => "pitch-up",
            Phase::Approach => "approach",
            Phase::TerminalDescent => "terminal",
            Phase::Touchdown => "touchdown",
        }
    }
}

/// The navigation state that guidance, steering and the PDI trigger consume (the filter's estimate;
/// in the reference run, the truth).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct NavState {
    /// Time of validity.
    pub time: TimeNs,
    /// Vehicle position, MCI \[m\].
    pub r_mci_m: [f64; 3],
    /// Vehicle velocity, MCI \[m/s\].
    pub v_mci_m_s: [f64; 3],
    /// Attitude `q_body_to_mci`, thesis order `[x y z s]` (see `conventions`).
    pub q_body_to_mci: [f64; 4],
    /// Body angular rate relative to MCI, body axes \[rad/s\].
    pub omega_body_rad_s: [f64; 3],
    /// Landing-site position, MCI \[m\].
    pub r_site_mci_m: [f64; 3],
    /// Gravity-disturbance estimate ĝ_d, MCI \[m/s²\].
    pub g_d_mci_m_s2: [f64; 3],
    /// Main-engine error estimate ξ̂_thr: scale factors \[-\].
    pub thrust_scale: [f64; 3],
    /// Main-engine error estimate ξ̂_thr: misalignment rotation vector \[rad\].
    pub thrust_misalignment_rad: [f64; 3],
    /// Main-engine error estimate ξ̂_thr: bias, body \[m/s²\].
    pub thrust_bias_m_s2: [f64; 3],
}

/// Actuator command for one minor frame, held constant over the frame (zero-order hold).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct ActuatorCmd {
    /// Time the command applies from.
    pub time: TimeNs,
    /// Commanded thrust acceleration, body \[m/s²\]; always along the engine axis (Eq. 4.5).
    pub thrust_accel_body_m_s2: [f64; 3],
    /// Commanded control torque, body \[N·m\] (Eq. 4.10).
    pub torque_body_n_m: [f64; 3],
    /// Phase the command was computed in.
    pub phase: Phase,
}
