//! The recording: the partition flies the noise-free plant once, and the covariance steps along
//! the reference are emitted, streamed to a replay thread or kept ([`Sink`]), with the truth
//! sensitivities of the measurements the flight software used ([`truth_sensitivity`]).

use super::*;

/// Time of the PDI on the noise-free reference \[s\] (the partition on the noise-free plant).
pub fn reference_pdi_time(s: &Scenario) -> Result<f64> {
    Ok(fly_reference(s, true)?.t_pdi_s)
}

/// The noise-free reference flown by the partition alone, without any covariance work.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceFlight {
    /// Frames flown.
    pub frames: u64,
    /// PDI time \[s\].
    pub t_pdi_s: f64,
    /// Contact time \[s\] (the frame at whose end the vehicle is at or below the site's height,
    /// as the recording ends the run); `None` when the flight stopped at PDI.
    pub t_contact_s: Option<f64>,
}

/// Flies the partition on the noise-free plant, the loop the LinCov recording runs (same
/// configuration, initial estimate and contact rule) with nothing else in it: what the
/// recording's reference flight costs on its own (`lander bench --lincov`).
pub fn reference_flight(s: &Scenario) -> Result<ReferenceFlight> {
    fly_reference(s, false)
}

fn fly_reference(s: &Scenario, stop_at_pdi: bool) -> Result<ReferenceFlight> {
    let cfg = PartitionConfig::from_scenario(s);
    let mut plant = Plant::new(s, 0, 0, false);
    let mut fsw = harness::flight_software(s)?;
    let dt = cfg.gnc.frame_ns as f64 * 1e-9;
    let max_frames = (s.time.max_flight_time_s / dt).ceil() as u64;
    let mut t_pdi_s = None;
    for k in 0..max_frames {
        let sf = plant.sensor_frame();
        let out = fsw.step(&sf);
        if out.telemetry.phase == Phase::Coast {
            plant.step(&out.cmd);
            continue;
        }
        let t_pdi = *t_pdi_s.get_or_insert(sf.time.as_secs_f64());
        if stop_at_pdi {
            return Ok(ReferenceFlight { frames: k + 1, t_pdi_s: t_pdi, t_contact_s: None });
        }
        let h0 = height_above_site(&plant.truth().r_mci, &plant.site_mci());
        plant.step(&out.cmd);
        let h1 = height_above_site(&plant.truth().r_mci, &plant.site_mci());
        if contact(h0, h1) {
            return Ok(ReferenceFlight { frames: k + 1, t_pdi_s: t_pdi, t_contact_s: Some(sf.time.as_secs_f64()) });
        }
    }
    match t_pdi_s {
        None => bail!("the reference never reached PDI"),
        Some(_) => bail!("the reference never reached the surface"),
    }
}

/// Contact in a powered frame: the height above the true site, `h0` at the frame's start and
/// `h1` at its end, reaches zero (the frame at whose end a run, and the recording, ends).
fn contact(h0: f64, h1: f64) -> bool {
    h0 > 0.0 && h1 <= 0.0
}

/// The streamed replay has stopped (on an error of its own, which it reports).
#[derive(Debug)]
pub(super) struct ReplayStopped;

impl std::fmt::Display for ReplayStopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the replay stopped")
    }
}

impl std::error::Error for ReplayStopped {}

/// A message to a replay: a step in order, or a composed map for its slot.
pub(super) enum Msg {
    Op(Op),
    /// Consecutive steps, sent together (one wake-up of the replay per batch).
    Ops(Vec<Op>),
    Map(usize, std::sync::Arc<MapOp>),
}

/// Steps per [`Msg::Ops`] batch of a streamed recording.
pub(super) const STREAM_BATCH: usize = 64;

/// Steps waiting for their maps, applied in order as the maps arrive.
#[derive(Default)]
pub(super) struct Queue {
    pub(super) ops: std::collections::VecDeque<Op>,
    pub(super) maps: std::collections::HashMap<usize, std::sync::Arc<MapOp>>,
}

impl Queue {
    pub(super) fn take(&mut self, m: Msg) {
        match m {
            Msg::Op(op) => self.ops.push_back(op),
            Msg::Ops(ops) => self.ops.extend(ops),
            Msg::Map(i, map) => {
                self.maps.insert(i, map);
            }
        }
    }

