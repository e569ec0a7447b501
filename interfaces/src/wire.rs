//! The checks that make a message meaningful (`check` on [`SensorFrame`], [`ActuatorCmd`],
//! [`Telemetry`]), and the payloads only the software-in-the-loop connections carry (the truth,
//! the end of a run, a consumer's acknowledgement).
//!
//! A message's type admits every bit pattern ([`crate::msgs`]); its `check` refuses what is not
//! meaningful (a flag that is not 0 or 1, a non-zero reserved word, an unknown phase, a
//! non-finite command) with a [`WireError`] naming the field; the SIL hosts count such
//! refusals. Non-finite *sensor* values are deliberately passed through: the partition's own
//! input checks reject and count them per sample, as they would in flight.
//!
//! Every payload carries the minor-frame index `frame` (k); the lockstep protocol pairs messages
//! by it.

// `derive(ZeroCopySend)` expands to an `unsafe impl`; its contract (repr(C), self-contained, no
// pointers) is what this module's types are written to meet, and the layouts are pinned below.
#![cfg_attr(feature = "ipc", allow(unsafe_code))]

use crate::msgs::{
    ActuatorCmd, CMD_FLAG_HELD, ImuSample, NAV_STATES, NavState, PhaseCode, Residual, SENSOR_COUNT, Sample,
    SensorCounters, SensorFrame, Telemetry,
};
#[cfg(feature = "ipc")]
use iceoryx2_bb_derive_macros::ZeroCopySend;
#[cfg(feature = "ipc")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Why a payload was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WireError {
    /// A flag field held something other than 0 or 1.
    Flag {
        /// The field.
        field: &'static str,
        /// What it held.
        value: u32,
    },
    /// A reserved word was not zero (a writer of another layout, or corruption).
    Reserved {
        /// The field.
        field: &'static str,
    },
    /// The phase number is not a [`Phase`](crate::msgs::Phase).
    Phase {
        /// What the field held.
        value: u32,
    },
    /// A value that must be finite (a command) was not.
    NonFinite {
        /// The field.
        field: &'static str,
    },
    /// A sample's time differs from the time of its frame in a way the protocol forbids.
    Time {
        /// The field.
        field: &'static str,
    },
}

impl core::fmt::Display for WireError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            WireError::Flag { field, value } => write!(f, "flag `{field}` is {value}, not 0 or 1"),
            WireError::Reserved { field } => write!(f, "reserved word `{field}` is not zero"),
            WireError::Phase { value } => write!(f, "phase {value} is not a phase"),
            WireError::NonFinite { field } => write!(f, "`{field}` is not finite"),
            WireError::Time { field } => write!(f, "time of `{field}` does not match its frame"),
        }
    }
}

fn flag(field: &'static str, value: u32) -> Result<bool, WireError> {
    match value {
        0 => Ok(false),
        1 => Ok(true),
        _ => Err(WireError::Flag { field, value }),
    }
}

fn reserved(field: &'static str, value: u32) -> Result<(), WireError> {
    if value == 0 { Ok(()) } else { Err(WireError::Reserved { field }) }
}

fn finite(field: &'static str, v: &[f64]) -> Result<(), WireError> {
    if v.iter().all(|x| x.is_finite()) { Ok(()) } else { Err(WireError::NonFinite { field }) }
}

fn phase(code: PhaseCode) -> Result<(), WireError> {
    match code.get() {
        Some(_) => Ok(()),
        None => Err(WireError::Phase { value: code.0 }),
    }
}

fn sample<T>(field: &'static str, s: &Sample<T>) -> Result<(), WireError> {
    flag(field, s.present)?;
    reserved(field, s.reserved)
}

impl SensorFrame {
    /// Refuses bad presence flags and non-zero reserved words. Values are passed through as they
    /// are (the partition checks them).
    pub fn check(&self) -> Result<(), WireError> {
        sample("imu", &self.imu)?;
        sample("star_tracker", &self.star_tracker)?;
        sample("altimeter", &self.altimeter_m)?;
        sample("trn", &self.trn_body_m)?;
        sample("velocimeter", &self.velocimeter_body_m_s)?;
        sample("hda", &self.hda_body_m)
    }
}

