//! `plant`: the simulated UR10 process. Ticks on absolute deadlines (clock_nanosleep,
//! TIMER_ABSTIME) or in lockstep, publishes the state over iceoryx2, applies the torque that
//! answers the previous state, counts deadline misses and enters the safe state after K
//! consecutive ticks without an applicable torque, or at the first miss once the controller's
//! process has exited (a pidfd watch thread). `--inject KIND@T[:MS]` injects faults;
//! `--config FILE` takes every parameter from a TOML file (flags override it). A non-real-time
//! thread turns the loop's records into statistics, the fault messages, the tracking metrics,
//! a status line each second, an optional CSV trace and the summary JSON (with its `faults`).

use anyhow::{bail, Context, Result};
use clap::Parser;
use rbfst_controller::{JointVec, Trajectory};
use rbfst_ipc::peer::PeerWatch;
use rbfst_ipc::rt::{self, ns_histogram, Percentiles, RtOptions};
use rbfst_ipc::transport::{EndpointConfig, PlantEndpoint, ServiceNames, WaitMode, DEFAULT_PREFIX};
use rbfst_plant::rt::{plant_loop, FaultKind, Injection, LoopSettings, TickRecord};
use rbfst_plant::Plant;
use rbfst_scenario::config::{Overrides, RunConfig};
use rbfst_scenario::metrics::TrackingMetrics;
use rbfst_scenario::outputs::{check_output_file, write_or_fallback};
use rbfst_scenario::replay::TickRanges;
use rbfst_scenario::scenario::DesiredTrajectory;
use rbfst_wire::eprintln_line as eprintln;
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(name = "plant", version, about = "rbfst simulated UR10 plant process (iceoryx2)", allow_negative_numbers = true)]
struct Args {
    /// TOML file with every parameter (config/default.toml documents them); flags override it.
    #[arg(long, value_name = "FILE")]
    config: Option<std::path::PathBuf>,
    /// Service prefix shared with the controller [default: rbfst].
    #[arg(long)]
    prefix: Option<String>,
    /// quintic | sine | PATH.csv (the plant starts at rest at its first point) [default: quintic]
    #[arg(long)]
    trajectory: Option<String>,
    /// Controller name, for the summary [default: rbf-stsmc].
    #[arg(long)]
    controller: Option<String>,
    /// Tick period, ns [default: 1000000].
    #[arg(long)]
    period_ns: Option<u64>,
    /// Run length, s (default: the trajectory's duration).
    #[arg(long)]
    duration: Option<f64>,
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
    /// Spin instead of blocking while waiting for a torque.
    #[arg(long)]
    busy_poll: bool,
    /// Core to pin to (default: core 0).
    #[arg(long)]
    cpu: Option<usize>,
    /// Do not pin.
    #[arg(long)]
    no_pin: bool,
    /// Do not ask for SCHED_FIFO / mlockall.
    #[arg(long)]
    no_rt: bool,
    /// SCHED_FIFO priority [default: 85].
    #[arg(long)]
    priority: Option<i32>,
    /// Seconds to wait for the controller to appear [default: 30].
    #[arg(long)]
    handshake_timeout: Option<f64>,
    /// Summary JSON file.
    #[arg(long)]
    summary: Option<std::path::PathBuf>,
    /// CSV trace of every tick.
    #[arg(long)]
    trace: Option<std::path::PathBuf>,
    /// No status line each second.
    #[arg(long)]
    quiet: bool,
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
}

#[path = "../rtde_server.rs"]
mod rtde_server;

fn main() {
    rt::lean_memory();
    if let Err(e) = run() {
        eprintln!("plant: error: {e:#}");
        std::process::exit(2);
    }
}

#[derive(Default)]
struct Stats {
    latency: Option<hdrhistogram::Histogram<u64>>,
    compute: Option<hdrhistogram::Histogram<u64>>,
    lateness: Option<hdrhistogram::Histogram<u64>>,
}

/// What the statistics thread learnt from the records besides the histograms.
struct Events {
    safe_stops: Vec<serde_json::Value>,
    controller_pids: Vec<u32>,
    answered: u64,
    /// The first [`MISS_EVENTS_KEPT`] deadline misses: which state went unanswered and how late
    /// the plant itself was on that tick and on the next (machine stalls show there).
    misses: Vec<serde_json::Value>,
    /// Every published state whose answer did not reach the plant before the next tick
    /// (`rbfst sim --replay` reproduces the run from these).
    unanswered: TickRanges,
}

