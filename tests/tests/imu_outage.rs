//! An IMU outage: the partition coasts on the last good sample and its filter takes the held-IMU
//! noise for the motion it no longer measures, so the aiding sensors are admitted again after it.
//! Found by `lander faults` (seed 2027, run 1): a 14.4 s outage in the coast, without that noise,
//! left the filter sure of an attitude it had lost; 911 star-tracker updates were gated out and
//! the vehicle touched down 3.8 km from the site.

use analysis::faults::{Event, FaultKind, fly};
use harness::run::RunSummary;

fn outage(frame: u64, frames: u64) -> Event {
    Event {
        kind: FaultKind::DropoutImu,
        frame,
        sensor: 0,
        frames,
        component: 0,
        value: 0.0,
        direction: [0.0; 3],
        applied: false,
    }
}

fn star_tracker_gated(s: &RunSummary) -> u32 {
    s.counters.iter().find(|(n, _)| n == "star_tracker").map(|(_, c)| c.rejected_gate).unwrap()
}

/// The coast outage of the campaign's run: the landing is the run's own without the outage (to
/// within 1 m: the outage changes the estimate's path, not the navigation the aiding restores)
/// and the star tracker is not gated out after it (the run without the outage gates 1 update;
/// allow 5).
#[test]
fn a_coast_imu_outage_of_14_s_costs_the_landing_nothing() {
    let s = tests::baseline();
    let clean = fly(&s, 2027, 1, &[]).unwrap().summary;
    let r = fly(&s, 2027, 1, &[outage(107_557, 719)]).unwrap();
    assert!(r.events[0].applied);
    let held = &r.summary;
    let imu = held.counters.iter().find(|(n, _)| n == "imu").unwrap().1;
    assert_eq!(imu.silences, 719, "every frame of the outage is counted");
    assert!(held.verdict.pass, "{:?}", held.verdict);
    assert!(
        (held.touchdown_miss_m - clean.touchdown_miss_m).abs() < 1.0,
        "{} vs {}",
        held.touchdown_miss_m,
        clean.touchdown_miss_m
    );
    assert!(star_tracker_gated(held) <= 5, "{} star-tracker updates gated", star_tracker_gated(held));
}

/// A one-minute outage in the braking burn is beyond what a held sample can carry (the thrust
/// attitude turns by degrees meanwhile): the run fails its verdict, and says so, with every value
/// finite and no covariance fault: the filter knows it is lost rather than producing nonsense.
#[test]
fn a_minute_of_imu_outage_in_the_braking_burn_fails_the_verdict_finitely() {
    let s = tests::baseline();
    let r = fly(&s, 2027, 1, &[outage(170_000, 3000)]).unwrap().summary;
    assert!(r.all_finite);
    assert_eq!(r.frame_health[2], 0, "covariance faults");
    assert!(!r.verdict.pass);
    assert_ne!(r.verdict.exit_code, 0);
}

/// The fault campaign's bus with no faults is transparent: the run is `lander run`'s, bit for
/// bit (its summary, commands digest included).
#[test]
fn the_faulty_bus_without_faults_is_the_run_itself() {
    let s = tests::baseline();
    let alone = harness::run::run_dispersed(&s, 2027, 1, &mut |_| {}).unwrap().summary;
    let bus = fly(&s, 2027, 1, &[]).unwrap().summary;
    assert_eq!(format!("{alone:?}"), format!("{bus:?}"));
}
