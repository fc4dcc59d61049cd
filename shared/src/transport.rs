//! iceoryx2 transport between the `plant` and the `controller` processes (SPEC §5).
//!
//! # Services
//!
//! All services of one plant/controller pair live under a per-instance prefix
//! ([`ServiceNames`]): `{prefix}/state` and `{prefix}/torque` are publish-subscribe services
//! carrying [`StateSample`] and [`TorqueSample`]; `{prefix}/state/event` and
//! `{prefix}/torque/event` are event services. In iceoryx2 0.10 a sample wakes no one, so every
//! send is followed by a notify on the matching event service, and the blocking receive waits on
//! that event's listener.
//!
//! # Life cycle
//!
//! 1. [`PlantEndpoint::create`] / [`ControllerEndpoint::create`]: sets iceoryx2's log level
//!    (no "No config file" warning), removes the stale resources of dead nodes (a previous
//!    `kill -9`), creates the node, opens or creates the four services with identical settings,
//!    and creates the ports. Each publish-subscribe service admits a single publisher, so a
//!    second plant (or controller) under the same prefix gets [`TransportError::PrefixInUse`].
//! 2. [`PlantEndpoint::wait_for_controller`] / [`ControllerEndpoint::wait_for_plant`]: the
//!    handshake. iceoryx2 drops samples sent before the subscriber exists, so each side waits
//!    until the other side's ports are registered in the services' dynamic configuration.
//! 3. The loop: [`PlantEndpoint::publish_state`] + [`PlantEndpoint::try_recv_latest_torque`]
//!    (real time) or [`PlantEndpoint::wait_torque`] (lockstep); [`ControllerEndpoint::wait_state`]
//!    + [`ControllerEndpoint::publish_torque`].
//!
//! # Real-time notes
//!
//! The ports use [`RtIpc`], a twin of iceoryx2's `ipc::Service` that differs only in the
//! process-local reference count wrapped around each loaned sample: stock 0.10 allocates one
//! `Rc` per `Publisher::loan_uninit`, [`RtIpc`] recycles the block ([`PoolRc`]).
//!
//! Functions marked **RT-safe** below neither allocate, nor take a lock, nor log, once the
//! handshake is done and both sides have exchanged one sample (the first send/receive after a
//! new peer port appears connects to it, and connecting allocates). They are proven so by
//! `tests/transport_noalloc.rs`, which counts allocations with a global allocator over thousands
//! of cycles. The only blocking calls are the explicit waits ([`ControllerEndpoint::wait_state`],
//! [`PlantEndpoint::wait_torque`]), bounded by their timeout; in [`WaitMode::Event`] they block in
//! `ppoll(2)` on the listener's unix datagram socket (hrtimer precision; not
//! `Listener::timed_wait`, whose `SO_RCVTIMEO` counts in jiffies), then drain it, in
//! [`WaitMode::BusyPoll`] they spin on `Subscriber::receive`, bounded by the timeout.
//! `WaitSet::wait_and_process_once_with_timeout` is deliberately not used: it allocates on every
//! call.
//!
//! Creation, the handshake, and dropping an endpoint allocate and do file-system work: do them
//! before the loop starts.
//!
//! The endpoints are not `Send` (single-threaded iceoryx2 ports): create each on
//! the thread that runs its loop. iceoryx2 registers no signal handler here
//! ([`SignalHandlingMode::Disabled`]): the binaries handle SIGINT/SIGTERM themselves; a wait
//! interrupted by a signal returns [`TransportError::Interrupted`].

use crate::ipc_files::{check_home, UmaskGuard};
pub use crate::ipc_files::{
    cleanup_dead_nodes, close_global_counter, ipc_config, ipc_home, list_nodes, private_tmp_dir, remove_hung_service, CleanupReport, IpcFilesError, IpcHome, NodeInfo, NodeLiveness,
};

/// The directories iceoryx2 keeps this user's files in (the root, its `nodes` and `services`);
/// empty when the home cannot be set up. Not RT-safe.
pub fn ipc_directories() -> Vec<std::path::PathBuf> {
    ipc_home().map(IpcHome::directories).unwrap_or_default()
}

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;
use core::time::Duration;
use std::sync::Once;
use std::time::Instant;

use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::{Notifier, NotifierNotifyError};
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::{BackpressureStrategy, FileDescriptorBased, LogLevel, NodeName, PortFactory, ServiceName, SignalHandlingMode, ZeroCopySend};
use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError};
use iceoryx2::service::port_factory::event::PortFactory as EventService;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubService;

use crate::samples::{SampleError, SampleHeader, StateSample, TorqueSample, KIND_STATE, KIND_TORQUE, LAYOUT_VERSION, NJ};

/// The iceoryx2 service flavour used throughout: [`RtIpc`], inter-process, single-threaded
/// ports, allocation-free per sample.
pub type Ipc = RtIpc;

pub use rt_ipc::{PoolRc, RtIpc};

/// An allocation-free twin of `iceoryx2::service::ipc::Service`.
///
/// iceoryx2 0.10 wraps every loaned sample's bookkeeping in `Service::ArcThreadSafetyPolicy`,
/// which for `ipc::Service` is an `Rc`: `Publisher::loan_uninit` (and so `send_copy`, `loan`)
/// does one heap allocation per sample (upstream issue "Introduce `Rc` with custom allocator",
/// eclipse-iceoryx/iceoryx2#101). [`RtIpc`] is `ipc::Service` with every concept identical
/// (same shared memory, sockets, naming: it interoperates with `ipc::Service` processes) except
/// that policy, which is [`PoolRc`]: a single-threaded reference count whose memory blocks are
/// recycled through a small per-thread, fixed-capacity free list instead of going back to the
/// allocator. After the first loan, loans reuse the block freed by the previous sample: no
/// allocation on the hot path (proven by `tests/transport_noalloc.rs`).
mod rt_ipc {
    use core::alloc::Layout;
    use core::cell::{Cell, RefCell};
    use core::fmt::Debug;
    use core::marker::PhantomData;
    use core::ops::Deref;
    use core::ptr::NonNull;

