//! Linear covariance analysis on the baseline: the onboard covariance it predicts equals the one
//! the flight software carries on the noise-free reference; the PDI shaping has the property the
//! thesis uses to validate it; C_A stays positive semi-definite (asserted inside the run at every
//! covariance epoch, `Options::check_psd`).
//!
//! The expensive computations several tests read (the baseline runs, the reference flight, the
//! recordings, the budget) run once per test binary: each is a `OnceLock` helper below.

use covariance::engine::Numerics;
use covariance::engine::{Event, PSD_TOL};
use covariance::{LinCov, Options, Tape, run};
use harness::closed_loop::Trajectory;
use std::sync::OnceLock;

fn sigma(c: &[[f64; 3]; 3], i: usize) -> f64 {
    c[i][i].max(0.0).sqrt()
}

/// The baseline run with C_A's semi-definiteness checked every second of flight (the run fails if
/// it is lost).
fn checked_run() -> &'static LinCov {
    static RUN: OnceLock<LinCov> = OnceLock::new();
    RUN.get_or_init(|| {
        let opts = Options { check_psd_every_s: Some(1.0), ..Options::default() };
        run(&tests::baseline(), &opts).expect("LinCov runs to touchdown with C_A positive semi-definite")
    })
}

/// The baseline run with the default options (the steps streamed to a replay thread as the maps
/// arrive).
fn default_run() -> &'static LinCov {
    static RUN: OnceLock<LinCov> = OnceLock::new();
    RUN.get_or_init(|| run(&tests::baseline(), &Options::default()).expect("baseline"))
}

/// The baseline run without the trigger's covariance shaping.
fn unshaped_run() -> &'static LinCov {
    static RUN: OnceLock<LinCov> = OnceLock::new();
    RUN.get_or_init(|| {
        run(&tests::baseline(), &Options { shaping: false, ..Options::default() })
            .expect("baseline without the trigger shaping")
    })
}

/// The baseline's maps composed in order on the recording thread and applied at once.
fn in_order_run() -> &'static LinCov {
    static RUN: OnceLock<LinCov> = OnceLock::new();
    RUN.get_or_init(|| {
        let opts = Options::default();
        run(&tests::baseline(), &Options { numerics: Numerics { sequential: true, ..opts.numerics }, ..opts })
            .expect("base run")
    })
}

/// The baseline's noise-free reference flight.
fn reference() -> &'static Trajectory {
    static TRAJ: OnceLock<Trajectory> = OnceLock::new();
    TRAJ.get_or_init(|| harness::closed_loop::fly_reference(&tests::baseline()).expect("reference"))
}

/// The baseline's reference recorded with the default options (maps composed in parallel, steps
/// replayed after the flight).
fn plain_tape() -> &'static Tape {
    static TAPE: OnceLock<Tape> = OnceLock::new();
    TAPE.get_or_init(|| Tape::record(&tests::baseline(), &Options::default()).expect("the base reference records"))
}

/// The baseline's reference recorded with maps that keep each kind of process noise apart.
fn split_noise_tape() -> &'static Tape {
    static TAPE: OnceLock<Tape> = OnceLock::new();
    TAPE.get_or_init(|| {
        let opts = Options::default();
        Tape::record(&tests::baseline(), &Options { numerics: opts.numerics.split(), ..opts })
            .expect("the reference records")
    })
}

/// P̂ equals the flight software's covariance along the whole trajectory (every diagonal element
/// wherever the covariance changes: each epoch, update and model reset, ~6,000 points). The
/// recording listens to the flight software (`fsw::observe`): the replay restores the flight
/// filter's own interval state before each epoch, switch and update and applies the flight's own
/// Jacobians and noise, so it makes the same floating-point operations on the same operands and
/// the two are equal exactly. Any difference means the replay no longer runs the flight's
/// arithmetic.
#[test]
fn onboard_covariance_equals_the_flight_softwares_exactly() {
    let l = checked_run();
    let d = l.p_hat_vs_fsw_max_rel.expect("the run's own reference");
    eprintln!("P̂ vs fsw: {d:.3e}");
    assert_eq!(d, 0.0, "P̂ differs from the flight software's by {d:.3e}");
}

/// The baseline with the HDA imager scanning its final approach ([`tests::baseline_with_hda`]).
fn hda_run() -> &'static LinCov {
    static RUN: OnceLock<LinCov> = OnceLock::new();
    RUN.get_or_init(|| run(&tests::baseline_with_hda(), &Options::default()).expect("baseline with the HDA"))
}

/// With the HDA imager in the filter P̂ still equals the flight software's exactly, and its scans
/// are on the recording: the hazard-relative navigation error at touchdown is cut from the
/// baseline's (TRN and altimeter only) to decimetres.
#[test]
fn onboard_covariance_equals_the_flight_softwares_exactly_with_the_hda() {
    let l = hda_run();
    let d = l.p_hat_vs_fsw_max_rel.expect("the run's own reference");
    assert_eq!(d, 0.0, "P̂ differs from the flight software's by {d:.3e}");
    let horizontal = |l: &LinCov| {
        let td = l.event(Event::Touchdown).and_then(|r| r.landing_frame.clone()).expect("touchdown blocks");
        (sigma(&td.relative_nav_error, 0), sigma(&td.relative_nav_error, 1))
    };
    let (with, without) = (horizontal(l), horizontal(default_run()));
    eprintln!("hazard-relative navigation error at touchdown, 1σ: {with:?} m with the HDA, {without:?} m without");
    // Table 7.4's imager: 0.136 m noise and bias per axis (1σ) and 1e-4 of the ~100 m to go at
    // its last scan (30 m) in scale and alignment; the last 30 s of terminal descent on the IMU
    // and velocimeter add to it. Below 0.5 m, where the baseline's is metres.
    assert!(with.0 < 0.5 && with.1 < 0.5, "with the HDA: {with:?}");
    assert!(without.0 > 3.0 * with.0 && without.1 > 3.0 * with.1, "without the HDA: {without:?}");
}

/// The imager measures the position relative to the site itself, so the site's inertial
/// (map-tie) error cancels in the hazard-relative navigation error. With the TRN off (the
/// imager the only sensor relative to the site), the map tie is raised from 33.3 m to 333 m per
/// horizontal axis (1σ) and the part of that increase that reaches the hazard-relative error at
/// touchdown, `√(σ_wide² − σ_nominal²) / √(333² − 33.3²)`, is measured: without the imager all of
/// it does (1 ± 0.1; measured 1.000), with it less than 1e-3 of it (measured 1.6e-4 downrange,
/// 3.6e-4 crossrange: 0.30 → 0.31 and 0.32 m), while the inertial position error grows by most
/// of it either way. What little passes is not in the
/// measurement but in the dynamics: the filter computes gravity at its inertial position, and an
/// inertial error δr tilts it by δr/R (1.7e-4 m/s² horizontally at 182 m), which over the ~30 s
/// from the last scan (30 m) to contact is ½·1.7e-4·30² ≈ 0.08 m per axis (measured in
/// quadrature: 0.05 m downrange, 0.12 m crossrange, where the inertial error is 269 m).
#[test]
fn the_map_tie_error_cancels_in_the_hazard_relative_error() {
    let no_trn = |mut s: interfaces::scenario::Scenario| {
        (s.sensors.trn.min_altitude_km, s.sensors.trn.max_altitude_km) = (1000.0, 1000.0);
        s
    };
    let wide_tie = |mut s: interfaces::scenario::Scenario| {
        s.initial_conditions.site_horizontal_m *= 10.0;
        s.initial_conditions.site_vertical_m *= 10.0;
        s
    };
    let with = no_trn(tests::baseline_with_hda());
    let mut without = with.clone();
    without.sensors.hda = None;
    let at = |s: &interfaces::scenario::Scenario| {
        let l = run(s, &Options::default()).expect("LinCov");
        l.event(Event::Touchdown).cloned().expect("touchdown")
    };
    let (a, b) = (at(&with), at(&wide_tie(with.clone())));
    let (c, d) = (at(&without), at(&wide_tie(without)));
    let tie = with.initial_conditions.site_horizontal_m;
    let added = tie * (100f64 - 1.0).sqrt();
    let passed = |x: f64, y: f64| (y * y - x * x).max(0.0).sqrt() / added;
    for i in 0..2 {
        let (ra, rb) = (sigma(&a.p_true_rel, i), sigma(&b.p_true_rel, i));
        let (pa, pb) = (sigma(&a.p_true_pos, i), sigma(&b.p_true_pos, i));
        let (rc, rd) = (sigma(&c.p_true_rel, i), sigma(&d.p_true_rel, i));
        let (with_imager, without_imager, inertial) = (passed(ra, rb), passed(rc, rd), passed(pa, pb));
        eprintln!(
            "axis {i}: hazard-relative with the imager {ra:.4} → {rb:.4} m ({with_imager:.2e} of the tie passes), \
             without it {rc:.2} → {rd:.2} m ({without_imager:.3}); inertial {pa:.2} → {pb:.2} m ({inertial:.3})"
        );
        assert!(with_imager < 1e-3, "axis {i}: with the imager {with_imager:.3e} of the map tie passes");
        assert!((without_imager - 1.0).abs() < 0.1, "axis {i}: without the imager {without_imager:.3} passes");
        assert!(inertial > 0.5, "axis {i}: the inertial error takes {inertial:.3} of the map tie");
    }
}

