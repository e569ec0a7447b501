//! Build-time proof that the flight software links without std and without a heap.
//!
//! This is a `staticlib` that is itself `#![no_std]` and defines the panic handler. Building it
//! (`cargo build -p nostd-check`, done by `.ci/run`) fails if anything in `fsw`'s dependency graph
//! links `std` (duplicate `panic_impl` lang item) or needs a heap (no `#[global_allocator]`
//! exists, and `alloc` is never linked). It must be built on its own (`-p nostd-check`) so that
//! cargo's feature unification does not turn on `std` features requested by other workspace crates.
#![no_std]

use core::panic::PanicInfo;

#[panic_handler]
fn panic(_info: &PanicInfo) -> ! {
    loop {}
}

/// Runs one frame of the partition so that the linker keeps the whole flight path.
#[unsafe(no_mangle)]
pub extern "C" fn nostd_check_step(time_ns: u64) -> f64 {
    let cfg = fsw::config::GncConfig {
        frame_ns: 20_000_000,
        guidance_divider: 5,
        initial_meridian_rad: 0.0,
        site_mcmf: fsw::Vec3::new(1_737_400.0, 0.0, 0.0),
        landing_frame: interfaces::conventions::LandingFrame::new(&fsw::Vec3::x(), 1.0),
        inertia_body: fsw::Mat3::identity(),
        engine_axis_body: fsw::Vec3::x(),
        pdi_trigger: interfaces::scenario::PdiTrigger::GreatCircle,
        pdi_range_m: 500_000.0,
        pdi_time_ns: 0,
        range_radius_m: 1_737_400.0,
        tgo_min_s: 1.0,
        pd: fsw::config::PdGains::from_period(30.0, 1.0),
        braking: fsw::config::PhaseSpec {
            law: interfaces::scenario::GuidanceLaw::Quadratic,
            duration_ns: 1,
            target_time_s: 10.0,
            dr_lf: fsw::Vec3::zeros(),
            dv_lf: fsw::Vec3::zeros(),
            da_lf: fsw::Vec3::zeros(),
        },
        pitch_up: fsw::config::PhaseSpec {
            law: interfaces::scenario::GuidanceLaw::Linear,
            duration_ns: 1,
            target_time_s: 10.0,
            dr_lf: fsw::Vec3::zeros(),
            dv_lf: fsw::Vec3::zeros(),
            da_lf: fsw::Vec3::zeros(),
        },
        approach: fsw::config::PhaseSpec {
            law: interfaces::scenario::GuidanceLaw::Quadratic,
            duration_ns: 1,
            target_time_s: 10.0,
            dr_lf: fsw::Vec3::zeros(),
            dv_lf: fsw::Vec3::zeros(),
            da_lf: fsw::Vec3::zeros(),
        },
        terminal_law: interfaces::scenario::GuidanceLaw::Terminal,
        descent_rate_m_s: 1.0,
        k_vz: 0.5,
        terminal_horizontal: fsw::config::PdGains::from_period(30.0, 1.0),
        max_horizontal_speed_m_s: 0.3,
        cutoff_height_m: 0.0,
        attitude: fsw::config::PdGains::from_period(10.0, 1.0),
        coast_pitch_rad: 0.0,
    };
    let Ok(mut gnc) = fsw::gnc::Gnc::new(cfg, None) else { return f64::NAN };
    let nav = interfaces::msgs::NavState {
        time: interfaces::conventions::TimeNs(time_ns),
        r_mci_m: [1_760_000.0, 0.0, 0.0],
        v_mci_m_s: [0.0, 1_680.0, 0.0],
        q_body_to_mci: [0.0, 0.0, 0.0, 1.0],
        r_site_mci_m: [1_737_400.0, 0.0, 0.0],
        ..Default::default()
    };
    match gnc.step(&nav) {
        Ok(out) => out.cmd.thrust_accel_body_m_s2[0] + out.cmd.torque_body_n_m[1],
        Err(_) => f64::NAN,
    }
}
