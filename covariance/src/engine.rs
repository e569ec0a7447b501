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

use crate::layout::{H, LOCAL_TO_AUG, M, N, NA, T, aug_to_local, loc};
use crate::lin::{self, LocalRows};
use crate::sources::{Group, Sources};
use anyhow::{Result, bail};
use fsw::nav::{Estimate, Filter, ImuData, IntervalState, MarkovModel, frame_transition_blocks, idx};
use fsw::partition::{Partition, PartitionConfig, initial_covariance};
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
use sim::plant::{Plant, horizontal_surface_speed, nominal_initial_state};
use sim::processes::Markov3;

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

/// The ground's initial state vector for the filter: the nominal initial state, nominal site,
/// zero error parameters (what every run's filter starts from).
pub fn initial_estimate(s: &Scenario) -> Estimate {
    let x = nominal_initial_state(s);
    let site = sim::site::Site::from_scenario(s);
    let z = ErrorParams::ZERO;
    Estimate {
        r_site: site.r_mci(0.0),
        map: Vec3::zeros(),
        r: x.r_mci,
        v: x.v_mci,
        q: x.q_body_to_mci,
        omega: x.omega_body,
        gyro: z,
        star: Vec3::zeros(),
        torq: z,
        thr: z,
        velm: z,
        trn: z,
        acc: z,
        alt: Vec3::zeros(),
        g_d: Vec3::zeros(),
        dv: 0.0,
    }
}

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
            dense: false,
            sequential: false,
            split_noise: false,
        }
    }
}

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

/// The accumulated map of the current covariance interval.
struct Acc {
    /// Fast rows over the local vector at the interval start.
    phi: LocalRows<{ loc::NF }>,
    /// Fast white-noise covariance accumulated over the interval (per noise kind, or one).
    q: Vec<FastQ>,
    /// Diagonal factors of the slow states (sites excepted).
    slow: Vec<f64>,
    /// Accumulated rotations of the truth and estimated sites.
    rot_t: Mat3,
    rot_h: Mat3,
    /// A frame map held over consecutive coast frames, their count, and the inputs of the latest
    /// of them (its map is evaluated when the run of frames is composed).
    held: Option<(Box<Frame>, u32, Option<PreInputs>)>,
}

/// What [`pre_map`] needs for one frame.
#[derive(Clone)]
struct PreInputs {
    x_prev: TruthState,
    cmd_prev: interfaces::msgs::ActuatorCmd,
    /// Where the previous frame's command is linearized (shared: a run of held coast frames
    /// keeps the same command Jacobian).
    cmd_at: std::sync::Arc<CmdPoint>,
    x_now: TruthState,
    nav_prev: Estimate,
    imu: ImuData,
    /// In powered flight (the frame may be held with its neighbours between guidance steps).
    powered: bool,
}

/// The flight software's state after one frame, at which the command Jacobian of that frame is
/// evaluated when a frame map needs it: by the task that composes the map, not on the recording
/// thread, and at most once (a run of held frames shares one point).
struct CmdPoint {
    at: Option<(fsw::gnc::Gnc<'static>, Estimate, TimeNs)>,
    /// Boxed: most points (powered frames not linearized) never evaluate it.
    jac: std::sync::OnceLock<Box<LocalRows<6>>>,
}

impl CmdPoint {
    /// Before the first frame: no command yet.
    fn none() -> CmdPoint {
        CmdPoint { at: None, jac: std::sync::OnceLock::new() }
    }

    fn new(gnc: &fsw::gnc::Gnc<'static>, nav: &Estimate, now: TimeNs) -> CmdPoint {
        CmdPoint { at: Some((gnc.clone(), *nav, now)), jac: std::sync::OnceLock::new() }
    }

    /// Thrust command and torque with respect to the local vector ([`lin::command_jacobian`]).
    fn jacobian(&self) -> &LocalRows<6> {
        self.jac.get_or_init(|| match &self.at {
            Some((gnc, nav, now)) => Box::new(lin::command_jacobian(gnc, nav, *now, &gnc.guidance())),
            None => Box::new(LocalRows::<6>::zeros()),
        })
    }
}

/// The fixed context of the frame maps.
#[derive(Clone, Copy)]
struct FrameCtx {
    vehicle: sim::dynamics::Vehicle,
    model: MarkovModel,
    dt: f64,
    w: [f64; NW],
    rz: Mat3,
    /// Frames per guidance cycle when powered cycles are held, else 0.
    cycle: usize,
    /// The most guidance cycles one held map spans ([`Options::held_cycles`]).
    block: usize,
    /// Counts the context's changes (held coast intervals share a map only within one).
    version: u32,
    /// The noise of each group apart ([`Options::split_noise`]).
    split: bool,
}

impl FrameCtx {
    /// The number of noise kinds the maps carry apart (1: their sum).
    fn noise_kinds(&self) -> usize {
        if self.split { NOISE_KINDS.len() } else { 1 }
    }

    fn frame(&self, i: &PreInputs) -> Box<Frame> {
        let pm = pre_map(
            &self.vehicle,
            &i.x_prev,
            &i.cmd_prev,
            i.cmd_at.jacobian(),
            &i.x_now,
            &i.nav_prev,
            &i.imu,
            &self.model,
            self.dt,
        );
        Box::new(Frame::new(&pm, &self.w, &self.rz, self.split))
    }
}

/// One frame's (or several identical frames') map in composable form: fast rows `[A | B]` over
/// the local vector, the coupled states' per-frame factors (the estimated site rotates by `rot`),
/// the other navigation parameters' factors, and the white noise added.
#[derive(Clone)]
struct Frame {
    a: SMatrix<f64, { loc::NF }, { loc::NF }>,
    b: SMatrix<f64, { loc::NF }, { loc::NCP }>,
    dc: [f64; loc::NCP],
    decay: SVector<f64, { fsw::nav::NP }>,
    rot: Mat3,
    /// Per noise kind, or one (the sum).
    q: Vec<FastQ>,
}

impl Frame {
    fn new(pm: &PreMap, w: &[f64; NW], rz: &Mat3, split: bool) -> Frame {
        let mut dc = [1.0; loc::NCP];
        for (c, f) in dc.iter_mut().enumerate() {
            let a = LOCAL_TO_AUG[loc::NF + c];
            if (H + fsw::nav::NC..H + N).contains(&a) {
                *f = pm.nav_decay[a - H - fsw::nav::NC];
            }
        }
        // `Γ W Γᵀ`, with `W` masked to each kind's inputs when split (the masked inputs' columns
        // scaled by zero, as a run with that kind off scales them: the same products).
        let noise = |kind: Option<usize>| {
            let mut gw = pm.gamma;
            for (c, wc) in w.iter().enumerate() {
                let on = kind.is_none_or(|k| c / (NW / NOISE_KINDS.len()) == k);
                gw.column_mut(c).scale_mut(if on { *wc } else { 0.0 });
            }
            crate::mm::mul(&gw, &pm.gamma.transpose())
        };
        let q = if split { (0..NOISE_KINDS.len()).map(|k| noise(Some(k))).collect() } else { vec![noise(None)] };
        Frame {
            a: crate::mm::columns(&pm.m, 0),
            b: crate::mm::columns(&pm.m, loc::NF),
            dc,
            decay: pm.nav_decay,
            rot: *rz,
            q,
        }
    }

    /// `self` then `y`.
    fn then(&self, y: &Frame) -> Box<Frame> {
        let mut z = Box::new(self.clone());
        self.then_into(y, &mut z);
        z
    }

    /// `z ← self then y`: every field of `z` is written, none is read (the products go straight
    /// into `z`, without temporaries of the whole map).
    fn then_into(&self, y: &Frame, z: &mut Frame) {
        debug_assert!(self.q.len() == y.q.len() && z.q.len() == y.q.len(), "frames of different noise kinds");
        crate::mm::gemm(1.0, &y.a, &self.a, 0.0, &mut z.a);
        // The coupled columns: `y`'s through `self`'s factors (the estimated site's through its
        // rotation), plus `y`'s fast rows through `self`'s coupling.
        z.b.copy_from(&y.b);
        for c in 0..loc::NCP {
            let lc = loc::NF + c;
            if (loc::H_SITE..loc::H_SITE + 3).contains(&lc) {
                continue;
            }
            z.b.column_mut(c).scale_mut(self.dc[c]);
        }
        let site = loc::H_SITE - loc::NF;
        let bs = y.b.fixed_columns::<3>(site) * self.rot;
        z.b.fixed_columns_mut::<3>(site).copy_from(&bs);
        crate::mm::gemm(1.0, &y.a, &self.b, 1.0, &mut z.b);
        for (c, f) in z.dc.iter_mut().enumerate() {
            *f = self.dc[c] * y.dc[c];
        }
        z.decay = self.decay.component_mul(&y.decay);
        z.rot = y.rot * self.rot;
        // y.a self.q y.aᵀ + y.q, with self.q y.aᵀ = (y.a self.q)ᵀ (symmetric self.q).
        for ((zq, sq), yq) in z.q.iter_mut().zip(&self.q).zip(&y.q) {
            let w = crate::mm::mul(&y.a, sq).transpose();
            zq.copy_from(yq);
            crate::mm::gemm(1.0, &y.a, &w, 1.0, zq);
        }
    }

    /// The mean of two frame maps.
    fn mean(&self, o: &Frame) -> Box<Frame> {
        let mut dc = [1.0; loc::NCP];
        for (c, f) in dc.iter_mut().enumerate() {
            *f = 0.5 * (self.dc[c] + o.dc[c]);
        }
        Box::new(Frame {
            a: (self.a + o.a) * 0.5,
            b: (self.b + o.b) * 0.5,
            dc,
            decay: (self.decay + o.decay) * 0.5,
            rot: self.rot,
            q: self.q.iter().zip(&o.q).map(|(x, y)| (x + y) * 0.5).collect(),
        })
    }

    /// `n` identical frames (binary powering: the powers of one map commute).
    fn power(self: Box<Frame>, mut n: u32) -> Box<Frame> {
        let mut base = self;
        // Scratch: every field is overwritten before it is read.
        let mut tmp = base.clone();
        let mut out: Option<Box<Frame>> = None;
        while n > 0 {
            if n & 1 == 1 {
                match &mut out {
                    None => out = Some(base.clone()),
                    Some(o) => {
                        o.then_into(&base, &mut tmp);
                        std::mem::swap(o, &mut tmp);
                    }
                }
            }
            n >>= 1;
            if n > 0 {
                base.then_into(&base, &mut tmp);
                std::mem::swap(&mut base, &mut tmp);
            }
        }
        out.unwrap_or(base)
    }
}

impl Acc {
    /// With `kinds` kinds of noise kept apart (1: their sum).
    fn new(kinds: usize) -> Acc {
        let mut phi = LocalRows::<{ loc::NF }>::zeros();
        for i in 0..loc::NF {
            phi[(i, i)] = 1.0;
        }
        Acc {
            phi,
            q: vec![FastQ::zeros(); kinds],
            slow: vec![1.0; NA],
            rot_t: Mat3::identity(),
            rot_h: Mat3::identity(),
            held: None,
        }
    }

    /// Holds the map of a coast frame: the first of a run of frames is linearized now, the last
    /// when the run is composed; the run is the power of their mean (second-order accurate in the
    /// map's drift over the run).
    fn hold(&mut self, ctx: &FrameCtx, inputs: PreInputs) {
        match &mut self.held {
            Some((_, n, last)) => {
                *n += 1;
                *last = Some(inputs);
            }
            None => self.held = Some((ctx.frame(&inputs), 1, None)),
        }
    }

    /// Composes the held frames into the accumulator.
    fn materialize(&mut self, ctx: &FrameCtx) {
        let Some((f, n, last)) = self.held.take() else { return };
        let f = match last {
            Some(i) => f.mean(&ctx.frame(&i)),
            None => f,
        };
        self.apply_frame(&f.power(n));
    }

    /// The interval's map as it stands (held frames composed).
    fn map(&mut self, ctx: &FrameCtx) -> MapOp {
        self.materialize(ctx);
        MapOp::new(self.phi, self.q.clone(), self.slow.clone(), self.rot_t, self.rot_h)
    }

    /// Composes one frame given directly.
    fn apply_frame(&mut self, f: &Frame) {
        self.compose(f);
        self.slow_frame(&f.decay, &f.rot);
    }

    /// Rows `[a | b]` over the local vector now (`a` on the fast states, `b` on the coupled
    /// ones), carried back to the local vector at the interval start: `a` through the
    /// accumulated fast rows, `b` through the slow factors and the estimated site's rotation.
    fn to_start<const R: usize>(
        &self,
        a: &SMatrix<f64, R, { loc::NF }>,
        b: &SMatrix<f64, R, { loc::NCP }>,
    ) -> LocalRows<R> {
        let mut out = LocalRows::<R>::zeros();
        crate::mm::gemm(1.0, a, &self.phi, 0.0, &mut out);
        for c in 0..loc::NCP {
            let lc = loc::NF + c;
            if (loc::H_SITE..loc::H_SITE + 3).contains(&lc) {
                continue;
            }
            let s = self.slow[LOCAL_TO_AUG[lc]];
            for r in 0..R {
                out[(r, lc)] += b[(r, c)] * s;
            }
        }
        let bs = b.fixed_columns::<3>(loc::H_SITE - loc::NF) * self.rot_h;
        for r in 0..R {
            for k in 0..3 {
                out[(r, loc::H_SITE + k)] += bs[(r, k)];
            }
        }
        out
    }

