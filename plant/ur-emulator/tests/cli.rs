//! The `ur-emulator` binary refuses bad input at its edge, naming the flag, the key and the
//! range, with exit code 2, before it opens its socket. Being an integration test of this
//! package, it also makes `cargo test --workspace` build the binary.

use std::process::Command;

fn emulator(args: &[&str]) -> (i32, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_ur-emulator")).args(args).arg("--no-rt").output().expect("ur-emulator runs");
    (o.status.code().unwrap_or(-1), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn bad_values_are_refused_naming_flag_key_and_range() {
    for (args, needle) in [
        (&["--duration", "nan"][..], "--duration (scenario.duration_s) = NaN: must be a number of seconds in (0, 86400]"),
        (&["--robot", "ur11"][..], "possible values: ur10, ur3e, ur5e, ur10e, ur16e, ur20, ur30"),
        (&["--model", "cb2"][..], "cb2"),
    ] {
        let (code, err) = emulator(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}
