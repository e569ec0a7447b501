//! Guidance: targets relative to the estimated landing site and the guidance laws. Every law
//! returns the *total* inertial acceleration the vehicle should have (gravity included), as
//! Sostaric's profiles and Klumpp's E-guidance are written, plus the rate of change of that
//! command along the profile (used as the steering law's rate feed-forward).

use crate::Vec3;
use crate::config::PdGains;
use interfaces::conventions::{LandingFrame, mcmf_to_mci, omega_moon_mci};

/// A target state fixed in inertial space, to be reached at a known time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Position, MCI \[m\].
    pub r_mci: Vec3,
    /// Velocity, MCI \[m/s\].
    pub v_mci: Vec3,
    /// Total acceleration, MCI \[m/s²\].
    pub a_mci: Vec3,
}

/// A guidance command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GuidanceCmd {
    /// Commanded total acceleration, MCI \[m/s²\].
    pub a_mci: Vec3,
    /// Its rate of change along the commanded profile, MCI \[m/s³\].
    pub jerk_mci: Vec3,
    /// Time-to-go used (after the fine-count floor) \[s\]; 0 for laws without one.
    pub tgo_s: f64,
}

/// Target relative to the estimated site (thesis Option 2, Eqs. 4.15-4.16), with the offset fixed
/// in the Moon-fixed landing frame rather than in inertial space, and the site carried forward to
/// the target time.
///
/// The site estimate at the current time `t_now_s` is rotated with the Moon to `t_target_s`, the
/// offset (`dr_lf`, `dv_lf`, `da_lf`: position, surface-relative velocity and acceleration) is
/// added in MCMF, and the result is expressed in MCI at `t_target_s`:
/// `r = R p`, `v = R (v_M + ω×p)`, `a = R (a_M + 2 ω×v_M + ω×(ω×p))`.
/// The inertial target is then a fixed point, which is what the polynomial laws assume; and it is
/// where the site-relative target will actually be. To first order in ω t_go this reduces to
/// Eq. 4.16's `[I; [ω×]; [ω×]²] r̂_site + Δx`.
pub fn target_mci(
    r_site_hat_mci: &Vec3,
    t_now_s: f64,
    t_target_s: f64,
    initial_meridian_rad: f64,
    lf: &LandingFrame,
    dr_lf: &Vec3,
    dv_lf: &Vec3,
    da_lf: &Vec3,
) -> Target {
    let site_m = mcmf_to_mci(t_now_s, initial_meridian_rad).transpose() * r_site_hat_mci;
    let p = site_m + lf.lf_to_mcmf * dr_lf;
    let v_m = lf.lf_to_mcmf * dv_lf;
    let a_m = lf.lf_to_mcmf * da_lf;
    let w = omega_moon_mci();
    let rot = mcmf_to_mci(t_target_s, initial_meridian_rad);
    Target {
        r_mci: rot * p,
        v_mci: rot * (v_m + w.cross(&p)),
        a_mci: rot * (a_m + w.cross(&v_m) * 2.0 + w.cross(&w.cross(&p))),
    }
}

/// Linear acceleration profile, continuous form (Eqs. 2.8, 2.10, 2.12):
/// `a = 6/t²(r_t − r) − 2/t (v_t + 2v)`; the jerk is `c₁` of Eq. 2.10.
pub fn linear(r: &Vec3, v: &Vec3, tgt: &Target, tgo_s: f64) -> GuidanceCmd {
    let t = tgo_s;
    let dv = tgt.v_mci - v;
    let dr = tgt.r_mci - r - v * t;
    let c0 = dv * (-2.0 / t) + dr * (6.0 / (t * t));
    let c1 = dv * (6.0 / (t * t)) + dr * (-12.0 / (t * t * t));
    GuidanceCmd { a_mci: c0, jerk_mci: c1, tgo_s: t }
}

/// Coefficients (c₀, c₁, c₂) of the quadratic acceleration profile (Eq. 2.11).
pub fn quadratic_coefficients(r: &Vec3, v: &Vec3, tgt: &Target, tgo_s: f64) -> [Vec3; 3] {
    let t = tgo_s;
    let at = tgt.a_mci;
    let dv = tgt.v_mci - v;
    let dr = tgt.r_mci - r - v * t;
    let t2 = t * t;
    let t3 = t2 * t;
    [
        at + dv * (-6.0 / t) + dr * (12.0 / t2),
        at * (-6.0 / t) + dv * (30.0 / t2) + dr * (-48.0 / t3),
        at * (6.0 / t2) + dv * (-24.0 / t3) + dr * (36.0 / (t2 * t2)),
    ]
}

