//! Building the services of a pair: this process's node in the user's iceoryx2 home, and a
//! [`Channel`] per direction (a publish-subscribe service and its event service, with the one
//! set of settings that the endpoints and the latency floor (`rbfst latency`) share).

use core::fmt::Debug;

use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{BackpressureStrategy, NodeName, PortFactory, ServiceName, SignalHandlingMode, ZeroCopySend};
use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError};
use iceoryx2::service::port_factory::event::PortFactory as EventService;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubService;

use super::error::CreateError;
use super::{init_iceoryx_logging, EndpointConfig, Ipc};
use crate::ipc_files::{check_home, cleanup_dead_nodes, close_global_counter, ipc_home, remove_hung_service, CleanupReport, UmaskGuard};

/// Subscriber buffer (samples) of both publish-subscribe services. With safe overflow the oldest
/// sample is overwritten when a slow reader lets it fill up; the readers here always drain to
/// the newest, so 4 is plenty.
pub const SUBSCRIBER_BUFFER: usize = 4;
/// Most subscribers per publish-subscribe service (the peer plus monitoring tools).
pub const MAX_SUBSCRIBERS: usize = 4;
/// Event id used by both notifiers.
const EVENT_ID_MAX: usize = 1;

/// Creates this process's node in this user's iceoryx2 home ([`ipc_home`]): the home checked
/// (no foreign or open directory, no foreign file under the prefix), dead nodes cleaned up,
/// the node created under umask 077, the global node counter closed to other users. Not RT-safe.
pub fn create_node(name: &'static str, config: &EndpointConfig) -> Result<(Node<Ipc>, CleanupReport), CreateError> {
    init_iceoryx_logging(config.log_level);
    let home = ipc_home()?;
    check_home(home)?;
    let _umask = UmaskGuard::restrict();
    let report = if config.cleanup_dead_nodes {
        // Listing races with other processes creating and removing nodes; a failed listing is
        // not fatal (iceoryx2's node creation runs its own dead-node cleanup as well).
        cleanup_dead_nodes().or_else(|_| cleanup_dead_nodes()).unwrap_or(CleanupReport { removed: 0, failed: 1 })
    } else {
        CleanupReport::default()
    };
    let node_name = NodeName::new(name).map_err(|e| CreateError::Node { name, detail: format!("{e:?}") })?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(home.config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| CreateError::Node { name, detail: format!("{e:?} (iceoryx2 files of uid {} in {} and /dev/shm/{}*)", euid(), home.root().display(), home.prefix()) })?;
    close_global_counter(home);
    Ok((node, report))
}

fn euid() -> u32 {
    // SAFETY: geteuid(2) cannot fail.
    unsafe { libc::geteuid() }
}

fn service_name(name: &str) -> Result<ServiceName, CreateError> {
    ServiceName::new(name).map_err(|e| CreateError::Service { service: name.to_owned(), detail: format!("invalid service name: {e:?}") })
}

fn port_err(service: &str, port: &'static str, e: impl Debug) -> CreateError {
    CreateError::Port { service: service.to_owned(), port, detail: format!("{e:?}") }
}

/// One direction of a pair: a publish-subscribe service carrying `T` and the event service
/// its publisher notifies after each sample. Both sides open it with the same settings, so
/// whichever starts first creates it and the other opens it.
#[derive(Debug)]
pub struct Channel<T: Debug + ZeroCopySend + 'static> {
    /// The publish-subscribe service.
    pub data: PubSubService<Ipc, T, ()>,
    /// Its event service.
    pub event: EventService<Ipc>,
    data_name: String,
    event_name: String,
}

