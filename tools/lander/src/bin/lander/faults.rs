//! `lander faults`: the fault campaign. Each run's seeded schedule (`analysis::faults::schedule`)
//! is flown in process when its faults are frame faults, under a watchdog thread, or, when it
//! kills a process, as a `lander sil` of this very binary with its recording checked by the
//! verifying reader; the table per fault kind says what became of them.

use crate::cli::FaultsArgs;
use crate::commands::{load, out};
use analysis::faults::{self, Event, FaultKind, Outcome};
use anyhow::{Context, Result, bail};
use interfaces::scenario::Scenario;
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Exit status of a campaign that does not hold (a panic, a hang, a non-finite value, an
/// unreadable recording or an undetected kill).
pub const CAMPAIGN_FAILS: i32 = 1;

/// `lander faults`.
pub fn faults(a: FaultsArgs) -> Result<()> {
    if a.runs == 0 {
        bail!("--runs must be at least 1");
    }
    let s = load(&a.scenario)?;
    if a.strict_invariants {
        fsw::nav::set_strict_invariants(true);
    }
    let reference = harness::closed_loop::fly_reference(&s)?;
    let Some(td) = reference.touchdown else {
        bail!("the reference does not land: {}", harness::closed_loop::not_landed_cause(&s, &reference));
    };
    let frame_s = reference.frame_s;
    let expected_frames = (td.t_s / frame_s) as u64;
    let (dir, temporary) = match &a.keep {
        Some(d) => (d.clone(), false),
        None => (std::env::temp_dir().join(format!("lander-faults-{}", std::process::id())), true),
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let exe = std::env::current_exe().context("locating the lander binary for the SIL runs")?;
    let timeout = Duration::from_secs_f64(a.timeout_s);
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from)).max(1);
    let next = AtomicU64::new(0);
    let done = AtomicU64::new(0);
    let outcomes = Mutex::new(Vec::new());
    let failure = Mutex::new(None);
    std::thread::scope(|sc| {
        for _ in 0..jobs {
            sc.spawn(|| {
                loop {
                    let run = next.fetch_add(1, Ordering::Relaxed);
                    if run >= a.runs || failure.lock().is_ok_and(|f| f.is_some()) {
                        break;
                    }
                    let events = faults::schedule(a.seed, run, expected_frames, frame_s);
                    let o = if events.iter().any(|e| e.kind.is_kill()) {
                        sil_run(&exe, &a, &dir, run, events, frame_s, timeout)
                    } else {
                        Ok(in_process(&s, a.seed, run, events, timeout))
                    };
                    match o {
                        Ok(o) => outcomes.lock().expect("no worker panics holding it").push(o),
                        Err(e) => {
                            *failure.lock().expect("no worker panics holding it") = Some(e);
                            break;
                        }
                    }
                    let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                    if !a.json && (n.is_multiple_of(50) || n == a.runs) {
                        eprintln!("[faults] {n}/{} runs", a.runs);
                    }
                }
            });
        }
    });
    if temporary {
        let _ = std::fs::remove_dir_all(&dir);
    }
    if let Some(e) = failure.into_inner().expect("the workers are done") {
        return Err(e);
    }
    let c = faults::campaign(a.seed, outcomes.into_inner().expect("the workers are done"));
    if a.json {
        out(&format!("{}\n", serde_json::to_string_pretty(&c)?))?;
    } else {
        out(&faults::campaign_text(&c))?;
        for o in c.outcomes.iter().filter(|o| o.panicked || o.hung || o.finite == Some(false)) {
            eprintln!("run {}: {}", o.run, o.note);
        }
    }
    if !c.holds {
        std::process::exit(CAMPAIGN_FAILS);
    }
    Ok(())
}

/// An in-process run, on a thread of its own so that a hang is seen (the thread is then left
/// behind; the campaign goes on and reports it) and a panic is caught.
fn in_process(s: &Scenario, seed: u64, run: u64, events: Vec<Event>, timeout: Duration) -> Outcome {
    let (tx, rx) = std::sync::mpsc::channel();
    let scenario = s.clone();
    let schedule = events.clone();
    let spawned = std::thread::Builder::new().name(format!("faults-run-{run}")).spawn(move || {
        let r = std::panic::catch_unwind(|| faults::fly(&scenario, seed, run, &schedule));
        let _ = tx.send(r);
    });
    let blank = |note: String| Outcome {
        run,
        events: events.clone(),
        sil: false,
        panicked: false,
        hung: false,
        finite: None,
        covariance_faults: 0,
        verdict_pass: false,
        landed: false,
        recording_readable: None,
        kill_detected: None,
        note,
    };
    if let Err(e) = spawned {
        return blank(format!("could not start the run's thread: {e}"));
    }
    match rx.recv_timeout(timeout) {
        Ok(Ok(Ok(r))) => Outcome::of_flight(run, &r),
        Ok(Ok(Err(e))) => blank(format!("the run failed: {e:#}")),
        Ok(Err(panic)) => {
            let msg = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                .unwrap_or_default();
            Outcome { panicked: true, ..blank(format!("panicked: {msg}")) }
        }
        Err(_) => Outcome { hung: true, ..blank(format!("no answer within {} s", timeout.as_secs_f64())) },
    }
}

