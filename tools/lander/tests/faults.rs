//! `lander faults`, the fault campaign, as CI runs it: 50 seeded runs over every fault kind hold
//! (no panic, no hang, no non-finite value, every recording readable, every kill detected), and
//! the campaign's own detectors see a panic and a hang when there is one.

use serde_json::Value;
use std::process::Command;

fn lander(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lander")).args(args).output().expect("run lander");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn row<'a>(c: &'a Value, kind: &str) -> &'a Value {
    c["table"].as_array().unwrap().iter().find(|r| r["kind"] == kind).unwrap_or_else(|| panic!("no row {kind}"))
}

/// The CI campaign: 50 runs, seed 2027 (about 2 minutes on two cores). Every fault kind is
/// applied in at least one run (the seed was chosen for it; the schedule is a function of seed
/// and run, so this stays true until the schedule's draw changes); the table's totals are the
/// sums of its runs; the baseline's usual landings survive the faults that leave the IMU alone.
#[test]
fn fifty_faulted_runs_hold() {
    let (code, out, err) = lander(&["faults", "--runs", "50", "--seed", "2027", "--json"]);
    let c: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}\n{err}"));
    assert_eq!(code, 0, "{out}\n{err}");
    assert_eq!(c["holds"], true);
    assert_eq!(c["runs"], 50);
    let all = row(&c, "all runs");
    assert_eq!(all["runs"], 50);
    for k in ["panics", "hangs", "non_finite"] {
        assert_eq!(all[k], 0, "{k}");
    }
    assert_eq!(all["recordings"], all["recordings_readable"]);
    assert_eq!(all["kills"], all["kills_detected"]);
    assert!(all["kills"].as_u64().unwrap() >= 3);
    for kind in [
        "dropout-imu",
        "dropout-aiding",
        "non-finite",
        "malformed",
        "outlier-10sigma",
        "outlier-1000sigma",
        "stale",
        "duplicate",
        "reordered",
        "future-dated",
        "kill-recorder",
        "kill-fsw",
        "kill-plant",
    ] {
        assert!(row(&c, kind)["runs"].as_u64().unwrap() >= 1, "{kind} never applied");
    }
    let outcomes = c["outcomes"].as_array().unwrap();
    assert_eq!(outcomes.len(), 50);
    let landed = outcomes.iter().filter(|o| o["landed"] == true).count() as u64;
    assert_eq!(all["landed"].as_u64().unwrap(), landed);
    // A run whose faults leave the IMU's data alone, kill neither the plant nor the host and
    // hold no 1000σ sample lands within its limits: a 10σ outlier, a non-finite or malformed
    // sample, a stale, repeated, late or future-dated frame costs at most a measurement or a
    // frame of propagation, and an aiding dropout of up to a minute leaves the IMU to carry the
    // estimate. (An IMU dropout holds the last sample for up to a minute through manoeuvres; a
    // 1000σ IMU sample is a real velocity or attitude error; a 1000σ TRN sample is 1 km off,
    // inside the gate of a first fix whose prior is kilometre-sized: each may rightly fail the
    // landing. `lander faults --runs 1000` in docs/results.md shows which did.)
    for o in outcomes {
        let benign = o["events"].as_array().unwrap().iter().all(|e| {
            let kind = e["kind"].as_str().unwrap();
            !["dropout-imu", "outlier-1000sigma", "kill-fsw", "kill-plant"].contains(&kind)
        });
        if benign {
            assert_eq!(o["verdict_pass"], true, "run {}: {}", o["run"], o["note"]);
        }
    }
}

/// A flight software that panics is counted as a panic, and the campaign fails: with the strict
/// invariants on, the star-tracker alignment σ of 1e12 arcsec turns the first covariance fault
/// into a panic.
#[test]
fn a_panicking_run_fails_the_campaign() {
    let base = sim::scenario::preset_text("baseline").unwrap();
    let from = "alignment_arcsec = { sigma = ";
    let i = base.find(from).unwrap();
    let end = i + base[i..].find('}').unwrap() + 1;
    let text = format!("{}alignment_arcsec = {{ sigma = 1e12, tau_s = 1e6 }}{}", &base[..i], &base[end..]);
    let path = std::env::temp_dir().join(format!("lander-faults-test-{}.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    // Seed 2: runs 0 and 1 are flown in process (their first fault is not a kill).
    let (code, out, err) = lander(&[
        "faults",
        "--runs",
        "2",
        "--seed",
        "2",
        "--json",
        "--strict-invariants",
        "--scenario",
        path.to_str().unwrap(),
    ]);
    let _ = std::fs::remove_file(&path);
    assert_eq!(code, 1, "{out}\n{err}");
    let c: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(c["holds"], false);
    let outcomes = c["outcomes"].as_array().unwrap();
    assert!(outcomes.iter().all(|o| o["sil"] == false), "choose a seed with in-process runs");
    assert_eq!(row(&c, "all runs")["panics"], 2, "{out}");
    assert!(outcomes.iter().all(|o| o["note"].as_str().unwrap().contains("panicked")));
}

/// A run that does not end in time is counted as hung, and the campaign fails (1 ms is less
/// than any flight takes). Seed 1: run 0 is a SIL run (its supervisor is killed, and its
/// children with it), run 1 in process (its thread is left behind).
#[test]
fn a_run_over_its_time_is_a_hang() {
    let (code, out, err) = lander(&["faults", "--runs", "2", "--seed", "1", "--json", "--timeout-s", "0.001"]);
    assert_eq!(code, 1, "{out}\n{err}");
    let c: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(row(&c, "all runs")["hangs"], 2);
    assert_eq!(c["holds"], false);
}

#[test]
fn zero_runs_are_refused() {
    let (code, _, err) = lander(&["faults", "--runs", "0"]);
    assert_eq!(code, 2);
    assert!(err.contains("--runs"), "{err}");
}
