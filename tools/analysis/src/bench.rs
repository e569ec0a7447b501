//! `lander bench`: the partition's step time by frame class and the wall time of whole runs,
//! each reported with its ratio to a baseline measured in the same invocation (the IMU-only frame
//! for step times, flight time for run times). Nothing here is asserted: speed is measured, not
//! tested.

use anyhow::{Result, bail};
use fsw::partition::PartitionConfig;
use interfaces::msgs::SensorFrame;
use interfaces::scenario::Scenario;
use serde::Serialize;
use std::time::Instant;

/// Step-time statistics of one frame class.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepStats {
    /// Class name.
    pub class: String,
    /// Frames in the class.
    pub frames: usize,
    /// Median step time \[µs\].
    pub median_us: f64,
    /// 99th percentile \[µs\].
    pub p99_us: f64,
    /// Worst case \[µs\].
    pub max_us: f64,
    /// Median relative to the IMU-only frame's median.
    pub median_ratio: f64,
}

/// Benchmark results.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchReport {
    /// Step times per class.
    pub steps: Vec<StepStats>,
    /// Wall time of each full dispersed run \[s\].
    pub run_wall_s: Vec<f64>,
    /// Flight time of those runs \[s\].
    pub run_flight_s: Vec<f64>,
    /// Median of flight time / wall time (how much faster than real time).
    pub faster_than_real_time: f64,
    /// Wall time of the perfect-navigation reference run \[s\].
    pub reference_wall_s: f64,
}

fn stats(class: &str, mut v: Vec<f64>, base_median: f64) -> StepStats {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * p).round() as usize] };
    StepStats {
        class: class.to_owned(),
        frames: v.len(),
        median_us: q(0.5),
        p99_us: q(0.99),
        max_us: q(1.0),
        median_ratio: q(0.5) / base_median,
    }
}

fn has_update(f: &SensorFrame) -> bool {
    f.star_tracker.is_present()
        || f.altimeter_m.is_present()
        || f.trn_body_m.is_present()
        || f.velocimeter_body_m_s.is_present()
}

/// Runs the benchmark: one instrumented dispersed run for step times, `runs` timed runs.
pub fn bench(s: &Scenario, runs: usize) -> Result<BenchReport> {
    let cfg = PartitionConfig::from_scenario(s);
    let div = u64::from(cfg.covariance_divider);
    let mut plant = harness::run::PlantLoop::new(s, 1, 0, None);
    let mut part = Box::new(harness::flight_software(s)?);
    let (mut imu_only, mut cov, mut upd, mut both) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    while let Some((sf, truth)) = plant.next_frame() {
        let k = truth.k;
        let t0 = Instant::now();
        let out = part.step(&sf);
        let us = t0.elapsed().as_secs_f64() * 1e6;
        let is_cov = k > 0 && k.is_multiple_of(div);
        match (is_cov, has_update(&sf)) {
            (false, false) => imu_only.push(us),
            (true, false) => cov.push(us),
            (false, true) => upd.push(us),
            (true, true) => both.push(us),
        }
        if plant.apply(&truth, &out.cmd, &out.telemetry).is_some() {
            break;
        }
    }
    let mut base = imu_only.clone();
    base.sort_by(f64::total_cmp);
    let base_median = base.get(base.len() / 2).copied().unwrap_or(f64::NAN);
    let steps = vec![
        stats("IMU propagation only (baseline)", imu_only, base_median),
        stats("+ covariance propagation (1 Hz)", cov, base_median),
        stats("+ measurement update", upd, base_median),
        stats("+ covariance propagation and update", both, base_median),
    ];
    let mut run_wall_s = Vec::new();
    let mut run_flight_s = Vec::new();
    for i in 0..runs {
        let t0 = Instant::now();
        let r = harness::run::run_dispersed(s, 100 + i as u64, 0, &mut |_| {})?;
        run_wall_s.push(t0.elapsed().as_secs_f64());
        run_flight_s.push(r.summary.touchdown_time_s);
    }
    let mut ratios: Vec<f64> = run_flight_s.iter().zip(&run_wall_s).map(|(f, w)| f / w).collect();
    ratios.sort_by(f64::total_cmp);
    let t0 = Instant::now();
    let _ = harness::closed_loop::fly_reference(s)?;
    let reference_wall_s = t0.elapsed().as_secs_f64();
    Ok(BenchReport {
        steps,
        run_wall_s,
        run_flight_s,
        faster_than_real_time: ratios.get(ratios.len() / 2).copied().unwrap_or(f64::NAN),
        reference_wall_s,
    })
}

