//! The frame maps and their composition per covariance interval: one frame's linearization
//! ([`pre_map`]), the composable frame map ([`Frame`]), the interval's accumulator ([`Acc`]), the jobs
//! an interval collects ([`Job`], [`Interval`]) and the held coast blocks ([`Block`]).

use crate::engine::noise::{FastQ, NOISE_KINDS, NW};
use crate::engine::replay::MapOp;
use crate::layout::{H, LOCAL_TO_AUG, N, NA, aug_to_local, loc};
use crate::lin::{self, LocalRows};
use fsw::nav::{Estimate, ImuData, MarkovModel, frame_transition_blocks, idx};
use interfaces::conventions::TimeNs;
use interfaces::errmodel::ErrorParams;
use interfaces::{Mat3, Vec3};
use nalgebra::{SMatrix, SVector};
use sim::dynamics::{StepInputs, TruthState};

/// The accumulated map of the current covariance interval.
pub(crate) struct Acc {
    /// Fast rows over the local vector at the interval start.
    pub(crate) phi: LocalRows<{ loc::NF }>,
    /// Fast white-noise covariance accumulated over the interval (per noise kind, or one).
    pub(crate) q: Vec<FastQ>,
    /// Diagonal factors of the slow states (sites excepted).
    pub(crate) slow: Vec<f64>,
    /// Accumulated rotations of the truth and estimated sites.
    pub(crate) rot_t: Mat3,
    pub(crate) rot_h: Mat3,
    /// A frame map held over consecutive coast frames, their count, and the inputs of the latest
    /// of them (its map is evaluated when the run of frames is composed).
    pub(crate) held: Option<(Box<Frame>, u32, Option<PreInputs>)>,
}

/// What [`pre_map`] needs for one frame.
#[derive(Clone)]
pub(crate) struct PreInputs {
    pub(crate) x_prev: TruthState,
    pub(crate) cmd_prev: interfaces::msgs::ActuatorCmd,
    /// Where the previous frame's command is linearized (shared: a run of held coast frames
    /// keeps the same command Jacobian).
    pub(crate) cmd_at: std::sync::Arc<CmdPoint>,
    pub(crate) x_now: TruthState,
    /// The estimate before the frame.
    pub(crate) nav_prev: Estimate,
    /// The estimate the filter propagated the frame from: `nav_prev` with its rate the
    /// corrected gyro (the flight's, as its observer was told).
    pub(crate) nav_from: Estimate,
    pub(crate) imu: ImuData,
    /// In powered flight (the frame may be held with its neighbours between guidance steps).
    pub(crate) powered: bool,
}

/// The flight software's state after one frame, at which the command Jacobian of that frame is
/// evaluated when a frame map needs it: by the task that composes the map, not on the recording
/// thread, and at most once (a run of held frames shares one point).
pub(crate) struct CmdPoint {
    pub(crate) at: Option<(fsw::gnc::Gnc<'static>, Estimate, TimeNs)>,
    /// Boxed: most points (powered frames not linearized) never evaluate it.
    jac: std::sync::OnceLock<Box<LocalRows<6>>>,
}

impl CmdPoint {
    /// Before the first frame: no command yet.
    pub(crate) fn none() -> CmdPoint {
        CmdPoint { at: None, jac: std::sync::OnceLock::new() }
    }

