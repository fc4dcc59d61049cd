//! `plant`: the simulated UR10 process. Ticks on absolute deadlines (clock_nanosleep,
//! TIMER_ABSTIME) or in lockstep, publishes the state over iceoryx2, applies the torque that
//! answers the previous state, counts deadline misses and enters the safe state after K
//! consecutive ones. A non-real-time thread turns the loop's records into statistics, the
//! tracking metrics, a status line each second, an optional CSV trace and the summary JSON.

use anyhow::{bail, Context, Result};
use clap::Parser;
use rbfst_controller::{JointVec, Trajectory};
use rbfst_plant::rt::{plant_loop, LoopSettings, TickRecord};
use rbfst_plant::{Plant, PlantConfig};
use rbfst_shared::metrics::TrackingMetrics;
use rbfst_shared::rt::{self, ns_histogram, Percentiles, RtOptions};
use rbfst_shared::scenario::DesiredTrajectory;
use rbfst_shared::transport::{EndpointConfig, PlantEndpoint, ServiceNames, WaitMode};
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(name = "plant", version, about = "rbfst simulated UR10 plant process (iceoryx2)")]
struct Args {
    /// Service prefix shared with the controller.
    #[arg(long, default_value = "rbfst")]
    prefix: String,
    /// quintic | sine | PATH.csv (the plant starts at rest at its first point)
    #[arg(long, default_value = "quintic")]
    trajectory: String,
    /// Controller name, for the summary.
    #[arg(long, default_value = "rbf-stsmc")]
    controller: String,
    /// Tick period, ns.
    #[arg(long, default_value_t = 1_000_000)]
    period_ns: u64,
    /// Run length, s (default: the trajectory's duration).
    #[arg(long)]
    duration: Option<f64>,
    /// Wait for each torque, no deadlines (bit-exact with `rbfst sim`).
    #[arg(long)]
    lockstep: bool,
    /// Consecutive deadline misses before the safe state.
    #[arg(long, default_value_t = 10)]
    miss_limit: u32,
    /// Disturbance amplitude, N m.
    #[arg(long)]
    disturbance: Option<f64>,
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
    /// SCHED_FIFO priority.
    #[arg(long, default_value_t = 85)]
    priority: i32,
    /// Seconds to wait for the controller to appear.
    #[arg(long, default_value_t = 30.0)]
    handshake_timeout: f64,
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
}

#[path = "../rtde_server.rs"]
mod rtde_server;