    /// Applies the steps up to the first whose map has not arrived.
    pub(super) fn drain(&mut self, r: &mut Replay) -> Result<()> {
        loop {
            let ready = match self.ops.front() {
                None => return Ok(()),
                Some(Op::MapSlot(i)) => self.maps.contains_key(i),
                Some(_) => true,
            };
            if !ready {
                return Ok(());
            }
            let op = match self.ops.pop_front() {
                Some(Op::MapSlot(i)) => match self.maps.remove(&i) {
                    Some(m) => Op::Map(m),
                    None => bail!("map {i} went missing"),
                },
                Some(op) => op,
                None => return Ok(()),
            };
            r.apply(&op)?;
        }
    }

    /// Fails if a step is left waiting for a map that never came.
    pub(super) fn finish(&self) -> Result<()> {
        match self.ops.front() {
            Some(Op::MapSlot(i)) => bail!("map {i} of the recording was never composed"),
            Some(_) => bail!("the recording's steps were left unapplied"),
            None => Ok(()),
        }
    }
}

/// Where the recording's steps go.
pub(super) enum Out {
    /// Applied on the recording thread, each map composed there, in order.
    Live { replay: Box<Replay>, queue: Queue },
    /// Kept; the maps are composed in parallel and arrive on the channel.
    Tape { ops: Vec<Op> },
    /// Sent, in batches, to a replay that applies them as they arrive, the maps composed in
    /// parallel.
    Stream { batch: Vec<Op> },
}

/// The recording's output, the numbering of its maps and the open block of held coast intervals.
pub(super) struct Sink {
    pub(super) out: Out,
    /// Where the parallel tasks send the maps (and a stream its steps); `None` for `Live`.
    pub(super) tx: Option<std::sync::mpsc::Sender<Msg>>,
    pub(super) maps: usize,
    pub(super) block: Option<Block>,
    /// Intervals per block (1: no blocks).
    block_len: usize,
}

impl Sink {
    pub(super) fn new(out: Out, tx: Option<std::sync::mpsc::Sender<Msg>>, opts: &Options) -> Sink {
        let block_len = if opts.hold_coast && !opts.dense { opts.coast_block.max(1) } else { 1 };
        Sink { out, tx, maps: 0, block: None, block_len }
    }

    fn emit(&mut self, op: Op) -> Result<()> {
        match &mut self.out {
            Out::Live { replay, queue } => {
                queue.take(Msg::Op(op));
                queue.drain(replay)
            }
            Out::Tape { ops } => {
                ops.push(op);
                Ok(())
            }
            Out::Stream { batch } => {
                batch.push(op);
                if batch.len() >= STREAM_BATCH { self.send_batch() } else { Ok(()) }
            }
        }
    }

    /// Sends a streamed recording's pending steps.
    fn send_batch(&mut self) -> Result<()> {
        let Out::Stream { batch } = &mut self.out else { return Ok(()) };
        if batch.is_empty() {
            return Ok(());
        }
        let ops = std::mem::replace(batch, Vec::with_capacity(STREAM_BATCH));
        match &self.tx {
            Some(tx) if tx.send(Msg::Ops(ops)).is_ok() => Ok(()),
            _ => Err(ReplayStopped.into()),
        }
    }

    /// Numbers the next map and emits its place among the steps.
    pub(super) fn slot(&mut self) -> Result<usize> {
        let slot = self.maps;
        self.maps += 1;
        self.emit(Op::MapSlot(slot))?;
        Ok(slot)
    }

