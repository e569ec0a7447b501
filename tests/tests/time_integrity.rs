//! The partition's clock against bad frame times (`fsw::clock`): one future-dated frame costs one
//! frame, in the coast and in powered flight; an absurd time is refused without an overflow (CI
//! also runs this file in an overflow-checked build); a frame source whose clock really moved is
//! followed after the re-synchronisation frames. Each run lands within the limits of the
//! dispersed runs (`tests/tests/dispersed.rs`: 50 m, 1 ± 0.3 m/s vertical, under 0.5 m/s
//! horizontal) and as close to its unfaulted twin as one lost frame allows.

use fsw::partition::RESYNC_FRAMES;
use harness::run::{RunSummary, run_dispersed};
use interfaces::conventions::TimeNs;
use interfaces::msgs::SensorFrame;

const SEED: u64 = 4;

fn landed_within_limits(s: &RunSummary) {
    assert!(s.landed, "did not land");
    assert!(s.all_finite, "a non-finite value appeared");
    assert_eq!(s.frame_health[2], 0, "covariance invariant violations");
    assert!(s.touchdown_miss_m < 50.0, "miss {}", s.touchdown_miss_m);
    assert!((-s.touchdown_velocity_lf_m_s[2] - 1.0).abs() <= 0.3, "vertical speed {}", s.touchdown_velocity_lf_m_s[2]);
    assert!(s.touchdown_horizontal_speed_m_s < 0.5, "horizontal speed {}", s.touchdown_horizontal_speed_m_s);
}

/// The run of `SEED` with `bad` applied to the time of frame `k` (its index unchanged).
fn with_frame_time(k: u64, bad: impl Fn(TimeNs) -> TimeNs) -> RunSummary {
    let s = tests::baseline();
    let mut inject = |f: &mut SensorFrame| {
        if f.frame == k {
            f.time = bad(f.time);
        }
    };
    run_dispersed(&s, SEED, 0, &mut inject).unwrap().summary
}

fn unfaulted() -> RunSummary {
    run_dispersed(&tests::baseline(), SEED, 0, &mut |_| {}).unwrap().summary
}

/// One frame refused for its time, bridged by the next; the landing moves by what one frame of
/// IMU data bridged on the next frame's can move it: 0.5 m is two orders of magnitude above it
/// and two below the 50 m limit.
fn one_frame_lost(faulted: &RunSummary, clean: &RunSummary) {
    landed_within_limits(faulted);
    assert_eq!(faulted.frame_health[0], 1, "frames refused for time");
    assert_eq!(faulted.frame_health[1], 1, "frames missed (the refused one, bridged)");
    assert_eq!(faulted.time_resyncs, 0);
    let d = (faulted.touchdown_miss_m - clean.touchdown_miss_m).abs();
    eprintln!("miss {:.3} m against {:.3} m unfaulted", faulted.touchdown_miss_m, clean.touchdown_miss_m);
    assert!(d < 0.5, "the lost frame moved the landing by {d:.3} m");
}

#[test]
fn a_frame_dated_1000_s_ahead_in_the_coast_is_refused_and_the_run_lands() {
    let clean = unfaulted();
    let faulted = with_frame_time(100_000, |t| t.plus_ns(1_000_000_000_000));
    one_frame_lost(&faulted, &clean);
}

#[test]
fn a_frame_dated_1000_s_ahead_in_powered_flight_is_refused_and_the_run_lands() {
    let clean = unfaulted();
    assert!(clean.pdi_time_s < 170_000.0 * 0.02, "frame 170,000 is after PDI");
    let faulted = with_frame_time(170_000, |t| t.plus_ns(1_000_000_000_000));
    one_frame_lost(&faulted, &clean);
}

#[test]
fn a_frame_dated_two_to_the_63_ns_is_refused_without_overflow() {
    let clean = unfaulted();
    let faulted = with_frame_time(150_000, |t| TimeNs(t.0.wrapping_add(1 << 63)));
    one_frame_lost(&faulted, &clean);
}

/// From frame 120,000 on the source dates every frame 1,000 s later (its clock jumped): the
/// partition refuses `RESYNC_FRAMES - 1` frames, re-synchronises on the next, and flies on. The
/// vehicle coasts on the IMU for one second of the coast: the landing stays inside the limits.
#[test]
fn a_frame_source_whose_clock_jumped_is_followed_after_the_resync_frames() {
    let s = tests::baseline();
    let mut inject = |f: &mut SensorFrame| {
        if f.frame >= 120_000 {
            let jump = 1_000_000_000_000;
            f.time = f.time.plus_ns(jump);
            for t in [
                &mut f.imu.time,
                &mut f.star_tracker.time,
                &mut f.altimeter_m.time,
                &mut f.trn_body_m.time,
                &mut f.velocimeter_body_m_s.time,
            ] {
                *t = t.plus_ns(jump);
            }
        }
    };
    let r = run_dispersed(&s, SEED, 0, &mut inject).unwrap().summary;
    landed_within_limits(&r);
    assert_eq!(r.time_resyncs, 1);
    assert_eq!(r.frame_health[0], RESYNC_FRAMES - 1, "frames refused before the re-synchronisation");
    assert_eq!(r.frame_health[1], RESYNC_FRAMES - 1, "the refused frames, bridged");
}
