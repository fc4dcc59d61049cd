//! `rbfst reproduce` on two threads writes the same bytes as on one: every table, JSON
//! report, figure (SVG and PNG) and REPORT.md. The runs and the figures are independent and
//! deterministic; the threads only change which one is computed when.

use rbfst_tools::reproduce::reproduce;
use std::collections::BTreeMap;
use std::path::Path;

fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(p.strip_prefix(dir).unwrap().display().to_string(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn two_threads_write_the_same_bytes_as_one() {
    let root = std::env::temp_dir().join(format!("rbfst-reproduce-parallel-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let (serial, parallel) = (root.join("jobs1"), root.join("jobs2"));
    reproduce(&serial, 1, true, &|_| {}).unwrap();
    reproduce(&parallel, 2, true, &|_| {}).unwrap();
    let (a, b) = (files(&serial), files(&parallel));
    assert!(a.contains_key("REPORT.md") && a.keys().any(|k| k.ends_with(".png")) && a.keys().any(|k| k.starts_with("runs")), "{:?}", a.keys());
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, bytes) in &a {
        assert!(bytes == &b[name], "{name} differs between --jobs 1 and --jobs 2");
    }
    let _ = std::fs::remove_dir_all(&root);
}
