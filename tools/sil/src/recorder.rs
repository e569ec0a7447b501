//! The recorder process (`lander-recorder`): takes every frame of a run (truth, sensor frame,
//! command, telemetry) and writes the MCAP recording described in [`super::recording`]. It runs
//! its own copy of the envelope check to plot the envelopes and log violations; the verdict that
//! counts is the checker's in `lander sil`, which does not depend on the recorder surviving.

use super::check::{AXES, Envelope, EnvelopeCheck, FrameError};
use super::consumer::{Consumer, FrameSet};
use super::recording::{self as rec, Discard, RecordingWriter};
use super::{Domain, LIVENESS_PERIOD, Peer, role};
use anyhow::{Context, Result};
use harness::closed_loop::{Trajectory, fly_reference};
use harness::run::FrameTruth;
use interfaces::constants::ARCSEC_RAD;
use interfaces::conventions::{LandingFrame, from_thesis, lvlh_to_mci, mcmf_to_mci};
use interfaces::msgs::{ActuatorCmd, Phase, Sensor, Telemetry};
use interfaces::scenario::Scenario;
use interfaces::wire::EndReason;
use interfaces::{Mat3, Quat, Vec3};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Plot and pose channels are written every this many frames (5 Hz at 50 Hz): the raw channels
/// keep every frame, the plots need no more and Foxglove draws them faster.
pub const PLOT_EVERY: u64 = 10;
/// Frames between two messages on `/nav/sensors` (1 Hz at 50 Hz).
pub const SENSORS_EVERY: u64 = 50;
/// A trajectory point every this many frames (1 s).
pub const TRACK_EVERY: u64 = 50;
/// The 3D scene is republished every this many frames (10 s).
pub const SCENE_EVERY: u64 = 500;
/// Points per line of the scene's whole-trajectory overview at most: each `/scene` message is
/// bounded (the overview, and the segment flown since the previous message at one point per
/// [`TRACK_EVERY`]), whatever the flight's length.
pub const SCENE_OVERVIEW_POINTS: usize = 128;

/// At most `max` of `points`, evenly strided, always the first and the last (`max` ≥ 2).
fn decimated<T: Clone>(points: &[T], max: usize) -> Vec<T> {
    if points.len() <= max {
        return points.to_vec();
    }
    let n = points.len() - 1;
    (0..max).map(|i| points[i * n / (max - 1)].clone()).collect()
}
/// Envelope violations written to the log at most (the summary counts them all).
pub const VIOLATIONS_LOGGED_MAX: u64 = 500;
/// The recording is flushed (chunk closed, file written) at least this often: what a killed
/// recorder loses is at most this much wall time of data (a few thousand frames at full speed).
pub const FLUSH_EVERY: std::time::Duration = std::time::Duration::from_millis(250);

/// Arguments of `lander-recorder`.
#[derive(clap::Args, Debug, Clone)]
pub struct RecorderArgs {
    #[command(flatten)]
    pub child: super::ChildArgs,
    /// Seed and run (recorded as metadata).
    #[command(flatten)]
    pub id: super::RunId,
    /// The recording to write (without it, with `--live`, the recording is kept nowhere).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Serve the run live to the Foxglove app on this `HOST:PORT` (see [`crate::live`]).
    #[arg(long)]
    pub live: Option<String>,
    /// With `--live`: hold the flight until a client has subscribed, for at most this long \[s\].
    #[arg(long, default_value_t = 0.0)]
    pub live_wait_s: f64,
    /// LinCov envelope (JSON) to plot and check against.
    #[arg(long)]
    pub envelope: Option<PathBuf>,
}

/// What the recorder reports at the end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecorderReport {
    /// Frames recorded.
    pub frames: u64,
    /// Sensor frames that did not decode (logged, not in the raw channel).
    pub frames_malformed: u64,
    /// Messages dropped for want of the rest of their frame.
    pub incomplete: u64,
    /// Envelope violations seen.
    pub violations: u64,
    /// How the recorder ended.
    pub end: String,
    /// The recording.
    pub path: String,
}

/// Maps MCI states into the site frame: the landing frame at the true site, fixed in MCMF.
#[derive(Clone, Copy, Debug)]
struct SiteFrame {
    lf_to_mcmf: Mat3,
    meridian_rad: f64,
}

