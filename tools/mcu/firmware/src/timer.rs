//! The CMSDK APB timer 0 of the MPS2 boards (QEMU's `cmsdk-apb-timer`; ARM DDI 0479) at
//! 0x4000_0000, free-running at the 25 MHz system clock: the firmware's time base.

use core::ptr::{read_volatile, write_volatile};

const BASE: usize = 0x4000_0000;
const CTRL: usize = BASE;
const VALUE: usize = BASE + 0x04;
const RELOAD: usize = BASE + 0x08;
const CTRL_ENABLE: u32 = 1 << 0;

/// Starts the timer counting down from 2^32 - 1, reloading there (wraps every 171.8 s). Not
/// real-time relevant (boot).
pub fn init() {
    // SAFETY: timer 0's registers, a device always present on this board.
    unsafe {
        write_volatile(RELOAD as *mut u32, u32::MAX);
        write_volatile(VALUE as *mut u32, u32::MAX);
        write_volatile(CTRL as *mut u32, CTRL_ENABLE);
    }
}

/// Ticks (40 ns) since `init`, modulo 2^32: differences with `wrapping_sub` are exact below
/// 171.8 s. Real-time safe.
pub fn now() -> u32 {
    // SAFETY: as in `init`.
    !unsafe { read_volatile(VALUE as *const u32) }
}
