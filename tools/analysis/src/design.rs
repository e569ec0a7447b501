//! Reference-trajectory design. The orbit-to-touchdown descent of section 8.1 ([`design`], below)
//! and the final approach of section 7.2 ([`final_approach()`], [`FinalApproachSpec`]; the design in
//! [`mod@final_approach`]).
//!
//! The orbit design places the site and computes the guidance targets so that the
//! flight software's own laws fly the section 8.1 profile (`docs/thesis-notes.md`, "Gaps").
//!
//! With perfect navigation and no errors the continuously recomputed linear/quadratic laws follow
//! exactly the polynomial their first solution defines (see `fsw::guidance` tests). So the design
//! is analytic, phase by phase, backward from touchdown:
//!
//! 1. **Site**: on the ground track, `pdi_range` of great-circle arc ahead of the point where the
//!    descent orbit is at `pdi_altitude` before perilune, at the time the vehicle gets there
//!    (analytic Kepler from the start state). The approach azimuth is the ground track's.
//! 2. **Approach** (quartic, E-guidance): from the approach-start position, moving along the chord
//!    to the aim point 30 m above the site, to the end state (0.9 m/s down, no horizontal velocity).
//!    The start speed and the end acceleration are the free parameters; they are chosen by a grid
//!    search that keeps the line-of-sight elevation from the aim point on the chord angle (the
//!    15° glide slope) over the first 70 % of the approach. The last 30 % is the flare to the
//!    vertical that a 0.9 m/s final descent with no horizontal velocity forces: a path cannot
//!    stay on a 15° line and arrive moving straight down.
//! 3. **Pitch-up** (cubic): back from that state to the braking-end position; fixes the braking-end
//!    velocity (the acceleration is continuous into the approach; the pitch-up itself starts with
//!    a throttle and attitude step).
//! 4. **Braking** (quartic, E-guidance): from the PDI state actually reached by the coast (flown
//!    with the plant) to the braking-end position and velocity, starting with retrograde thrust
//!    whose magnitude is the smallest-ΔV one that keeps the altitude falling monotonically.
//!
//! Each phase's target is its polynomial continued to `target_time_s`, beyond the switch, and
//! expressed relative to the site in the landing frame with the inverse of
//! `fsw::guidance::target_mci`. The coast attitude pitch is set to the braking law's first thrust
//! direction.

pub mod final_approach;

pub use final_approach::*;

use anyhow::{Result, bail};
use fsw::config::GncConfig;
use fsw::control::gravity;
use fsw::guidance::{Target, quadratic_coefficients, target_mci};
use harness::closed_loop::{Sample, fly};
use interfaces::Vec3;
use interfaces::constants::R_MOON_M;
use interfaces::conventions::{LandingFrame, mcmf_to_mci, omega_moon_mci};
use interfaces::msgs::Phase;
use interfaces::scenario::{GuidanceConfig, Scenario};
use sim::orbit::Elements;

/// The profile to reproduce (section 8.1 of the thesis).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProfileSpec {
    /// Altitude of the orbit at PDI, reached before perilune \[m\].
    pub pdi_altitude_m: f64,
    /// Braking-end position relative to the site (downrange, height) \[m\].
    pub braking_end_lf_m: (f64, f64),
    /// Pitch-up-end position relative to the site (downrange, height) \[m\].
    pub pitch_up_end_lf_m: (f64, f64),
    /// Approach-end height above the site \[m\].
    pub approach_end_height_m: f64,
    /// Approach-end descent rate (positive down) \[m/s\].
    pub approach_end_descent_m_s: f64,
    /// Approach-start speed along the glide slope \[m/s\]. The profile leaves it free; it sets how
    /// hard the pitch-up brakes and so the total ΔV.
    pub approach_start_speed_m_s: f64,
}

