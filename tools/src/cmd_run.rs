//! `rbfst run`: the main job. Starts the plant and the controller as two processes under a
//! fresh iceoryx2 prefix, runs the point-to-point motion in real time (or lockstep), prints
//! the tracking table and the loop statistics, writes the summary JSON, and stops both
//! cleanly — also on Ctrl-C and when either dies. `--restart-controller` starts a new
//! controller when it dies; `--inject` passes fault injections to the plant; `--config`
//! passes one TOML file with every parameter to both.

use crate::rt_args::RtArgs;
use anyhow::{bail, Context, Result};
use rbfst_scenario::config::WaitChoice;
use rbfst_scenario::metrics::TrackingReport;
use rbfst_wire::eprintln_line as eprintln;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Arguments of `rbfst run`.
#[derive(clap::Args, Clone)]
pub struct Args {
    /// Run length, s (default: the trajectory's 10 s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// rbf-stsmc | smc | rbf | stsmc
    #[arg(long, default_value = "rbf-stsmc")]
    pub controller: String,
    /// quintic | sine | PATH.csv
    #[arg(long, default_value = "quintic")]
    pub trajectory: String,
    /// Lockstep: the plant waits for each torque (bit-exact with `rbfst sim`).
    #[arg(long)]
    pub lockstep: bool,
    /// Write the summary JSON here.
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Busy-poll instead of blocking on events (both processes; `--wait busy`).
    #[arg(long)]
    pub busy_poll: bool,
    /// How both processes wait for the peer's sample: event | busy | wake-ahead[:LEAD_US]
    /// (`loop.wait`; docs/latency.md) [default: wake-ahead; event with --lockstep or --via-rtde].
    #[arg(long, value_name = "MODE")]
    pub wait: Option<String>,
    /// Tick period, ns.
    #[arg(long, default_value_t = 1_000_000)]
    pub period_ns: u64,
    /// iceoryx2 service prefix (default: a fresh one per run).
    #[arg(long)]
    pub prefix: Option<String>,
    /// The real-time flags.
    #[command(flatten)]
    pub rt: RtArgs,
    /// The arm: `--robot NAME`, `--urdf FILE`, `--calibration FILE.yaml`, passed to both
    /// processes (docs/robots.md).
    #[command(flatten)]
    pub robot: rbfst_urdf::RobotArgs,
    /// The arm as the configuration resolved it ([`Args::resolve_config`]).
    #[arg(skip)]
    pub arm: Option<Box<rbfst_urdf::Robot>>,
    /// Write a CSV trace of every tick here.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// `--record`, `--foxglove`, `--foxglove-rate`, passed to the process that owns the
    /// per-tick data (the plant, or the UR emulator with --via-rtde).
    #[command(flatten)]
    pub telemetry: rbfst_telemetry::TelemetryArgs,
    /// Print the processes' status lines each second.
    #[arg(long)]
    pub verbose: bool,
    /// Consecutive misses before the plant's safe state.
    #[arg(long, default_value_t = 10)]
    pub miss_limit: u32,
    /// Over RTDE instead: plant as a UR RTDE server (500 Hz) <-> TCP <-> rbfst rtde-bridge <-> iceoryx2 <-> controller.
    #[arg(long)]
    pub via_rtde: bool,
    /// TOML file with every parameter (config/default.toml documents them), passed to both
    /// processes; flags given on the command line override it.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Inject a fault in the plant: KIND@T[:MS] (nan-state, inf-state, spike, stale,
    /// torque-drop; see `plant --help`). Repeatable; passed through to the plant.
    #[arg(long, value_name = "KIND@T[:MS]")]
    pub inject: Vec<String>,
    /// When the controller dies before the run ends, start a new one under the same prefix
    /// (at most 10 times): it re-initialises from the measured state while the plant holds
    /// its safe state, and the motion completes.
    #[arg(long)]
    pub restart_controller: bool,
}

/// Most controller restarts `--restart-controller` makes in one run.
pub const MAX_RESTARTS: u32 = 10;