impl SiteFrame {
    fn mci_to_site(&self, t_s: f64) -> Mat3 {
        self.lf_to_mcmf.transpose() * mcmf_to_mci(t_s, self.meridian_rad).transpose()
    }

    fn position(&self, t_s: f64, r: &Vec3, site: &Vec3) -> Vec3 {
        self.mci_to_site(t_s) * (r - site)
    }

    fn orientation(&self, t_s: f64, q_body_to_mci: &Quat) -> Quat {
        let m = self.mci_to_site(t_s) * q_body_to_mci.to_rotation_matrix().into_inner();
        Quat::from_matrix(&m)
    }
}

fn v3(v: &Vec3) -> Value {
    json!({"x": v.x, "y": v.y, "z": v.z})
}

fn lvlh3(a: &[f64]) -> Value {
    json!({"downrange": a[0], "crossrange": a[1], "up": a[2]})
}

fn axes(v: &[f64; 9], sign: f64) -> Value {
    let s = |i: usize| v[i] * sign;
    json!({
        "pos_m": lvlh3(&[s(0), s(1), s(2)]),
        "vel_m_s": lvlh3(&[s(3), s(4), s(5)]),
        "att_arcsec": {"x": s(6) / ARCSEC_RAD, "y": s(7) / ARCSEC_RAD, "z": s(8) / ARCSEC_RAD},
    })
}

/// Foxglove's well-known messages, from the Foxglove SDK (protobuf, the SDK's schemas).
mod fox {
    use super::{Quat, Vec3};
    pub use foxglove::messages::{
        ArrowPrimitive, Color, CubePrimitive, FrameTransform, LinePrimitive, Log, Point3, Pose, Quaternion,
        SceneEntity, SceneUpdate, SpherePrimitive, TextPrimitive, Timestamp, Vector3,
    };

    pub fn vector(v: &Vec3) -> Vector3 {
        Vector3 { x: v.x, y: v.y, z: v.z }
    }

    pub fn point(v: &Vec3) -> Point3 {
        Point3 { x: v.x, y: v.y, z: v.z }
    }

    pub fn quaternion(q: &Quat) -> Quaternion {
        Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }
    }

    pub fn pose(p: &Vec3, q: &Quat) -> Option<Pose> {
        Some(Pose { position: Some(vector(p)), orientation: Some(quaternion(q)) })
    }

    pub fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
        Some(Color { r, g, b, a })
    }

    /// The instant `unix_ns` (ns since 1970; past 2106 Foxglove's u32 seconds saturate).
    pub fn stamp(unix_ns: u64) -> Option<Timestamp> {
        let sec = u32::try_from(unix_ns / 1_000_000_000).unwrap_or(u32::MAX);
        Some(Timestamp::new(sec, (unix_ns % 1_000_000_000) as u32))
    }

    /// An entity of the scene, kept until replaced (lifetime zero).
    pub fn entity(unix_ns: u64, frame_id: &str, id: &str, frame_locked: bool) -> SceneEntity {
        SceneEntity {
            timestamp: stamp(unix_ns),
            frame_id: frame_id.to_owned(),
            id: id.to_owned(),
            frame_locked,
            ..Default::default()
        }
    }

    pub fn line(points: Vec<Point3>, color: Option<Color>) -> LinePrimitive {
        LinePrimitive {
            r#type: foxglove::messages::line_primitive::Type::LineStrip as i32,
            pose: pose(&Vec3::zeros(), &Quat::identity()),
            thickness: 3.0,
            scale_invariant: true,
            points,
            color,
            ..Default::default()
        }
    }

    /// The protobuf encoding of a message.
    pub fn encode<M: foxglove::Encode>(m: &M) -> Vec<u8> {
        let mut buf = Vec::with_capacity(m.encoded_len().unwrap_or(256));
        // Encoding into a growing Vec cannot run out of space.
        let _ = m.encode(&mut buf);
        buf
    }
}

fn log(level: u8, unix_ns: u64, message: &str) -> Vec<u8> {
    fox::encode(&fox::Log {
        timestamp: fox::stamp(unix_ns),
        level: i32::from(level),
        message: message.to_owned(),
        name: "lander".to_owned(),
        file: String::new(),
        line: 0,
    })
}