/// The report as text.
pub fn bench_text(b: &BenchReport) -> String {
    let mut out = format!(
        "{:<38} {:>8} {:>10} {:>10} {:>10} {:>8}\n",
        "partition step", "frames", "median us", "p99 us", "max us", "ratio"
    );
    for s in &b.steps {
        out.push_str(&format!(
            "{:<38} {:>8} {:>10.2} {:>10.2} {:>10.2} {:>8.2}\n",
            s.class, s.frames, s.median_us, s.p99_us, s.max_us, s.median_ratio
        ));
    }
    for (w, f) in b.run_wall_s.iter().zip(&b.run_flight_s) {
        out.push_str(&format!("dispersed run: {w:.3} s wall for {f:.1} s of flight ({:.0}x real time)\n", f / w));
    }
    out.push_str(&format!(
        "median speed-up over real time: {:.0}x; reference (perfect navigation) run: {:.3} s wall\n",
        b.faster_than_real_time, b.reference_wall_s
    ));
    out
}

/// LinCov speed: the structured implementation against the plain dense one (every frame a full
/// `n × n` transition, `Φ C Φᵀ + Q`) over the same window, both measured here; and whole runs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LincovBench {
    /// Window both implementations cover, from the start of the scenario \[s\].
    pub window_s: f64,
    /// Dense implementation over the window \[s\].
    pub dense_window_wall_s: f64,
    /// Structured, frame-by-frame (no held coast maps) over the window \[s\].
    pub structured_exact_window_wall_s: f64,
    /// Structured with held coast maps (the default) over the window \[s\].
    pub structured_window_wall_s: f64,
    /// Dense / structured-exact wall time.
    pub speedup_exact: f64,
    /// Dense / structured (default) wall time.
    pub speedup: f64,
    /// Largest relative difference of the window's final 3σ (position, velocity, attitude
    /// dispersions and navigation errors) between dense and structured-exact.
    #[serde(rename = "dense_vs_structured_max_relative_difference")]
    pub dense_vs_structured_max_rel: f64,
    /// Whole baseline LinCov run, default options (the maps composed on every core): the least
    /// of [`LINCOV_REPEATS`] runs interleaved with the reference flights \[s\].
    pub full_run_wall_s: f64,
    /// The reference flight alone: the partition on the noise-free plant, the loop the
    /// recording runs, with no covariance work ([`covariance::reference_flight`]; one thread, the
    /// least of [`LINCOV_REPEATS`]) \[s\]. The closed loop is sequential, so no LinCov run that
    /// flies the reference can take less wall time than this.
    pub reference_flight_wall_s: f64,
    /// Whole run / reference flight.
    #[serde(rename = "full_run_over_flight_ratio")]
    pub full_run_over_flight: f64,
    /// Whole baseline LinCov run on one thread (maps composed in order) \[s\].
    pub full_run_sequential_wall_s: f64,
    /// Recording the baseline reference and its steps, maps composed on every core
    /// ([`covariance::Tape::record`]) \[s\].
    pub tape_record_wall_s: f64,
    /// Replaying the baseline on that recording, one thread ([`covariance::Tape::replay`]: what
    /// each case of a study sharing the reference costs) \[s\].
    pub tape_replay_wall_s: f64,
    /// Whole baseline LinCov run, frame by frame (no held coast maps, no held powered cycles)
    /// \[s\].
    pub full_run_exact_wall_s: f64,
    /// Largest relative difference of any record's 3σ between the default run and the frame by
    /// frame one.
    #[serde(rename = "held_vs_exact_max_relative_difference")]
    pub held_vs_exact_max_rel: f64,
    /// Whole run without the braking phase's held blocks
    /// ([`covariance::engine::Numerics::braking_cycles`] 0: every guidance cycle its own map): wall time
    /// (the least of [`LINCOV_REPEATS`], interleaved with the default's) \[s\] and largest
    /// relative 3σ difference from frame by frame.
    #[serde(serialize_with = "wall_and_difference")]
    pub no_braking_blocks: (f64, f64),
    /// Whole runs with every powered phase's guidance cycles held in blocks of more cycles
    /// ([`covariance::engine::Numerics::held_cycles`], no time-to-go rule): (cycles per block, wall time
    /// \[s\], largest relative 3σ difference from frame by frame).
    #[serde(serialize_with = "held_cycles_rows")]
    pub held_cycles_trade: Vec<(usize, f64, f64)>,
}