    use iceoryx2::prelude::ZeroCopySend;
    use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
    use iceoryx2_cal::arc_sync_policy::{ArcSyncPolicy, ArcSyncPolicyCreationError, LockGuard};
    use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
    use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;

    /// `iceoryx2::service::ipc::Service` with [`PoolRc`] as its thread-safety policy.
    #[derive(Debug, Clone)]
    pub struct RtIpc {}

    impl iceoryx2::service::Service for RtIpc {
        type StaticStorage = iceoryx2_cal::static_storage::recommended::Ipc;
        type ConfigSerializer = iceoryx2_cal::serialize::recommended::Recommended;
        type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> = iceoryx2_cal::dynamic_storage::recommended::PersistentIpc<T>;
        type Bag = iceoryx2_cal::bag::recommended::Recommended;
        type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> = iceoryx2_cal::dynamic_storage::recommended::Ipc<T>;
        type ServiceNameHasher = iceoryx2_cal::hash::recommended::Recommended;
        type SharedMemory = iceoryx2_cal::shared_memory::recommended::Ipc<PoolAllocator>;
        type ResizableSharedMemory = iceoryx2_cal::resizable_shared_memory::recommended::Ipc<PoolAllocator>;
        type Connection = iceoryx2_cal::zero_copy_connection::recommended::Ipc;
        type Event = iceoryx2_cal::event::recommended::Ipc;
        type Monitoring = iceoryx2_cal::monitoring::recommended::Ipc;
        type Reactor = iceoryx2_cal::reactor::recommended::Ipc;
        type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = PoolRc<T>;
        type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> = iceoryx2_cal::dynamic_storage::recommended::Ipc<KeyType>;
        type BlackboardPayload = iceoryx2_cal::shared_memory::recommended::Ipc<BumpAllocator>;
        type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
    }

    impl iceoryx2::service::internal::ServiceInternal<RtIpc> for RtIpc {}

    // ---- per-thread free list of memory blocks, by layout --------------------------------

    const BINS: usize = 16;
    const SLOTS: usize = 8;

    struct Bin {
        layout: Option<Layout>,
        len: usize,
        blocks: [*mut u8; SLOTS],
    }

    struct FreeList {
        bins: [Bin; BINS],
    }

    impl FreeList {
        const fn new() -> Self {
            const EMPTY: Bin = Bin { layout: None, len: 0, blocks: [core::ptr::null_mut(); SLOTS] };
            Self { bins: [EMPTY; BINS] }
        }

        fn take(&mut self, layout: Layout) -> Option<*mut u8> {
            let bin = self.bins.iter_mut().find(|b| b.layout == Some(layout))?;
            if bin.len == 0 {
                return None;
            }
            bin.len -= 1;
            Some(bin.blocks[bin.len])
        }

        /// Keeps `ptr` for reuse; false when there is no room (the caller frees it).
        fn put(&mut self, ptr: *mut u8, layout: Layout) -> bool {
            let idx = match self.bins.iter().position(|b| b.layout == Some(layout)) {
                Some(i) => i,
                None => match self.bins.iter().position(|b| b.layout.is_none()) {
                    Some(i) => {
                        self.bins[i].layout = Some(layout);
                        i
                    }
                    None => return false,
                },
            };
            let bin = &mut self.bins[idx];
            if bin.len == SLOTS {
                return false;
            }
            bin.blocks[bin.len] = ptr;
            bin.len += 1;
            true
        }
    }

    impl Drop for FreeList {
        fn drop(&mut self) {
            for bin in &mut self.bins {
                if let Some(layout) = bin.layout {
                    for &p in &bin.blocks[..bin.len] {
                        // SAFETY: every kept block was allocated with exactly this layout.
                        unsafe { std::alloc::dealloc(p, layout) };
                    }
                }
                bin.len = 0;
            }
        }
    }

    thread_local! {
        static FREE: RefCell<FreeList> = const { RefCell::new(FreeList::new()) };
    }

    fn take_block(layout: Layout) -> *mut u8 {
        let recycled = FREE.try_with(|f| f.try_borrow_mut().ok().and_then(|mut f| f.take(layout))).ok().flatten();
        match recycled {
            Some(p) => p,
            // SAFETY: `layout` has a non-zero size (it holds at least the counter).
            None => unsafe { std::alloc::alloc(layout) },
        }
    }

    fn give_block(ptr: *mut u8, layout: Layout) {
        let kept = FREE.try_with(|f| f.try_borrow_mut().is_ok_and(|mut f| f.put(ptr, layout))).unwrap_or(false);
        if !kept {
            // SAFETY: `ptr` came from `take_block(layout)`.
            unsafe { std::alloc::dealloc(ptr, layout) };
        }
    }

    // ---- the reference count ---------------------------------------------------------------

    struct Inner<T> {
        strong: Cell<usize>,
        value: T,
    }

    /// A single-threaded reference-counted pointer (like `Rc`) whose memory block is recycled
    /// through a per-thread free list. Neither `Send` nor `Sync`, like iceoryx2's
    /// `SingleThreaded` policy that it replaces.
    pub struct PoolRc<T: Send + Debug + Abandonable> {
        ptr: NonNull<Inner<T>>,
        _not_send: PhantomData<*const ()>,
    }

    impl<T: Send + Debug + Abandonable> PoolRc<T> {
        fn inner(&self) -> &Inner<T> {
            // SAFETY: the block stays alive while a PoolRc points to it.
            unsafe { self.ptr.as_ref() }
        }
    }

