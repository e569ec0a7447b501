//! Monte Carlo campaigns: N dispersed runs of the same partition and plant as `lander run`, in
//! parallel, with ensemble statistics on a fixed time grid and at events, and the filter's
//! consistency statistics (NEES of position, velocity and attitude error; NIS per sensor).
//!
//! Run i of a campaign seeded S draws every random number from streams derived from (S, i) alone,
//! so it equals `lander run --seed S --run i`, and any split into shards merges to exactly the
//! unsharded statistics: shards keep per-run values, and the statistics are always computed from
//! all runs in index order.

use anyhow::{Context, Result, bail};
use harness::closed_loop::{Trajectory, fly_reference};
use harness::run::{
    EVENT_AFTER_PDI, EVENT_PDI, EVENT_TERMINAL, EVENT_TOUCHDOWN, NavSample, RunSummary, SAMPLE_EVERY_S,
    run_dispersed_sampled,
};
use harness::verdict::{HEALTH_LIMITS, NO_TOUCHDOWN, TOUCHDOWN_LIMITS};
use interfaces::conventions::{attitude_error_body, lvlh_to_mci};
use interfaces::msgs::Phase;
use interfaces::scenario::Scenario;
use nalgebra::{SMatrix, SVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Values of one run at one grid time or event.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Time \[s\].
    pub t_s: f64,
    /// True dispersion from the reference at the same time: position (LVLH of the reference:
    /// downrange, crossrange, up) and velocity \[m, m/s\].
    pub dispersion: [f64; 6],
    /// Navigation error, estimate minus truth: position and velocity (LVLH of the reference at
    /// the same time, LinCov's axes; the truth's where the run outlives the reference), attitude
    /// (the reference's body axes; the run's own where it outlives the reference) \[m, m/s, rad\].
    pub nav_error: [f64; 9],
    /// Site-relative position navigation error (the axes of `nav_error`) \[m\].
    pub relative_nav_error: [f64; 3],
    /// NEES of position, velocity and attitude error (3 degrees of freedom each).
    pub nees: [f64; 3],
    /// The filter's own 1σ of the navigation error, in the axes of `nav_error`.
    pub filter_sigma: [f64; 9],
    /// ΔV dispersion \[m/s\].
    pub dv_dispersion: f64,
}

/// One run of a campaign, as a shard stores it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CampaignRun {
    /// Run index.
    pub run: u64,
    /// The run's summary.
    pub summary: RunSummary,
    /// Values on the grid (index = time / grid spacing); `None` after the run ended.
    pub grid: Vec<Option<Point>>,
    /// PDI, start of terminal descent, touchdown.
    pub events: [Option<Point>; 3],
    /// At the start of the final descent: as long after the run's own PDI as the reference's
    /// ([`final_descent_frame`]) is after its PDI, where LinCov's event of that name is.
    pub final_descent_3km: Option<Point>,
    /// NIS per aiding sensor ([`AIDING_SENSORS`]): (measurement time \[ms\], NIS, dimension).
    pub nis: [Vec<(u64, f64, u8)>; AIDING_SENSORS.len()],
}

impl CampaignRun {
    /// The run's NEES of block `b` (position, velocity, attitude) averaged over its grid
    /// epochs; `None` without any.
    pub fn nees_mean(&self, b: usize) -> Option<f64> {
        let x: Vec<f64> = self.grid.iter().flatten().map(|p| p.nees[b]).collect();
        (!x.is_empty()).then(|| x.iter().sum::<f64>() / x.len() as f64)
    }

    /// The run's NIS of aiding sensor `k` ([`AIDING_SENSORS`]) summed
    /// over its measurements per degree of freedom; `None` without any.
    pub fn nis_per_dof(&self, k: usize) -> Option<f64> {
        let v = self.nis.get(k)?;
        let dof: f64 = v.iter().map(|x| f64::from(x.2)).sum();
        (dof > 0.0).then(|| v.iter().map(|x| x.1).sum::<f64>() / dof)
    }
}

/// The aiding sensors, in the flight software's order ([`interfaces::msgs::Sensor`] from 1).
pub const AIDING_SENSORS: [&str; 5] = ["star_tracker", "altimeter", "trn", "velocimeter", "hda"];

/// The format of shard files this build writes and reads (1: the unversioned files before it;
/// 2: without the final-descent point; 3: without the HDA imager; 4: without the checksum).
pub const SHARD_FORMAT: u32 = 5;

/// The first bytes of a shard file.
pub const SHARD_MAGIC: &[u8; 8] = b"LDRSHARD";

/// The commit this build was made from (`git rev-parse HEAD` when it was built; "unknown"
/// outside a git checkout).
pub const COMMIT: &str = env!("LANDER_COMMIT");

/// What a shard is: which campaign of which scenario, which of its runs, made by which build.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardIdentity {
    /// [`SHARD_FORMAT`] of the file.
    pub format: u32,
    /// Scenario name (for messages; the hash is what must agree).
    pub scenario: String,
    /// [`scenario_hash`] of the scenario the runs flew, hex.
    pub scenario_hash: String,
    /// Campaign seed.
    pub seed: u64,
    /// Total runs of the campaign.
    pub runs: u64,
    /// This shard's index I of `shards` K: it holds the runs i ≡ I mod K.
    pub shard: u64,
    /// Shards of the campaign.
    pub shards: u64,
    /// [`COMMIT`] of the build that flew the runs.
    pub commit: String,
}

/// A shard file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Shard {
    /// What it is.
    pub identity: ShardIdentity,
    /// This shard's runs.
    pub members: Vec<CampaignRun>,
}

/// The canonical hash of a scenario's parsed content (every parameter, exactly; not its name
/// nor its file's layout or comments): FNV-1a 64 over its postcard encoding with the name
/// cleared, hex.
pub fn scenario_hash(s: &Scenario) -> String {
    let mut c = s.clone();
    c.name.clear();
    let bytes = postcard::to_stdvec(&c).unwrap_or_default();
    format!("{:016x}", fnv1a64(&bytes))
}

/// FNV-1a 64 of `bytes`. For a fixed byte its step `h ↦ (h ^ b) · p` is a bijection of the state
/// (`p` is odd), so two inputs of one length that differ in a single byte always hash apart: a
/// shard's checksum refuses every one-byte edit, and any other with probability 1 − 2⁻⁶⁴ for
/// unstructured damage.
fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3))
}

fn nees(e: &[f64], cov: &[[f64; 9]; 9], first: usize) -> f64 {
    let mut p = SMatrix::<f64, 3, 3>::zeros();
    for i in 0..3 {
        for j in 0..3 {
            p[(i, j)] = cov[first + i][first + j];
        }
    }
    let v = SVector::<f64, 3>::new(e[0], e[1], e[2]);
    p.try_inverse().map_or(f64::NAN, |pi| (v.transpose() * pi * v)[(0, 0)])
}

