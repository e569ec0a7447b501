//! What a LinCov run reports: its records on the output grid and at the events ([`Record`]),
//! the touchdown blocks in the landing frame ([`LandingBlocks`]) and the run ([`LinCov`]).

use anyhow::{Result, bail};
use interfaces::Mat3;
use interfaces::msgs::Phase;
use serde::{Deserialize, Serialize};

/// Key events. Their names in every output are [`Event::name`]'s (their serde form too).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Event {
    /// Powered descent initiation (after shaping).
    Pdi,
    /// Start of the final descent: the reference first below 3 km altitude after PDI (the
    /// inertial-navigation study's middle point, thesis section 7.1).
    #[serde(rename = "final_descent_3km")]
    FinalDescent3Km,
    /// Start of terminal descent.
    TerminalDescent,
    /// Touchdown (contact: the height dispersion shaped out, Eq. 6.9 with the truth's height).
    Touchdown,
}

impl Event {
    /// Every event, in flight order.
    pub const ALL: [Event; 4] = [Event::Pdi, Event::FinalDescent3Km, Event::TerminalDescent, Event::Touchdown];

    /// Its name in every output: `pdi`, `final_descent_3km`, `terminal_descent`, `touchdown`.
    pub fn name(self) -> &'static str {
        match self {
            Event::Pdi => "pdi",
            Event::FinalDescent3Km => "final_descent_3km",
            Event::TerminalDescent => "terminal_descent",
            Event::Touchdown => "touchdown",
        }
    }
}

/// A 3×3 covariance block.
pub type Cov3 = [[f64; 3]; 3];

pub(super) fn to_cov3(m: &Mat3) -> Cov3 {
    let mut c = [[0.0; 3]; 3];
    for (i, row) in c.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m[(i, j)];
        }
    }
    c
}

/// The analysis at one time: covariance blocks of the thesis' performance measures
/// (Eqs. 2.61-2.63) for position, velocity and attitude, and ΔV.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Time \[s\].
    pub t_s: f64,
    /// Reference phase.
    pub phase: Phase,
    /// Event at this record, if any.
    pub event: Option<Event>,
    /// D_true: true position dispersion, LVLH of the reference (downrange, crossrange, up) \[m²\].
    #[serde(rename = "d_true_pos_m2")]
    pub d_true_pos: Cov3,
    /// D_true: true velocity dispersion, LVLH \[m²/s²\].
    #[serde(rename = "d_true_vel_m2_s2")]
    pub d_true_vel: Cov3,
    /// D_true: true attitude dispersion, body \[rad²\].
    #[serde(rename = "d_true_att_rad2")]
    pub d_true_att: Cov3,
    /// D_true of the position relative to the site, LVLH \[m²\].
    #[serde(rename = "d_true_rel_m2")]
    pub d_true_rel: Cov3,
    /// D_nav: estimated position dispersion, LVLH \[m²\].
    #[serde(rename = "d_nav_pos_m2")]
    pub d_nav_pos: Cov3,
    /// D_nav: estimated velocity dispersion, LVLH \[m²/s²\].
    #[serde(rename = "d_nav_vel_m2_s2")]
    pub d_nav_vel: Cov3,
    /// P_true: navigation error (estimate minus truth), position, LVLH \[m²\].
    #[serde(rename = "p_true_pos_m2")]
    pub p_true_pos: Cov3,
    /// P_true: velocity, LVLH.
    #[serde(rename = "p_true_vel_m2_s2")]
    pub p_true_vel: Cov3,
    /// P_true: attitude, body.
    #[serde(rename = "p_true_att_rad2")]
    pub p_true_att: Cov3,
    /// P_true: position relative to the site, LVLH.
    #[serde(rename = "p_true_rel_m2")]
    pub p_true_rel: Cov3,
    /// P̂: the onboard filter's position covariance, LVLH.
    #[serde(rename = "p_hat_pos_m2")]
    pub p_hat_pos: Cov3,
    /// P̂: velocity.
    #[serde(rename = "p_hat_vel_m2_s2")]
    pub p_hat_vel: Cov3,
    /// P̂: attitude.
    #[serde(rename = "p_hat_att_rad2")]
    pub p_hat_att: Cov3,
    /// P̂: position relative to the site.
    #[serde(rename = "p_hat_rel_m2")]
    pub p_hat_rel: Cov3,
    /// Variance of the true ΔV dispersion \[m²/s²\]; at touchdown, at contact (the contact
    /// shaping: each run's ΔV to its own contact time).
    #[serde(rename = "dv_true_var_m2_s2")]
    pub dv_true_var: f64,
    /// Variance of the true ΔV dispersion at the record's reference time, never shaped to
    /// contact (the thesis reads its ΔV dispersion so: along the reference at fixed times); the
    /// same as `dv_true_var` except at touchdown \[m²/s²\].
    #[serde(rename = "dv_true_var_fixed_time_m2_s2")]
    pub dv_true_var_fixed_time: f64,
    /// Variance of the ΔV estimate's error.
    #[serde(rename = "dv_nav_err_var_m2_s2")]
    pub dv_nav_err_var: f64,
    /// Onboard ΔV variance.
    #[serde(rename = "dv_hat_var_m2_s2")]
    pub dv_hat_var: f64,
    /// At touchdown: true position relative to the site and surface-relative velocity in the
    /// landing frame at the site (downrange, crossrange, up), and the relative navigation error
    /// there.
    pub landing_frame: Option<LandingBlocks>,
}

