//! Thrust command along the fixed engine axis (Eqs. 4.3-4.5) and the attitude steering law
//! (Eqs. 4.10-4.12 with erratum 3: the torque is `I (Kθ Δθ + Kω (ω_cmd − ω̂))`, not `I⁻¹(…)`).

use crate::config::PdGains;
use crate::{Mat3, Quat, Vec3};
use interfaces::conventions::dcm_mci_to_body;
use interfaces::errmodel::{ErrorParams, remove_errors};

/// Two-body gravity (Eq. 3.53) and its gradient (Eq. 3.34): the shared definitions.
pub use interfaces::gravity::{gradient as gravity_gradient, point_mass as gravity};

/// The thrust command and the quantities the steering law needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThrustCmd {
    /// Ideal thrust acceleration, body (Eq. 4.3) \[m/s²\].
    pub a_ideal_body: Vec3,
    /// Commanded thrust acceleration along the engine axis (Eq. 4.5), body \[m/s²\]. Never points
    /// against the engine axis: a negative projection is commanded as zero.
    pub a_cmd_body: Vec3,
}

/// Eqs. 4.3-4.5: `â_ideal = e⁻¹(T̂ [a_guid − g(r̂) − ĝ_d], ξ̂_thr)`, `â_cmd = i_eng (i_engᵀ â_ideal)`.
pub fn thrust_command(
    a_guid_mci: &Vec3,
    r_hat_mci: &Vec3,
    g_d_hat_mci: &Vec3,
    q_hat_body_to_mci: &Quat,
    xi_thr_hat: &ErrorParams,
    engine_axis_body: &Vec3,
) -> ThrustCmd {
    let t_bi = dcm_mci_to_body(q_hat_body_to_mci);
    let a_ideal_body = remove_errors(&(t_bi * (a_guid_mci - gravity(r_hat_mci) - g_d_hat_mci)), xi_thr_hat);
    let along = engine_axis_body.dot(&a_ideal_body).max(0.0);
    ThrustCmd { a_ideal_body, a_cmd_body: engine_axis_body * along }
}

/// Rate at which the ideal thrust direction turns, MCI \[rad/s\]: `ω = î × ȧ / ‖a‖` with
/// `ȧ = j_guid − G_r v̂` (the derivative of `a_guid − g(r̂)`). This is the closed-loop choice of
/// ω_cmd the thesis describes after Eq. 4.11, made flight-implementable by using the guidance
/// law's own jerk; on the reference it equals the nominal turn rate that Eq. 4.12 feeds forward.
pub fn ideal_direction_rate_mci(a_ideal_mci: &Vec3, jerk_guid_mci: &Vec3, r_hat_mci: &Vec3, v_hat_mci: &Vec3) -> Vec3 {
    let an = a_ideal_mci.norm();
    if an < 1e-9 {
        return Vec3::zeros();
    }
    let adot = jerk_guid_mci - gravity_gradient(r_hat_mci) * v_hat_mci;
    (a_ideal_mci / an).cross(&adot) / an
}

