//! The live envelope check: each frame, the true navigation error (truth minus estimate) per axis
//! against the filter's own 3σ and, when one is given, against a LinCov 3σ envelope.
//!
//! Axes ("local frame"): position and velocity errors in the LVLH frame of the true state
//! (`interfaces::conventions::lvlh_to_mci`: x downrange, y crossrange, z up), attitude error in
//! body axes (the body-side small-angle error of Eq. 3.28, the filter's attitude error state).
//! These are the axes of the Monte Carlo statistics in `mc`, so LinCov, Monte Carlo and SIL speak
//! of the same numbers.
//!
//! Verdict: an envelope passes when on every one of the nine axes at least
//! [`INSIDE_FRACTION_MIN`] of the checked frames lie inside it. For a consistent Gaussian error
//! 99.73 % of frames lie inside 3σ on average, but the frames of one run are strongly correlated
//! (errors drift over tens to thousands of seconds), so one run's fraction scatters far more than
//! 195 000 independent draws would; a single 2-minute excursion in a 65-minute run already costs
//! 3 %. 95 % tolerates such an excursion per axis, while an error that is consistently 1.5× the
//! claimed σ leaves 4.6 % of frames outside (marginal) and 2× leaves 13 % (fails).

use anyhow::{Context, Result, bail};
use harness::run::FrameTruth;
use interfaces::conventions::{attitude_error_body, from_thesis, lvlh_to_mci};
use interfaces::msgs::Telemetry;
use interfaces::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

/// Smallest fraction of frames inside an envelope, on every axis, for the envelope to pass.
pub const INSIDE_FRACTION_MIN: f64 = 0.95;

/// Axis names, in the order of every 9-array here.
pub const AXES: [&str; 9] = [
    "pos_downrange",
    "pos_crossrange",
    "pos_up",
    "vel_downrange",
    "vel_crossrange",
    "vel_up",
    "att_x",
    "att_y",
    "att_z",
];

/// A 3σ envelope of the true navigation error on a time grid: what LinCov predicts for a scenario.
///
/// Times are flight time since the scenario epoch \[s\], strictly increasing; each row gives the
/// 3σ of the error per axis (see the module doc): position \[m\] and velocity \[m/s\] in LVLH,
/// attitude \[rad\] in body axes. Between grid times the envelope is interpolated linearly;
/// outside the grid it is not defined and those frames are not counted against it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// Where the envelope comes from (e.g. "lincov baseline"), for reports.
    pub source: String,
    /// Grid times \[s since epoch\].
    pub t_s: Vec<f64>,
    /// 3σ of the position error, LVLH \[m\].
    pub pos_3sigma_lvlh_m: Vec<[f64; 3]>,
    /// 3σ of the velocity error, LVLH \[m/s\].
    pub vel_3sigma_lvlh_m_s: Vec<[f64; 3]>,
    /// 3σ of the attitude error, body \[rad\].
    pub att_3sigma_body_rad: Vec<[f64; 3]>,
}

impl Envelope {
    /// Checks the envelope: equal lengths, at least two times, strictly increasing finite times,
    /// finite non-negative bounds.
    pub fn validate(&self) -> Result<()> {
        let n = self.t_s.len();
        if n < 2 {
            bail!("envelope `{}`: needs at least two grid times, has {n}", self.source);
        }
        for (name, len) in [
            ("pos_3sigma_lvlh_m", self.pos_3sigma_lvlh_m.len()),
            ("vel_3sigma_lvlh_m_s", self.vel_3sigma_lvlh_m_s.len()),
            ("att_3sigma_body_rad", self.att_3sigma_body_rad.len()),
        ] {
            if len != n {
                bail!("envelope `{}`: {name} has {len} rows for {n} grid times", self.source);
            }
        }
        for (i, w) in self.t_s.windows(2).enumerate() {
            if !(w[0].is_finite() && w[1].is_finite() && w[1] > w[0]) {
                bail!("envelope `{}`: t_s[{}] = {} is not finite and after {}", self.source, i + 1, w[1], w[0]);
            }
        }
        for i in 0..n {
            let row = self.row(i);
            if let Some(j) = row.iter().position(|b| !(b.is_finite() && *b >= 0.0)) {
                bail!(
                    "envelope `{}`: {} at t = {} s is {} (must be finite and >= 0)",
                    self.source,
                    AXES[j],
                    self.t_s[i],
                    row[j]
                );
            }
        }
        Ok(())
    }

