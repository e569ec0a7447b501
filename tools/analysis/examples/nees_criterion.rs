//! How much of a campaign's coast navigation error its initial errors explain, and what that
//! leaves of the coast's average NEES (`lander mc --out DIR`).
//!
//! During the coast no measurement reaches position or velocity. Each coast epoch's position
//! and velocity errors are fitted over the runs by least squares as `e_i(t) = M_t z_i`, with
//! `z_i` the run's whitened initial error; R² is the share of the error's variance the initial
//! errors explain, the rest is what the process noise (gravity disturbance, random
//! accelerations) added. The initial draws' share of the campaign's average NEES of a block,
//! `tr(Π_t W)` (`Π_t` the projector onto that block's rows of `M_t`, `W` the sample covariance of
//! the `z_i`), is printed beside the observed average.
//!
//! `lander mc` prints the criterion's own gate (effective independent epochs, the distribution
//! of the fraction of epochs inside for a consistent filter); `NEES_TRACE=1` prints every 20th
//! coast epoch here.
//!
//! `cargo run --release -p analysis --example nees_criterion -- DIR`
use analysis::mc::chi2_quantile;
use nalgebra::{DMatrix, SMatrix, SVector};

type M6 = SMatrix<f64, 6, 6>;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args().nth(1).unwrap_or_else(|| ".".into());
    let (runs, _, _) = analysis::mc::read_shards(&[std::path::PathBuf::from(&dir)])?;
    let n = runs.len();
    anyhow::ensure!(n >= 50, "{n} runs in {dir}: too few");
    // Whitened initial errors, in the axes of the filter's initial covariance (LVLH).
    let s = sim::scenario::baseline();
    let p0 = interfaces::errspec::ErrorSpec::from_scenario(&s).dsn_covariance_lvlh();
    let l_inv = p0.cholesky().ok_or_else(|| anyhow::anyhow!("P0 not positive definite"))?.l();
    let l_inv = l_inv.try_inverse().ok_or_else(|| anyhow::anyhow!("singular P0"))?;
    let mut z = DMatrix::<f64>::zeros(n, 6);
    for (i, r) in runs.iter().enumerate() {
        let Some(Some(p)) = r.grid.first() else { anyhow::bail!("run {} has no initial point", r.run) };
        let zi = l_inv * SVector::<f64, 6>::from_fn(|k, _| p.nav_error[k]);
        z.row_mut(i).copy_from(&zi.transpose());
    }
    let w: M6 = M6::from_fn(|a, b| z.column(a).dot(&z.column(b)) / n as f64);
    // Coast epochs: every run still in the coast (before the earliest PDI).
    let t_pdi = runs.iter().map(|r| r.summary.pdi_time_s).fold(f64::INFINITY, f64::min);
    let grid_len = runs.iter().map(|r| r.grid.len()).min().unwrap_or(0);
    let coast: Vec<usize> =
        (0..grid_len).filter(|&g| runs.iter().all(|r| r.grid[g].is_some_and(|p| p.t_s < t_pdi - 10.0))).collect();
    anyhow::ensure!(!coast.is_empty(), "no coast epochs");
    let (lo, hi) = {
        let k = 3.0 * n as f64;
        (chi2_quantile(k, -1.959_964) / n as f64, chi2_quantile(k, 1.959_964) / n as f64)
    };
    println!(
        "{n} runs from {dir}; {} coast epochs (t < {:.0} s); band of the average 3-dof NEES [{lo:.3}, {hi:.3}]",
        coast.len(),
        t_pdi - 10.0
    );
    // Least squares e(t) = M_t z over the runs: M_t = E(t)ᵀ Z (ZᵀZ)⁻¹.
    let ztz_inv = (z.transpose() * &z).try_inverse().ok_or_else(|| anyhow::anyhow!("singular ZᵀZ"))?;
    let mut projectors: Vec<[M6; 2]> = Vec::new();
    let mut r2_min = [1.0f64; 2];
    let mut observed_inside = [0usize; 2];
    let mut predicted_inside = [0usize; 2];
    let mut worst_gap = [0.0f64; 2];
    for &g in &coast {
        let mut e = DMatrix::<f64>::zeros(n, 6);
        for (i, r) in runs.iter().enumerate() {
            let p = r.grid[g].expect("coast epoch");
            for k in 0..6 {
                e[(i, k)] = p.nav_error[k];
            }
        }
        let m = e.transpose() * &z * &ztz_inv; // 6 × 6
        let fitted = &z * m.transpose();
        let mut pr = [M6::zeros(); 2];
        for b in 0..2 {
            let rows = m.rows(3 * b, 3).into_owned(); // 3 × 6
            let gram = &rows * rows.transpose();
            let gi = gram.try_inverse().ok_or_else(|| anyhow::anyhow!("rank-deficient block at epoch {g}"))?;
            let proj = rows.transpose() * gi * &rows;
            pr[b] = M6::from_fn(|a, c| proj[(a, c)]);
            let (mut ss_res, mut ss_tot) = (0.0, 0.0);
            for k in 3 * b..3 * b + 3 {
                let col = e.column(k);
                let mean = col.mean();
                ss_tot += col.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
                ss_res += (col - fitted.column(k)).iter().map(|v| v * v).sum::<f64>();
            }
            let r2 = 1.0 - ss_res / ss_tot;
            r2_min[b] = r2_min[b].min(r2);
            let predicted = (pr[b] * w).trace();
            let observed = runs.iter().map(|r| r.grid[g].expect("coast epoch").nees[b]).sum::<f64>() / n as f64;
            if std::env::var_os("NEES_TRACE").is_some() && g % 20 == 0 {
                println!("  t {:>5} block {b}: R² {r2:.3}  observed {observed:.3}  predicted {predicted:.3}", g * 10);
            }
            worst_gap[b] = worst_gap[b].max((observed - predicted).abs());
            observed_inside[b] += usize::from((lo..=hi).contains(&observed));
            predicted_inside[b] += usize::from((lo..=hi).contains(&predicted));
        }
        projectors.push(pr);
    }
    let nc = coast.len() as f64;
    for (b, name) in ["position", "velocity"].iter().enumerate() {
        println!(
            "{name:>8}: the initial errors explain R² ≥ {:.3} of the coast's error (the rest is process noise); \
             coast average NEES: observed inside at {:.0} % of the coast epochs, the initial draws' share \
             (tr(Π_t W)) inside at {:.0} %, largest |observed − that share| {:.3}",
            r2_min[b],
            100.0 * observed_inside[b] as f64 / nc,
            100.0 * predicted_inside[b] as f64 / nc,
            worst_gap[b]
        );
    }
    Ok(())
}
