//! Software in the loop: the plant, the flight-software host and the recorder as separate
//! processes connected by iceoryx2 shared memory, supervised (and checked) by `lander sil`.
//!
//! # Protocol
//!
//! Deterministic lockstep. For frame k the plant publishes the truth (topic `truth`, read only by
//! the recorder and the checker) and the sensor frame (`sensor_frame`), then wakes the
//! flight-software host (event `frame_ready`). The host steps the partition and publishes the
//! telemetry and the command for frame k, then wakes the plant (`cmd_ready`). The plant applies
//! the command and goes on to k + 1. Nothing is dropped or reordered: every message carries k and
//! the receivers check it.
//!
//! The recorder and the checker ("consumers") are not in the lockstep. They wake on `data_ready`
//! (every [`NOTIFY_EVERY`] frames and at the end), drain their queues and acknowledge the frames
//! they have taken (`ack/<name>`, `ack_ready`). The plant never runs more than [`WINDOW`] frames
//! ahead of a live consumer, and a consumer's queues hold twice that, so a slow consumer throttles
//! the run instead of losing data; a dead consumer is dropped and the run goes on.
//!
//! Every wait is a blocking wait on an iceoryx2 event (a listener with a timeout, or a WaitSet)
//! bounded by [`LIVENESS_PERIOD`]; when it times out the waiter asks iceoryx2 whether its peer's
//! node is still alive, so a dead peer is noticed within one period plus the check.
//!
//! # Isolation
//!
//! Each run lives in its own [`Domain`]: an iceoryx2 prefix for every shared-memory object and
//! its own root directory, so parallel runs and tests never see each other. The supervisor
//! removes the stale resources of dead nodes in its domain, and at start-up those of domains
//! whose supervisor process is gone.

pub mod check;
pub mod consumer;
pub mod fsw_host;
pub mod plant_host;
pub mod recorder;
pub mod recording;
pub mod replay;
pub mod supervisor;

use anyhow::{Context, Result, anyhow, bail};
use core::fmt::Debug;
use core::time::Duration;
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use interfaces::scenario::Scenario;
use std::path::{Path as StdPath, PathBuf};

/// The iceoryx2 service variant used: inter-process, shared memory.
pub type Ipc = ipc::Service;

/// Most frames the plant may run ahead of a live consumer.
pub const WINDOW: u64 = 512;
/// Queue length of a consumer's subscriptions (twice the window: telemetry and commands of a frame
/// arrive after its truth, and one drain may straddle a window boundary).
pub const CONSUMER_BUFFER: usize = 2 * WINDOW as usize;
/// The plant wakes the consumers every this many frames.
pub const NOTIFY_EVERY: u64 = 32;
/// Longest blocking wait before a waiter checks that its peer is alive. 100 ms keeps the 1 s
/// detection requirement with a tenfold margin and costs nothing while messages flow.
pub const LIVENESS_PERIOD: Duration = Duration::from_millis(100);
/// How long a host waits for its peer to appear at start-up.
pub const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);

/// Service names (inside the run's domain).
pub mod topic {
    /// Plant → host, recorder: [`interfaces::msgs::SensorFrame`].
    pub const SENSOR_FRAME: &str = "lander/sensor_frame";
    /// Plant → recorder, checker: [`interfaces::wire::TruthMsg`].
    pub const TRUTH: &str = "lander/truth";
    /// Host → plant, recorder, checker: [`interfaces::msgs::ActuatorCmd`].
    pub const ACTUATOR_CMD: &str = "lander/actuator_cmd";
    /// Host → plant, recorder, checker: [`interfaces::msgs::Telemetry`].
    pub const TELEMETRY: &str = "lander/telemetry";
    /// Plant → everyone: [`interfaces::wire::PlantEndMsg`] (history 1).
    pub const END: &str = "lander/end";
    /// Consumer → plant: [`interfaces::wire::AckMsg`], one service per consumer.
    pub const ACK_PREFIX: &str = "lander/ack/";
    /// Event plant → host: a sensor frame (or the end) is waiting.
    pub const FRAME_READY: &str = "lander/frame_ready";
    /// Event host → plant: a command is waiting.
    pub const CMD_READY: &str = "lander/cmd_ready";
    /// Event plant → consumers: data is waiting.
    pub const DATA_READY: &str = "lander/data_ready";
    /// Event consumers → plant: an acknowledgement is waiting.
    pub const ACK_READY: &str = "lander/ack_ready";
}

