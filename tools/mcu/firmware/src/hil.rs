//! The rbfst controller core closing the loop on a Cortex-M4F (QEMU `mps2-an386`): state
//! frames from the plant arrive on UART0, each is stepped through the f32 RBF-STSMC, and the
//! torque frame goes back (`rbfst-link`; tools/mcu/run-hil, docs/mcu.md "Closing the loop").
//!
//! - The UART0 receive interrupt feeds the bytes to the resynchronising decoder; a whole state
//!   frame lands in a one-frame mailbox (the newest wins). The loop in thread mode sleeps
//!   (`wfi`) until the mailbox holds a frame: the tick is the arrival of a state frame.
//! - Timer 0 keeps the time (25 MHz); SysTick interrupts at 10 kHz (25 MHz / 2 500) wake the
//!   loop to a tenth of a period for the watchdog: no state 1.5 periods after the previous one
//!   (500 ms in lockstep) is a missing frame, answered with the core's safe torque (zero,
//!   `SAFE_TORQUE | MISSING_STATE`) for the seq that was due.
//! - A frame refused by its CRC is answered at once with the safe torque (`BAD_FRAME`) for the
//!   seq that was due. Both are counted. A repeated state (a host may re-send one whose answer
//!   it did not get) is answered with the frame already sent: the core never steps twice.
//!
//! Over semihosting it prints `rbfst-mcu-hil 1 <robot> <trajectory>` at boot and, at the
//! plant's end-of-run frame (answered with the safe torque of `deactivate`), one line of
//! counters (`hil key=value ...`), then exits.
#![no_std]
#![no_main]

use core::cell::{Cell, RefCell};

use cortex_m::interrupt::{self, Mutex};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::NVIC;
use cortex_m_rt::{entry, exception, ExceptionFrame};
use cortex_m_semihosting::hio;
use rbfst_controller::controller::flags as core_flags;
use rbfst_controller::{JointController, JointVec, Quintic, Reference, Sinusoid, State, Trajectory, NJ};
use rbfst_link::{link_flags, state_flags, Decoded, Decoder, DecoderStats, Frame, Hello, StateFrame, TorqueFrame};

mod host;
mod scenario;
mod timer;
use host::{exit, fail, profile_begin, profile_end, Line};
mod uart;
use scenario::{configure, data, model, same_str, Ctrl};

/// The board's system clock (SysTick, timer 0), Hz.
const SYSTICK_HZ: u32 = 25_000_000;
/// SysTick ticks per interrupt (10 kHz: the watchdog's resolution, 0.1 ms).
const TICKS_PER_IRQ: u32 = SYSTICK_HZ / 10_000;
/// The control period the scenario was generated for, clock ticks.
const PERIOD_TICKS: u32 = (data::PERIOD_NS as u64 * SYSTICK_HZ as u64 / 1_000_000_000) as u32;
/// The watchdog: a state frame is missing 1.5 periods after the previous one.
const WATCHDOG_TICKS: u32 = PERIOD_TICKS + PERIOD_TICKS / 2;
/// In lockstep the plant sends the next state as soon as it has the answer, and no sooner: a
/// state is missing after 500 ms (far beyond any scheduling delay of the host: a spurious safe
/// torque would end the run's bit-exactness).
const LOCKSTEP_WATCHDOG_TICKS: u32 = SYSTICK_HZ / 2;

/// What the receive interrupt hands to the loop.
struct Mailbox {
    decoder: Decoder,
    /// The newest whole state frame not yet taken.
    state: Option<StateFrame>,
    /// CRC errors not yet answered.
    bad_frames: u32,
    /// Bytes lost because the previous one was not read in time.
    overruns: u32,
    /// SysTick ticks spent in the receive interrupt (decoding included).
    rx_ticks: u64,
}

static MAILBOX: Mutex<RefCell<Mailbox>> = Mutex::new(RefCell::new(Mailbox { decoder: Decoder::new(), state: None, bad_frames: 0, overruns: 0, rx_ticks: 0 }));

/// The time base extended to 64 bits (timer 0 wraps every 171.8 s; the loop reads it at
/// least every SysTick interrupt).
static CLOCK: Mutex<Cell<u64>> = Mutex::new(Cell::new(0));

/// Timer ticks (40 ns, the 25 MHz clock) since boot. Real-time safe.
fn now_ticks() -> u64 {
    interrupt::free(|cs| {
        let c = CLOCK.borrow(cs);
        let t = c.get() + timer::now().wrapping_sub(c.get() as u32) as u64;
        c.set(t);
        t
    })
}

/// The desired trajectory of the generated scenario, in f64 as the host evaluates it.
enum Desired {
    Quintic(Quintic<f64>),
    Sine(Sinusoid<f64>),
}

