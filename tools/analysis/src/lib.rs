//! `analysis`: what is computed from many runs of the closed loop or from LinCov, beyond one
//! run's summary.
//!
//! * [`mc`]: Monte Carlo campaigns in parallel, their shards and merge, ensemble statistics on the
//!   grid and at events, the filter's NEES/NIS consistency and its gate.
//! * [`compare`]: LinCov against a campaign, row by row, with the interval the campaign's size
//!   allows.
//! * [`design`]: the reference design (site placement, coast attitude, guidance targets) that
//!   reproduces the thesis' section 8.1 profile.
//! * [`faults`]: the fault campaign's schedules, the faulty bus between plant and partition, the
//!   in-process flight under faults and the table per fault kind (`lander faults`).
//! * [`approach_study`]: the final approach navigation study (thesis section 7.2, Tables
//!   7.4-7.5, Fig. 7.2), 4,032 LinCov cases on shared references (`lander trade --study
//!   final-approach`).
//! * [`tables`]: a campaign's per-run table and tidy statistics (with LinCov's σ beside them)
//!   as Parquet.
//! * [`bench`](mod@bench): the partition's step time by frame class, LinCov's structured arithmetic against
//!   the dense one, whole runs and studies (`lander bench`).

pub mod approach_study;
pub mod bench;
pub mod compare;
pub mod design;
pub mod faults;
pub mod mc;
pub mod tables;
