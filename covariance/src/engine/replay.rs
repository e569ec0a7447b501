//! The covariance steps along a reference ([`Op`]) and the replay that applies them with one
//! case's error levels ([`Replay`]), and the records it makes.

use crate::engine::noise::{FastQ, NOISE_KINDS, kind_weights};
use crate::engine::options::Options;
use crate::engine::propagate::{
    PSD_TOL, mat3_of, min_rel_eig, propagate, propagate_dense, psd_within, quad, reset_block, rows3, scale_sym, shape,
    update_ca,
};
use crate::engine::records::{Event, LandingBlocks, Record, to_cov3};
use crate::layout::{H, M, N, NA, T, loc};
use crate::lin::LocalRows;
use crate::sources::Group;
use anyhow::{Result, bail};
use fsw::nav::{Filter, IntervalState, MarkovModel, idx};
use fsw::partition::{PartitionConfig, initial_covariance};
use harness::initial_estimate;
use interfaces::Mat3;
use interfaces::conventions::{TimeNs, lvlh_to_mci, omega_moon_mci};
use interfaces::errspec::ErrorSpec;
use interfaces::msgs::{Phase, Sensor};
use interfaces::scenario::{PdiTrigger, Scenario};
use nalgebra::{DMatrix, SMatrix, SVector};
use sim::dynamics::TruthState;
use sim::processes::Markov3;
use sim::schedule::Schedules;

/// One covariance interval's map as the replay applies it (see [`propagate`]).
pub(crate) struct MapOp {
    pub(crate) phi: LocalRows<{ loc::NF }>,
    /// Per noise kind, or one (the sum).
    pub(crate) q: Vec<FastQ>,
    pub(crate) slow: Vec<f64>,
    pub(crate) rot_t: Mat3,
    pub(crate) rot_h: Mat3,
    /// The nonzero entries of `phi` by local column, (column, rows), if they are few enough for
    /// the sparse product to be the cheaper (the coast's maps: about a tenth of the entries).
    pub(crate) sparse: Option<Vec<(usize, Vec<usize>)>>,
}

impl MapOp {
    pub(crate) fn new(phi: LocalRows<{ loc::NF }>, q: Vec<FastQ>, slow: Vec<f64>, rot_t: Mat3, rot_h: Mat3) -> MapOp {
        let nnz = phi.iter().filter(|v| **v != 0.0).count();
        // An axpy per nonzero against the blocked product of the dense rows: the sparse form
        // wins below about a quarter of the entries.
        let sparse = (4 * nnz <= loc::NF * loc::NL).then(|| {
            (0..loc::NL)
                .map(|l| (l, (0..loc::NF).filter(|&i| phi[(i, l)] != 0.0).collect::<Vec<_>>()))
                .filter(|(_, r)| !r.is_empty())
                .collect()
        });
        MapOp { phi, q, slow, rot_t, rot_h, sparse }
    }
}

/// A measurement the flight software used on the reference: its sensor, frame, filter
/// sensitivity (`dim × N`, column-major), truth sensitivity and the altitude its noise level
/// depends on.
pub(crate) struct UpdateOp {
    pub(crate) sensor: Sensor,
    pub(crate) frame: u64,
    pub(crate) dim: usize,
    pub(crate) h: Vec<f64>,
    pub(crate) ht: Vec<(usize, [f64; 3])>,
    pub(crate) alt_m: f64,
}

impl UpdateOp {
    /// Whether the plant of a case whose schedules decided `due_at` at the last sampling epoch
    /// ([`Replay::due_at`]) makes this sample (its schedule samples a subset of the recorded
    /// frames: [`sim::schedule::SensorSchedule::subset_of`]).
    pub(crate) fn sampled_by(&self, due_at: &[Option<u64>; 5]) -> bool {
        (self.sensor as usize).checked_sub(1).and_then(|i| due_at.get(i)).is_some_and(|d| *d == Some(self.frame))
    }
}

/// A sparse augmented vector: (index, value).
type Sparse = Vec<(usize, f64)>;

