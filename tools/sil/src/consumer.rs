//! What the recorder and the checker share: subscriptions to every topic of a run, reassembly of
//! complete frames (truth, sensor frame, command and telemetry of the same k) in order, and the
//! acknowledgements that pace the plant.

use super::{CONSUMER_BUFFER, Domain, Ipc, ids, role, topic};
use anyhow::Result;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{Config, Node};
use interfaces::msgs::{ActuatorCmd, SensorFrame, Telemetry};
use interfaces::wire::{AckMsg, PlantEndMsg, TruthMsg};
use std::collections::VecDeque;

/// Everything published about one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameSet {
    /// Truth before the frame's command.
    pub truth: TruthMsg,
    /// The sensor frame as published (only when the consumer subscribed to frames).
    pub frame: Option<SensorFrame>,
    /// The host's command.
    pub cmd: ActuatorCmd,
    /// The host's telemetry.
    pub tel: Telemetry,
}

/// A consumer of a run's topics.
#[derive(Debug)]
pub struct Consumer {
    /// The node (kept alive for as long as the consumer).
    pub node: Node<Ipc>,
    /// The domain's configuration.
    pub cfg: Config,
    truth: Subscriber<Ipc, TruthMsg, ()>,
    frames: Option<Subscriber<Ipc, SensorFrame, ()>>,
    cmds: Subscriber<Ipc, ActuatorCmd, ()>,
    tels: Subscriber<Ipc, Telemetry, ()>,
    end: Subscriber<Ipc, PlantEndMsg, ()>,
    ack: Publisher<Ipc, AckMsg, ()>,
    ack_ready: Notifier<Ipc>,
    q_truth: VecDeque<TruthMsg>,
    q_frame: VecDeque<SensorFrame>,
    q_cmd: VecDeque<ActuatorCmd>,
    q_tel: VecDeque<Telemetry>,
    done: u64,
    acked: u64,
    acked_final: bool,
    end_msg: Option<PlantEndMsg>,
    finished: bool,
    /// Messages dropped because another topic had already passed their frame.
    pub incomplete: u64,
    /// Truth messages received (the plant alone publishes them).
    truth_received: u64,
}

impl Consumer {
    /// Subscribes `role` (the recorder or the checker) to every topic; `with_frames` adds the raw
    /// sensor frames. The listener the plant wakes when data is waiting is returned beside it
    /// (so that a WaitSet can hold it while the consumer is polled).
    pub fn new(domain: &Domain, role: &'static str, with_frames: bool) -> Result<(Consumer, Listener<Ipc>)> {
        debug_assert!(role == role::RECORDER || role == role::CHECKER);
        let cfg = domain.config()?;
        let node = super::node(domain, role)?;
        let b = CONSUMER_BUFFER;
        let data_ready = super::listener(&node, topic::DATA_READY)?;
        let c = Consumer {
            truth: super::subscriber(&node, topic::TRUTH, 0, b)?,
            frames: if with_frames { Some(super::subscriber(&node, topic::SENSOR_FRAME, 0, b)?) } else { None },
            cmds: super::subscriber(&node, topic::ACTUATOR_CMD, 0, b)?,
            tels: super::subscriber(&node, topic::TELEMETRY, 0, b)?,
            end: super::subscriber(&node, topic::END, 1, 1)?,
            ack: super::publisher(&node, &format!("{}{role}", topic::ACK_PREFIX), 1)?,
            ack_ready: super::notifier(&node, topic::ACK_READY)?,
            node,
            cfg,
            q_truth: VecDeque::new(),
            q_frame: VecDeque::new(),
            q_cmd: VecDeque::new(),
            q_tel: VecDeque::new(),
            done: 0,
            acked: 0,
            acked_final: false,
            end_msg: None,
            finished: false,
            incomplete: 0,
            truth_received: 0,
        };
        Ok((c, data_ready))
    }