fn point(smp: &NavSample, reference: Option<&harness::closed_loop::Sample>) -> Point {
    // The navigation error's axes are LinCov's: the reference's LVLH at the same time. Each
    // run's own LVLH would turn with its velocity, which in a dispersed final approach can point
    // tens of degrees away from the reference's (a kilometre-level position correction steered
    // out in the last minute of `chapter7`), and so mix downrange into crossrange.
    // The attitude error likewise goes into the reference's body axes: a run rolled about its
    // thrust axis relative to the reference would otherwise mix body y into z.
    let (l_axes, b_axes) = match reference {
        Some(r) => (
            lvlh_to_mci(&r.x.r_mci, &r.x.v_mci).transpose(),
            (r.x.q_body_to_mci.inverse() * smp.q_true).to_rotation_matrix().into_inner(),
        ),
        None => (lvlh_to_mci(&smp.r_true, &smp.v_true).transpose(), interfaces::Mat3::identity()),
    };
    let er = smp.r_est - smp.r_true;
    let ev = smp.v_est - smp.v_true;
    let ea_body = attitude_error_body(&smp.q_est, &smp.q_true);
    let ea = b_axes * ea_body;
    let (pe, ve) = (l_axes * er, l_axes * ev);
    let rel = l_axes * ((smp.r_est - smp.site_est) - (smp.r_true - smp.site_true));
    let (disp, dv) = match reference {
        Some(r) => {
            let (dp, dvv) = (l_axes * (smp.r_true - r.x.r_mci), l_axes * (smp.v_true - r.x.v_mci));
            ([dp.x, dp.y, dp.z, dvv.x, dvv.y, dvv.z], smp.dv_true - r.x.dv_m_s)
        }
        None => ([f64::NAN; 6], f64::NAN),
    };
    Point {
        t_s: smp.t_s,
        dispersion: disp,
        nav_error: [pe.x, pe.y, pe.z, ve.x, ve.y, ve.z, ea.x, ea.y, ea.z],
        relative_nav_error: [rel.x, rel.y, rel.z],
        nees: [
            nees(&[er.x, er.y, er.z], &smp.cov, 0),
            nees(&[ev.x, ev.y, ev.z], &smp.cov, 3),
            nees(&[ea_body.x, ea_body.y, ea_body.z], &smp.cov, 6),
        ],
        dv_dispersion: dv,
        filter_sigma: filter_sigma(&smp.cov, &l_axes, &b_axes),
    }
}

/// 1σ per axis of the filter's position and velocity covariance rotated into `l` (MCI → LVLH),
/// and of its attitude covariance rotated into `b` (the run's body → the axes of the report).
fn filter_sigma(cov: &[[f64; 9]; 9], l: &interfaces::Mat3, b: &interfaces::Mat3) -> [f64; 9] {
    let block = |first: usize| interfaces::Mat3::from_fn(|i, j| cov[first + i][first + j]);
    let (p, v, a) = (block(0), block(3), block(6));
    let (pl, vl, a) = (l * p * l.transpose(), l * v * l.transpose(), b * a * b.transpose());
    let s = |x: f64| x.max(0.0).sqrt();
    [
        s(pl[(0, 0)]),
        s(pl[(1, 1)]),
        s(pl[(2, 2)]),
        s(vl[(0, 0)]),
        s(vl[(1, 1)]),
        s(vl[(2, 2)]),
        s(a[(0, 0)]),
        s(a[(1, 1)]),
        s(a[(2, 2)]),
    ]
}

/// Reference sample nearest in time (the reference is sampled every frame).
pub fn ref_at(traj: &Trajectory, t_s: f64) -> Option<&harness::closed_loop::Sample> {
    let k = (t_s / traj.frame_s).round() as usize;
    traj.samples.get(k)
}

/// Altitude of the final descent's start \[m\] (the thesis' "3 km" epoch).
pub const FINAL_DESCENT_ALTITUDE_M: f64 = 3000.0;

/// The frame at which the reference starts its final descent: its first frame after PDI whose
/// altitude above the mean sphere is below [`FINAL_DESCENT_ALTITUDE_M`] (LinCov's
/// `FinalDescent3Km`).
pub fn final_descent_frame(traj: &Trajectory) -> Option<u64> {
    let pdi = traj.phase_start[Phase::Braking as usize]?;
    let below = |smp: &harness::closed_loop::Sample| {
        smp.x.r_mci.norm() - interfaces::constants::R_MOON_M < FINAL_DESCENT_ALTITUDE_M
    };
    traj.samples.get(pdi..)?.iter().position(below).map(|i| (pdi + i) as u64)
}

/// Reference event sample ([`harness::run::RunResult::events`]' indices): PDI, start of terminal
/// descent, touchdown frame, start of the final descent.
fn ref_event(traj: &Trajectory, e: usize) -> Option<&harness::closed_loop::Sample> {
    match e {
        EVENT_PDI => traj.phase_start[Phase::Braking as usize].and_then(|i| traj.samples.get(i)),
        EVENT_TERMINAL => traj.phase_start[Phase::TerminalDescent as usize].and_then(|i| traj.samples.get(i)),
        EVENT_AFTER_PDI => final_descent_frame(traj).and_then(|k| traj.samples.get(k as usize)),
        _ => traj.samples.last(),
    }
}

/// Flies run `run` and reduces it to campaign values.
pub fn campaign_run(s: &Scenario, reference: &Trajectory, seed: u64, run: u64) -> Result<CampaignRun> {
    let pdi = reference.phase_start[Phase::Braking as usize].map(|k| k as u64);
    let after_pdi = final_descent_frame(reference).zip(pdi).map(|(k, p)| k - p);
    let r = run_dispersed_sampled(s, seed, run, after_pdi)?;
    let n_grid = (s.time.max_flight_time_s / SAMPLE_EVERY_S) as usize + 1;
    let mut grid = vec![None; n_grid];
    for (i, smp) in r.samples.iter().enumerate() {
        if r.events.contains(&Some(i)) && ((smp.t_s / SAMPLE_EVERY_S).fract() > 1e-9) {
            continue;
        }
        let g = (smp.t_s / SAMPLE_EVERY_S).round() as usize;
        if let Some(slot) = grid.get_mut(g) {
            *slot = Some(point(smp, ref_at(reference, smp.t_s)));
        }
    }
    let at = |e: usize| r.events[e].and_then(|i| r.samples.get(i)).map(|smp| point(smp, ref_event(reference, e)));
    let events = [EVENT_PDI, EVENT_TERMINAL, EVENT_TOUCHDOWN].map(at);
    let final_descent_3km = at(EVENT_AFTER_PDI);
    let mut nis: [Vec<(u64, f64, u8)>; AIDING_SENSORS.len()] = Default::default();
    for n in &r.nis {
        if let Some(v) = nis.get_mut(n.sensor as usize - 1) {
            v.push(((n.t_s * 1e3).round() as u64, n.nis, n.dim));
        }
    }
    Ok(CampaignRun { run, summary: r.summary, grid, events, final_descent_3km, nis })
}

