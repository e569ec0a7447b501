//! `covariance`: linear covariance analysis (LinCov) of the closed-loop powered descent, after
//! Moesser (2010) chapters 2.3, 5 and 6: one deterministic run that predicts the dispersions, the
//! navigation errors and the onboard covariance that a Monte Carlo campaign of the same flight
//! software and plant would show.
//!
//! It linearizes the real code: the plant's truth models ([`sim`]) and the flight software's
//! onboard models ([`fsw`]) are called, never copied; the reference is the noise-free closed loop
//! of the real partition on the noise-free plant, which the analysis listens to as it flies.
//!
//! * [`engine`]: one LinCov run: the recording of the reference, the frame maps, the replay of
//!   the covariance steps with a case's error levels, the records, a kept recording ([`Tape`]).
//! * [`budget`]: the error budget, one error-source group at a time on one recording.
//! * [`trade`]: the trade studies, their cases on shared recordings.
//! * [`layout`]: the augmented state `[δx; δx̂; δm]` and its fast/coupled/slow split.
//! * [`lin`]: central differences of the flight software's and the plant's functions.
//! * [`sources`]: the error-source groups a run switches on.
//! * [`mm`]: the dense matrix products the maps are composed with.

// Index loops over matrix rows and columns read like the equations they implement.
#![allow(clippy::needless_range_loop)]

pub mod budget;
pub mod engine;
pub mod layout;
pub mod lin;
pub mod mm;
pub mod names;
pub mod sources;
pub mod trade;

pub use engine::{Event, LinCov, Options, Record, ReferenceFlight, Tape, reference_flight, reference_pdi_time, run};