/// Quadratic acceleration profile / E-guidance, continuous form (Eqs. 2.9, 2.11, 2.13; identical
/// to Klumpp's Eq. 2.3 with T = −t_go): `a = 12/t²(r_t − r) − 6/t (v_t + v) + a_t`.
pub fn quadratic(r: &Vec3, v: &Vec3, tgt: &Target, tgo_s: f64) -> GuidanceCmd {
    let [c0, c1, _] = quadratic_coefficients(r, v, tgt, tgo_s);
    GuidanceCmd { a_mci: c0, jerk_mci: c1, tgo_s }
}

/// Terminal-descent law (Eq. 2.14) in the landing frame at the estimated site: constant descent
/// rate on the vertical, PD to the site's vertical on the horizontal, all relative to the rotating
/// surface. The surface-relative command is converted to an inertial acceleration with the
/// Coriolis and centripetal terms.
///
/// The horizontal PD is written in its equivalent velocity-command form,
/// `a_h = −K_v (v_h − v_cmd)`, `v_cmd = −(K_r/K_v) r_h`, which is Eq. 2.14 exactly while
/// `|v_cmd| ≤ max_horizontal_speed`; beyond that the commanded speed is saturated (CHOICE: a large
/// late change of the site estimate, e.g. after a TRN outage, is then flown out at a bounded
/// speed instead of being chased near the ground).
pub fn terminal(
    r: &Vec3,
    v: &Vec3,
    r_site_hat_mci: &Vec3,
    t_now_s: f64,
    initial_meridian_rad: f64,
    lf: &LandingFrame,
    descent_rate_m_s: f64,
    k_vz: f64,
    horizontal: &PdGains,
    max_horizontal_speed_m_s: f64,
    a_est_mci: &Vec3,
) -> GuidanceCmd {
    let rot = mcmf_to_mci(t_now_s, initial_meridian_rad);
    let w = omega_moon_mci();
    let p_m = rot.transpose() * r;
    let v_m = rot.transpose() * v - w.cross(&p_m);
    let rel_lf = lf.lf_to_mcmf.transpose() * (p_m - rot.transpose() * r_site_hat_mci);
    let v_lf = lf.lf_to_mcmf.transpose() * v_m;
    let v_cmd_raw = Vec3::new(rel_lf.x, rel_lf.y, 0.0) * (-horizontal.kp / horizontal.kd);
    let n = v_cmd_raw.norm();
    let saturated = n > max_horizontal_speed_m_s;
    let v_cmd = if saturated { v_cmd_raw * (max_horizontal_speed_m_s / n) } else { v_cmd_raw };
    let a_lf = Vec3::new(
        -horizontal.kd * (v_lf.x - v_cmd.x),
        -horizontal.kd * (v_lf.y - v_cmd.y),
        -k_vz * (v_lf.z + descent_rate_m_s),
    );
    let a_m = lf.lf_to_mcmf * a_lf;
    let a = rot * (a_m + w.cross(&v_m) * 2.0 + w.cross(&w.cross(&p_m)));
    // Rate of the command along the actual motion, d/dt a(r, v) = ∂a/∂v · v̇ + ∂a/∂r · v, with
    // v̇ the estimated acceleration (gravity plus the thrust last commanded): the steering law's
    // rate feed-forward. Using the *commanded* acceleration for v̇ instead would feed forward a
    // rate the vehicle is not following and destabilize the attitude loop. Terms of order ω·a
    // (1e-6 of these) are left out.
    let a_est_lf = lf.lf_to_mcmf.transpose() * (rot.transpose() * a_est_mci);
    let kr = if saturated { 0.0 } else { horizontal.kp };
    let j_lf = Vec3::new(
        -horizontal.kd * a_est_lf.x - kr * v_lf.x,
        -horizontal.kd * a_est_lf.y - kr * v_lf.y,
        -k_vz * a_est_lf.z,
    );
    GuidanceCmd { a_mci: a, jerk_mci: rot * (lf.lf_to_mcmf * j_lf), tgo_s: 0.0 }
}

/// A sample of the onboard reference at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceSample {
    /// Reference position, MCI \[m\].
    pub r_mci: Vec3,
    /// Reference velocity, MCI \[m/s\].
    pub v_mci: Vec3,
    /// Reference total acceleration, MCI \[m/s²\].
    pub a_mci: Vec3,
    /// Reference jerk, MCI \[m/s³\].
    pub jerk_mci: Vec3,
    /// Reference site position, MCI \[m\].
    pub r_site_mci: Vec3,
}