impl ActuatorCmd {
    /// Refuses unknown flags, an unknown phase and any non-finite value (an actuator must never be
    /// driven with one).
    pub fn check(&self) -> Result<(), WireError> {
        if self.flags & !CMD_FLAG_HELD != 0 {
            return Err(WireError::Flag { field: "flags", value: self.flags });
        }
        finite("thrust_accel_body_m_s2", &self.thrust_accel_body_m_s2)?;
        finite("torque_body_n_m", &self.torque_body_n_m)?;
        phase(self.phase)
    }
}

impl Telemetry {
    /// Refuses a bad held flag, a non-zero reserved word, an unknown phase, and a residual whose
    /// dimension is above 3 or
    /// whose acceptance flag is not 0 or 1.
    pub fn check(&self) -> Result<(), WireError> {
        flag("held", self.held)?;
        reserved("reserved", self.reserved)?;
        phase(self.phase)?;
        for r in &self.residuals {
            if r.dim > 3 {
                return Err(WireError::Flag { field: "residuals.dim", value: r.dim });
            }
            flag("residuals.accepted", r.accepted)?;
        }
        Ok(())
    }
}

/// A truth state on the wire (the plant's 6-DOF state and ΔV spent).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
#[repr(C)]
pub struct TruthStateWire {
    /// Position, MCI \[m\].
    pub r_mci_m: [f64; 3],
    /// Velocity, MCI \[m/s\].
    pub v_mci_m_s: [f64; 3],
    /// Attitude `q_body_to_mci`, thesis order `[x y z s]`.
    pub q_body_to_mci: [f64; 4],
    /// Body rate, body \[rad/s\].
    pub omega_body_rad_s: [f64; 3],
    /// Main-engine ΔV spent \[m/s\].
    pub dv_m_s: f64,
}

/// Truth at frame `frame`, before the command of that frame applies: plant → recorder and
/// checker only. The flight-software host never opens this service.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("lander.Truth.v1"))]
#[repr(C)]
pub struct TruthMsg {
    /// Frame index k.
    pub frame: u64,
    /// Frame time \[ns\].
    pub time_ns: u64,
    /// The truth state.
    pub x: TruthStateWire,
    /// True site, MCI \[m\].
    pub site_mci_m: [f64; 3],
    /// True thrust acceleration applied over the previous frame, body \[m/s²\].
    pub thrust_body_m_s2: [f64; 3],
}

/// Why the plant ended the run ([`PlantEndMsg::reason`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum EndReason {
    /// The vehicle reached the surface.
    Touchdown = 1,
    /// The frame limit (or `time.max_flight_time_s`) was reached.
    FrameLimit = 2,
    /// A truth or estimate value was not finite.
    NonFinite = 3,
    /// The flight-software host died or left.
    FswLost = 4,
    /// The supervisor (`lander sil`) died: the run is abandoned.
    SupervisorLost = 5,
}

impl EndReason {
    /// From the wire number.
    pub fn from_u32(v: u32) -> Option<EndReason> {
        [
            EndReason::Touchdown,
            EndReason::FrameLimit,
            EndReason::NonFinite,
            EndReason::FswLost,
            EndReason::SupervisorLost,
        ]
        .into_iter()
        .find(|r| *r as u32 == v)
    }

    /// Its name in every output: snake_case words.
    pub fn name(self) -> &'static str {
        match self {
            EndReason::Touchdown => "touchdown",
            EndReason::FrameLimit => "frame_limit",
            EndReason::NonFinite => "non_finite",
            EndReason::FswLost => "fsw_lost",
            EndReason::SupervisorLost => "supervisor_lost",
        }
    }
}

