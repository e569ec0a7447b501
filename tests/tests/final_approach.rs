//! The final approach navigation study (thesis section 7.2, Tables 7.4-7.5, Fig. 7.2): its
//! cases, the shared references against the cases run alone, the positive semi-definiteness of
//! LinCov on its corners, and the thesis' finding.

use analysis::approach_study::{self, StudyCase, Which};
use analysis::design::{FinalApproachSpec, HdaScans, PRESET, Velocimeter, final_approach};
use std::sync::OnceLock;

fn chapter7() -> interfaces::scenario::Scenario {
    tests::preset("chapter7")
}

/// Case 2 in full (672 runs, shared references).
fn case_2() -> &'static approach_study::Study {
    static S: OnceLock<approach_study::Study> = OnceLock::new();
    S.get_or_init(|| {
        let opts = approach_study::options();
        approach_study::run(&chapter7(), &approach_study::cases(Which::Two), true, &opts, &|| {}).expect("case 2 runs")
    })
}

#[test]
fn the_study_has_table_7_4s_cases() {
    let one = approach_study::cases(Which::One);
    let two = approach_study::cases(Which::Two);
    assert_eq!((one.len(), two.len(), approach_study::cases(Which::Both).len()), (3360, 672, 4032));
    // Every case distinct, each in its case's grid.
    let key = |c: &StudyCase| format!("{:?}", c);
    let mut keys: Vec<String> = one.iter().chain(&two).map(key).collect();
    keys.sort();
    keys.dedup();
    assert_eq!(keys.len(), 4032);
    assert!(one.iter().all(|c| c.case == 1 && c.spec.hda == HdaScans::Once));
    assert!(two.iter().all(|c| c.case == 2
        && c.spec.slant_range_m == 2000.0
        && c.spec.initial_velocity_3sigma_m_s == 0.1
        && matches!(c.spec.hda, HdaScans::Window { .. })));
    let mut r0: Vec<f64> = one.iter().map(|c| c.spec.slant_range_m).collect();
    r0.sort_by(f64::total_cmp);
    r0.dedup();
    assert_eq!(r0, [100.0, 200.0, 300.0, 400.0, 500.0, 667.0, 800.0, 1000.0, 1500.0, 2000.0]);
}

/// The 32 cases of two trajectories (γ = 60° at 1.05 g from 2 km: Case 1's 8 and Case 2's 16;
/// γ = 90° at 2 g from 100 m: 8).
fn two_trajectories() -> Vec<StudyCase> {
    approach_study::cases(Which::Both)
        .into_iter()
        .filter(|c| {
            let s = &c.spec;
            (s.flight_path_angle_deg, s.thrust_accel_g, s.slant_range_m) == (60.0, 1.05, 2000.0)
                || (s.flight_path_angle_deg, s.thrust_accel_g, s.slant_range_m) == (90.0, 2.0, 100.0)
        })
        .collect()
}

/// The largest relative difference of two studies' 3σ values and touchdown times, after checking
/// that their scans are the same.
fn largest_difference(a: &approach_study::Study, b: &approach_study::Study) -> f64 {
    let mut worst = 0.0f64;
    for (a, b) in a.rows.iter().zip(&b.rows) {
        assert_eq!((a.case, a.scans, &a.hda_scans, &a.velocimeter), (b.case, b.scans, &b.hda_scans, &b.velocimeter));
        assert!(a.last_scan_s == b.last_scan_s || (a.last_scan_s.is_nan() && b.last_scan_s.is_nan()));
        for (x, y) in [
            (a.downrange_3sigma_m, b.downrange_3sigma_m),
            (a.crossrange_3sigma_m, b.crossrange_3sigma_m),
            (a.ellipse_radius_3sigma_m, b.ellipse_radius_3sigma_m),
            (a.touchdown_s, b.touchdown_s),
        ] {
            worst = worst.max((x / y - 1.0).abs());
        }
    }
    worst
}

/// The cases of two trajectories replayed on one shared reference per trajectory, against each
/// case run on its own. The shared reference is flown with the velocimeter and the imager
/// sampling at every covariance epoch (their windows widened to every case's), which moves the
/// noise-free reference only by what the filter's gains do with its millimetre residuals. Bound:
/// 1e-5 relative on every 3σ (measured: 2.6e-7); the scan counts and times are the same.
#[test]
fn shared_references_equal_the_cases_run_alone() {
    let pick = two_trajectories();
    assert_eq!(pick.len(), 32);
    let (base, opts) = (chapter7(), approach_study::options());
    let shared = approach_study::run(&base, &pick, true, &opts, &|| {}).expect("shared");
    let alone = approach_study::run(&base, &pick, false, &opts, &|| {}).expect("alone");
    let worst = largest_difference(&shared, &alone);
    eprintln!("shared against alone: largest relative difference {worst:.2e}");
    assert!(worst < 1e-5, "shared references differ from the cases alone by {worst:.2e}");
}