/// Section 8.1: PDI at 22.65 km; 412 m at 1368 m to go; 136 m at 389 m; 30 m above the site at
/// just under 1 m/s (0.9 m/s chosen). The approach-start speed, 22 m/s, gives the lowest peak
/// thrust (7.3 m/s²) and the glide slope nearest 15° of a 18-22 m/s scan, over which the total ΔV
/// moves by only 2 m/s (1931 → 1929 m/s; the thesis: 1934.4 m/s).
pub const SECTION_8_1: ProfileSpec = ProfileSpec {
    pdi_altitude_m: 22_650.0,
    braking_end_lf_m: (-1368.0, 412.0),
    pitch_up_end_lf_m: (-389.0, 136.0),
    approach_end_height_m: 30.0,
    approach_end_descent_m_s: 0.9,
    approach_start_speed_m_s: 22.0,
};

/// What the design sets in a scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Design {
    /// Site longitude \[deg\].
    pub site_longitude_deg: f64,
    /// Site latitude \[deg\].
    pub site_latitude_deg: f64,
    /// Approach azimuth \[deg\].
    pub approach_azimuth_deg: f64,
    /// Coast pitch \[deg\].
    pub coast_pitch_deg: f64,
    /// Targets (position, velocity, acceleration; landing frame) for braking, pitch-up, approach.
    pub targets: [[[f64; 3]; 3]; 3],
}

impl Design {
    /// Writes the design into a scenario.
    pub fn apply(&self, s: &mut Scenario) {
        s.site.longitude_deg = self.site_longitude_deg;
        s.site.latitude_deg = self.site_latitude_deg;
        s.site.approach_azimuth_deg = self.approach_azimuth_deg;
        s.control.coast_pitch_deg = self.coast_pitch_deg;
        for (phase, t) in
            [&mut s.guidance.braking, &mut s.guidance.pitch_up, &mut s.guidance.approach].into_iter().zip(self.targets)
        {
            phase.target_position_lf_m = t[0];
            phase.target_velocity_lf_m_s = t[1];
            phase.target_acceleration_lf_m_s2 = t[2];
        }
    }
}

fn round_to(x: f64, digits: i32) -> f64 {
    let f = 10f64.powi(digits);
    (x * f).round() / f
}

/// Inverse of `target_mci` at the target time: inertial state → landing-frame offsets from the
/// site (position, surface-relative velocity, acceleration).
fn to_landing_frame(t_s: f64, theta0: f64, lf: &LandingFrame, site_mcmf: &Vec3, tgt: &Target) -> [[f64; 3]; 3] {
    let rot = mcmf_to_mci(t_s, theta0);
    let w = omega_moon_mci();
    let p = rot.transpose() * tgt.r_mci;
    let v_m = rot.transpose() * tgt.v_mci - w.cross(&p);
    let a_m = rot.transpose() * tgt.a_mci - w.cross(&v_m) * 2.0 - w.cross(&w.cross(&p));
    let m = lf.lf_to_mcmf.transpose();
    let dr = m * (p - site_mcmf);
    let dv = m * v_m;
    let da = m * a_m;
    // Rounded to what the scenario file carries (mm, µm/s, nm/s²); the rounding moves the target
    // by far less than the profile tolerances.
    [
        [round_to(dr.x, 3), round_to(dr.y, 3), round_to(dr.z, 3)],
        [round_to(dv.x, 6), round_to(dv.y, 6), round_to(dv.z, 6)],
        [round_to(da.x, 9), round_to(da.y, 9), round_to(da.z, 9)],
    ]
}

/// Backward cubic (zero snap) ending at `end` (state at `t_end`) that starts at `r_start` a time
/// `dur` earlier. Returns the state at an offset `tau` before `t_end` (negative: after).
fn cubic_back(end: &Target, r_start: &Vec3, dur: f64) -> impl Fn(f64) -> Target + use<> {
    let (re, ve, ae) = (end.r_mci, end.v_mci, end.a_mci);
    let j = (re - ve * dur + ae * (dur * dur / 2.0) - r_start) * (6.0 / (dur * dur * dur));
    move |tau: f64| Target {
        r_mci: re - ve * tau + ae * (tau * tau / 2.0) - j * (tau * tau * tau / 6.0),
        v_mci: ve - ae * tau + j * (tau * tau / 2.0),
        a_mci: ae - j * tau,
    }
}

