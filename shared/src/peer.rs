//! Liveness of the peer process, for telling a dead peer from a late one.
//!
//! Every sample carries its sender's process id (`sender_pid`). The real-time loop hands that
//! pid to a [`PeerWatch`] (one atomic store when it changes); a non-real-time thread opens a
//! pidfd for it (`pidfd_open(2)`, Linux >= 5.3) and blocks in `poll(2)` on it, which returns
//! the moment the process exits — also a `kill -9`, also while its parent has not reaped it
//! yet (a zombie's pidfd is readable). The loop then reads one atomic: [`PeerWatch::is_dead`].
//! Nothing here allocates, locks or blocks on the real-time side.
//!
//! Where `pidfd_open` is not available the thread falls back to `kill(pid, 0)` every
//! [`POLL_INTERVAL`], which cannot see a zombie (its parent must reap it first).

use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// How often the watch thread looks for a new pid to watch (and, without pidfd, polls).
pub const POLL_INTERVAL: Duration = Duration::from_millis(2);

/// Shared between the real-time loop (writes the pid to watch, reads the verdict) and the
/// watch thread (holds the pidfd).
#[derive(Debug, Default)]
pub struct PeerWatch {
    wanted: AtomicU32,
    dead: AtomicU32,
    stop: AtomicBool,
}

impl PeerWatch {
    /// Starts the watch thread (named `name`). Not real-time safe: call before the loop, and
    /// before the process asks for SCHED_FIFO (the thread should stay SCHED_OTHER).
    pub fn spawn(name: &str) -> std::io::Result<(Arc<PeerWatch>, JoinHandle<()>)> {
        let w = Arc::new(PeerWatch::default());
        let w2 = w.clone();
        let h = std::thread::Builder::new().name(name.into()).spawn(move || w2.run())?;
        Ok((w, h))
    }

    /// Watch process `pid` from now on (0: nothing). **RT-safe**: one atomic load, at most
    /// one store.
    #[inline]
    pub fn watch(&self, pid: u32) {
        if self.wanted.load(Ordering::Relaxed) != pid {
            self.wanted.store(pid, Ordering::Release);
        }
    }

    /// True once process `pid` (non-zero) has been seen to exit. **RT-safe**: one atomic load.
    #[inline]
    pub fn is_dead(&self, pid: u32) -> bool {
        pid != 0 && self.dead.load(Ordering::Acquire) == pid
    }

    /// Ends the watch thread (it notices within [`POLL_INTERVAL`]).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Release);
    }

    fn run(&self) {
        let mut current = 0u32;
        let mut fd: i32 = -1;
        let mut pidfd_works = true;
        while !self.stop.load(Ordering::Acquire) {
            let want = self.wanted.load(Ordering::Acquire);
            if want != current {
                if fd >= 0 {
                    // SAFETY: our own descriptor.
                    unsafe { libc::close(fd) };
                    fd = -1;
                }
                current = want;
                if want != 0 && pidfd_works {
                    // SAFETY: plain syscall; returns a new descriptor or -1.
                    let r = unsafe { libc::syscall(libc::SYS_pidfd_open, want as libc::pid_t, 0) };
                    if r >= 0 {
                        fd = r as i32;
                    } else {
                        match std::io::Error::last_os_error().raw_os_error() {
                            Some(libc::ESRCH) => self.dead.store(want, Ordering::Release),
                            _ => pidfd_works = false,
                        }
                    }
                }
            }
            if fd >= 0 {
                let mut p = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
                // SAFETY: one valid pollfd.
                let r = unsafe { libc::poll(&mut p, 1, POLL_INTERVAL.as_millis() as i32) };
                if r > 0 && p.revents & (libc::POLLIN | libc::POLLHUP | libc::POLLERR) != 0 {
                    self.dead.store(current, Ordering::Release);
                    // SAFETY: our own descriptor.
                    unsafe { libc::close(fd) };
                    fd = -1;
                }
            } else {
                if current != 0 && !pidfd_works && self.dead.load(Ordering::Acquire) != current {
                    // SAFETY: signal 0 only checks for existence.
                    let r = unsafe { libc::kill(current as libc::pid_t, 0) };
                    if r != 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH) {
                        self.dead.store(current, Ordering::Release);
                    }
                }
                std::thread::sleep(POLL_INTERVAL);
            }
        }
        if fd >= 0 {
            // SAFETY: our own descriptor.
            unsafe { libc::close(fd) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    fn wait_for(mut f: impl FnMut() -> bool, limit: Duration) -> bool {
        let t0 = Instant::now();
        while t0.elapsed() < limit {
            if f() {
                return true;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        f()
    }

    #[test]
    fn sees_a_killed_child_before_it_is_reaped() {
        let (w, h) = PeerWatch::spawn("peer-test").unwrap();
        let mut child = std::process::Command::new("sleep").arg("30").spawn().unwrap();
        let pid = child.id();
        w.watch(pid);
        std::thread::sleep(Duration::from_millis(20));
        assert!(!w.is_dead(pid), "alive child reported dead");
        // SAFETY: our own child.
        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        // Not reaped yet: a zombie. The pidfd is readable all the same.
        assert!(wait_for(|| w.is_dead(pid), Duration::from_secs(2)), "kill -9 not seen");
        child.wait().unwrap();
        assert!(!w.is_dead(0));
        // A new pid is watched afresh.
        let mut c2 = std::process::Command::new("sleep").arg("30").spawn().unwrap();
        w.watch(c2.id());
        std::thread::sleep(Duration::from_millis(20));
        assert!(!w.is_dead(c2.id()));
        c2.kill().unwrap();
        c2.wait().unwrap();
        assert!(wait_for(|| w.is_dead(c2.id()), Duration::from_secs(2)));
        w.stop();
        h.join().unwrap();
    }
}
