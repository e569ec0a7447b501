//! Every Jacobian of the onboard filter against central finite differences of the very function
//! it linearizes: the frame transition against the state propagation, each measurement
//! Jacobian against its prediction, and the gyro correction against e⁻¹.

use fsw::nav::{
    ErrVec, Estimate, ImuData, MarkovModel, N, NC, altimeter_model, frame_transition, hda_model, idx, propagate_state,
    star_tracker_model, trn_model, velocimeter_model,
};
use interfaces::Vec3;
use interfaces::conventions::attitude_error_body;
use interfaces::errmodel::{ErrorParams, e_xi, remove_errors};
use interfaces::errspec::ErrorSpec;

fn spec() -> ErrorSpec {
    ErrorSpec::from_scenario(&tests::baseline())
}

fn estimate() -> Estimate {
    tests::powered_estimate()
}

/// Finite-difference step per state: 1 m / 1 m/s for metre-scale states (round-off on 1.7e6 m is
/// ~2e-10 m, so the difference quotient carries ~1e-10), 1e-6 for radians and parameters.
fn eps(i: usize) -> f64 {
    match i {
        0..=8 | 16..=18 => 1.0,
        15 => 1e-3,
        76 => 1e-6,
        77 | 78 => 1e-3,
        _ => 1e-6,
    }
}

fn perturbed(x: &Estimate, j: usize, h: f64) -> Estimate {
    let mut dx = ErrVec::zeros();
    dx[j] = h;
    let mut y = *x;
    y.inject(&dx);
    y
}

#[test]
fn frame_transition_matches_central_differences_of_the_state_propagation() {
    let spec = spec();
    let m = MarkovModel::new(&spec);
    let x0 = estimate();
    let dt = 0.02;
    let vs = fsw::nav::surface_speed(&x0.r, &x0.v);
    for engine_on in [true, false] {
        let imu = ImuData { omega_raw: Vec3::new(0.02, -0.05, 0.08), accel_raw: Vec3::new(3.0, 0.4, -0.2), engine_on };
        let (a, b, d) = frame_transition(&x0, &imu, &m, dt);
        let mut base = x0;
        propagate_state(&mut base, &imu, &m, dt, vs);
        let mut worst: f64 = 0.0;
        for j in 0..N {
            let h = eps(j);
            let (mut xp, mut xm) = (perturbed(&x0, j, h), perturbed(&x0, j, -h));
            propagate_state(&mut xp, &imu, &m, dt, vs);
            propagate_state(&mut xm, &imu, &m, dt, vs);
            let fd = (xp.minus(&base) - xm.minus(&base)) / (2.0 * h);
            // Position rows respond to angle, rate and parameter columns with entries of 1e-6 to
            // 1e-4, which the round-off of 1.7e6 m positions hides at small steps: they are also
            // checked with a step 1e4 times larger (below), where that floor is 1.5e-7.
            let big = if j >= 9 { h * 1e4 } else { h };
            let (mut bp, mut bm) = (perturbed(&x0, j, big), perturbed(&x0, j, -big));
            propagate_state(&mut bp, &imu, &m, dt, vs);
            propagate_state(&mut bm, &imu, &m, dt, vs);
            let fd_big = (bp.minus(&base) - bm.minus(&base)) / (2.0 * big);
            for i in 0..N {
                let analytic = if i < NC && j < NC {
                    a[(i, j)]
                } else if i < NC {
                    fsw::nav::COUPLED.iter().position(|&c| c == j).map_or(0.0, |c| b[(i, c)])
                } else if i == j {
                    d[j - NC]
                } else {
                    0.0
                };
                // Round-off floor of the difference quotient: a few ulps of the propagated state
                // component (1.7e6 m positions carry 2.3e-10 m) over the 2ε step.
                let magnitude = match i {
                    0..=2 => base.r_site.norm(),
                    3..=5 => base.r.norm(),
                    6..=8 => base.v.norm(),
                    15 => base.dv,
                    _ => 1.0,
                };
                let floor = 8.0 * f64::EPSILON * magnitude / (2.0 * h);
                let err = ((fd[i] - analytic).abs() - floor).max(0.0) / (1.0 + analytic.abs());
                worst = worst.max(err);
                if (3..6).contains(&i) && j >= 9 {
                    // Large-step check of the position rows: round-off floor at the large step,
                    // plus the central difference's truncation (step² / 6 relative, ≤ 2e-5 at
                    // 1e-2 rad; zero for the scale factors and biases, which enter linearly).
                    let floor_big = 8.0 * f64::EPSILON * magnitude / (2.0 * big);
                    let tol = floor_big + 1e-4 * analytic.abs() + 1e-12;
                    assert!(
                        (fd_big[i] - analytic).abs() < tol,
                        "engine {engine_on}: Φ[{i},{j}] analytic {analytic:e}, fd (large step) {:e}",
                        fd_big[i]
                    );
                }
                // The transition is the exact Jacobian of the propagation, so the difference is
                // the central difference's own error: truncation O(ε²) (≤ 1e-12 relative at the
                // steps used) and round-off (the floor). 1e-7 leaves margin and still catches any
                // missing term above it (the gravity gradient, ~2e-8, is checked separately).
                assert!(err < 1e-7, "engine {engine_on}: Φ[{i},{j}] analytic {analytic:e}, fd {:e}", fd[i]);
            }
        }
        println!("engine {engine_on}: worst relative difference {worst:.2e}");
    }
}

