//! The plant's initial-condition and parameter sampling against the covariance the onboard filter
//! starts from: the two must describe the same uncertainty.

use fsw::nav::idx;
use interfaces::conventions::lvlh_to_mci;
use interfaces::errspec::ErrorSpec;
use nalgebra::{Matrix6, Vector6};
use sim::plant::{Plant, nominal_initial_state};
use std::sync::OnceLock;

/// The sample covariance of n = 4000 DSN initial-condition draws, in the LVLH axes.
fn dsn_sample_covariance() -> &'static Matrix6<f64> {
    static COV: OnceLock<Matrix6<f64>> = OnceLock::new();
    COV.get_or_init(|| {
        let s = tests::baseline();
        let x0 = nominal_initial_state(&s);
        let l = lvlh_to_mci(&x0.r_mci, &x0.v_mci);
        let n = 4000;
        let mut cov = Matrix6::<f64>::zeros();
        for run in 0..n {
            let p = Plant::new(&s, 99, run, true);
            let dr = l.transpose() * (p.truth().r_mci - x0.r_mci);
            let dv = l.transpose() * (p.truth().v_mci - x0.v_mci);
            let d = Vector6::new(dr.x, dr.y, dr.z, dv.x, dv.y, dv.z);
            cov += d * d.transpose();
        }
        cov / n as f64
    })
}

/// The plant's DSN initial-condition draws have the specified variances. Sample variances of
/// n = 4000 draws: relative standard error √(2/n) = 2.2 %; 5σ = 11 %.
#[test]
fn dsn_initial_condition_draws_have_the_specified_variances() {
    let cov = dsn_sample_covariance();
    let expected = ErrorSpec::from_scenario(&tests::baseline()).dsn_covariance_lvlh();
    for i in 0..6 {
        let rel = cov[(i, i)] / expected[(i, i)] - 1.0;
        eprintln!("variance {i}: sample/expected − 1 = {rel:+.4}");
        assert!(rel.abs() < 0.11, "variance {i}: sample {} expected {}", cov[(i, i)], expected[(i, i)]);
    }
}

/// The plant's DSN initial-condition draws have the specified −0.9 position-velocity
/// correlations. Correlation coefficients of n = 4000 draws: standard error (1 − ρ²)/√n = 0.003
/// at ρ = −0.9; bound 0.02.
#[test]
fn dsn_initial_condition_draws_have_the_specified_correlations() {
    let cov = dsn_sample_covariance();
    for (i, j) in [(0, 5), (1, 4), (2, 3)] {
        let rho = cov[(i, j)] / (cov[(i, i)] * cov[(j, j)]).sqrt();
        eprintln!("correlation ({i},{j}) = {rho:.4}");
        assert!((rho + 0.9).abs() < 0.02, "correlation ({i},{j}) = {rho}");
    }
}

/// The filter's initial covariance is the DSN covariance the plant draws from, rotated to MCI.
#[test]
fn filter_initial_covariance_is_the_dsn_covariance() {
    let s = tests::baseline();
    let spec = ErrorSpec::from_scenario(&s);
    let x0 = nominal_initial_state(&s);
    let l = lvlh_to_mci(&x0.r_mci, &x0.v_mci);
    let expected = spec.dsn_covariance_lvlh();
    let x_est = harness::initial_estimate(&s);
    let p0 = fsw::partition::initial_covariance(&spec, &x_est);
    let mut t = Matrix6::<f64>::zeros();
    t.fixed_view_mut::<3, 3>(0, 0).copy_from(&l);
    t.fixed_view_mut::<3, 3>(3, 3).copy_from(&l);
    let p_lvlh = t.transpose() * p0.fixed_view::<6, 6>(idx::POS, idx::POS) * t;
    assert!((p_lvlh - expected).abs().max() < 1e-6 * expected.abs().max());
}

#[test]
fn parameter_draws_have_their_stationary_sigma() {
    let s = tests::baseline();
    let spec = ErrorSpec::from_scenario(&s);
    let n = 4000;
    let (mut acc_bias, mut gd, mut terrain) = (0.0, 0.0, 0.0);
    for run in 0..n {
        let p = Plant::new(&s, 7, run, true);
        let e = p.errors();
        acc_bias += e.accel.bias.value.x.powi(2);
        gd += e.g_d.value.y.powi(2);
        terrain += e.terrain.value.x.powi(2);
    }
    for (name, sum, sigma) in [
        ("accelerometer bias", acc_bias, spec.accel.bias.sigma),
        ("g_d", gd, spec.g_d.sigma),
        ("terrain", terrain, spec.terrain.sigma),
    ] {
        let rel = (sum / n as f64) / (sigma * sigma) - 1.0;
        // Same 11 % (5σ) bound as the DSN variances'.
        eprintln!("{name}: sample variance / σ² − 1 = {rel:+.4}");
        assert!(rel.abs() < 0.11, "{name}: sample variance off by {rel}");
    }
}
