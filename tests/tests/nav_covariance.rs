//! The onboard filter's covariance arithmetic against plain dense references: the interval's
//! accumulated transition against the dense product of the frames' transitions, the Markov
//! parameters' interval noise against the per-frame recursion, the measurement update against the
//! textbook Joseph form, and the invariant check against matrices that break each invariant.

use fsw::nav::{COUPLED, Cov, Estimate, Filter, ImuData, N, NC, NP, check_covariance, frame_transition, idx};
use interfaces::Vec3;
use interfaces::errspec::ErrorSpec;
use nalgebra::{DMatrix, SMatrix};

fn spec() -> ErrorSpec {
    ErrorSpec::from_scenario(&tests::baseline())
}

fn estimate() -> Estimate {
    tests::powered_estimate()
}

/// Frame `k`'s IMU data: a rotating body with varying thrust (every block of the transition
/// non-trivial).
fn imu(k: usize) -> ImuData {
    let t = k as f64 * 0.02;
    ImuData {
        omega_raw: Vec3::new(0.03 * t.sin(), -0.05 + 0.01 * t, 0.08 * t.cos()),
        accel_raw: Vec3::new(2.5 + 0.3 * t, -0.2, 0.4 * t.sin()),
        engine_on: true,
    }
}

/// A symmetric positive definite covariance with correlations everywhere: L Lᵀ + diag.
fn covariance(seed: u64) -> Cov {
    let mut z = seed;
    let mut next = || {
        z = z.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        ((z >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let l = Cov::from_fn(|_, _| next());
    let s = Cov::from_fn(|i, j| if i == j { 1.0 + i as f64 * 0.1 } else { 0.0 });
    let p = l * l.transpose() * 0.1 + s;
    (p + p.transpose()) * 0.5
}

/// The frame's full 91-state transition from its blocks.
fn dense_frame(x: &Estimate, imu: &ImuData, f: &Filter, dt: f64) -> DMatrix<f64> {
    let (a, b, d) = frame_transition(x, imu, f.model(), dt);
    let mut phi = DMatrix::<f64>::zeros(N, N);
    phi.view_mut((0, 0), (NC, NC)).copy_from(&a);
    for (c, &i) in COUPLED.iter().enumerate() {
        for r in 0..NC {
            phi[(r, i)] = b[(r, c)];
        }
    }
    for j in 0..NP {
        phi[(NC + j, NC + j)] = d[j];
    }
    phi
}

#[test]
fn interval_transition_equals_the_dense_product_of_the_frames() {
    let dt = 0.02;
    let mut f = Filter::new(estimate(), covariance(1), &spec(), dt);
    let mut total = DMatrix::<f64>::identity(N, N);
    for k in 0..50 {
        let imu = imu(k);
        f.gyro_correction(&imu.omega_raw);
        // The transition at the state the frame starts from, after the gyro correction.
        total = dense_frame(&f.x, &imu, &f, dt) * total;
        f.propagate_frame(&imu, dt);
    }
    let (a, b, d) = f.interval_transition();
    // Only the summation order differs (structured products against dense ones): 1e-12 of the
    // block's largest entry is a thousand times the round-off of 50 products of 16 terms.
    let scale = total.abs().max();
    let mut worst: f64 = 0.0;
    for r in 0..NC {
        for c in 0..NC {
            worst = worst.max((a[(r, c)] - total[(r, c)]).abs());
        }
        for (c, &i) in COUPLED.iter().enumerate() {
            worst = worst.max((b[(r, c)] - total[(r, i)]).abs());
        }
    }
    for j in 0..NP {
        worst = worst.max((d[j] - total[(NC + j, NC + j)]).abs());
    }
    eprintln!("largest difference {:.2e} of the largest entry", worst / scale);
    assert!(worst <= 1e-12 * scale, "largest difference {worst:e} of {scale:e}");
    // And the structure is real: the zero blocks are zero in the dense product too.
    for c in 0..NC {
        for &r in &[idx::RATE, idx::RATE + 1, idx::RATE + 2, idx::DV] {
            let expect = if r == c { 1.0 } else { 0.0 };
            assert_eq!(total[(r, c)], expect, "row {r} column {c}");
        }
    }
}

#[test]
fn parameter_noise_over_the_interval_equals_the_per_frame_recursion() {
    // From zero parameter covariance, n frames of q ← d² q + σ² (1 − d²) give the parameter
    // variances at the epoch. The filter sums them in closed form, σ² (1 − Π d²). The map error
    // (σ zero in the model: its stationary covariance C_map is a full 3×3 block in MCI) likewise:
    // Q ← d² Q + (1 − d²) C_map per frame, (1 − Π d²) C_map in closed form.
    let dt = 0.02;
    let s = spec();
    let p0 = Cov::identity() * 1e-30;
    let mut f = Filter::new(estimate(), p0, &s, dt);
    let mut q = [0.0; NP];
    let mut q_map = nalgebra::Matrix3::<f64>::zeros();
    let c_map = *f.map_covariance();
    let mut distance = 0.0;
    let n = 50;
    for k in 0..n {
        let imu = imu(k);
        f.gyro_correction(&imu.omega_raw);
        let (_, _, d) = frame_transition(&f.x, &imu, f.model(), dt);
        for j in 0..NP {
            let sg = f.model().sigma(j);
            q[j] = d[j] * d[j] * q[j] + sg * sg * (1.0 - d[j] * d[j]);
        }
        let dm = d[idx::MAP - NC];
        q_map = q_map * (dm * dm) + c_map * (1.0 - dm * dm);
        distance += fsw::nav::surface_speed(&f.x.r, &f.x.v) * dt;
        f.propagate_frame(&imu, dt);
    }
    let (_, _, d) = f.interval_transition();
    f.propagate_covariance();
    let p = f.covariance();
    let mut checked = 0;
    let dm = d[idx::MAP - NC];
    let lost = 1.0 - dm * dm;
    assert!(lost > 1e-9, "the map error decorrelates over the interval (1 − Π d² = {lost:e})");
    // Its decay is that of a Markov process in the surface distance the estimate covered.
    let interfaces::errspec::Corr::Distance(d_corr) = s.map_corr else {
        panic!("the map error is distance-correlated")
    };
    assert!((dm - (-distance / d_corr).exp()).abs() < 1e-14, "map decay {dm} over {distance} m of {d_corr} m");
    for i in 0..3 {
        for j in 0..3 {
            let expect = q_map[(i, j)] + if i == j { 1e-30 * dm * dm } else { 0.0 };
            let got = p[(idx::MAP + i, idx::MAP + j)];
            // As below: a relative error 4 n ε / (1 − Π d²) of the noise (1 − Π d²) C_map, i.e.
            // 4 n ε of the block's largest entry (its off-diagonal terms can be small).
            let tol = 4.0 * n as f64 * f64::EPSILON * c_map.abs().max();
            assert!((got - expect).abs() <= tol, "map [{i},{j}]: {got:e} vs {expect:e}");
        }
    }
    for j in 3..NP {
        let expect = q[j] + 1e-30 * d[j] * d[j];
        // Both evaluations subtract a number near one from one (Π d² here, d² per frame in the
        // recursion) and keep only the digits of 1 − Π d²: n frames of round-off ε each leave a
        // relative error of about n ε / (1 − Π d²); four times that is the bound.
        let lost = 1.0 - d[j] * d[j];
        let tol = if lost > 0.0 { 4.0 * n as f64 * f64::EPSILON / lost } else { 0.0 };
        let got = p[(NC + j, NC + j)];
        assert!((got - expect).abs() <= tol.max(1e-13) * expect.max(1e-300), "parameter {j}: {got:e} vs {expect:e}");
        if q[j] > 0.0 {
            checked += 1;
        }
    }
    assert!(checked > 37, "only {checked} parameters carry process noise");
}

/// The filter's measurement update of `covariance(seed)` with a star-tracker-like H (attitude
/// and alignment columns only: `sparse`) or a dense one; returns the prior, H, R and the updated
/// covariance.
fn updated(seed: u64, sparse: bool) -> (Cov, SMatrix<f64, 3, N>, SMatrix<f64, 3, 3>, Cov) {
    let p0 = covariance(seed);
    let mut f = Filter::new(estimate(), p0, &spec(), 0.02);
    let h = SMatrix::<f64, 3, N>::from_fn(|r, c| {
        if sparse {
            if c == idx::ATT + r || c == idx::STAR + r {
                1.0
            } else if c == idx::ATT + (r + 1) % 3 {
                0.3
            } else {
                0.0
            }
        } else {
            ((r * N + c) as f64 * 0.37).sin()
        }
    });
    let r = SMatrix::<f64, 3, 3>::new(0.5, 0.1, 0.0, 0.1, 0.4, 0.05, 0.0, 0.05, 0.6);
    let y = nalgebra::SVector::<f64, 3>::new(0.1, -0.2, 0.05);
    let out = f.update(&y, &h, &r, f64::INFINITY);
    assert!(out.accepted);
    (p0, h, r, *f.covariance())
}

/// The two updates checked: a star-tracker-like H (seed 3) and a dense one (seed 4).
const UPDATES: [(u64, bool); 2] = [(3, true), (4, false)];

#[test]
fn measurement_update_equals_the_textbook_joseph_form() {
    for (seed, sparse) in UPDATES {
        let (p0, h, r, p) = updated(seed, sparse);
        // Reference: K = P Hᵀ (H P Hᵀ + R)⁻¹, (I − KH) P (I − KH)ᵀ + K R Kᵀ, densely.
        let sm = h * p0 * h.transpose() + r;
        let k = p0 * h.transpose() * sm.try_inverse().unwrap();
        let ikh = Cov::identity() - k * h;
        let reference = ikh * p0 * ikh.transpose() + k * r * k.transpose();
        // Two evaluations of the same O(n² m) expression: 1e-12 of the largest entry.
        let diff = (p - reference).abs().max();
        eprintln!("sparse {sparse}: largest difference {:.2e} of the largest entry", diff / p0.abs().max());
        assert!(diff <= 1e-12 * p0.abs().max(), "sparse {sparse}: {diff:e}");
    }
}

#[test]
fn measurement_update_is_exactly_symmetric() {
    for (seed, sparse) in UPDATES {
        let p = updated(seed, sparse).3;
        assert_eq!(p, p.transpose(), "sparse {sparse}: the update is symmetric by construction");
    }
}

#[test]
fn measurement_update_leaves_a_valid_covariance() {
    for (seed, sparse) in UPDATES {
        assert!(check_covariance(&updated(seed, sparse).3).is_ok(), "sparse {sparse}");
    }
}

#[test]
fn covariance_check_flags_each_broken_invariant() {
    let good = covariance(5);
    assert_eq!(check_covariance(&good), Ok(()));
    let mut nan = good;
    nan[(40, 3)] = f64::NAN;
    assert_eq!(check_covariance(&nan), Err(fsw::nav::CovarianceFault::NonFinite));
    let mut inf = good;
    inf[(3, 40)] = f64::INFINITY;
    assert_eq!(check_covariance(&inf), Err(fsw::nav::CovarianceFault::NonFinite));
    let mut asym = good;
    asym[(10, 70)] += 1e-6;
    assert_eq!(check_covariance(&asym), Err(fsw::nav::CovarianceFault::Asymmetric));
    // Indefinite: a symmetric perturbation that makes a 2 × 2 minor negative.
    let mut indef = good;
    let c = 2.0 * (good[(20, 20)] * good[(60, 60)]).sqrt();
    indef[(20, 60)] = c;
    indef[(60, 20)] = c;
    assert_eq!(check_covariance(&indef), Err(fsw::nav::CovarianceFault::NotPositiveDefinite));
}

/// The check factorizes only the correlated states (an uncorrelated state is its own 1 × 1
/// block). Against the dense criterion (nalgebra's Cholesky of the whole matrix) on symmetric
/// matrices with the covariance's kind of sparsity: a third of the states uncorrelated, the rest
/// sparsely coupled, shifted so that the smallest eigenvalue is ±10 % of the typical one away
/// from zero (far from the boundary, where rounding could decide either way).
#[test]
fn covariance_check_on_the_correlated_states_equals_the_dense_criterion() {
    let mut z = 11u64;
    let mut next = || {
        z = z.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (z >> 11) as f64 / (1u64 << 53) as f64
    };
    for case in 0..60 {
        let uncorrelated: Vec<bool> = (0..N).map(|_| next() < 0.35).collect();
        let mut l = Cov::zeros();
        for i in 0..N {
            for j in 0..=i {
                let coupled = !uncorrelated[i] && !uncorrelated[j] && next() < 0.15;
                if i == j || coupled {
                    l[(i, j)] = next() - 0.5;
                }
            }
        }
        let p = l * l.transpose() + Cov::identity() * 0.05;
        let lambda_min = p.symmetric_eigenvalues().min();
        // Half the cases positive definite (λ_min → +0.1 · 0.05), half not (→ −0.1 · 0.05); an
        // uncorrelated state's own variance crosses zero in the second half of the indefinite
        // cases, exercising the 1 × 1 blocks.
        let want_pd = case % 2 == 0;
        let target = if want_pd { 0.005 } else { -0.005 };
        let mut q = p + Cov::identity() * (target - lambda_min);
        let uncorrelated_case = case % 4 == 3;
        if uncorrelated_case {
            q = p;
            let i = uncorrelated.iter().position(|&u| u).unwrap();
            q[(i, i)] = -0.01;
        }
        q = (q + q.transpose()) * 0.5;
        let dense = nalgebra::Cholesky::new(q).is_some();
        assert_eq!(dense, want_pd, "case {case}: the construction");
        let got = check_covariance(&q);
        if dense {
            assert_eq!(got, Ok(()), "case {case}");
        } else {
            assert_eq!(got, Err(fsw::nav::CovarianceFault::NotPositiveDefinite), "case {case}");
        }
    }
}

/// An epoch's covariance propagation with the white noises off, after 50 frames from
/// `covariance(6)`: the propagated covariance, and the dense reference `Φ P Φᵀ + Q` with only the
/// Markov parameters' noise, `Q_pp = σ² (1 − Π d²)`, reaching the core through the coupling as
/// `Q_cp = ½ B q` and `Q_cc = ⅓ B q Bᵀ`, evaluated densely from the accumulated Φ.
fn propagated_without_white_noise() -> (Cov, DMatrix<f64>) {
    let mut s = spec();
    s.gyro.noise = 0.0;
    s.accel.noise = 0.0;
    s.random_accel_m_s_rtsec = [0.0, 0.0];
    let dt = 0.02;
    let p0 = covariance(6);
    let mut f = Filter::new(estimate(), p0, &s, dt);
    for k in 0..50 {
        let imu = imu(k);
        f.gyro_correction(&imu.omega_raw);
        f.propagate_frame(&imu, dt);
    }
    let (a, b, d) = f.interval_transition();
    // The covariance the propagation starts from: P0 with the latest gyro correction's rate rows.
    let p_start = *f.covariance();
    let mut phi = DMatrix::<f64>::zeros(N, N);
    phi.view_mut((0, 0), (NC, NC)).copy_from(&a);
    let mut bq = DMatrix::<f64>::zeros(N, N);
    for (c, &i) in COUPLED.iter().enumerate() {
        for r in 0..NC {
            phi[(r, i)] = b[(r, c)];
        }
    }
    let mut q = DMatrix::<f64>::zeros(N, N);
    for j in 0..NP {
        phi[(NC + j, NC + j)] = d[j];
        let sg = f.model().sigma(j);
        q[(NC + j, NC + j)] = sg * sg * (1.0 - d[j] * d[j]);
    }
    // The map error's noise block (its σ in the model is zero).
    let dm = d[idx::MAP - NC];
    for i in 0..3 {
        for j in 0..3 {
            q[(idx::MAP + i, idx::MAP + j)] += (1.0 - dm * dm) * f.map_covariance()[(i, j)];
        }
    }
    for (c, &i) in COUPLED.iter().enumerate() {
        for r in 0..NC {
            bq[(r, i)] = b[(r, c)] * q[(i, i)];
        }
    }
    let bqbt = &bq * &phi.transpose();
    for r in 0..NC {
        for c in 0..NC {
            q[(r, c)] += bqbt[(r, c)] / 3.0;
        }
        for &i in COUPLED.iter() {
            q[(r, i)] += 0.5 * bq[(r, i)];
            q[(i, r)] += 0.5 * bq[(r, i)];
        }
    }
    let p_dense = DMatrix::<f64>::from_column_slice(N, N, p_start.as_slice());
    let reference = &phi * &p_dense * phi.transpose() + q;
    f.propagate_covariance();
    (*f.covariance(), reference)
}

#[test]
fn covariance_propagation_equals_the_dense_transition_and_noise() {
    let (p, reference) = propagated_without_white_noise();
    // Structured against dense products of the same matrices: 1e-12 of the largest entry.
    let mut worst: f64 = 0.0;
    for r in 0..N {
        for c in 0..N {
            worst = worst.max((p[(r, c)] - reference[(r, c)]).abs());
        }
    }
    let scale = reference.abs().max();
    eprintln!("largest difference {:.2e} of the largest entry", worst / scale);
    assert!(worst <= 1e-12 * scale, "largest difference {worst:e} of {scale:e}");
}

/// (No positive-definiteness check here: without gyro noise the rate rows are an exact linear
/// function of the gyro rows, so this P is singular by construction.)
#[test]
fn covariance_propagation_is_exactly_symmetric() {
    let p = propagated_without_white_noise().0;
    assert_eq!(p, p.transpose());
}

/// The tests run with the flight software's strict invariants on: a violated invariant panics
/// where it happens (a flight build counts it and goes on, `tests/tests/dispersed.rs`).
#[test]
#[should_panic(expected = "navigation invariant violated")]
fn a_violated_invariant_panics_in_the_tests() {
    let x = tests::powered_estimate();
    let spec = ErrorSpec::from_scenario(&tests::baseline());
    let mut p = Cov::identity();
    p[(idx::POS, idx::POS)] = f64::NAN;
    let mut f = Filter::new(x, p, &spec, 0.02);
    let _ = f.assert_invariants();
}

/// The altimeter's ambiguity rule: within 3σ of the terrain switch range a sample is not used;
/// with no switch (range zero: the altimeter never becomes site-relative) no sample is ambiguous,
/// however uncertain the range.
#[test]
fn altimeter_ambiguity_needs_a_switch() {
    let x = tests::powered_estimate();
    let mut spec = ErrorSpec::from_scenario(&tests::baseline());
    let range = fsw::partition::estimated_range(&x);
    let mut p = Cov::identity();
    for k in 0..3 {
        p[(idx::POS + k, idx::POS + k)] = (range / 2.0).powi(2);
    }
    spec.altimeter_near_site_range_m = range;
    assert!(fsw::partition::altimeter_model_ambiguous(&x, &p, &spec), "at the switch range");
    spec.altimeter_near_site_range_m = 0.0;
    assert!(!fsw::partition::altimeter_model_ambiguous(&x, &p, &spec), "no switch, no ambiguity");
}

#[test]
fn the_telemetry_diagonal_is_the_covariance_diagonal_bit_for_bit() {
    // The per-frame diagonal takes the pending gyro-correction rows into account without writing
    // them; it must be what writing them gives, exactly (the telemetry and the recordings carry
    // it), before and after the full check has cached the rest of the diagonal.
    let dt = 0.02;
    let mut f = Filter::new(estimate(), covariance(3), &spec(), dt);
    for k in 0..7 {
        let imu = imu(k);
        f.gyro_correction(&imu.omega_raw);
        f.propagate_frame(&imu, dt);
        if k == 3 {
            f.propagate_covariance();
        }
        let _ = f.end_of_frame_check();
        f.gyro_correction(&imu.omega_raw);
        let shown = f.diagonal();
        let written = f.clone().covariance().diagonal();
        for i in 0..N {
            assert_eq!(shown[i].to_bits(), written[i].to_bits(), "frame {k}, state {i}");
        }
        let block = f.pos_vel_att_block();
        let p = f.clone().covariance().clone_owned();
        for i in 0..9 {
            for j in 0..9 {
                assert_eq!(
                    block[i][j].to_bits(),
                    p[(idx::POS + i, idx::POS + j)].to_bits(),
                    "frame {k}, block ({i}, {j})"
                );
            }
        }
    }
}
