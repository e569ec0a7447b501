//! Scenario parameter types: everything a run needs, in configuration units (the unit is the last
//! part of each field name), with a validating check that names the bad field.
//!
//! The file format is TOML (parsed in `sim::scenario`); unknown fields are errors. The embedded
//! `baseline` preset holds every parameter of the thesis baseline (Tables 8.1-8.3 with the errata
//! of `docs/thesis-notes.md` applied).

mod actuators;
mod environment;
mod epoch;
mod gnc;
mod mission;
mod sensors;
mod validation;
mod verdict;

pub use actuators::{ActuatorsConfig, MainEngineConfig, TorquerConfig};
pub use environment::{
    DsnConfig, EnvironmentConfig, GravityDisturbanceConfig, InitialConditionsConfig, MapErrorConfig, RandomAccelConfig,
};
pub use epoch::UtcEpoch;
pub use gnc::{ControlConfig, GuidanceConfig, GuidanceLaw, NavigationConfig, PhaseConfig, TerminalConfig};
pub use mission::{MoonConfig, OrbitConfig, PdiConfig, PdiTrigger, SiteConfig, StartConfig, TimeConfig, VehicleConfig};
pub use sensors::{
    AccelerometerConfig, AltimeterConfig, GyroConfig, HdaConfig, SensorsConfig, StarTrackerConfig, TerrainBiasConfig,
    TrnConfig, VelocimeterConfig,
};
pub use validation::ScenarioError;
pub use verdict::VerdictConfig;

use serde::{Deserialize, Serialize};

/// A complete scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, shown in reports.
    pub name: heapless::String<64>,
    /// Rates and run limits.
    pub time: TimeConfig,
    /// Moon orientation at the epoch.
    pub moon: MoonConfig,
    /// Landing site.
    pub site: SiteConfig,
    /// Descent orbit at the start of the run. Required, but unused when `start` is given.
    pub orbit: OrbitConfig,
    /// The state at flight time 0 on the final approach, relative to the site, instead of the
    /// orbit's. Optional: absent, the run starts on `orbit`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<StartConfig>,
    /// Vehicle mass properties and engine geometry.
    pub vehicle: VehicleConfig,
    /// Powered-descent-initiation trigger.
    pub pdi: PdiConfig,
    /// Guidance phases, laws and targets.
    pub guidance: GuidanceConfig,
    /// Attitude steering law.
    pub control: ControlConfig,
    /// Environment error processes (Table 8.1).
    pub environment: EnvironmentConfig,
    /// Initial-condition uncertainties (Table 8.1, erratum 2 applied).
    pub initial_conditions: InitialConditionsConfig,
    /// Sensors (Table 8.2).
    pub sensors: SensorsConfig,
    /// Actuators (Table 8.2).
    pub actuators: ActuatorsConfig,
    /// Onboard navigation filter.
    pub navigation: NavigationConfig,
    /// The limits a run is judged against.
    pub verdict: VerdictConfig,
}

/// A time-correlated first-order Markov (ECRV) parameter: steady-state σ and time constant.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Markov {
    /// Steady-state 1σ, in the unit the parent field names.
    pub sigma: f64,
    /// Correlation time τ \[s\].
    pub tau_s: f64,
}
