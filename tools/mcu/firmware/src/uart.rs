//! The CMSDK APB UART of the MPS2 boards (QEMU's `cmsdk-apb-uart`; ARM DDI 0479): UART0 at
//! 0x4000_4000, its receive interrupt IRQ 0. One byte each way, no FIFO.

use core::ptr::{read_volatile, write_volatile};

/// UART0's registers.
const BASE: usize = 0x4000_4000;
const DATA: usize = BASE;
const STATE: usize = BASE + 0x04;
const CTRL: usize = BASE + 0x08;
const INTSTATUS: usize = BASE + 0x0C;
const BAUDDIV: usize = BASE + 0x10;

const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const STATE_RX_OVERRUN: u32 = 1 << 3;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;
const CTRL_RX_INT_EN: u32 = 1 << 3;
const INT_RX: u32 = 1 << 1;

/// UART0's receive interrupt on the MPS2 AN385/AN386 (QEMU hw/arm/mps2.c: RX 0, TX 1).
#[derive(Clone, Copy)]
pub struct Uart0Rx;

// SAFETY: IRQ 0 is UART0's receive interrupt on this board.
unsafe impl cortex_m::interrupt::InterruptNumber for Uart0Rx {
    fn number(self) -> u16 {
        0
    }
}

fn read(reg: usize) -> u32 {
    // SAFETY: a register of UART0, a device that is always present on this board.
    unsafe { read_volatile(reg as *const u32) }
}

fn write(reg: usize, v: u32) {
    // SAFETY: as in `read`.
    unsafe { write_volatile(reg as *mut u32, v) }
}

/// Enables transmit, receive and the receive interrupt; the divider gives 25 MHz / 16 =
/// 1.5625 Mbaud (QEMU does not time the line; a board's divider is its own). Not real-time
/// relevant (boot).
pub fn init() {
    write(BAUDDIV, 16);
    write(CTRL, CTRL_TX_EN | CTRL_RX_EN | CTRL_RX_INT_EN);
}

/// Writes the bytes, waiting while the transmit register is full. Real-time safe: bounded by
/// the line's byte time (QEMU sends at once).
pub fn send(bytes: &[u8]) {
    for &b in bytes {
        while read(STATE) & STATE_TX_FULL != 0 {}
        write(DATA, b as u32);
    }
}

/// The received byte, if there is one; counts an overrun (a byte lost because the previous
/// was not read in time) in `overruns`. Real-time safe (interrupt handler).
pub fn try_read(overruns: &mut u32) -> Option<u8> {
    let st = read(STATE);
    if st & STATE_RX_OVERRUN != 0 {
        *overruns += 1;
        write(STATE, STATE_RX_OVERRUN);
    }
    if st & STATE_RX_FULL == 0 {
        return None;
    }
    Some(read(DATA) as u8)
}

/// Clears the receive interrupt (after the byte was read). Real-time safe.
pub fn clear_rx_interrupt() {
    write(INTSTATUS, INT_RX);
}
