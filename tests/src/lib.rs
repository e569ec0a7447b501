//! Cross-crate integration tests live in `tests/tests/`; this library only holds shared helpers.

use interfaces::scenario::Scenario;

/// The embedded baseline scenario. Also turns the flight software's strict invariants on for
/// this test process ([`strict`]): every test that flies the flight software gets its scenario
/// here.
pub fn baseline() -> Scenario {
    strict();
    sim::scenario::baseline()
}

/// The imager of the thesis' final-approach study (Table 7.4, 3σ → 1σ): scale 300 PPM,
/// alignment 0.5/√3 mrad per axis, bias and noise 1/√6 m per axis; scans every `period_s` inside
/// the slant-range window `[lo, hi]` m, at most `max_scans` (0: no limit).
pub fn table_7_4_hda(period_s: f64, lo: f64, hi: f64, max_scans: u32) -> interfaces::scenario::HdaConfig {
    use interfaces::scenario::Markov;
    let third = |x: f64| x / 3.0;
    interfaces::scenario::HdaConfig {
        period_s,
        min_slant_range_m: lo,
        max_slant_range_m: hi,
        max_scans,
        scale_ppm: Markov { sigma: third(300.0), tau_s: 1e6 },
        alignment_mrad: Markov { sigma: third(0.5 / 3f64.sqrt()), tau_s: 1e6 },
        bias_m: Markov { sigma: third(1.0 / 6f64.sqrt()), tau_s: 1e6 },
        noise_m: third(1.0 / 6f64.sqrt()),
    }
}

/// The baseline with the final approach's hazard-detection imager fitted (Table 7.4's errors),
/// scanning every 10 s between 2000 m and 30 m of slant range to the site (Case 2's widest
/// window): its last ~100 s of approach and terminal descent.
pub fn baseline_with_hda() -> Scenario {
    let mut s = baseline();
    s.name = "baseline-hda".try_into().expect("a short name");
    s.sensors.hda = Some(table_7_4_hda(10.0, 30.0, 2000.0, 0));
    s
}

/// The embedded preset `name` (in a process with the strict invariants on).
pub fn preset(name: &str) -> Scenario {
    strict();
    match sim::scenario::load_preset(name) {
        Ok(s) => s,
        Err(e) => panic!("embedded preset {name} is invalid: {e}"),
    }
}

/// A violated navigation invariant panics in this process instead of being counted
/// (`fsw::nav::set_strict_invariants`): the tests stop at a defect where it happens.
pub fn strict() {
    fsw::nav::set_strict_invariants(true);
}

/// A representative onboard estimate in powered flight near the TRN window: 5 km up, 60 km from
/// the site, rotating, with error parameters at about their 1σ values (for the filter's unit-level
/// tests).
pub fn powered_estimate() -> fsw::nav::Estimate {
    strict();
    use interfaces::errmodel::ErrorParams;
    use interfaces::{Quat, Vec3};
    let p = |s: f64| ErrorParams {
        scale: Vec3::new(1e-4, -2e-4, 5e-5) * s,
        misalignment: Vec3::new(2e-4, 1e-4, -1e-4) * s,
        bias: Vec3::new(1e-3, -2e-3, 3e-3) * s,
    };
    let ang: f64 = 60_000.0 / 1_737_400.0;
    fsw::nav::Estimate {
        r_site: Vec3::new(1_737_400.0, 0.0, 0.0),
        map: Vec3::new(3.0, -2.0, 0.5),
        r: Vec3::new(ang.cos(), -ang.sin(), 0.02) * (1_737_400.0 + 5_000.0),
        v: Vec3::new(20.0, 600.0, -5.0),
        q: Quat::from_scaled_axis(Vec3::new(0.4, -1.1, 0.7)),
        omega: Vec3::new(0.02, -0.05, 0.08),
        gyro: p(1.0),
        star: Vec3::new(1e-4, -5e-5, 2e-5),
        torq: p(0.1),
        thr: p(2.0),
        velm: p(0.5),
        trn: p(0.3),
        acc: p(1.5),
        alt: Vec3::new(1e-3, 0.1, 5.0),
        g_d: Vec3::new(1e-5, -2e-5, 1e-5),
        hda: p(0.8),
        dv: 100.0,
    }
}