/// The run indices `i ≡ shard (mod shards)` of a campaign of `runs` runs, stepped to (not
/// filtered from the whole campaign: a shard's work is its own size, whatever the campaign's).
/// Empty for `shards` = 0.
pub fn shard_members(runs: u64, shard: u64, shards: u64) -> impl Iterator<Item = u64> {
    let step = usize::try_from(shards).unwrap_or(usize::MAX).max(1);
    (shard..if shards == 0 { shard } else { runs }).step_by(step)
}

/// How many [`shard_members`] there are, counted without listing them (0 for `shards` = 0).
pub fn shard_size(runs: u64, shard: u64, shards: u64) -> u64 {
    if shards == 0 { 0 } else { runs.saturating_sub(shard).div_ceil(shards) }
}

/// Runs the members `i ≡ shard (mod shards)` of a campaign of `runs` runs, in parallel.
pub fn run_shard(s: &Scenario, seed: u64, runs: u64, shard: u64, shards: u64, progress: bool) -> Result<Shard> {
    let reference = fly_reference(s)?;
    let members: Vec<u64> = shard_members(runs, shard, shards).collect();
    let bar =
        if progress { indicatif::ProgressBar::new(members.len() as u64) } else { indicatif::ProgressBar::hidden() };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {per_sec}, eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let out: Result<Vec<CampaignRun>> = members
        .par_iter()
        .map(|&i| {
            let r = campaign_run(s, &reference, seed, i);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let identity = ShardIdentity {
        format: SHARD_FORMAT,
        scenario: s.name.to_string(),
        scenario_hash: scenario_hash(s),
        seed,
        runs,
        shard,
        shards,
        commit: COMMIT.to_owned(),
    };
    Ok(Shard { identity, members: out? })
}

/// Ensemble statistics of one quantity set at one time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointStats {
    /// Time \[s\] (grid) or mean time (events).
    pub t_s: f64,
    /// Runs contributing.
    pub n: usize,
    /// Sample standard deviation of the true dispersion (pos LVLH, vel LVLH).
    #[serde(with = "harness::labels::pos_vel")]
    pub dispersion_sigma: [f64; 6],
    /// Sample standard deviation of the navigation error (pos, vel LVLH; attitude body \[rad\]).
    #[serde(with = "harness::labels::pos_vel_att")]
    pub nav_error_sigma: [f64; 9],
    /// Sample mean of the navigation error.
    #[serde(with = "harness::labels::pos_vel_att")]
    pub nav_error_mean: [f64; 9],
    /// Sample standard deviation of the site-relative position navigation error.
    #[serde(with = "harness::labels::lf_m")]
    pub relative_nav_error_sigma: [f64; 3],
    /// Average NEES of position, velocity, attitude error (3 expected for each).
    #[serde(with = "harness::labels::blocks")]
    pub nees_mean: [f64; 3],
    /// Sample standard deviation of the ΔV dispersion \[m/s\].
    #[serde(rename = "dv_sigma_m_s")]
    pub dv_sigma: f64,
    /// Standard deviation of the time itself (PDI time dispersion at the PDI event) \[s\].
    #[serde(rename = "t_sigma_s")]
    pub t_sigma: f64,
}

/// Campaign statistics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CampaignStats {
    /// Seed.
    pub seed: u64,
    /// Runs.
    pub runs: u64,
    /// Runs that landed.
    pub landed: u64,
    /// Runs whose verdict passed (contact within every limit, flight software healthy).
    pub verdict_pass: u64,
    /// Runs whose verdict failed for each kind: no touchdown, contact outside a limit,
    /// flight-software health outside a limit (a run may fail for more than one).
    #[serde(with = "harness::labels::verdict_failures")]
    pub verdict_failed: [u64; 3],
    /// Grid statistics (every `SAMPLE_EVERY_S` from the epoch).
    pub grid: Vec<PointStats>,
    /// PDI, start of terminal descent, touchdown.
    pub events: Vec<PointStats>,
    /// Two-sided 95 % bounds of the average NEES (3 degrees of freedom) for this many runs.
    #[serde(with = "harness::labels::bounds")]
    pub nees_bounds: [f64; 2],
    /// Fraction of grid epochs whose average NEES lies inside the bounds: position, velocity,
    /// attitude.
    #[serde(with = "harness::labels::blocks")]
    pub nees_fraction_inside: [f64; 3],
    /// The fraction-inside criterion against its distribution for a consistent filter with this
    /// campaign's correlation between epochs: position, velocity, attitude.
    #[serde(with = "harness::labels::blocks")]
    pub nees_gate: [NeesGate; 3],
    /// Per sensor (star tracker, altimeter, TRN, velocimeter).
    pub nis: Vec<NisStats>,
    /// Touchdown at contact (the runs' summaries, interpolated to zero height), landing frame.
    pub touchdown: TouchdownStats,
    /// The filter's consistency run by run: NEES of position, velocity, attitude, then NIS of
    /// each aiding sensor ([`consistency`]).
    pub consistency: Vec<Consistency>,
}

/// One consistency statistic of the filter over a campaign, from its runs' own averages: for
/// NEES, each run's average over its grid epochs divided by the 3 degrees of freedom; for NIS,
/// each run's sum over its measurements divided by their degrees of freedom. Each is the ratio
/// of the error's actual variance to the variance the filter claims (1 for a consistent filter);
/// the runs are independent, so their mean's standard error is the runs' spread over √N, however
/// the values within a run are correlated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Consistency {
    /// `nees_pos`, `nees_vel`, `nees_att`, `nis_star_tracker`, `nis_altimeter`, `nis_trn`,
    /// `nis_velocimeter`.
    pub statistic: String,
    /// Runs with a value.
    pub runs: usize,
    /// Mean over the runs of their variance ratio.
    pub mean_ratio: f64,
    /// Its standard error (sample σ of the runs' ratios over √runs).
    pub standard_error: f64,
}

/// The [`Consistency`] statistics of `runs` (statistics of fewer than two runs are left out).
pub fn consistency(runs: &[CampaignRun]) -> Vec<Consistency> {
    let mut per_run: Vec<(String, Vec<f64>)> = Vec::new();
    for (b, name) in ["pos", "vel", "att"].iter().enumerate() {
        let v = runs.iter().filter_map(|r| r.nees_mean(b).map(|m| m / 3.0)).collect();
        per_run.push((format!("nees_{name}"), v));
    }
    for (k, name) in AIDING_SENSORS.iter().enumerate() {
        let v = runs.iter().filter_map(|r| r.nis_per_dof(k)).collect();
        per_run.push((format!("nis_{name}"), v));
    }
    per_run
        .into_iter()
        .filter(|(_, v)| v.len() >= 2)
        .map(|(statistic, v)| {
            let n = v.len() as f64;
            let m = v.iter().sum::<f64>() / n;
            let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            Consistency { statistic, runs: v.len(), mean_ratio: m, standard_error: sd / n.sqrt() }
        })
        .collect()
}

