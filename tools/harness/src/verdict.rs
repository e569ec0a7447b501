//! The verdict of a run: did it touch down, and within the scenario's limits (`[verdict]`)?
//!
//! "Landed" alone only says the vehicle crossed the site's plane; the verdict judges the contact
//! (distance from the site, vertical and horizontal speed, tilt) and the flight software's health
//! over the run (covariance faults, guidance refusals) against stated limits, and names every limit
//! broken. The exit code of `lander run` and `lander sil` says which kinds failed: 8 plus
//! [`NO_TOUCHDOWN`], [`TOUCHDOWN_LIMITS`] and [`HEALTH_LIMITS`] for each kind that did.

use crate::run::RunSummary;
use interfaces::scenario::{PdiTrigger, Scenario};
use serde::{Deserialize, Serialize};

/// Exit-code bit: the run ended without contact (the flight-time limit, a non-finite value, a
/// lost process).
pub const NO_TOUCHDOWN: i32 = 1;
/// Exit-code bit: contact outside a touchdown limit (miss, speed, tilt).
pub const TOUCHDOWN_LIMITS: i32 = 2;
/// Exit-code bit: the flight software's health outside a limit (covariance faults, guidance
/// refusals).
pub const HEALTH_LIMITS: i32 = 4;
/// Base of the verdict exit codes: a failed verdict exits with `VERDICT_EXIT | bits`, 9 to 15
/// (0 passes; 1-3 are the tools' other outcomes).
pub const VERDICT_EXIT: i32 = 8;

/// Which kind of limit a failure broke.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// No contact.
    NoTouchdown,
    /// Contact outside a touchdown limit.
    Touchdown,
    /// Flight-software health outside a limit.
    Health,
}

impl FailureKind {
    /// The exit-code bit of this kind.
    pub fn bit(self) -> i32 {
        match self {
            FailureKind::NoTouchdown => NO_TOUCHDOWN,
            FailureKind::Touchdown => TOUCHDOWN_LIMITS,
            FailureKind::Health => HEALTH_LIMITS,
        }
    }
}

/// The unit suffix of a limit field's name (`verdict.max_miss_m` → `m`).
fn unit_of(limit: &str) -> String {
    ["_m_s", "_m", "_deg", "_s"]
        .iter()
        .find(|u| limit.ends_with(*u))
        .map_or(String::new(), |u| u.trim_start_matches('_').to_owned())
}

/// One limit broken.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    /// Kind.
    pub kind: FailureKind,
    /// The scenario field of the limit (`verdict.max_miss_m`; `time.max_flight_time_s` for a run
    /// that ran out of time).
    pub limit: String,
    /// The run's value, in `unit`.
    pub value: f64,
    /// The limit's value, in `unit`.
    pub allowed: f64,
    /// The unit of both: the limit field's suffix (`m`, `m_s`, `deg`, `s`; empty for a count).
    pub unit: String,
    /// What happened, in words.
    pub text: String,
}

/// The verdict of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// Touched down within every limit.
    pub pass: bool,
    /// The exit code: 0, or [`VERDICT_EXIT`] with the bit of every kind that failed.
    pub exit_code: i32,
    /// Every limit broken, in the order: no touchdown, touchdown, health.
    pub failures: Vec<Failure>,
}

impl Verdict {
    /// The exit code counting only the failure kinds in `bits` (a `--frames` SIL run stopped on
    /// purpose is judged on its health alone).
    pub fn exit_code_of(&self, bits: i32) -> i32 {
        let b = self.failures.iter().fold(0, |b, f| b | f.kind.bit()) & bits;
        if b == 0 { 0 } else { VERDICT_EXIT | b }
    }

    /// One line per failure (none for a pass).
    pub fn text(&self) -> String {
        if self.pass {
            return "verdict: pass (every limit of [verdict] holds)\n".to_owned();
        }
        let mut out = format!("verdict: FAIL (exit code {})\n", self.exit_code);
        for f in &self.failures {
            out.push_str(&format!("  {}: {}\n", f.limit, f.text));
        }
        out
    }
}

