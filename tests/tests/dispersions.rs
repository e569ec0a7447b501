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

/// The HDA imager's error parameters (drawn from a stream of their own) have the σ the filter
/// starts its states with: the same 11 % (5σ) bound on n = 4000 draws, on each of the nine.
#[test]
fn hda_parameter_draws_have_the_filters_initial_sigma() {
    let s = tests::baseline_with_hda();
    let spec = ErrorSpec::from_scenario(&s);
    let p0 = fsw::partition::initial_covariance(&spec, &harness::initial_estimate(&s));
    let n = 4000;
    let mut sum = [0.0; 9];
    for run in 0..n {
        let h = Plant::new(&s, 13, run, true).errors().hda.params();
        for k in 0..3 {
            sum[k] += h.scale[k].powi(2);
            sum[3 + k] += h.misalignment[k].powi(2);
            sum[6 + k] += h.bias[k].powi(2);
        }
    }
    for (k, total) in sum.iter().enumerate() {
        let rel = (total / n as f64) / p0[(idx::HDA + k, idx::HDA + k)] - 1.0;
        eprintln!("HDA parameter {k}: sample variance / P0 − 1 = {rel:+.4}");
        assert!(rel.abs() < 0.11, "HDA parameter {k}: sample variance off by {rel}");
    }
    // And they are the Table 7.4 values: 300 PPM, 0.5/√3 mrad, 1/√6 m at 3σ.
    let third = |x: f64| x / 3.0;
    for (k, sigma) in [(0, third(300e-6)), (3, third(0.5e-3 / 3f64.sqrt())), (6, third(1.0 / 6f64.sqrt()))] {
        assert!((p0[(idx::HDA + k, idx::HDA + k)].sqrt() / sigma - 1.0).abs() < 1e-12);
    }
}

/// Fitting the imager changes no other source's numbers: its parameters and noise draw from
/// streams of their own, so the same seed and run start from the same truth and errors.
#[test]
fn fitting_the_hda_leaves_every_other_draw_as_it_was() {
    let (a, b) = (Plant::new(&tests::baseline(), 5, 3, true), Plant::new(&tests::baseline_with_hda(), 5, 3, true));
    assert_eq!(a.truth(), b.truth());
    let (ea, eb) = (a.errors(), b.errors());
    assert_eq!(interfaces::errmodel::ErrorParams::ZERO, ea.hda.params());
    assert_ne!(ea.hda.params(), eb.hda.params());
    assert_eq!(ea.gyro, eb.gyro);
    assert_eq!(ea.accel, eb.accel);
    assert_eq!(ea.trn, eb.trn);
    assert_eq!(ea.velocimeter, eb.velocimeter);
    assert_eq!(ea.map_far, eb.map_far);
    assert_eq!(ea.g_d, eb.g_d);
}

/// The plant's far-map error at the start (what its TRN sees beyond the switch range) is drawn
/// from the covariance the filter starts its map states with: horizontal/vertical in the site's
/// local axes. Sample covariance of n = 4000 draws in those axes: the variances to 11 % (5σ of
/// the relative standard error √(2/n) = 2.2 %), the correlations to 0.08 (5σ of 1/√n = 0.016).
#[test]
fn map_error_draws_have_the_filters_initial_covariance() {
    let s = tests::baseline();
    let spec = ErrorSpec::from_scenario(&s);
    let p0 = fsw::partition::initial_covariance(&spec, &harness::initial_estimate(&s));
    let c_map = p0.fixed_view::<3, 3>(idx::MAP, idx::MAP).into_owned();
    let n = 4000;
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    let mut axes = nalgebra::Matrix3::<f64>::identity();
    for run in 0..n {
        let p = Plant::new(&s, 11, run, true);
        assert!(!p.near_map(), "the run starts beyond the near map's range");
        let m = p.map_error_mci();
        cov += m * m.transpose();
        axes = p.map_axes();
    }
    let cov = cov / n as f64;
    // Both in the local axes of the (last run's) site: east, north, up.
    let (sample, expected) = (axes.transpose() * cov * axes, axes.transpose() * c_map * axes);
    for i in 0..3 {
        let rel = sample[(i, i)] / expected[(i, i)] - 1.0;
        eprintln!("map error variance {i}: sample/expected − 1 = {rel:+.4}");
        assert!(rel.abs() < 0.11, "map error variance {i}: sample {} expected {}", sample[(i, i)], expected[(i, i)]);
        for j in 0..i {
            let rho = sample[(i, j)] / (sample[(i, i)] * sample[(j, j)]).sqrt();
            let rho_expected = expected[(i, j)] / (expected[(i, i)] * expected[(j, j)]).sqrt();
            assert!((rho - rho_expected).abs() < 0.08, "map error correlation ({i},{j}) {rho} vs {rho_expected}");
        }
    }
    // The filter's local axes are the nominal site's, the plant's the dispersed site's (tens of
    // metres apart on a 1737 km sphere: 1e-5 rad), which mixes 1e-10 of the horizontal variance
    // into the vertical: 1e-6 relative.
    let (h, v) = (expected[(0, 0)].sqrt(), expected[(2, 2)].sqrt());
    eprintln!("filter's map σ in the plant's axes: horizontal {h} m, vertical {v} m");
    assert!((h / spec.map_far_m[0] - 1.0).abs() < 1e-6 && (v / spec.map_far_m[1] - 1.0).abs() < 1e-6);
}

