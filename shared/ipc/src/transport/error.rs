//! One small error enum per transport operation, as iceoryx2 has: creating an endpoint,
//! the handshake, publishing a sample, receiving one. The variants of the hot-path operations
//! ([`PublishError`], [`ReceiveError`]) carry only `Copy` data: building them does not allocate.

use core::time::Duration;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::notifier::NotifierNotifyError;
use iceoryx2::port::{LoanError, ReceiveError as IoxReceiveError, SendError};
use rbfst_wire::samples::{SampleError, LAYOUT_VERSION};

use crate::ipc_files::IpcFilesError;

/// Creating an endpoint: its node, services and ports. Not on the hot path.
#[derive(Debug, thiserror::Error)]
pub enum CreateError {
    /// Another process already publishes on this prefix.
    #[error(
        "service prefix {prefix:?} is in use: another {role} already publishes on {service:?} \
         (one publisher per service); stop it or choose another prefix"
    )]
    PrefixInUse {
        /// The prefix.
        prefix: String,
        /// The service that refused the publisher.
        service: String,
        /// "plant" or "controller".
        role: &'static str,
    },
    /// The services exist with another sample type (size, alignment, or type name).
    #[error(
        "service {service:?} exists with another payload type than {sample} \
         (size {size} B, align {align} B, layout version {LAYOUT_VERSION}): the peer was built \
         from another rbfst-wire, or the prefix is used by a foreign application"
    )]
    IncompatibleService {
        /// The service.
        service: String,
        /// The sample type this build uses.
        sample: &'static str,
        /// `size_of` the sample type in this build, bytes.
        size: usize,
        /// `align_of` the sample type in this build, bytes.
        align: usize,
    },
    /// iceoryx2 refused to create the node.
    #[error("could not create iceoryx2 node {name:?}: {detail}")]
    Node {
        /// Node name.
        name: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// iceoryx2 refused to open or create a service.
    #[error("could not open or create service {service:?}: {detail}")]
    Service {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// iceoryx2 refused to create a port.
    #[error("could not create the {port} of service {service:?}: {detail}")]
    Port {
        /// Service name.
        service: String,
        /// "publisher", "subscriber", "notifier" or "listener".
        port: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// This user's iceoryx2 home is unusable (a foreign or open directory, a foreign file
    /// under its prefix): refused before anything is created.
    #[error(transparent)]
    Files(#[from] IpcFilesError),
}

/// The handshake: the peer's ports did not all appear in time. Not on the hot path.
#[derive(Debug, thiserror::Error)]
pub enum HandshakeError {
    /// The peer did not show up in time.
    #[error(
        "handshake on prefix {prefix:?} timed out after {timeout:?}: no {peer} connected \
         (missing: {missing}); is the {peer} process running with the same prefix?"
    )]
    TimedOut {
        /// The prefix.
        prefix: String,
        /// "controller" or "plant".
        peer: &'static str,
        /// The time waited.
        timeout: Duration,
        /// Which of the peer's ports were not seen.
        missing: String,
    },
}

/// Publishing a sample: loan, send, notify (hot path).
#[derive(Debug, Clone, Copy, thiserror::Error)]
pub enum PublishError {
    /// No shared-memory sample could be loaned.
    #[error("loan of a {sample} failed: {error:?}")]
    Loan {
        /// "StateSample" or "TorqueSample".
        sample: &'static str,
        /// iceoryx2's error.
        error: LoanError,
    },
    /// A sample could not be sent.
    #[error("send of a {sample} failed: {error:?}")]
    Send {
        /// "StateSample" or "TorqueSample".
        sample: &'static str,
        /// iceoryx2's error.
        error: SendError,
    },
    /// The notify after a send failed.
    #[error("notify on the {event} event failed: {error:?}")]
    Notify {
        /// "state" or "torque".
        event: &'static str,
        /// iceoryx2's error.
        error: NotifierNotifyError,
    },
}

/// Receiving a sample, with or without a wait (hot path).
#[derive(Debug, Clone, Copy, thiserror::Error)]
pub enum ReceiveError {
    /// A sample could not be received.
    #[error("receive of a {sample} failed: {error:?}")]
    Receive {
        /// "StateSample" or "TorqueSample".
        sample: &'static str,
        /// iceoryx2's error.
        error: IoxReceiveError,
    },
    /// Waiting on an event listener failed.
    #[error("wait on the {event} event failed: {error:?}")]
    Wait {
        /// "state" or "torque".
        event: &'static str,
        /// iceoryx2's error.
        error: ListenerWaitError,
    },
    /// A wait was interrupted by a signal (the caller checks its own termination flag).
    #[error("wait on the {event} event was interrupted by a signal")]
    Interrupted {
        /// "state" or "torque".
        event: &'static str,
    },
    /// A received sample failed validation.
    #[error("received an invalid sample: {0}")]
    InvalidSample(#[from] SampleError),
    /// The late notify of a state sent without one failed (wake-ahead plant).
    #[error("late notify on the {event} event failed: {error:?}")]
    LateNotify {
        /// "state".
        event: &'static str,
        /// iceoryx2's error.
        error: NotifierNotifyError,
    },
}