fn main() {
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

fn run() -> Result<()> {
    let a = Args::parse();
    rt::install_stop_handler();
    if let Some(addr) = a.rtde.clone() {
        return rtde_server::run(rtde_server::Options {
            addr, model: a.rtde_model, trajectory: a.trajectory, controller: a.controller, duration: a.duration, miss_limit: a.miss_limit, disturbance: a.disturbance,
            handshake_timeout: a.handshake_timeout, summary: a.summary, trace: a.trace, quiet: a.quiet, cpu: a.cpu, no_pin: a.no_pin, no_rt: a.no_rt, priority: a.priority,
        });
    }
    if a.period_ns == 0 {
        bail!("--period-ns 0: the period must be positive");
    }
    if a.miss_limit == 0 {
        bail!("--miss-limit 0: must be at least 1");
    }
    let traj = DesiredTrajectory::from_name(&a.trajectory)?;
    let duration = a.duration.unwrap_or_else(|| traj.duration());
    if !(duration.is_finite() && duration > 0.0) {
        bail!("--duration {duration}: must be a positive number of seconds");
    }
    let mut cfg = PlantConfig::default();
    if let Some(d) = a.disturbance {
        if !d.is_finite() || d < 0.0 {
            bail!("--disturbance {d}: must be a finite amplitude >= 0 N m");
        }
        cfg.disturbance_amplitude_nm = d;
    }
    let dt = a.period_ns as f64 / 1e9;
    let last_tick = (duration / dt).round() as u64;
    let mut plant = Plant::new(cfg, traj.start());
    let names = ServiceNames::new(&a.prefix)?;
    let ecfg = EndpointConfig { wait_mode: if a.busy_poll { WaitMode::BusyPoll } else { WaitMode::Event }, ..EndpointConfig::default() };
    let mut ep = PlantEndpoint::create(&names, &ecfg).with_context(|| format!("creating the plant endpoint under prefix '{}'", a.prefix))?;
    ep.wait_for_controller(Duration::from_secs_f64(a.handshake_timeout)).context("waiting for the controller")?;

    let (mut prod, mut cons) = rtrb::RingBuffer::<TickRecord>::new(1 << 16);
    let finished = Arc::new(AtomicBool::new(false));
    let fin2 = finished.clone();
    let quiet = a.quiet;
    let trace_path = a.trace.clone();
    let period_ns = a.period_ns;
    let traj2 = traj.clone();
    let miss_limit = a.miss_limit;
    let stats = std::thread::Builder::new().name("plant-stats".into()).spawn(move || -> Result<(Stats, TrackingMetrics, serde_json::Value)> {
        let mut st = Stats { latency: Some(ns_histogram()), compute: Some(ns_histogram()), lateness: Some(ns_histogram()) };
        let mut metrics = TrackingMetrics::new(last_tick as f64 * dt, dt);
        let mut trace = match &trace_path {
            Some(p) => {
                let mut w = std::io::BufWriter::new(std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?);
                writeln!(w, "tick,t,q1,q2,q3,q4,q5,q6,tau1,tau2,tau3,tau4,tau5,tau6,latency_ns,compute_ns,lateness_ns,missed,safe")?;
                Some(w)
            }
            None => None,
        };
        let (mut misses, mut consecutive, mut detect_max, mut rejected, mut nonfinite, mut oor, mut answered) = (0u64, 0u64, 0u64, 0u64, 0u64, 0u64, 0u64);
        let mut last_print = Instant::now();
        let mut ticks = 0u64;
        loop {
            let mut got = false;
            while let Ok(r) = cons.pop() {
                got = true;
                if !r.late_answer {
                    ticks += 1;
                    st.lateness.as_mut().unwrap().saturating_record(r.lateness_ns.max(1));
                }
                if r.missed {
                    misses += 1;
                    consecutive += 1;
                } else if !r.late_answer {
                    consecutive = 0;
                }
                if r.entered_safe {
                    detect_max = detect_max.max(consecutive);
                    eprintln!("plant: SAFE STATE at tick {} (t = {:.3} s): {} consecutive deadline misses; zero torque + joint damping", r.tick, r.t, miss_limit);
                }
                if r.left_safe {
                    eprintln!("plant: torques resumed at tick {} (t = {:.3} s): leaving the safe state", r.tick, r.t);
                }
                if r.rejected {
                    rejected += 1;
                }
                if r.answered {
                    answered += 1;
                    st.latency.as_mut().unwrap().saturating_record(r.latency_ns.max(1));
                    st.compute.as_mut().unwrap().saturating_record(r.compute_ns.max(1));
                    use rbfst_shared::samples::torque_flags as tf;
                    if r.torque_flags & tf::FAULT_NONFINITE_STATE != 0 {
                        nonfinite += 1;
                    }
                    if r.torque_flags & tf::FAULT_OUT_OF_RANGE != 0 {
                        oor += 1;
                    }
                    let q = JointVec::from(r.q);
                    let qdes = traj2.sample(r.t).q;
                    metrics.push(r.t, &q, &qdes, &JointVec::from(r.tau), &JointVec::from(r.s), r.weight_norm);
                }
                if let (Some(w), false) = (trace.as_mut(), r.late_answer) {
                    let f = |v: &[f64; 6]| v.iter().map(|x| format!("{x:.9e}")).collect::<Vec<_>>().join(",");
                    writeln!(w, "{},{:.6},{},{},{},{},{},{},{}", r.tick, r.t, f(&r.q), f(&r.tau), r.latency_ns, r.compute_ns, r.lateness_ns, r.missed as u8, r.safe as u8)?;
                }
            }
            if !quiet && last_print.elapsed() >= Duration::from_secs(1) {
                let l = st.latency.as_ref().unwrap();
                eprintln!(
                    "plant: tick {ticks}, misses {misses}, latency p50 {:.1} µs p99 {:.1} µs max {:.1} µs, wake-up lateness p99 {:.1} µs",
                    l.value_at_quantile(0.5) as f64 / 1e3,
                    l.value_at_quantile(0.99) as f64 / 1e3,
                    l.max() as f64 / 1e3,
                    st.lateness.as_ref().unwrap().value_at_quantile(0.99) as f64 / 1e3
                );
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
        let faults = serde_json::json!({
            "deadline_misses": misses,
            "safe_stops": 0,
            "detect_periods_max": detect_max,
            "controller_restarts": 0,
            "nonfinite_states": nonfinite,
            "out_of_range_states": oor,
            "stale_periods": 0,
            "rejected_torques": rejected,
            "answered": answered,
            "period_ns": period_ns,
        });
        Ok((st, metrics, faults))
    })?;

    let ncpu = core_affinity::get_core_ids().map(|v| v.len()).unwrap_or(1);
    let cpu = if a.no_pin { None } else { Some(a.cpu.unwrap_or(0).min(ncpu.saturating_sub(1))) };
    let fifo = if a.no_rt || a.busy_poll { None } else { Some(a.priority) };
    let grant = rt::setup_realtime("plant", &RtOptions { cpu, fifo_priority: fifo, mlockall: !a.no_rt, cpu_dma_latency: !a.no_rt });
    let settings = LoopSettings { period_ns: a.period_ns, last_tick, lockstep: a.lockstep, miss_limit: a.miss_limit, lockstep_timeout_s: 10.0 };
    let outcome = plant_loop(&mut ep, &mut plant, &settings, &mut prod, &rt::STOP);
    finished.store(true, Ordering::Release);
    let (st, metrics, mut faults) = stats.join().map_err(|_| anyhow::anyhow!("statistics thread panicked"))??;
    faults["safe_stops"] = outcome.safe_stops.into();
    let report = metrics.finish(&a.controller);
    let mut summary = serde_json::to_value(&report)?;
    let m = summary.as_object_mut().unwrap();
    m.insert("cycles".into(), outcome.ticks.into());
    m.insert("samples".into(), metrics.samples().into());
    m.insert("deadline_misses".into(), outcome.misses.into());
    m.insert("latency_us".into(), serde_json::to_value(Percentiles::from_ns(st.latency.as_ref().unwrap()))?);
    m.insert("compute_us".into(), serde_json::to_value(Percentiles::from_ns(st.compute.as_ref().unwrap()))?);
    m.insert("jitter_us".into(), serde_json::to_value(Percentiles::from_ns(st.lateness.as_ref().unwrap()))?);
    m.insert("faults".into(), faults);
    m.insert("lockstep".into(), a.lockstep.into());
    m.insert("wait".into(), (if a.busy_poll { "busy" } else { "event" }).into());
    m.insert("rt".into(), serde_json::to_value(&grant)?);
    m.insert("records_dropped".into(), outcome.records_dropped.into());
    if let Some(p) = &a.summary {
        std::fs::write(p, serde_json::to_string_pretty(&summary)? + "\n").with_context(|| format!("writing {}", p.display()))?;
    }
    if outcome.lockstep_timeout {
        bail!("lockstep: no torque answered a state within 10 s; stopped");
    }
    if outcome.stopped {
        eprintln!("plant: stopped by signal after {} ticks", outcome.ticks);
        std::process::exit(130);
    }
    Ok(())
}
