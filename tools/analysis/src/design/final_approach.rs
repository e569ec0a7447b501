//! The final-approach design of the thesis' section 7.2 (Tables 7.4, 7.5): a scenario that starts
//! on the final approach, at slant range R₀ from the site, on a straight line of flight-path angle
//! γ flown at a constant thrust acceleration a (in lunar g), and ends with a vertical terminal
//! descent; flown by the flight software's own guidance.
//!
//! # The trajectory
//!
//! In the landing frame (x downrange, y crossrange, z up; relative to the rotating surface) the
//! vehicle flies a straight line of unit direction `u = (cos γ, 0, −sin γ)` toward the hover gate
//! `H = (0, 0, h_gate)` directly above the site ([`HOVER_GATE_HEIGHT_M`]), decelerating at the
//! constant rate k that makes the thrust magnitude a·g along the whole line: with gravity g down,
//! the thrust is `−k u + g ẑ`, and `|−k u + g ẑ| = a g` gives
//! `k = g (−sin γ + √(sin²γ + a² − 1))` (so a > 1: the vehicle must at least hover). It arrives at
//! H at rest. The start is `P₀ = H − s₀ u` with `s₀ = −h sin γ + √(h² sin²γ + R₀² − h²)`, the line
//! length that puts P₀ at slant range R₀ from the site; the start velocity is `√(2 k s₀) u`, the
//! line takes `T = √(2 s₀ / k)`. g is GM/R² at the site's radius; over a final approach gravity
//! changes by at most 2·(2 km)/R ≈ 0.2 % in magnitude and 2 km/R ≈ 1.2 mrad in direction, and the
//! Moon's rotation adds Coriolis accelerations 2ω|v| below 1e-4 m/s²: the design neglects them, and
//! the guidance (which works in inertial space toward the inertial image of the hover gate, as
//! every target does, `fsw::guidance::target_mci`) flies them out; the tests bound what is left.
//!
//! # The phases
//!
//! A constant-deceleration line with consistent initial conditions *is* the linear acceleration
//! profile (Eq. 2.10) with c₁ = 0: from any point of the line, the linear law toward H at rest at
//! T commands the line's own acceleration. So the whole line is flown by the `linear` law toward
//! H at T. The phase machinery stays as it is:
//!
//! * PDI by time at t = 0 (the first frame fires it; validation allows `pdi.time_s = 0`);
//! * braking and pitch-up of 1 s each ([`SHORT_PHASE_S`], the shortest phase validation allows),
//!   both flying the same linear law toward the same H at the same absolute time T. CHOICE:
//!   zero-length phases would be skipped by the sequencer, but the PDI event of the reference, the
//!   Monte Carlo statistics and LinCov's shaping at PDI find PDI as the first braking frame, so
//!   the braking phase must have at least one frame; the same line flown under three names costs
//!   nothing;
//! * the approach, the rest of the line, ending [`approach_lead_s`] before T (Apollo practice:
//!   the target lies beyond the switch; the fine-count floor `guidance.tgo_min_s` is set to
//!   [`TGO_MIN_S`], below the lead, so that it is never reached inside the phase);
//! * the terminal descent of the base scenario (`[guidance.terminal]`: chapter 7's 1 m/s) from
//!   about the hover gate to contact.
//!
//! The initial attitude points the engine axis along the line's thrust at t = 0, `−k u + g ẑ`
//! (`[start] engine_axis_lf`), so the approach starts without a steering transient.
//!
//! # Navigation (Tables 7.4, 7.5)
//!
//! The base's sensors and environment (chapter 7: Tables 7.1-7.2), TRN off, the initial errors of
//! Table 7.4 as 1σ (its values are 3σ): position 30 m downrange and crossrange, 10 m altitude;
//! velocity a third of the spec's 3σ per axis; no correlation; map tie 33.333 m horizontal,
//! 3.333 m vertical. The velocimeter of Table 7.5 ([`Velocimeter`]), with no scale-factor error
//! (Table 7.5 gives none), its specification's or a 30 m cut-off altitude ([`Cutoff`]); its
//! window reaches up to [`VELOCIMETER_MAX_ALTITUDE_M`] (chapter 7's altimeter, 10 m to 20 km,
//! covers every start). The HDA imager of Table 7.4 ([`table_7_4_hda`]) scans once at the start
//! (case 1) or every 10 s inside a slant-range window (case 2) ([`HdaScans`]); after its last
//! scan the filter has the IMU, the altimeter and the velocimeter (and the star tracker, nominal
//! in Table 7.1). The verdict's miss limit is [`VERDICT_MAX_MISS_M`].

