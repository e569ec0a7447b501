//! The flight-software host (`lander-fsw`): the `fsw` partition wrapped in a std process that owns
//! the iceoryx2 ports. It receives sensor frames, steps the partition, and answers each with the
//! command and telemetry of that frame. It never opens the truth topic.

use super::{Domain, Fault, FaultKind, LIVENESS_PERIOD, Peer, ids, role, topic};
use anyhow::{Result, bail};
use fsw::partition::FrameOutput;
use harness::flight_software;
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
    /// How the host ended: "end of run" or why the plant was considered lost.
    pub end: String,
    /// Wall time from the last frame received to noticing that the plant was lost \[ms\].
    pub plant_lost_after_ms: Option<f64>,
    /// Median partition step time \[µs\].
    pub step_median_us: f64,
}

/// Runs the host; returns its exit code (0: end of run; 3: plant lost).
pub fn main(args: FswArgs) -> Result<i32> {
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
    let mut fsw = flight_software(&s)?;
    let mut plant = Peer::new(role::PLANT);
    super::announce_ready()?;

    let mut report = FswReport {
        frames_stepped: 0,
        frames_refused: 0,
        end: String::new(),
        plant_lost_after_ms: None,
        step_median_us: f64::NAN,
    };
    let mut steps = Vec::new();
    let mut last: Option<FrameOutput> = None;
    let mut expected = 0u64;
    let mut last_frame_at = Instant::now();
    let code = loop {
        // Wait for the next frame, the end of the run, or a dead plant.
        let msg = loop {
            if let Some(m) = super::ix(frame_in.receive(), "sensor frame")? {
                break Some(*m);
            }
            if super::ix(end_in.receive(), "end")?.is_some() {
                break None;
            }
            let n = super::ix(frame_ready.timed_wait(|_| {}, LIVENESS_PERIOD), "waiting for a frame")?;
            if n == 0
                && let Err(e) = plant.check(&cfg)
            {
                let ms = last_frame_at.elapsed().as_secs_f64() * 1e3;
                eprintln!("[fsw] plant lost ({e:#}), {ms:.0} ms after its last frame {expected}; exiting");
                report.end = format!("plant lost: {e:#}");
                report.plant_lost_after_ms = Some(ms);
                break None;
            }
        };
        let Some(msg) = msg else {
            if report.end.is_empty() {
                report.end = "end of run".to_owned();
                break 0;
            }
            break 3;
        };
        last_frame_at = Instant::now();
        plant.mark_seen();
        let k = msg.frame;
        let out = match msg.check() {
            Ok(()) if k == expected => {
                let sf = msg;
                let t = Instant::now();
                let out = fsw.step(&sf);
                let step_ns = t.elapsed().as_nanos() as u64;
                steps.push(step_ns);
                report.frames_stepped += 1;
                Some((out, step_ns, false))
            }
            other => {
                report.frames_refused += 1;
                match other {
                    Err(e) => eprintln!("[fsw] frame {k}: refused ({e}); holding the last command"),
                    Ok(_) => {
                        eprintln!("[fsw] frame {k}: refused (expected frame {expected}); holding the last command")
                    }
                }
                last.map(|o| (o, 0, true))
            }
        };
        let Some((out, step_ns, held)) = out else { bail!("frame {k}: refused before any frame was flown") };
        let flags = if held { CMD_FLAG_HELD } else { 0 };
        let mut cmd = ActuatorCmd { frame: k, flags, step_wall_ns: step_ns, ..out.cmd };
        if args.faults.iter().any(|f| f.kind == FaultKind::NonFiniteCmd && f.frame == k) {
            cmd.thrust_accel_body_m_s2[0] = f64::NAN;
        }
        super::send(&tel_out, Telemetry { frame: k, held: u32::from(held), ..out.telemetry })?;
        super::send(&cmd_out, cmd)?;
        super::notify(&cmd_ready, ids::FRAME)?;
        last = Some(out);
        expected = k + 1;
    };
    if code == 0 {
        // Keep the publishers until the consumers have taken the last command and telemetry.
        let all_read = super::linger(&ack_ready, || {
            consumers.drain()?;
            let _ = consumers.check(&cfg);
            Ok(consumers.all_finished())
        })?;
        if !all_read {
            eprintln!("[fsw] the consumers did not finish within {:?}; leaving anyway", super::LINGER_MAX);
        }
    }
    report.step_median_us = super::percentiles_us(&mut steps).median_us;
    super::announce_report(&report)?;
    Ok(code)
}
