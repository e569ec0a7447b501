//! The frame maps, the propagation forms and the sensitivities, each against the function or the
//! dense form it stands for.

use crate::engine::maps::{Acc, Frame, FrameCtx, guidance_frame, pre_map};
use crate::engine::noise::NW;
use crate::engine::propagate::{PSD_TOL, propagate, propagate_dense, psd_within, update_ca};
use crate::engine::recording::{TruthParams, truth_sensitivity};
use crate::engine::replay::MapOp;
use crate::layout::{H, LOCAL_TO_AUG, M, N, NA, T, loc};
use crate::lin::{self, LocalRows};
use fsw::nav::{Estimate, ImuData, MarkovModel, idx, propagate_state, surface_speed};
use fsw::partition::{Partition, nav_state};
use harness::run::PlantLoop;
use interfaces::conventions::{TimeNs, attitude_error_body};
use interfaces::errmodel::ErrorParams;
use interfaces::errspec::ErrorSpec;
use interfaces::scenario::Scenario;
use interfaces::{Mat3, Vec3};
use nalgebra::{DMatrix, SMatrix, SVector};
use sim::dynamics::{StepInputs, TruthState, rk4_step};
use sim::plant::Plant;

/// The reference partition and plant flown to frame `k_stop` (the harness's loop), with what
/// the frame map of the next frame needs.
struct At {
    lp: PlantLoop,
    fsw: Partition<'static>,
    vehicle: sim::dynamics::Vehicle,
    prev_truth: TruthState,
    prev_cmd: interfaces::msgs::ActuatorCmd,
}

impl At {
    fn plant(&self) -> &Plant {
        self.lp.plant()
    }
}

