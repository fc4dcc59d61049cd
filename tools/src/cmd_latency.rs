//! `rbfst latency`: the loop's latency against its floor, in one run.
//!
//! Four phases, one after the other, each for `--duration` seconds at `--rate` Hz with the
//! same wait strategy and pinning:
//!
//! 1. **loop**: the real `plant` and `controller` processes (`cmd_run::run_processes`); the
//!    plant measures each cycle from the state's stamp to the torque received, the controller
//!    reports its compute time, the plant counts deadline misses.
//! 2. **floor**: a bare iceoryx2 ping-pong between two `rbfst latency-peer` processes, paced
//!    and set up like the plant and the controller ([`crate::latency`]).
//! 3. **timer**: the bare absolute-deadline sleep's wake-up lateness (`rbfst latency-peer timer`).
//! 4. **cyclictest** (rt-tests) with the timer's settings, installed with apt-get when missing.
//!
//! Prints the percentiles side by side with the ratios loop/floor and loop/(floor + compute),
//! checks the targets of docs/latency.md, writes the JSON (`--json`) and the percentile plot
//! (`--plot`, SVG + PNG).

use crate::cmd_run;
use crate::latency::{self, ListenerWait, PlotLine};
use crate::rt_args::RtArgs;
use anyhow::{bail, Context, Result};
use clap::Parser;
use hdrhistogram::Histogram;
use plotters::style::RGBColor;
use rbfst_ipc::rt::{Percentiles, STOP};
use rbfst_ipc::transport::WaitMode;
use rbfst_wire::eprintln_line as eprintln;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// How the processes wait for the peer's sample (`--wait`: event | busy | wake-ahead[:LEAD_US];
/// the peers also take busy-no-events, the floor without notifies).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wait {
    /// Block on the iceoryx2 event listener (the default of `plant` and `controller`).
    Event,
    /// Spin on the subscriber (bounded by the wait's timeout; SCHED_OTHER).
    Busy,
    /// Spin, and send no event notify (nobody waits for it): the floor of the busy loop
    /// without its notifies.
    BusyNoEvents,
    /// The controller sleeps until LEAD before the state is due, then spins; the plant spins
    /// only in the answer's window (SCHED_FIFO kept).
    WakeAhead {
        /// LEAD, µs (None: measured).
        lead_us: Option<u32>,
    },
}

impl Wait {
    pub fn mode(self) -> WaitMode {
        match self {
            Wait::Event => WaitMode::Event,
            Wait::Busy | Wait::BusyNoEvents => WaitMode::BusyPoll,
            Wait::WakeAhead { .. } => WaitMode::WakeAhead { spin_ns: 0 },
        }
    }
    fn name(self) -> &'static str {
        match self {
            Wait::Event => "event",
            Wait::Busy => "busy",
            Wait::BusyNoEvents => "busy-no-events",
            Wait::WakeAhead { .. } => "wake-ahead",
        }
    }
    /// The `--wait` value that gives this choice.
    fn spec(self) -> String {
        match self {
            Wait::WakeAhead { lead_us: Some(l) } => format!("wake-ahead:{l}"),
            w => w.name().to_owned(),
        }
    }
    pub fn lead_us(self) -> Option<u32> {
        match self {
            Wait::WakeAhead { lead_us } => lead_us,
            _ => None,
        }
    }
}

/// `--wait`'s parser: the configuration's (`loop.wait`), plus `busy-no-events`.
pub fn parse_wait(s: &str) -> Result<Wait, String> {
    use rbfst_scenario::config::WaitChoice;
    if s == "busy-no-events" {
        return Ok(Wait::BusyNoEvents);
    }
    Ok(match WaitChoice::parse(s)? {
        WaitChoice::Event => Wait::Event,
        WaitChoice::Busy => Wait::Busy,
        WaitChoice::WakeAhead { lead_us } => Wait::WakeAhead { lead_us },
    })
}

