//! The plant's exact frame Jacobian (`sim::linear`, the tangent map of RK4) against central
//! finite differences of `sim::dynamics::rk4_step` itself.

use interfaces::errmodel::ErrorParams;
use interfaces::{Mat3, Quat, Vec3};
use sim::dynamics::{StepInputs, TruthState, Vehicle, rk4_step};
use sim::linear::{col, rk4_step_with_jacobian, row};

fn vehicle() -> Vehicle {
    Vehicle::new(Mat3::from_diagonal(&Vec3::new(1.2e5, 1.5e5, 1.5e5)))
}

fn state() -> TruthState {
    TruthState {
        r_mci: Vec3::new(1.72e6, 0.35e6, 0.12e6),
        v_mci: Vec3::new(-300.0, 1500.0, 50.0),
        q_body_to_mci: Quat::from_scaled_axis(Vec3::new(0.4, -1.1, 0.7)),
        omega_body: Vec3::new(0.02, -0.05, 0.08),
        dv_m_s: 100.0,
    }
}

fn inputs() -> StepInputs {
    let mut u = StepInputs::ideal(Vec3::new(3.0, 0.3, -0.2), Vec3::new(5.0e3, -3.0e3, 2.0e3));
    // A reference with non-zero error parameters, so that their partials are exercised away from 0.
    u.thrust_errors = ErrorParams {
        scale: Vec3::new(2e-4, -1e-4, 3e-4),
        misalignment: Vec3::new(1e-4, -2e-4, 3e-4),
        bias: Vec3::new(1e-3, -2e-3, 5e-4),
    };
    u.torque_errors = ErrorParams {
        scale: Vec3::new(1e-4, 2e-4, -1e-4),
        misalignment: Vec3::new(-2e-4, 1e-4, 1e-4),
        bias: Vec3::new(0.1, -0.2, 0.05),
    };
    u.g_d_mci = Vec3::new(2e-5, -1e-5, 3e-5);
    u
}

fn minus(x: &TruthState, base: &TruthState) -> [f64; row::N] {
    let mut o = [0.0; row::N];
    let d = [
        x.r_mci - base.r_mci,
        x.v_mci - base.v_mci,
        (base.q_body_to_mci.inverse() * x.q_body_to_mci).scaled_axis(),
        x.omega_body - base.omega_body,
    ];
    for (b, v) in d.iter().enumerate() {
        for k in 0..3 {
            o[3 * b + k] = v[k];
        }
    }
    o[row::DV] = x.dv_m_s - base.dv_m_s;
    o
}

/// Applies a perturbation `h` of column `j`.
fn perturb(x: &TruthState, u: &StepInputs, j: usize, h: f64) -> (TruthState, StepInputs) {
    let (mut x, mut u) = (*x, *u);
    let mut e = Vec3::zeros();
    e[j % 3] = h;
    let bump = |p: &mut ErrorParams, k: usize, e: Vec3| match k / 3 {
        0 => p.scale += e,
        1 => p.misalignment += e,
        _ => p.bias += e,
    };
    let e3 = |i: usize| {
        let mut v = Vec3::zeros();
        v[i % 3] = h;
        v
    };
    match j {
        0..=2 => x.r_mci += e,
        3..=5 => x.v_mci += e,
        6..=8 => x.q_body_to_mci *= Quat::from_scaled_axis(e),
        9..=11 => x.omega_body += e,
        12 => x.dv_m_s += h,
        13..=15 => u.thrust_cmd_body += e3(j - 13),
        16..=18 => u.torque_cmd_body += e3(j - 16),
        19..=27 => bump(&mut u.thrust_errors, j - 19, e3(j - 19)),
        28..=36 => bump(&mut u.torque_errors, j - 28, e3(j - 28)),
        37..=39 => u.g_d_mci += e3(j - 37),
        40..=42 => u.accel_noise_mci += e3(j - 40),
        _ => u.angular_noise_body += e3(j - 43),
    }
    (x, u)
}

/// Steps: small ones for every row, and large ones (where the dependence is linear or mildly
/// nonlinear) to resolve the position and velocity rows above the round-off of 1.7e6 m and 1.5e3 m/s.
fn steps(j: usize) -> (f64, f64) {
    match j {
        0..=5 => (1.0, 1.0),
        6..=11 => (1e-6, 1e-3),
        12 => (1e-3, 1e-3),
        13..=15 => (1e-4, 1e-1),
        16..=18 => (1.0, 1e2),
        19..=21 | 25..=27 => (1e-5, 1e-2),
        22..=24 | 31..=33 => (1e-6, 1e-3),
        28..=30 => (1e-5, 1e-2),
        34..=36 => (1e-2, 10.0),
        37..=42 => (1e-6, 1e-3),
        _ => (1e-6, 1e-3),
    }
}

/// The linearizing step advances the state exactly like `rk4_step`.
#[test]
fn linearizing_step_advances_exactly_like_rk4() {
    let (x0, u0) = (state(), inputs());
    let (next, _) = rk4_step_with_jacobian(&vehicle(), &x0, &u0, 0.02);
    assert_eq!(next, rk4_step(&vehicle(), &x0, &u0, 0.02), "the linearizing step must advance exactly like rk4_step");
}

#[test]
fn plant_frame_jacobian_matches_central_differences_of_rk4() {
    let veh = vehicle();
    let (x0, u0) = (state(), inputs());
    let dt = 0.02;
    let (_, jac) = rk4_step_with_jacobian(&veh, &x0, &u0, dt);
    let base = rk4_step(&veh, &x0, &u0, dt);
    let mut worst: f64 = 0.0;
    for j in 0..col::N {
        let (small, large) = steps(j);
        for (h, rows) in [(small, 0..row::N), (large, 0..6)] {
            let (xp, up) = perturb(&x0, &u0, j, h);
            let (xm, um) = perturb(&x0, &u0, j, -h);
            let p = minus(&rk4_step(&veh, &xp, &up, dt), &base);
            let m = minus(&rk4_step(&veh, &xm, &um, dt), &base);
            for i in rows {
                let fd = (p[i] - m[i]) / (2.0 * h);
                let mag = match i {
                    0..=2 => base.r_mci.norm(),
                    3..=5 => base.v_mci.norm(),
                    12 => base.dv_m_s,
                    _ => 1.0,
                };
                // The Jacobian is exact, so the difference is the central difference's own
                // error: round-off (a few ulps of the state over the step) plus truncation, which
                // is zero for the linear dependences and ≤ step²·|third derivative| ≈ 1e-6 of the
                // entry for the rotations at the large steps.
                let floor = 8.0 * f64::EPSILON * mag / (2.0 * h);
                let an = jac[(i, j)];
                let tol = floor + 2e-6 * an.abs() + 1e-13;
                worst = worst.max(((fd - an).abs() - floor).max(0.0) / (1e-13 + an.abs()));
                assert!((fd - an).abs() < tol, "J[{i},{j}] (step {h:e}): analytic {an:e}, fd {fd:e}");
            }
        }
    }
    println!("worst relative difference beyond round-off: {worst:.2e}");
}
