//! Where this user's iceoryx2 files live, and who may touch them: a private root directory and
//! a file-name prefix per user, set through iceoryx2's own configuration (root path, prefix),
//! plus the admin tools over them (dead-node cleanup, node listing, hung services).
//!
//! Two users' rbfst share nothing writable: each has its own root (`$XDG_RUNTIME_DIR/rbfst`, or
//! `/tmp/rbfst-<uid>` mode 0700, or `$RBFST_IPC_DIR`) and its own `/dev/shm` names
//! (`rbfst<uid>_<token>_...`, the token drawn once at random and kept in the private root, so
//! another user cannot plant a file under a name it cannot know). docs/faults.md, "Isolation
//! and permissions". None of this is RT-safe: it runs before the loop starts.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeState};
use iceoryx2::prelude::{CallbackProgression, FileName, LogLevel, Path as IoxPath, SemanticString};

use crate::transport::{init_iceoryx_logging, Ipc};

/// Environment variable that names the iceoryx2 root directory explicitly (for every process of
/// one loop alike). Default: `$XDG_RUNTIME_DIR/rbfst`, else `/tmp/rbfst-<uid>`.
pub const IPC_DIR_ENV: &str = "RBFST_IPC_DIR";

/// The file in the root that holds this user's iceoryx2 file-name prefix.
pub const PREFIX_FILE: &str = "prefix";

/// Longest root path accepted, bytes: iceoryx2 puts unix sockets in it, and a socket path has
/// at most 107 bytes (the root, a 20-byte prefix, a 40-byte hash and a suffix).
pub const MAX_ROOT_LEN: usize = 40;

/// How long the dead-node cleanup waits for another process that cleans the same node.
const CLEANUP_TIMEOUT: Duration = Duration::from_millis(500);

/// Why this user's iceoryx2 files cannot be used. Each message names the path, what was found,
/// and the command that fixes it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IpcFilesError {
    /// The root (or a directory iceoryx2 keeps in it) belongs to another user, is a symbolic
    /// link, not a directory, or open to other users.
    #[error(
        "iceoryx2 directory {path} is not usable: {detail} (this process runs as uid {uid}); \
         {fix}"
    )]
    Directory {
        /// The directory.
        path: String,
        /// Owner, mode or kind found.
        detail: String,
        /// The euid of this process.
        uid: u32,
        /// The command that fixes it.
        fix: String,
    },
    /// The root could not be created or chosen.
    #[error("iceoryx2 directory {path} could not be created: {detail}; {fix}")]
    Create {
        /// The directory.
        path: String,
        /// The OS's error.
        detail: String,
        /// The command that fixes it.
        fix: String,
    },
    /// The prefix file could not be read or written.
    #[error("iceoryx2 prefix file {path} is not usable: {detail}; remove it (`rm {path}`) with no rbfst of yours running")]
    PrefixFile {
        /// The file.
        path: String,
        /// What is wrong with it.
        detail: String,
    },
    /// A shared-memory file under this user's prefix belongs to another user: it would block
    /// every start.
    #[error(
        "shared-memory file {path} carries this user's iceoryx2 prefix but belongs to uid \
         {owner} (mode {mode:04o}); draw a new prefix with `rm {prefix_file}` while no rbfst of \
         yours runs, or have its owner or root remove it"
    )]
    ForeignShm {
        /// The file in /dev/shm.
        path: String,
        /// Its owner.
        owner: u32,
        /// Its mode.
        mode: u32,
        /// This user's prefix file.
        prefix_file: String,
    },
    /// Listing or cleaning up dead nodes failed.
    #[error("dead-node cleanup failed: {detail}")]
    Cleanup {
        /// iceoryx2's error.
        detail: String,
    },
}

/// This user's iceoryx2 home: the root directory, the prefix and the iceoryx2 configuration
/// built from them.
#[derive(Debug)]
pub struct IpcHome {
    root: PathBuf,
    prefix: String,
    config: Config,
}