/// A SIL run of this binary with the schedule's `--fault`s and a recording, watched for
/// `timeout`; its recording read by the verifying reader, then removed unless kept.
fn sil_run(
    exe: &Path,
    a: &FaultsArgs,
    dir: &Path,
    run: u64,
    mut events: Vec<Event>,
    frame_s: f64,
    timeout: Duration,
) -> Result<Outcome> {
    let record = dir.join(format!("run-{run}.mcap"));
    let mut cmd = Command::new(exe);
    cmd.args(["sil", "--no-lincov", "--json", "--seed", &a.seed.to_string(), "--run", &run.to_string()]);
    cmd.arg("--record").arg(&record);
    if let Some(p) = &a.scenario {
        cmd.arg("--scenario").arg(p);
    }
    for e in &events {
        let name = e.kind.sil_name().context("a SIL run with a fault SIL cannot inject")?;
        cmd.args(["--fault", &format!("{name}@{}", e.frame)]);
    }
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .with_context(|| format!("starting {} sil", exe.display()))?;
    let mut stdout = child.stdout.take().context("the SIL run's standard output")?;
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut stdout, &mut s);
        s
    });
    let start = Instant::now();
    let mut timed_out = false;
    let status = loop {
        if let Some(st) = child.try_wait()? {
            break Some(st);
        }
        if start.elapsed() > timeout {
            timed_out = true;
            let _ = child.kill();
            break child.wait().ok();
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let text = reader.join().unwrap_or_default();
    let report: Value = serde_json::from_str(&text).unwrap_or(Value::Null);
    let code = status.and_then(|s| s.code());
    let processes = report["processes"].as_array().cloned().unwrap_or_default();
    let panicked = code == Some(101) || processes.iter().any(|p| p["exit_code"] == 101);
    let hung = timed_out || processes.iter().any(|p| p["hung"] == true);
    let summary = &report["summary"];
    let flown_s = summary["end_time_s"].as_f64().unwrap_or(0.0);
    let kill = events.iter().rposition(|e| e.kind.is_kill()).context("a SIL run without a kill")?;
    let killed = processes.iter().any(|p| p["killed_by_fault"] == true);
    for (i, e) in events.iter_mut().enumerate() {
        e.applied = if i == kill { killed } else { e.frame as f64 * frame_s <= flown_s };
    }
    let expected_code = if events[kill].kind == FaultKind::KillRecorder { 3 } else { 2 };
    let kill_detected = killed.then(|| code == Some(expected_code) && !hung);
    let recording_readable = std::fs::read(&record).ok().map(|bytes| {
        let rb = sil::recording::read_verified(&bytes);
        !rb.verdict.is_corrupt()
    });
    if a.keep.is_none() {
        let _ = std::fs::remove_file(&record);
    }
    let verdict_pass = summary["verdict"]["pass"] == true;
    let failures: Vec<String> = summary["verdict"]["failures"]
        .as_array()
        .map(|f| f.iter().filter_map(|x| x["text"].as_str().map(str::to_owned)).collect())
        .unwrap_or_default();
    let note = match (code, report.is_null()) {
        (_, true) => format!("no report from lander sil (exit {code:?}{})", if timed_out { ", timed out" } else { "" }),
        (c, false) => {
            format!("lander sil exit {}; {}", c.map_or("signal".into(), |c| c.to_string()), failures.join("; "))
        }
    };
    Ok(Outcome {
        run,
        events,
        sil: true,
        panicked,
        hung,
        finite: summary["all_finite"].as_bool(),
        covariance_faults: summary["frame_health"]["covariance_faults"].as_u64().unwrap_or(0) as u32,
        verdict_pass,
        landed: summary["landed"] == true,
        recording_readable: Some(recording_readable.unwrap_or(false)),
        kill_detected,
        note,
    })
}
