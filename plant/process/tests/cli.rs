//! The `plant` binary refuses bad input at its edge, naming the flag, the key and the range,
//! with exit code 2 and before it creates anything (the end-to-end tests in `tests/` run it for
//! real). Being an integration test of this package, it also makes `cargo test --workspace`
//! build the binary those tests start.

use std::process::Command;

fn plant(args: &[&str]) -> (i32, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_plant")).args(args).arg("--no-rt").output().expect("plant runs");
    (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn bad_values_are_refused_naming_flag_key_and_range() {
    for (args, needle) in [
        (&["--duration", "-1"][..], "--duration (scenario.duration_s) = -1: must be a number of seconds in (0, 86400]"),
        (&["--period-ns", "1"][..], "--period-ns (loop.period_ns) = 1"),
        (&["--handshake-timeout", "1e300"][..], "--handshake-timeout (loop.handshake_timeout_s) = 1e300"),
        (&["--trajectory", "nowhere.csv"][..], "nowhere.csv"),
    ] {
        let (code, err) = plant(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn bad_link_flags_are_refused_naming_flag_value_and_range() {
    let missing = std::env::temp_dir().join(format!("rbfst-no-such-socket-{}", std::process::id()));
    let missing_spec = format!("unix:{}", missing.display());
    for (args, needle) in [
        (&["--serial", "/dev/null", "--link-fault", "bend@1"][..], "--link-fault \"bend@1\": unknown kind 'bend' (expected KIND@T[:MS] with KIND one of flip, drop, silence"),
        (&["--serial", "/dev/null", "--link-fault", "flip@-1"][..], "T = -1: must be in 0 ..= 86400 s"),
        (&["--serial", "/dev/null", "--link-fault", "silence@1:0"][..], "MS = 0: must be in (0, 86400000] ms"),
        (&["--serial", "/dev/null", "--link-fault", "drop@nan"][..], "T = NaN"),
        (&["--link-fault", "flip@1"][..], "--serial"),
        (&["--serial", "tcp:nowhere"][..], "--serial \"tcp:nowhere\": 'nowhere' is not HOST:PORT"),
        (&["--serial", &missing_spec, "--handshake-timeout", "0.2"][..], &format!("--serial \"{missing_spec}\": cannot open it")),
        (&["--serial", "/dev/null", "--rtde", "127.0.0.1:30004"][..], "cannot be used with"),
    ] {
        let (code, err) = plant(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {needle:?} not in {err}");
    }
}
