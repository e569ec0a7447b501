//! The partition step allocates nothing: a counting global allocator (per thread, so that the
//! test harness's own allocations on other threads are not counted) over a whole reference run.
#![allow(unsafe_code)]

use fsw::config::GncConfig;
use fsw::gnc::Gnc;
use interfaces::conventions::TimeNs;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; the counter is a const-initialized thread-local,
// which does not allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocs() -> u64 {
    ALLOCS.with(|c| c.get())
}

#[test]
fn partition_step_never_allocates_over_a_whole_descent() {
    let s = tests::baseline();
    let cfg = GncConfig::from_scenario(&s, false);
    let mut gnc = Gnc::new(cfg, None).unwrap();
    let vehicle = sim::dynamics::Vehicle::new(cfg.inertia_body);
    let site = sim::site::Site::from_scenario(&s);
    let mut x = sim::plant::nominal_initial_state(&s);
    let dt = cfg.frame_ns as f64 * 1e-9;
    let (mut counted, mut frames) = (0u64, 0u64);
    for k in 0..(s.time.max_flight_time_s / dt) as u64 {
        let time = TimeNs(k * cfg.frame_ns);
        let nav = harness::closed_loop::perfect_nav(time, &x, &site.r_mci(time.as_secs_f64()));
        let before = allocs();
        let out = gnc.step(&nav).unwrap();
        counted += allocs() - before;
        frames += 1;
        if out.cmd.phase == interfaces::msgs::Phase::Touchdown {
            break;
        }
        let inputs =
            sim::dynamics::StepInputs::ideal(out.cmd.thrust_accel_body_m_s2.into(), out.cmd.torque_body_n_m.into());
        x = sim::dynamics::rk4_step(&vehicle, &x, &inputs, dt);
    }
    assert_eq!(gnc.phase(), interfaces::msgs::Phase::Touchdown, "the descent did not complete");
    // The counter is live: the harness allocates on this thread when it formats this message.
    let probe = allocs();
    let v: Vec<u8> = Vec::with_capacity(8);
    assert!(allocs() > probe && v.capacity() == 8, "counting allocator is not counting");
    assert_eq!(counted, 0, "{counted} allocations in {frames} partition steps");
}

#[test]
fn navigating_partition_step_never_allocates_over_a_whole_dispersed_run() {
    navigating_run_never_allocates(&tests::baseline());
}

/// The same with the HDA imager fitted and scanning the final approach (`tests::baseline_with_hda`).
#[test]
fn navigating_partition_step_never_allocates_with_the_hda() {
    navigating_run_never_allocates(&tests::baseline_with_hda());
}

fn navigating_run_never_allocates(s: &interfaces::scenario::Scenario) {
    let s = s.clone();
    let mut part = Box::new(harness::flight_software(&s).unwrap());
    let mut plant = harness::run::PlantLoop::new(&s, 11, 0, None);
    let (mut counted, mut frames, mut landed) = (0u64, 0u64, false);
    while let Some((sf, truth)) = plant.next_frame() {
        let before = allocs();
        let out = part.step(&sf);
        counted += allocs() - before;
        frames += 1;
        if let Some(end) = plant.apply(&truth, &out.cmd, &out.telemetry) {
            landed = end == interfaces::wire::EndReason::Touchdown;
            break;
        }
    }
    assert!(landed, "the dispersed descent did not complete");
    assert_eq!(counted, 0, "{counted} allocations in {frames} partition steps");
    // The imager's path was flown: its scans were used.
    let hda = part.counters()[interfaces::msgs::Sensor::Hda as usize];
    assert_eq!(hda.accepted > 0, s.sensors.hda.is_some(), "HDA counters {hda:?}");
}
