//! The nominal powered descent: the flight software's guidance and steering flying the plant's
//! truth dynamics with perfect navigation, checked against the thesis' section 8.1 profile
//! (tolerances from the issue "Workspace foundation and the nominal powered descent").

use harness::closed_loop::{Trajectory, fly_reference, relative};
use interfaces::msgs::Phase;
use interfaces::scenario::{GuidanceLaw, PdiTrigger};
use report::text::summarize;
use sim::orbit::Elements;

fn event<'a>(sum: &'a report::text::Summary, name: &str) -> &'a report::text::Event {
    sum.events.iter().find(|e| e.name == name).unwrap_or_else(|| panic!("no event {name}"))
}

#[test]
fn reference_reproduces_the_section_8_1_profile() {
    let s = tests::baseline();
    let traj = fly_reference(&s).unwrap();
    let sum = summarize(&s, &traj);
    println!("{}", report::text::event_table(&sum));
    println!("{}", report::text::summary_text(&sum));
    assert!(sum.landed);
    let pdi = event(&sum, "PDI");
    assert!((pdi.range_to_site_m - 500_000.0).abs() < 500.0, "PDI range {}", pdi.range_to_site_m);
    assert!((pdi.altitude_m - 22_650.0).abs() < 1_000.0, "PDI altitude {}", pdi.altitude_m);
    let [braking, pitch_up, approach, terminal] = sum.phase_durations_s;
    assert!((braking - 540.0).abs() <= 30.0, "braking {braking}");
    assert!((pitch_up - 20.0).abs() < 1e-6, "pitch-up {pitch_up}");
    assert!((approach - 50.0).abs() < 1e-6, "approach {approach}");
    let eb = event(&sum, "end of braking");
    let ep = event(&sum, "end of pitch-up");
    let ea = event(&sum, "end of approach");
    assert!((eb.height_above_site_m - 412.0).abs() <= 40.0, "pitch-up start height {}", eb.height_above_site_m);
    assert!((ep.height_above_site_m - 136.0).abs() <= 15.0, "pitch-up end height {}", ep.height_above_site_m);
    assert!((eb.range_to_site_m - 1368.0).abs() <= 50.0, "pitch-up start range {}", eb.range_to_site_m);
    assert!((ep.range_to_site_m - 389.0).abs() <= 30.0, "pitch-up end range {}", ep.range_to_site_m);
    // Glide slope: line-of-sight elevation from the approach-end point over the first 70 % of
    // the approach (the last 30 % is the flare to the vertical that the 0.9 m/s final descent
    // forces; see analysis::design).
    assert!((sum.approach_glide_slope_deg - 15.0).abs() <= 1.0, "glide slope {}", sum.approach_glide_slope_deg);
    assert!((ea.height_above_site_m - 30.0).abs() <= 3.0, "approach end height {}", ea.height_above_site_m);
    assert!(ea.horizontal_speed_m_s < 0.5, "approach end horizontal speed {}", ea.horizontal_speed_m_s);
    assert!((0.8..=1.0).contains(&-ea.vertical_velocity_m_s), "approach end descent {}", ea.vertical_velocity_m_s);
    // Terminal descent: 30 s at 1.00 ± 0.05 m/s (mean rate over the phase, and the rate at
    // touchdown); the duration follows from 30 m at 1 m/s.
    assert!((terminal - 30.0).abs() < 1.0, "terminal {terminal}");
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
    assert!(sum.touchdown_miss_m < 1.0, "touchdown miss {}", sum.touchdown_miss_m);
    assert!((sum.dv_total_m_s - 1934.4).abs() <= 60.0, "dV {}", sum.dv_total_m_s);
    assert!(sum.thrust_accel_min_powered_m_s2 > 0.0, "thrust went to {}", sum.thrust_accel_min_powered_m_s2);
    // The descent descends: from PDI to touchdown the altitude never climbs back by more than
    // 0.1 m above its running minimum (a polynomial braking path flown from the orbit tangent can
    // climb kilometres over the curving surface; the design rules that out).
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
    let traj = fly_reference(&s).unwrap();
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
    let s = tests::baseline();
    let a = fly_reference(&s).unwrap();
    let b = fly_reference(&s).unwrap();
    assert_eq!(a.samples.len(), b.samples.len());
    assert!(bits(&a) == bits(&b), "two runs of the same scenario differ");
}

#[test]
fn pd_guidance_about_the_onboard_reference_flies_the_same_descent() {
    // PD about the reference (Eqs. 4.17-4.18) with perfect navigation starts on the reference and
    // should stay on it: what remains is interpolation and the 10 Hz guidance hold, well under a
    // metre at every phase switch and at touchdown.
    let s = tests::baseline();
    let nominal = fly_reference(&s).unwrap();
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
    let nominal = fly_reference(&base).unwrap();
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
