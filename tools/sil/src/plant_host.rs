//! The plant process (`lander-plant`): the dispersed plant of [`harness::run::PlantLoop`], driving
//! the lockstep. It owns the frame clock, publishes truth and sensor frames, applies the commands
//! it gets back, and ends the run.

use super::{Domain, Fault, FaultKind, Ipc, LIVENESS_PERIOD, Latency, NOTIFY_EVERY, Peer, ids, role, topic};
use anyhow::{Result, bail};
use harness::run::{FrameTruth, PlantEnd, PlantLoop};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{Config, Node};
use interfaces::msgs::{ActuatorCmd, SensorFrame, Telemetry};
use interfaces::wire::{EndReason, PlantEndMsg, TruthMsg};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Arguments of `lander-plant`.
#[derive(clap::Args, Debug, Clone)]
pub struct PlantArgs {
    #[command(flatten)]
    pub child: super::ChildArgs,
    #[command(flatten)]
    pub id: super::RunId,
    /// Stop after this many frames.
    #[arg(long)]
    pub frames: Option<u64>,
    /// A consumer (node name) whose acknowledgements bound how far ahead the plant may run.
    #[arg(long = "consumer")]
    pub consumers: Vec<String>,
    /// Pace frames to the wall clock and count deadline misses.
    #[arg(long)]
    pub realtime: bool,
    /// Fault to inject (malformed-frame@K, nonfinite-frame@K).
    #[arg(long = "fault")]
    pub faults: Vec<Fault>,
}

/// What the plant reports at the end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlantReport {
    /// Frames flown.
    pub frames: u64,
    /// Why the run ended.
    pub end: String,
    /// Wall time of the frame loop \[s\].
    pub wall_s: f64,
    /// Flight time covered \[s\].
    pub flight_s: f64,
    /// Round trip per frame: sensor frame published → command received \[µs\].
    pub round_trip: Latency,
    /// The round trip less the host's partition step: the transport's share \[µs\].
    pub transport: Latency,
    /// Commands refused (malformed or non-finite; the last good one was held).
    pub commands_refused: u32,
    /// Telemetry messages refused (the last good one was used for the stopping rule).
    pub telemetry_refused: u32,
    /// Messages that did not belong to the frame awaited (discarded).
    pub out_of_sequence: u32,
    /// Consumers found dead during the run (the run went on without them).
    pub consumers_lost: Vec<String>,
    /// Wall time from the last answer to noticing that the host was lost \[ms\].
    pub fsw_lost_after_ms: Option<f64>,
    /// Frames whose command arrived after the frame's wall-clock deadline (`--realtime`).
    pub deadline_misses: u64,
    /// Frames published before their wall-clock time (the run's start plus k frames): every
    /// frame but the first unpaced, none with `--realtime`.
    pub frames_before_due: u64,
    /// Faults injected.
    pub faults: Vec<String>,
}

/// Frames between two checks that the supervisor is still alive (a few milliseconds of wall time
/// unpaced, 0.32 s paced).
const SUPERVISOR_CHECK_EVERY: u64 = 16;

/// Runs the plant process; returns its exit code (0: run ended normally; 3: host lost).
pub fn main(args: PlantArgs) -> Result<i32> {
    let domain = Domain::named(&args.child.domain)?;
    let code = run(args);
    // The ports are closed: if the supervisor died, the last process out removes the domain.
    super::leave(&domain);
    code
}

fn run(args: PlantArgs) -> Result<i32> {
    let s = super::load_scenario(args.child.scenario.as_deref())?;
    let mut ports = Ports::open(&args)?;
    let mut lp = PlantLoop::new(&s, args.id.seed, args.id.run, args.frames);
    super::announce_ready()?;

    let mut flight = Flight::new(&args, &lp);
    let (reason, exit) = flight.fly(&mut ports, &mut lp)?;
    let end = lp.end(reason);
    ports.end(&end, flight.report.commands_refused)?;
    let report = flight.finish(&end, reason, lp.frame_s(), &ports.consumers);
    super::announce_report(&report)?;
    Ok(exit)
}

