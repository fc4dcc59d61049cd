//! Two users on one machine (issue 25): each user's rbfst has its own iceoryx2 home (root
//! directory and /dev/shm prefix), so a second user runs beside another and after another, and
//! neither can block the other. The tests create a throw-away user; they need root and say so
//! when they skip.

use rbfst_tests::{bin, json, tmp, Logged};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A system user made for one test, removed with its files when dropped.
struct TempUser {
    name: String,
    uid: u32,
    gid: u32,
}

impl TempUser {
    /// `None` (and a line saying why) where no user can be created here.
    fn create(tag: &str) -> Option<TempUser> {
        // SAFETY: geteuid cannot fail.
        if unsafe { libc_geteuid() } != 0 {
            eprintln!("skipped: creating a second user needs root");
            return None;
        }
        let name = format!("rbfst{tag}{}", std::process::id() % 100_000);
        let made = Command::new("useradd").args(["--system", "--no-create-home", "--user-group", "--shell", "/usr/sbin/nologin", &name]).status();
        if !made.is_ok_and(|s| s.success()) {
            eprintln!("skipped: useradd {name} failed (no useradd, or no writable /etc/passwd)");
            return None;
        }
        let id = |flag: &str| -> u32 {
            let o = Command::new("id").args([flag, &name]).output().unwrap();
            String::from_utf8_lossy(&o.stdout).trim().parse().unwrap()
        };
        let (uid, gid) = (id("-u"), id("-g"));
        Some(TempUser { name, uid, gid })
    }

    /// `program args...` as this user, with none of the caller's iceoryx2 settings.
    fn command(&self, program: &Path) -> Command {
        let mut c = Command::new(program);
        c.uid(self.uid).gid(self.gid).env_remove("XDG_RUNTIME_DIR").env_remove("RBFST_IPC_DIR").env("HOME", "/").current_dir("/");
        c
    }

    /// A directory this user owns, for its summaries.
    fn out_dir(&self, tag: &str) -> PathBuf {
        let d = tmp(&format!("{}_{tag}", self.name));
        std::fs::create_dir_all(&d).unwrap();
        std::os::unix::fs::chown(&d, Some(self.uid), Some(self.gid)).unwrap();
        d
    }
}