/// The "average NEES inside its band at most epochs" criterion for one block, with what it means
/// for epochs that are not independent.
///
/// The runs are independent, so the campaign's average NEES `m(t)` has the per-run NEES's
/// correlation `ρ` between epochs. For a consistent filter, `m(t)` at each epoch is inside its
/// two-sided 95 % band with probability 0.95; the fraction of epochs inside then has the
/// distribution of the fraction of `|g(t)| ≤ 1.96` for a Gaussian process `g` with correlation
/// `ρ` (the Gaussian copula of `m`, which for many runs is nearly Gaussian itself). `ρ` is
/// estimated over the runs: it describes how the errors persist, not whether the filter is
/// consistent.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NeesGate {
    /// Epochs (every run present).
    pub epochs: usize,
    /// Effective number of independent epochs, `E² / Σ ρ²`.
    pub effective_epochs: f64,
    /// Fraction of the epochs inside the band.
    pub fraction_inside: f64,
    /// Of consistent campaigns with this correlation: the average fraction inside (0.95 up to
    /// the draws' sampling), the share with fewer than 90 % inside, and the share with as few
    /// inside as this campaign (the criterion's p-value).
    pub null_mean_fraction: f64,
    /// See `null_mean_fraction`.
    pub null_below_90: f64,
    /// See `null_mean_fraction`.
    pub p_as_few_inside: f64,
}

/// Draws of the null distribution in [`nees_gate`].
pub const NEES_GATE_DRAWS: usize = 2000;

/// The criterion for the per-run NEES `x` (runs × epochs) against `bounds`, with `draws` draws
/// of the consistent filter's distribution from the stream `(seed, run)`.
pub fn nees_gate(x: &nalgebra::DMatrix<f64>, bounds: [f64; 2], draws: usize, seed: u64, run: u64) -> NeesGate {
    let (n, ne) = x.shape();
    let mut z = x.clone();
    let mut inside = 0usize;
    for j in 0..ne {
        let mut col = z.column_mut(j);
        let mean = col.mean();
        inside += usize::from(mean >= bounds[0] && mean <= bounds[1]);
        col.add_scalar_mut(-mean);
        let sd = (col.norm_squared() / (n as f64 - 1.0).max(1.0)).sqrt();
        if sd > 0.0 {
            col /= sd;
        }
    }
    let fraction_inside = inside as f64 / ne.max(1) as f64;
    let rho = (z.transpose() * &z) / (n as f64 - 1.0).max(1.0);
    let sum_sq: f64 = rho.iter().map(|v| v * v).sum();
    let effective_epochs = if sum_sq > 0.0 { (ne * ne) as f64 / sum_sq } else { f64::NAN };
    // g ~ N(0, ρ) by the eigen-decomposition (ρ is positive semi-definite; rounding's negative
    // eigenvalues are clipped). No epochs, a non-finite ρ (runs with non-finite NEES) or a
    // decomposition that does not converge in bounded iterations leave the null unknown.
    let unknown = NeesGate {
        epochs: ne,
        effective_epochs,
        fraction_inside,
        null_mean_fraction: f64::NAN,
        null_below_90: f64::NAN,
        p_as_few_inside: f64::NAN,
    };
    if ne == 0 || !rho.iter().all(|v| v.is_finite()) {
        return unknown;
    }
    let Some(eig) = rho.clone().try_symmetric_eigen(f64::EPSILON, 10_000) else { return unknown };
    let scale = eig.eigenvalues.map(|l| l.max(0.0).sqrt());
    let mut rng = sim::random::Stream::new(seed, run, sim::random::StreamId::InitialConditions);
    let (mut mean, mut below, mut as_few) = (0.0, 0usize, 0usize);
    for _ in 0..draws {
        let u = nalgebra::DVector::<f64>::from_fn(ne, |_, _| rng.normal()).component_mul(&scale);
        let g = &eig.eigenvectors * u;
        let f = g.iter().filter(|v| v.abs() <= 1.959_964).count() as f64 / ne.max(1) as f64;
        mean += f;
        below += usize::from(f < 0.9);
        as_few += usize::from(f <= fraction_inside);
    }
    let d = draws.max(1) as f64;
    NeesGate {
        epochs: ne,
        effective_epochs,
        fraction_inside,
        null_mean_fraction: mean / d,
        null_below_90: below as f64 / d,
        p_as_few_inside: as_few as f64 / d,
    }
}

/// One sensor's normalized innovations over a campaign.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NisStats {
    /// Sensor name.
    pub sensor: String,
    /// Samples, all runs.
    pub samples: usize,
    /// Mean NIS per degree of freedom over every sample of every run, pooled.
    pub mean_per_dof: f64,
    /// Two-sided 95 % χ² bounds of the pooled mean (for independent samples).
    #[serde(with = "harness::labels::bounds")]
    pub bounds: [f64; 2],
    /// Measurement epochs: times at which at least half the runs measured.
    pub epochs: usize,
    /// Fraction of those epochs whose average NIS per degree of freedom over the runs that
    /// measured then lies inside its two-sided 95 % χ² band for that many runs.
    pub epoch_fraction_inside: f64,
}

/// Sample standard deviations at contact, landing frame at the true site (downrange,
/// crossrange, up).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TouchdownStats {
    /// Runs that landed.
    pub n: usize,
    /// Position relative to the site \[m\].
    #[serde(with = "harness::labels::lf_m")]
    pub position_sigma: [f64; 3],
    /// Surface-relative velocity \[m/s\].
    #[serde(with = "harness::labels::lf_m_s")]
    pub velocity_sigma: [f64; 3],
    /// Relative navigation error \[m\].
    #[serde(with = "harness::labels::lf_m")]
    pub relative_nav_error_sigma: [f64; 3],
    /// ΔV from PDI to contact \[m/s\].
    #[serde(rename = "dv_sigma_m_s")]
    pub dv_sigma: f64,
}

fn touchdown_stats(runs: &[CampaignRun]) -> TouchdownStats {
    let landed: Vec<&RunSummary> = runs.iter().map(|r| &r.summary).filter(|s| s.landed).collect();
    let n = landed.len();
    let sigma = |f: &dyn Fn(&RunSummary) -> f64| {
        if n < 2 {
            return f64::NAN;
        }
        let m = landed.iter().map(|s| f(s)).sum::<f64>() / n as f64;
        (landed.iter().map(|s| (f(s) - m).powi(2)).sum::<f64>() / (n as f64 - 1.0)).sqrt()
    };
    let v3 = |f: &dyn Fn(&RunSummary) -> [f64; 3]| [sigma(&|s| f(s)[0]), sigma(&|s| f(s)[1]), sigma(&|s| f(s)[2])];
    TouchdownStats {
        n,
        position_sigma: v3(&|s| s.touchdown_position_lf_m),
        velocity_sigma: v3(&|s| s.touchdown_velocity_lf_m_s),
        relative_nav_error_sigma: v3(&|s| s.nav_error_relative_position_lf_m),
        dv_sigma: sigma(&|s| s.dv_true_m_s),
    }
}

