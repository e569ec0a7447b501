//! `sim`: the plant. Truth 6-DOF dynamics about the rotating Moon ([`dynamics`]), Keplerian orbits
//! and the analytic propagation used to check the integrator ([`orbit`]), the landing site
//! ([`site`]), and scenario loading with the embedded presets ([`scenario`]).
//!
//! The plant never calls flight code; the closed loop is assembled in `tools`.

pub mod dynamics;
pub mod linear;
pub mod orbit;
pub mod plant;
pub mod processes;
pub mod random;
pub mod scenario;
pub mod sensors;
pub mod site;

pub use interfaces::{Mat3, Quat, Vec3};
