//! The fuzz seed corpus (rtde/fuzz/corpus/decode/) is generated here.
//!
//! `RTDE_UPDATE_CORPUS=1 cargo test -p rbfst-rtde --test corpus` rewrites
//! it; otherwise the test checks that every seed exists with the expected
//! bytes and that every file in the folder passes the fuzz invariants.

mod common;

use std::path::PathBuf;

use common::*;
use rbfst_rtde::*;

fn seeds() -> Vec<(String, Vec<u8>)> {
    let mut seeds = Vec::new();
    let mut add = |name: String, bytes: Vec<u8>| seeds.push((name, bytes));
    for (i, p) in client_packets().iter().enumerate() {
        add(format!("c2s-{i:02}-{}.bin", p.kind().to_lowercase()), encode_to_vec(p).unwrap());
    }
    for (i, p) in server_packets().iter().enumerate() {
        add(format!("s2c-{i:02}-{}.bin", p.kind().to_lowercase()), encode_to_vec(p).unwrap());
    }
    let mut v1 = Vec::new();
    encode_versioned(&Packet::TextMessage(TextMessage { level: MessageLevel::Error, message: "v1 text".into(), source: String::new() }), PROTOCOL_V1, &mut v1).unwrap();
    encode_versioned(&Packet::SetupOutputs { frequency: None, variables: names(&["timestamp"]) }, PROTOCOL_V1, &mut v1).unwrap();
    add("v1-text-and-setup.bin".into(), v1);
    // Valid data packages for each fuzz recipe.
    for r in rbfst_rtde::fuzzing::recipes() {
        let values: Vec<Value> = if r.id() == 3 { all_types_recipe().1 } else { r.fields().iter().map(|(_, t)| Value::zero(*t)).collect() };
        let mut b = Vec::new();
        r.encode_package(&values, &mut b).unwrap();
        add(format!("data-recipe-{}.bin", r.id()), b);
    }
    // A whole session, both ways, and a truncated one.
    let mut s2c = Vec::new();
    for p in server_packets() {
        encode(&p, &mut s2c).unwrap();
    }
    add("s2c-stream.bin".into(), s2c.clone());
    add("s2c-stream-truncated.bin".into(), s2c[..s2c.len() - 7].to_vec());
    let mut c2s = Vec::new();
    for p in client_packets() {
        encode(&p, &mut c2s).unwrap();
    }
    add("c2s-stream.bin".into(), c2s);
    add("garbage-size-below-3.bin".into(), vec![0, 4, b'S', 1, 0, 1, b'S', 0, 4, b'S', 1]);
    seeds
}

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/decode")
}

#[test]
fn seed_corpus_is_current() {
    let dir = dir();
    let update = std::env::var_os("RTDE_UPDATE_CORPUS").is_some_and(|v| v == "1");
    if update {
        std::fs::create_dir_all(&dir).unwrap();
    }
    for (name, bytes) in seeds() {
        let path = dir.join(&name);
        if update {
            std::fs::write(&path, &bytes).unwrap();
        } else {
            let on_disk = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}; run with RTDE_UPDATE_CORPUS=1", path.display()));
            assert_eq!(on_disk, bytes, "{name} is stale; run with RTDE_UPDATE_CORPUS=1");
        }
    }
    // Everything in the folder (libFuzzer may have added files) keeps the invariants.
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_file() {
            rbfst_rtde::fuzzing::check_decode(&std::fs::read(&path).unwrap());
        }
    }
}
