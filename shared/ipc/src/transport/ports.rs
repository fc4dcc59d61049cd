//! The two halves of an endpoint: the [`Inbox`] (a subscriber and the listener of its event
//! service: drain to the newest sample, or wait for one by ppoll or a bounded spin) and the
//! [`Outbox`] (a publisher and its notifier: loan, write in place, send, notify).

use core::mem::MaybeUninit;
use core::time::Duration;
use std::time::Instant;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{FileDescriptorBased, ZeroCopySend};
use rbfst_wire::samples::{wait_window, SampleError, StateSample, TorqueSample};

use super::error::{PublishError, ReceiveError};
use super::{Ipc, WaitMode};

/// A sample the transport carries: `repr(C)`, `Copy`, and able to validate itself.
pub trait Checked: Copy + core::fmt::Debug + ZeroCopySend + 'static {
    /// Its type name in messages ("StateSample").
    const NAME: &'static str;
    /// Rejects a sample of another layout version or kind.
    fn check(&self) -> Result<(), SampleError>;
    /// `header.seq`.
    fn seq(&self) -> u64;
    /// `header.t_ns`.
    fn t_ns(&self) -> u64;
    /// `flags` (status bits and the sender's [`wait_window`]).
    fn flags(&self) -> u32;
    /// Clears the [`wait_window`] bits of `flags` (the transport's, not the application's).
    fn strip_wait_window(&mut self);
}

/// [`Checked`] of a sample type with a `header`, `flags` and `validate` (both samples).
macro_rules! checked {
    ($t:ty, $name:literal) => {
        impl Checked for $t {
            const NAME: &'static str = $name;
            fn check(&self) -> Result<(), SampleError> {
                self.validate()
            }
            fn seq(&self) -> u64 {
                self.header.seq
            }
            fn t_ns(&self) -> u64 {
                self.header.t_ns
            }
            fn flags(&self) -> u32 {
                self.flags
            }
            fn strip_wait_window(&mut self) {
                self.flags &= !wait_window::MASK;
            }
        }
    };
}

checked!(StateSample, "StateSample");
checked!(TorqueSample, "TorqueSample");

/// Receiving half: a subscriber plus the listener of the matching event service.
#[derive(Debug)]
pub(super) struct Inbox<T: Checked> {
    pub(super) subscriber: Subscriber<Ipc, T, ()>,
    pub(super) listener: Listener<Ipc>,
    pub(super) event: &'static str,
    pub(super) mode: WaitMode,
    /// Samples received but not handed out (older than a newer one, or not accepted).
    pub(super) skipped: u64,
    /// `(seq, flags, t_ns)` of the newest sample received, before its [`wait_window`] bits
    /// were stripped: how its sender waits for the answer.
    pub(super) peer_last: Option<(u64, u32, u64)>,
    /// [`WaitMode::WakeAhead`] waits whose spin budget ran out (they blocked on the event).
    pub(super) spin_fallbacks: u64,
}

