//! The rbfst controller core on a Cortex-M4F, under QEMU's `mps2-an386`.
//!
//! Builds the f32 RBF-STSMC (N = 120, the nominal model of the arm of the generated data,
//! default the UR10, its scenario's gains, the host's k-means centres),
//! replays the recorded state samples of [`data`] through `activate` + `step`, and prints over
//! semihosting, one line each:
//!
//! ```text
//! rbfst-mcu 1 <n_samples> <start_step> <controller_bytes>
//! robot <name>                                    (the arm of the generated data)
//! calib <instructions> <systick_ticks> <overhead_ticks>
//! s <k> <flags> <ticks> <tau_0> .. <tau_5>        (hex: flags, f32 bits of each tau)
//! stack <high_water_bytes> <stack_region_bytes>   (whole run, configure included)
//! stack_step <high_water_bytes>                    (the steps alone)
//! end
//! ```
//!
//! `ticks` are SysTick (core clock) ticks spent in `step` alone. Under `qemu -icount shift=0`
//! virtual time advances 1 ns per executed instruction, so ticks are instructions divided by
//! the (calibrated) instructions per tick; `calib` measures a loop of known length to get that
//! ratio and the cost of the two timer reads. The stack is painted with 0xCCCC_CCCC by
//! cortex-m-rt (`paint-stack`) before `main`; the high-water mark is the painted region's
//! lowest scrubbed word, measured from the top of the stack.
#![no_std]
#![no_main]

use core::sync::atomic::{compiler_fence, Ordering};

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use cortex_m_rt::{entry, exception, ExceptionFrame};
use cortex_m_semihosting::hio;
use rbfst_controller::rbf::RbfBasis;
use rbfst_controller::{JointController, JointVec, Reference, State, NJ};

mod host;
mod scenario;
use host::{exit, fail, profile_begin, profile_end, Line};
use scenario::{configure, data, model, Ctrl};

/// Runs `2 * n` instructions (`subs` + `bne` per iteration).
#[inline(never)]
fn spin(n: u32) {
    // SAFETY: register-only loop, touches no memory.
    unsafe {
        core::arch::asm!("1:", "subs {0}, {0}, #1", "bne 1b", inout(reg) n => _, options(nomem, nostack));
    }
}

/// SysTick ticks between two reads around `f` (the counter counts down, 24 bits).
#[inline(always)]
fn ticks<R>(f: impl FnOnce() -> R) -> (R, u32) {
    compiler_fence(Ordering::SeqCst);
    let a = SYST::get_current();
    compiler_fence(Ordering::SeqCst);
    let r = core::hint::black_box(f());
    compiler_fence(Ordering::SeqCst);
    let b = SYST::get_current();
    compiler_fence(Ordering::SeqCst);
    (r, a.wrapping_sub(b) & 0x00FF_FFFF)
}

fn joints(s: &[u32], offset: usize) -> JointVec<f32> {
    JointVec::from_fn(|i, _| f32::from_bits(s[offset + i]))
}

/// The lowest stack word that is no longer the paint (stack high-water mark = `hi` - this).
fn stack_low_water(lo: usize, hi: usize) -> usize {
    let mut p = lo;
    // SAFETY: aligned reads inside the stack region [_stack_end, _stack_start).
    while p < hi && unsafe { core::ptr::read_volatile(p as *const u32) } == cortex_m_rt::STACK_PAINT_VALUE {
        p += 4;
    }
    p
}

extern "C" {
    static _stack_start: u32;
    static _stack_end: u32;
}