/// The plant's map error is a Markov process in surface distance: stepped over a surface distance
/// D in steps of any time, its variance stays the stationary σ² and its correlation with the start
/// is exp(−D / d_corr), the correlation distance of the scenario. n = 4000 runs, D = d_corr:
/// the variances to 11 % as above, the correlation exp(−1) = 0.368 to 0.08 (5σ of its standard
/// error (1 − ρ²)/√n = 0.014); and the time spent does not matter (the same steps over ten times
/// the time give the same values bit for bit).
#[test]
fn map_error_decorrelates_over_surface_distance() {
    let s = tests::baseline();
    let spec = ErrorSpec::from_scenario(&s);
    let d_corr = match spec.map_corr {
        interfaces::errspec::Corr::Distance(d) => d,
        other => panic!("the map error is distance-correlated, not {other:?}"),
    };
    assert_eq!(d_corr, s.environment.map_error.correlation_distance_km * 1e3);
    let n = 4000;
    let steps = 20;
    let (mut v0, mut v1, mut c) =
        (nalgebra::Vector3::<f64>::zeros(), nalgebra::Vector3::<f64>::zeros(), nalgebra::Vector3::<f64>::zeros());
    for run in 0..n {
        let e = *Plant::new(&s, 12, run, true).errors();
        let (mut a, mut b) = (e.map_far, e.map_far);
        let mut rng_a = sim::random::Stream::new(12, run, sim::random::StreamId::Map);
        let mut rng_b = rng_a.clone();
        for _ in 0..steps {
            a.step(1.0, d_corr / steps as f64, &mut rng_a);
            b.step(10.0, d_corr / steps as f64, &mut rng_b);
        }
        assert_eq!(a.value, b.value, "time does not decorrelate the map error");
        v0 += e.map_far.value.component_mul(&e.map_far.value);
        v1 += a.value.component_mul(&a.value);
        c += e.map_far.value.component_mul(&a.value);
    }
    let sigma2 = e_sigma2(&spec);
    for i in 0..3 {
        let (v0, v1, c) = (v0[i] / n as f64, v1[i] / n as f64, c[i] / n as f64);
        let rho = c / (v0 * v1).sqrt();
        eprintln!(
            "map error axis {i}: variance start/σ² {:.4}, after D {:.4}; correlation {rho:.4}",
            v0 / sigma2[i],
            v1 / sigma2[i]
        );
        assert!((v0 / sigma2[i] - 1.0).abs() < 0.11 && (v1 / sigma2[i] - 1.0).abs() < 0.11);
        assert!((rho - (-1.0f64).exp()).abs() < 0.08, "axis {i}: correlation {rho}");
    }
}

/// The far map's stationary variances in its local axes (east, north, up).
fn e_sigma2(spec: &ErrorSpec) -> [f64; 3] {
    let [h, v] = spec.map_far_m;
    [h * h, h * h, v * v]
}