    /// Composes the fast rows of a frame map `f` (over the local vector now) and the white
    /// noise it adds to the fast states.
    fn compose(&mut self, f: &Frame) {
        self.phi = self.to_start(&f.a, &f.b);
        for (sq, fq) in self.q.iter_mut().zip(&f.q) {
            let w = crate::mm::mul(&f.a, sq).transpose();
            let mut q = *fq;
            crate::mm::gemm(1.0, &f.a, &w, 1.0, &mut q);
            *sq = q;
        }
    }

    /// Composes a guidance step: the held guidance's six rows become `g` (over the local vector
    /// now); every other row is the identity's, and no noise is added. The same map as
    /// [`Acc::compose`] with the identity's other rows, computed on the six rows only.
    fn guidance(&mut self, g: &LocalRows<6>) {
        const NF: usize = loc::NF;
        const G: usize = loc::M_GA;
        let g_ff: SMatrix<f64, 6, NF> = crate::mm::columns(g, 0);
        let rows = self.to_start(&g_ff, &crate::mm::columns(g, NF));
        self.phi.fixed_rows_mut::<6>(G).copy_from(&rows);
        // Noise: M Q Mᵀ with M the identity but for the six rows g_ff.
        for q in &mut self.q {
            let gq = g_ff * *q; // 6 × NF, the new rows of Q outside the 6 × 6 block
            let gqg = gq * g_ff.transpose();
            for r in 0..6 {
                for j in 0..NF {
                    q[(G + r, j)] = gq[(r, j)];
                    q[(j, G + r)] = gq[(r, j)];
                }
            }
            for r in 0..6 {
                for k in 0..6 {
                    q[(G + r, G + k)] = 0.5 * (gqg[(r, k)] + gqg[(k, r)]);
                }
            }
        }
    }