#[test]
fn gravity_gradient_block_matches_central_differences() {
    // G dt ≈ 2e-8 is below the general tolerance above, so it is compared relatively here.
    let spec = spec();
    let m = MarkovModel::new(&spec);
    let x0 = estimate();
    let imu = ImuData { omega_raw: Vec3::zeros(), accel_raw: Vec3::zeros(), engine_on: false };
    let dt = 0.02;
    let vs = fsw::nav::surface_speed(&x0.r, &x0.v);
    let (a, _, _) = frame_transition(&x0, &imu, &m, dt);
    let g = fsw::control::gravity_gradient(&x0.r);
    for j in 0..3 {
        let h = 100.0;
        let (mut xp, mut xm) = (perturbed(&x0, idx::POS + j, h), perturbed(&x0, idx::POS + j, -h));
        propagate_state(&mut xp, &imu, &m, dt, vs);
        propagate_state(&mut xm, &imu, &m, dt, vs);
        for i in 0..3 {
            let fd = (xp.v[i] - xm.v[i]) / (2.0 * h);
            // Second-order terms of the 100 m step: |∂G/∂r| h ~ 3 G h / r ≈ 2e-4 relative.
            assert!((fd - g[(i, j)] * dt).abs() < 1e-3 * g.abs().max() * dt, "G[{i},{j}]: fd {fd:e}");
            assert!((a[(idx::VEL + i, idx::POS + j)] - g[(i, j)] * dt).abs() < 1e-3 * g.abs().max() * dt);
        }
    }
}

fn check_h<const M: usize>(
    name: &str,
    x0: &Estimate,
    h: &nalgebra::SMatrix<f64, M, N>,
    f: &dyn Fn(&Estimate) -> nalgebra::SVector<f64, M>,
    rel_tol: f64,
) {
    let mut worst: f64 = 0.0;
    for j in 0..N {
        let e = eps(j);
        let fd = (f(&perturbed(x0, j, e)) - f(&perturbed(x0, j, -e))) / (2.0 * e);
        for i in 0..M {
            let scale = h.row(i).abs().max().max(1e-12);
            let err = (fd[i] - h[(i, j)]).abs() / scale;
            worst = worst.max(err);
            assert!(err < rel_tol, "{name}: H[{i},{j}] analytic {:e} fd {:e}", h[(i, j)], fd[i]);
        }
    }
    println!("{name}: worst difference / row scale {worst:.2e}");
}

#[test]
fn star_tracker_jacobian_matches_central_differences() {
    let x0 = estimate();
    let (pred0, h) = star_tracker_model(&x0);
    // The residual of a measurement equal to the prediction at x0, as a function of the state:
    // y(x) = log(pred(x)⁻¹ pred(x0)), so H = −∂y/∂δx.
    let f = |x: &Estimate| -> nalgebra::SVector<f64, 3> { -attitude_error_body(&pred0, &star_tracker_model(x).0) };
    // H uses the first-order right Jacobian I − ½[ε̂×] for the alignment: the neglected term is
    // |ε̂|²/12 ≈ 1e-9, and the FD step 1e-6 rad adds ~1e-12: 1e-6 of the row scale.
    check_h("star tracker", &x0, &h, &f, 1e-6);
}

