//! `lander`: the command line.
use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use interfaces::scenario::Scenario;
use std::io::Write;
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(name = "lander", version, about = "Lunar powered-descent GN&C: reference trajectory, analysis and runs")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Fly the noise-free, perfectly navigated reference descent and print its event table.
    Reference {
        /// Scenario TOML file (default: the embedded baseline).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Print a machine-readable summary instead of the table.
        #[arg(long)]
        json: bool,
        /// Write the full time history (every minor frame) to this CSV file.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Write SVG figures (altitude against range, the final approach, thrust and pitch) here.
        #[arg(long)]
        plots: Option<PathBuf>,
    },
    /// One dispersed closed-loop run: every error source on, the flight software navigating
    /// itself. Prints touchdown (truth), navigation error, ΔV, PDI time and sensor counts.
    Run {
        /// Scenario TOML file (default: the embedded baseline).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Campaign seed.
        #[arg(long)]
        seed: u64,
        /// Run index within the campaign (streams derive from seed and run alone).
        #[arg(long, default_value_t = 0)]
        run: u64,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Linear covariance analysis along the reference: true dispersions, true navigation errors and
    /// the onboard covariance (Eqs. 2.61-2.63), with the PDI trigger modelled by covariance shaping.
    Lincov {
        /// Scenario TOML file (default: the embedded baseline).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Print the whole analysis as JSON.
        #[arg(long)]
        json: bool,
        /// Write the time history (3σ per axis) as lincov.csv in this directory.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Do not shape the covariance at a range-triggered PDI (the trigger's time slip ignored).
        #[arg(long)]
        no_shaping: bool,
        /// Write SVG figures (3σ magnitudes and LVLH components of dispersions and navigation
        /// errors, ΔV, with and without the PDI trigger) into this directory.
        #[arg(long)]
        plots: Option<PathBuf>,
    },
    /// Error budget: LinCov with one error-source group on at a time (IMU, star tracker,
    /// altimeter, TRN, velocimeter, actuators, gravity, initial conditions, site), each group's 3σ
    /// at PDI, start of terminal descent and touchdown, and the root-sum-square check.
    Budget {
        /// Scenario TOML file (default: the embedded baseline).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Print the budget as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Trade study: a set of LinCov runs over scenario variations, in parallel, tabulated like
    /// the thesis (multi-parameter: Table 8.5; thrust-accel: Table 8.4; trn-altitude: section 8.3;
    /// inertial-nav: Tables 7.1-7.2).
    Trade {
        /// multi-parameter, thrust-accel, trn-altitude or inertial-nav.
        #[arg(long)]
        study: String,
        /// Scenario TOML file the variations start from (default: the embedded baseline).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Print the results as JSON.
        #[arg(long)]
        json: bool,
        /// Also write the table to this CSV file.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Monte Carlo campaign: N dispersed runs in parallel, ensemble statistics and the filter's
    /// NEES/NIS consistency. Run i equals `lander run --seed S --run i`.
    Mc {
        /// Number of runs.
        #[arg(long, required_unless_present = "merge")]
        runs: Option<u64>,
        /// Campaign seed.
        #[arg(long, required_unless_present = "merge")]
        seed: Option<u64>,
        /// Scenario TOML file (default: the embedded baseline).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Run only shard I of K (runs with index ≡ I mod K), written to --out.
        #[arg(long, value_name = "I/K")]
        shard: Option<String>,
        /// Print the statistics as JSON.
        #[arg(long)]
        json: bool,
        /// Directory for the shard file (and, unsharded, campaign.json).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Merge shard files (or directories of them) instead of running.
        #[arg(long, num_args = 1..)]
        merge: Vec<PathBuf>,
        /// Also run LinCov on the scenario and compare: LinCov 3σ, campaign 3σ, ratio, the
        /// interval N runs allow, verdict per row (the exit code is 1 if any row disagrees).
        #[arg(long)]
        compare: bool,
        /// Relative linearization allowance added to each side of the comparison's intervals.
        #[arg(long, default_value_t = 0.05)]
        allowance: f64,
        /// Write SVG figures overlaying the runs' navigation errors and dispersions on the LinCov
        /// ±3σ and the filter's own ±3σ into this directory (runs LinCov; not with --merge).
        #[arg(long)]
        plots: Option<PathBuf>,
    },
    /// Software in the loop: the plant, the flight-software host and the recorder as separate
    /// processes over iceoryx2, lockstepped; the navigation error checked live against the
    /// filter's 3-sigma and a LinCov envelope. Same seed and run as `lander run`, same result.
    Sil(sil::supervisor::SilArgs),
    /// Summary and plots of a SIL recording (also of one whose recorder died).
    Report {
        /// The MCAP recording.
        file: PathBuf,
        /// Write SVG figures (navigation error with its envelopes, ΔV, thrust) here.
        #[arg(long)]
        plots: Option<PathBuf>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run the flight software again on a recording's sensor frames and check every command bit
    /// for bit.
    Replay {
        /// The MCAP recording.
        file: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Benchmark the flight-software partition's step time and whole-run wall time.
    Bench {
        /// Scenario TOML file (default: the embedded baseline).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Timed full runs.
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Benchmark LinCov instead: structured against dense over a window of this many seconds,
        /// and whole runs.
        #[arg(long)]
        lincov: Option<f64>,
        /// Benchmark the trade studies and the error budget instead: their cases on one shared
        /// recording against every case a run of its own (about 4 minutes).
        #[arg(long, conflicts_with = "lincov")]
        studies: bool,
    },
    /// Scenario presets and design.
    Scenario {
        #[command(subcommand)]
        cmd: ScenarioCmd,
    },
}

#[derive(Subcommand, Debug)]
enum ScenarioCmd {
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
    /// profile, and print them as TOML to paste into the scenario.
    Design {
        /// Scenario TOML file (default: the embedded baseline).
        #[arg(long)]
        scenario: Option<PathBuf>,
    },
}

fn load(path: &Option<PathBuf>) -> Result<Scenario> {
    Ok(match path {
        Some(p) => sim::scenario::load_file(p)?,
        None => sim::scenario::load_preset("baseline")?,
    })
}

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}

fn run() -> Result<()> {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Reference { scenario, json, csv, plots } => {
            let s = load(&scenario)?;
            let traj = harness::closed_loop::fly_reference(&s)?;
            let sum = report::text::summarize(&s, &traj);
            if let Some(path) = csv {
                report::text::write_csv(&s, &traj, &path).with_context(|| format!("writing {}", path.display()))?;
            }
            if let Some(dir) = plots {
                for p in report::plots::reference_plots(&s, &traj, &dir)? {
                    eprintln!("wrote {}", p.display());
                }
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&sum)?);
            } else {
                print!("{}", report::text::event_table(&sum));
                print!("{}", report::text::summary_text(&sum));
            }
            if !sum.landed {
                anyhow::bail!("the reference did not reach touchdown within time.max_flight_time_s");
            }
        }
        Cmd::Run { scenario, seed, run, json } => {
            let s = load(&scenario)?;
            let r = harness::run::run_dispersed(&s, seed, run, &mut |_| {})?;
            let sum = &r.summary;
            if json {
                println!("{}", serde_json::to_string_pretty(sum)?);
            } else {
                print!("{}", report::text::run_text(sum));
            }
            if !sum.landed {
                anyhow::bail!("the run did not reach touchdown within time.max_flight_time_s");
            }
        }
        Cmd::Lincov { scenario, json, csv, no_shaping, plots } => {
            let s = load(&scenario)?;
            let every = if plots.is_some() { 2.0 } else { 10.0 };
            let opts =
                covariance::Options { shaping: !no_shaping, sample_every_s: every, ..covariance::Options::default() };
            let l = covariance::run(&s, &opts)?;
            if let Some(dir) = &plots {
                // The same reference with PDI on the clock at the reference PDI time.
                let mut st = s.clone();
                st.pdi.trigger = interfaces::scenario::PdiTrigger::Time;
                st.pdi.time_s = l.t_pdi_s - 1e-3;
                let u = covariance::run(&st, &opts)?;
                for p in report::plots::lincov_plots(&l, Some(&u), dir)? {
                    eprintln!("wrote {}", p.display());
                }
            }
            if let Some(dir) = csv {
                std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
                let path = dir.join("lincov.csv");
                std::fs::write(&path, report::lincov::csv(&l))
                    .with_context(|| format!("writing {}", path.display()))?;
                eprintln!("wrote {}", path.display());
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&l)?);
            } else {
                print!("{}", report::lincov::event_table(&l));
            }
        }
        Cmd::Budget { scenario, json } => {
            let s = load(&scenario)?;
            let b = covariance::budget::budget(&s, &covariance::Options::default())?;
            if json {
                println!("{}", serde_json::to_string_pretty(&b)?);
            } else {
                print!("{}", covariance::budget::text(&b));
            }
        }
        Cmd::Trade { study, scenario, json, csv, threads } => {
            let s = load(&scenario)?;
            let st = covariance::trade::Study::from_name(&study)?;
            let n = covariance::trade::case_count(st, &s)?;
            let bar = indicatif::ProgressBar::new(n as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix} [{bar:30}] {pos}/{len} cases, {elapsed} elapsed, eta {eta}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            bar.set_prefix(st.name());
            let t0 = std::time::Instant::now();
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads.unwrap_or(0)).build()?;
            let r =
                pool.install(|| covariance::trade::run_study(st, &s, &covariance::Options::default(), &|| bar.inc(1)))?;
            bar.finish_and_clear();
            eprintln!("{} cases in {:.1} s", r.cases.len(), t0.elapsed().as_secs_f64());
            if let Some(path) = csv {
                std::fs::write(&path, covariance::trade::csv(&r))
                    .with_context(|| format!("writing {}", path.display()))?;
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                print!("{}", covariance::trade::text(&r));
            }
        }
        Cmd::Mc { runs, seed, scenario, threads, shard, json, out, merge, compare, allowance, plots } => {
            if let Some(t) = threads {
                rayon::ThreadPoolBuilder::new().num_threads(t).build_global()?;
            }
            let stats = if !merge.is_empty() {
                Some(analysis::mc::merge(&merge)?)
            } else {
                let s = load(&scenario)?;
                let (runs, seed) = (runs.unwrap_or(0), seed.unwrap_or(0));
                let (i, k) = match shard {
                    Some(text) => {
                        let parsed = text
                            .split_once('/')
                            .and_then(|(a, b)| Some((a.parse::<u64>().ok()?, b.parse::<u64>().ok()?)));
                        match parsed {
                            Some((i, k)) if k > 0 && i < k => (i, k),
                            _ => anyhow::bail!("--shard {text}: expected I/K with 0 <= I < K"),
                        }
                    }
                    None => (0, 1),
                };
                let sh = analysis::mc::run_shard(&s, seed, runs, i, k, !json)?;
                if let Some(dir) = &out {
                    let p = analysis::mc::write_shard(dir, &sh, i, k)?;
                    eprintln!("wrote {}", p.display());
                } else if k > 1 {
                    anyhow::bail!("a shard needs --out DIR to write its runs to");
                }
                if let Some(dir) = &plots {
                    if k != 1 {
                        anyhow::bail!("--plots needs the whole campaign (no --shard)");
                    }
                    let l = covariance::run(
                        &s,
                        &covariance::Options { sample_every_s: 2.0, ..covariance::Options::default() },
                    )?;
                    for p in report::plots::campaign_plots(&l, &sh.members, 50, dir)? {
                        eprintln!("wrote {}", p.display());
                    }
                }
                if k == 1 { Some(analysis::mc::statistics(sh.members, seed, runs)?) } else { None }
            };
            if let Some(st) = stats {
                if let Some(dir) = &out {
                    std::fs::write(dir.join("campaign.json"), serde_json::to_string_pretty(&st)?)?;
                }
                let cmp = if compare {
                    let s = load(&scenario)?;
                    let l = covariance::run(&s, &covariance::Options::default())?;
                    Some(analysis::compare::compare(&l, &st, 1.96, allowance))
                } else {
                    None
                };
                if json {
                    match &cmp {
                        Some(c) => println!(
                            "{}",
                            serde_json::to_string_pretty(&serde_json::json!({"campaign": st, "comparison": c}))?
                        ),
                        None => println!("{}", serde_json::to_string_pretty(&st)?),
                    }
                } else {
                    print!("{}", analysis::mc::stats_text(&st));
                    if let Some(c) = &cmp {
                        print!("\n{}", analysis::compare::text(c));
                    }
                }
                if cmp.is_some_and(|c| !c.all_agree()) {
                    std::process::exit(1);
                }
            }
        }
        Cmd::Sil(args) => {
            let sum = sil::supervisor::run(&args)?;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&sum)?);
            } else {
                print!("{}", sil::supervisor::summary_text(&sum));
            }
            if sum.exit_code != 0 {
                std::process::exit(sum.exit_code);
            }
        }
        Cmd::Report { file, plots, json } => {
            let r = sil::replay::report(&file, plots.as_deref())?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                print!("{}", sil::replay::report_text(&r));
            }
        }
        Cmd::Replay { file, json } => {
            let r = sil::replay::replay(&file)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                println!(
                    "replay of {}: {} commands, {} identical bit for bit, {} held frames, first mismatch: {}, digest {}{}",
                    file.display(),
                    r.commands,
                    r.identical,
                    r.held,
                    r.first_mismatch.map_or("none".to_owned(), |k| format!("frame {k}")),
                    r.commands_digest,
                    if r.recording_complete { "" } else { " (incomplete recording)" }
                );
            }
            if r.first_mismatch.is_some() || r.commands == 0 {
                anyhow::bail!("replay did not reproduce the recorded commands");
            }
        }
        Cmd::Bench { scenario, json, studies: true, .. } => {
            let s = load(&scenario)?;
            let b = analysis::bench::studies_bench(&s)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&b)?);
            } else {
                print!("{}", analysis::bench::studies_bench_text(&b));
            }
        }
        Cmd::Bench { scenario, runs, json, lincov: Some(window), .. } => {
            let s = load(&scenario)?;
            let b = analysis::bench::lincov_bench(&s, window)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&b)?);
            } else {
                print!("{}", analysis::bench::lincov_bench_text(&b));
            }
            let _ = runs;
        }
        Cmd::Bench { scenario, runs, json, lincov: None, .. } => {
            let s = load(&scenario)?;
            let b = analysis::bench::bench(&s, runs)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&b)?);
            } else {
                print!("{}", analysis::bench::bench_text(&b));
            }
        }
        Cmd::Scenario { cmd } => match cmd {
            ScenarioCmd::Show { name } => {
                let text = sim::scenario::preset_text(&name).with_context(|| {
                    format!(
                        "no preset `{name}`; available: {}",
                        sim::scenario::PRESETS.iter().map(|p| p.0).collect::<Vec<_>>().join(", ")
                    )
                })?;
                std::io::stdout().write_all(text.as_bytes())?;
            }
            ScenarioCmd::List => {
                for (n, _) in sim::scenario::PRESETS {
                    println!("{n}");
                }
            }
            ScenarioCmd::Check { file } => {
                let s = sim::scenario::load_file(&file)?;
                println!("{}: ok (scenario `{}`)", file.display(), s.name);
            }
            ScenarioCmd::Design { scenario } => {
                let s = load(&scenario)?;
                let d = analysis::design::design(&s, &analysis::design::SECTION_8_1)?;
                print!("{}", report::text::design_toml(&d));
            }
        },
    }
    Ok(())
}