    impl<T: Send + Debug + Abandonable> Debug for PoolRc<T> {
        fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
            f.debug_struct("PoolRc").field("value", &self.inner().value).finish()
        }
    }

    impl<T: Send + Debug + Abandonable> Clone for PoolRc<T> {
        fn clone(&self) -> Self {
            let s = &self.inner().strong;
            s.set(s.get() + 1);
            Self { ptr: self.ptr, _not_send: PhantomData }
        }
    }

    impl<T: Send + Debug + Abandonable> Drop for PoolRc<T> {
        fn drop(&mut self) {
            let s = &self.inner().strong;
            let n = s.get() - 1;
            s.set(n);
            if n == 0 {
                // Drop the value first: it may drop other PoolRcs (re-entering the free list).
                // SAFETY: last reference; the value is initialised and dropped exactly once.
                unsafe { core::ptr::drop_in_place(self.ptr.as_ptr()) };
                give_block(self.ptr.as_ptr().cast(), Layout::new::<Inner<T>>());
            }
        }
    }

    impl<T: Send + Debug + Abandonable> Abandonable for PoolRc<T> {
        unsafe fn abandon_in_place(this: NonNull<Self>) {
            // Mirrors iceoryx2's SingleThreaded policy: the last owner abandons the value (its
            // block is leaked), any other owner just gives up its count.
            let this = unsafe { this.as_ref() };
            let s = &this.inner().strong;
            if s.get() == 1 {
                let value = unsafe { &raw mut (*this.ptr.as_ptr()).value };
                unsafe { T::abandon_in_place(NonNull::new_unchecked(value)) };
            } else {
                s.set(s.get() - 1);
            }
        }
    }

    /// Access guard of [`PoolRc`] (a plain reference: single-threaded, nothing to lock).
    pub struct PoolRcGuard<'a, T> {
        value: &'a T,
    }

    impl<T> Deref for PoolRcGuard<'_, T> {
        type Target = T;
        fn deref(&self) -> &T {
            self.value
        }
    }

    impl<'a, T: Send + Debug + Abandonable> LockGuard<'a, T> for PoolRcGuard<'a, T> {}

    impl<T: Send + Debug + Abandonable> ArcSyncPolicy<T> for PoolRc<T> {
        type LockGuard<'parent>
            = PoolRcGuard<'parent, T>
        where
            Self: 'parent,
            T: 'parent;

        fn new(value: T) -> Result<Self, ArcSyncPolicyCreationError> {
            let layout = Layout::new::<Inner<T>>();
            let p = take_block(layout).cast::<Inner<T>>();
            let Some(ptr) = NonNull::new(p) else {
                return Err(ArcSyncPolicyCreationError::InsufficientResources);
            };
            // SAFETY: a fresh or recycled block of Inner<T>'s layout, not aliased.
            unsafe { ptr.as_ptr().write(Inner { strong: Cell::new(1), value }) };
            Ok(Self { ptr, _not_send: PhantomData })
        }

        fn lock(&self) -> Self::LockGuard<'_> {
            PoolRcGuard { value: &self.inner().value }
        }
    }

    #[cfg(test)]
    mod tests {
        use super::*;
        use core::sync::atomic::{AtomicUsize, Ordering};

        #[derive(Debug)]
        struct Probe(&'static AtomicUsize);
        impl Drop for Probe {
            fn drop(&mut self) {
                self.0.fetch_add(1, Ordering::Relaxed);
            }
        }
        impl Abandonable for Probe {
            unsafe fn abandon_in_place(_: NonNull<Self>) {}
        }

        #[test]
        fn counts_drops_once_and_recycles_blocks() {
            static DROPS: AtomicUsize = AtomicUsize::new(0);
            let a = PoolRc::new(Probe(&DROPS)).unwrap();
            let first = a.ptr.as_ptr() as usize;
            let b = a.clone();
            drop(a);
            assert_eq!(DROPS.load(Ordering::Relaxed), 0);
            assert!(core::ptr::eq(b.lock().0, &DROPS));
            drop(b);
            assert_eq!(DROPS.load(Ordering::Relaxed), 1);
            let c = PoolRc::new(Probe(&DROPS)).unwrap();
            assert_eq!(c.ptr.as_ptr() as usize, first, "the freed block is reused");
            drop(c);
            assert_eq!(DROPS.load(Ordering::Relaxed), 2);
        }

        #[test]
        fn nested_pool_rcs_drop_cleanly() {
            #[derive(Debug)]
            #[allow(dead_code)] // held only to be dropped
            struct Outer(PoolRc<Probe>);
            // SAFETY (test only): never leaves this thread; iceoryx2 does the same for its
            // port states that hold policy pointers.
            unsafe impl Send for Outer {}
            impl Abandonable for Outer {
                unsafe fn abandon_in_place(_: NonNull<Self>) {}
            }
            static DROPS: AtomicUsize = AtomicUsize::new(0);
            for _ in 0..100 {
                let inner = PoolRc::new(Probe(&DROPS)).unwrap();
                let outer = PoolRc::new(Outer(inner)).unwrap();
                drop(outer);
            }
            assert_eq!(DROPS.load(Ordering::Relaxed), 100);
        }
    }
}

/// Longest accepted prefix, in bytes (iceoryx2 service names are at most 255 bytes, and the
/// longest suffix added here is `/torque/event`).
pub const MAX_PREFIX_LEN: usize = 200;
/// Default prefix of the `plant`/`controller` pair.
pub const DEFAULT_PREFIX: &str = "rbfst";
/// Subscriber buffer (samples) of both publish-subscribe services. With safe overflow the oldest
/// sample is overwritten when a slow reader lets it fill up; the readers here always drain to
/// the newest, so 4 is plenty.
pub const SUBSCRIBER_BUFFER: usize = 4;
/// Most subscribers per publish-subscribe service (the peer plus monitoring tools).
pub const MAX_SUBSCRIBERS: usize = 4;
/// Event id used by both notifiers.
const EVENT_ID_MAX: usize = 1;
/// Poll interval of the handshake.
const HANDSHAKE_POLL: Duration = Duration::from_micros(500);

/// `CLOCK_MONOTONIC` now, ns. The time base of every `t_ns` in the samples. **RT-safe**
/// (a vDSO call, no allocation).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    debug_assert_eq!(rc, 0);
    (ts.tv_sec as u64).wrapping_mul(1_000_000_000).wrapping_add(ts.tv_nsec as u64)
}