/// Arguments of `rbfst latency`.
#[derive(clap::Args, Clone)]
pub struct Args {
    /// Loop rate, Hz (period = 1/rate).
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Length of each phase (loop, floor, timer, cyclictest), s.
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Wait strategy of every phase: event (block on the iceoryx2 event), busy (spin), or
    /// wake-ahead[:LEAD_US] (sleep until LEAD before the sample is due, then spin; docs/latency.md).
    #[arg(long, value_parser = parse_wait, default_value = "event")]
    pub wait: Wait,
    /// Write the results as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Draw the percentile plot: FILE.svg and FILE.png (an .svg/.png extension is replaced).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// The real-time flags.
    #[command(flatten)]
    pub rt: RtArgs,
    /// The arm of the loop phase: `--robot NAME`, `--urdf FILE`, `--calibration FILE.yaml`.
    #[command(flatten)]
    pub robot: rbfst_urdf::RobotArgs,
    /// Also run the loop phase with `--record FILE.mcap` (right after the one without, in the
    /// same invocation) and print both: the recording's cost on the loop (docs/foxglove.md).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Skip cyclictest.
    #[arg(long)]
    pub no_cyclictest: bool,
    /// Do not install rt-tests when cyclictest is missing (skip it instead).
    #[arg(long)]
    pub no_install: bool,
    /// Controller of the loop phase: rbf-stsmc | smc | rbf | stsmc.
    #[arg(long, default_value = "rbf-stsmc")]
    pub controller: String,
    /// Print the processes' status lines.
    #[arg(long)]
    pub verbose: bool,
    /// How the floor's event wait blocks: poll (ppoll + try_wait) or timed (iceoryx2's
    /// `Listener::timed_wait`, jiffy-rounded timeouts); for before/after comparisons.
    #[arg(long, value_enum, default_value_t = ListenerWait::Poll, hide = true)]
    pub floor_listener_wait: ListenerWait,
}

