//! `harness`: the closed loop, written once. The flight software as every run builds it (the
//! partition configured from the scenario, starting from the ground's initial estimate:
//! [`flight_software`], [`initial_estimate`]), the plant side of the frame loop with its contact
//! rule and stopping rule ([`run::PlantLoop`], [`contact`]), what a run keeps of each frame and its
//! summary ([`run::RunRecord`]), the dispersed run in process ([`run::run_dispersed`]), and the
//! perfectly navigated reference ([`closed_loop`]). `lander run`, Monte Carlo, the SIL processes,
//! LinCov's reference and the tests all fly these.
//!
//! * [`run`]: the dispersed loop (plant side, analysis side, digests, summary).
//! * [`closed_loop`]: guidance and control on the truth with every error off (the reference
//!   trajectory and its onboard table), and site-relative kinematics for reports.
//! * [`verdict`]: the run judged against the scenario's limits (contact, health), with the exit
//!   code that says which failed.

use anyhow::{Result, bail};
use fsw::nav::Estimate;
use fsw::partition::{Partition, PartitionConfig};
use interfaces::Vec3;
use interfaces::errmodel::ErrorParams;
use interfaces::scenario::Scenario;
use sim::plant::nominal_initial_state;

pub mod closed_loop;
pub mod labels;
pub mod run;
pub mod verdict;

/// The ground's initial state vector for the filter: the nominal initial state, nominal site,
/// zero error parameters (what every run's filter starts from).
pub fn initial_estimate(s: &Scenario) -> Estimate {
    let x = nominal_initial_state(s);
    let site = sim::site::Site::from_scenario(s);
    let z = ErrorParams::ZERO;
    Estimate {
        r_site: site.r_mci(0.0),
        map: Vec3::zeros(),
        r: x.r_mci,
        v: x.v_mci,
        q: x.q_body_to_mci,
        omega: x.omega_body,
        gyro: z,
        star: Vec3::zeros(),
        torq: z,
        thr: z,
        velm: z,
        trn: z,
        acc: z,
        alt: Vec3::zeros(),
        g_d: Vec3::zeros(),
        hda: z,
        dv: 0.0,
    }
}

/// The flight software of a run: the partition configured from the scenario, starting from the
/// ground's initial state vector. Every loop (in process, the SIL flight-software host, `lander
/// replay`, LinCov's reference) builds it here, so they fly the same code from the same state.
pub fn flight_software(s: &Scenario) -> Result<Partition<'static>> {
    let cfg = PartitionConfig::from_scenario(s);
    if cfg.gnc.needs_reference() {
        bail!("PD guidance needs the onboard reference table; the partition runs flown here use the polynomial laws");
    }
    Partition::new(cfg, initial_estimate(s), None)
        .map_err(|e| anyhow::anyhow!("the flight software refused its configuration: {e}"))
}

/// Contact: in a frame flown under power, the height above the true site, `h0` at the frame's
/// start and `h1` at its end, reaches zero. The frame at whose end every run (and LinCov's
/// reference) ends.
pub fn contact(h0: f64, h1: f64) -> bool {
    h0 > 0.0 && h1 <= 0.0
}