/// `(wall time, difference)` as `{"wall_s", "max_relative_difference"}`.
fn wall_and_difference<S: serde::Serializer>(v: &(f64, f64), s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let mut m = s.serialize_map(Some(2))?;
    m.serialize_entry("wall_s", &v.0)?;
    m.serialize_entry("max_relative_difference", &v.1)?;
    m.end()
}

/// The held-cycles trade as rows `{"cycles_per_block", "wall_s", "max_relative_difference"}`.
fn held_cycles_rows<S: serde::Serializer>(v: &[(usize, f64, f64)], s: S) -> Result<S::Ok, S::Error> {
    #[derive(Serialize)]
    struct Row {
        cycles_per_block: usize,
        wall_s: f64,
        max_relative_difference: f64,
    }
    s.collect_seq(v.iter().map(|&(cycles_per_block, wall_s, max_relative_difference)| Row {
        cycles_per_block,
        wall_s,
        max_relative_difference,
    }))
}

fn max_rel_3sigma(a: &covariance::Record, b: &covariance::Record) -> f64 {
    let blocks =
        |r: &covariance::Record| [r.d_true_pos, r.d_true_vel, r.d_true_att, r.p_true_pos, r.p_true_vel, r.p_true_att];
    let (ba, bb) = (blocks(a), blocks(b));
    let mut m = 0.0f64;
    for (x, y) in ba.iter().zip(bb.iter()) {
        for i in 0..3 {
            let (sx, sy) = (x[i][i].max(0.0).sqrt(), y[i][i].max(0.0).sqrt());
            if sx.max(sy) > 0.0 {
                m = m.max((sx - sy).abs() / sx.max(sy));
            }
        }
    }
    m
}

/// Whole LinCov runs and reference flights timed in [`lincov_bench`] (the least is reported).
pub const LINCOV_REPEATS: usize = 3;

/// Runs the LinCov benchmark with a dense window of `window_s` seconds.
pub fn lincov_bench(s: &Scenario, window_s: f64) -> Result<LincovBench> {
    use covariance::Options;
    use covariance::engine::Numerics;
    let mut w = s.clone();
    w.time.max_flight_time_s = window_s;
    let timed = |sc: &Scenario, o: &Options| -> Result<(f64, covariance::LinCov)> {
        let t0 = Instant::now();
        let l = covariance::run(sc, o)?;
        Ok((t0.elapsed().as_secs_f64(), l))
    };
    let base = Options { check_psd_every_s: None, ..Options::default() };
    // The window on one thread each: the dense implementation and the structured one compared
    // like for like.
    let one = Options { numerics: Numerics { sequential: true, ..base.numerics }, ..base };
    let exact = Options { numerics: Numerics { sequential: true, ..Numerics::frame_by_frame() }, ..one };
    let (t_dense, l_dense) = timed(&w, &Options { numerics: Numerics { dense: true, ..exact.numerics }, ..exact })?;
    let (t_exact, l_exact) = timed(&w, &exact)?;
    let (t_held, _) = timed(&w, &one)?;
    let last = |l: &covariance::LinCov| l.records.last().cloned();
    let (Some(a), Some(b)) = (last(&l_dense), last(&l_exact)) else { bail!("no records in the window") };
    // The whole run and the flight it linearizes about, interleaved (the machine's load drifts),
    // the least of each.
    // The run without the braking phase's blocks, likewise.
    let (mut t_full, mut t_flight, mut t_nb) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let (mut l_full, mut l_nb) = (None, None);
    for _ in 0..LINCOV_REPEATS {
        let t0 = Instant::now();
        covariance::reference_flight(s)?;
        t_flight = t_flight.min(t0.elapsed().as_secs_f64());
        let (t, l) = timed(s, &base)?;
        t_full = t_full.min(t);
        l_full = Some(l);
        let (t, l) = timed(s, &Options { numerics: Numerics { braking_cycles: 0, ..base.numerics }, ..base })?;
        t_nb = t_nb.min(t);
        l_nb = Some(l);
    }
    let (Some(l_full), Some(l_nb)) = (l_full, l_nb) else { bail!("no LinCov run was timed") };
    let (t_full_seq, _) = timed(s, &one)?;
    let t0 = Instant::now();
    let tape = covariance::Tape::record(s, &base)?;
    let t_record = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let replayed = tape.replay(s)?;
    let t_replay = t0.elapsed().as_secs_f64();
    if replayed != l_full {
        bail!("the baseline replayed on its recording differs from its run");
    }
    drop(tape);
    let (t_full_exact, l_full_exact) = timed(s, &Options { numerics: Numerics::frame_by_frame(), ..base })?;
    let held_vs_exact = l_full.max_rel_difference(&l_full_exact)?;
    let no_braking_blocks = (t_nb, l_nb.max_rel_difference(&l_full_exact)?);
    let mut held_cycles_trade = Vec::new();
    for k in [5, 10] {
        let (t, l) =
            timed(s, &Options { numerics: Numerics { held_cycles: k, braking_cycles: 0, ..base.numerics }, ..base })?;
        held_cycles_trade.push((k, t, l.max_rel_difference(&l_full_exact)?));
    }
    Ok(LincovBench {
        window_s,
        dense_window_wall_s: t_dense,
        structured_exact_window_wall_s: t_exact,
        structured_window_wall_s: t_held,
        speedup_exact: t_dense / t_exact,
        speedup: t_dense / t_held,
        dense_vs_structured_max_rel: max_rel_3sigma(&a, &b),
        full_run_wall_s: t_full,
        reference_flight_wall_s: t_flight,
        full_run_over_flight: t_full / t_flight,
        full_run_sequential_wall_s: t_full_seq,
        tape_record_wall_s: t_record,
        tape_replay_wall_s: t_replay,
        full_run_exact_wall_s: t_full_exact,
        held_vs_exact_max_rel: held_vs_exact,
        no_braking_blocks,
        held_cycles_trade,
    })
}

