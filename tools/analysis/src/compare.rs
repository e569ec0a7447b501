//! LinCov against Monte Carlo (`lander mc --compare`): per quantity and event, the LinCov 3σ,
//! the campaign's 3σ, their ratio, the interval that N runs allow for that ratio, and a verdict.

#![allow(clippy::needless_range_loop)] // Axis loops index several parallel arrays.

use crate::mc::{CampaignStats, chi2_quantile};
use covariance::{Event, LinCov};
use serde::Serialize;

/// One row of the comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    /// Event.
    pub event: String,
    /// Quantity.
    pub quantity: String,
    /// LinCov 3σ.
    pub lincov_3sigma: f64,
    /// Monte Carlo 3σ.
    pub mc_3sigma: f64,
    /// MC σ / LinCov σ.
    pub ratio: f64,
    /// Two-sided 95 % interval of that ratio for N runs if LinCov were exact.
    pub interval: [f64; 2],
    /// Whether the ratio lies inside the interval widened by the allowance.
    pub agrees: bool,
}

/// The comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    /// Runs.
    pub runs: usize,
    /// Standard normal quantile of the intervals.
    pub z: f64,
    /// Relative allowance for linearization added to each side of the interval.
    pub allowance: f64,
    /// Rows.
    pub rows: Vec<Row>,
}

impl Comparison {
    /// Whether every row agrees.
    pub fn all_agree(&self) -> bool {
        self.rows.iter().all(|r| r.agrees)
    }
}

/// Two-sided interval of σ̂/σ for `n` samples of a normal variable at standard normal quantile
/// `z` (1.96: 95 %): `sqrt(χ²_{n−1}(q) / (n − 1))`.
pub fn ratio_interval(n: usize, z: f64) -> [f64; 2] {
    let k = (n.max(2) - 1) as f64;
    [(chi2_quantile(k, -z) / k).sqrt(), (chi2_quantile(k, z) / k).sqrt()]
}

/// Compares `l` with campaign statistics `mc`: each row's interval at standard normal quantile
/// `z`, widened by `allowance` (relative) on each side.
pub fn compare(l: &LinCov, mc: &CampaignStats, z: f64, allowance: f64) -> Comparison {
    let s3 = |v: f64| 3.0 * v.max(0.0).sqrt();
    let mut rows = Vec::new();
    let mut push = |event: &str, quantity: String, lin3: f64, mc1: f64, n: usize| {
        let ci = ratio_interval(n, z);
        let ratio = 3.0 * mc1 / lin3;
        let agrees = ratio.is_finite() && ratio >= ci[0] * (1.0 - allowance) && ratio <= ci[1] * (1.0 + allowance);
        rows.push(Row {
            event: event.to_owned(),
            quantity,
            lincov_3sigma: lin3,
            mc_3sigma: 3.0 * mc1,
            ratio,
            interval: ci,
            agrees,
        });
    };
    let ax = ["downrange", "crossrange", "altitude"];
    let events = [(Event::Pdi, 0usize, "PDI"), (Event::TerminalDescent, 1, "terminal descent")];
    for (e, k, name) in events {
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
        push("PDI", "PDI time [s]".to_owned(), 3.0 * l.pdi_time_sigma_s, m.t_sigma, m.n);
    }
    let td = &mc.touchdown;
    if let Some(lf) = l.event(Event::Touchdown).and_then(|r| r.landing_frame.as_ref()) {
        for i in 0..2 {
            push("touchdown", format!("position {} [m]", ax[i]), s3(lf.position[i][i]), td.position_sigma[i], td.n);
        }
        for (i, a) in ["downrange", "crossrange", "vertical"].iter().enumerate() {
            push("touchdown", format!("velocity {a} [m/s]"), s3(lf.velocity[i][i]), td.velocity_sigma[i], td.n);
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
        push("touchdown", "ΔV [m/s]".to_owned(), s3(r.dv_true_var), td.dv_sigma, td.n);
    }
    Comparison { runs: mc.runs as usize, z, allowance, rows }
}

/// The comparison as a table.
pub fn text(c: &Comparison) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "LinCov vs Monte Carlo ({} runs; interval of the σ ratio at z = {:.2}, widened by {:.0} % for linearization)",
        c.runs,
        c.z,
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
    let n_ok = c.rows.iter().filter(|r| r.agrees).count();
    let _ = writeln!(out, "{n_ok} of {} rows agree", c.rows.len());
    out
}
