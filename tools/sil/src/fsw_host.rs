//! The flight-software host (`lander-fsw`): the `fsw` partition wrapped in a std process that owns
//! the iceoryx2 ports. It receives sensor frames, steps the partition, and answers each with the
//! command and telemetry of that frame. It never opens the truth topic.

use super::{Domain, Fault, FaultKind, Ipc, LIVENESS_PERIOD, Peer, ids, role, topic};
use anyhow::{Result, bail};
use fsw::partition::{FrameOutput, Partition};
use harness::flight_software;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{Config, Node};
use interfaces::msgs::{ActuatorCmd, CMD_FLAG_HELD, SensorFrame, Telemetry};
use interfaces::wire::PlantEndMsg;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Arguments of `lander-fsw`.
#[derive(clap::Args, Debug, Clone)]
pub struct FswArgs {
    #[command(flatten)]
    pub child: super::ChildArgs,
    /// A consumer (node name) that must have taken the host's last messages before it leaves.
    #[arg(long = "consumer")]
    pub consumers: Vec<String>,
    /// Fault to inject (nonfinite-cmd@K).
    #[arg(long = "fault")]
    pub faults: Vec<Fault>,
}

/// What the host reports at the end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FswReport {
    /// Frames the partition stepped.
    pub frames_stepped: u64,
    /// Frames refused at the host boundary (malformed or out of sequence); the last command and
    /// telemetry were repeated, flagged as held.
    pub frames_refused: u64,
    /// How the host ended: `end_of_run`, `supervisor_lost` or `plant_lost: ` and why.
    pub end: String,
    /// Wall time from the last frame received to noticing that the plant was lost \[ms\].
    pub plant_lost_after_ms: Option<f64>,
    /// Median partition step time \[µs\].
    pub step_median_us: f64,
}

/// Runs the host; returns its exit code (0: end of run; 3: plant lost).
pub fn main(args: FswArgs) -> Result<i32> {
    let domain = Domain::named(&args.child.domain)?;
    let code = run(args);
    // The ports are closed: if the supervisor died, the last process out removes the domain.
    super::leave(&domain);
    code
}

fn run(args: FswArgs) -> Result<i32> {
    let mut host = Host::open(&args)?;
    super::announce_ready()?;

    let mut run = Stepping::new();
    let code = loop {
        // Wait for the next frame, the end of the run, or a dead plant.
        let Some(msg) = host.next_frame(&mut run)? else {
            if run.report.end.is_empty() {
                run.report.end = "end_of_run".to_owned();
                break 0;
            }
            break 3;
        };
        host.answer(&mut run, msg, &args.faults)?;
    };
    if code == 0 {
        host.linger()?;
    }
    run.report.step_median_us = super::percentiles_us(&mut run.steps).median_us;
    super::announce_report(&run.report)?;
    Ok(code)
}

/// The host's ports, its consumers, the partition and the plant it answers.
///
/// The fields are in the reverse order of their creation: a struct drops its fields in
/// declaration order, so they go as the locals they once were did (the ports before the node).
struct Host {
    plant: Peer,
    fsw: Partition<'static>,
    /// The minor frame \[ns\]: frame k is dated k frames.
    frame_ns: u64,
    domain: Domain,
    consumers: super::Consumers,
    ack_ready: Listener<Ipc>,
    frame_ready: Listener<Ipc>,
    cmd_ready: Notifier<Ipc>,
    tel_out: Publisher<Ipc, Telemetry, ()>,
    cmd_out: Publisher<Ipc, ActuatorCmd, ()>,
    end_in: Subscriber<Ipc, PlantEndMsg, ()>,
    frame_in: Subscriber<Ipc, SensorFrame, ()>,
    /// Held, never read: the node lives as long as its ports.
    _node: Node<Ipc>,
    cfg: Config,
}

/// The frame loop's state: the report so far, the step times, the last output (repeated, held,
/// when a frame is refused) and the frame expected next.
struct Stepping {
    report: FswReport,
    steps: Vec<u64>,
    last: Option<FrameOutput>,
    expected: u64,
    last_frame_at: Instant,
}

impl Host {
    /// Loads the scenario, opens the node and every port, and builds the partition.
    fn open(args: &FswArgs) -> Result<Host> {
        let s = super::load_scenario(args.child.scenario.as_deref())?;
        let domain = Domain::named(&args.child.domain)?;
        let cfg = domain.config()?;
        let node = super::node(&domain, role::FSW)?;
        let frame_in = super::subscriber::<SensorFrame>(&node, topic::SENSOR_FRAME, 0, 4)?;
        let end_in = super::subscriber::<PlantEndMsg>(&node, topic::END, 1, 1)?;
        let cmd_out = super::publisher::<ActuatorCmd>(&node, topic::ACTUATOR_CMD, 0)?;
        let tel_out = super::publisher::<Telemetry>(&node, topic::TELEMETRY, 0)?;
        let cmd_ready = super::notifier(&node, topic::CMD_READY)?;
        let frame_ready = super::listener(&node, topic::FRAME_READY)?;
        let ack_ready = super::listener(&node, topic::ACK_READY)?;
        let mut consumers = super::Consumers::new(&node, &args.consumers)?;
        let _ = consumers.check(&cfg);
        let fsw = flight_software(&s)?;
        let frame_ns = fsw::partition::PartitionConfig::from_scenario(&s).gnc.frame_ns;
        let plant = Peer::new(role::PLANT);
        Ok(Host {
            plant,
            fsw,
            frame_ns,
            domain: domain.clone(),
            consumers,
            ack_ready,
            frame_ready,
            cmd_ready,
            tel_out,
            cmd_out,
            end_in,
            frame_in,
            _node: node,
            cfg,
        })
    }