/// The end of the run, plant → everyone (history 1, so a late reader still gets it).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("lander.PlantEnd.v1"))]
#[repr(C)]
pub struct PlantEndMsg {
    /// Frames flown (sensor frames published and answered).
    pub frames: u64,
    /// [`EndReason`] as u32.
    pub reason: u32,
    /// 1 if `touchdown_*` hold the touchdown interpolated between the last two frames.
    pub landed: u32,
    /// Touchdown time \[s\].
    pub touchdown_t_s: f64,
    /// Touchdown position, MCI \[m\].
    pub touchdown_r_mci_m: [f64; 3],
    /// Touchdown velocity, MCI \[m/s\].
    pub touchdown_v_mci_m_s: [f64; 3],
    /// True site at touchdown, MCI \[m\].
    pub touchdown_site_mci_m: [f64; 3],
    /// ΔV spent at the end of the touchdown frame \[m/s\].
    pub touchdown_dv_m_s: f64,
    /// Truth after the last command was applied.
    pub final_x: TruthStateWire,
    /// True site, MCMF \[m\].
    pub site_mcmf_m: [f64; 3],
    /// Commands the plant refused (malformed or non-finite); it held the last good one.
    pub commands_refused: u32,
    /// Zero.
    pub reserved: u32,
}

/// A consumer's progress, consumer → plant: every frame below `frames_done` has been taken
/// off every topic. The plant keeps at most a window of frames ahead of each live consumer.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("lander.Ack.v1"))]
#[repr(C)]
pub struct AckMsg {
    /// Frames fully consumed.
    pub frames_done: u64,
    /// 1 once the consumer has taken the end of the run and everything before it; the plant and
    /// the host keep their publishers until then, so nothing they sent is lost with them.
    pub finished: u32,
    /// Zero.
    pub reserved: u32,
}

