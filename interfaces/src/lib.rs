//! `interfaces`: everything that crosses a boundary between the flight software (`fsw`), the plant
//! (`sim`), the analysis (`covariance`) and the tools.
//!
//! * [`constants`]: Moon constants and unit conversions (`docs/thesis-notes.md`, "Constants").
//! * [`conventions`]: the frame, quaternion and time conventions, written down once.
//! * [`errmodel`]: the error-introduction function e(z, ξ) and its inverse (thesis Eqs. 3.10-3.14,
//!   3.54-3.57), shared by the plant (which applies errors) and the flight software (which removes
//!   its estimate of them).
//! * [`errspec`]: the error model of a scenario in SI units, shared by plant and filter, with the
//!   rules and values of the measurement-model switches near the site.
//! * [`gravity`]: the point-mass gravity both sides use.
//! * [`msgs`]: the messages, one type each: plain-old-data payloads that the in-process loop, the
//!   SIL shared memory (iceoryx2 `ZeroCopySend` with the `ipc` feature) and the recordings carry.
//! * [`wire`]: each message's check (what its type cannot express), and the payloads only the SIL
//!   connections carry.
//! * [`scenario`]: the scenario parameter types and their validation.
//! * [`serde_arrays`]: serde for fixed arrays longer than serde's own.
//!
//! The crate is `no_std` and allocation-free so that the flight software can depend on it.
#![no_std]
#![warn(clippy::std_instead_of_core, clippy::std_instead_of_alloc, clippy::alloc_instead_of_core)]

pub mod constants;
pub mod conventions;
pub mod errmodel;
pub mod errspec;
pub mod gravity;
pub mod msgs;
pub mod scenario;
pub mod serde_arrays;
pub mod wire;

pub use nalgebra;

/// 3-vector of `f64` used throughout.
pub type Vec3 = nalgebra::Vector3<f64>;
/// 3×3 matrix of `f64` used throughout.
pub type Mat3 = nalgebra::Matrix3<f64>;
/// Unit quaternion; see [`conventions`] for what it means.
pub type Quat = nalgebra::UnitQuaternion<f64>;
