//! The plant process (`lander-plant`): the dispersed plant of [`harness::run::PlantLoop`], driving
//! the lockstep. It owns the frame clock, publishes truth and sensor frames, applies the commands
//! it gets back, and ends the run.

use super::{Domain, Fault, FaultKind, Ipc, LIVENESS_PERIOD, Latency, NOTIFY_EVERY, Peer, ids, role, topic};
use anyhow::{Result, bail};
use harness::run::PlantLoop;
use iceoryx2::port::subscriber::Subscriber;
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
    /// Faults injected.
    pub faults: Vec<String>,
}

/// Runs the plant process; returns its exit code (0: run ended normally; 3: host lost).
pub fn main(args: PlantArgs) -> Result<i32> {
    let s = super::load_scenario(args.child.scenario.as_deref())?;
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
    let mut fsw = Peer::new(role::FSW);
    let mut lp = PlantLoop::new(&s, args.id.seed, args.id.run, args.frames);
    let frame_ns = (lp.frame_s() * 1e9).round() as u64;
    super::announce_ready()?;

    let n = lp.max_frames().min(1 << 21) as usize;
    let (mut rtt, mut transport) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut report = PlantReport {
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
        faults: args.faults.iter().map(|f| f.to_string()).collect(),
    };
    let mut last_cmd = ActuatorCmd::default();
    let mut last_tel: Option<Telemetry> = None;
    let t0 = Instant::now();
    let mut last_answer = Instant::now();
    let mut reason = EndReason::FrameLimit;
    let mut exit = 0;
    while let Some((mut sf, truth)) = lp.next_frame() {
        let k = truth.k;
        let fault = |kind| args.faults.iter().any(|f| f.kind == kind && f.frame == k);
        if fault(FaultKind::NonFiniteFrame) {
            sf.imu.value.delta_v_body_m_s[0] = f64::NAN;
        }
        wait_for_consumers(&cfg, k, &mut consumers, &ack_ready, &data_ready)?;
        if args.realtime {
            let due = t0 + Duration::from_nanos(k * frame_ns);
            if let Some(d) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(d);
            }
        }
        let mut msg = sf;
        if fault(FaultKind::MalformedFrame) {
            msg.imu.present = 7;
        }
        super::send(&truth_out, super::truth_msg(&truth))?;
        super::send(&frame_out, msg)?;
        let sent = Instant::now();
        super::notify(&frame_ready, ids::FRAME)?;
        if k.is_multiple_of(NOTIFY_EVERY) {
            super::notify(&data_ready, ids::DATA)?;
        }
        let Some((cmd_msg, tel_msg)) = await_answer(&cfg, k, &cmd_in, &tel_in, &cmd_ready, &mut fsw, &mut report)?
        else {
            report.fsw_lost_after_ms = Some(last_answer.elapsed().as_secs_f64() * 1e3);
            reason = EndReason::FswLost;
            exit = 3;
            break;
        };
        last_answer = Instant::now();
        let elapsed = sent.elapsed().as_nanos() as u64;
        rtt.push(elapsed);
        transport.push(elapsed.saturating_sub(cmd_msg.step_wall_ns));
        if args.realtime && sent.elapsed() + (sent - t0) > Duration::from_nanos((k + 1) * frame_ns) {
            report.deadline_misses += 1;
        }
        match cmd_msg.check() {
            Ok(()) => last_cmd = cmd_msg,
            Err(e) => {
                report.commands_refused += 1;
                eprintln!("[plant] frame {k}: command refused ({e}); holding the last good command");
            }
        }
        match tel_msg.check() {
            Ok(()) => last_tel = Some(tel_msg),
            Err(e) => {
                report.telemetry_refused += 1;
                eprintln!("[plant] frame {k}: telemetry refused ({e})");
            }
        }
        let Some(tel) = last_tel else { bail!("frame {k}: no valid telemetry yet") };
        if let Some(r) = lp.apply(&truth, &last_cmd, &tel) {
            reason = r;
            break;
        }
    }
    let end = lp.end(reason);
    super::send(&end_out, super::end_msg(&end, report.commands_refused))?;
    super::notify(&frame_ready, ids::END)?;
    super::notify(&data_ready, ids::END)?;
    // Keep the publishers until every reader has what they carry: the consumers say so with a
    // final acknowledgement, the host by leaving (it leaves only once it has the end).
    let all_read = super::linger(&ack_ready, || {
        consumers.drain()?;
        for (name, why) in consumers.check(&cfg) {
            eprintln!("[plant] consumer {name} lost at the end ({why})");
        }
        Ok(consumers.all_finished() && super::liveness(&cfg, role::FSW) != super::Liveness::Alive)
    })?;
    if !all_read {
        eprintln!("[plant] the readers did not finish within {:?}; leaving anyway", super::LINGER_MAX);
    }
    report.frames = end.frames;
    report.end = reason.name().to_owned();
    report.wall_s = t0.elapsed().as_secs_f64();
    report.flight_s = end.frames as f64 * lp.frame_s();
    report.round_trip = super::percentiles_us(&mut rtt);
    report.transport = super::percentiles_us(&mut transport);
    report.consumers_lost = consumers.lost();
    super::announce_report(&report)?;
    Ok(exit)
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
