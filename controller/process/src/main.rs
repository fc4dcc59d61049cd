//! `controller`: the real-time controller process. Waits for each state sample from the
//! plant (iceoryx2 event by default, `--busy-poll` to spin), steps the RBF-STSMC core (or a
//! baseline), publishes the torque with its compute time. A non-real-time thread prints a
//! status line each second and the summary at the end.

use anyhow::{Context, Result};
use clap::Parser;
use rbfst_controller_process::{control_loop, CycleRecord, LoopCounters, LoopExit};
use rbfst_shared::rt::{self, ns_histogram, Percentiles, RtOptions};
use rbfst_shared::scenario::{build_controller, controller_kind, DesiredTrajectory};
use rbfst_shared::transport::{ControllerEndpoint, EndpointConfig, ServiceNames, WaitMode};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(name = "controller", version, about = "rbfst real-time controller process (iceoryx2)")]
struct Args {
    /// Service prefix shared with the plant.
    #[arg(long, default_value = "rbfst")]
    prefix: String,
    /// rbf-stsmc | smc | rbf | stsmc
    #[arg(long, default_value = "rbf-stsmc")]
    controller: String,
    /// quintic | sine | PATH.csv
    #[arg(long, default_value = "quintic")]
    trajectory: String,
    /// Control period the RBF centres are sampled at, ns (the plant sets the loop's period).
    #[arg(long, default_value_t = 1_000_000)]
    period_ns: u64,
    /// Spin on the subscriber instead of blocking on the event.
    #[arg(long)]
    busy_poll: bool,
    /// Core to pin to (default: the last core).
    #[arg(long)]
    cpu: Option<usize>,
    /// Do not pin.
    #[arg(long)]
    no_pin: bool,
    /// Do not ask for SCHED_FIFO / mlockall.
    #[arg(long)]
    no_rt: bool,
    /// SCHED_FIFO priority.
    #[arg(long, default_value_t = 80)]
    priority: i32,
    /// Seconds to wait for the plant to appear.
    #[arg(long, default_value_t = 30.0)]
    handshake_timeout: f64,
    /// Write the controller's summary JSON here.
    #[arg(long)]
    summary: Option<std::path::PathBuf>,
    /// Quiet: no status line each second.
    #[arg(long)]
    quiet: bool,
}

fn main() {
    if let Err(e) = run() {
        eprintln!("controller: error: {e:#}");
        std::process::exit(2);
    }
}

fn run() -> Result<()> {
    let a = Args::parse();
    rt::install_stop_handler();
    let kind = controller_kind(&a.controller)?;
    let traj = DesiredTrajectory::from_name(&a.trajectory)?;
    // configure (may allocate): k-means centres, model, gains.
    let mut ctrl = build_controller(kind, &rbfst_controller::Gains::default(), &traj, a.period_ns as f64 / 1e9).context("building the controller")?;
    let names = ServiceNames::new(&a.prefix)?;
    let cfg = EndpointConfig { wait_mode: if a.busy_poll { WaitMode::BusyPoll } else { WaitMode::Event }, ..EndpointConfig::default() };
    let mut ep = ControllerEndpoint::create(&names, &cfg).with_context(|| format!("creating the controller endpoint under prefix '{}'", a.prefix))?;
    ep.wait_for_plant(Duration::from_secs_f64(a.handshake_timeout)).context("waiting for the plant")?;

    let ncpu = core_affinity::get_core_ids().map(|v| v.len()).unwrap_or(1);
    let cpu = if a.no_pin { None } else { Some(a.cpu.unwrap_or(ncpu.saturating_sub(1))) };
    // Busy polling under SCHED_FIFO trips the kernel's RT throttling (SPEC §5): spin as SCHED_OTHER.
    let fifo = if a.no_rt || a.busy_poll { None } else { Some(a.priority) };
    if a.busy_poll && !a.no_rt {
        eprintln!("controller: --busy-poll: staying SCHED_OTHER (a spinning SCHED_FIFO thread trips RT throttling)");
    }
    let (mut prod, mut cons) = rtrb::RingBuffer::<CycleRecord>::new(1 << 16);
    let finished = Arc::new(AtomicBool::new(false));
    let quiet = a.quiet;
    let fin2 = finished.clone();
    let stats = std::thread::Builder::new().name("ctrl-stats".into()).spawn(move || {
        let mut compute = ns_histogram();
        let mut wake = ns_histogram();
        let (mut n, mut stale, mut last_print, mut win_n) = (0u64, 0u64, Instant::now(), 0u64);
        loop {
            let mut got = false;
            while let Ok(r) = cons.pop() {
                got = true;
                if r.stale {
                    stale += 1;
                    continue;
                }
                n += 1;
                win_n += 1;
                compute.saturating_record(r.compute_ns.max(1));
                wake.saturating_record(r.wake_ns.max(1));
            }
            if !quiet && last_print.elapsed() >= Duration::from_secs(1) {
                eprintln!(
                    "controller: {n} cycles ({win_n}/s), compute p50 {:.1} µs p99 {:.1} µs, wake p50 {:.1} µs, stale periods {stale}",
                    compute.value_at_quantile(0.5) as f64 / 1e3,
                    compute.value_at_quantile(0.99) as f64 / 1e3,
                    wake.value_at_quantile(0.5) as f64 / 1e3
                );
                last_print = Instant::now();
                win_n = 0;
            }
            if !got {
                if fin2.load(Ordering::Acquire) && cons.is_empty() {
                    break;
                }
                // 20 ms: 50 wake-ups/s beside the RT thread, not 500 (the ring holds 65536 records,
                // 6.5 s at 10 kHz).
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        (Percentiles::from_ns(&compute), Percentiles::from_ns(&wake), n)
    })?;

    let grant = rt::setup_realtime("controller", &RtOptions { cpu, fifo_priority: fifo, mlockall: !a.no_rt, cpu_dma_latency: !a.no_rt });
    let mut counters = LoopCounters::default();
    let mut active = false;
    let exit = control_loop(&mut ep, &mut ctrl, &traj, &mut prod, &mut counters, &rt::STOP, None, &mut active);
    finished.store(true, Ordering::Release);
    let (compute, wake, n) = stats.join().map_err(|_| anyhow::anyhow!("statistics thread panicked"))?;
    let summary = serde_json::json!({
        "controller": kind.name(),
        "exit": format!("{exit:?}"),
        "cycles": counters.cycles,
        "compute_us": compute,
        "wake_us": wake,
        "stats_records": n,
        "nonfinite_states": counters.nonfinite_states,
        "out_of_range_states": counters.out_of_range_states,
        "stale_periods": counters.stale_periods,
        "transport_errors": counters.transport_errors,
        "records_dropped": counters.records_dropped,
        "states_skipped": ep.states_skipped(),
        "rt": grant,
        "wait": if a.busy_poll { "busy" } else { "event" },
    });
    if let Some(p) = &a.summary {
        std::fs::write(p, serde_json::to_string_pretty(&summary)? + "\n").with_context(|| format!("writing {}", p.display()))?;
    }
    if !a.quiet {
        eprintln!("controller: {exit:?} after {} cycles; compute p50 {:.2} µs p99 {:.2} µs", counters.cycles, compute.p50, compute.p99);
    }
    if exit == LoopExit::Stopped {
        eprintln!("controller: stopped by signal");
    }
    Ok(())
}