/// Errors of the transport. The variants raised on the hot path (`Loan`, `Send`, `Receive`,
/// `Notify`, `Wait`, `Interrupted`, `InvalidSample`) carry only `Copy` data: building them does
/// not allocate.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The service prefix is unusable.
    #[error("invalid service prefix {prefix:?}: {reason}")]
    InvalidPrefix {
        /// The prefix as given.
        prefix: String,
        /// What is wrong with it.
        reason: &'static str,
    },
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
         from another rbfst-shared, or the prefix is used by a foreign application"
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
    /// The peer did not show up in time.
    #[error(
        "handshake on prefix {prefix:?} timed out after {timeout:?}: no {peer} connected \
         (missing: {missing}); is the {peer} process running with the same prefix?"
    )]
    HandshakeTimeout {
        /// The prefix.
        prefix: String,
        /// "controller" or "plant".
        peer: &'static str,
        /// The time waited.
        timeout: Duration,
        /// Which of the peer's ports were not seen.
        missing: String,
    },
    /// No shared-memory sample could be loaned (hot path).
    #[error("loan of a {sample} failed: {error:?}")]
    Loan {
        /// "StateSample" or "TorqueSample".
        sample: &'static str,
        /// iceoryx2's error.
        error: LoanError,
    },
    /// A sample could not be sent (hot path).
    #[error("send of a {sample} failed: {error:?}")]
    Send {
        /// "StateSample" or "TorqueSample".
        sample: &'static str,
        /// iceoryx2's error.
        error: SendError,
    },
    /// A sample could not be received (hot path).
    #[error("receive of a {sample} failed: {error:?}")]
    Receive {
        /// "StateSample" or "TorqueSample".
        sample: &'static str,
        /// iceoryx2's error.
        error: ReceiveError,
    },
    /// The notify after a send failed (hot path).
    #[error("notify on the {event} event failed: {error:?}")]
    Notify {
        /// "state" or "torque".
        event: &'static str,
        /// iceoryx2's error.
        error: NotifierNotifyError,
    },
    /// Waiting on an event listener failed (hot path).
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
    /// A received sample failed validation (hot path).
    #[error("received an invalid sample: {0}")]
    InvalidSample(#[from] SampleError),
    /// This user's iceoryx2 home is unusable (a foreign or open directory, a foreign file
    /// under its prefix): refused before anything is created.
    #[error(transparent)]
    Files(#[from] IpcFilesError),
}

/// The names of the four services of one plant/controller pair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    prefix: String,
    state: String,
    torque: String,
    state_event: String,
    torque_event: String,
}

impl ServiceNames {
    /// Names under `prefix`. The prefix must be 1 to [`MAX_PREFIX_LEN`] bytes of ASCII letters,
    /// digits, `_`, `-`, `.` and `/`, must not start or end with `/` and must not contain `//`.
    pub fn new(prefix: &str) -> Result<Self, TransportError> {
        let invalid = |reason| TransportError::InvalidPrefix { prefix: prefix.to_owned(), reason };
        if prefix.is_empty() {
            return Err(invalid("it is empty"));
        }
        if prefix.len() > MAX_PREFIX_LEN {
            return Err(invalid("it is longer than 200 bytes"));
        }
        if !prefix.bytes().all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.' | b'/')) {
            return Err(invalid("only ASCII letters, digits, '_', '-', '.' and '/' are allowed"));
        }
        if prefix.starts_with('/') || prefix.ends_with('/') {
            return Err(invalid("it must not start or end with '/'"));
        }
        if prefix.contains("//") {
            return Err(invalid("it must not contain an empty segment '//'"));
        }
        Ok(Self {
            prefix: prefix.to_owned(),
            state: format!("{prefix}/state"),
            torque: format!("{prefix}/torque"),
            state_event: format!("{prefix}/state/event"),
            torque_event: format!("{prefix}/torque/event"),
        })
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }
    /// `{prefix}/state`: publish-subscribe, [`StateSample`], plant → controller.
    pub fn state(&self) -> &str {
        &self.state
    }
    /// `{prefix}/torque`: publish-subscribe, [`TorqueSample`], controller → plant.
    pub fn torque(&self) -> &str {
        &self.torque
    }
    /// `{prefix}/state/event`: event, notified by the plant after each state.
    pub fn state_event(&self) -> &str {
        &self.state_event
    }
    /// `{prefix}/torque/event`: event, notified by the controller after each torque.
    pub fn torque_event(&self) -> &str {
        &self.torque_event
    }
}

/// How a blocking receive waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitMode {
    /// Block on the event service's listener (ppoll on its socket); the process sleeps until
    /// the peer's notify. Allocation-free. The default.
    #[default]
    Event,
    /// Spin on `Subscriber::receive` until a sample arrives or the timeout passes. Lowest
    /// latency, one core at 100 %. Always bounded by the wait's timeout: under SCHED_FIFO an
    /// unbounded spin trips the kernel's RT throttling (SPEC §5).
    BusyPoll,
}

/// Options of an endpoint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EndpointConfig {
    /// How the endpoint's blocking receive waits.
    pub wait_mode: WaitMode,
    /// Remove the stale resources of dead iceoryx2 nodes before creating the node (default
    /// true). Leaves nothing behind from a previous `kill -9`.
    pub cleanup_dead_nodes: bool,
    /// iceoryx2's log level, unless the `IOX2_LOG_LEVEL` environment variable says otherwise.
    /// Default [`LogLevel::Error`]: silences the "No config file" warning of every start.
    pub log_level: LogLevel,
}

impl Default for EndpointConfig {
    fn default() -> Self {
        Self { wait_mode: WaitMode::Event, cleanup_dead_nodes: true, log_level: LogLevel::Error }
    }
}

/// Identity of a published state: what the plant needs to match the answer and to compute the
/// cycle latency.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateStamp {
    /// `header.seq` of the published state.
    pub seq: u64,
    /// `header.t_ns` of the published state, `CLOCK_MONOTONIC` ns.
    pub t_ns: u64,
}

static LOG_LEVEL_ONCE: Once = Once::new();

/// Sets iceoryx2's log level once per process: `IOX2_LOG_LEVEL` if set, else `level`.
/// Called by the endpoints' `create`; call it yourself before any other iceoryx2 use.
pub fn init_iceoryx_logging(level: LogLevel) {
    LOG_LEVEL_ONCE.call_once(|| iceoryx2::prelude::set_log_level_from_env_or(level));
}

