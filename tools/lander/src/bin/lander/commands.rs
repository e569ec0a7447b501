//! The subcommands, one function each (`lander mc` is in `mc`).

use crate::cli::{
    BenchArgs, BudgetArgs, LincovArgs, RecoverArgs, ReferenceArgs, ReplayArgs, ReportArgs, RunArgs, ScenarioArgs,
    ScenarioCmd, ThesisArgs, TradeArgs,
};
use anyhow::{Context, Result, bail};
use interfaces::scenario::Scenario;
use std::io::Write;
use std::path::PathBuf;

/// Writes `text` to standard output. An error (a reader that left, a full disk) is returned, not
/// a panic: `main` says what failed, and exits quietly when the reader simply left.
pub fn out(text: &str) -> Result<()> {
    let mut o = std::io::stdout().lock();
    o.write_all(text.as_bytes()).and_then(|()| o.flush()).context("writing to standard output")
}

/// The scenario of `path`, or the embedded baseline.
pub fn load(path: &Option<PathBuf>) -> Result<Scenario> {
    load_or(path, "baseline")
}

/// The scenario `path` names (a file, or an embedded preset's name where no such file exists),
/// else the preset `default`.
pub fn load_or(path: &Option<PathBuf>, default: &str) -> Result<Scenario> {
    Ok(match path {
        Some(p) => sim::scenario::load_file_or_preset(p)?,
        None => sim::scenario::load_preset(default)?,
    })
}

