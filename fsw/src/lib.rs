//! `fsw`: the flight-software partition. `no_std`, no `alloc`, fixed-size state, bounded loops,
//! integer time. It never sees the truth: every function takes the navigation estimate.
//!
//! * [`config`]: the partition's configuration, derived once from a scenario.
//! * [`guidance`]: targets relative to the estimated site and the guidance laws.
//! * [`control`]: thrust command along the fixed engine axis and the attitude steering law.
//! * [`trigger`]: the three PDI range definitions, their partials, and the trigger.
//! * [`reference`]: the onboard reference trajectory that PD guidance corrects about.
//! * [`gnc`]: the phase sequencer tying them together, one call per minor frame.
#![no_std]
#![warn(
    clippy::std_instead_of_core,
    clippy::std_instead_of_alloc,
    clippy::alloc_instead_of_core,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic))]

pub mod config;
pub mod control;
pub mod gnc;
pub mod guidance;
pub mod nav;
pub mod partition;
pub mod reference;
pub mod trigger;

pub use interfaces::{Mat3, Quat, Vec3};