/// Right after the great-circle-triggered PDI the estimated range is exactly the trigger value,
/// so the true downrange position dispersion relative to the site is the downrange relative
/// navigation error (thesis section 8.2). 1 %: the trigger's gradient is along the great circle,
/// the LVLH downrange axis along the velocity; they differ by the crossrange component of the
/// approach geometry.
#[test]
fn pdi_shaping_makes_the_downrange_dispersion_the_downrange_navigation_error() {
    let l = checked_run();
    assert!(l.shaped);
    let pdi = l.event(Event::Pdi).expect("PDI record");
    let (d, e) = (sigma(&pdi.d_true_rel, 0), sigma(&pdi.p_true_rel, 0));
    eprintln!("PDI downrange: dispersion 3σ {:.1} m, relative nav error 3σ {:.1} m", 3.0 * d, 3.0 * e);
    assert!((d / e - 1.0).abs() < 0.01, "downrange dispersion {d:.2} vs nav error {e:.2}");
}

/// The filter is the truth model here (same error specification), so the true navigation error
/// and the onboard covariance agree at every event (5 % on each axis: the filter's linearization
/// point is its own estimate, and it ignores nothing the truth has).
#[test]
fn true_navigation_error_agrees_with_the_onboard_covariance_at_every_event() {
    let l = checked_run();
    for ev in [Event::Pdi, Event::TerminalDescent, Event::Touchdown] {
        let r = l.event(ev).expect("event");
        for i in 0..3 {
            let (pt, ph) = (sigma(&r.p_true_rel, i), sigma(&r.p_hat_rel, i));
            eprintln!("{ev:?} axis {i}: true {pt:.3} vs filter {ph:.3} ({:+.2} %)", 100.0 * (pt / ph - 1.0));
            assert!((pt / ph - 1.0).abs() < 0.05, "{ev:?} axis {i}: true {pt:.3} vs filter {ph:.3}");
        }
    }
}

/// Contact: the height above the site at touchdown is zero in every run, so its dispersion
/// vanishes (to the 1e-3 m of the shaping's round-off); the horizontal footprint does not.
#[test]
fn height_dispersion_vanishes_at_contact_and_the_footprint_does_not() {
    let td = checked_run().event(Event::Touchdown).expect("touchdown");
    let lf = td.landing_frame.as_ref().expect("landing-frame blocks");
    let [x, y, z] = [0, 1, 2].map(|i| sigma(&lf.position, i));
    eprintln!("landing-frame position σ at contact: {x:.3} m, {y:.3} m, height {z:.3e} m");
    assert!(z < 1e-3, "height dispersion at contact {z:.3e}");
    assert!(x > 1.0 && y > 1.0);
}

/// C_A stays positive semi-definite: the run checks it every second of flight (and at every
/// event) and returns an error if it is lost, which `checked_run` turns into this test's failure.
/// (The check itself against the dense criterion: `covariance/src/engine/tests.rs`.)
#[test]
fn c_a_stays_positive_semi_definite() {
    let l = checked_run();
    eprintln!("min scaled eigenvalue at events {:.3e} (tolerance {PSD_TOL:.0e})", l.min_rel_eigenvalue);
}

/// The reference flight alone, which `lander bench --lincov` times as the floor of a run, is the
/// loop the recording flies: the same PDI, contact and frame count, exactly.
#[test]
fn reference_flight_alone_is_the_recordings_loop() {
    let l = checked_run();
    let td = l.event(Event::Touchdown).expect("touchdown");
    let f = covariance::reference_flight(&tests::baseline()).expect("the reference reaches the surface");
    assert_eq!((f.t_pdi_s, f.frames), (l.t_pdi_s, l.frames), "the reference flight differs from the recording's");
    assert_eq!(f.t_contact_s, Some(td.t_s), "contact time");
}

fn baseline_budget() -> &'static covariance::budget::Budget {
    static BUDGET: OnceLock<covariance::budget::Budget> = OnceLock::new();
    BUDGET.get_or_init(|| {
        let b = covariance::budget::budget(&tests::baseline(), &Options::default()).expect("budget runs");
        eprintln!("{}", covariance::budget::text(&b));
        b
    })
}

/// The error budget is exact: the closed loop is linear in the dispersions and the groups are
/// independent, so their variances add up to the full run's (1e-6: round-off of ~1e5 operations;
/// a source missed by every group, or counted twice, would be off by its whole share).
#[test]
fn budget_groups_add_up_to_the_full_run() {
    let b = baseline_budget();
    eprintln!("RSS of the groups vs the full run: {:.3e}", b.rss_mismatch);
    assert_eq!(b.groups.len(), 10);
    assert!(b.rss_mismatch < 1e-6, "RSS of the groups differs from the full run by {:.3e}", b.rss_mismatch);
}

/// Every group of the budget contributes somewhere.
#[test]
fn every_budget_group_contributes() {
    for g in &baseline_budget().groups {
        eprintln!("group {}: largest 3σ {:.3e}", g.group, g.sigma3.iter().copied().fold(0.0, f64::max));
        assert!(g.sigma3.iter().any(|&v| v > 0.0), "group {} contributes nothing", g.group);
    }
}

/// The touchdown footprint is the TRN fixes': the map error they see (distance-correlated, the
/// larger part: 90 % of the downrange variance) and the lidar's own errors (7 %) set the last
/// position fix, together over 95 % of its variance (the velocimeter has most of the rest); the
/// map error alone over 80 %, so a faster TRN cycle (more, less correlated fixes) is what shrinks
/// it.
#[test]
fn trn_sets_the_touchdown_footprint() {
    let b = baseline_budget();
    let i = b.quantities.iter().position(|q| q.starts_with("touchdown position downrange")).unwrap();
    let share = |g: &str| b.groups.iter().find(|x| x.group == g).unwrap().sigma3[i].powi(2) / b.all.sigma3[i].powi(2);
    let (trn, map) = (share("trn"), share("map"));
    eprintln!("variance shares of the touchdown footprint: map {map:.3}, TRN lidar {trn:.3}");
    assert!(trn + map > 0.95, "TRN and map share of the touchdown footprint's variance {:.3}", trn + map);
    assert!(map > 0.8, "map share of the touchdown footprint's variance {map:.3}");
}

/// Largest difference of the variances (diagonals of every block: `Record::blocks`) of two runs' records,
/// relative to the same variance in a third run `full` (every error source on): the scale a
/// budget's contributions are read against. As in `LinCov::max_rel_difference`, a σ of `full`
/// below 1e-6 of its block's largest is round-off and not compared (the height at contact,
/// shaped out).
fn max_var_diff_of_full(a: &LinCov, b: &LinCov, full: &LinCov) -> f64 {
    let vars =
        |r: &covariance::Record| -> Vec<[f64; 3]> { r.blocks().iter().map(|c| [c[0][0], c[1][1], c[2][2]]).collect() };
    assert_eq!(a.records.len(), full.records.len());
    assert_eq!(b.records.len(), full.records.len());
    let mut m = 0.0f64;
    for ((ra, rb), rf) in a.records.iter().zip(&b.records).zip(&full.records) {
        for ((ba, bb), bf) in vars(ra).into_iter().zip(vars(rb)).zip(vars(rf)) {
            let top = bf.iter().copied().fold(0.0, f64::max);
            for i in 0..3 {
                if bf[i] > 1e-12 * top {
                    m = m.max((ba[i] - bb[i]).abs() / bf[i]);
                }
            }
        }
    }
    m
}

/// One recording whose maps keep each kind of process noise apart serves every selection of
/// sources (the budget records once). With every group on it equals the default run to 1e-7 of
/// its variances, the scale the budget is read against: the kinds of noise are summed per map
/// instead of per frame, which is round-off, amplified where a variance is the difference of much
/// larger ones (the attitude navigation error, σ 6.9e-5 rad against attitude dispersions of
/// 0.14 rad).
#[test]
fn split_noise_recording_with_every_group_on_equals_the_default_run() {
    use covariance::sources::Sources;
    let s = tests::baseline();
    let full = default_run();
    let all = split_noise_tape().replay_sources(&s, Sources::all()).expect("replay");
    let d = max_var_diff_of_full(&all, full, full);
    eprintln!("every group on, split-noise recording vs the default run: {d:.3e}");
    assert!(d < 1e-7, "split-noise recording differs from the default run by {d:.3e}");
}

/// A group with process noise (the actuators' and the IMU's two kinds and the gravity's, with
/// their Markov processes) replayed alone on the split-noise recording equals that group's own
/// run to 1e-7 of the full run's variance, the scale the budget is read against (round-off, as
/// with every group on). A group whose noise were dropped or counted twice would be off by its
/// whole share.
#[test]
fn a_noise_group_replayed_on_the_split_noise_recording_equals_its_own_run() {
    use covariance::sources::{Group, Sources};
    let s = tests::baseline();
    let opts = Options::default();
    for g in [Group::Actuators, Group::Imu, Group::Gravity] {
        let sources = Sources::only(g);
        let replayed = split_noise_tape().replay_sources(&s, sources).expect("replay");
        let own = run(&s, &Options { sources, ..opts }).expect("own run");
        let d = max_var_diff_of_full(&replayed, &own, default_run());
        eprintln!("group {} alone, split-noise recording vs its own run: {d:.3e} of the full run", g.name());
        assert!(d < 1e-7, "group {} replayed differs from its own run by {d:.3e}", g.name());
    }
}

