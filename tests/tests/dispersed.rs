//! Dispersed closed-loop runs: the flight software navigating on its own filter with every error
//! source of the thesis on. Touchdown limits from the issue "Sensors, error processes and the
//! onboard navigation filter": within 50 m of the site, vertical speed 1 ± 0.3 m/s, horizontal
//! speed below 0.5 m/s; no non-finite value; the covariance checks (symmetric, finite, positive
//! definite; run after every propagation and update, and with `strict-invariants` panicking on a
//! violation) never fail.

use harness::run::{RunResult, run_dispersed};
use interfaces::Vec3;
use interfaces::msgs::{Sensor, SensorFrame};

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

#[test]
fn nan_gyro_sample_is_rejected_and_bridged() {
    let s = tests::baseline();
    let mut done = false;
    let r = run_dispersed(&s, 5, 0, &mut |f: &mut SensorFrame| {
        if !done && f.time.as_secs_f64() >= 3430.0 && f.imu.is_present() {
            f.imu.value.delta_theta_body_rad[1] = f64::NAN;
            done = true;
        }
    })
    .unwrap();
    assert!(done);
    assert_eq!(counters(&r, Sensor::Imu).rejected_invalid, 1);
    check_landing(&r, 50.0);
}

/// Every altimeter sample the plant delivers is accounted for: used, refused (and why), or not
/// used because its model was ambiguous (near the range where the altimeter's terrain switches
/// to the site's). The last happens on every baseline descent, for a few samples.
#[test]
fn every_altimeter_sample_is_used_refused_or_counted_as_ambiguous() {
    let s = tests::baseline();
    let mut delivered = 0u32;
    let r = run_dispersed(&s, 8, 0, &mut |f: &mut SensorFrame| {
        if f.altimeter_m.is_present() {
            delivered += 1;
        }
    })
    .unwrap();
    let c = counters(&r, Sensor::Altimeter);
    let accounted = c.accepted + c.rejected_invalid + c.rejected_time + c.rejected_gate + c.unused_ambiguous;
    assert_eq!(accounted, delivered, "{c:?}");
    assert!((1..=20).contains(&c.unused_ambiguous), "{c:?}");
    check_landing(&r, 50.0);
}

#[test]
fn fifty_sigma_altimeter_outlier_is_gated() {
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
    assert!(done);
    let c = counters(&r, Sensor::Altimeter);
    assert_eq!(c.rejected_gate, 1, "{c:?}");
    check_landing(&r, 50.0);
}

#[test]
fn repeated_timestamp_is_refused_and_the_gap_bridged() {
    let s = tests::baseline();
    let mut prev = None;
    let mut done = false;
    let r = run_dispersed(&s, 7, 0, &mut |f: &mut SensorFrame| {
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
    assert!(done);
    assert_eq!(r.summary.frame_health[0], 1, "refused frames");
    assert_eq!(r.summary.frame_health[1], 1, "the next frame bridges a one-frame gap");
    check_landing(&r, 50.0);
}

#[test]
fn sixty_second_trn_dropout_is_counted_and_the_run_lands() {
    // Without TRN the site-relative downrange knowledge is the DSN's and the map tie's, so the
    // miss distance is not held to 50 m here; the touchdown velocities are.
    let s = tests::baseline();
    let mut dropped = 0;
    let r = run_dispersed(&s, 8, 0, &mut |f: &mut SensorFrame| {
        let t = f.time.as_secs_f64();
        if (3750.0..3810.0).contains(&t) && f.trn_body_m.is_present() {
            f.trn_body_m.present = interfaces::msgs::ABSENT;
            dropped += 1;
        }
    })
    .unwrap();
    assert!(dropped >= 1, "the dropout removed no TRN sample");
    let c = counters(&r, Sensor::Trn);
    assert_eq!(c.accepted, 0, "{c:?}");
    assert!(c.silences >= 1, "TRN silence not detected: {c:?}");
    check_landing(&r, 5_000.0);
}

#[test]
fn missing_imu_sample_and_stale_or_repeated_aiding_samples_are_counted() {
    // An IMU sample that never arrives is bridged on the last good one; a star-tracker sample
    // whose time repeats the previous one, and an altimeter sample older than the frame, are
    // refused on time; a non-finite TRN sample is refused as invalid. The run still lands.
    let s = tests::baseline();
    let (mut imu_dropped, mut st_repeated, mut alt_stale, mut trn_nan) = (false, false, false, false);
    let mut last_st = None;
    let r = run_dispersed(&s, 9, 0, &mut |f: &mut SensorFrame| {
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
    assert!(imu_dropped && st_repeated && alt_stale && trn_nan);
    assert_eq!(counters(&r, Sensor::Imu).silences, 1);
    assert_eq!(counters(&r, Sensor::StarTracker).rejected_time, 1);
    assert_eq!(counters(&r, Sensor::Altimeter).rejected_time, 1);
    assert_eq!(counters(&r, Sensor::Trn).rejected_invalid, 1);
    check_landing(&r, 50.0);
}

#[test]
fn a_forty_second_gap_is_bridged_in_bounded_steps_and_the_estimate_stays_on_time() {
    // Nominal plant (no errors), so the only navigation error is what the bridging makes. 40 s is
    // twice MAX_GAP_FRAMES: the filter propagates the whole gap in 1000 longer steps on the last
    // IMU sample (the coast: no thrust, a steady turn at the orbit rate).
    let s = tests::baseline();
    let mut part = Box::new(harness::flight_software(&s).unwrap());
    let mut plant = harness::run::PlantLoop::noise_free(&s);
    let mut last = None;
    for k in 0..(100 * 50 + 2000) {
        let (sf, truth) = plant.next_frame().expect("within the flight");
        // Frames 5,000 to 6,999 never reach the flight software; the plant holds its last command.
        if !(5_000..7_000).contains(&k) {
            last = Some(part.step(&sf));
        }
        let out = last.expect("frame 0 is delivered");
        assert!(plant.apply(&truth, &out.cmd, &out.telemetry).is_none(), "the coast ended");
    }
    let (sf, truth) = plant.next_frame().expect("within the flight");
    let out = part.step(&sf);
    assert_eq!(out.telemetry.frames_missed, 2000, "the 2000 frames not delivered");
    let err = (Vec3::from(out.telemetry.nav.r_mci_m) - truth.x.r_mci).norm();
    // 40 s of coast at 1.6 km/s: an estimate left 20 s behind would be ~32 km off.
    assert!(err < 5.0, "position error after the gap: {err} m");
    assert_eq!(out.telemetry.covariance_faults, 0);
}
