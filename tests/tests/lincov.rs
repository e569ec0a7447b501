//! Linear covariance analysis on the baseline: the onboard covariance it predicts equals the one
//! the flight software carries on the noise-free reference; the PDI shaping has the property the
//! thesis uses to validate it; C_A stays positive semi-definite (asserted inside the run at every
//! covariance epoch, `Options::check_psd`).

use covariance::engine::{Event, PSD_TOL};
use covariance::{Options, run};

fn sigma(c: &[[f64; 3]; 3], i: usize) -> f64 {
    c[i][i].max(0.0).sqrt()
}

#[test]
fn baseline_lincov_matches_the_flight_software_and_the_shaping_property() {
    let s = sim::scenario::baseline();
    let opts = Options { check_psd_every_s: Some(1.0), ..Options::default() };
    let l = run(&s, &opts).expect("LinCov runs to touchdown with C_A positive semi-definite");
    eprintln!("P̂ vs fsw: {:.3e}; min scaled eigenvalue at events {:.3e}", l.p_hat_vs_fsw_max_rel, l.min_rel_eigenvalue);
    // 1. P̂ equals the flight software's covariance along the whole trajectory (every frame, every
    //    diagonal element). The two run the same code on the same schedule at the same estimates;
    //    1e-6 is the bound, round-off differences are ~1e-10.
    assert!(l.p_hat_vs_fsw_max_rel < 1e-6, "P̂ differs from the flight software's by {:.3e}", l.p_hat_vs_fsw_max_rel);
    // 2. Right after the great-circle-triggered PDI the estimated range is exactly the trigger
    //    value, so the true downrange position dispersion relative to the site is the downrange
    //    relative navigation error (thesis section 8.2). 1 %: the trigger's gradient is along the
    //    great circle, the LVLH downrange axis along the velocity; they differ by the crossrange
    //    component of the approach geometry.
    assert!(l.shaped);
    let pdi = l.event(Event::Pdi).expect("PDI record");
    let (d, e) = (sigma(&pdi.d_true_rel, 0), sigma(&pdi.p_true_rel, 0));
    eprintln!("PDI downrange: dispersion 3σ {:.1} m, relative nav error 3σ {:.1} m", 3.0 * d, 3.0 * e);
    assert!((d / e - 1.0).abs() < 0.01, "downrange dispersion {d:.2} vs nav error {e:.2}");
    // 3. The filter is the truth model here (same error specification), so the true navigation
    //    error and the onboard covariance agree at every event (5 % on each axis: the filter's
    //    linearization point is its own estimate, and it ignores nothing the truth has).
    for ev in [Event::Pdi, Event::TerminalDescent, Event::Touchdown] {
        let r = l.event(ev).expect("event");
        for i in 0..3 {
            let (pt, ph) = (sigma(&r.p_true_rel, i), sigma(&r.p_hat_rel, i));
            assert!((pt / ph - 1.0).abs() < 0.05, "{ev:?} axis {i}: true {pt:.3} vs filter {ph:.3}");
        }
    }
    // 4. Contact: the height above the site at touchdown is zero in every run, so its dispersion
    //    vanishes (to the 1e-3 m of the shaping's round-off); the horizontal footprint does not.
    let td = l.event(Event::Touchdown).expect("touchdown");
    let lf = td.landing_frame.as_ref().expect("landing-frame blocks");
    assert!(sigma(&lf.position, 2) < 1e-3, "height dispersion at contact {:.3e}", sigma(&lf.position, 2));
    assert!(sigma(&lf.position, 0) > 1.0 && sigma(&lf.position, 1) > 1.0);
    assert!(l.min_rel_eigenvalue > -PSD_TOL);
}

/// The error budget is exact: the closed loop is linear in the dispersions and the groups are
/// independent, so their variances add up to the full run's (1e-6: round-off of ~1e5 operations;
/// a source missed by every group, or counted twice, would be off by its whole share).
#[test]
fn budget_groups_add_up_to_the_full_run() {
    let s = sim::scenario::baseline();
    let b = covariance::budget::budget(&s, &Options::default()).expect("budget runs");
    eprintln!("{}", covariance::budget::text(&b));
    assert_eq!(b.groups.len(), 9);
    assert!(b.rss_mismatch < 1e-6, "RSS of the groups differs from the full run by {:.3e}", b.rss_mismatch);
    // Every group contributes somewhere, and the touchdown footprint is the TRN's (its map error
    // and noise set the last position fix).
    for g in &b.groups {
        assert!(g.sigma3.iter().any(|&v| v > 0.0), "group {} contributes nothing", g.group);
    }
    let i = b.quantities.iter().position(|q| q.starts_with("touchdown position downrange")).unwrap();
    let trn = b.groups.iter().find(|g| g.group == "trn").unwrap().sigma3[i];
    assert!(trn / b.all.sigma3[i] > 0.9, "TRN share of the touchdown footprint {:.2}", trn / b.all.sigma3[i]);
}

/// The trade studies' cases are valid scenarios of the sizes the thesis gives (Table 8.5: 36).
#[test]
fn trade_studies_have_their_cases() {
    use covariance::trade::{Study, case_count, cases};
    let s = sim::scenario::baseline();
    assert_eq!(case_count(Study::MultiParameter, &s).unwrap(), 36);
    assert_eq!(case_count(Study::ThrustAccel, &s).unwrap(), 8);
    assert_eq!(case_count(Study::InertialNav, &s).unwrap(), 9);
    assert!(case_count(Study::TrnAltitude, &s).unwrap() >= 8);
    // "No trigger" is the time trigger at the reference PDI time.
    let c = cases(Study::MultiParameter, &s, 3328.72).unwrap();
    let untriggered = c.iter().filter(|c| c.scenario.pdi.trigger == interfaces::scenario::PdiTrigger::Time).count();
    assert_eq!(untriggered, 18);
    assert!(Study::from_name("nope").is_err());
}
