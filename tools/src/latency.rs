//! The measuring pieces of `rbfst latency` (see `cmd_latency.rs` for the command and
//! docs/latency.md for the method):
//!
//! - the **floor**: a bare iceoryx2 ping-pong between two processes, paced exactly like the
//!   plant (absolute-deadline ticks, ping stamped right after the wake-up, pong awaited until
//!   shortly before the next deadline), with samples of the sizes of `StateSample` (144 B) and
//!   `TorqueSample` (152 B), the same service type ([`RtIpc`]), the same service settings, the
//!   same wait (event listener or bounded busy poll) and the same real-time setup (pinning,
//!   SCHED_FIFO, mlockall, `/dev/cpu_dma_latency`) as the plant and the controller. No rbfst
//!   code runs in it: no validation, no dynamics, no control law, no statistics thread.
//! - the **bare timer**: the plant's absolute-deadline sleep ([`sleep_until_ns`]) alone, with
//!   the plant's real-time setup; its wake-up lateness.
//! - **cyclictest** (rt-tests): the machine's timer latency by the usual tool, installed with
//!   apt-get when missing.
//! - histograms passed between processes as JSON, percentile curves and the percentile plot
//!   (HdrHistogram style: x = percentile on a 1/(1-q) log axis), SVG and PNG.

use anyhow::{anyhow, bail, Context, Result};
use hdrhistogram::Histogram;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use plotters::coord::Shift;
use plotters::prelude::*;
use rbfst_ipc::rt::{self, now_ns, ns_histogram, sleep_until_ns, RtGrant, RtOptions};
use rbfst_ipc::transport::{create_node, Channel, EndpointConfig, RtIpc, WaitMode};
use rbfst_wire::eprintln_line as eprintln;
use rbfst_wire::samples::{StateSample, TorqueSample};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

type S = RtIpc;

/// The floor's plant → controller sample: the size and alignment of [`StateSample`].
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("rbfst::latency::Ping")]
pub struct Ping {
    seq: u64,
    stop: u64,
    data: [f64; 16],
}

/// The floor's controller → plant sample: the size and alignment of [`TorqueSample`].
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("rbfst::latency::Pong")]
pub struct Pong {
    seq: u64,
    data: [f64; 24],
}

const _: () = assert!(core::mem::size_of::<Ping>() == core::mem::size_of::<StateSample>());
const _: () = assert!(core::mem::align_of::<Ping>() == core::mem::align_of::<StateSample>());
const _: () = assert!(core::mem::size_of::<Pong>() == core::mem::size_of::<TorqueSample>());
const _: () = assert!(core::mem::align_of::<Pong>() == core::mem::align_of::<TorqueSample>());

/// The controller's wait timeout (controller/process: `WAIT`).
const PEER_WAIT: Duration = Duration::from_millis(50);

/// Real-time setup of a floor or timer process, chosen like the process it stands for.
#[derive(Clone, Copy, Debug)]
pub struct RtChoice {
    /// Pin (plant side: `plant_cpu`, default CPU 0; controller side: `controller_cpu`, default
    /// the last CPU: the defaults of `plant` and `controller`).
    pub pin: bool,
    /// The plant side's CPU when pinned (None: CPU 0).
    pub plant_cpu: Option<usize>,
    /// The controller side's CPU when pinned (None: the last CPU).
    pub controller_cpu: Option<usize>,
    /// SCHED_FIFO (unless busy polling), mlockall, /dev/cpu_dma_latency = 0.
    pub rt: bool,
    /// The wait strategy (busy polling stays SCHED_OTHER, as the plant and the controller do:
    /// a spinning SCHED_FIFO thread trips RT throttling; wake-ahead keeps SCHED_FIFO).
    pub wait: WaitMode,
    /// Send the event notify with each sample as the loop does (false: the busy floor
    /// without events, where nobody waits for one). In wake-ahead the notify follows the
    /// loop's rule: none while the peer says it spins.
    pub events: bool,
    /// Wake-ahead: LEAD, µs (None: measured, as the controller does).
    pub lead_us: Option<u32>,
}

fn ncpu() -> usize {
    core_affinity::get_core_ids().map(|v| v.len()).unwrap_or(1).max(1)
}