use anyhow::{Result, bail};
use interfaces::constants::{MU_MOON_M3_S2, R_MOON_M};
use interfaces::scenario::{GuidanceLaw, HdaConfig, Markov, PdiTrigger, Scenario, StartConfig};

/// Height of the hover gate above the site, the end of the line \[m\]. CHOICE: 30 m, the end of
/// the section 8.1 approach (about 30 m above the site, then 30 s of terminal descent at 1 m/s)
/// and the 30 m velocimeter cut-off of Table 7.4: with that cut-off, the terminal descent is flown
/// on inertial navigation and the altimeter.
pub const HOVER_GATE_HEIGHT_M: f64 = 30.0;

/// Duration of the braking and pitch-up phases, flown on the same line as the approach \[s\].
pub const SHORT_PHASE_S: f64 = 1.0;

/// The shortest time before the line reaches the hover gate at which the approach ends \[s\].
/// With 0.5 s the navigation filter's late corrections on the shortest approaches (R₀ = 100 m,
/// T ≈ 8.5 s: the altimeter's first updates fall in the last seconds) were commanded as thrust
/// spikes that tumbled the vehicle in dispersed runs (`lander run`, seeds 1, 3 and 6 of the
/// γ = 15°, a = 2 g, R₀ = 100 m case).
pub const APPROACH_LEAD_MIN_S: f64 = 1.0;

/// How long before the line reaches the hover gate the approach ends, on a scenario whose steering
/// law has the natural frequency ωn = 2π / `control.attitude_period_s` \[s\]: `√6 / ωn`, at least
/// [`APPROACH_LEAD_MIN_S`] (3.90 s for Table 8.3's 10 s period).
///
/// CHOICE, and why: the linear law's position gain grows as 6/t_go² (velocity 4/t_go); the
/// thrust direction it commands is followed by the steering law, a second-order loop of gain
/// K_θ = ωn². Past the point where 6/t_go² exceeds ωn² the guidance asks for corrections faster
/// than the attitude can turn the thrust, and the loop of the two amplifies errors instead of
/// removing them. The approach therefore hands over to the terminal descent where the two are
/// equal. With the 1 s lead of an earlier design (6 s⁻² against 0.39 s⁻²) LinCov of γ = 90°,
/// 2 g, R₀ = 100 m, with its position and map-tie errors at a tenth, put the attitude dispersion at 6 rad 3σ at the
/// switch and the touchdown at 16 m 3σ, and a perturbed nonlinear flight confirmed the
/// amplification (1 mm of position grew to 18 mm by 15 s); the Monte Carlo runs, whose tilt
/// cannot exceed 90°, stayed at 2 m. The vehicle then switches k·t_lead short of rest, ½k·t_lead²
/// from the gate, which the terminal law flies out.
pub fn approach_lead_s(s: &Scenario) -> f64 {
    let wn = 2.0 * std::f64::consts::PI / s.control.attitude_period_s;
    round_to((6.0f64.sqrt() / wn).max(APPROACH_LEAD_MIN_S), 3)
}

/// The fine-count floor on time-to-go in a designed final approach \[s\]: below the lead, so that
/// the approach ends before the floor is reached (validation: target time ≥ duration + floor).
pub const TGO_MIN_S: f64 = 0.5;

/// Highest operating altitude of the velocimeter in a designed final approach \[m\]. CHOICE:
/// Table 7.5 gives none; chapter 7's (the baseline's) 2 km would leave out the first seconds of a
/// 2 km start at γ = 90°; 5 km covers every start the design allows ([`SLANT_RANGE_M`]).
pub const VELOCIMETER_MAX_ALTITUDE_M: f64 = 5_000.0;

/// The verdict's miss limit in a designed final approach \[m\]. CHOICE: without a hazard
/// detection fix the touchdown miss is the initial site-relative knowledge of Table 7.4, 30 m of
/// vehicle position and 33.3 m of map tie per horizontal axis (1σ), about 45 m per axis; a
/// nominal run misses by more than 250 m with probability exp(−250²/(2·45²)) ≈ 2e-7, a guidance or
/// navigation failure by far more. (Chapter 7's 100 m would fail one nominal run in twelve.)
pub const VERDICT_MAX_MISS_M: f64 = 250.0;