const INFO: u8 = 2;
const WARNING: u8 = 3;
const ERROR: u8 = 4;

/// The recorder's per-run state.
struct Recorder<W: Write + std::io::Seek> {
    out: RecordingWriter<W>,
    check: EnvelopeCheck,
    reference: Trajectory,
    gates: [f64; 5],
    engine_axis_body: Vec3,
    meridian_rad: f64,
    azimuth_rad: f64,
    site: Option<SiteFrame>,
    moon_radius_m: f64,
    track_true: Vec<fox::Point3>,
    track_est: Vec<fox::Point3>,
    /// Track points already sent in a segment.
    track_sent: usize,
    /// Segments sent.
    segments: u64,
    last_tel: Option<Telemetry>,
    last_k: u64,
    last_t_ns: u64,
    report: RecorderReport,
}

impl<W: Write + std::io::Seek> Recorder<W> {
    fn new(s: &Scenario, out: RecordingWriter<W>, envelope: Option<Envelope>, path: &str) -> Result<Self> {
        let n = &s.navigation;
        let e = s.vehicle.engine_axis_body;
        Ok(Recorder {
            out,
            check: EnvelopeCheck::new(envelope),
            reference: fly_reference(s).context("flying the reference for the dispersion plots")?,
            gates: [n.gate_star_tracker, n.gate_altimeter, n.gate_trn, n.gate_velocimeter, n.gate_hda],
            engine_axis_body: Vec3::new(e[0], e[1], e[2]).normalize(),
            meridian_rad: fsw::config::GncConfig::from_scenario(s, false).initial_meridian_rad,
            azimuth_rad: s.site.approach_azimuth_deg.to_radians(),
            site: None,
            moon_radius_m: interfaces::constants::R_MOON_M,
            track_true: Vec::new(),
            track_est: Vec::new(),
            track_sent: 0,
            segments: 0,
            last_tel: None,
            last_k: 0,
            last_t_ns: 0,
            report: RecorderReport {
                frames: 0,
                frames_malformed: 0,
                incomplete: 0,
                violations: 0,
                end: String::new(),
                path: path.to_owned(),
            },
        })
    }

    fn log(&mut self, k: u64, t_ns: u64, level: u8, msg: &str) -> Result<()> {
        self.out.write_bytes(&rec::LOG, k, t_ns, &log(level, self.out.epoch_ns() + t_ns, msg))
    }

    fn frame(&mut self, fs: &FrameSet) -> Result<()> {
        let truth = super::frame_truth(&fs.truth);
        let k = truth.k;
        let t_ns = truth.time.0;
        let t_s = truth.time.as_secs_f64();
        self.report.frames += 1;
        self.last_k = k;
        self.last_t_ns = t_ns;
        if k == 0 {
            self.log(k, t_ns, INFO, "run started")?;
        }
        // Raw channels, for replay.
        match fs.frame.map(|f| f.check().map(|()| f)) {
            Some(Ok(sf)) => self.out.write_bytes(&rec::SENSOR_FRAME, k, t_ns, &rec::proto::encode_sensor_frame(&sf))?,
            Some(Err(e)) => {
                self.report.frames_malformed += 1;
                self.log(k, t_ns, ERROR, &format!("frame {k}: malformed sensor frame refused ({e})"))?;
            }
            None => {}
        }
        // The command as the host sent it, finite or not: the recording keeps what crossed the
        // boundary.
        self.out.write_bytes(&rec::ACTUATOR_CMD, k, t_ns, &rec::proto::encode_actuator_cmd(&fs.cmd))?;
        if fs.cmd.phase.get().is_none() {
            self.log(k, t_ns, ERROR, &format!("frame {k}: command with unknown phase {}", fs.cmd.phase.0))?;
        }
        if fs.cmd.held() {
            self.out.write_json(&rec::HELD, k, t_ns, &json!({"frame": k, "t_s": t_s}))?;
            self.log(k, t_ns, WARNING, &format!("frame {k}: the host refused the frame and held its last command"))?;
        }
        if fs.cmd.check().is_err() {
            self.log(
                k,
                t_ns,
                ERROR,
                &format!("frame {k}: command not finite; the plant refuses it and holds the last one"),
            )?;
        }
        let tel = match fs.tel.check() {
            Ok(()) => fs.tel,
            Err(e) => {
                return self.log(k, t_ns, ERROR, &format!("frame {k}: telemetry refused ({e})"));
            }
        };
        if fs.tel.held == 0 {
            let (err, violations) = self.check.frame(&truth, &tel);
            for v in violations {
                self.report.violations += 1;
                if self.report.violations <= VIOLATIONS_LOGGED_MAX {
                    self.log(k, t_ns, WARNING, &format!("envelope violation: {v}"))?;
                } else if self.report.violations == VIOLATIONS_LOGGED_MAX + 1 {
                    self.log(k, t_ns, WARNING, "further envelope violations are counted, not logged")?;
                }
            }
            if k.is_multiple_of(PLOT_EVERY) {
                self.plots(&truth, &tel, &fs.cmd, &err)?;
            }
        }
        self.events(k, t_ns, &tel)?;
        self.residuals(k, &tel)?;
        if k.is_multiple_of(SENSORS_EVERY) {
            self.sensors(k, t_ns, &tel)?;
        }
        self.scene(&truth, &tel)?;
        self.last_tel = Some(tel);
        Ok(())
    }

