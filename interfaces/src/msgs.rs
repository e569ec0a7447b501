//! The messages that cross a boundary: between the plant and the flight software, the flight
//! software and its hosts, and the software-in-the-loop processes. One type per message: the
//! in-process loop, the SIL shared memory and the recordings carry the same value.
//!
//! Every message is plain old data: `#[repr(C)]`, `Copy`, fixed size, no pointers, only integers
//! and `f64` (flags and codes as `u32`, explicit `reserved` words instead of implicit padding), so
//! that every bit pattern is a value of its type and a corrupted or hostile sample in shared
//! memory can never be undefined behaviour in a reader. What the types cannot express (a flag
//! that is 0 or 1, a phase in range, a finite command) is checked by each message's `check`
//! ([`crate::wire`]), which names the refused field; the flight software applies its own input
//! checks to every value besides. Vectors are plain arrays so that a message's form does not
//! depend on a linear-algebra crate. Every field names its frame and unit.
//!
//! With the `ipc` feature the messages implement iceoryx2's `ZeroCopySend` under an explicit,
//! versioned type name (`lander.<Type>.v<N>`): iceoryx2 refuses to connect two ports whose payload
//! names, sizes or alignments differ, so a process built from an older layout fails at start-up
//! instead of misreading memory. A layout change must bump the version in the name; the size
//! assertions in [`crate::wire`] make an accidental change fail the build.

// `derive(ZeroCopySend)` expands to an `unsafe impl`; its contract (repr(C), self-contained, no
// pointers) is what this module's types are written to meet, and their layouts are pinned.
#![cfg_attr(feature = "ipc", allow(unsafe_code))]

use crate::conventions::TimeNs;
#[cfg(feature = "ipc")]
use iceoryx2_bb_derive_macros::ZeroCopySend;
#[cfg(feature = "ipc")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Descent phase, as sequenced by the flight software.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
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

    /// Its name in every output (tables, logs, JSON, CSV, recordings): the snake_case words its
    /// serde form has too.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Coast => "coast",
            Phase::Braking => "braking",
            Phase::PitchUp => "pitch_up",
            Phase::Approach => "approach",
            Phase::TerminalDescent => "terminal_descent",
            Phase::Touchdown => "touchdown",
        }
    }
}

/// A phase in a message: the [`Phase`] number. Every bit pattern is a value of the type;
/// [`PhaseCode::get`] refuses one that is not a phase (a message's `check` does).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
#[repr(C)]
pub struct PhaseCode(pub u32);

impl PhaseCode {
    /// The code of `p`.
    pub const fn of(p: Phase) -> PhaseCode {
        PhaseCode(p as u32)
    }

    /// The phase, if the code is one.
    pub fn get(self) -> Option<Phase> {
        Phase::ALL.iter().copied().find(|p| *p as u32 == self.0)
    }

    /// The phase's name, or `"unknown"`.
    pub fn name(self) -> &'static str {
        self.get().map_or("unknown", Phase::name)
    }
}

impl From<Phase> for PhaseCode {
    fn from(p: Phase) -> PhaseCode {
        PhaseCode::of(p)
    }
}

impl PartialEq<Phase> for PhaseCode {
    fn eq(&self, p: &Phase) -> bool {
        self.0 == *p as u32
    }
}

/// The navigation state that guidance, steering and the PDI trigger consume (the filter's estimate;
/// in the reference run, the truth).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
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

/// Set in [`ActuatorCmd::flags`] when the SIL host refused the frame and repeated its last
/// command without stepping the partition.
pub const CMD_FLAG_HELD: u32 = 1;

/// Actuator command for one minor frame, held constant over the frame (zero-order hold); flight
/// software → plant. SIL type name `lander.ActuatorCmd.v1`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("lander.ActuatorCmd.v1"))]
#[repr(C)]
pub struct ActuatorCmd {
    /// Index of the sensor frame this command answers.
    pub frame: u64,
    /// Time the command applies from.
    pub time: TimeNs,
    /// Commanded thrust acceleration, body \[m/s²\]; always along the engine axis (Eq. 4.5).
    pub thrust_accel_body_m_s2: [f64; 3],
    /// Commanded control torque, body \[N·m\] (Eq. 4.10).
    pub torque_body_n_m: [f64; 3],
    /// Phase the command was computed in.
    pub phase: PhaseCode,
    /// [`CMD_FLAG_HELD`] or 0.
    pub flags: u32,
    /// Wall time the SIL host spent in the partition's step for this frame \[ns\] (0 in process;
    /// instrumentation: lets the plant separate the transport's share of the round trip).
    pub step_wall_ns: u64,
}

