//! Monte Carlo campaign machinery and the filter's consistency on a CI-sized campaign.
//!
//! The campaigns several tests read (the small one, its two shards, the CI-sized one) run once
//! per test binary: each is a `OnceLock` helper below.

use analysis::mc::{CampaignStats, Shard, merge, run_shard, statistics, write_shard};
use std::sync::OnceLock;

/// The small campaign: seed and runs.
const SMALL: (u64, u64) = (2026, 8);

/// The small campaign unsharded.
fn small_campaign() -> &'static Shard {
    static WHOLE: OnceLock<Shard> = OnceLock::new();
    WHOLE.get_or_init(|| run_shard(&tests::baseline(), SMALL.0, SMALL.1, 0, 1, false).unwrap())
}

/// The small campaign's statistics, computed from all its runs in index order.
fn small_campaign_stats() -> &'static CampaignStats {
    static STATS: OnceLock<CampaignStats> = OnceLock::new();
    STATS.get_or_init(|| {
        let st = statistics(small_campaign().members.clone(), SMALL.0, SMALL.1).unwrap();
        println!("{}", analysis::mc::stats_text(&st));
        st
    })
}

/// The small campaign in two shards.
fn small_campaign_shards() -> &'static [Shard; 2] {
    static SHARDS: OnceLock<[Shard; 2]> = OnceLock::new();
    SHARDS.get_or_init(|| [0, 1].map(|i| run_shard(&tests::baseline(), SMALL.0, SMALL.1, i, 2, false).unwrap()))
}