/// Node names of the processes (one node each).
pub mod role {
    /// The plant process.
    pub const PLANT: &str = "plant";
    /// The flight-software host.
    pub const FSW: &str = "fsw";
    /// The recorder.
    pub const RECORDER: &str = "recorder";
    /// The envelope checker inside `lander sil`.
    pub const CHECKER: &str = "checker";
}

/// An isolated iceoryx2 domain: the prefix of every resource and a root directory of its own.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Domain {
    name: String,
}

impl Domain {
    /// A fresh domain for a run of `seed` started by this process: `ldr<pid>s<seed>n<nonce>_`.
    pub fn unique(seed: u64) -> Domain {
        let nonce = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos() ^ (d.as_secs() as u32).rotate_left(7));
        Domain { name: format!("ldr{}s{}n{:08x}_", std::process::id(), seed, nonce) }
    }

    /// A domain by name (as passed to the child processes).
    pub fn named(name: &str) -> Result<Domain> {
        if name.is_empty() || name.len() > 48 || !name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
            bail!("domain `{name}`: expected 1-48 characters from [A-Za-z0-9_]");
        }
        Ok(Domain { name: name.to_owned() })
    }

    /// The name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Directory holding every domain's root.
    pub fn base_dir() -> PathBuf {
        std::env::temp_dir().join("lander-sil")
    }

    /// This domain's root directory.
    pub fn root(&self) -> PathBuf {
        Self::base_dir().join(&self.name)
    }

    /// PID of the supervisor that created the domain, from its name.
    pub fn owner_pid(&self) -> Option<u32> {
        self.name.strip_prefix("ldr")?.split('s').next()?.parse().ok()
    }

    /// The iceoryx2 configuration of the domain.
    pub fn config(&self) -> Result<Config> {
        let root = self.root();
        std::fs::create_dir_all(&root).with_context(|| format!("creating {}", root.display()))?;
        let mut cfg = Config::default();
        cfg.global.prefix = ix(FileName::new(self.name.as_bytes()), "domain prefix")?;
        let mut text = root.to_str().ok_or_else(|| anyhow!("temporary directory is not UTF-8"))?.to_owned();
        if !text.ends_with('/') {
            text.push('/');
        }
        cfg.global.set_root_path(&ix(Path::new(text.as_bytes()), "domain root path")?);
        Ok(cfg)
    }
}

/// An iceoryx2 result as an `anyhow` one, naming what failed.
pub fn ix<T, E: Debug>(r: core::result::Result<T, E>, what: &str) -> Result<T> {
    r.map_err(|e| anyhow!("iceoryx2: {what}: {e:?}"))
}

/// The node of one process in `domain`. Signal handling is left to the operating system, so
/// Ctrl-C and SIGTERM end a process at once (its leftovers are stale resources, cleaned up by the
/// supervisor).
pub fn node(domain: &Domain, role: &str) -> Result<Node<Ipc>> {
    let cfg = domain.config()?;
    let name = ix(NodeName::new(role), "node name")?;
    ix(
        NodeBuilder::new().name(&name).config(&cfg).signal_handling_mode(SignalHandlingMode::Disabled).create::<Ipc>(),
        "creating node",
    )
}