/// The plant's setup (plant/src/bin/plant.rs): CPU 0 (or `plant_cpu`), SCHED_FIFO 85.
pub fn setup_as_plant(who: &str, c: RtChoice) -> RtGrant {
    let fifo = (c.rt && c.wait != WaitMode::BusyPoll).then_some(85);
    rt::setup_realtime(who, &RtOptions { cpu: c.pin.then(|| c.plant_cpu.unwrap_or(0)), fifo_priority: fifo, mlockall: c.rt, cpu_dma_latency: c.rt })
}

/// The controller's setup (controller/process/src/main.rs): the last CPU (or
/// `controller_cpu`), SCHED_FIFO 80.
pub fn setup_as_controller(who: &str, c: RtChoice) -> RtGrant {
    let fifo = (c.rt && c.wait != WaitMode::BusyPoll).then_some(80);
    rt::setup_realtime(who, &RtOptions { cpu: c.pin.then(|| c.controller_cpu.unwrap_or(ncpu() - 1)), fifo_priority: fifo, mlockall: c.rt, cpu_dma_latency: c.rt })
}

/// How the event wait blocks on the listener.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ListenerWait {
    /// ppoll(2) on the listener's socket with the time left (an hrtimer timeout), then
    /// `Listener::try_wait` to consume the notifications when it became readable: the wait of
    /// `rbfst_ipc::transport` (the default).
    #[default]
    Poll,
    /// iceoryx2 0.10's `Listener::timed_wait` for every wait: a blocking `recvfrom` under
    /// `SO_RCVTIMEO`, which the kernel rounds up to whole jiffies (CONFIG_HZ=250: a 1 ms
    /// timeout returns after about 8 ms) and which blocks forever below 1 µs.
    Timed,
}

/// Blocks until `listener`'s socket is readable or `timeout` passes: ppoll(2), whose timeout
/// is an hrtimer (exact for SCHED_FIFO, the timer slack otherwise). Allocation-free.
pub fn wait_readable(listener: &Listener<S>, timeout: Duration) -> Result<bool> {
    // SAFETY: the descriptor stays open while `listener` lives; it is used at once, not kept.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    let ts = libc::timespec { tv_sec: timeout.as_secs() as libc::time_t, tv_nsec: timeout.subsec_nanos() as libc::c_long };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
    let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, core::ptr::null()) };
    if r < 0 {
        bail!("ppoll on the listener: {}", std::io::Error::last_os_error());
    }
    Ok(r > 0)
}

/// One side of the ping-pong: a publisher + notifier out, a subscriber + listener in, on two
/// [`Channel`]s built by the transport's own code (same node set-up, same service settings).
struct Side<Tx: ZeroCopySend + core::fmt::Debug + 'static, Rx: ZeroCopySend + core::fmt::Debug + 'static> {
    publisher: Publisher<S, Tx, ()>,
    notifier: Notifier<S>,
    subscriber: Subscriber<S, Rx, ()>,
    listener: Listener<S>,
    tx: Channel<Tx>,
    rx: Channel<Rx>,
    listener_wait: ListenerWait,
    _node: Node<S>,
}

fn open_side<Tx, Rx>(prefix: &str, tx: &str, rx: &str, listener_wait: ListenerWait) -> Result<Side<Tx, Rx>>
where
    Tx: ZeroCopySend + core::fmt::Debug + 'static,
    Rx: ZeroCopySend + core::fmt::Debug + 'static,
{
    let (node, _) = create_node("rbfst-latency", &EndpointConfig::default())?;
    let tx = Channel::<Tx>::open(&node, &format!("{prefix}/{tx}"), &format!("{prefix}/{tx}/event"), "Ping")?;
    let rx = Channel::<Rx>::open(&node, &format!("{prefix}/{rx}"), &format!("{prefix}/{rx}/event"), "Pong")?;
    Ok(Side { publisher: tx.publisher(prefix, "latency floor")?, notifier: tx.notifier()?, subscriber: rx.subscriber()?, listener: rx.listener()?, tx, rx, listener_wait, _node: node })
}

impl<Tx: ZeroCopySend + core::fmt::Debug + Copy, Rx: ZeroCopySend + core::fmt::Debug + Copy> Side<Tx, Rx> {
    fn peer_connected(&self) -> bool {
        self.tx.ports().subscribers >= 1 && self.rx.ports().publishers >= 1
    }