    /// Waits for the next sensor frame; `None` at the end of the run or when the plant is lost
    /// (then `run.report` says so).
    fn next_frame(&mut self, run: &mut Stepping) -> Result<Option<SensorFrame>> {
        loop {
            if let Some(m) = super::ix(self.frame_in.receive(), "sensor frame")? {
                return Ok(Some(*m));
            }
            if super::ix(self.end_in.receive(), "end")?.is_some() {
                return Ok(None);
            }
            let n = super::ix(self.frame_ready.timed_wait(|_| {}, LIVENESS_PERIOD), "waiting for a frame")?;
            if n == 0 && !self.domain.owner_alive() {
                eprintln!("[fsw] the supervisor is gone; exiting");
                run.report.end = "supervisor_lost".to_owned();
                return Ok(None);
            }
            if n == 0
                && let Err(e) = self.plant.check(&self.cfg)
            {
                let ms = run.last_frame_at.elapsed().as_secs_f64() * 1e3;
                let expected = run.expected;
                eprintln!("[fsw] plant lost ({e:#}), {ms:.0} ms after its last frame {expected}; exiting");
                run.report.end = format!("plant_lost: {e:#}");
                run.report.plant_lost_after_ms = Some(ms);
                return Ok(None);
            }
        }
    }

    /// Answers sensor frame `msg`: steps the partition (or holds the last output) and sends the
    /// frame's telemetry and command, with the injected `faults` of that frame.
    fn answer(&mut self, run: &mut Stepping, msg: SensorFrame, faults: &[Fault]) -> Result<()> {
        run.last_frame_at = Instant::now();
        self.plant.mark_seen();
        let k = msg.frame;
        let (out, step_ns, held) = run.step(&mut self.fsw, msg, self.frame_ns)?;
        let flags = if held { CMD_FLAG_HELD } else { 0 };
        let mut cmd = ActuatorCmd { frame: k, flags, step_wall_ns: step_ns, ..out.cmd };
        if faults.iter().any(|f| f.kind == FaultKind::NonFiniteCmd && f.frame == k) {
            cmd.thrust_accel_body_m_s2[0] = f64::NAN;
        }
        super::send(&self.tel_out, Telemetry { frame: k, held: u32::from(held), ..out.telemetry })?;
        super::send(&self.cmd_out, cmd)?;
        super::notify(&self.cmd_ready, ids::FRAME)?;
        run.last = Some(out);
        // A frame with another index is not the one expected: the next is still this one.
        if k == run.expected {
            run.expected = k + 1;
        }
        Ok(())
    }

    /// Keeps the publishers until the consumers have taken the last command and telemetry.
    fn linger(&mut self) -> Result<()> {
        let (consumers, cfg) = (&mut self.consumers, &self.cfg);
        let all_read = super::linger(&self.ack_ready, || {
            consumers.drain()?;
            let _ = consumers.check(cfg);
            Ok(consumers.all_finished())
        })?;
        if !all_read {
            eprintln!("[fsw] the consumers did not finish within {:?}; leaving anyway", super::LINGER_MAX);
        }
        Ok(())
    }
}

impl Stepping {
    /// Nothing stepped yet; frame 0 expected.
    fn new() -> Stepping {
        let report = FswReport {
            frames_stepped: 0,
            frames_refused: 0,
            end: String::new(),
            plant_lost_after_ms: None,
            step_median_us: f64::NAN,
        };
        Stepping { report, steps: Vec::new(), last: None, expected: 0, last_frame_at: Instant::now() }
    }

    /// Steps `fsw` on `msg` when it is valid, the frame expected and dated as its index says
    /// (frame k at k frames of `frame_ns`); otherwise refuses it and repeats the last output.
    /// Returns the output, the step time \[ns\] and whether it is held.
    fn step(
        &mut self,
        fsw: &mut Partition<'static>,
        msg: SensorFrame,
        frame_ns: u64,
    ) -> Result<(FrameOutput, u64, bool)> {
        let k = msg.frame;
        let expected = self.expected;
        let on_time = k.checked_mul(frame_ns) == Some(msg.time.0);
        let out = match msg.check() {
            Ok(()) if k == expected && on_time => {
                let sf = msg;
                let t = Instant::now();
                let out = fsw.step(&sf);
                let step_ns = t.elapsed().as_nanos() as u64;
                self.steps.push(step_ns);
                self.report.frames_stepped += 1;
                Some((out, step_ns, false))
            }
            other => {
                self.report.frames_refused += 1;
                match other {
                    Err(e) => eprintln!("[fsw] frame {k}: refused ({e}); holding the last command"),
                    Ok(_) if k != expected => {
                        eprintln!("[fsw] frame {k}: refused (expected frame {expected}); holding the last command")
                    }
                    Ok(_) => eprintln!(
                        "[fsw] frame {k}: refused (dated {:.3} s, its index says {:.3} s); holding the last command",
                        msg.time.as_secs_f64(),
                        (k as f64) * frame_ns as f64 * 1e-9
                    ),
                }
                self.last.map(|o| (o, 0, true))
            }
        };
        let Some(out) = out else { bail!("frame {k}: refused before any frame was flown") };
        Ok(out)
    }
}
