//! Output paths, checked before a run starts and written with a fallback after it: a run that
//! took minutes is never lost to a typo in `--summary`, a read-only directory or a full disk.
//! Not RT-safe (file-system work); call before the loop and after it.

use std::io::Write;
use std::path::{Path, PathBuf};

/// An output path that cannot be written, named by the flag that gave it.
#[derive(Debug, thiserror::Error)]
#[error("{flag} {path}: {reason}")]
pub struct OutputError {
    /// The flag (or config key) that named the path.
    pub flag: String,
    /// The path as given.
    pub path: String,
    /// Why it cannot be written.
    pub reason: String,
}

fn refuse(flag: &str, path: &Path, reason: impl Into<String>) -> OutputError {
    OutputError { flag: flag.to_owned(), path: path.display().to_string(), reason: reason.into() }
}

/// Checks that `path` can be written as a file: its directory exists, it is not a directory,
/// and a file can be created (or opened for writing) there. A file this creates is removed
/// again; an existing one is left as it was.
pub fn check_output_file(flag: &str, path: &Path) -> Result<(), OutputError> {
    if path.as_os_str().is_empty() {
        return Err(refuse(flag, path, "an empty path"));
    }
    if path.is_dir() {
        return Err(refuse(flag, path, "is a directory; give a file name"));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !parent.is_dir() {
        return Err(refuse(flag, path, format!("the directory {} does not exist", parent.display())));
    }
    let existed = path.exists();
    match std::fs::OpenOptions::new().append(true).create(true).open(path) {
        Ok(_) => {
            if !existed {
                let _ = std::fs::remove_file(path);
            }
            Ok(())
        }
        Err(e) => Err(refuse(flag, path, format!("cannot be written ({e})"))),
    }
}

/// Checks that `dir` can hold output files: created if missing, and a file can be made in it.
pub fn check_output_dir(flag: &str, dir: &Path) -> Result<(), OutputError> {
    if dir.exists() && !dir.is_dir() {
        return Err(refuse(flag, dir, "exists and is not a directory"));
    }
    std::fs::create_dir_all(dir).map_err(|e| refuse(flag, dir, format!("cannot be created ({e})")))?;
    let probe = dir.join(format!(".rbfst-write-check-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(refuse(flag, dir, format!("no file can be written in it ({e})"))),
    }
}

/// Where [`write_or_fallback`] put the contents.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Written {
    /// At the path asked for.
    AtPath,
    /// The path failed (the error is given); the contents went to standard output.
    Stdout(String),
}

/// Writes `contents` to `path`; if that fails (a full disk, a directory removed during the
/// run), writes them to standard output instead and says so on standard error, so the run's
/// result is not lost. Errors only when both fail.
pub fn write_or_fallback(flag: &str, path: &Path, contents: &str) -> Result<Written, OutputError> {
    match std::fs::write(path, contents) {
        Ok(()) => Ok(Written::AtPath),
        Err(e) => {
            let why = e.to_string();
            rbfst_wire::eprintln_line!("{flag} {}: writing failed ({why}); the contents follow on standard output", path.display());
            let mut out = std::io::stdout().lock();
            out.write_all(contents.as_bytes()).and_then(|()| out.flush()).map_err(|e2| refuse(flag, path, format!("writing failed ({why}), and so did standard output ({e2})")))?;
            Ok(Written::Stdout(why))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("rbfst-outputs-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn files_are_checked_without_leaving_anything() {
        let d = scratch("file");
        let p = d.join("s.json");
        check_output_file("--summary", &p).unwrap();
        assert!(!p.exists(), "the check leaves no file behind");
        std::fs::write(&p, "old").unwrap();
        check_output_file("--summary", &p).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old", "an existing file is left as it was");
        let e = check_output_file("--summary", &d.join("no/such/dir/s.json")).unwrap_err().to_string();
        assert!(e.starts_with("--summary ") && e.contains("no/such/dir") && e.contains("does not exist"), "{e}");
        let e = check_output_file("--trace", &d).unwrap_err().to_string();
        assert!(e.contains("is a directory"), "{e}");
        let e = check_output_file("--json", Path::new("/proc/rbfst-cannot-write")).unwrap_err().to_string();
        assert!(e.contains("cannot be written"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn directories_are_made_and_probed() {
        let d = scratch("dir");
        check_output_dir("--plots", &d.join("a/b")).unwrap();
        assert!(d.join("a/b").is_dir());
        std::fs::write(d.join("f"), "").unwrap();
        let e = check_output_dir("--out", &d.join("f")).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");
        let e = check_output_dir("--out", Path::new("/proc/rbfst-x")).unwrap_err().to_string();
        assert!(e.starts_with("--out /proc/rbfst-x"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_failed_write_falls_back_to_stdout() {
        // /dev/full: every write fails with ENOSPC, as on a full disk.
        let w = write_or_fallback("--summary", Path::new("/dev/full"), "{}\n").unwrap();
        assert!(matches!(w, Written::Stdout(ref e) if e.contains("No space left")), "{w:?}");
        let d = scratch("ok");
        assert_eq!(write_or_fallback("--summary", &d.join("s"), "x").unwrap(), Written::AtPath);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
