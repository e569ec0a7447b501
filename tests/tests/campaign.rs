//! Monte Carlo campaign machinery and the filter's consistency on a CI-sized campaign.

use analysis::mc::{merge, run_shard, statistics, write_shard};

#[test]
fn shards_merge_to_the_unsharded_campaign_and_runs_reproduce_alone() {
    let s = tests::baseline();
    let (seed, runs) = (2026, 8);
    let whole = run_shard(&s, seed, runs, 0, 1, false).unwrap();
    let dir = std::env::temp_dir().join(format!("lander-campaign-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    for i in 0..2 {
        let shard = run_shard(&s, seed, runs, i, 2, false).unwrap();
        write_shard(&dir, &shard, i, 2).unwrap();
    }
    let merged = merge(std::slice::from_ref(&dir)).unwrap();
    let direct = statistics(whole.members.clone(), seed, runs).unwrap();
    // Exactly equal, not approximately: the statistics are always computed from all runs in
    // index order, and shards store exact values. Compared as bytes so that NaN entries (grid
    // epochs past the reference's touchdown) compare equal to themselves.
    assert_eq!(postcard::to_stdvec(&merged).unwrap(), postcard::to_stdvec(&direct).unwrap());
    // Campaign run 5 is `lander run --seed 2026 --run 5`.
    let alone = harness::run::run_dispersed(&s, seed, 5, &mut |_| {}).unwrap();
    assert_eq!(whole.members[5].summary, alone.summary);
    // A missing shard is refused, not silently averaged.
    std::fs::remove_file(dir.join("shard-1-of-2.bin")).unwrap();
    assert!(merge(std::slice::from_ref(&dir)).unwrap_err().to_string().contains("campaign"));
    let _ = std::fs::remove_dir_all(&dir);

    // Consistency of the filter on this small campaign: the average NEES of each block sits in
    // its two-sided 95 % χ² band for N = 8 at most grid epochs, and so does each sensor's average
    // NIS at its measurement epochs. With 8 runs the NEES band is wide ([1.5, 4.9]); 80 % of
    // epochs is the bar here (a 95 % band misses 5 % of independent epochs; the grid's epochs are
    // correlated, so one campaign's fraction scatters far more than that). The pooled mean NIS
    // per degree of freedom is checked against its two-sided 99.9 % band: four checks at 95 %
    // would fail one in five seeds by chance alone.
    println!("{}", analysis::mc::stats_text(&direct));
    for k in 0..3 {
        assert!(direct.nees_fraction_inside[k] >= 0.8, "NEES block {k}: {:?}", direct.nees_fraction_inside);
    }
    for n in &direct.nis {
        if n.samples >= 20 {
            let dof: f64 = match n.sensor.as_str() {
                "altimeter" => n.samples as f64,
                _ => 3.0 * n.samples as f64,
            };
            let b = [analysis::mc::chi2_quantile(dof, -3.29) / dof, analysis::mc::chi2_quantile(dof, 3.29) / dof];
            assert!(
                n.mean_per_dof >= b[0] && n.mean_per_dof <= b[1],
                "NIS {}: {} outside {b:?}",
                n.sensor,
                n.mean_per_dof
            );
            assert!(n.epoch_fraction_inside >= 0.8, "NIS {}: epochs inside {}", n.sensor, n.epoch_fraction_inside);
        }
    }
    assert_eq!(direct.landed, runs);
}

#[test]
fn chi_square_quantiles_are_accurate() {
    // Tabulated χ² quantiles (2.5 %, 97.5 %): k = 30: 16.791, 46.979; k = 100: 74.222, 129.561.
    // Campaign bands use k = 3N ≥ 24, where Wilson-Hilferty is within 0.1 %.
    let q = analysis::mc::chi2_quantile;
    assert!((q(30.0, -1.96) / 16.791 - 1.0).abs() < 2e-3 && (q(30.0, 1.96) / 46.979 - 1.0).abs() < 2e-3);
    assert!((q(100.0, -1.96) / 74.222 - 1.0).abs() < 1e-3 && (q(100.0, 1.96) / 129.561 - 1.0).abs() < 1e-3);
}

/// A CI-sized campaign agrees with LinCov: every compared quantity (navigation errors at PDI and
/// at the start of terminal descent (position, velocity, relative position, attitude), PDI time,
/// touchdown position, velocity, relative navigation error and ΔV: 34 rows) has its Monte Carlo σ / LinCov σ inside the interval 40 runs allow.
/// The intervals are family-wise: z = 3.09 gives each row 1 − 0.05/34 (Bonferroni), so the
/// whole table has at least 95 % coverage if LinCov is right; 5 % is added on each side for the
/// linearization (the filter's and the guidance's nonlinearity over kilometre-sized errors).
#[test]
fn ci_campaign_agrees_with_lincov() {
    let s = sim::scenario::baseline();
    let (seed, runs) = (2027, 40);
    let shard = run_shard(&s, seed, runs, 0, 1, false).unwrap();
    let st = statistics(shard.members, seed, runs).unwrap();
    let l = covariance::run(&s, &covariance::Options::default()).unwrap();
    let c = analysis::compare::compare(&l, &st, 3.09, 0.05);
    eprintln!("{}", analysis::compare::text(&c));
    // The NEES gate: each block's fraction of epochs inside its band, against the distribution
    // of that fraction for a consistent filter with this campaign's correlation between epochs.
    // A campaign with as few epochs inside in fewer than 0.1 % of consistent campaigns fails.
    eprintln!("{}", analysis::mc::stats_text(&st));
    for (b, g) in st.nees_gate.iter().enumerate() {
        assert!(g.p_as_few_inside >= 1e-3, "NEES block {b}: {g:?}");
    }
    assert_eq!(c.rows.len(), 34);
    for r in &c.rows {
        assert!(
            r.agrees,
            "{} {}: ratio {:.3} outside [{:.3}, {:.3}]",
            r.event, r.quantity, r.ratio, r.interval[0], r.interval[1]
        );
    }
}
