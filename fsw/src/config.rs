//! The partition's configuration in SI units, derived once from a scenario (the only place where
//! configuration units are converted). Gains are computed from period and damping:
//! K_P = ωn², K_D = 2ζωn with ωn = 2π/P (Table 8.3; erratum 1 is resolved by computing, not
//! copying, the gains).

use crate::{Mat3, Vec3};
use interfaces::constants::{DEG_RAD, R_MOON_M};
use interfaces::conventions::{LandingFrame, site_mcmf};
use interfaces::scenario::{GuidanceLaw, PdiTrigger, PhaseConfig, Scenario};

/// Proportional and derivative gains of a second-order loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PdGains {
    /// Proportional gain K_P = ωn² \[1/s²\].
    pub kp: f64,
    /// Derivative gain K_D = 2ζωn \[1/s\].
    pub kd: f64,
}

impl PdGains {
    /// Gains for natural period `period_s` and damping ratio `zeta`.
    pub fn from_period(period_s: f64, zeta: f64) -> PdGains {
        let wn = 2.0 * core::f64::consts::PI / period_s;
        PdGains { kp: wn * wn, kd: 2.0 * zeta * wn }
    }
}

/// One targeted phase in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseSpec {
    /// Law flown.
    pub law: GuidanceLaw,
    /// Phase duration \[ns\].
    pub duration_ns: u64,
    /// Target time from the phase start \[s\].
    pub target_time_s: f64,
    /// Target position relative to the site, landing frame \[m\].
    pub dr_lf: Vec3,
    /// Target velocity relative to the surface, landing frame \[m/s\].
    pub dv_lf: Vec3,
    /// Target acceleration relative to the surface, landing frame \[m/s²\].
    pub da_lf: Vec3,
}

impl PhaseSpec {
    fn from_config(p: &PhaseConfig, use_reference_law: bool) -> PhaseSpec {
        PhaseSpec {
            law: if use_reference_law { p.reference_law } else { p.law },
            duration_ns: secs_to_ns(p.duration_s),
            target_time_s: p.target_time_s,
            dr_lf: Vec3::from(p.target_position_lf_m),
            dv_lf: Vec3::from(p.target_velocity_lf_m_s),
            da_lf: Vec3::from(p.target_acceleration_lf_m_s2),
        }
    }
}

/// Rounds non-negative seconds to whole nanoseconds.
pub fn secs_to_ns(s: f64) -> u64 {
    if s.is_finite() && s > 0.0 { libm::round(s * 1e9) as u64 } else { 0 }
}

/// Everything the partition needs, in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GncConfig {
    /// Minor-frame period \[ns\].
    pub frame_ns: u64,
    /// Guidance runs every this many minor frames.
    pub guidance_divider: u32,
    /// θ0, inertial longitude of the prime meridian at the epoch \[rad\].
    pub initial_meridian_rad: f64,
    /// Nominal site, MCMF \[m\] (defines the landing frame; the site *estimate* comes from navigation).
    pub site_mcmf: Vec3,
    /// Landing frame at the nominal site.
    pub landing_frame: LandingFrame,
    /// Inertia tensor, body \[kg·m²\].
    pub inertia_body: Mat3,
    /// Engine thrust direction, body (unit).
    pub engine_axis_body: Vec3,
    /// PDI trigger kind.
    pub pdi_trigger: PdiTrigger,
    /// Trigger range \[m\].
    pub pdi_range_m: f64,
    /// Trigger time for the time trigger \[ns\].
    pub pdi_time_ns: u64,
    /// Radius the great-circle range is measured on \[m\].
    pub range_radius_m: f64,
    /// Fine-count floor on time-to-go \[s\].
    pub tgo_min_s: f64,
    /// Translational PD gains (Eqs. 4.17-4.18).
    pub pd: PdGains,
    /// Braking phase.
    pub braking: PhaseSpec,
    /// Pitch-up phase.
    pub pitch_up: PhaseSpec,
    /// Approach phase.
    pub approach: PhaseSpec,
    /// Terminal law: `Terminal` or `Pd`.
    pub terminal_law: GuidanceLaw,
    /// Terminal descent rate, positive down \[m/s\].
    pub descent_rate_m_s: f64,
    /// Terminal vertical-rate gain K_vz \[1/s\].
    pub k_vz: f64,
    /// Terminal horizontal gains K_r, K_v.
    pub terminal_horizontal: PdGains,
    /// Terminal horizontal speed limit \[m/s\].
    pub max_horizontal_speed_m_s: f64,
    /// Engine cut-off height above the estimated site \[m\].
    pub cutoff_height_m: f64,
    /// Steering gains Kθ, Kω (Eq. 4.10).
    pub attitude: PdGains,
    /// Coast attitude: engine axis above the anti-velocity direction \[rad\].
    pub coast_pitch_rad: f64,
}