impl<T: Debug + ZeroCopySend + 'static> Channel<T> {
    /// Opens or creates both services; `sample` names `T` in errors. Not RT-safe.
    pub fn open(node: &Node<Ipc>, data_name: &str, event_name: &str, sample: &'static str) -> Result<Self, CreateError> {
        Ok(Self { data: open_pubsub::<T>(node, data_name, sample)?, event: open_event(node, event_name)?, data_name: data_name.to_owned(), event_name: event_name.to_owned() })
    }

    /// The single publisher (discarding, never blocking). A second one is refused with
    /// [`CreateError::PrefixInUse`] naming `role` and `prefix`. Not RT-safe.
    pub fn publisher(&self, prefix: &str, role: &'static str) -> Result<Publisher<Ipc, T, ()>, CreateError> {
        self.data.publisher_builder().backpressure_strategy(BackpressureStrategy::DiscardData).create().map_err(|e| match e {
            PublisherCreateError::ExceedsMaxSupportedPublishers => CreateError::PrefixInUse { prefix: prefix.to_owned(), service: self.data_name.clone(), role },
            e => port_err(&self.data_name, "publisher", e),
        })
    }

    /// A subscriber with [`SUBSCRIBER_BUFFER`] samples. Not RT-safe.
    pub fn subscriber(&self) -> Result<Subscriber<Ipc, T, ()>, CreateError> {
        self.data.subscriber_builder().buffer_size(SUBSCRIBER_BUFFER).create().map_err(|e| port_err(&self.data_name, "subscriber", e))
    }

    /// The notifier of the event service. Not RT-safe.
    pub fn notifier(&self) -> Result<Notifier<Ipc>, CreateError> {
        self.event.notifier_builder().create().map_err(|e| port_err(&self.event_name, "notifier", e))
    }

    /// A listener of the event service. Not RT-safe.
    pub fn listener(&self) -> Result<Listener<Ipc>, CreateError> {
        self.event.listener_builder().create().map_err(|e| port_err(&self.event_name, "listener", e))
    }

    /// Publishers, subscribers, notifiers and listeners registered now. RT-safe (reads shared
    /// memory).
    pub fn ports(&self) -> ChannelPorts {
        let (d, e) = (self.data.dynamic_config(), self.event.dynamic_config());
        ChannelPorts { publishers: d.number_of_publishers(), subscribers: d.number_of_subscribers(), notifiers: e.number_of_notifiers(), listeners: e.number_of_listeners() }
    }
}

/// The ports registered on a [`Channel`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelPorts {
    /// Publishers of the publish-subscribe service.
    pub publishers: usize,
    /// Its subscribers.
    pub subscribers: usize,
    /// Notifiers of the event service.
    pub notifiers: usize,
    /// Its listeners.
    pub listeners: usize,
}

/// Opens or creates a publish-subscribe service. A service left half-created by a killed
/// process is removed (by whichever side gets there first) and the open retried once.
fn open_pubsub<T: Debug + ZeroCopySend>(node: &Node<Ipc>, name: &str, sample: &'static str) -> Result<PubSubService<Ipc, T, ()>, CreateError> {
    let attempt = || -> Result<PubSubService<Ipc, T, ()>, Result<CreateError, PublishSubscribeOpenOrCreateError>> {
        node.service_builder(&service_name(name).map_err(Ok)?)
            .publish_subscribe::<T>()
            .max_publishers(1)
            .max_subscribers(MAX_SUBSCRIBERS)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .subscriber_max_borrowed_samples(2)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(Err)
    };
    // Hung in creation, or gone and not yet re-created by the process that removed the hung one
    // (plant and controller meet a half-created service at the same time; one removes it).
    let retry = |e: &PublishSubscribeOpenOrCreateError| {
        use PublishSubscribeOpenError::{DoesNotExist, HangsInCreation};
        matches!(e, PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(HangsInCreation | DoesNotExist) | PublishSubscribeOpenOrCreateError::SystemInFlux)
    };
    let mut result = attempt();
    if matches!(&result, Err(Err(e)) if retry(e)) {
        remove_hung_service(name);
        result = attempt();
    }
    result.map_err(|e| match e {
        Ok(t) => t,
        Err(PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(PublishSubscribeOpenError::IncompatibleTypes)) => {
            CreateError::IncompatibleService { service: name.to_owned(), sample, size: core::mem::size_of::<T>(), align: core::mem::align_of::<T>() }
        }
        Err(e) => CreateError::Service { service: name.to_owned(), detail: format!("{e:?}") },
    })
}

/// Opens or creates an event service, retrying once over a half-created one.
fn open_event(node: &Node<Ipc>, name: &str) -> Result<EventService<Ipc>, CreateError> {
    let attempt = || -> Result<EventService<Ipc>, Result<CreateError, EventOpenOrCreateError>> {
        node.service_builder(&service_name(name).map_err(Ok)?).event().event_id_max_value(EVENT_ID_MAX).open_or_create().map_err(Err)
    };
    let mut result = attempt();
    if let Err(Err(EventOpenOrCreateError::EventOpenError(EventOpenError::HangsInCreation | EventOpenError::DoesNotExist) | EventOpenOrCreateError::SystemInFlux)) = &result {
        remove_hung_service(name);
        result = attempt();
    }
    result.map_err(|e| match e {
        Ok(t) => t,
        Err(e) => CreateError::Service { service: name.to_owned(), detail: format!("{e:?}") },
    })
}
