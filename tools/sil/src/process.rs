//! What every child process shares at start and end: its command-line arguments (domain,
//! scenario, which run), the scenario it loads, and the lines it writes to the supervisor
//! (`ready`, then `report {json}`).

use anyhow::Result;
use interfaces::scenario::Scenario;
use std::path::{Path, PathBuf};

/// What every child process is told: its domain and the scenario.
#[derive(clap::Args, Debug, Clone)]
pub struct ChildArgs {
    /// iceoryx2 domain of the run.
    #[arg(long)]
    pub domain: String,
    /// Scenario TOML file or embedded preset name (default: the embedded baseline).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
}

/// Which run of which campaign.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct RunId {
    /// Campaign seed (the run equals `lander run --seed N --run I`).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run index within the campaign.
    #[arg(long, default_value_t = 0)]
    pub run: u64,
}

/// The scenario from a file (or an embedded preset's name) or the embedded baseline.
pub fn load_scenario(path: Option<&Path>) -> Result<Scenario> {
    Ok(match path {
        Some(p) => sim::scenario::load_file_or_preset(p)?,
        None => sim::scenario::load_preset("baseline")?,
    })
}

/// Writes the line that tells the supervisor a child is ready (all its ports exist).
pub fn announce_ready() -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready")?;
    out.flush()?;
    Ok(())
}

/// Writes a child's final report, one JSON line prefixed `report `.
pub fn announce_report<T: serde::Serialize>(report: &T) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    writeln!(out, "report {}", serde_json::to_string(report)?)?;
    out.flush()?;
    Ok(())
}