/// Creates this process's node in this user's iceoryx2 home ([`ipc_home`]): the home checked
/// (no foreign or open directory, no foreign file under the prefix), dead nodes cleaned up,
/// the node created under umask 077, the global node counter closed to other users.
fn create_node(name: &'static str, config: &EndpointConfig) -> Result<(Node<Ipc>, CleanupReport), TransportError> {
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
    let node_name = NodeName::new(name).map_err(|e| TransportError::Node { name, detail: format!("{e:?}") })?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(home.config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| TransportError::Node { name, detail: format!("{e:?} (iceoryx2 files of uid {} in {} and /dev/shm/{}*)", unsafe_euid(), home.root().display(), home.prefix()) })?;
    close_global_counter(home);
    Ok((node, report))
}

fn unsafe_euid() -> u32 {
    // SAFETY: geteuid(2) cannot fail.
    unsafe { libc::geteuid() }
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| TransportError::Service { service: name.to_owned(), detail: format!("invalid service name: {e:?}") })
}

/// Opens or creates a publish-subscribe service. Both endpoints call this with the same
/// settings, so whichever starts first creates the service and the other opens it. A service
/// left half-created by a killed process is removed and the open retried once.
fn open_pubsub<T: core::fmt::Debug + ZeroCopySend>(node: &Node<Ipc>, name: &str, sample: &'static str) -> Result<PubSubService<Ipc, T, ()>, TransportError> {
    let attempt = || -> Result<PubSubService<Ipc, T, ()>, Result<TransportError, PublishSubscribeOpenOrCreateError>> {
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
    let hung = |e: &PublishSubscribeOpenOrCreateError| matches!(e, PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(PublishSubscribeOpenError::HangsInCreation));
    let mut result = attempt();
    if let Err(Err(e)) = &result {
        if hung(e) && remove_hung_service(name) > 0 {
            result = attempt();
        }
    }
    result.map_err(|e| match e {
        Ok(t) => t,
        Err(PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(PublishSubscribeOpenError::IncompatibleTypes)) => {
            TransportError::IncompatibleService { service: name.to_owned(), sample, size: core::mem::size_of::<T>(), align: core::mem::align_of::<T>() }
        }
        Err(e) => TransportError::Service { service: name.to_owned(), detail: format!("{e:?}") },
    })
}

fn open_event(node: &Node<Ipc>, name: &str) -> Result<EventService<Ipc>, TransportError> {
    let attempt = || -> Result<EventService<Ipc>, Result<TransportError, EventOpenOrCreateError>> {
        node.service_builder(&service_name(name).map_err(Ok)?).event().event_id_max_value(EVENT_ID_MAX).open_or_create().map_err(Err)
    };
    let mut result = attempt();
    if let Err(Err(EventOpenOrCreateError::EventOpenError(EventOpenError::HangsInCreation))) = &result {
        if remove_hung_service(name) > 0 {
            result = attempt();
        }
    }
    result.map_err(|e| match e {
        Ok(t) => t,
        Err(e) => TransportError::Service { service: name.to_owned(), detail: format!("{e:?}") },
    })
}

fn port_err(service: &str, port: &'static str, e: impl core::fmt::Debug) -> TransportError {
    TransportError::Port { service: service.to_owned(), port, detail: format!("{e:?}") }
}

/// Samples that know how to validate themselves; private glue for [`Inbox`].
trait Checked: Copy + core::fmt::Debug + ZeroCopySend + 'static {
    const NAME: &'static str;
    fn check(&self) -> Result<(), SampleError>;
    fn seq(&self) -> u64;
}

impl Checked for StateSample {
    const NAME: &'static str = "StateSample";
    fn check(&self) -> Result<(), SampleError> {
        self.validate()
    }
    fn seq(&self) -> u64 {
        self.header.seq
    }
}

impl Checked for TorqueSample {
    const NAME: &'static str = "TorqueSample";
    fn check(&self) -> Result<(), SampleError> {
        self.validate()
    }
    fn seq(&self) -> u64 {
        self.header.seq
    }
}

/// Receiving half: a subscriber plus the listener of the matching event service.
#[derive(Debug)]
struct Inbox<T: Checked> {
    subscriber: Subscriber<Ipc, T, ()>,
    listener: Listener<Ipc>,
    event: &'static str,
    mode: WaitMode,
    /// Samples received but not handed out (older than a newer one, or not accepted).
    skipped: u64,
}

impl<T: Checked> Inbox<T> {
    /// Drains the subscriber; returns the newest sample for which `accept` holds. Every other
    /// received sample counts as skipped. RT-safe.
    fn drain_latest(&mut self, accept: impl Fn(&T) -> bool) -> Result<Option<T>, TransportError> {
        let mut latest: Option<T> = None;
        loop {
            let sample = self.subscriber.receive().map_err(|error| TransportError::Receive { sample: T::NAME, error })?;
            let Some(sample) = sample else { break };
            let value: T = *sample.payload();
            drop(sample);
            value.check()?;
            if accept(&value) {
                if latest.is_some() {
                    self.skipped += 1;
                }
                latest = Some(value);
            } else {
                self.skipped += 1;
            }
        }
        Ok(latest)
    }

