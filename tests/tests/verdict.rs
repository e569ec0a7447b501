//! A run's verdict means what it says: a contact far from the site, too fast or tilted, a run
//! that never touches down, and a flight software that counted covariance faults all fail, each
//! naming the limit it broke; the baseline passes; and the scenario check refuses the noise values
//! the filter cannot carry.
//!
//! These runs fly scenarios built to break the flight software's invariants, so this test process
//! never turns the strict invariants on: a violated invariant is counted, as in the flight binary.

use harness::run::{RunSummary, run_dispersed};
use harness::verdict::{FailureKind, HEALTH_LIMITS, NO_TOUCHDOWN, TOUCHDOWN_LIMITS, VERDICT_EXIT};
use interfaces::scenario::Scenario;

fn fly(s: &Scenario, seed: u64) -> RunSummary {
    s.validate().expect("the scenario is accepted");
    run_dispersed(s, seed, 0, &mut |_| {}).expect("the run flies").summary
}

fn limits(sum: &RunSummary) -> Vec<&str> {
    sum.verdict.failures.iter().map(|f| f.limit.as_str()).collect()
}

#[test]
fn baseline_runs_pass_their_verdict() {
    for seed in [1, 2] {
        let sum = fly(&sim::scenario::baseline(), seed);
        assert!(sum.verdict.pass, "seed {seed}: {:?}", sum.verdict);
        assert_eq!(sum.verdict.exit_code, 0);
        // The contact the limits are judged on is measured: a finite tilt, well inside 6°.
        assert!(sum.touchdown_tilt_deg.is_finite() && sum.touchdown_tilt_deg < 1.0, "{}", sum.touchdown_tilt_deg);
    }
}

#[test]
fn a_contact_value_that_cannot_be_measured_fails() {
    let s = sim::scenario::baseline();
    let mut sum = fly(&s, 1);
    sum.touchdown_tilt_deg = f64::NAN;
    let v = harness::verdict::judge(&s, &sum);
    assert!(!v.pass);
    assert_eq!(v.failures.len(), 1, "{v:?}");
    assert_eq!(v.failures[0].limit, "verdict.max_tilt_deg");
}

#[test]
fn an_engine_scale_factor_of_100_percent_fails_on_the_contact() {
    let mut s = sim::scenario::baseline();
    s.actuators.main_engine.scale_ppm.sigma = 1e6;
    let sum = fly(&s, 1);
    assert!(!sum.verdict.pass);
    // The thrust is so far off that the IMU's specific force is refused as implausible for a
    // third of the flight (held, with the held-IMU noise): seed 1 then climbs away instead of
    // landing (before the held-IMU noise it crossed the site's plane 38,150 km away at
    // 5,741 m/s). Either way the verdict names what broke.
    if sum.landed {
        assert_eq!(sum.verdict.exit_code, VERDICT_EXIT | TOUCHDOWN_LIMITS, "{:?}", sum.verdict);
        assert!(limits(&sum).contains(&"verdict.max_miss_m"), "{:?}", sum.verdict);
    } else {
        assert_eq!(sum.verdict.exit_code, VERDICT_EXIT | NO_TOUCHDOWN, "{:?}", sum.verdict);
        assert!(limits(&sum).contains(&"time.max_flight_time_s"), "{:?}", sum.verdict);
    }
}

#[test]
fn a_vehicle_of_no_inertia_fails_on_the_contact() {
    let mut s = sim::scenario::baseline();
    s.vehicle.inertia_kg_m2 = [[1e-9, 0.0, 0.0], [0.0, 1e-9, 0.0], [0.0, 0.0, 1e-9]];
    let sum = fly(&s, 1);
    assert!(!sum.verdict.pass);
    assert_ne!(sum.verdict.exit_code & TOUCHDOWN_LIMITS, 0, "{:?}", sum.verdict);
    assert!(limits(&sum).contains(&"verdict.max_miss_m"), "{:?}", sum.verdict);
}

#[test]
fn gates_that_refuse_most_measurements_fail_on_the_contact() {
    let mut s = sim::scenario::baseline();
    let n = &mut s.navigation;
    [n.gate_star_tracker, n.gate_altimeter, n.gate_trn, n.gate_velocimeter] = [1.0; 4];
    let sum = fly(&s, 1);
    assert!(!sum.verdict.pass);
    assert_ne!(sum.verdict.exit_code & TOUCHDOWN_LIMITS, 0, "{:?}", sum.verdict);
    assert!(limits(&sum).contains(&"verdict.max_miss_m"), "{:?}", sum.verdict);
}

