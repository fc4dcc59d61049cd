//! `plant`: the simulated UR10 process. Ticks on absolute deadlines (clock_nanosleep,
//! TIMER_ABSTIME) or in lockstep, publishes the state over iceoryx2, applies the torque that
//! answers the previous state, counts deadline misses and enters the safe state after K
//! consecutive ticks without an applicable torque, or at the first miss once the controller's
//! process has exited (a pidfd watch thread). `--inject KIND@T[:MS]` injects faults;
//! `--config FILE` takes every parameter from a TOML file (flags override it). A non-real-time
//! thread turns the loop's records into statistics, the fault messages, the tracking metrics,
//! a status line each second, an optional CSV trace and the summary JSON (with its `faults`).
//! `--serial PATH|unix:PATH|tcp:HOST:PORT` runs the same loop over the byte link to a controller
//! on a microcontroller (`serial.rs`, docs/mcu.md), `--rtde ADDR` the UR emulator.
// User input reaches these paths: no unwrap outside tests (issue 23); an invariant the code
// itself keeps says so with `expect`.
#![cfg_attr(not(test), deny(clippy::unwrap_used))]

use anyhow::{bail, Context, Result};
use clap::Parser;
use rbfst_controller::Trajectory;
use rbfst_ipc::peer::PeerWatch;
use rbfst_ipc::rt::{self, RtGrant, RtOptions};
use rbfst_ipc::transport::{EndpointConfig, PlantEndpoint, ServiceNames, WaitMode, DEFAULT_PREFIX};
use rbfst_ipc::wake::plant_spin_ns;
use rbfst_plant::summary::{write_summary, LoopSummary};
use rbfst_plant::Plant;
use rbfst_plant_process::link::PlantLink;
use rbfst_plant_process::rt::{plant_loop, Injection, LoopOutcome, LoopSettings, TickRecord};
use rbfst_plant_process::serial::{LinkFault, SerialLink};
use rbfst_plant_process::stats::{self, StatsOutput, StatsSettings};
use rbfst_scenario::config::{Overrides, RunConfig, WaitChoice};
use rbfst_scenario::config::{RtArgs, ScenarioArgs};
use rbfst_scenario::scenario::DesiredTrajectory;
use rbfst_ur_emulator::Outputs;
use rbfst_wire::eprintln_line as eprintln;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

#[derive(Parser)]
#[command(name = "plant", version, about = "rbfst simulated UR10 plant process (iceoryx2, or a byte link with --serial)", allow_negative_numbers = true)]
struct Args {
    /// Service prefix shared with the controller [default: rbfst].
    #[arg(long)]
    prefix: Option<String>,
    /// Tick period, ns [default: 1000000].
    #[arg(long)]
    period_ns: Option<u64>,
    /// Wait for each torque, no deadlines (bit-exact with `rbfst sim`).
    #[arg(long)]
    lockstep: bool,
    /// Consecutive ticks without an applicable torque before the safe state [default: 10].
    #[arg(long)]
    miss_limit: Option<u32>,
    /// Disturbance amplitude, N m.
    #[arg(long)]
    disturbance: Option<f64>,
    /// Inject a fault: KIND@T[:MS] with KIND nan-state | inf-state | spike | stale | torque-drop,
    /// from simulated time T (s) for MS ms (default: one period for the state faults, 100 ms
    /// for stale and torque-drop). Repeatable.
    #[arg(long, value_name = "KIND@T[:MS]")]
    inject: Vec<String>,
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    rt: RtArgs,
    #[command(flatten)]
    out: Outputs,
    /// Serve RTDE on ADDR (e.g. 127.0.0.2:30004) as a UR controller instead of iceoryx2, and
    /// emulate ur/rbfst_direct_torque.script (the period is the robot's: 2 ms or 8 ms).
    #[arg(long, value_name = "ADDR")]
    rtde: Option<String>,
    /// The UR controller to emulate with --rtde: e-series (5.23, 500 Hz) | cb3 (3.15, 125 Hz).
    #[arg(long, default_value = "e-series", requires = "rtde")]
    rtde_model: String,
    /// With --rtde: a protective stop at this run time, s (safety_mode 3 from then on, the arm
    /// stops and holds, the registers are ignored): to test what a client does about it.
    #[arg(long, value_name = "S", requires = "rtde")]
    rtde_protective_stop_at: Option<f64>,
    /// With --rtde: the primary client interface's port, on the RTDE address (UR's is 30001)
    /// [default: the RTDE port - 3].
    #[arg(long, value_name = "PORT", requires = "rtde")]
    rtde_primary_port: Option<u16>,
    /// Speak the byte-link frames (rbfst-link) to a controller on a microcontroller instead of
    /// iceoryx2: a tty or pty PATH (put in raw mode), a unix socket (PATH or unix:PATH) or
    /// tcp:HOST:PORT. The controller's hello must name the configured arm and period.
    #[arg(long, value_name = "PATH|unix:PATH|tcp:HOST:PORT", conflicts_with = "rtde")]
    serial: Option<String>,
    /// With --serial: a link fault injected by the host: KIND@T[:MS] with KIND flip (one bit of
    /// the state frame flipped), drop (the state frame not sent) or silence (nothing sent,
    /// everything received discarded), from simulated time T (s) for MS ms (default one
    /// period; 50 ms for silence). Repeatable.
    #[arg(long, value_name = "KIND@T[:MS]", requires = "serial")]
    link_fault: Vec<String>,
}