impl Desired {
    fn of_scenario() -> Self {
        if same_str(data::TRAJECTORY, "sine") {
            Desired::Sine(Sinusoid::paper())
        } else {
            Desired::Quintic(Quintic::paper())
        }
    }
    /// The reference at tick k, cast to f32 (t = k x period in f64, as the plant's tick time).
    fn at_tick(&self, tick: u32) -> Reference<f32> {
        let t = tick as f64 * (data::PERIOD_NS as f64 / 1e9);
        let r = match self {
            Desired::Quintic(x) => x.sample(t),
            Desired::Sine(x) => x.sample(t),
        };
        let c = |v: &JointVec<f64>| v.map(|x| x as f32);
        Reference { q: c(&r.q), qd: c(&r.qd), qdd: c(&r.qdd) }
    }
}

/// The loop's counters and the link's state.
#[derive(Default)]
struct Counters {
    answered: u32,
    missing: u32,
    bad_answered: u32,
    work_max: u32,
    work_sum: u64,
}

/// The control loop: the controller, the trajectory, where the link stands.
struct Loop {
    ctrl: &'static mut Ctrl,
    desired: Desired,
    active: bool,
    lockstep: bool,
    /// The seq and tick of the last state answered (by the law or the safe torque).
    last_seq: u32,
    last_tick: u32,
    /// When the watchdog next fires, clock ticks.
    watchdog_at: u64,
    /// The last torque frame sent: sent again for a repeated state (a host may re-send a
    /// state whose answer was lost), so that a repeat never steps the core twice.
    last_frame: Option<[u8; rbfst_link::TORQUE_LEN]>,
    repeats: u32,
    n: Counters,
}

impl Loop {
    /// Steps the core on state frame `f` and sends its torque frame. Real-time safe.
    fn on_state(&mut self, f: &StateFrame, t0: u64) {
        if let (true, Some(b)) = (self.active && f.seq == self.last_seq, &self.last_frame) {
            uart::send(b);
            self.repeats += 1;
            return;
        }
        self.lockstep = f.flags & state_flags::LOCKSTEP != 0;
        let t = (f.tick as f64 * (data::PERIOD_NS as f64 / 1e9)) as f32;
        let state = State { q: JointVec::from(f.q), qd: JointVec::from(f.qd) };
        if !self.active {
            self.ctrl.activate(t, &state);
            self.active = true;
        }
        let r = self.desired.at_tick(f.tick);
        let out = self.ctrl.step(t, &state, &r);
        let work = (now_ticks() - t0) as u32;
        let frame = TorqueFrame { seq: f.seq, tick: f.tick, tau: out.tau.into(), s: out.report.s.into(), weight_norm: out.report.weight_norm, flags: out.report.flags, work_ticks: work };
        let bytes = frame.encode();
        uart::send(&bytes);
        profile_end();
        self.last_frame = Some(bytes);
        let all = (now_ticks() - t0) as u32;
        self.n.answered += 1;
        self.n.work_max = self.n.work_max.max(all);
        self.n.work_sum += all as u64;
        self.mark_answered(f.seq, f.tick, t0);
    }

    /// The core's safe torque for the state that was due (seq after the last answered), with
    /// the link's reason. Real-time safe.
    fn send_safe(&mut self, why: u32, now: u64) {
        let (seq, tick) = (self.last_seq.wrapping_add(1), self.last_tick.wrapping_add(1));
        let z = [0.0f32; NJ];
        let frame = TorqueFrame { seq, tick, tau: z, s: z, weight_norm: 0.0, flags: core_flags::SAFE_TORQUE | core_flags::INTEGRATION_SKIPPED | why, work_ticks: 0 };
        let bytes = frame.encode();
        uart::send(&bytes);
        self.last_frame = Some(bytes);
        self.mark_answered(seq, tick, now);
    }

    fn watchdog_ticks(&self) -> u64 {
        if self.lockstep {
            LOCKSTEP_WATCHDOG_TICKS as u64
        } else {
            WATCHDOG_TICKS as u64
        }
    }

    fn mark_answered(&mut self, seq: u32, tick: u32, at: u64) {
        self.last_seq = seq;
        self.last_tick = tick;
        self.watchdog_at = at + self.watchdog_ticks();
    }

    /// A state frame that has not come 1.5 periods after the last one (500 ms in lockstep):
    /// the safe torque for it, and the watchdog rearmed one period later.
    fn watchdog(&mut self, now: u64) {
        if self.active && now >= self.watchdog_at {
            self.n.missing += 1;
            let due = self.watchdog_at - self.watchdog_ticks() + if self.lockstep { self.watchdog_ticks() } else { PERIOD_TICKS as u64 };
            self.send_safe(link_flags::MISSING_STATE, due);
        }
    }
}

/// The next thing for the loop: a state frame, CRC errors to answer, or neither (after a
/// `wfi` that an interrupt ended). Real-time safe.
fn next_event() -> (Option<StateFrame>, u32) {
    interrupt::free(|cs| {
        let mut m = MAILBOX.borrow(cs).borrow_mut();
        if m.state.is_none() && m.bad_frames == 0 {
            // Wakes on the pending interrupt, which runs once `free` re-enables interrupts.
            cortex_m::asm::wfi();
        }
        let bad = core::mem::take(&mut m.bad_frames);
        (m.state.take(), bad)
    })
}