/// Deadline misses listed one by one in the summary (and on stderr); beyond this, only counted.
const MISS_EVENTS_KEPT: usize = 64;

fn kinds(mask: u8) -> String {
    FaultKind::ALL.into_iter().filter(|k| mask & k.bit() != 0).map(|k| k.name()).collect::<Vec<_>>().join("+")
}

/// The command line's values as overrides of the configuration: one check for both.
fn overrides(a: &Args) -> Overrides {
    let mut o = Overrides::new();
    o.opt("prefix", "--prefix", a.prefix.clone())
        .opt("scenario.trajectory", "--trajectory", a.trajectory.clone())
        .opt("scenario.controller", "--controller", a.controller.clone())
        .opt("scenario.duration_s", "--duration", a.duration)
        .opt_u64("loop.period_ns", "--period-ns", a.period_ns)
        .opt_u64("loop.miss_limit", "--miss-limit", a.miss_limit.map(u64::from))
        .flag("loop.lockstep", "--lockstep", a.lockstep)
        .flag("loop.busy_poll", "--busy-poll", a.busy_poll)
        .opt("loop.handshake_timeout_s", "--handshake-timeout", a.handshake_timeout)
        .opt("plant.disturbance_amplitude_nm", "--disturbance", a.disturbance)
        .opt_u64("rt.plant_cpu", "--cpu", a.cpu.map(|c| c as u64))
        .opt("rt.plant_priority", "--priority", a.priority.map(i64::from))
        .opt("rt.enabled", "--no-rt", a.no_rt.then_some(false))
        .opt("rt.pin", "--no-pin", a.no_pin.then_some(false));
    o
}