fn main() {
    rt::lean_memory();
    if let Err(e) = run() {
        eprintln!("plant: error: {e:#}");
        std::process::exit(2);
    }
}

/// The command line's values as overrides of the configuration: one check for both.
fn overrides(a: &Args) -> Overrides {
    let mut o = Overrides::new();
    a.scenario.overrides(&mut o);
    o.opt("prefix", "--prefix", a.prefix.clone())
        .opt_u64("loop.period_ns", "--period-ns", a.period_ns)
        .opt_u64("loop.miss_limit", "--miss-limit", a.miss_limit.map(u64::from))
        .flag("loop.lockstep", "--lockstep", a.lockstep)
        .opt("plant.disturbance_amplitude_nm", "--disturbance", a.disturbance);
    a.rt.overrides(&mut o, "rt.plant_cpu", "rt.plant_priority");
    o
}

/// `--rtde ADDR`: the UR emulator (`ur-emulator`) with this command line's settings.
fn emulator_options(a: &Args, cfg: &RunConfig, addr: String) -> rbfst_ur_emulator::Options {
    let cli = rbfst_ur_emulator::Cli { addr, model: a.rtde_model.clone(), out: a.out.clone(), protective_stop_at: a.rtde_protective_stop_at, primary_port: a.rtde_primary_port };
    rbfst_ur_emulator::Options::from_config(cfg, cli)
}

/// What every link's run shares, settled before the link is opened.
struct Setup {
    cfg: RunConfig,
    plant: Plant<rbfst_kernels::Tuned>,
    traj: DesiredTrajectory,
    injections: Vec<Injection>,
    telemetry: Option<rbfst_telemetry::Telemetry>,
    last_tick: u64,
}

fn run() -> Result<()> {
    let mut a = Args::parse();
    rt::install_stop_handler();
    let cfg = a.scenario.resolve(&overrides(&a))?;
    // The telemetry flags over the configuration's [telemetry].
    a.out.telemetry = a.out.telemetry.over(&cfg.telemetry);
    // Output paths (and the telemetry flags) are checked before anything runs: a finished run
    // is never lost to them.
    a.out.check()?;
    if let Some(addr) = a.rtde.clone() {
        return rbfst_ur_emulator::run(emulator_options(&a, &cfg, addr));
    }
    let injections = a.inject.iter().map(|s| Injection::parse(s)).collect::<Result<Vec<_>, _>>()?;
    let link_faults = a.link_fault.iter().map(|s| LinkFault::parse(s)).collect::<Result<Vec<_>, _>>()?;
    let traj = DesiredTrajectory::from_name(&cfg.scenario.trajectory)?;
    let duration = cfg.scenario.duration_s.unwrap_or_else(|| traj.duration());
    if !(duration.is_finite() && duration > 0.0) {
        bail!("--duration {duration}: must be a positive number of seconds");
    }
    let period_ns = cfg.timing.period_ns;
    let last_tick = (duration / (period_ns as f64 / 1e9)).round() as u64;
    let plant = Plant::<rbfst_kernels::Tuned>::with_kernels(cfg.plant.clone(), traj.start());
    // The recording's file is created and the live server's port bound before the run.
    let telemetry = a.out.telemetry(period_ns, cfg.robot.model(), "plant")?;
    let setup = Setup { cfg, plant, traj, injections, telemetry, last_tick };
    match a.serial.clone() {
        Some(spec) => serial_run(&a, setup, &spec, &link_faults),
        None => iceoryx2_run(&a, setup),
    }
}

