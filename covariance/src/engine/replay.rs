//! The covariance steps along a reference ([`Op`]) and the replay that applies them with one
//! case's error levels ([`Replay`]), and the records it makes.

use super::*;

/// One covariance interval's map as the replay applies it (see [`propagate`]).
pub(super) struct MapOp {
    pub(super) phi: LocalRows<{ loc::NF }>,
    /// Per noise kind, or one (the sum).
    pub(super) q: Vec<FastQ>,
    pub(super) slow: Vec<f64>,
    pub(super) rot_t: Mat3,
    pub(super) rot_h: Mat3,
    /// The nonzero entries of `phi` by local column, (column, rows), if they are few enough for
    /// the sparse product to be the cheaper (the coast's maps: about a tenth of the entries).
    pub(super) sparse: Option<Vec<(usize, Vec<usize>)>>,
}

impl MapOp {
    pub(super) fn new(phi: LocalRows<{ loc::NF }>, q: Vec<FastQ>, slow: Vec<f64>, rot_t: Mat3, rot_h: Mat3) -> MapOp {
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
pub(super) struct UpdateOp {
    pub(super) sensor: Sensor,
    pub(super) frame: u64,
    /// The plant's altitude when it sampled the sensor (its operating window is on the truth).
    pub(super) plant_alt_m: f64,
    pub(super) dim: usize,
    pub(super) h: Vec<f64>,
    pub(super) ht: Vec<(usize, [f64; 3])>,
    pub(super) alt_m: f64,
}

impl UpdateOp {
    /// Whether the plant of a case with error model `spec` and sample periods `periods` makes
    /// this sample: a sensor of a longer period, or of a narrower altitude window, samples a
    /// subset of the recorded frames.
    pub(super) fn sampled_by(&self, spec: &ErrorSpec, periods: &[u64; 4]) -> bool {
        let window = match self.sensor {
            Sensor::Altimeter => Some(spec.altimeter_window),
            Sensor::Trn => Some(spec.trn_window),
            Sensor::Velocimeter => Some(spec.velocimeter_window),
            Sensor::StarTracker | Sensor::Imu => None,
        };
        self.frame.is_multiple_of(periods[self.sensor as usize - 1])
            && window.is_none_or(|w| w.contains(self.plant_alt_m))
    }
}

/// Where a measurement was sampled: the plant's frame and altitude.
#[derive(Clone, Copy)]
pub(super) struct SampleAt {
    pub(super) frame: u64,
    pub(super) plant_alt_m: f64,
}

/// A sparse augmented vector: (index, value).
type Sparse = Vec<(usize, f64)>;

/// A record: its time, phase, event, the reference truth (for the local frame), and at contact
/// the landing frame and the contact shaping vectors (Eq. 6.9).
pub(super) struct RecordOp {
    pub(super) now: TimeNs,
    pub(super) phase: Phase,
    pub(super) event: Option<Event>,
    pub(super) truth: TruthState,
    pub(super) lf: Option<Mat3>,
    pub(super) contact: Option<(Sparse, Sparse)>,
}

/// One step of the covariance arithmetic along the reference, in the order the run makes it.
/// Everything that depends on the reference trajectory (maps, sensitivities, schedule, event
/// geometry) is in the step; everything that depends on the error levels (initial covariances,
/// noise, Markov variances, gains) is the replay's.
pub(super) enum Op {
    /// `C ← Φ C Φᵀ + Q` with the interval's map (shared by a block of held coast intervals).
    Map(std::sync::Arc<MapOp>),
    /// The plant's parameter processes advanced over `dt` seconds and `ds` metres of surface.
    ParamStep { dt: f64, ds: f64, truth_near_site: bool },
    /// The plant switched to the near-site terrain bias.
    TruthTerrainReset,
    /// The plant switched to the near map (local axes at the site).
    TruthMapReset(Mat3),
    /// The filter switched to the near-site terrain model.
    NavTerrainReset,
    /// The filter switched to the near map (local axes at its site).
    NavMapReset(Mat3),
    /// The onboard filter's interval accumulators and estimate as they stood.
    PhatSync(Box<IntervalState>),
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
pub(super) struct Replay {
    pub(super) spec: ErrorSpec,
    pub(super) opts: Options,
    pub(super) c: DMatrix<f64>,
    pub(super) phat: Filter,
    psd_scale: Vec<f64>,
    markov: MarkovModel,
    pub(super) periods: [u64; 4],
    pub(super) shape: bool,
    pub(super) records: Vec<Record>,
    pub(super) pdi_sigma: f64,
    pub(super) shaped: bool,
    pub(super) min_eig: f64,
    /// Largest relative difference of the onboard covariance's diagonal from the flight
    /// software's at the recorded check points ([`Op::PhatCheck`]).
    pub(super) phat_vs_fsw: f64,
    /// The weights of the maps' noise kinds with [`Options::split_noise`] ([`kind_weights`]),
    /// else one (the maps' noise is weighted already).
    pub(super) q_weights: Vec<f64>,
}

impl Replay {
    pub(super) fn new(s: &Scenario, opts: &Options, dt: f64) -> Replay {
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
            opts: *opts,
            c,
            phat: Filter::new(x0, p0, &spec, dt),
            psd_scale,
            markov: MarkovModel::new(&spec),
            periods: sim::plant::sample_periods(&spec, dt),
            shape: opts.shaping && cfg.gnc.pdi_trigger != PdiTrigger::Time,
            records: Vec::new(),
            pdi_sigma: 0.0,
            shaped: false,
            min_eig: f64::INFINITY,
            phat_vs_fsw: 0.0,
            // A run's own maps are at its own levels (a tape sets the recorded ones').
            q_weights: if opts.split_noise {
                kind_weights(&spec, src, &spec, dt).unwrap_or_else(|| vec![0.0; NOISE_KINDS.len()])
            } else {
                vec![1.0]
            },
        }
    }

    #[allow(clippy::too_many_lines)]
    pub(super) fn apply(&mut self, op: &Op) -> Result<()> {
        let src = self.opts.sources;
        let spec = &self.spec;
        let c = &mut self.c;
        match op {
            Op::Map(m) => {
                if self.opts.dense {
                    propagate_dense(c, m, &self.q_weights);
                } else {
                    propagate(c, m, &self.q_weights);
                }
            }
            Op::ParamStep { dt, ds, truth_near_site } => {
                // Truth parameter j: the plant's process for the same specification the filter's
                // model holds. The maps are constants; so is the near-site terrain bias once the
                // plant uses it.
                let mut f = [1.0; NA];
                let mut add = [0.0; NA];
                for j in 0..fsw::nav::NP {
                    let a = T + fsw::nav::NC + j;
                    let Some(m) = self.markov.spec(j) else { continue };
                    let corr = sim::plant::corr(m.corr);
                    let near_terrain = *truth_near_site && a - T == idx::TERRAIN;
                    if matches!(corr, sim::processes::Correlation::Constant)
                        || (idx::MAP..idx::MAP + 3).contains(&(a - T))
                        || near_terrain
                    {
                        continue;
                    }
                    let phi = Markov3::phi(corr, *dt, *ds);
                    f[a] = phi;
                    add[a] = m.sigma * m.sigma * (1.0 - phi * phi) * src.factor(Group::of_state(a - T));
                }
                // Scaled by f_i f_j (exactly symmetric), then the new variance.
                scale_sym(c, &f);
                for a in 0..NA {
                    c[(a, a)] += add[a];
                }
            }
            Op::TruthTerrainReset => {
                let s_t = spec.terrain.sigma * spec.terrain_near_fraction;
                let v = s_t * s_t * src.factor(Group::Altimeter);
                reset_block(c, T + idx::TERRAIN, 1, &DMatrix::from_element(1, 1, v));
            }
            Op::TruthMapReset(e) => {
                let [hh, vv] = spec.map_near_m;
                let cov = e * Mat3::from_diagonal(&Vec3::new(hh * hh, hh * hh, vv * vv)) * e.transpose();
                let f = src.factor(Group::Trn);
                reset_block(c, T + idx::MAP, 3, &DMatrix::from_fn(3, 3, |i, j| cov[(i, j)] * f));
            }
            Op::NavTerrainReset => {
                let s_t = spec.terrain.sigma * spec.terrain_near_fraction;
                self.phat.reset_terrain(s_t * s_t);
                reset_block(c, H + idx::TERRAIN, 1, &DMatrix::zeros(1, 1));
            }
            Op::NavMapReset(e) => {
                let [hh, vv] = spec.map_near_m;
                let cov = e * Mat3::from_diagonal(&Vec3::new(hh * hh, hh * hh, vv * vv)) * e.transpose();
                self.phat.reset_map(&cov);
                reset_block(c, H + idx::MAP, 3, &DMatrix::zeros(3, 3));
            }
            Op::PhatSync(st) => self.phat.restore_interval_state(st),
            Op::PhatPropagate => self.phat.propagate_covariance(),
            Op::PhatCheck(fsw_diag) => {
                let p = self.phat.diagonal();
                for (a, b) in p.iter().zip(fsw_diag.iter()) {
                    let rel = (a - b).abs() / b.abs().max(1e-300);
                    self.phat_vs_fsw = self.phat_vs_fsw.max(rel);
                }
            }
            Op::Update(u) => {
                // The case's own schedule and windows.
                if !u.sampled_by(&self.spec, &self.periods) {
                    return Ok(());
                }
                // The flight software's own rule, on the case's own onboard covariance: an
                // altimeter sample whose model is ambiguous (near the terrain switch range) is not
                // used. The recording keeps the samples its own filter skipped by this rule.
                if u.sensor == Sensor::Altimeter
                    && fsw::partition::altimeter_model_ambiguous(&self.phat.x, &self.phat.p, spec)
                {
                    return Ok(());
                }
                let (sig, group) = match u.sensor {
                    Sensor::StarTracker => (spec.star_tracker_noise_rad, Group::StarTracker),
                    Sensor::Altimeter => (spec.altimeter_noise_m(u.alt_m), Group::Altimeter),
                    Sensor::Trn => (spec.trn.noise, Group::Trn),
                    Sensor::Velocimeter => (spec.velocimeter.noise, Group::Velocimeter),
                    Sensor::Imu => return Ok(()),
                };
                match u.dim {
                    1 => self.update::<1>(u, sig, group),
                    _ => self.update::<3>(u, sig, group),
                }
            }
            Op::Pdi { kv, xd } => {
                if self.shape
                    && !kv.is_empty()
                    && let Some((shaped, sigma)) = shape(c, kv, xd)
                {
                    *c = shaped;
                    self.pdi_sigma = sigma;
                    self.shaped = true;
                }
            }
            Op::Record(r) => {
                let rec = match &r.contact {
                    Some((kv, xd)) => {
                        let ct = shape(c, kv, xd).map_or_else(|| c.clone(), |(ct, _)| ct);
                        record(&ct, &mut self.phat, r.now, r.phase, r.event, &r.truth, r.lf.as_ref())
                    }
                    None => record(c, &mut self.phat, r.now, r.phase, r.event, &r.truth, r.lf.as_ref()),
                };
                self.records.push(rec);
            }
            Op::Psd(now) => {
                if !psd_within(c, &self.psd_scale, PSD_TOL) {
                    bail!(
                        "C_A lost positive semi-definiteness at t = {:.1} s (min scaled eigenvalue {:.3e})",
                        now.as_secs_f64(),
                        min_rel_eig(c, &self.psd_scale)
                    );
                }
            }
            Op::MinEig => self.min_eig = self.min_eig.min(min_rel_eig(c, &self.psd_scale)),
            Op::MapSlot(i) => bail!("map {i} of the recording was never composed"),
        }
        Ok(())
    }

    pub(super) fn update<const R: usize>(&mut self, u: &UpdateOp, sig: f64, group: Group) {
        let h = SMatrix::<f64, R, N>::from_column_slice(&u.h);
        let r = SMatrix::<f64, R, R>::identity() * (sig * sig);
        if let Some(kg) = self.phat.kalman_gain(&h, &r) {
            let ht: Vec<(usize, SMatrix<f64, R, 1>)> =
                u.ht.iter().map(|(a, v)| (*a, SMatrix::<f64, R, 1>::from_column_slice(&v[..R]))).collect();
            update_ca(&mut self.c, &kg, &ht, &h, &(r * self.opts.sources.factor(group)));
            self.phat.update(&SVector::<f64, R>::zeros(), &h, &r, f64::INFINITY);
        }
    }
}

#[allow(clippy::too_many_arguments)]
pub(super) fn record(
    c: &DMatrix<f64>,
    phat: &mut Filter,
    now: TimeNs,
    phase: Phase,
    event: Option<Event>,
    truth: &TruthState,
    lf: Option<&Mat3>,
) -> Record {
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
        dv_nav_err_var: dv(&[(H + idx::DV, 1.0), (T + idx::DV, -1.0)]),
        dv_hat_var: p[(idx::DV, idx::DV)],
        landing_frame,
    }
}
