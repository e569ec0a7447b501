//! Dispersed closed-loop runs: the flight software navigating on its own filter with every error
//! source of the thesis on. Touchdown limits from the issue "Sensors, error processes and the
//! onboard navigation filter": within 50 m of the site, vertical speed 1 ± 0.3 m/s, horizontal
//! speed below 0.5 m/s; no non-finite value; the covariance checks (symmetric, finite, positive
//! definite; run after every propagation and update, and with the tests' strict invariants panicking on a
//! violation) never fail.
//!
//! Each fault-injection run is flown once per test binary (a `OnceLock` helper beside its tests):
//! one test checks that the fault is counted where it should be, another that the run still lands.

use harness::run::{RunResult, run_dispersed};
use interfaces::Vec3;
use interfaces::msgs::{Sensor, SensorFrame};
use std::sync::OnceLock;

fn check_landing(r: &RunResult, miss_limit_m: f64) {
    let s = &r.summary;
    println!(
        "seed {} run {}: miss {:.2} m, v = [{:.3}, {:.3}, {:.3}] m/s, nav rel. pos error {:?}, dV {:.1}",
        s.seed,
        s.run,
        s.touchdown_miss_m,
        s.touchdown_velocity_lf_m_s[0],
        s.touchdown_velocity_lf_m_s[1],
        s.touchdown_velocity_lf_m_s[2],
        s.nav_error_relative_position_lf_m,
        s.dv_true_m_s
    );
    assert!(s.landed, "did not land");
    assert!(s.all_finite, "a non-finite value appeared");
    assert_eq!(s.frame_health[2], 0, "covariance invariant violations");
    assert!(s.touchdown_miss_m < miss_limit_m, "miss {}", s.touchdown_miss_m);
    assert!((-s.touchdown_velocity_lf_m_s[2] - 1.0).abs() <= 0.3, "vertical speed {}", s.touchdown_velocity_lf_m_s[2]);
    assert!(s.touchdown_horizontal_speed_m_s < 0.5, "horizontal speed {}", s.touchdown_horizontal_speed_m_s);
}

fn seeds(range: std::ops::Range<u64>) {
    let s = tests::baseline();
    for seed in range {
        let r = run_dispersed(&s, seed, 0, &mut |_| {}).unwrap();
        check_landing(&r, 50.0);
        assert_eq!(r.summary.frame_health, [0, 0, 0, 0], "frame health {:?}", r.summary.frame_health);
    }
}

#[test]
fn twenty_seeds_land_part_1() {
    seeds(1..11);
}

#[test]
fn twenty_seeds_land_part_2() {
    seeds(11..21);
}

#[test]
fn same_seed_reproduces_the_run_bit_for_bit() {
    let s = tests::baseline();
    let a = run_dispersed(&s, 42, 3, &mut |_| {}).unwrap();
    let b = run_dispersed(&s, 42, 3, &mut |_| {}).unwrap();
    assert_eq!(a.summary, b.summary);
    assert_eq!(a.frames, b.frames);
    assert_eq!(a.trajectory_digest, b.trajectory_digest, "same seed, different trajectory");
    assert_eq!(a.commands_digest, b.commands_digest, "same seed, different commands");
    assert_eq!(a.final_truth, b.final_truth);
    let c = run_dispersed(&s, 42, 4, &mut |_| {}).unwrap();
    assert_ne!(
        a.summary.touchdown_position_lf_m, c.summary.touchdown_position_lf_m,
        "different runs drew the same numbers"
    );
}

fn counters(r: &RunResult, s: Sensor) -> interfaces::msgs::SensorCounters {
    r.last_telemetry.counters[s as usize]
}

/// Seed 5: the first IMU sample at or after 3,430 s has a NaN rate increment.
fn nan_gyro_run() -> &'static (bool, RunResult) {
    static RUN: OnceLock<(bool, RunResult)> = OnceLock::new();
    RUN.get_or_init(|| {
        let mut done = false;
        let r = run_dispersed(&tests::baseline(), 5, 0, &mut |f: &mut SensorFrame| {
            if !done && f.time.as_secs_f64() >= 3430.0 && f.imu.is_present() {
                f.imu.value.delta_theta_body_rad[1] = f64::NAN;
                done = true;
            }
        })
        .unwrap();
        (done, r)
    })
}

