//! The nominal powered descent: the flight software's guidance and steering flying the plant's
//! truth dynamics with perfect navigation, checked against the thesis' section 8.1 profile
//! (tolerances from the issue "Workspace foundation and the nominal powered descent"). The
//! baseline reference is flown once per test binary (`nominal`).

use harness::closed_loop::{Trajectory, fly_reference, relative};
use interfaces::msgs::Phase;
use interfaces::scenario::{GuidanceLaw, PdiTrigger};
use report::text::summarize;
use sim::orbit::Elements;
use std::sync::OnceLock;

fn event<'a>(sum: &'a report::text::Summary, name: &str) -> &'a report::text::Event {
    sum.events.iter().find(|e| e.name == name).unwrap_or_else(|| panic!("no event {name}"))
}

/// The baseline reference and its summary.
fn nominal() -> &'static (Trajectory, report::text::Summary) {
    static NOMINAL: OnceLock<(Trajectory, report::text::Summary)> = OnceLock::new();
    NOMINAL.get_or_init(|| {
        let s = tests::baseline();
        let traj = fly_reference(&s).unwrap();
        let sum = summarize(&s, &traj);
        println!("{}", report::text::event_table(&sum));
        println!("{}", report::text::summary_text(&sum));
        (traj, sum)
    })
}

fn profile() -> &'static report::text::Summary {
    &nominal().1
}

/// The reference lands.
#[test]
fn reference_lands() {
    assert!(profile().landed);
}

/// PDI (section 8.1): 500 km from the site (±500 m), at 22.65 km altitude (±1 km).
#[test]
fn reference_pdi_is_at_the_section_8_1_range_and_altitude() {
    let pdi = event(profile(), "pdi");
    eprintln!("PDI range {:.1} m, altitude {:.1} m", pdi.range_to_site_m, pdi.altitude_m);
    assert!((pdi.range_to_site_m - 500_000.0).abs() < 500.0, "PDI range {}", pdi.range_to_site_m);
    assert!((pdi.altitude_m - 22_650.0).abs() < 1_000.0, "PDI altitude {}", pdi.altitude_m);
}

/// Phase durations (section 8.1): braking 540 ± 30 s, pitch-up 20 s and approach 50 s (both set
/// by the design), terminal descent 30 s (±1 s: 30 m at 1 m/s).
#[test]
fn reference_phases_last_the_section_8_1_durations() {
    let [braking, pitch_up, approach, terminal] = profile().phase_durations_s;
    eprintln!("braking {braking:.2} s, pitch-up {pitch_up:.6} s, approach {approach:.6} s, terminal {terminal:.2} s");
    assert!((braking - 540.0).abs() <= 30.0, "braking {braking}");
    assert!((pitch_up - 20.0).abs() < 1e-6, "pitch-up {pitch_up}");
    assert!((approach - 50.0).abs() < 1e-6, "approach {approach}");
    assert!((terminal - 30.0).abs() < 1.0, "terminal {terminal}");
}

/// The pitch-up (section 8.1) starts 412 ± 40 m above the site and 1,368 ± 50 m from it, and
/// ends 136 ± 15 m above and 389 ± 30 m from it.
#[test]
fn reference_pitch_up_starts_and_ends_at_the_section_8_1_heights_and_ranges() {
    let (eb, ep) = (event(profile(), "end_of_braking"), event(profile(), "end_of_pitch_up"));
    eprintln!(
        "pitch-up from {:.1} m high, {:.1} m away to {:.1} m high, {:.1} m away",
        eb.height_above_site_m, eb.range_to_site_m, ep.height_above_site_m, ep.range_to_site_m
    );
    assert!((eb.height_above_site_m - 412.0).abs() <= 40.0, "pitch-up start height {}", eb.height_above_site_m);
    assert!((ep.height_above_site_m - 136.0).abs() <= 15.0, "pitch-up end height {}", ep.height_above_site_m);
    assert!((eb.range_to_site_m - 1368.0).abs() <= 50.0, "pitch-up start range {}", eb.range_to_site_m);
    assert!((ep.range_to_site_m - 389.0).abs() <= 30.0, "pitch-up end range {}", ep.range_to_site_m);
}

