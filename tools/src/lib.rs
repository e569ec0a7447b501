//! `tools`: the closed-loop runner that ties the flight software to the plant in one process
//! ([`closed_loop`]), the reference-trajectory design ([`design`]), event reports ([`report`]),
//! the software-in-the-loop processes and their review ([`sil`]), and the `lander` command line
//! (`src/bin/lander.rs`; the SIL processes are `src/bin/lander-{plant,fsw,recorder}.rs`).

pub mod bench;
pub mod closed_loop;
pub mod compare;
pub mod design;
pub mod lincov_report;
pub mod mc;
pub mod plots;
pub mod report;
pub mod run;
pub mod sil;
