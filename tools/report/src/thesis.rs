//! `lander thesis`: every table and figure of the thesis' chapters 7 and 8 that the project
//! computes, into one directory a reviewer holds next to the thesis ("Linear Covariance Analysis
//! for Lunar Powered Descent", 2010): Markdown tables laid out like the thesis', SVG and PNG figures,
//! the JSON behind each, and an index (`README.md`) naming for each the thesis item, the scenario and
//! the options that produced it.
//!
//! * Table 7.3 (section 7.1): the inertial-navigation study on the `chapter7` preset;
//! * Fig. 7.1: the inertial-only position error through the descent for each altimeter turn-on
//!   altitude of Table 7.2;
//! * Tables 8.6 and 8.7 (section 8.5): the multi-parameter study without and with the PDI
//!   trigger (the thesis' 36 cases, 18 each; its result tables are withheld in the copy we have,
//!   so the columns are those section 8.5 names: touchdown dispersions and ΔV);
//! * Figs. 8.3-8.5 (section 8.2): the baseline's dispersions, navigation errors and ΔV, with and
//!   without the trigger;
//! * Figs. 8.6-8.7 (section 8.3): ΔV and touchdown dispersions against the TRN window's upper and
//!   lower limits;
//! * Fig. 8.8 (section 8.4): the ΔV dispersion against the main engine's error level (Table 8.4
//!   as corrected).

use crate::plots::{Series, lincov_plots_as, line_plot, palette, svg_and_png};
use anyhow::{Context, Result};
use covariance::trade::{StudyResult, run_study};
use covariance::{LinCov, Options, run};
use interfaces::scenario::{PdiTrigger, Scenario};
use plotters::style::RGBColor;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// One file written, what of the thesis it is, and what produced it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Artefact {
    /// File name inside the output directory.
    pub file: String,
    /// The thesis item it reproduces.
    pub thesis: String,
    /// The scenario and options (as a `lander` command line) that produced it.
    pub produced_by: String,
}

/// Colours of up to five cases, from the Okabe-Ito palette (distinguishable in print and with the
/// common colour-vision deficiencies).
const PALETTE: [RGBColor; 5] = [palette::BLUE, palette::VERMILLION, palette::GREEN, palette::PURPLE, palette::ORANGE];

/// Writes everything into `dir` (created if need be); `progress` is told each step's name.
/// Returns the artefacts, in the index's order.
pub fn write(dir: &Path, progress: &(dyn Fn(&str) + Sync)) -> Result<Vec<Artefact>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let baseline = sim::scenario::load_preset("baseline")?;
    let chapter7 = sim::scenario::load_preset("chapter7")?;
    let opts = Options::default();
    let mut out = Vec::new();

    progress("Table 7.3 and Fig. 7.1 (inertial-navigation study, chapter7)");
    let inertial = run_study(covariance::trade::Study::InertialNav, &chapter7, &opts, &|| {})?;
    out.extend(table_7_3(dir, &inertial)?);
    out.extend(fig_7_1(dir, &chapter7, &opts)?);

    progress("Tables 8.6-8.7 (multi-parameter study)");
    let multi = run_study(covariance::trade::Study::MultiParameter, &baseline, &opts, &|| {})?;
    out.extend(tables_8_6_8_7(dir, &multi)?);

    progress("Figs. 8.3-8.5 (baseline LinCov, with and without the trigger)");
    out.extend(figs_8_3_to_8_5(dir, &baseline)?);

    progress("Figs. 8.6-8.7 (TRN-altitude study)");
    let trn = run_study(covariance::trade::Study::TrnAltitude, &baseline, &opts, &|| {})?;
    out.extend(figs_8_6_8_7(dir, &trn)?);

    progress("Fig. 8.8 (thrust-acceleration study)");
    let thrust = run_study(covariance::trade::Study::ThrustAccel, &baseline, &opts, &|| {})?;
    out.extend(fig_8_8(dir, &thrust)?);

    write_file(dir, "README.md", &index(&out))?;
    Ok(out)
}

fn write_file(dir: &Path, name: &str, text: &str) -> Result<()> {
    let p = dir.join(name);
    std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
}

fn write_json<T: Serialize>(dir: &Path, name: &str, v: &T) -> Result<()> {
    write_file(dir, name, &(serde_json::to_string_pretty(v)? + "\n"))
}

