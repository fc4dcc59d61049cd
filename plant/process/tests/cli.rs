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
