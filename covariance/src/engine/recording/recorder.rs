//! The recording: the partition flies the noise-free plant once through the harness's loop, and a
//! [`Recorder`] listens to it ([`Observer`]) and emits the covariance steps along the reference
//! into a [`Sink`]. It re-derives nothing the partition does: the IMU data the filter propagated
//! on, its interval state at each covariance epoch, model switch and measurement, each
//! measurement's Jacobian and noise, the guidance cycles and the PDI trigger's range partials are
//! the flight's own, as its observer is told them. What the recording adds is the truth side: the
//! plant's frame maps and switches, the truth sensitivities of the measurements, the event
//! geometry.
//!
//! The steps of a frame come in the order the closed loop makes them: the frame's map jobs (as
//! the propagation is reported), the onboard covariance's epoch, then, once the propagation is
//! in, the interval's map and the plant's parameter step and model switches; the filter's model
//! switches and measurements as they happen; after the frame's step the onboard covariance's
//! check, the PDI, the events, the guidance memory and the records; at the frame's end, contact.

use crate::engine::maps::{CmdPoint, FrameCtx, Interval, Job, PreInputs};
use crate::engine::noise::noise_intensities;
use crate::engine::options::{BRAKING_TGO_PER_BLOCK, Options};
use crate::engine::propagate::dense_entries;
use crate::engine::recording::sensitivity::{TruthParams, truth_sensitivity};
use crate::engine::recording::sink::Sink;
use crate::engine::records::Event;
use crate::engine::replay::{Op, RecordOp, UpdateOp};
use crate::layout::{H, NA, T};
use crate::lin;
use anyhow::{Result, anyhow, bail};
use fsw::nav::{Estimate, Filter, ImuData, IntervalState, idx};
use fsw::observe::{Decision, GuidanceCycle, Measurement, ModelSwitch, Observer, Pdi};
use fsw::partition::{Partition, PartitionConfig};
use harness::run::{FrameTruth, PlantLoop};
use interfaces::conventions::{LandingFrame, TimeNs, attitude_error_body, mcmf_to_mci, omega_moon_mci};
use interfaces::errmodel::ErrorParams;
use interfaces::errspec::ErrorSpec;
use interfaces::msgs::{ActuatorCmd, Phase, Sensor, Telemetry};
use interfaces::scenario::Scenario;
use interfaces::wire::EndReason;
use interfaces::{Mat3, Quat, Vec3};
use nalgebra::{DMatrix, Quaternion, SMatrix};
use sim::dynamics::TruthState;
use sim::plant::{Plant, horizontal_surface_speed};
use std::sync::Arc;

/// What the recording itself measured.
pub(crate) struct Recorded {
    pub(crate) t_pdi_s: f64,
    /// Times of the PDI frame and of the frame before it \[ns\].
    pub(crate) pdi_ns: (u64, u64),
    pub(crate) frames: u64,
}

/// Flies the reference of `s` (the partition on the noise-free plant, the harness's loop) with a
/// [`Recorder`] listening, and emits the covariance steps along it into `sink`; then the last
/// block of held coast intervals is composed and a stream's last batch sent.
pub(crate) fn record<'s>(s: &Scenario, opts: &Options, sink: &mut Sink, sc: &rayon::Scope<'s>) -> Result<Recorded> {
    let mut fsw = harness::flight_software(s)?;
    let mut plant = PlantLoop::noise_free(s);
    let mut rec = Recorder::new(s, opts, &fsw, plant.plant(), sink, sc);
    while let Some((sf, truth)) = plant.next_frame() {
        rec.begin_frame(&truth, plant.plant());
        let out = fsw.step_observed(&sf, &mut rec);
        rec.after_step(&out.telemetry, &fsw)?;
        match plant.apply(&truth, &out.cmd, &out.telemetry) {
            Some(EndReason::Touchdown) => {
                rec.contact(&out.cmd, plant.plant())?;
                break;
            }
            Some(EndReason::NonFinite) => bail!("the reference became non-finite at t = {} s", sf.time.as_secs_f64()),
            _ => rec.end_frame(&out.cmd),
        }
    }
    rec.finish()
}