impl ActuatorCmd {
    /// Whether the SIL host held its previous command for this frame.
    pub fn held(&self) -> bool {
        self.flags & CMD_FLAG_HELD != 0
    }
}

/// Flag value of a [`Sample`] whose sensor delivered nothing.
pub const ABSENT: u32 = 0;
/// Flag value of a [`Sample`] whose sensor delivered a sample.
pub const PRESENT: u32 = 1;

/// One sensor sample: present or not, with the time it was taken.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct Sample<T> {
    /// [`PRESENT`] when the sensor delivered a sample this frame, [`ABSENT`] otherwise; any other
    /// value is a malformed sample.
    pub present: u32,
    /// Zero.
    pub reserved: u32,
    /// Time the sample was taken.
    pub time: TimeNs,
    /// The sample.
    pub value: T,
}

impl<T: Default> Sample<T> {
    /// A sample taken at `time`.
    pub fn new(time: TimeNs, value: T) -> Sample<T> {
        Sample { present: PRESENT, reserved: 0, time, value }
    }

    /// No sample.
    pub fn absent() -> Sample<T> {
        Sample { present: ABSENT, reserved: 0, time: TimeNs(0), value: T::default() }
    }
}

// Integers and `f64` in `#[repr(C)]` order (what the derive checks, for a generic payload).
#[cfg(feature = "ipc")]
unsafe impl<T: ZeroCopySend> ZeroCopySend for Sample<T> {}

// Time is a `u64` (`#[repr(transparent)]`).
#[cfg(feature = "ipc")]
unsafe impl ZeroCopySend for TimeNs {}

impl<T> Sample<T> {
    /// Whether the sensor delivered a sample (the flag is [`PRESENT`]).
    pub fn is_present(&self) -> bool {
        self.present == PRESENT
    }

    /// Whether the flag and the reserved word are well formed.
    pub fn well_formed(&self) -> bool {
        self.present <= PRESENT && self.reserved == 0
    }
}

/// Inertial measurement unit output over the last minor frame: integrated increments, as real
/// IMUs deliver them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
#[repr(C)]
pub struct ImuSample {
    /// Gyro angle increment over the frame, body \[rad\] (average rate × frame).
    pub delta_theta_body_rad: [f64; 3],
    /// Accelerometer velocity increment over the frame, body \[m/s\] (average specific force × frame).
    pub delta_v_body_m_s: [f64; 3],
}

/// Everything the sensors deliver to the flight software in one minor frame; plant → flight
/// software (and the SIL recorder). SIL type name `lander.SensorFrame.v2`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("lander.SensorFrame.v2"))]
#[repr(C)]
pub struct SensorFrame {
    /// Minor-frame index k (the SIL lockstep pairs messages by it).
    pub frame: u64,
    /// Frame time (end of the IMU integration interval).
    pub time: TimeNs,
    /// IMU increments over the frame that ends at `time`.
    pub imu: Sample<ImuSample>,
    /// Star tracker: attitude of the tracker frame, `q_tracker_to_mci`, thesis order `[x y z s]`.
    pub star_tracker: Sample<[f64; 4]>,
    /// Altimeter: range to the terrain along the local vertical \[m\].
    pub altimeter_m: Sample<f64>,
    /// TRN lidar: vehicle position relative to the mapped site, lidar (body) axes \[m\].
    pub trn_body_m: Sample<[f64; 3]>,
    /// Velocimeter: velocity relative to the surface, body axes \[m/s\].
    pub velocimeter_body_m_s: Sample<[f64; 3]>,
    /// Hazard detection and avoidance (HDA) imager: vehicle position relative to the landing
    /// site (the hazard field's reference point), imager (body) axes \[m\].
    pub hda_body_m: Sample<[f64; 3]>,
}

/// Index of each aiding sensor in per-sensor arrays of telemetry.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Sensor {
    /// IMU (gyro and accelerometer).
    Imu = 0,
    /// Star tracker.
    StarTracker = 1,
    /// Altimeter.
    Altimeter = 2,
    /// TRN lidar.
    Trn = 3,
    /// Velocimeter.
    Velocimeter = 4,
    /// Hazard detection and avoidance imager.
    Hda = 5,
}