    fn row(&self, i: usize) -> [f64; 9] {
        let (p, v, a) = (self.pos_3sigma_lvlh_m[i], self.vel_3sigma_lvlh_m_s[i], self.att_3sigma_body_rad[i]);
        [p[0], p[1], p[2], v[0], v[1], v[2], a[0], a[1], a[2]]
    }

    /// The 3σ bounds at `t_s`, interpolated; `None` outside the grid.
    pub fn at(&self, t_s: f64) -> Option<[f64; 9]> {
        let n = self.t_s.len();
        if n < 2 || !(t_s >= self.t_s[0] && t_s <= self.t_s[n - 1]) {
            return None;
        }
        let j = self.t_s.partition_point(|&t| t <= t_s).clamp(1, n - 1);
        let (t0, t1) = (self.t_s[j - 1], self.t_s[j]);
        let f = (t_s - t0) / (t1 - t0);
        let (a, b) = (self.row(j - 1), self.row(j));
        let mut out = [0.0; 9];
        for (o, (x, y)) in out.iter_mut().zip(a.iter().zip(b.iter())) {
            *o = x + (y - x) * f;
        }
        Some(out)
    }

    /// The envelope of a LinCov run: 3σ of the true navigation error (P_true, Eq. 2.63) per
    /// axis at every record (position and velocity in LVLH, attitude in body axes). Records at
    /// the same time (an event on a grid time) keep the later one.
    pub fn from_lincov(l: &covariance::LinCov, source: &str) -> Envelope {
        let mut e = Envelope {
            source: source.to_owned(),
            t_s: Vec::new(),
            pos_3sigma_lvlh_m: Vec::new(),
            vel_3sigma_lvlh_m_s: Vec::new(),
            att_3sigma_body_rad: Vec::new(),
        };
        let s3 = |c: &covariance::engine::Cov3| [0, 1, 2].map(|i| 3.0 * c[i][i].max(0.0).sqrt());
        for r in &l.records {
            if e.t_s.last().is_some_and(|&t| r.t_s <= t) {
                e.t_s.pop();
                e.pos_3sigma_lvlh_m.pop();
                e.vel_3sigma_lvlh_m_s.pop();
                e.att_3sigma_body_rad.pop();
            }
            e.t_s.push(r.t_s);
            e.pos_3sigma_lvlh_m.push(s3(&r.p_true_pos));
            e.vel_3sigma_lvlh_m_s.push(s3(&r.p_true_vel));
            e.att_3sigma_body_rad.push(s3(&r.p_true_att));
        }
        e
    }

    /// Reads an envelope from a JSON file and validates it.
    pub fn load(path: &std::path::Path) -> Result<Envelope> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let e: Envelope = serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        e.validate().with_context(|| format!("in {}", path.display()))?;
        Ok(e)
    }
}

/// One frame's navigation error and the filter's 3σ, per axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameError {
    /// Time \[s\].
    pub t_s: f64,
    /// Truth minus estimate (see the module doc for axes and units: m, m/s, rad).
    pub error: [f64; 9],
    /// The filter's own 3σ on the same axes.
    pub filter_3sigma: [f64; 9],
}

/// MCI → LVLH of the truth.
fn lvlh(truth: &FrameTruth) -> Mat3 {
    lvlh_to_mci(&truth.x.r_mci, &truth.x.v_mci).transpose()
}

/// The navigation error of one frame and the filter's 3σ, from the truth and the telemetry.
pub fn frame_error(truth: &FrameTruth, tel: &Telemetry) -> FrameError {
    let l = lvlh(truth);
    let dr = l * (truth.x.r_mci - Vec3::from(tel.nav.r_mci_m));
    let dv = l * (truth.x.v_mci - Vec3::from(tel.nav.v_mci_m_s));
    // attitude_error_body(q_est, q_true) is estimate relative to truth; truth minus estimate is
    // its negative.
    let da = -attitude_error_body(&from_thesis(tel.nav.q_body_to_mci), &truth.x.q_body_to_mci);
    let c = &tel.cov_pos_vel_att;
    let block = |first: usize| Mat3::from_fn(|i, j| c[first + i][first + j]);
    let sig = |p: Mat3, rot: &Mat3| {
        let s = rot * p * rot.transpose();
        [3.0 * s[(0, 0)].max(0.0).sqrt(), 3.0 * s[(1, 1)].max(0.0).sqrt(), 3.0 * s[(2, 2)].max(0.0).sqrt()]
    };
    let (sp, sv, sa) = (sig(block(0), &l), sig(block(3), &l), sig(block(6), &Mat3::identity()));
    FrameError {
        t_s: truth.time.as_secs_f64(),
        error: [dr.x, dr.y, dr.z, dv.x, dv.y, dv.z, da.x, da.y, da.z],
        filter_3sigma: [sp[0], sp[1], sp[2], sv[0], sv[1], sv[2], sa[0], sa[1], sa[2]],
    }
}