/// The index: one line per artefact.
pub fn index(arts: &[Artefact]) -> String {
    let mut s = String::from(
        "# Chapters 7 and 8, recomputed\n\n\
         Written by `lander thesis`; every number is LinCov's (3σ). Next to the thesis \"Linear Covariance \
         Analysis for Lunar Powered Descent\" (2010); the departures from it are listed in the project's \
         `docs/results.md`.\n\n| file | thesis | produced by |\n| --- | --- | --- |\n",
    );
    for a in arts {
        let _ = writeln!(s, "| `{}` | {} | `{}` |", a.file, a.thesis, a.produced_by);
    }
    s
}

/// The value named `name` of case `c`.
fn value(c: &covariance::trade::CaseResult, name: &str) -> Option<f64> {
    c.values.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
}

/// The parameter named `name` of case `c`.
fn param<'a>(c: &'a covariance::trade::CaseResult, name: &str) -> &'a str {
    c.params.iter().find(|(n, _)| n == name).map_or("", |(_, v)| v.as_str())
}

/// Table 7.3's layout: a row per location, quantity and axis, a column per variation, each cell
/// the 3σ and (after the nominal) its change from the nominal.
fn table_7_3(dir: &Path, r: &StudyResult) -> Result<Vec<Artefact>> {
    let Some(nominal) = r.cases.first() else { anyhow::bail!("the inertial-navigation study has no cases") };
    let rows: Vec<&str> =
        nominal.values.iter().map(|(n, _)| n.as_str()).filter(|n| !n.ends_with("change [%]")).collect();
    let mut md = String::from(
        "# Table 7.3: inertial navigation, relative navigation error (3σ)\n\n\
         Tables 7.1-7.2's nominal (`chapter7`: TRN off, PDI at 17.5 km) and its one-at-a-time \
         variations; in parentheses the change from the nominal.\n\n| quantity |",
    );
    for c in &r.cases {
        let _ = write!(md, " {} |", param(c, "variation"));
    }
    md.push_str("\n| --- |");
    md.push_str(&" ---: |".repeat(r.cases.len()));
    md.push('\n');
    for row in &rows {
        let _ = write!(md, "| {row} |");
        let base = row.rsplit_once(" [").map_or(*row, |(b, _)| b);
        for (k, c) in r.cases.iter().enumerate() {
            let v = value(c, row).unwrap_or(f64::NAN);
            let ch = value(c, &format!("{base} change [%]")).unwrap_or(f64::NAN);
            if k == 0 {
                let _ = write!(md, " {} |", fmt(v));
            } else {
                let _ = write!(md, " {} ({:+.1} %) |", fmt(v), ch);
            }
        }
        md.push('\n');
    }
    write_file(dir, "table-7.3.md", &md)?;
    write_json(dir, "table-7.3.json", r)?;
    let by = "lander trade --study inertial-nav --scenario chapter7".to_owned();
    Ok(vec![
        Artefact { file: "table-7.3.md".into(), thesis: "Table 7.3".into(), produced_by: by.clone() },
        Artefact { file: "table-7.3.json".into(), thesis: "Table 7.3 (data)".into(), produced_by: by },
    ])
}

/// A number with three significant figures' worth of decimals.
fn fmt(v: f64) -> String {
    match v.abs() {
        a if a >= 100.0 => format!("{v:.0}"),
        a if a >= 10.0 => format!("{v:.1}"),
        a if a >= 1.0 => format!("{v:.2}"),
        _ => format!("{v:.3}"),
    }
}

/// One time series of a figure's JSON: its points as objects keyed by the axes' labels
/// ([`covariance::names::key`]: `{"time_from_pdi_s": .., "position_error_..._m": ..}`).
#[derive(Serialize)]
struct SeriesJson {
    name: String,
    x_label: String,
    y_label: String,
    points: Vec<serde_json::Map<String, serde_json::Value>>,
}

impl SeriesJson {
    fn new(name: &str, x_label: &str, y_label: &str, points: &[(f64, f64)]) -> SeriesJson {
        let (xk, yk) = (covariance::names::key(x_label), covariance::names::key(y_label));
        let points = points
            .iter()
            .map(|(x, y)| {
                let mut m = serde_json::Map::new();
                m.insert(xk.clone(), serde_json::json!(x));
                m.insert(yk.clone(), serde_json::json!(y));
                m
            })
            .collect();
        SeriesJson { name: name.to_owned(), x_label: x_label.to_owned(), y_label: y_label.to_owned(), points }
    }
}

