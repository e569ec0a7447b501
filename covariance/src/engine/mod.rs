//! The LinCov run (thesis section 5.3): along the noise-free reference flown by the real
//! partition on the noise-free plant, the augmented covariance `C_A` of true and navigation
//! dispersions and the guidance memory is propagated with the closed loop's exact per-frame
//! linearization, updated where the flight software updates (Eq. 2.59), shaped at a range-
//! triggered PDI (Eqs. 6.1-6.11, β = 0), and the onboard covariance `P̂` is carried alongside by
//! the flight software's own filter code on the flight software's rate groups.
//!
//! Per frame `k−1 → k` the map is, in the order the closed loop runs it: the command of frame
//! `k−1` (a linear function of the estimate and the held guidance), the plant's RK4 step under
//! it (truth, with thrust and torque errors and white accelerations), the IMU increments the plant
//! produces, the gyro correction and the filter's midpoint propagation on them; at a covariance
//! epoch `C_A` is propagated with the product of the frames' maps and the measurement updates of
//! the frame applied; then the guidance memory (on the guidance rate group). Within an interval
//! the fast block (35 states) is composed exactly frame by frame; sites rotate and parameters
//! decay exactly; the frames' white noise is accumulated exactly through the same products.
//!
//! The parts: `maps` (one frame's linearization, the frame maps and their composition per
//! interval, held coast and powered frames), `recording` (the partition flies the noise-free
//! plant and the steps along the reference are emitted, streamed to a replay thread or kept),
//! `replay` (the steps and the replay that applies them with one case's error levels, and its
//! records), `propagate` (the arithmetic on `C_A`: propagation, update, shaping, the
//! semi-definiteness check) and `tape` (a kept recording, and which scenarios share one). This
//! module holds the options, the records and [`run`].

use crate::layout::{H, LOCAL_TO_AUG, M, N, NA, T, aug_to_local, loc};
use crate::lin::{self, LocalRows};
use crate::sources::{Group, Sources};
use anyhow::{Result, bail};
use fsw::nav::{Estimate, Filter, ImuData, IntervalState, MarkovModel, frame_transition_blocks, idx};
use fsw::partition::{Partition, PartitionConfig, initial_covariance};
use harness::initial_estimate;
use interfaces::constants::R_MOON_M;
use interfaces::conventions::{
    LandingFrame, TimeNs, attitude_error_body, enu_axes, height_above_site, lvlh_to_mci, mcmf_to_mci, omega_moon_mci,
};
use interfaces::errmodel::ErrorParams;
use interfaces::errspec::ErrorSpec;
use interfaces::msgs::{Phase, Sensor, SensorFrame};
use interfaces::scenario::{PdiTrigger, Scenario};
use interfaces::{Mat3, Vec3};
use nalgebra::{DMatrix, SMatrix, SVector};
use serde::{Deserialize, Serialize};
use sim::dynamics::{StepInputs, TruthState};
use sim::plant::{Plant, horizontal_surface_speed};
use sim::processes::Markov3;

mod maps;
mod propagate;
mod recording;
mod replay;
mod tape;
#[cfg(test)]
mod tests;

use maps::*;
use propagate::*;
use recording::*;
use replay::*;

pub use propagate::{PSD_TOL, psd_within};
pub use recording::{ReferenceFlight, reference_flight, reference_pdi_time};
pub use tape::{Tape, same_error_levels, same_map_noise, shares_reference, widen_windows};

/// White noise inputs of one frame: thrust noise, torque noise (body), random translational
/// acceleration (MCI), random angular acceleration (body), gyro and accelerometer random walk.
const NW: usize = 18;

/// The kinds of white noise input, three axes each in the order of [`NW`], and their error-source
/// groups: thrust and torque noise (actuators), random translational and angular accelerations
/// (gravity), angle and velocity random walk (IMU). With [`Options::split_noise`] the maps carry
/// each kind's noise apart.
const NOISE_KINDS: [Group; 6] =
    [Group::Actuators, Group::Actuators, Group::Gravity, Group::Gravity, Group::Imu, Group::Imu];