    /// Takes everything waiting, hands each complete frame to `f` in order, and acknowledges.
    /// After the end message has arrived, the first call that drains the queues finishes the
    /// consumer: everything a run publishes precedes its end message.
    pub fn poll(&mut self, f: &mut dyn FnMut(&FrameSet)) -> Result<()> {
        // The end first: whatever was published before it is then certainly in the queues.
        while let Some(m) = super::ix(self.end.receive(), "end")? {
            self.end_msg = Some(*m);
        }
        while let Some(m) = super::ix(self.truth.receive(), "truth")? {
            self.q_truth.push_back(*m);
            self.truth_received += 1;
        }
        if let Some(sub) = &self.frames {
            while let Some(m) = super::ix(sub.receive(), "sensor frame")? {
                self.q_frame.push_back(*m);
            }
        }
        while let Some(m) = super::ix(self.cmds.receive(), "command")? {
            self.q_cmd.push_back(*m);
        }
        while let Some(m) = super::ix(self.tels.receive(), "telemetry")? {
            self.q_tel.push_back(*m);
        }
        self.assemble(f);
        if self.end_msg.is_some() {
            self.incomplete += (self.q_truth.len() + self.q_frame.len() + self.q_cmd.len() + self.q_tel.len()) as u64;
            self.q_truth.clear();
            self.q_frame.clear();
            self.q_cmd.clear();
            self.q_tel.clear();
            self.finished = true;
        }
        if self.done > self.acked || (self.finished && !self.acked_final) {
            let finished = u32::from(self.finished);
            super::send(&self.ack, AckMsg { frames_done: self.done, finished, reserved: 0 })?;
            super::notify(&self.ack_ready, ids::DATA)?;
            self.acked = self.done;
            self.acked_final = self.finished;
        }
        Ok(())
    }

    fn assemble(&mut self, f: &mut dyn FnMut(&FrameSet)) {
        let with_frames = self.frames.is_some();
        loop {
            let fronts = [
                self.q_truth.front().map(|m| m.frame),
                if with_frames { self.q_frame.front().map(|m| m.frame) } else { Some(u64::MAX) },
                self.q_cmd.front().map(|m| m.frame),
                self.q_tel.front().map(|m| m.frame),
            ];
            let [Some(a), Some(b), Some(c), Some(d)] = fronts else { return };
            let b = if with_frames { b } else { a };
            let k = a.max(b).max(c).max(d);
            if a == k && b == k && c == k && d == k {
                let (Some(truth), Some(cmd), Some(tel)) =
                    (self.q_truth.pop_front(), self.q_cmd.pop_front(), self.q_tel.pop_front())
                else {
                    return;
                };
                let frame = if with_frames { self.q_frame.pop_front() } else { None };
                f(&FrameSet { truth, frame, cmd, tel });
                self.done = k + 1;
                continue;
            }
            // Some topic already passed the smallest front's frame: that frame can never be
            // completed (its missing part was lost), so drop what is older than `k`.
            let mut n = 0;
            if a < k {
                self.q_truth.pop_front();
                n += 1;
            }
            if with_frames && b < k {
                self.q_frame.pop_front();
                n += 1;
            }
            if c < k {
                self.q_cmd.pop_front();
                n += 1;
            }
            if d < k {
                self.q_tel.pop_front();
                n += 1;
            }
            self.incomplete += n;
        }
    }

    /// The end message, once received.
    pub fn end(&self) -> Option<PlantEndMsg> {
        self.end_msg
    }

    /// Whether the run ended and every frame published before the end was taken.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Whether anything from the plant has arrived (its truth). A peer that has been heard from
    /// and is then absent has left; one never heard from may still be starting.
    pub fn heard_from_plant(&self) -> bool {
        self.truth_received > 0
    }

    /// Frames taken so far (one past the last complete frame).
    pub fn frames_done(&self) -> u64 {
        self.done
    }
}