    fn wait_peer(&self, timeout: Duration) -> Result<()> {
        let t0 = Instant::now();
        while !self.peer_connected() {
            if t0.elapsed() > timeout {
                bail!("the floor's peer process did not connect within {timeout:?}");
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        Ok(())
    }

    /// Loan, write in place, send, then notify if `notify(now)` says so at the time read after
    /// the send (what `Outbox::send_with` does). Returns whether it notified.
    #[inline]
    fn send(&self, value: Tx, notify: impl FnOnce(u64) -> bool) -> Result<bool> {
        let sample = self.publisher.loan_uninit().map_err(|e| anyhow!("loan: {e:?}"))?;
        sample.write_payload(value).send().map_err(|e| anyhow!("send: {e:?}"))?;
        let notified = notify(now_ns());
        if notified {
            self.notify()?;
        }
        Ok(notified)
    }

    fn notify(&self) -> Result<()> {
        self.notifier.notify().map(|_| ()).map_err(|e| anyhow!("notify: {e:?}"))
    }

    /// Sleeps until `deadline_ns` or until a sample is there (a notify cuts the ppoll short;
    /// a stale one is drained): `ControllerEndpoint::sleep_until_or_state`. True: the deadline.
    fn sleep_until_or_sample(&self, deadline_ns: u64) -> Result<bool> {
        loop {
            if self.subscriber.has_samples().map_err(|e| anyhow!("has_samples: {e:?}"))? {
                return Ok(false);
            }
            let now = now_ns();
            if now >= deadline_ns {
                return Ok(true);
            }
            if wait_readable(&self.listener, Duration::from_nanos(deadline_ns - now))? {
                self.listener.try_wait(|_| {}).map_err(|e| anyhow!("listener try_wait: {e:?}"))?;
            }
        }
    }

    /// Drains the subscriber; the newest sample for which `accept` holds.
    #[inline]
    fn drain(&self, accept: impl Fn(&Rx) -> bool) -> Result<Option<Rx>> {
        let mut latest = None;
        while let Some(s) = self.subscriber.receive().map_err(|e| anyhow!("receive: {e:?}"))? {
            let v: Rx = *s.payload();
            drop(s);
            if accept(&v) {
                latest = Some(v);
            }
        }
        Ok(latest)
    }

    /// Waits for an accepted sample until CLOCK_MONOTONIC `until_ns` (what
    /// `Inbox::wait_latest` does: drain, then block on the listener with the time left, or spin;
    /// in wake-ahead `on_spin_end` when the spin first ends, and one more spin if it woke the peer).
    #[inline]
    fn wait_until(&self, wait: WaitMode, until_ns: u64, accept: impl Fn(&Rx) -> bool + Copy, on_spin_end: impl FnOnce() -> Result<bool>) -> Result<Option<Rx>> {
        let mut spin_end = match wait {
            WaitMode::WakeAhead { spin_ns } => now_ns() + spin_ns,
            _ => 0,
        };
        let mut on_spin_end = Some(on_spin_end);
        loop {
            let now = now_ns();
            if let Some(v) = self.drain(accept)? {
                return Ok(Some(v));
            }
            if now >= until_ns {
                return Ok(None);
            }
            match wait {
                WaitMode::BusyPoll => core::hint::spin_loop(),
                WaitMode::WakeAhead { .. } if now < spin_end => core::hint::spin_loop(),
                WaitMode::Event | WaitMode::WakeAhead { .. } => {
                    if let (WaitMode::WakeAhead { spin_ns }, Some(f)) = (wait, on_spin_end.take()) {
                        if f()? {
                            spin_end = now_ns() + spin_ns;
                            continue;
                        }
                    }
                    let left = Duration::from_nanos(until_ns - now);
                    let r = match self.listener_wait {
                        // The transport's wait: block until readable or the time is up, then
                        // consume the notifications (a stale one just loops).
                        ListenerWait::Poll => match wait_readable(&self.listener, left) {
                            Ok(true) => self.listener.try_wait(|_| {}).map(|_| ()).map_err(|e| anyhow!("listener try_wait: {e:?}")),
                            Ok(false) => Ok(()),
                            Err(e) => Err(e),
                        },
                        // iceoryx2's own: SO_RCVTIMEO in whole jiffies, and 0 µs blocks forever.
                        ListenerWait::Timed => self.listener.timed_wait(|_| {}, left.max(Duration::from_micros(1))).map(|_| ()).map_err(|e| anyhow!("listener timed_wait: {e:?}")),
                    };
                    if let Err(e) = r {
                        if rt::STOP.load(Ordering::Relaxed) {
                            return Ok(None);
                        }
                        return Err(e);
                    }
                }
            }
        }
    }
}

/// What the floor's plant side measured.
pub struct FloorResult {
    /// Round trip: stamp after the wake-up → pong received, ns.
    pub rtt: Histogram<u64>,
    /// Wake-up lateness of the floor's own ticks, ns.
    pub lateness: Histogram<u64>,
    /// Ticks run.
    pub ticks: u64,
    /// Pongs not back before the next tick's wait ended (the loop would count a deadline miss).
    pub misses: u64,
    /// Wake-ahead: pings notified late (sent without the notify, not answered within the spin
    /// window).
    pub late_notifies: u64,
    /// The OS's grant.
    pub grant: RtGrant,
    /// CPU used by this side over its ticks, % of one core.
    pub cpu_percent: f64,
}

/// Ticks of a run of `duration_s` at `period_ns` (the plant's rule: ticks 0..=last).
pub fn last_tick(period_ns: u64, duration_s: f64) -> u64 {
    (duration_s / (period_ns as f64 / 1e9)).round() as u64
}

/// The floor's plant side: ticks on absolute deadlines like `plant_loop`, pings, waits for
/// the pong until `period/5` before the next deadline (the plant's margin: `plant_loop`).
///
/// `work_ns` > 0 spins that long after each ping before waiting (an experiment: the plant
/// integrates its dynamics there; `rbfst latency-peer floor-plant --work-ns N`).
pub fn floor_plant(prefix: &str, period_ns: u64, duration_s: f64, c: RtChoice, lw: ListenerWait, work_ns: u64) -> Result<FloorResult> {
    let side: Side<Ping, Pong> = open_side(prefix, "ping", "pong", lw)?;
    side.wait_peer(Duration::from_secs(30))?;
    let grant = setup_as_plant("latency floor (plant side)", c);
    let mut rtt = ns_histogram();
    let mut lateness = ns_histogram();
    let last = last_tick(period_ns, duration_s);
    let (mut ticks, mut misses, mut late_notifies) = (0u64, 0u64, 0u64);
    let start = now_ns() + 2 * period_ns;
    let cpu0 = (rt::process_cpu_ns(), now_ns());
    let mut result = Ok(());
    // Wake-ahead: the controller side's spin end, from its last pong (0: unknown).
    let mut peer_spin_end = 0u64;
    let wait = match c.wait {
        WaitMode::WakeAhead { .. } => WaitMode::WakeAhead { spin_ns: rbfst_ipc::wake::plant_spin_ns(period_ns) },
        w => w,
    };
    let spin_ns = match wait {
        WaitMode::WakeAhead { spin_ns } => spin_ns,
        _ => 0,
    };
    deadline_ticks(start, period_ns, last, &mut lateness, |k, t0| {
        let notify = move |now| notify_needed(c, peer_spin_end, now);
        let mut data = [0.0; 16];
        // The stamp and this side's spin end, for the peer's schedule and notify rule.
        (data[0], data[1]) = (f64::from_bits(t0), f64::from_bits(t0 + spin_ns));
        result = side.send(Ping { seq: k, stop: 0, data }, notify).and_then(|notified| {
            if work_ns > 0 {
                while now_ns() < t0 + work_ns {
                    core::hint::spin_loop();
                }
            }
            let until = if k < last { start + (k + 1) * period_ns - period_ns / 5 } else { t0 + 5 * period_ns };
            // Sent without the notify and not answered within the spin window: the peer's timer
            // was late, notify before blocking (`PlantEndpoint::wait_torque`'s rule).
            let late = || {
                if notified {
                    return Ok(false);
                }
                late_notifies += 1;
                side.notify().map(|_| true)
            };
            match side.wait_until(wait, until, move |p: &Pong| p.seq == k, late)? {
                Some(p) => {
                    rtt.saturating_record(now_ns().saturating_sub(t0).max(1));
                    peer_spin_end = p.data[0].to_bits();
                }
                None => misses += 1,
            }
            ticks += 1;
            Ok(())
        });
        result.is_ok()
    });
    result?;
    let cpu_percent = rt::cpu_percent(cpu0, (rt::process_cpu_ns(), now_ns()));
    side.send(Ping { seq: u64::MAX, stop: 1, data: [0.0; 16] }, |_| true)?;
    Ok(FloorResult { rtt, lateness, ticks, misses, late_notifies, grant, cpu_percent })
}

/// Whether a sample sent at `now` needs the notify: always with events in event and busy mode,
/// never in the busy floor without events; in wake-ahead unless the peer still spins then
/// (its spin end, `peer_spin_end_ns`, 0 when unknown), the loop's rule.
fn notify_needed(c: RtChoice, peer_spin_end_ns: u64, now: u64) -> bool {
    match c.wait {
        WaitMode::WakeAhead { .. } => now + rbfst_ipc::transport::NOTIFY_MARGIN_NS >= peer_spin_end_ns,
        _ => c.events,
    }
}

/// Sleeps to each absolute deadline `start + k * period_ns`, k = 0..=last, records the
/// wake-up lateness (ns) in `lateness`, and calls `tick(k, woken_ns)`; stops early at a stop
/// signal or when `tick` returns false. The plant's tick timing, shared by the floor and the
/// bare timer.
fn deadline_ticks(start: u64, period_ns: u64, last: u64, lateness: &mut Histogram<u64>, mut tick: impl FnMut(u64, u64) -> bool) {
    for k in 0..=last {
        if rt::STOP.load(Ordering::Relaxed) {
            break;
        }
        let deadline = start + k * period_ns;
        sleep_until_ns(deadline);
        let t0 = now_ns();
        lateness.saturating_record(t0.saturating_sub(deadline).max(1));
        if !tick(k, t0) {
            break;
        }
    }
}

/// The floor's controller side: waits for each ping (50 ms timeout, like the controller),
/// answers with a pong at once. Returns the number of pongs sent.
///
/// Wake-ahead: sleeps until LEAD before the next ping is due (or until the ping's late notify)
/// and spins from there, with the controller's own schedule ([`rbfst_ipc::wake`]); the pong
/// carries its next spin end. The floor's plant side notifies a ping late as the plant does.
pub fn floor_controller(prefix: &str, period_ns: u64, c: RtChoice, lw: ListenerWait) -> Result<u64> {
    let side: Side<Pong, Ping> = open_side(prefix, "pong", "ping", lw)?;
    side.wait_peer(Duration::from_secs(30))?;
    let _grant = setup_as_controller("latency floor (controller side)", c);
    let mut answered = 0u64;
    let wake = matches!(c.wait, WaitMode::WakeAhead { .. }).then(|| rbfst_ipc::wake::WakeAheadParams::new(period_ns, c.lead_us));
    let mut ws = rbfst_ipc::wake::WakeAheadState::default();
    loop {
        if rt::STOP.load(Ordering::Relaxed) {
            return Ok(answered);
        }
        let mut wait = c.wait;
        if let Some(p) = &wake {
            if let Some(target) = ws.next_wake_ns(p) {
                wait = WaitMode::WakeAhead { spin_ns: ws.spin_ns(p) };
                if target > now_ns() && side.sleep_until_or_sample(target)? {
                    ws.woke(p, target, now_ns());
                }
            }
        }
        let until = now_ns() + PEER_WAIT.as_nanos() as u64;
        match side.wait_until(wait, until, |_| true, || Ok(false))? {
            Some(p) if p.stop != 0 => return Ok(answered),
            Some(p) => {
                let mut data = [0.0; 24];
                if let Some(w) = &wake {
                    ws.observe(w, p.seq, p.data[0].to_bits(), 1, false);
                    data[0] = f64::from_bits(ws.next_wake_ns(w).map_or(0, |t| t + ws.spin_ns(w)));
                }
                let spin_end = p.data[1].to_bits();
                side.send(Pong { seq: p.seq, data }, move |now| notify_needed(c, spin_end, now))?;
                answered += 1;
            }
            None => {
                if side.rx.ports().publishers == 0 {
                    return Ok(answered);
                }
            }
        }
    }
}

/// The bare absolute-deadline timer: `sleep_until_ns` on consecutive deadlines with the
/// plant's setup; returns the wake-up lateness histogram (ns), the grant and the CPU the
/// sleeps and wake-ups alone cost (per cent of a core: the CPU floor of any sleeping wait).
pub fn timer_only(period_ns: u64, duration_s: f64, c: RtChoice) -> (Histogram<u64>, RtGrant, f64) {
    let grant = setup_as_plant("latency timer", c);
    let mut h = ns_histogram();
    let last = last_tick(period_ns, duration_s);
    let cpu0 = (rt::process_cpu_ns(), now_ns());
    deadline_ticks(now_ns() + 2 * period_ns, period_ns, last, &mut h, |_, _| true);
    let cpu_percent = rt::cpu_percent(cpu0, (rt::process_cpu_ns(), now_ns()));
    (h, grant, cpu_percent)
}

// ---- histograms as JSON ----------------------------------------------------------------------

/// A histogram as JSON: `[[value_ns, count], ...]` over its recorded buckets (exact at the
/// histogram's 3 significant digits).
pub fn hist_to_json(h: &Histogram<u64>) -> serde_json::Value {
    serde_json::Value::Array(h.iter_recorded().map(|v| serde_json::json!([v.value_iterated_to(), v.count_at_value()])).collect())
}

/// The inverse of [`hist_to_json`].
pub fn hist_from_json(v: &serde_json::Value) -> Result<Histogram<u64>> {
    let mut h = ns_histogram();
    for pair in v.as_array().context("histogram: expected an array of [value_ns, count]")? {
        let (Some(val), Some(n)) = (pair.get(0).and_then(|x| x.as_u64()), pair.get(1).and_then(|x| x.as_u64())) else {
            bail!("histogram: bad entry {pair}");
        };
        h.saturating_record_n(val.max(1), n);
    }
    Ok(h)
}

// ---- cyclictest ------------------------------------------------------------------------------

/// What cyclictest measured.
pub struct Cyclictest {
    /// Latency histogram, ns (cyclictest's 1 µs buckets; overflows recorded at its max).
    pub hist: Histogram<u64>,
    /// Samples beyond the histogram's range.
    pub overflows: u64,
    /// The command line run.
    pub command: String,
}

/// The cyclictest binary; installs rt-tests with apt-get when it is missing and `install`.
pub fn ensure_cyclictest(install: bool) -> Result<PathBuf> {
    let find = || -> Option<PathBuf> {
        let path = std::env::var_os("PATH").unwrap_or_default();
        std::env::split_paths(&path).chain([PathBuf::from("/usr/bin"), PathBuf::from("/usr/sbin")]).map(|d| d.join("cyclictest")).find(|p| p.is_file())
    };
    if let Some(p) = find() {
        return Ok(p);
    }
    if !install {
        bail!("cyclictest is not installed (Debian: apt-get install -y rt-tests)");
    }
    eprintln!("latency: cyclictest missing: apt-get update && apt-get install -y rt-tests");
    let ok = |c: &mut Command| c.status().map(|s| s.success()).unwrap_or(false);
    let _ = ok(Command::new("apt-get").arg("update").arg("-qq"));
    if !ok(Command::new("apt-get").args(["install", "-y", "-qq", "rt-tests"]).env("DEBIAN_FRONTEND", "noninteractive")) {
        bail!("could not install rt-tests with apt-get (needs root and the Debian archive); install it or pass --no-cyclictest");
    }
    find().context("rt-tests installed but no cyclictest binary found")
}

/// Runs cyclictest for `duration_s` with the timer's setup: one thread, interval = the period,
/// SCHED_FIFO `priority` (None: SCHED_OTHER), pinned to `cpu`, mlockall when `mlock`; reads its
/// histogram (`-h`, 1 µs buckets up to 20 ms).
pub fn run_cyclictest(bin: &Path, period_ns: u64, duration_s: f64, cpu: Option<usize>, priority: Option<i32>, mlock: bool) -> Result<Cyclictest> {
    const HIST_US: u64 = 20_000;
    let interval_us = (period_ns / 1000).max(1);
    let mut cmd = Command::new(bin);
    cmd.args(["-q", "-t", "1", "-i", &interval_us.to_string(), "-D", &format!("{}", duration_s.ceil().max(1.0) as u64), "-h", &HIST_US.to_string()]);
    match priority {
        Some(p) => cmd.args(["-p", &p.to_string(), "--policy=fifo"]),
        None => cmd.args(["-p", "0", "--policy=other"]),
    };
    if mlock {
        cmd.arg("-m");
    }
    if let Some(c) = cpu {
        cmd.args(["-a", &c.to_string()]);
    }
    let command = format!("{} {}", bin.display(), cmd.get_args().map(|a| a.to_string_lossy().into_owned()).collect::<Vec<_>>().join(" "));
    let out = cmd.output().with_context(|| format!("running {command}"))?;
    if !out.status.success() {
        bail!("{command} failed: {}", String::from_utf8_lossy(&out.stderr).trim());
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let mut hist = ns_histogram();
    let (mut overflows, mut max_us) = (0u64, 0u64);
    for line in text.lines() {
        let line = line.trim();
        if let Some(rest) = line.strip_prefix("# Max Latencies:") {
            max_us = rest.split_whitespace().next().and_then(|s| s.parse().ok()).unwrap_or(0);
        } else if let Some(rest) = line.strip_prefix("# Histogram Overflows:") {
            overflows = rest.split_whitespace().next().and_then(|s| s.parse().ok()).unwrap_or(0);
        } else if !line.starts_with('#') {
            let mut it = line.split_whitespace();
            if let (Some(a), Some(b), None) = (it.next(), it.next(), it.next()) {
                if let (Ok(us), Ok(n)) = (a.parse::<u64>(), b.parse::<u64>()) {
                    if n > 0 {
                        hist.saturating_record_n((us * 1000).max(1), n);
                    }
                }
            }
        }
    }
    if overflows > 0 {
        hist.saturating_record_n(max_us.max(HIST_US) * 1000, overflows);
    } else if max_us * 1000 > hist.max() {
        // The maximum is exact in cyclictest's summary; the histogram rounds to its bucket.
        hist.saturating_record(max_us * 1000);
    }
    if hist.is_empty() {
        bail!("{command}: no histogram in its output:\n{text}");
    }
    Ok(Cyclictest { hist, overflows, command })
}

// ---- percentile plot -------------------------------------------------------------------------

/// One line of the percentile plot.
pub struct PlotLine {
    /// Legend label.
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// Dashed.
    pub dashed: bool,
    /// The percentile curve: (x, µs) with x = log10(1/(1-q)), see [`curve`].
    pub points: Vec<(f64, f64)>,
}

/// The percentile curve of a histogram: points (x, µs) with x = log10(1/(1-q)) (0 = p0,
/// 1 = p90, 2 = p99, 3 = p99.9, ...), up to the maximum at x = log10(count).
pub fn curve(h: &Histogram<u64>) -> Vec<(f64, f64)> {
    if h.is_empty() {
        return Vec::new();
    }
    let xmax = (h.len() as f64).log10().max(0.5);
    let mut pts = Vec::new();
    let steps = (xmax / 0.02).ceil() as usize;
    for i in 0..steps {
        let x = i as f64 * 0.02;
        let q = 1.0 - 10f64.powf(-x);
        pts.push((x, h.value_at_quantile(q) as f64 / 1e3));
    }
    pts.push((xmax, h.max() as f64 / 1e3));
    pts
}

/// A coarse curve through five percentiles only (when no histogram is available): p50, p90,
/// p99, p99.9 and the maximum at x = log10(count).
pub fn curve_from_percentiles(p: &rbfst_ipc::rt::Percentiles, count: u64) -> Vec<(f64, f64)> {
    let xmax = (count.max(2) as f64).log10().max(3.0);
    vec![(std::f64::consts::LOG10_2, p.p50), (1.0, p.p90), (2.0, p.p99), (3.0, p.p999), (xmax, p.max)]
}

fn percentile_label(x: f64) -> String {
    let n = x.round() as i32;
    if (x - n as f64).abs() > 1e-6 {
        return String::new();
    }
    match n {
        0 => "0%".into(),
        1 => "90%".into(),
        2 => "99%".into(),
        n => format!("99.{}%", "9".repeat((n - 2) as usize)),
    }
}

type DrawResult = std::result::Result<(), Box<dyn std::error::Error + Send + Sync>>;

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, title: &str, lines: &[PlotLine]) -> DrawResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let curves: Vec<&Vec<(f64, f64)>> = lines.iter().map(|l| &l.points).collect();
    let xmax = curves.iter().flat_map(|c| c.last().map(|p| p.0)).fold(1.0f64, f64::max).ceil();
    let ys = curves.iter().flat_map(|c| c.iter()).map(|p| p.1.max(0.01));
    let (ymin, ymax) = ys.fold((f64::INFINITY, 0.0f64), |(a, b), y| (a.min(y), b.max(y)));
    let (ymin, ymax) = if ymax > 0.0 { (10f64.powf(ymin.log10().floor()), 10f64.powf(ymax.log10().ceil())) } else { (0.1, 1000.0) };
    let mut chart = ChartBuilder::on(&root).caption(title, ("sans-serif", 24)).margin(20).x_label_area_size(50).y_label_area_size(80).build_cartesian_2d(0f64..xmax, (ymin..ymax).log_scale())?;
    chart
        .configure_mesh()
        .x_labels(xmax as usize + 1)
        .x_label_formatter(&|x| percentile_label(*x))
        .y_label_formatter(&|y| if *y >= 1.0 { format!("{y:.0}") } else { format!("{y}") })
        .x_desc("percentile")
        .y_desc("latency [µs]")
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 20))
        .draw()?;
    for (l, c) in lines.iter().zip(curves.iter().copied()) {
        let style = ShapeStyle::from(l.color).stroke_width(3);
        let color = l.color;
        if l.dashed {
            chart
                .draw_series(DashedLineSeries::new(c.iter().map(|p| (p.0, p.1.max(ymin))), 10, 6, style))?
                .label(l.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], color.stroke_width(3)));
        } else {
            chart
                .draw_series(LineSeries::new(c.iter().map(|p| (p.0, p.1.max(ymin))), style))?
                .label(l.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 30, y)], color.stroke_width(3)));
        }
    }
    chart.configure_series_labels().position(SeriesLabelPosition::UpperLeft).background_style(WHITE.mix(0.85)).border_style(BLACK).label_font(("sans-serif", 18)).draw()?;
    root.present()?;
    Ok(())
}