/// Allowed flight-path angles \[deg\]: the thesis' 15-90°, extended down to 5°.
pub const FLIGHT_PATH_ANGLE_DEG: (f64, f64) = (5.0, 90.0);
/// Allowed thrust accelerations \[lunar g\]: above hover (the thesis' 1.05-2.0, extended to 3).
pub const THRUST_ACCEL_G: (f64, f64) = (1.01, 3.0);
/// Allowed initial slant ranges \[m\]: the thesis' 100 m-2 km, extended to 5 km.
pub const SLANT_RANGE_M: (f64, f64) = (100.0, 5_000.0);
/// Allowed initial velocity errors (3σ per axis) \[m/s\].
pub const INITIAL_VELOCITY_3SIGMA_M_S: (f64, f64) = (0.0, 10.0);

/// The velocimeter of Table 7.5.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Velocimeter {
    /// JPL TDS Doppler radar: bias 0.001 m/s (τ = 100 s), noise 0.06 m/s, misalignment 50 arcsec,
    /// down to 5 m.
    Radar,
    /// LaRC Doppler lidar: bias 0.017 m/s (τ = 100 s), noise 0.017 m/s, misalignment 50 arcsec,
    /// down to 2 m.
    Lidar,
}

impl Velocimeter {
    /// Table 7.5: (bias 1σ \[mm/s\], noise 1σ \[mm/s\], misalignment \[arcsec\], minimum altitude \[m\]).
    pub fn table_7_5(self) -> (f64, f64, f64, f64) {
        match self {
            Velocimeter::Radar => (1.0, 60.0, 50.0, 5.0),
            Velocimeter::Lidar => (17.0, 17.0, 50.0, 2.0),
        }
    }

    fn label(self) -> &'static str {
        match self {
            Velocimeter::Radar => "radar",
            Velocimeter::Lidar => "lidar",
        }
    }
}

/// The velocimeter cut-off altitude of Table 7.4.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cutoff {
    /// The specification's minimum operating altitude (Table 7.5).
    Specification,
    /// 30 m.
    Thirty,
}

/// The HDA imager's sampling of Table 7.4.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HdaScans {
    /// Case 1: one scan, at the first step (t = 0, at the start's slant range).
    Once,
    /// Case 2: a scan every [`HDA_PERIOD_S`] while the slant range to the site is inside
    /// `[min_m, max_m]` (thesis: [30, 500], [30, 2000], [250, 500], [250, 2000] m).
    Window {
        /// Lowest slant range \[m\].
        min_m: f64,
        /// Highest slant range \[m\].
        max_m: f64,
    },
}

/// Case 2's HDA scan period (Table 7.4: Δt = 10 s) \[s\].
pub const HDA_PERIOD_S: f64 = 10.0;

/// The HDA imager of Table 7.4 (3σ per axis, written as 1σ, rounded to 1e-9 of the unit):
/// scale 300 PPM, alignment 0.5/√3 mrad, bias and noise 1/√6 m; scanning as `scans` says.
/// CHOICE: scale, alignment and bias are random constants over the approach (τ = 1e6 s): the
/// table gives no time constants, and a constant bias is the conservative reading (repeated scans
/// cannot average it down).
pub fn table_7_4_hda(scans: HdaScans) -> HdaConfig {
    let third = |x: f64| round_to(x / 3.0, 9);
    let (min_slant_range_m, max_slant_range_m, max_scans) = match scans {
        // Any slant range: the first sampling epoch, t = 0.
        HdaScans::Once => (0.0, 1e7, 1),
        HdaScans::Window { min_m, max_m } => (min_m, max_m, 0),
    };
    HdaConfig {
        period_s: HDA_PERIOD_S,
        min_slant_range_m,
        max_slant_range_m,
        max_scans,
        scale_ppm: Markov { sigma: third(300.0), tau_s: 1e6 },
        alignment_mrad: Markov { sigma: third(0.5 / 3f64.sqrt()), tau_s: 1e6 },
        bias_m: Markov { sigma: third(1.0 / 6f64.sqrt()), tau_s: 1e6 },
        noise_m: third(1.0 / 6f64.sqrt()),
    }
}

/// One case of the section 7.2 study.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FinalApproachSpec {
    /// Flight-path angle γ below the horizontal (thesis: 15, 30, 45, 60, 75, 90) \[deg\].
    pub flight_path_angle_deg: f64,
    /// Thrust acceleration a (thesis: 1.05, 1.1, 1.2, 1.3, 1.4, 1.5, 2.0) \[lunar g, GM/R²\].
    pub thrust_accel_g: f64,
    /// Initial slant range from the site R₀ (thesis: 2000 ... 100) \[m\].
    pub slant_range_m: f64,
    /// Velocimeter (Table 7.5).
    pub velocimeter: Velocimeter,
    /// Velocimeter cut-off altitude (Table 7.4).
    pub cutoff: Cutoff,
    /// Initial velocity error, 3σ per axis (Table 7.4: 0.3 or 0.6 m/s in case 1, 0.1 in case 2)
    /// \[m/s\].
    pub initial_velocity_3sigma_m_s: f64,
    /// The HDA imager's scans (Table 7.4: once in case 1, in a slant-range window in case 2).
    pub hda: HdaScans,
}

