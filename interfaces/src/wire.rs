//! Payloads of the software-in-the-loop connections (iceoryx2 shared memory between the plant,
//! the flight-software host, the recorder and the checker).
//!
//! Each payload is `#[repr(C)]`, `Copy`, fixed size, self-contained (no pointers) and carries an
//! explicit, versioned type name (`lander.<Type>.v<N>`): iceoryx2 refuses to connect two ports
//! whose payload names, sizes or alignments differ, so a process built from an older layout fails
//! at start-up instead of misreading memory. A layout change must bump the version in the name;
//! the `const` size assertions below make an accidental change fail the build.
//!
//! Only integers and `f64` appear in a payload, with explicit `reserved` words instead of
//! implicit padding. Every bit pattern is therefore a valid value of the type, so a corrupted or
//! hostile sample in shared memory can never be undefined behaviour in a reader. What the types
//! cannot express (a presence flag that is 0 or 1, a phase in range, a finite command) is checked
//! by the `decode` functions, which refuse the sample with a [`WireError`] naming the field; the
//! hosts count such refusals. Non-finite *sensor* values are deliberately passed through: the
//! partition's own input checks reject and count them per sample, as they would in flight.
//!
//! Every payload starts with the minor-frame index `frame` (k) and the frame time; the lockstep
//! protocol pairs messages by `frame`.

// `derive(ZeroCopySend)` expands to an `unsafe impl`; its contract (repr(C), self-contained, no
// pointers) is what this module's types are written to meet, and the layouts are pinned below.
#![cfg_attr(feature = "ipc", allow(unsafe_code))]