    /// Waits until a sample for which `accept` holds arrives, at most `timeout`; returns the
    /// newest such sample, or `None` on timeout. RT-safe; blocks (Event) or spins (BusyPoll).
    fn wait_latest(&mut self, timeout: Duration, accept: impl Fn(&T) -> bool + Copy) -> Result<Option<T>, TransportError> {
        let start = Instant::now();
        loop {
            if let Some(v) = self.drain_latest(accept)? {
                return Ok(Some(v));
            }
            let elapsed = start.elapsed();
            if elapsed >= timeout {
                return Ok(None);
            }
            match self.mode {
                WaitMode::Event => {
                    // Sleep in ppoll(2) on the listener's socket until a notification arrives
                    // or the remaining time passes, then drain the notifications without
                    // blocking. Not `Listener::timed_wait`: it blocks in recvfrom with
                    // SO_RCVTIMEO, which the kernel counts in jiffies — on this machine
                    // (HZ = 250) any timeout below 8 ms waits 8 to 12 ms, so a plant waiting
                    // 0.8 ms for a torque that does not come stalled for 8 ms (and a zero
                    // timeout blocks forever). ppoll's hrtimer keeps the microsecond.
                    let remaining = timeout - elapsed;
                    if remaining < Duration::from_micros(1) {
                        return Ok(None);
                    }
                    // SAFETY: the descriptor lives as long as the listener.
                    let fd = unsafe { self.listener.file_descriptor().native_handle() };
                    let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
                    let ts = libc::timespec { tv_sec: remaining.as_secs() as libc::time_t, tv_nsec: remaining.subsec_nanos() as libc::c_long };
                    // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
                    let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, core::ptr::null()) };
                    if r < 0 {
                        if std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) {
                            return Err(TransportError::Interrupted { event: self.event });
                        }
                        return Err(TransportError::Wait { event: self.event, error: ListenerWaitError::InternalFailure });
                    }
                    if r > 0 {
                        // Drain the notifications; a stale one (its sample already taken)
                        // just loops.
                        self.listener.try_wait(|_| {}).map_err(|error| match error {
                            ListenerWaitError::InterruptSignal => TransportError::Interrupted { event: self.event },
                            error => TransportError::Wait { event: self.event, error },
                        })?;
                    }
                }
                WaitMode::BusyPoll => core::hint::spin_loop(),
            }
        }
    }
}

/// Sending half: a publisher plus the notifier of the matching event service.
#[derive(Debug)]
struct Outbox<T: Checked> {
    publisher: Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    event: &'static str,
}

impl<T: Checked> Outbox<T> {
    /// Loans a sample, lets `write` initialise every field in place, sends, notifies. RT-safe.
    ///
    /// # Safety
    /// `write` must initialise every byte-carrying field of `*T` (padding fields included).
    unsafe fn send_with(&self, write: impl FnOnce(*mut T)) -> Result<(), TransportError> {
        let mut sample = self.publisher.loan_uninit().map_err(|error| TransportError::Loan { sample: T::NAME, error })?;
        let slot: &mut MaybeUninit<T> = sample.payload_mut();
        write(slot.as_mut_ptr());
        // SAFETY: the caller guarantees that `write` initialised every field.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|error| TransportError::Send { sample: T::NAME, error })?;
        self.notifier.notify().map_err(|error| TransportError::Notify { event: self.event, error })?;
        Ok(())
    }
}

fn publisher_for<T: Checked>(service: &PubSubService<Ipc, T, ()>, names: &ServiceNames, name: &str, role: &'static str) -> Result<Publisher<Ipc, T, ()>, TransportError> {
    service.publisher_builder().backpressure_strategy(BackpressureStrategy::DiscardData).create().map_err(|e| match e {
        PublisherCreateError::ExceedsMaxSupportedPublishers => TransportError::PrefixInUse { prefix: names.prefix().to_owned(), service: name.to_owned(), role },
        e => port_err(name, "publisher", e),
    })
}

/// Polls `ready` until it returns `None` (nothing missing) or `timeout` passes.
fn handshake(names: &ServiceNames, peer: &'static str, timeout: Duration, mut missing: impl FnMut() -> Option<String>) -> Result<(), TransportError> {
    let start = Instant::now();
    loop {
        match missing() {
            None => return Ok(()),
            Some(what) if start.elapsed() >= timeout => return Err(TransportError::HandshakeTimeout { prefix: names.prefix().to_owned(), peer, timeout, missing: what }),
            Some(_) => std::thread::sleep(HANDSHAKE_POLL),
        }
    }
}

fn list_missing(items: &[(bool, &str)]) -> Option<String> {
    let missing: Vec<&str> = items.iter().filter(|(ok, _)| !ok).map(|(_, n)| *n).collect();
    if missing.is_empty() {
        None
    } else {
        Some(missing.join(", "))
    }
}

/// The plant's side: publishes [`StateSample`]s, receives [`TorqueSample`]s.
#[derive(Debug)]
pub struct PlantEndpoint {
    names: ServiceNames,
    outbox: Outbox<StateSample>,
    inbox: Inbox<TorqueSample>,
    next_seq: u64,
    pid: u32,
    cleanup: CleanupReport,
    state_service: PubSubService<Ipc, StateSample, ()>,
    torque_service: PubSubService<Ipc, TorqueSample, ()>,
    state_event: EventService<Ipc>,
    torque_event: EventService<Ipc>,
    _node: Node<Ipc>,
}

impl PlantEndpoint {
    /// Creates the plant's node, services and ports. Fails with
    /// [`TransportError::PrefixInUse`] when another plant is running under the same prefix.
    /// Not RT-safe.
    pub fn create(names: &ServiceNames, config: &EndpointConfig) -> Result<Self, TransportError> {
        init_iceoryx_logging(config.log_level);
        let (node, cleanup) = create_node("rbfst-plant", config)?;
        let state_service = open_pubsub::<StateSample>(&node, names.state(), "StateSample")?;
        // The publisher first: a second plant is refused before it touches anything else.
        let publisher = publisher_for(&state_service, names, names.state(), "plant")?;
        let torque_service = open_pubsub::<TorqueSample>(&node, names.torque(), "TorqueSample")?;
        let state_event = open_event(&node, names.state_event())?;
        let torque_event = open_event(&node, names.torque_event())?;
        let notifier = state_event.notifier_builder().create().map_err(|e| port_err(names.state_event(), "notifier", e))?;
        let subscriber = torque_service.subscriber_builder().buffer_size(SUBSCRIBER_BUFFER).create().map_err(|e| port_err(names.torque(), "subscriber", e))?;
        let listener = torque_event.listener_builder().create().map_err(|e| port_err(names.torque_event(), "listener", e))?;
        Ok(Self {
            names: names.clone(),
            outbox: Outbox { publisher, notifier, event: "state" },
            inbox: Inbox { subscriber, listener, event: "torque", mode: config.wait_mode, skipped: 0 },
            next_seq: 0,
            pid: std::process::id(),
            cleanup,
            state_service,
            torque_service,
            state_event,
            torque_event,
            _node: node,
        })
    }