/// A group with no process noise (the TRN's) adds none to the split-noise recording's maps, and
/// replayed there equals its own run bit for bit.
#[test]
fn a_group_without_process_noise_replays_on_the_split_noise_recording_bit_for_bit() {
    use covariance::sources::{Group, Sources};
    let s = tests::baseline();
    let trn = Sources::only(Group::Trn);
    assert_eq!(
        split_noise_tape().replay_sources(&s, trn).expect("replay"),
        run(&s, &Options { sources: trn, ..Options::default() }).expect("own run")
    );
}

/// A recording that weights its noise by its own sources replays them, and refuses others.
#[test]
fn a_recording_weighting_its_noise_by_its_sources_refuses_other_selections() {
    use covariance::sources::{Group, Sources};
    let s = tests::baseline();
    assert!(plain_tape().replay_sources(&s, Sources::only(Group::Imu)).is_err());
    assert!(plain_tape().replay_sources(&s, Sources::all()).is_ok());
}

/// A finding the thesis states (section 8.4), on this model: the main engine's errors have "a
/// fairly small influence on the overall performance". From perfect to the large case (1 % scale,
/// 10 mrad, 10 mm/s²) the 3σ ΔV dispersion and touchdown footprint change by less than 2 %, with
/// and without the trigger. The largest case (Table 8.4 as corrected: 2 %, 20 mrad, 20 mm/s²;
/// printed 0.2 rad and 0.2 m/s²) must still show and still be small: the ΔV dispersion at contact
/// grows step by step from perfect to largest, by 2-10 % in all (about 4 % here; at the fixed
/// times the thesis reads it, under 2 %). If the engine errors did not reach the dispersions at
/// all, the lower bound would fail; the upper one is the thesis' "fairly small".
#[test]
fn thesis_finding_the_main_engines_errors_matter_little() {
    use covariance::trade::{Study, run_study};
    let r = run_study(Study::ThrustAccel, &tests::baseline(), &Options::default(), &|| {}).expect("study runs");
    let value = |case: &str, trig: &str, name: &str| {
        let c = r.cases.iter().find(|c| c.params.iter().map(|(_, v)| v.as_str()).eq([case, trig])).expect("case");
        c.values.iter().find(|(n, _)| n == name).expect("value").1
    };
    for trig in ["none", "great circle"] {
        for name in [
            "ΔV at terminal descent [m/s]",
            "ΔV at nominal touchdown [m/s]",
            "ΔV at contact [m/s]",
            "touchdown position DR [m]",
            "touchdown position CR [m]",
        ] {
            let perfect = value("perfect", trig, name);
            for case in ["nominal", "large"] {
                let v = value(case, trig, name);
                eprintln!("{trig}, {name}: {case} {v:.3} vs perfect {perfect:.3}");
                assert!((v / perfect - 1.0).abs() < 0.02, "{trig}, {name}: {case} {v:.3} vs perfect {perfect:.3}");
            }
        }
        let dv: Vec<f64> =
            ["perfect", "nominal", "large", "largest"].iter().map(|c| value(c, trig, "ΔV at contact [m/s]")).collect();
        eprintln!("{trig}, ΔV dispersion perfect → largest: {dv:.3?}");
        assert!(
            dv.windows(2).all(|w| w[1] >= w[0]),
            "{trig}: ΔV dispersion not growing with the engine errors: {dv:?}"
        );
        let grown = dv[3] / dv[0] - 1.0;
        assert!(
            grown > 0.02 && grown < 0.10,
            "{trig}: the largest engine errors change the ΔV dispersion by {grown:.3}"
        );
    }
}

/// A finding the thesis states (section 8.3), on this model: TRN "eliminates a large majority of
/// the relative navigation error" once it fixes. From PDI to the start of terminal descent, the
/// downrange and crossrange relative navigation errors fall by more than 90 %.
#[test]
fn thesis_finding_trn_removes_most_of_the_navigation_error() {
    let l = default_run();
    let (pdi, td) = (l.event(Event::Pdi).expect("PDI"), l.event(Event::TerminalDescent).expect("terminal descent"));
    for i in 0..2 {
        let (a, b) = (sigma(&pdi.p_true_rel, i), sigma(&td.p_true_rel, i));
        eprintln!("relative nav error axis {i}: PDI {:.1} m, terminal descent {:.1} m (3σ)", 3.0 * a, 3.0 * b);
        assert!(
            b < 0.1 * a,
            "axis {i}: TRN removes only {:.0} % of the relative navigation error",
            100.0 * (1.0 - b / a)
        );
    }
}

/// When the reference first flies below the altimeter's 30 km ceiling (the plant's window is on
/// the altitude above the mean sphere).
fn below_altimeter_ceiling_s() -> f64 {
    let ceiling = tests::baseline().sensors.altimeter.max_altitude_m;
    reference()
        .samples
        .iter()
        .find(|p| p.x.r_mci.norm() - interfaces::constants::R_MOON_M < ceiling)
        .expect("the reference descends below the altimeter ceiling")
        .time
        .as_secs_f64()
}

/// 3σ of the relative navigation error's altitude component.
fn altitude_error(r: &covariance::Record) -> f64 {
    3.0 * sigma(&r.p_true_rel, 2)
}

/// A finding the thesis states in words (section 8.2; its figures are withheld): "The drop in
/// navigation error at approximately 45 min is the result of the altimeter providing data
/// beginning at an altitude of 30 km." The reference descends through 30 km at about 45 min:
/// within a minute and a half of it (the crossing time is set by the section 8.1 orbit,
/// 100 × 22.5 km from apolune).
#[test]
fn thesis_finding_the_reference_reaches_the_altimeters_30_km_at_about_45_min() {
    let t30 = below_altimeter_ceiling_s();
    eprintln!("reference below the altimeter ceiling at {t30:.0} s ({:.1} min)", t30 / 60.0);
    assert!((t30 / 60.0 - 45.0).abs() < 1.5, "the reference reaches 30 km at {:.1} min", t30 / 60.0);
}

/// Section 8.2's drop at 45 min (above) is the altimeter's: until its first data the relative
/// navigation error's altitude component grows, over the ten minutes before.
#[test]
fn thesis_finding_the_altitude_navigation_error_grows_until_the_altimeter() {
    let t30 = below_altimeter_ceiling_s();
    let l = default_run();
    let before: Vec<&covariance::Record> = l.records.iter().filter(|r| r.t_s > t30 - 600.0 && r.t_s <= t30).collect();
    eprintln!("{} records in the ten minutes before the altimeter's first data", before.len());
    assert!(before.len() > 10, "records before the altimeter's first data");
    for w in before.windows(2) {
        assert!(
            altitude_error(w[1]) > altitude_error(w[0]),
            "the altitude navigation error falls at {:.0} s, before the altimeter",
            w[1].t_s
        );
    }
}

/// Section 8.2's drop at 45 min (above): the altimeter's first samples cut the altitude component
/// of the relative navigation error by over 90 % within a minute (kilometres of altitude error
/// against 5-10 m altimeter noise).
#[test]
fn thesis_finding_the_altimeter_cuts_the_altitude_navigation_error_within_a_minute() {
    let t30 = below_altimeter_ceiling_s();
    let l = default_run();
    let a0 = l
        .records
        .iter()
        .rev()
        .find(|r| r.t_s > t30 - 600.0 && r.t_s <= t30)
        .map(altitude_error)
        .expect("a record before");
    let a1 = l.records.iter().find(|r| r.t_s >= t30 + 60.0).map(altitude_error).expect("a record after");
    eprintln!("3σ altitude navigation error (relative): {a0:.0} m at {t30:.0} s, {a1:.0} m a minute later");
    assert!(a1 < 0.1 * a0, "the altimeter cuts the altitude navigation error by {:.0} % only", 100.0 * (1.0 - a1 / a0));
}

/// The relative change of a σ with the trigger's shaping against the same PDI unshaped.
fn change(a: f64, b: f64) -> f64 {
    a / b - 1.0
}

/// A finding the thesis states in words (section 8.2): at PDI "the downrange position dispersion
/// decreases due to the trigger such that [it] takes the same value as the downrange position
/// navigation error [tested above]. The drop in the range position dispersion is accompanied by a
/// decrease in the altitude rate error". Against the same PDI without the trigger (no shaping):
/// triggering on the estimated range removes the true downrange (orbital phase) dispersion down to
/// the navigation error, by over half; near perilune the radial velocity varies with the phase,
/// so the altitude-rate dispersion correlated with it falls too, by over 20 %.
#[test]
fn thesis_finding_the_trigger_cuts_the_downrange_and_altitude_rate_dispersions() {
    let (p, q) = (default_run().event(Event::Pdi).expect("PDI"), unshaped_run().event(Event::Pdi).expect("PDI"));
    let dr = change(sigma(&p.d_true_pos, 0), sigma(&q.d_true_pos, 0));
    let alt_rate = change(sigma(&p.d_true_vel, 2), sigma(&q.d_true_vel, 2));
    eprintln!("trigger vs none at PDI: downrange {:+.1} %, altitude rate {:+.1} %", 100.0 * dr, 100.0 * alt_rate);
    assert!(dr < -0.5, "the trigger does not shape the downrange dispersion: {:+.1} %", 100.0 * dr);
    assert!(alt_rate < -0.2, "the altitude-rate dispersion does not fall with it: {:+.1} %", 100.0 * alt_rate);
}

