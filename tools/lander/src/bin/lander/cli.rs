//! The command line's grammar: the subcommands and their arguments (clap).

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(name = "lander", version, about = "Lunar powered-descent GN&C: reference trajectory, analysis and runs")]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub cmd: Cmd,
}

#[derive(Subcommand, Debug)]
pub enum Cmd {
    /// Fly the noise-free, perfectly navigated reference descent and print its event table.
    Reference(ReferenceArgs),
    /// One dispersed closed-loop run: every error source on, the flight software navigating
    /// itself. Prints touchdown (truth), navigation error, ΔV, PDI time and sensor counts.
    Run(RunArgs),
    /// Linear covariance analysis along the reference: true dispersions, true navigation errors and
    /// the onboard covariance (Eqs. 2.61-2.63), with the PDI trigger modelled by covariance shaping.
    Lincov(LincovArgs),
    /// Error budget: LinCov with one error-source group on at a time (IMU, star tracker,
    /// altimeter, TRN, velocimeter, actuators, gravity, initial conditions, site), each group's 3σ
    /// at PDI, start of terminal descent and touchdown, and the root-sum-square check.
    Budget(BudgetArgs),
    /// Trade study: a set of LinCov runs over scenario variations, in parallel, tabulated like
    /// the thesis (multi-parameter: Table 8.5; thrust-accel: Table 8.4; trn-altitude: section 8.3;
    /// inertial-nav: Tables 7.1-7.2).
    Trade(TradeArgs),
    /// Monte Carlo campaign: N dispersed runs in parallel, ensemble statistics and the filter's
    /// NEES/NIS consistency. Run i equals `lander run --seed S --run i`.
    Mc(McArgs),
    /// Software in the loop: the plant, the flight-software host and the recorder as separate
    /// processes over iceoryx2, lockstepped; the navigation error checked live against the
    /// filter's 3-sigma and a LinCov envelope. Same seed and run as `lander run`, same result.
    Sil(sil::supervisor::SilArgs),
    /// Summary and plots of a SIL recording (also of one whose recorder died).
    Report(ReportArgs),
    /// Run the flight software again on a recording's sensor frames and check every command bit
    /// for bit.
    Replay(ReplayArgs),
    /// Rewrite a recording whose recorder died (no summary, no footer) as a complete, indexed
    /// MCAP file that every reader opens: the same scenario, metadata and messages, up to the last
    /// record the recorder completed. Refuses a complete or a corrupt input and an existing OUT.
    Recover(RecoverArgs),
    /// Benchmark the flight-software partition's step time and whole-run wall time.
    Bench(BenchArgs),
    /// Scenario presets and design.
    Scenario(ScenarioArgs),
    /// Every table and figure of the thesis' chapters 7 and 8 the project computes (Tables 7.3,
    /// 8.6, 8.7; Figs. 7.1, 8.3-8.8) into one directory: Markdown tables laid out like the
    /// thesis', SVG and PNG figures, the JSON behind each and an index naming what produced each.
    Thesis(ThesisArgs),
    /// Fault campaign: N runs, each with a seeded random schedule of faults (dropouts, non-finite,
    /// malformed, 10σ and 1000σ outliers, stale, duplicate, reordered and future-dated frames,
    /// process kills), and a table per fault kind. Exit 1 if any run panicked, hung, went
    /// non-finite, left an unreadable recording or had a kill go undetected.
    Faults(FaultsArgs),
}

#[derive(Args, Debug)]
pub struct ThesisArgs {
    /// Output directory (created if need be).
    #[arg(long)]
    pub out: PathBuf,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
}