/// State `s` seconds along the E-guidance quartic that starts at (r0, v0) with coefficients `c`
/// (Eq. 2.11 integrated).
fn forward(r0: &Vec3, v0: &Vec3, c: &[Vec3; 3], s: f64) -> Target {
    Target {
        r_mci: r0 + v0 * s + c[0] * (s * s / 2.0) + c[1] * (s.powi(3) / 6.0) + c[2] * (s.powi(4) / 12.0),
        v_mci: v0 + c[0] * s + c[1] * (s * s / 2.0) + c[2] * (s.powi(3) / 3.0),
        a_mci: c[0] + c[1] * s + c[2] * (s * s),
    }
}

/// Line-of-sight elevation \[deg\] from the aim point over the first `frac` of a planar
/// (downrange, up) approach quartic with start speed `speed` along the chord and end acceleration
/// `(ax, az)`; returns (RMS deviation from the chord angle, mean elevation, start acceleration x).
fn approach_elevation(spec: &ProfileSpec, dur: f64, speed: f64, ax: f64, az: f64, frac: f64) -> (f64, f64, f64) {
    let r0 = Vec3::new(spec.pitch_up_end_lf_m.0, 0.0, spec.pitch_up_end_lf_m.1);
    let aim = Vec3::new(0.0, 0.0, spec.approach_end_height_m);
    let chord = (aim - r0).normalize();
    let chord_deg = (-chord.z).atan2(chord.x).to_degrees();
    let v0 = chord * speed;
    let end = Target {
        r_mci: aim,
        v_mci: Vec3::new(0.0, 0.0, -spec.approach_end_descent_m_s),
        a_mci: Vec3::new(ax, 0.0, az),
    };
    let c = quadratic_coefficients(&r0, &v0, &end, dur);
    let n = (dur * frac).floor() as usize;
    let (mut sq, mut sum) = (0.0, 0.0);
    for k in 0..=n {
        let p = forward(&r0, &v0, &c, k as f64).r_mci - aim;
        let el = p.z.atan2(-p.x).to_degrees();
        sq += (el - chord_deg).powi(2);
        sum += el;
    }
    let m = (n + 1) as f64;
    ((sq / m).sqrt(), sum / m, c[0].x)
}

/// Grid search for the approach's end acceleration (downrange, up) \[m/s²\] that keeps the first
/// 70 % of the approach on the glide slope, starting with a decelerating (or zero) downrange
/// acceleration, for the spec's start speed along the chord. Bounded: 41 × 21 candidates.
fn approach_shape(spec: &ProfileSpec, dur: f64) -> (f64, f64, f64) {
    let mut best = (f64::INFINITY, 20.0, 0.0, 0.0);
    {
        let speed = spec.approach_start_speed_m_s;
        for j in 0..31 {
            let ax = -0.3 + 0.01 * j as f64;
            for k in 0..21 {
                let az = -0.15 + 0.01 * k as f64;
                let (cost, _, a0x) = approach_elevation(spec, dur, speed, ax, az, 0.7);
                if a0x <= 0.0 && cost < best.0 {
                    best = (cost, speed, ax, az);
                }
            }
        }
    }
    (best.1, best.2, best.3)
}

