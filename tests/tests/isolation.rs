//! Isolation (issue 6, point 7): one plant and one controller per prefix, refused with a clear
//! message otherwise; a killed process does not block its prefix; the shared memory and
//! sockets of a run cannot be opened by another user.

use rbfst_tests::{bin, json, kill9, prefix, run, tmp, Logged};
use std::process::Command;
use std::time::{Duration, Instant};

/// Waits until an iceoryx2 node of process `pid` is alive.
fn wait_node(pid: u32) {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(120) {
        if rbfst_ipc::ipc_files::list_nodes().unwrap().iter().any(|n| n.pid == Some(pid) && n.liveness == rbfst_ipc::ipc_files::NodeLiveness::Alive) {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("no iceoryx2 node of pid {pid}");
}

#[test]
fn second_plant_or_controller_on_a_prefix_in_use_is_refused() {
    let p = prefix("inuse");
    let sa = tmp("inuse_a.json");
    let mut pa = Command::new(bin("plant"));
    pa.args(["--prefix", &p, "--no-rt", "--no-pin", "--duration", "6", "--summary"]).arg(&sa);
    let plant_a = Logged::spawn(&mut pa);
    wait_node(plant_a.child.id());
    let o = run(Command::new(bin("plant")).args(["--prefix", &p, "--no-rt", "--no-pin"]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("service prefix \"{p}\" is in use: another plant already publishes on \"{p}/state\"")), "{err}");
    let mut c1 = Command::new(bin("controller"));
    c1.args(["--prefix", &p, "--no-rt", "--no-pin", "--quiet"]);
    let cache = tmp("inuse_centres.json");
    c1.arg("--centres-cache").arg(&cache);
    let ctrl = Logged::spawn(&mut c1);
    plant_a.wait_line(Duration::from_secs(120), |l| l.starts_with("plant: tick")).expect("A runs with the first controller");
    // The second controller reads the first one's centres: it reaches its endpoint in
    // milliseconds, while the first one runs.
    let o = run(Command::new(bin("controller")).args(["--prefix", &p, "--no-rt", "--no-pin", "--centres-cache"]).arg(&cache));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("another controller already publishes on \"{p}/torque\"")), "{err}");
    let (st, err) = plant_a.finish();
    assert!(st.success(), "{err}");
    assert!(ctrl.finish().0.success());
    let s = json(&sa);
    assert_eq!(s["cycles"], 6001);
    assert_eq!(s["controller_pids"].as_array().unwrap().len(), 1, "only the first controller's torques");
    assert_eq!(s["faults"]["controller_restarts"], 0);
}

#[test]
fn a_killed_plant_does_not_block_its_prefix() {
    let p = prefix("killedplant");
    let mut pd = Command::new(bin("plant"));
    pd.args(["--prefix", &p, "--no-rt", "--no-pin", "--lockstep"]);
    let d = Logged::spawn(&mut pd);
    wait_node(d.child.id());
    kill9(d.child.id());
    let _ = d.finish();
    let o = run(Command::new(bin("rbfst")).args(["run", "--lockstep", "--no-rt", "--duration", "0.2", "--prefix", &p]));
    assert!(o.status.success(), "the prefix of a killed plant is usable at once");
}