/// The case of the embedded `final-approach` preset: γ = 15°, a = 1.05 g, R₀ = 2000 m, the LaRC
/// lidar with its specification cut-off, 0.3 m/s, one HDA scan at the start (case 1).
pub const PRESET: FinalApproachSpec = FinalApproachSpec {
    flight_path_angle_deg: 15.0,
    thrust_accel_g: 1.05,
    slant_range_m: 2000.0,
    velocimeter: Velocimeter::Lidar,
    cutoff: Cutoff::Specification,
    initial_velocity_3sigma_m_s: 0.3,
    hda: HdaScans::Once,
};

/// Lunar g at the surface, GM/R² \[m/s²\].
pub fn lunar_g() -> f64 {
    MU_MOON_M3_S2 / (R_MOON_M * R_MOON_M)
}

/// The designed line, landing frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Line {
    /// Unit direction of motion, toward the hover gate.
    pub u: [f64; 3],
    /// The hover gate \[m\].
    pub gate: [f64; 3],
    /// Deceleration along the line \[m/s²\].
    pub k_m_s2: f64,
    /// Line length from the start to the gate \[m\].
    pub length_m: f64,
    /// Start position \[m\].
    pub start_m: [f64; 3],
    /// Start velocity over the surface \[m/s\].
    pub start_velocity_m_s: [f64; 3],
    /// Duration from the start to rest at the gate \[s\].
    pub duration_s: f64,
    /// Thrust acceleration along the line, `−k u + g ẑ` \[m/s²\].
    pub thrust_m_s2: [f64; 3],
}

fn check(flag: &str, v: f64, (lo, hi): (f64, f64), unit: &str) -> Result<()> {
    if !(v.is_finite() && v >= lo && v <= hi) {
        bail!("{flag} = {v} is out of range: allowed {lo} ..= {hi} {unit}");
    }
    Ok(())
}

impl FinalApproachSpec {
    /// Checks the spec against its allowed ranges, naming the field.
    pub fn validate(&self) -> Result<()> {
        check("flight_path_angle_deg", self.flight_path_angle_deg, FLIGHT_PATH_ANGLE_DEG, "deg")?;
        check("thrust_accel_g", self.thrust_accel_g, THRUST_ACCEL_G, "lunar g")?;
        check("slant_range_m", self.slant_range_m, SLANT_RANGE_M, "m")?;
        check("initial_velocity_3sigma_m_s", self.initial_velocity_3sigma_m_s, INITIAL_VELOCITY_3SIGMA_M_S, "m/s")?;
        if let HdaScans::Window { min_m, max_m } = self.hda {
            check("hda_min_slant_range_m", min_m, (0.0, SLANT_RANGE_M.1), "m")?;
            check("hda_max_slant_range_m", max_m, (min_m, 1e7), "m (at least the lowest)")?;
        }
        Ok(())
    }

    /// The designed line (see the module docs).
    pub fn line(&self) -> Line {
        let g = lunar_g();
        let gamma = self.flight_path_angle_deg.to_radians();
        let (sg, cg) = (gamma.sin(), gamma.cos());
        let a = self.thrust_accel_g;
        let h = HOVER_GATE_HEIGHT_M;
        let k = g * (-sg + (sg * sg + a * a - 1.0).sqrt());
        let r0 = self.slant_range_m;
        let s0 = -h * sg + (h * h * sg * sg + r0 * r0 - h * h).sqrt();
        let u = [cg, 0.0, -sg];
        let speed = (2.0 * k * s0).sqrt();
        Line {
            u,
            gate: [0.0, 0.0, h],
            k_m_s2: k,
            length_m: s0,
            start_m: [-s0 * cg, 0.0, h + s0 * sg],
            start_velocity_m_s: [speed * cg, 0.0, -speed * sg],
            duration_s: (2.0 * s0 / k).sqrt(),
            thrust_m_s2: [-k * cg, 0.0, g + k * sg],
        }
    }

    /// The scenario's name: the case's parameters.
    pub fn name(&self) -> String {
        let cutoff = match self.cutoff {
            Cutoff::Specification => "spec",
            Cutoff::Thirty => "30m",
        };
        let hda = match self.hda {
            HdaScans::Once => "once".to_owned(),
            HdaScans::Window { min_m, max_m } => format!("{min_m}-{max_m}"),
        };
        let n = format!(
            "final-approach-{}deg-{}g-{}m-{}-{}-{}mps-hda{hda}",
            self.flight_path_angle_deg,
            self.thrust_accel_g,
            self.slant_range_m,
            self.velocimeter.label(),
            cutoff,
            self.initial_velocity_3sigma_m_s
        );
        n.chars().take(64).collect()
    }
}

