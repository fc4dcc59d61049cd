//! What both firmwares share with the host through QEMU: semihosting lines without
//! `core::fmt` (keeps float formatting out of the binary), the exit status, and the profile
//! markers `mcu_data profile` finds in QEMU's exec log.

use cortex_m_semihosting::{debug, hio};

/// Marks the start of a profiled section: the instruction `movw r12, #0xb0b0`. (Instructions,
/// not functions: LTO may inline or drop a marker function.)
#[inline(always)]
pub fn profile_begin() {
    // SAFETY: writes only r12, declared clobbered (caller-saved, stacked on exception entry).
    unsafe { core::arch::asm!("movw r12, #0xb0b0", out("r12") _, options(nomem, nostack, preserves_flags)) };
}

/// Marks the end of a profiled section: `movw r12, #0xe0e0`.
#[inline(always)]
pub fn profile_end() {
    // SAFETY: as above.
    unsafe { core::arch::asm!("movw r12, #0xe0e0", out("r12") _, options(nomem, nostack, preserves_flags)) };
}

/// Fixed-size line buffer: words, hex and decimal fields (each firmware uses some of them).
#[allow(dead_code)]
pub struct Line {
    buf: [u8; 256],
    len: usize,
}

#[allow(dead_code)]
impl Line {
    /// A line starting with `tag`.
    pub fn new(tag: &[u8]) -> Self {
        let mut l = Line { buf: [0; 256], len: 0 };
        l.bytes(tag);
        l
    }
    /// Raw bytes (dropped past the buffer's end).
    pub fn bytes(&mut self, b: &[u8]) {
        for &c in b {
            if self.len < self.buf.len() {
                self.buf[self.len] = c;
                self.len += 1;
            }
        }
    }
    /// ` w`.
    pub fn word(&mut self, w: &str) -> &mut Self {
        self.bytes(b" ");
        self.bytes(w.as_bytes());
        self
    }
    /// ` xxxxxxxx`, eight hex digits.
    pub fn hex(&mut self, x: u32) -> &mut Self {
        let mut d = [0u8; 9];
        d[0] = b' ';
        for i in 0..8 {
            let n = ((x >> (28 - 4 * i)) & 0xF) as u8;
            d[1 + i] = if n < 10 { b'0' + n } else { b'a' + n - 10 };
        }
        self.bytes(&d);
        self
    }
    /// ` x` in decimal.
    pub fn dec(&mut self, x: u32) -> &mut Self {
        self.bytes(b" ");
        self.digits(x as u64);
        self
    }
    /// ` k=x` in decimal.
    pub fn kv(&mut self, k: &[u8], x: u64) -> &mut Self {
        self.bytes(b" ");
        self.bytes(k);
        self.bytes(b"=");
        self.digits(x);
        self
    }
    fn digits(&mut self, mut x: u64) {
        let mut d = [0u8; 20];
        let mut i = d.len();
        loop {
            i -= 1;
            d[i] = b'0' + (x % 10) as u8;
            x /= 10;
            if x == 0 {
                break;
            }
        }
        self.bytes(&d[i..]);
    }
    /// Ends the line and writes it; a failed write is a failed run.
    pub fn send(&mut self, out: &mut hio::HostStream) {
        self.bytes(b"\n");
        if out.write_all(&self.buf[..self.len]).is_err() {
            exit(false);
        }
    }
}

/// Ends the run under QEMU with its status.
pub fn exit(ok: bool) -> ! {
    debug::exit(if ok { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    loop {
        cortex_m::asm::bkpt();
    }
}

/// `msg` on the host's stderr, then a failed exit.
pub fn fail(msg: &[u8]) -> ! {
    if let Ok(mut out) = hio::hstderr() {
        let _ = out.write_all(msg);
        let _ = out.write_all(b"\n");
    }
    exit(false)
}
