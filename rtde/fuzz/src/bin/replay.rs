//! Stable-toolchain stand-in for `cargo fuzz run decode`: replays every file
//! of the corpus folders given, then N mutated inputs derived from them
//! with a fixed-seed PRNG, through the same check as the libFuzzer target.
//!
//! usage: replay [--target rtde|link] [--iterations N] [--seed S] [--max-len L] [DIR_OR_FILE ...]
//! (default: target rtde with corpus/decode next to this crate, link with corpus/link;
//! 200000 iterations, seed 1)
//!
//! A panicking input is written to artifacts/decode/crash-<hash> and the
//! process exits non-zero, like libFuzzer.

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::panic;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// xorshift64*: deterministic, no dependencies.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

const INTERESTING: &[u8] = &[0, 1, 2, 3, 4, 0x7f, 0x80, 0xfe, 0xff, b'V', b'v', b'M', b'U', b'O', b'I', b'S', b'P', b','];

fn mutate(rng: &mut Rng, seeds: &[Vec<u8>], max_len: usize) -> Vec<u8> {
    let mut d = if seeds.is_empty() { Vec::new() } else { seeds[rng.below(seeds.len())].clone() };
    for _ in 0..=rng.below(4) {
        match rng.below(9) {
            0 if !d.is_empty() => {
                let i = rng.below(d.len());
                d[i] ^= 1 << rng.below(8);
            }
            1 if !d.is_empty() => {
                let i = rng.below(d.len());
                d[i] = INTERESTING[rng.below(INTERESTING.len())];
            }
            2 => {
                let i = rng.below(d.len() + 1);
                d.insert(i, rng.next() as u8);
            }
            3 if !d.is_empty() => {
                let i = rng.below(d.len());
                d.remove(i);
            }
            4 => d.truncate(rng.below(d.len() + 1)),
            5 if d.len() >= 2 => {
                // Rewrite a size field with a nearby or extreme value.
                let i = rng.below(d.len() - 1);
                let v: u16 = match rng.below(4) {
                    0 => rng.below(4) as u16,
                    1 => u16::MAX,
                    _ => u16::from_be_bytes([d[i], d[i + 1]]).wrapping_add(rng.below(9) as u16).wrapping_sub(4),
                };
                d[i..i + 2].copy_from_slice(&v.to_be_bytes());
            }
            6 if !seeds.is_empty() => {
                // Splice another seed in.
                let other = &seeds[rng.below(seeds.len())];
                let i = rng.below(d.len() + 1);
                let a = rng.below(other.len() + 1);
                let b = a + rng.below(other.len() - a + 1);
                d.splice(i..i, other[a..b].iter().copied());
            }
            7 => {
                let n = rng.below(16);
                d.extend((0..n).map(|_| rng.next() as u8));
            }
            _ => {
                if d.len() >= 2 {
                    let (i, j) = (rng.below(d.len()), rng.below(d.len()));
                    d.swap(i, j);
                }
            }
        }
    }
    d.truncate(max_len);
    d
}

fn collect(path: &Path, out: &mut Vec<Vec<u8>>) {
    if path.is_dir() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).filter_map(|e| e.ok().map(|e| e.path())).collect();
        entries.sort();
        for p in entries {
            collect(&p, out);
        }
    } else if path.is_file() {
        out.push(std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())));
    }
}

fn run(link: bool, data: &[u8]) -> bool {
    panic::catch_unwind(|| if link { rbfst_rtde_fuzz::check_link_decode(data) } else { rbfst_rtde::fuzzing::check_decode(data) }).is_ok()
}

fn save_crash(data: &[u8]) -> PathBuf {
    let mut h = DefaultHasher::new();
    data.hash(&mut h);
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("artifacts/decode");
    std::fs::create_dir_all(&dir).expect("create artifacts dir");
    let p = dir.join(format!("crash-{:016x}", h.finish()));
    std::fs::write(&p, data).expect("write crash file");
    p
}

fn main() {
    let mut iterations: u64 = 200_000;
    let mut seed: u64 = 1;
    let mut max_len: usize = 4096;
    let mut paths = Vec::new();
    let mut link = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = |name: &str| -> u64 { args.next().and_then(|v| v.parse().ok()).unwrap_or_else(|| panic!("{name} needs a number")) };
        match a.as_str() {
            "--target" => match args.next().as_deref() {
                Some("rtde") => link = false,
                Some("link") => link = true,
                other => panic!("--target {other:?}: accepted rtde, link"),
            },
            "--iterations" => iterations = val("--iterations"),
            "--seed" => seed = val("--seed").max(1),
            "--max-len" => max_len = val("--max-len") as usize,
            "-h" | "--help" => {
                eprintln!("usage: replay [--target rtde|link] [--iterations N] [--seed S] [--max-len L] [DIR_OR_FILE ...]");
                return;
            }
            _ => paths.push(PathBuf::from(a)),
        }
    }
    if paths.is_empty() {
        paths.push(Path::new(env!("CARGO_MANIFEST_DIR")).join(if link { "corpus/link" } else { "corpus/decode" }));
    }
    let mut seeds = Vec::new();
    for p in &paths {
        collect(p, &mut seeds);
    }
    // Quiet panics: we report them ourselves.
    panic::set_hook(Box::new(|_| {}));
    let started = Instant::now();
    let mut crashes = 0u64;
    for s in &seeds {
        if !run(link, s) {
            crashes += 1;
            eprintln!("seed input panics: saved {}", save_crash(s).display());
        }
    }
    let mut rng = Rng(seed);
    for _ in 0..iterations {
        let d = mutate(&mut rng, &seeds, max_len);
        if !run(link, &d) {
            crashes += 1;
            eprintln!("mutated input panics: saved {}", save_crash(&d).display());
            if crashes >= 10 {
                break;
            }
        }
    }
    let _ = panic::take_hook();
    println!("replay: {} seed file(s), {} mutated input(s), seed {}, {:.1} s, {} crash(es)", seeds.len(), iterations, seed, started.elapsed().as_secs_f64(), crashes);
    if crashes > 0 {
        eprintln!("reproduce with: call rbfst_rtde::fuzzing::check_decode (rtde) or rbfst_rtde_fuzz::check_link_decode (link) on the saved file");
        std::process::exit(1);
    }
}
