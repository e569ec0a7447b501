//! One dispersed closed-loop run in process: the plant (every error source, seeded) and the
//! flight-software partition (navigation → guidance → steering), one minor frame at a time.

use crate::verdict::{Verdict, judge};
use crate::{contact, flight_software};
use anyhow::{Result, bail};
use interfaces::Vec3;
use interfaces::conventions::TimeNs;
use interfaces::conventions::height_above_site;
use interfaces::msgs::{ActuatorCmd, Phase, PhaseCode, SensorCounters, SensorFrame, Telemetry};
use interfaces::scenario::Scenario;
use interfaces::wire::EndReason;
use serde::{Deserialize, Serialize};
use sim::dynamics::TruthState;
use sim::plant::Plant;

/// [`RunSummary::frame_health`] as a labelled object in human-readable formats.
mod frame_health_names {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    struct Named {
        frames_rejected_time: u32,
        frames_missed: u32,
        covariance_faults: u32,
        guidance_rejects: u32,
    }

    pub fn serialize<S: Serializer>(v: &[u32; 4], s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            Named { frames_rejected_time: v[0], frames_missed: v[1], covariance_faults: v[2], guidance_rejects: v[3] }
                .serialize(s)
        } else {
            v.serialize(s)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[u32; 4], D::Error> {
        if d.is_human_readable() {
            let n = Named::deserialize(d)?;
            Ok([n.frames_rejected_time, n.frames_missed, n.covariance_faults, n.guidance_rejects])
        } else {
            <[u32; 4]>::deserialize(d)
        }
    }
}

/// Summary of a dispersed run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Campaign seed.
    pub seed: u64,
    /// Run index.
    pub run: u64,
    /// Whether the vehicle reached the surface.
    pub landed: bool,
    /// Touchdown time \[s\].
    pub touchdown_time_s: f64,
    /// PDI time \[s\].
    pub pdi_time_s: f64,
    /// Touchdown position relative to the true site, landing frame \[m\].
    #[serde(with = "crate::labels::lf_m")]
    pub touchdown_position_lf_m: [f64; 3],
    /// Horizontal miss \[m\].
    pub touchdown_miss_m: f64,
    /// Surface-relative velocity at touchdown, landing frame \[m/s\].
    #[serde(with = "crate::labels::lf_m_s")]
    pub touchdown_velocity_lf_m_s: [f64; 3],
    /// Horizontal speed at touchdown \[m/s\].
    pub touchdown_horizontal_speed_m_s: f64,
    /// Navigation error at touchdown, estimate minus truth, of the position relative to the site
    /// (landing frame) \[m\].
    #[serde(with = "crate::labels::lf_m")]
    pub nav_error_relative_position_lf_m: [f64; 3],
    /// Navigation error of the velocity at touchdown, landing frame \[m/s\].
    #[serde(with = "crate::labels::lf_m_s")]
    pub nav_error_velocity_lf_m_s: [f64; 3],
    /// Navigation attitude error at touchdown \[arcsec\].
    pub nav_error_attitude_arcsec: f64,
    /// True ΔV from PDI to touchdown \[m/s\].
    pub dv_true_m_s: f64,
    /// Estimated ΔV \[m/s\].
    pub dv_estimated_m_s: f64,
    /// Per-sensor counters (imu, star_tracker, altimeter, trn, velocimeter, hda); in JSON an
    /// object keyed by sensor.
    #[serde(with = "crate::labels::named")]
    pub counters: Vec<(String, SensorCounters)>,
    /// Frames refused for time, frames missed, covariance faults, guidance rejects; in JSON an
    /// object with those names.
    #[serde(with = "frame_health_names")]
    pub frame_health: [u32; 4],
    /// Times the flight software re-synchronised to a frame source whose clock moved.
    pub time_resyncs: u32,
    /// Whether every truth and estimate value stayed finite.
    pub all_finite: bool,
    /// Angle between the engine axis and the local vertical at contact \[deg\].
    pub touchdown_tilt_deg: f64,
    /// How the run ended ([`EndReason::name`]).
    pub end: String,
    /// Time of the last frame flown \[s\].
    pub end_time_s: f64,
    /// Phase at the last frame flown.
    pub end_phase: String,
    /// Altitude above the mean lunar sphere at the last frame flown \[m\].
    pub end_altitude_m: f64,
    /// Great-circle range to the true site at the last frame flown \[m\].
    pub end_range_m: f64,
    /// The run judged against the scenario's `[verdict]` limits.
    pub verdict: Verdict,
}