impl Record {
    /// Every 3 × 3 covariance block of the record: D_true, D_nav, P_true and P̂ (position,
    /// velocity, attitude, relative position; D_nav position and velocity), the ΔV variances as a
    /// diagonal one (D_true, navigation error, P̂), and the landing frame's at touchdown.
    pub fn blocks(&self) -> Vec<Cov3> {
        let r = self;
        [
            r.d_true_pos,
            r.d_true_vel,
            r.d_true_att,
            r.d_true_rel,
            r.d_nav_pos,
            r.d_nav_vel,
            r.p_true_pos,
            r.p_true_vel,
            r.p_true_att,
            r.p_true_rel,
            r.p_hat_pos,
            r.p_hat_vel,
            r.p_hat_att,
            r.p_hat_rel,
            [[r.dv_true_var, 0.0, 0.0], [0.0, r.dv_nav_err_var, 0.0], [0.0, 0.0, r.dv_hat_var]],
        ]
        .into_iter()
        .chain(
            r.landing_frame.iter().flat_map(|l| [l.position, l.velocity, l.relative_nav_error, l.velocity_nav_error]),
        )
        .collect()
    }
}

/// Touchdown covariances in the landing frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LandingBlocks {
    /// True position relative to the site \[m²\].
    #[serde(rename = "position_m2")]
    pub position: Cov3,
    /// True surface-relative velocity \[m²/s²\].
    #[serde(rename = "velocity_m2_s2")]
    pub velocity: Cov3,
    /// Relative navigation error \[m²\].
    #[serde(rename = "relative_nav_error_m2")]
    pub relative_nav_error: Cov3,
    /// Velocity navigation error \[m²/s²\].
    #[serde(rename = "velocity_nav_error_m2_s2")]
    pub velocity_nav_error: Cov3,
}

/// A LinCov run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinCov {
    /// Records on the grid and at events, in time order.
    pub records: Vec<Record>,
    /// Reference PDI time \[s\].
    pub t_pdi_s: f64,
    /// 1σ PDI time slip (Eq. 6.5) \[s\]; 0 for the time trigger or without shaping.
    pub pdi_time_sigma_s: f64,
    /// Whether the PDI was shaped.
    pub shaped: bool,
    /// Largest relative difference, over every diagonal element, between the LinCov onboard
    /// covariance P̂ and the covariance the flight software carried on the reference, wherever it
    /// changed (every covariance epoch, measurement update and model reset of the reference);
    /// `None` for a run replayed on a reference recorded with another filter configuration (the
    /// flight software flew that one).
    #[serde(rename = "p_hat_vs_fsw_max_relative_difference")]
    pub p_hat_vs_fsw_max_rel: Option<f64>,
    /// Frames analysed.
    pub frames: u64,
    /// Smallest eigenvalue of C_A (scaled by the states' natural variances) relative to its largest
    /// scaled diagonal element, at the events (NaN if [`Options::min_eigenvalue`] was off).
    ///
    /// [`Options::min_eigenvalue`]: crate::Options::min_eigenvalue
    pub min_rel_eigenvalue: f64,
}

impl LinCov {
    /// The record of `e`.
    pub fn event(&self, e: Event) -> Option<&Record> {
        self.records.iter().find(|r| r.event == Some(e))
    }

    /// Largest relative difference of the 1σ values (diagonals of every block, the landing frame's
    /// at touchdown included, and ΔV) of two runs' records, which must be on the same times with
    /// the same events. A σ below 1e-6 of
    /// its block's largest is round-off and not compared (the height at contact, shaped out to
    /// ~1e-6 m against tens of metres across).
    pub fn max_rel_difference(&self, other: &LinCov) -> Result<f64> {
        if self.records.len() != other.records.len() {
            bail!("the runs have {} and {} records", self.records.len(), other.records.len());
        }
        let blocks = Record::blocks;
        let sd = |c: &Cov3, i: usize| c[i][i].max(0.0).sqrt();
        let mut m = 0.0f64;
        for (ra, rb) in self.records.iter().zip(&other.records) {
            if (ra.t_s, ra.event) != (rb.t_s, rb.event) {
                bail!("records at {} s ({:?}) and {} s ({:?}) do not correspond", ra.t_s, ra.event, rb.t_s, rb.event);
            }
            if ra.landing_frame.is_some() != rb.landing_frame.is_some() {
                bail!("the records at {} s do not both have the landing frame's blocks", ra.t_s);
            }
            for (x, y) in blocks(ra).iter().zip(blocks(rb).iter()) {
                let top = (0..3).map(|i| sd(x, i).max(sd(y, i))).fold(0.0, f64::max);
                for i in 0..3 {
                    let (sx, sy) = (sd(x, i), sd(y, i));
                    if sx.max(sy) > 1e-6 * top {
                        m = m.max((sx - sy).abs() / sx.max(sy));
                    }
                }
            }
        }
        Ok(m)
    }
}