/// Child processes that are stopped (SIGTERM, then SIGKILL) when dropped.
struct Peers(Vec<(&'static str, Child)>);

impl Drop for Peers {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            if let Ok(None) = c.try_wait() {
                // SAFETY: kill(2) on our own child.
                unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
                let t0 = Instant::now();
                while t0.elapsed() < Duration::from_secs(2) && matches!(c.try_wait(), Ok(None)) {
                    std::thread::sleep(Duration::from_millis(10));
                }
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

impl Peers {
    /// Waits until every child has exited successfully (error on the first failure, a signal
    /// to us, or `timeout`).
    fn wait_all(&mut self, timeout: Duration) -> Result<()> {
        let t0 = Instant::now();
        let mut done = vec![false; self.0.len()];
        while !done.iter().all(|d| *d) {
            if STOP.load(Ordering::SeqCst) {
                bail!("interrupted");
            }
            if t0.elapsed() > timeout {
                bail!("the latency peers did not finish within {timeout:?}");
            }
            for (i, (name, c)) in self.0.iter_mut().enumerate() {
                if !done[i] {
                    if let Some(s) = c.try_wait()? {
                        if !s.success() {
                            bail!("latency peer '{name}' failed ({s})");
                        }
                        done[i] = true;
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(())
    }
}

fn peer_command(role: &str, a: &Args, wait: Wait, period_ns: u64, prefix: &str, out: Option<&Path>) -> Result<Command> {
    let exe = std::env::current_exe().context("locating rbfst")?;
    let mut c = Command::new(exe);
    c.args(["latency-peer", role, "--prefix", prefix, "--period-ns", &period_ns.to_string(), "--duration", &a.duration.to_string(), "--wait", &wait.spec()]);
    a.rt.pass_on(&mut c);
    if let Some(o) = out {
        c.arg("--out").arg(o);
    }
    if let Some(n) = a.rt.plant_cpu {
        c.args(["--plant-cpu", &n.to_string()]);
    }
    if let Some(n) = a.rt.controller_cpu {
        c.args(["--controller-cpu", &n.to_string()]);
    }
    if a.floor_listener_wait == ListenerWait::Timed {
        c.args(["--listener-wait", "timed"]);
    }
    c.stdin(Stdio::null());
    Ok(c)
}

/// `cmd_run::Args` for the loop phase, built through its own parser (so that defaults stay
/// `rbfst run`'s).
#[derive(Parser)]
#[command(no_binary_name = true)]
struct RunOnly {
    #[command(flatten)]
    run: cmd_run::Args,
}

fn loop_args(a: &Args, period_ns: u64, prefix: &str) -> Result<cmd_run::Args> {
    let mut t: Vec<String> = ["--duration", &a.duration.to_string(), "--controller", &a.controller, "--period-ns", &period_ns.to_string(), "--prefix", prefix].iter().map(|s| s.to_string()).collect();
    match a.wait {
        Wait::Busy | Wait::BusyNoEvents => t.push("--busy-poll".into()),
        Wait::WakeAhead { .. } => t.extend(["--wait".to_string(), a.wait.spec()]),
        // Explicit: a real-time `rbfst run` without a wait chosen waits ahead.
        Wait::Event => t.extend(["--wait".to_string(), "event".to_string()]),
    }
    if a.rt.no_rt {
        t.push("--no-rt".into());
    } else if a.rt.no_pin {
        t.push("--no-pin".into());
    }
    if a.verbose {
        t.push("--verbose".into());
    }
    t.extend(a.robot.args("--robot"));
    let pinned = a.rt.pinned();
    if pinned {
        for (flag, cpu) in [("--plant-cpu", a.rt.plant_cpu), ("--controller-cpu", a.rt.controller_cpu)] {
            if let Some(n) = cpu {
                t.extend([flag.to_string(), n.to_string()]);
            }
        }
    }
    match RunOnly::try_parse_from(&t) {
        Ok(r) => Ok(r.run),
        Err(e) => bail!("building the loop's arguments: {e}"),
    }
}

fn pct(v: &Value) -> Result<Percentiles> {
    serde_json::from_value(v.clone()).context("percentiles in the plant's summary")
}

fn p_of(h: &Histogram<u64>) -> Percentiles {
    Percentiles::from_ns(h)
}

fn add(a: &Percentiles, b: &Percentiles) -> Percentiles {
    Percentiles { p50: a.p50 + b.p50, p90: a.p90 + b.p90, p99: a.p99 + b.p99, p999: a.p999 + b.p999, max: a.max + b.max }
}

fn ratio(a: &Percentiles, b: &Percentiles) -> Percentiles {
    let r = |x: f64, y: f64| if y > 0.0 { x / y } else { f64::NAN };
    Percentiles { p50: r(a.p50, b.p50), p90: r(a.p90, b.p90), p99: r(a.p99, b.p99), p999: r(a.p999, b.p999), max: r(a.max, b.max) }
}

fn read_file(p: &Path) -> String {
    std::fs::read_to_string(p).map(|s| s.trim().to_string()).unwrap_or_default()
}

/// Kernel facts for the settings: release, version string, PREEMPT_RT.
fn kernel() -> Value {
    let release = read_file(Path::new("/proc/sys/kernel/osrelease"));
    let version = read_file(Path::new("/proc/sys/kernel/version"));
    let rt = read_file(Path::new("/sys/kernel/realtime")) == "1" || version.contains("PREEMPT_RT");
    json!({ "release": release, "version": version, "preempt_rt": rt, "cmdline_isolcpus": read_file(Path::new("/proc/cmdline")).contains("isolcpus") })
}

fn loadavg() -> f64 {
    read_file(Path::new("/proc/loadavg")).split_whitespace().next().and_then(|s| s.parse().ok()).unwrap_or(f64::NAN)
}

/// The settings every phase runs with, from the command line.
struct Setup<'a> {
    a: &'a Args,
    period_ns: u64,
    pinned: bool,
    rt: bool,
    /// The private directory of the phases' result files.
    tmp: PathBuf,
    phase_timeout: Duration,
    /// The settings in one line (stderr at the start, stdout with the table).
    banner: String,
}

/// What the loop phase (plant + controller) measured.
struct LoopPhase {
    summary: Value,
    latency: Percentiles,
    compute: Percentiles,
    lateness: Percentiles,
    misses: u64,
    cycles: u64,
    answered: u64,
    /// Full distributions when the plant reports them (`latency_hist_ns`, `compute_hist_ns`).
    latency_hist: Option<Histogram<u64>>,
    compute_hist: Option<Histogram<u64>>,
}

/// What a peer phase (the floor, the timer) wrote, and its histograms.
struct PeerPhase {
    json: Value,
    hist: Histogram<u64>,
    lateness_hist: Option<Histogram<u64>>,
}

/// The numbers compared: the floor's, the timer's and cyclictest's percentiles, their sums
/// and ratios with the loop's, and the targets.
struct Results {
    floor: Percentiles,
    timer: Percentiles,
    floor_late: Percentiles,
    cyclic: Option<Percentiles>,
    floor_plus_compute: Percentiles,
    r_floor: Percentiles,
    r_fc: Percentiles,
    p50_limit: f64,
    p999_limit: f64,
    t_p50: bool,
    t_p999: bool,
    t_miss: bool,
    /// The zero-miss target applies: neither the bare timer nor the plant's own wake-ups in
    /// the loop stalled for more than [`STALL_US`].
    t_miss_applies: bool,
}

/// A timer wake-up later than this is a stall of the machine, µs: where the bare timer or the
/// plant's own wake-ups show one, the zero-miss target of issue 22 does not apply.
const STALL_US: f64 = 1_000.0;

/// `rbfst latency`.
pub fn run(a: Args) -> Result<()> {
    let (s, loop_prefix, cyclic_bin) = prepare(&a)?;
    let load_start = loadavg();
    eprintln!("latency: {}", s.banner);
    let lp = loop_phase(&s, &loop_prefix)?;
    let recorded = match &a.record {
        Some(p) => Some(recorded_loop_phase(&s, &format!("{loop_prefix}_rec"), p, &lp)?),
        None => None,
    };
    let prefix = format!("rbfst_latency_floor_{}", std::process::id());
    let floor = floor_phase(&s, &prefix, a.wait)?;
    // Busy and wake-ahead are judged against the bare busy ping-pong without notifies too.
    let floor_ne = match a.wait {
        Wait::Busy | Wait::WakeAhead { .. } => Some(floor_phase(&s, &format!("{prefix}_ne"), Wait::BusyNoEvents)?),
        _ => None,
    };
    let timer = timer_phase(&s, &prefix)?;
    let cyclic = cyclic_bin.as_deref().and_then(|bin| cyclictest_phase(&s, bin));
    let load_end = loadavg();
    let _ = std::fs::remove_dir_all(&s.tmp);
    let r = results(&lp, &floor, &timer, cyclic.as_ref());
    let k = kernel();
    print_results(&s, &k, (load_start, load_end), &lp, &floor, &r);
    let spin = spin_results(&s, &lp, &floor, floor_ne.as_ref(), &timer);
    print_spin_results(&spin);
    let mut result = result_json(&s, k.clone(), (load_start, load_end), &lp, &floor, &timer, cyclic.as_ref(), &r);
    if let Some(m) = result.as_object_mut() {
        m.insert("cpu_percent".into(), spin["cpu_percent"].clone());
        m.insert("floor_busy_no_events_us".into(), spin["floor_busy_no_events_us"].clone());
        m.insert("spin_targets".into(), spin["targets"].clone());
        m.insert("wake_ahead".into(), lp.summary["controller_process"]["wake_ahead"].clone());
    }
    if let (Some(rec), Some(m)) = (recorded, result.as_object_mut()) {
        m.insert("loop_recording".into(), rec);
    }
    if let Some(p) = &a.json {
        if let Some(d) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        }
        std::fs::write(p, serde_json::to_string_pretty(&result)? + "\n").with_context(|| format!("writing {}", p.display()))?;
        eprintln!("latency: wrote {}", p.display());
    }
    if let Some(p) = &a.plot {
        plot(&s, p, &k, &lp, &floor, &timer, cyclic.as_ref(), &r)?;
    }
    Ok(())
}

/// Checks the settings once (as a run's), fails early (binaries, outputs, the loop's
/// arguments) and installs cyclictest now, not between phases.
fn prepare(a: &Args) -> Result<(Setup<'_>, String, Option<PathBuf>)> {
    if !(a.rate.is_finite() && a.rate > 0.0 && a.rate <= 100_000.0) {
        bail!("--rate {}: must be a rate in (0, 100000] Hz", a.rate);
    }
    // The same checks as a run's, once: the period the rate gives, the duration, the CPUs.
    let mut o = rbfst_scenario::config::Overrides::new();
    o.opt_u64("loop.period_ns", "--rate", Some((1e9 / a.rate).round() as u64)).opt("scenario.duration_s", "--duration", Some(a.duration)).opt(
        "scenario.controller",
        "--controller",
        Some(a.controller.clone()),
    );
    a.rt.cpu_overrides(&mut o).robot(&a.robot);
    // The wait with the period: a LEAD above half the period is refused here, as in a run.
    if a.wait != Wait::BusyNoEvents {
        o.opt("loop.wait", "--wait", Some(a.wait.spec()));
    }
    rbfst_scenario::config::RunConfig::resolve(None, &o)?;
    for (flag, path) in [("--json", &a.json), ("--plot", &a.plot), ("--record", &a.record)] {
        if let Some(p) = path {
            rbfst_scenario::outputs::check_output_file(flag, p)?;
        }
    }
    rbfst_ipc::rt::install_stop_handler();
    let period_ns = (1e9 / a.rate).round() as u64;
    let pinned = a.rt.pinned();
    let rt = !a.rt.no_rt;
    let loop_prefix = format!("rbfst_latency_loop_{}", std::process::id());
    cmd_run::sibling_binary("plant")?;
    cmd_run::sibling_binary("controller")?;
    loop_args(a, period_ns, &loop_prefix)?;
    let cyclic_bin = if a.no_cyclictest {
        None
    } else {
        match latency::ensure_cyclictest(!a.no_install) {
            Ok(p) => Some(p),
            Err(e) => {
                eprintln!("latency: skipping cyclictest: {e:#}");
                None
            }
        }
    };
    let tmp = rbfst_ipc::ipc_files::private_tmp_dir()?.join(format!("rbfst-latency-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let banner = format!(
        "{} Hz (period {:.1} µs), {} s per phase, {} wait, {}, {}",
        a.rate,
        period_ns as f64 / 1e3,
        a.duration,
        a.wait.name(),
        if pinned { "pinned" } else { "unpinned" },
        if rt { "SCHED_FIFO (event and wake-ahead waits) + mlockall + cpu_dma_latency 0" } else { "no RT setup" }
    );
    let phase_timeout = Duration::from_secs_f64(a.duration + 60.0);
    Ok((Setup { a, period_ns, pinned, rt, tmp, phase_timeout, banner }, loop_prefix, cyclic_bin))
}

/// 1. The loop: plant + controller, as `rbfst run`.
fn loop_phase(s: &Setup, loop_prefix: &str) -> Result<LoopPhase> {
    eprintln!("latency: [1/4] loop: plant + controller ({} s)", s.a.duration);
    let run_args = loop_args(s.a, s.period_ns, loop_prefix)?;
    let summary_path = s.tmp.join("plant-summary.json");
    let summary = cmd_run::run_processes(&run_args, &summary_path).context("loop phase")?;
    Ok(LoopPhase {
        latency: pct(&summary["latency_us"])?,
        compute: pct(&summary["compute_us"])?,
        lateness: pct(&summary["jitter_us"])?,
        misses: summary["deadline_misses"].as_u64().unwrap_or(0),
        cycles: summary["cycles"].as_u64().unwrap_or(0),
        answered: summary["answered"].as_u64().or(summary["faults"]["answered"].as_u64()).context("the plant's summary has no 'answered' count")?,
        latency_hist: summary.get("latency_hist_ns").map(latency::hist_from_json).transpose()?,
        compute_hist: summary.get("compute_hist_ns").map(latency::hist_from_json).transpose()?,
        summary,
    })
}

/// 1b. The loop again with `--record FILE`, then 1c once more without: an A-B-A design, so
/// the recorded run's latency is judged against the spread of the two runs without (`base`
/// and the repeat) measured around it on the same machine.
fn recorded_loop_phase(s: &Setup, prefix: &str, file: &Path, base: &LoopPhase) -> Result<Value> {
    eprintln!("latency: [1b/4] loop with --record {} ({} s)", file.display(), s.a.duration);
    let mut run_args = loop_args(s.a, s.period_ns, prefix)?;
    run_args.telemetry.record = Some(file.to_path_buf());
    let summary = cmd_run::run_processes(&run_args, &s.tmp.join("plant-summary-recorded.json")).context("loop phase with --record")?;
    let latency = pct(&summary["latency_us"])?;
    let misses = summary["deadline_misses"].as_u64().unwrap_or(0);
    let dropped = summary["telemetry_dropped"].as_u64().unwrap_or(0);
    eprintln!("latency: [1c/4] loop without --record again ({} s)", s.a.duration);
    let again_args = loop_args(s.a, s.period_ns, &format!("{prefix}_again"))?;
    let again = cmd_run::run_processes(&again_args, &s.tmp.join("plant-summary-again.json")).context("loop phase without --record, repeated")?;
    let again_latency = pct(&again["latency_us"])?;
    let again_misses = again["deadline_misses"].as_u64().unwrap_or(0);
    // Within noise: no worse than the worse of the two runs without.
    let within_spread = latency.p999 <= base.latency.p999.max(again_latency.p999);
    let line = |name: &str, p: &Percentiles, m: u64| format!("{name:<16} p50 {:8.1}  p99 {:8.1}  p99.9 {:8.1}  max {:8.1} µs, {m} misses", p.p50, p.p99, p.p999, p.max);
    let ratio = |x: f64| if base.latency.p999 > 0.0 { x / base.latency.p999 } else { f64::NAN };
    println!("loop latency, same invocation, without, with --record, and without again:");
    println!("  {}", line("without", &base.latency, base.misses));
    println!("  {}, telemetry_dropped {dropped}", line("with --record", &latency, misses));
    println!("  {}", line("without again", &again_latency, again_misses));
    println!(
        "  p99.9 with / without {:.2}, without again / without {:.2}: {}",
        ratio(latency.p999),
        ratio(again_latency.p999),
        if within_spread { "within the spread of the runs without" } else { "worse than both runs without" }
    );
    Ok(json!({
        "record": file.display().to_string(), "loop_us": latency, "deadline_misses": misses, "telemetry_dropped": dropped,
        "records_dropped": summary["records_dropped"], "without_loop_us": base.latency, "without_deadline_misses": base.misses,
        "without_again_loop_us": again_latency, "without_again_deadline_misses": again_misses, "within_spread": within_spread,
    }))
}

/// Runs `rbfst latency-peer ROLE` processes (role, what it is, its result file if any) to
/// their end; returns the JSON the last one with a result file wrote.
fn run_peers(s: &Setup, prefix: &str, wait: Wait, peers_of: &[(&'static str, &str, Option<&Path>)]) -> Result<Value> {
    let mut out = None;
    {
        let mut peers = Peers(Vec::new());
        for &(role, what, result) in peers_of {
            if let Some(r) = result {
                let _ = std::fs::remove_file(r);
                out = Some(r);
            }
            peers.0.push((role, peer_command(role, s.a, wait, s.period_ns, prefix, result)?.spawn().with_context(|| format!("starting {what}"))?));
        }
        peers.wait_all(s.phase_timeout)?;
    }
    let out = out.context("no peer writes a result")?;
    Ok(serde_json::from_str(&std::fs::read_to_string(out).with_context(|| format!("reading {}", out.display()))?)?)
}

/// 2. The floor: the bare iceoryx2 ping-pong, two processes.
fn floor_phase(s: &Setup, prefix: &str, wait: Wait) -> Result<PeerPhase> {
    eprintln!("latency: [2/4] floor: bare iceoryx2 ping-pong, two processes, {} wait ({} s)", wait.name(), s.a.duration);
    let out = s.tmp.join(format!("floor-{}.json", wait.name()));
    let json = run_peers(s, prefix, wait, &[("floor-controller", "the floor's controller side", None), ("floor-plant", "the floor's plant side", Some(&out))]).context("the floor's result")?;
    Ok(PeerPhase { hist: latency::hist_from_json(&json["rtt_hist_ns"])?, lateness_hist: Some(latency::hist_from_json(&json["lateness_hist_ns"])?), json })
}

/// 3. The bare absolute-deadline timer.
fn timer_phase(s: &Setup, prefix: &str) -> Result<PeerPhase> {
    eprintln!("latency: [3/4] timer: bare absolute-deadline sleep ({} s)", s.a.duration);
    let out = s.tmp.join("timer.json");
    let json = run_peers(s, prefix, s.a.wait, &[("timer", "the timer process", Some(&out))]).context("the timer's result")?;
    Ok(PeerPhase { hist: latency::hist_from_json(&json["lateness_hist_ns"])?, lateness_hist: None, json })
}

/// 4. cyclictest, with the timer's settings; `None` (said on stderr) when it fails.
fn cyclictest_phase(s: &Setup, bin: &Path) -> Option<latency::Cyclictest> {
    eprintln!("latency: [4/4] cyclictest ({} s)", s.a.duration);
    let prio = (s.rt && !matches!(s.a.wait, Wait::Busy | Wait::BusyNoEvents)).then_some(85);
    match latency::run_cyclictest(bin, s.period_ns, s.a.duration, s.pinned.then(|| s.a.rt.plant_cpu.unwrap_or(0)), prio, s.rt) {
        Ok(c) => Some(c),
        Err(e) => {
            eprintln!("latency: cyclictest failed: {e:#}");
            None
        }
    }
}

fn results(lp: &LoopPhase, floor: &PeerPhase, timer: &PeerPhase, cyclic: Option<&latency::Cyclictest>) -> Results {
    let floor_p = p_of(&floor.hist);
    let fc = add(&floor_p, &lp.compute);
    let (p50_limit, p999_limit) = (1.2 * fc.p50, 1.5 * fc.p999);
    Results {
        floor: floor_p,
        timer: p_of(&timer.hist),
        floor_late: floor.lateness_hist.as_ref().map(p_of).unwrap_or_default(),
        cyclic: cyclic.map(|c| p_of(&c.hist)),
        floor_plus_compute: fc,
        r_floor: ratio(&lp.latency, &floor_p),
        r_fc: ratio(&lp.latency, &fc),
        p50_limit,
        p999_limit,
        t_p50: lp.latency.p50 <= p50_limit,
        t_p999: lp.latency.p999 <= p999_limit,
        t_miss: lp.misses == 0,
        t_miss_applies: p_of(&timer.hist).max <= STALL_US && lp.lateness.max <= STALL_US,
    }
}

/// The table on stdout: every phase's percentiles, the ratios, the misses and the targets.
fn print_results(s: &Setup, k: &Value, (load_start, load_end): (f64, f64), lp: &LoopPhase, floor: &PeerPhase, r: &Results) {
    println!("rbfst latency: {}", s.banner);
    println!(
        "kernel {} ({}), {} CPUs, load average {:.2} at start, {:.2} at end",
        k["release"].as_str().unwrap_or("?"),
        if k["preempt_rt"].as_bool().unwrap_or(false) { "PREEMPT_RT" } else { "not PREEMPT_RT" },
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
        load_start,
        load_end
    );
    println!();
    println!("{:<34}{:>10}{:>10}{:>10}{:>10}{:>10}", "[µs]", "p50", "p90", "p99", "p99.9", "max");
    let row = |name: &str, p: &Percentiles| println!("{name:<34}{:>10.1}{:>10.1}{:>10.1}{:>10.1}{:>10.1}", p.p50, p.p90, p.p99, p.p999, p.max);
    row("loop (state stamp -> torque back)", &lp.latency);
    row("floor (bare iceoryx2 ping-pong)", &r.floor);
    row("controller compute", &lp.compute);
    row("floor + compute", &r.floor_plus_compute);
    row("timer lateness (bare)", &r.timer);
    if let Some(c) = &r.cyclic {
        row("cyclictest", c);
    } else {
        println!("{:<34}{:>10}", "cyclictest", "skipped");
    }
    row("plant wake-up lateness (loop)", &lp.lateness);
    row("floor wake-up lateness", &r.floor_late);
    let rrow = |name: &str, p: &Percentiles| println!("{name:<34}{:>9.2}x{:>9.2}x{:>9.2}x{:>9.2}x{:>9.2}x", p.p50, p.p90, p.p99, p.p999, p.max);
    rrow("loop / floor", &r.r_floor);
    rrow("loop / (floor + compute)", &r.r_fc);
    println!();
    let misses = lp.misses;
    println!("deadline misses: loop {misses} of {} ticks ({} answered), floor {} of {}", lp.cycles, lp.answered, floor.json["misses"].as_u64().unwrap_or(0), floor.json["ticks"]);
    if misses > 0 {
        println!("  {}", rbfst_tools::misses::cause_line(&lp.summary["misses_by_cause"]));
    }
    let verdict = |b: bool| if b { "PASS" } else { "FAIL" };
    println!("targets:");
    println!("  loop p50   <= 1.2 x (floor p50 + compute p50)     : {:.1} <= {:.1} µs  {}", lp.latency.p50, r.p50_limit, verdict(r.t_p50));
    println!("  loop p99.9 <= 1.5 x (floor p99.9 + compute p99.9) : {:.1} <= {:.1} µs  {}", lp.latency.p999, r.p999_limit, verdict(r.t_p999));
    let applies = if r.t_miss_applies {
        format!("applies: no timer stall over {STALL_US:.0} µs")
    } else {
        format!("does not apply: bare timer max {:.0} µs, plant wake-up max {:.0} µs", r.timer.max, lp.lateness.max)
    };
    let scope = if s.period_ns == 1_000_000 && s.a.duration >= 60.0 { "1 kHz, 60 s" } else { "the target is for 1 kHz over 60 s" };
    println!("  zero deadline misses ({scope}; {applies}): {misses}  {}", verdict(r.t_miss));
}

/// CPU per process and, for busy and wake-ahead, the targets of issue 22 against the bare busy
/// ping-pong without notifies (`floor_ne`): p50 <= 1.2 (busy) or 1.3 (wake-ahead) x (that
/// floor's p50 + compute p50), and for wake-ahead at most 15 % CPU per process.
fn spin_results(s: &Setup, lp: &LoopPhase, floor: &PeerPhase, floor_ne: Option<&PeerPhase>, timer: &PeerPhase) -> Value {
    let cpu = json!({
        "plant": lp.summary["cpu_percent"],
        "controller": lp.summary["controller_process"]["cpu_percent"],
        "floor_plant": floor.json["cpu_percent"],
        "timer": timer.json["cpu_percent"],
    });
    let Some(ne) = floor_ne else {
        return json!({ "cpu_percent": cpu, "floor_busy_no_events_us": null, "targets": null });
    };
    let ne_p = p_of(&ne.hist);
    let factor = if s.a.wait == Wait::Busy { 1.2 } else { 1.3 };
    let limit = factor * (ne_p.p50 + lp.compute.p50);
    let cpu_ok = ["plant", "controller"].iter().all(|k| cpu[k].as_f64().is_some_and(|c| c <= 15.0));
    json!({
        "cpu_percent": cpu,
        "floor_busy_no_events_us": ne_p,
        "targets": {
            "p50": { "value_us": lp.latency.p50, "limit_us": limit, "factor": factor, "pass": lp.latency.p50 <= limit },
            "cpu_15_percent": { "pass": s.a.wait == Wait::Busy || cpu_ok },
        },
    })
}

fn print_spin_results(v: &Value) {
    let c = &v["cpu_percent"];
    let f = |x: &Value| x.as_f64().map_or("?".to_string(), |x| format!("{x:.1} %"));
    println!("cpu: plant {}, controller {}, floor plant side {}, bare timer {}", f(&c["plant"]), f(&c["controller"]), f(&c["floor_plant"]), f(&c["timer"]));
    if let Some(p50) = v["floor_busy_no_events_us"]["p50"].as_f64() {
        let t = &v["targets"]["p50"];
        println!(
            "  loop p50 <= {} x (bare busy ping-pong without notifies p50 {p50:.1} + compute p50): {:.1} <= {:.1} µs  {}",
            t["factor"],
            t["value_us"].as_f64().unwrap_or(f64::NAN),
            t["limit_us"].as_f64().unwrap_or(f64::NAN),
            if t["pass"].as_bool() == Some(true) { "PASS" } else { "FAIL" }
        );
    }
}

/// The `--json` document (docs/latency.md).
#[allow(clippy::too_many_arguments)]
fn result_json(s: &Setup, k: Value, (load_start, load_end): (f64, f64), lp: &LoopPhase, floor: &PeerPhase, timer: &PeerPhase, cyclic: Option<&latency::Cyclictest>, r: &Results) -> Value {
    let (a, pinned, summary) = (s.a, s.pinned, &lp.summary);
    json!({
        "settings": {
            "rate_hz": a.rate,
            "period_ns": s.period_ns,
            "duration_s": a.duration,
            "wait": a.wait.name(),
            "pinned": pinned,
            "plant_cpu": pinned.then(|| a.rt.plant_cpu.unwrap_or(0)),
            "controller_cpu": pinned.then(|| a.rt.controller_cpu.unwrap_or(std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1) - 1)),
            "rt": s.rt,
            "controller": a.controller,
            "cpus": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
            "kernel": k,
            "loadavg_start": load_start,
            "loadavg_end": load_end,
            "unix_time": std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0),
            "rbfst_version": env!("CARGO_PKG_VERSION"),
        },
        "loop_us": lp.latency,
        "floor_us": r.floor,
        "timer_us": r.timer,
        "compute_us": lp.compute,
        "deadline_misses": lp.misses,
        "cyclictest_us": r.cyclic,
        "cyclictest_command": cyclic.map(|c| c.command.clone()),
        "cyclictest_overflows": cyclic.map(|c| c.overflows),
        "floor_plus_compute_us": r.floor_plus_compute,
        "plant_lateness_us": lp.lateness,
        "floor_lateness_us": r.floor_late,
        "ratios": { "loop_over_floor": r.r_floor, "loop_over_floor_plus_compute": r.r_fc },
        "targets": {
            "p50": { "value_us": lp.latency.p50, "limit_us": r.p50_limit, "pass": r.t_p50 },
            "p999": { "value_us": lp.latency.p999, "limit_us": r.p999_limit, "pass": r.t_p999 },
            "zero_misses": { "value": lp.misses, "pass": r.t_miss, "applies": r.t_miss_applies, "stall_limit_us": STALL_US, "timer_max_us": r.timer.max, "plant_wake_max_us": lp.lateness.max },
            "misses_by_cause": summary["misses_by_cause"],
        },
        "ticks": { "loop": lp.cycles, "loop_answered": lp.answered, "floor": floor.json["ticks"], "timer": timer.json["ticks"] },
        "floor_misses": floor.json["misses"].as_u64().unwrap_or(0),
        "loop_records_dropped": summary["records_dropped"],
        "rt": { "plant": summary["rt"], "floor_plant": floor.json["rt"], "timer": timer.json["rt"] },
    })
}

/// `--plot`: the percentile curves of every phase (a 5-point curve where the plant reported
/// percentiles only).
#[allow(clippy::too_many_arguments)]
fn plot(s: &Setup, p: &Path, k: &Value, lp: &LoopPhase, floor: &PeerPhase, timer: &PeerPhase, cyclic: Option<&latency::Cyclictest>, r: &Results) -> Result<()> {
    let a = s.a;
    let (svg, png) = latency::plot_paths(p);
    let nums = |p: &Percentiles| format!("p50 {:.1}, p99.9 {:.1}, max {:.1} µs", p.p50, p.p999, p.max);
    let curve_of = |h: &Option<Histogram<u64>>, p: &Percentiles| match h {
        Some(h) => (latency::curve(h), ""),
        None => (latency::curve_from_percentiles(p, lp.answered), " (5 percentiles)"),
    };
    let mut lines = Vec::new();
    let (loop_pts, note) = curve_of(&lp.latency_hist, &lp.latency);
    lines.push(PlotLine { label: format!("loop{note}: {}", nums(&lp.latency)), color: RGBColor(214, 39, 40), dashed: false, points: loop_pts });
    lines.push(PlotLine { label: format!("floor, bare iceoryx2 ping-pong: {}", nums(&r.floor)), color: RGBColor(31, 119, 180), dashed: false, points: latency::curve(&floor.hist) });
    let (cpts, cnote) = curve_of(&lp.compute_hist, &lp.compute);
    lines.push(PlotLine { label: format!("controller compute{cnote}: {}", nums(&lp.compute)), color: RGBColor(44, 160, 44), dashed: false, points: cpts });
    lines.push(PlotLine { label: format!("bare timer wake-up lateness: {}", nums(&r.timer)), color: RGBColor(148, 103, 189), dashed: false, points: latency::curve(&timer.hist) });
    if let Some(c) = cyclic {
        lines.push(PlotLine { label: format!("cyclictest: {}", nums(&p_of(&c.hist))), color: RGBColor(90, 90, 90), dashed: true, points: latency::curve(&c.hist) });
    }
    let title = format!("rbfst latency: {} Hz, {} wait, {}, {} s, kernel {}", a.rate, a.wait.name(), if s.pinned { "pinned" } else { "unpinned" }, a.duration, k["release"].as_str().unwrap_or("?"));
    latency::plot(&svg, &png, &title, &lines)?;
    eprintln!("latency: wrote {} and {}", svg.display(), png.display());
    Ok(())
}
