//! Trade studies (thesis chapters 7-8): sets of LinCov runs over scenario variations, in
//! parallel, each reduced to the numbers the thesis tabulates.

use crate::engine::{
    Event, LinCov, Numerics, Options, Tape, run, same_error_levels, same_map_noise, shares_reference, widen_windows,
};
use anyhow::{Context, Result, bail};
use interfaces::scenario::{PdiTrigger, Scenario};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A named study.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Study {
    /// Table 8.5: PDI trigger × TRN cycle × gravity × DSN quality (36 runs).
    MultiParameter,
    /// Table 8.4: main-engine error levels, with and without the trigger (8 runs).
    ThrustAccel,
    /// Section 8.3: TRN upper limit raised (lower fixed at 4 km) and lower limit lowered (upper
    /// fixed at 6 km), with and without the trigger.
    TrnAltitude,
    /// Tables 7.1-7.2: inertial navigation (TRN off) and five one-at-a-time variations.
    InertialNav,
    /// The map error's correlation distance (not in the thesis, whose Table 8.1 value is
    /// unreadable) × TRN cycle, with the trigger: the footprint against it.
    MapCorrelation,
}

impl Study {
    /// Every study.
    pub const ALL: [Study; 5] =
        [Study::MultiParameter, Study::ThrustAccel, Study::TrnAltitude, Study::InertialNav, Study::MapCorrelation];

    /// Command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Study::MultiParameter => "multi-parameter",
            Study::ThrustAccel => "thrust-accel",
            Study::TrnAltitude => "trn-altitude",
            Study::InertialNav => "inertial-nav",
            Study::MapCorrelation => "map-correlation",
        }
    }

    /// The preset the study runs on unless told otherwise: chapter 7's for the inertial-navigation
    /// study (Tables 7.1-7.2, PDI at 17.5 km), the baseline for chapter 8's.
    pub fn preset(self) -> &'static str {
        match self {
            Study::InertialNav => "chapter7",
            _ => "baseline",
        }
    }

    /// The study called `name`.
    pub fn from_name(name: &str) -> Result<Study> {
        Study::ALL.iter().copied().find(|s| s.name() == name).with_context(|| {
            let names: Vec<&str> = Study::ALL.iter().map(|s| s.name()).collect();
            format!("unknown study {name:?}; the studies are {}", names.join(", "))
        })
    }
}

/// One case: its parameters (name, value) and the scenario it runs.
#[derive(Clone, Debug)]
pub struct Case {
    /// Parameter values, for the table.
    pub params: Vec<(String, String)>,
    /// The scenario.
    pub scenario: Scenario,
}

/// DSN quality levels (Table 8.1 with erratum 2): DR, CR, ALT \[m\], DR-, CR-, ALT-rate \[m/s\].
fn dsn(s: &mut Scenario, quality: &str) -> Result<()> {
    let v: [f64; 6] = match quality {
        "high" => [86.0, 70.0, 10.0, 0.0095, 0.07, 0.08],
        "medium" => [1500.0, 200.0, 50.0, 0.047, 0.2, 1.5],
        "low" => [10000.0, 1000.0, 300.0, 0.28, 1.0, 9.5],
        _ => bail!("unknown DSN quality {quality}"),
    };
    let d = &mut s.initial_conditions.dsn;
    d.quality = heapless::String::try_from(quality).unwrap_or_default();
    [d.downrange_m, d.crossrange_m, d.altitude_m, d.downrange_rate_m_s, d.crossrange_rate_m_s, d.altitude_rate_m_s] = v;
    Ok(())
}

/// Replaces the range trigger by a time trigger at the reference PDI time `t_pdi_s` ("no
/// trigger": the same reference, PDI on the clock).
fn time_trigger(s: &mut Scenario, t_pdi_s: f64) {
    s.pdi.trigger = PdiTrigger::Time;
    // The time trigger fires on the first frame at or after the time.
    s.pdi.time_s = t_pdi_s - 1e-3;
}

fn trn_off(s: &mut Scenario) {
    // Above the orbit's apoapsis: never in the window.
    s.sensors.trn.min_altitude_km = 1000.0;
    s.sensors.trn.max_altitude_km = 1000.0;
}