/// A finding the thesis states in words (section 8.2): at PDI, apart from the downrange and the
/// altitude rate, "the LVLH dispersions are nearly unchanged" by the trigger. Against the same PDI
/// without the trigger (no shaping), every other LVLH position and velocity component changes by
/// under 5 %: they are nearly uncorrelated with the orbital phase.
#[test]
fn thesis_finding_the_trigger_leaves_the_other_lvlh_dispersions_nearly_unchanged() {
    let (p, q) = (default_run().event(Event::Pdi).expect("PDI"), unshaped_run().event(Event::Pdi).expect("PDI"));
    let others = [
        (&p.d_true_pos, &q.d_true_pos, 1),
        (&p.d_true_pos, &q.d_true_pos, 2),
        (&p.d_true_vel, &q.d_true_vel, 0),
        (&p.d_true_vel, &q.d_true_vel, 1),
    ];
    for (k, (a, b, i)) in others.iter().enumerate() {
        let c = change(sigma(a, *i), sigma(b, *i));
        eprintln!("  other LVLH component {k}: {:+.2} %", 100.0 * c);
        assert!(c.abs() < 0.05, "LVLH component {k} changes by {:+.1} % with the trigger", 100.0 * c);
    }
}

/// The reference coast's out-of-plane response at PDI, per 1 s step of the plant's error
/// processes (they are held over a step): the response of the crossrange position at PDI to a
/// velocity impulse at `τ` is `g(τ) = (r(τ) × r(t_PDI))·n̂ / h` along the Kepler orbit (the plane
/// turns about `r(τ)`; `h = |r × v|`, `n̂` the orbit normal). A frame's velocity increment acts at
/// the frame's middle: the filter integrates the sensed increment with the midpoint rule, and a
/// constant acceleration over the plant's RK4 step moves the position at its end as an impulse at
/// its middle does. So each frame takes the mean of the response (and of the body axes) at its
/// two ends.
struct CoastResponse {
    /// Per step: its start time \[s\], the surface distance covered before it \[m\], and the response
    /// to a unit acceleration held over it, along the orbit normal (`Σ gₖ Δt`) and along each body
    /// axis (`Σ gₖ Rₖᵀ n̂ Δt`).
    steps: Vec<(f64, f64, f64, interfaces::Vec3)>,
    /// `Σ gₖ² Δt` over the coast's frames: the response variance to unit white acceleration.
    white: f64,
}

/// The baseline reference's coast response (`CoastResponse`).
fn coast_response() -> &'static CoastResponse {
    static RESPONSE: OnceLock<CoastResponse> = OnceLock::new();
    RESPONSE.get_or_init(|| {
        let traj = reference();
        let t_pdi = traj.t_pdi_s.expect("PDI");
        let coast: Vec<_> = traj.samples.iter().filter(|p| p.time.as_secs_f64() < t_pdi - 1e-9).collect();
        let end = traj.samples[coast.len()].x;
        let h_vec = end.r_mci.cross(&end.v_mci);
        let (h, n) = (h_vec.norm(), h_vec.normalize());
        let dt = traj.frame_s;
        let per_step = (sim::plant::PARAM_STEP_S / dt).round() as usize;
        let (mut steps, mut white, mut dist) = (Vec::new(), 0.0, 0.0);
        let response = |x: &sim::dynamics::TruthState| x.r_mci.cross(&end.r_mci).dot(&n) / h;
        let along_body = |x: &sim::dynamics::TruthState| x.q_body_to_mci.inverse() * n;
        // Each coast frame with the state at its end (the next sample: the first powered one for
        // the last coast frame).
        let frames: Vec<_> = coast.iter().zip(&traj.samples[1..]).collect();
        for chunk in frames.chunks(per_step) {
            let (t0, s0) = (chunk[0].0.time.as_secs_f64(), dist);
            let (mut normal, mut body) = (0.0, interfaces::Vec3::zeros());
            for (p, q) in chunk {
                let g = 0.5 * (response(&p.x) + response(&q.x));
                normal += g * dt;
                body += 0.5 * (along_body(&p.x) + along_body(&q.x)) * (g * dt);
                white += g * g * dt;
                dist += sim::plant::horizontal_surface_speed(&p.x.r_mci, &p.x.v_mci) * dt;
            }
            steps.push((t0, s0, normal, body));
        }
        CoastResponse { steps, white }
    })
}

/// `Σᵢ Σⱼ aᵢ·aⱼ ρ(i, j)` over the coast's steps: the response variance to a unit Markov process with
/// correlation `ρ` between steps.
fn markov_sum(n: usize, dot: impl Fn(usize, usize) -> f64, rho: impl Fn(usize, usize) -> f64) -> f64 {
    let mut sum = 0.0;
    for i in 0..n {
        for j in 0..n {
            sum += dot(i, j) * rho(i, j);
        }
    }
    sum
}

/// The IMU's share of the crossrange navigation error at PDI (`lander budget` lists the shares)
/// against a hand calculation. In the coast the filter integrates the accelerometers (thesis
/// Eq. 3.63), so the accelerometer bias `b` (30 µg per body axis, Markov with τ = 1e6 s, held
/// over each 1 s step as the plant does) and the velocity random walk drive the out-of-plane
/// navigation error. The out-of-plane response at `t` to a normal velocity impulse at `τ` is
/// `g(τ) = (r(τ) × r(t))·n̂ / h` along the Kepler orbit (the plane turns about `r(τ)`;
/// `h = |r × v|`), and the normal component of the body-fixed bias is `n̂ᵀ R(τ) b`. So the
/// variance is `σ_b² Σᵢ Σⱼ Wᵢ·Wⱼ e^(−|tᵢ − tⱼ| / τ) + q² Σₖ gₖ² Δt`, `Wᵢ = Σ_{k ∈ i} gₖ Rₖᵀ n̂ Δt`,
/// taken here along the reference itself. The IMU's other errors do not reach the coast's position
/// to first order: there is no sensed acceleration for the scale factor and misalignment to act
/// on, and a gyro's attitude error turns only the (first-order) bias. Only the held coast maps'
/// midpoint rule separates the two. Bound 1e-7: it fails if the increments act half a frame off
/// their middle (at the frame's start, the hand sum differs by 4.1e-7: the bias is constant over
/// the coast, so its response moves with the timing), and far under the 5.2e-6 that the velocity
/// random walk's share makes.
#[test]
fn imu_crossrange_error_at_pdi_is_the_orbit_response_to_the_accelerometer_bias() {
    use covariance::sources::{Group, Sources};
    let s = tests::baseline();
    let CoastResponse { steps, white } = coast_response();
    let spec = interfaces::errspec::ErrorSpec::from_scenario(&s);
    let tau = match spec.accel.bias.corr {
        interfaces::errspec::Corr::Time(t) => t,
        other => panic!("the accelerometer bias is time-correlated, not {other:?}"),
    };
    let markov = markov_sum(
        steps.len(),
        |i, j| steps[i].3.dot(&steps[j].3),
        |i, j| (-(steps[i].0 - steps[j].0).abs() / tau).exp(),
    );
    let q = spec.accel.noise;
    let var = spec.accel.bias.sigma.powi(2) * markov + q * q * white;
    let predicted = 3.0 * var.sqrt();
    let l = run(&s, &Options { sources: Sources::only(Group::Imu), ..Options::default() }).expect("IMU only");
    let pdi = l.event(Event::Pdi).expect("PDI");
    let lincov = 3.0 * sigma(&pdi.p_true_rel, 1);
    let rel = (lincov / predicted - 1.0).abs();
    eprintln!(
        "3σ crossrange navigation error at PDI, IMU only: LinCov {lincov:.3} m, by hand {predicted:.3} m \
         (bias {:.3} m, velocity random walk {:.3} m); relative difference {rel:.1e}",
        3.0 * spec.accel.bias.sigma * markov.sqrt(),
        3.0 * q * white.sqrt()
    );
    assert!(rel < 1e-7, "LinCov {lincov:.3} m against {predicted:.3} m");
}

/// Two-body state after `t` seconds from `(r0, v0)`: universal-variable Kepler (Stumpff
/// functions, Newton on the universal anomaly). An independent propagator for the check below.
fn kepler(r0: &interfaces::Vec3, v0: &interfaces::Vec3, t: f64) -> (interfaces::Vec3, interfaces::Vec3) {
    let mu = interfaces::constants::MU_MOON_M3_S2;
    let sq = mu.sqrt();
    let stumpff = |z: f64| -> (f64, f64) {
        if z > 1e-8 {
            let q = z.sqrt();
            ((1.0 - q.cos()) / z, (q - q.sin()) / (q * z))
        } else if z < -1e-8 {
            let q = (-z).sqrt();
            ((q.cosh() - 1.0) / -z, (q.sinh() - q) / (q * -z))
        } else {
            (0.5, 1.0 / 6.0)
        }
    };
    let r0n = r0.norm();
    let vr0 = r0.dot(v0) / r0n;
    let alpha = 2.0 / r0n - v0.dot(v0) / mu;
    let mut chi = sq * alpha.abs() * t;
    for _ in 0..60 {
        let z = alpha * chi * chi;
        let (c, s) = stumpff(z);
        let f = r0n * vr0 / sq * chi * chi * c + (1.0 - alpha * r0n) * chi.powi(3) * s + r0n * chi - sq * t;
        let df = r0n * vr0 / sq * chi * (1.0 - z * s) + (1.0 - alpha * r0n) * chi * chi * c + r0n;
        let step = f / df;
        chi -= step;
        if step.abs() < 1e-12 * chi.abs().max(1.0) {
            break;
        }
    }
    let z = alpha * chi * chi;
    let (c, s) = stumpff(z);
    let f = 1.0 - chi * chi / r0n * c;
    let g = t - chi.powi(3) * s / sq;
    let r = r0 * f + v0 * g;
    let rn = r.norm();
    let fdot = sq / (rn * r0n) * (alpha * chi.powi(3) * s - chi);
    let gdot = 1.0 - chi * chi / rn * c;
    (r, r0 * fdot + v0 * gdot)
}

