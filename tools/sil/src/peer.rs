//! Liveness of the peers: what iceoryx2 knows about a process's node, the [`Peer`] a waiter
//! checks when a wait times out, and who reads the truth topic (never the flight software).

use super::ports::{Ipc, ix, pubsub};
use super::{STARTUP_TIMEOUT, topic};
use anyhow::{Result, bail};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::{CallbackProgression, Config, Node, NodeState, PortFactory};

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

#[cfg(test)]
mod tests {
    use super::Peer;
    use crate::domain::Domain;
    use crate::role;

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
