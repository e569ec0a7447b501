//! `report`: what a reviewer reads. Text tables and CSV of the reference, a run and a LinCov
//! analysis, and SVG figures of the reference, LinCov, a campaign against LinCov and a recorded
//! run.
//!
//! * [`text`]: the reference's event table and summary, its per-frame CSV, a designed scenario as
//!   TOML, a run's summary.
//! * [`lincov`]: LinCov's event table and time-history CSV.
//! * [`plots`]: the SVG figures.
//! * [`thesis`]: every table and figure of the thesis' chapters 7-8 the project computes, into one
//!   directory (`lander thesis`).

pub mod lincov;
pub mod plots;
pub mod text;
pub mod thesis;