/// A record: its time, phase, event, the reference truth (for the local frame), and at contact
/// the landing frame and the contact shaping vectors (Eq. 6.9).
pub(crate) struct RecordOp {
    pub(crate) now: TimeNs,
    pub(crate) phase: Phase,
    pub(crate) event: Option<Event>,
    pub(crate) truth: TruthState,
    pub(crate) lf: Option<Mat3>,
    pub(crate) contact: Option<(Sparse, Sparse)>,
}

/// One step of the covariance arithmetic along the reference, in the order the run makes it.
/// Everything that depends on the reference trajectory (maps, sensitivities, schedule, event
/// geometry) is in the step; everything that depends on the error levels (initial covariances,
/// noise, Markov variances, gains) is the replay's.
pub(crate) enum Op {
    /// `C ← Φ C Φᵀ + Q` with the interval's map (shared by a block of held coast intervals).
    Map(std::sync::Arc<MapOp>),
    /// A sampling epoch of the plant's sensors (frame `frame`, the truth at `plant_alt_m`): the
    /// case's schedules decide which of its sensors sample there ([`sim::schedule`]).
    SampleEpoch { frame: u64, plant_alt_m: f64, plant_range_m: f64 },
    /// The plant's parameter processes advanced over `dt` seconds and `ds` metres of surface.
    ParamStep { dt: f64, ds: f64, truth_near_site: bool },
    /// The plant switched to the near-site terrain bias.
    TruthTerrainReset,
    /// The plant switched to the near map (local axes at the site).
    TruthMapReset(Mat3),
    /// The filter switched to the near-site terrain model.
    NavTerrainReset,
    /// The filter switched to the near map (local axes at its estimated site).
    NavMapReset,
    /// The onboard filter's interval accumulators and estimate as the flight filter's stood.
    PhatSync(Box<IntervalState>),
    /// The onboard covariance's pending rate rows written (the flight's gate refused a
    /// measurement after computing its innovation covariance).
    PhatFlush,
    /// The onboard covariance propagated over the interval.
    PhatPropagate,
    /// The flight software's onboard covariance diagonal as it reported it at this point (the
    /// replay of the recorded filter configuration compares its own with it).
    PhatCheck(Box<[f64; N]>),
    /// A measurement update.
    Update(Box<UpdateOp>),
    /// PDI: the shaping vectors of the recorded range trigger (empty for the time trigger).
    Pdi { kv: Vec<(usize, f64)>, xd: Vec<(usize, f64)> },
    /// A record.
    Record(Box<RecordOp>),
    /// The semi-definiteness assertion.
    Psd(TimeNs),
    /// The smallest scaled eigenvalue taken at an event.
    MinEig,
    /// A map still being composed (replaced by [`Op::Map`] when the recording ends).
    MapSlot(usize),
}

/// The covariance arithmetic of one LinCov run on a reference: its own error levels, `C_A`, the
/// onboard covariance `P̂` and what it reports.
#[derive(Clone)]
pub(crate) struct Replay {
    pub(crate) spec: ErrorSpec,
    /// The onboard filter's model of the errors: `spec` with its white noise scaled by the
    /// scenario's `filter_noise_scale` (the same as `spec` for a filter matched to the plant).
    pub(crate) filter_spec: ErrorSpec,
    pub(crate) opts: Options,
    pub(crate) c: DMatrix<f64>,
    pub(crate) phat: Filter,
    psd_scale: Vec<f64>,
    markov: MarkovModel,
    /// Stationary covariance of the map error the plant's TRN sees (MCI, the sources' factor
    /// applied): the far map's, then the near map's from the plant's switch.
    truth_map_cov: Mat3,
    /// The case's sensor schedules, as they stand at the last sampling epoch.
    pub(crate) schedules: Schedules,
    /// Per sensor, the last sampling epoch's frame if the case's plant sampled it there.
    pub(crate) due_at: [Option<u64>; 5],
    pub(crate) shape: bool,
    pub(crate) records: Vec<Record>,
    pub(crate) pdi_sigma: f64,
    pub(crate) shaped: bool,
    pub(crate) min_eig: f64,
    /// Largest relative difference of the onboard covariance's diagonal from the flight
    /// software's at the recorded check points ([`Op::PhatCheck`]).
    pub(crate) phat_vs_fsw: f64,
    /// The weights of the maps' noise kinds with [`Options::split_noise`] ([`kind_weights`]),
    /// else one (the maps' noise is weighted already).
    pub(crate) q_weights: Vec<f64>,
}

