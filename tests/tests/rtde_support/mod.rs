//! Helpers of the RTDE end-to-end tests (tests/tests/rtde_*.rs): the binaries beside the test
//! executable, children that are stopped when dropped, logs in files, loopback addresses.

// Each rtde_* test binary includes this module and uses a different part of it.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The binaries beside the test executable and JSON files, as every end-to-end test reads them.
pub use rbfst_tests::{bin, json};

/// A fresh directory for one test's files.
pub fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rbfst-rtde-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A fresh iceoryx2 prefix (includes the pid).
pub fn prefix(tag: &str) -> String {
    format!("rtde_{tag}_{}", std::process::id())
}

/// A port that was free on `ip` a moment ago.
pub fn free_port(ip: &str) -> u16 {
    std::net::TcpListener::bind((ip, 0)).unwrap().local_addr().unwrap().port()
}

/// A child process with its stderr in a file; SIGTERM (then SIGKILL) when dropped.
pub struct Proc {
    pub name: String,
    pub child: Child,
    pub log: PathBuf,
}

impl Proc {
    /// Starts `cmd` with stderr to `dir/NAME.log` (stdout too unless `piped_stdout`).
    pub fn spawn(name: &str, cmd: &mut Command, dir: &Path, piped_stdout: bool) -> Proc {
        let log = dir.join(format!("{name}.log"));
        let f = std::fs::File::create(&log).unwrap();
        cmd.stdin(Stdio::null()).stderr(f.try_clone().unwrap());
        if piped_stdout {
            cmd.stdout(Stdio::piped());
        } else {
            cmd.stdout(f);
        }
        let child = cmd.spawn().unwrap_or_else(|e| panic!("starting {name} ({cmd:?}): {e}"));
        Proc { name: name.into(), child, log }
    }

    /// The log so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits until the process exits (None after `timeout`).
    pub fn wait_for(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let t0 = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return Some(s);
            }
            if t0.elapsed() >= timeout {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGTERM, wait up to `timeout`, SIGKILL. Returns the exit status.
    pub fn terminate(&mut self, timeout: Duration) -> Option<ExitStatus> {
        if let Ok(Some(s)) = self.child.try_wait() {
            return Some(s);
        }
        // SAFETY: kill(2) on our own child.
        unsafe {
            libc_kill(self.child.id() as i32, 15);
        }
        match self.wait_for(timeout) {
            Some(s) => Some(s),
            None => {
                let _ = self.child.kill();
                self.child.wait().ok()
            }
        }
    }

    /// Reads stdout lines until one contains `needle` (panics after `timeout`).
    pub fn wait_stdout_line(&mut self, needle: &str, timeout: Duration) -> String {
        let out = self.child.stdout.take().expect("stdout piped");
        let (tx, rx) = std::sync::mpsc::channel();
        // Reads to the end (the child must not get EPIPE), handing the lines over.
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let t0 = Instant::now();
        loop {
            let left = timeout.saturating_sub(t0.elapsed());
            match rx.recv_timeout(left) {
                Ok(l) if l.contains(needle) => return l,
                Ok(_) => {}
                Err(_) => panic!("{}: no stdout line with {needle:?} within {timeout:?}\nlog:\n{}", self.name, self.log_text()),
            }
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.terminate(Duration::from_secs(3));
    }
}

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

/// Waits until something accepts TCP connections on `addr`.
pub fn wait_listening(addr: &str, timeout: Duration) {
    let t0 = Instant::now();
    let sa: std::net::SocketAddr = addr.parse().unwrap();
    while t0.elapsed() < timeout {
        if std::net::TcpStream::connect_timeout(&sa, Duration::from_millis(200)).is_ok() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("nothing listens on {addr} after {timeout:?}");
}

/// The plant's `--rtde` trace: tick -> (timestamp, q, qd) as written (shortest round-trip floats).
pub fn read_trace(p: &Path) -> std::collections::BTreeMap<u64, (f64, [f64; 6], [f64; 6])> {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut m = std::collections::BTreeMap::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let x = |i: usize| -> f64 { f[i].parse().unwrap_or_else(|_| panic!("trace field {i} '{}' in {line}", f[i])) };
        let tick: u64 = f[0].parse().unwrap();
        m.insert(tick, (x(1), std::array::from_fn(|j| x(3 + j)), std::array::from_fn(|j| x(9 + j))));
    }
    m
}

/// The trajectory's start pose q0 = [0, -pi/2, 0, -pi/2, 0, 0].
pub const Q0: [f64; 6] = [0.0, -std::f64::consts::FRAC_PI_2, 0.0, -std::f64::consts::FRAC_PI_2, 0.0, 0.0];

/// Waits until `needle` appears in `p`'s log; panics with the log after `timeout`.
pub fn wait_log(p: &Proc, needle: &str, timeout: Duration) {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if p.log_text().contains(needle) {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("{}: no {needle:?} in its log within {timeout:?}:\n{}", p.name, p.log_text());
}