/// Judges a run's summary against the scenario's limits.
pub fn judge(s: &Scenario, sum: &RunSummary) -> Verdict {
    let v = &s.verdict;
    let mut failures = Vec::new();
    if sum.landed {
        let mut over = |limit: &str, value: f64, allowed: f64, what: &str, unit: &str| {
            // A NaN value fails: a contact that cannot be measured is not within a limit.
            let within = value.partial_cmp(&allowed).is_some_and(|o| o != std::cmp::Ordering::Greater);
            if !within {
                failures.push(Failure {
                    kind: FailureKind::Touchdown,
                    limit: limit.to_owned(),
                    value,
                    allowed,
                    unit: unit_of(limit),
                    text: format!("{what} {value:.3} {unit}, limit {allowed} {unit}"),
                });
            }
        };
        over("verdict.max_miss_m", sum.touchdown_miss_m, v.max_miss_m, "contact from the site", "m");
        over(
            "verdict.max_vertical_speed_m_s",
            -sum.touchdown_velocity_lf_m_s[2],
            v.max_vertical_speed_m_s,
            "vertical speed at contact",
            "m/s",
        );
        over(
            "verdict.max_horizontal_speed_m_s",
            sum.touchdown_horizontal_speed_m_s,
            v.max_horizontal_speed_m_s,
            "horizontal speed at contact",
            "m/s",
        );
        over("verdict.max_tilt_deg", sum.touchdown_tilt_deg, v.max_tilt_deg, "tilt at contact", "deg");
    } else {
        failures.push(no_touchdown(s, sum));
    }
    let mut health = |limit: &str, value: u32, allowed: u32, what: &str| {
        if value > allowed {
            failures.push(Failure {
                kind: FailureKind::Health,
                limit: limit.to_owned(),
                value: f64::from(value),
                allowed: f64::from(allowed),
                unit: String::new(),
                text: format!("{value} {what}, limit {allowed}"),
            });
        }
    };
    health("verdict.max_covariance_faults", sum.frame_health[2], v.max_covariance_faults, "covariance faults");
    health("verdict.max_guidance_rejects", sum.frame_health[3], v.max_guidance_rejects, "guidance cycles refused");
    let pass = failures.is_empty();
    let exit_code = if pass { 0 } else { VERDICT_EXIT | failures.iter().fold(0, |b, f| b | f.kind.bit()) };
    Verdict { pass, exit_code, failures }
}

/// Why a run did not touch down, naming the real cause.
fn no_touchdown(s: &Scenario, sum: &RunSummary) -> Failure {
    let max_t = s.time.max_flight_time_s;
    let where_ = format!(
        "phase {}, altitude {:.1} m, {:.3} km from the true site",
        sum.end_phase,
        sum.end_altitude_m,
        sum.end_range_m * 1e-3
    );
    let pdi = if sum.pdi_time_s.is_finite() {
        format!("PDI at {:.2} s", sum.pdi_time_s)
    } else {
        match s.pdi.trigger {
            PdiTrigger::Time => format!("PDI never triggered (pdi.time_s = {} s)", s.pdi.time_s),
            _ => format!("PDI never triggered (pdi.range_km = {} km not reached)", s.pdi.range_km),
        }
    };
    let (limit, value, allowed, text) = match sum.end.as_str() {
        "frame_limit" => (
            "time.max_flight_time_s",
            sum.end_time_s,
            max_t,
            format!("no contact within time.max_flight_time_s = {max_t} s; at the end: {where_}; {pdi}"),
        ),
        "non_finite" => (
            "all_finite",
            sum.end_time_s,
            f64::NAN,
            format!("a truth or estimate value became non-finite at t = {:.2} s ({where_}; {pdi})", sum.end_time_s),
        ),
        other => (
            "end",
            sum.end_time_s,
            f64::NAN,
            format!("the run ended without contact ({other}) at t = {:.2} s ({where_}; {pdi})", sum.end_time_s),
        ),
    };
    Failure { kind: FailureKind::NoTouchdown, limit: limit.to_owned(), value, allowed, unit: unit_of(limit), text }
}
