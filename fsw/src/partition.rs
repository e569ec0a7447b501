//! The fixed-step flight-software partition: one [`Partition::step`] per minor frame, from a
//! [`SensorFrame`] to an [`ActuatorCmd`] and [`Telemetry`]. Navigation feeds guidance: the PDI
//! trigger, guidance and steering see only the estimate.
//!
//! Rate groups (chosen so that a flight computer of the thesis' era could afford them):
//! * 50 Hz minor frame: input checks, gyro correction, IMU state propagation and transition
//!   accumulation (block-sparse 16×16 and 16×12 products, a few thousand multiply-adds), guidance
//!   hold, thrust command, steering;
//! * 10 Hz: guidance law (`time.guidance_divider`);
//! * 1 Hz: 91-state covariance propagation in block form and the covariance invariant check
//!   (Cholesky, ~n³/6 ≈ 9e4 multiply-adds), once per frame in which the covariance changed;
//! * sensor rates (0.5 Hz star tracker, altimeter, velocimeter; 0.1 Hz TRN): Joseph updates,
//!   O(n² m) each.
//!
//! Input integrity: a frame whose time does not advance is refused and the previous command is
//! held; gaps are counted and bridged on the last good IMU data; IMU samples that are missing,
//! non-finite or implausible are counted and replaced by the last good sample (the filter coasts
//! on the IMU); aiding samples that are non-finite, implausible, stale, repeated or out of order are
//! counted and dropped; the chi-square gate refuses outliers; a sensor that stays silent inside its
//! window is counted. Nothing here panics on data.

#![allow(clippy::indexing_slicing)] // Per-sensor arrays indexed by `Sensor as usize` (< 5) and fixed-size matrices by `idx` constants.
use crate::Vec3;
use crate::clock::{Admission, FrameClock};
use crate::config::GncConfig;
use crate::gnc::{Gnc, StepError};
use crate::nav::{
    Cov, CovarianceFault, Estimate, Filter, ImuData, IntervalState, N, altimeter_model, check_covariance, hda_model,
    idx, star_tracker_model, trn_model, velocimeter_model,
};
use crate::observe::{Decision, GuidanceCycle, Measurement, ModelSwitch, NoObserver, Observer, Pdi};
use crate::reference::ReferenceTable;
use interfaces::constants::R_MOON_M;
use interfaces::conventions::{TimeNs, attitude_error_body, enu_axes, from_thesis, lvlh_to_mci, to_thesis};
use interfaces::errspec::{ErrorSpec, WindowOn, WindowSpec, local_covariance};
use interfaces::msgs::{
    ActuatorCmd, NAV_STATES, NavState, Phase, PhaseCode, Residual, SENSOR_COUNT, Sample, Sensor, SensorCounters,
    SensorFrame, Telemetry,
};
use interfaces::scenario::Scenario;
use nalgebra::{SMatrix, SVector};

const _: () = assert!(N == NAV_STATES);

pub use crate::clock::{MAX_GAP_FRAMES, RESYNC_FRAMES};

/// Partition configuration, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PartitionConfig {
    /// Guidance and control.
    pub gnc: GncConfig,
    /// Error model.
    pub spec: ErrorSpec,
    /// Covariance propagation every this many frames.
    pub covariance_divider: u32,
    /// Chi-square gates: star tracker, altimeter, TRN, velocimeter, HDA.
    pub gates: [f64; 5],
    /// IMU limits: rate \[rad/s\], specific force \[m/s²\].
    pub imu_limits: [f64; 2],
    /// Silence threshold in sensor periods.
    pub silence_periods: u32,
    /// White noise taken while the IMU is held: attitude \[rad/√s\], velocity \[m/s/√s\].
    pub imu_hold_noise: [f64; 2],
}

impl PartitionConfig {
    /// From a scenario.
    pub fn from_scenario(s: &Scenario) -> PartitionConfig {
        let n = &s.navigation;
        PartitionConfig {
            gnc: GncConfig::from_scenario(s, false),
            spec: ErrorSpec::from_scenario(s).with_white_noise_scaled(n.filter_noise_scale),
            covariance_divider: n.covariance_divider.max(1),
            gates: [n.gate_star_tracker, n.gate_altimeter, n.gate_trn, n.gate_velocimeter, n.gate_hda],
            imu_limits: [n.imu_max_rate_deg_s * interfaces::constants::DEG_RAD, n.imu_max_accel_m_s2],
            silence_periods: n.silence_periods.max(1),
            imu_hold_noise: [
                n.imu_hold_attitude_noise_deg_rtsec * interfaces::constants::DEG_RAD,
                n.imu_hold_velocity_noise_m_s_rtsec,
            ],
        }
    }
}

