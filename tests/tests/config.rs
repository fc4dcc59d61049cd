//! One TOML file for every parameter (issue 6, point 6): each class of bad value is refused at
//! start by `rbfst run`, `plant` and `controller`, with a message naming the key and the
//! value and a non-zero exit; a good file reaches both processes.

use rbfst_tests::{bin, json, prefix, run, tmp, TRACKING_KEYS};
use std::path::PathBuf;
use std::process::Command;

fn write(name: &str, text: &str) -> PathBuf {
    let p = tmp(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// (file name, TOML, what the message must say)
const BAD: [(&str, &str, &[&str]); 6] = [
    ("negative_gain.toml", "[controller]\nlambda = [30.0, -1.0, 30.0, 25.0, 25.0, 40.0]\n", &["controller.lambda[1] = -1", "must be positive"]),
    ("nan_gain.toml", "[controller]\nalpha = [10.0, 10.0, nan, 25.0, 25.0, 80.0]\n", &["controller.alpha[2] = NaN", "must be positive"]),
    ("wrong_length.toml", "[controller]\nbeta = [20.0, 20.0]\n", &["controller.beta = [20, 20]", "expected 6 values, got 2"]),
    ("unknown_key.toml", "[controller]\nlamda = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n", &["unknown field `lamda`"]),
    ("period_zero.toml", "[loop]\nperiod_ns = 0\n", &["loop.period_ns = 0", "must be positive"]),
    ("other_n.toml", "[controller]\nrbf_nodes = 64\n", &["controller.rbf_nodes = 64", "supports N = 120 only"]),
];

#[test]
fn each_class_of_bad_value_is_refused_at_start_naming_key_and_value() {
    for (name, text, needles) in BAD {
        let f = write(name, text);
        let p = prefix("badcfg");
        for (what, cmd) in [
            ("rbfst run", Command::new(bin("rbfst")).args(["run", "--lockstep", "--no-rt", "--prefix", &p, "--config"]).arg(&f)),
            ("plant", Command::new(bin("plant")).args(["--no-rt", "--prefix", &p, "--config"]).arg(&f)),
            ("controller", Command::new(bin("controller")).args(["--no-rt", "--prefix", &p, "--config"]).arg(&f)),
        ] {
            let o = cmd.output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{what} --config {name}: exit code\n{err}");
            assert!(err.contains(&f.display().to_string()), "{what}: the message names the file:\n{err}");
            for n in needles {
                assert!(err.contains(n), "{what} --config {name}: '{n}' missing in:\n{err}");
            }
            assert!(!err.contains("rbfst run: prefix"), "{what}: refused before starting any process:\n{err}");
        }
    }
}

/// The checked-in default runs, and a file's values reach both processes: a lockstep run
/// with W_max and the disturbance from the file equals `rbfst sim` with the same values as
/// flags, bit for bit; the prefix comes from the file too.
#[test]
fn a_config_file_reaches_both_processes() {
    let default = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/default.toml");
    let o = run(Command::new(bin("rbfst")).args(["run", "--lockstep", "--no-rt", "--duration", "0.3", "--prefix", &prefix("cfgdefault"), "--config"]).arg(&default));
    assert!(o.status.success(), "config/default.toml runs");
    let p = prefix("cfgvalues");
    let f = write("values.toml", &format!("prefix = \"{p}\"\n[controller]\nw_max = 0.005\n[plant]\ndisturbance_amplitude_nm = 1.0\n"));
    let (rs, ss) = (tmp("cfg_run.json"), tmp("cfg_sim.json"));
    let o = run(Command::new(bin("rbfst")).args(["run", "--lockstep", "--no-rt", "--summary"]).arg(&rs).arg("--config").arg(&f));
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains(&format!("prefix {p},")), "the prefix comes from the file");
    let o = run(Command::new(bin("rbfst")).args(["sim", "--w-max", "0.005", "--disturbance", "1.0", "--json"]).arg(&ss));
    assert!(o.status.success());
    let (r, s) = (json(&rs), json(&ss));
    for k in TRACKING_KEYS {
        assert_eq!(r[k], s[k], "'{k}': run with the file vs sim with the flags");
    }
    assert!(r["weight_norm_max"].as_f64().unwrap() <= 0.005, "W_max from the file binds");
    // A flag given on the command line overrides the file.
    let o = run(Command::new(bin("rbfst"))
        .args(["run", "--lockstep", "--no-rt", "--duration", "0.2", "--prefix", &prefix("cfgflag"), "--controller", "smc", "--summary"])
        .arg(&rs)
        .arg("--config")
        .arg(&f));
    assert!(o.status.success());
    assert_eq!(json(&rs)["controller"], "smc");
}

/// Hostile values on the command line (issue 23, classes 1, 2 and 9): each binary refuses them
/// before anything starts, with exit code 2 and a message naming the flag, the value and the
/// accepted range; none panics. The same values in a file are refused by the same check
/// (`shared/scenario/src/config.rs`, `every_field_is_checked_once_for_file_and_command_line`).
#[test]
fn hostile_flags_are_refused_by_name_by_every_binary() {
    let cases: [(&str, &str, &str); 8] = [
        ("--handshake-timeout", "-1", "must be a number of seconds in (0, 3600]"),
        ("--handshake-timeout", "nan", "must be a number of seconds in (0, 3600]"),
        ("--handshake-timeout", "1e300", "= 1e300: must be a number of seconds in (0, 3600]"),
        ("--period-ns", "50000000", "exceeds controller.dt_max_s"),
        ("--period-ns", "1", "must be between 10000 and 1000000000"),
        ("--cpu", "99", "this machine has CPUs 0 to"),
        ("--priority", "0", "must be between 1 and 99"),
        ("--trajectory", "/nonexistent/x.csv", "/nonexistent/x.csv"),
    ];
    let mut tried = 0;
    for (flag, value, needle) in cases {
        for binary in ["plant", "controller"] {
            let o = Command::new(bin(binary)).args(["--no-rt", "--prefix", &prefix("hostile"), flag, value]).output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{binary} {flag} {value}: {err}");
            assert!(err.contains(needle) && err.contains(flag) || flag == "--trajectory" && err.contains(needle), "{binary} {flag} {value}: {err}");
            assert!(!err.contains("panicked"), "{binary} {flag} {value}: {err}");
            tried += 1;
        }
    }
    let plant_only: [(&str, &str, &str); 4] = [
        ("--duration", "-1", "--duration (scenario.duration_s) = -1: must be a number of seconds in (0, 86400]"),
        ("--duration", "inf", "must be a number of seconds"),
        ("--miss-limit", "0", "--miss-limit (loop.miss_limit) = 0: must be between 1 and 1000000"),
        ("--disturbance", "nan", "--disturbance (plant.disturbance_amplitude_nm) = NaN"),
    ];
    for (flag, value, needle) in plant_only {
        let o = Command::new(bin("plant")).args(["--no-rt", flag, value]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "plant {flag} {value}: {err}");
        assert!(err.contains(needle), "plant {flag} {value}: {err}");
        tried += 1;
    }
    // `rbfst run` checks its own flags once, before it starts either process.
    for (flag, value, needle) in [
        ("--duration", "-1", "--duration (scenario.duration_s) = -1"),
        ("--period-ns", "50000000", "--period-ns (loop.period_ns) = 50000000"),
        ("--plant-cpu", "99", "--plant-cpu (rt.plant_cpu) = 99: this machine has CPUs 0 to"),
        ("--miss-limit", "0", "--miss-limit (loop.miss_limit) = 0"),
    ] {
        let o = Command::new(bin("rbfst")).args(["run", "--no-rt", flag, value]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "run {flag} {value}: {err}");
        assert!(err.contains(needle), "run {flag} {value}: {err}");
        assert!(!err.contains("rbfst run: prefix"), "refused before starting any process: {err}");
        tried += 1;
    }
    // The bridge's own timeouts: refused, not silently replaced.
    for (flag, value, needle) in [
        ("--data-timeout", "0", "--data-timeout 0: must be a number of seconds in [0.1, 60]"),
        ("--data-timeout", "-1", "--data-timeout -1: must be a number of seconds in [0.1, 60]"),
        ("--data-timeout", "nan", "--data-timeout NaN: must be a number of seconds in [0.1, 60]"),
        ("--handshake-timeout", "1e300", "must be a number of seconds in [0, 3600]"),
    ] {
        let o = Command::new(bin("rbfst")).args(["rtde-bridge", "--robot", "127.0.0.1:9", "--no-rt", flag, value]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "rtde-bridge {flag} {value}: {err}");
        assert!(err.contains(needle), "rtde-bridge {flag} {value}: {err}");
        tried += 1;
    }
    for (flag, value, needle) in
        [("--rate", "0", "--rate 0: must be a rate in (0, 100000] Hz"), ("--rate", "10", "--rate (loop.period_ns) = 100000000"), ("--duration", "-1", "--duration (scenario.duration_s) = -1")]
    {
        let o = Command::new(bin("rbfst")).args(["latency", "--no-rt", flag, value]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "latency {flag} {value}: {err}");
        assert!(err.contains(needle), "latency {flag} {value}: {err}");
        tried += 1;
    }
    // Output paths are checked before anything runs.
    for (args, needle) in [
        (vec!["run", "--no-rt", "--summary", "/nonexistent/dir/s.json"], "--summary /nonexistent/dir/s.json: the directory /nonexistent/dir does not exist"),
        (vec!["run", "--no-rt", "--trace", "/proc/x.csv"], "--trace /proc/x.csv: cannot be written"),
        (vec!["latency", "--no-rt", "--json", "/nonexistent/l.json"], "--json /nonexistent/l.json"),
        (vec!["sim", "--json", "/nonexistent/s.json"], "--json /nonexistent/s.json: the directory /nonexistent does not exist"),
        (vec!["sim", "--plots", "/proc/rbfst-plots"], "--plots /proc/rbfst-plots: cannot be created"),
    ] {
        let o = Command::new(bin("rbfst")).args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle) && !err.contains("rbfst run: prefix"), "{args:?}: {err}");
        tried += 1;
    }
    for (flag, path) in [("--summary", "/nonexistent/p.json"), ("--trace", "/proc/t.csv")] {
        let o = Command::new(bin("plant")).args(["--no-rt", flag, path]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "plant {flag}: {err}");
        assert!(err.contains(&format!("{flag} {path}")) && !err.contains("handshake"), "plant {flag}: {err}");
        tried += 1;
    }
    eprintln!("{tried} hostile command lines refused");
}

