//! Monte Carlo campaign machinery and the filter's consistency on a CI-sized campaign.

use tools::mc::{merge, run_shard, statistics, write_shard};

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
    let alone = tools::run::run_dispersed(&s, seed, 5, &mut |_| {}).unwrap();
    assert_eq!(whole.members[5].summary, alone.summary);
    // A missing shard is refused, not silently averaged.
    std::fs::remove_file(dir.join("shard-1-of-2.bin")).unwrap();
    assert!(merge(std::slice::from_ref(&dir)).unwrap_err().to_string().contains("campaign"));
    let _ = std::fs::remove_dir_all(&dir);

    // Consistency of the filter on this small campaign: the average NEES of each block sits in
    // its two-sided 95 % χ² band for N = 8 at most grid epochs, and every sensor's mean NIS per
    // degree of freedom in its band. With 8 runs the NEES band is wide ([1.5, 4.9]); 80 % of
    // epochs is the bar here (the larger campaigns in the note clear 90 %). Four NIS checks at
    // 95 % would fail one in five seeds by chance alone, so the NIS bands checked here are the
    // two-sided 99.9 % ones.
    println!("{}", tools::mc::stats_text(&direct));
    for k in 0..3 {
        assert!(direct.nees_fraction_inside[k] >= 0.8, "NEES block {k}: {:?}", direct.nees_fraction_inside);
    }
    for (name, n, mean, _) in &direct.nis {
        if *n >= 20 {
            let dof: f64 = match name.as_str() {
                "altimeter" => *n as f64,
                _ => 3.0 * *n as f64,
            };
            let b = [tools::mc::chi2_quantile(dof, -3.29) / dof, tools::mc::chi2_quantile(dof, 3.29) / dof];
            assert!(*mean >= b[0] && *mean <= b[1], "NIS {name}: {mean} outside {b:?}");
        }
    }
    assert_eq!(direct.landed, runs);
}

#[test]
fn chi_square_quantiles_are_accurate() {
    // Tabulated χ² quantiles (2.5 %, 97.5 %): k = 30: 16.791, 46.979; k = 100: 74.222, 129.561.
    // Campaign bands use k = 3N ≥ 24, where Wilson-Hilferty is within 0.1 %.
    let q = tools::mc::chi2_quantile;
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
    let c = tools::compare::compare(&l, &st, 3.09, 0.05);
    eprintln!("{}", tools::compare::text(&c));
    assert_eq!(c.rows.len(), 34);
    for r in &c.rows {
        assert!(
            r.agrees,
            "{} {}: ratio {:.3} outside [{:.3}, {:.3}]",
            r.event, r.quantity, r.ratio, r.interval[0], r.interval[1]
        );
    }
}