/// The full navigation picture at one instant (taken on the statistics grid and at events).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavSample {
    /// Time \[s\].
    pub t_s: f64,
    /// Phase.
    pub phase: PhaseCode,
    /// Truth position, velocity (MCI) and attitude.
    pub r_true: Vec3,
    /// Truth velocity, MCI \[m/s\].
    pub v_true: Vec3,
    /// Truth attitude.
    pub q_true: interfaces::Quat,
    /// Truth site, MCI \[m\].
    pub site_true: Vec3,
    /// Estimated position, MCI \[m\].
    pub r_est: Vec3,
    /// Estimated velocity, MCI \[m/s\].
    pub v_est: Vec3,
    /// Estimated attitude.
    pub q_est: interfaces::Quat,
    /// Estimated site, MCI \[m\].
    pub site_est: Vec3,
    /// Filter covariance of position, velocity, attitude error.
    pub cov: [[f64; 9]; 9],
    /// True ΔV \[m/s\].
    pub dv_true: f64,
}

/// One measurement's normalized innovation squared.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NisSample {
    /// Sensor.
    pub sensor: interfaces::msgs::Sensor,
    /// Time \[s\].
    pub t_s: f64,
    /// NIS.
    pub nis: f64,
    /// Dimension.
    pub dim: u8,
    /// Accepted by the gate.
    pub accepted: bool,
}

/// A run's summary, its per-frame record, and the last telemetry.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// Summary.
    pub summary: RunSummary,
    /// Frames flown.
    pub frames: u64,
    /// [`digest_frame`] over every frame's truth and estimate (position, velocity) and position
    /// and velocity variances, in order: two runs with the same digest flew the same trajectory
    /// and estimate bit for bit (to the strength of a 64-bit hash).
    pub trajectory_digest: u64,
    /// Navigation samples every [`SAMPLE_EVERY_S`] and at the events (flagged by `events`).
    pub samples: Vec<NavSample>,
    /// Indices into `samples` of the events, indexed by [`EVENT_PDI`], [`EVENT_TERMINAL`],
    /// [`EVENT_TOUCHDOWN`] and [`EVENT_AFTER_PDI`].
    pub events: [Option<usize>; 4],
    /// Every measurement's NIS.
    pub nis: Vec<NisSample>,
    /// Telemetry of the last frame.
    pub last_telemetry: Telemetry,
    /// [`digest_command`] over every command, in order.
    pub commands_digest: u64,
    /// Truth after the last command.
    pub final_truth: TruthState,
    /// Why the run ended.
    pub end_reason: EndReason,
}

/// Spacing of the navigation samples \[s\] (the statistics grid).
pub const SAMPLE_EVERY_S: f64 = 10.0;

/// [`RunResult::events`]: PDI (the frame the flight software entered braking).
pub const EVENT_PDI: usize = 0;
/// [`RunResult::events`]: start of terminal descent.
pub const EVENT_TERMINAL: usize = 1;
/// [`RunResult::events`]: the touchdown frame.
pub const EVENT_TOUCHDOWN: usize = 2;
/// [`RunResult::events`]: the frame [`RunRecord::sample_after_pdi`] frames after the run's own
/// PDI (a campaign names the frames from the reference's PDI to the start of its final descent,
/// so that every run is sampled where LinCov's event of that name is: LinCov's dispersions after
/// PDI are those of runs that began at their own PDI times).
pub const EVENT_AFTER_PDI: usize = 3;

/// The truth at one frame, before that frame's command applies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameTruth {
    /// Frame index k.
    pub k: u64,
    /// Frame time.
    pub time: TimeNs,
    /// Truth state.
    pub x: TruthState,
    /// True site, MCI \[m\].
    pub site_mci: Vec3,
    /// True thrust acceleration applied over the previous frame, body \[m/s²\].
    pub thrust_body: Vec3,
}

