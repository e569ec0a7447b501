//! The producers' side of the consumer protocol (the counterpart of [`crate::consumer`]): the
//! plant and the flight-software host track the recorder and the checker by their
//! acknowledgements and their liveness, and at the end linger until those have read everything.

use super::peer::Peer;
use super::ports::{Ipc, ix, subscriber};
use super::{LINGER_MAX, LIVENESS_PERIOD, WINDOW, role, topic};
use anyhow::{Result, bail};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{Config, Node};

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