    pub(crate) fn new(gnc: &fsw::gnc::Gnc<'static>, nav: &Estimate, now: TimeNs) -> CmdPoint {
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
pub(crate) struct FrameCtx {
    pub(crate) vehicle: sim::dynamics::Vehicle,
    pub(crate) model: MarkovModel,
    pub(crate) dt: f64,
    pub(crate) w: [f64; NW],
    pub(crate) rz: Mat3,
    /// Frames per guidance cycle when powered cycles are held, else 0.
    pub(crate) cycle: usize,
    /// The most guidance cycles one held map spans ([`Numerics::held_cycles`](crate::engine::Numerics::held_cycles)).
    pub(crate) block: usize,
    /// Counts the context's changes (held coast intervals share a map only within one).
    pub(crate) version: u32,
    /// The noise of each group apart ([`Numerics::split_noise`](crate::engine::Numerics::split_noise)).
    pub(crate) split: bool,
}

impl FrameCtx {
    /// The number of noise kinds the maps carry apart (1: their sum).
    fn noise_kinds(&self) -> usize {
        if self.split { NOISE_KINDS.len() } else { 1 }
    }

    pub(crate) fn frame(&self, i: &PreInputs) -> Box<Frame> {
        let pm = pre_map(
            &self.vehicle,
            &i.x_prev,
            &i.cmd_prev,
            i.cmd_at.jacobian(),
            &i.x_now,
            (&i.nav_prev, &i.nav_from),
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
pub(crate) struct Frame {
    pub(crate) a: SMatrix<f64, { loc::NF }, { loc::NF }>,
    pub(crate) b: SMatrix<f64, { loc::NF }, { loc::NCP }>,
    pub(crate) dc: [f64; loc::NCP],
    pub(crate) decay: SVector<f64, { fsw::nav::NP }>,
    pub(crate) rot: Mat3,
    /// Per noise kind, or one (the sum).
    pub(crate) q: Vec<FastQ>,
}

impl Frame {
    pub(crate) fn new(pm: &PreMap, w: &[f64; NW], rz: &Mat3, split: bool) -> Frame {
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
    pub(crate) fn then(&self, y: &Frame) -> Box<Frame> {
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
    pub(crate) fn mean(&self, o: &Frame) -> Box<Frame> {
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
    pub(crate) fn power(self: Box<Frame>, mut n: u32) -> Box<Frame> {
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
    pub(crate) fn new(kinds: usize) -> Acc {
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
    pub(crate) fn hold(&mut self, ctx: &FrameCtx, inputs: PreInputs) {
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
    pub(crate) fn map(&mut self, ctx: &FrameCtx) -> MapOp {
        self.materialize(ctx);
        MapOp::new(self.phi, self.q.clone(), self.slow.clone(), self.rot_t, self.rot_h)
    }

    /// Composes one frame given directly.
    pub(crate) fn apply_frame(&mut self, f: &Frame) {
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
    pub(crate) fn compose(&mut self, f: &Frame) {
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
    pub(crate) fn guidance(&mut self, g: &LocalRows<6>) {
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

/// The per-frame map of frame `k−1 → k` before the flight software's measurement updates.
pub(crate) struct PreMap {
    pub(crate) m: LocalRows<{ loc::NF }>,
    gamma: SMatrix<f64, { loc::NF }, NW>,
    nav_decay: SVector<f64, { fsw::nav::NP }>,
}

/// The local vector extended by the frame's white noise inputs (the columns of a frame's rows).
const NU: usize = loc::NL + NW;
/// Rows over the local vector and the noise inputs.
type U<const R: usize> = SMatrix<f64, R, NU>;
// Noise columns in U.
const W_THR: usize = loc::NL;
const W_TRQ: usize = loc::NL + 3;
const W_V: usize = loc::NL + 6;
const W_W: usize = loc::NL + 9;
const W_ARW: usize = loc::NL + 12;
const W_VRW: usize = loc::NL + 15;

/// Builds the pre-update map of one frame: the truth's RK4 step under the previous command, the
/// IMU increments it produces, the filter's gyro correction and propagation on them
/// (`nav_prev`: the estimate before the frame; `nav_from`: the one the filter propagated from,
/// its rate corrected).
pub(crate) fn pre_map(
    vehicle: &sim::dynamics::Vehicle,
    x_prev: &TruthState,
    cmd_prev: &interfaces::msgs::ActuatorCmd,
    s_prev: &LocalRows<6>,
    x_now: &TruthState,
    (nav_prev, nav_from): (&Estimate, &Estimate),
    imu: &ImuData,
    model: &MarkovModel,
    dt: f64,
) -> PreMap {
    // The command of the previous frame.
    let mut cmd = U::<6>::zeros();
    cmd.fixed_columns_mut::<{ loc::NL }>(0).copy_from(s_prev);
    let a_cmd = cmd.fixed_rows::<3>(0).into_owned();
    let torque = cmd.fixed_rows::<3>(3).into_owned();
    let tr = truth_rows(vehicle, x_prev, cmd_prev, &a_cmd, &torque, dt);
    let dth = delta_theta_rows(x_prev, x_now, &tr, dt);
    let dvel = delta_v_rows(cmd_prev, &a_cmd, dt);
    let (n1, d) = nav_rows(nav_prev, nav_from, imu, &dth, &dvel, model, dt);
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

/// The truth's rows: the plant's RK4 step (its exact tangent map) under the previous command
/// (rows `a_cmd`, `torque` over the local vector), with the thrust and torque errors, the
/// gravity disturbance and the white accelerations.
fn truth_rows(
    vehicle: &sim::dynamics::Vehicle,
    x_prev: &TruthState,
    cmd_prev: &interfaces::msgs::ActuatorCmd,
    a_cmd: &U<3>,
    torque: &U<3>,
    dt: f64,
) -> U<13> {
    use sim::linear::col;
    let thrust_cmd = Vec3::from(cmd_prev.thrust_accel_body_m_s2);
    let firing = thrust_cmd.norm() > 0.0;
    let inputs = StepInputs::ideal(thrust_cmd, Vec3::from(cmd_prev.torque_body_n_m));
    let (_, j) = sim::linear::rk4_step_with_jacobian(vehicle, x_prev, &inputs, dt);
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
    tr
}

/// The gyro's Δθ from the attitudes before and after the frame (the truth's rows `tr`), through
/// the gyro errors, with the angle random walk.
fn delta_theta_rows(x_prev: &TruthState, x_now: &TruthState, tr: &U<13>, dt: f64) -> U<3> {
    use sim::linear::row;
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
    dth
}

/// The accelerometer's Δv from the true thrust acceleration (the commanded one's rows `a_cmd`
/// through the thrust errors and noise), through the accelerometer errors, with the velocity
/// random walk.
fn delta_v_rows(cmd_prev: &interfaces::msgs::ActuatorCmd, a_cmd: &U<3>, dt: f64) -> U<3> {
    let z = ErrorParams::ZERO;
    let thrust_cmd = Vec3::from(cmd_prev.thrust_accel_body_m_s2);
    let firing = thrust_cmd.norm() > 0.0;
    let inputs = StepInputs::ideal(thrust_cmd, Vec3::from(cmd_prev.torque_body_n_m));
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
    dvel
}

/// The navigation core's rows after the frame: the gyro correction `ω̂ = e⁻¹(Δθ/Δt, ξ̂_gyro)`
/// linearized (the flight's function differentiated), then the filter's frame transition from
/// the estimate it propagated from, with the accelerometer's Δv through the propagation; and the
/// parameters' decay factors.
fn nav_rows(
    nav_prev: &Estimate,
    nav_from: &Estimate,
    imu: &ImuData,
    dth: &U<3>,
    dvel: &U<3>,
    model: &MarkovModel,
    dt: f64,
) -> (U<16>, SVector<f64, { fsw::nav::NP }>) {
    let rem = |w: &Vec3, xi: &ErrorParams| SMatrix::<f64, 3, 1>::from(interfaces::errmodel::remove_errors(w, xi));
    let rz = lin::d3(|w| rem(w, &nav_prev.gyro), &imu.omega_raw, 1e-7);
    let rxi = interfaces::errmodel::remove_errors_xi(&imu.omega_raw, &nav_prev.gyro);
    let mut om = rz * dth * (1.0 / dt);
    for k in 0..9 {
        for r in 0..3 {
            om[(r, loc::H_GYRO + k)] += rxi[(r, k)];
        }
    }
    let (a, b, d) = frame_transition_blocks(nav_from, imu, model, dt);
    let a = a.dense();
    let pa = lin::propagation_accel_jacobian(nav_from, imu, model, dt);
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
    (n1, d)
}

/// What enters a covariance interval's map, in order: a frame linearized on its own, a coast
/// frame whose map is held (see [`Acc::hold`]), a guidance step (rows of the held guidance over
/// the local vector). The maps are composed from these when the interval ends.
pub(crate) enum Job {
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
pub(crate) struct Interval {
    pub(crate) jobs: Vec<Job>,
    pub(crate) ctx: Option<FrameCtx>,
}

impl Interval {
    pub(crate) fn push(&mut self, job: Job, ctx: &FrameCtx) {
        self.jobs.push(job);
        self.ctx = Some(*ctx);
    }

    /// Adds a held coast frame: it extends the latest run of held frames, if that is the latest
    /// job, or starts one (only a run's first and last frames are linearized).
    pub(crate) fn hold(&mut self, inputs: PreInputs, ctx: &FrameCtx) {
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
    pub(crate) fn held_key(&self) -> Option<(u32, u32)> {
        match (self.jobs.as_slice(), &self.ctx) {
            ([Job::Hold { n, .. }], Some(ctx)) => Some((*n, ctx.version)),
            _ => None,
        }
    }

    /// Whether the latest job holds a coast map (the next coast frame reuses its command
    /// Jacobian).
    pub(crate) fn holding(&self) -> bool {
        matches!(self.jobs.last(), Some(Job::Hold { .. }))
    }

    /// The interval's map, composed frame by frame (runs of held coast frames and of held
    /// powered cycles as their powers); `None` if nothing entered the interval.
    pub(crate) fn compose(self) -> Option<MapOp> {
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
pub(crate) fn held_cycles(jobs: &[Job], cycle: usize) -> usize {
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
pub(crate) fn guidance_frame(g: &LocalRows<6>, kinds: usize) -> Frame {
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
pub(crate) struct Block {
    pub(crate) slots: Vec<usize>,
    pub(crate) ivs: Vec<Interval>,
}