    fn site_frame(&mut self, truth: &FrameTruth) -> SiteFrame {
        if let Some(f) = self.site {
            return f;
        }
        let t_s = truth.time.as_secs_f64();
        let site_mcmf = mcmf_to_mci(t_s, self.meridian_rad).transpose() * truth.site_mci;
        self.moon_radius_m = site_mcmf.norm();
        // The landing frame at the true site (not the nominal one), so that the frame's origin is
        // where the vehicle actually has to land.
        let lf = LandingFrame::new(&site_mcmf, self.azimuth_rad).lf_to_mcmf;
        let f = SiteFrame { lf_to_mcmf: lf, meridian_rad: self.meridian_rad };
        self.site = Some(f);
        f
    }

    fn plots(&mut self, truth: &FrameTruth, tel: &Telemetry, cmd: &ActuatorCmd, err: &FrameError) -> Result<()> {
        let (k, t_ns, t_s) = (truth.k, truth.time.0, truth.time.as_secs_f64());
        let phase = tel.phase.name();
        let sf = self.site_frame(truth);
        let q_est = from_thesis(tel.nav.q_body_to_mci);
        let r_est = Vec3::from(tel.nav.r_mci_m);
        for (child, r, q) in [("lander", truth.x.r_mci, truth.x.q_body_to_mci), ("lander_estimate", r_est, q_est)] {
            let tf = fox::FrameTransform {
                timestamp: fox::stamp(self.out.epoch_ns() + t_ns),
                parent_frame_id: "site".to_owned(),
                child_frame_id: child.to_owned(),
                translation: Some(fox::vector(&sf.position(t_s, &r, &truth.site_mci))),
                rotation: Some(fox::quaternion(&sf.orientation(t_s, &q))),
            };
            self.out.write_bytes(&rec::TF, k, t_ns, &fox::encode(&tf))?;
        }
        let lincov = self.check.lincov().and_then(|e| e.at(t_s));
        let nan9 = [f64::NAN; 9];
        let att_total =
            interfaces::conventions::attitude_error_body(&q_est, &truth.x.q_body_to_mci).norm() / ARCSEC_RAD;
        let nav = json!({
            "t_s": t_s, "phase": phase, "error": axes(&err.error, 1.0),
            "filter_plus_3sigma": axes(&err.filter_3sigma, 1.0), "filter_minus_3sigma": axes(&err.filter_3sigma, -1.0),
            "lincov_plus_3sigma": axes(&lincov.unwrap_or(nan9), 1.0), "lincov_minus_3sigma": axes(&lincov.unwrap_or(nan9), -1.0),
            "attitude_error_arcsec": att_total,
        });
        self.out.write_json(&rec::NAV_ERROR, k, t_ns, &nav)?;
        if let Some(r) = analysis::mc::ref_at(&self.reference, t_s) {
            let l = lvlh_to_mci(&r.x.r_mci, &r.x.v_mci).transpose();
            let dp = l * (truth.x.r_mci - r.x.r_mci);
            let dv = l * (truth.x.v_mci - r.x.v_mci);
            let d = json!({"t_s": t_s, "pos_m": lvlh3(dp.as_slice()), "vel_m_s": lvlh3(dv.as_slice()),
                "dv_m_s": truth.x.dv_m_s - r.x.dv_m_s});
            self.out.write_json(&rec::DISPERSION, k, t_ns, &d)?;
        }
        let dv = json!({"t_s": t_s, "true_m_s": truth.x.dv_m_s, "estimate_m_s": tel.dv_estimate_m_s,
            "error_m_s": truth.x.dv_m_s - tel.dv_estimate_m_s});
        self.out.write_json(&rec::DV, k, t_ns, &dv)?;
        let a = Vec3::from(cmd.thrust_accel_body_m_s2);
        let th = json!({"t_s": t_s, "phase": phase, "commanded_m_s2": a.norm(), "true_m_s2": truth.thrust_body.norm(),
            "commanded_body_m_s2": v3(&a), "torque_body_n_m": v3(&Vec3::from(cmd.torque_body_n_m))});
        self.out.write_json(&rec::THRUST, k, t_ns, &th)?;
        Ok(())
    }