/// The coast with only the initial conditions on, to 2,701 s (before the altimeter's first data):
/// LinCov with the coast's maps held and frame by frame, and the two-body transition of the
/// initial errors from an independent orbit model at the last record before 2,700 s.
struct KeplerCoast {
    held: LinCov,
    exact: LinCov,
    /// Distance between Kepler's and the plant reference's position at that record \[m\].
    kepler_vs_reference_m: f64,
    /// `Φ(t, 0) P₀ Φ(t, 0)ᵀ`'s position and velocity blocks in the LVLH axes at that record.
    pos: interfaces::Mat3,
    vel: interfaces::Mat3,
}

fn at_2700(l: &LinCov) -> covariance::Record {
    l.records.iter().rev().find(|r| r.t_s <= 2700.0).cloned().expect("a record before the altimeter")
}

fn kepler_coast() -> &'static KeplerCoast {
    static COAST: OnceLock<KeplerCoast> = OnceLock::new();
    COAST.get_or_init(|| {
        use covariance::sources::{Group, Sources};
        use nalgebra::{SMatrix, Vector6};
        let mut s = tests::baseline();
        s.time.max_flight_time_s = 2701.0;
        let initial = Options { sources: Sources::only(Group::Initial), ..Options::default() };
        let held = run(&s, &initial).expect("initial only");
        let exact = run(&s, &Options { numerics: Numerics { hold_coast: false, ..initial.numerics }, ..initial })
            .expect("initial only, frame by frame");
        let rec = at_2700(&held);
        let traj = harness::closed_loop::fly_reference(&s).expect("reference");
        let (x0, frame) = (traj.samples[0].x, traj.frame_s);
        let xt = traj.samples[(rec.t_s / frame).round() as usize].x;
        assert!((traj.samples[(rec.t_s / frame).round() as usize].time.as_secs_f64() - rec.t_s).abs() < 1e-6);
        let state = |d: &Vector6<f64>| {
            let (r, v) = kepler(&(x0.r_mci + d.fixed_rows::<3>(0)), &(x0.v_mci + d.fixed_rows::<3>(3)), rec.t_s);
            Vector6::new(r.x, r.y, r.z, v.x, v.y, v.z)
        };
        let mut phi = SMatrix::<f64, 6, 6>::zeros();
        for j in 0..6 {
            let h = if j < 3 { 1.0 } else { 1e-3 };
            let mut d = Vector6::zeros();
            d[j] = h;
            let (p, m) = (state(&d), state(&-d));
            phi.set_column(j, &((p - m) / (2.0 * h)));
        }
        let (rk, _) = kepler(&x0.r_mci, &x0.v_mci, rec.t_s);
        let spec = interfaces::errspec::ErrorSpec::from_scenario(&s);
        let p0 = fsw::partition::initial_covariance(&spec, &harness::initial_estimate(&s));
        let (ip, iv) = (fsw::nav::idx::POS, fsw::nav::idx::VEL);
        let p0rv = SMatrix::<f64, 6, 6>::from_fn(|i, j| {
            let a = if i < 3 { ip + i } else { iv + i - 3 };
            let b = if j < 3 { ip + j } else { iv + j - 3 };
            p0[(a, b)]
        });
        let pt = phi * p0rv * phi.transpose();
        let lv = interfaces::conventions::lvlh_to_mci(&xt.r_mci, &xt.v_mci);
        KeplerCoast {
            held,
            exact,
            kepler_vs_reference_m: (rk - xt.r_mci).norm(),
            pos: lv.transpose() * pt.fixed_view::<3, 3>(0, 0) * lv,
            vel: lv.transpose() * pt.fixed_view::<3, 3>(3, 3) * lv,
        }
    })
}

/// Largest relative difference of LinCov's 1σ (the true dispersion and the navigation error,
/// position and velocity, each LVLH axis) from the two-body transition's at the record before
/// 2,700 s.
fn worst_against_kepler(l: &LinCov, label: &str) -> f64 {
    let k = kepler_coast();
    let rec = at_2700(l);
    let mut worst: f64 = 0.0;
    for i in 0..3 {
        for (name, lincov, kep) in [
            ("D_true position", sigma(&rec.d_true_pos, i), k.pos[(i, i)].sqrt()),
            ("P_true position", sigma(&rec.p_true_pos, i), k.pos[(i, i)].sqrt()),
            ("D_true velocity", sigma(&rec.d_true_vel, i), k.vel[(i, i)].sqrt()),
            ("P_true velocity", sigma(&rec.p_true_vel, i), k.vel[(i, i)].sqrt()),
        ] {
            let rel = (lincov / kep - 1.0).abs();
            worst = worst.max(rel);
            eprintln!(
                "{label}: t {:.0} s, {name} axis {i}: LinCov 3σ {:.4}, Kepler 3σ {:.4} ({rel:.1e})",
                rec.t_s,
                3.0 * lincov,
                3.0 * kep
            );
        }
    }
    worst
}

/// The independent orbit model of the coast checks below (a universal-variable Kepler
/// propagator) reproduces the plant's reference to a metre over the coast.
#[test]
fn kepler_reproduces_the_reference_coast_to_a_metre() {
    let d = kepler_coast().kepler_vs_reference_m;
    eprintln!("Kepler and the reference differ by {d:.3} m at 2,700 s");
    assert!(d < 1.0, "Kepler and the reference differ by {d:.3} m");
}

/// The coast's covariance propagation end to end against an independent orbit model. With only
/// the initial conditions on, the filter (star tracker only, before the altimeter's first data at
/// 2,747 s) never corrects position, so the true dispersion and the navigation error at `t` are
/// both `Φ(t, 0) P₀ Φ(t, 0)ᵀ`, `Φ` the two-body transition from the start: here by central
/// differences of a universal-variable Kepler propagator, not of the plant. LinCov composes
/// 135,000 frames of the plant's RK4 tangent maps, held in 5 s blocks (midpoint rule); 2.5e-4 on
/// each LVLH σ is the coast holding's difference from frame by frame over the whole run (2.4e-4,
/// the largest of the coast's records; `lander bench --lincov`). The run stops at 2,701 s.
#[test]
fn coast_covariance_with_held_maps_equals_the_two_body_transition_of_the_initial_errors() {
    let w = worst_against_kepler(&kepler_coast().held, "held");
    eprintln!("held: largest relative difference {w:.2e}");
    assert!(w < 2.5e-4, "LinCov (held coast maps) differs from the two-body transition by {w:.2e}");
}

/// As above with every coast frame linearized: LinCov's 135,000 composed RK4 tangent maps equal
/// the two-body transition of the initial errors to the accuracy of RK4 at 20 ms and of the
/// central differences against Kepler. Bound 1e-8: far under any error of the tangent maps
/// themselves, which compounds over the 135,000 frames. The run stops at 2,701 s.
#[test]
fn coast_covariance_frame_by_frame_equals_the_two_body_transition_of_the_initial_errors() {
    let w = worst_against_kepler(&kepler_coast().exact, "frame by frame");
    eprintln!("frame by frame: largest relative difference {w:.2e}");
    assert!(w < 1e-8, "LinCov (frame by frame) differs from the two-body transition by {w:.2e}");
}

/// The site's bookkeeping: with only the site's initial error on (33.3 m horizontal, 3.33 m
/// vertical, in the site's east-north-up axes), nothing before PDI measures the vehicle against
/// the site (the altimeter's terrain is site-relative only within 0.5 km of it, the TRN starts
/// at 6 km altitude), so at PDI the relative navigation error and the relative dispersion are the
/// site's error itself: its covariance, turned with the Moon for the 3,330 s coast, in the
/// vehicle's LVLH axes 500 km from the site (16.5° of arc: the site's vertical error shows in
/// the vehicle's downrange). 1e-9 of the largest entry: round-off of the frames' rotations.
#[test]
fn site_error_alone_is_the_relative_error_at_pdi() {
    use covariance::sources::{Group, Sources};
    let s = tests::baseline();
    let l = run(&s, &Options { sources: Sources::only(Group::Site), ..Options::default() }).expect("site only");
    let pdi = l.event(Event::Pdi).expect("PDI");
    let at = reference().samples.iter().find(|p| (p.time.as_secs_f64() - pdi.t_s).abs() < 1e-6).expect("the PDI frame");
    let spec = interfaces::errspec::ErrorSpec::from_scenario(&s);
    let [h, v] = spec.ic_site_m;
    let e = interfaces::conventions::enu_axes(&at.r_site_mci);
    let lv = interfaces::conventions::lvlh_to_mci(&at.x.r_mci, &at.x.v_mci);
    let want = lv.transpose()
        * e
        * interfaces::Mat3::from_diagonal(&interfaces::Vec3::new(h * h, h * h, v * v))
        * e.transpose()
        * lv;
    let scale = want.abs().max();
    let mut worst: f64 = 0.0;
    for (name, got) in [("P_true", &pdi.p_true_rel), ("D_true", &pdi.d_true_rel)] {
        for i in 0..3 {
            for j in 0..3 {
                // The crossrange axis' sign is a convention; the entries' magnitudes are not.
                let d = (got[i][j].abs() - want[(i, j)].abs()).abs() / scale;
                worst = worst.max(d);
            }
        }
        eprintln!(
            "{name} relative at PDI, 3σ DR/CR/UP: {:.3} {:.3} {:.3} m (site error by hand: {:.3} {:.3} {:.3} m)",
            3.0 * sigma(got, 0),
            3.0 * sigma(got, 1),
            3.0 * sigma(got, 2),
            3.0 * want[(0, 0)].sqrt(),
            3.0 * want[(1, 1)].sqrt(),
            3.0 * want[(2, 2)].sqrt()
        );
    }
    eprintln!("largest difference {worst:.2e} of the largest entry");
    assert!(worst < 1e-9, "the relative blocks differ from the site's error by {worst:.2e} of the largest entry");
}

