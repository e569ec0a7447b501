//! The final approach navigation study (thesis section 7.2, Tables 7.4-7.5, Fig. 7.2): the
//! hazard-relative horizontal navigation error at touchdown after the last hazard-detection (HDA)
//! scan, over flight-path angle, thrust acceleration, initial slant range, initial velocity error,
//! velocimeter and its cut-off, and the HDA's sampling; 3,360 cases in Case 1, 672 in Case 2.
//!
//! Every case is LinCov of a scenario designed by [`final_approach()`](crate::design::final_approach()) on chapter 7's
//! preset. Cases share what they can: one recorded reference per trajectory (γ, a, R₀), recorded
//! with the velocimeter's and the imager's windows widened to every case's on it
//! (`covariance::engine::widen_windows`: both sample at every covariance epoch on the recording), and on
//! it the cases replayed in groups that differ only in their schedules (`Tape::replay_group`:
//! the two cut-offs, Case 2's four windows), so that a group costs one replay up to where its
//! schedules part. [`run`] with `share = false` runs every case on its own instead (the
//! benchmark's baseline and the shared results' check).
//!
//! The slant ranges: Table 7.4 lists ten values and prints nine legibly, "2, 1.5 800, 667, 500,
//! 400 and 100), 300, 200" (km, then m). The missing tenth is read as 1 km: the printed values
//! are 2000/k m for k = 1, 4/3, 2.5, 3, 4, 5, 20/3, 10, 20, and 2000/2 = 1000 m is the one value of
//! that sequence between 1.5 km and 800 m that the garbled "1.5 800" would have dropped.

use crate::design::{Cutoff, FinalApproachSpec, HdaScans, Velocimeter, final_approach};
use anyhow::{Context, Result};
use covariance::{Event, LinCov, Options, Tape};
use interfaces::scenario::Scenario;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Flight-path angles of Table 7.4 \[deg\].
pub const FLIGHT_PATH_ANGLES_DEG: [f64; 6] = [15.0, 30.0, 45.0, 60.0, 75.0, 90.0];
/// Thrust accelerations of Table 7.4 \[lunar g\].
pub const THRUST_ACCELS_G: [f64; 7] = [1.05, 1.1, 1.2, 1.3, 1.4, 1.5, 2.0];
/// Initial slant ranges of Table 7.4's Case 1 (the tenth read as 1 km: module docs) \[m\].
pub const SLANT_RANGES_M: [f64; 10] = [2000.0, 1500.0, 1000.0, 800.0, 667.0, 500.0, 400.0, 300.0, 200.0, 100.0];
/// Case 1's initial velocity errors, 3σ per axis \[m/s\].
pub const CASE_1_VELOCITY_3SIGMA_M_S: [f64; 2] = [0.3, 0.6];
/// Case 2's initial velocity error, 3σ per axis \[m/s\].
pub const CASE_2_VELOCITY_3SIGMA_M_S: f64 = 0.1;
/// Case 2's initial slant range \[m\].
pub const CASE_2_SLANT_RANGE_M: f64 = 2000.0;
/// Case 2's HDA windows on the slant range \[m\].
pub const CASE_2_WINDOWS_M: [(f64, f64); 4] = [(30.0, 500.0), (30.0, 2000.0), (250.0, 500.0), (250.0, 2000.0)];

/// Which of Table 7.4's cases to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
    /// Case 1: one scan at the start; 3,360 runs.
    One,
    /// Case 2: scans every 10 s in a slant-range window, from 2 km; 672 runs.
    Two,
    /// Both: 4,032 runs.
    Both,
}

/// One case: Table 7.4's case number and the design.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StudyCase {
    /// 1 or 2.
    pub case: u8,
    /// The designed final approach.
    pub spec: FinalApproachSpec,
}