    fn events(&mut self, k: u64, t_ns: u64, tel: &Telemetry) -> Result<()> {
        let Some(prev) = self.last_tel else { return Ok(()) };
        if prev.phase != tel.phase {
            let msg = if prev.phase == Phase::Coast {
                format!(
                    "PDI: powered descent initiated at t = {:.2} s (phase {})",
                    tel.t_pdi.as_secs_f64(),
                    tel.phase.name()
                )
            } else {
                format!("phase change: {} -> {}", prev.phase.name(), tel.phase.name())
            };
            self.log(k, t_ns, INFO, &msg)?;
        }
        for s in Sensor::ALL {
            let (a, b) = (prev.counters[s as usize], tel.counters[s as usize]);
            let r = tel.residuals[s as usize];
            for (what, before, after, level) in [
                ("refused as invalid (non-finite or implausible)", a.rejected_invalid, b.rejected_invalid, ERROR),
                ("refused for its time (stale, repeated or out of order)", a.rejected_time, b.rejected_time, WARNING),
                ("refused by the chi-square gate", a.rejected_gate, b.rejected_gate, WARNING),
                ("silent inside its window", a.silences, b.silences, WARNING),
                ("not used: its model is ambiguous here", a.unused_ambiguous, b.unused_ambiguous, INFO),
            ] {
                if after > before {
                    let nis = if what.contains("gate") {
                        format!(" (NIS {:.2}, dimension {})", r.nis, r.dim)
                    } else {
                        String::new()
                    };
                    self.log(k, t_ns, level, &format!("{} measurement {what}{nis}; {after} so far", s.name()))?;
                }
            }
        }
        for (what, before, after) in [
            ("frames missed", prev.frames_missed, tel.frames_missed),
            ("frames refused for time", prev.frames_rejected_time, tel.frames_rejected_time),
            ("time re-synchronisations", prev.time_resyncs, tel.time_resyncs),
            ("covariance invariant violations", prev.covariance_faults, tel.covariance_faults),
            ("navigation states refused by guidance", prev.guidance_rejects, tel.guidance_rejects),
        ] {
            if after > before {
                self.log(k, t_ns, ERROR, &format!("fault: {what}: {after}"))?;
            }
        }
        Ok(())
    }

    fn sensors(&mut self, k: u64, t_ns: u64, tel: &Telemetry) -> Result<()> {
        let sensors: serde_json::Map<String, serde_json::Value> = Sensor::ALL
            .iter()
            .map(|&s| {
                let c = tel.counters[s as usize];
                (
                    s.name().to_owned(),
                    json!({"accepted": c.accepted, "rejected_invalid": c.rejected_invalid,
                    "rejected_time": c.rejected_time, "rejected_gate": c.rejected_gate, "silences": c.silences,
                    "unused_ambiguous": c.unused_ambiguous}),
                )
            })
            .collect();
        let v = json!({"t_s": tel.time.as_secs_f64(), "sensors": sensors, "frames_missed": tel.frames_missed,
            "frames_rejected_time": tel.frames_rejected_time, "time_resyncs": tel.time_resyncs,
            "covariance_faults": tel.covariance_faults, "guidance_rejects": tel.guidance_rejects});
        self.out.write_json(&rec::SENSORS, k, t_ns, &v)
    }