#[entry]
fn main() -> ! {
    let Ok(mut out) = hio::hstdout() else { exit(false) };
    // SAFETY: the only place the core peripherals are taken.
    let mut syst = unsafe { cortex_m::Peripherals::steal() }.SYST;
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(0x00FF_FFFF);
    syst.clear_current();
    syst.enable_counter();

    let ctrl = configure().unwrap_or_else(|e| fail(e));
    Line::new(b"rbfst-mcu").dec(1).dec(data::SAMPLES.len() as u32).dec(data::START_STEP).dec(core::mem::size_of::<Ctrl>() as u32).send(&mut out);
    Line::new(b"robot").word(model::ROBOT).send(&mut out);

    // Does this machine model the DWT cycle counter? (QEMU 7.2's mps2-an386 does not: the
    // access faults, see docs/mcu.md.) Only with `--features probe-dwt`.
    #[cfg(feature = "probe-dwt")]
    {
        const DEMCR: *mut u32 = 0xE000_EDFC as *mut u32;
        const DWT_CTRL: *mut u32 = 0xE000_1000 as *mut u32;
        const DWT_CYCCNT: *const u32 = 0xE000_1004 as *const u32;
        // SAFETY: architecturally defined debug registers of the Cortex-M4.
        let (a, b) = unsafe {
            DEMCR.write_volatile(DEMCR.read_volatile() | 1 << 24);
            DWT_CTRL.write_volatile(DWT_CTRL.read_volatile() | 1);
            let a = DWT_CYCCNT.read_volatile();
            spin(1000);
            (a, DWT_CYCCNT.read_volatile())
        };
        Line::new(b"dwt").dec(a).dec(b).send(&mut out);
    }

    // Calibration: instructions per SysTick tick, and the cost of the timer reads.
    const SPIN: u32 = 100_000;
    let (_, spin_ticks) = ticks(|| spin(core::hint::black_box(SPIN)));
    let (_, overhead) = ticks(|| ());
    Line::new(b"calib").dec(2 * SPIN).dec(spin_ticks).dec(overhead).send(&mut out);

    // Stack used by configure (in-place construction: the model and gains temporaries), then
    // repaint what lies below the current stack pointer to measure the steps alone.
    let (lo, hi) = (core::ptr::addr_of!(_stack_end) as usize, core::ptr::addr_of!(_stack_start) as usize);
    let configure_stack = hi - stack_low_water(lo, hi);
    let sp = cortex_m::register::msp::read() as usize;
    let mut p = lo;
    while p < sp {
        // SAFETY: aligned words of the stack region below the stack pointer: unused (no interrupts).
        unsafe { core::ptr::write_volatile(p as *mut u32, cortex_m_rt::STACK_PAINT_VALUE) };
        p += 4;
    }

    for (k, s) in data::SAMPLES.iter().enumerate() {
        let t = f32::from_bits(s[0]);
        let state = core::hint::black_box(State { q: joints(s, 1), qd: joints(s, 1 + NJ) });
        let r = core::hint::black_box(Reference { q: joints(s, 1 + 2 * NJ), qd: joints(s, 1 + 3 * NJ), qdd: joints(s, 1 + 4 * NJ) });
        if k == 0 {
            ctrl.activate(t, &state);
        }
        profile_begin();
        let (tau, dt) = ticks(|| ctrl.step(t, &state, &r));
        profile_end();
        let mut l = Line::new(b"s");
        l.dec(k as u32).hex(tau.report.flags).dec(dt);
        for i in 0..NJ {
            l.hex(tau.tau[i].to_bits());
        }
        l.send(&mut out);
    }

    let step_stack = hi - stack_low_water(lo, hi);
    Line::new(b"stack").dec(configure_stack.max(step_stack) as u32).dec((hi - lo) as u32).send(&mut out);
    Line::new(b"stack_step").dec(step_stack as u32).send(&mut out);

    // Basis probes (data::PROBES, some far from the centres): test code, after the stack
    // measurement (which is the configure's and the steps').
    basis_probes(ctrl, &mut out);

    Line::new(b"end").send(&mut out);
    exit(true)
}

/// `activations_into` on each of data::PROBES through the same basis kernel as the steps;
/// prints "b probe fnv1a(Phi bits) ||Phi||^2-bits zeros" for run-qemu to compare with the
/// host. Not inlined: its N-vectors stay out of main's frame (the steps' stack).
#[inline(never)]
fn basis_probes(ctrl: &Ctrl, out: &mut hio::HostStream) {
    for (k, x) in data::PROBES.iter().enumerate() {
        let q = JointVec::<f32>::from_fn(|i, _| f32::from_bits(x[i]));
        let qd = JointVec::<f32>::from_fn(|i, _| f32::from_bits(x[NJ + i]));
        let mut phi = ctrl.basis().activations(&q, &qd);
        let sq = ctrl.basis().activations_into(&q, &qd, &mut phi);
        let mut h: u32 = 0x811c_9dc5;
        let mut zeros = 0u32;
        for p in phi.iter() {
            for b in p.to_bits().to_le_bytes() {
                h = (h ^ b as u32).wrapping_mul(0x0100_0193);
            }
            zeros += (*p == 0.0) as u32;
        }
        Line::new(b"b").dec(k as u32).hex(h).hex(sq.to_bits()).dec(zeros).send(out);
    }
}

#[exception]
unsafe fn HardFault(_ef: &ExceptionFrame) -> ! {
    fail(b"hard fault")
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    fail(b"panic")
}