/// Touchdown, interpolated to the instant the height above the true site crossed zero.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Touchdown {
    /// Time \[s\].
    pub t_s: f64,
    /// Position, MCI \[m\].
    pub r_mci: Vec3,
    /// Velocity, MCI \[m/s\].
    pub v_mci: Vec3,
    /// True site, MCI \[m\].
    pub site_mci: Vec3,
    /// ΔV spent by the end of the touchdown frame \[m/s\].
    pub dv_m_s: f64,
}

/// How the plant side of a run ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantEnd {
    /// Frames flown.
    pub frames: u64,
    /// Why it ended.
    pub reason: EndReason,
    /// Touchdown, when reached.
    pub touchdown: Option<Touchdown>,
    /// Truth after the last command.
    pub final_x: TruthState,
    /// True site, MCMF \[m\].
    pub site_mcmf: Vec3,
}

/// Whether one frame's truth and estimate are finite (a run stops at the first frame where not).
pub fn frame_finite(x: &TruthState, tel: &Telemetry) -> bool {
    // Branch-free over plain slices (it runs twice a frame).
    !(any_non_finite(x.r_mci.as_slice())
        | any_non_finite(x.v_mci.as_slice())
        | any_non_finite(&tel.nav.r_mci_m)
        | any_non_finite(&tel.nav.v_mci_m_s)
        | any_non_finite(&tel.cov_diag))
}

/// Whether any entry is NaN or infinite: its exponent bits all ones. An OR over the entries'
/// flags, without an early exit, so that it vectorizes.
fn any_non_finite(v: &[f64]) -> bool {
    const EXP: u64 = 0x7ff0_0000_0000_0000;
    v.iter().fold(0u64, |acc, c| acc | u64::from(c.to_bits() & EXP == EXP)) != 0
}

/// The plant side of the frame loop: sensor frames out, commands in, touchdown detection and the
/// stopping rule. The in-process loop and the SIL plant process both drive the plant only through
/// this, so the two make the same calls in the same order.
#[derive(Debug)]
pub struct PlantLoop {
    plant: Plant,
    frame_s: f64,
    max_frames: u64,
    k: u64,
    touchdown: Option<Touchdown>,
}

impl PlantLoop {
    /// The dispersed plant of run `run` of the campaign seeded `seed`; at most `frame_limit`
    /// frames (and never more than `time.max_flight_time_s`).
    pub fn new(s: &Scenario, seed: u64, run: u64, frame_limit: Option<u64>) -> PlantLoop {
        PlantLoop::with_plant(s, Plant::new(s, seed, run, true), frame_limit)
    }

    /// The noise-free plant of the reference: every error and noise off, the nominal initial
    /// state and site (LinCov linearizes along it).
    pub fn noise_free(s: &Scenario) -> PlantLoop {
        PlantLoop::with_plant(s, Plant::new(s, 0, 0, false), None)
    }

    fn with_plant(s: &Scenario, plant: Plant, frame_limit: Option<u64>) -> PlantLoop {
        let frame_s = plant.frame_s();
        let max_frames = (s.time.max_flight_time_s / frame_s).ceil() as u64;
        let max_frames = frame_limit.map_or(max_frames, |n| n.min(max_frames));
        PlantLoop { plant, frame_s, max_frames, k: 0, touchdown: None }
    }

    /// The plant (its truth, sites and sensor models as they stand).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Minor frame \[s\].
    pub fn frame_s(&self) -> f64 {
        self.frame_s
    }

    /// Most frames this run may fly.
    pub fn max_frames(&self) -> u64 {
        self.max_frames
    }

    /// Frames still to fly before the frame limit.
    pub fn frames_left(&self) -> u64 {
        self.max_frames.saturating_sub(self.k)
    }

    /// The sensor frame of the next frame and the truth it was taken from; `None` once the frame
    /// limit is reached.
    pub fn next_frame(&mut self) -> Option<(SensorFrame, FrameTruth)> {
        if self.k >= self.max_frames {
            return None;
        }
        let sf = self.plant.sensor_frame();
        let truth = FrameTruth {
            k: self.k,
            time: self.plant.time(),
            x: *self.plant.truth(),
            site_mci: self.plant.site_mci(),
            thrust_body: self.plant.last_thrust_body(),
        };
        Some((sf, truth))
    }

