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
//!
//! # Modules
//!
//! - [`ports`]: the iceoryx2 nodes, services and ports every process opens, and the event ids.
//! - [`peer`]: whether a peer's node is alive, the [`Peer`] a waiter checks, who reads truth.
//! - [`domain`]: a run's isolated [`Domain`], and the cleanup of what dead nodes and runs leave.
//! - [`producer`]: the consumers as the plant and the host see them ([`Consumers`]), and [`linger`].
//! - [`consumer`]: the recorder's and the checker's side: subscriptions, frame reassembly, acks.
//! - [`fault`]: the faults `--fault KIND@FRAME` injects.
//! - [`process`]: what every child process shares: arguments, scenario, `ready` and `report` lines.
//! - [`latency`]: median, 99th percentile and largest of the round trips and step times.
//! - [`truth`]: the truth and end messages to and from the plant's own types, bit for bit.
//! - [`plant_host`]: the plant process (`lander-plant`), which drives the lockstep.
//! - [`fsw_host`]: the flight-software host process (`lander-fsw`).
//! - [`recorder`]: the recorder process (`lander-recorder`), which writes the MCAP recording.
//! - [`recording`]: the MCAP channels and schemas, the writer with its digest, and the reader that
//!   proves a recording (complete, incomplete or corrupt).
//! - [`check`]: the live envelope check (filter 3σ and LinCov envelopes).
//! - [`supervisor`]: `lander sil`: starts and watches the children, checks the run, reports.
//! - [`replay`]: `lander replay` and `lander report` on a recording.
//! - [`fuzz`]: decoder fuzzing of what the tools read from outside (frames, commands, shards,
//!   recordings, scenarios): CI's fixed budget and `lander bench --fuzz`.

pub mod check;
pub mod consumer;
pub mod domain;
pub mod fault;
pub mod fsw_host;
pub mod fuzz;
pub mod latency;
pub mod live;
pub mod peer;
pub mod plant_host;
pub mod ports;
pub mod process;
pub mod producer;
pub mod recorder;
pub mod recording;
pub mod replay;
pub mod supervisor;
pub mod truth;

pub use domain::{Domain, cleanup_dead_nodes, cleanup_stale_domains, leave, remove_domain};
pub use fault::{Fault, FaultKind};
pub use latency::{Latency, percentiles_us};
pub use peer::{Liveness, Peer, liveness, truth_readers};
pub use ports::{Ipc, event, ids, ix, listener, node, notifier, notify, publisher, pubsub, send, subscriber};
pub use process::{ChildArgs, RunId, announce_ready, announce_report, load_scenario};
pub use producer::{Consumers, linger};
pub use truth::{end_msg, frame_truth, plant_end, truth_msg};

use core::time::Duration;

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
/// How long a producer waits at the end for its readers to finish before it leaves anyway.
pub const LINGER_MAX: Duration = Duration::from_secs(10);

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