/// A publish-subscribe service. Every process opens every service through this one function, so
/// their quality-of-service settings always agree.
pub fn pubsub<T: Debug + ZeroCopySend>(
    node: &Node<Ipc>,
    name: &str,
    history: usize,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>> {
    let service_name = ix(ServiceName::new(name), "service name")?;
    ix(
        node.service_builder(&service_name)
            .publish_subscribe::<T>()
            // Never block a publisher on a full queue: the window protocol keeps live consumers
            // from filling theirs, and a dead one must not stall the run.
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(CONSUMER_BUFFER)
            .subscriber_max_borrowed_samples(2)
            .history_size(history)
            .max_subscribers(4)
            .max_publishers(2)
            .max_nodes(6)
            .open_or_create(),
        &format!("service {name}"),
    )
}

/// An event service (see [`pubsub`]).
pub fn event(node: &Node<Ipc>, name: &str) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>> {
    let service_name = ix(ServiceName::new(name), "service name")?;
    ix(
        node.service_builder(&service_name).event().max_notifiers(4).max_listeners(4).max_nodes(6).open_or_create(),
        &format!("event {name}"),
    )
}

/// A publisher on `name`.
pub fn publisher<T: Debug + ZeroCopySend>(
    node: &Node<Ipc>,
    name: &str,
    history: usize,
) -> Result<Publisher<Ipc, T, ()>> {
    ix(
        pubsub::<T>(node, name, history)?.publisher_builder().max_loaned_samples(2).create(),
        &format!("publisher {name}"),
    )
}

/// A subscriber on `name` with a queue of `buffer` samples.
pub fn subscriber<T: Debug + ZeroCopySend>(
    node: &Node<Ipc>,
    name: &str,
    history: usize,
    buffer: usize,
) -> Result<Subscriber<Ipc, T, ()>> {
    ix(
        pubsub::<T>(node, name, history)?.subscriber_builder().buffer_size(buffer).create(),
        &format!("subscriber {name}"),
    )
}

/// A notifier on event `name`.
pub fn notifier(node: &Node<Ipc>, name: &str) -> Result<Notifier<Ipc>> {
    ix(event(node, name)?.notifier_builder().create(), &format!("notifier {name}"))
}

/// A listener on event `name`.
pub fn listener(node: &Node<Ipc>, name: &str) -> Result<Listener<Ipc>> {
    ix(event(node, name)?.listener_builder().create(), &format!("listener {name}"))
}

/// Sends `value` on `publisher` (loaned in shared memory, written in place).
pub fn send<T: Debug + ZeroCopySend + Copy>(publisher: &Publisher<Ipc, T, ()>, value: T) -> Result<()> {
    let sample = ix(publisher.loan_uninit(), "loan")?;
    ix(sample.write_payload(value).send(), "send")?;
    Ok(())
}

/// Wakes the listeners of `notifier` with `id`.
pub fn notify(notifier: &Notifier<Ipc>, id: usize) -> Result<()> {
    ix(notifier.notify_with_custom_event_id(EventId::new(id)), "notify")?;
    Ok(())
}

/// Event ids.
pub mod ids {
    /// A frame is waiting.
    pub const FRAME: usize = 1;
    /// The run ended.
    pub const END: usize = 2;
    /// Data or an acknowledgement is waiting.
    pub const DATA: usize = 3;
}

/// What iceoryx2 knows about a peer's node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Liveness {
    /// Its process holds its node.
    Alive,
    /// Its process died without removing its node.
    Dead,
    /// No node of that name (not started yet, or gone and cleaned up).
    Absent,
}

/// The liveness of the node named `role` in the domain of `cfg`.
pub fn liveness(cfg: &Config, role: &str) -> Liveness {
    let mut state = Liveness::Absent;
    let _ = Node::<Ipc>::list(cfg, |n| {
        let (name, s) = match &n {
            NodeState::Alive(v) => (v.details().as_ref().map(|d| d.name().as_str().to_owned()), Liveness::Alive),
            NodeState::Dead(v) => (v.details().as_ref().map(|d| d.name().as_str().to_owned()), Liveness::Dead),
            _ => (None, Liveness::Absent),
        };
        if name.as_deref() == Some(role) {
            // A live node of that name wins over a dead leftover.
            if s == Liveness::Alive || state == Liveness::Absent {
                state = s;
            }
        }
        CallbackProgression::Continue
    });
    state
}

