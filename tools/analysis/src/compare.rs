//! LinCov against Monte Carlo (`lander mc --compare`): per quantity and event, the LinCov 3σ,
//! the campaign's 3σ, their ratio, the interval that N runs allow for that ratio, and a verdict.
//!
//! Beside them, the filter's consistency ([`ConsistencyRow`]): per NEES block and per aiding
//! sensor's NIS, the actual σ of the errors or innovations over the σ the filter claims, from
//! the runs' own averages (1 for a consistent filter). LinCov models the onboard filter as it
//! is, mismatched or not, so its rows can agree with a campaign whose filter is overconfident;
//! these rows are what finds that filter.
//!
//! The rows are tested together: with m rows each tested at 95 %, a campaign that agrees
//! exactly with LinCov fails at least one row with probability 1 − 0.95^m (88 % for the 41 rows
//! of the baseline). By default every row is therefore tested at the Šidák level that makes the
//! family's false-alarm probability `family_alpha` (5 %): per row 1 − (1 − α)^(1/m), z = 3.23
//! for 41 rows ([`Level::FamilyWise`]; the rows are correlated, so this is conservative).
//! [`Level::PerRow`] tests each row at a given z instead.

#![allow(clippy::needless_range_loop)] // Axis loops index several parallel arrays.

use crate::mc::{CampaignStats, chi2_quantile};
use covariance::{Event, LinCov};
use serde::Serialize;

/// One row of the comparison. In JSON it also carries `key` (the quantity's output key,
/// [`covariance::names::key`]) and `unit`, the unit of both 3σ.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    /// Event ([`Event::name`]).
    pub event: String,
    /// Quantity, as the table labels it (its unit in brackets).
    pub quantity: String,
    /// The quantity's output key.
    pub key: String,
    /// The unit of the 3σ values (`m`, `m_s`, `arcsec`, `s`).
    pub unit: String,
    /// LinCov 3σ, in `unit`.
    pub lincov_3sigma: f64,
    /// Monte Carlo 3σ, in `unit`.
    pub mc_3sigma: f64,
    /// MC σ / LinCov σ.
    pub ratio: f64,
    /// Two-sided interval of that ratio for N runs if LinCov were exact, at the comparison's z.
    #[serde(with = "harness::labels::bounds")]
    pub interval: [f64; 2],
    /// Whether the ratio lies inside the interval widened by the allowance.
    pub agrees: bool,
}

/// The level each row is tested at.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Level {
    /// Every row at the Šidák level that makes the probability of any false disagreement among
    /// all the rows `alpha` (module docs).
    FamilyWise {
        /// Family-wise false-alarm probability.
        alpha: f64,
    },
    /// Every row at standard normal quantile `z` (1.96: 95 % per row).
    PerRow {
        /// Two-sided standard normal quantile.
        z: f64,
    },
}

/// Standard normal CDF.
fn normal_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

/// Two-sided standard normal quantile for a two-sided tail probability `p`: Φ(z) = 1 − p/2
/// (bisection on the CDF to 1e-12; p clamped to [1e-15, 1]).
pub fn two_sided_z(p: f64) -> f64 {
    let target = 1.0 - 0.5 * p.clamp(1e-15, 1.0);
    let (mut lo, mut hi) = (0.0f64, 40.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if normal_cdf(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 {
            break;
        }
    }
    0.5 * (lo + hi)
}

impl Level {
    /// The z each of `rows` rows is tested at.
    pub fn z(self, rows: usize) -> f64 {
        match self {
            Level::PerRow { z } => z,
            Level::FamilyWise { alpha } => {
                let per_row = 1.0 - (1.0 - alpha.clamp(0.0, 1.0)).powf(1.0 / rows.max(1) as f64);
                two_sided_z(per_row)
            }
        }
    }
}

/// The comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    /// Runs.
    pub runs: usize,
    /// How the rows were tested.
    pub level: Level,
    /// Standard normal quantile every row's interval was taken at.
    pub z: f64,
    /// Relative allowance for linearization added to each side of the interval.
    pub allowance: f64,
    /// Rows.
    pub rows: Vec<Row>,
    /// The filter's consistency: its errors' and innovations' actual σ against the σ it claims,
    /// tested in the same family as the rows.
    pub consistency: Vec<ConsistencyRow>,
}