/// Quartic from (r0, v0, a0) to (r_T, v_T) over `t`: position, velocity, acceleration at `s`.
fn quartic_from_start(r0: &Vec3, v0: &Vec3, a0: &Vec3, end: &Target, t: f64) -> impl Fn(f64) -> Target + use<> {
    let (r0, v0, a0) = (*r0, *v0, *a0);
    let dr = end.r_mci - r0 - v0 * t - a0 * (t * t / 2.0);
    let dv = end.v_mci - v0 - a0 * t;
    let j = dr * (24.0 / t.powi(3)) - dv * (6.0 / (t * t));
    let q = dr * (-72.0 / t.powi(4)) + dv * (24.0 / t.powi(3));
    move |s: f64| Target {
        r_mci: r0 + v0 * s + a0 * (s * s / 2.0) + j * (s.powi(3) / 6.0) + q * (s.powi(4) / 24.0),
        v_mci: v0 + a0 * s + j * (s * s / 2.0) + q * (s.powi(3) / 6.0),
        a_mci: a0 + j * s + q * (s * s / 2.0),
    }
}

/// The braking quartic (see `design`): initial thrust retrograde, magnitude scanned 0.5-10 m/s²
/// in 0.01 m/s² steps (bounded), smallest thrust-ΔV among the paths whose altitude never rises.
fn braking_quartic(r0: &Vec3, v0: &Vec3, end: &Target, t: f64) -> Result<impl Fn(f64) -> Target + use<>> {
    let back = -v0.normalize();
    let mut best: Option<(f64, f64)> = None;
    for k in 50..=1000 {
        let thrust = k as f64 * 0.01;
        let a0 = gravity(r0) + back * thrust;
        let p = quartic_from_start(r0, v0, &a0, end, t);
        let n = t.ceil() as usize;
        let (mut dv, mut prev_alt, mut monotone) = (0.0, f64::INFINITY, true);
        for i in 0..=n {
            let s_ = (i as f64).min(t);
            let st = p(s_);
            let alt = st.r_mci.norm();
            if alt > prev_alt + 1e-6 {
                monotone = false;
                break;
            }
            prev_alt = alt;
            dv += (st.a_mci - gravity(&st.r_mci)).norm();
        }
        if monotone && best.is_none_or(|(b, _)| dv < b) {
            best = Some((dv, thrust));
        }
    }
    let Some((_, thrust)) = best else {
        bail!("no initial braking thrust gives a monotonically descending braking path")
    };
    let a0 = gravity(r0) + back * thrust;
    Ok(quartic_from_start(r0, v0, &a0, end, t))
}

/// Designs the site, coast attitude and targets of `s` to reproduce `spec`.
pub fn design(s: &Scenario, spec: &ProfileSpec) -> Result<Design> {
    if s.start.is_some() {
        bail!(
            "the orbit-to-touchdown design places the site from the descent orbit and flies the coast to PDI; \
             this scenario starts on the final approach ([start]), so it has neither (design a final approach instead)"
        );
    }
    let theta0 = s.moon.initial_meridian_deg.to_radians();
    // 1. Site.
    let (mut d, t_pdi_design) = place_site(s, spec, theta0)?;
    let mut trial = s.clone();
    d.apply(&mut trial);

    // 4a. Fly the coast with the plant to get the PDI frame and state the braking law starts from.
    let pdi = fly_coast(s, &trial, t_pdi_design)?;
    let t_pdi = pdi.time.as_secs_f64();

    // 2-3. Approach and pitch-up cubics, backward from the approach end.
    let cfg = GncConfig::from_scenario(&trial, true);
    let lf = cfg.landing_frame;
    let g = &trial.guidance;
    let (t_b, t_u) = (t_pdi + g.braking.duration_s, t_pdi + g.braking.duration_s + g.pitch_up.duration_s);
    let (approach, pitch_up) = approach_and_pitch_up(spec, &cfg, g, theta0, t_b, t_u);
    let pu0 = pitch_up(g.pitch_up.duration_s);

    // 4b. Braking quartic from the PDI state to the pitch-up start position and velocity, with
    // its initial thrust retrograde: the one free parameter, the initial thrust magnitude, is the
    // smallest-ΔV value whose path descends monotonically (a polynomial in inertial space flown
    // from the orbit tangent otherwise climbs over the curving surface). The braking-end
    // acceleration is then the quartic's own; the pitch-up starts with a throttle and attitude
    // step, as Apollo's P63 → P64 transition did.
    let brake = braking_quartic(&pdi.x.r_mci, &pdi.x.v_mci, &pu0, g.braking.duration_s)?;

    // Targets: each polynomial continued to its target time.
    let lead = |p: &interfaces::scenario::PhaseConfig| p.target_time_s - p.duration_s;
    let tb = brake(g.braking.target_time_s);
    let tu = pitch_up(-lead(&g.pitch_up));
    let ta = approach(g.approach.target_time_s);
    d.targets = [
        to_landing_frame(t_pdi + g.braking.target_time_s, theta0, &lf, &cfg.site_mcmf, &tb),
        to_landing_frame(t_b + g.pitch_up.target_time_s, theta0, &lf, &cfg.site_mcmf, &tu),
        to_landing_frame(t_u + g.approach.target_time_s, theta0, &lf, &cfg.site_mcmf, &ta),
    ];

    d.coast_pitch_deg = coast_pitch(&pdi, &brake(0.0));
    Ok(d)
}