/// The loop over iceoryx2: the endpoint, the handshake, the controller's liveness watch.
fn iceoryx2_run(a: &Args, s: Setup) -> Result<()> {
    let cfg = &s.cfg;
    let prefix = cfg.prefix.clone().unwrap_or_else(|| DEFAULT_PREFIX.to_string());
    let names = ServiceNames::new(&prefix)?;
    let wait_mode = match cfg.timing.wait {
        WaitChoice::Event => WaitMode::Event,
        WaitChoice::Busy => WaitMode::BusyPoll,
        // Spin only in the window where the answer is expected, then block on the event.
        WaitChoice::WakeAhead { .. } => WaitMode::WakeAhead { spin_ns: plant_spin_ns(cfg.timing.period_ns) },
    };
    let ecfg = EndpointConfig { wait_mode, ..EndpointConfig::default() };
    let mut ep = PlantEndpoint::create(&names, &ecfg).with_context(|| format!("creating the plant endpoint under prefix '{prefix}'"))?;
    ep.wait_for_controller(Duration::from_secs_f64(cfg.timing.handshake_timeout_s)).context("waiting for the controller")?;
    // The controller's liveness (a pidfd per controller pid). The thread sleeps until the
    // controller exits: under SCHED_FIFO one above the loop, so that it wakes at once on a
    // loaded machine. Spawned before the RT setup (unpinned).
    let watch = PeerWatch::spawn("plant-watch", fifo_priority(cfg).map(|p| (p + 1).min(99)))?;
    drive(a, s, &mut ep, Some(watch), wait_mode.name(), |ep, m| {
        m.insert("notifies_skipped".into(), ep.notifies_skipped().into());
        m.insert("spin_fallbacks".into(), ep.spin_fallbacks().into());
        if let WaitMode::WakeAhead { spin_ns } = wait_mode {
            m.insert("wake_ahead".into(), serde_json::json!({"spin_window_us": spin_ns as f64 / 1e3, "spin_fallbacks": ep.spin_fallbacks(), "late_notifies": ep.late_notifies()}));
        }
    })
}

/// `--serial SPEC`: the loop over the byte link to a controller on an MCU, after its hello
/// (the arm and the period checked). No liveness watch: a reboot shows as a new hello.
fn serial_run(a: &Args, s: Setup, spec: &str, faults: &[LinkFault]) -> Result<()> {
    let period_ns = s.cfg.timing.period_ns;
    let timeout = Duration::from_secs_f64(s.cfg.timing.handshake_timeout_s);
    let mut link = SerialLink::connect(spec, faults, period_ns, timeout)?;
    let hello = link.wait_for_hello(timeout, &s.cfg.robot.name, period_ns).with_context(|| format!("--serial {spec:?}: the handshake"))?;
    if !a.out.quiet {
        eprintln!("plant: --serial {spec}: hello from the controller ({} RBF nodes, period {} ns, firmware flags 0x{:x})", hello.nodes, hello.period_ns, hello.firmware_flags);
    }
    let spec = spec.to_owned();
    drive(a, s, &mut link, None, "serial", move |link, m| {
        m.insert("link".into(), link.counters().to_json(&spec));
    })
}

/// SCHED_FIFO priority of the loop (None: no real-time or a busy-polling run).
fn fifo_priority(cfg: &RunConfig) -> Option<i32> {
    (cfg.rt.enabled && !cfg.timing.busy_poll).then_some(cfg.rt.plant_priority)
}