#[entry]
fn main() -> ! {
    let Ok(mut out) = hio::hstdout() else { exit(false) };
    let ctrl = configure().unwrap_or_else(|e| fail(e));
    // SAFETY: the only place the core peripherals are taken.
    let mut cp = unsafe { cortex_m::Peripherals::steal() };
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(TICKS_PER_IRQ - 1);
    cp.SYST.clear_current();
    cp.SYST.enable_interrupt();
    cp.SYST.enable_counter();
    timer::init();
    uart::init();
    let _ = out.write_all(b"rbfst-mcu-hil 1 ");
    let _ = out.write_all(model::ROBOT.as_bytes());
    let _ = out.write_all(b" ");
    let _ = out.write_all(data::TRAJECTORY.as_bytes());
    let _ = out.write_all(b"\n");
    // SAFETY: the handler (DefaultHandler, IRQ 0) touches only the mailbox, under a critical section.
    unsafe { NVIC::unmask(uart::Uart0Rx) };
    let hello = Hello { robot_hash: rbfst_link::robot_hash(model::ROBOT), nodes: scenario::N as u32, period_ns: data::PERIOD_NS, firmware_flags: 1 };
    uart::send(&hello.encode());

    let mut lp = Loop { ctrl, desired: Desired::of_scenario(), active: false, lockstep: false, last_seq: 0, last_tick: 0, watchdog_at: u64::MAX, last_frame: None, repeats: 0, n: Counters::default() };
    loop {
        let (state, bad) = next_event();
        let now = now_ticks();
        if let Some(f) = state {
            if f.flags & state_flags::END_OF_RUN != 0 {
                // Deactivate; the answer (the safe torque, INACTIVE) tells the plant that the
                // end was received, so it keeps the link open until then.
                let out = lp.ctrl.deactivate();
                let z = [0.0f32; NJ];
                uart::send(&TorqueFrame { seq: f.seq, tick: f.tick, tau: out.tau.into(), s: z, weight_norm: 0.0, flags: out.report.flags, work_ticks: 0 }.encode());
                break;
            }
            lp.on_state(&f, now);
        } else if bad > 0 && lp.active {
            lp.n.bad_answered += 1;
            lp.send_safe(link_flags::BAD_FRAME, now);
        }
        lp.watchdog(now_ticks());
    }
    report(&mut out, &lp.n, lp.repeats);
    exit(true)
}

/// The counters, one line: `hil answered=.. missing=.. ...`. Not real-time relevant (end).
fn report(out: &mut hio::HostStream, n: &Counters, repeats: u32) {
    let (s, overruns, rx_ticks): (DecoderStats, u32, u64) = interrupt::free(|cs| {
        let m = MAILBOX.borrow(cs).borrow();
        (m.decoder.stats(), m.overruns, m.rx_ticks)
    });
    let mut l = Line::new(b"hil");
    l.kv(b"answered", n.answered as u64).kv(b"missing", n.missing as u64).kv(b"bad_answered", n.bad_answered as u64).kv(b"repeats", repeats as u64);
    l.kv(b"frames", s.frames as u64).kv(b"crc_errors", s.crc_errors as u64).kv(b"resyncs", s.resyncs as u64).kv(b"bytes_discarded", s.bytes_discarded as u64);
    l.kv(b"overruns", overruns as u64).kv(b"rx_ticks", rx_ticks).kv(b"work_max_ticks", n.work_max as u64).kv(b"work_sum_ticks", n.work_sum);
    l.send(out);
}

/// Wakes the loop from `wfi` 10 000 times a second: the watchdog's resolution.
#[exception]
fn SysTick() {}

/// Every device interrupt lands here (cortex-m-rt without a device crate); IRQ 0 is UART0's
/// receive interrupt: its byte goes to the decoder, a whole state frame to the mailbox.
#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    if irqn != 0 {
        return;
    }
    let t0 = now_ticks();
    interrupt::free(|cs| {
        let mut m = MAILBOX.borrow(cs).borrow_mut();
        let Mailbox { decoder, state, bad_frames, overruns, .. } = &mut *m;
        // Cleared before the reads: a byte that arrives after the last read raises it again.
        uart::clear_rx_interrupt();
        while let Some(b) = uart::try_read(overruns) {
            if decoder.buffered() == 0 {
                // A frame may start here: the tick's profile window opens (ended in `on_state`).
                profile_begin();
            }
            decoder.push(b, &mut |e| match e {
                Decoded::Frame(Frame::State(f)) => *state = Some(f),
                Decoded::Frame(_) => {}
                Decoded::CrcError => *bad_frames += 1,
            });
        }
        m.rx_ticks += now_ticks() - t0;
    });
}

#[exception]
unsafe fn HardFault(_ef: &ExceptionFrame) -> ! {
    fail(b"hard fault")
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    fail(b"panic")
}
