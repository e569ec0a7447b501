//! The `lander` command line as a user runs it.

use std::process::Command;
use std::sync::OnceLock;

fn lander(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lander")).args(args).output().expect("run lander");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("lander-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn scenario_show_prints_the_preset_as_a_loadable_file() {
    let (code, out, _) = lander(&["scenario", "show", "baseline"]);
    assert_eq!(code, 0);
    assert_eq!(out, sim::scenario::preset_text("baseline").unwrap());
    let path = tmp("copy.toml");
    std::fs::write(&path, &out).unwrap();
    assert_eq!(sim::scenario::load_file(&path).unwrap(), sim::scenario::baseline());
    let (code, out, _) = lander(&["scenario", "check", path.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}");
}

#[test]
fn bad_scenario_is_refused_with_file_field_value_and_range() {
    let text = sim::scenario::preset_text("baseline").unwrap().replacen("range_km = 500.0", "range_km = -3.0", 1);
    let path = tmp("bad.toml");
    std::fs::write(&path, text).unwrap();
    let (code, _, err) = lander(&["reference", "--scenario", path.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(
        err.contains("bad.toml") && err.contains("pdi.range_km") && err.contains("-3") && err.contains("1 ..= 5000 km"),
        "{err}"
    );
}

/// One `lander reference --json --csv FILE`: its exit code, stdout, stderr and the CSV file's text.
fn reference_json_and_csv() -> &'static (i32, String, String, String) {
    static OUT: OnceLock<(i32, String, String, String)> = OnceLock::new();
    OUT.get_or_init(|| {
        let csv = tmp("ref.csv");
        let (code, out, err) = lander(&["reference", "--json", "--csv", csv.to_str().unwrap()]);
        let text = std::fs::read_to_string(&csv).unwrap_or_default();
        (code, out, err, text)
    })
}

#[test]
fn reference_json_names_every_event_and_lands() {
    let (code, out, err, _) = reference_json_and_csv();
    assert_eq!(*code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out).unwrap();
    let names: Vec<&str> = v["events"].as_array().unwrap().iter().map(|e| e["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["start", "pdi", "end_of_braking", "end_of_pitch_up", "end_of_approach", "touchdown"]);
    assert!(v["landed"].as_bool().unwrap());
}

/// One CSV row per 20 ms frame from the epoch to touchdown (~3969 s), every row with the
/// header's columns.
#[test]
fn reference_csv_has_a_row_per_frame() {
    let (code, _, err, text) = reference_json_and_csv();
    assert_eq!(*code, 0, "{err}");
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let cols = header.split(',').count();
    assert!(header.starts_with("t_s,phase,"));
    let rows: Vec<&str> = lines.collect();
    eprintln!("{} rows of {cols} columns", rows.len());
    assert!(rows.len() > 190_000, "{} rows", rows.len());
    assert!(rows.iter().all(|r| r.split(',').count() == cols));
}

#[test]
fn reference_table_names_every_event() {
    let (code, out, _) = lander(&["reference"]);
    assert_eq!(code, 0);
    for name in ["start", "pdi", "end_of_braking", "end_of_pitch_up", "end_of_approach", "touchdown", "total dV"] {
        assert!(out.contains(name), "missing {name} in\n{out}");
    }
}

/// A campaign too small for statistics is refused with the reason, not a panic or NaN tables.
#[test]
fn a_campaign_of_fewer_than_two_runs_is_refused() {
    for runs in ["0", "1"] {
        let (code, out, err) = lander(&["mc", "--runs", runs, "--seed", "1"]);
        assert_eq!(code, 2, "--runs {runs}: {out}{err}");
        assert!(err.contains("at least 2 runs") && !err.contains("panicked"), "--runs {runs}: {err}");
        assert!(!out.contains("NaN"), "--runs {runs}: {out}");
    }
}

/// A reader that stops reading (`| head -1`) ends the output quietly: no panic, no message, the
/// exit status of a process stopped by SIGPIPE.
#[test]
fn a_reader_that_leaves_early_ends_the_output_quietly() {
    use std::io::Read;
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_lander"))
        .args(["lincov", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = [0u8; 16];
    child.stdout.take().unwrap().read_exact(&mut first).unwrap();
    // The pipe's read end is dropped here: the rest of the 1.8 MB has nowhere to go.
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(141), "{err}");
    assert!(!err.contains("panicked") && !err.contains("error"), "{err}");
    assert_eq!(&first[..1], b"{");
}

/// The baseline's text with `from` replaced by `to` (once), written to `name` in the test's
/// directory.
fn variant(name: &str, from: &str, to: &str) -> std::path::PathBuf {
    let base = sim::scenario::preset_text("baseline").unwrap();
    assert!(base.contains(from), "the baseline has no `{from}`");
    let path = tmp(name);
    std::fs::write(&path, base.replacen(from, to, 1)).unwrap();
    path
}

/// A run that crosses the site's plane 2 km away at 45 m/s is not a landing: the verdict fails,
/// the exit code says "contact outside a limit" (8 + 2), and standard error names the limits.
#[test]
fn a_run_outside_the_contact_limits_exits_with_the_verdict_code() {
    let path = variant("gates-1.toml", "gate_star_tracker = 21.11", "gate_star_tracker = 1.0");
    let path = path.to_str().unwrap();
    let text = std::fs::read_to_string(path).unwrap();
    let text = ["gate_altimeter = 15.13", "gate_trn = 40.0", "gate_velocimeter = 21.11"]
        .iter()
        .fold(text, |t, g| t.replacen(g, &format!("{} = 1.0", g.split(' ').next().unwrap()), 1));
    std::fs::write(path, text).unwrap();
    let (code, out, err) = lander(&["run", "--seed", "1", "--scenario", path, "--json"]);
    assert_eq!(code, 10, "{err}");
    assert!(err.contains("verdict.max_miss_m") && err.contains("verdict.max_vertical_speed_m_s"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["verdict"]["pass"], false);
    assert_eq!(v["verdict"]["exit_code"], 10);
}

/// LinCov of a reference that never reaches PDI refuses to pretend: it says PDI was never
/// triggered (no "PDI at NaN s") and exits with an error naming the flight-time limit.
#[test]
fn lincov_of_a_reference_that_never_lands_names_the_cause() {
    let path = variant("short.toml", "max_flight_time_s = 5000.0", "max_flight_time_s = 2000.0");
    let path = path.to_str().unwrap();
    let text = std::fs::read_to_string(path).unwrap().replacen("time_s = 3300.0", "time_s = 1000.0", 1);
    std::fs::write(path, text).unwrap();
    let (code, out, err) = lander(&["lincov", "--scenario", path]);
    assert_eq!(code, 2, "{err}");
    assert!(!out.contains("NaN"), "{out}");
    assert!(out.contains("PDI: the reference never triggered it"), "{out}");
    assert!(err.contains("time.max_flight_time_s = 2000") && err.contains("PDI never triggered"), "{err}");
}

/// `lander mc --compare` tests its rows together: the consistent 20-run campaign of seed 2027
/// agrees on all 34 σ rows and 7 consistency rows at the family-wise level (each row at
/// z = 3.23) and exits 0. Tested row by row (`--per-row-z 1.96`) it says so, its intervals are
/// the narrower ones of that z, every row outside the family-wise interval is outside the
/// per-row one, and the exit code is 1 exactly when some row is outside (whether one is depends
/// on the draws: 34 correlated 95 % tests make ~1.7 false alarms on average).
#[test]
fn mc_compare_is_family_wise_by_default() {
    let (code, out, err) = lander(&["mc", "--runs", "20", "--seed", "2027", "--compare", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let c = &v["comparison"];
    assert_eq!(c["level"]["family_wise"]["alpha"], 0.05);
    // 34 σ rows and 7 consistency rows at 5 % family-wise: Šidák z = 3.23.
    assert!((c["z"].as_f64().unwrap() - 3.23).abs() < 0.01, "{}", c["z"]);
    let rows = c["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 34);
    assert!(rows.iter().all(|r| r["agrees"] == true));
    assert_eq!(c["consistency"].as_array().unwrap().len(), 7);
    let (code, out, _) =
        lander(&["mc", "--runs", "20", "--seed", "2027", "--compare", "--per-row-z", "1.96", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let per_row = &v["comparison"];
    assert!((per_row["z"].as_f64().unwrap() - 1.96).abs() < 1e-12, "{}", per_row["z"]);
    let narrow = per_row["rows"].as_array().unwrap();
    assert_eq!(narrow.len(), 34);
    let width =
        |r: &serde_json::Value| r["interval"]["upper"].as_f64().unwrap() - r["interval"]["lower"].as_f64().unwrap();
    for (w, n) in rows.iter().zip(narrow) {
        assert!(width(n) < width(w), "{n} is not narrower than {w}");
        assert!(w["agrees"] == true || n["agrees"] == false);
    }
    let disagree = narrow.iter().filter(|r| r["agrees"] == false).count()
        + per_row["consistency"].as_array().unwrap().iter().filter(|r| r["agrees"] == false).count();
    assert_eq!(code, i32::from(disagree > 0), "{disagree} rows disagree");
}

/// A consistent 40-run campaign exits 0 from `--compare`, LinCov's rows and the filter's
/// consistency alike; a campaign whose filter models every white noise 20 % too small (its
/// `filter_noise_scale` 0.8) exits 1, and the rows that say so are the innovations of the
/// high-rate sensors, whose actual σ is 1/0.8 = 1.25 of the σ the filter claims. LinCov models
/// the mismatched filter (its gains on the plant's noise), so its σ rows still agree: the verdict
/// is the filter's, not LinCov's.
#[test]
fn mc_compare_finds_an_overconfident_filter() {
    let (code, out, err) = lander(&["mc", "--runs", "40", "--seed", "2027", "--compare", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["comparison"]["consistency"].as_array().unwrap().iter().all(|r| r["agrees"] == true));

    let dir = std::env::temp_dir().join(format!("lander-overconfident-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (_, toml, _) = lander(&["scenario", "show", "baseline"]);
    assert!(toml.contains("filter_noise_scale = 1.0"));
    let path = dir.join("overconfident.toml");
    std::fs::write(&path, toml.replace("filter_noise_scale = 1.0", "filter_noise_scale = 0.8")).unwrap();
    let p = path.to_str().unwrap();
    let (code, out, err) = lander(&["mc", "--scenario", p, "--runs", "20", "--seed", "2027", "--compare", "--json"]);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(code, 1, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let c = &v["comparison"];
    assert!(c["rows"].as_array().unwrap().iter().all(|r| r["agrees"] == true), "LinCov's rows: {}", c["rows"]);
    let failed: Vec<&str> = c["consistency"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["agrees"] == false)
        .map(|r| r["statistic"].as_str().unwrap())
        .collect();
    assert_eq!(failed, ["nis_star_tracker", "nis_velocimeter"]);
    for r in c["consistency"].as_array().unwrap().iter().filter(|r| r["agrees"] == false) {
        // 1/0.8 to within the 20 runs' sampling (standard errors of 0.2 % and 1.5 %).
        let ratio = r["ratio"].as_f64().unwrap();
        assert!((ratio - 1.25).abs() < 0.05, "{r}");
    }
}

/// `lander scenario design --final-approach` prints a whole scenario file that `scenario check`
/// accepts and `run` flies to a landing that passes its verdict (the short R₀ = 100 m case, and
/// the radar with the 30 m cut-off); the preset's case prints the preset's scenario; bad values
/// are refused naming the flag and the range.
#[test]
fn a_designed_final_approach_is_a_scenario_that_checks_and_lands() {
    let (code, out, err) = lander(&[
        "scenario",
        "design",
        "--final-approach",
        "--flight-path-angle-deg",
        "15",
        "--thrust-accel-g",
        "2.0",
        "--slant-range-m",
        "100",
        "--velocimeter",
        "radar",
        "--velocimeter-cutoff",
        "30",
        "--initial-velocity-3sigma-m-s",
        "0.6",
    ]);
    assert_eq!(code, 0, "{err}");
    let path = tmp("final-approach.toml");
    std::fs::write(&path, &out).unwrap();
    let p = path.to_str().unwrap();
    let s = sim::scenario::load_file(&path).unwrap();
    assert!(s.start.is_some() && s.sensors.velocimeter.min_altitude_m == 30.0, "{out}");
    let (code, out, err) = lander(&["scenario", "check", p]);
    assert_eq!(code, 0, "{out}{err}");
    let (code, out, err) = lander(&["run", "--seed", "1", "--scenario", p, "--json"]);
    assert_eq!(code, 0, "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v.to_string().contains("\"landed\":true"), "{out}");

    // The preset's case, as flags.
    let preset_case = [
        "scenario",
        "design",
        "--final-approach",
        "--flight-path-angle-deg",
        "15",
        "--thrust-accel-g",
        "1.05",
        "--slant-range-m",
        "2000",
    ];
    let (code, out, err) = lander(&preset_case);
    assert_eq!(code, 0, "{err}");
    let preset = sim::scenario::load_preset("final-approach").unwrap();
    assert_eq!(sim::scenario::parse("designed", &out).unwrap(), preset);

    for (flag, value, allowed) in [
        ("--flight-path-angle-deg", "95", "5 ..= 90 deg"),
        ("--thrust-accel-g", "0.9", "1.01 ..= 3 lunar g"),
        ("--slant-range-m", "20", "100 ..= 5000 m"),
    ] {
        let mut args = preset_case.to_vec();
        let i = args.iter().position(|a| *a == flag).unwrap();
        args[i + 1] = value;
        let (code, _, err) = lander(&args);
        assert_ne!(code, 0);
        assert!(err.contains(flag) && err.contains(value) && err.contains(allowed), "{err}");
    }
    let (code, _, err) = lander(&["scenario", "design", "--final-approach", "--thrust-accel-g", "1.05"]);
    assert_ne!(code, 0);
    assert!(err.contains("--flight-path-angle-deg"), "{err}");
}

/// `lander trade --study final-approach --case 2`: the 672 runs of Table 7.4's Case 2 as a table,
/// a CSV of one row per case with the columns the README lists, and the Fig. 7.2 figure in SVG
/// and PNG; `--case` outside 1-2, or on another study, is refused.
#[test]
fn the_final_approach_study_writes_its_table_csv_and_figure() {
    let (csv, plots) = (tmp("final-approach.csv"), tmp("final-approach-plots"));
    let (code, out, err) = lander(&[
        "trade",
        "--study",
        "final-approach",
        "--case",
        "2",
        "--csv",
        csv.to_str().unwrap(),
        "--plots",
        plots.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("least-squares line over all 672 runs"), "{out}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header, analysis::approach_study::CSV_COLUMNS);
    assert_eq!(lines.count(), 672);
    let readme = include_str!("../../../README.md");
    for c in header {
        assert!(readme.contains(&format!("`{c}`")), "the README does not list the column {c}");
    }
    for ext in ["svg", "png"] {
        let f = plots.join(format!("fig-7-2-final-approach.{ext}"));
        assert!(std::fs::metadata(&f).is_ok_and(|m| m.len() > 1000), "{}", f.display());
    }
    let (code, _, err) = lander(&["trade", "--study", "final-approach", "--case", "3"]);
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = lander(&["trade", "--study", "thrust-accel", "--case", "1"]);
    assert_ne!(code, 0);
    assert!(err.contains("--case and --plots are for --study final-approach"), "{err}");
}