impl GncConfig {
    /// Configuration for the flight as specified. `use_reference_laws` substitutes every phase's
    /// `reference_law` for its `law` (and the terminal law for PD): that is the configuration
    /// that generates the onboard reference PD guidance corrects about.
    pub fn from_scenario(s: &Scenario, use_reference_laws: bool) -> GncConfig {
        let g = &s.guidance;
        let site = site_mcmf(s.site.latitude_deg * DEG_RAD, s.site.longitude_deg * DEG_RAD, R_MOON_M);
        let e = s.vehicle.engine_axis_body;
        let i = s.vehicle.inertia_kg_m2;
        GncConfig {
            frame_ns: 1_000_000_000 / u64::from(s.time.minor_frame_hz.max(1)),
            guidance_divider: s.time.guidance_divider.max(1),
            initial_meridian_rad: s.moon.initial_meridian_deg * DEG_RAD,
            site_mcmf: site,
            landing_frame: LandingFrame::new(&site, s.site.approach_azimuth_deg * DEG_RAD),
            inertia_body: Mat3::new(i[0][0], i[0][1], i[0][2], i[1][0], i[1][1], i[1][2], i[2][0], i[2][1], i[2][2]),
            engine_axis_body: Vec3::new(e[0], e[1], e[2]).normalize(),
            pdi_trigger: s.pdi.trigger,
            pdi_range_m: s.pdi.range_km * 1e3,
            pdi_time_ns: secs_to_ns(s.pdi.time_s),
            range_radius_m: R_MOON_M,
            tgo_min_s: g.tgo_min_s,
            pd: PdGains::from_period(g.pd_period_s, g.pd_damping),
            braking: PhaseSpec::from_config(&g.braking, use_reference_laws),
            pitch_up: PhaseSpec::from_config(&g.pitch_up, use_reference_laws),
            approach: PhaseSpec::from_config(&g.approach, use_reference_laws),
            terminal_law: if use_reference_laws { GuidanceLaw::Terminal } else { g.terminal.law },
            descent_rate_m_s: g.terminal.descent_rate_m_s,
            k_vz: g.terminal.vertical_rate_gain_1_s,
            terminal_horizontal: PdGains::from_period(g.terminal.horizontal_period_s, g.terminal.horizontal_damping),
            max_horizontal_speed_m_s: g.terminal.max_horizontal_speed_m_s,
            cutoff_height_m: g.terminal.engine_cutoff_height_m,
            attitude: PdGains::from_period(s.control.attitude_period_s, s.control.attitude_damping),
            coast_pitch_rad: s.control.coast_pitch_deg * DEG_RAD,
        }
    }

    /// Whether any phase flies PD guidance and so needs the onboard reference.
    pub fn needs_reference(&self) -> bool {
        [self.braking.law, self.pitch_up.law, self.approach.law, self.terminal_law].contains(&GuidanceLaw::Pd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_8_3_gains_with_erratum_1() {
        // Rotational P = 10 s, ζ = 1 → Kθ = 0.3948 s⁻², Kω = 1.2566 s⁻¹;
        // translational P = 30 s, ζ = 1 → K_r = 0.04386 s⁻², K_v = 0.4189 s⁻¹ (erratum 1, `docs/thesis-notes.md`).
        let rot = PdGains::from_period(10.0, 1.0);
        let tr = PdGains::from_period(30.0, 1.0);
        assert!((rot.kp - 0.3948).abs() < 5e-5 && (rot.kd - 1.2566).abs() < 5e-5);
        assert!((tr.kp - 0.04386).abs() < 5e-6 && (tr.kd - 0.4189).abs() < 5e-5);
    }
}