#[test]
fn covariance_faults_fail_the_run_even_when_it_lands_well() {
    // A star-tracker alignment σ of 1e12 arcsec (the largest the check accepts) next to the
    // other attitude states' variances leaves a covariance the invariant check refuses at many
    // frames; the other sensors still bring the vehicle down near the site.
    let mut s = sim::scenario::baseline();
    s.sensors.star_tracker.alignment_arcsec.sigma = 1e12;
    let sum = fly(&s, 1);
    assert!(sum.frame_health[2] > 0, "covariance faults were counted");
    let health: Vec<_> = sum.verdict.failures.iter().filter(|f| f.kind == FailureKind::Health).collect();
    assert_eq!(health.len(), 1, "{:?}", sum.verdict);
    assert_eq!(health[0].limit, "verdict.max_covariance_faults");
    assert_eq!(health[0].value, f64::from(sum.frame_health[2]));
    assert_ne!(sum.verdict.exit_code & HEALTH_LIMITS, 0);
}

#[test]
fn a_run_that_never_reaches_pdi_names_the_flight_time_limit_and_the_trigger() {
    let mut s = sim::scenario::baseline();
    s.time.max_flight_time_s = 2000.0;
    s.pdi.time_s = 1000.0;
    let sum = fly(&s, 1);
    assert!(!sum.landed);
    assert_eq!(sum.end, "frame_limit");
    assert_eq!(sum.verdict.exit_code, VERDICT_EXIT | NO_TOUCHDOWN, "{:?}", sum.verdict);
    let f = &sum.verdict.failures[0];
    assert_eq!(f.limit, "time.max_flight_time_s");
    assert!(f.text.contains("PDI never triggered") && f.text.contains("pdi.range_km = 500"), "{}", f.text);
    // A SIL run stopped on purpose by `--frames` is judged on its health alone.
    assert_eq!(sum.verdict.exit_code_of(HEALTH_LIMITS), 0);
}

/// The measurement-noise fields, with a setter for each.
type NoiseField = (&'static str, fn(&mut Scenario, f64));

const NOISES: [NoiseField; 6] = [
    ("sensors.star_tracker.noise_arcsec", |s, v| s.sensors.star_tracker.noise_arcsec = v),
    ("sensors.altimeter.noise_above_20km_m", |s, v| s.sensors.altimeter.noise_above_20km_m = v),
    ("sensors.altimeter.noise_2_to_20km_m", |s, v| s.sensors.altimeter.noise_2_to_20km_m = v),
    ("sensors.altimeter.noise_below_2km_m", |s, v| s.sensors.altimeter.noise_below_2km_m = v),
    ("sensors.trn.noise_m", |s, v| s.sensors.trn.noise_m = v),
    ("sensors.velocimeter.noise_mm_s", |s, v| s.sensors.velocimeter.noise_mm_s = v),
];

#[test]
fn a_noise_free_measurement_is_refused_naming_its_field() {
    for (field, set) in NOISES {
        let mut s = sim::scenario::baseline();
        set(&mut s, 0.0);
        let e = s.validate().expect_err(field);
        assert_eq!(e.field, field);
    }
}

#[test]
fn measurement_noise_at_the_floors_keeps_the_covariance_healthy() {
    // Every measurement at its floor at once: no covariance fault, the run passes.
    let mut s = sim::scenario::baseline();
    for (_, set) in NOISES {
        set(&mut s, 1e-3);
    }
    for seed in [1, 2] {
        let sum = fly(&s, seed);
        assert_eq!(sum.frame_health[2], 0, "seed {seed}");
        assert!(sum.verdict.pass, "seed {seed}: {:?}", sum.verdict);
    }
}

#[test]
fn measurement_noise_far_below_the_floor_breaks_the_covariance() {
    // Why the floor exists: the altimeter above 20 km at 1e-6 m (3 orders below the floor)
    // leaves a covariance that fails its positive-definiteness check. The check is bypassed here
    // (the field is set after validation, as no file can).
    let mut s = sim::scenario::baseline();
    s.sensors.altimeter.noise_above_20km_m = 1e-6;
    let sum = run_dispersed(&s, 1, 0, &mut |_| {}).expect("the run flies").summary;
    assert!(sum.frame_health[2] > 0, "expected covariance faults at 1e-6 m");
    assert!(!sum.verdict.pass);
    assert!(limits(&sum).contains(&"verdict.max_covariance_faults"), "{:?}", sum.verdict);
}

#[test]
fn sigmas_whose_squares_would_overflow_are_refused() {
    let mut s = sim::scenario::baseline();
    s.sensors.gyro.scale_ppm.sigma = 1e300;
    assert_eq!(s.validate().unwrap_err().field, "sensors.gyro.scale_ppm.sigma");
    let mut s = sim::scenario::baseline();
    s.initial_conditions.dsn.downrange_m = 1e13;
    assert_eq!(s.validate().unwrap_err().field, "initial_conditions.dsn.downrange_m");
    let mut s = sim::scenario::baseline();
    s.actuators.torquer.bias_un_m.tau_s = 1e-9;
    assert_eq!(s.validate().unwrap_err().field, "actuators.torquer.bias_un_m.tau_s");
}