impl Args {
    /// The command line's values as overrides of the configuration (`m`: this subcommand's
    /// matches, to tell a flag given from a default; without them every value counts as
    /// given).
    pub fn overrides(&self, m: Option<&clap::ArgMatches>) -> rbfst_scenario::config::Overrides {
        let given = |id: &str| m.is_none_or(|m| m.value_source(id) == Some(clap::parser::ValueSource::CommandLine));
        let mut o = rbfst_scenario::config::Overrides::new();
        o.opt("prefix", "--prefix", self.prefix.clone())
            .opt("scenario.controller", "--controller", given("controller").then(|| self.controller.clone()))
            .opt("scenario.trajectory", "--trajectory", given("trajectory").then(|| self.trajectory.clone()))
            .opt("scenario.duration_s", "--duration", self.duration)
            .opt_u64("loop.period_ns", "--period-ns", given("period_ns").then_some(self.period_ns))
            .opt_u64("loop.miss_limit", "--miss-limit", given("miss_limit").then_some(u64::from(self.miss_limit)))
            .flag("loop.lockstep", "--lockstep", self.lockstep)
            .flag("loop.busy_poll", "--busy-poll", self.busy_poll)
            .opt("loop.wait", "--wait", self.wait.clone());
        o.robot(&self.robot);
        self.rt.cpu_overrides(&mut o).opt("rt.enabled", "--no-rt", self.rt.no_rt.then_some(false)).opt("rt.pin", "--no-pin", (self.rt.no_rt || self.rt.no_pin).then_some(false));
        o
    }

    /// Checks the command line and the `--config` file together, once (the same checks for a
    /// flag and for a key), and takes from the file every value not given on the command line.
    pub fn resolve_config(&mut self, m: Option<&clap::ArgMatches>) -> Result<()> {
        let c = rbfst_scenario::config::RunConfig::resolve(self.config.as_deref(), &self.overrides(m))?;
        self.controller = c.scenario.controller.name().to_string();
        self.trajectory = c.scenario.trajectory.clone();
        self.duration = c.scenario.duration_s;
        self.period_ns = c.timing.period_ns;
        self.miss_limit = c.timing.miss_limit;
        self.lockstep = c.timing.lockstep;
        self.busy_poll = c.timing.busy_poll;
        // `rbfst run`'s own default for a real-time run: wake-ahead (docs/latency.md,
        // "Default"). Lockstep has no deadlines to wake ahead of, and the RTDE bridge has no
        // wake-ahead wait: the event wait there.
        let wake_ahead = !(c.timing.wait_given || c.timing.lockstep || self.via_rtde);
        self.wait = Some(if wake_ahead { WaitChoice::WakeAhead { lead_us: None }.spec() } else { c.timing.wait.spec() });
        self.rt.no_rt = !c.rt.enabled;
        self.rt.no_pin |= !c.rt.pin;
        self.rt.plant_cpu = c.rt.plant_cpu;
        self.rt.controller_cpu = c.rt.controller_cpu;
        self.prefix = c.prefix.clone();
        self.arm = Some(Box::new(c.robot));
        // The file's choice of arm with the flags over it, for the processes that take flags only
        // (`--via-rtde`'s emulator, controller and bridge).
        self.robot = c.robot_args;
        // The telemetry flags over the file's [telemetry], passed on to the process that records.
        self.telemetry = self.telemetry.over(&c.telemetry);
        Ok(())
    }
}

/// Directory holding the `plant` and `controller` binaries: beside this executable.
pub fn sibling_binary(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating rbfst")?;
    let dir = exe.parent().context("rbfst has no directory")?;
    for d in [dir.to_path_buf(), dir.join("..")] {
        let p = d.join(name);
        if p.is_file() {
            return Ok(p);
        }
    }
    bail!("cannot find the '{name}' binary beside {} (build the workspace: cargo build --release)", exe.display())
}

struct Kids {
    plant: Option<Child>,
    controller: Option<Child>,
}