    fn residuals(&mut self, k: u64, tel: &Telemetry) -> Result<()> {
        for (i, spec) in rec::RESIDUALS.iter().enumerate() {
            let r = tel.residuals[i + 1];
            if r.dim > 0 && r.time == tel.time {
                let dim = (r.dim as usize).min(3);
                let v = json!({"t_s": r.time.as_secs_f64(), "residual": &r.value[..dim], "nis": r.nis,
                    "dim": r.dim, "accepted": r.is_accepted(), "gate": self.gates[i]});
                self.out.write_json(spec, k, r.time.0, &v)?;
            }
        }
        Ok(())
    }

    fn scene(&mut self, truth: &FrameTruth, tel: &Telemetry) -> Result<()> {
        let k = truth.k;
        if !k.is_multiple_of(TRACK_EVERY) {
            return Ok(());
        }
        let sf = self.site_frame(truth);
        let t_s = truth.time.as_secs_f64();
        self.track_true.push(fox::point(&sf.position(t_s, &truth.x.r_mci, &truth.site_mci)));
        self.track_est.push(fox::point(&sf.position(t_s, &Vec3::from(tel.nav.r_mci_m), &truth.site_mci)));
        if k.is_multiple_of(SCENE_EVERY) {
            self.write_scene(k, truth.time.0)?;
        }
        Ok(())
    }

    fn write_scene(&mut self, k: u64, t_ns: u64) -> Result<()> {
        let id = Quat::identity();
        let (green, blue) = (fox::color(0.1, 0.9, 0.2, 1.0), fox::color(0.2, 0.5, 1.0, 1.0));
        let at = self.out.epoch_ns() + t_ns;
        let mut site = fox::entity(at, "site", "site", false);
        site.cubes.push(fox::CubePrimitive {
            pose: fox::pose(&Vec3::zeros(), &id),
            size: Some(fox::vector(&Vec3::repeat(10.0))),
            color: fox::color(1.0, 0.8, 0.0, 1.0),
        });
        site.texts.push(fox::TextPrimitive {
            pose: fox::pose(&Vec3::new(0.0, 0.0, 20.0), &id),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: fox::color(1.0, 1.0, 1.0, 1.0),
            text: "site".to_owned(),
        });
        let mut moon = fox::entity(at, "site", "moon", false);
        moon.spheres.push(fox::SpherePrimitive {
            pose: fox::pose(&Vec3::new(0.0, 0.0, -self.moon_radius_m), &id),
            size: Some(fox::vector(&Vec3::repeat(2.0 * self.moon_radius_m))),
            color: fox::color(0.5, 0.5, 0.5, 0.6),
        });
        // The trajectory goes out incrementally: each message adds the segment flown since the
        // previous one at full resolution (its own entity, kept by the viewer: lifetime 0), so a
        // viewer that plays the file or the live run accumulates the whole path; and it replaces
        // a coarse overview of the whole path (at most SCENE_OVERVIEW_POINTS per line), which a
        // viewer that seeks (and sees only the latest message) draws.
        let mut traj = fox::entity(at, "site", "trajectory", false);
        traj.lines = vec![
            fox::line(decimated(&self.track_true, SCENE_OVERVIEW_POINTS), green),
            fox::line(decimated(&self.track_est, SCENE_OVERVIEW_POINTS), blue),
        ];
        let from = self.track_sent.saturating_sub(1);
        let segment = (self.track_true.len() > self.track_sent).then(|| {
            let mut seg = fox::entity(at, "site", &format!("trajectory/{:05}", self.segments), false);
            seg.lines = vec![
                fox::line(self.track_true[from..].to_vec(), green),
                fox::line(self.track_est[from..].to_vec(), blue),
            ];
            seg
        });
        if segment.is_some() {
            self.segments += 1;
            self.track_sent = self.track_true.len();
        }
        let mut vehicle = fox::entity(at, "lander", "vehicle", true);
        let axis = Quat::rotation_between(&Vec3::x(), &self.engine_axis_body).unwrap_or(id);
        vehicle.cubes.push(fox::CubePrimitive {
            pose: fox::pose(&Vec3::zeros(), &id),
            size: Some(fox::vector(&Vec3::repeat(4.0))),
            color: fox::color(0.9, 0.9, 0.9, 1.0),
        });
        vehicle.arrows.push(fox::ArrowPrimitive {
            pose: fox::pose(&Vec3::zeros(), &axis),
            shaft_length: 8.0,
            shaft_diameter: 1.0,
            head_length: 3.0,
            head_diameter: 2.0,
            color: fox::color(1.0, 0.3, 0.1, 1.0),
        });
        let mut entities = vec![site, moon, traj, vehicle];
        entities.extend(segment);
        let update = fox::SceneUpdate { deletions: Vec::new(), entities };
        self.out.write_bytes(&rec::SCENE, k, t_ns, &fox::encode(&update))
    }