/// The plant's ports, its consumers and the host it waits for.
///
/// The fields are in the reverse order of their creation: a struct drops its fields in
/// declaration order, so they go as the locals they once were did (the ports before the node).
struct Ports {
    fsw: Peer,
    consumers: super::Consumers,
    ack_ready: Listener<Ipc>,
    cmd_ready: Listener<Ipc>,
    data_ready: Notifier<Ipc>,
    frame_ready: Notifier<Ipc>,
    tel_in: Subscriber<Ipc, Telemetry, ()>,
    cmd_in: Subscriber<Ipc, ActuatorCmd, ()>,
    end_out: Publisher<Ipc, PlantEndMsg, ()>,
    frame_out: Publisher<Ipc, SensorFrame, ()>,
    truth_out: Publisher<Ipc, TruthMsg, ()>,
    /// Held, never read: the node lives as long as its ports.
    _node: Node<Ipc>,
    cfg: Config,
    domain: Domain,
}

impl Ports {
    /// Opens the node and every port, and notes the consumers (started before the plant) alive.
    fn open(args: &PlantArgs) -> Result<Ports> {
        let domain = Domain::named(&args.child.domain)?;
        let cfg = domain.config()?;
        let node = super::node(&domain, role::PLANT)?;
        let truth_out = super::publisher::<TruthMsg>(&node, topic::TRUTH, 0)?;
        let frame_out = super::publisher::<SensorFrame>(&node, topic::SENSOR_FRAME, 0)?;
        let end_out = super::publisher::<PlantEndMsg>(&node, topic::END, 1)?;
        let cmd_in = super::subscriber::<ActuatorCmd>(&node, topic::ACTUATOR_CMD, 0, 4)?;
        let tel_in = super::subscriber::<Telemetry>(&node, topic::TELEMETRY, 0, 4)?;
        let frame_ready = super::notifier(&node, topic::FRAME_READY)?;
        let data_ready = super::notifier(&node, topic::DATA_READY)?;
        let cmd_ready = super::listener(&node, topic::CMD_READY)?;
        let ack_ready = super::listener(&node, topic::ACK_READY)?;
        let mut consumers = super::Consumers::new(&node, &args.consumers)?;
        // The supervisor starts the consumers before the plant: they are alive now, and from here on
        // their absence means they left.
        let _ = consumers.check(&cfg);
        let fsw = Peer::new(role::FSW);
        Ok(Ports {
            fsw,
            consumers,
            ack_ready,
            cmd_ready,
            data_ready,
            frame_ready,
            tel_in,
            cmd_in,
            end_out,
            frame_out,
            truth_out,
            _node: node,
            cfg,
            domain,
        })
    }

    /// Publishes the end of the run, wakes everyone, and waits (bounded) until it has been read.
    fn end(&mut self, end: &PlantEnd, commands_refused: u32) -> Result<()> {
        super::send(&self.end_out, super::end_msg(end, commands_refused))?;
        super::notify(&self.frame_ready, ids::END)?;
        super::notify(&self.data_ready, ids::END)?;
        // Keep the publishers until every reader has what they carry: the consumers say so with a
        // final acknowledgement, the host by leaving (it leaves only once it has the end).
        let (consumers, cfg) = (&mut self.consumers, &self.cfg);
        let all_read = super::linger(&self.ack_ready, || {
            consumers.drain()?;
            for (name, why) in consumers.check(cfg) {
                eprintln!("[plant] consumer {name} lost at the end ({why})");
            }
            Ok(consumers.all_finished() && super::liveness(cfg, role::FSW) != super::Liveness::Alive)
        })?;
        if !all_read {
            eprintln!("[plant] the readers did not finish within {:?}; leaving anyway", super::LINGER_MAX);
        }
        Ok(())
    }
}

/// The frame loop: its arguments, what it measures, and the last good command and telemetry.
struct Flight<'a> {
    args: &'a PlantArgs,
    frame_ns: u64,
    rtt: Vec<u64>,
    transport: Vec<u64>,
    report: PlantReport,
    last_cmd: ActuatorCmd,
    last_tel: Option<Telemetry>,
    t0: Instant,
    last_answer: Instant,
}