/// Names of the live nodes subscribed to the truth topic. The supervisor checks at start-up that
/// the flight-software host is not among them.
pub fn truth_readers(node: &Node<Ipc>, cfg: &Config) -> Result<Vec<String>> {
    let service = pubsub::<interfaces::wire::TruthMsg>(node, topic::TRUTH, 0)?;
    let mut ids = Vec::new();
    service.dynamic_config().list_subscribers(|d| {
        ids.push(d.node_id);
        CallbackProgression::Continue
    });
    let mut names = Vec::new();
    ix(
        Node::<Ipc>::list(cfg, |n| {
            if let NodeState::Alive(v) = &n
                && ids.contains(n.node_id())
            {
                names.push(v.details().as_ref().map_or_else(|| "?".to_owned(), |d| d.name().as_str().to_owned()));
            }
            CallbackProgression::Continue
        }),
        "listing nodes",
    )?;
    names.sort();
    Ok(names)
}

/// Tracks a peer: lost when its node is dead, or absent after it was once seen.
#[derive(Debug)]
pub struct Peer {
    role: &'static str,
    seen: bool,
    since: std::time::Instant,
}

impl Peer {
    /// A peer not yet seen.
    pub fn new(role: &'static str) -> Peer {
        Peer { role, seen: false, since: std::time::Instant::now() }
    }

    /// Notes that the peer was seen working (a message from it arrived).
    pub fn mark_seen(&mut self) {
        self.seen = true;
    }

    /// Checks the peer; an error says why it is considered lost.
    pub fn check(&mut self, cfg: &Config) -> Result<()> {
        match liveness(cfg, self.role) {
            Liveness::Alive => {
                self.seen = true;
                Ok(())
            }
            Liveness::Dead => bail!("the {} process died (its iceoryx2 node is dead)", self.role),
            Liveness::Absent if self.seen => bail!("the {} process left", self.role),
            Liveness::Absent if self.since.elapsed() > STARTUP_TIMEOUT => {
                bail!("the {} process did not appear within {:?}", self.role, STARTUP_TIMEOUT)
            }
            Liveness::Absent => Ok(()),
        }
    }
}

/// Consumers (the recorder, the checker) as their producers see them: progress from their
/// acknowledgements, liveness from iceoryx2.
#[derive(Debug)]
pub struct Consumers {
    list: Vec<ConsumerState>,
}

#[derive(Debug)]
struct ConsumerState {
    name: &'static str,
    acks: Subscriber<Ipc, interfaces::wire::AckMsg, ()>,
    done: u64,
    finished: bool,
    peer: Peer,
    lost: bool,
}

impl Consumers {
    /// Subscribes to the acknowledgements of `names` (each `recorder` or `checker`).
    pub fn new(node: &Node<Ipc>, names: &[String]) -> Result<Consumers> {
        let mut list = Vec::new();
        for c in names {
            let name: &'static str = match c.as_str() {
                role::RECORDER => role::RECORDER,
                role::CHECKER => role::CHECKER,
                other => bail!("unknown consumer `{other}` (expected {} or {})", role::RECORDER, role::CHECKER),
            };
            let acks = subscriber(node, &format!("{}{name}", topic::ACK_PREFIX), 1, 4)?;
            list.push(ConsumerState { name, acks, done: 0, finished: false, peer: Peer::new(name), lost: false });
        }
        Ok(Consumers { list })
    }

    /// Takes the acknowledgements waiting.
    pub fn drain(&mut self) -> Result<()> {
        for c in &mut self.list {
            while let Some(a) = ix(c.acks.receive(), "acknowledgement")? {
                c.done = c.done.max(a.frames_done);
                c.finished |= a.finished == 1;
                c.peer.mark_seen();
            }
        }
        Ok(())
    }

    /// Checks every consumer not yet finished or lost; returns the names of those found lost now
    /// (dead, or gone without finishing).
    pub fn check(&mut self, cfg: &Config) -> Vec<(&'static str, String)> {
        let mut lost = Vec::new();
        for c in self.list.iter_mut().filter(|c| !c.lost && !c.finished) {
            if let Err(e) = c.peer.check(cfg) {
                c.lost = true;
                lost.push((c.name, format!("{e:#}")));
            }
        }
        lost
    }

    /// Whether every live consumer is less than [`WINDOW`] frames behind frame `k`.
    pub fn within_window(&self, k: u64) -> bool {
        self.list.iter().all(|c| c.lost || c.finished || k < c.done.saturating_add(WINDOW))
    }

    /// Whether every consumer has finished or is lost.
    pub fn all_finished(&self) -> bool {
        self.list.iter().all(|c| c.lost || c.finished)
    }

    /// Names of the consumers lost.
    pub fn lost(&self) -> Vec<String> {
        self.list.iter().filter(|c| c.lost).map(|c| c.name.to_owned()).collect()
    }
}

