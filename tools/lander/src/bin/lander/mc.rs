//! `lander mc`: a campaign (or a shard of one), or the merge of shards; the statistics, and the
//! comparison with LinCov.

use crate::cli::McArgs;
use crate::commands::{load, out};
use analysis::mc::CampaignStats;
use anyhow::{Result, bail};

/// `lander mc`.
pub fn mc(a: McArgs) -> Result<()> {
    if let Some(t) = a.threads {
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global()?;
    }
    let stats = if a.merge.is_empty() { campaign(&a)? } else { Some(merge(&a)?) };
    let Some(st) = stats else { return Ok(()) };
    if let Some(dir) = &a.out {
        std::fs::write(dir.join("campaign.json"), serde_json::to_string_pretty(&st)?)?;
    }
    let cmp = if a.compare {
        let s = load(&a.scenario)?;
        let l = covariance::run(&s, &covariance::Options::default())?;
        let level = match a.per_row_z {
            Some(z) => analysis::compare::Level::PerRow { z },
            None => analysis::compare::Level::FamilyWise { alpha: a.family_alpha },
        };
        Some(analysis::compare::compare(&l, &st, level, a.allowance))
    } else {
        None
    };
    if a.json {
        match &cmp {
            Some(c) => {
                out(&(serde_json::to_string_pretty(&serde_json::json!({"campaign": st, "comparison": c}))? + "\n"))?
            }
            None => out(&(serde_json::to_string_pretty(&st)? + "\n"))?,
        }
    } else {
        out(&analysis::mc::stats_text(&st))?;
        if let Some(c) = &cmp {
            out(&format!("\n{}", analysis::compare::text(c)))?;
        }
    }
    if cmp.is_some_and(|c| !c.all_agree()) {
        std::process::exit(1);
    }
    Ok(())
}

/// `--merge`: the shards' statistics; with `--compare`, only if the scenario LinCov is run on is
/// the one the shards flew.
fn merge(a: &McArgs) -> Result<CampaignStats> {
    let (members, id) = analysis::mc::read_campaign(&a.merge)?;
    if a.compare {
        let s = load(&a.scenario)?;
        let hash = analysis::mc::scenario_hash(&s);
        if hash != id.scenario_hash {
            bail!(
                "the shards flew scenario {} (canonical hash {}), --scenario gives {} ({hash}): compare against \
                 the campaign's own scenario",
                id.scenario,
                id.scenario_hash,
                s.name
            );
        }
    }
    analysis::mc::statistics(members, id.seed, id.runs)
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
fn campaign(a: &McArgs) -> Result<Option<CampaignStats>> {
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
        for p in report::plots::campaign_plots(&l, &sh.members, 50, dir)? {
            eprintln!("wrote {}", p.display());
        }
    }
    Ok(if k == 1 { Some(analysis::mc::statistics(sh.members, seed, runs)?) } else { None })
}