/// The white noise intensities of one frame, per input ([`NW`]), at the levels of `spec` with
/// `src` on.
fn noise_intensities(spec: &ErrorSpec, src: Sources, dt: f64) -> [f64; NW] {
    let [wg, wa] = spec.random_accel_m_s_rtsec;
    let thr = spec.thrust.noise.powi(2) * src.factor(Group::Actuators);
    let trq = spec.torquer.noise.powi(2) * src.factor(Group::Actuators);
    let wv = (wg * wg + wa * wa) / dt * src.factor(Group::Gravity);
    let ww = spec.random_angular_rad_s_rtsec.powi(2) / dt * src.factor(Group::Gravity);
    let arw = spec.gyro.noise.powi(2) * dt * src.factor(Group::Imu);
    let vrw = spec.accel.noise.powi(2) * dt * src.factor(Group::Imu);
    let mut w = [0.0; NW];
    for k in 0..3 {
        w[k] = thr;
        w[3 + k] = trq;
        w[6 + k] = wv;
        w[9 + k] = ww;
        w[12 + k] = arw;
        w[15 + k] = vrw;
    }
    w
}

/// The weights of a split-noise map's kinds ([`NOISE_KINDS`]) for a run at the levels of `spec`
/// with `src` on, on maps made at the levels of `recorded`: each kind's intensity relative to the
/// recorded one (exactly one at the same level, zero for a group off); `None` if a kind the run
/// has is not in the maps (recorded at zero).
fn kind_weights(spec: &ErrorSpec, src: Sources, recorded: &ErrorSpec, dt: f64) -> Option<Vec<f64>> {
    let (w, r) = (noise_intensities(spec, src, dt), noise_intensities(recorded, Sources::all(), dt));
    let per = NW / NOISE_KINDS.len();
    (0..NOISE_KINDS.len())
        .map(|k| {
            let (wk, rk) = (w[k * per], r[k * per]);
            if wk == 0.0 {
                Some(0.0)
            } else if wk == rk {
                Some(1.0)
            } else if rk > 0.0 {
                Some(wk / rk)
            } else {
                None
            }
        })
        .collect()
}

/// The fast states' white-noise covariance of a map (per noise kind with
/// [`Options::split_noise`], else one, the sum).
type FastQ = SMatrix<f64, { loc::NF }, { loc::NF }>;

/// LinCov options.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Model a range-triggered PDI by covariance shaping (ignored for the time trigger).
    pub shaping: bool,
    /// Spacing of the output grid \[s\].
    pub sample_every_s: f64,
    /// Error sources on in the truth model.
    pub sources: Sources,
    /// Assert that `C_A` stays symmetric positive semi-definite: at every event and every this
    /// many seconds (at every covariance epoch if it is at most the epoch; `None`: never).
    pub check_psd_every_s: Option<f64>,
    /// Hold the coast frames of each covariance interval: the run's first and last frames are
    /// linearized and the mean of their maps is powered over the run (binary powering), instead
    /// of linearizing every frame. Second order in the maps' drift over the interval (1 s).
    pub hold_coast: bool,
    /// With `hold_coast`, consecutive covariance intervals of held coast frames alike (same
    /// frame count, same context) share one map, their middle one's, in blocks of up to this many
    /// (1: every interval its own map; an even block is split into an odd one and its last
    /// interval). Midpoint rule over the block (5 s by default). `lander bench --lincov` reports
    /// the held maps' difference from frame by frame, and a test bounds it.
    pub coast_block: usize,
    /// In powered flight, hold the frames between two guidance steps (`1`): the run's central
    /// frame is linearized (the two central ones, averaged, for an even count) and its map
    /// powered over the run; the guidance steps are composed as they come. With `k > 1`, runs of
    /// complete guidance cycles (frames, then the guidance step) within a covariance interval are
    /// held too, in blocks of up to `k` cycles, each block the power of its central cycle's map.
    /// `0`: frame by frame. Midpoint rule: second order in the maps' drift over a cycle (0.1 s)
    /// or a block. `lander bench --lincov` reports each choice's speed and its difference from
    /// frame by frame, and a test bounds the default's.
    pub held_cycles: usize,
    /// In the braking phase, hold complete guidance cycles in blocks of up to this many (with
    /// `held_cycles` > 0; the larger of the two), each block spanning at most
    /// 1/[`BRAKING_TGO_PER_BLOCK`] of the guidance's time to go: the braking law's gains grow as
    /// 1/t_go², so its maps drift slowly early in the phase and fast at its end, where blocks
    /// shrink to `held_cycles`. An interval that reaches past braking takes `held_cycles`
    /// throughout. `lander bench --lincov` reports the speed with and without these blocks and
    /// their difference from frame by frame, and a test bounds the default's.
    pub braking_cycles: usize,
    /// The plain dense implementation, for benchmarks and for checking the structured one: every
    /// frame's map is formed as a full `n × n` transition and applied as `Φ C Φᵀ + Q`.
    pub dense: bool,
    /// Compose every interval's map on the recording thread, in order, and apply it at once
    /// (always so for `dense`). Otherwise the maps are composed in parallel while the reference
    /// is flown, and a replay thread applies the steps as their maps arrive ([`run`]) or a
    /// [`Tape`] keeps them; the results are the same bit for bit.
    pub sequential: bool,
    /// Keep the white process noise of the maps apart by kind (thrust, torque, random
    /// translational and angular acceleration, angle and velocity random walk) and weight it in
    /// the replay by the run's `sources` and noise levels, instead of in the maps: one recording
    /// ([`Tape`]) then serves runs with any `sources` ([`Tape::replay_sources`]; the error
    /// budget records once) and other white-noise levels (the thrust-accel study). The maps'
    /// noise products are made six times over.
    pub split_noise: bool,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            shaping: true,
            sample_every_s: 10.0,
            sources: Sources::all(),
            check_psd_every_s: Some(10.0),
            hold_coast: true,
            coast_block: COAST_BLOCK,
            held_cycles: 1,
            braking_cycles: BRAKING_CYCLES,
            dense: false,
            sequential: false,
            split_noise: false,
        }
    }
}