/// Initial error covariance from the error model at the initial estimate (Table 8.1: DSN state in
/// LVLH with its correlations, attitude, rate, site; every parameter at its steady-state σ).
pub fn initial_covariance(spec: &ErrorSpec, x0: &Estimate) -> Cov {
    let mut p = Cov::zeros();
    // Vehicle translational state: LVLH → MCI.
    let lv = spec.dsn_covariance_lvlh();
    let l = lvlh_to_mci(&x0.r, &x0.v);
    let mut t = SMatrix::<f64, 6, 6>::zeros();
    t.fixed_view_mut::<3, 3>(0, 0).copy_from(&l);
    t.fixed_view_mut::<3, 3>(3, 3).copy_from(&l);
    let pm = t * lv * t.transpose();
    p.fixed_view_mut::<3, 3>(idx::POS, idx::POS).copy_from(&pm.fixed_view::<3, 3>(0, 0));
    p.fixed_view_mut::<3, 3>(idx::POS, idx::VEL).copy_from(&pm.fixed_view::<3, 3>(0, 3));
    p.fixed_view_mut::<3, 3>(idx::VEL, idx::POS).copy_from(&pm.fixed_view::<3, 3>(3, 0));
    p.fixed_view_mut::<3, 3>(idx::VEL, idx::VEL).copy_from(&pm.fixed_view::<3, 3>(3, 3));
    let local = |h: f64, v: f64| local_covariance(&enu_axes(&x0.r_site), h, v);
    p.fixed_view_mut::<3, 3>(idx::SITE, idx::SITE).copy_from(&local(spec.ic_site_m[0], spec.ic_site_m[1]));
    p.fixed_view_mut::<3, 3>(idx::MAP, idx::MAP).copy_from(&spec.far_map_covariance(&enu_axes(&x0.r_site)));
    for k in 0..3 {
        p[(idx::ATT + k, idx::ATT + k)] = spec.ic_attitude_rad * spec.ic_attitude_rad;
        p[(idx::RATE + k, idx::RATE + k)] = spec.ic_rate_rad_s * spec.ic_rate_rad_s;
    }
    // A tiny ΔV variance keeps P positive definite before the first thrust.
    p[(idx::DV, idx::DV)] = 1e-12;
    let model = crate::nav::MarkovModel::new(spec);
    for j in (idx::MAP + 3)..N {
        let s = model.sigma(j - crate::nav::NC);
        // Parameters with zero σ (e.g. a 0 % velocimeter scale) get a floor far below any
        // physical value so that P stays positive definite.
        p[(j, j)] = (s * s).max(1e-30);
    }
    p
}

/// The navigation message guidance consumes, from the estimate.
pub fn nav_state(x: &Estimate, now: TimeNs) -> NavState {
    NavState {
        time: now,
        r_mci_m: x.r.into(),
        v_mci_m_s: x.v.into(),
        q_body_to_mci: to_thesis(&x.q),
        omega_body_rad_s: x.omega.into(),
        r_site_mci_m: x.r_site.into(),
        g_d_mci_m_s2: x.g_d.into(),
        thrust_scale: x.thr.scale.into(),
        thrust_misalignment_rad: x.thr.misalignment.into(),
        thrust_bias_m_s2: x.thr.bias.into(),
    }
}

/// Why a partition refused its configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PartitionError {
    /// Guidance and control refused it (PD guidance without a reference table).
    Guidance(StepError),
    /// The initial covariance the error model gives is not finite, symmetric and positive
    /// definite.
    InitialCovariance(CovarianceFault),
    /// The initial estimate is not finite or its attitude is not a unit quaternion.
    InitialEstimate,
}

impl core::fmt::Display for PartitionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PartitionError::Guidance(e) => write!(f, "guidance refused its configuration: {e:?}"),
            PartitionError::InitialCovariance(e) => {
                write!(
                    f,
                    "the error model's initial covariance fails its check ({e:?}): it is built from the \
                     initial_conditions, environment.map_error and every Markov sigma; a spread of \
                     variances wider than double precision carries (about 1e16) makes it singular"
                )
            }
            PartitionError::InitialEstimate => f.write_str("the initial estimate is not finite or not normalized"),
        }
    }
}