/// A fresh directory for one test's shard files.
fn shard_dir(test: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("lander-campaign-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Shards merge to the unsharded campaign exactly, not approximately: the statistics are always
/// computed from all runs in index order, and shards store exact values. Compared as bytes so
/// that NaN entries (grid epochs past the reference's touchdown) compare equal to themselves.
#[test]
fn shards_merge_to_the_unsharded_campaign() {
    let dir = shard_dir("merge");
    for shard in small_campaign_shards() {
        write_shard(&dir, shard).unwrap();
    }
    let merged = merge(std::slice::from_ref(&dir)).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(postcard::to_stdvec(&merged).unwrap(), postcard::to_stdvec(small_campaign_stats()).unwrap());
}

/// Campaign run 5 is `lander run --seed 2026 --run 5`: a run reproduces alone.
#[test]
fn a_campaign_run_reproduces_alone() {
    let alone = harness::run::run_dispersed(&tests::baseline(), SMALL.0, 5, &mut |_| {}).unwrap();
    assert_eq!(small_campaign().members[5].summary, alone.summary);
}

/// A missing shard is refused, not silently averaged.
#[test]
fn a_missing_shard_is_refused() {
    let dir = shard_dir("missing");
    write_shard(&dir, &small_campaign_shards()[0]).unwrap();
    let err = merge(std::slice::from_ref(&dir)).unwrap_err().to_string();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(err.contains("campaign"), "{err}");
}

/// The error of merging the small campaign's shard 0 with `other` (written as shard 1).
fn merge_error(name: &str, other: &Shard) -> String {
    let dir = shard_dir(name);
    write_shard(&dir, &small_campaign_shards()[0]).unwrap();
    write_shard(&dir, other).unwrap();
    let err = format!("{:#}", merge(std::slice::from_ref(&dir)).unwrap_err());
    let _ = std::fs::remove_dir_all(&dir);
    err
}

/// Shards know what they are: a shard 1 of another scenario with the same name (`range_km`
/// 500 → 450, the case that used to merge), of another seed or build, or a shard given twice is
/// refused, naming what differs.
#[test]
fn a_shard_of_another_campaign_is_refused() {
    let mut s = tests::baseline();
    s.pdi.range_km = 450.0;
    assert_eq!(s.name, tests::baseline().name);
    let other = run_shard(&s, SMALL.0, SMALL.1, 1, 2, false).unwrap();
    let err = merge_error("other-scenario", &other);
    assert!(err.contains("scenario (canonical hash)") && err.contains("shard-0-of-2.bin"), "{err}");
    let mut other = small_campaign_shards()[1].clone();
    other.identity.seed += 1;
    assert!(merge_error("other-seed", &other).contains("its seed is 2027"));
    let mut other = small_campaign_shards()[1].clone();
    other.identity.commit = "0123abcd".into();
    assert!(merge_error("other-commit", &other).contains("its commit is 0123abcd"));
    let again = small_campaign_shards()[0].clone();
    let dir = shard_dir("twice");
    write_shard(&dir, &again).unwrap();
    let copy = dir.join("copy");
    write_shard(&copy, &again).unwrap();
    let err = format!("{:#}", merge(&[dir.clone(), copy]).unwrap_err());
    let _ = std::fs::remove_dir_all(&dir);
    assert!(err.contains("given twice"), "{err}");
}

/// A file that is not a shard of this format, and a shard whose runs are not its own, are
/// refused.
#[test]
fn a_shard_of_another_format_or_with_foreign_runs_is_refused() {
    let shard = &small_campaign_shards()[1];
    // The unversioned format 1: postcard of (seed, runs, name, members), no magic.
    let old = postcard::to_stdvec(&(SMALL.0, SMALL.1, "baseline", &shard.members)).unwrap();
    let err = format!("{:#}", analysis::mc::decode_shard(&old).unwrap_err());
    assert!(err.contains("format 2"), "{err}");
    // A format this build does not read (the next one).
    let next = analysis::mc::SHARD_FORMAT + 1;
    let mut bytes = analysis::mc::SHARD_MAGIC.to_vec();
    bytes.extend(postcard::to_stdvec(&next).unwrap());
    let err = format!("{:#}", analysis::mc::decode_shard(&bytes).unwrap_err());
    assert!(err.contains(&format!("a shard of format {next}")), "{err}");
    let mut foreign = shard.clone();
    foreign.members[0].run = 0;
    let bytes = analysis::mc::encode_shard(&foreign).unwrap();
    let err = format!("{:#}", analysis::mc::decode_shard(&bytes).unwrap_err());
    assert!(err.contains("run 0 is not one of shard 1/2"), "{err}");
}

/// A shard of the largest campaign a shard can name (2⁶⁴ − 1 runs in as many shards: each one
/// run) is read in its own size: the merge names ten of the missing shards and counts the rest
/// instead of walking every index (it used to hang on this file).
#[test]
fn a_shard_of_an_enormous_campaign_is_refused_at_once() {
    let mut huge = small_campaign_shards()[0].clone();
    (huge.identity.runs, huge.identity.shards) = (u64::MAX, u64::MAX);
    huge.members.truncate(1);
    assert_eq!(huge.members[0].run, 0);
    let dir = shard_dir("enormous");
    write_shard(&dir, &huge).unwrap();
    let err = format!("{:#}", merge(std::slice::from_ref(&dir)).unwrap_err());
    let _ = std::fs::remove_dir_all(&dir);
    let k = u64::MAX;
    assert!(
        err.contains(&format!("shard 1/{k}, 2/{k}")) && err.contains(&format!("10/{k} and {} more missing", k - 11)),
        "{err}"
    );
}

/// A damaged shard file is refused, never merged: every truncation (at a stride through the
/// file, and each of the last 16 lengths) and every single-bit flip tried. FNV-1a's step is a
/// bijection of its state for a fixed byte, so a one-byte edit always changes the checksum; the
/// flips tried (every bit of the header and the checksum, 3,000 through the runs) sample that
/// claim and the decoder's order (a flip is refused before any of the shard is read). Through `merge`, the
/// message names the file and says what is wrong.
#[test]
fn a_truncated_or_bit_flipped_shard_is_refused() {
    let bytes = analysis::mc::encode_shard(&small_campaign_shards()[1]).unwrap();
    assert!(analysis::mc::decode_shard(&bytes).is_ok());
    let n = bytes.len();
    for k in (0..n).step_by(n / 97).chain(n - 16..n) {
        assert!(analysis::mc::decode_shard(&bytes[..k]).is_err(), "a shard cut to {k} of {n} bytes was read");
    }
    // Every bit of the first and last 16 bytes (magic, format, identity; checksum), and 3,000
    // flips spread evenly through the rest, cycling through the bit positions.
    let ends = (0..16).chain(n - 16..n).flat_map(|pos| (0..8).map(move |bit| (pos, bit)));
    let spread = (0..3_000).map(|i| (i * n / 3_000 + i % 7, (i % 8) as u32));
    for (pos, bit) in ends.chain(spread) {
        let mut flipped = bytes.clone();
        flipped[pos] ^= 1 << bit;
        assert!(analysis::mc::decode_shard(&flipped).is_err(), "a shard with byte {pos} bit {bit} flipped was read");
    }
    // A flip in the format field reads as another format, and says the file may be damaged.
    let mut flipped = bytes.clone();
    flipped[analysis::mc::SHARD_MAGIC.len()] ^= 0x02;
    let err = format!("{:#}", analysis::mc::decode_shard(&flipped).unwrap_err());
    // (A format below 128 is one postcard byte, its value.)
    let read_as = analysis::mc::SHARD_FORMAT ^ 0x02;
    assert!(err.contains(&format!("a shard of format {read_as};")) && err.contains("or a damaged file"), "{err}");
    let dir = shard_dir("flipped");
    write_shard(&dir, &small_campaign_shards()[0]).unwrap();
    let mut flipped = bytes.clone();
    flipped[n / 2] ^= 0x10;
    let path = dir.join("shard-1-of-2.bin");
    std::fs::write(&path, &flipped).unwrap();
    let err = format!("{:#}", merge(std::slice::from_ref(&dir)).unwrap_err());
    let _ = std::fs::remove_dir_all(&dir);
    assert!(err.contains("shard-1-of-2.bin") && err.contains("checksum does not match"), "{err}");
}

/// Consistency of the filter on the small campaign: the average NEES of each block sits in its
/// two-sided 95 % χ² band for N = 8 at most grid epochs. With 8 runs the band is wide
/// ([1.5, 4.9]); 80 % of epochs is the bar here (a 95 % band misses 5 % of independent epochs;
/// the grid's epochs are correlated, so one campaign's fraction scatters far more than that).
#[test]
fn nees_is_inside_its_band_at_most_epochs_of_a_small_campaign() {
    let st = small_campaign_stats();
    eprintln!("NEES fraction of epochs inside, per block: {:?}", st.nees_fraction_inside);
    for k in 0..3 {
        assert!(st.nees_fraction_inside[k] >= 0.8, "NEES block {k}: {:?}", st.nees_fraction_inside);
    }
}

/// Consistency of the filter on the small campaign: each sensor's average NIS sits in its
/// two-sided 95 % χ² band at 80 % of its measurement epochs (as the NEES above), and its pooled
/// mean per degree of freedom in its two-sided 99.9 % band: four checks at 95 % would fail one in
/// five seeds by chance alone.
#[test]
fn nis_is_inside_its_band_for_every_sensor_of_a_small_campaign() {
    for n in &small_campaign_stats().nis {
        if n.samples >= 20 {
            let dof: f64 = match n.sensor.as_str() {
                "altimeter" => n.samples as f64,
                _ => 3.0 * n.samples as f64,
            };
            let b = [analysis::mc::chi2_quantile(dof, -3.29) / dof, analysis::mc::chi2_quantile(dof, 3.29) / dof];
            eprintln!(
                "NIS {}: mean per dof {:.3} in {b:.3?}, epochs inside {:.3}",
                n.sensor, n.mean_per_dof, n.epoch_fraction_inside
            );
            assert!(
                n.mean_per_dof >= b[0] && n.mean_per_dof <= b[1],
                "NIS {}: {} outside {b:?}",
                n.sensor,
                n.mean_per_dof
            );
            assert!(n.epoch_fraction_inside >= 0.8, "NIS {}: epochs inside {}", n.sensor, n.epoch_fraction_inside);
        }
    }
}

/// Every run of the small campaign lands.
#[test]
fn every_run_of_a_small_campaign_lands() {
    assert_eq!(small_campaign_stats().landed, SMALL.1);
}

#[test]
fn chi_square_quantiles_are_accurate() {
    // Tabulated χ² quantiles (2.5 %, 97.5 %): k = 30: 16.791, 46.979; k = 100: 74.222, 129.561.
    // Campaign bands use k = 3N ≥ 24, where Wilson-Hilferty is within 0.1 %.
    let q = analysis::mc::chi2_quantile;
    assert!((q(30.0, -1.96) / 16.791 - 1.0).abs() < 2e-3 && (q(30.0, 1.96) / 46.979 - 1.0).abs() < 2e-3);
    assert!((q(100.0, -1.96) / 74.222 - 1.0).abs() < 1e-3 && (q(100.0, 1.96) / 129.561 - 1.0).abs() < 1e-3);
}

/// The CI-sized campaign: 40 runs of seed 2027.
fn ci_campaign_stats() -> &'static CampaignStats {
    static STATS: OnceLock<CampaignStats> = OnceLock::new();
    STATS.get_or_init(|| {
        let (seed, runs) = (2027, 40);
        let shard = run_shard(&tests::baseline(), seed, runs, 0, 1, false).unwrap();
        let st = statistics(shard.members, seed, runs).unwrap();
        eprintln!("{}", analysis::mc::stats_text(&st));
        st
    })
}

/// The NEES gate on the CI-sized campaign: each block's fraction of epochs inside its band,
/// against the distribution of that fraction for a consistent filter with this campaign's
/// correlation between epochs. A campaign with as few epochs inside in fewer than 0.1 % of
/// consistent campaigns fails.
#[test]
fn ci_campaign_passes_the_nees_gate() {
    for (b, g) in ci_campaign_stats().nees_gate.iter().enumerate() {
        eprintln!("NEES block {b}: {g:?}");
        assert!(g.p_as_few_inside >= 1e-3, "NEES block {b}: {g:?}");
    }
}

/// A CI-sized campaign agrees with LinCov: every compared quantity (navigation errors at PDI and
/// at the start of terminal descent (position, velocity, relative position, attitude), PDI time,
/// touchdown position, velocity, relative navigation error and ΔV: 34 rows) has its Monte Carlo σ / LinCov σ inside the interval 40 runs allow.
/// The intervals are family-wise, as `lander mc --compare` takes them by default: each row at
/// the Šidák level 1 − 0.95^(1/34) (z = 3.17), so the whole table has at least 95 % coverage if
/// LinCov is right; 5 % is added on each side for the linearization (the filter's and the
/// guidance's nonlinearity over kilometre-sized errors).
#[test]
fn ci_campaign_agrees_with_lincov() {
    // LinCov first: a test thread that starts on the campaign meanwhile runs it beside this one.
    let l = covariance::run(&tests::baseline(), &covariance::Options::default()).unwrap();
    let c =
        analysis::compare::compare(&l, ci_campaign_stats(), analysis::compare::Level::FamilyWise { alpha: 0.05 }, 0.05);
    eprintln!("{}", analysis::compare::text(&c));
    assert_eq!(c.rows.len(), 34);
    for r in &c.rows {
        assert!(
            r.agrees,
            "{} {}: ratio {:.3} outside [{:.3}, {:.3}]",
            r.event, r.quantity, r.ratio, r.interval[0], r.interval[1]
        );
    }
}

/// The tables a merge assembles are the unsharded campaign's, byte for byte (the statistics are
/// computed from all runs in index order, and nothing in a table says how it was sharded).
#[test]
fn tables_of_merged_shards_are_the_unsharded_tables() {
    let dir = shard_dir("tables");
    for shard in small_campaign_shards() {
        write_shard(&dir, shard).unwrap();
    }
    let (members, id) = analysis::mc::read_campaign(std::slice::from_ref(&dir)).unwrap();
    let whole = small_campaign();
    let l = small_lincov();
    let merged = analysis::tables::write_campaign_tables(&dir.join("merged"), &members, &id, Some(l)).unwrap();
    let unsharded =
        analysis::tables::write_campaign_tables(&dir.join("whole"), &whole.members, &whole.identity, Some(l)).unwrap();
    for (a, b) in merged.iter().zip(&unsharded) {
        assert_eq!(std::fs::read(a).unwrap(), std::fs::read(b).unwrap(), "{}", a.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// LinCov of the baseline, for the tables' LinCov σ.
fn small_lincov() -> &'static covariance::LinCov {
    static L: OnceLock<covariance::LinCov> = OnceLock::new();
    L.get_or_init(|| covariance::run(&tests::baseline(), &covariance::Options::default()).unwrap())
}

/// A column's f64 values.
fn f64_column<'t>(t: &'t analysis::tables::Table, name: &str) -> &'t [Option<f64>] {
    match t.column(name).map(|c| &c.values) {
        Some(analysis::tables::Values::F64(v)) => v,
        other => panic!("column {name}: {other:?}"),
    }
}

/// A column's text values.
fn str_column<'t>(t: &'t analysis::tables::Table, name: &str) -> &'t [Option<String>] {
    match t.column(name).map(|c| &c.values) {
        Some(analysis::tables::Values::Str(v)) => v,
        other => panic!("column {name}: {other:?}"),
    }
}

