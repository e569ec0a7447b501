//! `lander bench`: the partition's step time by frame class and the wall time of whole runs,
//! each reported with its ratio to a baseline measured in the same invocation (the IMU-only frame
//! for step times, flight time for run times). Nothing here is asserted: speed is measured, not
//! tested.

use anyhow::{Result, bail};
use fsw::partition::{Partition, PartitionConfig};
use interfaces::msgs::{Phase, SensorFrame};
use interfaces::scenario::Scenario;
use serde::Serialize;
use sim::plant::Plant;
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
    f.star_tracker.present || f.altimeter_m.present || f.trn_body_m.present || f.velocimeter_body_m_s.present
}

/// Runs the benchmark: one instrumented dispersed run for step times, `runs` timed runs.
pub fn bench(s: &Scenario, runs: usize) -> Result<BenchReport> {
    let cfg = PartitionConfig::from_scenario(s);
    let div = u64::from(cfg.covariance_divider);
    let mut plant = Plant::new(s, 1, 0, true);
    let Some(part) = Partition::new(cfg, crate::run::initial_estimate(s), None) else { bail!("bad configuration") };
    let mut part = Box::new(part);
    let (mut imu_only, mut cov, mut upd, mut both) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let max = (s.time.max_flight_time_s / plant.frame_s()) as u64;
    for k in 0..max {
        let sf = plant.sensor_frame();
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
        let h0 = crate::closed_loop::height_above_site(&plant.truth().r_mci, &plant.site_mci());
        plant.step(&out.cmd);
        let h1 = crate::closed_loop::height_above_site(&plant.truth().r_mci, &plant.site_mci());
        if out.telemetry.phase != Phase::Coast && h0 > 0.0 && h1 <= 0.0 {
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
        let r = crate::run::run_dispersed(s, 100 + i as u64, 0, &mut |_| {})?;
        run_wall_s.push(t0.elapsed().as_secs_f64());
        run_flight_s.push(r.summary.touchdown_time_s);
    }
    let mut ratios: Vec<f64> = run_flight_s.iter().zip(&run_wall_s).map(|(f, w)| f / w).collect();
    ratios.sort_by(f64::total_cmp);
    let t0 = Instant::now();
    let _ = crate::closed_loop::fly_reference(s)?;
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