/// The LinCov benchmark as text.
pub fn lincov_bench_text(b: &LincovBench) -> String {
    let mut out = format!(
        "LinCov over the first {:.0} s (same window, one thread each, measured in this invocation):\n  dense n×n every frame   {:>8.3} s\n  structured, exact       {:>8.3} s  ({:.1}× faster)\n  structured, held coast  {:>8.3} s  ({:.1}× faster)\n  dense vs structured: largest relative 3σ difference {:.2e}\nwhole baseline run: {:.2} s (one thread: {:.2} s; frame by frame: {:.2} s; every record's 3σ within {:.2e} of frame by frame)\n",
        b.window_s,
        b.dense_window_wall_s,
        b.structured_exact_window_wall_s,
        b.speedup_exact,
        b.structured_window_wall_s,
        b.speedup,
        b.dense_vs_structured_max_rel,
        b.full_run_wall_s,
        b.full_run_sequential_wall_s,
        b.full_run_exact_wall_s,
        b.held_vs_exact_max_rel
    );
    out.push_str(&format!(
        "  the reference flight alone (the partition on the noise-free plant, no covariance work, one thread): {:.2} s; the whole run takes {:.1}× that (least of {LINCOV_REPEATS} each)\n",
        b.reference_flight_wall_s, b.full_run_over_flight
    ));
    out.push_str(&format!(
        "  recorded once ({:.2} s), the baseline replays on its recording in {:.2} s on one thread (each shared case's cost)\n",
        b.tape_record_wall_s, b.tape_replay_wall_s
    ));
    out.push_str(&format!(
        "  without the braking phase's blocks (every guidance cycle its own map): {:.2} s ({:.2}× the default's time), every record's 3σ within {:.2e} of frame by frame\n",
        b.no_braking_blocks.0,
        b.no_braking_blocks.0 / b.full_run_wall_s,
        b.no_braking_blocks.1
    ));
    for (k, t, d) in &b.held_cycles_trade {
        out.push_str(&format!(
            "  every powered phase's cycles held {k:>2} at a time: {t:.2} s, every record's 3σ within {d:.2e} of frame by frame\n"
        ));
    }
    out
}

/// One study (or the budget) run both ways in the same invocation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StudyBench {
    /// `lander trade --study` name, or "budget".
    pub name: String,
    /// Cases (LinCov runs).
    pub cases: usize,
    /// Wall time with the cases replayed on one shared recording (the default) \[s\].
    pub shared_wall_s: f64,
    /// Wall time with every case a run of its own \[s\].
    pub alone_wall_s: f64,
    /// Alone / shared.
    pub speedup: f64,
    /// Largest relative difference of the tabulated 3σ values between the two (for the
    /// budget, relative to the full run's 3σ of the same quantity).
    #[serde(rename = "max_relative_difference")]
    pub max_rel: f64,
}