impl IpcHome {
    /// The root directory (iceoryx2's `root-path`).
    pub fn root(&self) -> &Path {
        &self.root
    }
    /// The file-name prefix of every iceoryx2 file (`rbfst<uid>_<token>_`).
    pub fn prefix(&self) -> &str {
        &self.prefix
    }
    /// The iceoryx2 configuration every node of this process uses.
    pub fn config(&self) -> &Config {
        &self.config
    }
    /// The directories iceoryx2 keeps its files in: the root, its `nodes` and `services`.
    pub fn directories(&self) -> Vec<PathBuf> {
        let g = &self.config.global;
        [g.root_path().to_string(), g.node_dir().to_string(), g.service_dir().to_string()].into_iter().map(PathBuf::from).collect()
    }
    /// The prefix file in the root.
    pub fn prefix_file(&self) -> PathBuf {
        self.root.join(PREFIX_FILE)
    }
}

fn euid() -> u32 {
    // SAFETY: geteuid(2) cannot fail.
    unsafe { libc::geteuid() }
}

/// This process's iceoryx2 home, set up once (the root created 0700 and checked, the prefix
/// read or drawn). Every later call returns the same. Not RT-safe.
pub fn ipc_home() -> Result<&'static IpcHome, IpcFilesError> {
    static HOME: OnceLock<Result<IpcHome, IpcFilesError>> = OnceLock::new();
    HOME.get_or_init(|| setup_home(&choose_root()?)).as_ref().map_err(Clone::clone)
}

/// A directory for this user's temporary run files (`<root>/tmp`, 0700): unlike a name in
/// /tmp, nobody else can plant a file or a link there. Not RT-safe.
pub fn private_tmp_dir() -> Result<PathBuf, IpcFilesError> {
    let dir = ipc_home()?.root().join("tmp");
    ensure_private_dir(&dir)?;
    Ok(dir)
}

/// The iceoryx2 configuration of this user's home ([`ipc_home`]).
pub fn ipc_config() -> Result<&'static Config, IpcFilesError> {
    ipc_home().map(IpcHome::config)
}

/// The root this process uses: `$RBFST_IPC_DIR`, else `$XDG_RUNTIME_DIR/rbfst` when that is a
/// private directory of this user, else `/tmp/rbfst-<uid>`.
pub fn choose_root() -> Result<PathBuf, IpcFilesError> {
    let uid = euid();
    if let Some(dir) = std::env::var_os(IPC_DIR_ENV).filter(|d| !d.is_empty()) {
        let dir = PathBuf::from(dir);
        if !dir.is_absolute() || dir.as_os_str().len() > MAX_ROOT_LEN {
            return Err(IpcFilesError::Create {
                path: dir.display().to_string(),
                detail: format!("{IPC_DIR_ENV} must be an absolute path of at most {MAX_ROOT_LEN} bytes"),
                fix: format!("set {IPC_DIR_ENV} to a short absolute path, or unset it"),
            });
        }
        return Ok(dir);
    }
    if let Some(xdg) = std::env::var_os("XDG_RUNTIME_DIR").map(PathBuf::from) {
        let private = std::fs::symlink_metadata(&xdg).is_ok_and(|m| m.is_dir() && m.uid() == uid && m.mode() & 0o077 == 0);
        let dir = xdg.join("rbfst");
        if private && xdg.is_absolute() && dir.as_os_str().len() <= MAX_ROOT_LEN {
            return Ok(dir);
        }
    }
    Ok(PathBuf::from(format!("/tmp/rbfst-{uid}")))
}

fn fix_for(dir: &Path) -> String {
    format!("remove it (`sudo rm -rf {}`) or set {IPC_DIR_ENV} to a directory of your own", dir.display())
}