    fn finish(mut self, end: Option<interfaces::wire::PlantEndMsg>, incomplete: u64) -> Result<RecorderReport> {
        let (k, t_ns) = (self.last_k, self.last_t_ns);
        self.write_scene(k, t_ns)?;
        let end_text = match end.and_then(|e| EndReason::from_u32(e.reason)) {
            Some(r) => r.name().to_owned(),
            None => "plant_lost".to_owned(),
        };
        let level = if end.is_some_and(|e| e.reason == EndReason::Touchdown as u32) { INFO } else { ERROR };
        let msg = match end {
            Some(e) if e.landed == 1 => format!("touchdown at t = {:.2} s after {} frames", e.touchdown_t_s, e.frames),
            Some(e) => format!("run ended after {} frames: {end_text}", e.frames),
            None => "run ended: the plant was lost".to_owned(),
        };
        self.log(k, t_ns, level, &msg)?;
        self.report.incomplete = incomplete;
        self.report.end = end_text.clone();
        let summary = json!({
            "end": end_text,
            "frames": end.map(|e| e.frames),
            "landed": end.is_some_and(|e| e.landed == 1),
            "touchdown_t_s": end.filter(|e| e.landed == 1).map(|e| e.touchdown_t_s),
            "commands_refused_by_plant": end.map(|e| e.commands_refused),
            "check": self.check.summary(),
            "recorder": &self.report,
            "axes": AXES,
        });
        self.out.write_json(&rec::SUMMARY, k, t_ns, &summary)?;
        self.out.finish()?;
        Ok(self.report)
    }
}

/// The scenario's TOML text: the file, or the embedded preset of that name where no such file
/// exists (the rule of `sim::scenario::load_file_or_preset`), or the embedded baseline.
pub fn scenario_text(path: Option<&std::path::Path>) -> Result<String> {
    match path {
        Some(p) if let Some(name) = sim::scenario::preset_named(p) => {
            Ok(sim::scenario::preset_text(name).unwrap_or_default().to_owned())
        }
        Some(p) => std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display())),
        None => Ok(sim::scenario::preset_text("baseline").unwrap_or_default().to_owned()),
    }
}

/// Runs the recorder; returns its exit code (0: the run ended and the file is complete; 3: the
/// plant was lost, the file is complete up to then).
pub fn main(args: RecorderArgs) -> Result<i32> {
    let domain = Domain::named(&args.child.domain)?;
    let code = run(args);
    // The ports are closed: if the supervisor died, the last process out removes the domain.
    super::leave(&domain);
    code
}