use crate::conventions::TimeNs;
use crate::msgs::{
    ActuatorCmd, ImuSample, NAV_STATES, NavState, Phase, Residual, Sample, SensorCounters, SensorFrame, Telemetry,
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
    /// The phase number is not a [`Phase`].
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

/// [`Phase`] from its wire number.
pub fn phase_from_u32(value: u32) -> Result<Phase, WireError> {
    Phase::ALL.iter().copied().find(|p| *p as u32 == value).ok_or(WireError::Phase { value })
}

/// One sensor sample of `N` values.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
#[repr(C)]
pub struct SampleWire<const N: usize> {
    /// 1 when the sensor delivered a sample this frame, else 0.
    pub present: u32,
    /// Zero.
    pub reserved: u32,
    /// Time the sample was taken \[ns since epoch\].
    pub time_ns: u64,
    /// The values (meaning and unit as in the field of [`SensorFrame`] it carries).
    pub value: [f64; N],
}

impl<const N: usize> SampleWire<N> {
    fn encode(present: bool, time: TimeNs, value: [f64; N]) -> Self {
        SampleWire { present: u32::from(present), reserved: 0, time_ns: time.0, value }
    }

    fn decode(&self, field: &'static str) -> Result<(bool, TimeNs, [f64; N]), WireError> {
        let present = flag(field, self.present)?;
        reserved(field, self.reserved)?;
        Ok((present, TimeNs(self.time_ns), self.value))
    }
}

/// [`SensorFrame`] for frame `frame`, plant → flight-software host (and recorder).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("lander.SensorFrame.v1"))]
#[repr(C)]
pub struct SensorFrameMsg {
    /// Minor-frame index k.
    pub frame: u64,
    /// Frame time \[ns since epoch\] (end of the IMU interval).
    pub time_ns: u64,
    /// IMU: `[Δθ_body (rad); Δv_body (m/s)]` over the frame.
    pub imu: SampleWire<6>,
    /// Star tracker `q_tracker_to_mci`, thesis order `[x y z s]`.
    pub star_tracker: SampleWire<4>,
    /// Altimeter range \[m\].
    pub altimeter: SampleWire<1>,
    /// TRN position relative to the mapped site, body \[m\].
    pub trn: SampleWire<3>,
    /// Velocimeter, surface-relative velocity, body \[m/s\].
    pub velocimeter: SampleWire<3>,
}

impl SensorFrameMsg {
    /// Encodes frame `frame`.
    pub fn encode(frame: u64, f: &SensorFrame) -> Self {
        let d = &f.imu.value;
        let imu = [
            d.delta_theta_body_rad[0],
            d.delta_theta_body_rad[1],
            d.delta_theta_body_rad[2],
            d.delta_v_body_m_s[0],
            d.delta_v_body_m_s[1],
            d.delta_v_body_m_s[2],
        ];
        SensorFrameMsg {
            frame,
            time_ns: f.time.0,
            imu: SampleWire::encode(f.imu.present, f.imu.time, imu),
            star_tracker: SampleWire::encode(f.star_tracker.present, f.star_tracker.time, f.star_tracker.value),
            altimeter: SampleWire::encode(f.altimeter_m.present, f.altimeter_m.time, [f.altimeter_m.value]),
            trn: SampleWire::encode(f.trn_body_m.present, f.trn_body_m.time, f.trn_body_m.value),
            velocimeter: SampleWire::encode(
                f.velocimeter_body_m_s.present,
                f.velocimeter_body_m_s.time,
                f.velocimeter_body_m_s.value,
            ),
        }
    }

    /// Decodes; refuses bad flags and non-zero reserved words. Values are passed through as they
    /// are (the partition checks them).
    pub fn decode(&self) -> Result<SensorFrame, WireError> {
        let (p, t, v) = self.imu.decode("imu")?;
        let imu = Sample {
            present: p,
            time: t,
            value: ImuSample { delta_theta_body_rad: [v[0], v[1], v[2]], delta_v_body_m_s: [v[3], v[4], v[5]] },
        };
        let (p, t, v) = self.star_tracker.decode("star_tracker")?;
        let star_tracker = Sample { present: p, time: t, value: v };
        let (p, t, v) = self.altimeter.decode("altimeter")?;
        let altimeter_m = Sample { present: p, time: t, value: v[0] };
        let (p, t, v) = self.trn.decode("trn")?;
        let trn_body_m = Sample { present: p, time: t, value: v };
        let (p, t, v) = self.velocimeter.decode("velocimeter")?;
        let velocimeter_body_m_s = Sample { present: p, time: t, value: v };
        Ok(SensorFrame { time: TimeNs(self.time_ns), imu, star_tracker, altimeter_m, trn_body_m, velocimeter_body_m_s })
    }
}

/// Set in [`ActuatorCmdMsg::flags`] when the host refused the frame and repeated its last
/// command without stepping the partition.
pub const CMD_FLAG_HELD: u32 = 1;

/// [`ActuatorCmd`] answering frame `frame`, flight-software host → plant (and recorder, checker).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("lander.ActuatorCmd.v1"))]
#[repr(C)]
pub struct ActuatorCmdMsg {
    /// Index of the sensor frame this command answers.
    pub frame: u64,
    /// Time the command applies from \[ns since epoch\].
    pub time_ns: u64,
    /// Commanded thrust acceleration, body \[m/s²\].
    pub thrust_accel_body_m_s2: [f64; 3],
    /// Commanded control torque, body \[N·m\].
    pub torque_body_n_m: [f64; 3],
    /// Phase the command was computed in ([`Phase`] as u8).
    pub phase: u32,
    /// [`CMD_FLAG_HELD`] or 0.
    pub flags: u32,
    /// Wall time the host spent in `Partition::step` for this frame \[ns\] (instrumentation: lets
    /// the plant separate the transport's share of the round trip).
    pub step_wall_ns: u64,
}

impl ActuatorCmdMsg {
    /// Encodes the command answering frame `frame`.
    pub fn encode(frame: u64, c: &ActuatorCmd, held: bool, step_wall_ns: u64) -> Self {
        ActuatorCmdMsg {
            frame,
            time_ns: c.time.0,
            thrust_accel_body_m_s2: c.thrust_accel_body_m_s2,
            torque_body_n_m: c.torque_body_n_m,
            phase: c.phase as u32,
            flags: if held { CMD_FLAG_HELD } else { 0 },
            step_wall_ns,
        }
    }

    /// Decodes; refuses unknown flags, an unknown phase and any non-finite value (an actuator
    /// must never be driven with one).
    pub fn decode(&self) -> Result<ActuatorCmd, WireError> {
        if self.flags & !CMD_FLAG_HELD != 0 {
            return Err(WireError::Flag { field: "flags", value: self.flags });
        }
        finite("thrust_accel_body_m_s2", &self.thrust_accel_body_m_s2)?;
        finite("torque_body_n_m", &self.torque_body_n_m)?;
        Ok(ActuatorCmd {
            time: TimeNs(self.time_ns),
            thrust_accel_body_m_s2: self.thrust_accel_body_m_s2,
            torque_body_n_m: self.torque_body_n_m,
            phase: phase_from_u32(self.phase)?,
        })
    }

    /// Whether the host held its previous command for this frame.
    pub fn held(&self) -> bool {
        self.flags & CMD_FLAG_HELD != 0
    }
}

/// [`NavState`] on the wire.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
#[repr(C)]
pub struct NavStateWire {
    /// Time of validity \[ns\].
    pub time_ns: u64,
    /// Position, MCI \[m\].
    pub r_mci_m: [f64; 3],
    /// Velocity, MCI \[m/s\].
    pub v_mci_m_s: [f64; 3],
    /// Attitude `q_body_to_mci`, thesis order.
    pub q_body_to_mci: [f64; 4],
    /// Body rate, body \[rad/s\].
    pub omega_body_rad_s: [f64; 3],
    /// Site, MCI \[m\].
    pub r_site_mci_m: [f64; 3],
    /// Gravity disturbance, MCI \[m/s²\].
    pub g_d_mci_m_s2: [f64; 3],
    /// Thrust scale factors \[-\].
    pub thrust_scale: [f64; 3],
    /// Thrust misalignment \[rad\].
    pub thrust_misalignment_rad: [f64; 3],
    /// Thrust bias, body \[m/s²\].
    pub thrust_bias_m_s2: [f64; 3],
}

impl NavStateWire {
    fn encode(n: &NavState) -> Self {
        NavStateWire {
            time_ns: n.time.0,
            r_mci_m: n.r_mci_m,
            v_mci_m_s: n.v_mci_m_s,
            q_body_to_mci: n.q_body_to_mci,
            omega_body_rad_s: n.omega_body_rad_s,
            r_site_mci_m: n.r_site_mci_m,
            g_d_mci_m_s2: n.g_d_mci_m_s2,
            thrust_scale: n.thrust_scale,
            thrust_misalignment_rad: n.thrust_misalignment_rad,
            thrust_bias_m_s2: n.thrust_bias_m_s2,
        }
    }

    fn decode(&self) -> NavState {
        NavState {
            time: TimeNs(self.time_ns),
            r_mci_m: self.r_mci_m,
            v_mci_m_s: self.v_mci_m_s,
            q_body_to_mci: self.q_body_to_mci,
            omega_body_rad_s: self.omega_body_rad_s,
            r_site_mci_m: self.r_site_mci_m,
            g_d_mci_m_s2: self.g_d_mci_m_s2,
            thrust_scale: self.thrust_scale,
            thrust_misalignment_rad: self.thrust_misalignment_rad,
            thrust_bias_m_s2: self.thrust_bias_m_s2,
        }
    }
}

/// [`Residual`] on the wire.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
#[repr(C)]
pub struct ResidualWire {
    /// Time of the measurement \[ns\].
    pub time_ns: u64,
    /// Residual (unused components zero).
    pub value: [f64; 3],
    /// NIS.
    pub nis: f64,
    /// Measurement dimension.
    pub dim: u32,
    /// 1 if the gate accepted it.
    pub accepted: u32,
}

/// [`SensorCounters`] on the wire: accepted, invalid, time, gate, silences, unused (ambiguous).
pub type CountersWire = [u32; 6];

/// [`Telemetry`] for frame `frame`, flight-software host → recorder, checker, plant.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("lander.Telemetry.v2"))]
#[repr(C)]
pub struct TelemetryMsg {
    /// Frame index k.
    pub frame: u64,
    /// Frame time \[ns\].
    pub time_ns: u64,
    /// Phase ([`Phase`] as u8).
    pub phase: u32,
    /// 1 when the host refused this frame and repeats the telemetry of the last frame it flew.
    pub held: u32,
    /// PDI time \[ns\] (`u64::MAX` before PDI).
    pub t_pdi_ns: u64,
    /// Navigation estimate.
    pub nav: NavStateWire,
    /// Estimated ΔV \[m/s\].
    pub dv_estimate_m_s: f64,
    /// Covariance diagonal, filter order.
    pub cov_diag: [f64; NAV_STATES],
    /// Covariance of MCI position, MCI velocity, body attitude error.
    pub cov_pos_vel_att: [[f64; 9]; 9],
    /// Per-sensor counters, indexed by [`crate::msgs::Sensor`].
    pub counters: [CountersWire; 5],
    /// Last residual per sensor.
    pub residuals: [ResidualWire; 5],
    /// Frames refused for time.
    pub frames_rejected_time: u32,
    /// Frames missed.
    pub frames_missed: u32,
    /// Covariance faults.
    pub covariance_faults: u32,
    /// Guidance rejects.
    pub guidance_rejects: u32,
}

impl TelemetryMsg {
    /// Encodes the telemetry of frame `frame`.
    pub fn encode(frame: u64, t: &Telemetry, held: bool) -> Self {
        let mut counters = [[0u32; 6]; 5];
        for (w, c) in counters.iter_mut().zip(t.counters.iter()) {
            *w = [c.accepted, c.rejected_invalid, c.rejected_time, c.rejected_gate, c.silences, c.unused_ambiguous];
        }
        let residuals = t.residuals.map(|r| ResidualWire {
            time_ns: r.time.0,
            value: r.value,
            nis: r.nis,
            dim: u32::from(r.dim),
            accepted: u32::from(r.accepted),
        });
        TelemetryMsg {
            frame,
            time_ns: t.time.0,
            phase: t.phase as u32,
            held: u32::from(held),
            t_pdi_ns: t.t_pdi.0,
            nav: NavStateWire::encode(&t.nav),
            dv_estimate_m_s: t.dv_estimate_m_s,
            cov_diag: t.cov_diag,
            cov_pos_vel_att: t.cov_pos_vel_att,
            counters,
            residuals,
            frames_rejected_time: t.frames_rejected_time,
            frames_missed: t.frames_missed,
            covariance_faults: t.covariance_faults,
            guidance_rejects: t.guidance_rejects,
        }
    }

    /// Decodes; refuses bad flags, an unknown phase and a residual dimension above 3.
    pub fn decode(&self) -> Result<Telemetry, WireError> {
        flag("held", self.held)?;
        let mut residuals = [Residual::default(); 5];
        for (r, w) in residuals.iter_mut().zip(self.residuals.iter()) {
            if w.dim > 3 {
                return Err(WireError::Flag { field: "residuals.dim", value: w.dim });
            }
            *r = Residual {
                time: TimeNs(w.time_ns),
                value: w.value,
                nis: w.nis,
                dim: w.dim as u8,
                accepted: flag("residuals.accepted", w.accepted)?,
            };
        }
        let counters = self.counters.map(|c| SensorCounters {
            accepted: c[0],
            rejected_invalid: c[1],
            rejected_time: c[2],
            rejected_gate: c[3],
            silences: c[4],
            unused_ambiguous: c[5],
        });
        Ok(Telemetry {
            time: TimeNs(self.time_ns),
            phase: phase_from_u32(self.phase)?,
            t_pdi: TimeNs(self.t_pdi_ns),
            nav: self.nav.decode(),
            dv_estimate_m_s: self.dv_estimate_m_s,
            cov_diag: self.cov_diag,
            cov_pos_vel_att: self.cov_pos_vel_att,
            counters,
            residuals,
            frames_rejected_time: self.frames_rejected_time,
            frames_missed: self.frames_missed,
            covariance_faults: self.covariance_faults,
            guidance_rejects: self.guidance_rejects,
        })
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
}

impl EndReason {
    /// From the wire number.
    pub fn from_u32(v: u32) -> Option<EndReason> {
        [EndReason::Touchdown, EndReason::FrameLimit, EndReason::NonFinite, EndReason::FswLost]
            .into_iter()
            .find(|r| *r as u32 == v)
    }

    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            EndReason::Touchdown => "touchdown",
            EndReason::FrameLimit => "frame limit",
            EndReason::NonFinite => "non-finite value",
            EndReason::FswLost => "flight-software host lost",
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
const _: () = assert!(core::mem::size_of::<SensorFrameMsg>() == 16 + 16 * 5 + 8 * (6 + 4 + 1 + 3 + 3));
const _: () = assert!(core::mem::size_of::<ActuatorCmdMsg>() == 16 + 48 + 8 + 8);
const _: () = assert!(core::mem::size_of::<NavStateWire>() == 8 + 8 * 28);
const _: () = assert!(core::mem::size_of::<ResidualWire>() == 48);
const _: () =
    assert!(core::mem::size_of::<TelemetryMsg>() == 16 + 8 + 8 + 232 + 8 + 8 * NAV_STATES + 8 * 81 + 120 + 240 + 16);
const _: () = assert!(core::mem::size_of::<TruthMsg>() == 16 + 112 + 48);
const _: () = assert!(core::mem::size_of::<PlantEndMsg>() == 8 + 8 + 8 + 72 + 8 + 112 + 24 + 8);
const _: () = assert!(core::mem::size_of::<AckMsg>() == 16);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::Sensor;

    fn frame() -> SensorFrame {
        let t = TimeNs(1_234_000_000);
        SensorFrame {
            time: t,
            imu: Sample {
                present: true,
                time: t,
                value: ImuSample { delta_theta_body_rad: [1e-5, -2e-5, 3e-7], delta_v_body_m_s: [0.01, 0.0, -0.03] },
            },
            star_tracker: Sample { present: true, time: t, value: [0.1, 0.2, 0.3, 0.927_361_8] },
            altimeter_m: Sample { present: false, time: TimeNs(0), value: 0.0 },
            trn_body_m: Sample { present: true, time: t, value: [f64::NAN, 1.0, 2.0] },
            velocimeter_body_m_s: Sample { present: true, time: TimeNs(5), value: [-1.0, 0.5, 1e300] },
        }
    }

    #[test]
    fn sensor_frame_round_trips_bit_for_bit_and_passes_non_finite_values_through() {
        let f = frame();
        let w = SensorFrameMsg::encode(7, &f);
        assert_eq!(w.frame, 7);
        let back = w.decode().unwrap();
        // NaN != NaN: compare the bits of every value.
        let again = SensorFrameMsg::encode(7, &back);
        let bits = |m: &SensorFrameMsg| {
            let mut v: heapless::Vec<u64, 17> = heapless::Vec::new();
            for x in m.imu.value.iter().chain(&m.star_tracker.value).chain(&m.altimeter.value).chain(&m.trn.value) {
                let _ = v.push(x.to_bits());
            }
            for x in &m.velocimeter.value {
                let _ = v.push(x.to_bits());
            }
            v
        };
        assert_eq!(bits(&again), bits(&w));
        assert_eq!((again.imu.present, again.altimeter.present, again.velocimeter.time_ns), (1, 0, 5));
        assert!(back.trn_body_m.value[0].is_nan());
        assert_eq!(back.velocimeter_body_m_s, f.velocimeter_body_m_s);
    }

    #[test]
    fn bad_flags_and_reserved_words_are_refused_with_the_field() {
        let mut w = SensorFrameMsg::encode(1, &frame());
        w.imu.present = 7;
        assert_eq!(w.decode(), Err(WireError::Flag { field: "imu", value: 7 }));
        let mut w = SensorFrameMsg::encode(1, &frame());
        w.trn.reserved = 1;
        assert_eq!(w.decode(), Err(WireError::Reserved { field: "trn" }));
    }

    #[test]
    fn commands_must_be_finite_with_a_known_phase() {
        let c = ActuatorCmd {
            time: TimeNs(20_000_000),
            thrust_accel_body_m_s2: [0.0, 0.0, 2.5],
            torque_body_n_m: [1.0, -1.0, 0.0],
            phase: Phase::Approach,
        };
        let w = ActuatorCmdMsg::encode(3, &c, false, 1000);
        assert_eq!(w.decode(), Ok(c));
        assert!(!w.held());
        let mut bad = w;
        bad.torque_body_n_m[1] = f64::INFINITY;
        assert_eq!(bad.decode(), Err(WireError::NonFinite { field: "torque_body_n_m" }));
        let mut bad = w;
        bad.phase = 6;
        assert_eq!(bad.decode(), Err(WireError::Phase { value: 6 }));
        let mut bad = w;
        bad.flags = 2;
        assert_eq!(bad.decode(), Err(WireError::Flag { field: "flags", value: 2 }));
    }

    #[test]
    fn telemetry_round_trips() {
        let mut counters = [SensorCounters::default(); 5];
        counters[Sensor::Trn as usize] = SensorCounters {
            accepted: 3,
            rejected_invalid: 1,
            rejected_time: 2,
            rejected_gate: 4,
            silences: 5,
            unused_ambiguous: 6,
        };
        let mut residuals = [Residual::default(); 5];
        residuals[Sensor::Altimeter as usize] =
            Residual { time: TimeNs(9), value: [0.5, 0.0, 0.0], nis: 0.25, dim: 1, accepted: true };
        let mut cov_diag = [0.0; NAV_STATES];
        for (i, c) in cov_diag.iter_mut().enumerate() {
            *c = i as f64 * 0.5;
        }
        let t = Telemetry {
            time: TimeNs(40_000_000),
            phase: Phase::Braking,
            t_pdi: TimeNs(u64::MAX),
            nav: NavState { r_mci_m: [1.0, 2.0, 3.0], q_body_to_mci: [0.0, 0.0, 0.0, 1.0], ..NavState::default() },
            dv_estimate_m_s: 12.5,
            cov_diag,
            cov_pos_vel_att: [[0.125; 9]; 9],
            counters,
            residuals,
            frames_rejected_time: 1,
            frames_missed: 2,
            covariance_faults: 3,
            guidance_rejects: 4,
        };
        let w = TelemetryMsg::encode(2, &t, false);
        assert_eq!(w.decode(), Ok(t));
        let mut bad = w;
        bad.residuals[1].accepted = 2;
        assert_eq!(bad.decode(), Err(WireError::Flag { field: "residuals.accepted", value: 2 }));
    }
}