/// One consistency row: a [`crate::mc::Consistency`] statistic as a σ ratio and its interval.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ConsistencyRow {
    /// Statistic (`nees_pos`, ..., `nis_velocimeter`).
    pub statistic: String,
    /// Runs with a value.
    pub runs: usize,
    /// Actual σ over the filter's σ: the square root of the mean variance ratio.
    pub ratio: f64,
    /// Its interval for a consistent filter at the comparison's z: the square roots of
    /// 1 ± z × the standard error.
    #[serde(with = "harness::labels::bounds")]
    pub interval: [f64; 2],
    /// Whether the ratio lies inside the interval widened by the allowance.
    pub agrees: bool,
}

impl Comparison {
    /// Whether every row, and every consistency row, agrees.
    pub fn all_agree(&self) -> bool {
        self.rows.iter().all(|r| r.agrees) && self.consistency.iter().all(|r| r.agrees)
    }
}

/// Two-sided interval of σ̂/σ for `n` samples of a normal variable at standard normal quantile
/// `z` (1.96: 95 %): `sqrt(χ²_{n−1}(q) / (n − 1))`.
pub fn ratio_interval(n: usize, z: f64) -> [f64; 2] {
    let k = (n.max(2) - 1) as f64;
    [(chi2_quantile(k, -z) / k).sqrt(), (chi2_quantile(k, z) / k).sqrt()]
}

/// Compares `l` with campaign statistics `mc`: each row's interval at the z of `level` for the
/// number of rows, widened by `allowance` (relative) on each side.
pub fn compare(l: &LinCov, mc: &CampaignStats, level: Level, allowance: f64) -> Comparison {
    let s3 = |v: f64| 3.0 * v.max(0.0).sqrt();
    // (row without its interval, the sample size its interval is for)
    let mut rows: Vec<(Row, usize)> = Vec::new();
    let mut push = |event: &str, quantity: String, lin3: f64, mc1: f64, n: usize| {
        let (key, unit) = (covariance::names::key(&quantity), covariance::names::unit(&quantity));
        let row = Row {
            event: event.to_owned(),
            quantity,
            key,
            unit,
            lincov_3sigma: lin3,
            mc_3sigma: 3.0 * mc1,
            ratio: 3.0 * mc1 / lin3,
            interval: [f64::NAN; 2],
            agrees: false,
        };
        rows.push((row, n));
    };
    let ax = ["downrange", "crossrange", "up"];
    for (e, k) in [(Event::Pdi, 0usize), (Event::TerminalDescent, 1)] {
        let name = e.name();
        let (Some(r), Some(m)) = (l.event(e), mc.events.get(k)) else { continue };
        for i in 0..3 {
            push(name, format!("nav error position {} [m]", ax[i]), s3(r.p_true_pos[i][i]), m.nav_error_sigma[i], m.n);
        }
        for i in 0..3 {
            push(
                name,
                format!("nav error velocity {} [m/s]", ax[i]),
                s3(r.p_true_vel[i][i]),
                m.nav_error_sigma[3 + i],
                m.n,
            );
        }
        for i in 0..3 {
            push(
                name,
                format!("relative nav error {} [m]", ax[i]),
                s3(r.p_true_rel[i][i]),
                m.relative_nav_error_sigma[i],
                m.n,
            );
        }
        for (i, b) in ["x", "y", "z"].iter().enumerate() {
            let k = 1.0 / interfaces::constants::ARCSEC_RAD;
            push(
                name,
                format!("nav error attitude body {b} [arcsec]"),
                s3(r.p_true_att[i][i]) * k,
                m.nav_error_sigma[6 + i] * k,
                m.n,
            );
        }
    }
    if let (Some(_), Some(m)) = (l.event(Event::Pdi), mc.events.first())
        && l.shaped
    {
        push(Event::Pdi.name(), "PDI time [s]".to_owned(), 3.0 * l.pdi_time_sigma_s, m.t_sigma, m.n);
    }
    let td = &mc.touchdown;
    if let Some(lf) = l.event(Event::Touchdown).and_then(|r| r.landing_frame.as_ref()) {
        for i in 0..2 {
            push(
                Event::Touchdown.name(),
                format!("position {} [m]", ax[i]),
                s3(lf.position[i][i]),
                td.position_sigma[i],
                td.n,
            );
        }
        for (i, a) in ["downrange", "crossrange", "up"].iter().enumerate() {
            push(
                Event::Touchdown.name(),
                format!("velocity {a} [m/s]"),
                s3(lf.velocity[i][i]),
                td.velocity_sigma[i],
                td.n,
            );
        }
        for i in 0..3 {
            push(
                "touchdown",
                format!("relative nav error {} [m]", ax[i]),
                s3(lf.relative_nav_error[i][i]),
                td.relative_nav_error_sigma[i],
                td.n,
            );
        }
    }
    if let Some(r) = l.event(Event::Touchdown) {
        push(Event::Touchdown.name(), "ΔV [m/s]".to_owned(), s3(r.dv_true_var), td.dv_sigma, td.n);
    }
    let z = level.z(rows.len() + mc.consistency.len());
    let inside = |ratio: f64, interval: [f64; 2]| {
        ratio.is_finite() && ratio >= interval[0] * (1.0 - allowance) && ratio <= interval[1] * (1.0 + allowance)
    };
    let consistency = mc
        .consistency
        .iter()
        .map(|c| {
            let ratio = c.mean_ratio.max(0.0).sqrt();
            let interval = [(1.0 - z * c.standard_error).max(0.0).sqrt(), (1.0 + z * c.standard_error).sqrt()];
            ConsistencyRow {
                statistic: c.statistic.clone(),
                runs: c.runs,
                ratio,
                interval,
                agrees: inside(ratio, interval),
            }
        })
        .collect();
    let rows = rows
        .into_iter()
        .map(|(mut r, n)| {
            r.interval = ratio_interval(n, z);
            r.agrees = inside(r.ratio, r.interval);
            r
        })
        .collect();
    Comparison { runs: mc.runs as usize, level, z, allowance, rows, consistency }
}