/// Counts of one envelope.
#[derive(Clone, Debug, PartialEq, Default)]
struct Tally {
    checked: u64,
    inside: [u64; 9],
    outside_now: [bool; 9],
    excursions: [u64; 9],
}

impl Tally {
    /// Counts one frame; returns the axes that just left the envelope.
    fn count(&mut self, error: &[f64; 9], bound: &[f64; 9]) -> [bool; 9] {
        self.checked += 1;
        let mut left = [false; 9];
        for i in 0..9 {
            let inside = error[i].abs() <= bound[i];
            if inside {
                self.inside[i] += 1;
            } else if !self.outside_now[i] {
                self.excursions[i] += 1;
                left[i] = true;
            }
            self.outside_now[i] = !inside;
        }
        left
    }

    fn summary(&self, name: &str) -> EnvelopeSummary {
        let fraction = self.inside.map(|n| if self.checked == 0 { f64::NAN } else { n as f64 / self.checked as f64 });
        let min = fraction.iter().copied().fold(f64::INFINITY, f64::min);
        EnvelopeSummary {
            envelope: name.to_owned(),
            frames_checked: self.checked,
            fraction_inside: fraction,
            excursions: self.excursions,
            min_fraction_inside: min,
            pass: self.checked > 0 && min >= INSIDE_FRACTION_MIN,
        }
    }
}

/// One envelope's result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvelopeSummary {
    /// "filter" or the LinCov envelope's source.
    pub envelope: String,
    /// Frames checked against it.
    pub frames_checked: u64,
    /// Fraction of the checked frames inside, per axis ([`AXES`] order).
    #[serde(with = "harness::labels::axes9")]
    pub fraction_inside: [f64; 9],
    /// Times each axis left the envelope.
    #[serde(with = "harness::labels::axes9_counts")]
    pub excursions: [u64; 9],
    /// The smallest of `fraction_inside`.
    pub min_fraction_inside: f64,
    /// Every axis at least [`INSIDE_FRACTION_MIN`] inside.
    pub pass: bool,
}

/// The check's result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckSummary {
    /// The threshold used.
    pub inside_fraction_min: f64,
    /// Against the filter's own 3σ.
    pub filter: EnvelopeSummary,
    /// Against the LinCov envelope, when one was given.
    pub lincov: Option<EnvelopeSummary>,
    /// Frames outside the LinCov grid (not counted against it).
    pub lincov_frames_off_grid: u64,
    /// Every envelope given passed.
    pub pass: bool,
}

/// A frame where an axis left an envelope.
#[derive(Clone, Debug, PartialEq)]
pub struct Violation {
    /// Time \[s\].
    pub t_s: f64,
    /// "filter" or "lincov".
    pub envelope: &'static str,
    /// Axis index ([`AXES`]).
    pub axis: usize,
    /// The error.
    pub error: f64,
    /// The 3σ bound it exceeded.
    pub bound: f64,
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let unit = ["m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad"][self.axis];
        write!(
            f,
            "t = {:.2} s: {} error {:.4e} {unit} outside the {} 3-sigma {:.4e} {unit}",
            self.t_s, AXES[self.axis], self.error, self.envelope, self.bound
        )
    }
}

/// The running check.
#[derive(Clone, Debug)]
pub struct EnvelopeCheck {
    lincov: Option<Envelope>,
    filter: Tally,
    lincov_tally: Tally,
    off_grid: u64,
}

impl EnvelopeCheck {
    /// A check against the filter's 3σ and, if given, a LinCov envelope.
    pub fn new(lincov: Option<Envelope>) -> EnvelopeCheck {
        EnvelopeCheck { lincov, filter: Tally::default(), lincov_tally: Tally::default(), off_grid: 0 }
    }

    /// The LinCov envelope, if any.
    pub fn lincov(&self) -> Option<&Envelope> {
        self.lincov.as_ref()
    }