impl Drop for TempUser {
    fn drop(&mut self) {
        let _ = Command::new("pkill").args(["-KILL", "-u", &self.name]).status();
        let _ = std::fs::remove_dir_all(format!("/tmp/rbfst-{}", self.uid));
        if let Ok(rd) = std::fs::read_dir("/dev/shm") {
            for e in rd.flatten() {
                if e.metadata().is_ok_and(|m| m.uid() == self.uid) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        let _ = Command::new("userdel").arg(&self.name).status();
    }
}

/// The three binaries copied where any user may run them (the build tree may be private).
fn public_bins(tag: &str) -> PathBuf {
    let dir = tmp(&format!("users_bin_{tag}"));
    std::fs::create_dir_all(&dir).unwrap();
    for name in ["rbfst", "plant", "controller"] {
        let dst = dir.join(name);
        std::fs::copy(bin(name), &dst).unwrap();
        std::fs::set_permissions(&dst, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    for d in [&dir, &dir.parent().unwrap().to_path_buf()] {
        std::fs::set_permissions(d, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    dir
}

/// `rbfst run --lockstep` of `duration` s with its summary in `summary`.
fn lockstep_run(cmd: &mut Command, duration: &str, summary: &Path) {
    cmd.args(["run", "--lockstep", "--no-rt", "--duration", duration, "--summary"]).arg(summary);
}

fn check_run(label: &str, st: std::process::ExitStatus, err: &str, summary: &Path, cycles: u64) {
    assert!(st.success(), "{label}: {err}");
    let s = json(summary);
    assert_eq!(s["cycles"], cycles, "{label}");
    assert_eq!(s["deadline_misses"], 0, "{label}");
}

#[test]
fn two_users_run_loops_side_by_side_and_one_after_the_other() {
    let Some(user) = TempUser::create("u") else { return };
    let bins = public_bins("u");
    let rbfst = bins.join("rbfst");
    let out = user.out_dir("runs");
    let (root_a, user_a) = (tmp("users_root_a.json"), out.join("a.json"));
    // One after the other: root first, then the user, whose start meets root's leftovers.
    let mut c = Command::new(&rbfst);
    lockstep_run(&mut c, "0.3", &root_a);
    let o = c.output().unwrap();
    check_run("root alone", o.status, &String::from_utf8_lossy(&o.stderr), &root_a, 301);
    let mut c = user.command(&rbfst);
    lockstep_run(&mut c, "0.3", &user_a);
    let o = c.output().unwrap();
    check_run("the second user after root", o.status, &String::from_utf8_lossy(&o.stderr), &user_a, 301);
    // The user's files live in its own home, with its own prefix.
    let home = PathBuf::from(format!("/tmp/rbfst-{}", user.uid));
    let m = std::fs::metadata(&home).expect("the user's iceoryx2 root");
    assert_eq!((m.uid(), m.mode() & 0o777), (user.uid, 0o700), "{}", home.display());
    let prefix = std::fs::read_to_string(home.join("prefix")).unwrap();
    assert!(prefix.starts_with(&format!("rbfst{}_", user.uid)), "{prefix}");
    // Side by side: both loops at once, each completes.
    let (root_b, user_b) = (tmp("users_root_b.json"), out.join("b.json"));
    let mut c = Command::new(&rbfst);
    lockstep_run(&mut c, "2", &root_b);
    let a = Logged::spawn(&mut c);
    let mut c = user.command(&rbfst);
    lockstep_run(&mut c, "2", &user_b);
    let b = Logged::spawn(&mut c);
    let (st, err) = a.finish();
    check_run("root beside the user", st, &err, &root_b, 2001);
    let (st, err) = b.finish();
    check_run("the user beside root", st, &err, &user_b, 2001);
    // And root again after the user.
    let root_c = tmp("users_root_c.json");
    let mut c = Command::new(&rbfst);
    lockstep_run(&mut c, "0.3", &root_c);
    let o = c.output().unwrap();
    check_run("root after the user", o.status, &String::from_utf8_lossy(&o.stderr), &root_c, 301);
}

/// The planted-file lock-out: another user copies a name it saw under this user's prefix into
/// /dev/shm (its own file), and makes a directory where this user's root would be. Neither
/// blocks: the prefix is drawn anew while no process of this user runs, and a foreign root is
/// refused with its path, owner, mode and the command that fixes it.
#[test]
fn another_user_cannot_block_the_next_start() {
    let Some(user) = TempUser::create("p") else { return };
    let bins = public_bins("p");
    let rbfst = bins.join("rbfst");
    let out = user.out_dir("plant");
    let first = out.join("first.json");
    let mut c = user.command(&rbfst);
    lockstep_run(&mut c, "0.2", &first);
    let o = c.output().unwrap();
    check_run("first run", o.status, &String::from_utf8_lossy(&o.stderr), &first, 201);
    let prefix = std::fs::read_to_string(format!("/tmp/rbfst-{}/prefix", user.uid)).unwrap().trim().to_owned();
    // root plays the hostile user: a file of its own under the user's prefix, a name it could
    // have seen in the public listing of /dev/shm during the first run. (The user's global
    // node counter is closed to others while it exists, isolation.rs, and removed when the
    // run ends, leftovers.rs.)
    let planted = PathBuf::from(format!("/dev/shm/{prefix}planted_by_root"));
    std::fs::write(&planted, "").unwrap();
    let second = out.join("second.json");
    let mut c = user.command(&rbfst);
    lockstep_run(&mut c, "0.2", &second);
    let o = c.output().unwrap();
    let _ = std::fs::remove_file(&planted);
    check_run("run after the planted file", o.status, &String::from_utf8_lossy(&o.stderr), &second, 201);
    let now = std::fs::read_to_string(format!("/tmp/rbfst-{}/prefix", user.uid)).unwrap();
    assert_ne!(now.trim(), prefix, "a new prefix was drawn");
    // A root directory made by someone else: refused, and the message says how to fix it.
    let _ = std::fs::remove_dir_all(format!("/tmp/rbfst-{}", user.uid));
    std::fs::create_dir(format!("/tmp/rbfst-{}", user.uid)).unwrap();
    let o = user.command(&rbfst).args(["run", "--lockstep", "--no-rt", "--duration", "0.1"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    let root = format!("/tmp/rbfst-{}", user.uid);
    assert!(err.contains(&format!("iceoryx2 directory {root} is not usable: it belongs to uid 0 (mode 0")), "{err}");
    assert!(err.contains(&format!("sudo rm -rf {root}")) && err.contains("RBFST_IPC_DIR"), "{err}");
    std::fs::remove_dir(&root).unwrap();
}

/// A separately started plant and controller of one non-root user meet in its home.
#[test]
fn separately_started_processes_of_one_user_meet() {
    let Some(user) = TempUser::create("s") else { return };
    let bins = public_bins("s");
    let out = user.out_dir("sep");
    let summary = out.join("plant.json");
    let p = format!("sep_{}", std::process::id());
    let mut pc = user.command(&bins.join("plant"));
    pc.args(["--prefix", &p, "--no-rt", "--no-pin", "--lockstep", "--duration", "0.3", "--handshake-timeout", "300", "--summary"]).arg(&summary);
    let plant = Logged::spawn(&mut pc);
    let mut cc = user.command(&bins.join("controller"));
    cc.args(["--prefix", &p, "--no-rt", "--no-pin", "--quiet", "--handshake-timeout", "300"]);
    let ctrl = Logged::spawn(&mut cc);
    let (st, err) = plant.finish();
    assert!(st.success(), "{err}");
    let (st, err) = ctrl.finish();
    assert!(st.success(), "{err}");
    let s = json(&summary);
    assert_eq!(s["cycles"], 301);
    assert_eq!(s["controller_pids"].as_array().unwrap().len(), 1);
}

extern "C" {
    #[link_name = "geteuid"]
    fn libc_geteuid() -> u32;
}