/// The gravity group's crossrange error at PDI against a hand calculation: the distance-correlated
/// gravity disturbance (2 mGal, 400 km; the plant holds it over each 1 s step and advances it
/// exactly over the surface distance covered, Eq. 3.40) and the white random acceleration
/// (0.4 and 0.01 mm/s/√s), through the orbit's out-of-plane response `g(τ) = (r(τ) × r(t))·n̂ / h`
/// (as in the accelerometer check above). Nothing observes the crossrange position in the coast
/// (the altimeter, from about 45 min, sees the altitude, and the motion along the orbit normal is
/// decoupled from it), so the crossrange navigation error is the truth's response: per axis, `σ_g² Σᵢ Σⱼ Gᵢ Gⱼ e^(−|sᵢ − sⱼ| / d) + q² Σₖ
/// gₖ² Δt`, with `Gᵢ` the response to step `i`'s held disturbance and `sᵢ` the surface distance
/// at its start. This checks the exact Markov transitions in distance and the white noise
/// accumulated through the held maps end to end. The hand sum holds the disturbance and the noise
/// as the plant does, so only the held coast maps' midpoint rule separates the two. Bound 1e-7:
/// far under the 1.4e-4 that the actuators' 0.01 mm/s/√s share of the white acceleration makes,
/// or a correlation distance off by 1 %. (Unlike the accelerometer's, this check cannot tell the
/// frame's middle from its start, 1.2e-9 apart: the disturbance decorrelates over the coast, and
/// the response is a fifth of its largest at the coast's start and zero at its end, where a shift
/// of the timing would show.)
#[test]
fn gravity_crossrange_error_at_pdi_is_the_orbit_response_to_the_disturbance_model() {
    use covariance::sources::{Group, Sources};
    let s = tests::baseline();
    let CoastResponse { steps, white } = coast_response();
    let spec = interfaces::errspec::ErrorSpec::from_scenario(&s);
    let d = match spec.g_d.corr {
        interfaces::errspec::Corr::Distance(d) => d,
        other => panic!("the gravity disturbance is distance-correlated, not {other:?}"),
    };
    let markov =
        markov_sum(steps.len(), |i, j| steps[i].2 * steps[j].2, |i, j| (-(steps[i].1 - steps[j].1).abs() / d).exp());
    let [wg, wa] = spec.random_accel_m_s_rtsec;
    let var = spec.g_d.sigma.powi(2) * markov + (wg * wg + wa * wa) * white;
    let predicted = 3.0 * var.sqrt();
    let l = run(&s, &Options { sources: Sources::only(Group::Gravity), ..Options::default() }).expect("gravity only");
    let pdi = l.event(Event::Pdi).expect("PDI");
    let lincov = 3.0 * sigma(&pdi.p_true_rel, 1);
    eprintln!(
        "3σ crossrange navigation error at PDI, gravity only: LinCov {lincov:.3} m, by hand {predicted:.3} m \
         (disturbance {:.3} m, white {:.3} m)",
        3.0 * spec.g_d.sigma * markov.sqrt(),
        3.0 * ((wg * wg + wa * wa) * white).sqrt()
    );
    eprintln!("relative difference {:.1e}", (lincov / predicted - 1.0).abs());
    assert!((lincov / predicted - 1.0).abs() < 1e-7, "LinCov {lincov:.3} m against {predicted:.3} m");
}

/// The trade studies' cases are valid scenarios of the sizes the thesis gives (Table 8.5: 36).
#[test]
fn trade_studies_have_their_cases() {
    use covariance::trade::{Study, case_count};
    let s = tests::baseline();
    assert_eq!(case_count(Study::MultiParameter, &s).unwrap(), 36);
    assert_eq!(case_count(Study::ThrustAccel, &s).unwrap(), 8);
    assert_eq!(case_count(Study::InertialNav, &s).unwrap(), 9);
    assert!(case_count(Study::TrnAltitude, &s).unwrap() >= 8);
}

/// "No trigger" in the multi-parameter study is the time trigger at the reference PDI time: half
/// of its 36 cases.
#[test]
fn no_trigger_cases_fire_pdi_on_the_clock() {
    use covariance::trade::{Study, cases};
    let c = cases(Study::MultiParameter, &tests::baseline(), 3328.72).unwrap();
    let untriggered = c.iter().filter(|c| c.scenario.pdi.trigger == interfaces::scenario::PdiTrigger::Time).count();
    assert_eq!(untriggered, 18);
}

/// A study is named; an unknown name is refused.
#[test]
fn an_unknown_study_name_is_refused() {
    assert!(covariance::trade::Study::from_name("nope").is_err());
}

fn max_rel_records(a: &LinCov, b: &LinCov) -> f64 {
    a.max_rel_difference(b).expect("the runs' records correspond")
}

/// The multi-parameter study's cases on the base's reference.
fn multi_parameter_cases() -> Vec<covariance::trade::Case> {
    use covariance::trade::{Study, cases};
    cases(Study::MultiParameter, &tests::baseline(), plain_tape().t_pdi_s()).unwrap()
}

/// The multi-parameter case of these trigger, TRN cycle, gravity and DSN levels.
fn multi_parameter_case(all: &[covariance::trade::Case], v: [&str; 4]) -> interfaces::scenario::Scenario {
    all.iter().find(|c| c.params.iter().map(|(_, x)| x.as_str()).eq(v)).expect("case").scenario.clone()
}

/// The base replayed on its own recording (maps composed in parallel, steps replayed after the
/// flight) equals its run with the maps composed in order on the recording thread and applied at
/// once: the same steps in the same order, bit for bit.
#[test]
fn base_replayed_on_its_recording_equals_its_in_order_run_bit_for_bit() {
    let base = tests::baseline();
    assert_eq!(
        plain_tape().replay(&base).expect("base replay"),
        *in_order_run(),
        "the base replayed differs from its run"
    );
}

/// The default run (the steps streamed to a replay thread as the maps arrive) equals the run with
/// the maps composed in order, bit for bit.
#[test]
fn streamed_run_equals_the_in_order_run_bit_for_bit() {
    assert_eq!(default_run(), in_order_run(), "the streamed run differs from the in-order one");
}

/// A case replayed on the base's recorded reference equals its own run: cases with other error
/// levels, TRN cycles three and six times the base's and the time trigger to 1e-4 (every σ and
/// the PDI time slip). Their own references are the same nominal trajectory but not bit for bit
/// the base's: on the noise-free plant the flight filter's estimate drifts ~0.1 mm from the truth
/// (its midpoint propagation against the plant's RK4), and each case's gains pull it back
/// differently (the base's and the low-DSN case's estimates are millimetres apart: `cargo run
/// --release -p analysis --example reference_spread`), which moves their σ's by far less than the
/// bound. The same case replayed on the base's TRN cycle differs from its own run by more than
/// 1e-2: the bound resolves the schedule.
#[test]
fn replayed_cases_equal_their_own_runs() {
    let (base, tape) = (tests::baseline(), plain_tape());
    let all = multi_parameter_cases();
    for s in [
        multi_parameter_case(&all, ["none", "60", "20", "low"]),
        multi_parameter_case(&all, ["great circle", "30", "2", "high"]),
    ] {
        let replayed = tape.replay(&s).expect("replay");
        let alone = run(&s, &Options::default()).expect("own run");
        let d = max_rel_records(&replayed, &alone);
        let mut base_cycle = s.clone();
        base_cycle.sensors.trn.period_s = base.sensors.trn.period_s;
        let wrong = max_rel_records(&tape.replay(&base_cycle).expect("replay"), &alone);
        eprintln!(
            "replay vs own run: {d:.3e}; on the base's TRN cycle {wrong:.3e} (PDI slip 3σ {:.4} vs {:.4} s)",
            3.0 * replayed.pdi_time_sigma_s,
            3.0 * alone.pdi_time_sigma_s
        );
        assert!(d < 1e-4, "replay differs from the case's own run by {d:.3e}");
        assert!(wrong > 1e-2, "the wrong TRN schedule is not resolved: {wrong:.3e}");
        assert!((replayed.pdi_time_sigma_s - alone.pdi_time_sigma_s).abs() <= 1e-4 * alone.pdi_time_sigma_s);
    }
}