/// How long a producer waits at the end for its readers to finish before it leaves anyway.
pub const LINGER_MAX: Duration = Duration::from_secs(10);

/// Blocks (on `ready`, bounded by [`LINGER_MAX`]) until `done()` holds; `tick` runs after every
/// wake-up, e.g. to check peers. Returns whether `done()` held.
pub fn linger(ready: &Listener<Ipc>, mut done: impl FnMut() -> Result<bool>) -> Result<bool> {
    let t0 = std::time::Instant::now();
    while t0.elapsed() < LINGER_MAX {
        if done()? {
            return Ok(true);
        }
        ix(ready.timed_wait(|_| {}, LIVENESS_PERIOD), "lingering")?;
    }
    Ok(false)
}

/// Removes the stale resources of every dead node in the domain of `cfg`; returns how many.
pub fn cleanup_dead_nodes(cfg: &Config) -> usize {
    let mut dead = Vec::new();
    let _ = Node::<Ipc>::list(cfg, |n| {
        if let NodeState::Dead(v) = n {
            dead.push(v);
        }
        CallbackProgression::Continue
    });
    dead.into_iter().filter(|v| v.clone().try_remove_stale_resources().is_ok()).count()
}

/// Removes everything a domain left behind: its root directory and every shared-memory object
/// under its prefix (among them iceoryx2's per-domain management segment, which no node owns).
/// Only for a domain none of whose processes runs any more: the prefix is unique to one run, so
/// nothing else can be under it.
pub fn remove_domain(d: &Domain) {
    let _ = std::fs::remove_dir_all(d.root());
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(d.name()) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

fn pid_alive(pid: u32) -> bool {
    // Linux: a process exists while /proc/<pid> does (iceoryx2's ipc service is POSIX anyway).
    StdPath::new("/proc").join(pid.to_string()).exists()
}

/// Removes domains left behind by supervisors that died: their dead nodes' resources, then the
/// directory and shared memory. Domains of live supervisors (parallel runs), and domains in which
/// some node is still alive, are not touched. Returns how many were removed.
pub fn cleanup_stale_domains() -> usize {
    let Ok(entries) = std::fs::read_dir(Domain::base_dir()) else { return 0 };
    let mut removed = 0;
    for e in entries.flatten() {
        let Some(name) = e.file_name().to_str().map(str::to_owned) else { continue };
        let Ok(d) = Domain::named(&name) else { continue };
        let Some(pid) = d.owner_pid() else { continue };
        if pid == std::process::id() || pid_alive(pid) {
            continue;
        }
        let Ok(cfg) = d.config() else { continue };
        // A process of the dead supervisor may still run (an orphan): leave its domain alone.
        let mut alive = false;
        let _ = Node::<Ipc>::list(&cfg, |n| {
            alive |= matches!(n, NodeState::Alive(_));
            CallbackProgression::Continue
        });
        if alive {
            continue;
        }
        cleanup_dead_nodes(&cfg);
        remove_domain(&d);
        removed += 1;
    }
    removed
}

/// A fault to inject, `KIND@FRAME` on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fault {
    /// What.
    pub kind: FaultKind,
    /// At which frame (for kills: once the checker has seen this frame).
    pub frame: u64,
}

