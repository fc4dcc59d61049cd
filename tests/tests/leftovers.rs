//! Leftovers (issue 23, class 6): `rbfst run` leaves no iceoryx2 file behind on any exit path
//! it controls: a clean run, SIGINT, SIGTERM, a controller or a plant killed with SIGKILL.
//! Each case runs in an iceoryx2 home of its own (`RBFST_IPC_DIR`), so the count before and
//! after is exact whatever else runs on the machine.

use rbfst_ipc::ipc_files::home_files_at;
use rbfst_tests::{bin, kill9, Logged};
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

fn home(tag: &str) -> PathBuf {
    let d = PathBuf::from(format!("/tmp/rbfst-lo-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// `rbfst run` in the home `root`, with `args`.
fn rbfst_run(root: &PathBuf, args: &[&str]) -> Command {
    let mut c = Command::new(bin("rbfst"));
    c.env("RBFST_IPC_DIR", root).arg("run").args(args);
    c
}

/// The pid `rbfst run` reports for `who` ("plant" or "controller").
fn pid_of(line: &str, who: &str) -> u32 {
    let tail = line.split(&format!("{who} pid ")).nth(1).unwrap();
    tail.split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
}

fn signal(pid: u32, sig: &str) {
    assert!(Command::new("kill").args([sig, &pid.to_string()]).status().unwrap().success());
}

/// Runs `rbfst run` in a fresh home, lets `act` interrupt it once the loop ticks, and returns
/// the files left in the home afterwards.
fn leftovers(tag: &str, args: &[&str], act: impl FnOnce(&Logged, &str)) -> (Option<i32>, Vec<PathBuf>) {
    let root = home(tag);
    let mut c = rbfst_run(&root, args);
    c.arg("--verbose");
    let run = Logged::spawn(&mut c);
    let started = run.wait_line(Duration::from_secs(120), |l| l.starts_with("rbfst run: prefix")).expect("rbfst run starts its processes");
    run.wait_line(Duration::from_secs(300), |l| l.starts_with("plant: tick")).expect("the loop runs");
    act(&run, &started);
    let (st, err) = run.finish();
    let left = home_files_at(&root);
    let _ = std::fs::remove_dir_all(&root);
    eprintln!("{tag}: exit {:?}, {} left\n{err}", st.code(), left.len());
    (st.code(), left)
}

#[test]
fn a_clean_run_leaves_nothing() {
    let root = home("clean");
    let o = rbfst_run(&root, &["--lockstep", "--no-rt", "--duration", "0.2"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let left = home_files_at(&root);
    assert!(root.join("prefix").is_file(), "the home was used");
    let _ = std::fs::remove_dir_all(&root);
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn sigint_and_sigterm_of_rbfst_run_leave_nothing() {
    for (tag, sig) in [("int", "-INT"), ("term", "-TERM")] {
        let (code, left) = leftovers(tag, &["--no-rt", "--duration", "30"], |run, _| signal(run.child.id(), sig));
        assert_ne!(code, Some(0), "{tag}: an interrupted run is no success");
        assert!(left.is_empty(), "{tag}: left behind: {left:?}");
    }
}

#[test]
fn a_killed_controller_or_plant_leaves_nothing() {
    for who in ["controller", "plant"] {
        let (code, left) = leftovers(who, &["--no-rt", "--duration", "30"], |_, started| kill9(pid_of(started, who)));
        assert_ne!(code, Some(0), "{who} killed: the run failed");
        assert!(left.is_empty(), "{who} killed: left behind: {left:?}");
    }
}