#[test]
fn a_nan_gyro_sample_is_rejected() {
    let (done, r) = nan_gyro_run();
    assert!(done);
    assert_eq!(counters(r, Sensor::Imu).rejected_invalid, 1);
}

/// The rejected sample is bridged: the run lands within the limits.
#[test]
fn a_run_with_a_nan_gyro_sample_is_bridged_and_lands() {
    check_landing(&nan_gyro_run().1, 50.0);
}

/// Seed 8, counting the altimeter samples the plant delivers.
fn altimeter_counted_run() -> &'static (u32, RunResult) {
    static RUN: OnceLock<(u32, RunResult)> = OnceLock::new();
    RUN.get_or_init(|| {
        let mut delivered = 0u32;
        let r = run_dispersed(&tests::baseline(), 8, 0, &mut |f: &mut SensorFrame| {
            if f.altimeter_m.is_present() {
                delivered += 1;
            }
        })
        .unwrap();
        (delivered, r)
    })
}

/// Every altimeter sample the plant delivers is accounted for: used, refused (and why), or not
/// used because its model was ambiguous (near the range where the altimeter's terrain switches
/// to the site's).
#[test]
fn every_altimeter_sample_is_used_refused_or_counted_as_ambiguous() {
    let (delivered, r) = altimeter_counted_run();
    let c = counters(r, Sensor::Altimeter);
    let accounted = c.accepted + c.rejected_invalid + c.rejected_time + c.rejected_gate + c.unused_ambiguous;
    eprintln!("{delivered} altimeter samples delivered: {c:?}");
    assert_eq!(accounted, *delivered, "{c:?}");
}

/// An altimeter sample's model is ambiguous on every baseline descent, for a few samples (1 to
/// 20).
#[test]
fn a_few_altimeter_samples_are_ambiguous_on_every_descent() {
    let c = counters(&altimeter_counted_run().1, Sensor::Altimeter);
    eprintln!("ambiguous altimeter samples: {}", c.unused_ambiguous);
    assert!((1..=20).contains(&c.unused_ambiguous), "{c:?}");
}

/// Seed 6: the first altimeter sample at or after 3,500 s is 50σ off.
fn altimeter_outlier_run() -> &'static (bool, RunResult) {
    static RUN: OnceLock<(bool, RunResult)> = OnceLock::new();
    RUN.get_or_init(|| {
        let s = tests::baseline();
        let spec = interfaces::errspec::ErrorSpec::from_scenario(&s);
        let mut done = false;
        let r = run_dispersed(&s, 6, 0, &mut |f: &mut SensorFrame| {
            if !done && f.time.as_secs_f64() >= 3500.0 && f.altimeter_m.is_present() {
                f.altimeter_m.value += 50.0 * spec.altimeter_noise_m(f.altimeter_m.value);
                done = true;
            }
        })
        .unwrap();
        (done, r)
    })
}

#[test]
fn fifty_sigma_altimeter_outlier_is_gated() {
    let (done, r) = altimeter_outlier_run();
    assert!(done);
    let c = counters(r, Sensor::Altimeter);
    assert_eq!(c.rejected_gate, 1, "{c:?}");
}

#[test]
fn a_run_with_a_gated_altimeter_outlier_lands() {
    check_landing(&altimeter_outlier_run().1, 50.0);
}

/// Seed 7: the first frame at or after 3,600 s repeats the previous frame's time.
fn repeated_timestamp_run() -> &'static (bool, RunResult) {
    static RUN: OnceLock<(bool, RunResult)> = OnceLock::new();
    RUN.get_or_init(|| {
        let mut prev = None;
        let mut done = false;
        let r = run_dispersed(&tests::baseline(), 7, 0, &mut |f: &mut SensorFrame| {
            if !done
                && f.time.as_secs_f64() >= 3600.0
                && let Some(p) = prev
            {
                f.time = p;
                done = true;
            }
            prev = Some(f.time);
        })
        .unwrap();
        (done, r)
    })
}