fn round_to(x: f64, digits: i32) -> f64 {
    let f = 10f64.powi(digits);
    let r = (x * f).round() / f;
    // No negative zero in the file.
    if r == 0.0 { 0.0 } else { r }
}

fn rounded(v: [f64; 3], digits: i32) -> [f64; 3] {
    v.map(|x| round_to(x, digits))
}

/// The final-approach scenario of `spec` on `base` (meant to be chapter 7's: its sensors,
/// environment, site, vehicle, terminal descent and verdict), as described in the [module docs](self).
pub fn final_approach(base: &Scenario, spec: &FinalApproachSpec) -> Result<Scenario> {
    spec.validate()?;
    let line = spec.line();
    let mut s = base.clone();
    s.name.clear();
    if s.name.push_str(&spec.name()).is_err() {
        bail!("the scenario name {} is longer than 64 bytes", spec.name());
    }

    // Start, trigger, phases. Times are rounded to the millisecond, the state to the mm and µm/s
    // (what the file carries): the guidance flies the rounding out.
    let t_gate = round_to(line.duration_s, 3);
    let lead_s = approach_lead_s(base);
    let approach_s = round_to(t_gate - 2.0 * SHORT_PHASE_S - lead_s, 3);
    if approach_s < 1.0 {
        bail!(
            "the line takes {t_gate} s, too short for the phases (at least {} s)",
            2.0 * SHORT_PHASE_S + lead_s + 1.0
        );
    }
    let t = line.thrust_m_s2;
    let tn = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
    s.start = Some(StartConfig {
        position_lf_m: rounded(line.start_m, 3),
        velocity_lf_m_s: rounded(line.start_velocity_m_s, 6),
        engine_axis_lf: rounded(t.map(|x| x / tn), 9),
    });
    s.pdi.trigger = PdiTrigger::Time;
    s.pdi.time_s = 0.0;
    let terminal_s = 3.0 * HOVER_GATE_HEIGHT_M / s.guidance.terminal.descent_rate_m_s;
    s.time.max_flight_time_s = (t_gate + terminal_s + 60.0).ceil();
    let g = &mut s.guidance;
    g.tgo_min_s = TGO_MIN_S;
    for (phase, start_s, duration_s) in [
        (&mut g.braking, 0.0, SHORT_PHASE_S),
        (&mut g.pitch_up, SHORT_PHASE_S, SHORT_PHASE_S),
        (&mut g.approach, 2.0 * SHORT_PHASE_S, approach_s),
    ] {
        phase.law = GuidanceLaw::Linear;
        phase.reference_law = GuidanceLaw::Linear;
        phase.duration_s = duration_s;
        phase.target_time_s = round_to(t_gate - start_s, 3);
        phase.target_position_lf_m = line.gate;
        phase.target_velocity_lf_m_s = [0.0; 3];
        phase.target_acceleration_lf_m_s2 = [0.0; 3];
    }

    // Navigation: Tables 7.4 (3σ, written as 1σ) and 7.5; TRN off.
    let ic = &mut s.initial_conditions;
    ic.site_horizontal_m = round_to(100.0 / 3.0, 3);
    ic.site_vertical_m = round_to(10.0 / 3.0, 3);
    let d = &mut ic.dsn;
    d.quality.clear();
    let _ = d.quality.push_str("table 7.4");
    d.downrange_m = 30.0;
    d.crossrange_m = 30.0;
    d.altitude_m = 10.0;
    let sv = round_to(spec.initial_velocity_3sigma_m_s / 3.0, 6);
    d.downrange_rate_m_s = sv;
    d.crossrange_rate_m_s = sv;
    d.altitude_rate_m_s = sv;
    d.correlation = 0.0;
    let (bias, noise, align, min_alt) = spec.velocimeter.table_7_5();
    let vm = &mut s.sensors.velocimeter;
    vm.bias_mm_s = Markov { sigma: bias, tau_s: 100.0 };
    vm.noise_mm_s = noise;
    vm.alignment_arcsec.sigma = align;
    vm.scale_pct.sigma = 0.0;
    vm.min_altitude_m = match spec.cutoff {
        Cutoff::Specification => min_alt,
        Cutoff::Thirty => 30.0,
    };
    vm.max_altitude_m = VELOCIMETER_MAX_ALTITUDE_M;
    s.sensors.trn.min_altitude_km = 1000.0;
    s.sensors.trn.max_altitude_km = 1000.0;
    // A window whose upper edge is the start's slant range or beyond (Case 2's [.., 2000] from
    // R₀ = 2 km) scans from the start: CHOICE, read so, since the start is *on* that edge and the
    // window is decided on the truth, a metre of initial dispersion would otherwise decide at
    // random whether the first scan is at t = 0 or a few seconds later.
    let scans = match spec.hda {
        HdaScans::Window { min_m, max_m } if max_m >= spec.slant_range_m => HdaScans::Window { min_m, max_m: 1e7 },
        other => other,
    };
    s.sensors.hda = Some(table_7_4_hda(scans));

    s.verdict.max_miss_m = VERDICT_MAX_MISS_M;

    let start_height = line.start_m[2];
    if s.sensors.altimeter.max_altitude_m < start_height {
        bail!(
            "the base's altimeter window (up to {} m) does not cover the start, {start_height:.0} m above the site",
            s.sensors.altimeter.max_altitude_m
        );
    }
    s.validate().map_err(|e| anyhow::anyhow!("the designed scenario is invalid: {e}"))?;
    Ok(s)
}