/// Kinds of injected faults.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultKind {
    /// SIGKILL the plant.
    KillPlant,
    /// SIGKILL the flight-software host.
    KillFsw,
    /// SIGKILL the recorder.
    KillRecorder,
    /// The plant publishes the frame with an IMU presence flag of 7.
    MalformedFrame,
    /// The plant publishes the frame with a NaN accelerometer increment.
    NonFiniteFrame,
    /// The host publishes the command with a NaN thrust.
    NonFiniteCmd,
}

impl FaultKind {
    const NAMES: [(&'static str, FaultKind); 6] = [
        ("kill-plant", FaultKind::KillPlant),
        ("kill-fsw", FaultKind::KillFsw),
        ("kill-recorder", FaultKind::KillRecorder),
        ("malformed-frame", FaultKind::MalformedFrame),
        ("nonfinite-frame", FaultKind::NonFiniteFrame),
        ("nonfinite-cmd", FaultKind::NonFiniteCmd),
    ];

    /// Command-line name.
    pub fn name(self) -> &'static str {
        Self::NAMES.iter().find(|(_, k)| *k == self).map_or("?", |(n, _)| n)
    }
}

impl std::str::FromStr for Fault {
    type Err = String;
    fn from_str(s: &str) -> core::result::Result<Fault, String> {
        let names = FaultKind::NAMES.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ");
        let (kind, frame) = s.split_once('@').ok_or_else(|| format!("`{s}`: expected KIND@FRAME ({names})"))?;
        let kind = FaultKind::NAMES
            .iter()
            .find(|(n, _)| *n == kind)
            .map(|(_, k)| *k)
            .ok_or_else(|| format!("`{kind}`: unknown fault; expected one of {names}"))?;
        let frame = frame.parse::<u64>().map_err(|e| format!("`{frame}`: {e}"))?;
        if frame == 0 && matches!(kind, FaultKind::MalformedFrame) {
            return Err("a malformed frame 0 leaves the host nothing to hold; use a frame > 0".into());
        }
        Ok(Fault { kind, frame })
    }
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}@{}", self.kind.name(), self.frame)
    }
}

