//! Onboard navigation: a continuous-discrete extended Kalman filter in error-state form over the
//! filter state of thesis Table 3.1 (unused slots dropped, 82 states), and the final approach's HDA imager
//! (section 7.2): 91 states.
//!
//! # State and error definitions
//!
//! The estimate ([`Estimate`]) holds the full nonlinear state; the covariance is that of the error
//! `δx = x_true ⊖ x̂`: additive for every vector and parameter, and body-side for attitude,
//! `q_true = q̂ · exp(δθ)` (thesis Eq. 3.28). Index layout ([`idx`]): the 16 "core" states that
//! have dynamics first (site, position, velocity, attitude, rate, ΔV), then the 75 Markov
//! parameters (map error, gyro ξ, star-tracker alignment, torquer ξ, thrust ξ, velocimeter ξ,
//! TRN ξ, accelerometer ξ, altimeter scale/bias/terrain, gravity disturbance, HDA ξ).
//!
//! # Rate groups
//!
//! * every minor frame (50 Hz): the state is propagated with the compensated IMU increments
//!   (Eqs. 3.51-3.57, 3.64), the gyro correction of Eqs. 3.68-3.73 is applied to state and
//!   covariance, and the frame's transition matrix and process noise are accumulated in block
//!   form (16×16 core, 16×12 coupling to the accelerometer ξ and g_d, 75 diagonal Markov
//!   factors); the frame's transition is the exact Jacobian of the frame's propagation;
//! * every `covariance_divider` frames (1 s): `P ← Φ P Φᵀ + Q` with the accumulated blocks. The
//!   Markov factors are the exact `exp(−∫λ dt)` (Eqs. 3.35-3.43; λ = v⊥/d for distance-correlated
//!   parameters) and their noise the exact `σ²(1 − exp(−2∫λ dt))`;
//! * measurement updates (Joseph form, Eq. 2.44, evaluated in factored O(n²m) form) when a sample
//!   arrives; sensor periods are multiples of the covariance period, so they fall on its epochs.

mod covariance_check;
mod filter;
mod markov;
mod measurement;
mod propagation;
mod state;
mod transition;

pub use covariance_check::{CovarianceFault, check_covariance};
pub use filter::{Filter, IntervalState, UpdateOutcome, set_strict_invariants, strict_invariants};
pub use markov::{MarkovModel, surface_speed};
pub use measurement::{Prediction, altimeter_model, hda_model, star_tracker_model, trn_model, velocimeter_model};
pub use propagation::{ImuData, propagate_state};
pub use state::{COUPLED, CoreMat, Coupling, Cov, ErrVec, Estimate, N, NC, NK, NP, idx};
pub use transition::{CoreTransition, frame_transition, frame_transition_blocks};