impl<'a> Flight<'a> {
    /// Nothing flown yet; the clock starts now.
    fn new(args: &'a PlantArgs, lp: &PlantLoop) -> Flight<'a> {
        let frame_ns = (lp.frame_s() * 1e9).round() as u64;
        let n = lp.max_frames().min(1 << 21) as usize;
        let (rtt, transport) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let report = PlantReport {
            frames: 0,
            end: String::new(),
            wall_s: 0.0,
            flight_s: 0.0,
            round_trip: super::percentiles_us(&mut []),
            transport: super::percentiles_us(&mut []),
            commands_refused: 0,
            telemetry_refused: 0,
            out_of_sequence: 0,
            consumers_lost: Vec::new(),
            fsw_lost_after_ms: None,
            deadline_misses: 0,
            frames_before_due: 0,
            faults: args.faults.iter().map(|f| f.to_string()).collect(),
        };
        Flight {
            args,
            frame_ns,
            rtt,
            transport,
            report,
            last_cmd: ActuatorCmd::default(),
            last_tel: None,
            t0: Instant::now(),
            last_answer: Instant::now(),
        }
    }

    /// Flies frame after frame until the plant loop ends the run or the host is lost; returns why
    /// the run ended and the exit code.
    fn fly(&mut self, ports: &mut Ports, lp: &mut PlantLoop) -> Result<(EndReason, i32)> {
        while let Some((sf, truth)) = lp.next_frame() {
            let k = truth.k;
            // The supervisor died (its children are orphans): the run is abandoned, its end
            // published so that the host and the recorder finish.
            if k.is_multiple_of(SUPERVISOR_CHECK_EVERY) && !ports.domain.owner_alive() {
                eprintln!("[plant] frame {k}: the supervisor is gone; ending the run");
                return Ok((EndReason::SupervisorLost, 3));
            }
            let sent = self.publish(ports, sf, &truth)?;
            if sent < self.t0 + Duration::from_nanos(k * self.frame_ns) {
                self.report.frames_before_due += 1;
            }
            let Some((cmd_msg, tel_msg)) = await_answer(
                &ports.cfg,
                k,
                &ports.cmd_in,
                &ports.tel_in,
                &ports.cmd_ready,
                &mut ports.fsw,
                &mut self.report,
            )?
            else {
                self.report.fsw_lost_after_ms = Some(self.last_answer.elapsed().as_secs_f64() * 1e3);
                return Ok((EndReason::FswLost, 3));
            };
            let tel = self.take_answer(k, sent, cmd_msg, tel_msg)?;
            if let Some(r) = lp.apply(&truth, &self.last_cmd, &tel) {
                return Ok((r, 0));
            }
        }
        Ok((EndReason::FrameLimit, 0))
    }

    /// Publishes the truth and sensor frame `sf` of a frame (with its injected faults) once the
    /// consumers' window and, with `--realtime`, the wall clock allow; returns when it was sent.
    fn publish(&self, ports: &mut Ports, mut sf: SensorFrame, truth: &FrameTruth) -> Result<Instant> {
        let k = truth.k;
        let fault = |kind| self.args.faults.iter().any(|f| f.kind == kind && f.frame == k);
        if fault(FaultKind::NonFiniteFrame) {
            sf.imu.value.delta_v_body_m_s[0] = f64::NAN;
        }
        wait_for_consumers(&ports.cfg, k, &mut ports.consumers, &ports.ack_ready, &ports.data_ready)?;
        if self.args.realtime {
            let due = self.t0 + Duration::from_nanos(k * self.frame_ns);
            if let Some(d) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(d);
            }
        }
        let mut msg = sf;
        if fault(FaultKind::MalformedFrame) {
            msg.imu.present = 7;
        }
        if fault(FaultKind::FutureFrame) {
            msg.time = msg.time.plus_ns(1_000_000_000_000);
        }
        super::send(&ports.truth_out, super::truth_msg(truth))?;
        super::send(&ports.frame_out, msg)?;
        let sent = Instant::now();
        super::notify(&ports.frame_ready, ids::FRAME)?;
        if k.is_multiple_of(NOTIFY_EVERY) {
            super::notify(&ports.data_ready, ids::DATA)?;
        }
        Ok(sent)
    }