    /// Applies `cmd`, the flight software's answer to the frame of `truth` (whose telemetry is
    /// `tel`), over one frame. Returns why the run ends, if it does: touchdown (the height above
    /// the true site crossed zero in powered flight) or a non-finite truth or estimate.
    pub fn apply(&mut self, truth: &FrameTruth, cmd: &ActuatorCmd, tel: &Telemetry) -> Option<EndReason> {
        let x = truth.x;
        let site0 = truth.site_mci;
        let h0 = height_above_site(&x.r_mci, &site0);
        let t0 = truth.time.as_secs_f64();
        let powered = tel.phase != Phase::Coast;
        let finite = frame_finite(&x, tel);
        self.plant.step(cmd);
        self.k += 1;
        let x1 = *self.plant.truth();
        let site1 = self.plant.site_mci();
        let h1 = height_above_site(&x1.r_mci, &site1);
        if powered && contact(h0, h1) {
            let f = h0 / (h0 - h1);
            self.touchdown = Some(Touchdown {
                t_s: t0 + f * self.frame_s,
                r_mci: x.r_mci + (x1.r_mci - x.r_mci) * f,
                v_mci: x.v_mci + (x1.v_mci - x.v_mci) * f,
                site_mci: site0 + (site1 - site0) * f,
                dv_m_s: x1.dv_m_s,
            });
            return Some(EndReason::Touchdown);
        }
        if !finite {
            return Some(EndReason::NonFinite);
        }
        None
    }

    /// The end of the run, for `reason`.
    pub fn end(&self, reason: EndReason) -> PlantEnd {
        PlantEnd {
            frames: self.k,
            reason,
            touchdown: self.touchdown,
            final_x: *self.plant.truth(),
            site_mcmf: self.plant.site().r_mcmf,
        }
    }
}

/// One 64-bit word into a running digest: FNV-1a's multiply applied word-wise, with a shift-xor
/// so that high bits reach the low ones (equality, not security, is what the digests are for).
fn eat_word(h: u64, word: u64) -> u64 {
    let h = (h ^ word).wrapping_mul(0x0000_0100_0000_01b3);
    h ^ (h >> 29)
}

/// A digest over every bit of a command: time, thrust, torque, phase. Two runs with the same
/// digest over the same number of frames issued the same commands bit for bit (to the strength of
/// a 64-bit hash; the SIL tests also compare the recorded commands one by one).
pub fn digest_command(h: u64, c: &ActuatorCmd) -> u64 {
    let mut h = eat_word(h, c.time.0);
    for v in c.thrust_accel_body_m_s2.iter().chain(c.torque_body_n_m.iter()) {
        h = eat_word(h, v.to_bits());
    }
    eat_word(h, u64::from(c.phase.0))
}

/// The same digest over one frame's truth and estimate (position and velocity, MCI) and the
/// position and velocity variances.
pub fn digest_frame(h: u64, truth: &TruthState, tel: &Telemetry) -> u64 {
    let mut h = h;
    // The words in order, slice by slice (a nested chain of iterators cost more than the hash).
    let parts: [&[f64]; 5] =
        [truth.r_mci.as_slice(), truth.v_mci.as_slice(), &tel.nav.r_mci_m, &tel.nav.v_mci_m_s, &tel.cov_diag[3..9]];
    for part in parts {
        for &x in part {
            h = eat_word(h, x.to_bits());
        }
    }
    h
}

/// Initial value of [`digest_command`] and [`digest_frame`] (the FNV-1a offset basis).
pub const DIGEST_START: u64 = 0xcbf2_9ce4_8422_2325;

/// The navigation sample of one frame.
fn nav_sample(truth: &FrameTruth, tel: &Telemetry) -> NavSample {
    let x = &truth.x;
    NavSample {
        t_s: truth.time.as_secs_f64(),
        phase: tel.phase,
        r_true: x.r_mci,
        v_true: x.v_mci,
        q_true: x.q_body_to_mci,
        site_true: truth.site_mci,
        r_est: Vec3::from(tel.nav.r_mci_m),
        v_est: Vec3::from(tel.nav.v_mci_m_s),
        q_est: interfaces::conventions::from_thesis(tel.nav.q_body_to_mci),
        site_est: Vec3::from(tel.nav.r_site_mci_m),
        cov: tel.cov_pos_vel_att,
        dv_true: x.dv_m_s,
    }
}

