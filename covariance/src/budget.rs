//! Error budget (thesis section 2.3, "sensitivity analysis"): the same analysis with one error
//! source group on at a time. The closed loop is linear in the dispersions and the groups are
//! independent, so the groups' variances add up to the full run's exactly: the root-sum-square
//! column checks that.

use crate::engine::{Event, LinCov, Options, Tape};
use crate::sources::{Group, Sources};
use anyhow::Result;
use rayon::prelude::*;
use serde::Serialize;

/// Named values.
pub type Quantities = Vec<(String, f64)>;

/// The quantities a budget (and a trade study) reports, as variances, with their names.
pub fn quantities(l: &LinCov) -> Quantities {
    let mut out = Vec::new();
    let ax = ["downrange", "crossrange", "up"];
    let mut put = |name: String, v: f64| out.push((name, v));
    if let Some(r) = l.event(Event::Pdi) {
        for i in 0..3 {
            put(format!("PDI nav error rel. position {} [m]", ax[i]), r.p_true_rel[i][i]);
        }
        for i in 0..3 {
            put(format!("PDI dispersion rel. position {} [m]", ax[i]), r.d_true_rel[i][i]);
        }
    }
    if let Some(r) = l.event(Event::TerminalDescent) {
        for i in 0..3 {
            put(format!("terminal nav error rel. position {} [m]", ax[i]), r.p_true_rel[i][i]);
        }
    }
    if let Some(lf) = l.event(Event::Touchdown).and_then(|r| r.landing_frame.as_ref()) {
        for i in 0..2 {
            put(format!("touchdown position {} [m]", ax[i]), lf.position[i][i]);
        }
        for (i, a) in ["downrange", "crossrange", "vertical"].iter().enumerate() {
            put(format!("touchdown velocity {a} [m/s]"), lf.velocity[i][i]);
        }
        for i in 0..3 {
            put(format!("touchdown nav error rel. position {} [m]", ax[i]), lf.relative_nav_error[i][i]);
        }
    }
    for (name, var) in crate::trade::dv_dispersions(l) {
        put(name.to_owned(), var);
    }
    out
}

/// One row of the budget: 3σ per quantity.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Group name (or "all", "root-sum-square").
    pub group: String,
    /// 3σ of each quantity.
    pub sigma3: Vec<f64>,
}

/// An error budget. In JSON each row is `{"group": .., "sigma3": {quantity key: 3σ}}` (keys of
/// [`crate::names::key`]) and the mismatch is `rss_mismatch_fraction`.
#[derive(Clone, Debug, PartialEq)]
pub struct Budget {
    /// Quantity names.
    pub quantities: Vec<String>,
    /// One row per group.
    pub groups: Vec<Row>,
    /// Root-sum-square of the groups.
    pub rss: Row,
    /// The full run, every group on.
    pub all: Row,
    /// Largest |RSS / all − 1| over the quantities whose full 3σ is above 1e-6 of its largest.
    pub rss_mismatch: f64,
}

/// A row as JSON: its group and its 3σ keyed by quantity.
struct RowOut<'a>(&'a [String], &'a Row);

/// The 3σ of a row keyed by quantity.
struct Keyed<'a>(&'a [String], &'a [f64]);

impl Serialize for Keyed<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(self.1.len()))?;
        for (q, v) in self.0.iter().zip(self.1) {
            m.serialize_entry(&crate::names::key(q), v)?;
        }
        m.end()
    }
}

impl Serialize for RowOut<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(2))?;
        m.serialize_entry("group", &self.1.group)?;
        m.serialize_entry("sigma3", &Keyed(self.0, &self.1.sigma3))?;
        m.end()
    }
}

impl Serialize for Budget {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let q = &self.quantities;
        let mut m = s.serialize_map(Some(4))?;
        m.serialize_entry("groups", &self.groups.iter().map(|r| RowOut(q, r)).collect::<Vec<_>>())?;
        m.serialize_entry("rss", &RowOut(q, &self.rss))?;
        m.serialize_entry("all", &RowOut(q, &self.all))?;
        m.serialize_entry("rss_mismatch_fraction", &self.rss_mismatch)?;
        m.end()
    }
}