/// The approach (section 8.1) flies a 15° ± 1° glide slope: the line-of-sight elevation from the
/// approach-end point over the first 70 % of the approach (the last 30 % is the flare to the
/// vertical that the 0.9 m/s final descent forces; see analysis::design).
#[test]
fn reference_approach_flies_the_section_8_1_glide_slope() {
    let g = profile().approach_glide_slope_deg;
    eprintln!("glide slope {g:.3}°");
    assert!((g - 15.0).abs() <= 1.0, "glide slope {g}");
}

/// The approach ends (section 8.1) 30 ± 3 m above the site, nearly hovering (horizontal speed
/// under 0.5 m/s) and descending at 0.8 to 1.0 m/s.
#[test]
fn reference_approach_ends_30_m_above_the_site_descending_slowly() {
    let ea = event(profile(), "end_of_approach");
    eprintln!(
        "approach end: {:.2} m high, horizontal {:.3} m/s, vertical {:.3} m/s",
        ea.height_above_site_m, ea.horizontal_speed_m_s, ea.vertical_velocity_m_s
    );
    assert!((ea.height_above_site_m - 30.0).abs() <= 3.0, "approach end height {}", ea.height_above_site_m);
    assert!(ea.horizontal_speed_m_s < 0.5, "approach end horizontal speed {}", ea.horizontal_speed_m_s);
    assert!((0.8..=1.0).contains(&-ea.vertical_velocity_m_s), "approach end descent {}", ea.vertical_velocity_m_s);
}

/// Terminal descent: at 1.00 ± 0.05 m/s, the mean rate over the phase and the rate at touchdown.
#[test]
fn reference_terminal_descent_is_at_one_metre_per_second() {
    let sum = profile();
    eprintln!(
        "terminal mean descent rate {:.4} m/s, touchdown velocity {:?} m/s",
        sum.terminal_mean_descent_rate_m_s, sum.touchdown_velocity_lf_m_s
    );
    assert!(
        (sum.terminal_mean_descent_rate_m_s - 1.0).abs() <= 0.05,
        "terminal rate {}",
        sum.terminal_mean_descent_rate_m_s
    );
    assert!(
        (-sum.touchdown_velocity_lf_m_s[2] - 1.0).abs() <= 0.05,
        "touchdown rate {:?}",
        sum.touchdown_velocity_lf_m_s
    );
}

/// The reference touches down within a metre of the site.
#[test]
fn reference_touches_down_on_the_site() {
    let miss = profile().touchdown_miss_m;
    eprintln!("touchdown miss {miss:.4} m");
    assert!(miss < 1.0, "touchdown miss {miss}");
}

/// The powered descent's ΔV is section 8.1's 1,934.4 m/s (±60 m/s).
#[test]
fn reference_delta_v_is_section_8_1s() {
    let dv = profile().dv_total_m_s;
    eprintln!("ΔV {dv:.2} m/s");
    assert!((dv - 1934.4).abs() <= 60.0, "dV {dv}");
}

/// The engine never throttles to zero in powered flight.
#[test]
fn reference_thrust_stays_positive_in_powered_flight() {
    let a = profile().thrust_accel_min_powered_m_s2;
    eprintln!("least powered thrust acceleration {a:.4} m/s²");
    assert!(a > 0.0, "thrust went to {a}");
}

/// The descent descends: from PDI to touchdown the altitude never climbs back by more than 0.1 m
/// above its running minimum (a polynomial braking path flown from the orbit tangent can climb
/// kilometres over the curving surface; the design rules that out).
#[test]
fn reference_altitude_never_climbs_after_pdi() {
    let traj = &nominal().0;
    let i_pdi = traj.phase_start[Phase::Braking as usize].unwrap();
    let mut lowest = f64::INFINITY;
    for smp in &traj.samples[i_pdi..] {
        let alt = smp.x.r_mci.norm() - interfaces::constants::R_MOON_M;
        assert!(alt < lowest + 0.1, "altitude climbs to {alt} m at t = {} s", smp.time.as_secs_f64());
        lowest = lowest.min(alt);
    }
}