/// The plant's side of the frame being flown, as it stood when the sensors sampled it (the plant
/// steps at the frame's end).
#[derive(Clone, Copy)]
struct PlantFrame {
    k: u64,
    now: TimeNs,
    truth: TruthState,
    site: Vec3,
    altitude_m: f64,
    /// Slant range to the true site \[m\].
    slant_range_m: f64,
    /// The plant's measurement models: the altimeter on the site's terrain, the near map.
    site_relative: bool,
    near_map: bool,
    map_axes: Mat3,
}

/// What the previous frame left.
#[derive(Clone, Copy)]
struct Previous {
    truth: TruthState,
    cmd: ActuatorCmd,
    phase: Phase,
    nav_omega: Vec3,
    time_ns: u64,
}

/// What the partition reported in this frame that is acted on after its step.
#[derive(Default)]
struct Reported {
    /// The frame's propagation step.
    propagated: bool,
    /// A covariance epoch.
    epoch: bool,
    /// The onboard covariance changed (epoch, model switch, measurement).
    touched: bool,
    /// The filter's terrain model switched (the frame maps take its model from then on).
    terrain_switched: bool,
    /// A guidance cycle in powered flight, with the thrust its estimated acceleration used.
    guidance: Option<Vec3>,
    /// PDI.
    pdi: Option<Pdi>,
}

/// The observer that turns the reference into covariance steps (see the module docs).
pub(crate) struct Recorder<'a, 's> {
    sink: &'a mut Sink,
    scope: &'a rayon::Scope<'s>,
    opts: Options,
    frame_ns: u64,
    /// The covariance interval \[ns\].
    epoch_ns: u64,
    dt: f64,
    braking_target_s: f64,
    initial_meridian_rad: f64,
    lf_axes: Mat3,
    ctx: FrameCtx,
    iv: Interval,
    /// Held guidance cycles per block, outside braking and in it.
    block: usize,
    braking_block: usize,
    /// Frames between grid records.
    every: u64,
    frame: PlantFrame,
    prev: Previous,
    reported: Reported,
    cmd_at: Arc<CmdPoint>,
    nav_prev: Estimate,
    nav_now: Estimate,
    /// The plant's parameter processes since their last step: time and surface distance.
    param_dt: f64,
    param_ds: f64,
    truth_near_site: bool,
    truth_near_map: bool,
    epochs: u64,
    below_3km: bool,
    t_pdi_s: f64,
    pdi_ns: (u64, u64),
    frames: u64,
    /// The first error of a step emitted from inside the partition's step.
    error: Option<anyhow::Error>,
}

impl<'a, 's> Recorder<'a, 's> {
    fn new(
        s: &Scenario,
        opts: &Options,
        fsw: &Partition<'static>,
        plant: &Plant,
        sink: &'a mut Sink,
        scope: &'a rayon::Scope<'s>,
    ) -> Recorder<'a, 's> {
        let gnc = fsw.gnc().config();
        let n = &opts.numerics;
        let spec = ErrorSpec::from_scenario(s);
        let frame_ns = gnc.frame_ns;
        let dt = frame_ns as f64 * 1e-9;
        // The maps' noise weighted by the sources here, or by the replay with `split_noise`.
        let src = if n.split_noise { crate::sources::Sources::all() } else { opts.sources };
        let model = *fsw.filter().model();
        let block = n.held_cycles;
        let ctx = FrameCtx {
            vehicle: *plant.vehicle(),
            model,
            dt,
            w: noise_intensities(&spec, src, dt),
            // The Moon's rotation over a frame: the flight software's (the site's frame map).
            rz: model.moon_rotation(dt),
            cycle: if block > 0 { gnc.guidance_divider as usize } else { 0 },
            block,
            version: 0,
            split: n.split_noise,
        };
        let x0 = fsw.filter().x;
        let truth = *plant.truth();
        Recorder {
            sink,
            scope,
            opts: *opts,
            frame_ns,
            epoch_ns: frame_ns * u64::from(PartitionConfig::from_scenario(s).covariance_divider),
            dt,
            braking_target_s: gnc.braking.target_time_s,
            initial_meridian_rad: gnc.initial_meridian_rad,
            lf_axes: LandingFrame::new(&plant.site().r_mcmf, s.site.approach_azimuth_deg.to_radians()).lf_to_mcmf,
            ctx,
            iv: Interval::default(),
            block,
            braking_block: if block > 0 { block.max(n.braking_cycles) } else { 0 },
            every: (opts.sample_every_s / dt).round().max(1.0) as u64,
            frame: PlantFrame {
                k: 0,
                now: TimeNs(0),
                truth,
                site: plant.site_mci(),
                altitude_m: plant.altitude_m(),
                slant_range_m: plant.slant_range_m(),
                site_relative: false,
                near_map: false,
                map_axes: plant.map_axes(),
            },
            prev: Previous { truth, cmd: ActuatorCmd::default(), phase: Phase::Coast, nav_omega: x0.omega, time_ns: 0 },
            reported: Reported::default(),
            cmd_at: Arc::new(CmdPoint::none()),
            nav_prev: x0,
            nav_now: x0,
            param_dt: 0.0,
            param_ds: 0.0,
            truth_near_site: false,
            truth_near_map: false,
            epochs: 0,
            below_3km: false,
            t_pdi_s: f64::NAN,
            pdi_ns: (0, 0),
            frames: 0,
            error: None,
        }
    }