/// The analysis side of the frame loop: what a run keeps of each frame (records, statistics grid,
/// events, NIS, command digest) and the summary at the end. It sees the truth and the telemetry;
/// the in-process loop and the SIL checker both feed it the same frames.
#[derive(Debug)]
pub struct RunRecord {
    every: u64,
    frames: u64,
    trajectory_digest: u64,
    samples: Vec<NavSample>,
    events: [Option<usize>; 4],
    after_pdi: Option<u64>,
    pdi_frame: u64,
    nis: Vec<NisSample>,
    all_finite: bool,
    last_phase: PhaseCode,
    digest: u64,
}

impl RunRecord {
    /// An empty record for frames of `frame_s` seconds.
    pub fn new(frame_s: f64) -> RunRecord {
        RunRecord {
            every: (SAMPLE_EVERY_S / frame_s).round() as u64,
            frames: 0,
            trajectory_digest: DIGEST_START,
            samples: Vec::new(),
            events: [None; 4],
            after_pdi: None,
            pdi_frame: 0,
            nis: Vec::new(),
            all_finite: true,
            last_phase: PhaseCode::of(Phase::Coast),
            digest: DIGEST_START,
        }
    }

    /// Also takes a sample `frames` frames after PDI ([`EVENT_AFTER_PDI`]).
    #[must_use]
    pub fn sample_after_pdi(mut self, frames: Option<u64>) -> RunRecord {
        self.after_pdi = frames;
        self
    }

    /// Frames observed so far.
    pub fn len(&self) -> usize {
        self.frames as usize
    }

    /// Whether no frame was observed.
    pub fn is_empty(&self) -> bool {
        self.frames == 0
    }

    /// Takes one frame: its truth, the flight software's telemetry and command.
    pub fn observe(&mut self, truth: &FrameTruth, tel: &Telemetry, cmd: &ActuatorCmd) {
        self.all_finite &= frame_finite(&truth.x, tel);
        self.frames += 1;
        self.trajectory_digest = digest_frame(self.trajectory_digest, &truth.x, tel);
        for (i, res) in tel.residuals.iter().enumerate() {
            if res.dim > 0 && res.time == tel.time && i > 0 {
                self.nis.push(NisSample {
                    sensor: interfaces::msgs::Sensor::ALL[i],
                    t_s: res.time.as_secs_f64(),
                    nis: res.nis,
                    dim: res.dim.min(3) as u8,
                    accepted: res.is_accepted(),
                });
            }
        }
        let mut on_event = false;
        let phase_event = if self.last_phase == Phase::Coast && tel.phase == Phase::Braking {
            Some(EVENT_PDI)
        } else if self.last_phase == Phase::Approach && tel.phase == Phase::TerminalDescent {
            Some(EVENT_TERMINAL)
        } else {
            None
        };
        let pdi_frame = self.events[EVENT_PDI].map(|_| self.pdi_frame);
        let at_frame = (pdi_frame.zip(self.after_pdi).map(|(p, d)| p.saturating_add(d)) == Some(truth.k))
            .then_some(EVENT_AFTER_PDI);
        self.last_phase = tel.phase;
        // An event takes the sample it is on (one sample for two events on the same frame).
        for e in [phase_event, at_frame].into_iter().flatten() {
            if e == EVENT_PDI {
                self.pdi_frame = truth.k;
            }
            self.events[e] = Some(self.samples.len() - usize::from(on_event));
            if !on_event {
                self.samples.push(nav_sample(truth, tel));
            }
            on_event = true;
        }
        if !on_event && truth.k.is_multiple_of(self.every) {
            self.samples.push(nav_sample(truth, tel));
        }
        self.digest = digest_command(self.digest, cmd);
    }