impl<T: Checked> Inbox<T> {
    /// Drains the subscriber; returns the newest sample for which `accept` holds. Every other
    /// received sample counts as skipped. RT-safe.
    pub(super) fn drain_latest(&mut self, accept: impl Fn(&T) -> bool) -> Result<Option<T>, ReceiveError> {
        let mut latest: Option<T> = None;
        loop {
            let sample = self.subscriber.receive().map_err(|error| ReceiveError::Receive { sample: T::NAME, error })?;
            let Some(sample) = sample else { break };
            let mut value: T = *sample.payload();
            drop(sample);
            value.check()?;
            self.peer_last = Some((value.seq(), value.flags(), value.t_ns()));
            value.strip_wait_window();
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
    /// newest such sample, or `None` on timeout. RT-safe; blocks (Event), spins (BusyPoll), or
    /// spins for its budget and then blocks (WakeAhead). When the budget first runs out,
    /// `on_spin_end` runs (the wake-ahead plant's late notify); if it says it woke the peer,
    /// the wait spins one more budget for the answer before it blocks.
    ///
    /// The clock is read before each drain: the last drain before a block starts after the
    /// spin budget ended, so a sample sent without a notify while this side advertised that
    /// it spins (`wait_window`) is always found.
    pub(super) fn wait_latest(&mut self, timeout: Duration, accept: impl Fn(&T) -> bool + Copy, on_spin_end: impl FnOnce() -> Result<bool, ReceiveError>) -> Result<Option<T>, ReceiveError> {
        let start = Instant::now();
        let mut spin_end = match self.mode {
            WaitMode::WakeAhead { spin_ns } => Duration::from_nanos(spin_ns),
            _ => Duration::ZERO,
        };
        let mut on_spin_end = Some(on_spin_end);
        let mut fell_back = false;
        loop {
            let elapsed = start.elapsed();
            if let Some(v) = self.drain_latest(accept)? {
                return Ok(Some(v));
            }
            if elapsed >= timeout {
                return Ok(None);
            }
            match self.mode {
                WaitMode::Event => self.block(timeout - elapsed)?,
                WaitMode::BusyPoll => core::hint::spin_loop(),
                WaitMode::WakeAhead { .. } if elapsed < spin_end => core::hint::spin_loop(),
                WaitMode::WakeAhead { spin_ns } => {
                    if let Some(f) = on_spin_end.take() {
                        if f()? {
                            spin_end = elapsed + Duration::from_nanos(spin_ns);
                            continue;
                        }
                    }
                    if !fell_back {
                        fell_back = true;
                        self.spin_fallbacks += 1;
                    }
                    self.block(timeout - elapsed)?;
                }
            }
        }
    }

    /// Sleeps in ppoll(2) on the listener's socket until a notification arrives or `remaining`
    /// passes, then drains the notifications without blocking. RT-safe (the one blocking call).
    ///
    /// Not `Listener::timed_wait`: it blocks in recvfrom with SO_RCVTIMEO, which the kernel
    /// counts in jiffies — on this machine (HZ = 250) any timeout below 8 ms waits 8 to 12 ms,
    /// so a plant waiting 0.8 ms for a torque that does not come stalled for 8 ms (and a zero
    /// timeout blocks forever). ppoll's hrtimer keeps the microsecond.
    pub(super) fn block(&mut self, remaining: Duration) -> Result<(), ReceiveError> {
        if remaining < Duration::from_micros(1) {
            return Ok(());
        }
        // SAFETY: the descriptor lives as long as the listener.
        let fd = unsafe { self.listener.file_descriptor().native_handle() };
        let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
        let ts = libc::timespec { tv_sec: remaining.as_secs() as libc::time_t, tv_nsec: remaining.subsec_nanos() as libc::c_long };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, core::ptr::null()) };
        if r < 0 {
            if std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) {
                return Err(ReceiveError::Interrupted { event: self.event });
            }
            return Err(ReceiveError::Wait { event: self.event, error: ListenerWaitError::InternalFailure });
        }
        if r > 0 {
            // Drain the notifications; a stale one (its sample already taken) just loops.
            self.listener.try_wait(|_| {}).map_err(|error| match error {
                ListenerWaitError::InterruptSignal => ReceiveError::Interrupted { event: self.event },
                error => ReceiveError::Wait { event: self.event, error },
            })?;
        }
        Ok(())
    }
}

/// Sending half: a publisher plus the notifier of the matching event service.
#[derive(Debug)]
pub(super) struct Outbox<T: Checked> {
    pub(super) publisher: Publisher<Ipc, T, ()>,
    pub(super) notifier: Notifier<Ipc>,
    pub(super) event: &'static str,
    /// Samples sent without the notify (the peer was spinning for them).
    pub(super) notifies_skipped: u64,
    /// The last sample went without its notify (and no late one was sent since).
    pub(super) last_unnotified: bool,
    /// Late notifies ([`Outbox::notify_late`]).
    pub(super) late_notifies: u64,
}

impl<T: Checked> Outbox<T> {
    /// Loans a sample, lets `write` initialise every field in place, sends, and then notifies
    /// unless `peer_spins(now_ns)` says, at the time read after the send, that the peer still
    /// spins for it (nobody waits for the event). Deciding after the send makes a preemption
    /// between the decision and the send harmless: the sample is visible before the clock is
    /// read. RT-safe.
    ///
    /// # Safety
    /// `write` must initialise every byte-carrying field of `*T` (padding fields included).
    pub(super) unsafe fn send_with(&mut self, peer_spins: impl FnOnce(u64) -> bool, write: impl FnOnce(*mut T)) -> Result<(), PublishError> {
        let mut sample = self.publisher.loan_uninit().map_err(|error| PublishError::Loan { sample: T::NAME, error })?;
        let slot: &mut MaybeUninit<T> = sample.payload_mut();
        write(slot.as_mut_ptr());
        // SAFETY: the caller guarantees that `write` initialised every field.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(|error| PublishError::Send { sample: T::NAME, error })?;
        self.last_unnotified = peer_spins(super::monotonic_ns());
        if self.last_unnotified {
            self.notifies_skipped += 1;
            return Ok(());
        }
        self.notifier.notify().map_err(|error| PublishError::Notify { event: self.event, error })?;
        Ok(())
    }

    /// Notifies the last sample after all, if it went without its notify: the peer that said
    /// it would spin for it has not answered in time (a late timer), and may be asleep.
    /// Returns whether it notified. RT-safe.
    pub(super) fn notify_late(&mut self) -> Result<bool, ReceiveError> {
        if !self.last_unnotified {
            return Ok(false);
        }
        self.last_unnotified = false;
        self.late_notifies += 1;
        self.notifier.notify().map(|_| true).map_err(|error| ReceiveError::LateNotify { event: self.event, error })
    }
}