/// What every child process is told: its domain and the scenario.
#[derive(clap::Args, Debug, Clone)]
pub struct ChildArgs {
    /// iceoryx2 domain of the run.
    #[arg(long)]
    pub domain: String,
    /// Scenario TOML file (default: the embedded baseline).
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

/// The scenario from a file or the embedded baseline.
pub fn load_scenario(path: Option<&StdPath>) -> Result<Scenario> {
    Ok(match path {
        Some(p) => sim::scenario::load_file(p)?,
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

/// Median, 99th percentile and largest of `v` (sorted in place) \[µs, from ns\].
pub fn percentiles_us(v: &mut [u64]) -> Latency {
    if v.is_empty() {
        return Latency { samples: 0, median_us: f64::NAN, p99_us: f64::NAN, max_us: f64::NAN };
    }
    v.sort_unstable();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 * 1e-3;
    Latency { samples: v.len() as u64, median_us: at(0.5), p99_us: at(0.99), max_us: at(1.0) }
}

/// A latency distribution.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Latency {
    /// Samples.
    pub samples: u64,
    /// Median \[µs\].
    pub median_us: f64,
    /// 99th percentile \[µs\].
    pub p99_us: f64,
    /// Largest \[µs\].
    pub max_us: f64,
}

use harness::run::{FrameTruth, PlantEnd, Touchdown};
use interfaces::conventions::TimeNs;
use interfaces::wire::{EndReason, PlantEndMsg, TruthMsg, TruthStateWire};
use interfaces::{Quat, Vec3};
use sim::dynamics::TruthState;

fn state_wire(x: &TruthState) -> TruthStateWire {
    let q = x.q_body_to_mci;
    TruthStateWire {
        r_mci_m: x.r_mci.into(),
        v_mci_m_s: x.v_mci.into(),
        q_body_to_mci: [q.i, q.j, q.k, q.w],
        omega_body_rad_s: x.omega_body.into(),
        dv_m_s: x.dv_m_s,
    }
}

fn state(w: &TruthStateWire) -> TruthState {
    let [x, y, z, s] = w.q_body_to_mci;
    TruthState {
        r_mci: Vec3::from(w.r_mci_m),
        v_mci: Vec3::from(w.v_mci_m_s),
        // The plant's own unit quaternion, bit for bit: no renormalization on the way.
        q_body_to_mci: Quat::new_unchecked(nalgebra::Quaternion::new(s, x, y, z)),
        omega_body: Vec3::from(w.omega_body_rad_s),
        dv_m_s: w.dv_m_s,
    }
}

/// The truth message of a frame.
pub fn truth_msg(t: &FrameTruth) -> TruthMsg {
    TruthMsg {
        frame: t.k,
        time_ns: t.time.0,
        x: state_wire(&t.x),
        site_mci_m: t.site_mci.into(),
        thrust_body_m_s2: t.thrust_body.into(),
    }
}

/// The frame truth of a message.
pub fn frame_truth(m: &TruthMsg) -> FrameTruth {
    FrameTruth {
        k: m.frame,
        time: TimeNs(m.time_ns),
        x: state(&m.x),
        site_mci: Vec3::from(m.site_mci_m),
        thrust_body: Vec3::from(m.thrust_body_m_s2),
    }
}

/// The end message.
pub fn end_msg(e: &PlantEnd, commands_refused: u32) -> PlantEndMsg {
    let td = e.touchdown;
    let z = [0.0; 3];
    PlantEndMsg {
        frames: e.frames,
        reason: e.reason as u32,
        landed: u32::from(td.is_some()),
        touchdown_t_s: td.map_or(0.0, |t| t.t_s),
        touchdown_r_mci_m: td.map_or(z, |t| t.r_mci.into()),
        touchdown_v_mci_m_s: td.map_or(z, |t| t.v_mci.into()),
        touchdown_site_mci_m: td.map_or(z, |t| t.site_mci.into()),
        touchdown_dv_m_s: td.map_or(0.0, |t| t.dv_m_s),
        final_x: state_wire(&e.final_x),
        site_mcmf_m: e.site_mcmf.into(),
        commands_refused,
        reserved: 0,
    }
}

/// The plant end of a message.
pub fn plant_end(m: &PlantEndMsg) -> Result<PlantEnd> {
    let reason = EndReason::from_u32(m.reason).ok_or_else(|| anyhow!("end message: unknown reason {}", m.reason))?;
    let touchdown = match m.landed {
        0 => None,
        1 => Some(Touchdown {
            t_s: m.touchdown_t_s,
            r_mci: Vec3::from(m.touchdown_r_mci_m),
            v_mci: Vec3::from(m.touchdown_v_mci_m_s),
            site_mci: Vec3::from(m.touchdown_site_mci_m),
            dv_m_s: m.touchdown_dv_m_s,
        }),
        v => bail!("end message: landed flag {v}"),
    };
    Ok(PlantEnd {
        frames: m.frames,
        reason,
        touchdown,
        final_x: state(&m.final_x),
        site_mcmf: Vec3::from(m.site_mcmf_m),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A peer that delivered data and whose node is then absent (its dead node already cleaned up
    /// by another process, which iceoryx2 does when any node of the domain is dropped) is lost at
    /// once; one never heard from is still starting. A receiver that forgot to note the data it got
    /// from a peer would wait out the start-up timeout instead: the SIL recorder once did.
    #[test]
    fn a_peer_heard_from_and_then_absent_is_lost_at_once() {
        let domain = Domain::unique(u64::from(std::process::id()));
        let cfg = domain.config().unwrap();
        let mut starting = Peer::new(role::PLANT);
        assert!(starting.check(&cfg).is_ok(), "absent, never heard from: still starting");
        let mut heard = Peer::new(role::PLANT);
        heard.mark_seen();
        let e = heard.check(&cfg).unwrap_err();
        assert!(format!("{e:#}").contains("the plant process left"), "{e:#}");
        let _ = std::fs::remove_dir_all(domain.root());
    }
}