#[cfg(test)]
mod tests {
    //! The design flown by the flight software with perfect navigation
    //! (`harness::closed_loop::fly`): the thrust, the path and the touchdown against the design.
    use super::*;
    use harness::closed_loop::fly;
    use interfaces::Vec3;
    use interfaces::conventions::{LandingFrame, mcmf_to_mci, omega_moon_mci};
    use interfaces::msgs::Phase;

    /// What a flight of a designed final approach shows against its design.
    #[derive(Debug)]
    struct Flown {
        /// Largest |thrust| / (a g) − 1 over the braking, pitch-up and approach frames.
        thrust_rel: f64,
        /// Largest distance from the designed line over those frames \[m\].
        off_line_m: f64,
        /// Largest |position − designed position at the same time| \[m\].
        off_schedule_m: f64,
        /// Horizontal distance from the site at contact \[m\].
        miss_m: f64,
        /// Vertical and horizontal speed over the surface at contact \[m/s\].
        contact_speed_m_s: (f64, f64),
        /// Engine axis from the local vertical at contact \[deg\].
        tilt_deg: f64,
        /// Flight time at contact \[s\].
        t_contact_s: f64,
        /// PDI time \[s\] and the index of the first braking frame.
        pdi: (Option<f64>, Option<usize>),
    }

    fn v3(a: [f64; 3]) -> Vec3 {
        Vec3::new(a[0], a[1], a[2])
    }

    fn chapter7() -> Scenario {
        sim::scenario::load_preset("chapter7").unwrap()
    }

    fn spec(gamma: f64, a: f64, r0: f64) -> FinalApproachSpec {
        FinalApproachSpec { flight_path_angle_deg: gamma, thrust_accel_g: a, slant_range_m: r0, ..PRESET }
    }

    fn flown(spec: &FinalApproachSpec) -> (Scenario, Flown) {
        let s = final_approach(&chapter7(), spec).unwrap();
        let line = spec.line();
        let traj = fly(&s, true, None).unwrap();
        let site = sim::site::Site::from_scenario(&s);
        let lf = LandingFrame::new(&site.r_mcmf, s.site.approach_azimuth_deg.to_radians());
        let theta0 = s.moon.initial_meridian_deg.to_radians();
        let to_lf = |t: f64, r: &Vec3, v: &Vec3| {
            let rot = mcmf_to_mci(t, theta0);
            let p = rot.transpose() * r;
            let v_m = rot.transpose() * v - omega_moon_mci().cross(&p);
            (lf.lf_to_mcmf.transpose() * (p - site.r_mcmf), lf.lf_to_mcmf.transpose() * v_m)
        };
        let (u, gate, p0) = (v3(line.u), v3(line.gate), v3(line.start_m));
        let (mut thrust_rel, mut off_line_m, mut off_schedule_m) = (0.0f64, 0.0f64, 0.0f64);
        let ag = spec.thrust_accel_g * lunar_g();
        for smp in &traj.samples {
            if !matches!(smp.phase, Phase::Braking | Phase::PitchUp | Phase::Approach) {
                continue;
            }
            let t = smp.time.as_secs_f64();
            let (p, _) = to_lf(t, &smp.x.r_mci, &smp.x.v_mci);
            thrust_rel = thrust_rel.max((smp.thrust_cmd_body.norm() / ag - 1.0).abs());
            off_line_m = off_line_m.max((p - gate).cross(&u).norm());
            let along = line.start_velocity_m_s.map(|c| c * t);
            let design = p0 + v3(along) - u * (0.5 * line.k_m_s2 * t * t);
            off_schedule_m = off_schedule_m.max((p - design).norm());
        }
        let td = traj.touchdown.expect("no contact");
        let (p, v) = to_lf(td.t_s, &td.x.r_mci, &td.x.v_mci);
        let axis = td.x.q_body_to_mci * v3(s.vehicle.engine_axis_body);
        let up = td.r_site_mci.normalize();
        let f = Flown {
            thrust_rel,
            off_line_m,
            off_schedule_m,
            miss_m: (p.x * p.x + p.y * p.y).sqrt(),
            contact_speed_m_s: (-v.z, (v.x * v.x + v.y * v.y).sqrt()),
            tilt_deg: axis.angle(&up).to_degrees(),
            t_contact_s: td.t_s,
            pdi: (traj.t_pdi_s, traj.phase_start[Phase::Braking as usize]),
        };
        (s, f)
    }