/// Wilson-Hilferty quantile of the χ² distribution with `k` degrees of freedom at standard normal
/// quantile `z` (within 0.2 % for k ≥ 30; the campaign bands use k = 3N).
pub fn chi2_quantile(k: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

fn stats_of(points: &[Point]) -> PointStats {
    let n = points.len();
    let nf = n as f64;
    let mean = |f: &dyn Fn(&Point) -> f64| points.iter().map(f).sum::<f64>() / nf;
    let sigma = |f: &dyn Fn(&Point) -> f64| {
        if n < 2 {
            return f64::NAN;
        }
        let m = mean(f);
        (points.iter().map(|p| (f(p) - m).powi(2)).sum::<f64>() / (nf - 1.0)).sqrt()
    };
    let mut ps = PointStats {
        t_s: mean(&|p| p.t_s),
        n,
        dispersion_sigma: [0.0; 6],
        nav_error_sigma: [0.0; 9],
        nav_error_mean: [0.0; 9],
        relative_nav_error_sigma: [0.0; 3],
        nees_mean: [0.0; 3],
        dv_sigma: sigma(&|p| p.dv_dispersion),
        t_sigma: sigma(&|p| p.t_s),
    };
    for i in 0..6 {
        ps.dispersion_sigma[i] = sigma(&|p| p.dispersion[i]);
    }
    for i in 0..9 {
        ps.nav_error_sigma[i] = sigma(&|p| p.nav_error[i]);
        ps.nav_error_mean[i] = mean(&|p| p.nav_error[i]);
    }
    for i in 0..3 {
        ps.relative_nav_error_sigma[i] = sigma(&|p| p.relative_nav_error[i]);
        ps.nees_mean[i] = mean(&|p| p.nees[i]);
    }
    ps
}

/// One measurement epoch of one sensor over a campaign.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NisEpoch {
    /// Measurement time \[ms\].
    pub t_ms: u64,
    /// Average NIS per degree of freedom over the runs that measured then.
    pub mean_per_dof: f64,
    /// Runs that measured then.
    pub runs: usize,
    /// Whether the average lies inside its two-sided 95 % χ² band for that many runs.
    pub inside: bool,
}

/// Sensor `k`'s (star tracker, altimeter, TRN, velocimeter) measurement epochs at which at least
/// half the runs measured, in time order. Sums run in run order, so that merged shards give the
/// same values as one campaign.
pub fn nis_epochs(runs: &[CampaignRun], k: usize) -> Vec<NisEpoch> {
    let mut epochs: std::collections::BTreeMap<u64, (f64, f64, usize)> = std::collections::BTreeMap::new();
    for r in runs {
        for &(t, v, d) in r.nis.get(k).map_or(&[][..], |v| &v[..]) {
            let e = epochs.entry(t).or_insert((0.0, 0.0, 0));
            e.0 += v;
            e.1 += f64::from(d);
            e.2 += 1;
        }
    }
    epochs
        .iter()
        .filter(|(_, e)| 2 * e.2 >= runs.len() && e.1 > 0.0)
        .map(|(&t_ms, &(sum, dof, n))| {
            let m = sum / dof;
            let b = [chi2_quantile(dof, -1.96) / dof, chi2_quantile(dof, 1.96) / dof];
            NisEpoch { t_ms, mean_per_dof: m, runs: n, inside: m >= b[0] && m <= b[1] }
        })
        .collect()
}

/// Statistics of a complete campaign (runs `0..runs`, each exactly once), in run order.
pub fn statistics(mut runs: Vec<CampaignRun>, seed: u64, total: u64) -> Result<CampaignStats> {
    runs.sort_by_key(|r| r.run);
    for (i, r) in runs.iter().enumerate() {
        if r.run != i as u64 {
            bail!("campaign incomplete or duplicated: expected run {i}, found run {}", r.run);
        }
    }
    if runs.len() as u64 != total {
        bail!("campaign has {} runs, expected {total}", runs.len());
    }
    // An ensemble's spread needs two members (and its NEES band, the χ² of N runs, N ≥ 1).
    if runs.len() < 2 {
        bail!("a campaign's statistics need at least 2 runs; this one has {}", runs.len());
    }
    let n_grid = runs.iter().map(|r| r.grid.len()).max().unwrap_or(0);
    let mut grid = Vec::new();
    for g in 0..n_grid {
        let pts: Vec<Point> = runs.iter().filter_map(|r| r.grid.get(g).copied().flatten()).collect();
        if pts.len() >= 2 {
            grid.push(stats_of(&pts));
        }
    }
    let events = (0..3).map(|e| stats_of(&runs.iter().filter_map(|r| r.events[e]).collect::<Vec<_>>())).collect();
    let n = runs.len() as f64;
    let nees_bounds = [chi2_quantile(3.0 * n, -1.96) / n, chi2_quantile(3.0 * n, 1.96) / n];
    // The epochs every run reached: the criterion's fraction inside and its gate, per block.
    let common: Vec<usize> =
        (0..n_grid).filter(|&g| runs.iter().all(|r| r.grid.get(g).is_some_and(Option::is_some))).collect();
    // The three blocks' gates are independent (each its own stream): computed in parallel.
    let gates: Vec<NeesGate> = (0..3usize)
        .into_par_iter()
        .map(|b| {
            let x = nalgebra::DMatrix::<f64>::from_fn(runs.len(), common.len(), |i, j| {
                runs[i].grid[common[j]].map_or(f64::NAN, |p| p.nees[b])
            });
            // The stream is the campaign's own (seed, a run index past any campaign's), so the
            // gate is the same for the merged shards as for the whole campaign.
            nees_gate(&x, nees_bounds, NEES_GATE_DRAWS, seed, u64::MAX - b as u64)
        })
        .collect();
    let nees_gate: [NeesGate; 3] = [gates[0], gates[1], gates[2]];
    let nees_fraction_inside = nees_gate.map(|g| g.fraction_inside);
    let names = AIDING_SENSORS;
    let nis = (0..names.len())
        .map(|k| {
            let all: Vec<(u64, f64, u8)> = runs.iter().flat_map(|r| r.nis[k].iter().copied()).collect();
            let dof: f64 = all.iter().map(|x| f64::from(x.2)).sum();
            let mean = if dof > 0.0 { all.iter().map(|x| x.1).sum::<f64>() / dof } else { f64::NAN };
            let band = |dof: f64| [chi2_quantile(dof, -1.96) / dof, chi2_quantile(dof, 1.96) / dof];
            let bounds = if dof > 0.0 { band(dof) } else { [f64::NAN; 2] };
            let sampled = nis_epochs(&runs, k);
            let inside = sampled.iter().filter(|e| e.inside).count();
            NisStats {
                sensor: names[k].to_owned(),
                samples: all.len(),
                mean_per_dof: mean,
                bounds,
                epochs: sampled.len(),
                epoch_fraction_inside: if sampled.is_empty() { f64::NAN } else { inside as f64 / sampled.len() as f64 },
            }
        })
        .collect();
    Ok(CampaignStats {
        seed,
        runs: total,
        landed: runs.iter().filter(|r| r.summary.landed).count() as u64,
        verdict_pass: runs.iter().filter(|r| r.summary.verdict.pass).count() as u64,
        verdict_failed: [NO_TOUCHDOWN, TOUCHDOWN_LIMITS, HEALTH_LIMITS].map(|bit| {
            runs.iter().filter(|r| r.summary.verdict.failures.iter().any(|f| f.kind.bit() == bit)).count() as u64
        }),
        grid,
        events,
        nees_bounds,
        nees_fraction_inside,
        nees_gate,
        nis,
        touchdown: touchdown_stats(&runs),
        consistency: consistency(&runs),
    })
}

