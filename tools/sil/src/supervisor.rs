//! `lander sil`: starts the recorder, the flight-software host and the plant as child processes
//! in a fresh domain, checks the run live against the envelopes, watches the children, and
//! reports.
//!
//! The checker runs in this process, not in the recorder, so the verdict survives the recorder's
//! death. It sees exactly what the in-process loop's analysis side sees (truth, telemetry, the
//! command the plant applied) and feeds the same [`RunRecord`], so its summary is comparable
//! field for field with `lander run`.
//!
//! Exit codes: 0 the run ended as asked (touchdown within the scenario's `[verdict]` limits, or
//! the `--frames` limit with the flight software healthy) and every envelope passed; 1 it ended
//! as asked but an envelope failed; 2 the SIL run itself failed (the plant or the host died,
//! hung or failed, no summary); 3 only the recorder failed (the recording is readable up to its
//! last flush); 9-15 the verdict failed (`harness::verdict`: 8 plus 1 no touchdown, 2 contact
//! outside a limit, 4 flight-software health outside a limit).

use super::check::{CheckSummary, Envelope, EnvelopeCheck};
use super::consumer::Consumer;
use super::fsw_host::FswReport;
use super::plant_host::PlantReport;
use super::recorder::RecorderReport;
use super::{Domain, Fault, FaultKind, Ipc, LIVENESS_PERIOD, Latency, role};
use anyhow::{Context, Result, anyhow, bail};
use harness::run::{FrameTruth, PlantEnd, RunRecord, RunSummary};
use harness::verdict;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{CallbackProgression, SignalHandlingMode, WaitSetAttachmentId, WaitSetBuilder};
use interfaces::msgs::{ActuatorCmd, Telemetry};
use interfaces::wire::EndReason;
use serde::{Deserialize, Serialize};
use std::io::BufRead;
use std::path::PathBuf;
use std::process::{Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// How long the remaining children may take to exit once the plant or the host has ended.
pub const EXIT_GRACE: Duration = Duration::from_secs(20);
/// Violations printed as they happen (all are counted).
pub const VIOLATIONS_PRINTED_MAX: u64 = 20;

/// Arguments of `lander sil`.
#[derive(clap::Args, Debug, Clone)]
pub struct SilArgs {
    /// Scenario TOML file or embedded preset name (default: the embedded baseline).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub id: super::RunId,
    /// Record the run into this MCAP file (starts the recorder).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Serve the run live to the Foxglove app over WebSocket on HOST:PORT (default
    /// 127.0.0.1:8765; starts the recorder, which sends every message it records). Pair with
    /// `--realtime` to watch at flight speed.
    #[arg(long, num_args = 0..=1, default_missing_value = crate::live::DEFAULT_ADDR, value_name = "ADDR")]
    pub live: Option<String>,
    /// With `--live`: hold the flight until a Foxglove client has subscribed, at most this many
    /// seconds (0 ..= 20; default 0: fly at once).
    #[arg(long, default_value_t = 0.0, requires = "live")]
    pub live_wait_s: f64,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Pace the plant to the wall clock and report deadline misses.
    #[arg(long)]
    pub realtime: bool,
    /// Stop after this many frames.
    #[arg(long)]
    pub frames: Option<u64>,
    /// LinCov 3-sigma envelope (JSON, see `sil::check::Envelope`) to check against
    /// (default: LinCov is run on the scenario before the flight and its envelope used).
    #[arg(long)]
    pub envelope: Option<PathBuf>,
    /// Do not run LinCov before the flight (no LinCov envelope unless `--envelope` gives one).
    #[arg(long)]
    pub no_lincov: bool,
    /// Inject a fault: kill-plant@K, kill-fsw@K, kill-recorder@K (SIGKILL once the checker has
    /// seen frame K), malformed-frame@K, nonfinite-frame@K, nonfinite-cmd@K.
    #[arg(long = "fault")]
    pub faults: Vec<Fault>,
}

/// One child's fate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProcessStatus {
    /// Node name.
    pub role: String,
    /// Exit code, if it exited.
    pub exit_code: Option<i32>,
    /// Signal that ended it, if one did.
    pub signal: Option<i32>,
    /// Killed by an injected fault.
    pub killed_by_fault: bool,
    /// Killed by the supervisor for not exiting within the grace period.
    pub hung: bool,
    /// From the fault's kill to this process's exit \[ms\] (for the peers of a killed process).
    pub exited_after_kill_ms: Option<f64>,
}