#[test]
fn repeated_timestamp_is_refused_and_the_gap_bridged() {
    let (done, r) = repeated_timestamp_run();
    assert!(done);
    assert_eq!(r.summary.frame_health[0], 1, "refused frames");
    assert_eq!(r.summary.frame_health[1], 1, "the next frame bridges a one-frame gap");
}

#[test]
fn a_run_with_a_repeated_timestamp_lands() {
    check_landing(&repeated_timestamp_run().1, 50.0);
}

/// Seed 8: no TRN sample from 3,750 s to 3,810 s; how many were removed.
fn trn_dropout_run() -> &'static (u32, RunResult) {
    static RUN: OnceLock<(u32, RunResult)> = OnceLock::new();
    RUN.get_or_init(|| {
        let mut dropped = 0;
        let r = run_dispersed(&tests::baseline(), 8, 0, &mut |f: &mut SensorFrame| {
            let t = f.time.as_secs_f64();
            if (3750.0..3810.0).contains(&t) && f.trn_body_m.is_present() {
                f.trn_body_m.present = interfaces::msgs::ABSENT;
                dropped += 1;
            }
        })
        .unwrap();
        (dropped, r)
    })
}

#[test]
fn sixty_second_trn_dropout_is_counted() {
    let (dropped, r) = trn_dropout_run();
    assert!(*dropped >= 1, "the dropout removed no TRN sample");
    let c = counters(r, Sensor::Trn);
    assert_eq!(c.accepted, 0, "{c:?}");
    assert!(c.silences >= 1, "TRN silence not detected: {c:?}");
}

/// Without TRN the site-relative downrange knowledge is the DSN's and the map tie's, so the miss
/// distance is not held to 50 m here; the touchdown velocities are.
#[test]
fn a_run_with_a_sixty_second_trn_dropout_lands() {
    check_landing(&trn_dropout_run().1, 5_000.0);
}

/// Seed 9: an IMU sample that never arrives (the first at or after 3,450 s), a star-tracker sample
/// whose time repeats the previous one (at or after 3,500 s), an altimeter sample older than the
/// frame (at or after 3,550 s) and a non-finite TRN sample (the first). Whether each was injected.
struct MissingStaleRepeated {
    imu_dropped: bool,
    st_repeated: bool,
    alt_stale: bool,
    trn_nan: bool,
    r: RunResult,
}

fn missing_stale_repeated_run() -> &'static MissingStaleRepeated {
    static RUN: OnceLock<MissingStaleRepeated> = OnceLock::new();
    RUN.get_or_init(|| {
        let (mut imu_dropped, mut st_repeated, mut alt_stale, mut trn_nan) = (false, false, false, false);
        let mut last_st = None;
        let r = run_dispersed(&tests::baseline(), 9, 0, &mut |f: &mut SensorFrame| {
            let t = f.time.as_secs_f64();
            if !imu_dropped && t >= 3450.0 && f.imu.is_present() {
                f.imu.present = interfaces::msgs::ABSENT;
                imu_dropped = true;
            }
            if f.star_tracker.is_present() {
                if !st_repeated && t >= 3500.0 {
                    if let Some(prev) = last_st {
                        f.star_tracker.time = prev;
                        st_repeated = true;
                    }
                } else {
                    last_st = Some(f.star_tracker.time);
                }
            }
            if !alt_stale && t >= 3550.0 && f.altimeter_m.is_present() {
                f.altimeter_m.time = interfaces::conventions::TimeNs(f.time.0 - 3 * 20_000_000);
                alt_stale = true;
            }
            if !trn_nan && f.trn_body_m.is_present() {
                f.trn_body_m.value[0] = f64::INFINITY;
                trn_nan = true;
            }
        })
        .unwrap();
        MissingStaleRepeated { imu_dropped, st_repeated, alt_stale, trn_nan, r }
    })
}

