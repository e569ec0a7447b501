//! `tools`: the closed-loop runner that ties the flight software to the plant in one process
//! ([`closed_loop`]), the reference-trajectory design ([`design`]), event reports ([`report`]),
//! and the `lander` command line (`src/bin/lander.rs`).

pub mod bench;
pub mod closed_loop;
pub mod compare;
pub mod design;
pub mod lincov_report;
pub mod mc;
pub mod plots;
pub mod report;
pub mod run;