fn max_rel_values(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| {
        let top = x.abs().max(y.abs());
        if top > 0.0 { m.max((x - y).abs() / top) } else { m }
    })
}

/// Times every trade study and the error budget with their cases sharing one recording and with
/// every case a run of its own, on every core, in this invocation.
pub fn studies_bench(s: &Scenario) -> Result<Vec<StudyBench>> {
    use covariance::trade::{Study, run_study_with};
    let opts = covariance::Options::default();
    let mut out = Vec::new();
    // The tabulated σ's, not the columns derived from them ("change [%]" against the nominal,
    // whose relative difference near 0 % says nothing about the σ's).
    let values = |r: &covariance::trade::StudyResult| -> Vec<f64> {
        r.cases
            .iter()
            .flat_map(|c| c.values.iter().filter(|(n, _)| !n.ends_with("change [%]")).map(|(_, v)| *v))
            .collect()
    };
    for study in Study::ALL {
        let t0 = Instant::now();
        let shared = run_study_with(study, s, &opts, true, &|| {})?;
        let t_shared = t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        let alone = run_study_with(study, s, &opts, false, &|| {})?;
        let t_alone = t0.elapsed().as_secs_f64();
        out.push(StudyBench {
            name: study.name().to_owned(),
            cases: shared.cases.len(),
            shared_wall_s: t_shared,
            alone_wall_s: t_alone,
            speedup: t_alone / t_shared,
            max_rel: max_rel_values(&values(&shared), &values(&alone)),
        });
    }
    let t0 = Instant::now();
    let shared = covariance::budget::budget_with(s, &opts, true)?;
    let t_shared = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let alone = covariance::budget::budget_with(s, &opts, false)?;
    let t_alone = t0.elapsed().as_secs_f64();
    // A group's share relative to the full run's 3σ of the same quantity (the scale a budget is
    // read against: a group that contributes nothing carries only round-off).
    let mut max_rel = 0.0f64;
    for (ra, rb) in shared.groups.iter().chain([&shared.all]).zip(alone.groups.iter().chain([&alone.all])) {
        for ((a, b), all) in ra.sigma3.iter().zip(&rb.sigma3).zip(&alone.all.sigma3) {
            if *all > 0.0 {
                max_rel = max_rel.max((a - b).abs() / all);
            }
        }
    }
    out.push(StudyBench {
        name: "budget".to_owned(),
        cases: shared.groups.len() + 1,
        shared_wall_s: t_shared,
        alone_wall_s: t_alone,
        speedup: t_alone / t_shared,
        max_rel,
    });
    out.push(final_approach_bench()?);
    Ok(out)
}

/// The final approach study (section 7.2, all 4,032 cases on chapter 7's preset) with references
/// shared per trajectory and with every case a run of its own.
fn final_approach_bench() -> Result<StudyBench> {
    use crate::approach_study::{Which, cases, options, run};
    let base = sim::scenario::load_preset("chapter7")?;
    let all = cases(Which::Both);
    let t0 = Instant::now();
    let shared = run(&base, &all, true, &options(), &|| {})?;
    let t_shared = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let alone = run(&base, &all, false, &options(), &|| {})?;
    let t_alone = t0.elapsed().as_secs_f64();
    let values = |s: &crate::approach_study::Study| -> Vec<f64> {
        s.rows.iter().flat_map(|r| [r.downrange_3sigma_m, r.crossrange_3sigma_m, r.ellipse_radius_3sigma_m]).collect()
    };
    Ok(StudyBench {
        name: "final-approach".to_owned(),
        cases: shared.rows.len(),
        shared_wall_s: t_shared,
        alone_wall_s: t_alone,
        speedup: t_alone / t_shared,
        max_rel: max_rel_values(&values(&shared), &values(&alone)),
    })
}

/// The studies benchmark as text.
pub fn studies_bench_text(rows: &[StudyBench]) -> String {
    let mut out = String::from(
        "trade studies, budget and the final approach study, every core, measured in this invocation:\n  study              cases   shared s    alone s  speed-up  tables' largest rel. difference\n",
    );
    for r in rows {
        out.push_str(&format!(
            "  {:<18} {:>5} {:>10.2} {:>10.2} {:>8.1}×  {:.2e}\n",
            r.name, r.cases, r.shared_wall_s, r.alone_wall_s, r.speedup, r.max_rel
        ));
    }
    out
}