fn run(args: RecorderArgs) -> Result<i32> {
    let s = super::load_scenario(args.child.scenario.as_deref())?;
    let toml = scenario_text(args.child.scenario.as_deref())?;
    let envelope = args.envelope.as_deref().map(Envelope::load).transpose()?;
    let domain = Domain::named(&args.child.domain)?;
    let (consumer, data_ready) = Consumer::new(&domain, role::RECORDER, true)?;
    let meta = BTreeMap::from([
        ("seed".to_owned(), args.id.seed.to_string()),
        ("run".to_owned(), args.id.run.to_string()),
        ("scenario".to_owned(), s.name.to_string()),
        ("domain".to_owned(), args.child.domain.clone()),
        ("recorder".to_owned(), format!("lander-recorder {}", env!("CARGO_PKG_VERSION"))),
        ("epoch_utc".to_owned(), s.time.epoch_utc.format().to_string()),
    ]);
    let live = match &args.live {
        Some(addr) => {
            let l = crate::live::Live::start(addr)?;
            eprintln!(
                "[recorder] live view on ws://{}:{} (Foxglove: Open connection, Foxglove WebSocket; layout tools/sil/lander.foxglove-layout.json)",
                crate::live::parse_addr(addr)?.0,
                l.port()
            );
            if args.live_wait_s > 0.0 {
                let heard =
                    l.wait_for_subscriber(Duration::from_secs_f64(args.live_wait_s.min(crate::live::MAX_WAIT_S)));
                eprintln!(
                    "[recorder] {}",
                    if heard { "a live client subscribed: flying" } else { "no live client subscribed: flying anyway" }
                );
            }
            Some(l)
        }
        None => None,
    };
    let epoch_ns = s.time.epoch_utc.unix_ns();
    match &args.record {
        Some(path) => {
            let mut out = RecordingWriter::create(path, &toml, meta)?.with_epoch_ns(epoch_ns);
            if let Some(l) = live {
                out = out.with_live(l);
            }
            fly(Recorder::new(&s, out, envelope, &path.display().to_string())?, consumer, data_ready, &domain)
        }
        None => {
            let mut out = RecordingWriter::new(Discard::default(), &toml, meta)?.with_epoch_ns(epoch_ns);
            if let Some(l) = live {
                out = out.with_live(l);
            }
            fly(Recorder::new(&s, out, envelope, "")?, consumer, data_ready, &domain)
        }
    }
}

/// The recorder's loop: records every frame set until the run ends or a peer is lost.
fn fly<W: Write + std::io::Seek>(
    mut r: Recorder<W>,
    mut consumer: Consumer,
    data_ready: iceoryx2::port::listener::Listener<super::Ipc>,
    domain: &Domain,
) -> Result<i32> {
    let mut plant = Peer::new(role::PLANT);
    super::announce_ready()?;
    let mut last_flush = Instant::now();
    let mut lost = false;
    while !consumer.finished() {
        let mut failed = None;
        consumer.poll(&mut |fs| {
            if failed.is_none()
                && let Err(e) = r.frame(fs)
            {
                failed = Some(e);
            }
        })?;
        if let Some(e) = failed {
            return Err(e.context("recording a frame"));
        }
        // Data from the plant proves it started: from here on its absence (its dead node already
        // cleaned up by another process) means it is lost, not that it is still starting.
        if consumer.heard_from_plant() {
            plant.mark_seen();
        }
        if consumer.finished() {
            break;
        }
        if last_flush.elapsed() >= FLUSH_EVERY {
            r.out.flush()?;
            last_flush = Instant::now();
        }
        let n = super::ix(data_ready.timed_wait(|_| {}, LIVENESS_PERIOD), "waiting for data")?;
        if n == 0 && !domain.owner_alive() {
            eprintln!("[recorder] the supervisor is gone; closing the recording");
            lost = true;
            break;
        }
        if n == 0
            && let Err(e) = plant.check(&consumer.cfg)
        {
            eprintln!("[recorder] {e:#}; closing the recording");
            lost = true;
            break;
        }
    }
    let end = consumer.end();
    let report = r.finish(end, consumer.incomplete)?;
    super::announce_report(&report)?;
    Ok(if lost { 3 } else { 0 })
}

#[cfg(test)]
mod scenario_text_tests {
    use super::scenario_text;
    use std::path::Path;

    /// The recording embeds the text of the scenario the run flew, a preset named on the
    /// command line included.
    #[test]
    fn a_preset_name_gives_the_presets_text() {
        let want = sim::scenario::preset_text("chapter7").unwrap();
        assert_eq!(scenario_text(Some(Path::new("chapter7"))).unwrap(), want);
        assert!(scenario_text(Some(Path::new("no-such-scenario-or-preset"))).is_err());
        assert_eq!(scenario_text(None).unwrap(), sim::scenario::preset_text("baseline").unwrap());
    }
}