/// Guidance cycles per held block in the braking phase by default ([`Options::braking_cycles`]):
/// a covariance interval's ten.
pub const BRAKING_CYCLES: usize = 10;

/// A held block in braking spans at most this fraction's inverse of the time to go
/// ([`Options::braking_cycles`]): with the laws' gains as 1/t_go², the maps drift by ~2/t_go per
/// second, so the midpoint rule's error over a block stays of order (2/200)² ≈ 1e-4. At the
/// baseline's 0.1 s cycle, ten-cycle blocks while more than 200 s are to go, down to single
/// cycles below 40 s (the default's difference from frame by frame stays 2.8e-4, against 2.4e-4
/// without the braking blocks; holding every braking interval at ten cycles regardless would
/// differ by 4.3e-3).
pub const BRAKING_TGO_PER_BLOCK: f64 = 200.0;

/// Key events.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Event {
    /// Powered descent initiation (after shaping).
    Pdi,
    /// Start of the final descent: the reference first below 3 km altitude after PDI (the
    /// inertial-navigation study's middle point, thesis section 7.1).
    FinalDescent3Km,
    /// Start of terminal descent.
    TerminalDescent,
    /// Touchdown (contact: the height dispersion shaped out, Eq. 6.9 with the truth's height).
    Touchdown,
}

/// A 3×3 covariance block.
pub type Cov3 = [[f64; 3]; 3];

fn to_cov3(m: &Mat3) -> Cov3 {
    let mut c = [[0.0; 3]; 3];
    for (i, row) in c.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m[(i, j)];
        }
    }
    c
}

