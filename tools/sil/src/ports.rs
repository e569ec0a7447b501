//! The iceoryx2 ports of a run: every node, service, publisher, subscriber, notifier and listener
//! is opened through these helpers, so that all processes agree on their quality-of-service
//! settings; and the event ids the notifiers send.

use super::CONSUMER_BUFFER;
use super::domain::Domain;
use anyhow::{Result, anyhow};
use core::fmt::Debug;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{EventId, Node, NodeBuilder, NodeName, ServiceName, SignalHandlingMode, ZeroCopySend, ipc};

/// The iceoryx2 service variant used: inter-process, shared memory.
pub type Ipc = ipc::Service;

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