    /// Handshake: waits until the controller's four ports (state subscriber and listener,
    /// torque publisher and notifier) are registered, so that the first state is not dropped.
    /// Not RT-safe (polls with sleeps).
    pub fn wait_for_controller(&self, timeout: Duration) -> Result<(), TransportError> {
        handshake(&self.names, "controller", timeout, || {
            list_missing(&[
                (self.state_service.dynamic_config().number_of_subscribers() >= 1, "state subscriber"),
                (self.state_event.dynamic_config().number_of_listeners() >= 1, "state event listener"),
                (self.torque_service.dynamic_config().number_of_publishers() >= 1, "torque publisher"),
                (self.torque_event.dynamic_config().number_of_notifiers() >= 1, "torque event notifier"),
            ])
        })
    }

    /// True while a controller's torque publisher is registered. RT-safe (reads shared
    /// memory). A controller killed with `kill -9` stays registered until a dead-node cleanup.
    pub fn controller_connected(&self) -> bool {
        self.torque_service.dynamic_config().number_of_publishers() >= 1
    }

    /// Publishes the state of tick `tick`, written in place into the shared-memory sample
    /// (zero-copy), stamped with `seq` (0, 1, 2, ... per call) and [`monotonic_ns`], then
    /// notifies the state event. Returns the stamp to match the answer. **RT-safe.**
    pub fn publish_state(&mut self, tick: u64, period_ns: u64, q: &[f64; NJ], qd: &[f64; NJ], flags: u32) -> Result<StateStamp, TransportError> {
        let seq = self.next_seq;
        let pid = self.pid;
        let t_ns = monotonic_ns();
        // SAFETY: every field of StateSample is written below.
        unsafe {
            self.outbox.send_with(|p| {
                addr_of_mut!((*p).header).write(SampleHeader { layout_version: LAYOUT_VERSION, kind: KIND_STATE, seq, t_ns });
                addr_of_mut!((*p).tick).write(tick);
                addr_of_mut!((*p).period_ns).write(period_ns);
                addr_of_mut!((*p).q).write(*q);
                addr_of_mut!((*p).qd).write(*qd);
                addr_of_mut!((*p).flags).write(flags);
                addr_of_mut!((*p).sender_pid).write(pid);
            })?;
        }
        self.next_seq += 1;
        Ok(StateStamp { seq, t_ns })
    }

    /// Non-blocking: drains the torque subscriber and returns the newest torque received, if
    /// any (older ones count in [`Self::torques_skipped`]). Every sample is validated.
    /// **RT-safe.**
    pub fn try_recv_latest_torque(&mut self) -> Result<Option<TorqueSample>, TransportError> {
        self.inbox.drain_latest(|_| true)
    }

    /// Blocking (lockstep): waits at most `timeout` for a torque answering a state with
    /// `seq >= min_seq`; torques answering older states are discarded. Returns `None` on
    /// timeout. **RT-safe** (blocks in the event listener or spins, per [`WaitMode`]).
    pub fn wait_torque(&mut self, min_seq: u64, timeout: Duration) -> Result<Option<TorqueSample>, TransportError> {
        self.inbox.wait_latest(timeout, move |t| t.seq() >= min_seq)
    }

    /// Torques received but not handed out (superseded by a newer one, or too old for
    /// `wait_torque`).
    pub fn torques_skipped(&self) -> u64 {
        self.inbox.skipped
    }

    /// `seq` the next [`Self::publish_state`] will use.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// The service names.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// What the dead-node cleanup at creation did.
    pub fn cleanup_report(&self) -> CleanupReport {
        self.cleanup
    }
}

/// The controller's side: receives [`StateSample`]s, publishes [`TorqueSample`]s.
#[derive(Debug)]
pub struct ControllerEndpoint {
    names: ServiceNames,
    outbox: Outbox<TorqueSample>,
    inbox: Inbox<StateSample>,
    pid: u32,
    cleanup: CleanupReport,
    state_service: PubSubService<Ipc, StateSample, ()>,
    torque_service: PubSubService<Ipc, TorqueSample, ()>,
    state_event: EventService<Ipc>,
    torque_event: EventService<Ipc>,
    _node: Node<Ipc>,
}

impl ControllerEndpoint {
    /// Creates the controller's node, services and ports. Fails with
    /// [`TransportError::PrefixInUse`] when another controller runs under the same prefix.
    /// Not RT-safe.
    pub fn create(names: &ServiceNames, config: &EndpointConfig) -> Result<Self, TransportError> {
        init_iceoryx_logging(config.log_level);
        let (node, cleanup) = create_node("rbfst-controller", config)?;
        let torque_service = open_pubsub::<TorqueSample>(&node, names.torque(), "TorqueSample")?;
        let publisher = publisher_for(&torque_service, names, names.torque(), "controller")?;
        let state_service = open_pubsub::<StateSample>(&node, names.state(), "StateSample")?;
        let state_event = open_event(&node, names.state_event())?;
        let torque_event = open_event(&node, names.torque_event())?;
        let notifier = torque_event.notifier_builder().create().map_err(|e| port_err(names.torque_event(), "notifier", e))?;
        let subscriber = state_service.subscriber_builder().buffer_size(SUBSCRIBER_BUFFER).create().map_err(|e| port_err(names.state(), "subscriber", e))?;
        let listener = state_event.listener_builder().create().map_err(|e| port_err(names.state_event(), "listener", e))?;
        Ok(Self {
            names: names.clone(),
            outbox: Outbox { publisher, notifier, event: "torque" },
            inbox: Inbox { subscriber, listener, event: "state", mode: config.wait_mode, skipped: 0 },
            pid: std::process::id(),
            cleanup,
            state_service,
            torque_service,
            state_event,
            torque_event,
            _node: node,
        })
    }