/// The cases of `study` on `base`, whose range-triggered reference PDI is at `t_pdi_s`.
pub fn cases(study: Study, base: &Scenario, t_pdi_s: f64) -> Result<Vec<Case>> {
    let out = match study {
        Study::MultiParameter => multi_parameter_cases(base, t_pdi_s)?,
        Study::ThrustAccel => thrust_accel_cases(base, t_pdi_s),
        Study::TrnAltitude => trn_altitude_cases(base, t_pdi_s),
        Study::InertialNav => inertial_nav_cases(base),
        Study::MapCorrelation => map_correlation_cases(base),
    };
    for c in &out {
        c.scenario.validate().map_err(|e| anyhow::anyhow!("a {} case is not a valid scenario: {e}", study.name()))?;
    }
    Ok(out)
}

/// Sets the PDI trigger of `s`: the range trigger kept if `on`, else the time trigger at `t_pdi_s`.
fn trig(s: &mut Scenario, on: bool, t_pdi_s: f64) {
    if !on {
        time_trigger(s, t_pdi_s);
    }
}

/// The table's name of the PDI trigger, on or off.
fn tname(on: bool) -> String {
    if on { "great circle" } else { "none" }.to_owned()
}

/// Table 8.5's cases: PDI trigger × TRN cycle × gravity × DSN quality.
fn multi_parameter_cases(base: &Scenario, t_pdi_s: f64) -> Result<Vec<Case>> {
    let mut out = Vec::new();
    for on in [false, true] {
        for cycle in [10.0, 30.0, 60.0] {
            for g in [20.0, 2.0] {
                for q in ["high", "medium", "low"] {
                    let mut s = base.clone();
                    trig(&mut s, on, t_pdi_s);
                    s.sensors.trn.period_s = cycle;
                    s.environment.gravity_disturbance.sigma_mgal = g;
                    dsn(&mut s, q)?;
                    out.push(Case {
                        params: vec![
                            ("trigger".into(), tname(on)),
                            ("TRN cycle [s]".into(), format!("{cycle}")),
                            ("gravity [mGal]".into(), format!("{g}")),
                            ("DSN".into(), q.into()),
                        ],
                        scenario: s,
                    });
                }
            }
        }
    }
    Ok(out)
}

/// Table 8.4's cases: main-engine error levels, with and without the trigger.
fn thrust_accel_cases(base: &Scenario, t_pdi_s: f64) -> Vec<Case> {
    let mut out = Vec::new();
    // 3σ scale [%], alignment [mrad], bias and noise [mm/s²] (Table 8.4, its largest case as
    // corrected: the header's 3σ = 0.02 read as the other columns are, 20 mrad and 20 mm/s², not
    // the printed 0.2 rad and 0.2 m/s²).
    for (name, sc, al, bi) in [
        ("perfect", 0.0, 0.0, 0.0),
        ("nominal", 0.1, 1.0, 1.0),
        ("large", 1.0, 10.0, 10.0),
        ("largest", 2.0, 20.0, 20.0),
    ] {
        for on in [false, true] {
            let mut s = base.clone();
            trig(&mut s, on, t_pdi_s);
            let e = &mut s.actuators.main_engine;
            e.scale_ppm.sigma = sc * 1e4 / 3.0;
            e.alignment_mrad.sigma = al / 3.0;
            e.bias_mm_s2.sigma = bi / 3.0;
            e.noise_mm_s2 = bi / 3.0;
            out.push(Case { params: vec![("case".into(), name.into()), ("trigger".into(), tname(on))], scenario: s });
        }
    }
    out
}

/// The TRN cycle of section 8.3's altitude study \[s\] ("the TRN cycle is 2 s" there; the
/// baseline's is 10 s).
pub const TRN_ALTITUDE_CYCLE_S: f64 = 2.0;