    /// Composes `iv`'s map for `slots`: here (`Live`) or in a parallel task.
    pub(super) fn compose<'s>(&mut self, slots: Vec<usize>, iv: Interval, scope: &rayon::Scope<'s>) -> Result<()> {
        match (&mut self.out, &self.tx) {
            (Out::Live { replay, queue }, _) => {
                if let Some(m) = iv.compose() {
                    let m = std::sync::Arc::new(m);
                    for s in slots {
                        queue.take(Msg::Map(s, m.clone()));
                    }
                }
                queue.drain(replay)
            }
            (_, Some(tx)) => {
                let tx = tx.clone();
                scope.spawn(move |_| {
                    if let Some(m) = iv.compose() {
                        let m = std::sync::Arc::new(m);
                        for s in slots {
                            // A replay that stopped has its error; the recording sees it too.
                            let _ = tx.send(Msg::Map(s, m.clone()));
                        }
                    }
                });
                Ok(())
            }
            _ => bail!("the recording has nowhere to send its maps"),
        }
    }

    /// Ends the interval: its map (if any frame or guidance step entered it) is emitted; a run of
    /// held coast frames joins the open block.
    pub(super) fn flush<'s>(&mut self, iv: &mut Interval, scope: &rayon::Scope<'s>) -> Result<()> {
        let iv = std::mem::take(iv);
        if iv.jobs.is_empty() {
            return Ok(());
        }
        let held = if self.block_len > 1 { iv.held_key() } else { None };
        let Some(key) = held else {
            self.close_block(scope)?;
            let slot = self.slot()?;
            return self.compose(vec![slot], iv, scope);
        };
        let fits = self.block.as_ref().is_some_and(|b| b.ivs.first().and_then(Interval::held_key) == Some(key));
        if !fits {
            self.close_block(scope)?;
        }
        let slot = self.slot()?;
        let b = self.block.get_or_insert_with(Block::default);
        b.slots.push(slot);
        b.ivs.push(iv);
        if b.slots.len() >= self.block_len {
            self.close_block(scope)?;
        }
        Ok(())
    }

    /// Composes the open block: its middle interval's map for all of its intervals (an even block
    /// is its first intervals, odd in number, and its last on its own).
    fn close_block<'s>(&mut self, scope: &rayon::Scope<'s>) -> Result<()> {
        let Some(Block { mut slots, mut ivs }) = self.block.take() else { return Ok(()) };
        if ivs.len().is_multiple_of(2)
            && let (Some(s), Some(iv)) = (slots.pop(), ivs.pop())
        {
            self.compose(vec![s], iv, scope)?;
        }
        let mid = ivs.len() / 2;
        match ivs.into_iter().nth(mid) {
            Some(iv) => self.compose(slots, iv, scope),
            None => Ok(()),
        }
    }
}

/// What the recording itself measured.
pub(super) struct Recorded {
    pub(super) t_pdi_s: f64,
    /// Times of the PDI frame and of the frame before it \[ns\].
    pub(super) pdi_ns: (u64, u64),
    pub(super) frames: u64,
}

/// [`record_run`], then the last block of held coast intervals composed.
pub(super) fn record_all<'s>(s: &Scenario, opts: &Options, sink: &mut Sink, sc: &rayon::Scope<'s>) -> Result<Recorded> {
    let rec = record_run(s, opts, sink, sc)?;
    sink.close_block(sc)?;
    sink.send_batch()?;
    Ok(rec)
}