/// Runs the loop over `link` with the statistics thread, then writes the summary (the link's
/// own keys added by `link_keys`) and the telemetry's end, and returns the run's exit status.
fn drive<L: PlantLink>(
    a: &Args,
    s: Setup,
    link: &mut L,
    watch: Option<(Arc<PeerWatch>, std::thread::JoinHandle<()>)>,
    wait: &str,
    link_keys: impl FnOnce(&L, &mut serde_json::Map<String, serde_json::Value>),
) -> Result<()> {
    let Setup { cfg, mut plant, traj, injections, telemetry, last_tick } = s;
    let (period_ns, no_rt) = (cfg.timing.period_ns, !cfg.rt.enabled);
    let dt = period_ns as f64 / 1e9;
    let (mut prod, cons) = rtrb::RingBuffer::<TickRecord>::new(1 << 14);
    let finished = Arc::new(AtomicBool::new(false));
    let fifo = fifo_priority(&cfg);
    let settings = StatsSettings {
        traj,
        model: cfg.robot.model(),
        duration_s: last_tick as f64 * dt,
        dt,
        brake_ms: cfg.plant.brake_delay_s * 1e3,
        trace: a.out.trace.clone(),
        quiet: a.out.quiet,
        fifo: fifo.is_some(),
        telemetry,
    };
    let stats = stats::spawn(cons, finished.clone(), settings)?;
    let ncpu = core_affinity::get_core_ids().map(|v| v.len()).unwrap_or(1);
    let cpu = if cfg.rt.pin { Some(cfg.rt.plant_cpu.unwrap_or(0).min(ncpu.saturating_sub(1))) } else { None };
    let grant = rt::setup_realtime("plant", &RtOptions { cpu, fifo_priority: fifo, mlockall: !no_rt, cpu_dma_latency: !no_rt });
    let injection_ticks = injections.iter().map(|i| i.ticks(period_ns)).collect();
    let peer = watch.as_ref().map(|(w, _)| w.clone());
    let settings = LoopSettings { period_ns, last_tick, lockstep: cfg.timing.lockstep, miss_limit: cfg.timing.miss_limit, lockstep_timeout_s: 10.0, injections: injection_ticks, watch: peer };
    let cpu0 = (rt::process_cpu_ns(), rt::now_ns());
    let outcome = plant_loop(link, &mut plant, &settings, &mut prod, &rt::STOP);
    let cpu_percent = rt::cpu_percent(cpu0, (rt::process_cpu_ns(), rt::now_ns()));
    finished.store(true, Ordering::Release);
    if let Some((w, thread)) = watch {
        w.stop();
        let _ = thread.join();
    }
    let mut out = stats.join().map_err(|_| anyhow::anyhow!("statistics thread panicked"))??;
    let controller = cfg.scenario.controller.name();
    let mut m = summary(&out, &outcome, &injections, &settings, wait, &grant, controller)?;
    m.insert("cpu_percent".into(), cpu_percent.into());
    link_keys(link, &mut m);
    let telemetry = out.telemetry.take();
    if let Some(t) = &telemetry {
        m.insert("telemetry_dropped".into(), t.dropped().into());
    }
    let json = serde_json::Value::Object(m.clone());
    write_summary(a.out.summary.as_deref(), m)?;
    if let Some(mut t) = telemetry {
        end_events(&mut t, &outcome);
        t.finish(outcome.ticks.saturating_sub(1), &json)?;
    }
    exit_status(&outcome, period_ns)
}

/// The run's end on `/rbfst/faults`: a protective stop, a divergence.
fn end_events(t: &mut rbfst_telemetry::Telemetry, outcome: &LoopOutcome) {
    use rbfst_telemetry::Level;
    if let Some((k, v)) = outcome.protective_stop {
        t.event(k, Level::Error, format!("plant: PROTECTIVE STOP at tick {k}: {v}; the safe state is latched to the end"));
    }
    if outcome.diverged {
        t.event(outcome.diverged_tick, Level::Error, format!("plant: the integration diverged at tick {}: brakes engaged, state held", outcome.diverged_tick));
    }
}