/// Section 8.3's cases: the TRN upper limit raised and the lower limit lowered, with and without
/// the trigger, at the study's TRN cycle ([`TRN_ALTITUDE_CYCLE_S`]).
fn trn_altitude_cases(base: &Scenario, t_pdi_s: f64) -> Vec<Case> {
    let mut out = Vec::new();
    for on in [false, true] {
        for hi in [6.0, 8.0, 10.0, 12.0, 15.0] {
            let mut s = base.clone();
            trig(&mut s, on, t_pdi_s);
            s.sensors.trn.period_s = TRN_ALTITUDE_CYCLE_S;
            s.sensors.trn.min_altitude_km = 4.0;
            s.sensors.trn.max_altitude_km = hi;
            out.push(Case {
                params: vec![
                    ("trigger".into(), tname(on)),
                    ("TRN on [km]".into(), format!("{hi}")),
                    ("TRN off [km]".into(), "4".into()),
                ],
                scenario: s,
            });
        }
        for lo in [3.0, 2.0, 1.0, 0.5] {
            let mut s = base.clone();
            trig(&mut s, on, t_pdi_s);
            s.sensors.trn.period_s = TRN_ALTITUDE_CYCLE_S;
            s.sensors.trn.min_altitude_km = lo;
            s.sensors.trn.max_altitude_km = 6.0;
            out.push(Case {
                params: vec![
                    ("trigger".into(), tname(on)),
                    ("TRN on [km]".into(), "6".into()),
                    ("TRN off [km]".into(), format!("{lo}")),
                ],
                scenario: s,
            });
        }
    }
    out
}

/// Tables 7.1-7.2's cases: the inertial-navigation nominal (`base` with the TRN off: the
/// `chapter7` preset is Tables 7.1-7.2's nominal exactly) and its one-at-a-time variations.
fn inertial_nav_cases(base: &Scenario) -> Vec<Case> {
    let mut out = Vec::new();
    let mut nominal = base.clone();
    trn_off(&mut nominal);
    let mut add = |label: &str, f: &dyn Fn(&mut Scenario)| {
        let mut s = nominal.clone();
        f(&mut s);
        out.push(Case { params: vec![("variation".into(), label.into())], scenario: s });
    };
    add("nominal", &|_| {});
    add("gravity 2 mGal", &|s| s.environment.gravity_disturbance.sigma_mgal = 2.0);
    add("DSN improved", &|s| {
        let d = &mut s.initial_conditions.dsn;
        [d.downrange_m, d.crossrange_m, d.altitude_m] = [100.0, 100.0, 10.0];
        [d.downrange_rate_m_s, d.crossrange_rate_m_s, d.altitude_rate_m_s] = [0.01, 0.1, 0.08];
    });
    for h in [30.0, 25.0, 15.0] {
        add(&format!("altimeter on at {h} km"), &|s| s.sensors.altimeter.max_altitude_m = h * 1e3);
    }
    for t in [6.67, 66.7] {
        add(&format!("terrain {t} m"), &|s| s.sensors.altimeter.terrain_bias.sigma_m = t);
    }
    // "Perfect": no scale or bias, 1 mm noise (a zero noise would make the filter's
    // innovation covariance singular once the altitude is known exactly).
    add("perfect altimeter", &|s| {
        let a = &mut s.sensors.altimeter;
        a.scale_pct.sigma = 0.0;
        a.bias_m.sigma = 0.0;
        a.noise_below_2km_m = 1e-3;
        a.noise_2_to_20km_m = 1e-3;
        a.noise_above_20km_m = 1e-3;
    });
    out
}

/// The map error's correlation distances of the map-correlation study \[km\]: from a map whose
/// error decorrelates between TRN fixes (1 km, against the ~4 km the baseline covers in a 10 s
/// cycle inside the TRN window) to one that is constant over the descent (10⁶ km).
pub const MAP_CORRELATION_KM: [f64; 7] = [1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 1e6];

/// The map-correlation study's cases: correlation distance × TRN cycle (10, 30, 60 s), with the
/// base's trigger.
fn map_correlation_cases(base: &Scenario) -> Vec<Case> {
    let mut out = Vec::new();
    for d in MAP_CORRELATION_KM {
        for cycle in [10.0, 30.0, 60.0] {
            let mut s = base.clone();
            s.environment.map_error.correlation_distance_km = d;
            s.sensors.trn.period_s = cycle;
            out.push(Case {
                params: vec![("map d_corr [km]".into(), format!("{d}")), ("TRN cycle [s]".into(), format!("{cycle}"))],
                scenario: s,
            });
        }
    }
    out
}

