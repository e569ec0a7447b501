//! Truth 6-DOF dynamics (thesis Eqs. 3.15-3.18, 3.23, 5.8) and the fixed-step RK4 integrator.
//!
//! * translation: `ṙ = v`, `v̇ = −μ r/r³ + g_d + T_bi e(â_cmd, ξ_thr) + w_v` (Eq. 3.16);
//! * rotation: `ω̇ = I⁻¹ [e(M̂_cmd, ξ_trq) − ω × I ω] + w_ω` (Eq. 3.18);
//! * attitude: the Hamilton form of `q̇ = ½ ω' ⊗ q` (Eq. 3.23; see `interfaces::conventions`);
//! * ΔV: `ΔV̇ = ‖a_thr‖` (Eq. 5.8).
//!
//! Inputs (the commanded thrust acceleration and torque, the gravity disturbance, the actuator
//! errors and the white-noise samples) are held constant over a step (zero-order hold, as the
//! flight computer's command is). The quaternion is renormalized after every step.

use crate::{Mat3, Quat, Vec3};
use interfaces::conventions::quat_rate;
use interfaces::errmodel::{ErrorParams, apply_errors};
use nalgebra::Quaternion;

/// The truth state integrated by the plant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthState {
    /// Position, MCI \[m\].
    pub r_mci: Vec3,
    /// Velocity, MCI \[m/s\].
    pub v_mci: Vec3,
    /// Attitude, body → MCI.
    pub q_body_to_mci: Quat,
    /// Body rate relative to MCI, body \[rad/s\].
    pub omega_body: Vec3,
    /// Main-engine ΔV spent \[m/s\].
    pub dv_m_s: f64,
}

/// Inputs held over one integration step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepInputs {
    /// Commanded thrust acceleration, body \[m/s²\].
    pub thrust_cmd_body: Vec3,
    /// Commanded torque, body \[N·m\].
    pub torque_cmd_body: Vec3,
    /// Gravity disturbance g_d, MCI \[m/s²\].
    pub g_d_mci: Vec3,
    /// Main-engine errors ξ_thr (scale, misalignment, bias in m/s²).
    pub thrust_errors: ErrorParams,
    /// Torquer errors ξ_trq (scale, misalignment, bias in N·m).
    pub torque_errors: ErrorParams,
    /// Thrust white-noise sample w_thr, body \[m/s²\].
    pub thrust_noise_body: Vec3,
    /// Translational white noise w_v, MCI \[m/s²\].
    pub accel_noise_mci: Vec3,
    /// Angular white noise w_ω, body \[rad/s²\].
    pub angular_noise_body: Vec3,
}

impl StepInputs {
    /// A noise- and error-free step with the given commands.
    pub fn ideal(thrust_cmd_body: Vec3, torque_cmd_body: Vec3) -> StepInputs {
        StepInputs {
            thrust_cmd_body,
            torque_cmd_body,
            g_d_mci: Vec3::zeros(),
            thrust_errors: ErrorParams::ZERO,
            torque_errors: ErrorParams::ZERO,
            thrust_noise_body: Vec3::zeros(),
            accel_noise_mci: Vec3::zeros(),
            angular_noise_body: Vec3::zeros(),
        }
    }
}

/// Vehicle mass properties.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vehicle {
    /// Inertia tensor, body \[kg·m²\].
    pub inertia: Mat3,
    /// Its inverse.
    pub inertia_inv: Mat3,
}

impl Vehicle {
    /// From an inertia tensor (must be invertible; the scenario validation ensures it is
    /// positive definite).
    pub fn new(inertia: Mat3) -> Vehicle {
        let inertia_inv = inertia.try_inverse().unwrap_or_else(Mat3::identity);
        Vehicle { inertia, inertia_inv }
    }
}

/// Two-body gravity −μ r / r³ (Eq. 3.8 without g_d): the shared definition.
pub use interfaces::gravity::point_mass as point_mass_gravity;

#[derive(Clone, Copy)]
struct Deriv {
    r: Vec3,
    v: Vec3,
    q: Quaternion<f64>,
    w: Vec3,
    dv: f64,
}

/// True thrust acceleration in body axes for a command: `e(â_cmd, ξ_thr) + w_thr` (Eq. 4.1).
pub fn true_thrust_body(inputs: &StepInputs) -> Vec3 {
    apply_errors(&inputs.thrust_cmd_body, &inputs.thrust_errors) + inputs.thrust_noise_body
}

fn derivative(
    veh: &Vehicle,
    r: &Vec3,
    v: &Vec3,
    q: &Quaternion<f64>,
    w: &Vec3,
    a_thr_body: &Vec3,
    torque: &Vec3,
    inputs: &StepInputs,
) -> Deriv {
    let qn = Quat::new_unchecked(*q);
    let a_thr_mci = qn.transform_vector(a_thr_body);
    let v_dot = point_mass_gravity(r) + inputs.g_d_mci + a_thr_mci + inputs.accel_noise_mci;
    let w_dot = veh.inertia_inv * (torque - w.cross(&(veh.inertia * w))) + inputs.angular_noise_body;
    Deriv { r: *v, v: v_dot, q: quat_rate(q, w), w: w_dot, dv: a_thr_body.norm() }
}