impl Replay {
    pub(crate) fn new(s: &Scenario, opts: &Options, dt: f64) -> Replay {
        let cfg = PartitionConfig::from_scenario(s);
        let spec = ErrorSpec::from_scenario(s);
        let src = opts.sources;
        let x0 = initial_estimate(s);
        let p0 = initial_covariance(&spec, &x0);
        // C_A(0): the true dispersions are the initial errors (the filter starts at the nominal state).
        let mut c = DMatrix::<f64>::zeros(NA, NA);
        for i in 0..N {
            for j in 0..N {
                let on = src.factor(Group::of_state(i)) * src.factor(Group::of_state(j));
                c[(T + i, T + j)] = p0[(i, j)] * on;
            }
        }
        c[(T + idx::DV, T + idx::DV)] = 0.0;
        // Natural variance of every augmented state, for the semi-definiteness check's floor.
        let psd_scale: Vec<f64> = (0..NA)
            .map(|a| match a {
                _ if a < H => p0[(a - T, a - T)],
                _ if a < M => p0[(a - H, a - H)],
                _ => 1.0,
            })
            .collect();
        Replay {
            spec,
            filter_spec: cfg.spec,
            opts: *opts,
            c,
            phat: Filter::new(x0, p0, &cfg.spec, dt),
            psd_scale,
            markov: MarkovModel::new(&spec),
            truth_map_cov: p0.fixed_view::<3, 3>(idx::MAP, idx::MAP).into_owned()
                * src.factor(Group::of_state(idx::MAP)),
            schedules: sim::plant::schedules(s),
            due_at: [None; 5],
            shape: opts.shaping && cfg.gnc.pdi_trigger != PdiTrigger::Time,
            records: Vec::new(),
            pdi_sigma: 0.0,
            shaped: false,
            min_eig: f64::INFINITY,
            phat_vs_fsw: 0.0,
            // A run's own maps are at its own levels (a tape sets the recorded ones').
            q_weights: if opts.numerics.split_noise {
                kind_weights(&spec, src, &spec, dt).unwrap_or_else(|| vec![0.0; NOISE_KINDS.len()])
            } else {
                vec![1.0]
            },
        }
    }

    /// Applies one step.
    pub(crate) fn apply(&mut self, op: &Op) -> Result<()> {
        match op {
            Op::Map(m) => {
                if self.opts.numerics.dense {
                    propagate_dense(&mut self.c, m, &self.q_weights);
                } else {
                    propagate(&mut self.c, m, &self.q_weights);
                }
            }
            Op::SampleEpoch { frame, plant_alt_m, plant_range_m } => {
                self.sample_epoch(*frame, *plant_alt_m, *plant_range_m);
            }
            Op::ParamStep { dt, ds, truth_near_site } => self.param_step(*dt, *ds, *truth_near_site),
            Op::TruthTerrainReset | Op::TruthMapReset(_) | Op::NavTerrainReset | Op::NavMapReset => self.reset(op),
            Op::PhatSync(st) => self.phat.restore_interval_state(st),
            Op::PhatFlush => {
                let _ = self.phat.covariance();
            }
            Op::PhatPropagate => self.phat.propagate_covariance(),
            Op::PhatCheck(fsw_diag) => {
                let p = self.phat.diagonal();
                for (a, b) in p.iter().zip(fsw_diag.iter()) {
                    let rel = (a - b).abs() / b.abs().max(1e-300);
                    self.phat_vs_fsw = self.phat_vs_fsw.max(rel);
                }
            }
            Op::Update(u) => self.measurement(u),
            Op::Pdi { kv, xd } => {
                if self.shape
                    && !kv.is_empty()
                    && let Some((shaped, sigma)) = shape(&self.c, kv, xd)
                {
                    self.c = shaped;
                    self.pdi_sigma = sigma;
                    self.shaped = true;
                }
            }
            Op::Record(r) => {
                let rec = match &r.contact {
                    Some((kv, xd)) => {
                        let ct = shape(&self.c, kv, xd).map_or_else(|| self.c.clone(), |(ct, _)| ct);
                        let fixed = self.c[(T + idx::DV, T + idx::DV)];
                        Record { dv_true_var_fixed_time: fixed, ..record(&ct, &mut self.phat, r) }
                    }
                    None => record(&self.c, &mut self.phat, r),
                };
                self.records.push(rec);
            }
            Op::Psd(now) => {
                if !psd_within(&self.c, &self.psd_scale, PSD_TOL) {
                    bail!(
                        "C_A lost positive semi-definiteness at t = {:.1} s (min scaled eigenvalue {:.3e})",
                        now.as_secs_f64(),
                        min_rel_eig(&self.c, &self.psd_scale)
                    );
                }
            }
            Op::MinEig if self.opts.min_eigenvalue => {
                self.min_eig = self.min_eig.min(min_rel_eig(&self.c, &self.psd_scale));
            }
            Op::MinEig => self.min_eig = f64::NAN,
            Op::MapSlot(i) => bail!("map {i} of the recording was never composed"),
        }
        Ok(())
    }