    // --- The sink ---------------------------------------------------------------------------

    fn emit(&mut self, op: Op) {
        if self.error.is_none()
            && let Err(e) = self.sink.emit(op)
        {
            self.error = Some(e);
        }
    }

    /// Ends the open interval: its map is emitted before the next step.
    fn flush(&mut self) {
        if self.error.is_none()
            && let Err(e) = self.sink.flush(&mut self.iv, self.scope)
        {
            self.error = Some(e);
        }
    }

    fn fail(&mut self, e: anyhow::Error) {
        if self.error.is_none() {
            self.error = Some(e);
        }
    }

    fn check(&mut self) -> Result<()> {
        match self.error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    fn record_op(&self, phase: Phase, event: Option<Event>) -> Op {
        let f = &self.frame;
        Op::Record(Box::new(RecordOp { now: f.now, phase, event, truth: f.truth, lf: None, contact: None }))
    }

    // --- The frame --------------------------------------------------------------------------

    /// The plant's side of the coming frame.
    fn begin_frame(&mut self, truth: &FrameTruth, plant: &Plant) {
        self.frames += 1;
        self.frame = PlantFrame {
            k: truth.k,
            now: truth.time,
            truth: truth.x,
            site: truth.site_mci,
            altitude_m: plant.altitude_m(),
            slant_range_m: plant.slant_range_m(),
            site_relative: plant.altimeter_site_relative(),
            near_map: plant.near_map(),
            map_axes: plant.map_axes(),
        };
        self.reported = Reported::default();
        // The plant's sampling epochs (its schedules decided this frame's samples on this altitude
        // and slant range).
        let grid = (self.epoch_ns / self.frame_ns).max(1);
        if truth.k.is_multiple_of(grid) {
            let (plant_alt_m, plant_range_m) = (self.frame.altitude_m, self.frame.slant_range_m);
            self.emit(Op::SampleEpoch { frame: truth.k, plant_alt_m, plant_range_m });
        }
    }

    /// After the partition's step: the onboard covariance's check, the PDI, the events, the
    /// guidance memory and the records.
    fn after_step(&mut self, tel: &Telemetry, fsw: &Partition<'static>) -> Result<()> {
        self.check()?;
        if self.reported.terrain_switched {
            // The filter's terrain model is a constant from now on: the navigation side's frame
            // maps take the filter's model as it now stands.
            self.ctx.model = *fsw.filter().model();
            self.ctx.version += 1;
        }
        // The onboard covariance against the flight software's, wherever it changed: at the
        // epoch's propagation, the updates and the model resets (between them only the rate rows
        // follow the gyro correction, from the same covariance).
        if self.reported.touched {
            self.emit(Op::PhatCheck(Box::new(tel.cov_diag)));
        }
        self.nav_now = fsw.filter().x;
        // The phase the telemetry reports, as the sequencer holds it.
        let phase = fsw.gnc().phase();
        let event = self.pdi();
        let event = self.descent_events(phase, event);
        self.guidance_memory(phase, fsw);
        self.prev.phase = phase;
        self.prev.nav_omega = self.nav_now.omega;
        self.prev.time_ns = self.frame.now.0;
        self.records(phase, event);
        self.check()
    }

    /// The frame flown on: what the next frame's map starts from.
    fn end_frame(&mut self, cmd: &ActuatorCmd) {
        self.prev.truth = self.frame.truth;
        self.prev.cmd = *cmd;
    }

    fn finish(self) -> Result<Recorded> {
        self.sink.close_block(self.scope)?;
        self.sink.send_batch()?;
        Ok(Recorded { t_pdi_s: self.t_pdi_s, pdi_ns: self.pdi_ns, frames: self.frames })
    }

    // --- Propagation and the plant's switches -----------------------------------------------

    /// The plant's parameter step at a covariance epoch, then the plant's model switches.
    fn plant_steps(&mut self) {
        if self.reported.epoch {
            self.flush();
            let (dt, ds) = (self.param_dt, self.param_ds);
            // The plant advanced its parameters at the end of the last frame of the interval.
            self.emit(Op::ParamStep { dt, ds, truth_near_site: self.truth_near_site });
            self.param_dt = 0.0;
            self.param_ds = 0.0;
        }
        if !self.truth_near_site && self.frame.site_relative {
            self.truth_near_site = true;
            self.flush();
            self.emit(Op::TruthTerrainReset);
        }
        if !self.truth_near_map && self.frame.near_map {
            self.truth_near_map = true;
            self.flush();
            self.emit(Op::TruthMapReset(self.frame.map_axes));
        }
    }

    // --- Measurements ---------------------------------------------------------------------------

    /// The truth sensitivity of a measurement's residual, from the plant's sensor functions at
    /// the frame's truth (columns: augmented indices; rows zero-padded to three).
    fn truth_rows(&self, m: &Measurement<'_>) -> Vec<(usize, [f64; 3])> {
        let f = &self.frame;
        let tp = TruthParams {
            site: f.site,
            map: Vec3::zeros(),
            star: Vec3::zeros(),
            alt: [0.0; 3],
            trn: ErrorParams::ZERO,
            velm: ErrorParams::ZERO,
            hda: ErrorParams::ZERO,
        };
        let z = Vec3::zeros();
        match m.sensor {
            Sensor::StarTracker => {
                // The prediction the flight formed the residual against, exactly.
                let p = m.predicted;
                let pred = Quat::new_unchecked(Quaternion::new(p[3], p[0], p[1], p[2]));
                pack(truth_sensitivity(&f.truth, &tp, |x, p| {
                    let q = sim::sensors::star_tracker(x, &p.star, &z);
                    SMatrix::<f64, 3, 1>::from(attitude_error_body(&q, &pred))
                }))
            }
            Sensor::Altimeter => {
                let near = f.site_relative;
                pack(truth_sensitivity(&f.truth, &tp, |x, p| {
                    SMatrix::<f64, 1, 1>::new(sim::sensors::altimeter(
                        x, &p.site, near, p.alt[0], p.alt[1], p.alt[2], 0.0,
                    ))
                }))
            }
            Sensor::Trn => pack(truth_sensitivity(&f.truth, &tp, |x, p| {
                SMatrix::<f64, 3, 1>::from(sim::sensors::trn(x, &p.site, &p.map, &p.trn, &z))
            })),
            Sensor::Velocimeter => pack(truth_sensitivity(&f.truth, &tp, |x, p| {
                SMatrix::<f64, 3, 1>::from(sim::sensors::velocimeter(x, &p.velm, &z))
            })),
            Sensor::Hda => pack(truth_sensitivity(&f.truth, &tp, |x, p| {
                SMatrix::<f64, 3, 1>::from(sim::sensors::hda(x, &p.site, &p.hda, &z))
            })),
            Sensor::Imu => Vec::new(),
        }
    }

    // --- Events ---------------------------------------------------------------------------------

    /// PDI: the shaping vectors of the flight's range trigger (Eqs. 6.1-6.11, β = 0), from the
    /// range partials the flight computed and the pre-event (coast) dynamics (Eq. 6.20).
    fn pdi(&mut self) -> Option<Event> {
        let p = self.reported.pdi.take()?;
        self.flush();
        let (f, prev, nav, dt) = (self.frame, self.prev, self.nav_now, self.dt);
        self.t_pdi_s = f.now.as_secs_f64();
        self.pdi_ns = (f.now.0, prev.time_ns);
        let mut kv = Vec::new();
        let mut xd = Vec::new();
        if let Some(rg) = p.range {
            for i in 0..3 {
                kv.push((H + idx::POS + i, rg.d_r[i]));
                kv.push((H + idx::SITE + i, rg.d_site[i]));
            }
            let w = omega_moon_mci();
            let mut put = |base: usize, v: &Vec3| {
                for i in 0..3 {
                    xd.push((base + i, v[i]));
                }
            };
            put(T + idx::SITE, &w.cross(&f.site));
            put(T + idx::POS, &f.truth.v_mci);
            put(T + idx::VEL, &interfaces::gravity::point_mass(&f.truth.r_mci));
            put(T + idx::ATT, &f.truth.omega_body);
            put(T + idx::RATE, &((f.truth.omega_body - prev.truth.omega_body) / dt));
            put(H + idx::SITE, &w.cross(&nav.r_site));
            put(H + idx::POS, &nav.v);
            put(H + idx::VEL, &(fsw::control::gravity(&nav.r) + nav.g_d));
            put(H + idx::ATT, &nav.omega);
            put(H + idx::RATE, &((nav.omega - prev.nav_omega) / dt));
        }
        self.emit(Op::Pdi { kv, xd });
        Some(Event::Pdi)
    }

    /// The start of the final descent (the reference first below 3 km after PDI) and of terminal
    /// descent; a frame with two events records the first on its own.
    fn descent_events(&mut self, phase: Phase, mut event: Option<Event>) -> Option<Event> {
        if !self.below_3km && phase != Phase::Coast && self.frame.altitude_m < 3000.0 {
            self.below_3km = true;
            self.flush();
            if event.is_none() {
                event = Some(Event::FinalDescent3Km);
            } else {
                self.emit(self.record_op(phase, Some(Event::FinalDescent3Km)));
            }
        }
        if self.prev.phase != Phase::TerminalDescent && phase == Phase::TerminalDescent {
            self.flush();
            if let Some(e) = event.replace(Event::TerminalDescent) {
                self.emit(self.record_op(phase, Some(e)));
            }
        }
        event
    }

    /// The records on the grid and at the events, and the semi-definiteness checks.
    fn records(&mut self, phase: Phase, event: Option<Event>) {
        if self.frame.k.is_multiple_of(self.every) || event.is_some() {
            self.flush();
            self.emit(self.record_op(phase, event));
        }
        let epoch_s = self.epoch_ns as f64 * 1e-9;
        let psd_due = self.opts.check_psd_every_s.is_some_and(|e| {
            let n = (e / epoch_s).round().max(1.0) as u64;
            self.reported.epoch && self.epochs.is_multiple_of(n)
        }) || (event.is_some() && self.opts.check_psd_every_s.is_some());
        if psd_due {
            self.emit(Op::Psd(self.frame.now));
        }
        if event.is_some() {
            self.emit(Op::MinEig);
        }
    }

    /// Contact at the end of the frame: the height above the true site is zero by definition, so
    /// the touchdown dispersions are those at the (dispersed) contact time (Eq. 6.9 with the
    /// truth's height as the condition and the reference's descent rate).
    fn contact(&mut self, cmd: &ActuatorCmd, plant: &Plant) -> Result<()> {
        self.flush();
        let (f, nav, dt) = (self.frame, self.nav_now, self.dt);
        let up = f.site.normalize();
        let mut kv = DMatrix::<f64>::zeros(NA, 1);
        for i in 0..3 {
            kv[(T + idx::POS + i, 0)] = up[i];
            kv[(T + idx::SITE + i, 0)] = -up[i];
        }
        let w = omega_moon_mci();
        let mut xd = DMatrix::<f64>::zeros(NA, 1);
        let v_t = f.truth.v_mci;
        let a_t = (plant.truth().v_mci - f.truth.v_mci) / dt;
        for i in 0..3 {
            xd[(T + idx::POS + i, 0)] = v_t[i];
            xd[(T + idx::VEL + i, 0)] = a_t[i];
            xd[(T + idx::SITE + i, 0)] = w.cross(&f.site)[i];
            xd[(H + idx::POS + i, 0)] = nav.v[i];
            xd[(H + idx::VEL + i, 0)] = a_t[i];
            xd[(H + idx::SITE + i, 0)] = w.cross(&nav.r_site)[i];
        }
        // ΔV keeps accumulating the thrust magnitude (the engine hovers the vehicle down at
        // 1 m/s): a later contact spends more.
        let a_thr = Vec3::from(cmd.thrust_accel_body_m_s2).norm();
        xd[(T + idx::DV, 0)] = a_thr;
        xd[(H + idx::DV, 0)] = a_thr;
        let rot = mcmf_to_mci(f.now.as_secs_f64(), self.initial_meridian_rad);
        let lf = (rot * self.lf_axes).transpose();
        self.emit(Op::Record(Box::new(RecordOp {
            now: f.now,
            phase: self.prev.phase,
            event: Some(Event::Touchdown),
            truth: f.truth,
            lf: Some(lf),
            contact: Some((dense_entries(&kv), dense_entries(&xd))),
        })));
        self.check()
    }

    // --- The guidance memory --------------------------------------------------------------------

    /// The held guidance's rows on the guidance rate group (and the held-cycle block it is
    /// composed in), and the point the next frame's command Jacobian is taken at.
    fn guidance_memory(&mut self, phase: Phase, fsw: &Partition<'static>) {
        let (now, nav) = (self.frame.now, self.nav_now);
        // Held cycles per block. In braking the guidance Jacobian drifts on the scale of the
        // time to go (the laws' gains grow as 1/t_go²), so a block spans at most
        // 1/BRAKING_TGO_PER_BLOCK of the time to go, up to `braking_block` cycles. The interval
        // takes the block of its last job, so one that reaches past braking holds less.
        let want = if phase == Phase::Braking && self.braking_block > self.block {
            let t_go = self.braking_target_s - (now.as_secs_f64() - self.t_pdi_s);
            let k = t_go / (BRAKING_TGO_PER_BLOCK * self.ctx.cycle as f64 * self.dt);
            if k.is_finite() && k >= 1.0 { (k as usize).clamp(self.block, self.braking_block) } else { self.block }
        } else {
            self.block
        };
        if want != self.ctx.block {
            self.ctx.block = want;
            self.ctx.version += 1;
        }
        if let Some(c_prev) = self.reported.guidance.take() {
            let g = lin::guidance_jacobian(fsw.gnc(), &nav, now, &c_prev);
            self.iv.push(Job::Guidance(Box::new(g)), &self.ctx);
            if self.opts.numerics.dense {
                self.flush();
            }
        }
        // The next frame's map needs this frame's command Jacobian unless it reuses a held map.
        let reuse = self.opts.numerics.hold_coast && self.iv.holding() && phase == Phase::Coast;
        if !reuse {
            self.cmd_at = Arc::new(CmdPoint::new(fsw.gnc(), &nav, now));
        }
    }
}

impl Observer for Recorder<'_, '_> {
    fn frame_start(&mut self, _time: TimeNs, filter: &Filter, _gnc: &fsw::gnc::Gnc<'_>) {
        self.nav_prev = filter.x;
    }