/// The tidy table's σ are the campaign statistics' σ exactly, at every event and grid epoch
/// (one definition of a σ, two presentations), and LinCov's σ stands beside them at the events.
#[test]
#[allow(clippy::needless_range_loop)] // Axis loops index several parallel arrays.
fn tidy_statistics_are_the_campaign_statistics() {
    let whole = small_campaign();
    let st = small_campaign_stats();
    let t = analysis::tables::statistics_table(&whole.members, &whole.identity, Some(small_lincov()));
    let (epoch, q, axis) = (str_column(&t, "epoch"), str_column(&t, "quantity"), str_column(&t, "axis"));
    let (sigma, lin, ts) = (f64_column(&t, "sigma"), f64_column(&t, "lincov_sigma"), f64_column(&t, "t_s"));
    let find = |e: &str, quantity: &str, a: Option<&str>, t_s: Option<f64>| {
        (0..t.rows())
            .find(|&i| {
                epoch[i].as_deref() == Some(e)
                    && q[i].as_deref() == Some(quantity)
                    && axis[i].as_deref() == a
                    && t_s.is_none_or(|v| ts[i] == Some(v))
            })
            .unwrap_or_else(|| panic!("no row {e} {quantity} {a:?} {t_s:?}"))
    };
    let axes = ["downrange", "crossrange", "up"];
    let same = |row: usize, want: f64| {
        let got = sigma[row].unwrap();
        assert!(got.to_bits() == want.to_bits(), "row {row}: {got} against {want}");
    };
    let mut checked = 0;
    for (k, e) in ["pdi", "terminal_descent", "touchdown"].iter().enumerate() {
        let ps = &st.events[k];
        for i in 0..3 {
            same(find(e, "nav_error_pos", Some(axes[i]), None), ps.nav_error_sigma[i]);
            same(find(e, "nav_error_vel", Some(axes[i]), None), ps.nav_error_sigma[3 + i]);
            same(find(e, "dispersion_pos", Some(axes[i]), None), ps.dispersion_sigma[i]);
            same(find(e, "rel_nav_error_pos", Some(axes[i]), None), ps.relative_nav_error_sigma[i]);
            let row = find(e, "nav_error_pos", Some(axes[i]), None);
            assert!(lin[row].is_some_and(|v| v > 0.0), "{e}: no LinCov σ");
            checked += 4;
        }
        same(find(e, "dv_dispersion", None, None), ps.dv_sigma);
    }
    for g in &st.grid {
        for i in 0..3 {
            same(find("grid", "nav_error_pos", Some(axes[i]), Some(g.t_s)), g.nav_error_sigma[i]);
            same(find("grid", "dispersion_vel", Some(axes[i]), Some(g.t_s)), g.dispersion_sigma[3 + i]);
            checked += 2;
        }
    }
    for i in 0..3 {
        same(find("contact", "pos", Some(axes[i]), None), st.touchdown.position_sigma[i]);
        same(find("contact", "vel", Some(axes[i]), None), st.touchdown.velocity_sigma[i]);
    }
    assert!(checked > 200, "{checked}");
}