/// An IMU sample that never arrives is bridged on the last good one, and counted as a silence.
#[test]
fn a_missing_imu_sample_is_counted() {
    let m = missing_stale_repeated_run();
    assert!(m.imu_dropped);
    assert_eq!(counters(&m.r, Sensor::Imu).silences, 1);
}

/// A star-tracker sample whose time repeats the previous one is refused on time.
#[test]
fn a_repeated_star_tracker_sample_is_refused_on_time() {
    let m = missing_stale_repeated_run();
    assert!(m.st_repeated);
    assert_eq!(counters(&m.r, Sensor::StarTracker).rejected_time, 1);
}

/// An altimeter sample older than the frame is refused on time.
#[test]
fn a_stale_altimeter_sample_is_refused_on_time() {
    let m = missing_stale_repeated_run();
    assert!(m.alt_stale);
    assert_eq!(counters(&m.r, Sensor::Altimeter).rejected_time, 1);
}

/// A non-finite TRN sample is refused as invalid.
#[test]
fn a_non_finite_trn_sample_is_refused_as_invalid() {
    let m = missing_stale_repeated_run();
    assert!(m.trn_nan);
    assert_eq!(counters(&m.r, Sensor::Trn).rejected_invalid, 1);
}

/// With a missing IMU sample and stale, repeated and non-finite aiding samples the run still
/// lands.
#[test]
fn a_run_with_missing_stale_and_repeated_samples_lands() {
    check_landing(&missing_stale_repeated_run().r, 50.0);
}

/// A forty-second gap on the nominal plant (no errors), so the only navigation error is what the
/// bridging makes: frames 5,000 to 6,999 never reach the flight software (the plant holds its last
/// command); the flight software's output on the frame after the gap, and the truth then. 40 s is
/// twice MAX_GAP_FRAMES: the filter propagates the whole gap in 1000 longer steps on the last IMU
/// sample (the coast: no thrust, a steady turn at the orbit rate).
fn forty_second_gap() -> &'static (fsw::partition::FrameOutput, harness::run::FrameTruth) {
    static RUN: OnceLock<(fsw::partition::FrameOutput, harness::run::FrameTruth)> = OnceLock::new();
    RUN.get_or_init(|| {
        let s = tests::baseline();
        let mut part = Box::new(harness::flight_software(&s).unwrap());
        let mut plant = harness::run::PlantLoop::noise_free(&s);
        let mut last = None;
        for k in 0..(100 * 50 + 2000) {
            let (sf, truth) = plant.next_frame().expect("within the flight");
            if !(5_000..7_000).contains(&k) {
                last = Some(part.step(&sf));
            }
            let out = last.expect("frame 0 is delivered");
            assert!(plant.apply(&truth, &out.cmd, &out.telemetry).is_none(), "the coast ended");
        }
        let (sf, truth) = plant.next_frame().expect("within the flight");
        (part.step(&sf), truth)
    })
}

#[test]
fn a_forty_second_gap_is_counted_as_missed_frames() {
    assert_eq!(forty_second_gap().0.telemetry.frames_missed, 2000, "the 2000 frames not delivered");
}

/// After the gap the estimate is on time: 40 s of coast at 1.6 km/s, so an estimate left 20 s
/// behind would be ~32 km off; bound 5 m.
#[test]
fn the_estimate_stays_on_time_across_a_forty_second_gap() {
    let (out, truth) = forty_second_gap();
    let err = (Vec3::from(out.telemetry.nav.r_mci_m) - truth.x.r_mci).norm();
    eprintln!("position error after the gap: {err:.4} m");
    assert!(err < 5.0, "position error after the gap: {err} m");
}

#[test]
fn a_forty_second_gap_is_bridged_without_a_covariance_fault() {
    assert_eq!(forty_second_gap().0.telemetry.covariance_faults, 0);
}