    /// A sampling epoch: the case's schedules decide which of its sensors sample at `frame`.
    pub(crate) fn sample_epoch(&mut self, frame: u64, plant_alt_m: f64, plant_range_m: f64) {
        let due = self.schedules.sample(frame, plant_alt_m, plant_range_m);
        for (d, on) in self.due_at.iter_mut().zip(due) {
            *d = on.then_some(frame);
        }
    }

    /// The plant's parameter processes over `dt` seconds and `ds` metres of surface. Truth
    /// parameter j: the plant's process for the same specification the filter's model holds. The
    /// near-site terrain bias is a constant once the plant uses it. The map error (either map's,
    /// one correlation distance) decays by `φ` and takes `(1 − φ²) C_map`, its current map's
    /// stationary covariance (not diagonal in MCI).
    fn param_step(&mut self, dt: f64, ds: f64, truth_near_site: bool) {
        let src = self.opts.sources;
        let mut f = [1.0; NA];
        let mut add = [0.0; NA];
        for j in 0..fsw::nav::NP {
            let a = T + fsw::nav::NC + j;
            let Some(m) = self.markov.spec(j) else { continue };
            let corr = sim::plant::corr(m.corr);
            let near_terrain = truth_near_site && a - T == idx::TERRAIN;
            if matches!(corr, sim::processes::Correlation::Constant)
                || (idx::MAP..idx::MAP + 3).contains(&(a - T))
                || near_terrain
            {
                continue;
            }
            let phi = Markov3::phi(corr, dt, ds);
            f[a] = phi;
            add[a] = m.sigma * m.sigma * (1.0 - phi * phi) * src.factor(Group::of_state(a - T));
        }
        let phi_map = Markov3::phi(sim::plant::corr(self.spec.map_corr), dt, ds);
        for k in 0..3 {
            f[T + idx::MAP + k] = phi_map;
        }
        // Scaled by f_i f_j (exactly symmetric), then the new variance.
        scale_sym(&mut self.c, &f);
        for a in 0..NA {
            self.c[(a, a)] += add[a];
        }
        let q = 1.0 - phi_map * phi_map;
        for j in 0..3 {
            for i in 0..3 {
                self.c[(T + idx::MAP + i, T + idx::MAP + j)] += q * self.truth_map_cov[(i, j)];
            }
        }
    }