/// Flies the reference of `s` (the partition on the noise-free plant) and emits the covariance
/// steps along it, with the flight software's reported covariance diagonal wherever it changes
/// (the replay carries the onboard covariance by the flight software's filter code and compares).
#[allow(clippy::too_many_lines)]
fn record_run<'s>(s: &Scenario, opts: &Options, sink: &mut Sink, sc: &rayon::Scope<'s>) -> Result<Recorded> {
    let cfg = PartitionConfig::from_scenario(s);
    if cfg.gnc.needs_reference() {
        bail!("PD guidance needs the onboard reference table; LinCov supports the polynomial laws");
    }
    let spec = ErrorSpec::from_scenario(s);
    // The maps' noise weighted by the sources here, or by the replay with `split_noise`.
    let src = if opts.split_noise { Sources::all() } else { opts.sources };
    let mut plant = Plant::new(s, 0, 0, false);
    let vehicle = *plant.vehicle();
    let x0 = initial_estimate(s);
    let mut fsw: Partition<'static> = harness::flight_software(s)?;
    let frame_ns = cfg.gnc.frame_ns;
    let dt = frame_ns as f64 * 1e-9;
    let p0 = initial_covariance(&spec, &x0);
    // The recording's copy of the onboard filter carries the estimate as the flight software
    // propagates it and the interval accumulators (the replay's inputs), restored from the flight
    // software's on the frames that use them (below); the onboard covariance itself is the
    // replay's, which is compared with the flight software's there.
    let mut phat = Filter::new(x0, p0, &spec, dt);
    let fresh_interval = phat.interval_state();
    let model = *phat.model();
    let mut iv = Interval::default();
    let epoch_ns = frame_ns * u64::from(cfg.covariance_divider);
    let max_frames = (s.time.max_flight_time_s / dt).ceil() as u64;
    let every = (opts.sample_every_s / dt).round().max(1.0) as u64;
    let w_var = noise_intensities(&spec, src, dt);
    // The Moon's rotation over a frame: the flight software's (the site's frame map).
    let cycle = if opts.held_cycles > 0 { cfg.gnc.guidance_divider as usize } else { 0 };
    let block = opts.held_cycles;
    let braking_block = if opts.held_cycles > 0 { opts.held_cycles.max(opts.braking_cycles) } else { 0 };
    let mut ctx = FrameCtx {
        vehicle,
        model,
        dt,
        w: w_var,
        rz: model.moon_rotation(dt),
        cycle,
        block,
        version: 0,
        split: opts.split_noise,
    };

    let mut prev_truth = *plant.truth();
    let mut prev_cmd = interfaces::msgs::ActuatorCmd::default();
    let mut cmd_at = std::sync::Arc::new(CmdPoint::none());
    let mut propagated_ns: u64 = 0;
    let mut last_time: Option<u64> = None;
    let mut param_ds = 0.0;
    let mut param_dt = 0.0;
    let (mut near_site, mut near_map) = (false, false);
    let (mut truth_near_site, mut truth_near_map) = (false, false);
    let mut prev_phase = Phase::Coast;
    let mut below_3km = false;
    let mut t_pdi_s = f64::NAN;
    let mut pdi_ns = (0, 0);
    let mut prev_nav_omega = x0.omega;
    let mut prev_ambiguous = 0;
    let mut frames = 0;
    let mut prev_time_ns = 0;
    let lf_axes = LandingFrame::new(&plant.site().r_mcmf, s.site.approach_azimuth_deg.to_radians()).lf_to_mcmf;
    let initial_meridian = cfg.gnc.initial_meridian_rad;
    for k in 0..max_frames {
        frames = k + 1;
        let sf = plant.sensor_frame();
        let now = sf.time;
        let truth = *plant.truth();
        let nav_prev = fsw.filter().x;
        let gap = last_time.map_or(0, |l| (now.0 - l).div_ceil(frame_ns));
        last_time = Some(now.0);
        let engine_on = Vec3::from(prev_cmd.thrust_accel_body_m_s2).norm() > 0.0;
        let imu = imu_of(&sf, dt, engine_on);
        let guidance_due = fsw.gnc().next_is_guidance_frame();
        let c_prev = fsw.gnc().last_thrust_body();
        // --- The frame's propagation (truth, IMU, filter) ----------------------------------------
        let mut epoch = false;
        // The recording needs the filter's propagated (pre-update) state only at a covariance
        // epoch, a frame with an aiding sample (an update may follow) and near the range where
        // the filter switches its terrain and map models: within two frames' travel and 10 m (the
        // site's rotation moves the range by 0.1 m per frame) of it, from the estimate before
        // the frame.
        let epoch_due = gap > 0 && (propagated_ns + frame_ns) / epoch_ns > propagated_ns / epoch_ns;
        let aiding = sf.star_tracker.present
            || sf.altimeter_m.present
            || sf.trn_body_m.present
            || sf.velocimeter_body_m_s.present;
        let near_switch = (!near_site || !near_map) && {
            let r = fsw::trigger::great_circle(&nav_prev.r, &nav_prev.r_site, R_MOON_M).rho_m;
            let margin = 2.0 * nav_prev.v.norm() * dt + 10.0;
            r < spec.altimeter_near_site_range_m.max(spec.map_switch_range_m) + margin
        };
        let filter_used = epoch_due || aiding || near_switch;
        if gap > 0 {
            let inputs = PreInputs {
                x_prev: prev_truth,
                cmd_prev: prev_cmd,
                cmd_at: cmd_at.clone(),
                x_now: truth,
                nav_prev,
                imu,
                powered: prev_phase != Phase::Coast,
            };
            if opts.hold_coast && prev_phase == Phase::Coast && !engine_on {
                iv.hold(inputs, &ctx);
            } else {
                iv.push(Job::Frame(Box::new(inputs)), &ctx);
            }
            if opts.dense {
                sink.flush(&mut iv, sc)?;
            }
            // The plant's parameter processes: time and surface distance since their last step.
            param_dt += dt;
            param_ds += horizontal_surface_speed(&prev_truth.r_mci, &prev_truth.v_mci) * dt;
            // The onboard filter's state after this frame's propagation, where the recording uses
            // it: the flight software's as it stands, then the frame propagated by the same code.
            if filter_used {
                phat.restore_interval_state(&fsw.filter().interval_state());
                phat.gyro_correction(&imu.omega_raw);
                phat.propagate_frame(&imu, dt);
            }
            propagated_ns += frame_ns;
            if epoch_due {
                sink.emit(Op::PhatSync(Box::new(phat.interval_state())))?;
                sink.emit(Op::PhatPropagate)?;
                // The accumulators restart, as the propagation leaves them.
                let x = phat.x;
                phat.restore_interval_state(&fresh_interval);
                phat.x = x;
                epoch = true;
            }
        }
        let out = fsw.step(&sf);
        let tel = out.telemetry;
        if epoch {
            sink.flush(&mut iv, sc)?;
            // The plant advanced its parameters at the end of the last frame of the interval.
            sink.emit(Op::ParamStep { dt: param_dt, ds: param_ds, truth_near_site })?;
            param_dt = 0.0;
            param_ds = 0.0;
        }
        // --- Model switches: the plant's (truth range) and the filter's (estimated range) -------
        let site_t = plant.site_mci();
        let truth_range = plant.range_to_site_m();
        if !truth_near_site && truth_range < spec.altimeter_near_site_range_m {
            truth_near_site = true;
            sink.flush(&mut iv, sc)?;
            sink.emit(Op::TruthTerrainReset)?;
        }
        if !truth_near_map && truth_range <= spec.map_switch_range_m {
            truth_near_map = true;
            sink.flush(&mut iv, sc)?;
            sink.emit(Op::TruthMapReset(enu_axes(&plant.site().r_mci(0.0).normalize())))?;
        }
        let mut touched = epoch;
        let est_range = if filter_used {
            fsw::trigger::great_circle(&phat.x.r, &phat.x.r_site, R_MOON_M).rho_m
        } else {
            f64::INFINITY
        };
        if !near_site && est_range < spec.altimeter_near_site_range_m {
            near_site = true;
            sink.flush(&mut iv, sc)?;
            sink.emit(Op::PhatSync(Box::new(phat.interval_state())))?;
            sink.emit(Op::NavTerrainReset)?;
            let s_t = spec.terrain.sigma * spec.terrain_near_fraction;
            phat.reset_terrain(s_t * s_t);
            touched = true;
            // The filter's terrain model is a constant from now on: the navigation side's frame
            // maps take the filter's model as it now stands.
            ctx.model = *phat.model();
            ctx.version += 1;
        }
        if !near_map && est_range < spec.map_switch_range_m {
            near_map = true;
            sink.flush(&mut iv, sc)?;
            let e = enu_axes(&phat.x.r_site);
            sink.emit(Op::PhatSync(Box::new(phat.interval_state())))?;
            sink.emit(Op::NavMapReset(e))?;
            let [hh, vv] = spec.map_near_m;
            let cov = e * Mat3::from_diagonal(&Vec3::new(hh * hh, hh * hh, vv * vv)) * e.transpose();
            phat.reset_map(&cov);
            touched = true;
        }
        // --- Measurement updates, where and as the flight software made them ----------------------
        let tp = TruthParams {
            site: site_t,
            map: Vec3::zeros(),
            star: Vec3::zeros(),
            alt: [0.0; 3],
            trn: ErrorParams::ZERO,
            velm: ErrorParams::ZERO,
        };
        let used = |i: Sensor| {
            let r = tel.residuals[i as usize];
            r.dim > 0 && r.time == now && r.accepted
        };
        // The plant's altitude when it sampled this frame's sensors (it steps at the frame's end).
        let frame = SampleAt { frame: plant_frame(now, frame_ns), plant_alt_m: plant.altitude_m() };
        if sf.star_tracker.present && used(Sensor::StarTracker) {
            sink.flush(&mut iv, sc)?;
            let (pred, h) = fsw::nav::star_tracker_model(&phat.x);
            let ht = truth_sensitivity(&truth, &tp, |x, p| {
                let q = sim::sensors::star_tracker(x, &p.star, &Vec3::zeros());
                SMatrix::<f64, 3, 1>::from(attitude_error_body(&q, &pred))
            });
            emit_update(sink, &phat, Sensor::StarTracker, frame, &h, &ht, 0.0)?;
            touched = true;
        }
        // The altimeter samples the flight software used, and those it skipped because their model
        // was ambiguous (a case with its own onboard covariance may decide otherwise: the replay
        // applies the same rule).
        let ambiguous = tel.counters[Sensor::Altimeter as usize].unused_ambiguous;
        let skipped_ambiguous = ambiguous > prev_ambiguous;
        prev_ambiguous = ambiguous;
        if sf.altimeter_m.present && (used(Sensor::Altimeter) || skipped_ambiguous) {
            sink.flush(&mut iv, sc)?;
            let pred = fsw::nav::altimeter_model(&phat.x, near_site);
            let alt = phat.x.r.norm() - R_MOON_M;
            let near = truth_range < spec.altimeter_near_site_range_m;
            let ht = truth_sensitivity(&truth, &tp, |x, p| {
                SMatrix::<f64, 1, 1>::new(sim::sensors::altimeter(x, &p.site, near, p.alt[0], p.alt[1], p.alt[2], 0.0))
            });
            emit_update(sink, &phat, Sensor::Altimeter, frame, &pred.h, &ht, alt)?;
            touched = true;
        }
        if sf.trn_body_m.present && used(Sensor::Trn) {
            sink.flush(&mut iv, sc)?;
            let pred = fsw::nav::trn_model(&phat.x);
            let ht = truth_sensitivity(&truth, &tp, |x, p| {
                SMatrix::<f64, 3, 1>::from(sim::sensors::trn(x, &p.site, &p.map, &p.trn, &Vec3::zeros()))
            });
            emit_update(sink, &phat, Sensor::Trn, frame, &pred.h, &ht, 0.0)?;
            touched = true;
        }
        if sf.velocimeter_body_m_s.present && used(Sensor::Velocimeter) {
            sink.flush(&mut iv, sc)?;
            let pred = fsw::nav::velocimeter_model(&phat.x);
            let ht = truth_sensitivity(&truth, &tp, |x, p| {
                SMatrix::<f64, 3, 1>::from(sim::sensors::velocimeter(x, &p.velm, &Vec3::zeros()))
            });
            emit_update(sink, &phat, Sensor::Velocimeter, frame, &pred.h, &ht, 0.0)?;
            touched = true;
        }
        // The onboard covariance against the flight software's, wherever it changed: at the
        // epoch's propagation, the updates and the model resets (between them only the rate rows
        // follow the gyro correction, from the same covariance).
        if touched {
            sink.emit(Op::PhatCheck(Box::new(tel.cov_diag)))?;
        }
        let nav_now = fsw.filter().x;
        // --- PDI -----------------------------------------------------------------------------------
        let mut event = None;
        if prev_phase == Phase::Coast && tel.phase != Phase::Coast {
            sink.flush(&mut iv, sc)?;
            t_pdi_s = now.as_secs_f64();
            pdi_ns = (now.0, prev_time_ns);
            event = Some(Event::Pdi);
            let mut kv = Vec::new();
            let mut xd = Vec::new();
            if cfg.gnc.pdi_trigger != PdiTrigger::Time {
                let rg = fsw::trigger::range(cfg.gnc.pdi_trigger, &nav_now.r, &nav_now.r_site, R_MOON_M);
                if let Some(rg) = rg {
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
                    // Pre-event (coast) dynamics, β = 0 (Eq. 6.20).
                    put(T + idx::SITE, &w.cross(&site_t));
                    put(T + idx::POS, &truth.v_mci);
                    put(T + idx::VEL, &interfaces::gravity::point_mass(&truth.r_mci));
                    put(T + idx::ATT, &truth.omega_body);
                    put(T + idx::RATE, &((truth.omega_body - prev_truth.omega_body) / dt));
                    put(H + idx::SITE, &w.cross(&nav_now.r_site));
                    put(H + idx::POS, &nav_now.v);
                    put(H + idx::VEL, &(fsw::control::gravity(&nav_now.r) + nav_now.g_d));
                    put(H + idx::ATT, &nav_now.omega);
                    put(H + idx::RATE, &((nav_now.omega - prev_nav_omega) / dt));
                }
            }
            sink.emit(Op::Pdi { kv, xd })?;
        }
        let record_op = |event: Option<Event>| {
            Op::Record(Box::new(RecordOp { now, phase: tel.phase, event, truth, lf: None, contact: None }))
        };
        if !below_3km && tel.phase != Phase::Coast && plant.altitude_m() < 3000.0 {
            below_3km = true;
            sink.flush(&mut iv, sc)?;
            if event.is_none() {
                event = Some(Event::FinalDescent3Km);
            } else {
                sink.emit(record_op(Some(Event::FinalDescent3Km)))?;
            }
        }
        if prev_phase != Phase::TerminalDescent && tel.phase == Phase::TerminalDescent {
            sink.flush(&mut iv, sc)?;
            if let Some(e) = event.replace(Event::TerminalDescent) {
                sink.emit(record_op(Some(e)))?;
            }
        }
        // --- Guidance memory (rate group and phase changes) -----------------------------------------
        let phase_changed = tel.phase != prev_phase;
        // Held cycles per block. In braking the guidance Jacobian drifts on the scale of the
        // time to go (the laws' gains grow as 1/t_go²), so a block spans at most
        // 1/BRAKING_TGO_PER_BLOCK of the time to go, up to `braking_block` cycles. The interval
        // takes the block of its last job, so one that reaches past braking holds less.
        let want = if tel.phase == Phase::Braking && braking_block > block {
            let t_go = cfg.gnc.braking.target_time_s - (now.as_secs_f64() - t_pdi_s);
            let k = t_go / (BRAKING_TGO_PER_BLOCK * cycle as f64 * dt);
            if k.is_finite() && k >= 1.0 { (k as usize).clamp(block, braking_block) } else { block }
        } else {
            block
        };
        if want != ctx.block {
            ctx.block = want;
            ctx.version += 1;
        }
        if (guidance_due || phase_changed) && tel.phase != Phase::Coast {
            let g = lin::guidance_jacobian(fsw.gnc(), &nav_now, now, &c_prev);
            iv.push(Job::Guidance(Box::new(g)), &ctx);
            if opts.dense {
                sink.flush(&mut iv, sc)?;
            }
        }
        // The next frame's map needs this frame's command Jacobian unless it reuses a held map.
        let reuse = opts.hold_coast && iv.holding() && tel.phase == Phase::Coast;
        if !reuse {
            cmd_at = std::sync::Arc::new(CmdPoint::new(fsw.gnc(), &nav_now, now));
        }
        prev_phase = tel.phase;
        prev_nav_omega = nav_now.omega;
        prev_time_ns = now.0;
        // --- Records -----------------------------------------------------------------------------------
        let grid = k.is_multiple_of(every);
        if grid || event.is_some() {
            sink.flush(&mut iv, sc)?;
            sink.emit(record_op(event))?;
        }
        let psd_due = opts.check_psd_every_s.is_some_and(|e| {
            let n = (e / (epoch_ns as f64 * 1e-9)).round().max(1.0) as u64;
            epoch && (propagated_ns / epoch_ns).is_multiple_of(n)
        }) || (event.is_some() && opts.check_psd_every_s.is_some());
        if psd_due {
            sink.emit(Op::Psd(now))?;
        }
        if event.is_some() {
            sink.emit(Op::MinEig)?;
        }
        // --- The plant's frame and touchdown ------------------------------------------------------------
        prev_truth = truth;
        prev_cmd = out.cmd;
        let h0 = height_above_site(&truth.r_mci, &site_t);
        let powered = tel.phase != Phase::Coast;
        plant.step(&out.cmd);
        let h1 = height_above_site(&plant.truth().r_mci, &plant.site_mci());
        if powered && contact(h0, h1) {
            // Contact: the height above the true site is zero by definition, so the touchdown
            // dispersions are those at the (dispersed) contact time (Eq. 6.9 with the truth's
            // height as the condition and the reference's descent rate).
            sink.flush(&mut iv, sc)?;
            let up = site_t.normalize();
            let mut kv = DMatrix::<f64>::zeros(NA, 1);
            for i in 0..3 {
                kv[(T + idx::POS + i, 0)] = up[i];
                kv[(T + idx::SITE + i, 0)] = -up[i];
            }
            let w = omega_moon_mci();
            let mut xd = DMatrix::<f64>::zeros(NA, 1);
            let v_t = truth.v_mci;
            let a_t = (plant.truth().v_mci - truth.v_mci) / dt;
            for i in 0..3 {
                xd[(T + idx::POS + i, 0)] = v_t[i];
                xd[(T + idx::VEL + i, 0)] = a_t[i];
                xd[(T + idx::SITE + i, 0)] = w.cross(&site_t)[i];
                xd[(H + idx::POS + i, 0)] = nav_now.v[i];
                xd[(H + idx::VEL + i, 0)] = a_t[i];
                xd[(H + idx::SITE + i, 0)] = w.cross(&nav_now.r_site)[i];
            }
            // ΔV keeps accumulating the thrust magnitude (the engine hovers the vehicle down at
            // 1 m/s): a later contact spends more.
            let a_thr = Vec3::from(out.cmd.thrust_accel_body_m_s2).norm();
            xd[(T + idx::DV, 0)] = a_thr;
            xd[(H + idx::DV, 0)] = a_thr;
            let t_s = now.as_secs_f64();
            let rot = mcmf_to_mci(t_s, initial_meridian);
            let lf = (rot * lf_axes).transpose();
            sink.emit(Op::Record(Box::new(RecordOp {
                now,
                phase: tel.phase,
                event: Some(Event::Touchdown),
                truth,
                lf: Some(lf),
                contact: Some((dense_entries(&kv), dense_entries(&xd))),
            })))?;
            break;
        }
    }
    Ok(Recorded { t_pdi_s, pdi_ns, frames })
}