/// Creates `dir` 0700 if missing, then checks that it is a real directory of this user and
/// closed to others (an own directory that is open is closed: chmod 0700).
pub fn ensure_private_dir(dir: &Path) -> Result<(), IpcFilesError> {
    use std::os::unix::fs::DirBuilderExt;
    let uid = euid();
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(IpcFilesError::Create { path: dir.display().to_string(), detail: e.to_string(), fix: format!("set {IPC_DIR_ENV} to a directory you can create") }),
    }
    let bad = |detail: String| IpcFilesError::Directory { path: dir.display().to_string(), detail, uid, fix: fix_for(dir) };
    let m = std::fs::symlink_metadata(dir).map_err(|e| bad(format!("cannot be inspected ({e})")))?;
    if m.file_type().is_symlink() {
        return Err(bad("it is a symbolic link".into()));
    }
    if !m.is_dir() {
        return Err(bad("it is not a directory".into()));
    }
    let mode = m.mode() & 0o7777;
    if m.uid() != uid {
        return Err(bad(format!("it belongs to uid {} (mode {mode:04o})", m.uid())));
    }
    if mode & 0o077 != 0 {
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700)).map_err(|e| bad(format!("mode {mode:04o} is open to other users and chmod 0700 failed ({e})")))?;
    }
    Ok(())
}

fn setup_home(root: &Path) -> Result<IpcHome, IpcFilesError> {
    ensure_private_dir(root)?;
    for _ in 0..3 {
        let home = home_at(root, read_or_draw_prefix(root)?)?;
        match check_shm(&home, Path::new("/dev/shm")) {
            Err(IpcFilesError::ForeignShm { .. }) if !any_node_alive(&home) => {
                // Another user planted a file under a prefix it has seen in /dev/shm. No process
                // of ours uses that prefix now: draw a new one rather than be blocked.
                remove_own_shm(&home);
                let _ = std::fs::remove_file(home.prefix_file());
            }
            Err(e) => return Err(e),
            Ok(()) => return Ok(home),
        }
    }
    Err(IpcFilesError::PrefixFile { path: root.join(PREFIX_FILE).display().to_string(), detail: "every prefix drawn meets another user's file in /dev/shm".into() })
}

fn home_at(root: &Path, prefix: String) -> Result<IpcHome, IpcFilesError> {
    let mut config = Config::default();
    let mut root_str = root.display().to_string();
    if !root_str.ends_with('/') {
        root_str.push('/');
    }
    let bad_name = |detail: String| IpcFilesError::Create { path: root.display().to_string(), detail, fix: format!("set {IPC_DIR_ENV} to a plain absolute path") };
    let iox_root = IoxPath::new(root_str.as_bytes()).map_err(|e| bad_name(format!("not an iceoryx2 path: {e:?}")))?;
    config.global.set_root_path(&iox_root);
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| bad_name(format!("prefix {prefix:?} is no file name: {e:?}")))?;
    Ok(IpcHome { root: root.to_path_buf(), prefix, config })
}

/// Whether a live iceoryx2 node of this user uses `home`'s prefix (then the prefix stays).
fn any_node_alive(home: &IpcHome) -> bool {
    init_iceoryx_logging(LogLevel::Error);
    let mut alive = false;
    let listed = Node::<Ipc>::list(home.config(), |state| {
        alive |= matches!(state, NodeState::Alive(_));
        CallbackProgression::Continue
    });
    alive || listed.is_err()
}