    /// A model switch: the plant's (the truth's terrain or map state restarts at the case's
    /// near-site level) or the filter's (the onboard filter switches by its own code; the
    /// navigation state's dispersion restarts at zero).
    fn reset(&mut self, op: &Op) {
        let src = self.opts.sources;
        let spec = &self.spec;
        let c = &mut self.c;
        match op {
            Op::TruthTerrainReset => {
                let v = spec.near_terrain_variance() * src.factor(Group::Altimeter);
                reset_block(c, T + idx::TERRAIN, 1, &DMatrix::from_element(1, 1, v));
            }
            Op::TruthMapReset(e) => {
                let cov = spec.near_map_covariance(e);
                let f = src.factor(Group::of_state(idx::MAP));
                let cov = (cov + cov.transpose()) * (0.5 * f);
                reset_block(c, T + idx::MAP, 3, &DMatrix::from_fn(3, 3, |i, j| cov[(i, j)]));
                self.truth_map_cov = cov;
            }
            Op::NavTerrainReset => {
                self.phat.enter_near_site_terrain();
                reset_block(c, H + idx::TERRAIN, 1, &DMatrix::zeros(1, 1));
            }
            Op::NavMapReset => {
                self.phat.enter_near_map();
                reset_block(c, H + idx::MAP, 3, &DMatrix::zeros(3, 3));
            }
            _ => {}
        }
    }

    /// A measurement the flight software used (or skipped as ambiguous), on the case's own
    /// schedule, windows and ambiguity rule.
    fn measurement(&mut self, u: &UpdateOp) {
        let spec = &self.spec;
        // The case's own schedule and windows.
        if !u.sampled_by(&self.due_at) {
            return;
        }
        // The flight software's own rule, on the case's own onboard covariance: an altimeter
        // sample whose model is ambiguous (near the terrain switch range) is not used. The
        // recording keeps the samples its own filter skipped by this rule.
        if u.sensor == Sensor::Altimeter && fsw::partition::altimeter_model_ambiguous(&self.phat.x, &self.phat.p, spec)
        {
            return;
        }
        // The sensor's noise, as the plant makes it and as the filter models it.
        let noise = |e: &ErrorSpec| match u.sensor {
            Sensor::StarTracker => e.star_tracker_noise_rad,
            Sensor::Altimeter => e.altimeter_noise_m(u.alt_m),
            Sensor::Trn => e.trn.noise,
            Sensor::Velocimeter => e.velocimeter.noise,
            Sensor::Hda => e.hda.noise,
            Sensor::Imu => 0.0,
        };
        let group = match u.sensor {
            Sensor::StarTracker => Group::StarTracker,
            Sensor::Altimeter => Group::Altimeter,
            Sensor::Trn => Group::Trn,
            Sensor::Velocimeter => Group::Velocimeter,
            Sensor::Hda => Group::Hda,
            Sensor::Imu => return,
        };
        let sig = [noise(spec), noise(&self.filter_spec)];
        match u.dim {
            1 => self.update::<1>(u, sig, group),
            _ => self.update::<3>(u, sig, group),
        }
    }

    /// A measurement update with noise 1σ `sig`: the plant's, then the filter's model of it. The
    /// gain is the filter's (from its covariance and its noise model); the true errors take the
    /// plant's noise through that gain.
    pub(crate) fn update<const R: usize>(&mut self, u: &UpdateOp, sig: [f64; 2], group: Group) {
        let h = SMatrix::<f64, R, N>::from_column_slice(&u.h);
        let r_true = SMatrix::<f64, R, R>::identity() * (sig[0] * sig[0]);
        let r_filter = SMatrix::<f64, R, R>::identity() * (sig[1] * sig[1]);
        if let Some(kg) = self.phat.kalman_gain(&h, &r_filter) {
            let ht: Vec<(usize, SMatrix<f64, R, 1>)> =
                u.ht.iter().map(|(a, v)| (*a, SMatrix::<f64, R, 1>::from_column_slice(&v[..R]))).collect();
            update_ca(&mut self.c, &kg, &ht, &h, &(r_true * self.opts.sources.factor(group)));
            self.phat.update(&SVector::<f64, R>::zeros(), &h, &r_filter, f64::INFINITY);
        }
    }
}