#[derive(Args, Debug)]
pub struct ReferenceArgs {
    /// Scenario TOML file or embedded preset name (default: the embedded baseline).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Print a machine-readable summary instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write the full time history (every minor frame) to this CSV file.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write SVG figures (altitude against range, the final approach, thrust and pitch) here.
    #[arg(long)]
    pub plots: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    /// Scenario TOML file or embedded preset name (default: the embedded baseline).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Campaign seed.
    #[arg(long)]
    pub seed: u64,
    /// Run index within the campaign (streams derive from seed and run alone).
    #[arg(long, default_value_t = 0)]
    pub run: u64,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct LincovArgs {
    /// Scenario TOML file or embedded preset name (default: the embedded baseline).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Print the whole analysis as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the time history (3σ per axis, every block) to this CSV file.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Do not shape the covariance at a range-triggered PDI (the trigger's time slip ignored).
    #[arg(long)]
    pub no_shaping: bool,
    /// Write SVG figures (3σ magnitudes and LVLH components of dispersions and navigation
    /// errors, ΔV, with and without the PDI trigger) into this directory.
    #[arg(long)]
    pub plots: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct BudgetArgs {
    /// Scenario TOML file or embedded preset name (default: the embedded baseline).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Print the budget as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct TradeArgs {
    /// multi-parameter, thrust-accel, trn-altitude, inertial-nav, map-correlation or
    /// final-approach (section 7.2: 3,360 + 672 cases).
    #[arg(long)]
    pub study: String,
    /// final-approach only: Table 7.4's case 1 (one HDA scan at the start, 3,360 runs) or 2
    /// (scans every 10 s in a slant-range window, 672 runs); both if absent.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub case: Option<u8>,
    /// final-approach only: write the Fig. 7.2-like figure (SVG and PNG) into this directory.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Scenario TOML file or preset name the variations start from (default: the study's preset:
    /// chapter7 for inertial-nav, baseline for the others).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Print the results as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also write the table to this CSV file.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

#[derive(Args, Debug)]
pub struct McArgs {
    /// Number of runs.
    #[arg(long, required_unless_present = "merge")]
    pub runs: Option<u64>,
    /// Campaign seed.
    #[arg(long, required_unless_present = "merge")]
    pub seed: Option<u64>,
    /// Scenario TOML file or embedded preset name (default: the embedded baseline).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run only shard I of K (runs with index ≡ I mod K), written to --out.
    #[arg(long, value_name = "I/K")]
    pub shard: Option<String>,
    /// Print the statistics as JSON.
    #[arg(long)]
    pub json: bool,
    /// Directory for the shard file; for a whole campaign or a merge also campaign.json (what
    /// --json prints), runs.parquet and statistics.parquet.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Merge shard files (or directories of them) instead of running.
    #[arg(long, num_args = 1..)]
    pub merge: Vec<PathBuf>,
    /// Also run LinCov on the scenario and compare: LinCov 3σ, campaign 3σ, ratio, the
    /// interval N runs allow, verdict per row, and the filter's consistency (NEES, NIS: actual σ
    /// over claimed σ); the exit code is 1 if any row disagrees; the rows are tested
    /// family-wise, see --family-alpha.
    #[arg(long)]
    pub compare: bool,
    /// Relative linearization allowance added to each side of the comparison's intervals.
    #[arg(long, default_value_t = 0.05)]
    pub allowance: f64,
    /// Probability that a campaign agreeing with LinCov fails any row of `--compare`: every row
    /// is tested at the Šidák level for it (the baseline's 34 σ rows and 7 filter-consistency
    /// rows at 0.05: z = 3.23 per row).
    #[arg(long, default_value_t = 0.05)]
    pub family_alpha: f64,
    /// Test each row of `--compare` alone at this standard normal quantile instead (1.96: 95 %
    /// per row).
    #[arg(long)]
    pub per_row_z: Option<f64>,
    /// Write SVG figures overlaying the runs' navigation errors and dispersions on the LinCov
    /// ±3σ and the filter's own ±3σ into this directory (runs LinCov; not with --merge).
    #[arg(long)]
    pub plots: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The MCAP recording.
    pub file: PathBuf,
    /// Write SVG figures (navigation error with its envelopes, ΔV, thrust) here.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct RecoverArgs {
    /// The recording whose recorder died.
    pub input: PathBuf,
    /// The recovered file (must not exist).
    pub output: PathBuf,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The MCAP recording.
    pub file: PathBuf,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Scenario TOML file or embedded preset name (default: the embedded baseline).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Timed full runs.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Benchmark LinCov instead: structured against dense over a window of this many seconds,
    /// and whole runs.
    #[arg(long)]
    pub lincov: Option<f64>,
    /// Benchmark the trade studies, the error budget and the final approach study instead: their
    /// cases on shared recordings against every case a run of its own (about 20 minutes on two
    /// cores, most of it the final approach study's 4,032 cases one by one).
    #[arg(long, conflicts_with = "lincov")]
    pub studies: bool,
    /// Fuzz every decoder (sensor frame, actuator command, shard, recording, scenario) with this
    /// many seeded mutants each, timed against reads of the valid inputs; fails on any panic.
    #[arg(long, conflicts_with_all = ["lincov", "studies"])]
    pub fuzz: Option<u64>,
}

#[derive(Args, Debug)]
pub struct FaultsArgs {
    /// Scenario TOML file or embedded preset name (default: the embedded baseline).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Runs.
    #[arg(long, default_value_t = 50)]
    pub runs: u64,
    /// Campaign seed (run I flies the dispersions of `lander run --seed S --run I`).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the campaign (table and every run's outcome) as JSON.
    #[arg(long)]
    pub json: bool,
    /// A run that has not ended after this many seconds of wall time is counted as hung.
    #[arg(long, default_value_t = 600.0)]
    pub timeout_s: f64,
    /// Runs flown at once (default: the machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Keep the SIL runs' recordings in this directory (default: a temporary one, removed).
    #[arg(long)]
    pub keep: Option<PathBuf>,
    /// Fly the in-process runs with the filter's strict invariants on: a covariance fault panics
    /// (and is counted as a panic) instead of being counted and repaired.
    #[arg(long)]
    pub strict_invariants: bool,
}

#[derive(Args, Debug)]
pub struct ScenarioArgs {
    /// What to do with scenarios.
    #[command(subcommand)]
    pub cmd: ScenarioCmd,
}

#[derive(Subcommand, Debug)]
pub enum ScenarioCmd {
    /// Print an embedded preset as an editable TOML file.
    Show {
        /// Preset name.
        name: String,
    },
    /// List the embedded presets.
    List,
    /// Check a scenario file and report the first problem.
    Check {
        /// Scenario TOML file.
        file: PathBuf,
    },
    /// Recompute the site, coast attitude and guidance targets that reproduce the section 8.1
    /// profile, and print them as TOML to paste into the scenario; or, with `--final-approach`,
    /// design a section 7.2 final approach and print the whole scenario file.
    Design {
        /// Scenario TOML file or preset name (default: the embedded baseline; with
        /// `--final-approach`, chapter 7's).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Altitude at PDI, reached before perilune \[km\] (default: section 8.1's 22.65 km;
        /// chapter 7's trajectory: 17.5 km).
        #[arg(long, conflicts_with = "final_approach")]
        pdi_altitude_km: Option<f64>,
        /// Design a final approach of section 7.2 (Tables 7.4, 7.5) instead: a start at slant
        /// range R₀ from the site on a straight line of flight-path angle γ flown at a constant
        /// thrust acceleration to a hover gate 30 m above the site, then the terminal descent. The
        /// whole scenario is printed.
        #[arg(long)]
        final_approach: bool,
        #[command(flatten)]
        approach: FinalApproachArgs,
    },
}

/// The case of `lander scenario design --final-approach`.
#[derive(Args, Debug)]
pub struct FinalApproachArgs {
    /// Flight-path angle γ below the horizontal, 5 ..= 90 \[deg\] (thesis: 15, 30, 45, 60, 75, 90).
    #[arg(long, requires = "final_approach", required_if_eq("final_approach", "true"))]
    pub flight_path_angle_deg: Option<f64>,
    /// Thrust acceleration, 1.01 ..= 3 \[lunar g\] (thesis: 1.05, 1.1, 1.2, 1.3, 1.4, 1.5, 2.0).
    #[arg(long, requires = "final_approach", required_if_eq("final_approach", "true"))]
    pub thrust_accel_g: Option<f64>,
    /// Initial slant range from the site, 100 ..= 5000 \[m\] (thesis: 2000 ... 100).
    #[arg(long, requires = "final_approach", required_if_eq("final_approach", "true"))]
    pub slant_range_m: Option<f64>,
    /// Velocimeter of Table 7.5.
    #[arg(long, value_enum, default_value = "lidar", requires = "final_approach")]
    pub velocimeter: VelocimeterArg,
    /// Velocimeter cut-off altitude (Table 7.4): the specification's (Table 7.5) or 30 m.
    #[arg(long, value_enum, default_value = "specification", requires = "final_approach")]
    pub velocimeter_cutoff: CutoffArg,
    /// Initial velocity error, 3σ per axis, 0 ..= 10 \[m/s\] (Table 7.4: 0.3 or 0.6, case 1;
    /// 0.1, case 2).
    #[arg(long, default_value_t = 0.3, requires = "final_approach")]
    pub initial_velocity_3sigma_m_s: f64,
    /// The HDA imager's scans (Table 7.4): `once` (case 1: one scan at the start) or `LO-HI`, a
    /// scan every 10 s while the slant range to the site is inside LO ..= HI m (case 2: 30-500,
    /// 30-2000, 250-500, 250-2000).
    #[arg(long, default_value = "once", requires = "final_approach")]
    pub hda: String,
}

/// `--velocimeter`.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum VelocimeterArg {
    /// JPL TDS Doppler radar.
    Radar,
    /// LaRC Doppler lidar.
    Lidar,
}

/// `--velocimeter-cutoff`.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum CutoffArg {
    /// The specification's minimum operating altitude (radar 5 m, lidar 2 m).
    Specification,
    /// 30 m.
    #[value(name = "30")]
    Thirty,
}