    /// The corners of Table 7.4's grid flown with perfect navigation follow the design:
    ///
    /// * PDI fires on the first frame (t = 0), which is the first braking frame;
    /// * thrust within 0.5 % of a·g over the line: the design takes gravity uniform at GM/R², the
    ///   flight software's gravity (and the plant's) is the central field, which at up to 2 km
    ///   above and 2 km downrange of the site differs by 2h/R ≤ 0.23 % in magnitude and
    ///   x/R ≤ 1.2 mrad in direction, so |thrust| differs from a·g by at most ~0.35 %; the Moon's
    ///   rotation adds 1e-4 m/s² (the corners show at most 0.22 %);
    /// * position within `bow` of the designed position at the same time (and so of the line):
    ///   the guidance flies a polynomial in inertial space toward the gate's inertial image; seen
    ///   on the rotating surface it departs from the line by the Coriolis and centripetal
    ///   accelerations, at most 2ω|v₀| + ω²R, which, with both ends pinned, bow a path by at most
    ///   that times T²/8 (0.6 m at the 2 km, 60° corner), plus 1 cm for the rounding of the file
    ///   (the corners show at most 0.13 m);
    /// * contact within 0.5 m of the site: the switch to terminal descent is
    ///   [`approach_lead_s`] (3.9 s) short of the gate, k·3.9 s short of rest (at most 11 m/s
    ///   at the corners, 2 g at γ = 15°) and ½k·3.9² from the gate (at most 21 m), and its
    ///   horizontal loop, its commanded speed saturated at 0.3 m/s, takes the residual out over
    ///   the 30 s descent (the corners show at most 0.26 m, at γ = 15°, 2 g, R₀ = 100 m, the
    ///   fastest switch; with the earlier 1 s lead, 0.11 m against a bound of 0.25 m); 0.5 m keeps
    ///   the guidance's own error below the hazard-relative navigation error section 7.2 studies
    ///   (0.74 m 3σ at the least);
    /// * contact at the terminal law's 1 m/s (within 1 %), below the verdict's speed and tilt
    ///   limits, at the time the terminal law predicts within 1 s: from the switch at T − lead,
    ///   the height there (h_gate + ½k·lead² sin γ) at the descent rate, less what the excess
    ///   descent speed at the switch (k·lead·sin γ − rate, decaying at the vertical gain K_vz)
    ///   covers: (excess)/K_vz.
    #[test]
    fn the_corners_fly_as_designed() {
        let omega = interfaces::constants::OMEGA_MOON_RAD_S;
        for (g, a, r) in
            [(15.0, 1.05, 2000.0), (60.0, 1.05, 2000.0), (90.0, 2.0, 100.0), (15.0, 2.0, 100.0), (90.0, 1.05, 2000.0)]
        {
            let sp = spec(g, a, r);
            let line = sp.line();
            let (s, f) = flown(&sp);
            let case = format!("γ {g}° a {a} g R₀ {r} m: {f:?}");
            assert!(f.thrust_rel < 5e-3, "{case}");
            let v0 = v3(line.start_velocity_m_s).norm();
            let bow = (2.0 * omega * v0 + omega * omega * R_MOON_M) * line.duration_s.powi(2) / 8.0 + 0.01;
            assert!(f.off_schedule_m < bow && f.off_line_m < bow, "{case}: bow {bow}");
            assert!(f.miss_m < 0.5, "{case}");
            let vd = &s.verdict;
            let rate = s.guidance.terminal.descent_rate_m_s;
            assert!((f.contact_speed_m_s.0 - rate).abs() < 0.01 * rate, "{case}");
            assert!(f.contact_speed_m_s.0 < vd.max_vertical_speed_m_s, "{case}");
            assert!(f.contact_speed_m_s.1 < vd.max_horizontal_speed_m_s, "{case}");
            assert!(f.tilt_deg < vd.max_tilt_deg, "{case}");
            let lead = approach_lead_s(&chapter7());
            let sin_g = g.to_radians().sin();
            let h_switch = HOVER_GATE_HEIGHT_M + 0.5 * line.k_m_s2 * lead * lead * sin_g;
            let excess = line.k_m_s2 * lead * sin_g - rate;
            let t_expect =
                line.duration_s - lead + (h_switch - excess / s.guidance.terminal.vertical_rate_gain_1_s) / rate;
            assert!((f.t_contact_s - t_expect).abs() < 1.0, "{case}: expected {t_expect}");
            assert_eq!(f.pdi, (Some(0.0), Some(0)), "{case}");
        }
    }