/// A measurement about to be processed: what its report carries besides the Jacobian and the
/// outcome.
struct Pending {
    sensor: Sensor,
    time: TimeNs,
    r_var: f64,
    predicted: [f64; 4],
    /// The estimate's altitude before the update (the altimeter's noise level is taken there).
    altitude_m: f64,
}

/// One frame's output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameOutput {
    /// The command for the coming frame.
    pub cmd: ActuatorCmd,
    /// Telemetry.
    pub telemetry: Telemetry,
}

/// The partition.
#[derive(Clone, Debug)]
pub struct Partition<'r> {
    cfg: PartitionConfig,
    filter: Filter,
    gnc: Gnc<'r>,
    propagated_ns: u64,
    clock: FrameClock,
    last_imu: ImuData,
    counters: [SensorCounters; SENSOR_COUNT],
    residuals: [Residual; SENSOR_COUNT],
    last_sample: [Option<TimeNs>; SENSOR_COUNT],
    frames_since_sample: [u64; SENSOR_COUNT],
    silent: [bool; SENSOR_COUNT],
    near_site: bool,
    near_map: bool,
    frames_rejected_time: u32,
    frames_missed: u32,
    guidance_rejects: u32,
    last_cmd: ActuatorCmd,
    t_pdi: TimeNs,
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl<'r> Partition<'r> {
    /// A partition starting from the initial estimate `x0` (the ground's state vector) with the
    /// scenario's initial covariance. `reference` is needed when a phase flies PD guidance.
    pub fn new(
        cfg: PartitionConfig,
        x0: Estimate,
        reference: Option<&'r ReferenceTable>,
    ) -> Result<Partition<'r>, PartitionError> {
        let gnc = Gnc::new(cfg.gnc, reference).map_err(PartitionError::Guidance)?;
        let frame_s = cfg.gnc.frame_ns as f64 * 1e-9;
        let p0 = initial_covariance(&cfg.spec, &x0);
        let filter = Filter::new(x0, p0, &cfg.spec, frame_s);
        check_covariance(&filter.p).map_err(PartitionError::InitialCovariance)?;
        if !x0.is_valid() {
            return Err(PartitionError::InitialEstimate);
        }
        Ok(Partition {
            cfg,
            filter,
            gnc,
            propagated_ns: 0,
            clock: FrameClock::new(cfg.gnc.frame_ns),
            last_imu: ImuData { omega_raw: x0.omega, accel_raw: Vec3::zeros(), engine_on: false },
            counters: [SensorCounters::default(); SENSOR_COUNT],
            residuals: [Residual::default(); SENSOR_COUNT],
            last_sample: [None; SENSOR_COUNT],
            frames_since_sample: [0; SENSOR_COUNT],
            silent: [false; SENSOR_COUNT],
            near_site: false,
            near_map: false,
            frames_rejected_time: 0,
            frames_missed: 0,
            guidance_rejects: 0,
            last_cmd: ActuatorCmd::default(),
            t_pdi: TimeNs(u64::MAX),
        })
    }

    /// The filter.
    pub fn filter(&self) -> &Filter {
        &self.filter
    }

    /// The guidance and control partition.
    pub fn gnc(&self) -> &Gnc<'r> {
        &self.gnc
    }

    /// Per-sensor counters.
    pub fn counters(&self) -> &[SensorCounters; SENSOR_COUNT] {
        &self.counters
    }

    fn frame_s(&self) -> f64 {
        self.cfg.gnc.frame_ns as f64 * 1e-9
    }

    /// The frame's IMU data, and whether it was measured: a sample that is missing, malformed,
    /// mistimed or implausible is refused (counted) and the last good one held.
    fn imu_sample<O: Observer + ?Sized>(
        &mut self,
        s: &Sample<interfaces::msgs::ImuSample>,
        now: TimeNs,
        obs: &mut O,
    ) -> (ImuData, bool) {
        let c = &mut self.counters[Sensor::Imu as usize];
        if !s.well_formed() {
            c.rejected_invalid = c.rejected_invalid.saturating_add(1);
            obs.sample_refused(Sensor::Imu, s.time);
            return (self.last_imu, false);
        }
        if !s.is_present() {
            c.silences = c.silences.saturating_add(1);
            return (self.last_imu, false);
        }
        if s.time != now {
            c.rejected_time = c.rejected_time.saturating_add(1);
            obs.sample_refused(Sensor::Imu, s.time);
            return (self.last_imu, false);
        }
        let dt = self.cfg.gnc.frame_ns as f64 * 1e-9;
        let w = Vec3::from(s.value.delta_theta_body_rad) / dt;
        let a = Vec3::from(s.value.delta_v_body_m_s) / dt;
        let ok = finite(&s.value.delta_theta_body_rad)
            && finite(&s.value.delta_v_body_m_s)
            && w.norm() <= self.cfg.imu_limits[0]
            && a.norm() <= self.cfg.imu_limits[1];
        if !ok {
            c.rejected_invalid = c.rejected_invalid.saturating_add(1);
            obs.sample_refused(Sensor::Imu, s.time);
            return (self.last_imu, false);
        }
        c.accepted = c.accepted.saturating_add(1);
        let imu = ImuData { omega_raw: w, accel_raw: a, engine_on: false };
        self.last_imu = imu;
        (imu, true)
    }

    /// Checks an aiding sample's time: after the last one of its sensor, and no older than one
    /// frame. Counts and returns false when refused.
    fn fresh<O: Observer + ?Sized>(&mut self, sensor: Sensor, t: TimeNs, now: TimeNs, obs: &mut O) -> bool {
        let i = sensor as usize;
        let stale = t.0.saturating_add(self.cfg.gnc.frame_ns) < now.0 || t > now;
        let repeated = self.last_sample[i].is_some_and(|last| t <= last);
        if stale || repeated {
            self.counters[i].rejected_time = self.counters[i].rejected_time.saturating_add(1);
            obs.sample_refused(sensor, t);
            return false;
        }
        self.last_sample[i] = Some(t);
        self.frames_since_sample[i] = 0;
        self.silent[i] = false;
        true
    }

    /// Whether an aiding sample was delivered and is fresh: a malformed presence flag is counted
    /// as invalid, a stale or repeated time as refused for time.
    fn delivered<T, O: Observer + ?Sized>(&mut self, sensor: Sensor, s: &Sample<T>, now: TimeNs, obs: &mut O) -> bool {
        if !s.well_formed() {
            self.invalid(sensor, s.time, obs);
            return false;
        }
        s.is_present() && self.fresh(sensor, s.time, now, obs)
    }

    fn invalid<O: Observer + ?Sized>(&mut self, sensor: Sensor, t: TimeNs, obs: &mut O) {
        let c = &mut self.counters[sensor as usize];
        c.rejected_invalid = c.rejected_invalid.saturating_add(1);
        obs.sample_refused(sensor, t);
    }

    fn record(&mut self, sensor: Sensor, t: TimeNs, out: crate::nav::UpdateOutcome, dim: u8) {
        let i = sensor as usize;
        let accepted = u32::from(out.accepted);
        self.residuals[i] = Residual { time: t, value: out.residual, nis: out.nis, dim: u32::from(dim), accepted };
        let c = &mut self.counters[i];
        if out.accepted {
            c.accepted = c.accepted.saturating_add(1);
        } else {
            c.rejected_gate = c.rejected_gate.saturating_add(1);
        }
    }

    fn estimated_altitude(&self) -> f64 {
        self.filter.x.r.norm() - R_MOON_M
    }

    fn estimated_range(&self) -> f64 {
        estimated_range(&self.filter.x)
    }

    /// The measurement-model switches, latched once on the estimated range to the site (the
    /// rules are the error model's: [`ErrorSpec::altimeter_site_relative`],
    /// [`ErrorSpec::near_map`]).
    fn model_switches<O: Observer + ?Sized>(&mut self, obs: &mut O) {
        // Both latched: nothing left to decide (and no range to evaluate).
        if self.near_site && self.near_map {
            return;
        }
        let range = self.estimated_range();
        let spec = &self.cfg.spec;
        let (site_relative, near_map) = (spec.altimeter_site_relative(range), spec.near_map(range));
        if !self.near_site && site_relative {
            self.near_site = true;
            obs.model_switch(ModelSwitch::NearSiteTerrain, &self.filter);
            self.filter.enter_near_site_terrain();
        }
        if !self.near_map && near_map {
            self.near_map = true;
            obs.model_switch(ModelSwitch::NearMap, &self.filter);
            self.filter.enter_near_map();
        }
    }

    fn aiding<O: Observer + ?Sized>(&mut self, f: &SensorFrame, obs: &mut O) {
        let now = f.time;
        // The error specification is read where used, not copied (it is a kilobyte, every frame).
        let [g_st, g_alt, g_trn, g_vel, g_hda] = self.cfg.gates;
        self.model_switches(obs);
        let st = f.star_tracker;
        if self.delivered(Sensor::StarTracker, &st, now, obs) {
            let qn = libm::sqrt(st.value.iter().map(|c| c * c).sum::<f64>());
            if !finite(&st.value) || (qn - 1.0).abs() > 1e-3 {
                self.invalid(Sensor::StarTracker, st.time, obs);
            } else {
                let (pred, h) = star_tracker_model(&self.filter.x);
                let y = SVector::<f64, 3>::from(attitude_error_body(&from_thesis(st.value), &pred));
                let var = self.cfg.spec.star_tracker_noise_rad * self.cfg.spec.star_tracker_noise_rad;
                let m = self.pending(Sensor::StarTracker, st.time, var, to_thesis(&pred));
                self.measure(m, &y, &h, g_st, obs);
            }
        }
        let alt = f.altimeter_m;
        if self.delivered(Sensor::Altimeter, &alt, now, obs) {
            if !alt.value.is_finite() || !(-1e3..=1e6).contains(&alt.value) {
                self.invalid(Sensor::Altimeter, alt.time, obs);
            } else {
                let pred = altimeter_model(&self.filter.x, self.near_site);
                let sigma = self.cfg.spec.altimeter_noise_m(self.estimated_altitude());
                let y = SVector::<f64, 1>::new(alt.value - pred.z[0]);
                let predicted = [pred.z[0], 0.0, 0.0, 0.0];
                let m = self.pending(Sensor::Altimeter, alt.time, sigma * sigma, predicted);
                if altimeter_model_ambiguous(&self.filter.x, &self.filter.p, &self.cfg.spec) {
                    // Near the switch range the altimeter may already see the site's terrain
                    // while the filter still models the far terrain, or the reverse: a sample
                    // there is valid but its model is unknown, so it is not used (and counted).
                    let c = &mut self.counters[Sensor::Altimeter as usize];
                    c.unused_ambiguous = c.unused_ambiguous.saturating_add(1);
                    self.report(&m, &pred.h, [0.0; 3], f64::NAN, Decision::Ambiguous, &[], None, obs);
                } else {
                    self.measure(m, &y, &pred.h, g_alt, obs);
                }
            }
        }
        let trn_noise = self.cfg.spec.trn.noise;
        self.vector_update(Sensor::Trn, &f.trn_body_m, now, 1e7, trn_model, trn_noise, g_trn, obs);
        let vel_noise = self.cfg.spec.velocimeter.noise;
        self.vector_update(
            Sensor::Velocimeter,
            &f.velocimeter_body_m_s,
            now,
            1e4,
            velocimeter_model,
            vel_noise,
            g_vel,
            obs,
        );
        // A position relative to the site more than 1000 km long is not a scan of the hazard field.
        let hda_noise = self.cfg.spec.hda.noise;
        self.vector_update(Sensor::Hda, &f.hda_body_m, now, 1e6, hda_model, hda_noise, g_hda, obs);
    }

    /// A three-axis aiding measurement: freshness, plausibility (norm below `max_norm`), then the
    /// gated Joseph update with `model` and white noise `sigma` per axis.
    fn vector_update<O: Observer + ?Sized>(
        &mut self,
        sensor: Sensor,
        sample: &Sample<[f64; 3]>,
        now: TimeNs,
        max_norm: f64,
        model: fn(&Estimate) -> crate::nav::Prediction<3>,
        sigma: f64,
        gate: f64,
        obs: &mut O,
    ) {
        if !self.delivered(sensor, sample, now, obs) {
            return;
        }
        if !finite(&sample.value) || Vec3::from(sample.value).norm() > max_norm {
            self.invalid(sensor, sample.time, obs);
            return;
        }
        let pred = model(&self.filter.x);
        let y = Vec3::from(sample.value) - Vec3::new(pred.z[0], pred.z[1], pred.z[2]);
        let predicted = [pred.z[0], pred.z[1], pred.z[2], 0.0];
        let m = self.pending(sensor, sample.time, sigma * sigma, predicted);
        self.measure(m, &SVector::<f64, 3>::from(y), &pred.h, gate, obs);
    }

    fn pending(&self, sensor: Sensor, time: TimeNs, r_var: f64, predicted: [f64; 4]) -> Pending {
        Pending { sensor, time, r_var, predicted, altitude_m: self.estimated_altitude() }
    }

    /// The gated Joseph update of one measurement, counted and reported to `obs` with the
    /// filter's interval state from before it.
    fn measure<const M: usize, O: Observer + ?Sized>(
        &mut self,
        m: Pending,
        y: &SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        gate: f64,
        obs: &mut O,
    ) {
        let before = self.filter.interval_state();
        let r = SMatrix::<f64, M, M>::identity() * m.r_var;
        let (out, gain) = self.filter.update_with_gain(y, h, &r, gate);
        self.record(m.sensor, m.time, out, M as u8);
        let decision = if out.accepted { Decision::Used } else { Decision::Gated };
        let gain = gain.as_ref().map_or(&[][..], |k| k.as_slice());
        self.report(&m, h, out.residual, out.nis, decision, gain, Some(&before), obs);
    }

    /// Reports a measurement to `obs` (with the filter's interval state from before its update,
    /// or as it stands when nothing was updated).
    #[allow(clippy::too_many_arguments)]
    fn report<const M: usize, O: Observer + ?Sized>(
        &self,
        m: &Pending,
        h: &SMatrix<f64, M, N>,
        residual: [f64; 3],
        nis: f64,
        decision: Decision,
        gain: &[f64],
        before: Option<&IntervalState>,
        obs: &mut O,
    ) {
        let event = Measurement {
            sensor: m.sensor,
            time: m.time,
            dim: M,
            h: h.as_slice(),
            r_var: m.r_var,
            altitude_m: m.altitude_m,
            predicted: m.predicted,
            residual,
            nis,
            decision,
        };
        match before {
            Some(b) => obs.measurement(&event, gain, b),
            None => obs.measurement(&event, gain, &self.filter.interval_state()),
        }
    }

    fn silence_check(&mut self) {
        let alt = self.estimated_altitude();
        let rel = self.filter.x.r - self.filter.x.r_site;
        let slant = rel.norm();
        // Only count silence when the estimate is inside the window by more than its own 3σ
        // uncertainty in the window's quantity (plus 5 m): near a window edge the plant (which
        // uses the truth) and the filter may legitimately disagree about whether the sensor
        // should be on. The margins are evaluated only for a window that holds the estimate
        // itself: outside it, no positive margin can put the estimate inside.
        let p = &self.filter.p;
        let sigma_along =
            |u: &Vec3, block: &nalgebra::Matrix3<f64>| libm::sqrt((u.transpose() * block * u)[(0, 0)].max(0.0));
        let p_rr = || p.fixed_view::<3, 3>(idx::POS, idx::POS).into_owned();
        let alt_margin = || 3.0 * sigma_along(&self.filter.x.r.normalize(), &p_rr()) + 5.0;
        // The slant range's: of the position relative to the site, along the line of sight.
        let slant_margin = || {
            let p_rel = p_rr() + p.fixed_view::<3, 3>(idx::SITE, idx::SITE)
                - p.fixed_view::<3, 3>(idx::POS, idx::SITE)
                - p.fixed_view::<3, 3>(idx::SITE, idx::POS);
            3.0 * sigma_along(&(rel / slant.max(1e-9)), &p_rel) + 5.0
        };
        let (mut alt_m, mut slant_m) = (None, None);
        let spec = &self.cfg.spec;
        let windows: [(Sensor, WindowSpec); 5] = [
            (Sensor::StarTracker, spec.star_tracker),
            (Sensor::Altimeter, spec.altimeter_window),
            (Sensor::Trn, spec.trn_window),
            (Sensor::Velocimeter, spec.velocimeter_window),
            (Sensor::Hda, spec.hda_window),
        ];
        let frame_s = self.frame_s();
        for (sensor, w) in windows {
            let i = sensor as usize;
            let c = &self.counters[i];
            // A sensor with a sample limit that has delivered them all is done, not silent.
            let done = w.max_samples != 0
                && c.accepted.saturating_add(c.rejected_gate).saturating_add(c.rejected_invalid) >= w.max_samples;
            let inside = !done && {
                let (value, margin) = match w.on {
                    WindowOn::Altitude if w.contains(alt) => (alt, *alt_m.get_or_insert_with(alt_margin)),
                    WindowOn::SlantRange if w.contains(slant) => (slant, *slant_m.get_or_insert_with(slant_margin)),
                    _ => (f64::NAN, 0.0),
                };
                w.contains(value - margin) && w.contains(value + margin)
            };
            if !inside {
                self.frames_since_sample[i] = 0;
                continue;
            }
            self.frames_since_sample[i] = self.frames_since_sample[i].saturating_add(1);
            let limit = (w.period_s / frame_s) as u64 * u64::from(self.cfg.silence_periods);
            if !self.silent[i] && self.frames_since_sample[i] > limit {
                self.silent[i] = true;
                self.counters[i].silences = self.counters[i].silences.saturating_add(1);
            }
        }
    }

    /// One minor frame.
    pub fn step(&mut self, f: &SensorFrame) -> FrameOutput {
        self.step_observed(f, &mut NoObserver)
    }

    /// One minor frame, reporting what the partition does to `obs` ([`Observer`]). The frame's
    /// index and time are checked against the partition's clock first ([`crate::clock`]): a frame
    /// refused for them is counted and answered with the last command.
    pub fn step_observed<O: Observer + ?Sized>(&mut self, frame: &SensorFrame, obs: &mut O) -> FrameOutput {
        let admission = self.clock.admit(frame.frame, frame.time);
        // Every time in the frame on the partition's base (the same as the frame's own until the
        // source's clock moves).
        let f = &self.clock.to_internal(frame);
        let now = f.time;
        let gap = match admission {
            Admission::Refused => {
                self.frames_rejected_time = self.frames_rejected_time.saturating_add(1);
                obs.frame_refused(now);
                return self.output(f);
            }
            Admission::First => None,
            Admission::Accepted { frames, elapsed_ns } | Admission::Resynchronised { frames, elapsed_ns } => {
                Some((frames, elapsed_ns))
            }
        };
        obs.frame_start(now, &self.filter, &self.gnc);
        self.propagate(f, gap, obs);
        obs.propagated(&self.filter);
        self.aiding(f, obs);
        let _ = self.filter.end_of_frame_check();
        self.silence_check();
        self.guide(now, obs);
        self.output(f)
    }

    /// The frame's propagation over the `gap` since the last accepted frame (frames, time; none
    /// for the first frame): one step per frame, or, for a gap longer than [`MAX_GAP_FRAMES`],
    /// that many equal steps (bounded work; the estimate stays on time); the covariance at each
    /// epoch crossed.
    fn propagate<O: Observer + ?Sized>(&mut self, f: &SensorFrame, gap: Option<(u64, u64)>, obs: &mut O) {
        let now = f.time;
        let frame_ns = self.cfg.gnc.frame_ns;
        let (gap_frames, elapsed_ns) = gap.unwrap_or((0, 0));
        if gap_frames > 1 {
            self.frames_missed = self.frames_missed.saturating_add((gap_frames - 1).min(u64::from(u32::MAX)) as u32);
        }
        let (mut imu, measured) =
            if gap_frames == 0 { (self.last_imu, true) } else { self.imu_sample(&f.imu, now, obs) };
        // Time the IMU did not measure: the frames bridged before this one, and this one's too
        // when its sample was refused (the last good sample is held over it).
        let held_ns = if measured { elapsed_ns.saturating_sub(frame_ns) } else { elapsed_ns };
        // The engine state over the frame just ended is the one last commanded.
        imu.engine_on = Vec3::from(self.last_cmd.thrust_accel_body_m_s2).norm() > 0.0;
        let steps = gap_frames.min(MAX_GAP_FRAMES);
        let epoch_ns = frame_ns.saturating_mul(u64::from(self.cfg.covariance_divider));
        for i in 0..steps {
            // Equal shares of the elapsed time (in u128: no product overflows).
            let share = |j: u64| (u128::from(elapsed_ns) * u128::from(j) / u128::from(steps)) as u64;
            let step_ns = share(i + 1) - share(i);
            self.filter.gyro_correction(&imu.omega_raw);
            obs.propagation_step(&imu, &self.filter.x, step_ns);
            self.filter.propagate_frame(&imu, step_ns as f64 * 1e-9);
            if held_ns > 0 {
                // The step's share of the held time (in u128: no product overflows).
                let held_step_ns = (u128::from(step_ns) * u128::from(held_ns) / u128::from(elapsed_ns.max(1))) as u64;
                obs.imu_held(held_step_ns);
                let [att, vel] = self.cfg.imu_hold_noise;
                self.filter.add_unmeasured_motion(held_step_ns as f64 * 1e-9, att, vel);
            }
            let before = self.propagated_ns / epoch_ns;
            self.propagated_ns = self.propagated_ns.saturating_add(step_ns);
            if self.propagated_ns / epoch_ns > before {
                obs.covariance_epoch(&self.filter);
                self.filter.propagate_covariance();
            }
        }
    }

    /// Guidance and control on the estimate: the command for the coming frame (the previous one
    /// held if guidance refuses the estimate), and the PDI, phase changes and guidance cycles
    /// reported.
    fn guide<O: Observer + ?Sized>(&mut self, now: TimeNs, obs: &mut O) {
        let nav = nav_state(&self.filter.x, now);
        let phase_before = self.gnc.phase();
        let last_thrust_body = self.gnc.last_thrust_body();
        match self.gnc.step(&nav) {
            Ok(out) => {
                self.last_cmd = out.cmd;
                let tel = out.telemetry;
                if let Some(t) = tel.t_pdi {
                    self.t_pdi = t;
                }
                if tel.phase != phase_before {
                    if phase_before == Phase::Coast {
                        obs.pdi(&Pdi { time: now, range: tel.trigger });
                    }
                    obs.phase_change(now, phase_before, tel.phase);
                }
                if tel.guidance_ran {
                    let cycle = GuidanceCycle { time: now, phase: tel.phase, last_thrust_body, command: tel.guidance };
                    obs.guidance(&cycle, &self.gnc);
                }
            }
            Err(_) => {
                self.guidance_rejects = self.guidance_rejects.saturating_add(1);
                self.last_cmd.time = now;
            }
        }
    }

    /// The output answering frame `f`: the command for the coming frame and the telemetry.
    fn output(&self, f: &SensorFrame) -> FrameOutput {
        let now = f.time;
        let x = &self.filter.x;
        let cov_diag: [f64; NAV_STATES] = self.filter.diagonal();
        let block = self.filter.pos_vel_att_block();
        FrameOutput {
            cmd: ActuatorCmd { frame: f.frame, ..self.last_cmd },
            telemetry: Telemetry {
                time: now,
                frame: f.frame,
                phase: PhaseCode::of(self.gnc.phase()),
                held: 0,
                t_pdi: self.t_pdi,
                nav: nav_state(x, now),
                dv_estimate_m_s: x.dv,
                cov_diag,
                cov_pos_vel_att: block,
                counters: self.counters,
                residuals: self.residuals,
                frames_rejected_time: self.frames_rejected_time,
                frames_missed: self.frames_missed,
                covariance_faults: self.filter.covariance_faults,
                guidance_rejects: self.guidance_rejects,
                time_resyncs: self.clock.resyncs(),
                reserved: 0,
            },
        }
    }
}