/// PD correction about the onboard reference, relative to the estimated site (Eq. 4.18 in its
/// nonlinear form): the reference is shifted by the site offset `r̂_site − r̄_site` (velocity shift
/// `ω × offset`), and `a = ā + K_r (r̄' − r̂) + K_v (v̄' − v̂)`.
/// `a_est_mci` (gravity plus the thrust last commanded) gives the command's rate along the actual
/// motion for the steering feed-forward, as in [`terminal`].
pub fn pd(
    r: &Vec3,
    v: &Vec3,
    r_site_hat_mci: &Vec3,
    reference: &ReferenceSample,
    gains: &PdGains,
    a_est_mci: &Vec3,
) -> GuidanceCmd {
    let offset = r_site_hat_mci - reference.r_site_mci;
    let r_ref = reference.r_mci + offset;
    let v_ref = reference.v_mci + omega_moon_mci().cross(&offset);
    let a = reference.a_mci + (r_ref - r) * gains.kp + (v_ref - v) * gains.kd;
    let a_ref_shifted = reference.a_mci + omega_moon_mci().cross(&omega_moon_mci().cross(&offset));
    let jerk = reference.jerk_mci + (v_ref - v) * gains.kp + (a_ref_shifted - a_est_mci) * gains.kd;
    GuidanceCmd { a_mci: a, jerk_mci: jerk, tgo_s: 0.0 }
}

#[cfg(test)]
mod tests {
    //! Boundary conditions on a gravity-free problem: the commanded acceleration *is* the
    //! vehicle's acceleration, integrated here with RK4 at 100 Hz.
    use super::*;

    fn tgt() -> Target {
        Target {
            r_mci: Vec3::new(1000.0, -200.0, 50.0),
            v_mci: Vec3::new(-3.0, 1.0, -1.0),
            a_mci: Vec3::new(0.2, -0.1, 0.3),
        }
    }

    /// Flies `law` closed loop from (r0, v0) toward the target at `t_f`, recomputing every 10 ms
    /// step (RK4), and stops `stop_s` before the target (before the fine-count floor would
    /// matter). Returns the state there and the command.
    fn fly(law: fn(&Vec3, &Vec3, &Target, f64) -> GuidanceCmd, t_f: f64, stop_s: f64) -> (Vec3, Vec3, Vec3) {
        let tg = tgt();
        let (mut r, mut v) = (r0(), v0());
        let dt = 0.01;
        let n = ((t_f - stop_s) / dt).round() as usize;
        for k in 0..n {
            let t = k as f64 * dt;
            let acc = |rr: &Vec3, vv: &Vec3, tt: f64| law(rr, vv, &tg, t_f - tt).a_mci;
            let k1v = acc(&r, &v, t);
            let k1r = v;
            let k2v = acc(&(r + k1r * (dt / 2.0)), &(v + k1v * (dt / 2.0)), t + dt / 2.0);
            let k2r = v + k1v * (dt / 2.0);
            let k3v = acc(&(r + k2r * (dt / 2.0)), &(v + k2v * (dt / 2.0)), t + dt / 2.0);
            let k3r = v + k2v * (dt / 2.0);
            let k4v = acc(&(r + k3r * dt), &(v + k3v * dt), t + dt);
            let k4r = v + k3v * dt;
            r += (k1r + k2r * 2.0 + k3r * 2.0 + k4r) * (dt / 6.0);
            v += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
        }
        let a = law(&r, &v, &tg, stop_s).a_mci;
        (r, v, a)
    }

    fn r0() -> Vec3 {
        Vec3::new(-5000.0, 800.0, 2000.0)
    }

    fn v0() -> Vec3 {
        Vec3::new(120.0, -10.0, -30.0)
    }

    /// Open-loop profile from (r0, v0) over `t_f`, evaluated at `t` (position, velocity, accel).
    fn profile(c: [Vec3; 3], t: f64) -> (Vec3, Vec3, Vec3) {
        let [c0, c1, c2] = c;
        (
            r0() + v0() * t + c0 * (t * t / 2.0) + c1 * (t * t * t / 6.0) + c2 * (t * t * t * t / 12.0),
            v0() + c0 * t + c1 * (t * t / 2.0) + c2 * (t * t * t / 3.0),
            c0 + c1 * t + c2 * (t * t),
        )
    }