    /// A spec outside its ranges is refused naming the field and the range; a base the design
    /// cannot use (an altimeter window below the start) is refused naming the window.
    #[test]
    fn bad_specs_are_refused_by_name() {
        for (sp, field) in [
            (spec(0.0, 1.05, 2000.0), "flight_path_angle_deg"),
            (spec(15.0, 1.0, 2000.0), "thrust_accel_g"),
            (spec(15.0, 1.05, 50.0), "slant_range_m"),
            (FinalApproachSpec { initial_velocity_3sigma_m_s: f64::NAN, ..PRESET }, "initial_velocity_3sigma_m_s"),
        ] {
            let e = final_approach(&chapter7(), &sp).unwrap_err().to_string();
            assert!(e.starts_with(field) && e.contains("allowed"), "{e}");
        }
        let mut low = chapter7();
        low.sensors.altimeter.max_altitude_m = 100.0;
        let e = final_approach(&low, &PRESET).unwrap_err().to_string();
        assert!(e.contains("altimeter window"), "{e}");
    }

    /// The embedded `final-approach` preset is the design of [`PRESET`] on the `chapter7` preset,
    /// field for field (its file cannot drift from the design), and it flies as designed.
    #[test]
    fn the_preset_is_the_design() {
        let preset = sim::scenario::load_preset("final-approach").unwrap();
        assert_eq!(preset, final_approach(&chapter7(), &PRESET).unwrap());
        let (s, f) = flown(&PRESET);
        assert_eq!(s, preset);
        assert!(f.thrust_rel < 5e-3 && f.miss_m < 0.25, "{f:?}");
    }

    /// Table 7.4's initial errors reach LinCov of the preset as designed: the flight software's
    /// initial estimate is the `[start]` state, and without the hazard scan (and TRN off)
    /// nothing observes the horizontal position relative to the site, so the touchdown's relative
    /// navigation error per horizontal axis is the initial knowledge, √(30² + 33.333²) = 44.85 m
    /// (1σ: 90 m position and 100 m map tie, 3σ), plus what the velocimeter's bias and noise and
    /// the initial velocity error leave (a few metres at most, in quadrature: < 2 %). The
    /// preset's one scan at the start cuts it below a tenth of that.
    #[test]
    fn lincov_of_the_preset_carries_table_7_4() {
        let s = sim::scenario::load_preset("final-approach").unwrap();
        let x0 = sim::plant::nominal_initial_state(&s);
        let e0 = harness::initial_estimate(&s);
        assert!(e0.r == x0.r_mci && e0.v == x0.v_mci && e0.q == x0.q_body_to_mci);
        let horizontal = |s: &Scenario| {
            let l = covariance::run(s, &covariance::Options::default()).unwrap();
            assert_eq!(l.t_pdi_s, 0.0);
            let td = l.event(covariance::Event::Touchdown).expect("touchdown");
            let rel = td.landing_frame.as_ref().expect("landing frame").relative_nav_error;
            [rel[0][0].sqrt(), rel[1][1].sqrt()]
        };
        let mut blind = s.clone();
        blind.sensors.hda = None;
        let knowledge = (30.0f64.powi(2) + 33.333f64.powi(2)).sqrt();
        for (axis, sigma) in horizontal(&blind).into_iter().enumerate() {
            assert!(sigma >= knowledge * 0.999 && sigma < knowledge * 1.02, "axis {axis}: {sigma} m");
        }
        for (axis, sigma) in horizontal(&s).into_iter().enumerate() {
            eprintln!("after one scan at the start, axis {axis}: {sigma:.3} m (1σ)");
            assert!(sigma < knowledge / 10.0, "axis {axis}: {sigma} m");
        }
    }
}