/// Reads shard files and merges them.
pub fn merge(paths: &[std::path::PathBuf]) -> Result<CampaignStats> {
    let (members, seed, runs) = read_shards(paths)?;
    statistics(members, seed, runs)
}

/// Reads shard files (and the `shard-*.bin` files of directories) of one campaign: its runs, in
/// file order, with the campaign's seed and size.
pub fn read_shards(paths: &[std::path::PathBuf]) -> Result<(Vec<CampaignRun>, u64, u64)> {
    let (members, id) = read_campaign(paths)?;
    Ok((members, id.seed, id.runs))
}

/// The shard files among `paths` (a directory stands for its `shard-*.bin` files, sorted).
fn shard_files(paths: &[std::path::PathBuf]) -> Result<Vec<std::path::PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut v: Vec<_> = std::fs::read_dir(p)
                .with_context(|| format!("reading {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with("shard-") && n.ends_with(".bin"))
                })
                .collect();
            v.sort();
            out.extend(v);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// Length of a shard file's checksum: FNV-1a 64 of everything before it, little-endian.
const SHARD_CHECKSUM_BYTES: usize = 8;

/// A shard file's bytes: the magic, the shard in postcard (its identity first, so the format
/// leads; exact floating-point values, NaN included), then the checksum of both.
pub fn encode_shard(shard: &Shard) -> Result<Vec<u8>> {
    let mut bytes = SHARD_MAGIC.to_vec();
    bytes.extend(postcard::to_stdvec(shard).context("encoding shard")?);
    let sum = fnv1a64(&bytes);
    bytes.extend(sum.to_le_bytes());
    Ok(bytes)
}

/// `bytes` with their last 8 (the checksum) replaced by the checksum of the rest: a
/// damaged shard as it would be had the damage come before the checksum was taken (fuzzing uses
/// it to reach the decoder behind the checksum). Bytes too short to hold one are left as they are.
pub fn resealed_shard(bytes: &[u8]) -> Vec<u8> {
    let mut out = bytes.to_vec();
    if let Some(split) = bytes.len().checked_sub(SHARD_CHECKSUM_BYTES) {
        let sum = fnv1a64(&bytes[..split]);
        out[split..].copy_from_slice(&sum.to_le_bytes());
    }
    out
}

/// Decodes a shard file's bytes ([`encode_shard`]): the magic, the format, the checksum (a
/// truncated or altered file is refused before anything is read from it), then the shard, which
/// must end where the checksum begins.
pub fn decode_shard(bytes: &[u8]) -> Result<Shard> {
    let Some(rest) = bytes.strip_prefix(SHARD_MAGIC.as_slice()) else {
        bail!("not a lander shard of format {SHARD_FORMAT} (no {:?} magic: a file from before format 2?)", "LDRSHARD")
    };
    let (format, _) = postcard::take_from_bytes::<u32>(rest).context("reading the shard's format")?;
    let split = bytes.len().checked_sub(SHARD_CHECKSUM_BYTES).filter(|&k| k > SHARD_MAGIC.len());
    let (body, stored) = bytes.split_at(split.unwrap_or(bytes.len()));
    let stored = <[u8; SHARD_CHECKSUM_BYTES]>::try_from(stored).ok().map(u64::from_le_bytes);
    let computed = fnv1a64(body);
    if format != SHARD_FORMAT {
        // Another build's shard, or this format's with its format field damaged.
        let damaged = if stored == Some(computed) {
            ""
        } else {
            " (or a damaged file: its last 8 bytes are not the checksum this format ends with)"
        };
        bail!("a shard of format {format}; this lander reads format {SHARD_FORMAT}{damaged}");
    }
    let Some(stored) = stored else {
        bail!("a shard of {} bytes, too short to hold its checksum: the file is truncated", bytes.len())
    };
    if stored != computed {
        bail!(
            "the shard's checksum does not match its content (stored {stored:016x}, computed {computed:016x}): the \
             file is truncated or altered; rerun the array task that wrote it"
        );
    }
    let (shard, extra) =
        postcard::take_from_bytes::<Shard>(&body[SHARD_MAGIC.len()..]).context("decoding the shard")?;
    if !extra.is_empty() {
        bail!("{} bytes after the shard's content, before its checksum", extra.len());
    }
    let id = &shard.identity;
    if id.shards == 0 || id.shard >= id.shards {
        bail!("a shard numbered {}/{}", id.shard, id.shards);
    }
    if let Some(r) = shard.members.iter().find(|r| r.run >= id.runs || r.run % id.shards != id.shard) {
        bail!("run {} is not one of shard {}/{} of a {}-run campaign", r.run, id.shard, id.shards, id.runs);
    }
    Ok(shard)
}

/// Reads the shard files of one campaign (as [`read_shards`]) with their common identity. A
/// shard of another campaign, scenario, format, build or sharding, or one given twice, is
/// refused naming the file and what differs; a shard whose runs are not all there is refused;
/// a missing shard is named.
pub fn read_campaign(paths: &[std::path::PathBuf]) -> Result<(Vec<CampaignRun>, ShardIdentity)> {
    let mut members = Vec::new();
    let mut first: Option<(ShardIdentity, std::path::PathBuf)> = None;
    let mut seen = std::collections::BTreeSet::new();
    for f in shard_files(paths)? {
        let bytes = std::fs::read(&f).with_context(|| format!("reading {}", f.display()))?;
        let shard = decode_shard(&bytes).with_context(|| format!("{}", f.display()))?;
        let id = shard.identity;
        if let Some((a, from)) = &first {
            let differs = [
                (
                    "scenario (canonical hash)",
                    format!("{} {}", a.scenario, a.scenario_hash),
                    format!("{} {}", id.scenario, id.scenario_hash),
                ),
                ("seed", a.seed.to_string(), id.seed.to_string()),
                ("runs", a.runs.to_string(), id.runs.to_string()),
                ("shards", a.shards.to_string(), id.shards.to_string()),
                ("commit", a.commit.clone(), id.commit.clone()),
            ];
            if let Some((what, x, y)) = differs.into_iter().find(|(_, x, y)| x != y) {
                bail!("{}: a shard of another campaign: its {what} is {y}, {}'s is {x}", f.display(), from.display());
            }
        }
        let expected = shard_size(id.runs, id.shard, id.shards);
        if shard.members.len() as u64 != expected {
            bail!(
                "{}: shard {}/{} holds {} of its {expected} runs",
                f.display(),
                id.shard,
                id.shards,
                shard.members.len()
            );
        }
        if !seen.insert(id.shard) {
            bail!("{}: shard {}/{} given twice", f.display(), id.shard, id.shards);
        }
        members.extend(shard.members);
        first.get_or_insert((id, f));
    }
    let Some((id, _)) = first else { bail!("no shard files found") };
    // Named up to ten (a campaign of millions of shards is a valid campaign; its message is
    // not a list of millions), found in at most `seen.len() + 10` steps.
    let absent = id.shards - seen.len() as u64;
    if absent > 0 {
        const NAMED: usize = 10;
        let named: Vec<String> =
            (0..id.shards).filter(|i| !seen.contains(i)).take(NAMED).map(|i| format!("{i}/{}", id.shards)).collect();
        let more = if absent > NAMED as u64 { format!(" and {} more", absent - NAMED as u64) } else { String::new() };
        bail!("campaign incomplete: shard {}{more} missing (rerun those array tasks)", named.join(", "));
    }
    Ok((members, id))
}