    /// Takes the host's answer to frame `k` (sent at `sent`): times it, and keeps the command and
    /// telemetry if they are good. Returns the telemetry to apply (the last good one).
    fn take_answer(&mut self, k: u64, sent: Instant, cmd_msg: ActuatorCmd, tel_msg: Telemetry) -> Result<Telemetry> {
        self.last_answer = Instant::now();
        let elapsed = sent.elapsed().as_nanos() as u64;
        self.rtt.push(elapsed);
        self.transport.push(elapsed.saturating_sub(cmd_msg.step_wall_ns));
        if self.args.realtime && sent.elapsed() + (sent - self.t0) > Duration::from_nanos((k + 1) * self.frame_ns) {
            self.report.deadline_misses += 1;
        }
        match cmd_msg.check() {
            Ok(()) => self.last_cmd = cmd_msg,
            Err(e) => {
                self.report.commands_refused += 1;
                eprintln!("[plant] frame {k}: command refused ({e}); holding the last good command");
            }
        }
        match tel_msg.check() {
            Ok(()) => self.last_tel = Some(tel_msg),
            Err(e) => {
                self.report.telemetry_refused += 1;
                eprintln!("[plant] frame {k}: telemetry refused ({e})");
            }
        }
        let Some(tel) = self.last_tel else { bail!("frame {k}: no valid telemetry yet") };
        Ok(tel)
    }

    /// The report of the run that ended with `end` for `reason`.
    fn finish(mut self, end: &PlantEnd, reason: EndReason, frame_s: f64, consumers: &super::Consumers) -> PlantReport {
        self.report.frames = end.frames;
        self.report.end = reason.name().to_owned();
        self.report.wall_s = self.t0.elapsed().as_secs_f64();
        self.report.flight_s = end.frames as f64 * frame_s;
        self.report.round_trip = super::percentiles_us(&mut self.rtt);
        self.report.transport = super::percentiles_us(&mut self.transport);
        self.report.consumers_lost = consumers.lost();
        self.report
    }
}

/// Blocks until every live consumer is less than [`super::WINDOW`] frames behind frame `k`.
fn wait_for_consumers(
    cfg: &iceoryx2::config::Config,
    k: u64,
    consumers: &mut super::Consumers,
    ack_ready: &iceoryx2::port::listener::Listener<Ipc>,
    data_ready: &iceoryx2::port::notifier::Notifier<Ipc>,
) -> Result<()> {
    let mut woke = false;
    loop {
        consumers.drain()?;
        if consumers.within_window(k) {
            return Ok(());
        }
        if !woke {
            // A consumer may be asleep between two data notifications: wake it once.
            super::notify(data_ready, ids::DATA)?;
            woke = true;
        }
        let n = super::ix(ack_ready.timed_wait(|_| {}, LIVENESS_PERIOD), "waiting for acknowledgements")?;
        if n == 0 {
            for (name, why) in consumers.check(cfg) {
                eprintln!("[plant] frame {k}: consumer {name} lost ({why}); going on without it");
            }
        }
    }
}

/// Waits for the command and telemetry answering frame `k`; `None` when the host is lost.
fn await_answer(
    cfg: &iceoryx2::config::Config,
    k: u64,
    cmd_in: &Subscriber<Ipc, ActuatorCmd, ()>,
    tel_in: &Subscriber<Ipc, Telemetry, ()>,
    cmd_ready: &iceoryx2::port::listener::Listener<Ipc>,
    fsw: &mut Peer,
    report: &mut PlantReport,
) -> Result<Option<(ActuatorCmd, Telemetry)>> {
    let (mut cmd, mut tel) = (None, None);
    loop {
        while cmd.is_none()
            && let Some(m) = super::ix(cmd_in.receive(), "command")?
        {
            if m.frame == k {
                cmd = Some(*m);
            } else {
                report.out_of_sequence += 1;
            }
        }
        while tel.is_none()
            && let Some(m) = super::ix(tel_in.receive(), "telemetry")?
        {
            if m.frame == k {
                tel = Some(*m);
            } else {
                report.out_of_sequence += 1;
            }
        }
        if let (Some(c), Some(t)) = (cmd, tel) {
            // The host answered: from here on its absence means it left, not that it is starting.
            fsw.mark_seen();
            return Ok(Some((c, t)));
        }
        let waited = Instant::now();
        let n = super::ix(cmd_ready.timed_wait(|_| {}, LIVENESS_PERIOD), "waiting for the command")?;
        if n == 0
            && let Err(e) = fsw.check(cfg)
        {
            eprintln!(
                "[plant] frame {k}: flight-software host lost ({e:#}) after {:.0} ms without an answer; ending the run",
                waited.elapsed().as_secs_f64() * 1e3
            );
            return Ok(None);
        }
    }
}