/// The steering law (Eqs. 4.10-4.11, erratum 3): turn the engine axis onto the desired thrust
/// direction `d_body` (unit), tracking the commanded rate `omega_cmd_body`:
/// `M = I (Kθ (i_eng × d) + Kω (ω_cmd − ω̂))`. Roll about the engine axis is only rate-damped
/// (the thesis' uncontrolled degree of freedom).
pub fn steering_torque(
    d_body: &Vec3,
    omega_cmd_body: &Vec3,
    omega_hat_body: &Vec3,
    inertia_body: &Mat3,
    gains: &PdGains,
    engine_axis_body: &Vec3,
) -> Vec3 {
    let dtheta = engine_axis_body.cross(d_body);
    inertia_body * (dtheta * gains.kp + (omega_cmd_body - omega_hat_body) * gains.kd)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PdGains;

    #[test]
    fn gravity_gradient_matches_central_differences() {
        let r = Vec3::new(1.2e6, -0.9e6, 0.5e6);
        let g = gravity_gradient(&r);
        for k in 0..3 {
            let mut e = Vec3::zeros();
            e[k] = 10.0;
            let fd = (gravity(&(r + e)) - gravity(&(r - e))) / 20.0;
            // |G| ~ 1e-6 s⁻²; truncation h²|g'''| ~ 1e2·1e-18, round-off 1e-16·1.6/10 ~ 1e-17.
            assert!((fd - g.column(k)).norm() < 1e-14);
        }
    }

    #[test]
    fn thrust_is_projected_on_the_engine_axis() {
        let q = Quat::from_scaled_axis(Vec3::new(0.1, -0.3, 0.2));
        let r = Vec3::new(1.75e6, 0.0, 0.0);
        let axis = Vec3::x();
        let a_guid = gravity(&r) + q * Vec3::new(3.0, 0.4, -0.2);
        let c = thrust_command(&a_guid, &r, &Vec3::zeros(), &q, &ErrorParams::ZERO, &axis);
        assert!((c.a_ideal_body - Vec3::new(3.0, 0.4, -0.2)).norm() < 1e-12);
        assert!((c.a_cmd_body - Vec3::new(3.0, 0.0, 0.0)).norm() < 1e-12);
        let back = thrust_command(&(gravity(&r) - q * axis), &r, &Vec3::zeros(), &q, &ErrorParams::ZERO, &axis);
        assert_eq!(back.a_cmd_body, Vec3::zeros());
    }

    /// Single-axis closed loop of the steering law on a rigid body (Euler's equation about one
    /// principal axis): a 0.1 rad step in the desired direction.
    fn step_response() -> ([f64; 2001], f64) {
        let gains = PdGains::from_period(10.0, 1.0);
        let inertia = Mat3::from_diagonal(&Vec3::new(1.2e5, 1.0e5, 0.9e5));
        let axis = Vec3::x();
        let (mut theta, mut omega) = (0.0_f64, 0.0_f64); // rotation about body z
        let target = 0.1_f64;
        let dt = 0.01;
        let mut out = [0.0; 2001];
        let mut peak = 0.0_f64;
        for slot in out.iter_mut() {
            *slot = theta;
            peak = peak.max(theta);
            // Desired direction in body axes: the target direction seen from the rotated body.
            let err = target - theta;
            let d_body = Vec3::new(libm::cos(err), libm::sin(err), 0.0);
            let m = steering_torque(&d_body, &Vec3::zeros(), &Vec3::new(0.0, 0.0, omega), &inertia, &gains, &axis);
            // Semi-implicit Euler on θ̈ = M_z / I_zz.
            omega += m.z / inertia[(2, 2)] * dt;
            theta += omega * dt;
        }
        (out, peak)
    }

    #[test]
    fn steering_step_response_has_the_designed_character() {
        // P = 10 s, ζ = 1: critically damped, ωn = 0.628 rad/s. The linear step response is
        // 1 − (1 + ωn t) e^{−ωn t}: no overshoot; 2 % settling at ωn t = 5.83, i.e. 9.3 s, and
        // 5 % settling at ωn t = 4.74, i.e. 7.5 s. The thesis' "≈ 6.4 s" is 4/(ζωn), the
        // under-damped rule of thumb; the exact ζ = 1 times are checked here instead.
        let (theta, peak) = step_response();
        let target = 0.1;
        // No overshoot beyond the sin(err) ≈ err linearization and integration error (1e-4).
        assert!(peak < target * (1.0 + 1e-4), "peak {peak}");
        let wn = 2.0 * core::f64::consts::PI / 10.0;
        for (k, th) in theta.iter().enumerate().step_by(50) {
            let t = k as f64 * 0.01;
            let lin = target * (1.0 - (1.0 + wn * t) * libm::exp(-wn * t));
            // Semi-implicit Euler at 0.01 s and the sin() nonlinearity (0.17 % at 0.1 rad):
            // 5e-4 rad absolute.
            assert!((th - lin).abs() < 5e-4, "t {t}: {th} vs {lin}");
        }
        let settle = |band: f64| {
            let mut last_out = 0;
            for (k, th) in theta.iter().enumerate() {
                if (th - target).abs() > band * target {
                    last_out = k;
                }
            }
            last_out as f64 * 0.01
        };
        assert!((settle(0.02) - 5.834 / wn).abs() < 0.15, "2% settling {}", settle(0.02));
        assert!((settle(0.05) - 4.744 / wn).abs() < 0.15, "5% settling {}", settle(0.05));
    }
}
