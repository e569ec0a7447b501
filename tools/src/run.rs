//! One dispersed closed-loop run in process: the plant (every error source, seeded) and the
//! flight-software partition (navigation → guidance → steering), one minor frame at a time.

use crate::closed_loop::height_above_site;
use anyhow::{Result, bail};
use fsw::partition::{Partition, PartitionConfig};
use interfaces::Vec3;
use interfaces::msgs::{Phase, SensorCounters, SensorFrame, Telemetry};
use interfaces::scenario::Scenario;
use serde::{Deserialize, Serialize};
use sim::plant::Plant;

pub use covariance::initial_estimate;

/// Per-frame record kept by a run (enough for statistics and plots).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameRecord {
    /// Time \[s\].
    pub t_s: f64,
    /// Phase.
    pub phase: Phase,
    /// Truth position, MCI \[m\].
    pub r_true: Vec3,
    /// Truth velocity, MCI \[m/s\].
    pub v_true: Vec3,
    /// Estimated position, MCI \[m\].
    pub r_est: Vec3,
    /// Estimated velocity, MCI \[m/s\].
    pub v_est: Vec3,
    /// Covariance diagonal of position and velocity.
    pub pos_vel_var: [f64; 6],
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
    pub touchdown_position_lf_m: [f64; 3],
    /// Horizontal miss \[m\].
    pub touchdown_miss_m: f64,
    /// Surface-relative velocity at touchdown, landing frame \[m/s\].
    pub touchdown_velocity_lf_m_s: [f64; 3],
    /// Horizontal speed at touchdown \[m/s\].
    pub touchdown_horizontal_speed_m_s: f64,
    /// Navigation error at touchdown, estimate minus truth, of the position relative to the site
    /// (landing frame) \[m\].
    pub nav_error_relative_position_lf_m: [f64; 3],
    /// Navigation error of the velocity at touchdown, landing frame \[m/s\].
    pub nav_error_velocity_lf_m_s: [f64; 3],
    /// Navigation attitude error at touchdown \[arcsec\].
    pub nav_error_attitude_arcsec: f64,
    /// True ΔV from PDI to touchdown \[m/s\].
    pub dv_true_m_s: f64,
    /// Estimated ΔV \[m/s\].
    pub dv_estimated_m_s: f64,
    /// Per-sensor counters (imu, star_tracker, altimeter, trn, velocimeter).
    pub counters: Vec<(String, SensorCounters)>,
    /// Frames refused for time, frames missed, covariance faults, guidance rejects.
    pub frame_health: [u32; 4],
    /// Whether every truth and estimate value stayed finite.
    pub all_finite: bool,
}

/// The full navigation picture at one instant (taken on the statistics grid and at events).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavSample {
    /// Time \[s\].
    pub t_s: f64,
    /// Phase.
    pub phase: Phase,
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
    /// Per-frame record.
    pub frames: Vec<FrameRecord>,
    /// Navigation samples every [`SAMPLE_EVERY_S`] and at PDI, start of terminal descent and
    /// touchdown (flagged by `events`).
    pub samples: Vec<NavSample>,
    /// Indices into `samples` of PDI, start of terminal descent and touchdown.
    pub events: [Option<usize>; 3],
    /// Every measurement's NIS.
    pub nis: Vec<NisSample>,
    /// Telemetry of the last frame.
    pub last_telemetry: Telemetry,
}

/// Spacing of the navigation samples \[s\] (the statistics grid).
pub const SAMPLE_EVERY_S: f64 = 10.0;