/// The estimated great-circle range to the site on the mean sphere \[m\]: what the partition's
/// model switches and the altimeter's ambiguity rule compare with their ranges.
pub fn estimated_range(x: &Estimate) -> f64 {
    crate::trigger::great_circle_m(&x.r, &x.r_site, R_MOON_M)
}

/// Whether the estimated range to the site (from the estimate `x`) is within 3σ (of its own
/// uncertainty in `p`, horizontal, relative to the site) of the range at which the altimeter's
/// terrain switches from the far terrain to the site's (`spec.altimeter_near_site_range_m`):
/// the vehicle may be on either side, so the measurement model is ambiguous and the partition
/// does not use the sample (never if that range is zero: no switch). A pure function of the filter's state, so that an analysis
/// replaying the filter (LinCov) makes the same decision with its own covariance.
pub fn altimeter_model_ambiguous(x: &Estimate, p: &Cov, spec: &ErrorSpec) -> bool {
    let range_m = estimated_range(x);
    let switch_m = spec.altimeter_near_site_range_m;
    // A switch range of zero is no switch: the altimeter never becomes site-relative.
    if switch_m <= 0.0 {
        return false;
    }
    let up = x.r_site.normalize();
    let d = x.r - x.r_site;
    let horiz = d - up * d.dot(&up);
    let n = horiz.norm();
    if n < 1e-6 {
        return false;
    }
    let hdir = horiz / n;
    let pp = p.fixed_view::<3, 3>(idx::POS, idx::POS);
    let ss = p.fixed_view::<3, 3>(idx::SITE, idx::SITE);
    let ps = p.fixed_view::<3, 3>(idx::POS, idx::SITE);
    let rel = pp + ss - ps - ps.transpose();
    let var = (hdir.transpose() * rel * hdir)[(0, 0)].max(0.0);
    (range_m - switch_m).abs() < 3.0 * libm::sqrt(var)
}