/// A group of cases (one error level: three TRN cycles, with and without the trigger) replayed
/// together on the base's recording to where they part equals each replayed alone, bit for bit.
#[test]
fn a_group_replayed_together_equals_each_case_replayed_alone() {
    let tape = plain_tape();
    let all = multi_parameter_cases();
    let group: Vec<&interfaces::scenario::Scenario> =
        all.iter().filter(|c| c.params[2].1 == "20" && c.params[3].1 == "low").map(|c| &c.scenario).collect();
    assert_eq!(group.len(), 6);
    let together = tape.replay_group(&group).expect("group replay");
    for (s, l) in group.iter().zip(&together) {
        assert_eq!(&tape.replay(s).expect("replay"), l, "group replay differs from the case's own replay");
    }
}

/// Cases of different error levels are not replayed as one group.
#[test]
fn a_group_of_different_error_levels_is_refused() {
    let all = multi_parameter_cases();
    let other = multi_parameter_case(&all, ["none", "10", "20", "low"]);
    assert!(plain_tape().replay_group(&[&tests::baseline(), &other]).is_err(), "error levels differ");
}

/// A scenario not on a recording's reference is refused: another TRN window, a TRN cycle that is
/// not a multiple of the recorded one, a time trigger off the recorded PDI frame.
#[test]
fn a_recording_refuses_scenarios_off_its_reference() {
    let (base, tape) = (tests::baseline(), plain_tape());
    let mut s = base.clone();
    s.sensors.trn.min_altitude_km = 3.0;
    assert!(tape.compatible(&s).is_err());
    let mut s = base.clone();
    s.sensors.trn.period_s = 15.0;
    assert!(tape.compatible(&s).is_err());
    let mut s = base.clone();
    s.pdi.trigger = interfaces::scenario::PdiTrigger::Time;
    s.pdi.time_s = tape.t_pdi_s() - 1.0;
    assert!(tape.compatible(&s).is_err() && tape.replay(&s).is_err());
}

/// The TRN-altitude study's cases and the recording they share: the scenario whose TRN window is
/// the union of the cases' windows, recorded.
struct TrnWindowStudy {
    cases: Vec<covariance::trade::Case>,
    reference: interfaces::scenario::Scenario,
    tape: Tape,
}

fn trn_window_study() -> &'static TrnWindowStudy {
    static STUDY: OnceLock<TrnWindowStudy> = OnceLock::new();
    STUDY.get_or_init(|| {
        use covariance::trade::{Study, cases, shared_reference};
        let base = tests::baseline();
        let t_pdi = covariance::reference_pdi_time(&base).expect("reference PDI");
        let cases = cases(Study::TrnAltitude, &base, t_pdi).unwrap();
        let reference = shared_reference(&base, &cases);
        let tape = Tape::record(&reference, &Options::default()).expect("the shared reference records");
        TrnWindowStudy { cases, reference, tape }
    })
}

/// The TRN-altitude study's cases differ from the baseline only in the TRN window, so they share
/// one recording whose TRN is on from 15 km down to 0.5 km: the union of their windows.
#[test]
fn trn_window_cases_share_a_reference_with_the_union_of_their_windows() {
    let trn = &trn_window_study().reference.sensors.trn;
    assert_eq!((trn.min_altitude_km, trn.max_altitude_km), (0.5, 15.0), "the union of the cases' windows");
}

/// Every TRN-altitude case is on the shared recording.
#[test]
fn every_trn_window_case_is_on_the_shared_recording() {
    let st = trn_window_study();
    for c in &st.cases {
        assert!(st.tape.compatible(&c.scenario).is_ok(), "case {:?} does not share the reference", c.params);
    }
}

/// Each TRN-altitude case replayed on the shared recording replays the TRN fixes its own plant
/// would make (a subset of the recorded ones) and equals its own run to 1e-4, as a case on another
/// TRN cycle does (`replayed_cases_equal_their_own_runs`: the references are the same nominal
/// trajectory but the filters' estimates differ by millimetres). The same case with the recorded
/// window differs by more than 1e-2: the bound resolves the window.
#[test]
fn trn_window_cases_replayed_on_the_shared_recording_equal_their_own_runs() {
    let st = trn_window_study();
    let pick = |v: [&str; 3]| {
        st.cases.iter().find(|c| c.params.iter().map(|(_, x)| x.as_str()).eq(v)).expect("case").scenario.clone()
    };
    for s in [pick(["great circle", "15", "4"]), pick(["none", "6", "0.5"])] {
        let alone = run(&s, &Options::default()).expect("own run");
        let d = max_rel_records(&st.tape.replay(&s).expect("replay"), &alone);
        let mut wide = s.clone();
        wide.sensors.trn = st.reference.sensors.trn;
        let wrong = max_rel_records(&st.tape.replay(&wide).expect("replay"), &alone);
        eprintln!("TRN window case replayed vs own run: {d:.3e}; with the recorded window {wrong:.3e}");
        assert!(d < 1e-4, "replay differs from the case's own run by {d:.3e}");
        assert!(wrong > 1e-2, "the TRN window is not resolved: {wrong:.3e}");
    }
}

/// A TRN window reaching beyond the recorded one is not on the shared recording.
#[test]
fn a_trn_window_beyond_the_recorded_one_is_refused() {
    let mut s = tests::baseline();
    s.sensors.trn.max_altitude_km = 20.0;
    assert!(trn_window_study().tape.compatible(&s).is_err());
}

/// A study whose cases share one recording (`trade::shared_reference`): the thrust-accel study's
/// cases differ from the baseline in the main engine's error levels, its white noise included (the
/// maps keep each kind of noise apart), the inertial-navigation study's from their nominal case in
/// the altimeter's error levels and window, the gravity level and the DSN. Two cases of each are
/// replayed there and run alone.
struct ErrorLevelStudy {
    study: covariance::trade::Study,
    /// The bound on a replayed case's difference from its own run (every σ of every record).
    bound: f64,
    cases: Vec<covariance::trade::Case>,
    reference: interfaces::scenario::Scenario,
    tape: Tape,
    picks: Vec<ErrorLevelPick>,
}

/// A case of an [`ErrorLevelStudy`] replayed on its shared recording and run alone.
struct ErrorLevelPick {
    params: Vec<(String, String)>,
    /// The case's own run's onboard covariance against the flight software's.
    phat_vs_fsw: f64,
    /// The replay against the case's own run.
    replayed: f64,
    /// The recorded scenario with the case's trigger (the recorded levels and windows) replayed,
    /// against the case's own run.
    at_recorded_levels: f64,
}

fn error_level_study(study: covariance::trade::Study) -> &'static ErrorLevelStudy {
    use covariance::trade::{Study, cases, shared_reference};
    static THRUST_ACCEL: OnceLock<ErrorLevelStudy> = OnceLock::new();
    static INERTIAL_NAV: OnceLock<ErrorLevelStudy> = OnceLock::new();
    let (cell, bound, picks): (_, f64, [&[&str]; 2]) = match study {
        Study::ThrustAccel => (&THRUST_ACCEL, 1e-4, [&["largest", "great circle"], &["perfect", "none"]]),
        Study::InertialNav => (&INERTIAL_NAV, 3e-3, [&["altimeter on at 15 km"], &["terrain 66.7 m"]]),
        other => panic!("{other:?} is not an error-level study"),
    };
    cell.get_or_init(|| {
        let base = tests::preset(study.preset());
        let opts = Options::default();
        let t_pdi = covariance::reference_pdi_time(&base).expect("reference PDI");
        let all = cases(study, &base, t_pdi).unwrap();
        let reference = shared_reference(&base, &all);
        let tape = Tape::record(&reference, &Options { numerics: opts.numerics.split(), ..opts }).expect("records");
        let picks = picks
            .iter()
            .map(|v| {
                let c =
                    all.iter().find(|c| c.params.iter().map(|(_, x)| x.as_str()).eq(v.iter().copied())).expect("case");
                let alone = run(&c.scenario, &opts).expect("own run");
                let phat_vs_fsw = alone.p_hat_vs_fsw_max_rel.expect("compared on the case's own reference");
                let replayed = max_rel_records(&tape.replay(&c.scenario).expect("replay"), &alone);
                let mut recorded = reference.clone();
                recorded.pdi = c.scenario.pdi;
                let at_recorded_levels = max_rel_records(&tape.replay(&recorded).expect("replay"), &alone);
                ErrorLevelPick { params: c.params.clone(), phat_vs_fsw, replayed, at_recorded_levels }
            })
            .collect();
        ErrorLevelStudy { study, bound, cases: all, reference, tape, picks }
    })
}

fn error_level_studies() -> [&'static ErrorLevelStudy; 2] {
    use covariance::trade::Study;
    [error_level_study(Study::ThrustAccel), error_level_study(Study::InertialNav)]
}

/// Every case of the thrust-accel and inertial-navigation studies is on its study's shared
/// recording.
#[test]
fn error_level_cases_are_all_on_their_studys_shared_recording() {
    for st in error_level_studies() {
        for c in &st.cases {
            assert!(st.tape.compatible(&c.scenario).is_ok(), "case {:?} does not share the reference", c.params);
        }
    }
}

/// On its own reference an error-level case's onboard covariance is the flight software's (1e-6;
/// the inertial cases exercise the altimeter's ambiguity rule: the replay's copy of it). The
/// flight software skips altimeter samples within 3σ (of its own horizontal uncertainty) of the
/// terrain switch range, so which samples a case uses depends on its own covariance; without TRN
/// that uncertainty is hundreds of metres. A replay ignoring the rule fails this by 0.34.
#[test]
fn error_level_cases_own_onboard_covariance_equals_the_flight_softwares() {
    for st in error_level_studies() {
        for p in &st.picks {
            eprintln!("{} {:?}: own P̂ vs fsw {:.3e}", st.study.name(), p.params, p.phat_vs_fsw);
            assert!(
                p.phat_vs_fsw < 1e-6,
                "{:?}: P̂ differs from the flight software's by {:.3e}",
                p.params,
                p.phat_vs_fsw
            );
        }
    }
}