/// The analysis at one time: covariance blocks of the thesis' performance measures
/// (Eqs. 2.61-2.63) for position, velocity and attitude, and ΔV.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Time \[s\].
    pub t_s: f64,
    /// Reference phase.
    pub phase: Phase,
    /// Event at this record, if any.
    pub event: Option<Event>,
    /// D_true: true position dispersion, LVLH of the reference (downrange, crossrange, up) \[m²\].
    pub d_true_pos: Cov3,
    /// D_true: true velocity dispersion, LVLH \[m²/s²\].
    pub d_true_vel: Cov3,
    /// D_true: true attitude dispersion, body \[rad²\].
    pub d_true_att: Cov3,
    /// D_true of the position relative to the site, LVLH \[m²\].
    pub d_true_rel: Cov3,
    /// D_nav: estimated position dispersion, LVLH \[m²\].
    pub d_nav_pos: Cov3,
    /// D_nav: estimated velocity dispersion, LVLH \[m²/s²\].
    pub d_nav_vel: Cov3,
    /// P_true: navigation error (estimate minus truth), position, LVLH \[m²\].
    pub p_true_pos: Cov3,
    /// P_true: velocity, LVLH.
    pub p_true_vel: Cov3,
    /// P_true: attitude, body.
    pub p_true_att: Cov3,
    /// P_true: position relative to the site, LVLH.
    pub p_true_rel: Cov3,
    /// P̂: the onboard filter's position covariance, LVLH.
    pub p_hat_pos: Cov3,
    /// P̂: velocity.
    pub p_hat_vel: Cov3,
    /// P̂: attitude.
    pub p_hat_att: Cov3,
    /// P̂: position relative to the site.
    pub p_hat_rel: Cov3,
    /// Variance of the true ΔV dispersion \[m²/s²\].
    pub dv_true_var: f64,
    /// Variance of the ΔV estimate's error.
    pub dv_nav_err_var: f64,
    /// Onboard ΔV variance.
    pub dv_hat_var: f64,
    /// At touchdown: true position relative to the site and surface-relative velocity in the
    /// landing frame at the site (downrange, crossrange, up), and the relative navigation error
    /// there.
    pub landing_frame: Option<LandingBlocks>,
}

impl Record {
    /// Every 3 × 3 covariance block of the record: D_true, D_nav, P_true and P̂ (position,
    /// velocity, attitude, relative position; D_nav position and velocity), the ΔV variances as a
    /// diagonal one (D_true, navigation error, P̂), and the landing frame's at touchdown.
    pub fn blocks(&self) -> Vec<Cov3> {
        let r = self;
        [
            r.d_true_pos,
            r.d_true_vel,
            r.d_true_att,
            r.d_true_rel,
            r.d_nav_pos,
            r.d_nav_vel,
            r.p_true_pos,
            r.p_true_vel,
            r.p_true_att,
            r.p_true_rel,
            r.p_hat_pos,
            r.p_hat_vel,
            r.p_hat_att,
            r.p_hat_rel,
            [[r.dv_true_var, 0.0, 0.0], [0.0, r.dv_nav_err_var, 0.0], [0.0, 0.0, r.dv_hat_var]],
        ]
        .into_iter()
        .chain(
            r.landing_frame.iter().flat_map(|l| [l.position, l.velocity, l.relative_nav_error, l.velocity_nav_error]),
        )
        .collect()
    }
}

/// Touchdown covariances in the landing frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LandingBlocks {
    /// True position relative to the site \[m²\].
    pub position: Cov3,
    /// True surface-relative velocity \[m²/s²\].
    pub velocity: Cov3,
    /// Relative navigation error \[m²\].
    pub relative_nav_error: Cov3,
    /// Velocity navigation error \[m²/s²\].
    pub velocity_nav_error: Cov3,
}

/// A LinCov run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinCov {
    /// Records on the grid and at events, in time order.
    pub records: Vec<Record>,
    /// Reference PDI time \[s\].
    pub t_pdi_s: f64,
    /// 1σ PDI time slip (Eq. 6.5) \[s\]; 0 for the time trigger or without shaping.
    pub pdi_time_sigma_s: f64,
    /// Whether the PDI was shaped.
    pub shaped: bool,
    /// Largest relative difference, over every diagonal element, between the LinCov onboard
    /// covariance P̂ and the covariance the flight software carried on the reference, wherever it
    /// changed (every covariance epoch, measurement update and model reset of the reference);
    /// `None` for a run replayed on a reference recorded with another filter configuration (the
    /// flight software flew that one).
    pub p_hat_vs_fsw_max_rel: Option<f64>,
    /// Frames analysed.
    pub frames: u64,
    /// Smallest eigenvalue of C_A (scaled by the states' natural variances) relative to its largest
    /// scaled diagonal element, at the events.
    pub min_rel_eigenvalue: f64,
}

impl LinCov {
    /// The record of `e`.
    pub fn event(&self, e: Event) -> Option<&Record> {
        self.records.iter().find(|r| r.event == Some(e))
    }