/// The user's centres cache (`RBFST_CACHE_DIR`): a cold run writes the centres, a warm run reads
/// them back, and a run without the cache computes them; all three give the same JSON to the
/// byte (the summary's values, centres and all).
#[test]
fn sim_with_a_cold_a_warm_and_no_centres_cache_gives_the_same_bytes() {
    let dir = tmp("centres-cache");
    let _ = std::fs::remove_dir_all(&dir);
    let sim = |cache: &std::ffi::OsStr, out: &str| {
        let f = tmp(out);
        let o = run(Command::new(bin("rbfst")).env("RBFST_CACHE_DIR", cache).args(["sim", "--controller", "rbf-stsmc", "--duration", "10", "--json"]).arg(&f));
        assert!(o.status.success());
        std::fs::read(&f).unwrap()
    };
    let cold = sim(dir.as_os_str(), "cold.json");
    let files: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    assert!(files.len() == 1 && files[0].starts_with("centres-120-1001-") && files[0].ends_with(".json"), "{files:?}");
    let warm = sim(dir.as_os_str(), "warm.json");
    let off = sim(std::ffi::OsStr::new("off"), "off.json");
    assert!(cold == warm && warm == off, "cold, warm and uncached runs differ");
    let _ = std::fs::remove_dir_all(&dir);
}