/// Removes this user's own files under `home`'s prefix from /dev/shm (a prefix given up).
fn remove_own_shm(home: &IpcHome) {
    let uid = euid();
    let Ok(rd) = std::fs::read_dir("/dev/shm") else { return };
    for e in rd.flatten() {
        let own = std::fs::symlink_metadata(e.path()).is_ok_and(|m| m.uid() == uid);
        if own && e.file_name().to_string_lossy().starts_with(home.prefix()) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Whether `text` is a prefix this user (`uid`) could have drawn: `rbfst<uid>_<8 hex>_`.
pub fn valid_prefix(text: &str, uid: u32) -> bool {
    let Some(rest) = text.strip_prefix(&format!("rbfst{uid}_")) else { return false };
    let Some(token) = rest.strip_suffix('_') else { return false };
    token.len() == 8 && token.bytes().all(|b| b.is_ascii_hexdigit() && !b.is_ascii_uppercase())
}

fn random_token() -> Result<u32, std::io::Error> {
    let mut buf = [0u8; 4];
    // SAFETY: buf is valid for 4 bytes of writes.
    let n = unsafe { libc::getrandom(buf.as_mut_ptr().cast(), buf.len(), 0) };
    if n == 4 {
        Ok(u32::from_ne_bytes(buf))
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Reads this user's prefix from `root/prefix`, or draws one and publishes it atomically (a
/// temporary file hard-linked into place: of two processes drawing at once, both then read
/// the one that won). A file that is not this user's, or that holds no valid prefix, is
/// refused; an own empty or corrupt one is replaced.
fn read_or_draw_prefix(root: &Path) -> Result<String, IpcFilesError> {
    let uid = euid();
    let file = root.join(PREFIX_FILE);
    let refuse = |detail: String| IpcFilesError::PrefixFile { path: file.display().to_string(), detail };
    for _ in 0..3 {
        match std::fs::symlink_metadata(&file) {
            Ok(m) => {
                if !m.is_file() || m.uid() != uid {
                    return Err(refuse(format!("it is not a regular file of uid {uid} (owner uid {}, mode {:04o})", m.uid(), m.mode() & 0o7777)));
                }
                let text = std::fs::read_to_string(&file).map_err(|e| refuse(e.to_string()))?;
                if valid_prefix(text.trim_end(), uid) {
                    return Ok(text.trim_end().to_owned());
                }
                // Our own file, but no prefix in it: nobody can be using it. Replace it.
                std::fs::remove_file(&file).map_err(|e| refuse(format!("holds no valid prefix and cannot be removed ({e})")))?;
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                let token = random_token().map_err(|e| refuse(format!("getrandom failed ({e})")))?;
                let tmp = root.join(format!(".{PREFIX_FILE}.{}", std::process::id()));
                std::fs::write(&tmp, format!("rbfst{uid}_{token:08x}_\n")).map_err(|e| refuse(e.to_string()))?;
                let _ = std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o600));
                let linked = std::fs::hard_link(&tmp, &file);
                let _ = std::fs::remove_file(&tmp);
                match linked {
                    Ok(()) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                    Err(e) => return Err(refuse(e.to_string())),
                }
            }
            Err(e) => return Err(refuse(e.to_string())),
        }
    }
    Err(refuse("it keeps changing under this process".into()))
}

/// Refuses a home that another user could interfere with: each iceoryx2 directory must be a
/// real directory of this user closed to others, and no file in `/dev/shm` under this user's
/// prefix may belong to someone else. Not RT-safe; the endpoints call it before they create
/// anything.
pub fn check_home(home: &IpcHome) -> Result<(), IpcFilesError> {
    for dir in home.directories() {
        if dir.exists() || std::fs::symlink_metadata(&dir).is_ok() {
            ensure_private_dir(&dir)?;
        }
    }
    check_shm(home, Path::new("/dev/shm"))
}

/// [`check_home`]'s look at the shared-memory directory `shm`.
pub fn check_shm(home: &IpcHome, shm: &Path) -> Result<(), IpcFilesError> {
    let uid = euid();
    let Ok(rd) = std::fs::read_dir(shm) else { return Ok(()) };
    for e in rd.flatten() {
        if !e.file_name().to_string_lossy().starts_with(home.prefix()) {
            continue;
        }
        let Ok(m) = std::fs::symlink_metadata(e.path()) else { continue };
        if m.uid() != uid {
            return Err(IpcFilesError::ForeignShm { path: e.path().display().to_string(), owner: m.uid(), mode: m.mode() & 0o7777, prefix_file: home.prefix_file().display().to_string() });
        }
    }
    Ok(())
}

/// Closes iceoryx2's global node counter (`/dev/shm/<prefix>node.*.global_mgmt`, created 0666
/// for sharing between users) to this user: nobody else has a reason to open it. Call after
/// the first node exists. Not RT-safe.
pub fn close_global_counter(home: &IpcHome) {
    let Ok(rd) = std::fs::read_dir("/dev/shm") else { return };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if name.starts_with(home.prefix()) && name.ends_with(".global_mgmt") {
            let _ = std::fs::set_permissions(e.path(), std::fs::Permissions::from_mode(0o600));
        }
    }
}

/// Removes this user's global node counter from /dev/shm. Call only when no node of this user
/// is alive (a node that starts later creates it anew). Not RT-safe.
pub fn remove_global_counter(home: &IpcHome) {
    let Ok(rd) = std::fs::read_dir("/dev/shm") else { return };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if name.starts_with(home.prefix()) && name.ends_with(".global_mgmt") {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Every file of the iceoryx2 home at `root` that a run may leave behind: everything under
/// the root but the prefix file and the `nodes`, `services` and `tmp` directories themselves,
/// and the `/dev/shm` files under the home's prefix. For leftover counts. Not RT-safe.
pub fn home_files_at(root: &Path) -> Vec<PathBuf> {
    let structure = [PREFIX_FILE, "nodes", "services", "tmp"].map(|n| root.join(n));
    let mut out = Vec::new();
    let mut dirs = vec![root.to_path_buf()];
    while let Some(d) = dirs.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else { continue };
        for e in rd.flatten() {
            let p = e.path();
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                dirs.push(p.clone());
            }
            if !structure.contains(&p) {
                out.push(p);
            }
        }
    }
    let prefix = std::fs::read_to_string(root.join(PREFIX_FILE)).unwrap_or_default();
    let prefix = prefix.trim_end();
    if let (false, Ok(rd)) = (prefix.is_empty(), std::fs::read_dir("/dev/shm")) {
        out.extend(rd.flatten().filter(|e| e.file_name().to_string_lossy().starts_with(prefix)).map(|e| e.path()));
    }
    out.sort();
    out
}

/// What the dead-node cleanup did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CleanupReport {
    /// Dead nodes whose stale resources were removed.
    pub removed: u64,
    /// Dead nodes that could not be cleaned (permissions, another process was at it), or 1
    /// when the node list itself could not be read.
    pub failed: u64,
}