/// The study's numerics (guidance cycles held ten at a time, `approach_study::options`) against
/// the default LinCov numerics (each cycle's frames held, its guidance step composed on its own),
/// on two trajectories: γ = 15° at 1.4 g from 100 m (with the earlier 1 s approach lead the rows
/// the held cycles moved most, 0.17 %; measured now 1.4e-5) and the longest, γ = 15° at 1.05 g
/// from 2 km. Over all 4,032 cases the largest difference is 3.8e-4 (`docs/results.md`). The
/// midpoint rule over a held block is second order in the maps' drift over it; bound 0.5 %
/// relative on every 3σ (the study reports three digits), the touchdown times and scans the same.
#[test]
fn the_study_numerics_stay_within_their_bound() {
    let pick: Vec<StudyCase> = approach_study::cases(Which::One)
        .into_iter()
        .filter(|c| {
            let s = &c.spec;
            let k = (s.flight_path_angle_deg, s.thrust_accel_g, s.slant_range_m);
            k == (15.0, 1.4, 100.0) || k == (15.0, 1.05, 2000.0)
        })
        .collect();
    assert_eq!(pick.len(), 16);
    let base = chapter7();
    let study = approach_study::run(&base, &pick, true, &approach_study::options(), &|| {}).expect("study numerics");
    let default =
        approach_study::run(&base, &pick, true, &covariance::Options::default(), &|| {}).expect("default numerics");
    let worst = largest_difference(&study, &default);
    eprintln!("study numerics against the default: largest relative difference {worst:.2e}");
    assert!(worst < 5e-3, "the study's held cycles move its rows by {worst:.2e}");
    assert!(worst > 0.0, "the study's numerics are the default's: the comparison tests nothing");
}

/// LinCov on the three corners the Monte Carlo campaigns check stays positive semi-definite
/// (checked every 10 s and at the events: the default options), and its P̂ equals the flight
/// software's exactly with the imager's scans in it.
#[test]
fn lincov_of_the_corners_stays_positive_semi_definite() {
    // The preset's case (γ = 15°, 1.05 g, 2 km, lidar, one scan) and two variations of it.
    let corners = [
        PRESET,
        FinalApproachSpec {
            flight_path_angle_deg: 60.0,
            velocimeter: Velocimeter::Radar,
            initial_velocity_3sigma_m_s: 0.1,
            hda: HdaScans::Window { min_m: 30.0, max_m: 2000.0 },
            ..PRESET
        },
        FinalApproachSpec { flight_path_angle_deg: 90.0, thrust_accel_g: 2.0, slant_range_m: 100.0, ..PRESET },
    ];
    for c in corners {
        let s = final_approach(&chapter7(), &c).expect("design");
        let l = covariance::run(&s, &covariance::Options::default()).expect("LinCov with its PSD checks");
        assert_eq!(l.p_hat_vs_fsw_max_rel, Some(0.0), "{}: P̂ against the flight's", s.name);
    }
}

/// The thesis' finding (Fig. 7.2): the final navigation position error is highly correlated with
/// the time remaining after the last HDA scan. Over Case 2's 672 runs the least-squares line has
/// a positive slope and explains most of the spread (R² > 0.5; measured 0.58), and the error
/// never falls below what no number of scans removes: the imager's bias, a constant of 1/√6 m
/// 3σ per axis (0.41 m).
#[test]
fn thesis_finding_the_error_grows_with_the_time_after_the_last_scan() {
    let s = case_2();
    eprintln!("fit: {:.3} m + {:.4} m/s × t, R² = {:.3}", s.fit_intercept_m, s.fit_slope_m_s, s.fit_r_squared);
    assert!(s.fit_slope_m_s > 0.0 && s.fit_r_squared > 0.5);
    let floor = 1.0 / 6f64.sqrt();
    for r in &s.rows {
        assert!(r.ellipse_radius_3sigma_m > floor, "{r:?}");
        assert!(r.scans >= 1 && r.time_after_last_scan_s > 0.0, "{r:?}");
    }
}
