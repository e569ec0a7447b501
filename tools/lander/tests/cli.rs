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
    assert_eq!(names, ["start", "PDI", "end of braking", "end of pitch-up", "end of approach", "touchdown"]);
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
    for name in ["start", "PDI", "end of braking", "end of pitch-up", "end of approach", "touchdown", "total dV"] {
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