impl Drop for Kids {
    fn drop(&mut self) {
        for c in [self.plant.as_mut(), self.controller.as_mut()].into_iter().flatten() {
            if let Ok(None) = c.try_wait() {
                // SIGTERM first so the process can leave its shared memory clean.
                // SAFETY: plain kill(2) on our own child.
                unsafe {
                    libc::kill(c.id() as i32, libc::SIGTERM);
                }
                let t0 = Instant::now();
                while t0.elapsed() < Duration::from_secs(2) {
                    if let Ok(Some(_)) = c.try_wait() {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

fn describe(s: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (s.code(), s.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(sig)) => format!("signal {sig}"),
        _ => "unknown status".into(),
    }
}

/// Removes, when dropped, the iceoryx2 resources that dead processes of this user left behind
/// (a killed plant or controller), and this user's global node counter when no node of the
/// user is alive: `rbfst run` leaves nothing in /dev/shm or its home on any exit path it
/// controls, signals included.
struct LeftoverCleanup;

impl Drop for LeftoverCleanup {
    fn drop(&mut self) {
        use rbfst_ipc::ipc_files::{cleanup_dead_nodes, ipc_home, list_nodes, NodeLiveness};
        let _ = cleanup_dead_nodes();
        let alive = list_nodes().map(|n| n.iter().any(|n| n.liveness == NodeLiveness::Alive)).unwrap_or(true);
        if let (false, Ok(home)) = (alive, ipc_home()) {
            rbfst_ipc::ipc_files::remove_global_counter(home);
        }
    }
}

/// A temporary file removed when dropped.
struct TempFile(PathBuf);

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Runs the two processes; returns the plant's summary JSON, with the controller's in it as
/// `controller_process`.
pub fn run_processes(a: &Args, summary_path: &Path) -> Result<serde_json::Value> {
    let prefix = a.prefix.clone().unwrap_or_else(|| format!("rbfst_run_{}", std::process::id()));
    let plant_bin = sibling_binary("plant")?;
    let ctrl_bin = sibling_binary("controller")?;
    // The first controller computes the RBF centres and leaves them here; a restarted one
    // reads them back (the same bits) and starts in milliseconds instead of seconds.
    let private = rbfst_ipc::ipc_files::private_tmp_dir()?;
    let centres = TempFile(private.join(format!("rbfst-run-{}-{}-centres.json", std::process::id(), prefix.replace('/', "_"))));
    // The controller's own summary, embedded in the run's as `controller_process` (its
    // skipped states are half of what `rbfst sim --replay` needs).
    let ctrl_summary = TempFile(private.join(format!("rbfst-run-{}-{}-controller.json", std::process::id(), prefix.replace('/', "_"))));
    let (mut pc, mut cc) = commands(a, &prefix, summary_path, (&plant_bin, &ctrl_bin), &centres.0, &ctrl_summary.0);
    // Dropped after `kids` (declared before it): once both processes are gone, on every way
    // out of this function, the resources of any of them that died are removed.
    let _leftovers = LeftoverCleanup;
    let mut kids = Kids { plant: None, controller: None };
    kids.controller = Some(cc.spawn().with_context(|| format!("starting {}", ctrl_bin.display()))?);
    kids.plant = Some(pc.spawn().with_context(|| format!("starting {}", plant_bin.display()))?);
    eprintln!("rbfst run: prefix {prefix}, plant pid {}, controller pid {}", kids.plant.as_ref().map_or(0, Child::id), kids.controller.as_ref().map_or(0, Child::id));
    rbfst_ipc::rt::install_stop_handler();
    supervise(a, &mut kids, &mut cc, &ctrl_bin)?;
    drop(kids);
    merged_summary(summary_path, &ctrl_summary.0)
}

/// The plant's and the controller's command lines for run `a` under `prefix`; the controller
/// leaves its RBF centres in `centres` (a restarted one reads them back) and its summary in
/// `ctrl_summary`.
fn commands(a: &Args, prefix: &str, summary_path: &Path, bins: (&Path, &Path), centres: &Path, ctrl_summary: &Path) -> (Command, Command) {
    let (plant_bin, ctrl_bin) = bins;
    let quiet = !a.verbose;
    let mut pc = Command::new(plant_bin);
    pc.args(["--prefix", prefix, "--trajectory", &a.trajectory, "--controller", &a.controller, "--period-ns", &a.period_ns.to_string()])
        .args(["--miss-limit", &a.miss_limit.to_string()])
        .arg("--summary")
        .arg(summary_path);
    if let Some(t) = &a.trace {
        pc.arg("--trace").arg(t);
    }
    a.telemetry.pass_on(&mut pc);
    for i in &a.inject {
        pc.arg("--inject").arg(i);
    }
    let mut cc = Command::new(ctrl_bin);
    cc.args(["--prefix", prefix, "--controller", &a.controller, "--trajectory", &a.trajectory, "--period-ns", &a.period_ns.to_string()]);
    // Both know the run's length: the plant runs for it, the controller clusters its RBF
    // centres over it (a long CSV run for 10 s is clustered over 10 s).
    if let Some(d) = a.duration {
        pc.args(["--duration", &d.to_string()]);
        cc.args(["--duration", &d.to_string()]);
    }
    if let Some(f) = &a.config {
        pc.arg("--config").arg(f);
        cc.arg("--config").arg(f);
    }
    a.robot.pass_on(&mut pc, "--robot");
    a.robot.pass_on(&mut cc, "--robot");
    cc.arg("--centres-cache").arg(centres);
    cc.arg("--summary").arg(ctrl_summary);
    if a.lockstep {
        pc.arg("--lockstep");
    }
    if let Some(n) = a.rt.plant_cpu {
        pc.args(["--cpu", &n.to_string()]);
    }
    if let Some(n) = a.rt.controller_cpu {
        cc.args(["--cpu", &n.to_string()]);
    }
    for c in [&mut pc, &mut cc] {
        if a.busy_poll {
            c.arg("--busy-poll");
        } else if let Some(w) = a.wait.as_deref().filter(|w| *w != "event") {
            c.args(["--wait", w]);
        }
        a.rt.pass_on(c);
        if quiet {
            c.arg("--quiet");
        }
        c.stdin(Stdio::null());
    }
    (pc, cc)
}

/// Watches both processes until the run ends: the plant's exit ends it (the controller follows
/// on END_OF_RUN), a controller that dies is restarted up to [`MAX_RESTARTS`] times with
/// `--restart-controller`, anything else is an error naming who stopped and how.
fn supervise(a: &Args, kids: &mut Kids, cc: &mut Command, ctrl_bin: &Path) -> Result<()> {
    let mut restarts = 0u32;
    loop {
        if rbfst_ipc::rt::STOP.load(std::sync::atomic::Ordering::SeqCst) {
            bail!("interrupted: both processes stopped");
        }
        if let Some(s) = kids.plant.as_mut().expect("the plant is watched until its exit is seen").try_wait()? {
            kids.plant = None;
            if !s.success() {
                bail!("the plant stopped with {}", describe(s));
            }
            // The controller ends on END_OF_RUN; give it a moment.
            let c = kids.controller.as_mut().expect("the controller is watched until its exit is seen");
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(3) {
                if c.try_wait()?.is_some() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            if let Some(s) = c.try_wait()? {
                kids.controller = None;
                if !s.success() {
                    bail!("the controller stopped with {}", describe(s));
                }
            }
            break;
        }
        if let Some(s) = kids.controller.as_mut().expect("the controller is watched until its exit is seen").try_wait()? {
            kids.controller = None;
            if !s.success() && a.restart_controller && restarts < MAX_RESTARTS {
                // The plant holds its safe state meanwhile; the new controller cleans up the
                // dead one's iceoryx2 resources and rejoins from the measured state.
                restarts += 1;
                let c = cc.spawn().with_context(|| format!("restarting {}", ctrl_bin.display()))?;
                eprintln!("rbfst run: the controller died ({}); restart {restarts}: controller pid {}", describe(s), c.id());
                kids.controller = Some(c);
                continue;
            }
            // A controller that ended cleanly saw END_OF_RUN: the plant is finishing too.
            if s.success() {
                let p = kids.plant.as_mut().expect("the plant is watched until its exit is seen");
                let t0 = Instant::now();
                while t0.elapsed() < Duration::from_secs(5) {
                    if let Some(ps) = p.try_wait()? {
                        kids.plant = None;
                        if !ps.success() {
                            bail!("the plant stopped with {}", describe(ps));
                        }
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
                if kids.plant.is_none() {
                    break;
                }
            }
            bail!("the controller died ({}) before the run ended; the plant was stopped", describe(s));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}

/// The plant's summary with the (last) controller's in it as `controller_process` and each
/// miss's cause (`misses_by_cause`, [`rbfst_tools::misses`]), written back.
fn merged_summary(summary_path: &Path, ctrl_summary: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(summary_path).with_context(|| format!("reading the plant's summary {}", summary_path.display()))?;
    let mut v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("parsing the plant's summary {}", summary_path.display()))?;
    let Some(m) = v.as_object_mut() else { return Ok(v) };
    // The (last) controller's summary, if it wrote one (a killed controller does not).
    if let Ok(text) = std::fs::read_to_string(ctrl_summary) {
        match serde_json::from_str::<serde_json::Value>(&text) {
            Ok(c) => drop(m.insert("controller_process".into(), c)),
            Err(e) => eprintln!("rbfst run: the controller's summary {} is not JSON ({e}); left out of the run's", ctrl_summary.display()),
        }
    }
    let causes = rbfst_tools::misses::misses_by_cause(&v);
    v["misses_by_cause"] = causes;
    rbfst_scenario::outputs::write_or_fallback("--summary", summary_path, &(serde_json::to_string_pretty(&v)? + "\n"))?;
    Ok(v)
}

pub fn run(mut a: Args, m: Option<&clap::ArgMatches>) -> Result<()> {
    a.resolve_config(m)?;
    for (flag, path) in [("--summary", &a.summary), ("--trace", &a.trace), ("--record", &a.telemetry.record)] {
        if let Some(p) = path {
            rbfst_scenario::outputs::check_output_file(flag, p)?;
        }
    }
    if let Some((addr, _)) = a.telemetry.live()? {
        eprintln!("rbfst run: Foxglove live on ws://{addr} while the run goes on (Foxglove: Open connection, Foxglove WebSocket; the plant prints the address it serves)");
    }
    if a.via_rtde {
        if let Some(w) = a.wait.as_deref().filter(|w| w.starts_with("wake-ahead")) {
            bail!("--wait {w}: not available with --via-rtde (the bridge and its controller wait on the event or busy-poll; accepted there: event, busy)");
        }
        return crate::cmd_bridge::run_via_rtde(&a);
    }
    let tmp = rbfst_ipc::ipc_files::private_tmp_dir()?.join(format!("rbfst-run-{}.json", std::process::id()));
    let summary_path = a.summary.clone().unwrap_or(tmp.clone());
    // Removed on every way out (an interrupted or failed run too) when no --summary was asked.
    let _tmp = a.summary.is_none().then(|| TempFile(tmp.clone()));
    let v = run_processes(&a, &summary_path)?;
    let report: TrackingReport = serde_json::from_value(v.clone()).context("plant summary")?;
    rbfst_tools::table::print_tracking(&report);
    let p = |k: &str| rbfst_tools::table::percentiles_line(&v[k]);
    println!("loop ({}, {} wait): {} cycles, {} deadline misses", if a.lockstep { "lockstep" } else { "real time" }, v["wait"].as_str().unwrap_or("event"), v["cycles"], v["deadline_misses"]);
    println!("  latency  [µs]  {}", p("latency_us"));
    println!("  compute  [µs]  {}", p("compute_us"));
    println!("  wake-up lateness [µs]  {}", p("jitter_us"));
    if v["deadline_misses"].as_u64().is_some_and(|n| n > 0) {
        println!("  {}", rbfst_tools::misses::cause_line(&v["misses_by_cause"]));
    }
    if let Some(f) = v["faults"].as_object() {
        let items: Vec<String> = f.iter().map(|(k, x)| format!("{k} {x}")).collect();
        println!("faults: {}", items.join(", "));
    }
    Ok(())
}
