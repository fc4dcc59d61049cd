//! What the rbfst plant and controller exchange: the `#[repr(C)]` samples with their layout
//! version and flags, and the names of the services that carry them. Depends on nothing heavy
//! (no iceoryx2 runtime, no configuration), so any tool that reads or writes samples can use it.
pub mod names;
pub mod samples;

/// `eprintln!` in one `write(2)`: the line is formatted first, then written whole. `std`'s
/// `eprintln!` writes the unbuffered stderr piece by piece, so lines of the plant and the
/// controller, which share `rbfst run`'s stderr, could interleave mid-line (a CI log had
/// `plant: injecting controller: late answer to tick 5030 ...`). A pipe write of at most
/// PIPE_BUF (4096) bytes is atomic. The processes import it as `eprintln`. Allocates: for
/// the non-real-time threads (no real-time loop logs).
#[macro_export]
macro_rules! eprintln_line {
    ($($arg:tt)*) => {{
        let mut line = ::std::format!($($arg)*);
        line.push('\n');
        let _ = ::std::io::Write::write_all(&mut ::std::io::stderr().lock(), line.as_bytes());
    }};
}