/// The summary JSON: the shared keys ([`LoopSummary`]) and the iceoryx2 plant's own.
fn summary(
    out: &StatsOutput,
    outcome: &LoopOutcome,
    injections: &[Injection],
    set: &LoopSettings,
    wait: &str,
    grant: &RtGrant,
    controller: &str,
) -> Result<serde_json::Map<String, serde_json::Value>> {
    // The fault counters, exactly these keys.
    let faults = serde_json::json!({
        "deadline_misses": outcome.misses,
        "safe_stops": outcome.safe_stops,
        "detect_periods_max": outcome.detect_periods_max,
        "controller_restarts": outcome.controller_restarts,
        "nonfinite_states": outcome.nonfinite_states,
        "out_of_range_states": outcome.out_of_range_states,
        "stale_periods": outcome.stale_periods,
        "rejected_torques": outcome.rejected_torques,
        "plant_diverged": u64::from(outcome.diverged),
        "protective_stops": u64::from(outcome.protective_stop.is_some()),
    });
    let (h, ev) = (&out.hist, &out.events);
    let shared = LoopSummary {
        controller,
        cycles: outcome.ticks,
        answered: ev.answered,
        deadline_misses: outcome.misses,
        latency: &h.latency,
        compute: Some(&h.compute),
        lateness: &h.lateness,
        faults,
        period_ns: set.period_ns,
        lockstep: set.lockstep,
        wait,
        rt: grant,
        records_dropped: outcome.records_dropped,
    };
    let mut m = shared.to_json(&out.metrics)?;
    m.insert("safe_stop_events".into(), ev.safe_stops.clone().into());
    m.insert("miss_events".into(), ev.misses.clone().into());
    m.insert("unanswered_ticks".into(), serde_json::to_value(&ev.unanswered)?);
    // The whole distributions ([value_ns, count] per recorded bucket), for percentile plots
    // (`rbfst latency --plot`) beyond the five percentiles.
    let hist = |h: &hdrhistogram::Histogram<u64>| -> serde_json::Value { h.iter_recorded().map(|v| serde_json::json!([v.value_iterated_to(), v.count_at_value()])).collect::<Vec<_>>().into() };
    m.insert("latency_hist_ns".into(), hist(&h.latency));
    m.insert("compute_hist_ns".into(), hist(&h.compute));
    m.insert("controller_pids".into(), ev.controller_pids.clone().into());
    let injected = injections.iter().map(|i| {
        let t = i.ticks(set.period_ns);
        serde_json::json!({"kind": i.kind.name(), "start_tick": t.start, "end_tick": t.end})
    });
    m.insert("injections".into(), injected.collect::<Vec<_>>().into());
    if outcome.diverged {
        m.insert("diverged_at_tick".into(), outcome.diverged_tick.into());
    }
    if let Some((k, v)) = outcome.protective_stop {
        m.insert("protective_stop".into(), serde_json::json!({"tick": k, "joint": v.joint + 1, "reason": v.to_string()}));
    }
    Ok(m)
}

/// The run's end: an error for a lockstep timeout, exit 3 for a protective stop or a
/// divergence, 130 for a signal.
fn exit_status(outcome: &LoopOutcome, period_ns: u64) -> Result<()> {
    if outcome.lockstep_timeout {
        if outcome.lockstep_controller_died {
            bail!("lockstep: the controller exited before answering a state; stopped");
        }
        bail!("lockstep: no torque answered a state within 10 s; stopped");
    }
    if let (Some((k, v)), false) = (outcome.protective_stop, outcome.diverged) {
        eprintln!(
            "plant: error: PROTECTIVE STOP at tick {k} (t = {:.3} s): {v}; the safe state is latched to the end, as a UR's safety system holds the arm until the stop is unlocked; the run failed",
            k as f64 * period_ns as f64 / 1e9
        );
        std::process::exit(3);
    }
    if outcome.diverged {
        eprintln!(
            "plant: error: the integration diverged at tick {} (t = {:.3} s): the state is not finite (a disturbance, friction or torque beyond what the arm model can integrate); brakes engaged and the state held to the end; the run failed",
            outcome.diverged_tick,
            outcome.diverged_tick as f64 * period_ns as f64 / 1e9
        );
        std::process::exit(3);
    }
    if outcome.stopped {
        eprintln!("plant: stopped by signal after {} ticks", outcome.ticks);
        std::process::exit(130);
    }
    Ok(())
}