/// Step 1 of [`design`]: the site `pdi_range` ahead on the ground track of where the orbit reaches
/// the PDI altitude, and the approach azimuth there; returns them in a design (the coast pitch
/// `s`'s own, no targets yet) and the time the orbit reaches the PDI altitude.
fn place_site(s: &Scenario, spec: &ProfileSpec, theta0: f64) -> Result<(Design, f64)> {
    let el = Elements::from_config(&s.orbit);
    let nu0 = s.orbit.start_true_anomaly_deg.to_radians();
    let p = el.a_m * (1.0 - el.e * el.e);
    let cos_nu = (p / (R_MOON_M + spec.pdi_altitude_m) - 1.0) / el.e;
    if !(-1.0..=1.0).contains(&cos_nu) {
        bail!("the orbit never reaches the PDI altitude {} m", spec.pdi_altitude_m);
    }
    let nu_pdi = 2.0 * std::f64::consts::PI - cos_nu.acos(); // before perilune
    let ecc = |nu: f64| 2.0 * (((1.0 - el.e) / (1.0 + el.e)).sqrt() * (nu / 2.0).tan()).atan();
    let mean = |nu: f64| {
        let e = ecc(nu);
        e - el.e * e.sin()
    };
    let mut dm = mean(nu_pdi) - mean(nu0);
    while dm < 0.0 {
        dm += 2.0 * std::f64::consts::PI;
    }
    let t_pdi_design = dm / el.mean_motion();
    let (r_p, v_p) = el.state_at_true_anomaly(nu_pdi);
    let h = r_p.cross(&v_p).normalize();
    let alpha = s.pdi.range_km * 1e3 / R_MOON_M;
    let rot_h = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(h), alpha);
    let site_i = rot_h * r_p.normalize() * R_MOON_M;
    let site_m = mcmf_to_mci(t_pdi_design, theta0).transpose() * site_i;
    let lat = (site_m.z / R_MOON_M).asin();
    let lon = site_m.y.atan2(site_m.x);
    // Ground-track direction at the site (in MCMF, the along-track direction h × up).
    let up = site_m.normalize();
    let along = (mcmf_to_mci(t_pdi_design, theta0).transpose() * h).cross(&up).normalize();
    let east = Vec3::z().cross(&up).normalize();
    let north = up.cross(&east);
    let az = along.dot(&east).atan2(along.dot(&north));
    let d = Design {
        site_longitude_deg: round_to(lon.to_degrees(), 9),
        site_latitude_deg: round_to(lat.to_degrees(), 9),
        approach_azimuth_deg: round_to(az.to_degrees(), 9),
        coast_pitch_deg: s.control.coast_pitch_deg,
        targets: [[[0.0; 3]; 3]; 3],
    };
    Ok((d, t_pdi_design))
}