/// The plant's frame index at time `now`.
fn plant_frame(now: TimeNs, frame_ns: u64) -> u64 {
    now.0 / frame_ns
}

/// Emits a measurement update (the replay applies it, to `C_A` and the onboard covariance).
fn emit_update<const R: usize>(
    sink: &mut Sink,
    phat: &Filter,
    sensor: Sensor,
    at: SampleAt,
    h: &SMatrix<f64, R, N>,
    ht: &[(usize, SMatrix<f64, R, 1>)],
    alt_m: f64,
) -> Result<()> {
    sink.emit(Op::PhatSync(Box::new(phat.interval_state())))?;
    let ht = ht
        .iter()
        .map(|(a, v)| {
            let mut c = [0.0; 3];
            c[..R].copy_from_slice(v.as_slice());
            (*a, c)
        })
        .collect();
    sink.emit(Op::Update(Box::new(UpdateOp {
        sensor,
        frame: at.frame,
        plant_alt_m: at.plant_alt_m,
        dim: R,
        h: h.as_slice().to_vec(),
        ht,
        alt_m,
    })))
}

/// A measurement's residual as a function of the truth (for its truth sensitivity).
pub(super) struct TruthParams {
    pub(super) site: Vec3,
    pub(super) map: Vec3,
    pub(super) star: Vec3,
    pub(super) alt: [f64; 3],
    pub(super) trn: ErrorParams,
    pub(super) velm: ErrorParams,
}