    /// Handshake: waits until the plant's four ports (state publisher and notifier, torque
    /// subscriber and listener) are registered. Not RT-safe (polls with sleeps).
    pub fn wait_for_plant(&self, timeout: Duration) -> Result<(), TransportError> {
        handshake(&self.names, "plant", timeout, || {
            list_missing(&[
                (self.state_service.dynamic_config().number_of_publishers() >= 1, "state publisher"),
                (self.state_event.dynamic_config().number_of_notifiers() >= 1, "state event notifier"),
                (self.torque_service.dynamic_config().number_of_subscribers() >= 1, "torque subscriber"),
                (self.torque_event.dynamic_config().number_of_listeners() >= 1, "torque event listener"),
            ])
        })
    }

    /// True while a plant's state publisher is registered. RT-safe. A plant killed with
    /// `kill -9` stays registered until a dead-node cleanup.
    pub fn plant_connected(&self) -> bool {
        self.state_service.dynamic_config().number_of_publishers() >= 1
    }

    /// Waits at most `timeout` for a state (event listener or bounded busy poll, per
    /// [`WaitMode`]) and returns the newest one; older states still queued count in
    /// [`Self::states_skipped`]. `None` on timeout. Every sample is validated. **RT-safe.**
    pub fn wait_state(&mut self, timeout: Duration) -> Result<Option<StateSample>, TransportError> {
        self.inbox.wait_latest(timeout, |_| true)
    }

    /// Non-blocking: the newest state received, if any. **RT-safe.**
    pub fn try_recv_latest_state(&mut self) -> Result<Option<StateSample>, TransportError> {
        self.inbox.drain_latest(|_| true)
    }

    /// Publishes the torque answering the state whose header is `answers` (its `seq` becomes
    /// this sample's `seq`, its `t_ns` is echoed in `state_t_ns`), written in place into the
    /// shared-memory sample, stamped with [`monotonic_ns`], then notifies the torque event.
    /// Returns the stamp written. **RT-safe.**
    pub fn publish_torque(&mut self, answers: &SampleHeader, tau: &[f64; NJ], flags: u32, compute_ns: u64) -> Result<u64, TransportError> {
        self.publish_torque_report(answers, tau, &[0.0; NJ], 0.0, flags, compute_ns)
    }

    /// [`ControllerEndpoint::publish_torque`] with the controller's report: the sliding
    /// variable s (rad/s) and ||W||_F, which the plant uses for its tracking metrics.
    /// Real-time safe.
    pub fn publish_torque_report(&mut self, answers: &SampleHeader, tau: &[f64; NJ], s: &[f64; NJ], weight_norm: f64, flags: u32, compute_ns: u64) -> Result<u64, TransportError> {
        let seq = answers.seq;
        let pid = self.pid;
        let state_t_ns = answers.t_ns;
        let t_ns = monotonic_ns();
        // SAFETY: every field of TorqueSample is written below.
        unsafe {
            self.outbox.send_with(|p| {
                addr_of_mut!((*p).header).write(SampleHeader { layout_version: LAYOUT_VERSION, kind: KIND_TORQUE, seq, t_ns });
                addr_of_mut!((*p).tau).write(*tau);
                addr_of_mut!((*p).flags).write(flags);
                addr_of_mut!((*p).sender_pid).write(pid);
                addr_of_mut!((*p).compute_ns).write(compute_ns);
                addr_of_mut!((*p).state_t_ns).write(state_t_ns);
                addr_of_mut!((*p).s).write(*s);
                addr_of_mut!((*p).weight_norm).write(weight_norm);
            })?;
        }
        Ok(t_ns)
    }

    /// States received but not handed out (superseded by a newer one before the controller
    /// looked).
    pub fn states_skipped(&self) -> u64 {
        self.inbox.skipped
    }

    /// The service names.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// What the dead-node cleanup at creation did.
    pub fn cleanup_report(&self) -> CleanupReport {
        self.cleanup
    }
}

/// Raw access for tests and tools that need to inject a sample the endpoints would never write
/// (a foreign layout version, a wrong kind): publishes `sample` verbatim on the state service,
/// bypassing the plant endpoint. Not RT-safe; not for production code.
#[doc(hidden)]
pub fn __publish_raw_state(plant: &PlantEndpoint, sample: &StateSample) -> Result<(), TransportError> {
    let sample = *sample;
    // SAFETY: writes the whole sample.
    unsafe { plant.outbox.send_with(|p| p.write(sample)) }
}

/// Raw counterpart of [`__publish_raw_state`] for the torque service.
#[doc(hidden)]
pub fn __publish_raw_torque(controller: &ControllerEndpoint, sample: &TorqueSample) -> Result<(), TransportError> {
    let sample = *sample;
    // SAFETY: writes the whole sample.
    unsafe { controller.outbox.send_with(|p| p.write(sample)) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_under_prefix() {
        let n = ServiceNames::new("rbfst/test-1").unwrap();
        assert_eq!(n.state(), "rbfst/test-1/state");
        assert_eq!(n.torque(), "rbfst/test-1/torque");
        assert_eq!(n.state_event(), "rbfst/test-1/state/event");
        assert_eq!(n.torque_event(), "rbfst/test-1/torque/event");
    }

    #[test]
    fn bad_prefixes_are_refused_with_reason() {
        for (p, needle) in [("", "empty"), ("a b", "only ASCII"), ("/abs", "start or end"), ("x/", "start or end"), ("a//b", "empty segment"), ("ä", "only ASCII")] {
            let e = ServiceNames::new(p).unwrap_err();
            let msg = e.to_string();
            assert!(matches!(e, TransportError::InvalidPrefix { .. }), "{msg}");
            assert!(msg.contains(needle), "{p:?}: {msg}");
        }
        assert!(ServiceNames::new(&"a".repeat(MAX_PREFIX_LEN)).is_ok());
        assert!(ServiceNames::new(&"a".repeat(MAX_PREFIX_LEN + 1)).is_err());
    }

    #[test]
    fn monotonic_clock_advances() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(b >= a);
        assert!(a > 0);
    }
}