    /// Largest relative difference of the 1σ values (diagonals of every block, the landing frame's
    /// at touchdown included, and ΔV) of two runs' records, which must be on the same times with
    /// the same events. A σ below 1e-6 of
    /// its block's largest is round-off and not compared (the height at contact, shaped out to
    /// ~1e-6 m against tens of metres across).
    pub fn max_rel_difference(&self, other: &LinCov) -> Result<f64> {
        if self.records.len() != other.records.len() {
            bail!("the runs have {} and {} records", self.records.len(), other.records.len());
        }
        let blocks = Record::blocks;
        let sd = |c: &Cov3, i: usize| c[i][i].max(0.0).sqrt();
        let mut m = 0.0f64;
        for (ra, rb) in self.records.iter().zip(&other.records) {
            if (ra.t_s, ra.event) != (rb.t_s, rb.event) {
                bail!("records at {} s ({:?}) and {} s ({:?}) do not correspond", ra.t_s, ra.event, rb.t_s, rb.event);
            }
            if ra.landing_frame.is_some() != rb.landing_frame.is_some() {
                bail!("the records at {} s do not both have the landing frame's blocks", ra.t_s);
            }
            for (x, y) in blocks(ra).iter().zip(blocks(rb).iter()) {
                let top = (0..3).map(|i| sd(x, i).max(sd(y, i))).fold(0.0, f64::max);
                for i in 0..3 {
                    let (sx, sy) = (sd(x, i), sd(y, i));
                    if sx.max(sy) > 1e-6 * top {
                        m = m.max((sx - sy).abs() / sx.max(sy));
                    }
                }
            }
        }
        Ok(m)
    }
}

fn finish(r: Replay, rec: &Recorded, same_filter: bool) -> LinCov {
    LinCov {
        records: r.records,
        t_pdi_s: rec.t_pdi_s,
        pdi_time_sigma_s: r.pdi_sigma,
        shaped: r.shaped,
        p_hat_vs_fsw_max_rel: same_filter.then_some(r.phat_vs_fsw),
        frames: rec.frames,
        min_rel_eigenvalue: r.min_eig,
    }
}

/// Runs LinCov on scenario `s`: the reference flown and its covariance steps applied as they
/// come, by a replay on its own thread while the maps are composed in parallel (or all on the
/// calling thread, in order, with `sequential` or `dense`; the results are the same bit for bit).
pub fn run(s: &Scenario, opts: &Options) -> Result<LinCov> {
    let dt = PartitionConfig::from_scenario(s).gnc.frame_ns as f64 * 1e-9;
    if opts.sequential || opts.dense {
        let live = Out::Live { replay: Box::new(Replay::new(s, opts, dt)), queue: Queue::default() };
        let mut sink = Sink::new(live, None, opts);
        let rec = rayon::scope(|sc| record_all(s, opts, &mut sink, sc))?;
        let Sink { out: Out::Live { replay, queue }, .. } = sink else { bail!("the live sink changed") };
        queue.finish()?;
        return Ok(finish(*replay, &rec, true));
    }
    let (tx, rx) = std::sync::mpsc::channel::<Msg>();
    let replay = Replay::new(s, opts, dt);
    std::thread::scope(|ts| {
        let consumer = ts.spawn(move || -> Result<Replay> {
            let mut r = replay;
            let mut q = Queue::default();
            for m in rx {
                q.take(m);
                q.drain(&mut r)?;
            }
            q.finish()?;
            Ok(r)
        });
        let mut sink = Sink::new(Out::Stream { batch: Vec::with_capacity(STREAM_BATCH) }, Some(tx), opts);
        let rec = rayon::scope(|sc| record_all(s, opts, &mut sink, sc));
        // The channel closes with the last sender: the sink's here, the map tasks' at the end of
        // the scope.
        drop(sink);
        let replayed = consumer.join().map_err(|_| anyhow::anyhow!("the replay thread panicked"))?;
        match (rec, replayed) {
            (Ok(rec), Ok(r)) => Ok(finish(r, &rec, true)),
            // A replay that failed stopped the recording: its error is the cause.
            (Err(e), Err(why)) if e.is::<ReplayStopped>() => Err(why),
            (Err(e), _) | (Ok(_), Err(e)) => Err(e),
        }
    })
}