/// Every case of `which`, trajectory by trajectory (γ, a, R₀ outermost).
pub fn cases(which: Which) -> Vec<StudyCase> {
    let mut out = Vec::new();
    let velocimeters = [Velocimeter::Radar, Velocimeter::Lidar];
    let cutoffs = [Cutoff::Specification, Cutoff::Thirty];
    for &g in &FLIGHT_PATH_ANGLES_DEG {
        for &a in &THRUST_ACCELS_G {
            for &r0 in &SLANT_RANGES_M {
                let base = FinalApproachSpec {
                    flight_path_angle_deg: g,
                    thrust_accel_g: a,
                    slant_range_m: r0,
                    ..crate::design::PRESET
                };
                if which != Which::Two {
                    for &v in &CASE_1_VELOCITY_3SIGMA_M_S {
                        for &velocimeter in &velocimeters {
                            for &cutoff in &cutoffs {
                                let spec = FinalApproachSpec {
                                    velocimeter,
                                    cutoff,
                                    initial_velocity_3sigma_m_s: v,
                                    hda: HdaScans::Once,
                                    ..base
                                };
                                out.push(StudyCase { case: 1, spec });
                            }
                        }
                    }
                }
                // Exact: both are the table's literal 2000.
                #[allow(clippy::float_cmp_const)]
                let case_2_start = r0 == CASE_2_SLANT_RANGE_M;
                if which != Which::One && case_2_start {
                    for &(min_m, max_m) in &CASE_2_WINDOWS_M {
                        for &velocimeter in &velocimeters {
                            for &cutoff in &cutoffs {
                                let spec = FinalApproachSpec {
                                    velocimeter,
                                    cutoff,
                                    initial_velocity_3sigma_m_s: CASE_2_VELOCITY_3SIGMA_M_S,
                                    hda: HdaScans::Window { min_m, max_m },
                                    ..base
                                };
                                out.push(StudyCase { case: 2, spec });
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

/// One case's result (one row of the table, the CSV and the JSON).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Table 7.4's case, 1 or 2.
    pub case: u8,
    /// Flight-path angle γ \[deg\].
    pub flight_path_angle_deg: f64,
    /// Thrust acceleration \[lunar g\].
    pub thrust_accel_g: f64,
    /// Initial slant range \[m\].
    pub slant_range_m: f64,
    /// Initial velocity error, 3σ per axis \[m/s\].
    pub initial_velocity_3sigma_m_s: f64,
    /// `radar` (JPL TDS Doppler radar) or `lidar` (LaRC Doppler lidar).
    pub velocimeter: String,
    /// The velocimeter's cut-off altitude \[m\].
    pub velocimeter_cutoff_m: f64,
    /// `once` (Case 1) or the slant-range window `LO-HI` in metres (Case 2).
    pub hda_scans: String,
    /// Number of HDA scans on the reference.
    pub scans: u32,
    /// Time of the last scan \[s\] (NaN without one).
    pub last_scan_s: f64,
    /// Touchdown (contact) time of the reference \[s\].
    pub touchdown_s: f64,
    /// Time from the last scan to touchdown \[s\].
    pub time_after_last_scan_s: f64,
    /// Hazard-relative navigation error at touchdown, downrange, 3σ \[m\].
    pub downrange_3sigma_m: f64,
    /// Hazard-relative navigation error at touchdown, crossrange, 3σ \[m\].
    pub crossrange_3sigma_m: f64,
    /// Semi-major axis of the horizontal 3σ error ellipse: the radius of the smallest circle
    /// about the site that holds it \[m\].
    pub ellipse_radius_3sigma_m: f64,
}

/// The study: its rows, and the least-squares line of the ellipse radius against the time after
/// the last scan (Fig. 7.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Study {
    /// One row per case.
    pub rows: Vec<Row>,
    /// Least-squares fit over every row: intercept \[m\].
    pub fit_intercept_m: f64,
    /// Least-squares fit: slope \[m/s\].
    pub fit_slope_m_s: f64,
    /// Its coefficient of determination R².
    pub fit_r_squared: f64,
}

/// The HDA scan times of `s` on its reference \[s\]: the imager's own schedule run on the
/// reference's sampling epochs `(frame, altitude, slant range)`, as the plant and LinCov run it.
fn scan_times(s: &Scenario, epochs: &[(u64, f64, f64)]) -> Vec<f64> {
    let mut sch = sim::plant::schedules(s);
    let frame_s = 1.0 / f64::from(s.time.minor_frame_hz.max(1));
    epochs
        .iter()
        .filter(|&&(k, alt, slant)| sch.sample(k, alt, slant)[4])
        .map(|&(k, _, _)| k as f64 * frame_s)
        .collect()
}

/// The sampling epochs of `traj` (every frame on the covariance grid of `s`).
fn epochs_of(s: &Scenario, traj: &harness::closed_loop::Trajectory) -> Vec<(u64, f64, f64)> {
    let grid = u64::from(s.navigation.covariance_divider.max(1));
    traj.samples
        .iter()
        .enumerate()
        .filter(|(k, _)| (*k as u64).is_multiple_of(grid))
        .map(|(k, smp)| {
            let alt = smp.x.r_mci.norm() - interfaces::constants::R_MOON_M;
            (k as u64, alt, (smp.x.r_mci - smp.r_site_mci).norm())
        })
        .collect()
}

fn row(c: &StudyCase, s: &Scenario, l: &LinCov, scans: &[f64]) -> Result<Row> {
    let td = l.event(Event::Touchdown).context("the case's reference never touched down")?;
    let rel = td.landing_frame.as_ref().context("no landing-frame blocks at touchdown")?.relative_nav_error;
    let h = nalgebra::Matrix2::new(rel[0][0], rel[0][1], rel[1][0], rel[1][1]);
    let lmax = h.symmetric_eigenvalues().max();
    let last = scans.last().copied().unwrap_or(f64::NAN);
    let spec = &c.spec;
    Ok(Row {
        case: c.case,
        flight_path_angle_deg: spec.flight_path_angle_deg,
        thrust_accel_g: spec.thrust_accel_g,
        slant_range_m: spec.slant_range_m,
        initial_velocity_3sigma_m_s: spec.initial_velocity_3sigma_m_s,
        velocimeter: match spec.velocimeter {
            Velocimeter::Radar => "radar",
            Velocimeter::Lidar => "lidar",
        }
        .to_owned(),
        velocimeter_cutoff_m: s.sensors.velocimeter.min_altitude_m,
        hda_scans: match spec.hda {
            HdaScans::Once => "once".to_owned(),
            HdaScans::Window { min_m, max_m } => format!("{min_m}-{max_m}"),
        },
        scans: scans.len() as u32,
        last_scan_s: last,
        touchdown_s: td.t_s,
        time_after_last_scan_s: td.t_s - last,
        downrange_3sigma_m: 3.0 * rel[0][0].max(0.0).sqrt(),
        crossrange_3sigma_m: 3.0 * rel[1][1].max(0.0).sqrt(),
        ellipse_radius_3sigma_m: 3.0 * lmax.max(0.0).sqrt(),
    })
}

/// The cases of one trajectory with their scenarios.
struct Trajectory {
    cases: Vec<(StudyCase, Scenario)>,
}

fn trajectories(base: &Scenario, all: &[StudyCase]) -> Result<Vec<Trajectory>> {
    let mut out: Vec<Trajectory> = Vec::new();
    for c in all {
        let s = final_approach(base, &c.spec)?;
        let key = |x: &FinalApproachSpec| (x.flight_path_angle_deg, x.thrust_accel_g, x.slant_range_m);
        match out.last_mut() {
            Some(t) if key(&t.cases[0].0.spec) == key(&c.spec) => t.cases.push((*c, s)),
            _ => out.push(Trajectory { cases: vec![(*c, s)] }),
        }
    }
    Ok(out)
}

/// One trajectory's rows: its cases replayed on one recording (`share`) or each run on its own.
fn run_trajectory(t: &Trajectory, opts: &Options, share: bool, tick: &(dyn Fn() + Sync)) -> Result<Vec<Row>> {
    let (runs, epochs): (Vec<LinCov>, _) = if share {
        let mut tape_s = t.cases[0].1.clone();
        for (_, s) in &t.cases[1..] {
            covariance::engine::widen_windows(&mut tape_s, s);
        }
        let tape = Tape::record(&tape_s, opts)?;
        // Groups of cases that differ only in their schedules, in case order.
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for (i, (_, s)) in t.cases.iter().enumerate() {
            match groups.iter_mut().find(|g| covariance::engine::same_error_levels(&t.cases[g[0]].1, s)) {
                Some(g) => g.push(i),
                None => groups.push(vec![i]),
            }
        }
        let mut runs: Vec<Option<LinCov>> = t.cases.iter().map(|_| None).collect();
        for g in groups {
            let members: Vec<&Scenario> = g.iter().map(|&i| &t.cases[i].1).collect();
            for (i, l) in g.iter().zip(tape.replay_group(&members)?) {
                runs[*i] = Some(l);
                tick();
            }
        }
        let runs = runs.into_iter().map(|l| l.context("a case was never replayed")).collect::<Result<_>>()?;
        (runs, tape.sampling_epochs())
    } else {
        let runs = t
            .cases
            .iter()
            .map(|(_, s)| {
                let l = covariance::run(s, opts);
                tick();
                l
            })
            .collect::<Result<_>>()?;
        let s = &t.cases[0].1;
        (runs, epochs_of(s, &harness::closed_loop::fly_reference(s)?))
    };
    t.cases.iter().zip(&runs).map(|((c, s), l)| row(c, s, l, &scan_times(s, &epochs))).collect()
}

/// The least-squares line y = b₀ + b₁ x and its R².
pub fn fit(x: &[f64], y: &[f64]) -> (f64, f64, f64) {
    let pts: Vec<(f64, f64)> =
        x.iter().zip(y).filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (*a, *b)).collect();
    let n = pts.len() as f64;
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let syy: f64 = pts.iter().map(|p| (p.1 - my).powi(2)).sum();
    let b1 = sxy / sxx;
    let b0 = my - b1 * mx;
    let ss_res: f64 = pts.iter().map(|p| (p.1 - b0 - b1 * p.0).powi(2)).sum();
    (b0, b1, 1.0 - ss_res / syy)
}

/// Guidance cycles per held map in the study ([`covariance::engine::Numerics::held_cycles`]).
pub const HELD_CYCLES: usize = 10;

/// The study's LinCov options: the other studies' (`Options::default()`) with the final
/// approach's guidance cycles held [`HELD_CYCLES`] at a time (1 s blocks: the default holds the
/// frames of one cycle and composes each cycle's guidance step on its own; braking's blocks by
/// the time to go do not apply, the final approach flying no braking phase) and without the
/// eigendecomposition of `C_A` at the events (a diagnostic the rows do not read). Holding the
/// cycles takes the recording from over half of the study's time to under a third; it moves
/// every row's 3σ by at most 3.8e-4 relative from the default numerics' (all 4,032 cases,
/// `docs/results.md`), and the test `the_study_numerics_stay_within_their_bound` holds the
/// cases of two trajectories to 0.5 %.
pub fn options() -> Options {
    let mut o = Options { min_eigenvalue: false, ..Options::default() };
    o.numerics.held_cycles = HELD_CYCLES;
    o
}

/// Runs `cases` on `base` (chapter 7's preset) with `opts` ([`options`]), sharing references
/// (`share`) or not, in parallel over trajectories; `tick` is called once per finished case.
pub fn run(
    base: &Scenario,
    cases: &[StudyCase],
    share: bool,
    opts: &Options,
    tick: &(dyn Fn() + Sync),
) -> Result<Study> {
    let opts = *opts;
    let trajs = trajectories(base, cases)?;
    let per: Vec<Result<Vec<Row>>> = trajs.par_iter().map(|t| run_trajectory(t, &opts, share, tick)).collect();
    let mut rows = Vec::with_capacity(cases.len());
    for r in per {
        rows.extend(r?);
    }
    let x: Vec<f64> = rows.iter().map(|r| r.time_after_last_scan_s).collect();
    let y: Vec<f64> = rows.iter().map(|r| r.ellipse_radius_3sigma_m).collect();
    let (fit_intercept_m, fit_slope_m_s, fit_r_squared) = fit(&x, &y);
    Ok(Study { rows, fit_intercept_m, fit_slope_m_s, fit_r_squared })
}

/// The CSV columns, in order.
pub const CSV_COLUMNS: [&str; 17] = [
    "case",
    "flight_path_angle_deg",
    "thrust_accel_g",
    "slant_range_m",
    "initial_velocity_3sigma_m_s",
    "velocimeter",
    "velocimeter_cutoff_m",
    "hda_scans",
    "scans",
    "last_scan_s",
    "touchdown_s",
    "time_after_last_scan_s",
    "downrange_3sigma_m",
    "crossrange_3sigma_m",
    "ellipse_radius_3sigma_m",
    "fit_residual_m",
    "fit_r_squared",
];

/// The study as CSV (one row per case, [`CSV_COLUMNS`]).
pub fn csv(s: &Study) -> String {
    let mut out = CSV_COLUMNS.join(",") + "\n";
    for r in &s.rows {
        let resid = r.ellipse_radius_3sigma_m - (s.fit_intercept_m + s.fit_slope_m_s * r.time_after_last_scan_s);
        out += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.case,
            r.flight_path_angle_deg,
            r.thrust_accel_g,
            r.slant_range_m,
            r.initial_velocity_3sigma_m_s,
            r.velocimeter,
            r.velocimeter_cutoff_m,
            r.hda_scans,
            r.scans,
            r.last_scan_s,
            r.touchdown_s,
            r.time_after_last_scan_s,
            r.downrange_3sigma_m,
            r.crossrange_3sigma_m,
            r.ellipse_radius_3sigma_m,
            resid,
            s.fit_r_squared
        );
    }
    out
}

/// A summary table: per case, velocimeter and cut-off, the range of the 3σ ellipse radius and of
/// the time after the last scan, and the fit.
pub fn text(s: &Study) -> String {
    let mut out = String::from(
        "final approach study (thesis section 7.2): hazard-relative horizontal navigation error at touchdown, 3σ\n\
         case  velocimeter  cut-off   runs   time after last scan [s]   ellipse radius 3σ [m]   downrange / crossrange 3σ, median [m]\n",
    );
    let mut keys: Vec<(u8, String, f64)> = Vec::new();
    for r in &s.rows {
        let k = (r.case, r.velocimeter.clone(), r.velocimeter_cutoff_m);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    for (case, vel, cut) in keys {
        let rows: Vec<&Row> =
            s.rows.iter().filter(|r| r.case == case && r.velocimeter == vel && r.velocimeter_cutoff_m == cut).collect();
        let range = |f: &dyn Fn(&Row) -> f64| {
            let v: Vec<f64> = rows.iter().map(|r| f(r)).collect();
            (v.iter().copied().fold(f64::INFINITY, f64::min), v.iter().copied().fold(f64::NEG_INFINITY, f64::max))
        };
        let median = |f: &dyn Fn(&Row) -> f64| {
            let mut v: Vec<f64> = rows.iter().map(|r| f(r)).collect();
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
        };
        let (t0, t1) = range(&|r| r.time_after_last_scan_s);
        let (e0, e1) = range(&|r| r.ellipse_radius_3sigma_m);
        out += &format!(
            "{case:>4}  {vel:<11}  {cut:>5.0} m  {:>5}   {t0:>8.1} - {t1:<8.1}         {e0:>7.2} - {e1:<7.2}         {:.2} / {:.2}\n",
            rows.len(),
            median(&|r| r.downrange_3sigma_m),
            median(&|r| r.crossrange_3sigma_m),
        );
    }
    out += &format!(
        "least-squares line over all {} runs: ellipse radius 3σ = {:.3} m + {:.4} m/s × time after last scan; R² = {:.3}\n",
        s.rows.len(),
        s.fit_intercept_m,
        s.fit_slope_m_s,
        s.fit_r_squared
    );
    out
}
