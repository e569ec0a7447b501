//! `fsw`: the flight-software partition. `no_std`, no `alloc`, fixed-size state, bounded loops,
//! integer time. It never sees the truth: every function takes the navigation estimate.
//!
//! * [`partition`]: one step per minor frame, from a sensor frame to an actuator command and
//!   telemetry: input checks, navigation, guidance, command.
//! * [`clock`]: the partition's time base: which frames it accepts by their index and time, and
//!   how it re-synchronises when the source's clock moves.
//! * [`observe`]: what the partition reports as it steps, to an observer (LinCov's recording;
//!   the flight build passes none).
//! * [`nav`]: the 91-state error-state extended Kalman filter and its measurement models.
//! * [`gnc`]: the phase sequencer tying guidance, the PDI trigger and the command together.
//! * [`guidance`]: targets relative to the estimated site and the guidance laws.
//! * [`control`]: thrust command along the fixed engine axis and the attitude steering law.
//! * [`trigger`]: the three PDI range definitions, their partials, and the trigger.
//! * [`reference`](mod@reference): the onboard reference trajectory that PD guidance corrects about.
//! * [`config`]: the partition's configuration, derived once from a scenario.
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

pub mod clock;
pub mod config;
pub mod control;
pub mod gnc;
pub mod guidance;
pub mod nav;
pub mod observe;
pub mod partition;
pub mod reference;
pub mod trigger;

pub use interfaces::{Mat3, Quat, Vec3};