    /// Composes the slow part of one frame: parameter factors (augmented index, factor) and the
    /// site rotation.
    fn slow_frame(&mut self, nav_decay: &SVector<f64, { fsw::nav::NP }>, rz: &Mat3) {
        for j in 0..fsw::nav::NP {
            self.slow[H + fsw::nav::NC + j] *= nav_decay[j];
        }
        self.rot_t = rz * self.rot_t;
        self.rot_h = rz * self.rot_h;
    }
}

/// `C[i, j] ← f_i f_j C[i, j]` (exactly symmetric: the factor is one product either way).
fn scale_sym(c: &mut DMatrix<f64>, f: &[f64]) {
    if f.iter().all(|&v| v == 1.0) {
        return;
    }
    let n = c.nrows();
    for (j, col) in c.as_mut_slice().chunks_exact_mut(n).enumerate() {
        let fj = f[j];
        for (v, fi) in col.iter_mut().zip(f) {
            *v *= fi * fj;
        }
    }
}

/// `Zᵀ = C_{:,l} Φᵀ` by the blocked product, over the rows of `C` correlated with some local
/// state (the others' rows of `Zᵀ` are zero: a sensor's parameters before its first use).
fn zt_dense(c: &DMatrix<f64>, phi: &LocalRows<{ loc::NF }>) -> DMatrix<f64> {
    const NF: usize = loc::NF;
    // Columns of C at the local indices (contiguous), then Zᵀ = G Φᵀ, over the rows of C that
    // are correlated with some local state (the others' rows of Zᵀ are zero: a sensor's
    // parameters before its first use, about a third of the states in the coast).
    let mut mag = [0.0f64; NA];
    {
        let cs = c.as_slice();
        for &l in &LOCAL_TO_AUG {
            for (m, v) in mag.iter_mut().zip(&cs[l * NA..(l + 1) * NA]) {
                *m = m.max(v.abs());
            }
        }
    }
    let rows: Vec<usize> = (0..NA).filter(|&a| mag[a] != 0.0).collect();
    let nr = rows.len();
    let mut g = DMatrix::<f64>::zeros(nr, loc::NL);
    {
        let cs = c.as_slice();
        for (gc, &a) in g.as_mut_slice().chunks_exact_mut(nr.max(1)).zip(LOCAL_TO_AUG.iter()) {
            let col = &cs[a * NA..(a + 1) * NA];
            for (v, &i) in gc.iter_mut().zip(&rows) {
                *v = col[i];
            }
        }
    }
    let phi_t = phi.transpose();
    let mut zr = DMatrix::<f64>::zeros(nr, NF);
    zr.gemm(1.0, &g, &phi_t, 0.0);
    let mut zt = DMatrix::<f64>::zeros(NA, NF);
    for (dst, src) in zt.as_mut_slice().chunks_exact_mut(NA).zip(zr.as_slice().chunks_exact(nr.max(1))) {
        for (v, &a) in src.iter().zip(&rows) {
            dst[a] = *v;
        }
    }
    zt
}

/// `C ← Φ C Φᵀ + Q` for a map whose fast rows are `phi` (over the local vector), whose slow rows
/// are the diagonal factors `slow` (sites excepted) and the site rotations, and whose white noise
/// `q` reaches the fast states (its kinds weighted by `weights`: see [`Replay::q_weights`]).
///
/// `C` is symmetric, so its columns at the local indices are its local rows: `Zᵀ = C_{:,l} Φᵀ`
/// (`NA × 35`) gives the new fast columns, `Φ Zᵀ_l + Q` the new fast block; the slow-slow block
/// is only scaled and rotated. Only the fast block is symmetrized: every other entry is written
/// from the same operands on both sides.
fn propagate(c: &mut DMatrix<f64>, m: &MapOp, weights: &[f64]) {
    const NF: usize = loc::NF;
    let (phi, q, slow, rot_t, rot_h) = (&m.phi, &m.q, &m.slow, &m.rot_t, &m.rot_h);
    let fast = &LOCAL_TO_AUG[..NF];
    let mut is_fast = [false; NA];
    for &a in fast {
        is_fast[a] = true;
    }
    let sites = [(T + idx::SITE, rot_t), (H + idx::SITE, rot_h)];
    let mut is_site = [false; NA];
    for (b, _) in sites {
        is_site[b..b + 3].fill(true);
    }
    let zt = match &m.sparse {
        // Zᵀ[:, i] = Σ_l Φ[i, l] C[:, l]: an axpy down a column of C per nonzero of Φ.
        Some(cols) => {
            let mut zt = DMatrix::<f64>::zeros(NA, NF);
            let cs = c.as_slice();
            let zs = zt.as_mut_slice();
            for (l, rows) in cols {
                let a = LOCAL_TO_AUG[*l];
                let col = &cs[a * NA..(a + 1) * NA];
                for &i in rows {
                    let f = phi[(i, *l)];
                    for (z, v) in zs[i * NA..(i + 1) * NA].iter_mut().zip(col) {
                        *z += f * v;
                    }
                }
            }
            zt
        }
        None => zt_dense(c, phi),
    };
    let mut zt = zt;
    // New fast block: Φ Zᵀ_l + Q, symmetrized.
    let zt_l = SMatrix::<f64, { loc::NL }, NF>::from_fn(|l, i| zt[(LOCAL_TO_AUG[l], i)]);
    let mut cff = crate::mm::mul(phi, &zt_l);
    add_noise(&mut cff, q, weights);
    // Slow-slow block: D C D with the sites rotated (rows, then columns).
    let f: Vec<f64> = (0..NA).map(|a| if is_fast[a] || is_site[a] { 1.0 } else { slow[a] }).collect();
    // (The fast rows and columns, whose factor is one, are rewritten below.)
    scale_sym(c, &f);
    for (base, rot) in sites {
        for j in 0..NA {
            if is_fast[j] {
                continue;
            }
            let v = rot * Vec3::new(c[(base, j)], c[(base + 1, j)], c[(base + 2, j)]);
            for k in 0..3 {
                c[(base + k, j)] = v[k];
            }
        }
        for i in 0..NA {
            if is_fast[i] {
                continue;
            }
            let v = rot * Vec3::new(c[(i, base)], c[(i, base + 1)], c[(i, base + 2)]);
            for k in 0..3 {
                c[(i, base + k)] = v[k];
            }
        }
    }
    for (b1, _) in sites {
        for (b2, _) in sites {
            for i in b1..b1 + 3 {
                for j in b2..b2 + 3 {
                    if (i, j) < (j, i) {
                        let m = 0.5 * (c[(i, j)] + c[(j, i)]);
                        c[(i, j)] = m;
                        c[(j, i)] = m;
                    }
                }
            }
        }
    }
    // New fast columns and rows: the slow rows of Zᵀ scaled or rotated, the fast block.
    for col in zt.as_mut_slice().chunks_exact_mut(NA) {
        for (v, fa) in col.iter_mut().zip(&f) {
            *v *= fa;
        }
    }
    for (base, rot) in sites {
        for i in 0..NF {
            let v = rot * Vec3::new(zt[(base, i)], zt[(base + 1, i)], zt[(base + 2, i)]);
            for k in 0..3 {
                zt[(base + k, i)] = v[k];
            }
        }
    }
    for i in 0..NF {
        for (j, &b) in fast.iter().enumerate() {
            zt[(b, i)] = 0.5 * (cff[(j, i)] + cff[(i, j)]);
        }
    }
    for (i, &a) in fast.iter().enumerate() {
        c.column_mut(a).copy_from(&zt.column(i));
    }
    for (i, &a) in fast.iter().enumerate() {
        for r in 0..NA {
            c[(a, r)] = zt[(r, i)];
        }
    }
}

/// `out += Σ_k w_k q_k`: a kind of weight one added as it is and one of weight zero not at all
/// (a run with some kinds off adds none of theirs).
fn add_noise(out: &mut FastQ, q: &[FastQ], weights: &[f64]) {
    assert_eq!(q.len(), weights.len(), "a map's noise kinds and the replay's weights differ");
    for (qg, &w) in q.iter().zip(weights) {
        if w == 1.0 {
            *out += qg;
        } else if w != 0.0 {
            *out += qg * w;
        }
    }
}

/// `C ← Φ C Φᵀ + Q` with the interval's map formed as a full transition matrix (the dense
/// reference implementation).
fn propagate_dense(c: &mut DMatrix<f64>, m: &MapOp, weights: &[f64]) {
    let mut phi = DMatrix::<f64>::zeros(NA, NA);
    for a in 0..NA {
        phi[(a, a)] = m.slow[a];
    }
    for (base, rot) in [(T + idx::SITE, m.rot_t), (H + idx::SITE, m.rot_h)] {
        for i in 0..3 {
            for j in 0..3 {
                phi[(base + i, base + j)] = rot[(i, j)];
            }
        }
    }
    let mut qf = FastQ::zeros();
    add_noise(&mut qf, &m.q, weights);
    let mut q = DMatrix::<f64>::zeros(NA, NA);
    for i in 0..loc::NF {
        let a = LOCAL_TO_AUG[i];
        for col in 0..NA {
            phi[(a, col)] = 0.0;
        }
        for (l, &b) in LOCAL_TO_AUG.iter().enumerate() {
            phi[(a, b)] = m.phi[(i, l)];
        }
        for j in 0..loc::NF {
            q[(a, LOCAL_TO_AUG[j])] = qf[(i, j)];
        }
    }
    let out = &phi * &*c * phi.transpose() + q;
    *c = out;
    symmetrize(c);
}

fn symmetrize(c: &mut DMatrix<f64>) {
    let n = c.nrows();
    for i in 0..n {
        for j in 0..i {
            let m = 0.5 * (c[(i, j)] + c[(j, i)]);
            c[(i, j)] = m;
            c[(j, i)] = m;
        }
    }
}

/// Zeroes rows and columns `first..first+k` and sets their block to `block`.
fn reset_block(c: &mut DMatrix<f64>, first: usize, k: usize, block: &DMatrix<f64>) {
    for i in first..first + k {
        c.row_mut(i).fill(0.0);
        c.column_mut(i).fill(0.0);
    }
    for i in 0..k {
        for j in 0..k {
            c[(first + i, first + j)] = block[(i, j)];
        }
    }
}

/// Covariance of `W X` for a sparse `W` given as rows of (augmented index, coefficient).
fn quad(c: &DMatrix<f64>, w: &[Vec<(usize, f64)>]) -> DMatrix<f64> {
    let n = w.len();
    let mut out = DMatrix::<f64>::zeros(n, n);
    for (i, wi) in w.iter().enumerate() {
        for (j, wj) in w.iter().enumerate() {
            let mut s = 0.0;
            for &(a, ca) in wi {
                for &(b, cb) in wj {
                    s += ca * cb * c[(a, b)];
                }
            }
            out[(i, j)] = s;
        }
    }
    out
}

/// Rows `rot · (Σ_k coeff_k · x_{base_k..base_k+3})`.
fn rows3(rot: &Mat3, terms: &[(usize, f64)]) -> Vec<Vec<(usize, f64)>> {
    (0..3)
        .map(|i| {
            let mut row = Vec::new();
            for &(base, coeff) in terms {
                for j in 0..3 {
                    let v = rot[(i, j)] * coeff;
                    if v != 0.0 {
                        row.push((base + j, v));
                    }
                }
            }
            row
        })
        .collect()
}

fn mat3_of(d: &DMatrix<f64>) -> Mat3 {
    Mat3::from_fn(|i, j| d[(i, j)])
}

/// The IMU data the partition derives from a sensor frame (increments over the frame divided by
/// it; the engine state is the last command's).
fn imu_of(f: &SensorFrame, dt: f64, engine_on: bool) -> ImuData {
    ImuData {
        omega_raw: Vec3::from(f.imu.value.delta_theta_body_rad) / dt,
        accel_raw: Vec3::from(f.imu.value.delta_v_body_m_s) / dt,
        engine_on,
    }
}

/// The per-frame map of frame `k−1 → k` before the flight software's measurement updates.
struct PreMap {
    m: LocalRows<{ loc::NF }>,
    gamma: SMatrix<f64, { loc::NF }, NW>,
    nav_decay: SVector<f64, { fsw::nav::NP }>,
}

/// Builds the pre-update map of one frame.
#[allow(clippy::too_many_lines)]
fn pre_map(
    vehicle: &sim::dynamics::Vehicle,
    x_prev: &TruthState,
    cmd_prev: &interfaces::msgs::ActuatorCmd,
    s_prev: &LocalRows<6>,
    x_now: &TruthState,
    nav_prev: &Estimate,
    imu: &ImuData,
    model: &MarkovModel,
    dt: f64,
) -> PreMap {
    use sim::linear::{col, row};
    const NU: usize = loc::NL + NW;
    type U<const R: usize> = SMatrix<f64, R, NU>;
    let thrust_cmd = Vec3::from(cmd_prev.thrust_accel_body_m_s2);
    let firing = thrust_cmd.norm() > 0.0;
    let inputs = StepInputs::ideal(thrust_cmd, Vec3::from(cmd_prev.torque_body_n_m));
    let (_, j) = sim::linear::rk4_step_with_jacobian(vehicle, x_prev, &inputs, dt);
    // Noise columns in U.
    const W_THR: usize = loc::NL;
    const W_TRQ: usize = loc::NL + 3;
    const W_V: usize = loc::NL + 6;
    const W_W: usize = loc::NL + 9;
    const W_ARW: usize = loc::NL + 12;
    const W_VRW: usize = loc::NL + 15;
    // The command of the previous frame.
    let mut cmd = U::<6>::zeros();
    cmd.fixed_columns_mut::<{ loc::NL }>(0).copy_from(s_prev);
    let a_cmd = cmd.fixed_rows::<3>(0).into_owned();
    let torque = cmd.fixed_rows::<3>(3).into_owned();
    // Truth.
    let mut tr = U::<13>::zeros();
    for k in 0..13 {
        tr.set_column(loc::T_POS + k, &j.fixed_view::<13, 1>(0, col::STATE + k));
    }
    let jt = j.fixed_columns::<3>(col::THRUST_CMD).into_owned();
    let jq = j.fixed_columns::<3>(col::TORQUE_CMD).into_owned();
    tr += jt * a_cmd + jq * torque;
    for k in 0..9 {
        if firing {
            let c = j.column(col::THR + k);
            for r in 0..13 {
                tr[(r, loc::T_THR + k)] += c[r];
            }
        }
        let c = j.column(col::TORQ + k);
        for r in 0..13 {
            tr[(r, loc::T_TORQ + k)] += c[r];
        }
    }
    for k in 0..3 {
        for r in 0..13 {
            tr[(r, loc::T_GD + k)] += j[(r, col::GD + k)];
            // Thrust noise is additive like the bias; the torquer noise rides in its bias slot.
            if firing {
                tr[(r, W_THR + k)] += j[(r, col::THR + 6 + k)];
            }
            tr[(r, W_TRQ + k)] += j[(r, col::TORQ + 6 + k)];
            tr[(r, W_V + k)] += j[(r, col::W_V + k)];
            tr[(r, W_W + k)] += j[(r, col::W_W + k)];
        }
    }
    // IMU: Δθ from the attitudes before and after, through the gyro errors.
    let z = ErrorParams::ZERO;
    let f_dth = |q0: &interfaces::Quat, q1: &interfaces::Quat, xi: &ErrorParams| {
        SMatrix::<f64, 3, 1>::from(sim::sensors::imu_delta_theta(q0, q1, xi, dt, &Vec3::zeros()))
    };
    let (q0, q1) = (x_prev.q_body_to_mci, x_now.q_body_to_mci);
    let d0 = lin::d3(|d| f_dth(&lin::rotate_body(&q0, d), &q1, &z), &Vec3::zeros(), 1e-6);
    let d1 = lin::d3(|d| f_dth(&q0, &lin::rotate_body(&q1, d), &z), &Vec3::zeros(), 1e-6);
    let dxi = lin::d_xi(|xi| f_dth(&q0, &q1, xi), &z);
    let mut dth = d1 * tr.fixed_rows::<3>(row::ATT);
    for k in 0..3 {
        for r in 0..3 {
            dth[(r, loc::T_ATT + k)] += d0[(r, k)];
        }
        dth[(k, W_ARW + k)] += 1.0;
    }
    for k in 0..9 {
        for r in 0..3 {
            dth[(r, loc::T_GYRO + k)] += dxi[(r, k)];
        }
    }
    // Δv from the true thrust acceleration through the accelerometer errors.
    let mk_inputs =
        |c: &Vec3, xi: &ErrorParams| StepInputs { thrust_errors: *xi, ..StepInputs::ideal(*c, Vec3::zeros()) };
    let a_thr =
        |c: &Vec3, xi: &ErrorParams| SMatrix::<f64, 3, 1>::from(sim::dynamics::true_thrust_body(&mk_inputs(c, xi)));
    let ta_c = lin::d3(|c| a_thr(c, &z), &thrust_cmd, 1e-6);
    let ta_xi = lin::d_xi(|xi| a_thr(&thrust_cmd, xi), &z);
    let a_true = sim::dynamics::true_thrust_body(&inputs);
    let mut athr = ta_c * a_cmd;
    if firing {
        for k in 0..9 {
            for r in 0..3 {
                athr[(r, loc::T_THR + k)] += ta_xi[(r, k)];
            }
        }
        for k in 0..3 {
            athr[(k, W_THR + k)] += 1.0;
        }
    }
    let f_dv =
        |a: &Vec3, xi: &ErrorParams| SMatrix::<f64, 3, 1>::from(sim::sensors::imu_delta_v(a, xi, dt, &Vec3::zeros()));
    let dv_a = lin::d3(|a| f_dv(a, &z), &a_true, 1e-6);
    let dv_xi = lin::d_xi(|xi| f_dv(&a_true, xi), &z);
    let mut dvel = dv_a * athr;
    for k in 0..9 {
        for r in 0..3 {
            dvel[(r, loc::T_ACC + k)] += dv_xi[(r, k)];
        }
    }
    for k in 0..3 {
        dvel[(k, W_VRW + k)] += 1.0;
    }
    // Gyro correction: ω̂ = e⁻¹(Δθ/Δt, ξ̂_gyro).
    let rem = |w: &Vec3, xi: &ErrorParams| SMatrix::<f64, 3, 1>::from(interfaces::errmodel::remove_errors(w, xi));
    let rz = lin::d3(|w| rem(w, &nav_prev.gyro), &imu.omega_raw, 1e-7);
    let rxi = interfaces::errmodel::remove_errors_xi(&imu.omega_raw, &nav_prev.gyro);
    let mut om = rz * dth * (1.0 / dt);
    for k in 0..9 {
        for r in 0..3 {
            om[(r, loc::H_GYRO + k)] += rxi[(r, k)];
        }
    }
    // Filter propagation from the corrected estimate.
    let mut xc = *nav_prev;
    xc.omega = interfaces::errmodel::remove_errors(&imu.omega_raw, &nav_prev.gyro);
    let (a, b, d) = frame_transition_blocks(&xc, imu, model, dt);
    let a = a.dense();
    let pa = lin::propagation_accel_jacobian(&xc, imu, model, dt);
    // Navigation core before the frame, with the rate replaced by the correction.
    // n1 = A n0 with n0 the unit rows of the core states and the corrected rate's rows: A's
    // columns placed at the local columns, plus A's rate columns times the rate's rows.
    let mut n1 = a.fixed_columns::<3>(idx::RATE) * om;
    let units = [
        (idx::SITE, loc::H_SITE, 3),
        (idx::POS, loc::H_POS, 3),
        (idx::VEL, loc::H_VEL, 3),
        (idx::ATT, loc::H_ATT, 3),
        (idx::DV, loc::H_DV, 1),
    ];
    for (i0, l0, n) in units {
        for k in 0..n {
            let col = a.column(i0 + k);
            let mut dst = n1.column_mut(l0 + k);
            dst += col;
        }
    }
    for (c, &i) in fsw::nav::COUPLED.iter().enumerate() {
        let l = aug_to_local(H + i).unwrap_or(0);
        for r in 0..16 {
            n1[(r, l)] += b[(r, c)];
        }
    }
    let pa16 = pa.fixed_rows::<16>(0).into_owned();
    n1 += pa16 * dvel * (1.0 / dt);
    // Assemble the fast rows.
    let mut full = U::<{ loc::NF }>::zeros();
    full.fixed_rows_mut::<13>(loc::T_POS).copy_from(&tr);
    full.fixed_rows_mut::<13>(loc::H_POS).copy_from(&n1.fixed_rows::<13>(idx::POS));
    for k in 0..6 {
        full[(loc::M_GA + k, loc::M_GA + k)] = 1.0;
    }
    full.fixed_rows_mut::<3>(loc::M_CMD).copy_from(&a_cmd);
    PreMap { m: crate::mm::columns(&full, 0), gamma: crate::mm::columns(&full, loc::NL), nav_decay: d }
}

/// A measurement's residual as a function of the truth (for its truth sensitivity).
struct TruthParams {
    site: Vec3,
    map: Vec3,
    star: Vec3,
    alt: [f64; 3],
    trn: ErrorParams,
    velm: ErrorParams,
}

/// Truth sensitivity `∂y/∂δx` of a residual `y(truth, params)` (columns: augmented indices).
fn truth_sensitivity<const R: usize>(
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

/// `C_A` update (Eq. 2.59) with gain `k`, truth sensitivity `ht`, filter sensitivity `hh` and
/// noise covariance `r` (masked by the sources).
///
/// With `W = [H_t, −Ĥ]` the residual's sensitivity and `U = [0; K; 0]` the gain's embedding,
/// `C ← (I + U W) C (I + U W)ᵀ + U R Uᵀ = C + U Yᵀ + Y Uᵀ` with `V = C Wᵀ`, `S = W V + R` and
/// `Y = V + ½ U S`: a symmetric rank-2m correction of the navigation rows and columns, written
/// from the same terms on both sides (exactly symmetric).
fn update_ca<const R: usize>(
    c: &mut DMatrix<f64>,
    k: &SMatrix<f64, N, R>,
    ht: &[(usize, SMatrix<f64, R, 1>)],
    hh: &SMatrix<f64, R, N>,
    r: &SMatrix<f64, R, R>,
) {
    // W as sparse columns: (augmented index, column of W).
    let mut w: Vec<(usize, SMatrix<f64, R, 1>)> = ht.to_vec();
    for j in 0..N {
        let col = -hh.column(j);
        if col.iter().any(|v| *v != 0.0) {
            w.push((H + j, col.into_owned()));
        }
    }
    // V = C Wᵀ (NA × m), from the columns of C (C symmetric).
    let mut v = DMatrix::<f64>::zeros(NA, R);
    for (a, wc) in &w {
        let ca = c.column(*a);
        for i in 0..R {
            if wc[i] != 0.0 {
                v.column_mut(i).axpy(wc[i], &ca, 1.0);
            }
        }
    }
    // S = W V + R.
    let mut sm = *r;
    for (a, wc) in &w {
        for i in 0..R {
            for j in 0..R {
                sm[(i, j)] += wc[i] * v[(*a, j)];
            }
        }
    }
    // Y = V + ½ U S (U nonzero in the navigation rows only).
    let ks = k * sm * 0.5;
    let mut y = v;
    for i in 0..N {
        for j in 0..R {
            y[(H + i, j)] += ks[(i, j)];
        }
    }
    // Column by column: d = K y[col, :]ᵀ + Y_H u[col, :]ᵀ (contiguous down the navigation rows).
    let yh = SMatrix::<f64, N, R>::from_fn(|i, j| y[(H + i, j)]);
    let cn = c.nrows();
    let cs = c.as_mut_slice();
    let mut d = [0.0; N];
    for col in 0..NA {
        d.fill(0.0);
        for j in 0..R {
            let a = y[(col, j)];
            let b = if (H..H + N).contains(&col) { k[(col - H, j)] } else { 0.0 };
            let kj = &k.as_slice()[j * N..(j + 1) * N];
            let hj = &yh.as_slice()[j * N..(j + 1) * N];
            for ((di, ki), hi) in d.iter_mut().zip(kj).zip(hj) {
                *di += ki * a + hi * b;
            }
        }
        for (i, di) in d.iter().enumerate() {
            cs[col * cn + H + i] += di;
        }
        if !(H..H + N).contains(&col) {
            for (i, di) in d.iter().enumerate() {
                cs[(H + i) * cn + col] += di;
            }
        }
    }
}

/// Tolerance of the positive semi-definiteness check: the smallest eigenvalue of the covariance
/// scaled to unit diagonal may be this far below zero (round-off of ~1e5 operations on entries of
/// order one is ~1e-11; a real loss of definiteness from a wrong transition is of order one).
pub const PSD_TOL: f64 = 1e-9;

/// Whether `c` is symmetric positive semi-definite to `tol`: with every state scaled by its
/// natural standard deviation (`scale`: its initial or steady-state variance, so that metres,
/// radians and parts per million weigh alike), `S C S + tol · max diag(S C S) · I` has a Cholesky
/// factorization and `S C S` is symmetric to `tol`. States that carry no variance (error sources
/// switched off in a budget) are covered: their round-off is measured on the same scale.
pub fn psd_within(c: &DMatrix<f64>, scale: &[f64], tol: f64) -> bool {
    let n = c.nrows();
    if !c.iter().all(|v| v.is_finite()) {
        return false;
    }
    let s: Vec<f64> = (0..n).map(|i| 1.0 / scale.get(i).copied().unwrap_or(1.0).max(1e-30).sqrt()).collect();
    let dmax = (0..n).map(|i| c[(i, i)] * s[i] * s[i]).fold(0.0f64, f64::max).max(1e-300);
    // Symmetric, and which states are correlated with another.
    let mut coupled = vec![false; n];
    for j in 0..n {
        for i in 0..j {
            let (a, b) = (c[(i, j)], c[(j, i)]);
            if ((a - b) * s[i] * s[j]).abs() > tol * dmax {
                return false;
            }
            if a != 0.0 || b != 0.0 {
                coupled[i] = true;
                coupled[j] = true;
            }
        }
    }
    // A state correlated with no other is its own 1 × 1 block of the (permuted) block-diagonal
    // matrix; the others are factorized together.
    let shift = tol * dmax;
    if (0..n).any(|i| !coupled[i] && c[(i, i)] * s[i] * s[i] + shift <= 0.0) {
        return false;
    }
    let k: Vec<usize> = (0..n).filter(|&i| coupled[i]).collect();
    let m = k.len();
    let mut scaled = DMatrix::<f64>::from_fn(m, m, |i, j| c[(k[i], k[j])] * s[k[i]] * s[k[j]]);
    for i in 0..m {
        scaled[(i, i)] += shift;
    }
    scaled.cholesky().is_some()
}

/// Smallest eigenvalue of `c` scaled by the states' natural variances, relative to the largest
/// scaled diagonal element.
fn min_rel_eig(c: &DMatrix<f64>, scale: &[f64]) -> f64 {
    let n = c.nrows();
    let s: Vec<f64> = (0..n).map(|i| 1.0 / scale.get(i).copied().unwrap_or(1.0).max(1e-30).sqrt()).collect();
    let cs = DMatrix::<f64>::from_fn(n, n, |i, j| c[(i, j)] * s[i] * s[j]);
    let dmax = (0..n).map(|i| cs[(i, i)]).fold(0.0f64, f64::max).max(1e-300);
    cs.symmetric_eigenvalues().iter().copied().fold(f64::INFINITY, f64::min) / dmax
}

/// Time of the PDI on the noise-free reference \[s\] (the partition on the noise-free plant).
pub fn reference_pdi_time(s: &Scenario) -> Result<f64> {
    let cfg = PartitionConfig::from_scenario(s);
    let mut plant = Plant::new(s, 0, 0, false);
    let Some(mut fsw) = Partition::new(cfg, initial_estimate(s), None) else {
        bail!("flight software refused its configuration")
    };
    let dt = cfg.gnc.frame_ns as f64 * 1e-9;
    let max_frames = (s.time.max_flight_time_s / dt).ceil() as u64;
    for _ in 0..max_frames {
        let sf = plant.sensor_frame();
        let out = fsw.step(&sf);
        if out.telemetry.phase != Phase::Coast {
            return Ok(sf.time.as_secs_f64());
        }
        plant.step(&out.cmd);
    }
    bail!("the reference never reached PDI")
}

/// One covariance interval's map as the replay applies it (see [`propagate`]).
struct MapOp {
    phi: LocalRows<{ loc::NF }>,
    /// Per noise kind, or one (the sum).
    q: Vec<FastQ>,
    slow: Vec<f64>,
    rot_t: Mat3,
    rot_h: Mat3,
    /// The nonzero entries of `phi` by local column, (column, rows), if they are few enough for
    /// the sparse product to be the cheaper (the coast's maps: about a tenth of the entries).
    sparse: Option<Vec<(usize, Vec<usize>)>>,
}

impl MapOp {
    fn new(phi: LocalRows<{ loc::NF }>, q: Vec<FastQ>, slow: Vec<f64>, rot_t: Mat3, rot_h: Mat3) -> MapOp {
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
struct UpdateOp {
    sensor: Sensor,
    frame: u64,
    /// The plant's altitude when it sampled the sensor (its operating window is on the truth).
    plant_alt_m: f64,
    dim: usize,
    h: Vec<f64>,
    ht: Vec<(usize, [f64; 3])>,
    alt_m: f64,
}

impl UpdateOp {
    /// Whether the plant of a case with error model `spec` and sample periods `periods` makes
    /// this sample: a sensor of a longer period, or of a narrower altitude window, samples a
    /// subset of the recorded frames.
    fn sampled_by(&self, spec: &ErrorSpec, periods: &[u64; 4]) -> bool {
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
struct SampleAt {
    frame: u64,
    plant_alt_m: f64,
}

/// A sparse augmented vector: (index, value).
type Sparse = Vec<(usize, f64)>;

/// A record: its time, phase, event, the reference truth (for the local frame), and at contact
/// the landing frame and the contact shaping vectors (Eq. 6.9).
struct RecordOp {
    now: TimeNs,
    phase: Phase,
    event: Option<Event>,
    truth: TruthState,
    lf: Option<Mat3>,
    contact: Option<(Sparse, Sparse)>,
}

/// One step of the covariance arithmetic along the reference, in the order the run makes it.
/// Everything that depends on the reference trajectory (maps, sensitivities, schedule, event
/// geometry) is in the step; everything that depends on the error levels (initial covariances,
/// noise, Markov variances, gains) is the replay's.
enum Op {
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
struct Replay {
    spec: ErrorSpec,
    opts: Options,
    c: DMatrix<f64>,
    phat: Filter,
    psd_scale: Vec<f64>,
    markov: MarkovModel,
    periods: [u64; 4],
    shape: bool,
    records: Vec<Record>,
    pdi_sigma: f64,
    shaped: bool,
    min_eig: f64,
    /// Largest relative difference of the onboard covariance's diagonal from the flight
    /// software's at the recorded check points ([`Op::PhatCheck`]).
    phat_vs_fsw: f64,
    /// The weights of the maps' noise kinds with [`Options::split_noise`] ([`kind_weights`]),
    /// else one (the maps' noise is weighted already).
    q_weights: Vec<f64>,
}

impl Replay {
    fn new(s: &Scenario, opts: &Options, dt: f64) -> Replay {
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
    fn apply(&mut self, op: &Op) -> Result<()> {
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
                if u.sensor == Sensor::Altimeter {
                    let x = &self.phat.x;
                    let range = fsw::trigger::great_circle(&x.r, &x.r_site, R_MOON_M).rho_m;
                    let switch = spec.altimeter_near_site_range_m;
                    if fsw::partition::altimeter_model_ambiguous(x, &self.phat.p, range, switch) {
                        return Ok(());
                    }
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

    fn update<const R: usize>(&mut self, u: &UpdateOp, sig: f64, group: Group) {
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

/// Covariance shaping at an event whose condition `kᵀ x = 0` has the rate `kᵀ ẋ` (Eqs. 6.1-6.11,
/// β = 0): the dispersions at the dispersed event time, `C − u kᵀC − Ck uᵀ + u uᵀ (kᵀCk)` with
/// `u = ẋ / kᵀẋ`, and the 1σ time slip `√(kᵀCk) / |kᵀẋ|`; `None` if the condition does not move.
fn shape(c: &DMatrix<f64>, kv: &[(usize, f64)], xd: &[(usize, f64)]) -> Option<(DMatrix<f64>, f64)> {
    let kvm = sparse_col(kv);
    let xdm = sparse_col(xd);
    let kxf = (kvm.transpose() * &xdm)[(0, 0)];
    (kxf.abs() > 0.0).then(|| {
        let u = &xdm / kxf;
        let kc = kvm.transpose() * c; // 1 × NA
        let kck = (&kc * &kvm)[(0, 0)];
        let mut out = c - &u * &kc - kc.transpose() * u.transpose() + &u * u.transpose() * kck;
        symmetrize(&mut out);
        (out, kck.max(0.0).sqrt() / kxf.abs())
    })
}

fn sparse_col(v: &[(usize, f64)]) -> DMatrix<f64> {
    let mut m = DMatrix::<f64>::zeros(NA, 1);
    for &(a, x) in v {
        m[(a, 0)] += x;
    }
    m
}

fn dense_entries(m: &DMatrix<f64>) -> Vec<(usize, f64)> {
    m.iter().enumerate().filter(|(_, v)| **v != 0.0).map(|(i, v)| (i, *v)).collect()
}

/// What enters a covariance interval's map, in order: a frame linearized on its own, a coast
/// frame whose map is held (see [`Acc::hold`]), a guidance step (rows of the held guidance over
/// the local vector). The maps are composed from these when the interval ends.
enum Job {
    Frame(Box<PreInputs>),
    /// A run of `n` held coast frames: the inputs of its first and (if `n > 1`) its last.
    Hold {
        first: Box<PreInputs>,
        last: Option<Box<PreInputs>>,
        n: u32,
    },
    Guidance(Box<LocalRows<6>>),
}

/// The current covariance interval's jobs and the frame-map context they are composed in (it
/// changes only between intervals: at the filter's terrain switch, right after a flush).
#[derive(Default)]
struct Interval {
    jobs: Vec<Job>,
    ctx: Option<FrameCtx>,
}

impl Interval {
    fn push(&mut self, job: Job, ctx: &FrameCtx) {
        self.jobs.push(job);
        self.ctx = Some(*ctx);
    }

    /// Adds a held coast frame: it extends the latest run of held frames, if that is the latest
    /// job, or starts one (only a run's first and last frames are linearized).
    fn hold(&mut self, inputs: PreInputs, ctx: &FrameCtx) {
        if let Some(Job::Hold { last, n, .. }) = self.jobs.last_mut() {
            *n += 1;
            match last {
                Some(b) => **b = inputs,
                None => *last = Some(Box::new(inputs)),
            }
            self.ctx = Some(*ctx);
        } else {
            self.push(Job::Hold { first: Box::new(inputs), last: None, n: 1 }, ctx);
        }
    }

    /// The length of the interval's one run of held coast frames and its context, if that is all
    /// the interval is (a candidate for a [`Block`]).
    fn held_key(&self) -> Option<(u32, u32)> {
        match (self.jobs.as_slice(), &self.ctx) {
            ([Job::Hold { n, .. }], Some(ctx)) => Some((*n, ctx.version)),
            _ => None,
        }
    }

    /// Whether the latest job holds a coast map (the next coast frame reuses its command
    /// Jacobian).
    fn holding(&self) -> bool {
        matches!(self.jobs.last(), Some(Job::Hold { .. }))
    }

    /// The interval's map, composed frame by frame (runs of held coast frames and of held
    /// powered cycles as their powers); `None` if nothing entered the interval.
    fn compose(self) -> Option<MapOp> {
        let ctx = self.ctx?;
        let mut acc = Acc::new(ctx.noise_kinds());
        let jobs = self.jobs;
        let mut i = 0;
        while i < jobs.len() {
            let n = if ctx.block > 1 { held_cycles(&jobs[i..], ctx.cycle) } else { 0 };
            if n > 0 {
                let len = n * (ctx.cycle + 1);
                acc.materialize(&ctx);
                acc.apply_frame(&cycles_map(&jobs[i..i + len], n, &ctx));
                i += len;
                continue;
            }
            let run = if ctx.cycle > 0 {
                jobs[i..].iter().take_while(|j| matches!(j, Job::Frame(f) if f.powered)).count()
            } else {
                0
            };
            if run > 1 {
                acc.materialize(&ctx);
                acc.apply_frame(&held_frames(&jobs[i..i + run], &ctx));
                i += run;
                continue;
            }
            match &jobs[i] {
                Job::Hold { first, last, n } => {
                    acc.hold(&ctx, (**first).clone());
                    if let (Some(l), Some((_, held_n, held_last))) = (last, &mut acc.held) {
                        *held_n = *n;
                        *held_last = Some((**l).clone());
                    }
                }
                Job::Frame(f) => {
                    acc.materialize(&ctx);
                    acc.apply_frame(&ctx.frame(f));
                }
                Job::Guidance(g) => {
                    acc.materialize(&ctx);
                    acc.guidance(g);
                }
            }
            i += 1;
        }
        Some(acc.map(&ctx))
    }
}

/// How many complete guidance cycles (`cycle` frames, then the guidance step) the jobs start
/// with (none if `cycle` is 0: powered cycles are not held).
fn held_cycles(jobs: &[Job], cycle: usize) -> usize {
    if cycle == 0 {
        return 0;
    }
    jobs.chunks_exact(cycle + 1)
        .take_while(|c| {
            c[..cycle].iter().all(|j| matches!(j, Job::Frame(f) if f.powered)) && matches!(c[cycle], Job::Guidance(_))
        })
        .count()
}

/// The guidance step as a frame map: the held command's rows replaced by the guidance
/// Jacobian, no time passing.
fn guidance_frame(g: &LocalRows<6>, kinds: usize) -> Frame {
    let mut a = SMatrix::<f64, { loc::NF }, { loc::NF }>::identity();
    let mut b = SMatrix::<f64, { loc::NF }, { loc::NCP }>::zeros();
    for r in 0..6 {
        for c in 0..loc::NF {
            a[(loc::M_GA + r, c)] = g[(r, c)];
        }
        for c in 0..loc::NCP {
            b[(loc::M_GA + r, c)] = g[(r, loc::NF + c)];
        }
    }
    Frame {
        a,
        b,
        dc: [1.0; loc::NCP],
        decay: SVector::repeat(1.0),
        rot: Mat3::identity(),
        q: vec![FastQ::zeros(); kinds],
    }
}

/// The map of a run of powered frames (between guidance steps): the central frame's map (the
/// mean of the two central ones for an even count) powered over the run.
fn held_frames(jobs: &[Job], ctx: &FrameCtx) -> Box<Frame> {
    let n = jobs.len();
    let frame = |k: usize| match &jobs[k] {
        Job::Frame(i) => Some(ctx.frame(i)),
        _ => None,
    };
    let (lo, hi) = ((n - 1) / 2, n / 2);
    let (Some(a), Some(b)) = (frame(lo), frame(hi)) else {
        unreachable!("a held run of powered frames has frames only")
    };
    let f = if lo == hi { a } else { a.mean(&b) };
    f.power(n as u32)
}

/// The map of one complete guidance cycle (`jobs`: its frames, then its guidance step): its
/// frames held ([`held_frames`]), then the guidance step.
fn cycle_map(jobs: &[Job], ctx: &FrameCtx) -> Box<Frame> {
    let d = ctx.cycle;
    let Job::Guidance(g) = &jobs[d] else {
        unreachable!("held_cycles admits only complete cycles: frames, then the guidance step")
    };
    held_frames(&jobs[..d], ctx).then(&guidance_frame(g, ctx.noise_kinds()))
}

/// The map of `n` consecutive complete guidance cycles: split into blocks of at most
/// `ctx.block` cycles, as even as can be, each block the power of its central cycle's map (the
/// mean of the two central ones for an even count), composed in order.
fn cycles_map(jobs: &[Job], n: usize, ctx: &FrameCtx) -> Box<Frame> {
    let w = ctx.cycle + 1;
    let cycle = |k: usize| cycle_map(&jobs[k * w..(k + 1) * w], ctx);
    let blocks = n.div_ceil(ctx.block.max(1));
    let mut out: Option<Box<Frame>> = None;
    let mut start = 0;
    for b in 0..blocks {
        let len = n / blocks + usize::from(b < n % blocks);
        let (lo, hi) = (start + (len - 1) / 2, start + len / 2);
        let c = if lo == hi { cycle(lo) } else { cycle(lo).mean(&cycle(hi)) };
        let p = c.power(len as u32);
        out = Some(match out {
            None => p,
            Some(o) => o.then(&p),
        });
        start += len;
    }
    out.unwrap_or_else(|| cycle(0))
}

/// Coast intervals held together: consecutive intervals that are each one run of held coast
/// frames of the same length in the same frame-map context. They all take the middle one's map
/// (midpoint rule over the block, as over a run of frames), so one map is composed per block.
#[derive(Default)]
struct Block {
    slots: Vec<usize>,
    ivs: Vec<Interval>,
}

/// Intervals of held coast frames per [`Block`] (odd: a block has a middle interval).
const COAST_BLOCK: usize = 5;

/// The streamed replay has stopped (on an error of its own, which it reports).
#[derive(Debug)]
struct ReplayStopped;

impl std::fmt::Display for ReplayStopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the replay stopped")
    }
}

impl std::error::Error for ReplayStopped {}

/// A message to a replay: a step in order, or a composed map for its slot.
enum Msg {
    Op(Op),
    /// Consecutive steps, sent together (one wake-up of the replay per batch).
    Ops(Vec<Op>),
    Map(usize, std::sync::Arc<MapOp>),
}

/// Steps per [`Msg::Ops`] batch of a streamed recording.
const STREAM_BATCH: usize = 64;

/// Steps waiting for their maps, applied in order as the maps arrive.
#[derive(Default)]
struct Queue {
    ops: std::collections::VecDeque<Op>,
    maps: std::collections::HashMap<usize, std::sync::Arc<MapOp>>,
}

impl Queue {
    fn take(&mut self, m: Msg) {
        match m {
            Msg::Op(op) => self.ops.push_back(op),
            Msg::Ops(ops) => self.ops.extend(ops),
            Msg::Map(i, map) => {
                self.maps.insert(i, map);
            }
        }
    }

    /// Applies the steps up to the first whose map has not arrived.
    fn drain(&mut self, r: &mut Replay) -> Result<()> {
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
    fn finish(&self) -> Result<()> {
        match self.ops.front() {
            Some(Op::MapSlot(i)) => bail!("map {i} of the recording was never composed"),
            Some(_) => bail!("the recording's steps were left unapplied"),
            None => Ok(()),
        }
    }
}

/// Where the recording's steps go.
enum Out {
    /// Applied on the recording thread, each map composed there, in order.
    Live { replay: Box<Replay>, queue: Queue },
    /// Kept; the maps are composed in parallel and arrive on the channel.
    Tape { ops: Vec<Op> },
    /// Sent, in batches, to a replay that applies them as they arrive, the maps composed in
    /// parallel.
    Stream { batch: Vec<Op> },
}

/// The recording's output, the numbering of its maps and the open block of held coast intervals.
struct Sink {
    out: Out,
    /// Where the parallel tasks send the maps (and a stream its steps); `None` for `Live`.
    tx: Option<std::sync::mpsc::Sender<Msg>>,
    maps: usize,
    block: Option<Block>,
    /// Intervals per block (1: no blocks).
    block_len: usize,
}

impl Sink {
    fn new(out: Out, tx: Option<std::sync::mpsc::Sender<Msg>>, opts: &Options) -> Sink {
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
    fn slot(&mut self) -> Result<usize> {
        let slot = self.maps;
        self.maps += 1;
        self.emit(Op::MapSlot(slot))?;
        Ok(slot)
    }

    /// Composes `iv`'s map for `slots`: here (`Live`) or in a parallel task.
    fn compose<'s>(&mut self, slots: Vec<usize>, iv: Interval, scope: &rayon::Scope<'s>) -> Result<()> {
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
    fn flush<'s>(&mut self, iv: &mut Interval, scope: &rayon::Scope<'s>) -> Result<()> {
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
struct Recorded {
    t_pdi_s: f64,
    /// Times of the PDI frame and of the frame before it \[ns\].
    pdi_ns: (u64, u64),
    frames: u64,
}

/// Whether `a` and `b` differ at most in the TRN cycle, the sensors' altitude windows and the
/// PDI trigger (cases that [`Tape::replay_group`] replays together).
pub fn same_error_levels(a: &Scenario, b: &Scenario) -> bool {
    let mut n = a.clone();
    n.sensors.trn.period_s = b.sensors.trn.period_s;
    set_windows(&mut n, b);
    n.pdi = b.pdi;
    n == *b
}

/// Whether `a` and `b` have the same white-noise levels in the frame maps (a recording without
/// [`Options::split_noise`] serves only its own).
pub fn same_map_noise(a: &Scenario, b: &Scenario) -> bool {
    let dt = PartitionConfig::from_scenario(a).gnc.frame_ns as f64 * 1e-9;
    noise_intensities(&ErrorSpec::from_scenario(a), Sources::all(), dt)
        == noise_intensities(&ErrorSpec::from_scenario(b), Sources::all(), dt)
}

/// `s` with `from`'s altitude windows of the altimeter, the TRN and the velocimeter.
fn set_windows(s: &mut Scenario, from: &Scenario) {
    let (a, f) = (&mut s.sensors, &from.sensors);
    (a.altimeter.min_altitude_m, a.altimeter.max_altitude_m) = (f.altimeter.min_altitude_m, f.altimeter.max_altitude_m);
    (a.trn.min_altitude_km, a.trn.max_altitude_km) = (f.trn.min_altitude_km, f.trn.max_altitude_km);
    (a.velocimeter.min_altitude_m, a.velocimeter.max_altitude_m) =
        (f.velocimeter.min_altitude_m, f.velocimeter.max_altitude_m);
}

/// `s` with each of the altimeter's, the TRN's and the velocimeter's altitude windows widened to
/// cover `other`'s where the two overlap (disjoint windows are left: their union would sample
/// the gap between them too).
pub fn widen_windows(s: &mut Scenario, other: &Scenario) {
    let (a, o) = (&mut s.sensors, &other.sensors);
    let widen = |lo: &mut f64, hi: &mut f64, olo: f64, ohi: f64| {
        if olo <= *hi && ohi >= *lo {
            *lo = lo.min(olo);
            *hi = hi.max(ohi);
        }
    };
    widen(
        &mut a.altimeter.min_altitude_m,
        &mut a.altimeter.max_altitude_m,
        o.altimeter.min_altitude_m,
        o.altimeter.max_altitude_m,
    );
    widen(&mut a.trn.min_altitude_km, &mut a.trn.max_altitude_km, o.trn.min_altitude_km, o.trn.max_altitude_km);
    widen(
        &mut a.velocimeter.min_altitude_m,
        &mut a.velocimeter.max_altitude_m,
        o.velocimeter.min_altitude_m,
        o.velocimeter.max_altitude_m,
    );
}

/// Why a recording of `base` cannot serve `s` (PDI timing and white-noise levels aside: a time
/// trigger must fire at the recorded PDI frame, which only the recording knows, and other noise
/// levels need maps that keep them apart: [`Tape::compatible`]), if it cannot: `s` may differ only
/// in the DSN quality, the gravity disturbance level, the main engine's and the altimeter's error
/// levels (σ's and white noise, not correlation times), a TRN cycle that is a multiple of the
/// base's, sensor altitude windows within the base's, and the PDI trigger. Error levels enter the
/// covariance arithmetic only in the replay (initial covariances, Markov variances, measurement
/// noise, gains); on the reference they change only how the flight filter's gains act on its
/// millimetre-level residuals.
pub fn shares_reference(base: &Scenario, s: &Scenario) -> std::result::Result<(), String> {
    let b = base;
    let mut n = s.clone();
    n.initial_conditions.dsn = b.initial_conditions.dsn.clone();
    n.environment.gravity_disturbance.sigma_mgal = b.environment.gravity_disturbance.sigma_mgal;
    n.sensors.trn.period_s = b.sensors.trn.period_s;
    set_windows(&mut n, b);
    {
        let (e, f) = (&mut n.actuators.main_engine, &b.actuators.main_engine);
        e.scale_ppm.sigma = f.scale_ppm.sigma;
        e.alignment_mrad.sigma = f.alignment_mrad.sigma;
        e.bias_mm_s2.sigma = f.bias_mm_s2.sigma;
        e.noise_mm_s2 = f.noise_mm_s2;
        let (a, f) = (&mut n.sensors.altimeter, &b.sensors.altimeter);
        a.scale_pct.sigma = f.scale_pct.sigma;
        a.bias_m.sigma = f.bias_m.sigma;
        a.terrain_bias.sigma_m = f.terrain_bias.sigma_m;
        a.noise_above_20km_m = f.noise_above_20km_m;
        a.noise_2_to_20km_m = f.noise_2_to_20km_m;
        a.noise_below_2km_m = f.noise_below_2km_m;
    }
    n.pdi = b.pdi;
    if n != *b {
        return Err("it differs from the recorded scenario beyond the DSN quality, the gravity disturbance \
                    level, the main engine's and the altimeter's error levels, the TRN cycle, the sensors' \
                    altitude windows and the PDI trigger"
            .into());
    }
    let dt = PartitionConfig::from_scenario(b).gnc.frame_ns as f64 * 1e-9;
    let (sb, sc) = (ErrorSpec::from_scenario(b), ErrorSpec::from_scenario(s));
    let pb = sim::plant::sample_periods(&sb, dt)[Sensor::Trn as usize - 1];
    let pc = sim::plant::sample_periods(&sc, dt)[Sensor::Trn as usize - 1];
    if !pc.is_multiple_of(pb) {
        return Err(format!("its TRN cycle ({pc} frames) is not a multiple of the recorded one ({pb} frames)"));
    }
    for (name, wb, wc) in [
        ("altimeter", sb.altimeter_window, sc.altimeter_window),
        ("TRN", sb.trn_window, sc.trn_window),
        ("velocimeter", sb.velocimeter_window, sc.velocimeter_window),
    ] {
        if wc.min_altitude_m < wb.min_altitude_m || wc.max_altitude_m > wb.max_altitude_m {
            return Err(format!(
                "its {name} window ({:.0}-{:.0} m) is not within the recorded one ({:.0}-{:.0} m)",
                wc.min_altitude_m, wc.max_altitude_m, wb.min_altitude_m, wb.max_altitude_m
            ));
        }
    }
    Ok(())
}

/// The reference of a scenario and the covariance steps along it, recorded once and replayed
/// for any scenario that differs only in the error levels the replay takes from it (the initial
/// navigation quality, the gravity disturbance level), in a sensor cycle that is a multiple of
/// the recorded one or a sensor altitude window within the recorded one (each a subset of the
/// recorded measurements), or in a time trigger that fires at the recorded PDI frame; recorded
/// with [`Options::split_noise`], for any error sources. The multi-parameter study's 36 cases
/// share one reference, the TRN-altitude study's 18 another, the error budget's 10 a third.
pub struct Tape {
    scenario: Scenario,
    opts: Options,
    ops: Vec<Op>,
    rec: Recorded,
}

impl std::fmt::Debug for Tape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tape")
            .field("steps", &self.ops.len())
            .field("frames", &self.rec.frames)
            .field("t_pdi_s", &self.rec.t_pdi_s)
            .finish_non_exhaustive()
    }
}

impl Tape {
    /// Records the reference of `s` with `opts`.
    pub fn record(s: &Scenario, opts: &Options) -> Result<Tape> {
        let (tx, rx) = std::sync::mpsc::channel();
        let mut sink = Sink::new(Out::Tape { ops: Vec::new() }, Some(tx), opts);
        let rec = rayon::scope(|sc| record_all(s, opts, &mut sink, sc))?;
        let Sink { out: Out::Tape { mut ops }, maps, tx, .. } = sink else { bail!("the tape's sink changed") };
        // The map tasks are done (the scope ended): the channel closes with this last sender.
        drop(tx);
        let mut done: Vec<Option<std::sync::Arc<MapOp>>> = (0..maps).map(|_| None).collect();
        for m in rx {
            if let Msg::Map(i, m) = m {
                done[i] = Some(m);
            }
        }
        for op in &mut ops {
            if let Op::MapSlot(i) = *op {
                let Some(m) = done[i].take() else { bail!("map {i} of the recording was never composed") };
                *op = Op::Map(m);
            }
        }
        Ok(Tape { scenario: s.clone(), opts: *opts, ops, rec })
    }

    /// Reference PDI time \[s\].
    pub fn t_pdi_s(&self) -> f64 {
        self.rec.t_pdi_s
    }

    /// Why `s` cannot be replayed on this tape, if it cannot.
    pub fn compatible(&self, s: &Scenario) -> std::result::Result<(), String> {
        shares_reference(&self.scenario, s)?;
        let b = &self.scenario;
        let dt = PartitionConfig::from_scenario(b).gnc.frame_ns as f64 * 1e-9;
        let (sb, sc) = (ErrorSpec::from_scenario(b), ErrorSpec::from_scenario(s));
        if self.opts.split_noise {
            if kind_weights(&sc, Sources::all(), &sb, dt).is_none() {
                return Err("it has white noise of a kind the recording has none of".into());
            }
        } else if !same_map_noise(b, s) {
            return Err(
                "its white-noise levels differ from those in the recorded maps (record with split_noise)".into()
            );
        }
        if s.pdi != b.pdi {
            let t = PartitionConfig::from_scenario(s).gnc.pdi_time_ns;
            let (at, before) = self.rec.pdi_ns;
            if s.pdi.trigger != PdiTrigger::Time || !(before < t && t <= at) {
                return Err("its PDI trigger does not fire at the recorded PDI frame".into());
            }
        }
        Ok(())
    }

    /// The LinCov run of `s` on this reference.
    pub fn replay(&self, s: &Scenario) -> Result<LinCov> {
        self.replay_sources(s, self.opts.sources)
    }

    /// The LinCov run of `s` on this reference with only `sources` on in the truth model. A
    /// recording made with [`Options::split_noise`] serves any sources (the maps are the same
    /// and everything else that depends on them is the replay's); another only its own.
    pub fn replay_sources(&self, s: &Scenario, sources: Sources) -> Result<LinCov> {
        if let Err(why) = self.compatible(s) {
            bail!("the scenario cannot be replayed on this reference: {why}");
        }
        if !self.opts.split_noise && sources != self.opts.sources {
            bail!("this reference's maps carry its own sources' noise: record it with split_noise for others");
        }
        let mut r = self.replayer(s, sources);
        for op in &self.ops {
            r.apply(op)?;
        }
        // The comparison with the flight software holds for the recorded filter configuration.
        let same_filter = s == &self.scenario;
        Ok(finish(r, &self.rec, same_filter))
    }

    /// A replay of `s` (compatible) with `sources` on, its noise weighted against the recorded maps'.
    fn replayer(&self, s: &Scenario, sources: Sources) -> Replay {
        let dt = PartitionConfig::from_scenario(s).gnc.frame_ns as f64 * 1e-9;
        let mut r = Replay::new(s, &Options { sources, ..self.opts }, dt);
        if self.opts.split_noise {
            let recorded = ErrorSpec::from_scenario(&self.scenario);
            if let Some(w) = kind_weights(&r.spec, sources, &recorded, dt) {
                r.q_weights = w;
            }
        }
        r
    }

    /// The runs of scenarios, each compatible with this tape, that differ from each other only in
    /// the TRN cycle and the PDI trigger. Their steps coincide up to the first measurement one of
    /// them uses and another does not, or the PDI if their shaping differs (on the baseline: the
    /// PDI, after five sixths of the steps), so they are replayed together to there and each on its
    /// own from there. Each result equals [`Tape::replay`] of its scenario bit for bit.
    pub fn replay_group(&self, group: &[&Scenario]) -> Result<Vec<LinCov>> {
        let Some(first) = group.first() else { return Ok(Vec::new()) };
        for s in group {
            if let Err(why) = self.compatible(s) {
                bail!("the scenario cannot be replayed on this reference: {why}");
            }
            if !same_error_levels(s, first) {
                bail!("a group replays scenarios that differ only in the TRN cycle and the PDI trigger");
            }
        }
        let own: Vec<Replay> = group.iter().map(|s| self.replayer(s, self.opts.sources)).collect();
        let lead = &own[0];
        let split = self
            .ops
            .iter()
            .position(|op| match op {
                Op::Pdi { .. } => own.iter().any(|r| r.shape != lead.shape),
                Op::Update(u) => {
                    let due = |r: &Replay| u.sampled_by(&r.spec, &r.periods);
                    own.iter().any(|r| due(r) != due(lead))
                }
                _ => false,
            })
            .unwrap_or(self.ops.len());
        let mut shared = lead.clone();
        for op in &self.ops[..split] {
            shared.apply(op)?;
        }
        group
            .iter()
            .zip(own)
            .map(|(s, o)| {
                let mut r = shared.clone();
                r.spec = o.spec;
                r.periods = o.periods;
                r.shape = o.shape;
                r.q_weights = o.q_weights;
                for op in &self.ops[split..] {
                    r.apply(op)?;
                }
                Ok(finish(r, &self.rec, *s == &self.scenario))
            })
            .collect()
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

/// [`record_run`], then the last block of held coast intervals composed.
fn record_all<'s>(s: &Scenario, opts: &Options, sink: &mut Sink, sc: &rayon::Scope<'s>) -> Result<Recorded> {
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
    let Some(mut fsw): Option<Partition<'static>> = Partition::new(cfg, x0, None) else {
        bail!("flight software refused its configuration")
    };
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
        if powered && h0 > 0.0 && h1 <= 0.0 {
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

#[allow(clippy::too_many_arguments)]
fn record(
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

#[cfg(test)]
mod tests {
    use super::*;
    use fsw::nav::{propagate_state, surface_speed};
    use fsw::partition::nav_state;
    use sim::dynamics::rk4_step;

    /// The reference partition and plant flown to frame `k_stop`, with what the frame map of the
    /// next frame needs.
    struct At {
        plant: Plant,
        fsw: Partition<'static>,
        vehicle: sim::dynamics::Vehicle,
        prev_truth: TruthState,
        prev_cmd: interfaces::msgs::ActuatorCmd,
    }

    fn fly_to(s: &Scenario, k_stop: u64) -> At {
        let cfg = PartitionConfig::from_scenario(s);
        let mut plant = Plant::new(s, 0, 0, false);
        let vehicle = *plant.vehicle();
        let mut fsw = Partition::new(cfg, initial_estimate(s), None).unwrap();
        let mut prev_truth = *plant.truth();
        let mut prev_cmd = interfaces::msgs::ActuatorCmd::default();
        for _ in 0..k_stop {
            let sf = plant.sensor_frame();
            let out = fsw.step(&sf);
            prev_truth = *plant.truth();
            prev_cmd = out.cmd;
            plant.step(&out.cmd);
        }
        At { plant, fsw, vehicle, prev_truth, prev_cmd }
    }

    /// A random-looking but deterministic perturbation of the local vector, scaled per component
    /// to the size of a typical dispersion.
    fn perturbation(eps: f64) -> SVector<f64, { loc::NL }> {
        let scale = |l: usize| -> f64 {
            match l {
                0..3 | 13..16 | 74..77 => 10.0,
                3..6 | 16..19 => 0.01,
                6..9 | 19..22 => 1e-4,
                9..12 | 22..25 => 1e-5,
                12 | 25 => 0.01,
                26..35 => 1e-3,
                _ => 1e-4,
            }
        };
        SVector::<f64, { loc::NL }>::from_fn(|l, _| eps * scale(l) * (((l * 7919 + 13) % 97) as f64 / 48.5 - 1.0))
    }

    fn seg(v: &SVector<f64, { loc::NL }>, l: usize) -> Vec3 {
        Vec3::new(v[l], v[l + 1], v[l + 2])
    }

    fn params(v: &SVector<f64, { loc::NL }>, l: usize) -> ErrorParams {
        ErrorParams { scale: seg(v, l), misalignment: seg(v, l + 3), bias: seg(v, l + 6) }
    }

    /// The frame `k−1 → k` of the closed loop from a perturbed state, nonlinearly, with the same
    /// functions the closed loop calls; returns the fast part after it.
    fn frame_from(
        at: &At,
        gnc: &fsw::gnc::Gnc,
        nav_prev: &Estimate,
        g: &fsw::guidance::GuidanceCmd,
        d: &SVector<f64, { loc::NL }>,
        dt: f64,
        model: &MarkovModel,
    ) -> (TruthState, Estimate, Vec3) {
        let mut xh = *nav_prev;
        let mut dx = fsw::nav::ErrVec::zeros();
        for k in 0..13 {
            dx[idx::POS + k] = d[loc::H_POS + k];
        }
        for k in 0..3 {
            dx[idx::SITE + k] = d[loc::H_SITE + k];
            dx[idx::GD + k] = d[loc::H_GD + k];
        }
        for k in 0..9 {
            dx[idx::GYRO + k] = d[loc::H_GYRO + k];
            dx[idx::ACC + k] = d[loc::H_ACC + k];
            dx[idx::THR + k] = d[loc::H_THR + k];
        }
        xh.inject(&dx);
        let mut gg = *g;
        gg.a_mci += seg(d, loc::M_GA);
        gg.jerk_mci += seg(d, loc::M_GJ);
        let c = gnc.command_at(&nav_state(&xh, TimeNs(at.plant.time().0 - (dt * 1e9) as u64)), &gg);
        let firing = Vec3::from(at.prev_cmd.thrust_accel_body_m_s2).norm() > 0.0;
        let mut tdx = [0.0; 13];
        tdx.copy_from_slice(&d.as_slice()[0..13]);
        let x0 = lin::truth_plus(&at.prev_truth, &tdx);
        let inputs = StepInputs {
            thrust_cmd_body: c.a_cmd_body,
            torque_cmd_body: c.torque_body,
            g_d_mci: seg(d, loc::T_GD),
            thrust_errors: if firing { params(d, loc::T_THR) } else { ErrorParams::ZERO },
            torque_errors: params(d, loc::T_TORQ),
            thrust_noise_body: Vec3::zeros(),
            accel_noise_mci: Vec3::zeros(),
            angular_noise_body: Vec3::zeros(),
        };
        let x1 = rk4_step(&at.vehicle, &x0, &inputs, dt);
        let dth = sim::sensors::imu_delta_theta(
            &x0.q_body_to_mci,
            &x1.q_body_to_mci,
            &params(d, loc::T_GYRO),
            dt,
            &Vec3::zeros(),
        );
        let a_thr = sim::dynamics::true_thrust_body(&inputs);
        let dv = sim::sensors::imu_delta_v(&a_thr, &params(d, loc::T_ACC), dt, &Vec3::zeros());
        let imu = ImuData { omega_raw: dth / dt, accel_raw: dv / dt, engine_on: firing };
        xh.omega = interfaces::errmodel::remove_errors(&imu.omega_raw, &xh.gyro);
        let vs = surface_speed(&xh.r, &xh.v);
        propagate_state(&mut xh, &imu, model, dt, vs);
        (x1, xh, c.a_cmd_body)
    }

    fn fast_of(
        x1: &TruthState,
        xr: &TruthState,
        n1: &Estimate,
        nr: &Estimate,
        c1: &Vec3,
        cr: &Vec3,
    ) -> SVector<f64, 29> {
        let mut out = SVector::<f64, 29>::zeros();
        let put = |o: &mut SVector<f64, 29>, i: usize, v: &Vec3| {
            for k in 0..3 {
                o[i + k] = v[k];
            }
        };
        put(&mut out, 0, &(x1.r_mci - xr.r_mci));
        put(&mut out, 3, &(x1.v_mci - xr.v_mci));
        put(&mut out, 6, &(xr.q_body_to_mci.inverse() * x1.q_body_to_mci).scaled_axis());
        put(&mut out, 9, &(x1.omega_body - xr.omega_body));
        out[12] = x1.dv_m_s - xr.dv_m_s;
        let e = n1.minus(nr);
        for k in 0..13 {
            out[13 + k] = e[idx::POS + k];
        }
        put(&mut out, 26, &(c1 - cr));
        out
    }

    /// A deterministic pseudo-random number in [-1, 1).
    fn rnd(k: &mut u64) -> f64 {
        *k = k.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*k >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    fn random_frame(k: &mut u64) -> Frame {
        let a =
            SMatrix::<f64, { loc::NF }, { loc::NF }>::from_fn(|i, j| if i == j { 1.0 } else { 0.0 } + 0.05 * rnd(k));
        let b = SMatrix::<f64, { loc::NF }, { loc::NCP }>::from_fn(|_, _| 0.05 * rnd(k));
        let decay = SVector::<f64, { fsw::nav::NP }>::from_fn(|_, _| 0.95 + 0.05 * rnd(k).abs());
        let mut dc = [1.0; loc::NCP];
        for (c, f) in dc.iter_mut().enumerate() {
            let a = LOCAL_TO_AUG[loc::NF + c];
            if (H + fsw::nav::NC..H + N).contains(&a) {
                *f = decay[a - H - fsw::nav::NC];
            }
        }
        let g = SMatrix::<f64, { loc::NF }, { loc::NF }>::from_fn(|_, _| 0.01 * rnd(k));
        let ang = 0.1 * rnd(k);
        Frame {
            a,
            b,
            dc,
            decay,
            rot: Mat3::new(ang.cos(), -ang.sin(), 0.0, ang.sin(), ang.cos(), 0.0, 0.0, 0.0, 1.0),
            q: vec![g * g.transpose()],
        }
    }

    /// A frame-map context on the baseline vehicle (for maps given directly).
    fn test_ctx() -> FrameCtx {
        let s = sim::scenario::baseline();
        let spec = ErrorSpec::from_scenario(&s);
        let plant = Plant::new(&s, 0, 0, false);
        FrameCtx {
            vehicle: *plant.vehicle(),
            model: MarkovModel::new(&spec),
            dt: 0.02,
            w: [0.0; NW],
            rz: Mat3::identity(),
            cycle: 0,
            block: 0,
            version: 0,
            split: false,
        }
    }

    /// A guidance step composed on the held guidance's six rows (`Acc::guidance`) equals the
    /// general composition of its map (the identity but for those rows; `guidance_frame`), after
    /// frames that gave the accumulator slow factors, a site rotation and noise. 1e-13 relative:
    /// the same products (the noise's six rows are summed in another order).
    #[test]
    fn guidance_step_equals_its_full_composition() {
        let mut k = 11u64;
        let (f1, f2) = (random_frame(&mut k), random_frame(&mut k));
        let g = LocalRows::<6>::from_fn(|_, _| rnd(&mut k));
        let mut rows = Acc::new(1);
        rows.apply_frame(&f1);
        rows.apply_frame(&f2);
        let mut full = Acc::new(1);
        full.apply_frame(&f1);
        full.apply_frame(&f2);
        rows.guidance(&g);
        full.apply_frame(&guidance_frame(&g, 1));
        let rel = |x: f64, y: f64, top: f64| (x - y).abs() / top;
        let top_phi = full.phi.abs().max();
        let top_q = full.q[0].abs().max();
        let d_phi = rows.phi.iter().zip(full.phi.iter()).fold(0.0f64, |m, (x, y)| m.max(rel(*x, *y, top_phi)));
        let d_q = rows.q[0].iter().zip(full.q[0].iter()).fold(0.0f64, |m, (x, y)| m.max(rel(*x, *y, top_q)));
        assert!(d_phi < 1e-13 && d_q < 1e-13, "rows {d_phi:.3e}, noise {d_q:.3e}");
        // The step changed the held guidance's rows: the check compares something.
        let mut before = Acc::new(1);
        before.apply_frame(&f1);
        before.apply_frame(&f2);
        assert!((before.phi - rows.phi).abs().max() > 0.1 * top_phi);
    }

    #[test]
    fn structured_propagation_equals_the_dense_one() {
        let mut k = 7u64;
        let g = DMatrix::<f64>::from_fn(NA, NA, |_, _| rnd(&mut k));
        let c0 = &g * g.transpose() / NA as f64;
        let frames: Vec<Frame> = (0..4).map(|_| random_frame(&mut k)).collect();
        let ctx = test_ctx();
        // Structured: the frames composed, then one propagation.
        let mut c_s = c0.clone();
        let mut acc = Acc::new(1);
        for f in &frames {
            acc.apply_frame(f);
        }
        let m = acc.map(&ctx);
        propagate(&mut c_s, &m, &[1.0]);
        // Dense: every frame a full n × n transition.
        let mut c_d = c0.clone();
        for f in &frames {
            let mut acc = Acc::new(1);
            acc.apply_frame(f);
            propagate_dense(&mut c_d, &acc.map(&ctx), &[1.0]);
        }
        let scale = c_d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let diff = (&c_s - &c_d).iter().fold(0.0f64, |m, v| m.max(v.abs())) / scale;
        // Round-off of a few hundred-term sums on entries of order one.
        assert!(diff < 1e-12, "structured vs dense: {diff:.3e}");
        // Binary powering equals repeated composition.
        let f = &frames[0];
        let p = Box::new(f.clone()).power(5);
        let r = f.then(f).then(f).then(f).then(f);
        let d = (p.a - r.a).abs().max() + (p.b - r.b).abs().max() + (p.q[0] - r.q[0]).abs().max();
        assert!(d < 1e-12, "power vs composition: {d:.3e}");
    }

    /// The sparse product (the coast's maps) and the blocked one agree with the dense
    /// propagation, and each map takes the form its density calls for.
    #[test]
    fn sparse_and_blocked_propagation_equal_the_dense_one() {
        let mut k = 3u64;
        let g = DMatrix::<f64>::from_fn(NA, NA, |_, _| rnd(&mut k));
        let c0 = &g * g.transpose() / NA as f64;
        let ctx = test_ctx();
        for keep in [0.08, 1.0] {
            let mut f = random_frame(&mut k);
            let mut thin = |v: &mut f64| {
                if rnd(&mut k).abs() > keep {
                    *v = 0.0;
                }
            };
            for i in 0..loc::NF {
                for j in 0..loc::NF {
                    if i != j {
                        thin(&mut f.a[(i, j)]);
                    }
                }
                for j in 0..loc::NCP {
                    thin(&mut f.b[(i, j)]);
                }
            }
            let mut acc = Acc::new(1);
            acc.apply_frame(&f);
            let m = acc.map(&ctx);
            assert_eq!(m.sparse.is_some(), keep < 0.5, "density {keep}");
            let mut c_s = c0.clone();
            propagate(&mut c_s, &m, &[1.0]);
            let mut c_d = c0.clone();
            propagate_dense(&mut c_d, &m, &[1.0]);
            let scale = c_d.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let diff = (&c_s - &c_d).iter().fold(0.0f64, |a, v| a.max(v.abs())) / scale;
            // Round-off of ~100-term sums on entries of order one.
            assert!(diff < 1e-12, "density {keep}: structured vs dense {diff:.3e}");
            assert!((0..NA).all(|i| (0..i).all(|j| c_s[(i, j)] == c_s[(j, i)])), "not exactly symmetric");
        }
    }

    /// The semi-definiteness check on the correlated states gives the dense criterion's verdict
    /// (the whole scaled, shifted matrix factorized) on sparse symmetric matrices, half of them
    /// indefinite: a state correlated with no other is its own 1 × 1 block.
    #[test]
    fn psd_check_on_the_correlated_states_equals_the_dense_criterion() {
        let dense = |c: &DMatrix<f64>, scale: &[f64], tol: f64| {
            let n = c.nrows();
            let s: Vec<f64> = (0..n).map(|i| 1.0 / scale[i].max(1e-30).sqrt()).collect();
            let mut m = DMatrix::<f64>::from_fn(n, n, |i, j| c[(i, j)] * s[i] * s[j]);
            let dmax = (0..n).map(|i| m[(i, i)]).fold(0.0f64, f64::max).max(1e-300);
            for i in 0..n {
                m[(i, i)] += tol * dmax;
            }
            m.cholesky().is_some()
        };
        let mut k = 5u64;
        let (mut yes, mut no) = (0, 0);
        for t in 0..60 {
            let n = 40;
            // A few correlated states, the rest uncorrelated (some with zero variance).
            let g = DMatrix::<f64>::from_fn(n, 6, |i, _| if i % 3 == 0 { rnd(&mut k) } else { 0.0 });
            let mut c = &g * g.transpose();
            for i in 0..n {
                if i % 3 != 0 {
                    c[(i, i)] = if i % 5 == 0 { 0.0 } else { rnd(&mut k).abs() };
                }
            }
            if t % 2 == 1 {
                // Indefinite: a negative direction in the correlated block or a negative variance.
                if t % 4 == 1 {
                    c[(0, 0)] -= 50.0;
                } else {
                    c[(4, 4)] = -1.0;
                }
            }
            let scale: Vec<f64> = (0..n).map(|i| 0.5 + (i % 7) as f64).collect();
            let v = psd_within(&c, &scale, PSD_TOL);
            assert_eq!(v, dense(&c, &scale, PSD_TOL), "matrix {t}");
            if v {
                yes += 1;
            } else {
                no += 1;
            }
        }
        assert!(yes >= 20 && no >= 20, "{yes} semi-definite, {no} not");
    }

    #[test]
    fn rank_update_equals_the_dense_joseph_form() {
        let mut k = 11u64;
        let g = DMatrix::<f64>::from_fn(NA, NA, |_, _| rnd(&mut k));
        let c0 = &g * g.transpose() / NA as f64;
        let kg = SMatrix::<f64, N, 3>::from_fn(|_, _| 0.3 * rnd(&mut k));
        let hh = SMatrix::<f64, 3, N>::from_fn(|i, j| if (i + j) % 5 == 0 { rnd(&mut k) } else { 0.0 });
        let ht: Vec<(usize, SMatrix<f64, 3, 1>)> =
            [T + idx::POS, T + idx::ATT + 1, T + idx::TRN + 4, H + idx::POS + 2, M + 1]
                .iter()
                .map(|&a| (a, SMatrix::<f64, 3, 1>::from_fn(|_, _| rnd(&mut k))))
                .collect();
        let r = SMatrix::<f64, 3, 3>::from_diagonal(&SVector::<f64, 3>::new(0.5, 0.2, 0.1));
        let mut c = c0.clone();
        update_ca(&mut c, &kg, &ht, &hh, &r);
        // Dense: (I + U W) C (I + U W)ᵀ + U R Uᵀ.
        let mut w = DMatrix::<f64>::zeros(3, NA);
        for (a, col) in &ht {
            for i in 0..3 {
                w[(i, *a)] += col[i];
            }
        }
        for i in 0..3 {
            for j in 0..N {
                w[(i, H + j)] -= hh[(i, j)];
            }
        }
        let mut u = DMatrix::<f64>::zeros(NA, 3);
        for i in 0..N {
            for j in 0..3 {
                u[(H + i, j)] = kg[(i, j)];
            }
        }
        let rd = DMatrix::<f64>::from_fn(3, 3, |i, j| r[(i, j)]);
        let a = DMatrix::<f64>::identity(NA, NA) + &u * &w;
        let dense = &a * &c0 * a.transpose() + &u * rd * u.transpose();
        let scale = dense.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let diff = (&c - &dense).iter().fold(0.0f64, |m, v| m.max(v.abs())) / scale;
        // Round-off of ~NA-term sums on entries of order one.
        assert!(diff < 1e-12, "rank-2m update vs dense Joseph form: {diff:.3e}");
        // Exactly symmetric.
        assert!((0..NA).all(|i| (0..i).all(|j| c[(i, j)] == c[(j, i)])));
    }

    /// Second-order check of a linear prediction: the residual of `f(ε d) − f(0) ≈ ε J d` falls
    /// at least 3× when ε halves (4× for a smooth function; a wrong first-order term halves it),
    /// and is below `rel` of the change at ε = 1.
    fn assert_second_order<const R: usize>(
        what: &str,
        f: impl Fn(f64) -> SVector<f64, R>,
        pred: impl Fn(f64) -> SVector<f64, R>,
        rel: f64,
    ) {
        let r1 = f(1.0) - pred(1.0);
        let r2 = f(0.5) - pred(0.5);
        let change = f(1.0).norm();
        eprintln!("{what}: change {change:.3e}, residual {:.3e} → {:.3e}", r1.norm(), r2.norm());
        assert!(r1.norm() <= rel * change, "{what}: residual {:.3e} of a change {change:.3e}", r1.norm());
        if r1.norm() > 1e-12 * (1.0 + change) {
            assert!(
                r1.norm() / r2.norm() > 3.0,
                "{what}: residual not second order ({:.3e} → {:.3e})",
                r1.norm(),
                r2.norm()
            );
        }
    }

    #[test]
    fn guidance_map_and_truth_measurement_sensitivities_match_their_functions() {
        let s = sim::scenario::baseline();
        // Braking (quadratic guidance) and terminal descent.
        for t_s in [3450.0, 3950.0] {
            let at = fly_to(&s, (t_s / 0.02) as u64);
            let gnc = at.fsw.gnc().clone();
            let nav = at.fsw.filter().x;
            let now = TimeNs(at.plant.time().0 - 20_000_000);
            let c_prev = gnc.last_thrust_body();
            let g = lin::guidance_jacobian(&gnc, &nav, now, &c_prev);
            let d = perturbation(1.0);
            let out = |eps: f64| -> SVector<f64, 6> {
                let mut x = nav;
                let mut dx = fsw::nav::ErrVec::zeros();
                for k in 0..13 {
                    dx[idx::POS + k] = eps * d[loc::H_POS + k];
                }
                for k in 0..3 {
                    dx[idx::SITE + k] = eps * d[loc::H_SITE + k];
                    dx[idx::GD + k] = eps * d[loc::H_GD + k];
                }
                x.inject(&dx);
                let c = c_prev + seg(&d, loc::M_CMD) * eps;
                let gg = gnc.guidance_at(&fsw::partition::nav_state(&x, now), &c).unwrap();
                let g0 = gnc.guidance_at(&fsw::partition::nav_state(&nav, now), &c_prev).unwrap();
                SVector::<f64, 6>::from_iterator(
                    (gg.a_mci - g0.a_mci).iter().chain((gg.jerk_mci - g0.jerk_mci).iter()).copied(),
                )
            };
            let mut dn = d;
            // Only the inputs guidance reads (the estimate's fast and coupled parts and c).
            for l in [loc::M_GA, loc::M_GJ] {
                for k in 0..3 {
                    dn[l + k] = 0.0;
                }
            }
            for l in 0..loc::NL {
                let keep = (loc::H_POS..loc::H_DV).contains(&l)
                    || (loc::M_CMD..loc::M_CMD + 3).contains(&l)
                    || (loc::H_SITE..loc::H_SITE + 3).contains(&l)
                    || (loc::H_GD..loc::H_GD + 3).contains(&l);
                if !keep {
                    dn[l] = 0.0;
                }
            }
            assert_second_order(&format!("guidance at {t_s} s"), out, |eps| g * dn * eps, 1e-3);
        }
        // Truth sensitivities of the aiding measurements, at a TRN-window frame.
        let at = fly_to(&s, (3770.0 / 0.02) as u64);
        let x = *at.plant.truth();
        let site = at.plant.site_mci();
        let tp = TruthParams {
            site,
            map: Vec3::zeros(),
            star: Vec3::zeros(),
            alt: [0.0; 3],
            trn: ErrorParams::ZERO,
            velm: ErrorParams::ZERO,
        };
        let d13 = [3.0, -2.0, 1.0, 0.02, -0.01, 0.015, 2e-5, -1e-5, 3e-5, 1e-6, -2e-6, 1e-6, 0.0];
        let dp = |eps: f64| TruthParams {
            site: site + Vec3::new(1.0, -2.0, 0.5) * eps,
            map: Vec3::new(0.5, 0.3, -0.2) * eps,
            star: Vec3::new(1e-5, -2e-5, 1e-5) * eps,
            alt: [1e-4 * eps, 0.1 * eps, 2.0 * eps],
            trn: ErrorParams {
                scale: Vec3::repeat(1e-4 * eps),
                misalignment: Vec3::new(1e-5, -1e-5, 2e-5) * eps,
                bias: Vec3::new(0.5, -0.5, 0.2) * eps,
            },
            velm: ErrorParams {
                scale: Vec3::repeat(1e-3 * eps),
                misalignment: Vec3::new(-1e-4, 1e-4, 2e-4) * eps,
                bias: Vec3::new(1e-3, -1e-3, 2e-3) * eps,
            },
        };
        let moved = |eps: f64| {
            let mut dd = d13;
            for v in dd.iter_mut() {
                *v *= eps;
            }
            lin::truth_plus(&x, &dd)
        };
        // The perturbation in the sensitivity's columns.
        let dvec = |eps: f64| -> Vec<(usize, f64)> {
            let p = dp(eps);
            let mut v: Vec<(usize, f64)> = (0..13).map(|k| (T + idx::POS + k, d13[k] * eps)).collect();
            for k in 0..3 {
                v.push((T + idx::SITE + k, (p.site - site)[k]));
                v.push((T + idx::MAP + k, p.map[k]));
                v.push((T + idx::STAR + k, p.star[k]));
                v.push((T + idx::ALT_SCALE + k, p.alt[k]));
            }
            for k in 0..9 {
                let at9 = |e: &ErrorParams| [e.scale, e.misalignment, e.bias][k / 3][k % 3];
                v.push((T + idx::TRN + k, at9(&p.trn)));
                v.push((T + idx::VELM + k, at9(&p.velm)));
            }
            v
        };
        let predict = |h: &[(usize, SMatrix<f64, 3, 1>)], eps: f64| -> SVector<f64, 3> {
            let dv = dvec(eps);
            let mut out = SVector::<f64, 3>::zeros();
            for (a, col) in h {
                if let Some((_, v)) = dv.iter().find(|(b, _)| b == a) {
                    out += col * *v;
                }
            }
            out
        };
        let trn = |xx: &TruthState, p: &TruthParams| {
            SMatrix::<f64, 3, 1>::from(sim::sensors::trn(xx, &p.site, &p.map, &p.trn, &Vec3::zeros()))
        };
        let h = truth_sensitivity(&x, &tp, trn);
        assert_second_order(
            "TRN truth sensitivity",
            |eps| trn(&moved(eps), &dp(eps)) - trn(&x, &tp),
            |eps| predict(&h, eps),
            1e-3,
        );
        let vel = |xx: &TruthState, p: &TruthParams| {
            SMatrix::<f64, 3, 1>::from(sim::sensors::velocimeter(xx, &p.velm, &Vec3::zeros()))
        };
        let h = truth_sensitivity(&x, &tp, vel);
        assert_second_order(
            "velocimeter truth sensitivity",
            |eps| vel(&moved(eps), &dp(eps)) - vel(&x, &tp),
            |eps| predict(&h, eps),
            1e-3,
        );
        let q_ref = sim::sensors::star_tracker(&x, &Vec3::zeros(), &Vec3::zeros());
        let st = |xx: &TruthState, p: &TruthParams| {
            SMatrix::<f64, 3, 1>::from(attitude_error_body(
                &sim::sensors::star_tracker(xx, &p.star, &Vec3::zeros()),
                &q_ref,
            ))
        };
        let h = truth_sensitivity(&x, &tp, st);
        assert_second_order(
            "star tracker truth sensitivity",
            |eps| st(&moved(eps), &dp(eps)) - st(&x, &tp),
            |eps| predict(&h, eps),
            1e-3,
        );
        let alt = |xx: &TruthState, p: &TruthParams| {
            let v = sim::sensors::altimeter(xx, &p.site, false, p.alt[0], p.alt[1], p.alt[2], 0.0);
            SMatrix::<f64, 3, 1>::new(v, 0.0, 0.0)
        };
        let h = truth_sensitivity(&x, &tp, alt);
        assert_second_order(
            "altimeter truth sensitivity",
            |eps| alt(&moved(eps), &dp(eps)) - alt(&x, &tp),
            |eps| predict(&h, eps),
            1e-3,
        );
    }

    #[test]
    fn frame_map_matches_the_nonlinear_closed_loop_frame() {
        let s = sim::scenario::baseline();
        let dt = 0.02;
        // A braking-phase frame (thrusting, turning) and a coast frame.
        for t_s in [3450.0, 2000.0] {
            let at = fly_to(&s, (t_s / dt) as u64);
            let gnc = at.fsw.gnc().clone();
            let nav_prev = at.fsw.filter().x;
            let g = gnc.guidance();
            let now = TimeNs(at.plant.time().0 - 20_000_000);
            let s_prev = lin::command_jacobian(&gnc, &nav_prev, now, &g);
            let model = MarkovModel::new(&ErrorSpec::from_scenario(&s)).with_frame(dt);
            let zero = SVector::<f64, { loc::NL }>::zeros();
            let (xr, nr, cr) = frame_from(&at, &gnc, &nav_prev, &g, &zero, dt, &model);
            // The reference IMU of this frame, as the plant produced it.
            let ref_inputs = StepInputs::ideal(
                Vec3::from(at.prev_cmd.thrust_accel_body_m_s2),
                Vec3::from(at.prev_cmd.torque_body_n_m),
            );
            let x_now = rk4_step(&at.vehicle, &at.prev_truth, &ref_inputs, dt);
            let firing = Vec3::from(at.prev_cmd.thrust_accel_body_m_s2).norm() > 0.0;
            let imu = ImuData {
                omega_raw: sim::sensors::imu_delta_theta(
                    &at.prev_truth.q_body_to_mci,
                    &x_now.q_body_to_mci,
                    &ErrorParams::ZERO,
                    dt,
                    &Vec3::zeros(),
                ) / dt,
                accel_raw: Vec3::from(at.prev_cmd.thrust_accel_body_m_s2),
                engine_on: firing,
            };
            let pm = pre_map(&at.vehicle, &at.prev_truth, &at.prev_cmd, &s_prev, &x_now, &nav_prev, &imu, &model, dt);
            let mut abs_res = Vec::new();
            let mut rel_res = Vec::new();
            for eps in [1.0, 0.5] {
                let d = perturbation(eps);
                let (x1, n1, c1) = frame_from(&at, &gnc, &nav_prev, &g, &d, dt, &model);
                let actual = fast_of(&x1, &xr, &n1, &nr, &c1, &cr);
                let pred_full = pm.m * d;
                let mut pred = SVector::<f64, 29>::zeros();
                for k in 0..26 {
                    pred[k] = pred_full[k];
                }
                for k in 0..3 {
                    pred[26 + k] = pred_full[loc::M_CMD + k];
                }
                let res = actual - pred;
                let rel = (0..29)
                    .map(|k| res[k].abs() / actual[k].abs().max(pred[k].abs()).max(1e-12))
                    .fold(0.0f64, f64::max);
                eprintln!("t {t_s} eps {eps}: worst relative residual {rel:.3e}");
                abs_res.push(res);
                rel_res.push(rel);
            }
            // The linear map predicts the nonlinear frame to 1e-3 of every component at
            // dispersion-sized perturbations (the perturbation moves the attitude by 1e-4 rad and
            // the position by 10 m) ...
            assert!(rel_res[0] < 1e-3, "t {t_s}: residual {:.3e}", rel_res[0]);
            // ... and the residual is second order: halving the perturbation quarters it (ratio
            // above 3, allowing for the O(ε³) terms), for every component whose residual is above
            // the round-off of its value. A missing or wrong first-order term would only halve it.
            for (k, (a0, a1)) in abs_res[0].iter().zip(abs_res[1].iter()).enumerate() {
                let (r1, r2) = (a0.abs(), a1.abs());
                if r1 > 1e-9 {
                    assert!(r1 / r2 > 3.0, "t {t_s} component {k}: residual {r1:.3e} → {r2:.3e} is not second order");
                }
            }
        }
    }
}