#[test]
fn altimeter_jacobians_match_central_differences() {
    let x0 = estimate();
    for near in [false, true] {
        let p = altimeter_model(&x0, near);
        let f = |x: &Estimate| altimeter_model(x, near).z;
        // Exact derivatives; FD truncation with 1 m steps on a 1.7e6 m radius ~ (1/r)·1 ≈ 6e-7 of
        // the row's largest entry (the 5000 m scale-factor partial), round-off ~1e-10.
        check_h(if near { "altimeter (near site)" } else { "altimeter" }, &x0, &p.h, &f, 1e-6);
    }
}

#[test]
fn trn_jacobian_matches_central_differences() {
    let x0 = estimate();
    let p = trn_model(&x0);
    let f = |x: &Estimate| trn_model(x).z;
    // ∂e/∂ξ is taken at ξ̂ with the first-order right Jacobian of the misalignment: the
    // neglected term is ~|ε̂|² ≈ 1e-8 of the row scale; FD truncation with 1e-6 steps on the
    // 60 km relative position ~1e-7. 1e-6 catches any missing ξ̂ product (~3e-5).
    check_h("trn", &x0, &p.h, &f, 1e-6);
}

#[test]
fn velocimeter_jacobian_matches_central_differences() {
    let x0 = estimate();
    let p = velocimeter_model(&x0);
    let f = |x: &Estimate| velocimeter_model(x).z;
    // As for the TRN.
    check_h("velocimeter", &x0, &p.h, &f, 1e-6);
}

#[test]
fn hda_jacobian_matches_central_differences() {
    let x0 = estimate();
    let p = hda_model(&x0);
    let f = |x: &Estimate| hda_model(x).z;
    // As for the TRN (the same e(z, ξ) form on a position relative to the site, here with the
    // imager's ξ̂ at about its 1σ).
    check_h("hda", &x0, &p.h, &f, 1e-6);
    // The imager sees the site itself: nothing of the map error enters its prediction, and the
    // site's and the vehicle's position enter with opposite signs (a scan ties the vehicle to
    // the site, whatever the site's inertial error).
    for k in 0..3 {
        for i in 0..3 {
            assert_eq!(p.h[(i, idx::MAP + k)], 0.0);
            assert_eq!(p.h[(i, idx::SITE + k)], -p.h[(i, idx::POS + k)]);
        }
    }
}

/// The correction's partials ∂e⁻¹/∂ξ̂ at a non-zero estimate (used for the accelerometer
/// coupling and the gyro correction) against central differences.
#[test]
fn correction_partials_match_central_differences() {
    let z = Vec3::new(3.0, 0.4, -0.2);
    let xi = ErrorParams {
        scale: Vec3::new(2e-4, -1e-4, 3e-4),
        misalignment: Vec3::new(1e-4, -3e-4, 2e-4),
        bias: Vec3::new(1e-3, 2e-3, -1e-3),
    };
    let j = interfaces::errmodel::remove_errors_xi(&z, &xi);
    for k in 0..9 {
        let h = 1e-6;
        let mut d = [0.0; 9];
        d[k] = h;
        let mk = |s: f64| ErrorParams {
            scale: xi.scale + Vec3::new(d[0], d[1], d[2]) * s,
            misalignment: xi.misalignment + Vec3::new(d[3], d[4], d[5]) * s,
            bias: xi.bias + Vec3::new(d[6], d[7], d[8]) * s,
        };
        let fd = (remove_errors(&z, &mk(1.0)) - remove_errors(&z, &mk(-1.0))) / (2.0 * h);
        // e⁻¹ is bilinear in (s, ε): central differences are exact up to round-off ~1e-10.
        let diff = (fd - j.column(k)).norm();
        eprintln!("column {k}: |fd − analytic| {diff:.2e}");
        assert!(diff < 1e-9, "column {k}");
    }
}

/// At ξ̂ = 0 the correction's partials are −E_ξ (Eq. 3.60).
#[test]
fn correction_partials_at_zero_are_minus_e_xi() {
    let z = Vec3::new(3.0, 0.4, -0.2);
    let j0 = interfaces::errmodel::remove_errors_xi(&z, &ErrorParams::ZERO);
    assert!((j0 + e_xi(&z)).abs().max() < 1e-15);
}