/// The plot's two files for `--plot FILE`: FILE with its extension replaced by .svg and .png.
pub fn plot_paths(file: &Path) -> (PathBuf, PathBuf) {
    let stem = match file.extension().and_then(|e| e.to_str()) {
        Some("svg") | Some("png") => file.with_extension(""),
        _ => file.to_path_buf(),
    };
    let with = |ext: &str| {
        let mut s = stem.clone().into_os_string();
        s.push(".");
        s.push(ext);
        PathBuf::from(s)
    };
    (with("svg"), with("png"))
}

/// Draws the percentile plot into `svg` and `png`.
pub fn plot(svg: &Path, png: &Path, title: &str, lines: &[PlotLine]) -> Result<()> {
    const SIZE: (u32, u32) = (1200, 750);
    if let Some(d) = svg.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    draw(SVGBackend::new(svg, SIZE).into_drawing_area(), title, lines).map_err(|e| anyhow!("drawing {}: {e}", svg.display()))?;
    draw(BitMapBackend::new(png, SIZE).into_drawing_area(), title, lines)
        .map_err(|e| anyhow!("drawing {} (PNG text needs fontconfig and a TrueType font, e.g. Debian's fonts-dejavu-core): {e}", png.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_json_round_trip() {
        let mut h = ns_histogram();
        for v in [1u64, 5, 1000, 12_345, 99_999_999] {
            h.record_n(v, v % 7 + 1).unwrap();
        }
        let back = hist_from_json(&hist_to_json(&h)).unwrap();
        assert_eq!(back.len(), h.len());
        assert_eq!(back.max(), h.max());
        assert_eq!(back.value_at_quantile(0.5), h.value_at_quantile(0.5));
    }

    #[test]
    fn percentile_labels() {
        assert_eq!(percentile_label(0.0), "0%");
        assert_eq!(percentile_label(2.0), "99%");
        assert_eq!(percentile_label(4.0), "99.99%");
        assert_eq!(percentile_label(1.5), "");
    }

    #[test]
    fn plot_paths_replace_the_extension() {
        assert_eq!(plot_paths(Path::new("a/b.png")), (PathBuf::from("a/b.svg"), PathBuf::from("a/b.png")));
        assert_eq!(plot_paths(Path::new("x")), (PathBuf::from("x.svg"), PathBuf::from("x.png")));
    }
}