/// Writes a shard file `shard-I-of-K.bin` ([`encode_shard`]) into `dir`, atomically (written to
/// a temporary name, then renamed: a task killed meanwhile leaves no shard file).
pub fn write_shard(dir: &Path, shard: &Shard) -> Result<std::path::PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let (index, count) = (shard.identity.shard, shard.identity.shards);
    let path = dir.join(format!("shard-{index}-of-{count}.bin"));
    let tmp = path.with_extension("bin.tmp");
    let bytes = encode_shard(shard)?;
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path)?;
    Ok(path)
}

/// Summary text of campaign statistics.
pub fn stats_text(c: &CampaignStats) -> String {
    let [no_td, td, health] = c.verdict_failed;
    let mut out = format!(
        "campaign seed {} runs {}: {} landed, {} within every [verdict] limit (failed: no touchdown {no_td}, \
         contact limits {td}, health limits {health})\n",
        c.seed, c.runs, c.landed, c.verdict_pass
    );
    out.push_str(&format!(
        "{:<22} {:>5} {:>9} {:>9} {:>9} | {:>8} {:>8} {:>8} | {:>7} {:>7} {:>7} | {:>7}\n",
        "event", "n", "3s DR", "3s CR", "3s ALT", "nav DR", "nav CR", "nav ALT", "NEES r", "NEES v", "NEES a", "3s dV"
    ));
    for (name, e) in ["pdi", "terminal_descent", "touchdown"].iter().zip(&c.events) {
        out.push_str(&format!(
            "{:<22} {:>5} {:>9.2} {:>9.2} {:>9.2} | {:>8.2} {:>8.2} {:>8.2} | {:>7.2} {:>7.2} {:>7.2} | {:>7.2}\n",
            name,
            e.n,
            3.0 * e.dispersion_sigma[0],
            3.0 * e.dispersion_sigma[1],
            3.0 * e.dispersion_sigma[2],
            3.0 * e.relative_nav_error_sigma[0],
            3.0 * e.relative_nav_error_sigma[1],
            3.0 * e.relative_nav_error_sigma[2],
            e.nees_mean[0],
            e.nees_mean[1],
            e.nees_mean[2],
            3.0 * e.dv_sigma
        ));
    }
    out.push_str(&format!(
        "PDI time dispersion (1 sigma): {:.3} s\n",
        c.events.first().map_or(f64::NAN, |e| e.t_sigma)
    ));
    out.push_str(&format!(
        "average NEES 95 % bounds [{:.2}, {:.2}]; grid epochs inside: position {:.0} %, velocity {:.0} %, attitude {:.0} %\n",
        c.nees_bounds[0], c.nees_bounds[1], 100.0 * c.nees_fraction_inside[0], 100.0 * c.nees_fraction_inside[1], 100.0 * c.nees_fraction_inside[2]
    ));
    for (g, name) in c.nees_gate.iter().zip(["position", "velocity", "attitude"]) {
        out.push_str(&format!(
            "NEES {name:<9}: {:>3.0} % of {} epochs inside, {:.1} effective independent epochs; a consistent filter: {:.1} % inside on average, fewer than 90 % in {:.1} % of campaigns, as few as this in {:.1} %\n",
            100.0 * g.fraction_inside,
            g.epochs,
            g.effective_epochs,
            100.0 * g.null_mean_fraction,
            100.0 * g.null_below_90,
            100.0 * g.p_as_few_inside
        ));
    }
    for n in &c.nis {
        if n.samples == 0 {
            out.push_str(&format!("NIS {:<13}: no samples (the sensor measured in no run)\n", n.sensor));
            continue;
        }
        // Each run's windowed sensors start when their windows open on its own truth, so their
        // samples need not share epochs across the runs.
        let epochs = if n.epochs == 0 {
            "no epoch measured by half the runs".to_owned()
        } else {
            format!("epochs inside their 95 % band {:>3.0} % of {:>5}", 100.0 * n.epoch_fraction_inside, n.epochs)
        };
        out.push_str(&format!(
            "NIS {:<13}: {:>7} samples, {epochs}; pooled mean per dof {:.3} (95 % bounds for independent samples [{:.3}, {:.3}])\n",
            n.sensor, n.samples, n.mean_per_dof, n.bounds[0], n.bounds[1]
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// A shard's members are the campaign's indices `≡ I (mod K)`, and as many as the merge
    /// expects ([`shard_size`]), for every small campaign and sharding; a shard of the largest campaign the
    /// format can name is its own size to list (it used to be filtered from all 2⁶⁴ indices).
    #[test]
    fn shard_members_are_the_residue_class_and_as_many_as_the_merge_expects() {
        for runs in 0..40u64 {
            for shards in 1..9u64 {
                for shard in 0..shards {
                    let want: Vec<u64> = (0..runs).filter(|i| i % shards == shard).collect();
                    assert_eq!(
                        shard_members(runs, shard, shards).collect::<Vec<_>>(),
                        want,
                        "{shard}/{shards} of {runs}"
                    );
                    assert_eq!(shard_size(runs, shard, shards), want.len() as u64);
                }
            }
        }
        assert_eq!(shard_members(u64::MAX, 0, u64::MAX).collect::<Vec<_>>(), [0]);
        assert_eq!(shard_members(u64::MAX, 5, u64::MAX).collect::<Vec<_>>(), [5]);
        assert_eq!((shard_members(3, 0, 0).count(), shard_size(3, 0, 0)), (0, 0));
        assert_eq!(shard_size(u64::MAX, 0, u64::MAX), 1);
    }

    /// Per-run NEES of 3 dof: `runs × epochs`, each epoch's value `χ²₃` built from the
    /// normals `f(run, epoch, k)`.
    fn nees(runs: usize, epochs: usize, mut f: impl FnMut(usize, usize, usize) -> f64) -> DMatrix<f64> {
        DMatrix::from_fn(runs, epochs, |i, j| (0..3).map(|k| f(i, j, k).powi(2)).sum())
    }

    fn bounds(n: usize) -> [f64; 2] {
        let k = 3.0 * n as f64;
        [chi2_quantile(k, -1.96) / n as f64, chi2_quantile(k, 1.96) / n as f64]
    }

    /// The navigation error is resolved in the reference's LVLH, LinCov's axes, not in the run's
    /// own: a run whose velocity turned 40° away from the reference's (as `chapter7`'s late
    /// corrections make it) still reports a pure downrange error as downrange. In the run's own
    /// LVLH the same error would read 0.766 downrange and 0.643 crossrange.
    #[test]
    fn navigation_errors_are_resolved_in_the_reference_lvlh() {
        use interfaces::Vec3;
        let r = Vec3::new(interfaces::constants::R_MOON_M + 2000.0, 0.0, 0.0);
        let v_ref = Vec3::new(0.0, 10.0, 0.0);
        let turn = 40f64.to_radians();
        let v_run = Vec3::new(0.0, 10.0 * turn.cos(), 10.0 * turn.sin());
        let q = interfaces::Quat::identity();
        let x = |v: Vec3| sim::dynamics::TruthState {
            r_mci: r,
            v_mci: v,
            q_body_to_mci: q,
            omega_body: Vec3::zeros(),
            dv_m_s: 0.0,
        };
        let downrange_ref = lvlh_to_mci(&r, &v_ref).column(0).into_owned();
        let mut cov = [[0.0; 9]; 9];
        for (i, row) in cov.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        let smp = NavSample {
            t_s: 100.0,
            phase: interfaces::msgs::PhaseCode::of(Phase::Approach),
            r_true: r,
            v_true: v_run,
            q_true: q,
            site_true: Vec3::zeros(),
            r_est: r + 100.0 * downrange_ref,
            v_est: v_run,
            q_est: q,
            site_est: Vec3::zeros(),
            cov,
            dv_true: 0.0,
        };
        let reference = harness::closed_loop::Sample {
            time: interfaces::conventions::TimeNs(100_000_000_000),
            phase: Phase::Approach,
            x: x(v_ref),
            r_site_mci: Vec3::zeros(),
            thrust_cmd_body: Vec3::zeros(),
            torque_cmd_body: Vec3::zeros(),
            a_guid_mci: Vec3::zeros(),
            jerk_guid_mci: Vec3::zeros(),
            pointing_error_rad: 0.0,
        };
        // 1e-9 m of 100 m: the rotation's rounding, far below the 64 m the run's own axes would
        // put into crossrange.
        let p = point(&smp, Some(&reference));
        assert!((p.nav_error[0] - 100.0).abs() < 1e-9 && p.nav_error[1].abs() < 1e-9, "{:?}", p.nav_error);
        assert!((p.relative_nav_error[0] - 100.0).abs() < 1e-9 && p.relative_nav_error[1].abs() < 1e-9);
        // A run rolled 90° about its thrust axis (body x) relative to the reference: its 10 µrad
        // attitude error about its own body y is about the reference's body z.
        let roll = interfaces::Quat::from_axis_angle(&Vec3::x_axis(), 90f64.to_radians());
        let tilt = interfaces::Quat::from_axis_angle(&Vec3::y_axis(), 1e-5);
        let rolled = NavSample { q_true: roll, q_est: roll * tilt, ..smp };
        let a = point(&rolled, Some(&reference)).nav_error;
        assert!(a[6].abs() < 1e-15 && a[7].abs() < 1e-15 && (a[8] - 1e-5).abs() < 1e-15, "{a:?}");
        // Without a reference (a run that outlives it) the run's own axes are the fallback.
        let own = point(&smp, None);
        assert!((own.nav_error[0] - 100.0 * turn.cos()).abs() < 1e-9, "{:?}", own.nav_error);
        assert!((own.nav_error[1].abs() - 100.0 * turn.sin()).abs() < 1e-9, "{:?}", own.nav_error);
    }

    #[test]
    fn the_nees_gate_counts_independent_epochs_as_independent() {
        let mut rng = sim::random::Stream::new(1, 2, sim::random::StreamId::Imu);
        let (n, e) = (400, 100);
        let x = nees(n, e, |_, _, _| rng.normal());
        let g = nees_gate(&x, bounds(n), 2000, 7, 0);
        // Σρ² = E + E(E − 1)/n from the sample correlations' noise: about 80 effective epochs.
        assert!(g.effective_epochs > 60.0 && g.effective_epochs <= 100.0, "{g:?}");
        // 2000 draws: the average fraction is 0.95 to ±0.005 (3σ of its sampling).
        assert!((g.null_mean_fraction - 0.95).abs() < 0.005, "{g:?}");
        // Fewer than 90 % of ~80 independent epochs at 95 %: a binomial tail of about 1 %.
        assert!(g.null_below_90 < 0.04, "{g:?}");
        // A consistent campaign's own fraction: inside at about 95 % of its epochs.
        assert!(g.fraction_inside > 0.85, "{g:?}");
    }

    #[test]
    fn the_nees_gate_counts_perfectly_correlated_epochs_as_one() {
        let mut rng = sim::random::Stream::new(3, 4, sim::random::StreamId::Imu);
        let (n, e) = (300, 60);
        let draws: Vec<f64> = (0..3 * n).map(|_| rng.normal()).collect();
        let x = nees(n, e, |i, _, k| draws[3 * i + k]);
        let g = nees_gate(&x, bounds(n), 4000, 7, 0);
        assert!((g.effective_epochs - 1.0).abs() < 1e-9, "{g:?}");
        // One draw decides every epoch: the fraction inside is 0 or 1, below 90 % with
        // probability 0.05 (4000 draws: ±0.01 at 3σ).
        assert!((g.null_below_90 - 0.05).abs() < 0.012, "{g:?}");
        assert!(g.fraction_inside == 0.0 || g.fraction_inside == 1.0, "{g:?}");
    }

    #[test]
    fn an_inconsistent_campaign_fails_the_nees_gate_when_its_epochs_are_independent() {
        // Errors 20 % larger than the covariance says: the average NEES is 4.3, outside the band
        // at every epoch; with independent epochs a consistent filter essentially never does that.
        let mut rng = sim::random::Stream::new(5, 6, sim::random::StreamId::Imu);
        let (n, e) = (400, 100);
        let x = nees(n, e, |_, _, _| 1.2 * rng.normal());
        let g = nees_gate(&x, bounds(n), 2000, 7, 0);
        assert_eq!(g.fraction_inside, 0.0, "{g:?}");
        assert!(g.p_as_few_inside < 0.001, "{g:?}");
    }
}