/// The summary of `lander sil`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SilSummary {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Run index.
    pub run: u64,
    /// iceoryx2 domain of the run.
    pub domain: String,
    /// Nodes subscribed to the truth topic once every process was up (never the host).
    pub truth_readers: Vec<String>,
    /// How the plant ended the run (absent if the plant was lost).
    pub end: Option<String>,
    /// The run's summary, built exactly as `lander run` builds it (absent if the plant was lost).
    pub summary: Option<RunSummary>,
    /// Frames the checker took.
    pub frames_checked: u64,
    /// Hex digest of every command the plant applied (`harness::run::digest_command`).
    pub commands_digest: Option<String>,
    /// Bits of the final truth (r, v, q xyzw, ω, ΔV) as the plant reported it.
    pub final_truth_bits: Option<Vec<u64>>,
    /// The live envelope check.
    pub check: CheckSummary,
    /// Envelope violations (axis leaving an envelope) seen.
    pub violations: u64,
    /// Wall time of the whole run, processes started to processes ended \[s\].
    pub wall_s: f64,
    /// Flight time flown \[s\].
    pub flight_s: f64,
    /// Flight time over wall time.
    pub speedup: f64,
    /// Round trip per frame, sensor frame published → command received, at the plant.
    pub ipc_round_trip: Option<Latency>,
    /// The round trip less the host's partition step.
    pub ipc_transport: Option<Latency>,
    /// Every child.
    pub processes: Vec<ProcessStatus>,
    /// The plant's report.
    pub plant: Option<PlantReport>,
    /// The host's report.
    pub fsw: Option<FswReport>,
    /// The recorder's report.
    pub recorder: Option<RecorderReport>,
    /// Faults injected.
    pub faults: Vec<String>,
    /// The recording.
    pub recording: Option<String>,
    /// Exit code (see the module doc).
    pub exit_code: i32,
}

/// The analysis side in the supervisor: the run's record and the envelope check.
struct Checker {
    record: RunRecord,
    check: EnvelopeCheck,
    /// The command the plant applies: the last one it could decode (it holds it otherwise).
    applied: ActuatorCmd,
    violations: u64,
    /// The last frame recorded (its truth and telemetry), for the run's summary.
    last: Option<(FrameTruth, Telemetry)>,
}

impl Checker {
    /// Nothing checked yet, at a frame of `frame_s` seconds, against `envelope` if one is given.
    fn new(frame_s: f64, envelope: Option<Envelope>) -> Checker {
        Checker {
            record: RunRecord::new(frame_s),
            check: EnvelopeCheck::new(envelope),
            applied: ActuatorCmd::default(),
            violations: 0,
            last: None,
        }
    }

    /// Takes one frame; returns its index.
    fn frame(&mut self, fs: &super::consumer::FrameSet) -> u64 {
        let truth = super::frame_truth(&fs.truth);
        if fs.cmd.check().is_ok() {
            self.applied = fs.cmd;
        }
        if fs.tel.check().is_err() {
            return truth.k;
        }
        let tel = fs.tel;
        self.record.observe(&truth, &tel, &self.applied);
        self.last = Some((truth, tel));
        // A held frame repeats the telemetry of an earlier frame: no estimate for this one.
        if fs.tel.held == 0 {
            for v in self.check.frame(&truth, &tel).1 {
                self.violations += 1;
                if self.violations <= VIOLATIONS_PRINTED_MAX {
                    eprintln!("[check] {v}");
                } else if self.violations == VIOLATIONS_PRINTED_MAX + 1 {
                    eprintln!("[check] further violations are counted, not printed");
                }
            }
        }
        truth.k
    }
}

struct Child {
    role: &'static str,
    proc: std::process::Child,
    status: Option<ExitStatus>,
    exited_at: Option<Instant>,
    killed_by_fault: bool,
    hung: bool,
    report: Option<String>,
}