/// Flies run `run` of the campaign seeded `seed`. `inject` may alter each sensor frame before the
/// flight software sees it (fault tests).
pub fn run_dispersed(s: &Scenario, seed: u64, run: u64, inject: &mut dyn FnMut(&mut SensorFrame)) -> Result<RunResult> {
    let cfg = PartitionConfig::from_scenario(s);
    if cfg.gnc.needs_reference() {
        bail!("PD guidance in a dispersed run needs the onboard reference; not supported by `lander run` yet");
    }
    let mut plant = Plant::new(s, seed, run, true);
    let Some(mut fsw) = Partition::new(cfg, initial_estimate(s), None) else {
        bail!("flight software refused its configuration")
    };
    let frame_s = plant.frame_s();
    let max_frames = (s.time.max_flight_time_s / frame_s).ceil() as u64;
    let mut frames = Vec::with_capacity(max_frames.min(1 << 20) as usize);
    let mut all_finite = true;
    let mut last_tel = None;
    let mut touchdown = None;
    let mut samples = Vec::new();
    let mut events = [None; 3];
    let mut nis = Vec::new();
    let mut last_phase = Phase::Coast;
    let every = (SAMPLE_EVERY_S / frame_s).round() as u64;
    for k in 0..max_frames {
        let mut sf = plant.sensor_frame();
        inject(&mut sf);
        let out = fsw.step(&sf);
        let tel = out.telemetry;
        let x = *plant.truth();
        let r_est = Vec3::from(tel.nav.r_mci_m);
        let v_est = Vec3::from(tel.nav.v_mci_m_s);
        all_finite &=
            x.r_mci.iter().chain(x.v_mci.iter()).chain(r_est.iter()).chain(v_est.iter()).all(|c| c.is_finite())
                && tel.cov_diag.iter().all(|c| c.is_finite());
        let d = &tel.cov_diag;
        frames.push(FrameRecord {
            t_s: plant.time().as_secs_f64(),
            phase: tel.phase,
            r_true: x.r_mci,
            v_true: x.v_mci,
            r_est,
            v_est,
            pos_vel_var: [d[3], d[4], d[5], d[6], d[7], d[8]],
        });
        for (i, res) in tel.residuals.iter().enumerate() {
            if res.dim > 0 && res.time == tel.time && i > 0 {
                nis.push(NisSample {
                    sensor: interfaces::msgs::Sensor::ALL[i],
                    t_s: res.time.as_secs_f64(),
                    nis: res.nis,
                    dim: res.dim,
                    accepted: res.accepted,
                });
            }
        }
        let sample = NavSample {
            t_s: plant.time().as_secs_f64(),
            phase: tel.phase,
            r_true: x.r_mci,
            v_true: x.v_mci,
            q_true: x.q_body_to_mci,
            site_true: plant.site_mci(),
            r_est,
            v_est,
            q_est: interfaces::conventions::from_thesis(tel.nav.q_body_to_mci),
            site_est: Vec3::from(tel.nav.r_site_mci_m),
            cov: tel.cov_pos_vel_att,
            dv_true: x.dv_m_s,
        };
        let event = match (last_phase, tel.phase) {
            (Phase::Coast, Phase::Braking) => Some(0),
            (Phase::Approach, Phase::TerminalDescent) => Some(1),
            _ => None,
        };
        last_phase = tel.phase;
        if let Some(e) = event {
            events[e] = Some(samples.len());
            samples.push(sample);
        } else if k.is_multiple_of(every) {
            samples.push(sample);
        }
        let site0 = plant.site_mci();
        let h0 = height_above_site(&x.r_mci, &site0);
        let t0 = plant.time().as_secs_f64();
        let powered = !matches!(tel.phase, Phase::Coast);
        plant.step(&out.cmd);
        last_tel = Some(tel);
        let x1 = *plant.truth();
        let site1 = plant.site_mci();
        let h1 = height_above_site(&x1.r_mci, &site1);
        if powered && h0 > 0.0 && h1 <= 0.0 {
            events[2] = Some(samples.len());
            samples.push(sample);
            let f = h0 / (h0 - h1);
            touchdown = Some((
                t0 + f * frame_s,
                x.r_mci + (x1.r_mci - x.r_mci) * f,
                x.v_mci + (x1.v_mci - x.v_mci) * f,
                site0 + (site1 - site0) * f,
                x1.dv_m_s,
                tel,
            ));
            break;
        }
        if !all_finite {
            break;
        }
    }
    let Some(last_telemetry) = last_tel else { bail!("no frame was flown") };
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
        landed: touchdown.is_some(),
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
        all_finite,
    };
    if let Some((t, r, v, site, dv, tel)) = touchdown {
        let gcfg = fsw::config::GncConfig::from_scenario(s, false);
        let rot = interfaces::conventions::mcmf_to_mci(t, gcfg.initial_meridian_rad);
        let lf = plant_landing_frame(s, plant.site());
        let to_lf = |w: &Vec3| lf.transpose() * (rot.transpose() * w);
        let w = interfaces::conventions::omega_moon_mci();
        let pos = to_lf(&(r - site));
        let vel = to_lf(&(v - w.cross(&r)));
        let rel_est = Vec3::from(tel.nav.r_mci_m) - Vec3::from(tel.nav.r_site_mci_m);
        let nav_rel = to_lf(&(rel_est - (r - site)));
        let nav_vel = to_lf(&(Vec3::from(tel.nav.v_mci_m_s) - v));
        let q_est = interfaces::conventions::from_thesis(tel.nav.q_body_to_mci);
        let att = interfaces::conventions::attitude_error_body(&q_est, &plant.truth().q_body_to_mci).norm()
            / interfaces::constants::ARCSEC_RAD;
        summary.touchdown_time_s = t;
        summary.touchdown_position_lf_m = pos.into();
        summary.touchdown_miss_m = pos.xy().norm();
        summary.touchdown_velocity_lf_m_s = vel.into();
        summary.touchdown_horizontal_speed_m_s = vel.xy().norm();
        summary.nav_error_relative_position_lf_m = nav_rel.into();
        summary.nav_error_velocity_lf_m_s = nav_vel.into();
        summary.nav_error_attitude_arcsec = att;
        summary.dv_true_m_s = dv;
    }
    Ok(RunResult { summary, frames, samples, events, nis, last_telemetry })
}

/// Landing frame at the true site (the one touchdown errors are measured in).
fn plant_landing_frame(s: &Scenario, site: &sim::site::Site) -> interfaces::Mat3 {
    interfaces::conventions::LandingFrame::new(&site.r_mcmf, s.site.approach_azimuth_deg.to_radians()).lf_to_mcmf
}