/// Runs the budget: the full analysis and one per group, replayed in parallel on one recording
/// of the reference (its maps carry each kind of process noise apart: [`Numerics::split_noise`](crate::engine::Numerics::split_noise)).
/// Each group's run equals its own [`crate::run`] with only that group on, to round-off.
pub fn budget(s: &interfaces::scenario::Scenario, opts: &Options) -> Result<Budget> {
    budget_with(s, opts, true)
}

/// [`budget`], or with `share` false every group a run of its own (the benchmark's baseline).
pub fn budget_with(s: &interfaces::scenario::Scenario, opts: &Options, share: bool) -> Result<Budget> {
    let tape = if share {
        Some(Tape::record(s, &Options { numerics: opts.numerics.split(), sources: Sources::all(), ..*opts })?)
    } else {
        None
    };
    let mut cases: Vec<Option<Group>> = vec![None];
    cases.extend(Group::ALL.iter().filter(|g| g.fitted(s)).map(|&g| Some(g)));
    let runs: Vec<Result<(Option<Group>, Quantities)>> = cases
        .par_iter()
        .map(|g| {
            let sources = g.map_or_else(Sources::all, Sources::only);
            let l = match &tape {
                Some(t) => t.replay_sources(s, sources),
                None => crate::engine::run(s, &Options { sources, ..*opts }),
            }
            .map_err(|e| e.context(format!("group {}", g.map_or("all", |g| g.name()))))?;
            Ok((*g, quantities(&l)))
        })
        .collect();
    let mut full = None;
    let mut groups = Vec::new();
    for r in runs {
        let (g, q) = r?;
        match g {
            None => full = Some(q),
            Some(g) => groups.push((g, q)),
        }
    }
    let full = full.unwrap_or_default();
    let names: Vec<String> = full.iter().map(|(n, _)| n.clone()).collect();
    let s3 = |v: f64| 3.0 * v.max(0.0).sqrt();
    let mut rss_var = vec![0.0; names.len()];
    let rows: Vec<Row> = groups
        .iter()
        .map(|(g, q)| {
            for (i, (_, v)) in q.iter().enumerate() {
                if let Some(r) = rss_var.get_mut(i) {
                    *r += v;
                }
            }
            Row { group: g.name().to_owned(), sigma3: q.iter().map(|(_, v)| s3(*v)).collect() }
        })
        .collect();
    let all = Row { group: "all".to_owned(), sigma3: full.iter().map(|(_, v)| s3(*v)).collect() };
    let rss = Row { group: "root-sum-square".to_owned(), sigma3: rss_var.iter().map(|v| s3(*v)).collect() };
    let top = all.sigma3.iter().copied().fold(0.0f64, f64::max);
    let rss_mismatch = all
        .sigma3
        .iter()
        .zip(rss.sigma3.iter())
        .filter(|(a, _)| **a > 1e-6 * top)
        .map(|(a, b)| (b / a - 1.0).abs())
        .fold(0.0f64, f64::max);
    Ok(Budget { quantities: names, groups: rows, rss, all, rss_mismatch })
}

/// The budget as a text table (3σ), one line per quantity, one column per group.
pub fn text(b: &Budget) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = write!(out, "{:<44}", "3σ");
    for r in &b.groups {
        let _ = write!(out, " {:>12}", r.group);
    }
    let _ = writeln!(out, " {:>12} {:>12}", "RSS", "all");
    for (i, q) in b.quantities.iter().enumerate() {
        let _ = write!(out, "{q:<44}");
        for r in &b.groups {
            let _ = write!(out, " {:>12.4}", r.sigma3.get(i).copied().unwrap_or(f64::NAN));
        }
        let _ = writeln!(out, " {:>12.4} {:>12.4}", b.rss.sigma3[i], b.all.sigma3[i]);
    }
    let _ = writeln!(
        out,
        "root-sum-square of the groups vs the full run: largest relative difference {:.2e}",
        b.rss_mismatch
    );
    out
}
