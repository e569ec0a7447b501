//! `lander mc`: a campaign (or a shard of one), or the merge of shards; the statistics, and the
//! comparison with LinCov.

use crate::cli::McArgs;
use crate::commands::{load, out};
use analysis::mc::{CampaignStats, ShardIdentity};
use anyhow::{Context, Result, bail};
use interfaces::scenario::Scenario;

/// A complete campaign's runs and statistics, and the scenario they flew if it is at hand (for
/// LinCov).
struct Complete {
    members: Vec<analysis::mc::CampaignRun>,
    identity: ShardIdentity,
    stats: CampaignStats,
    scenario: Option<Scenario>,
}

/// `lander mc`.
pub fn mc(a: McArgs) -> Result<()> {
    if let Some(t) = a.threads {
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global()?;
    }
    let done = if a.merge.is_empty() { campaign(&a)? } else { Some(merge(&a)?) };
    let Some(c) = done else { return Ok(()) };
    let lincov = match &c.scenario {
        Some(s) if a.compare || a.out.is_some() => Some(covariance::run(s, &covariance::Options::default())?),
        _ => None,
    };
    let cmp = match (&lincov, a.compare) {
        (Some(l), true) => {
            let level = match a.per_row_z {
                Some(z) => analysis::compare::Level::PerRow { z },
                None => analysis::compare::Level::FamilyWise { alpha: a.family_alpha },
            };
            Some(analysis::compare::compare(l, &c.stats, level, a.allowance))
        }
        _ => None,
    };
    let document = match &cmp {
        Some(cm) => serde_json::to_string_pretty(&serde_json::json!({"campaign": c.stats, "comparison": cm}))? + "\n",
        None => serde_json::to_string_pretty(&c.stats)? + "\n",
    };
    if let Some(dir) = &a.out {
        let json = dir.join("campaign.json");
        write_atomic(&json, document.as_bytes())?;
        let tables = analysis::tables::write_campaign_tables(dir, &c.members, &c.identity, lincov.as_ref())?;
        for p in std::iter::once(&json).chain(&tables) {
            eprintln!("wrote {}", p.display());
        }
    }
    if a.json {
        out(&document)?;
    } else {
        out(&analysis::mc::stats_text(&c.stats))?;
        if let Some(cm) = &cmp {
            out(&format!("\n{}", analysis::compare::text(cm)))?;
        }
    }
    if cmp.is_some_and(|cm| !cm.all_agree()) {
        std::process::exit(1);
    }
    Ok(())
}

/// Writes `bytes` to `path` through a temporary name, so that a reader never sees half a file.
fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

/// `--merge`: the shards' statistics. The scenario given (the baseline without `--scenario`) is
/// the campaign's only if its canonical hash is the shards': `--compare` refuses another, and
/// the tables then carry no LinCov σ.
fn merge(a: &McArgs) -> Result<Complete> {
    let (members, identity) = analysis::mc::read_campaign(&a.merge)?;
    let s = load(&a.scenario)?;
    let hash = analysis::mc::scenario_hash(&s);
    let scenario = if hash == identity.scenario_hash {
        Some(s)
    } else if a.compare {
        bail!(
            "the shards flew scenario {} (canonical hash {}), --scenario gives {} ({hash}): compare against \
             the campaign's own scenario",
            identity.scenario,
            identity.scenario_hash,
            s.name
        );
    } else {
        if a.out.is_some() {
            eprintln!(
                "note: the shards flew scenario {} ({}), not {} ({hash}): statistics.parquet has no LinCov σ \
                 (give the campaign's --scenario)",
                identity.scenario, identity.scenario_hash, s.name
            );
        }
        None
    };
    let stats = analysis::mc::statistics(members.clone(), identity.seed, identity.runs)?;
    Ok(Complete { members, identity, stats, scenario })
}

/// `--shard I/K` (the whole campaign, 0/1, without it).
fn shard(text: Option<&str>) -> Result<(u64, u64)> {
    let Some(text) = text else { return Ok((0, 1)) };
    let parsed = text.split_once('/').and_then(|(a, b)| Some((a.parse::<u64>().ok()?, b.parse::<u64>().ok()?)));
    match parsed {
        Some((i, k)) if k > 0 && i < k => Ok((i, k)),
        _ => bail!("--shard {text}: expected I/K with 0 <= I < K"),
    }
}

/// Flies the campaign or its shard, writes the shard and the figures asked for; the statistics
/// of a whole campaign.
fn campaign(a: &McArgs) -> Result<Option<Complete>> {
    let s = load(&a.scenario)?;
    let (runs, seed) = (a.runs.unwrap_or(0), a.seed.unwrap_or(0));
    let (i, k) = shard(a.shard.as_deref())?;
    let sh = analysis::mc::run_shard(&s, seed, runs, i, k, !a.json)?;
    if let Some(dir) = &a.out {
        let p = analysis::mc::write_shard(dir, &sh)?;
        eprintln!("wrote {}", p.display());
    } else if k > 1 {
        bail!("a shard needs --out DIR to write its runs to");
    }
    if let Some(dir) = &a.plots {
        if k != 1 {
            bail!("--plots needs the whole campaign (no --shard)");
        }
        let l = covariance::run(&s, &covariance::Options { sample_every_s: 2.0, ..covariance::Options::default() })?;
        for p in report::plots::svg_and_png(|ext| report::plots::campaign_plots_as(&l, &sh.members, 50, dir, ext))? {
            eprintln!("wrote {}", p.display());
        }
    }
    if k != 1 {
        return Ok(None);
    }
    let stats = analysis::mc::statistics(sh.members.clone(), seed, runs)?;
    Ok(Some(Complete { members: sh.members, identity: sh.identity, stats, scenario: Some(s) }))
}