    // With exact tracking the continuously recomputed law follows the polynomial its first
    // solution defines (re-solving from a point on the polynomial returns the same polynomial), and
    // that polynomial meets the targets exactly (`open_loop_coefficients_integrate_exactly_to_the_target`).
    // So the closed loop, stopped 0.2 s short, must sit on the polynomial to RK4 accuracy there
    // and be within the last 0.2 s of travel of the target. The fine-count floor is not exercised
    // here: a constant t_go drives the velocity toward zero, which is why phases end before it
    // (see `PhaseConfig::target_time_s`).

    #[test]
    fn linear_profile_meets_position_and_velocity_targets() {
        let (t_f, stop) = (60.0, 0.2);
        let (r, v, _) = fly(linear, t_f, stop);
        let l = linear(&r0(), &v0(), &tgt(), t_f);
        let (rp, vp, _) = profile([l.a_mci, l.jerk_mci, Vec3::zeros()], t_f - stop);
        // RK4 at 10 ms on a law whose gains reach 6/0.2² = 150 s⁻²: 1 mm / 1 mm/s.
        assert!((r - rp).norm() < 1e-3 && (v - vp).norm() < 1e-3, "{} {}", (r - rp).norm(), (v - vp).norm());
        // 0.2 s from the target: |v_t| 0.2 s ≈ 0.7 m away, velocity within |a| 0.2 s.
        assert!((r - tgt().r_mci).norm() < 1.0 && (v - tgt().v_mci).norm() < 2.0);
    }

    #[test]
    fn quadratic_profile_meets_position_velocity_and_acceleration_targets() {
        let (t_f, stop) = (60.0, 0.2);
        let (r, v, a) = fly(quadratic, t_f, stop);
        let c = quadratic_coefficients(&r0(), &v0(), &tgt(), t_f);
        let (rp, vp, ap) = profile(c, t_f - stop);
        assert!((r - rp).norm() < 1e-3 && (v - vp).norm() < 1e-3, "{} {}", (r - rp).norm(), (v - vp).norm());
        assert!((a - ap).norm() < 1e-3, "{}", (a - ap).norm());
        let (rf, vf, af) = profile(c, t_f);
        assert!(
            (rf - tgt().r_mci).norm() < 1e-8 && (vf - tgt().v_mci).norm() < 1e-9 && (af - tgt().a_mci).norm() < 1e-11
        );
    }

    #[test]
    fn open_loop_coefficients_integrate_exactly_to_the_target() {
        // Eq. 2.11 integrated analytically over t_go must land on (r_t, v_t, a_t) to round-off.
        let (r0, v0, t) = (Vec3::new(-5000.0, 800.0, 2000.0), Vec3::new(120.0, -10.0, -30.0), 47.0);
        let tg = tgt();
        let [c0, c1, c2] = quadratic_coefficients(&r0, &v0, &tg, t);
        let v = v0 + c0 * t + c1 * (t * t / 2.0) + c2 * (t * t * t / 3.0);
        let r = r0 + v0 * t + c0 * (t * t / 2.0) + c1 * (t * t * t / 6.0) + c2 * (t * t * t * t / 12.0);
        let a = c0 + c1 * t + c2 * (t * t);
        assert!((r - tg.r_mci).norm() < 1e-8 && (v - tg.v_mci).norm() < 1e-10 && (a - tg.a_mci).norm() < 1e-12);
        // Eq. 2.10 likewise for the linear profile (position and velocity).
        let l = linear(&r0, &v0, &tg, t);
        let v = v0 + l.a_mci * t + l.jerk_mci * (t * t / 2.0);
        let r = r0 + v0 * t + l.a_mci * (t * t / 2.0) + l.jerk_mci * (t * t * t / 6.0);
        assert!((r - tg.r_mci).norm() < 1e-8 && (v - tg.v_mci).norm() < 1e-10);
    }

