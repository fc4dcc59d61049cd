//! Liveness of the peer process, for telling a dead peer from a late one.
//!
//! Every sample carries its sender's process id (`sender_pid`). The real-time loop hands that
//! pid to a [`PeerWatch`] (an atomic store, and one `write(2)` to an eventfd when it changes:
//! at the first sample and after a restart); a helper thread opens a pidfd for it
//! (`pidfd_open(2)`, Linux >= 5.3) and sleeps in `poll(2)` on it, which returns the moment the
//! process has exited — also after a `kill -9`, also while its parent has not reaped it yet (a
//! zombie's pidfd is readable). The loop then reads one atomic: [`PeerWatch::is_dead`].
//! Nothing here allocates or locks on the real-time side.
//!
//! The helper thread sleeps until something happens, so it may run under SCHED_FIFO above the
//! loop (`spawn(.., Some(priority))`): on a loaded machine a SCHED_OTHER thread could wake
//! milliseconds late. Where `pidfd_open` is not available it falls back to `kill(pid, 0)`
//! every [`POLL_INTERVAL`], which cannot see a zombie (its parent must reap it first).

use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// Poll interval of the fallback without pidfd.
pub const POLL_INTERVAL: Duration = Duration::from_millis(2);

/// Shared between the real-time loop (writes the pid to watch, reads the verdict) and the
/// watch thread (holds the pidfd).
#[derive(Debug)]
pub struct PeerWatch {
    wanted: AtomicU32,
    dead: AtomicU32,
    stop: AtomicBool,
    suspected: AtomicBool,
    /// eventfd that wakes the watch thread (new pid, stop).
    efd: i32,
}

impl Drop for PeerWatch {
    fn drop(&mut self) {
        if self.efd >= 0 {
            // SAFETY: our own descriptor, closed once.
            unsafe { libc::close(self.efd) };
        }
    }
}

impl PeerWatch {
    /// Starts the watch thread (named `name`; under SCHED_FIFO `fifo` if given and granted).
    /// Not real-time safe: call before the loop.
    pub fn spawn(name: &str, fifo: Option<i32>) -> std::io::Result<(Arc<PeerWatch>, JoinHandle<()>)> {
        // SAFETY: plain syscall.
        let efd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if efd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        let w = Arc::new(PeerWatch { wanted: AtomicU32::new(0), dead: AtomicU32::new(0), stop: AtomicBool::new(false), suspected: AtomicBool::new(false), efd });
        let w2 = w.clone();
        let h = std::thread::Builder::new().name(name.into()).stack_size(64 * 1024).spawn(move || {
            if let Some(p) = fifo {
                crate::rt::set_thread_fifo(p);
            }
            w2.run()
        })?;
        Ok((w, h))
    }

    fn kick(&self) {
        let one: u64 = 1;
        // SAFETY: writes 8 bytes from a local to our eventfd (non-blocking).
        unsafe { libc::write(self.efd, (&one as *const u64).cast(), 8) };
    }

    /// Watch process `pid` from now on (0: nothing). **RT-safe**: one atomic load; when the
    /// pid changes, a store and one non-blocking `write(2)` to an eventfd.
    #[inline]
    pub fn watch(&self, pid: u32) {
        if self.wanted.load(Ordering::Relaxed) != pid {
            self.wanted.store(pid, Ordering::Release);
            self.kick();
        }
    }

    /// The loop suspects the peer (an answer is missing): the watch thread looks at the peer's
    /// `/proc/<pid>/stat` at once; a process that is exiting (PF_EXITING: set the moment a
    /// `kill -9` is acted upon, before the milliseconds of teardown that end in the pidfd's
    /// readiness), a zombie or a vanished one counts as dead. **RT-safe**: one non-blocking
    /// `write(2)` to an eventfd.
    #[inline]
    pub fn suspect(&self) {
        self.suspected.store(true, Ordering::Release);
        self.kick();
    }

    /// True once process `pid` (non-zero) has been seen to exit. **RT-safe**: one atomic load.
    #[inline]
    pub fn is_dead(&self, pid: u32) -> bool {
        pid != 0 && self.dead.load(Ordering::Acquire) == pid
    }

    /// Ends the watch thread.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Release);
        self.kick();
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
            let mut p = [libc::pollfd { fd: self.efd, events: libc::POLLIN, revents: 0 }, libc::pollfd { fd, events: libc::POLLIN, revents: 0 }];
            let timeout_ms = if pidfd_works { 1000 } else { POLL_INTERVAL.as_millis() as i32 };
            // SAFETY: two valid pollfds (a negative fd is ignored by poll).
            let r = unsafe { libc::poll(p.as_mut_ptr(), 2, timeout_ms) };
            if r > 0 && p[0].revents & libc::POLLIN != 0 {
                let mut v: u64 = 0;
                // SAFETY: reads 8 bytes into a local (non-blocking eventfd).
                unsafe { libc::read(self.efd, (&mut v as *mut u64).cast(), 8) };
            }
            if r > 0 && fd >= 0 && p[1].revents & (libc::POLLIN | libc::POLLHUP | libc::POLLERR) != 0 {
                self.dead.store(current, Ordering::Release);
                // SAFETY: our own descriptor.
                unsafe { libc::close(fd) };
                fd = -1;
            }
            if self.suspected.swap(false, Ordering::AcqRel) && current != 0 && self.dead.load(Ordering::Acquire) != current && exiting(current) {
                self.dead.store(current, Ordering::Release);
            }
            if !pidfd_works && current != 0 && self.dead.load(Ordering::Acquire) != current {
                // SAFETY: signal 0 only checks for existence.
                let r = unsafe { libc::kill(current as libc::pid_t, 0) };
                if r != 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH) {
                    self.dead.store(current, Ordering::Release);
                }
            }
        }
        if fd >= 0 {
            // SAFETY: our own descriptor.
            unsafe { libc::close(fd) };
        }
    }
}

/// Linux's task flag "getting shut down" (include/linux/sched.h).
const PF_EXITING: u64 = 0x0000_0004;

/// True when `/proc/<pid>/stat` says the process is exiting (PF_EXITING), a zombie or dead, or
/// is gone. Not RT-safe (reads a file; the watch thread's job).
fn exiting(pid: u32) -> bool {
    let text = match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(t) => t,
        Err(_) => return true,
    };
    // "pid (comm) S ppid pgrp session tty_nr tpgid flags ...": comm may hold spaces.
    let Some(rest) = text.rfind(')').map(|i| &text[i + 1..]) else { return false };
    let mut f = rest.split_ascii_whitespace();
    let state = f.next().unwrap_or("");
    let flags: u64 = f.nth(5).and_then(|x| x.parse().ok()).unwrap_or(0);
    matches!(state, "Z" | "X" | "x") || flags & PF_EXITING != 0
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
    fn proc_stat_tells_exiting_from_alive() {
        let mut child = std::process::Command::new("sleep").arg("30").spawn().unwrap();
        assert!(!exiting(child.id()));
        assert!(!exiting(std::process::id()));
        child.kill().unwrap();
        std::thread::sleep(Duration::from_millis(50));
        assert!(exiting(child.id()), "a zombie counts as dead");
        child.wait().unwrap();
        assert!(exiting(child.id()), "a vanished process counts as dead");
    }

    #[test]
    fn sees_a_killed_child_before_it_is_reaped() {
        let (w, h) = PeerWatch::spawn("peer-test", None).unwrap();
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