/// Removes the stale resources (shared memory, sockets, port registrations) of every dead
/// iceoryx2 node of this user: `Node::list` + `NodeState::Dead` → remove stale resources.
/// Not RT-safe (file-system work).
pub fn cleanup_dead_nodes() -> Result<CleanupReport, IpcFilesError> {
    init_iceoryx_logging(LogLevel::Error);
    let config = ipc_config()?;
    let mut report = CleanupReport::default();
    Node::<Ipc>::list(config, |state| {
        if let NodeState::Dead(dead) = state {
            match dead.blocking_remove_stale_resources(CLEANUP_TIMEOUT) {
                Ok(()) => report.removed += 1,
                Err(_) => report.failed += 1,
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcFilesError::Cleanup { detail: format!("Node::list failed: {e:?}") })?;
    Ok(report)
}

/// Liveness of an iceoryx2 node as [`list_nodes`] sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeLiveness {
    /// Its process runs.
    Alive,
    /// Its process died without cleaning up: stale resources left.
    Dead,
    /// Not readable by this user, or inconsistent.
    Unknown,
}

/// One iceoryx2 node of this user.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// Process id of the node's creator, if known.
    pub pid: Option<u32>,
    /// Alive, dead or unknown.
    pub liveness: NodeLiveness,
    /// The node's name (`rbfst-plant`, `rbfst-controller`, ...), if readable.
    pub name: Option<String>,
}

/// Every iceoryx2 node of this user (for tests and diagnostics). Not RT-safe.
pub fn list_nodes() -> Result<Vec<NodeInfo>, IpcFilesError> {
    use iceoryx2::node::NodeView;
    init_iceoryx_logging(LogLevel::Error);
    let config = ipc_config()?;
    let mut out = Vec::new();
    Node::<Ipc>::list(config, |state| {
        let pid = state.node_id().pid::<Ipc>().ok().map(|p| p.value() as u32);
        let (liveness, name) = match &state {
            NodeState::Alive(v) => (NodeLiveness::Alive, v.details().as_ref().map(|d| d.name().to_string())),
            NodeState::Dead(v) => (NodeLiveness::Dead, v.details().as_ref().map(|d| d.name().to_string())),
            _ => (NodeLiveness::Unknown, None),
        };
        out.push(NodeInfo { pid, liveness, name });
        CallbackProgression::Continue
    })
    .map_err(|e| IpcFilesError::Cleanup { detail: format!("Node::list failed: {e:?}") })?;
    Ok(out)
}

/// Removes the static configuration of service `name` if a process died while creating it:
/// iceoryx2 writes `{root}/services/<prefix><hash>.service` owner-writable and makes it
/// read-only when the service is complete; a creator killed in between leaves it writable for
/// ever, and every later open fails with `HangsInCreation` (the dead-node cleanup does not
/// remove it). Only a file that names this very service and is older than iceoryx2's creation
/// timeout (1 s: a live creator finishes in milliseconds) is removed. Returns how many were.
/// Not RT-safe (file-system work).
pub fn remove_hung_service(name: &str) -> u64 {
    let Ok(config) = ipc_config() else { return 0 };
    let g = &config.global;
    let dir = PathBuf::from(g.service_dir().to_string());
    let min_age = g.creation_timeout;
    let Ok(rd) = std::fs::read_dir(&dir) else { return 0 };
    let want = format!("service_name = {name:?}");
    let mut removed = 0;
    for e in rd.flatten() {
        let Ok(m) = e.metadata() else { continue };
        let unfinalized = m.permissions().mode() & 0o200 != 0;
        let old = m.modified().ok().and_then(|t| t.elapsed().ok()).is_some_and(|a| a >= min_age);
        if !(m.is_file() && unfinalized && old) {
            continue;
        }
        let Ok(text) = std::fs::read_to_string(e.path()) else { continue };
        if text.lines().any(|l| l.trim() == want) && std::fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Restricts the process's file-mode creation mask to `0o077` while alive (iceoryx2 creates
/// its files 0600/0400 already; with this its directories are 0700 too) and restores the
/// previous mask when dropped.
pub(crate) struct UmaskGuard(libc::mode_t);

impl UmaskGuard {
    pub(crate) fn restrict() -> Self {
        // SAFETY: umask(2) cannot fail.
        Self(unsafe { libc::umask(0o077) })
    }
}

impl Drop for UmaskGuard {
    fn drop(&mut self) {
        // SAFETY: umask(2) cannot fail.
        unsafe { libc::umask(self.0) };
    }
}

/// The directories iceoryx2 keeps this user's files in (the root, its `nodes` and `services`);
/// empty when the home cannot be set up. Not RT-safe.
pub fn ipc_directories() -> Vec<PathBuf> {
    ipc_home().map(IpcHome::directories).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_carry_the_uid_and_eight_hex_digits() {
        assert!(valid_prefix("rbfst1001_0a1b2c3d_", 1001));
        assert!(!valid_prefix("rbfst1001_0a1b2c3d_", 1002));
        assert!(!valid_prefix("rbfst1001_0a1b2c3_", 1001));
        assert!(!valid_prefix("rbfst1001_0A1B2C3D_", 1001));
        assert!(!valid_prefix("rbfst1001_0a1b2c3d", 1001));
        assert!(!valid_prefix("", 0));
    }

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("rbfst-ipcfiles-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_home_is_private_and_its_prefix_is_stable() {
        let root = scratch("home");
        let a = setup_home(&root).unwrap();
        let b = setup_home(&root).unwrap();
        assert_eq!(a.prefix(), b.prefix(), "two processes of one user meet");
        assert!(valid_prefix(a.prefix(), euid()));
        let m = std::fs::metadata(&root).unwrap();
        assert_eq!(m.mode() & 0o777, 0o700);
        assert_eq!(std::fs::metadata(a.prefix_file()).unwrap().mode() & 0o777, 0o600);
        assert_eq!(a.config().global.prefix.to_string(), a.prefix());
        assert!(a.config().global.root_path().to_string().starts_with(&root.display().to_string()));
        // An own directory left open is closed again; an own corrupt prefix file is replaced.
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o755)).unwrap();
        std::fs::write(a.prefix_file(), "garbage").unwrap();
        let c = setup_home(&root).unwrap();
        assert_eq!(std::fs::metadata(&root).unwrap().mode() & 0o777, 0o700);
        assert!(valid_prefix(c.prefix(), euid()));
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn a_symlinked_root_or_a_file_is_refused_by_name() {
        let root = scratch("link");
        std::os::unix::fs::symlink("/tmp", &root).unwrap();
        let e = setup_home(&root).unwrap_err().to_string();
        assert!(e.contains(&root.display().to_string()) && e.contains("symbolic link"), "{e}");
        std::fs::remove_file(&root).unwrap();
        std::fs::write(&root, "x").unwrap();
        let e = setup_home(&root).unwrap_err().to_string();
        assert!(e.contains("not a directory") && e.contains("rm -rf"), "{e}");
        std::fs::remove_file(&root).unwrap();
    }

    #[test]
    fn a_directory_of_another_user_is_refused_with_owner_and_fix() {
        let root = scratch("foreign");
        std::fs::create_dir(&root).unwrap();
        if euid() != 0 {
            eprintln!("skipped: needs root to chown a directory to another user");
            return;
        }
        std::os::unix::fs::lchown(&root, Some(65534), Some(65534)).unwrap();
        let e = setup_home(&root).unwrap_err().to_string();
        assert!(e.contains(&format!("iceoryx2 directory {} is not usable", root.display())), "{e}");
        assert!(e.contains("belongs to uid 65534 (mode 0") && e.contains("runs as uid 0"), "{e}");
        assert!(e.contains(&format!("sudo rm -rf {}", root.display())) && e.contains(IPC_DIR_ENV), "{e}");
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn a_foreign_file_under_the_prefix_is_named_with_its_owner() {
        let root = scratch("shm");
        let home = setup_home(&root).unwrap();
        let shm = scratch("fakeshm");
        std::fs::create_dir_all(&shm).unwrap();
        std::fs::write(shm.join(format!("{}node.0_10_0.global_mgmt", home.prefix())), "").unwrap();
        std::fs::write(shm.join("iox2_other"), "").unwrap();
        assert_eq!(check_shm(&home, &shm), Ok(()), "own files and other prefixes are fine");
        if euid() == 0 {
            let planted = shm.join(format!("{}planted", home.prefix()));
            std::fs::write(&planted, "").unwrap();
            std::os::unix::fs::lchown(&planted, Some(65534), Some(65534)).unwrap();
            let e = check_shm(&home, &shm).unwrap_err().to_string();
            assert!(e.contains(&planted.display().to_string()) && e.contains("uid 65534"), "{e}");
            assert!(e.contains(&format!("rm {}", home.prefix_file().display())), "{e}");
        } else {
            eprintln!("skipped the foreign-owner case: needs root to chown");
        }
        let _ = std::fs::remove_dir_all(&root);
        let _ = std::fs::remove_dir_all(&shm);
    }
}