    /// The run's result, given how the plant side ended and the last frame observed (its truth
    /// and telemetry: the caller keeps them, so that the frame loop copies nothing per frame).
    pub fn finish(
        mut self,
        s: &Scenario,
        seed: u64,
        run: u64,
        end: &PlantEnd,
        last: Option<(&FrameTruth, &Telemetry)>,
    ) -> Result<RunResult> {
        let Some((last_truth, last_telemetry)) = last.filter(|_| self.frames > 0) else { bail!("no frame was flown") };
        let last_sample = nav_sample(last_truth, last_telemetry);
        if end.touchdown.is_some() {
            self.events[EVENT_TOUCHDOWN] = Some(self.samples.len());
            self.samples.push(last_sample);
        }
        let pdi = if last_telemetry.t_pdi.0 == u64::MAX { f64::NAN } else { last_telemetry.t_pdi.as_secs_f64() };
        let names = interfaces::msgs::Sensor::ALL.iter().map(|s| s.name().to_owned());
        let counters = names.zip(last_telemetry.counters.iter().copied()).collect();
        let frame_health = [
            last_telemetry.frames_rejected_time,
            last_telemetry.frames_missed,
            last_telemetry.covariance_faults,
            last_telemetry.guidance_rejects,
        ];
        let mut summary = RunSummary {
            seed,
            run,
            landed: end.touchdown.is_some(),
            touchdown_time_s: f64::NAN,
            pdi_time_s: pdi,
            touchdown_position_lf_m: [f64::NAN; 3],
            touchdown_miss_m: f64::NAN,
            touchdown_velocity_lf_m_s: [f64::NAN; 3],
            touchdown_horizontal_speed_m_s: f64::NAN,
            nav_error_relative_position_lf_m: [f64::NAN; 3],
            nav_error_velocity_lf_m_s: [f64::NAN; 3],
            nav_error_attitude_arcsec: f64::NAN,
            dv_true_m_s: f64::NAN,
            dv_estimated_m_s: last_telemetry.dv_estimate_m_s,
            counters,
            frame_health,
            time_resyncs: last_telemetry.time_resyncs,
            all_finite: self.all_finite,
            touchdown_tilt_deg: f64::NAN,
            end: end.reason.name().to_owned(),
            end_time_s: last_truth.time.as_secs_f64(),
            end_phase: last_telemetry.phase.name().to_owned(),
            end_altitude_m: last_truth.x.r_mci.norm() - interfaces::constants::R_MOON_M,
            end_range_m: interfaces::constants::R_MOON_M * last_truth.x.r_mci.angle(&last_truth.site_mci),
            verdict: Verdict { pass: false, exit_code: 0, failures: Vec::new() },
        };
        if let Some(td) = end.touchdown {
            let tel = last_telemetry;
            let (t, r, v, site) = (td.t_s, td.r_mci, td.v_mci, td.site_mci);
            let gcfg = fsw::config::GncConfig::from_scenario(s, false);
            let rot = interfaces::conventions::mcmf_to_mci(t, gcfg.initial_meridian_rad);
            let lf = landing_frame_at(s, &end.site_mcmf);
            let to_lf = |w: &Vec3| lf.transpose() * (rot.transpose() * w);
            let w = interfaces::conventions::omega_moon_mci();
            let pos = to_lf(&(r - site));
            let vel = to_lf(&(v - w.cross(&r)));
            let rel_est = Vec3::from(tel.nav.r_mci_m) - Vec3::from(tel.nav.r_site_mci_m);
            let nav_rel = to_lf(&(rel_est - (r - site)));
            let nav_vel = to_lf(&(Vec3::from(tel.nav.v_mci_m_s) - v));
            let q_est = interfaces::conventions::from_thesis(tel.nav.q_body_to_mci);
            let att = interfaces::conventions::attitude_error_body(&q_est, &end.final_x.q_body_to_mci).norm()
                / interfaces::constants::ARCSEC_RAD;
            summary.touchdown_time_s = t;
            summary.touchdown_position_lf_m = pos.into();
            summary.touchdown_miss_m = pos.xy().norm();
            summary.touchdown_velocity_lf_m_s = vel.into();
            summary.touchdown_horizontal_speed_m_s = vel.xy().norm();
            summary.nav_error_relative_position_lf_m = nav_rel.into();
            summary.nav_error_velocity_lf_m_s = nav_vel.into();
            summary.nav_error_attitude_arcsec = att;
            summary.dv_true_m_s = td.dv_m_s;
            let axis = end.final_x.q_body_to_mci * Vec3::from(s.vehicle.engine_axis_body);
            let cos_tilt = axis.normalize().dot(&r.normalize()).clamp(-1.0, 1.0);
            summary.touchdown_tilt_deg = cos_tilt.acos().to_degrees();
        }
        summary.verdict = judge(s, &summary);
        Ok(RunResult {
            summary,
            frames: self.frames,
            trajectory_digest: self.trajectory_digest,
            samples: self.samples,
            events: self.events,
            nis: self.nis,
            last_telemetry: *last_telemetry,
            commands_digest: self.digest,
            final_truth: end.final_x,
            end_reason: end.reason,
        })
    }
}