/// The record of `c` and the onboard covariance at the step `r` (in the landing frame too at
/// touchdown).
pub(crate) fn record(c: &DMatrix<f64>, phat: &mut Filter, r: &RecordOp) -> Record {
    let (now, phase, event, truth, lf) = (r.now, r.phase, r.event, &r.truth, r.lf.as_ref());
    let l = lvlh_to_mci(&truth.r_mci, &truth.v_mci).transpose();
    let i3 = Mat3::identity();
    let blk = |terms: &[(usize, f64)], rot: &Mat3| to_cov3(&mat3_of(&quad(c, &rows3(rot, terms))));
    let p = *phat.covariance();
    let ph = |terms: &[(usize, f64)], rot: &Mat3| {
        let w = rows3(rot, terms);
        let n = w.len();
        let mut out = Mat3::zeros();
        for i in 0..n {
            for j in 0..n {
                let mut s = 0.0;
                for &(a, ca) in &w[i] {
                    for &(b, cb) in &w[j] {
                        s += ca * cb * p[(a, b)];
                    }
                }
                out[(i, j)] = s;
            }
        }
        to_cov3(&out)
    };
    let err = |i: usize| [(H + i, 1.0), (T + i, -1.0)];
    let rel_err = [(H + idx::POS, 1.0), (H + idx::SITE, -1.0), (T + idx::POS, -1.0), (T + idx::SITE, 1.0)];
    let dv = |w: &[(usize, f64)]| {
        let mut s = 0.0;
        for &(a, ca) in w {
            for &(b, cb) in w {
                s += ca * cb * c[(a, b)];
            }
        }
        s
    };
    let landing_frame = lf.map(|lf| {
        let w = omega_moon_mci();
        // Surface-relative velocity: δv − ω × δr.
        let wx = interfaces::conventions::skew(&w);
        let vel_rows: Vec<Vec<(usize, f64)>> = (0..3)
            .map(|i| {
                let mut row = Vec::new();
                for j in 0..3 {
                    row.push((T + idx::VEL + j, lf[(i, j)]));
                    let m = (lf * wx)[(i, j)];
                    if m != 0.0 {
                        row.push((T + idx::POS + j, -m));
                    }
                }
                row
            })
            .collect();
        LandingBlocks {
            position: blk(&[(T + idx::POS, 1.0), (T + idx::SITE, -1.0)], lf),
            velocity: to_cov3(&mat3_of(&quad(c, &vel_rows))),
            relative_nav_error: blk(&rel_err, lf),
            velocity_nav_error: blk(&err(idx::VEL), lf),
        }
    });
    Record {
        t_s: now.as_secs_f64(),
        phase,
        event,
        d_true_pos: blk(&[(T + idx::POS, 1.0)], &l),
        d_true_vel: blk(&[(T + idx::VEL, 1.0)], &l),
        d_true_att: blk(&[(T + idx::ATT, 1.0)], &i3),
        d_true_rel: blk(&[(T + idx::POS, 1.0), (T + idx::SITE, -1.0)], &l),
        d_nav_pos: blk(&[(H + idx::POS, 1.0)], &l),
        d_nav_vel: blk(&[(H + idx::VEL, 1.0)], &l),
        p_true_pos: blk(&err(idx::POS), &l),
        p_true_vel: blk(&err(idx::VEL), &l),
        p_true_att: blk(&err(idx::ATT), &i3),
        p_true_rel: blk(&rel_err, &l),
        p_hat_pos: ph(&[(idx::POS, 1.0)], &l),
        p_hat_vel: ph(&[(idx::VEL, 1.0)], &l),
        p_hat_att: ph(&[(idx::ATT, 1.0)], &i3),
        p_hat_rel: ph(&[(idx::POS, 1.0), (idx::SITE, -1.0)], &l),
        dv_true_var: dv(&[(T + idx::DV, 1.0)]),
        dv_true_var_fixed_time: dv(&[(T + idx::DV, 1.0)]),
        dv_nav_err_var: dv(&[(H + idx::DV, 1.0), (T + idx::DV, -1.0)]),
        dv_hat_var: p[(idx::DV, idx::DV)],
        landing_frame,
    }
}