    /// Checks one frame; returns the frame's error and the axes that just left an envelope.
    pub fn frame(&mut self, truth: &FrameTruth, tel: &Telemetry) -> (FrameError, Vec<Violation>) {
        let e = frame_error(truth, tel);
        let mut out = Vec::new();
        let left = self.filter.count(&e.error, &e.filter_3sigma);
        for (axis, _) in left.iter().enumerate().filter(|(_, l)| **l) {
            out.push(Violation {
                t_s: e.t_s,
                envelope: "filter",
                axis,
                error: e.error[axis],
                bound: e.filter_3sigma[axis],
            });
        }
        if let Some(env) = &self.lincov {
            match env.at(e.t_s) {
                Some(bound) => {
                    let left = self.lincov_tally.count(&e.error, &bound);
                    for (axis, _) in left.iter().enumerate().filter(|(_, l)| **l) {
                        out.push(Violation {
                            t_s: e.t_s,
                            envelope: "lincov",
                            axis,
                            error: e.error[axis],
                            bound: bound[axis],
                        });
                    }
                }
                None => self.off_grid += 1,
            }
        }
        (e, out)
    }

    /// The summary so far.
    pub fn summary(&self) -> CheckSummary {
        let filter = self.filter.summary("filter");
        let lincov = self.lincov.as_ref().map(|e| self.lincov_tally.summary(&e.source));
        let pass = filter.pass && lincov.as_ref().is_none_or(|l| l.pass);
        CheckSummary {
            inside_fraction_min: INSIDE_FRACTION_MIN,
            filter,
            lincov,
            lincov_frames_off_grid: self.off_grid,
            pass,
        }
    }
}

/// Text of a check summary.
pub fn summary_text(c: &CheckSummary) -> String {
    let mut out = String::new();
    let mut one = |s: &EnvelopeSummary| {
        out.push_str(&format!(
            "envelope {:<10} {} ({} frames; fraction inside 3-sigma per axis, needed >= {:.2}):\n",
            s.envelope,
            if s.pass { "PASS" } else { "FAIL" },
            s.frames_checked,
            c.inside_fraction_min
        ));
        for (i, a) in AXES.iter().enumerate() {
            out.push_str(&format!("  {:<15} {:>7.4}  ({} excursions)\n", a, s.fraction_inside[i], s.excursions[i]));
        }
    };
    one(&c.filter);
    match &c.lincov {
        Some(l) => one(l),
        None => out.push_str("envelope lincov     not available (no --envelope given)\n"),
    }
    out
}

#[cfg(test)]
mod tests {
    use super::{Envelope, Tally};

    fn envelope(bound: f64) -> Envelope {
        Envelope {
            source: "test".into(),
            t_s: vec![0.0, 10.0, 20.0],
            pos_3sigma_lvlh_m: vec![[bound; 3], [2.0 * bound; 3], [bound; 3]],
            vel_3sigma_lvlh_m_s: vec![[bound; 3]; 3],
            att_3sigma_body_rad: vec![[bound; 3]; 3],
        }
    }

    #[test]
    fn envelope_interpolates_inside_the_grid_only() {
        let e = envelope(1.0);
        e.validate().unwrap();
        assert_eq!(e.at(5.0).unwrap()[0], 1.5);
        assert_eq!(e.at(20.0).unwrap()[2], 1.0);
        assert_eq!(e.at(0.0).unwrap()[4], 1.0);
        assert!(e.at(-0.1).is_none() && e.at(20.1).is_none() && e.at(f64::NAN).is_none());
    }

    #[test]
    fn bad_envelopes_are_refused_naming_the_problem() {
        let mut e = envelope(1.0);
        e.t_s[2] = 5.0;
        assert!(e.validate().unwrap_err().to_string().contains("t_s[2]"));
        let mut e = envelope(1.0);
        e.att_3sigma_body_rad[1][2] = -1.0;
        assert!(e.validate().unwrap_err().to_string().contains("att_z"));
        let mut e = envelope(1.0);
        e.vel_3sigma_lvlh_m_s.pop();
        assert!(e.validate().unwrap_err().to_string().contains("vel_3sigma_lvlh_m_s has 2 rows"));
    }

    #[test]
    fn tally_counts_fractions_excursions_and_the_verdict() {
        let mut t = Tally::default();
        let bound = [1.0; 9];
        // 96 frames inside, then 4 outside on axis 0 in one excursion: 96 % inside passes.
        for i in 0..100 {
            let mut e = [0.5; 9];
            if i >= 96 {
                e[0] = -1.5;
            }
            let left = t.count(&e, &bound);
            assert_eq!(left[0], i == 96);
        }
        let s = t.summary("filter");
        assert_eq!(s.fraction_inside[0], 0.96);
        assert_eq!(s.excursions[0], 1);
        assert!(s.pass);
        // Two more outside: 96/102 = 94.1 % < 95 % fails.
        t.count(&[2.0; 9], &bound);
        t.count(&[2.0; 9], &bound);
        let s = t.summary("filter");
        assert!(!s.pass, "{s:?}");
        assert_eq!(s.excursions[1], 1);
    }
}