/// A process killed while iceoryx2 creates a service leaves its static configuration
/// unfinalized (owner-writable) for ever, and every later open fails with HangsInCreation.
/// Emulated exactly: the file of `{prefix}/torque` as iceoryx2 writes it, put back
/// unfinalized and 5 s old. The next plant removes it (only that service's, only when older
/// than iceoryx2's creation timeout) and the run completes.
#[test]
fn a_service_left_half_created_is_repaired() {
    use std::os::unix::fs::PermissionsExt;
    let p = prefix("hung");
    let dir = rbfst_ipc::ipc_files::ipc_directories()[2].clone();
    let want = format!("service_name = \"{p}/torque\"");
    let mut pd = Command::new(bin("plant"));
    pd.args(["--prefix", &p, "--no-rt", "--no-pin", "--handshake-timeout", "3"]);
    let d = Logged::spawn(&mut pd);
    wait_node(d.child.id());
    // The node appears before its services: look again until the plant has created them.
    let t0 = std::time::Instant::now();
    let found = loop {
        let f = std::fs::read_dir(&dir).unwrap().flatten().find_map(|e| {
            let t = std::fs::read_to_string(e.path()).ok()?;
            t.lines().any(|l| l.trim() == want).then(|| (e.path(), t))
        });
        if f.is_some() || t0.elapsed() > std::time::Duration::from_secs(20) {
            break f;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let (path, text) = found.expect("the torque service's static configuration");
    let _ = d.finish(); // handshake timeout: a clean exit removes the services
    assert!(!path.exists());
    std::fs::write(&path, text).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    let st = Command::new("touch").arg("-d").arg("5 seconds ago").arg(&path).status().unwrap();
    assert!(st.success());
    let o = run(Command::new(bin("rbfst")).args(["run", "--lockstep", "--no-rt", "--duration", "0.2", "--prefix", &p]));
    assert!(o.status.success(), "the hung service was removed and created afresh");
    assert!(!String::from_utf8_lossy(&o.stderr).contains("HangsInCreation"));
}

/// iceoryx2 (without its `dev_permissions` feature) creates every file 0600/0400, the
/// endpoints add umask 077 and close the global node counter: nothing of a run is writable by
/// group or others. A controller started by another user (nobody) lives in its own iceoryx2
/// home: it never sees the plant's services, so it cannot write torques, and times out on its
/// handshake; the plant goes on with the real controller.
#[test]
fn other_users_cannot_open_the_services() {
    // SAFETY: geteuid cannot fail.
    if unsafe { libc_geteuid() } != 0 {
        eprintln!("skipped: needs root to start a process as another user");
        return;
    }
    let p = prefix("perm");
    let sa = tmp("perm_a.json");
    let mut pa = Command::new(bin("plant"));
    // The real controller clusters its RBF centres (seconds in a debug build, more on a loaded
    // machine) before it connects: the plant waits for it longer than the default 30 s.
    pa.args(["--prefix", &p, "--no-rt", "--no-pin", "--lockstep", "--duration", "0.3", "--handshake-timeout", "300", "--summary"]).arg(&sa);
    let plant = Logged::spawn(&mut pa);
    wait_node(plant.child.id());
    let home = rbfst_ipc::ipc_files::ipc_home().unwrap();
    // Every file and directory iceoryx2 keeps: no write bit for group or others.
    let mut offenders = Vec::new();
    let mut scan = rbfst_ipc::ipc_files::ipc_directories();
    while let Some(d) = scan.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else { continue };
        for e in rd.flatten() {
            let Ok(m) = std::fs::symlink_metadata(e.path()) else { continue };
            use std::os::unix::fs::PermissionsExt;
            if m.permissions().mode() & 0o022 != 0 {
                offenders.push(format!("{} {:o}", e.path().display(), m.permissions().mode()));
            }
            if m.is_dir() {
                scan.push(e.path());
            }
        }
    }
    let mut shm_files = 0;
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        use std::os::unix::fs::PermissionsExt;
        let mode = e.metadata().map(|m| m.permissions().mode()).unwrap_or(0);
        if name.starts_with(home.prefix()) {
            shm_files += 1;
            if mode & 0o077 != 0 {
                offenders.push(format!("/dev/shm/{name} {mode:o}"));
            }
        }
    }
    assert!(shm_files >= 2, "the run's shared memory carries this user's prefix {}", home.prefix());
    assert!(offenders.is_empty(), "open to group or others: {offenders:?}");
    // A controller of another user: its own home, so it never meets the plant.
    let dir = tmp("perm_bin");
    std::fs::create_dir_all(&dir).unwrap();
    let exe = dir.join("controller");
    std::fs::copy(bin("controller"), &exe).unwrap();
    use std::os::unix::fs::PermissionsExt;
    for (path, mode) in [(&dir, 0o755), (&exe, 0o755), (&dir.parent().unwrap().to_path_buf(), 0o755)] {
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
    }
    use std::os::unix::process::CommandExt;
    let o = Command::new(&exe)
        .args(["--prefix", &p, "--no-rt", "--no-pin", "--handshake-timeout", "3"])
        .uid(65534)
        .gid(65534)
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("RBFST_IPC_DIR")
        .current_dir("/")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "nobody's controller must fail:\n{err}");
    assert!(err.contains("handshake") && err.contains("no plant connected"), "it never met the plant:\n{err}");
    // The real controller connects and the run completes with its torques only.
    let o = run(Command::new(bin("controller")).args(["--prefix", &p, "--no-rt", "--no-pin", "--quiet"]));
    assert!(o.status.success());
    let (st, e) = plant.finish();
    assert!(st.success(), "{e}");
    let s = json(&sa);
    assert_eq!(s["cycles"], 301);
    assert_eq!(s["controller_pids"].as_array().unwrap().len(), 1);
}

extern "C" {
    #[link_name = "geteuid"]
    fn libc_geteuid() -> u32;
}