/// Advances the truth state by `dt_s` with classical fourth-order Runge-Kutta.
pub fn rk4_step(veh: &Vehicle, x: &TruthState, inputs: &StepInputs, dt_s: f64) -> TruthState {
    let a_thr = true_thrust_body(inputs);
    let torque = apply_errors(&inputs.torque_cmd_body, &inputs.torque_errors);
    rk4_step_applied(veh, x, inputs, dt_s, &a_thr, &torque)
}

/// [`rk4_step`] with the true thrust acceleration `a_thr` ([`true_thrust_body`]) and the true
/// torque `torque` (`e(M̂_cmd, ξ_trq)`) of `inputs` already formed: the same arithmetic.
pub(crate) fn rk4_step_applied(
    veh: &Vehicle,
    x: &TruthState,
    inputs: &StepInputs,
    dt_s: f64,
    a_thr: &Vec3,
    torque: &Vec3,
) -> TruthState {
    let (a_thr, torque) = (*a_thr, *torque);
    let q0 = *x.q_body_to_mci.quaternion();
    let f = |r: &Vec3, v: &Vec3, q: &Quaternion<f64>, w: &Vec3| derivative(veh, r, v, q, w, &a_thr, &torque, inputs);
    let k1 = f(&x.r_mci, &x.v_mci, &q0, &x.omega_body);
    let h2 = dt_s / 2.0;
    let k2 = f(&(x.r_mci + k1.r * h2), &(x.v_mci + k1.v * h2), &(q0 + k1.q * h2), &(x.omega_body + k1.w * h2));
    let k3 = f(&(x.r_mci + k2.r * h2), &(x.v_mci + k2.v * h2), &(q0 + k2.q * h2), &(x.omega_body + k2.w * h2));
    let k4 = f(&(x.r_mci + k3.r * dt_s), &(x.v_mci + k3.v * dt_s), &(q0 + k3.q * dt_s), &(x.omega_body + k3.w * dt_s));
    let s = dt_s / 6.0;
    let q = q0 + (k1.q + k2.q * 2.0 + k3.q * 2.0 + k4.q) * s;
    let next = TruthState {
        r_mci: x.r_mci + (k1.r + k2.r * 2.0 + k3.r * 2.0 + k4.r) * s,
        v_mci: x.v_mci + (k1.v + k2.v * 2.0 + k3.v * 2.0 + k4.v) * s,
        q_body_to_mci: Quat::from_quaternion(q),
        omega_body: x.omega_body + (k1.w + k2.w * 2.0 + k3.w * 2.0 + k4.w) * s,
        dv_m_s: x.dv_m_s + (k1.dv + k2.dv * 2.0 + k3.dv * 2.0 + k4.dv) * s,
    };
    debug_assert!(next.r_mci.iter().chain(next.v_mci.iter()).all(|c| c.is_finite()), "non-finite truth state");
    next
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torque_free_rotation_conserves_momentum_and_energy() {
        // Euler's equations without torque: |I ω| in inertial space and ½ ωᵀ I ω are invariants.
        let veh = Vehicle::new(Mat3::from_diagonal(&Vec3::new(1.2e5, 1.0e5, 0.8e5)));
        let mut x = TruthState {
            r_mci: Vec3::new(2.0e6, 0.0, 0.0),
            v_mci: Vec3::new(0.0, 1500.0, 0.0),
            q_body_to_mci: Quat::identity(),
            omega_body: Vec3::new(0.05, 0.2, -0.1),
            dv_m_s: 0.0,
        };
        let h0 = x.q_body_to_mci * (veh.inertia * x.omega_body);
        let e0 = 0.5 * x.omega_body.dot(&(veh.inertia * x.omega_body));
        for _ in 0..5000 {
            x = rk4_step(&veh, &x, &StepInputs::ideal(Vec3::zeros(), Vec3::zeros()), 0.02);
        }
        let h1 = x.q_body_to_mci * (veh.inertia * x.omega_body);
        let e1 = 0.5 * x.omega_body.dot(&(veh.inertia * x.omega_body));
        // RK4 at 20 ms with |ω| 0.23 rad/s over 100 s: relative drift ~1e-10; 1e-8 bound.
        assert!((h1 - h0).norm() / h0.norm() < 1e-8, "{}", (h1 - h0).norm() / h0.norm());
        assert!(((e1 - e0) / e0).abs() < 1e-8);
        assert_eq!(x.dv_m_s, 0.0);
    }

    #[test]
    fn constant_thrust_gives_exact_dv() {
        let veh = Vehicle::new(Mat3::identity() * 1e5);
        let mut x = TruthState {
            r_mci: Vec3::new(2.0e6, 0.0, 0.0),
            v_mci: Vec3::zeros(),
            q_body_to_mci: Quat::from_scaled_axis(Vec3::new(0.3, 0.1, -0.2)),
            omega_body: Vec3::zeros(),
            dv_m_s: 0.0,
        };
        for _ in 0..100 {
            x = rk4_step(&veh, &x, &StepInputs::ideal(Vec3::new(3.0, 0.0, 0.0), Vec3::zeros()), 0.02);
        }
        assert!((x.dv_m_s - 6.0).abs() < 1e-12);
    }
}