    /// The frame's map job: the plant's RK4 step under the previous command, the IMU data the
    /// filter propagated on, the filter's frame from the estimate it propagated from (its rate
    /// corrected) and before the correction; a coast frame's map is held with its neighbours.
    fn imu_held(&mut self, _held_ns: u64) {
        let t = self.frame.now.as_secs_f64();
        self.fail(anyhow!("the reference's flight software held its IMU at t = {t} s: LinCov models a measured IMU"));
    }

    fn propagation_step(&mut self, imu: &ImuData, from: &Estimate, step_ns: u64) {
        if self.reported.propagated || step_ns != self.frame_ns {
            let t = self.frame.now.as_secs_f64();
            self.fail(anyhow!(
                "the reference's flight software bridged a gap at t = {t} s: LinCov maps frame by frame"
            ));
            return;
        }
        let prev = self.prev;
        let inputs = PreInputs {
            x_prev: prev.truth,
            cmd_prev: prev.cmd,
            cmd_at: self.cmd_at.clone(),
            x_now: self.frame.truth,
            nav_prev: self.nav_prev,
            nav_from: *from,
            imu: *imu,
            powered: prev.phase != Phase::Coast,
        };
        let n = self.opts.numerics;
        if n.hold_coast && prev.phase == Phase::Coast && !imu.engine_on {
            self.iv.hold(inputs, &self.ctx);
        } else {
            self.iv.push(Job::Frame(Box::new(inputs)), &self.ctx);
        }
        if n.dense {
            self.flush();
        }
        self.param_dt += self.dt;
        self.param_ds += horizontal_surface_speed(&prev.truth.r_mci, &prev.truth.v_mci) * self.dt;
        self.reported.propagated = true;
    }