/// The comparison as a table.
pub fn text(c: &Comparison) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let how = match c.level {
        Level::FamilyWise { alpha } => format!(
            "{} rows tested together: each at z = {:.2} (Šidák, {:.0} % family-wise false-alarm probability)",
            c.rows.len() + c.consistency.len(),
            c.z,
            100.0 * alpha
        ),
        Level::PerRow { z } => {
            format!("each of {} rows tested alone at z = {z:.2}", c.rows.len() + c.consistency.len())
        }
    };
    let _ = writeln!(
        out,
        "LinCov vs Monte Carlo ({} runs; {how}; the σ ratio's interval widened by {:.0} % for linearization)",
        c.runs,
        100.0 * c.allowance
    );
    let _ = writeln!(
        out,
        "{:<17} {:<36} {:>12} {:>12} {:>7} {:>15}  verdict",
        "event", "quantity", "LinCov 3σ", "MC 3σ", "ratio", "interval"
    );
    for r in &c.rows {
        let _ = writeln!(
            out,
            "{:<17} {:<36} {:>12.4} {:>12.4} {:>7.3} [{:>5.3}, {:>5.3}]  {}",
            r.event,
            r.quantity,
            r.lincov_3sigma,
            r.mc_3sigma,
            r.ratio,
            r.interval[0],
            r.interval[1],
            if r.agrees { "agree" } else { "DISAGREE" }
        );
    }
    let _ = writeln!(
        out,
        "\nthe filter's consistency: actual σ over the σ the filter claims (NEES per run over its grid epochs, NIS per \
         run over its measurements; mean of the runs, interval from their spread)"
    );
    let _ = writeln!(out, "{:<54} {:>5} {:>7} {:>15}  verdict", "statistic", "runs", "ratio", "interval");
    for r in &c.consistency {
        let _ = writeln!(
            out,
            "{:<54} {:>5} {:>7.3} [{:>5.3}, {:>5.3}]  {}",
            r.statistic,
            r.runs,
            r.ratio,
            r.interval[0],
            r.interval[1],
            if r.agrees { "consistent" } else { "INCONSISTENT" }
        );
    }
    let n_ok = c.rows.iter().filter(|r| r.agrees).count() + c.consistency.iter().filter(|r| r.agrees).count();
    let _ = writeln!(out, "{n_ok} of {} rows agree", c.rows.len() + c.consistency.len());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The quantile against known values (Φ⁻¹(0.975) = 1.959964, Φ⁻¹(0.9995) = 3.290527), and
    /// the Šidák level: one row is 95 % alone; 34 rows at 5 % family-wise need z = 3.17.
    #[test]
    fn family_wise_levels() {
        assert!((two_sided_z(0.05) - 1.959_964).abs() < 1e-6);
        assert!((two_sided_z(0.001) - 3.290_527).abs() < 1e-6);
        assert!((Level::FamilyWise { alpha: 0.05 }.z(1) - 1.959_964).abs() < 1e-6);
        let z34 = Level::FamilyWise { alpha: 0.05 }.z(34);
        assert!((z34 - 3.17).abs() < 0.01, "{z34}");
        // The family's false-alarm probability for independent rows is α again.
        let per_row = 2.0 * (1.0 - normal_cdf(z34));
        assert!((1.0 - (1.0 - per_row).powi(34) - 0.05).abs() < 1e-9);
        assert_eq!(Level::PerRow { z: 1.96 }.z(34), 1.96);
    }
}