/// The per-run table holds each run's own values, and its final-descent epoch is as long after
/// the run's PDI as the reference's start of final descent is after the reference's PDI.
#[test]
fn the_run_table_holds_the_runs() {
    let whole = small_campaign();
    let t = analysis::tables::runs_table(&whole.members, &whole.identity);
    assert_eq!(t.rows(), whole.members.len());
    let reference = harness::closed_loop::fly_reference(&tests::baseline()).unwrap();
    let k3 = analysis::mc::final_descent_frame(&reference).unwrap();
    let kp = reference.phase_start[interfaces::msgs::Phase::Braking as usize].unwrap() as u64;
    let after_pdi_s = (k3 - kp) as f64 * reference.frame_s;
    // The reference is at 3 km between about 50 and 500 s after PDI (the thesis' braking phase
    // alone lasts minutes): a frame found in the wrong place fails here.
    assert!(after_pdi_s > 50.0 && after_pdi_s < 500.0, "{after_pdi_s}");
    for (i, r) in whole.members.iter().enumerate() {
        let s = &r.summary;
        assert_eq!(f64_column(&t, "contact_pos_downrange_m")[i], Some(s.touchdown_position_lf_m[0]));
        assert_eq!(f64_column(&t, "contact_vel_up_m_s")[i], Some(s.touchdown_velocity_lf_m_s[2]));
        assert_eq!(f64_column(&t, "dv_estimated_m_s")[i], Some(s.dv_estimated_m_s));
        let pdi = r.events[0].unwrap();
        assert_eq!(f64_column(&t, "pdi_nav_error_pos_crossrange_m")[i], Some(pdi.nav_error[1]));
        assert_eq!(f64_column(&t, "pdi_nees_att")[i], Some(pdi.nees[2]));
        let (t3, tp) = (f64_column(&t, "final_descent_3km_t_s")[i].unwrap(), f64_column(&t, "pdi_t_s")[i].unwrap());
        // Frame times are integer nanoseconds: the interval is exact to the seconds' rounding.
        assert!((t3 - tp - after_pdi_s).abs() < 1e-6, "run {i}: {t3} - {tp} against {after_pdi_s}");
        match t.column("trn_accepted").map(|c| &c.values) {
            Some(analysis::tables::Values::I64(v)) => {
                let c = s.counters.iter().find(|(n, _)| n == "trn").unwrap().1.accepted;
                assert_eq!(v[i], i64::from(c));
            }
            other => panic!("trn_accepted: {other:?}"),
        }
    }
}