/// Truth sensitivity `∂y/∂δx` of a residual `y(truth, params)` (columns: augmented indices).
pub(super) fn truth_sensitivity<const R: usize>(
    x: &TruthState,
    p: &TruthParams,
    y: impl Fn(&TruthState, &TruthParams) -> SMatrix<f64, R, 1>,
) -> Vec<(usize, SMatrix<f64, R, 1>)> {
    let mut out = Vec::new();
    let jt = lin::d_truth(|xx| y(xx, p), x);
    for k in 0..13 {
        out.push((T + idx::POS + k, jt.column(k).into_owned()));
    }
    let mut push3 = |base: usize, set: &dyn Fn(&mut TruthParams, &Vec3), at: Vec3, h: f64| {
        let j = lin::d3(
            |d| {
                let mut pp = TruthParams { ..*p };
                set(&mut pp, &(at + d));
                y(x, &pp)
            },
            &Vec3::zeros(),
            h,
        );
        for k in 0..3 {
            out.push((base + k, j.column(k).into_owned()));
        }
    };
    push3(T + idx::SITE, &|pp, v| pp.site = *v, p.site, 1.0);
    push3(T + idx::MAP, &|pp, v| pp.map = *v, p.map, 1.0);
    push3(T + idx::STAR, &|pp, v| pp.star = *v, p.star, 1e-6);
    push3(T + idx::ALT_SCALE, &|pp, v| pp.alt = [v.x, v.y, v.z], Vec3::from(p.alt), 1e-6);
    let jtrn = lin::d_xi(|xi| y(x, &TruthParams { trn: *xi, ..*p }), &p.trn);
    let jvel = lin::d_xi(|xi| y(x, &TruthParams { velm: *xi, ..*p }), &p.velm);
    for k in 0..9 {
        out.push((T + idx::TRN + k, jtrn.column(k).into_owned()));
        out.push((T + idx::VELM + k, jvel.column(k).into_owned()));
    }
    out.retain(|(_, c)| c.iter().any(|v| *v != 0.0));
    out
}

impl Clone for TruthParams {
    fn clone(&self) -> Self {
        *self
    }
}
impl Copy for TruthParams {}