fn fly_to(s: &Scenario, k_stop: u64) -> At {
    let mut lp = PlantLoop::noise_free(s);
    let mut fsw = harness::flight_software(s).unwrap();
    let vehicle = *lp.plant().vehicle();
    let mut prev_truth = *lp.plant().truth();
    let mut prev_cmd = interfaces::msgs::ActuatorCmd::default();
    for _ in 0..k_stop {
        let (sf, truth) = lp.next_frame().expect("within the reference");
        let out = fsw.step(&sf);
        prev_truth = truth.x;
        prev_cmd = out.cmd;
        assert!(lp.apply(&truth, &out.cmd, &out.telemetry).is_none(), "the reference ended before the frame");
    }
    At { lp, fsw, vehicle, prev_truth, prev_cmd }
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
    let c = gnc.command_at(&nav_state(&xh, TimeNs(at.plant().time().0 - (dt * 1e9) as u64)), &gg);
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

fn fast_of(x1: &TruthState, xr: &TruthState, n1: &Estimate, nr: &Estimate, c1: &Vec3, cr: &Vec3) -> SVector<f64, 29> {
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
    let a = SMatrix::<f64, { loc::NF }, { loc::NF }>::from_fn(|i, j| if i == j { 1.0 } else { 0.0 } + 0.05 * rnd(k));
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

/// A random C_A and four random frames (seed 7).
fn random_c_and_frames() -> (DMatrix<f64>, Vec<Frame>) {
    let mut k = 7u64;
    let g = DMatrix::<f64>::from_fn(NA, NA, |_, _| rnd(&mut k));
    let c0 = &g * g.transpose() / NA as f64;
    (c0, (0..4).map(|_| random_frame(&mut k)).collect())
}

#[test]
fn structured_propagation_equals_the_dense_one() {
    let (c0, frames) = random_c_and_frames();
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
    eprintln!("structured vs dense: {diff:.3e}");
    // Round-off of a few hundred-term sums on entries of order one.
    assert!(diff < 1e-12, "structured vs dense: {diff:.3e}");
}

/// Binary powering of a frame equals its repeated composition.
#[test]
fn frame_power_equals_repeated_composition() {
    let f = &random_c_and_frames().1[0];
    let p = Box::new(f.clone()).power(5);
    let r = f.then(f).then(f).then(f).then(f);
    let d = (p.a - r.a).abs().max() + (p.b - r.b).abs().max() + (p.q[0] - r.q[0]).abs().max();
    eprintln!("power vs composition: {d:.3e}");
    assert!(d < 1e-12, "power vs composition: {d:.3e}");
}

/// A random C_A (seed 3) and, for a frame thinned to 8 % of its entries and a dense one, the frame
/// map, C_A propagated by `propagate` (the sparse or blocked product, as the map's form calls for)
/// and by the dense propagation.
fn sparse_and_dense_propagations() -> Vec<(f64, MapOp, DMatrix<f64>, DMatrix<f64>)> {
    let mut k = 3u64;
    let g = DMatrix::<f64>::from_fn(NA, NA, |_, _| rnd(&mut k));
    let c0 = &g * g.transpose() / NA as f64;
    let ctx = test_ctx();
    let mut out = Vec::new();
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
        let mut c_s = c0.clone();
        propagate(&mut c_s, &m, &[1.0]);
        let mut c_d = c0.clone();
        propagate_dense(&mut c_d, &m, &[1.0]);
        out.push((keep, m, c_s, c_d));
    }
    out
}

/// Each map takes the form its density calls for: the sparse product for a thin map (the coast's
/// maps), the blocked one for a dense map.
#[test]
fn a_map_takes_the_form_its_density_calls_for() {
    for (keep, m, _, _) in sparse_and_dense_propagations() {
        assert_eq!(m.sparse.is_some(), keep < 0.5, "density {keep}");
    }
}

/// The sparse product (the coast's maps) and the blocked one agree with the dense propagation.
#[test]
fn sparse_and_blocked_propagation_equal_the_dense_one() {
    for (keep, _, c_s, c_d) in sparse_and_dense_propagations() {
        let scale = c_d.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let diff = (&c_s - &c_d).iter().fold(0.0f64, |a, v| a.max(v.abs())) / scale;
        eprintln!("density {keep}: structured vs dense {diff:.3e}");
        // Round-off of ~100-term sums on entries of order one.
        assert!(diff < 1e-12, "density {keep}: structured vs dense {diff:.3e}");
    }
}

/// The sparse and the blocked propagation leave C_A exactly symmetric.
#[test]
fn sparse_and_blocked_propagation_are_exactly_symmetric() {
    for (keep, _, c_s, _) in sparse_and_dense_propagations() {
        assert!((0..NA).all(|i| (0..i).all(|j| c_s[(i, j)] == c_s[(j, i)])), "density {keep}: not exactly symmetric");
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

/// A random C_A (seed 11) updated by `update_ca` with a random gain, truth and filter
/// sensitivities and noise, and the same update in the dense Joseph form
/// `(I + U W) C (I + U W)ᵀ + U R Uᵀ`.
fn rank_update_and_dense() -> (DMatrix<f64>, DMatrix<f64>) {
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
    (c, dense)
}

#[test]
fn rank_update_equals_the_dense_joseph_form() {
    let (c, dense) = rank_update_and_dense();
    let scale = dense.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = (&c - &dense).iter().fold(0.0f64, |m, v| m.max(v.abs())) / scale;
    eprintln!("rank-2m update vs dense Joseph form: {diff:.3e}");
    // Round-off of ~NA-term sums on entries of order one.
    assert!(diff < 1e-12, "rank-2m update vs dense Joseph form: {diff:.3e}");
}

#[test]
fn rank_update_is_exactly_symmetric() {
    let c = rank_update_and_dense().0;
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

/// The guidance Jacobian predicts guidance's change to second order, in braking (quadratic
/// guidance) and terminal descent.
#[test]
fn guidance_map_matches_the_guidance_law() {
    let s = sim::scenario::baseline();
    // Braking (quadratic guidance) and terminal descent.
    for t_s in [3450.0, 3950.0] {
        let at = fly_to(&s, (t_s / 0.02) as u64);
        let gnc = at.fsw.gnc().clone();
        let nav = at.fsw.filter().x;
        let now = TimeNs(at.plant().time().0 - 20_000_000);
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
}

/// The truth parameters perturbed by `eps` times a dispersion-sized step.
fn perturbed_params(site: Vec3, eps: f64) -> TruthParams {
    TruthParams {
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
        hda: ErrorParams {
            scale: Vec3::repeat(3e-4 * eps),
            misalignment: Vec3::new(3e-4, -2e-4, 1e-4) * eps,
            bias: Vec3::new(0.4, -0.3, 0.2) * eps,
        },
    }
}

/// The truth-state step of [`perturbed_params`]' companion: position, velocity, attitude and
/// rate by dispersion-sized amounts.
const D13: [f64; 13] = [3.0, -2.0, 1.0, 0.02, -0.01, 0.015, 2e-5, -1e-5, 3e-5, 1e-6, -2e-6, 1e-6, 0.0];

/// The perturbation `eps` in the sensitivity's columns (augmented indices).
fn perturbation_columns(site: Vec3, eps: f64) -> Vec<(usize, f64)> {
    let p = perturbed_params(site, eps);
    let mut v: Vec<(usize, f64)> = (0..13).map(|k| (T + idx::POS + k, D13[k] * eps)).collect();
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
        v.push((T + idx::HDA + k, at9(&p.hda)));
    }
    v
}

/// Each aiding measurement's truth sensitivity predicts its sensor function's change to second
/// order, at a TRN-window frame.
#[test]
fn truth_sensitivities_match_the_sensor_functions() {
    let s = sim::scenario::baseline();
    let at = fly_to(&s, (3770.0 / 0.02) as u64);
    let x = *at.plant().truth();
    let site = at.plant().site_mci();
    let tp = TruthParams {
        site,
        map: Vec3::zeros(),
        star: Vec3::zeros(),
        alt: [0.0; 3],
        trn: ErrorParams::ZERO,
        velm: ErrorParams::ZERO,
        hda: ErrorParams::ZERO,
    };
    let dp = |eps: f64| perturbed_params(site, eps);
    let moved = |eps: f64| {
        let mut dd = D13;
        for v in dd.iter_mut() {
            *v *= eps;
        }
        lin::truth_plus(&x, &dd)
    };
    let predict = |h: &[(usize, SMatrix<f64, 3, 1>)], eps: f64| -> SVector<f64, 3> {
        let dv = perturbation_columns(site, eps);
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
    let hda = |xx: &TruthState, p: &TruthParams| {
        SMatrix::<f64, 3, 1>::from(sim::sensors::hda(xx, &p.site, &p.hda, &Vec3::zeros()))
    };
    let h = truth_sensitivity(&x, &tp, hda);
    assert_second_order(
        "HDA truth sensitivity",
        |eps| hda(&moved(eps), &dp(eps)) - hda(&x, &tp),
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
        let now = TimeNs(at.plant().time().0 - 20_000_000);
        let s_prev = lin::command_jacobian(&gnc, &nav_prev, now, &g);
        let model = MarkovModel::new(&ErrorSpec::from_scenario(&s)).with_frame(dt);
        let zero = SVector::<f64, { loc::NL }>::zeros();
        let (xr, nr, cr) = frame_from(&at, &gnc, &nav_prev, &g, &zero, dt, &model);
        // The reference IMU of this frame, as the plant produced it.
        let ref_inputs =
            StepInputs::ideal(Vec3::from(at.prev_cmd.thrust_accel_body_m_s2), Vec3::from(at.prev_cmd.torque_body_n_m));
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
        // The estimate the filter propagates from: its rate the corrected gyro.
        let mut nav_from = nav_prev;
        nav_from.omega = interfaces::errmodel::remove_errors(&imu.omega_raw, &nav_prev.gyro);
        let nav = (&nav_prev, &nav_from);
        let pm = pre_map(&at.vehicle, &at.prev_truth, &at.prev_cmd, &s_prev, &x_now, nav, &imu, &model, dt);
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
            let rel =
                (0..29).map(|k| res[k].abs() / actual[k].abs().max(pred[k].abs()).max(1e-12)).fold(0.0f64, f64::max);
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