    /// The onboard covariance's epoch, from the flight filter's accumulators as they stood.
    fn covariance_epoch(&mut self, filter: &Filter) {
        self.emit(Op::PhatSync(Box::new(filter.interval_state())));
        self.emit(Op::PhatPropagate);
        self.reported.epoch = true;
        self.reported.touched = true;
        self.epochs += 1;
    }

    fn propagated(&mut self, _filter: &Filter) {
        self.plant_steps();
    }

    fn model_switch(&mut self, switch: ModelSwitch, filter: &Filter) {
        self.flush();
        self.emit(Op::PhatSync(Box::new(filter.interval_state())));
        match switch {
            ModelSwitch::NearSiteTerrain => {
                self.emit(Op::NavTerrainReset);
                self.reported.terrain_switched = true;
            }
            ModelSwitch::NearMap => self.emit(Op::NavMapReset),
        }
        self.reported.touched = true;
    }

    /// A measurement the flight used, or skipped because its model was ambiguous (a case with its
    /// own onboard covariance may decide otherwise: the replay applies the same rule); one its
    /// gate refused leaves the onboard covariance as the flight's update left it (its rate rows
    /// written) and the dispersions unchanged.
    fn measurement(&mut self, m: &Measurement<'_>, _gain: &[f64], before: &IntervalState) {
        if m.decision == Decision::Gated {
            self.emit(Op::PhatSync(Box::new(*before)));
            self.emit(Op::PhatFlush);
            return;
        }
        self.flush();
        let ht = self.truth_rows(m);
        let f = &self.frame;
        let op = UpdateOp {
            sensor: m.sensor,
            frame: f.now.0 / self.frame_ns,
            dim: m.dim,
            h: m.h.to_vec(),
            ht,
            alt_m: m.altitude_m,
        };
        self.emit(Op::PhatSync(Box::new(*before)));
        self.emit(Op::Update(Box::new(op)));
        self.reported.touched = true;
    }

    fn guidance(&mut self, cycle: &GuidanceCycle, _gnc: &fsw::gnc::Gnc<'_>) {
        if cycle.phase != Phase::Coast {
            self.reported.guidance = Some(cycle.last_thrust_body);
        }
    }

    fn pdi(&mut self, pdi: &Pdi) {
        self.reported.pdi = Some(*pdi);
    }

    fn frame_refused(&mut self, time: TimeNs) {
        self.fail(anyhow!("the reference's flight software refused the frame at t = {} s", time.as_secs_f64()));
    }
}

/// A truth sensitivity's rows zero-padded to three.
fn pack<const R: usize>(ht: Vec<(usize, SMatrix<f64, R, 1>)>) -> Vec<(usize, [f64; 3])> {
    ht.iter()
        .map(|(a, v)| {
            let mut c = [0.0; 3];
            c[..R].copy_from_slice(v.as_slice());
            (*a, c)
        })
        .collect()
}