fn run() -> Result<()> {
    let a = Args::parse();
    rt::install_stop_handler();
    let cfg = RunConfig::resolve(a.config.as_deref(), &overrides(&a))?;
    // Output paths are checked before anything runs: a finished run is never lost to them.
    if let Some(p) = &a.summary {
        check_output_file("--summary", p)?;
    }
    if let Some(p) = &a.trace {
        check_output_file("--trace", p)?;
    }
    let miss_limit = cfg.timing.miss_limit;
    let no_rt = !cfg.rt.enabled;
    let no_pin = !cfg.rt.pin;
    let cpu_arg = cfg.rt.plant_cpu;
    let priority = cfg.rt.plant_priority;
    let handshake_timeout = cfg.timing.handshake_timeout_s;
    let trajectory = cfg.scenario.trajectory.clone();
    let controller_name = cfg.scenario.controller.name().to_string();
    let duration_arg = cfg.scenario.duration_s;
    if let Some(addr) = a.rtde.clone() {
        return rtde_server::run(rtde_server::Options {
            addr,
            model: a.rtde_model,
            trajectory,
            controller: controller_name,
            duration: duration_arg,
            miss_limit,
            disturbance: Some(cfg.plant.disturbance_amplitude_nm),
            handshake_timeout,
            summary: a.summary,
            trace: a.trace,
            quiet: a.quiet,
            cpu: cpu_arg,
            no_pin,
            no_rt,
            priority,
            protective_stop_at: a.rtde_protective_stop_at,
        });
    }
    let period_ns = cfg.timing.period_ns;
    let lockstep = cfg.timing.lockstep;
    let busy_poll = cfg.timing.busy_poll;
    let injections = a.inject.iter().map(|s| Injection::parse(s)).collect::<Result<Vec<_>, _>>()?;
    let traj = DesiredTrajectory::from_name(&trajectory)?;
    let duration = duration_arg.unwrap_or_else(|| traj.duration());
    if !(duration.is_finite() && duration > 0.0) {
        bail!("--duration {duration}: must be a positive number of seconds");
    }
    let pcfg = cfg.plant.clone();
    let dt = period_ns as f64 / 1e9;
    let last_tick = (duration / dt).round() as u64;
    let brake_ms = pcfg.brake_delay_s * 1e3;
    let mut plant = Plant::<rbfst_kernels::Tuned>::with_kernels(pcfg, traj.start());
    let prefix = cfg.prefix.clone().unwrap_or_else(|| DEFAULT_PREFIX.to_string());
    let names = ServiceNames::new(&prefix)?;
    let ecfg = EndpointConfig { wait_mode: if busy_poll { WaitMode::BusyPoll } else { WaitMode::Event }, ..EndpointConfig::default() };
    let mut ep = PlantEndpoint::create(&names, &ecfg).with_context(|| format!("creating the plant endpoint under prefix '{prefix}'"))?;
    ep.wait_for_controller(Duration::from_secs_f64(handshake_timeout)).context("waiting for the controller")?;

    let (mut prod, mut cons) = rtrb::RingBuffer::<TickRecord>::new(1 << 14);
    let finished = Arc::new(AtomicBool::new(false));
    let fin2 = finished.clone();
    let quiet = a.quiet;
    let trace_path = a.trace.clone();
    let traj2 = traj.clone();
    let stats_fifo = !no_rt && !busy_poll;
    let stats = std::thread::Builder::new().name("plant-stats".into()).stack_size(rt::HELPER_STACK_BYTES).spawn(move || -> Result<(Stats, TrackingMetrics, Events)> {
        if stats_fifo {
            // Above every SCHED_OTHER process, below the loop: its fault messages come out
            // promptly on a loaded machine, and it never delays a tick.
            rt::set_thread_fifo(1);
        }
        let mut st = Stats { latency: Some(ns_histogram()), compute: Some(ns_histogram()), lateness: Some(ns_histogram()) };
        let mut metrics = TrackingMetrics::new(last_tick as f64 * dt, dt);
        let mut trace = match &trace_path {
            Some(p) => {
                let mut w = std::io::BufWriter::new(std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?);
                writeln!(w, "tick,t,q1,q2,q3,q4,q5,q6,tau1,tau2,tau3,tau4,tau5,tau6,latency_ns,compute_ns,lateness_ns,missed,safe,qd1,qd2,qd3,qd4,qd5,qd6,weight_norm,answered,torque_flags,injected,published,rejected,braked,answer_pid")?;
                Some(w)
            }
            None => None,
        };
        let mut ev = Events { safe_stops: Vec::new(), controller_pids: Vec::new(), answered: 0, misses: Vec::new(), unanswered: TickRanges::new() };
        // Wake-up lateness of the previous tick, ns: a miss at tick k is the answer to tick
        // k - 1's state, published that late.
        let mut prev_lateness_ns = 0u64;
        let (mut misses, mut rejected_window, mut last_mask) = (0u64, 0u64, 0u8);
        let mut last_ok = ([0.0f64; 6], [0.0f64; 6], 0.0f64);
        let mut last_print = Instant::now();
        let mut ticks = 0u64;
        loop {
            let mut got = false;
            while let Ok(r) = cons.pop() {
                got = true;
                if !r.late_answer {
                    ticks += 1;
                    st.lateness.as_mut().unwrap().saturating_record(r.lateness_ns.max(1));
                    if r.injected != last_mask {
                        if r.injected & !last_mask != 0 {
                            eprintln!("plant: injecting {} at tick {} (t = {:.3} s)", kinds(r.injected & !last_mask), r.tick, r.t);
                        }
                        if last_mask & !r.injected != 0 {
                            eprintln!("plant: injection of {} over at tick {} (t = {:.3} s)", kinds(last_mask & !r.injected), r.tick, r.t);
                        }
                        last_mask = r.injected;
                    }
                }
                if r.missed {
                    misses += 1;
                    if ev.misses.len() < MISS_EVENTS_KEPT {
                        let (state_tick, pub_late, now_late) = (r.tick.saturating_sub(1), prev_lateness_ns as f64 / 1e3, r.lateness_ns as f64 / 1e3);
                        eprintln!(
                            "plant: deadline miss at tick {} (t = {:.3} s): no torque for tick {state_tick}'s state, which was published {pub_late:.1} µs after its deadline; this tick woke {now_late:.1} µs late; previous torque held",
                            r.tick, r.t
                        );
                        ev.misses.push(serde_json::json!({"tick": r.tick, "state_tick": state_tick, "state_published_late_us": pub_late, "tick_woke_late_us": now_late}));
                    }
                }
                if !r.late_answer {
                    prev_lateness_ns = r.lateness_ns;
                }
                if r.rejected || r.dropped {
                    rejected_window += 1;
                }
                if r.new_controller || (ev.controller_pids.is_empty() && r.controller_pid != 0) {
                    ev.controller_pids.push(r.controller_pid);
                    if r.new_controller {
                        eprintln!("plant: torques from a new controller (pid {}) at tick {} (t = {:.3} s): controller restart", r.controller_pid, r.tick, r.t);
                    }
                }
                if r.entered_safe {
                    let reason = if r.controller_dead { format!("the controller (pid {}) exited", r.controller_pid) } else { format!("{} consecutive ticks without an applicable torque", r.detect_periods) };
                    eprintln!(
                        "plant: SAFE STATE at tick {} (t = {:.3} s): {reason}, noticed after {} period(s); zero torque + joint damping, brakes after {:.0} ms",
                        r.tick,
                        r.t,
                        r.detect_periods,
                        brake_ms
                    );
                    ev.safe_stops.push(serde_json::json!({"tick": r.tick, "t": r.t, "reason": if r.controller_dead { "controller-exited" } else { "miss-limit" }, "detect_periods": r.detect_periods, "controller_pid": r.controller_pid}));
                }
                if r.left_safe {
                    eprintln!("plant: torques resumed at tick {} (t = {:.3} s): leaving the safe state", r.tick, r.t);
                }
                if r.late_answer {
                    // Its tick's record came just before, unanswered; the answer was applied.
                    ev.unanswered.remove_last(r.tick);
                } else if r.published && !r.answered {
                    ev.unanswered.push(r.tick);
                }
                if r.answered {
                    ev.answered += 1;
                    st.latency.as_mut().unwrap().saturating_record(r.latency_ns.max(1));
                    st.compute.as_mut().unwrap().saturating_record(r.compute_ns.max(1));
                    let q = JointVec::from(r.q);
                    let qdes = traj2.sample(r.t).q;
                    // A refused answer is never applied: the statistics take the torque the
                    // plant holds instead (and the last trusted s and ||W||_F).
                    if !r.refused_answer {
                        last_ok = (r.tau, r.s, r.weight_norm);
                    }
                    let (tau, s, wn) = last_ok;
                    metrics.push(r.t, &q, &qdes, &JointVec::from(tau), &JointVec::from(s), wn);
                }
                if let (Some(w), false) = (trace.as_mut(), r.late_answer) {
                    let f = |v: &[f64; 6]| v.iter().map(|x| format!("{x:.9e}")).collect::<Vec<_>>().join(",");
                    let g = |v: &[f64; 6]| v.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(",");
                    writeln!(
                        w,
                        "{},{:.6},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                        r.tick, r.t, f(&r.q), f(&r.tau), r.latency_ns, r.compute_ns, r.lateness_ns, r.missed as u8, r.safe as u8,
                        g(&r.qd), r.weight_norm, r.answered as u8, r.torque_flags, r.injected, r.published as u8, (r.rejected || r.dropped) as u8, r.braked as u8, r.answer_pid
                    )?;
                }
            }
            if last_print.elapsed() >= Duration::from_secs(1) {
                if rejected_window > 0 {
                    // Rate-limited: one line per second however many were refused.
                    eprintln!("plant: {rejected_window} torque(s) refused in the last second (non-finite, beyond the limits, or dropped by an injection): previous torque held");
                    rejected_window = 0;
                }
                if !quiet {
                    let l = st.latency.as_ref().unwrap();
                    eprintln!(
                        "plant: tick {ticks}, misses {misses}, latency p50 {:.1} µs p99 {:.1} µs max {:.1} µs, wake-up lateness p99 {:.1} µs",
                        l.value_at_quantile(0.5) as f64 / 1e3,
                        l.value_at_quantile(0.99) as f64 / 1e3,
                        l.max() as f64 / 1e3,
                        st.lateness.as_ref().unwrap().value_at_quantile(0.99) as f64 / 1e3
                    );
                }
                last_print = Instant::now();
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
        if let Some(mut w) = trace {
            w.flush()?;
        }
        if rejected_window > 0 {
            eprintln!("plant: {rejected_window} torque(s) refused in the last second");
        }
        Ok((st, metrics, ev))
    })?;
    let ncpu = core_affinity::get_core_ids().map(|v| v.len()).unwrap_or(1);
    let cpu = if no_pin { None } else { Some(cpu_arg.unwrap_or(0).min(ncpu.saturating_sub(1))) };
    let fifo = if no_rt || busy_poll { None } else { Some(priority) };
    // The controller's liveness (a pidfd per controller pid). The thread sleeps until the
    // controller exits: under SCHED_FIFO one above the loop, so that it wakes at once on a
    // loaded machine. Spawned before the RT setup (unpinned).
    let (watch, watch_thread) = PeerWatch::spawn("plant-watch", fifo.map(|p| (p + 1).min(99)))?;
    let grant = rt::setup_realtime("plant", &RtOptions { cpu, fifo_priority: fifo, mlockall: !no_rt, cpu_dma_latency: !no_rt });
    let settings =
        LoopSettings { period_ns, last_tick, lockstep, miss_limit, lockstep_timeout_s: 10.0, injections: injections.iter().map(|i| i.ticks(period_ns)).collect(), watch: Some(watch.clone()) };
    let outcome = plant_loop(&mut ep, &mut plant, &settings, &mut prod, &rt::STOP);
    finished.store(true, Ordering::Release);
    watch.stop();
    let _ = watch_thread.join();
    let (st, metrics, ev) = stats.join().map_err(|_| anyhow::anyhow!("statistics thread panicked"))??;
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
    let report = metrics.finish(&controller_name);
    let mut summary = serde_json::to_value(&report)?;
    let m = summary.as_object_mut().unwrap();
    m.insert("cycles".into(), outcome.ticks.into());
    m.insert("samples".into(), metrics.samples().into());
    m.insert("answered".into(), ev.answered.into());
    m.insert("deadline_misses".into(), outcome.misses.into());
    m.insert("latency_us".into(), serde_json::to_value(Percentiles::from_ns(st.latency.as_ref().unwrap()))?);
    m.insert("compute_us".into(), serde_json::to_value(Percentiles::from_ns(st.compute.as_ref().unwrap()))?);
    m.insert("jitter_us".into(), serde_json::to_value(Percentiles::from_ns(st.lateness.as_ref().unwrap()))?);
    m.insert("faults".into(), faults);
    m.insert("safe_stop_events".into(), ev.safe_stops.into());
    m.insert("miss_events".into(), ev.misses.into());
    m.insert("unanswered_ticks".into(), serde_json::to_value(&ev.unanswered)?);
    // The whole distributions ([value_ns, count] per recorded bucket), for percentile plots
    // (`rbfst latency --plot`) beyond the five percentiles above.
    let hist = |h: &hdrhistogram::Histogram<u64>| -> serde_json::Value { h.iter_recorded().map(|v| serde_json::json!([v.value_iterated_to(), v.count_at_value()])).collect::<Vec<_>>().into() };
    m.insert("latency_hist_ns".into(), hist(st.latency.as_ref().unwrap()));
    m.insert("compute_hist_ns".into(), hist(st.compute.as_ref().unwrap()));
    m.insert("controller_pids".into(), ev.controller_pids.into());
    m.insert(
        "injections".into(),
        injections
            .iter()
            .map(|i| {
                let t = i.ticks(period_ns);
                serde_json::json!({"kind": i.kind.name(), "start_tick": t.start, "end_tick": t.end})
            })
            .collect::<Vec<_>>()
            .into(),
    );
    m.insert("period_ns".into(), period_ns.into());
    m.insert("lockstep".into(), lockstep.into());
    m.insert("wait".into(), (if busy_poll { "busy" } else { "event" }).into());
    m.insert("rt".into(), serde_json::to_value(&grant)?);
    m.insert("records_dropped".into(), outcome.records_dropped.into());
    if outcome.diverged {
        m.insert("diverged_at_tick".into(), outcome.diverged_tick.into());
    }
    if let Some((k, v)) = outcome.protective_stop {
        m.insert("protective_stop".into(), serde_json::json!({"tick": k, "joint": v.joint + 1, "reason": v.to_string()}));
    }
    if let Some(p) = &a.summary {
        write_or_fallback("--summary", p, &(serde_json::to_string_pretty(&summary)? + "\n"))?;
    }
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