/// One case's results: 3σ. In JSON, `params` and `values` are objects keyed by
/// [`crate::names::key`] of each name (read back, the names are those keys).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseResult {
    /// Parameters.
    #[serde(serialize_with = "crate::names::serialize_keyed", deserialize_with = "crate::names::deserialize_keyed")]
    pub params: Vec<(String, String)>,
    /// (quantity, 3σ).
    #[serde(serialize_with = "crate::names::serialize_keyed", deserialize_with = "crate::names::deserialize_keyed")]
    pub values: Vec<(String, f64)>,
}

/// A study's results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StudyResult {
    /// Study name.
    pub study: String,
    /// Cases, in order.
    pub cases: Vec<CaseResult>,
}

fn s3(v: f64) -> f64 {
    3.0 * v.max(0.0).sqrt()
}

/// The ΔV dispersion's variances as the tables report them, each labelled: where the thesis reads
/// it, along the reference at fixed times (the start of terminal descent, the nominal touchdown),
/// then at contact (each run's ΔV to its own contact, which the spread of the contact time
/// dominates).
pub fn dv_dispersions(l: &LinCov) -> Vec<(&'static str, f64)> {
    let mut out = Vec::new();
    if let Some(r) = l.event(Event::TerminalDescent) {
        out.push(("ΔV at terminal descent [m/s]", r.dv_true_var_fixed_time));
    }
    if let Some(r) = l.event(Event::Touchdown) {
        out.push(("ΔV at nominal touchdown [m/s]", r.dv_true_var_fixed_time));
        out.push(("ΔV at contact [m/s]", r.dv_true_var));
    }
    out
}

/// The numbers a study reports from one run.
fn reduce(study: Study, l: &LinCov) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    let ax = ["DR", "CR", "ALT"];
    let rel = |out: &mut Vec<(String, f64)>, label: &str, e: Event| {
        if let Some(r) = l.event(e) {
            let c = &r.p_true_rel;
            for i in 0..3 {
                out.push((format!("{label} nav error {} [m]", ax[i]), s3(c[i][i])));
            }
            out.push((format!("{label} nav error |r| [m]"), s3(c[0][0] + c[1][1] + c[2][2])));
        }
    };
    let touchdown = |out: &mut Vec<(String, f64)>| {
        if let Some(lf) = l.event(Event::Touchdown).and_then(|r| r.landing_frame.as_ref()) {
            out.push(("touchdown position DR [m]".into(), s3(lf.position[0][0])));
            out.push(("touchdown position CR [m]".into(), s3(lf.position[1][1])));
        }
    };
    let dv = |out: &mut Vec<(String, f64)>| {
        for (name, var) in dv_dispersions(l) {
            out.push((name.into(), s3(var)));
        }
    };
    match study {
        Study::InertialNav => {
            // Table 7.3's layout: the relative navigation error's position and velocity (DR, CT,
            // ALT, magnitude) before PDI, at the start of final descent (3 km) and at touchdown
            // (in the landing frame there, whose downrange is defined where the LVLH's is not).
            let mut put = |label: &str, pos: &crate::engine::Cov3, vel: &crate::engine::Cov3| {
                for (q, c, unit) in [("position", pos, "m"), ("velocity", vel, "m/s")] {
                    for (i, a) in ["DR", "CT", "ALT"].iter().enumerate() {
                        out.push((format!("{label} {q} {a} [{unit}]"), s3(c[i][i])));
                    }
                    out.push((format!("{label} {q} magnitude [{unit}]"), s3(c[0][0] + c[1][1] + c[2][2])));
                }
            };
            for (label, e) in [("pre-PDI", Event::Pdi), ("final descent 3 km", Event::FinalDescent3Km)] {
                if let Some(r) = l.event(e) {
                    put(label, &r.p_true_rel, &r.p_true_vel);
                }
            }
            if let Some(lf) = l.event(Event::Touchdown).and_then(|r| r.landing_frame.as_ref()) {
                put("touchdown", &lf.relative_nav_error, &lf.velocity_nav_error);
            }
        }
        _ => {
            touchdown(&mut out);
            dv(&mut out);
            rel(&mut out, "PDI", Event::Pdi);
            if let Some(lf) = l.event(Event::Touchdown).and_then(|r| r.landing_frame.as_ref()) {
                let c = &lf.relative_nav_error;
                for i in 0..3 {
                    out.push((format!("touchdown nav error {} [m]", ax[i]), s3(c[i][i])));
                }
            }
            out.push(("PDI time slip [s]".into(), 3.0 * l.pdi_time_sigma_s));
        }
    }
    out
}

