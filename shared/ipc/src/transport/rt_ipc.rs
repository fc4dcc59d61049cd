//! An allocation-free twin of `iceoryx2::service::ipc::Service` ([`RtIpc`]) and the
//! single-threaded, pool-recycled reference count it uses ([`PoolRc`]).
//!
//! iceoryx2 0.10 wraps every loaned sample's bookkeeping in `Service::ArcThreadSafetyPolicy`,
//! which for `ipc::Service` is an `Rc`: `Publisher::loan_uninit` (and so `send_copy`, `loan`)
//! does one heap allocation per sample (upstream issue "Introduce `Rc` with custom allocator",
//! eclipse-iceoryx/iceoryx2#101). [`RtIpc`] is `ipc::Service` with every concept identical
//! (same shared memory, sockets, naming: it interoperates with `ipc::Service` processes) except
//! that policy, which is [`PoolRc`]: a single-threaded reference count whose memory blocks are
//! recycled through a small per-thread, fixed-capacity free list instead of going back to the
//! allocator. After the first loan, loans reuse the block freed by the previous sample: no
//! allocation on the hot path (proven by `tests/transport_noalloc.rs`).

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