/// Number of sensors (the length of every per-sensor array of telemetry).
pub const SENSOR_COUNT: usize = 6;

impl Sensor {
    /// All sensors in index order.
    pub const ALL: [Sensor; SENSOR_COUNT] =
        [Sensor::Imu, Sensor::StarTracker, Sensor::Altimeter, Sensor::Trn, Sensor::Velocimeter, Sensor::Hda];

    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            Sensor::Imu => "imu",
            Sensor::StarTracker => "star_tracker",
            Sensor::Altimeter => "altimeter",
            Sensor::Trn => "trn",
            Sensor::Velocimeter => "velocimeter",
            Sensor::Hda => "hda",
        }
    }
}

/// Per-sensor health counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
#[repr(C)]
pub struct SensorCounters {
    /// Samples used by the filter.
    pub accepted: u32,
    /// Samples refused: non-finite, outside the physical range, or malformed.
    pub rejected_invalid: u32,
    /// Samples refused: time not after the last sample of this sensor.
    pub rejected_time: u32,
    /// Samples refused by the chi-square residual gate.
    pub rejected_gate: u32,
    /// Times the sensor fell silent: for the IMU, frames without a sample; for an aiding sensor,
    /// the configured number of its periods without a sample while the estimate was inside its
    /// operating window.
    pub silences: u32,
    /// Valid samples not used because their measurement model was ambiguous (the altimeter
    /// while the estimated range is within 3σ of the range where its terrain switches to the
    /// site's).
    pub unused_ambiguous: u32,
}

/// The last residual of one sensor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
#[repr(C)]
pub struct Residual {
    /// Time of the measurement.
    pub time: TimeNs,
    /// Residual, measurement minus prediction (unused components zero).
    pub value: [f64; 3],
    /// Normalized innovation squared (NIS).
    pub nis: f64,
    /// Measurement dimension (0: none yet; at most 3).
    pub dim: u32,
    /// 1 if the gate accepted it, else 0.
    pub accepted: u32,
}

impl Residual {
    /// Whether the gate accepted it.
    pub fn is_accepted(&self) -> bool {
        self.accepted == 1
    }
}

/// Number of onboard navigation filter states (the layout is `fsw::nav::idx`).
pub const NAV_STATES: usize = 91;

/// What the flight-software partition reports each minor frame; flight software → its host, the
/// SIL recorder and checker. SIL type name `lander.Telemetry.v4`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("lander.Telemetry.v4"))]
#[repr(C)]
pub struct Telemetry {
    /// Frame index k of the sensor frame this telemetry answers.
    pub frame: u64,
    /// Frame time.
    pub time: TimeNs,
    /// Phase.
    pub phase: PhaseCode,
    /// 1 when the SIL host refused this frame and repeats the telemetry of the last frame it
    /// flew, else 0.
    pub held: u32,
    /// Time PDI fired (`TimeNs(u64::MAX)` before PDI).
    pub t_pdi: TimeNs,
    /// The navigation estimate guidance used this frame.
    pub nav: NavState,
    /// Estimated ΔV \[m/s\] (Eqs. 5.14-5.15).
    pub dv_estimate_m_s: f64,
    /// Diagonal of the error covariance, filter order.
    #[serde(with = "crate::serde_arrays")]
    pub cov_diag: [f64; NAV_STATES],
    /// Full covariance block of position, velocity and attitude error (filter states 3..12:
    /// MCI position, MCI velocity, body attitude).
    pub cov_pos_vel_att: [[f64; 9]; 9],
    /// Per-sensor counters, indexed by [`Sensor`].
    pub counters: [SensorCounters; SENSOR_COUNT],
    /// Last residual of each sensor, indexed by [`Sensor`] (the IMU slot is unused).
    pub residuals: [Residual; SENSOR_COUNT],
    /// Frames refused for their index or time (not following the last accepted frame: a
    /// repeated, earlier or future-dated time; `fsw::clock`).
    pub frames_rejected_time: u32,
    /// Frames that never arrived (gaps in the frame times).
    pub frames_missed: u32,
    /// Covariance or estimate invariant violations detected.
    pub covariance_faults: u32,
    /// Frames whose navigation state guidance refused (the previous command was held).
    pub guidance_rejects: u32,
    /// Times the partition re-synchronised to a source whose clock moved (`fsw::clock`).
    pub time_resyncs: u32,
    /// Zero.
    pub reserved: u32,
}