/// The scenario whose reference a study's cases share: `base` or the first case, whichever more
/// cases share, with the sensors' altitude windows widened to cover those of every case that
/// differs from it otherwise only as a recording serves (a narrower window samples a subset of
/// the recorded frames: the TRN-altitude study's cases share one recording with the TRN on from
/// 15 km down to 0.5 km; the inertial-navigation study's, its nominal case with the altimeter on
/// from 30 km).
pub fn shared_reference(base: &Scenario, cases: &[Case]) -> Scenario {
    let from = |start: &Scenario| {
        let mut r = start.clone();
        for c in cases {
            let mut wide = start.clone();
            widen_windows(&mut wide, &c.scenario);
            if shares_reference(&wide, &c.scenario).is_ok() {
                widen_windows(&mut r, &c.scenario);
            }
        }
        let n = cases.iter().filter(|c| shares_reference(&r, &c.scenario).is_ok()).count();
        (r, n)
    };
    // Candidates in order of preference (a later one must serve more cases): the base; the base
    // on the first case's TRN cycle (a study that flies every case on another cycle, keeping the
    // base's PDI trigger, which its time-triggered cases can replay at the recorded PDI frame);
    // the first case.
    let mut candidates = vec![base.clone()];
    if let Some(c) = cases.first() {
        let mut b = base.clone();
        b.sensors.trn.period_s = c.scenario.sensors.trn.period_s;
        candidates.push(b);
        candidates.push(c.scenario.clone());
    }
    let mut best = from(base);
    for c in &candidates[1..] {
        let (r, n) = from(c);
        if n > best.1 {
            best = (r, n);
        }
    }
    best.0
}

/// Runs `study` on `base` in parallel; `done` is called after each case.
///
/// The cases that share a reference ([`shared_reference`]: they differ from it only in error
/// levels, in a multiple of its TRN cycle, in sensor windows inside its own, or in a time trigger
/// at its PDI frame: every case of the four studies) are replayed on one recording of it
/// ([`Tape`], with the noise kinds apart if their noise levels differ), those with the same error
/// levels together up to where their steps part ([`Tape::replay_group`]: the PDI, or the first
/// fix one of them makes and another does not); every other case is a run of its own.
pub fn run_study(study: Study, base: &Scenario, opts: &Options, done: &(dyn Fn() + Sync)) -> Result<StudyResult> {
    run_study_with(study, base, opts, true, done)
}