/// Flies run `run` of the campaign seeded `seed`. `inject` may alter each sensor frame before the
/// flight software sees it (fault tests).
pub fn run_dispersed(s: &Scenario, seed: u64, run: u64, inject: &mut dyn FnMut(&mut SensorFrame)) -> Result<RunResult> {
    run_dispersed_observed(s, seed, run, inject, &mut |_, _| {})
}

/// [`run_dispersed`] without faults, also sampled `k` frames after PDI
/// ([`RunRecord::sample_after_pdi`]).
pub fn run_dispersed_sampled(s: &Scenario, seed: u64, run: u64, k: Option<u64>) -> Result<RunResult> {
    run_loop(s, seed, run, &mut |_| {}, &mut |_, _| {}, k)
}

/// [`run_dispersed`], also handing every frame's (sensor frame as flown, command) to `observe`.
pub fn run_dispersed_observed(
    s: &Scenario,
    seed: u64,
    run: u64,
    inject: &mut dyn FnMut(&mut SensorFrame),
    observe: &mut dyn FnMut(&SensorFrame, &ActuatorCmd),
) -> Result<RunResult> {
    run_loop(s, seed, run, inject, observe, None)
}

fn run_loop(
    s: &Scenario,
    seed: u64,
    run: u64,
    inject: &mut dyn FnMut(&mut SensorFrame),
    observe: &mut dyn FnMut(&SensorFrame, &ActuatorCmd),
    after_pdi: Option<u64>,
) -> Result<RunResult> {
    let mut fsw = flight_software(s)?;
    let mut plant = PlantLoop::new(s, seed, run, None);
    let mut record = RunRecord::new(plant.frame_s()).sample_after_pdi(after_pdi);
    while let Some((mut sf, truth)) = plant.next_frame() {
        inject(&mut sf);
        let out = fsw.step(&sf);
        observe(&sf, &out.cmd);
        record.observe(&truth, &out.telemetry, &out.cmd);
        let end = plant.apply(&truth, &out.cmd, &out.telemetry);
        if end.is_some() || plant.frames_left() == 0 {
            let reason = end.unwrap_or(EndReason::FrameLimit);
            return record.finish(s, seed, run, &plant.end(reason), Some((&truth, &out.telemetry)));
        }
    }
    record.finish(s, seed, run, &plant.end(EndReason::FrameLimit), None)
}

/// Landing frame at the true site (the one touchdown errors are measured in).
fn landing_frame_at(s: &Scenario, site_mcmf: &Vec3) -> interfaces::Mat3 {
    interfaces::conventions::LandingFrame::new(site_mcmf, s.site.approach_azimuth_deg.to_radians()).lf_to_mcmf
}

#[cfg(test)]
mod tests {
    use super::any_non_finite;

    #[test]
    fn non_finite_entries_are_found_wherever_they_are() {
        let finite = [0.0, -0.0, f64::MIN_POSITIVE, 5e-324, f64::MAX, f64::MIN, 1.0, -3.5];
        assert!(!any_non_finite(&finite));
        assert!(!any_non_finite(&[]));
        for bad in [f64::NAN, -f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for at in 0..finite.len() {
                let mut v = finite;
                v[at] = bad;
                assert!(any_non_finite(&v), "{bad} at {at}");
            }
        }
    }
}
