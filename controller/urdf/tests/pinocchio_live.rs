//! The committed Pinocchio references (data/pinocchio/*.json) are what Pinocchio says today:
//! reruns data/pinocchio/make_reference.py into a temporary folder and compares every number
//! (1e-12, relative with that floor) and every URDF's SHA-256. Without Pinocchio the test is
//! skipped on a developer's machine and fails in CI (`CI=true`; `.ci/run` installs `pin`).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data")
}

fn pinocchio_present() -> bool {
    let ok = Command::new("python3").args(["-c", "import pinocchio"]).status().is_ok_and(|s| s.success());
    if !ok && std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("CI=true and python3 cannot import pinocchio: `python3 -m pip install pin` (.ci/run does) before the tests");
    }
    ok
}

/// Walks two JSON trees together; numbers within 1e-12 (relative, floor 1e-12), the rest equal
/// except the version strings.
fn same(path: &str, a: &Value, b: &Value) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!((x - y).abs() <= (1e-12 * y.abs()).max(1e-12), "{path}: committed {y:e}, Pinocchio now {x:e}");
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{path}: length");
            for (k, (u, v)) in x.iter().zip(y).enumerate() {
                same(&format!("{path}[{k}]"), u, v);
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(x.keys().collect::<Vec<_>>(), y.keys().collect::<Vec<_>>(), "{path}: keys");
            for (k, u) in x {
                if !k.ends_with("_version") {
                    same(&format!("{path}.{k}"), u, &y[k]);
                }
            }
        }
        _ => assert_eq!(a, b, "{path}"),
    }
}

#[test]
fn committed_references_are_what_pinocchio_computes_now() {
    if !pinocchio_present() {
        eprintln!("SKIPPED: python3 cannot import pinocchio (`python3 -m pip install pin`)");
        return;
    }
    let out = std::env::temp_dir().join(format!("rbfst_pinocchio_{}", std::process::id()));
    let status = Command::new("python3").arg(data().join("pinocchio/make_reference.py")).arg("--out").arg(&out).status().unwrap();
    assert!(status.success(), "make_reference.py failed: {status}");
    let mut n = 0;
    for entry in std::fs::read_dir(data().join("pinocchio")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "json") {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            let committed: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            let fresh: Value = serde_json::from_str(&std::fs::read_to_string(out.join(&name)).unwrap_or_else(|_| panic!("the script did not write {name}"))).unwrap();
            same(&name, &fresh, &committed);
            n += 1;
        }
    }
    std::fs::remove_dir_all(&out).ok();
    assert_eq!(n, 8, "references checked");
}
