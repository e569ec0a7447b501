//! Diagnostic for the NEES criterion of a campaign (`lander mc --out DIR`):
//!
//! 1. How strongly each run's NEES at one epoch predicts its NEES at another (correlation over
//!    the runs): strongly correlated epochs are not independent trials of the per-epoch bounds.
//! 2. Each sensor's average NIS per measurement epoch, by windows of epochs.
//! 3. During the coast the position and velocity errors' share that comes from the initial
//!    errors is a linear image of them, so that share of the campaign's average NEES of each
//!    3-state block is `tr(Π_t W)`, with `Π_t` a rank-3 projector and `W` the whitened sample
//!    covariance of the runs' initial 6-state errors: it lies between the sums of the three
//!    smallest and three largest eigenvalues of `W`. (The process noise adds the rest: by the
//!    end of the coast about half the error's variance, `examples/nees_criterion.rs`.)
//!
//! `cargo run --release -p analysis --example nees_correlation -- DIR`
use nalgebra::{SMatrix, SVector};

fn main() -> anyhow::Result<()> {
    let dir = std::env::args().nth(1).unwrap_or_else(|| ".".into());
    let (runs, _, _) = analysis::mc::read_shards(&[std::path::PathBuf::from(&dir)])?;
    println!("{} runs from {dir}", runs.len());
    let at = |i: usize, t: usize, b: usize| runs[i].grid.get(t).copied().flatten().map(|p| p.nees[b]);
    let epochs = [0usize, 50, 100, 200, 300, 332, 360, 380, 395];
    for (b, name) in ["position", "velocity", "attitude"].iter().enumerate() {
        println!("{name}: correlation over the runs of NEES(t1) and NEES(t2)");
        let head: String = epochs.iter().map(|t| format!(" {:>6}", t * 10)).collect();
        println!("  t1 \\ t2 [s] {head}");
        for &t1 in &epochs {
            let mut row = format!("  {:>11}", t1 * 10);
            for &t2 in &epochs {
                let pairs: Vec<(f64, f64)> =
                    (0..runs.len()).filter_map(|i| Some((at(i, t1, b)?, at(i, t2, b)?))).collect();
                let n = pairs.len() as f64;
                let mx = pairs.iter().map(|p| p.0).sum::<f64>() / n;
                let my = pairs.iter().map(|p| p.1).sum::<f64>() / n;
                let cov = pairs.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / n;
                let vx = pairs.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>() / n;
                let vy = pairs.iter().map(|p| (p.1 - my).powi(2)).sum::<f64>() / n;
                row += &format!(" {:6.2}", cov / (vx * vy).sqrt());
            }
            println!("{row}");
        }
    }
    // Per-epoch NIS per sensor, in windows of 50 epochs: where the epochs outside their band are.
    for (k, name) in ["star tracker", "altimeter", "TRN", "velocimeter"].iter().enumerate() {
        let rows = analysis::mc::nis_epochs(&runs, k);
        println!(
            "{name}: epochs, time span [s], mean NIS per dof, fraction inside (windows of 50 epochs; 10 for the altimeter)"
        );
        let win = if k == 1 { 10 } else { 50 };
        for w in rows.chunks(win) {
            let inside = w.iter().filter(|r| r.inside).count() as f64 / w.len() as f64;
            let mean = w.iter().map(|r| r.mean_per_dof).sum::<f64>() / w.len() as f64;
            println!(
                "  {:>4}  {:>7.1}-{:>7.1}  {:.3}  {:.2}",
                w.len(),
                w[0].t_ms as f64 * 1e-3,
                w[w.len() - 1].t_ms as f64 * 1e-3,
                mean,
                inside
            );
        }
    }
    // Initial errors (grid epoch 0), position and velocity, LVLH; the filter's P0 in the same axes.
    let s = sim::scenario::baseline();
    let p0 = interfaces::errspec::ErrorSpec::from_scenario(&s).dsn_covariance_lvlh();
    let chol = p0.cholesky().ok_or_else(|| anyhow::anyhow!("P0 not positive definite"))?;
    let l_inv = chol.l().try_inverse().ok_or_else(|| anyhow::anyhow!("singular"))?;
    let mut w = SMatrix::<f64, 6, 6>::zeros();
    let mut n = 0.0;
    for r in &runs {
        let Some(Some(p)) = r.grid.first() else { continue };
        let e = SVector::<f64, 6>::from_fn(|i, _| p.nav_error[i]);
        let z = l_inv * e;
        w += z * z.transpose();
        n += 1.0;
    }
    w /= n;
    let mut ev: Vec<f64> = w.symmetric_eigen().eigenvalues.iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    println!("whitened sample covariance of the initial position/velocity errors: eigenvalues {ev:.3?}");
    println!(
        "so the coast's average position or velocity NEES lies in [{:.3}, {:.3}] (sum of the 3 smallest / largest)",
        ev[..3].iter().sum::<f64>(),
        ev[3..].iter().sum::<f64>()
    );
    Ok(())
}