/// Step 4a of [`design`]: the sample at PDI of `trial`'s coast flown with the plant (to at most
/// 600 s past the design PDI time `t_pdi_design`, and `s`'s flight-time limit).
fn fly_coast(s: &Scenario, trial: &Scenario, t_pdi_design: f64) -> Result<Sample> {
    let mut coast_only = trial.clone();
    coast_only.time.max_flight_time_s = (t_pdi_design + 600.0).min(s.time.max_flight_time_s);
    let traj = fly(&coast_only, true, None)?;
    let Some(i_pdi) = traj.phase_start[Phase::Braking as usize] else { bail!("the coast never triggered PDI") };
    Ok(traj.samples[i_pdi])
}

/// Steps 2-3 of [`design`]: the approach quartic (its state `s_` seconds after its start at
/// `t_u`) and the pitch-up cubic back from its start to the braking-end position at `t_b` (its
/// state `tau` seconds before the approach start).
fn approach_and_pitch_up(
    spec: &ProfileSpec,
    cfg: &GncConfig,
    g: &GuidanceConfig,
    theta0: f64,
    t_b: f64,
    t_u: f64,
) -> (impl Fn(f64) -> Target + use<>, impl Fn(f64) -> Target + use<>) {
    let lf = cfg.landing_frame;
    let t_a = t_u + g.approach.duration_s;
    let site_at = |t: f64| mcmf_to_mci(t, theta0) * cfg.site_mcmf;
    let point = |t: f64, dr: Vec3, dv: Vec3| target_mci(&site_at(t), t, t, theta0, &lf, &dr, &dv, &Vec3::zeros());
    let r_app0 = point(t_u, Vec3::new(spec.pitch_up_end_lf_m.0, 0.0, spec.pitch_up_end_lf_m.1), Vec3::zeros()).r_mci;
    let shape = approach_shape(spec, g.approach.duration_s);
    let (dr_a0, dr_end) = (
        Vec3::new(spec.pitch_up_end_lf_m.0, 0.0, spec.pitch_up_end_lf_m.1),
        Vec3::new(0.0, 0.0, spec.approach_end_height_m),
    );
    let chord = (dr_end - dr_a0).normalize();
    let end = target_mci(
        &site_at(t_a),
        t_a,
        t_a,
        theta0,
        &lf,
        &dr_end,
        &Vec3::new(0.0, 0.0, -spec.approach_end_descent_m_s),
        &Vec3::new(shape.1, 0.0, shape.2),
    );
    let app_start = target_mci(&site_at(t_u), t_u, t_u, theta0, &lf, &dr_a0, &(chord * shape.0), &Vec3::zeros());
    debug_assert!((app_start.r_mci - r_app0).norm() < 1e-6);
    let ca = quadratic_coefficients(&app_start.r_mci, &app_start.v_mci, &end, g.approach.duration_s);
    let approach = move |s_: f64| forward(&app_start.r_mci, &app_start.v_mci, &ca, s_);
    let app0 = approach(0.0);
    let r_pu0 = point(t_b, Vec3::new(spec.braking_end_lf_m.0, 0.0, spec.braking_end_lf_m.1), Vec3::zeros()).r_mci;
    let pitch_up = cubic_back(&app0, &r_pu0, g.pitch_up.duration_s);
    (approach, pitch_up)
}

/// The coast pitch \[deg\]: the braking law's first thrust direction (from its state `brake0` at
/// the PDI state of `pdi`), above anti-velocity toward up.
fn coast_pitch(pdi: &Sample, brake0: &Target) -> f64 {
    let thrust0 = brake0.a_mci - gravity(&pdi.x.r_mci);
    let back = -pdi.x.v_mci.normalize();
    let up_perp = (pdi.x.r_mci - pdi.x.v_mci.normalize() * pdi.x.r_mci.dot(&pdi.x.v_mci.normalize())).normalize();
    round_to(thrust0.dot(&up_perp).atan2(thrust0.dot(&back)).to_degrees(), 6)
}
