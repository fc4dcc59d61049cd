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
    serde_json::from_str(&std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

/// The tracking keys of SPEC §6 shared by `rbfst run` and `rbfst sim`.
pub const TRACKING_KEYS: [&str; 6] = ["controller", "joints", "weight_norm_max", "weight_norm_final", "ee_final_error_m", "ee_max_error_m"];