/// Fig. 7.1: the 3σ magnitude of the position error relative to the site through the descent for
/// each altimeter turn-on altitude of Table 7.2 (the inertial-navigation study's cases).
fn fig_7_1(dir: &Path, chapter7: &Scenario, opts: &Options) -> Result<Vec<Artefact>> {
    let t_pdi = covariance::reference_pdi_time(chapter7)?;
    let cases = covariance::trade::cases(covariance::trade::Study::InertialNav, chapter7, t_pdi)?;
    let picks: [(&str, &'static str); 4] = [
        ("altimeter on at 30 km", "altimeter on at 30 km"),
        ("altimeter on at 25 km", "altimeter on at 25 km"),
        ("nominal", "altimeter on at 20 km (nominal)"),
        ("altimeter on at 15 km", "altimeter on at 15 km"),
    ];
    let mut series = Vec::new();
    let mut json = Vec::new();
    for (k, (label, name)) in picks.iter().enumerate() {
        let c = cases
            .iter()
            .find(|c| c.params.iter().any(|(_, v)| v == label))
            .with_context(|| format!("no inertial-navigation case {label}"))?;
        let l = run(&c.scenario, opts)?;
        let points: Vec<(f64, f64)> = l
            .records
            .iter()
            .filter(|r| r.t_s >= l.t_pdi_s - 300.0)
            .map(|r| {
                let p = &r.p_true_rel;
                (r.t_s - l.t_pdi_s, 3.0 * (p[0][0] + p[1][1] + p[2][2]).max(0.0).sqrt())
            })
            .collect();
        json.push(SeriesJson::new(name, "time from PDI [s]", "position error relative to the site, 3σ [m]", &points));
        series.push(Series { name, points, color: PALETTE[k], dashed: false });
    }
    for ext in ["svg", "png"] {
        line_plot(
            &dir.join(format!("fig-7.1.{ext}")),
            "Fig. 7.1: inertial-only navigation, position error relative to the site (3σ magnitude)",
            "time from PDI [s]",
            "3σ [m]",
            &series,
            &[(0.0, "PDI")],
        )?;
    }
    write_json(dir, "fig-7.1.json", &json)?;
    let by = "lander lincov --scenario chapter7, TRN off, altimeter max_altitude_m 30/25/20/15 km".to_owned();
    Ok(vec![
        Artefact { file: "fig-7.1.svg".into(), thesis: "Fig. 7.1".into(), produced_by: by.clone() },
        Artefact { file: "fig-7.1.png".into(), thesis: "Fig. 7.1 (PNG)".into(), produced_by: by.clone() },
        Artefact { file: "fig-7.1.json".into(), thesis: "Fig. 7.1 (data)".into(), produced_by: by },
    ])
}

/// The columns of Tables 8.6-8.7: the multi-parameter study's values section 8.5 names.
const MULTI_COLUMNS: [&str; 6] = [
    "touchdown position DR [m]",
    "touchdown position CR [m]",
    "ΔV at terminal descent [m/s]",
    "ΔV at nominal touchdown [m/s]",
    "ΔV at contact [m/s]",
    "PDI time slip [s]",
];

/// Tables 8.6 and 8.7: the multi-parameter study's 18 cases without the trigger and the 18 with
/// it, a row per TRN cycle, gravity level and DSN quality.
fn tables_8_6_8_7(dir: &Path, r: &StudyResult) -> Result<Vec<Artefact>> {
    let mut out = Vec::new();
    for (file, trig, title) in [
        ("table-8.6", "none", "Table 8.6: multi-parameter study without the PDI trigger (3σ)"),
        ("table-8.7", "great circle", "Table 8.7: multi-parameter study with the great-circle PDI trigger (3σ)"),
    ] {
        let mut md = format!("# {title}\n\n| TRN cycle [s] | gravity [mGal] | DSN |");
        for c in MULTI_COLUMNS {
            let _ = write!(md, " {c} |");
        }
        md.push_str("\n| ---: | ---: | --- |");
        md.push_str(&" ---: |".repeat(MULTI_COLUMNS.len()));
        md.push('\n');
        let cases: Vec<_> = r.cases.iter().filter(|c| param(c, "trigger") == trig).collect();
        for c in &cases {
            let _ =
                write!(md, "| {} | {} | {} |", param(c, "TRN cycle [s]"), param(c, "gravity [mGal]"), param(c, "DSN"));
            for col in MULTI_COLUMNS {
                let _ = write!(md, " {} |", fmt(value(c, col).unwrap_or(f64::NAN)));
            }
            md.push('\n');
        }
        write_file(dir, &format!("{file}.md"), &md)?;
        let part = StudyResult { study: r.study.clone(), cases: cases.into_iter().cloned().collect() };
        write_json(dir, &format!("{file}.json"), &part)?;
        let by = format!("lander trade --study multi-parameter (cases with trigger = {trig})");
        let thesis = if trig == "none" { "Table 8.6" } else { "Table 8.7" };
        out.push(Artefact { file: format!("{file}.md"), thesis: thesis.into(), produced_by: by.clone() });
        out.push(Artefact { file: format!("{file}.json"), thesis: format!("{thesis} (data)"), produced_by: by });
    }
    Ok(out)
}

/// Figs. 8.3-8.5: the baseline LinCov run's figures, with the run on the clock at the same PDI
/// (no trigger) beside it; the JSON holds both runs' records.
fn figs_8_3_to_8_5(dir: &Path, baseline: &Scenario) -> Result<Vec<Artefact>> {
    let opts = Options { sample_every_s: 2.0, ..Options::default() };
    let l = run(baseline, &opts)?;
    let mut st = baseline.clone();
    st.pdi.trigger = PdiTrigger::Time;
    st.pdi.time_s = l.t_pdi_s - 1e-3;
    let u = run(&st, &opts)?;
    let files = svg_and_png(|ext| lincov_plots_as(&l, Some(&u), dir, ext))?;
    // Compact (every record of both runs: the whole-flight panels plot them all).
    let series =
        serde_json::to_string(&serde_json::json!({"triggered": figure_series(&l), "untriggered": figure_series(&u)}))?;
    write_file(dir, "figs-8.3-8.5.json", &(series + "\n"))?;
    let by = "lander lincov --plots DIR (baseline; the untriggered run: pdi.trigger = time at the reference PDI)";
    let mut out: Vec<Artefact> = files
        .iter()
        .filter_map(|p| p.file_name().and_then(|f| f.to_str()).map(str::to_owned))
        .map(|f| {
            let (stem, ext) = f.rsplit_once('.').unwrap_or((f.as_str(), ""));
            let thesis = match stem {
                "lincov_position" | "lincov_velocity" | "lincov_attitude" => "Fig. 8.3",
                "lincov_dispersion_lvlh" | "lincov_nav_error_lvlh" => "Fig. 8.4",
                "lincov_delta_v" => "Fig. 8.5",
                _ => "section 8.2 (the trigger's effect)",
            };
            let thesis = if ext == "png" { format!("{thesis} (PNG)") } else { thesis.to_owned() };
            Artefact { file: f.clone(), thesis, produced_by: by.into() }
        })
        .collect();
    out.push(Artefact {
        file: "figs-8.3-8.5.json".into(),
        thesis: "Figs. 8.3-8.5 (data)".into(),
        produced_by: by.into(),
    });
    Ok(out)
}

/// What Figs. 8.3-8.5 plot at one record of a LinCov run, 3σ: per block (downrange, crossrange,
/// altitude, magnitude) the true dispersion, the true navigation error and the filter's.
#[derive(Serialize)]
struct FigureRecord {
    t_from_pdi_s: f64,
    phase: String,
    position_rel_site_m: Triple,
    velocity_m_s: Triple,
    attitude_arcsec: BodyTriple,
    /// The ΔV dispersion along the reference at this time, and the ΔV estimate's error \[m/s\].
    dv_dispersion_m_s: f64,
    dv_nav_error_m_s: f64,
}

/// The dispersion, true navigation error and filter's covariance of one block, 3σ: (downrange,
/// crossrange, altitude, magnitude) each (body x, y, z for attitude).
#[derive(Serialize)]
struct Triple {
    #[serde(serialize_with = "harness::labels::lvlh_magnitude::serialize")]
    dispersion: [f64; 4],
    #[serde(serialize_with = "harness::labels::lvlh_magnitude::serialize")]
    nav_error: [f64; 4],
    #[serde(serialize_with = "harness::labels::lvlh_magnitude::serialize")]
    filter: [f64; 4],
}

/// [`Triple`] of the attitude, in body axes.
#[derive(Serialize)]
struct BodyTriple {
    #[serde(serialize_with = "harness::labels::body_magnitude::serialize")]
    dispersion: [f64; 4],
    #[serde(serialize_with = "harness::labels::body_magnitude::serialize")]
    nav_error: [f64; 4],
    #[serde(serialize_with = "harness::labels::body_magnitude::serialize")]
    filter: [f64; 4],
}

fn s3x4(c: &covariance::engine::Cov3, k: f64) -> [f64; 4] {
    let s = |v: f64| 3.0 * v.max(0.0).sqrt() * k;
    [s(c[0][0]), s(c[1][1]), s(c[2][2]), s(c[0][0] + c[1][1] + c[2][2])]
}

/// The series behind Figs. 8.3-8.5 of run `l`.
fn figure_series(l: &LinCov) -> Vec<FigureRecord> {
    let arcsec = 1.0 / interfaces::constants::ARCSEC_RAD;
    l.records
        .iter()
        .map(|r| FigureRecord {
            t_from_pdi_s: r.t_s - l.t_pdi_s,
            phase: r.phase.name().to_owned(),
            position_rel_site_m: Triple {
                dispersion: s3x4(&r.d_true_rel, 1.0),
                nav_error: s3x4(&r.p_true_rel, 1.0),
                filter: s3x4(&r.p_hat_rel, 1.0),
            },
            velocity_m_s: Triple {
                dispersion: s3x4(&r.d_true_vel, 1.0),
                nav_error: s3x4(&r.p_true_vel, 1.0),
                filter: s3x4(&r.p_hat_vel, 1.0),
            },
            attitude_arcsec: BodyTriple {
                dispersion: s3x4(&r.d_true_att, arcsec),
                nav_error: s3x4(&r.p_true_att, arcsec),
                filter: s3x4(&r.p_hat_att, arcsec),
            },
            dv_dispersion_m_s: 3.0 * r.dv_true_var_fixed_time.max(0.0).sqrt(),
            dv_nav_error_m_s: 3.0 * r.dv_nav_err_var.max(0.0).sqrt(),
        })
        .collect()
}

/// A figure of study values against one parameter, `file` (no extension) as SVG and PNG: one curve
/// per (value, trigger).
fn study_plot(
    dir: &Path,
    file: &str,
    title: &str,
    x_label: &str,
    y_label: &str,
    curves: &[(&'static str, Vec<(f64, f64)>)],
) -> Result<()> {
    let series: Vec<Series> = curves
        .iter()
        .enumerate()
        .map(|(k, (name, pts))| Series { name, points: pts.clone(), color: PALETTE[k % PALETTE.len()], dashed: false })
        .collect();
    line_plot(&dir.join(format!("{file}.svg")), title, x_label, y_label, &series, &[])?;
    line_plot(&dir.join(format!("{file}.png")), title, x_label, y_label, &series, &[])
}

/// (x, value) of the cases of `r` with `filter`, x read from parameter `x_param`.
fn points(
    r: &StudyResult,
    filter: &dyn Fn(&covariance::trade::CaseResult) -> bool,
    x_param: &str,
    v: &str,
) -> Vec<(f64, f64)> {
    r.cases
        .iter()
        .filter(|c| filter(c))
        .filter_map(|c| Some((param(c, x_param).parse::<f64>().ok()?, value(c, v)?)))
        .collect()
}

/// Figs. 8.6-8.7: ΔV and touchdown dispersions against the TRN window's upper limit (lower at
/// 4 km) and lower limit (upper at 6 km), with and without the trigger.
fn figs_8_6_8_7(dir: &Path, r: &StudyResult) -> Result<Vec<Artefact>> {
    let mut out = Vec::new();
    for (fig, x_param, fixed_param, fixed, x_label) in [
        ("8.6", "TRN on [km]", "TRN off [km]", "4", "TRN upper limit [km]"),
        ("8.7", "TRN off [km]", "TRN on [km]", "6", "TRN lower limit [km]"),
    ] {
        let sel = |trig: &'static str| {
            move |c: &covariance::trade::CaseResult| param(c, "trigger") == trig && param(c, fixed_param) == fixed
        };
        let (t, n) = (sel("great circle"), sel("none"));
        let dv = [
            ("ΔV at nominal touchdown, trigger", points(r, &t, x_param, "ΔV at nominal touchdown [m/s]")),
            ("ΔV at nominal touchdown, no trigger", points(r, &n, x_param, "ΔV at nominal touchdown [m/s]")),
            ("ΔV at contact, trigger", points(r, &t, x_param, "ΔV at contact [m/s]")),
            ("ΔV at contact, no trigger", points(r, &n, x_param, "ΔV at contact [m/s]")),
        ];
        let td = [
            ("downrange, trigger", points(r, &t, x_param, "touchdown position DR [m]")),
            ("downrange, no trigger", points(r, &n, x_param, "touchdown position DR [m]")),
            ("crossrange, trigger", points(r, &t, x_param, "touchdown position CR [m]")),
            ("crossrange, no trigger", points(r, &n, x_param, "touchdown position CR [m]")),
        ];
        let f_dv = format!("fig-{fig}-delta-v");
        let f_td = format!("fig-{fig}-touchdown");
        study_plot(dir, &f_dv, &format!("Fig. {fig}: ΔV dispersion (3σ)"), x_label, "3σ [m/s]", &dv)?;
        study_plot(dir, &f_td, &format!("Fig. {fig}: touchdown position dispersion (3σ)"), x_label, "3σ [m]", &td)?;
        let by = format!("lander trade --study trn-altitude (cases with {fixed_param} = {fixed})");
        for ext in ["svg", "png"] {
            let png = if ext == "png" { " (PNG)" } else { "" };
            for (f, what) in [(&f_dv, "ΔV"), (&f_td, "touchdown")] {
                out.push(Artefact {
                    file: format!("{f}.{ext}"),
                    thesis: format!("Fig. {fig} ({what}){png}"),
                    produced_by: by.clone(),
                });
            }
        }
    }
    write_json(dir, "figs-8.6-8.7.json", r)?;
    out.push(Artefact {
        file: "figs-8.6-8.7.json".into(),
        thesis: "Figs. 8.6-8.7 (data)".into(),
        produced_by: "lander trade --study trn-altitude".into(),
    });
    Ok(out)
}

/// Fig. 8.8: the ΔV dispersion against the main engine's 3σ error level (Table 8.4 as corrected:
/// 0, 0.001, 0.01, 0.02), with and without the trigger.
fn fig_8_8(dir: &Path, r: &StudyResult) -> Result<Vec<Artefact>> {
    let level = |c: &covariance::trade::CaseResult| match param(c, "case") {
        "perfect" => Some(0.0),
        "nominal" => Some(0.001),
        "large" => Some(0.01),
        "largest" => Some(0.02),
        _ => None,
    };
    let pts = |trig: &str, v: &str| -> Vec<(f64, f64)> {
        r.cases.iter().filter(|c| param(c, "trigger") == trig).filter_map(|c| Some((level(c)?, value(c, v)?))).collect()
    };
    let curves = [
        ("ΔV at nominal touchdown, trigger", pts("great circle", "ΔV at nominal touchdown [m/s]")),
        ("ΔV at nominal touchdown, no trigger", pts("none", "ΔV at nominal touchdown [m/s]")),
        ("ΔV at contact, trigger", pts("great circle", "ΔV at contact [m/s]")),
        ("ΔV at contact, no trigger", pts("none", "ΔV at contact [m/s]")),
    ];
    study_plot(
        dir,
        "fig-8.8",
        "Fig. 8.8: ΔV dispersion against the thrust-acceleration uncertainty (3σ)",
        "3σ level of Table 8.4 (scale, alignment [rad], bias and noise [m/s²])",
        "3σ [m/s]",
        &curves,
    )?;
    write_json(dir, "fig-8.8.json", r)?;
    let by = "lander trade --study thrust-accel".to_owned();
    Ok(vec![
        Artefact { file: "fig-8.8.svg".into(), thesis: "Fig. 8.8".into(), produced_by: by.clone() },
        Artefact { file: "fig-8.8.png".into(), thesis: "Fig. 8.8 (PNG)".into(), produced_by: by.clone() },
        Artefact { file: "fig-8.8.json".into(), thesis: "Fig. 8.8 (data)".into(), produced_by: by },
    ])
}