/// `lander reference`.
pub fn reference(a: ReferenceArgs) -> Result<()> {
    let s = load(&a.scenario)?;
    let traj = harness::closed_loop::fly_reference(&s)?;
    let sum = report::text::summarize(&s, &traj);
    if let Some(path) = a.csv {
        report::text::write_csv(&s, &traj, &path).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(dir) = a.plots {
        for p in report::plots::svg_and_png(|ext| report::plots::reference_plots_as(&s, &traj, &dir, ext))? {
            eprintln!("wrote {}", p.display());
        }
    }
    if a.json {
        out(&(serde_json::to_string_pretty(&sum)? + "\n"))?;
    } else {
        out(&report::text::event_table(&sum))?;
        out(&report::text::summary_text(&sum))?;
    }
    if !sum.landed {
        bail!("{}", harness::closed_loop::not_landed_cause(&s, &traj));
    }
    Ok(())
}

/// `lander run`.
pub fn run(a: RunArgs) -> Result<()> {
    let s = load(&a.scenario)?;
    let r = harness::run::run_dispersed(&s, a.seed, a.run, &mut |_| {})?;
    let sum = &r.summary;
    if a.json {
        out(&(serde_json::to_string_pretty(sum)? + "\n"))?;
    } else {
        out(&report::text::run_text(sum))?;
    }
    exit_on_verdict(&sum.verdict, "the run")
}

/// Ends the process with the verdict's exit code (after saying on standard error which limits
/// failed) if the verdict failed.
pub fn exit_on_verdict(v: &harness::verdict::Verdict, what: &str) -> Result<()> {
    if !v.pass {
        for f in &v.failures {
            eprintln!("{what} failed its verdict: {}: {}", f.limit, f.text);
        }
        std::process::exit(v.exit_code);
    }
    Ok(())
}

/// `lander lincov`.
pub fn lincov(a: LincovArgs) -> Result<()> {
    let s = load(&a.scenario)?;
    let every = if a.plots.is_some() { 2.0 } else { 10.0 };
    let opts = covariance::Options { shaping: !a.no_shaping, sample_every_s: every, ..covariance::Options::default() };
    let l = covariance::run(&s, &opts)?;
    if let Some(dir) = &a.plots {
        // The same reference with PDI on the clock at the reference PDI time.
        let mut st = s.clone();
        st.pdi.trigger = interfaces::scenario::PdiTrigger::Time;
        st.pdi.time_s = l.t_pdi_s - 1e-3;
        let u = covariance::run(&st, &opts)?;
        for p in report::plots::svg_and_png(|ext| report::plots::lincov_plots_as(&l, Some(&u), dir, ext))? {
            eprintln!("wrote {}", p.display());
        }
    }
    if let Some(path) = a.csv {
        std::fs::write(&path, report::lincov::csv(&l)).with_context(|| format!("writing {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    if a.json {
        out(&(serde_json::to_string_pretty(&l)? + "\n"))?;
    } else {
        out(&report::lincov::event_table(&l))?;
    }
    if l.event(covariance::Event::Touchdown).is_none() {
        let traj = harness::closed_loop::fly_reference(&s)?;
        bail!("no analysis to contact: {}", harness::closed_loop::not_landed_cause(&s, &traj));
    }
    Ok(())
}

/// `lander budget`.
pub fn budget(a: BudgetArgs) -> Result<()> {
    let s = load(&a.scenario)?;
    let b = covariance::budget::budget(&s, &covariance::Options::default())?;
    if a.json {
        out(&(serde_json::to_string_pretty(&b)? + "\n"))?;
    } else {
        out(&covariance::budget::text(&b))?;
    }
    Ok(())
}

/// `lander trade`.
pub fn trade(a: TradeArgs) -> Result<()> {
    if a.study == "final-approach" {
        return final_approach_study(&a);
    }
    anyhow::ensure!(a.case.is_none() && a.plots.is_none(), "--case and --plots are for --study final-approach");
    let st = covariance::trade::Study::from_name(&a.study)?;
    let s = load_or(&a.scenario, st.preset())?;
    let n = covariance::trade::case_count(st, &s)?;
    let bar = indicatif::ProgressBar::new(n as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} cases, {elapsed} elapsed, eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_prefix(st.name());
    let t0 = std::time::Instant::now();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(a.threads.unwrap_or(0)).build()?;
    let r = pool.install(|| covariance::trade::run_study(st, &s, &covariance::Options::default(), &|| bar.inc(1)))?;
    bar.finish_and_clear();
    eprintln!("{} cases in {:.1} s", r.cases.len(), t0.elapsed().as_secs_f64());
    if let Some(path) = a.csv {
        std::fs::write(&path, covariance::trade::csv(&r)).with_context(|| format!("writing {}", path.display()))?;
    }
    if a.json {
        out(&(serde_json::to_string_pretty(&r)? + "\n"))?;
    } else {
        out(&covariance::trade::text(&r))?;
    }
    Ok(())
}

/// `lander trade --study final-approach`: the section 7.2 study on chapter 7's preset (or the
/// scenario given), every case LinCov of its designed final approach, references shared per
/// trajectory.
fn final_approach_study(a: &TradeArgs) -> Result<()> {
    use analysis::approach_study::{self, Which};
    let base = load_or(&a.scenario, "chapter7")?;
    let which = match a.case {
        Some(1) => Which::One,
        Some(_) => Which::Two,
        None => Which::Both,
    };
    let cases = approach_study::cases(which);
    let bar = indicatif::ProgressBar::new(cases.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} cases, {elapsed} elapsed, eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_prefix("final-approach");
    let t0 = std::time::Instant::now();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(a.threads.unwrap_or(0)).build()?;
    let study =
        pool.install(|| approach_study::run(&base, &cases, true, &approach_study::options(), &|| bar.inc(1)))?;
    bar.finish_and_clear();
    eprintln!("{} cases in {:.1} s", study.rows.len(), t0.elapsed().as_secs_f64());
    if let Some(path) = &a.csv {
        std::fs::write(path, approach_study::csv(&study)).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(dir) = &a.plots {
        for f in report::plots::final_approach_plots(&study, dir)? {
            eprintln!("wrote {}", f.display());
        }
    }
    if a.json {
        out(&(serde_json::to_string_pretty(&study)? + "\n"))?;
    } else {
        out(&approach_study::text(&study))?;
    }
    Ok(())
}

/// `lander sil`.
pub fn sil(a: sil::supervisor::SilArgs) -> Result<()> {
    let sum = sil::supervisor::run(&a)?;
    if a.json {
        out(&(serde_json::to_string_pretty(&sum)? + "\n"))?;
    } else {
        out(&sil::supervisor::summary_text(&sum))?;
    }
    if sum.exit_code != 0 {
        std::process::exit(sum.exit_code);
    }
    Ok(())
}

/// Exit status of `lander report` and `lander replay` on an incomplete recording (read and
/// reviewed up to its last complete record); a corrupt one is an error (2).
pub const INCOMPLETE_RECORDING: i32 = 3;

/// `lander report`: 0 on a complete, valid recording; [`INCOMPLETE_RECORDING`] on an incomplete
/// one, after its report; an error on a corrupt one.
pub fn report(a: ReportArgs) -> Result<()> {
    let r = sil::replay::report(&a.file, a.plots.as_deref())?;
    if a.json {
        out(&(serde_json::to_string_pretty(&r)? + "\n"))?;
    } else {
        out(&sil::replay::report_text(&r))?;
    }
    if !r.complete {
        eprintln!("{}: {}", a.file.display(), r.verdict);
        std::process::exit(INCOMPLETE_RECORDING);
    }
    Ok(())
}

/// `lander recover`: 0 when OUT was written.
pub fn recover(a: RecoverArgs) -> Result<()> {
    let r = sil::recording::recover(&a.input, &a.output)?;
    if a.json {
        out(&(serde_json::to_string_pretty(&r)? + "\n"))?;
    } else {
        let last = r.last_flight_time_s.map_or("no message".to_owned(), |t| format!("flight time {t:.3} s"));
        out(&format!(
            "recovered {} messages (up to {last}) from {} ({}; {} bytes after the last complete record lost) into {}, \
             digest {}\n",
            r.messages, r.input, r.input_verdict, r.input_bytes_lost, r.output, r.digest
        ))?;
    }
    Ok(())
}

/// `lander replay`: 0 when the recording is complete and valid and every command is reproduced;
/// an error when a command is not reproduced or the recording is corrupt; otherwise (every
/// command of an incomplete recording reproduced) [`INCOMPLETE_RECORDING`].
pub fn replay(a: ReplayArgs) -> Result<()> {
    let r = sil::replay::replay(&a.file)?;
    if a.json {
        out(&(serde_json::to_string_pretty(&r)? + "\n"))?;
    } else {
        out(&format!(
            "replay of {}: {} commands, {} identical bit for bit, {} held frames, first mismatch: {}, digest {}{}\n",
            a.file.display(),
            r.commands,
            r.identical,
            r.held,
            r.first_mismatch.map_or("none".to_owned(), |k| format!("frame {k}")),
            r.commands_digest,
            if r.recording_complete { "" } else { " (incomplete recording)" }
        ))?;
    }
    if r.first_mismatch.is_some() || r.commands == 0 {
        bail!("replay did not reproduce the recorded commands");
    }
    if !r.recording_complete {
        eprintln!("{}: {}", a.file.display(), r.verdict);
        std::process::exit(INCOMPLETE_RECORDING);
    }
    Ok(())
}

/// `lander bench`: the studies, LinCov, or the partition and whole runs.
pub fn bench(a: BenchArgs) -> Result<()> {
    let s = load(&a.scenario)?;
    let text = if let Some(inputs) = a.fuzz {
        let rows = sil::fuzz::bench(inputs, 1)?;
        let panics: u64 = rows.iter().map(|r| r.report.panics).sum();
        let text = if a.json { serde_json::to_string_pretty(&rows)? + "\n" } else { sil::fuzz::bench_text(&rows) };
        if panics > 0 {
            out(&text)?;
            bail!("{panics} decoder panics");
        }
        text
    } else if a.studies {
        let b = analysis::bench::studies_bench(&s)?;
        if a.json { serde_json::to_string_pretty(&b)? + "\n" } else { analysis::bench::studies_bench_text(&b) }
    } else if let Some(window) = a.lincov {
        let b = analysis::bench::lincov_bench(&s, window)?;
        if a.json { serde_json::to_string_pretty(&b)? + "\n" } else { analysis::bench::lincov_bench_text(&b) }
    } else {
        let b = analysis::bench::bench(&s, a.runs)?;
        if a.json { serde_json::to_string_pretty(&b)? + "\n" } else { analysis::bench::bench_text(&b) }
    };
    out(&text)?;
    Ok(())
}

/// `lander thesis`.
pub fn thesis(a: ThesisArgs) -> Result<()> {
    let t0 = std::time::Instant::now();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(a.threads.unwrap_or(0)).build()?;
    let arts = pool.install(|| {
        report::thesis::write(&a.out, &|step| eprintln!("[{:5.1} s] {step}", t0.elapsed().as_secs_f64()))
    })?;
    eprintln!("{} files in {} in {:.1} s", arts.len() + 1, a.out.display(), t0.elapsed().as_secs_f64());
    out(&report::thesis::index(&arts))?;
    Ok(())
}

/// `lander scenario`.
pub fn scenario(a: ScenarioArgs) -> Result<()> {
    match a.cmd {
        ScenarioCmd::Show { name } => {
            let text = sim::scenario::preset_text(&name).with_context(|| {
                format!(
                    "no preset `{name}`; available: {}",
                    sim::scenario::PRESETS.iter().map(|p| p.0).collect::<Vec<_>>().join(", ")
                )
            })?;
            out(text)?;
        }
        ScenarioCmd::List => {
            for (n, _) in sim::scenario::PRESETS {
                out(&format!("{n}\n"))?;
            }
        }
        ScenarioCmd::Check { file } => {
            let s = sim::scenario::load_file(&file)?;
            out(&format!("{}: ok (scenario `{}`)\n", file.display(), s.name))?;
        }
        ScenarioCmd::Design { scenario, final_approach: true, approach, .. } => {
            out(&final_approach(&scenario, &approach)?)?;
        }
        ScenarioCmd::Design { scenario, pdi_altitude_km, .. } => {
            let s = load(&scenario)?;
            let mut spec = analysis::design::SECTION_8_1;
            if let Some(h) = pdi_altitude_km {
                if !(h.is_finite() && h > 0.0) {
                    anyhow::bail!("--pdi-altitude-km must be a finite altitude > 0 km, not {h}");
                }
                spec.pdi_altitude_m = h * 1e3;
            }
            let d = analysis::design::design(&s, &spec)?;
            out(&report::text::design_toml(&d))?;
        }
    }
    Ok(())
}

/// `--hda once` or `--hda LO-HI`.
fn hda_scans(v: &str) -> Result<analysis::design::HdaScans> {
    use analysis::design::HdaScans;
    if v == "once" {
        return Ok(HdaScans::Once);
    }
    let parsed = v.split_once('-').and_then(|(lo, hi)| Some((lo.parse::<f64>().ok()?, hi.parse::<f64>().ok()?)));
    match parsed {
        Some((min_m, max_m)) => Ok(HdaScans::Window { min_m, max_m }),
        None => anyhow::bail!("--hda {v:?}: allowed `once` or a slant-range window `LO-HI` in metres, e.g. 30-500"),
    }
}

/// `lander scenario design --final-approach`: the whole designed scenario as TOML, checked by
/// loading it back.
fn final_approach(scenario: &Option<PathBuf>, a: &crate::cli::FinalApproachArgs) -> Result<String> {
    use crate::cli::{CutoffArg, VelocimeterArg};
    use analysis::design::{Cutoff, FinalApproachSpec, Velocimeter};
    let base = load_or(scenario, "chapter7")?;
    let need = |v: Option<f64>, flag: &str| v.with_context(|| format!("--final-approach needs {flag}"));
    let spec = FinalApproachSpec {
        flight_path_angle_deg: need(a.flight_path_angle_deg, "--flight-path-angle-deg")?,
        thrust_accel_g: need(a.thrust_accel_g, "--thrust-accel-g")?,
        slant_range_m: need(a.slant_range_m, "--slant-range-m")?,
        velocimeter: match a.velocimeter {
            VelocimeterArg::Radar => Velocimeter::Radar,
            VelocimeterArg::Lidar => Velocimeter::Lidar,
        },
        cutoff: match a.velocimeter_cutoff {
            CutoffArg::Specification => Cutoff::Specification,
            CutoffArg::Thirty => Cutoff::Thirty,
        },
        initial_velocity_3sigma_m_s: a.initial_velocity_3sigma_m_s,
        hda: hda_scans(&a.hda)?,
    };
    // The spec's field names, as the flags spell them.
    spec.validate().map_err(|e| anyhow::anyhow!("--{}", e.to_string().replace('_', "-")))?;
    let s = analysis::design::final_approach(&base, &spec)?;
    let text = sim::scenario::to_toml(&s).map_err(anyhow::Error::msg)?;
    let again = sim::scenario::parse("designed scenario", &text)?;
    anyhow::ensure!(again == s, "the designed scenario does not read back as itself");
    Ok(format!(
        "# {}: designed by `lander scenario design --final-approach` (the thesis' section 7.2, Tables 7.4-7.5;\n\
         # see `analysis::design::final_approach`).\n{text}",
        s.name
    ))
}