#[test]
fn coast_arc_agrees_with_kepler_to_a_metre() {
    let s = tests::baseline();
    let traj = &nominal().0;
    let el = Elements::from_config(&s.orbit);
    let nu0 = s.orbit.start_true_anomaly_deg.to_radians();
    let i_pdi = traj.phase_start[Phase::Braking as usize].unwrap();
    let mut worst: f64 = 0.0;
    for smp in traj.samples[..=i_pdi].iter().step_by(50) {
        let t = smp.time.as_secs_f64();
        let (r, _) = el.state_at_true_anomaly(el.propagate_true_anomaly(nu0, t));
        worst = worst.max((smp.x.r_mci - r).norm());
    }
    println!("coast: {:.1} s, worst position difference from Kepler {worst:.3e} m", traj.t_pdi_s.unwrap());
    assert!(worst < 1.0, "worst {worst} m");
}

fn bits(traj: &Trajectory) -> Vec<u64> {
    traj.samples
        .iter()
        .flat_map(|s| {
            let q = s.x.q_body_to_mci;
            [s.x.r_mci.x, s.x.r_mci.y, s.x.r_mci.z, s.x.v_mci.x, s.x.v_mci.y, s.x.v_mci.z, q.w, q.i, q.j, q.k]
                .into_iter()
                .chain(s.thrust_cmd_body.iter().copied())
                .chain(s.torque_cmd_body.iter().copied())
                .map(f64::to_bits)
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn reference_is_bit_for_bit_reproducible() {
    // A second flight of the same scenario, against the shared one.
    let (a, b) = (&nominal().0, fly_reference(&tests::baseline()).unwrap());
    assert_eq!(a.samples.len(), b.samples.len());
    assert!(bits(a) == bits(&b), "two runs of the same scenario differ");
}

#[test]
fn pd_guidance_about_the_onboard_reference_flies_the_same_descent() {
    // PD about the reference (Eqs. 4.17-4.18) with perfect navigation starts on the reference and
    // should stay on it: what remains is interpolation and the 10 Hz guidance hold, well under a
    // metre at every phase switch and at touchdown.
    let s = tests::baseline();
    let nominal = &nominal().0;
    let mut pd = s.clone();
    for p in [&mut pd.guidance.braking, &mut pd.guidance.pitch_up, &mut pd.guidance.approach] {
        p.law = GuidanceLaw::Pd;
    }
    pd.guidance.terminal.law = GuidanceLaw::Pd;
    let flown = fly_reference(&pd).unwrap();
    for phase in [Phase::Braking, Phase::PitchUp, Phase::Approach, Phase::TerminalDescent] {
        let (a, b) = (nominal.phase_start[phase as usize].unwrap(), flown.phase_start[phase as usize].unwrap());
        let d = (nominal.samples[a].x.r_mci - flown.samples[b].x.r_mci).norm();
        println!("{}: position difference {d:.4} m", phase.name());
        assert!(d < 1.0, "{} differs by {d} m", phase.name());
    }
    let td = flown.touchdown.unwrap();
    let rel = relative(&pd, td.t_s, &td.x, &td.r_site_mci);
    assert!(rel.pos_lf_m.xy().norm() < 1.0 && (rel.vel_lf_m_s.z + 1.0).abs() < 0.05, "{rel:?}");
}

#[test]
fn linear_braking_law_is_selectable_and_lands() {
    // The linear profile meets the braking target's position and velocity but not its
    // acceleration, so the braking path differs from the designed one; later phases recover.
    let mut s = tests::baseline();
    s.guidance.braking.law = GuidanceLaw::Linear;
    let traj = fly_reference(&s).unwrap();
    let sum = summarize(&s, &traj);
    println!("{}", report::text::event_table(&sum));
    assert!(sum.landed && sum.touchdown_miss_m < 1.0, "miss {}", sum.touchdown_miss_m);
    assert!(sum.thrust_accel_min_powered_m_s2 > 0.0);
}

#[test]
fn every_trigger_fires_at_its_own_range_or_time() {
    let base = tests::baseline();
    let nominal = &nominal().0;
    let i_pdi = nominal.phase_start[Phase::Braking as usize].unwrap();
    let pdi = nominal.samples[i_pdi];
    let (r, site) = (pdi.x.r_mci, pdi.r_site_mci);
    // The frame spacing at 1.68 km/s is 34 m of travel: each range trigger must fire within one
    // frame of its threshold, set here to the range each definition gives at the nominal PDI.
    let cases = [
        (PdiTrigger::Slant, fsw::trigger::slant(&r, &site).rho_m),
        (PdiTrigger::Horizontal, fsw::trigger::horizontal(&r, &site).rho_m),
        (PdiTrigger::GreatCircle, fsw::trigger::great_circle(&r, &site, interfaces::constants::R_MOON_M).rho_m),
    ];
    for (kind, rho) in cases {
        let mut s = base.clone();
        s.pdi.trigger = kind;
        s.pdi.range_km = rho / 1e3;
        let mut short = s.clone();
        short.time.max_flight_time_s = nominal.t_pdi_s.unwrap() + 5.0;
        let t = harness::closed_loop::fly(&short, false, None).unwrap();
        let dt = t.t_pdi_s.unwrap() - nominal.t_pdi_s.unwrap();
        assert!(dt.abs() <= 0.02 + 1e-9, "{kind:?} fired {dt} s from the nominal PDI");
    }
    let mut s = base.clone();
    s.pdi.trigger = PdiTrigger::Time;
    s.pdi.time_s = 3000.0;
    s.time.max_flight_time_s = 3001.0;
    let t = harness::closed_loop::fly(&s, false, None).unwrap();
    assert_eq!(t.t_pdi_s, Some(3000.0));
}

#[test]
fn baseline_targets_are_what_the_design_computes() {
    // The preset's site and targets are design outputs; re-running the design on the preset must
    // give them back, so the numbers in the file are reproducible by `lander scenario design`.
    let s = tests::baseline();
    let d = analysis::design::design(&s, &analysis::design::SECTION_8_1).unwrap();
    let mut again = s.clone();
    d.apply(&mut again);
    assert_eq!(again, s, "baseline.toml is stale: run `lander scenario design` and update it");
}

/// The chapter 7 preset's site and targets are what `lander scenario design --pdi-altitude-km
/// 17.5` computes on it (as the baseline's are with section 8.1's 22.65 km).
#[test]
fn chapter7_targets_are_what_the_design_computes() {
    let s = tests::preset("chapter7");
    let spec = analysis::design::ProfileSpec { pdi_altitude_m: 17_500.0, ..analysis::design::SECTION_8_1 };
    let d = analysis::design::design(&s, &spec).unwrap();
    let mut again = s.clone();
    d.apply(&mut again);
    assert_eq!(again, s, "chapter7.toml is stale: run `lander scenario design --pdi-altitude-km 17.5` on it");
}

/// Chapter 7's reference (Table 7.3: "Pre-PDI (17.5 km)"): PDI 500 km from the site (±500 m) at
/// 17.5 km (±100 m: the design puts the orbit's 17.5 km point there, and the range trigger fires
/// on the first frame inside 500 km, 34 m of flight); below the altimeter's 20 km turn-on, so the
/// altimeter aids the coast before PDI; it lands on the site (within 1 m) after the same phase
/// sequence as the baseline; and its TRN never samples.
#[test]
fn chapter7_reference_has_pdi_at_17_5_km_and_lands() {
    let s = tests::preset("chapter7");
    let traj = fly_reference(&s).unwrap();
    let sum = summarize(&s, &traj);
    let pdi = event(&sum, "pdi");
    assert!((pdi.altitude_m - 17_500.0).abs() < 100.0, "PDI at {} m", pdi.altitude_m);
    assert!((pdi.range_to_site_m - 500e3).abs() < 500.0, "PDI at {} m range", pdi.range_to_site_m);
    assert!(pdi.altitude_m < s.sensors.altimeter.max_altitude_m);
    assert!(sum.landed, "chapter 7's reference lands");
    assert!(sum.touchdown_miss_m < 1.0, "touchdown {} m from the site", sum.touchdown_miss_m);
    let spec = interfaces::errspec::ErrorSpec::from_scenario(&s);
    assert!(traj.samples.iter().all(|x| !spec.trn_window.contains(x.x.r_mci.norm() - interfaces::constants::R_MOON_M)));
}

/// The chapter 7 preset is Tables 7.1-7.2's nominal, field by field where the tables give one.
#[test]
fn chapter7_preset_is_tables_7_1_and_7_2() {
    let s = tests::preset("chapter7");
    let (e, sn) = (&s.environment, &s.sensors);
    assert_eq!((e.gravity_disturbance.sigma_mgal, e.gravity_disturbance.correlation_distance_km), (20.0, 400.0));
    assert_eq!(e.random_accel.gravitational_mm_s_rtsec.hypot(e.random_accel.translational_actuator_mm_s_rtsec), 0.4);
    let ic = &s.initial_conditions;
    assert_eq!(
        (ic.attitude_arcsec, ic.angular_rate_arcsec_s, ic.site_horizontal_m, ic.site_vertical_m),
        (50.0, 5.0, 33.3, 3.33)
    );
    let d = &ic.dsn;
    assert_eq!([d.downrange_m, d.crossrange_m, d.altitude_m], [1500.0, 200.0, 50.0]);
    assert_eq!([d.downrange_rate_m_s, d.crossrange_rate_m_s, d.altitude_rate_m_s], [0.04, 0.2, 1.5]);
    assert_eq!((sn.star_tracker.noise_arcsec, sn.star_tracker.alignment_arcsec.sigma), (50.0, 20.0));
    let g = &sn.gyro;
    assert_eq!(
        [g.scale_ppm.sigma, g.alignment_arcsec.sigma, g.bias_arcsec_s.sigma, g.angle_random_walk_deg_rtsec],
        [1.6, 20.0, 0.02, 0.00005]
    );
    let a = &sn.accelerometer;
    assert_eq!([a.scale_ppm.sigma, a.alignment_arcsec.sigma, a.bias_ug.sigma], [66.0, 20.0, 30.0]);
    assert_eq!([a.scale_ppm.tau_s, a.alignment_arcsec.tau_s, a.bias_ug.tau_s], [1e4; 3]);
    assert_eq!(a.velocity_random_walk_mm_s_rtsec, 0.05);
    let v = &sn.velocimeter;
    assert_eq!(
        [v.scale_pct.sigma, v.alignment_arcsec.sigma, v.bias_mm_s.sigma, v.noise_mm_s],
        [0.1, 50.0, 100.0, 500.0]
    );
    assert_eq!([v.scale_pct.tau_s, v.bias_mm_s.tau_s], [100.0, 100.0]);
    let h = &sn.altimeter;
    assert_eq!((h.min_altitude_m, h.max_altitude_m), (10.0, 20e3));
    assert_eq!([h.scale_pct.sigma, h.scale_pct.tau_s, h.bias_m.sigma, h.bias_m.tau_s], [0.1, 100.0, 0.5, 100.0]);
    assert_eq!([h.noise_below_2km_m, h.noise_2_to_20km_m, h.noise_above_20km_m], [1.0, 5.0, 10.0]);
    assert_eq!((h.terrain_bias.sigma_m, h.terrain_bias.correlation_distance_km), (33.3, 10.0));
}