/// [`run_study`], or with `share` false every case a run of its own (the benchmark's baseline).
pub fn run_study_with(
    study: Study,
    base: &Scenario,
    opts: &Options,
    share: bool,
    done: &(dyn Fn() + Sync),
) -> Result<StudyResult> {
    let t_pdi = crate::engine::reference_pdi_time(base)?;
    let cs = cases(study, base, t_pdi)?;
    // Record the shared reference if cases can share it.
    let reference = shared_reference(base, &cs);
    let sharing: Vec<&Case> =
        cs.iter().filter(|c| share && shares_reference(&reference, &c.scenario).is_ok()).collect();
    // Maps with each kind of noise apart if a sharing case has other white-noise levels.
    let split_noise = opts.numerics.split_noise || sharing.iter().any(|c| !same_map_noise(&reference, &c.scenario));
    let tape = if sharing.len() > 1 {
        Some(
            Tape::record(&reference, &Options { numerics: Numerics { split_noise, ..opts.numerics }, ..*opts })
                .context("recording the shared reference")?,
        )
    } else {
        None
    };
    let shared: Vec<bool> =
        cs.iter().map(|c| tape.as_ref().is_some_and(|t| t.compatible(&c.scenario).is_ok())).collect();
    // Groups of shared cases with the same error levels (they differ in the TRN cycle and the
    // trigger only, and share their steps up to the PDI); every other case on its own.
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut alone = Vec::new();
    for (i, c) in cs.iter().enumerate() {
        if !shared[i] || shared.iter().filter(|&&x| x).count() < 2 {
            alone.push(vec![i]);
            continue;
        }
        match groups.iter_mut().find(|g| same_error_levels(&c.scenario, &cs[g[0]].scenario)) {
            Some(g) => g.push(i),
            None => groups.push(vec![i]),
        }
    }
    let n_groups = groups.len();
    let jobs: Vec<Vec<usize>> = groups.into_iter().chain(alone).collect();
    let results: Vec<Result<Vec<(usize, CaseResult)>>> = jobs
        .par_iter()
        .enumerate()
        .map(|(j, idx)| {
            let runs: Vec<LinCov> = if let (true, Some(tape)) = (j < n_groups, &tape) {
                let group: Vec<&Scenario> = idx.iter().map(|&i| &cs[i].scenario).collect();
                tape.replay_group(&group).with_context(|| format!("cases {:?}", cs[idx[0]].params))?
            } else {
                let c = &cs[idx[0]];
                vec![run(&c.scenario, opts).with_context(|| format!("case {:?}", c.params))?]
            };
            Ok(idx
                .iter()
                .zip(runs)
                .map(|(&i, l)| {
                    done();
                    (i, CaseResult { params: cs[i].params.clone(), values: reduce(study, &l) })
                })
                .collect())
        })
        .collect();
    let mut flat: Vec<(usize, CaseResult)> = Vec::new();
    for r in results {
        flat.extend(r?);
    }
    flat.sort_by_key(|(i, _)| *i);
    let results: Vec<Result<CaseResult>> = flat.into_iter().map(|(_, c)| Ok(c)).collect();
    let mut cases = results.into_iter().collect::<Result<Vec<_>>>()?;
    if study == Study::InertialNav {
        percent_changes(&mut cases);
    }
    Ok(StudyResult { study: study.name().to_owned(), cases })
}

/// Table 7.3's comparison: each value of each case also as its change from the first case's (the
/// nominal), `100 (v / v_nominal − 1)` \[%\], appended after the values as "`name` change [%]".
fn percent_changes(cases: &mut [CaseResult]) {
    let Some(nominal) = cases.first().map(|c| c.values.clone()) else { return };
    for c in cases.iter_mut() {
        let changes: Vec<(String, f64)> = c
            .values
            .iter()
            .zip(&nominal)
            .map(|((name, v), (_, v0))| {
                let base = name.rsplit_once(" [").map_or(name.as_str(), |(b, _)| b);
                (format!("{base} change [%]"), 100.0 * (v / v0 - 1.0))
            })
            .collect();
        c.values.extend(changes);
    }
}

/// Number of cases of `study`.
pub fn case_count(study: Study, base: &Scenario) -> Result<usize> {
    Ok(cases(study, base, base.pdi.time_s + 1e-3)?.len())
}

/// The study as a table (one row per case).
pub fn text(r: &StudyResult) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let Some(first) = r.cases.first() else { return out };
    let _ = writeln!(out, "{} (3σ)", r.study);
    for (n, _) in &first.params {
        let _ = write!(out, "{n:>14} ");
    }
    for (n, _) in &first.values {
        let _ = write!(out, "| {n} ");
    }
    out.push('\n');
    for c in &r.cases {
        for (_, v) in &c.params {
            let _ = write!(out, "{v:>14} ");
        }
        for (n, v) in &c.values {
            let _ = write!(out, "| {:>w$.2} ", v, w = n.chars().count());
        }
        out.push('\n');
    }
    out
}

/// The study as CSV.
pub fn csv(r: &StudyResult) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let Some(first) = r.cases.first() else { return out };
    let names: Vec<String> = first
        .params
        .iter()
        .map(|(n, _)| crate::names::key(n))
        .chain(first.values.iter().map(|(n, _)| crate::names::key(n)))
        .collect();
    let _ = writeln!(out, "{}", names.join(","));
    for c in &r.cases {
        let cells: Vec<String> = c
            .params
            .iter()
            .map(|(_, v)| format!("\"{v}\""))
            .chain(c.values.iter().map(|(_, v)| format!("{v:.6e}")))
            .collect();
        let _ = writeln!(out, "{}", cells.join(","));
    }
    out
}