    #[test]
    fn e_guidance_reproduces_klumpp_quartic() {
        // Eq. 2.1: r_ref(T) = r_t + v_t T + a_t T²/2 + j_t T³/6 + s_t T⁴/24 with T = −t_go. Flying
        // E-guidance from a point on the quartic must stay on it: the command equals the
        // quartic's acceleration at every instant, and the quartic's jerk is the feed-forward.
        let (rt, vt, at) = (Vec3::new(10.0, 0.0, 30.0), Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 0.0, 0.0));
        let (jt, st) = (Vec3::new(0.01, -0.002, 0.004), Vec3::new(-3e-4, 1e-4, 2e-4));
        let quartic = |tt: f64| {
            let t = -tt;
            (
                rt + vt * t + at * (t * t / 2.0) + jt * (t * t * t / 6.0) + st * (t * t * t * t / 24.0),
                vt + at * t + jt * (t * t / 2.0) + st * (t * t * t / 6.0),
                at + jt * t + st * (t * t / 2.0),
                jt + st * t,
            )
        };
        let tg = Target { r_mci: rt, v_mci: vt, a_mci: at };
        for tgo in [60.0, 40.0, 20.0, 5.0] {
            let (r, v, a, j) = quartic(tgo);
            let cmd = quadratic(&r, &v, &tg, tgo);
            assert!((cmd.a_mci - a).norm() < 1e-10 * (1.0 + a.norm()), "tgo {tgo}");
            // T = −t_go increases with time, so the forward-time jerk is dā/dT = j_t + s_t T.
            assert!((cmd.jerk_mci - j).norm() < 1e-10 * (1.0 + j.norm()), "tgo {tgo}: {:?} vs {j:?}", cmd.jerk_mci);
        }
    }

    #[test]
    fn terminal_law_holds_descent_rate_and_site() {
        // At the site's vertical with the commanded descent rate, the surface-relative command is
        // zero; what is left is the Coriolis/centripetal correction, ~1e-5 m/s².
        use interfaces::constants::R_MOON_M;
        use interfaces::conventions::site_mcmf;
        let site_m = site_mcmf(0.2, 0.4, R_MOON_M);
        let lf = LandingFrame::new(&site_m, 1.0);
        let t = 123.0;
        let rot = mcmf_to_mci(t, 0.3);
        let up = site_m.normalize();
        let p_m = site_m + up * 20.0;
        let w = omega_moon_mci();
        let r = rot * p_m;
        let v = rot * (up * -1.0 + w.cross(&p_m));
        let g = PdGains::from_period(30.0, 1.0);
        let cmd = terminal(&r, &v, &(rot * site_m), t, 0.3, &lf, 1.0, 0.5, &g, 10.0, &Vec3::zeros());
        assert!(cmd.a_mci.norm() < 2e-5, "{}", cmd.a_mci.norm());
        // 1 m east of the site and 0.1 m/s too slow: K_r·1 and K_vz·0.1 appear on their axes.
        let r2 = rot * (p_m + lf.lf_to_mcmf * Vec3::new(1.0, 0.0, 0.0));
        let v2 = rot * (up * -0.9 + w.cross(&(p_m + lf.lf_to_mcmf * Vec3::new(1.0, 0.0, 0.0))));
        let cmd2 = terminal(&r2, &v2, &(rot * site_m), t, 0.3, &lf, 1.0, 0.5, &g, 10.0, &Vec3::zeros());
        let a_lf = lf.lf_to_mcmf.transpose() * rot.transpose() * cmd2.a_mci;
        assert!((a_lf.x + g.kp).abs() < 1e-4 && (a_lf.z + 0.05).abs() < 1e-4, "{a_lf:?}");
    }

    #[test]
    fn site_relative_target_moves_with_the_site_estimate() {
        use interfaces::constants::R_MOON_M;
        use interfaces::conventions::site_mcmf;
        let site_m = site_mcmf(0.0, 0.5, R_MOON_M);
        let lf = LandingFrame::new(&site_m, core::f64::consts::FRAC_PI_2);
        let site_i = mcmf_to_mci(10.0, 0.0) * site_m;
        let d = Vec3::new(-1368.0, 0.0, 412.0);
        let a = target_mci(&site_i, 10.0, 60.0, 0.0, &lf, &d, &Vec3::zeros(), &Vec3::zeros());
        let shift = Vec3::new(30.0, -20.0, 5.0);
        let b = target_mci(&(site_i + shift), 10.0, 60.0, 0.0, &lf, &d, &Vec3::zeros(), &Vec3::zeros());
        // A site shift moves the target by the same shift rotated through ω·50 s (≈1.3e-4 rad).
        assert!(((b.r_mci - a.r_mci) - shift).norm() < 1e-3 * shift.norm());
        // Zero surface-relative velocity → the target co-rotates: |v| = ω |p_xy|.
        let p = mcmf_to_mci(60.0, 0.0).transpose() * a.r_mci;
        let expect = interfaces::constants::OMEGA_MOON_RAD_S * (p.x * p.x + p.y * p.y).sqrt();
        assert!((a.v_mci.norm() - expect).abs() < 1e-9);
    }
}
