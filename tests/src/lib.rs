//! Helpers for the end-to-end tests (tests/tests/*.rs): they start the real binaries that
//! cargo built beside the test executable (target/<profile>/plant, controller, rbfst).

use std::path::PathBuf;
use std::process::{Command, Output};

/// `target/<profile>/NAME` (the test runs from `target/<profile>/deps/`).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    let dir = exe.parent().and_then(|d| d.parent()).expect("target dir");
    let p = dir.join(name);
    assert!(p.is_file(), "{} not built: run the tests with `cargo test --workspace` (it builds every binary)", p.display());
    p
}

/// A fresh iceoryx2 prefix for one test.
pub fn prefix(tag: &str) -> String {
    format!("e2e_{tag}_{}", std::process::id())
}

/// A fresh temporary file path.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rbfst-e2e-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Runs a command, returns its output; prints stderr on failure.
pub fn run(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("spawn");
    if !out.status.success() {
        eprintln!("{:?} failed: {}\n{}", cmd, out.status, String::from_utf8_lossy(&out.stderr));
    }
    out
}

/// Reads a JSON file.
pub fn json(p: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The tracking keys of SPEC §6 shared by `rbfst run` and `rbfst sim`.
pub const TRACKING_KEYS: [&str; 6] = ["controller", "joints", "weight_norm_max", "weight_norm_final", "ee_final_error_m", "ee_max_error_m"];

/// A child process whose stderr is read line by line on a thread (and kept).
pub struct Logged {
    /// The process.
    pub child: std::process::Child,
    rx: std::sync::mpsc::Receiver<String>,
    reader: Option<std::thread::JoinHandle<String>>,
}

impl Logged {
    /// Spawns `cmd` with stderr piped (stdout discarded unless the caller set it).
    pub fn spawn(cmd: &mut Command) -> Self {
        let mut child = cmd.stderr(std::process::Stdio::piped()).stdin(std::process::Stdio::null()).spawn().expect("spawn");
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel::<String>();
        let reader = std::thread::spawn(move || {
            use std::io::BufRead;
            let mut all = String::new();
            for line in std::io::BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = tx.send(line.clone());
                all.push_str(&line);
                all.push('\n');
            }
            all
        });
        Logged { child, rx, reader: Some(reader) }
    }

    /// The first line (from now on) for which `f` is true, within `timeout`.
    pub fn wait_line(&self, timeout: std::time::Duration, mut f: impl FnMut(&str) -> bool) -> Option<String> {
        let end = std::time::Instant::now() + timeout;
        loop {
            let left = end.saturating_duration_since(std::time::Instant::now());
            match self.rx.recv_timeout(left) {
                Ok(l) if f(&l) => return Some(l),
                Ok(_) => {}
                Err(_) => return None,
            }
        }
    }

    /// Waits for the process to end; returns its status and its whole stderr.
    pub fn finish(mut self) -> (std::process::ExitStatus, String) {
        let status = self.child.wait().expect("wait");
        let all = self.reader.take().unwrap().join().unwrap();
        (status, all)
    }
}

/// Sends SIGKILL to `pid`.
pub fn kill9(pid: u32) {
    let st = Command::new("kill").args(["-9", &pid.to_string()]).status().expect("kill");
    assert!(st.success(), "kill -9 {pid}");
}

/// Reads the plant's CSV trace: header names → column, and the rows.
pub fn read_trace(p: &std::path::Path) -> (std::collections::HashMap<String, usize>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut lines = text.lines();
    let header: std::collections::HashMap<String, usize> = lines.next().unwrap().split(',').enumerate().map(|(i, h)| (h.to_string(), i)).collect();
    let rows = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
    (header, rows)
}