// Layouts are part of the type names: a change here needs a new `.vN`.
const _: () = assert!(core::mem::size_of::<Sample<ImuSample>>() == 16 + 8 * 6);
const _: () = assert!(core::mem::size_of::<SensorFrame>() == 16 + 16 * 6 + 8 * (6 + 4 + 1 + 3 + 3 + 3));
const _: () = assert!(core::mem::size_of::<ActuatorCmd>() == 16 + 48 + 8 + 8);
const _: () = assert!(core::mem::size_of::<NavState>() == 8 + 8 * 28);
const _: () = assert!(core::mem::size_of::<Residual>() == 48);
const _: () = assert!(core::mem::size_of::<SensorCounters>() == 24);
const _: () = assert!(
    core::mem::size_of::<Telemetry>()
        == 16 + 8 + 8 + 232 + 8 + 8 * NAV_STATES + 8 * 81 + 24 * SENSOR_COUNT + 48 * SENSOR_COUNT + 24
);
const _: () = assert!(core::mem::size_of::<TruthMsg>() == 16 + 112 + 48);
const _: () = assert!(core::mem::size_of::<PlantEndMsg>() == 8 + 8 + 8 + 72 + 8 + 112 + 24 + 8);
const _: () = assert!(core::mem::size_of::<AckMsg>() == 16);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conventions::TimeNs;
    use crate::msgs::{ABSENT, Phase, SENSOR_COUNT, Sensor};

    fn frame() -> SensorFrame {
        let t = TimeNs(1_234_000_000);
        SensorFrame {
            frame: 7,
            time: t,
            imu: Sample::new(
                t,
                ImuSample { delta_theta_body_rad: [1e-5, -2e-5, 3e-7], delta_v_body_m_s: [0.01, 0.0, -0.03] },
            ),
            star_tracker: Sample::new(t, [0.1, 0.2, 0.3, 0.927_361_8]),
            altimeter_m: Sample::absent(),
            trn_body_m: Sample::new(t, [f64::NAN, 1.0, 2.0]),
            velocimeter_body_m_s: Sample::new(TimeNs(5), [-1.0, 0.5, 1e300]),
            hda_body_m: Sample::new(t, [-1500.0, 3.0, 0.25]),
        }
    }

    #[test]
    fn a_well_formed_frame_passes_with_non_finite_values_in_it() {
        let f = frame();
        assert_eq!(f.check(), Ok(()));
        assert!(f.trn_body_m.value[0].is_nan());
        assert_eq!(f.altimeter_m.present, ABSENT);
    }

    #[test]
    fn bad_flags_and_reserved_words_are_refused_with_the_field() {
        let mut w = frame();
        w.imu.present = 7;
        assert_eq!(w.check(), Err(WireError::Flag { field: "imu", value: 7 }));
        let mut w = frame();
        w.trn_body_m.reserved = 1;
        assert_eq!(w.check(), Err(WireError::Reserved { field: "trn" }));
        let mut w = frame();
        w.hda_body_m.present = 2;
        assert_eq!(w.check(), Err(WireError::Flag { field: "hda", value: 2 }));
    }

    #[test]
    fn commands_must_be_finite_with_a_known_phase() {
        let c = ActuatorCmd {
            frame: 3,
            time: TimeNs(20_000_000),
            thrust_accel_body_m_s2: [0.0, 0.0, 2.5],
            torque_body_n_m: [1.0, -1.0, 0.0],
            phase: PhaseCode::of(Phase::Approach),
            flags: 0,
            step_wall_ns: 1000,
        };
        assert_eq!(c.check(), Ok(()));
        assert!(!c.held());
        let mut bad = c;
        bad.torque_body_n_m[1] = f64::INFINITY;
        assert_eq!(bad.check(), Err(WireError::NonFinite { field: "torque_body_n_m" }));
        let mut bad = c;
        bad.phase = PhaseCode(6);
        assert_eq!(bad.check(), Err(WireError::Phase { value: 6 }));
        let mut bad = c;
        bad.flags = 2;
        assert_eq!(bad.check(), Err(WireError::Flag { field: "flags", value: 2 }));
    }

    #[test]
    fn telemetry_flags_and_phase_are_checked() {
        let mut counters = [SensorCounters::default(); SENSOR_COUNT];
        counters[Sensor::Trn as usize].rejected_gate = 4;
        let mut residuals = [Residual::default(); SENSOR_COUNT];
        residuals[Sensor::Altimeter as usize] =
            Residual { time: TimeNs(9), value: [0.5, 0.0, 0.0], nis: 0.25, dim: 1, accepted: 1 };
        let t = Telemetry {
            frame: 2,
            time: TimeNs(40_000_000),
            phase: PhaseCode::of(Phase::Braking),
            held: 0,
            t_pdi: TimeNs(u64::MAX),
            nav: NavState { r_mci_m: [1.0, 2.0, 3.0], q_body_to_mci: [0.0, 0.0, 0.0, 1.0], ..NavState::default() },
            dv_estimate_m_s: 12.5,
            cov_diag: [0.5; NAV_STATES],
            cov_pos_vel_att: [[0.125; 9]; 9],
            counters,
            residuals,
            frames_rejected_time: 1,
            frames_missed: 2,
            covariance_faults: 3,
            guidance_rejects: 4,
            time_resyncs: 5,
            reserved: 0,
        };
        assert_eq!(t.check(), Ok(()));
        let mut bad = t;
        bad.residuals[1].accepted = 2;
        assert_eq!(bad.check(), Err(WireError::Flag { field: "residuals.accepted", value: 2 }));
        let mut bad = t;
        bad.residuals[1].dim = 4;
        assert_eq!(bad.check(), Err(WireError::Flag { field: "residuals.dim", value: 4 }));
        let mut bad = t;
        bad.held = 9;
        assert_eq!(bad.check(), Err(WireError::Flag { field: "held", value: 9 }));
        let mut bad = t;
        bad.phase = PhaseCode(77);
        assert_eq!(bad.check(), Err(WireError::Phase { value: 77 }));
    }
}