fn sibling(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating lander")?;
    let dir = exe.parent().ok_or_else(|| anyhow!("lander has no directory"))?;
    let p = dir.join(name);
    if !p.exists() {
        bail!("{} not found beside lander (build it: cargo build --release -p lander)", p.display());
    }
    Ok(p)
}

fn spawn(
    role: &'static str,
    exe: &str,
    args: &[String],
    lines: &mpsc::Sender<(&'static str, String)>,
) -> Result<Child> {
    let path = sibling(exe)?;
    let mut proc = Command::new(&path)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("starting {}", path.display()))?;
    let out = proc.stdout.take().ok_or_else(|| anyhow!("{role}: no stdout"))?;
    let tx = lines.clone();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            if tx.send((role, line)).is_err() {
                break;
            }
        }
    });
    Ok(Child { role, proc, status: None, exited_at: None, killed_by_fault: false, hung: false, report: None })
}

fn take_line(c: &mut Child, line: String) -> bool {
    if let Some(r) = line.strip_prefix("report ") {
        c.report = Some(r.to_owned());
    }
    line == "ready"
}

fn await_ready(c: &mut Child, lines: &mpsc::Receiver<(&'static str, String)>, others: &mut [Child]) -> Result<()> {
    let t0 = Instant::now();
    loop {
        match lines.recv_timeout(LIVENESS_PERIOD) {
            Ok((r, line)) if r == c.role => {
                if take_line(c, line) {
                    return Ok(());
                }
            }
            Ok((r, line)) => {
                if let Some(o) = others.iter_mut().find(|o| o.role == r) {
                    take_line(o, line);
                }
            }
            Err(_) => {}
        }
        if let Some(s) = c.proc.try_wait()? {
            bail!("the {} process exited before it was ready ({s})", c.role);
        }
        if t0.elapsed() > super::STARTUP_TIMEOUT {
            bail!("the {} process was not ready within {:?}", c.role, super::STARTUP_TIMEOUT);
        }
    }
}

fn common_args(domain: &Domain, a: &SilArgs) -> Vec<String> {
    let mut v = vec!["--domain".to_owned(), domain.name().to_owned()];
    if let Some(s) = &a.scenario {
        v.push("--scenario".into());
        v.push(s.display().to_string());
    }
    v
}

fn faults_of(a: &SilArgs, kinds: &[FaultKind]) -> Vec<String> {
    a.faults.iter().filter(|f| kinds.contains(&f.kind)).flat_map(|f| ["--fault".to_owned(), f.to_string()]).collect()
}

/// Runs `lander sil`; returns the summary (its `exit_code` is the process's).
pub fn run(a: &SilArgs) -> Result<SilSummary> {
    if let Some(addr) = &a.live {
        crate::live::parse_addr(addr)?;
    }
    if !(0.0..=crate::live::MAX_WAIT_S).contains(&a.live_wait_s) {
        bail!("--live-wait-s {}: allowed 0 ..= {} s", a.live_wait_s, crate::live::MAX_WAIT_S);
    }
    let t_start = Instant::now();
    let s = super::load_scenario(a.scenario.as_deref())?;
    // The LinCov envelope: from a file, or computed now along the scenario's reference (before
    // anything of the run exists on disk) and written into the run's domain, where the recorder
    // reads it (it goes with the domain).
    let computed = if a.envelope.is_none() && !a.no_lincov {
        let t0 = Instant::now();
        let opts = covariance::Options { sample_every_s: 2.0, ..covariance::Options::default() };
        let l = covariance::run(&s, &opts)?;
        eprintln!("[sil] LinCov envelope computed in {:.1} s", t0.elapsed().as_secs_f64());
        Some(Envelope::from_lincov(&l, &format!("lincov {}", s.name)))
    } else {
        None
    };
    let removed = super::cleanup_stale_domains();
    if removed > 0 {
        eprintln!("[sil] removed {removed} stale domain(s) of dead runs");
    }
    let domain = Domain::unique(a.id.seed);
    let cfg = domain.config()?;
    let mut envelope_file = a.envelope.clone();
    if let Some(e) = &computed {
        let path = domain.root().join("envelope.json");
        std::fs::write(&path, serde_json::to_string(e)?).with_context(|| format!("writing {}", path.display()))?;
        envelope_file = Some(path);
    }
    let envelope = envelope_file.as_deref().map(Envelope::load).transpose()?;
    // The checker's ports first: the services exist before any child opens them.
    let (mut consumer, data_ready) = Consumer::new(&domain, role::CHECKER, false)?;
    let (tx, lines) = mpsc::channel();
    let mut children: Vec<Child> = Vec::new();
    let result = (|| -> Result<SilSummary> {
        let seedrun = ["--seed".to_owned(), a.id.seed.to_string(), "--run".to_owned(), a.id.run.to_string()];
        if a.record.is_some() || a.live.is_some() {
            let mut args = common_args(&domain, a);
            args.extend(seedrun.iter().cloned());
            if let Some(path) = &a.record {
                args.extend(["--record".to_owned(), path.display().to_string()]);
            }
            if let Some(addr) = &a.live {
                args.extend(["--live".to_owned(), addr.clone(), "--live-wait-s".to_owned(), a.live_wait_s.to_string()]);
            }
            if let Some(e) = &envelope_file {
                args.extend(["--envelope".to_owned(), e.display().to_string()]);
            }
            let mut c = spawn(role::RECORDER, "lander-recorder", &args, &tx)?;
            await_ready(&mut c, &lines, &mut children)?;
            children.push(c);
        }
        let mut consumers = vec!["--consumer".to_owned(), role::CHECKER.to_owned()];
        if a.record.is_some() || a.live.is_some() {
            consumers.extend(["--consumer".to_owned(), role::RECORDER.to_owned()]);
        }
        let mut args = common_args(&domain, a);
        args.extend(consumers.iter().cloned());
        args.extend(faults_of(a, &[FaultKind::NonFiniteCmd]));
        let mut c = spawn(role::FSW, "lander-fsw", &args, &tx)?;
        await_ready(&mut c, &lines, &mut children)?;
        children.push(c);
        let mut args = common_args(&domain, a);
        args.extend(seedrun.iter().cloned());
        args.extend(consumers);
        if let Some(n) = a.frames {
            args.extend(["--frames".to_owned(), n.to_string()]);
        }
        if a.realtime {
            args.push("--realtime".to_owned());
        }
        args.extend(faults_of(a, &[FaultKind::MalformedFrame, FaultKind::NonFiniteFrame, FaultKind::FutureFrame]));
        let mut c = spawn(role::PLANT, "lander-plant", &args, &tx)?;
        await_ready(&mut c, &lines, &mut children)?;
        children.push(c);
        // Truth is for the recorder and the checker only: assert it on the live system.
        let readers = super::truth_readers(&consumer.node, &cfg)?;
        if readers.iter().any(|r| r == role::FSW || r == role::PLANT) {
            bail!("the truth topic is read by {readers:?}; only the recorder and the checker may read it");
        }
        let mut sum = supervise(a, &s, envelope, &domain, &mut consumer, &data_ready, &mut children, &lines, t_start)?;
        sum.truth_readers = readers;
        Ok(sum)
    })();
    // Whatever happened, no child outlives the supervisor.
    for c in children.iter_mut() {
        if c.status.is_none() {
            let _ = c.proc.kill();
            let _ = c.proc.wait();
        }
    }
    drop(data_ready);
    drop(consumer);
    super::cleanup_dead_nodes(&cfg);
    super::remove_domain(&domain);
    result
}

/// The injected kills, each with when it fired.
fn kills_of(a: &SilArgs) -> Vec<(Fault, Option<Instant>)> {
    a.faults
        .iter()
        .filter(|f| matches!(f.kind, FaultKind::KillPlant | FaultKind::KillFsw | FaultKind::KillRecorder))
        .map(|f| (*f, None))
        .collect()
}

/// Checks the run and watches the children until every child has exited; returns the summary.
fn supervise(
    a: &SilArgs,
    s: &interfaces::scenario::Scenario,
    envelope: Option<Envelope>,
    domain: &Domain,
    consumer: &mut Consumer,
    data_ready: &Listener<Ipc>,
    children: &mut [Child],
    lines: &mpsc::Receiver<(&'static str, String)>,
    t_start: Instant,
) -> Result<SilSummary> {
    let frame_s = 1.0 / f64::from(s.time.minor_frame_hz.max(1));
    let mut checker = Checker::new(frame_s, envelope);
    let mut kills = kills_of(a);
    let waitset =
        super::ix(WaitSetBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled).create::<Ipc>(), "waitset")?;
    let data_guard = super::ix(waitset.attach_notification(data_ready), "attaching the data listener")?;
    let tick = super::ix(waitset.attach_interval(LIVENESS_PERIOD), "attaching the tick")?;
    let mut failure: Option<anyhow::Error> = None;
    let mut ended_at: Option<Instant> = None;
    let on_event = |id: WaitSetAttachmentId<Ipc>| -> CallbackProgression {
        let mut step = || -> Result<bool> {
            if id.has_event_from(&data_guard) {
                super::ix(data_ready.try_wait(|_| {}), "data notification")?;
            }
            let took = take_frames(consumer, &mut checker, &mut kills, children)?;
            if id.has_event_from(&tick) || took {
                return watch_children(children, lines, &mut ended_at);
            }
            Ok(true)
        };
        match step() {
            Ok(true) => CallbackProgression::Continue,
            Ok(false) => CallbackProgression::Stop,
            Err(e) => {
                failure = Some(e);
                CallbackProgression::Stop
            }
        }
    };
    super::ix(waitset.wait_and_process(on_event), "waiting")?;
    if let Some(e) = failure {
        return Err(e);
    }
    // The children are gone: take what is left (the last frames and the end).
    let mut tail = Vec::new();
    consumer.poll(&mut |fs| tail.push(*fs))?;
    for fs in &tail {
        checker.frame(fs);
    }
    take_lines(lines, children);
    let wall_s = t_start.elapsed().as_secs_f64();
    summarize(a, s, domain, consumer, checker, children, &kills, frame_s, wall_s)
}

/// Hands the frames waiting to the checker and fires the kills due; returns whether any came.
fn take_frames(
    consumer: &mut Consumer,
    checker: &mut Checker,
    kills: &mut [(Fault, Option<Instant>)],
    children: &mut [Child],
) -> Result<bool> {
    let mut frames = Vec::new();
    consumer.poll(&mut |fs| frames.push(*fs))?;
    for fs in &frames {
        let k = checker.frame(fs);
        for (f, fired) in kills.iter_mut() {
            if fired.is_none() && k >= f.frame {
                let r = match f.kind {
                    FaultKind::KillPlant => role::PLANT,
                    FaultKind::KillFsw => role::FSW,
                    _ => role::RECORDER,
                };
                if let Some(c) = children.iter_mut().find(|c| c.role == r && c.status.is_none()) {
                    eprintln!("[sil] fault {f}: SIGKILL to the {r} process");
                    c.proc.kill()?;
                    c.killed_by_fault = true;
                }
                *fired = Some(Instant::now());
            }
        }
    }
    Ok(!frames.is_empty())
}

/// Takes the children's lines waiting.
fn take_lines(lines: &mpsc::Receiver<(&'static str, String)>, children: &mut [Child]) {
    while let Ok((r, line)) = lines.try_recv() {
        if let Some(c) = children.iter_mut().find(|c| c.role == r) {
            take_line(c, line);
        }
    }
}

/// Takes the children's lines and exits, and kills those still running [`EXIT_GRACE`] after the
/// plant or the host ended (`ended_at`); returns whether any child still runs.
fn watch_children(
    children: &mut [Child],
    lines: &mpsc::Receiver<(&'static str, String)>,
    ended_at: &mut Option<Instant>,
) -> Result<bool> {
    take_lines(lines, children);
    for c in children.iter_mut().filter(|c| c.status.is_none()) {
        if let Some(st) = c.proc.try_wait()? {
            c.status = Some(st);
            c.exited_at = Some(Instant::now());
        }
    }
    let main_ended = children.iter().any(|c| (c.role == role::PLANT || c.role == role::FSW) && c.status.is_some());
    if main_ended && ended_at.is_none() {
        *ended_at = Some(Instant::now());
    }
    if let Some(t) = *ended_at
        && t.elapsed() > EXIT_GRACE
    {
        for c in children.iter_mut().filter(|c| c.status.is_none()) {
            eprintln!("[sil] the {} process did not exit within {:?}; killing it", c.role, EXIT_GRACE);
            c.proc.kill()?;
            c.status = Some(c.proc.wait()?);
            c.exited_at = Some(Instant::now());
            c.hung = true;
        }
    }
    Ok(!children.iter().all(|c| c.status.is_some()))
}

/// The summary of the run, once every child has exited.
fn summarize(
    a: &SilArgs,
    s: &interfaces::scenario::Scenario,
    domain: &Domain,
    consumer: &Consumer,
    checker: Checker,
    children: &[Child],
    kills: &[(Fault, Option<Instant>)],
    frame_s: f64,
    wall_s: f64,
) -> Result<SilSummary> {
    let Checker { record, check, violations, last, .. } = checker;
    let frames_checked = record.len() as u64;
    let end = consumer.end().map(|m| super::plant_end(&m)).transpose()?;
    let result = match &end {
        Some(e) if !record.is_empty() => {
            Some(record.finish(s, a.id.seed, a.id.run, e, last.as_ref().map(|(t, l)| (t, l)))?)
        }
        _ => None,
    };
    let report = |r: &str| children.iter().find(|c| c.role == r).and_then(|c| c.report.clone());
    let plant: Option<PlantReport> = report(role::PLANT).and_then(|t| serde_json::from_str(&t).ok());
    let fsw: Option<FswReport> = report(role::FSW).and_then(|t| serde_json::from_str(&t).ok());
    let recorder: Option<RecorderReport> = report(role::RECORDER).and_then(|t| serde_json::from_str(&t).ok());
    let kill_time = kills.iter().find_map(|(_, t)| *t);
    let processes = process_statuses(children, kill_time);
    let check_summary = check.summary();
    let exit_code = exit_code(a, end.as_ref(), &processes, result.as_ref().map(|r| &r.summary), check_summary.pass);
    let flight_s = end.map_or(frames_checked, |e| e.frames) as f64 * frame_s;
    Ok(SilSummary {
        scenario: s.name.to_string(),
        seed: a.id.seed,
        run: a.id.run,
        domain: domain.name().to_owned(),
        truth_readers: Vec::new(),
        end: end.map(|e| e.reason.name().to_owned()),
        summary: result.as_ref().map(|r| r.summary.clone()),
        frames_checked,
        commands_digest: result.as_ref().map(|r| format!("{:016x}", r.commands_digest)),
        final_truth_bits: result.as_ref().map(|r| truth_bits(&r.final_truth)),
        check: check_summary,
        violations,
        wall_s,
        flight_s,
        speedup: flight_s / wall_s,
        ipc_round_trip: plant.as_ref().map(|p| p.round_trip),
        ipc_transport: plant.as_ref().map(|p| p.transport),
        processes,
        plant,
        fsw,
        recorder,
        faults: a.faults.iter().map(|f| f.to_string()).collect(),
        recording: a.record.as_ref().map(|p| p.display().to_string()),
        exit_code,
    })
}

/// Every child's fate; `kill_time` is when the first injected kill fired.
fn process_statuses(children: &[Child], kill_time: Option<Instant>) -> Vec<ProcessStatus> {
    children
        .iter()
        .map(|c| {
            use std::os::unix::process::ExitStatusExt;
            ProcessStatus {
                role: c.role.to_owned(),
                exit_code: c.status.and_then(|s| s.code()),
                signal: c.status.and_then(|s| s.signal()),
                killed_by_fault: c.killed_by_fault,
                hung: c.hung,
                exited_after_kill_ms: match (kill_time, c.exited_at) {
                    (Some(k), Some(e)) if !c.killed_by_fault => {
                        Some(e.saturating_duration_since(k).as_secs_f64() * 1e3)
                    }
                    _ => None,
                },
            }
        })
        .collect()
}

/// The exit code of `lander sil` (see the module doc) for a run that ended with `end`, whose
/// children ended as `processes`, with or without its summary (`summarized`), whose envelopes
/// passed or not.
fn exit_code(
    a: &SilArgs,
    end: Option<&PlantEnd>,
    processes: &[ProcessStatus],
    summary: Option<&RunSummary>,
    envelopes_pass: bool,
) -> i32 {
    let ok = |r: &str| processes.iter().find(|p| p.role == r).is_none_or(|p| p.exit_code == Some(0) && !p.hung);
    // The plant ended the run itself (touchdown, the frame limit, a non-finite value) rather than
    // losing a peer; a run stopped by `--frames` is judged on its health alone.
    let judged_on = match end.map(|e| (e.reason, e.frames)) {
        Some((EndReason::FrameLimit, n)) if a.frames == Some(n) => Some(verdict::HEALTH_LIMITS),
        Some((EndReason::Touchdown | EndReason::FrameLimit | EndReason::NonFinite, _)) => {
            Some(verdict::NO_TOUCHDOWN | verdict::TOUCHDOWN_LIMITS | verdict::HEALTH_LIMITS)
        }
        Some((EndReason::FswLost | EndReason::SupervisorLost, _)) | None => None,
    };
    let (Some(bits), Some(sum), true, true) = (judged_on, summary, ok(role::PLANT), ok(role::FSW)) else { return 2 };
    let judged = sum.verdict.exit_code_of(bits);
    if judged != 0 {
        judged
    } else if !ok(role::RECORDER) {
        3
    } else if !envelopes_pass {
        1
    } else {
        0
    }
}

/// The bits of a truth state: r, v, q (x y z w), ω, ΔV.
pub fn truth_bits(x: &sim::dynamics::TruthState) -> Vec<u64> {
    let q = x.q_body_to_mci;
    x.r_mci
        .iter()
        .chain(x.v_mci.iter())
        .copied()
        .chain([q.i, q.j, q.k, q.w])
        .chain(x.omega_body.iter().copied())
        .chain([x.dv_m_s])
        .map(f64::to_bits)
        .collect()
}

/// The summary as text.
pub fn summary_text(s: &SilSummary) -> String {
    let mut out = format!(
        "SIL run, scenario `{}`, seed {} run {} (domain {}): {}\n",
        s.scenario,
        s.seed,
        s.run,
        s.domain,
        s.end.as_deref().unwrap_or("PLANT LOST")
    );
    if let Some(r) = &s.summary {
        out.push_str(&report::text::run_text(r));
    }
    out.push_str(&super::check::summary_text(&s.check));
    out.push_str(&format!(
        "wall {:.2} s for {:.1} s of flight ({:.0}x real time); {} frames checked, {} envelope excursions\n",
        s.wall_s, s.flight_s, s.speedup, s.frames_checked, s.violations
    ));
    if let (Some(r), Some(t)) = (&s.ipc_round_trip, &s.ipc_transport) {
        out.push_str(&format!(
            "IPC round trip per frame: median {:.1} us, p99 {:.1} us, max {:.0} us (transport alone: median {:.1} us, p99 {:.1} us)\n",
            r.median_us, r.p99_us, r.max_us, t.median_us, t.p99_us
        ));
    }
    if let Some(p) = &s.plant
        && (p.commands_refused > 0 || p.deadline_misses > 0 || !p.consumers_lost.is_empty())
    {
        out.push_str(&format!(
            "plant: {} commands refused, {} deadline misses, consumers lost: {:?}\n",
            p.commands_refused, p.deadline_misses, p.consumers_lost
        ));
    }
    if let Some(f) = &s.fsw {
        out.push_str(&format!(
            "flight-software host: {} frames stepped, {} refused, median step {:.1} us, ended: {}\n",
            f.frames_stepped, f.frames_refused, f.step_median_us, f.end
        ));
    }
    for p in &s.processes {
        out.push_str(&format!(
            "process {:<9} exit {:>4} signal {:>4}{}{}{}\n",
            p.role,
            p.exit_code.map_or("-".into(), |c| c.to_string()),
            p.signal.map_or("-".into(), |c| c.to_string()),
            if p.killed_by_fault { " (killed by the injected fault)" } else { "" },
            if p.hung { " (hung; killed)" } else { "" },
            p.exited_after_kill_ms.map_or(String::new(), |ms| format!(" (exited {ms:.0} ms after the kill)"))
        ));
    }
    if let Some(r) = &s.recording {
        out.push_str(&format!("recording: {r}\n"));
    }
    out.push_str(&format!("exit code {}\n", s.exit_code));
    out
}