/// A case replayed on its study's shared recording differs from its own run only because its own
/// flight filter, with its own gains, estimates the noise-free reference slightly differently.
///
/// - Engine levels barely move the filter on the reference: every σ of every record within 1e-4
///   of the case's own run, as for `replayed_cases_equal_their_own_runs`.
/// - Without TRN the estimates of the inertial-navigation cases drift apart by up to 7.7 mm and
///   0.5 mm/s by the final approach, and the approach's dispersions are sensitive to where the
///   closed loop is linearized: within 3e-3 (the largest on the approach's smallest σ, the
///   vertical velocity's, 8 mm/s at 3,950 s).
///
/// The recording keeps the altimeter samples its filter skipped by the ambiguity rule and the
/// replay applies the rule with the case's own covariance (a recording of only the used samples
/// put the altimeter cases' tables up to 4e-3 off). The same case replayed with the recorded
/// levels or window differs by more than 0.5: the bounds resolve them.
#[test]
fn error_level_cases_replayed_on_the_shared_recording_equal_their_own_runs() {
    for st in error_level_studies() {
        for p in &st.picks {
            let (d, wrong) = (p.replayed, p.at_recorded_levels);
            eprintln!(
                "{} {:?} replayed vs own run: {d:.3e}; at the recorded levels {wrong:.3e}",
                st.study.name(),
                p.params
            );
            assert!(d < st.bound, "{:?} replayed differs from its own run by {d:.3e}", p.params);
            assert!(wrong > 0.5, "{:?}: the levels are not resolved ({wrong:.3e})", p.params);
        }
    }
}

/// The inertial-navigation study's shared reference has the union of its cases' altimeter
/// windows: on from 30 km.
#[test]
fn the_inertial_nav_recording_spans_the_union_of_the_altimeter_windows() {
    let st = error_level_study(covariance::trade::Study::InertialNav);
    assert_eq!(st.reference.sensors.altimeter.max_altitude_m, 30e3, "the union of the altimeter windows");
}

/// The held maps (coast frames over an interval and coast intervals five at a time, powered
/// frames between guidance steps, braking's guidance cycles in blocks by the time to go, each
/// the power of its midpoint map) stay within 1e-3 of frame-by-frame linearization in every σ of
/// every record. The midpoint rule is second order in the maps' drift over the held span, so the
/// bound resolves the span: holding every powered phase's cycles ten at a time, with no regard to
/// the time to go, fails the bound, and the test checks that it does (`lander bench --lincov 20`
/// measures these and their speed).
#[test]
fn held_maps_equal_frame_by_frame_linearization() {
    let s = tests::baseline();
    let base = Options { check_psd_every_s: None, ..Options::default() };
    let held = run(&s, &base).expect("default run");
    let exact = run(&s, &Options { numerics: Numerics::frame_by_frame(), ..base }).expect("frame by frame");
    let d = held.max_rel_difference(&exact).expect("same records");
    let coarse =
        run(&s, &Options { numerics: Numerics { held_cycles: 10, braking_cycles: 0, ..base.numerics }, ..base })
            .expect("ten cycles held");
    let dc = coarse.max_rel_difference(&exact).expect("same records");
    eprintln!("held vs frame by frame: {d:.3e}; every powered phase held ten cycles at a time: {dc:.3e}");
    assert!(d < 1e-3, "held maps differ from frame by frame by {d:.3e}");
    assert!(dc > 1e-3, "the bound does not resolve ten held cycles ({dc:.3e})");
}

/// A filter that models every white noise 20 % too small (`filter_noise_scale` 0.8): LinCov's P̂
/// is still the flight software's exactly (it follows the filter's own model), while its
/// P_true takes the plant's noise through the filter's gains. The filter then claims less than
/// the truth at every record, relative to what the matched filter claims (its P̂ is not exactly
/// its P_true either: the filter's process noise is a model of the plant's; 1e-6 relative for
/// round-off), and the truth stays near the matched filter's: scaling Q and R together leaves the
/// steady-state gains as they are, so the errors are those of nearly the same gains (10 %: the
/// transient gains differ while the initial errors dominate). How much less it claims depends on
/// how much of each error is white noise: little for the states (the Markov biases and the
/// initial errors dominate; `lander mc --compare` finds this filter by its innovations).
#[test]
fn lincov_follows_an_overconfident_filter() {
    let mut s = tests::baseline();
    s.navigation.filter_noise_scale = 0.8;
    let l = covariance::run(&s, &Options::default()).unwrap();
    let d = l.p_hat_vs_fsw_max_rel.expect("the run's own reference");
    assert_eq!(d, 0.0, "P̂ differs from the mismatched flight software's by {d:.3e}");
    let matched = checked_run();
    assert_eq!(l.records.len(), matched.records.len());
    let (mut lowest, mut highest) = (f64::INFINITY, 0.0f64);
    for (r, m) in l.records.iter().zip(&matched.records) {
        let blocks = [
            (r.p_hat_pos, r.p_true_pos, m.p_hat_pos, m.p_true_pos),
            (r.p_hat_vel, r.p_true_vel, m.p_hat_vel, m.p_true_vel),
            (r.p_hat_att, r.p_true_att, m.p_hat_att, m.p_true_att),
        ];
        for (hat, truth, hat_matched, truth_matched) in blocks {
            for i in 0..3 {
                let (claim, t, tm) = (hat[i][i].sqrt(), truth[i][i].sqrt(), truth_matched[i][i].sqrt());
                let claim_matched = hat_matched[i][i].sqrt();
                assert!(
                    claim / t <= claim_matched / tm * (1.0 + 1e-6),
                    "t = {} s: P̂/P_true σ {:.6} above the matched filter's {:.6}",
                    r.t_s,
                    claim / t,
                    claim_matched / tm
                );
                assert!((t / tm - 1.0).abs() < 0.1, "t = {} s: P_true σ {t:.4e}, matched filter's {tm:.4e}", r.t_s);
                lowest = lowest.min(claim / t);
                highest = highest.max(t / tm);
            }
        }
    }
    eprintln!("claimed over true σ: lowest {lowest:.3}; true over the matched filter's: highest {highest:.3}");
    // Somewhere the white noise dominates and the claim falls well below the truth.
    assert!(lowest < 0.95, "{lowest}");
}

/// Where the ΔV dispersion is read (the thesis reads it along the reference at fixed times;
/// thesis-map erratum 10). Away from touchdown the fixed-time value is the record's own, bit for
/// bit. From the start of terminal descent to the nominal touchdown time the vehicles fly the
/// same constant-rate descent, so the fixed-time dispersion hardly moves (within 5 %); at contact
/// each run has hovered down to its own contact time, whose spread (the altitude error it
/// lands with, at 1 m/s) adds about g·Δt of ΔV: the contact value is over three times the
/// fixed-time one on the baseline (12.3 against 2.8 m/s 3σ).
#[test]
fn dv_dispersion_is_read_at_fixed_times_and_at_contact() {
    let l = default_run();
    for r in l.records.iter().filter(|r| r.landing_frame.is_none()) {
        assert_eq!(r.dv_true_var_fixed_time.to_bits(), r.dv_true_var.to_bits(), "t = {} s", r.t_s);
    }
    let (term, td) = (l.event(Event::TerminalDescent).unwrap(), l.event(Event::Touchdown).unwrap());
    let (at_term, at_nominal, at_contact) =
        (term.dv_true_var_fixed_time.sqrt(), td.dv_true_var_fixed_time.sqrt(), td.dv_true_var.sqrt());
    eprintln!("ΔV 1σ: terminal descent {at_term:.3}, nominal touchdown {at_nominal:.3}, contact {at_contact:.3} m/s");
    assert!((at_nominal / at_term - 1.0).abs() < 0.05, "{at_nominal} against {at_term}");
    assert!(at_contact > 3.0 * at_nominal, "{at_contact} against {at_nominal}");
}

/// `lander lincov --csv`: every row has the header's columns, one row per record, and the ΔV
/// columns at touchdown are the fixed-time and the contact values, in that order.
#[test]
fn the_lincov_csv_is_rectangular_and_carries_both_dv_readings() {
    let l = default_run();
    let csv = report::lincov::csv(l);
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|r| r.split(',').collect()).collect();
    assert_eq!(rows.len(), l.records.len());
    assert!(rows.iter().all(|r| r.len() == header.len()), "a row without the header's {} columns", header.len());
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"));
    let (fixed, contact) = (col("dv_true_fixed_time_3sigma_m_s"), col("dv_true_3sigma_m_s"));
    let (last, rec) = (rows.last().unwrap(), l.records.last().unwrap());
    let parse = |s: &str| s.parse::<f64>().unwrap();
    // Printed to 7 significant digits: 1e-6 relative.
    let close = |a: f64, b: f64| (a / b - 1.0).abs() < 1e-6;
    assert!(close(parse(last[fixed]), 3.0 * rec.dv_true_var_fixed_time.sqrt()));
    assert!(close(parse(last[contact]), 3.0 * rec.dv_true_var.sqrt()));
}
