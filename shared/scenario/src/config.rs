//! One TOML file for every parameter of a run: the service prefix, the scenario, the loop's
//! timing, the controller's gains and limits (and N), the true plant (perturbation, friction,
//! disturbance, limits, safe state) and the real-time settings. `config/default.toml` is the
//! commented default; [`RunConfig::default`] is the same, and a test keeps the two equal.
//!
//! Loading refuses, at start and before anything runs, every bad value with a message naming
//! the key and the value: an unknown key (`deny_unknown_fields`), a wrong type, an array of
//! the wrong length, a negative, zero or NaN gain, a zero period, ... ([`ConfigError`]).
//! Command-line flags of the binaries override the file.
//!
//! N (the number of RBF nodes) is a const generic of the core; the binaries are built with
//! [`RBF_NODES`] = 120 ([`crate::scenario::HostController`]). A file asking for another N is
//! refused with a message saying so (change `RBF_NODES` and rebuild for another size).

pub use crate::flags::{RtArgs, ScenarioArgs};
use crate::overrides::set_dotted;
pub use crate::overrides::Overrides;
use crate::plant_config::{Friction, Perturbation, PlantConfig};
use crate::scenario::{controller_kind, DesiredTrajectory, RBF_NODES};
use rbfst_controller::{ControllerKind, Gains, ParamError, NJ};
pub use rbfst_urdf::RobotArgs;
use rbfst_urdf::{Robot, ROBOT_NAMES};
use rbfst_wire::names::ServiceNames;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Longest run, s (one day).
pub const MAX_DURATION_S: f64 = 86_400.0;
/// Shortest tick period, ns (100 kHz).
pub const MIN_PERIOD_NS: u64 = 10_000;
/// Longest tick period, ns (1 s; `controller.dt_max_s` bounds it further).
pub const MAX_PERIOD_NS: u64 = 1_000_000_000;
/// Most ticks in one run (a day at 1 kHz is 8.64e7).
pub const MAX_TICKS: u64 = 100_000_000;
/// Longest handshake wait, s.
pub const MAX_HANDSHAKE_S: f64 = 3_600.0;
/// Longest rejoin blend, s.
pub const MAX_REJOIN_S: f64 = 60.0;
/// Longest brake delay of the safe state, s.
pub const MAX_BRAKE_DELAY_S: f64 = 60.0;

/// A configuration that cannot be used: the file, and the key and value at fault.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read (the OS error follows as the source: `{path}: No such file`).
    #[error("{path}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// Not TOML, an unknown key, or a value of the wrong type (toml's message names the key,
    /// the line and the value).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// What toml said.
        message: String,
    },
    /// A value of the right type that is not acceptable.
    #[error("{path}: {key} = {value}: {reason}")]
    Invalid {
        /// The file.
        path: String,
        /// Dotted key, with an index for array entries: `controller.lambda[1]`.
        key: String,
        /// The value as given.
        value: String,
        /// Why it is refused.
        reason: String,
    },
}

impl ConfigError {
    /// The dotted key at fault, if the error is about one value.
    pub fn key(&self) -> Option<&str> {
        match self {
            ConfigError::Invalid { key, .. } => Some(key),
            _ => None,
        }
    }
}

/// What runs: which law, which trajectory, how long.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioConfig {
    /// rbf-stsmc | smc | rbf | stsmc.
    pub controller: ControllerKind,
    /// quintic | sine | csv:PATH | PATH.csv.
    pub trajectory: String,
    /// Run length, s; `None`: the trajectory's duration.
    pub duration_s: Option<f64>,
}

/// The loop's timing and its fault thresholds.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopConfig {
    /// Tick period, ns.
    pub period_ns: u64,
    /// Consecutive ticks without an applicable torque before the plant's safe state.
    pub miss_limit: u32,
    /// Lockstep: the plant waits for each answer (bit-exact with `rbfst sim`).
    pub lockstep: bool,
    /// Spin instead of blocking on iceoryx2 events (the same as `wait == WaitChoice::Busy`).
    pub busy_poll: bool,
    /// How both processes wait for the peer's sample (`loop.wait`, `--wait`).
    pub wait: WaitChoice,
    /// `loop.wait` or `loop.busy_poll = true` given (`rbfst run` has a default of its own).
    pub wait_given: bool,
    /// How long each process waits for its peer at start, s.
    pub handshake_timeout_s: f64,
}

/// How the plant and the controller wait for the peer's sample: `loop.wait` / `--wait`
/// (`event`, `busy`, `wake-ahead[:LEAD_US]`; docs/latency.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum WaitChoice {
    /// Block on the iceoryx2 event (the default).
    #[default]
    Event,
    /// Spin on the subscriber (`--busy-poll`).
    Busy,
    /// The controller sleeps until LEAD µs before the state is due, then spins a bounded time;
    /// the plant spins only in the window where the answer is expected.
    WakeAhead {
        /// LEAD, µs; `None`: the p99.9 of the first second's timer lateness, clamped.
        lead_us: Option<u32>,
    },
}

/// Most LEAD `wake-ahead:LEAD_US` accepts, µs (and at most half the period).
pub const MAX_LEAD_US: u32 = 100_000;

impl WaitChoice {
    /// Parses `event`, `busy`, `wake-ahead` or `wake-ahead:LEAD_US` (LEAD_US an integer >= 1;
    /// its upper bound is checked with the period, [`WaitChoice::check_lead`]).
    pub fn parse(s: &str) -> Result<Self, String> {
        let accepted = "accepted: event, busy, wake-ahead, wake-ahead:LEAD_US (LEAD_US an integer from 1 to the smaller of 100000 and half the period in µs)";
        match s {
            "event" => Ok(Self::Event),
            "busy" => Ok(Self::Busy),
            "wake-ahead" => Ok(Self::WakeAhead { lead_us: None }),
            _ => match s.strip_prefix("wake-ahead:").map(str::parse::<u32>) {
                Some(Ok(l)) if l >= 1 => Ok(Self::WakeAhead { lead_us: Some(l) }),
                _ => Err(accepted.to_owned()),
            },
        }
    }

    /// The largest LEAD at `period_ns`, µs: half the period, at most [`MAX_LEAD_US`].
    pub fn max_lead_us(period_ns: u64) -> u32 {
        ((period_ns / 2_000).min(u64::from(MAX_LEAD_US)) as u32).max(1)
    }

    /// "event", "busy" or "wake-ahead" (the summaries' `wait`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Event => "event",
            Self::Busy => "busy",
            Self::WakeAhead { .. } => "wake-ahead",
        }
    }

    /// The `--wait` value that gives this choice (what `rbfst run` passes on).
    pub fn spec(self) -> String {
        match self {
            Self::WakeAhead { lead_us: Some(l) } => format!("wake-ahead:{l}"),
            w => w.name().to_owned(),
        }
    }
}

/// The controller: the core's gains and limits, N, and the re-activation blend.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerConfig {
    /// Gains and limits of eqs. (4), (6), (7), (8).
    pub gains: Gains,
    /// N, the number of RBF nodes (must equal [`RBF_NODES`] in this build).
    pub rbf_nodes: usize,
    /// Longest blend from the measured state back onto the trajectory when the controller
    /// (re)joins a plant that is not on the trajectory, s.
    pub rejoin_s: f64,
    /// A plant is "not on the trajectory" (at activation, after a gap) when some |s_i| of
    /// eq. (4) exceeds this, rad/s.
    pub rejoin_above_s: f64,
    /// The blend is as short as this acceleration allows (at least 0.05 s, at most
    /// `rejoin_s`), rad/s^2.
    pub rejoin_acc_rad_s2: f64,
}

/// Real-time settings of the two processes.
#[derive(Clone, Debug, PartialEq)]
pub struct RtConfig {
    /// Ask for SCHED_FIFO, mlockall and /dev/cpu_dma_latency.
    pub enabled: bool,
    /// Pin each process to a core.
    pub pin: bool,
    /// The plant's core (default 0).
    pub plant_cpu: Option<usize>,
    /// The controller's core (default: the last).
    pub controller_cpu: Option<usize>,
    /// The plant's SCHED_FIFO priority (1..=99).
    pub plant_priority: i32,
    /// The controller's SCHED_FIFO priority (1..=99).
    pub controller_priority: i32,
}

/// The run's Foxglove telemetry (`[telemetry]`; `--record`, `--foxglove`, `--foxglove-rate`
/// give the same keys on a command line): checked values, used by the process that owns the
/// per-tick data (docs/foxglove.md).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TelemetryConfig {
    /// `telemetry.record`: record the run into this MCAP file.
    pub record: Option<PathBuf>,
    /// `telemetry.foxglove`: serve the run live on this address (HOST:PORT, an IP address).
    pub foxglove: Option<std::net::SocketAddr>,
    /// `telemetry.foxglove_rate_hz`: rate of the per-tick topics on the live server, Hz, in
    /// (0, 10000] (`None`: the server's default, 100 Hz).
    pub foxglove_rate_hz: Option<f64>,
}

/// Every parameter of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    /// iceoryx2 service prefix; `None`: the binary's default (`rbfst`, or a fresh one for
    /// `rbfst run`).
    pub prefix: Option<String>,
    /// The arm (`robot = NAME`, or `urdf = FILE`, with `calibration = FILE.yaml` applied): the
    /// controller's nominal model, the plant's arm before its perturbation, and the default
    /// torque and speed limits of both (`controller.torque_limits_nm`, `plant.torque_limits_nm`).
    pub robot: Robot,
    /// How the arm was chosen (the file's `robot`/`urdf`/`calibration`, the flags over them),
    /// to choose the same arm on another process's command line ([`RobotArgs::pass_on`]).
    pub robot_args: RobotArgs,
    /// What runs.
    pub scenario: ScenarioConfig,
    /// Timing and fault thresholds.
    pub timing: LoopConfig,
    /// The controller.
    pub controller: ControllerConfig,
    /// The true plant.
    pub plant: PlantConfig,
    /// Real-time settings.
    pub rt: RtConfig,
    /// Foxglove recording and live server.
    pub telemetry: TelemetryConfig,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self::for_robot(Robot::default_arm())
    }
}

impl RunConfig {
    /// The defaults on `robot`: its model, and its torque and speed limits for the controller's
    /// saturation and the plant's (the UR10's are SPEC §1's: [`RunConfig::default`]).
    pub fn for_robot(robot: Robot) -> Self {
        let mut c = Self::ur10_defaults();
        c.controller.gains.torque_limits_nm = robot.limits.torque_nm;
        c.plant.torque_limits_nm = robot.limits.torque_nm;
        c.plant.speed_limits_rad_s = robot.limits.velocity_rad_s;
        c.plant.arm = robot.chain.model_data();
        c.robot = robot;
        c
    }

    fn ur10_defaults() -> Self {
        RunConfig {
            prefix: None,
            robot: Robot::default_arm(),
            robot_args: RobotArgs::default(),
            scenario: ScenarioConfig { controller: ControllerKind::RbfStsmc, trajectory: "quintic".into(), duration_s: None },
            timing: LoopConfig { period_ns: 1_000_000, miss_limit: 10, lockstep: false, busy_poll: false, wait: WaitChoice::Event, wait_given: false, handshake_timeout_s: 30.0 },
            controller: ControllerConfig { gains: Gains::default(), rbf_nodes: RBF_NODES, rejoin_s: 1.0, rejoin_above_s: 0.1, rejoin_acc_rad_s2: 2.0 },
            plant: PlantConfig::default(),
            rt: RtConfig { enabled: true, pin: true, plant_cpu: None, controller_cpu: None, plant_priority: 85, controller_priority: 80 },
            telemetry: TelemetryConfig::default(),
        }
    }
}

// ---- the file as written: every key optional, arrays as lists (their length is checked) ----

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct RawFile {
    prefix: Option<String>,
    robot: Option<String>,
    urdf: Option<String>,
    calibration: Option<String>,
    scenario: RawScenario,
    #[serde(rename = "loop")]
    timing: RawLoop,
    controller: RawController,
    plant: RawPlant,
    rt: RawRt,
    telemetry: RawTelemetry,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct RawScenario {
    controller: Option<String>,
    trajectory: Option<String>,
    duration_s: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct RawLoop {
    period_ns: Option<i64>,
    miss_limit: Option<i64>,
    lockstep: Option<bool>,
    busy_poll: Option<bool>,
    wait: Option<String>,
    handshake_timeout_s: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct RawController {
    lambda: Option<Vec<f64>>,
    alpha: Option<Vec<f64>>,
    beta: Option<Vec<f64>>,
    smc_gain: Option<Vec<f64>>,
    gamma: Option<f64>,
    w_max: Option<f64>,
    v_clamp: Option<f64>,
    dt_max_s: Option<f64>,
    torque_limits_nm: Option<Vec<f64>>,
    q_max_rad: Option<Vec<f64>>,
    qd_max_rad_s: Option<Vec<f64>>,
    rbf_nodes: Option<i64>,
    rejoin_s: Option<f64>,
    rejoin_above_s: Option<f64>,
    rejoin_acc_rad_s2: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct RawPlant {
    disturbance_amplitude_nm: Option<f64>,
    disturbance_frequency_hz: Option<f64>,
    torque_limits_nm: Option<Vec<f64>>,
    integrator: Option<String>,
    substeps: Option<i64>,
    safe_damping_nms: Option<Vec<f64>>,
    brake_delay_s: Option<f64>,
    armature_kgm2: Option<Vec<f64>>,
    perturbation: RawPerturbation,
    friction: RawFriction,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct RawPerturbation {
    mass_scale: Option<Vec<f64>>,
    com_shift_m: Option<Vec<Vec<f64>>>,
    inertia_scale: Option<Vec<f64>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct RawFriction {
    coefficients: Option<Vec<Vec<f64>>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct RawRt {
    enabled: Option<bool>,
    pin: Option<bool>,
    plant_cpu: Option<i64>,
    controller_cpu: Option<i64>,
    plant_priority: Option<i64>,
    controller_priority: Option<i64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
struct RawTelemetry {
    record: Option<String>,
    foxglove: Option<String>,
    foxglove_rate_hz: Option<f64>,
}

/// Builds the typed configuration, checking every value; errors name the key and value, or
/// the flag that gave it.
struct Checker<'a> {
    path: &'a str,
    flags: Option<&'a Overrides>,
}

/// A number as a person would write it: `1e300`, not three hundred digits.
fn num(x: f64) -> String {
    if x.is_finite() && x != 0.0 && !(1e-6..1e16).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        x.to_string()
    }
}

fn list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| x.to_string()).collect();
    format!("[{}]", items.join(", "))
}

impl Checker<'_> {
    fn bad(&self, key: impl Into<String>, value: impl ToString, reason: impl Into<String>) -> ConfigError {
        let key = key.into();
        match self.flags.and_then(|f| f.flag_of(&key)) {
            Some(flag) => ConfigError::Invalid { path: "command line".to_owned(), key: format!("{flag} ({key})"), value: value.to_string(), reason: reason.into() },
            None => ConfigError::Invalid { path: self.path.to_owned(), key, value: value.to_string(), reason: reason.into() },
        }
    }

    /// A positive, finite number of seconds no larger than `max_s`.
    fn seconds(&self, key: &str, x: f64, max_s: f64) -> Result<f64, ConfigError> {
        if x.is_finite() && x > 0.0 && x <= max_s {
            Ok(x)
        } else {
            Err(self.bad(key, num(x), format!("must be a number of seconds in (0, {max_s}]")))
        }
    }

    fn arr<const L: usize>(&self, key: &str, v: &[f64]) -> Result<[f64; L], ConfigError> {
        <[f64; L]>::try_from(v).map_err(|_| self.bad(key, list(v), format!("expected {L} values, got {}", v.len())))
    }

    fn each(&self, key: &str, v: &[f64], ok: impl Fn(f64) -> bool, what: &str) -> Result<(), ConfigError> {
        for (i, &x) in v.iter().enumerate() {
            if !ok(x) {
                return Err(self.bad(format!("{key}[{i}]"), num(x), what));
            }
        }
        Ok(())
    }

    fn positive(&self, key: &str, x: f64) -> Result<f64, ConfigError> {
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(self.bad(key, num(x), "must be positive and finite"))
        }
    }

    fn non_negative(&self, key: &str, x: f64) -> Result<f64, ConfigError> {
        if x.is_finite() && x >= 0.0 {
            Ok(x)
        } else {
            Err(self.bad(key, num(x), "must be finite and >= 0"))
        }
    }

    /// `loop.wait` with `loop.busy_poll`: `busy_poll = true` is `wait = "busy"`; the two may
    /// not disagree. LEAD at most [`WaitChoice::max_lead_us`] of the period.
    fn wait(&self, r: &RawLoop, period_ns: u64) -> Result<WaitChoice, ConfigError> {
        let wait = match &r.wait {
            Some(w) => WaitChoice::parse(w).map_err(|reason| self.bad("loop.wait", format!("{w:?}"), reason))?,
            None if r.busy_poll == Some(true) => WaitChoice::Busy,
            None => WaitChoice::Event,
        };
        if r.busy_poll == Some(true) && wait != WaitChoice::Busy {
            return Err(self.bad("loop.wait", format!("{:?}", wait.spec()), "loop.busy_poll = true (--busy-poll) asks for wait = \"busy\": give one of them"));
        }
        if let WaitChoice::WakeAhead { lead_us: Some(l) } = wait {
            let max = WaitChoice::max_lead_us(period_ns);
            if l > max {
                return Err(self.bad("loop.wait", format!("\"wake-ahead:{l}\""), format!("LEAD_US must be between 1 and {max} (half the period of {period_ns} ns, at most {MAX_LEAD_US})")));
            }
        }
        Ok(wait)
    }

    fn int(&self, key: &str, x: i64, lo: i64, hi: i64) -> Result<i64, ConfigError> {
        if (lo..=hi).contains(&x) {
            Ok(x)
        } else {
            Err(self.bad(key, x, format!("must be between {lo} and {hi}")))
        }
    }

    fn param(&self, e: ParamError) -> ConfigError {
        match e {
            ParamError::NotPositive { field, index, value } => {
                let key = match index {
                    Some(i) => format!("controller.{field}[{i}]"),
                    None => format!("controller.{field}"),
                };
                self.bad(key, value, "must be positive and finite")
            }
            ParamError::NotFinite { field, index, value } => {
                let key = match index {
                    Some(i) => format!("controller.{field}[{i}]"),
                    None => format!("controller.{field}"),
                };
                self.bad(key, value, "must be finite")
            }
            ParamError::WrongLength { field, expected, got } => self.bad(format!("controller.{field}"), format!("({got} values)"), format!("expected {expected} values, got {got}")),
        }
    }

    /// The arm of `robot`, `urdf` and `calibration` (each refusal names its key).
    fn robot(&self, raw: &RawFile) -> Result<Robot, ConfigError> {
        let base = match (&raw.robot, &raw.urdf) {
            (Some(name), Some(file)) => return Err(self.bad("urdf", format!("{file:?}"), format!("robot = {name:?} is given too: choose the arm by one of them"))),
            (_, Some(file)) => Robot::from_urdf_file(Path::new(file)).map_err(|e| self.bad("urdf", format!("{file:?}"), e.to_string()))?,
            (Some(name), None) => Robot::from_name(name).map_err(|_| self.bad("robot", format!("{name:?}"), format!("accepted one of {}", ROBOT_NAMES.join(", "))))?,
            (None, None) => Robot::default_arm(),
        };
        match &raw.calibration {
            Some(file) => base.with_calibration_file(Path::new(file)).map_err(|e| self.bad("calibration", format!("{file:?}"), e.to_string())),
            None => Ok(base),
        }
    }

    /// `[telemetry]`: a non-empty path, an IP address and port, a rate in (0, 10000] Hz.
    fn telemetry(&self, r: &RawTelemetry) -> Result<TelemetryConfig, ConfigError> {
        let record = match &r.record {
            Some(p) if p.is_empty() => return Err(self.bad("telemetry.record", "\"\"", "expected the path of an .mcap file")),
            p => p.as_ref().map(PathBuf::from),
        };
        let foxglove = r
            .foxglove
            .as_ref()
            .map(|a| a.parse::<std::net::SocketAddr>().map_err(|_| self.bad("telemetry.foxglove", format!("{a:?}"), "expected HOST:PORT with an IP address, e.g. 127.0.0.1:8765")))
            .transpose()?;
        let foxglove_rate_hz = match r.foxglove_rate_hz {
            Some(hz) if !(hz.is_finite() && hz > 0.0 && hz <= 10_000.0) => return Err(self.bad("telemetry.foxglove_rate_hz", num(hz), "must be a rate in (0, 10000] Hz")),
            hz => hz,
        };
        Ok(TelemetryConfig { record, foxglove, foxglove_rate_hz })
    }

    fn build(&self, raw: RawFile) -> Result<RunConfig, ConfigError> {
        let robot = self.robot(&raw)?;
        let d = RunConfig::for_robot(robot.clone());
        // prefix
        if let Some(p) = &raw.prefix {
            ServiceNames::new(p).map_err(|e| self.bad("prefix", format!("{p:?}"), e.to_string()))?;
        }
        // scenario
        let controller = match &raw.scenario.controller {
            Some(n) => controller_kind(n).map_err(|_| self.bad("scenario.controller", format!("{n:?}"), "expected one of rbf-stsmc, smc, rbf, stsmc"))?,
            None => d.scenario.controller,
        };
        let trajectory = raw.scenario.trajectory.clone().unwrap_or(d.scenario.trajectory.clone());
        DesiredTrajectory::from_name(&trajectory).map_err(|e| self.bad("scenario.trajectory", format!("{trajectory:?}"), e.to_string()))?;
        let duration_s = raw.scenario.duration_s.map(|x| self.seconds("scenario.duration_s", x, MAX_DURATION_S)).transpose()?;
        // loop
        let r = &raw.timing;
        let period_ns = match r.period_ns {
            Some(p) if p <= 0 => return Err(self.bad("loop.period_ns", p, format!("the period must be positive (accepted: {MIN_PERIOD_NS} to {MAX_PERIOD_NS} ns)"))),
            Some(p) => self.int("loop.period_ns", p, MIN_PERIOD_NS as i64, MAX_PERIOD_NS as i64)? as u64,
            None => d.timing.period_ns,
        };
        let miss_limit = match r.miss_limit {
            Some(m) => self.int("loop.miss_limit", m, 1, 1_000_000)? as u32,
            None => d.timing.miss_limit,
        };
        let handshake_timeout_s = match r.handshake_timeout_s {
            Some(x) => self.seconds("loop.handshake_timeout_s", x, MAX_HANDSHAKE_S)?,
            None => d.timing.handshake_timeout_s,
        };
        let wait = self.wait(r, period_ns)?;
        let wait_given = r.wait.is_some() || r.busy_poll == Some(true);
        let timing = LoopConfig { period_ns, miss_limit, lockstep: r.lockstep.unwrap_or(d.timing.lockstep), busy_poll: wait == WaitChoice::Busy, wait, wait_given, handshake_timeout_s };
        // controller
        let c = &raw.controller;
        let dg = &d.controller.gains;
        let a6 = |key: &str, v: &Option<Vec<f64>>, dflt: [f64; NJ]| -> Result<[f64; NJ], ConfigError> {
            match v {
                Some(v) => self.arr::<NJ>(&format!("controller.{key}"), v),
                None => Ok(dflt),
            }
        };
        let gains = Gains {
            lambda: a6("lambda", &c.lambda, dg.lambda)?,
            alpha: a6("alpha", &c.alpha, dg.alpha)?,
            beta: a6("beta", &c.beta, dg.beta)?,
            smc_gain: a6("smc_gain", &c.smc_gain, dg.smc_gain)?,
            gamma: c.gamma.unwrap_or(dg.gamma),
            w_max: c.w_max.unwrap_or(dg.w_max),
            v_clamp: c.v_clamp.unwrap_or(dg.v_clamp),
            dt_max_s: c.dt_max_s.unwrap_or(dg.dt_max_s),
            torque_limits_nm: a6("torque_limits_nm", &c.torque_limits_nm, dg.torque_limits_nm)?,
            q_max_rad: a6("q_max_rad", &c.q_max_rad, dg.q_max_rad)?,
            qd_max_rad_s: a6("qd_max_rad_s", &c.qd_max_rad_s, dg.qd_max_rad_s)?,
        };
        gains.validate().map_err(|e| self.param(e))?;
        let rbf_nodes = match c.rbf_nodes {
            Some(n) if n != RBF_NODES as i64 => {
                return Err(self.bad(
                    "controller.rbf_nodes",
                    n,
                    format!("this build supports N = {RBF_NODES} only (N is a const generic of the core: set RBF_NODES in shared/scenario/src/scenario.rs and rebuild for another size)"),
                ))
            }
            _ => RBF_NODES,
        };
        let rejoin_s = match c.rejoin_s {
            Some(x) => self.seconds("controller.rejoin_s", x, MAX_REJOIN_S)?,
            None => d.controller.rejoin_s,
        };
        let rejoin_above_s = match c.rejoin_above_s {
            Some(x) => self.positive("controller.rejoin_above_s", x)?,
            None => d.controller.rejoin_above_s,
        };
        let rejoin_acc_rad_s2 = match c.rejoin_acc_rad_s2 {
            Some(x) => self.positive("controller.rejoin_acc_rad_s2", x)?,
            None => d.controller.rejoin_acc_rad_s2,
        };
        let period_s = period_ns as f64 / 1e9;
        if let Some(d) = duration_s {
            if d / period_s > MAX_TICKS as f64 {
                return Err(self.bad("scenario.duration_s", num(d), format!("{d} s at a period of {period_ns} ns is {:.3e} ticks, more than the {MAX_TICKS:.0e} a run may have", d / period_s)));
            }
        }
        if period_s > gains.dt_max_s {
            return Err(self.bad("loop.period_ns", period_ns, format!("{period_s} s exceeds controller.dt_max_s = {} s: the controller would never integrate", gains.dt_max_s)));
        }
        // plant
        let p = &raw.plant;
        let dp = &d.plant;
        let p6 = |key: &str, v: &Option<Vec<f64>>, dflt: [f64; NJ]| -> Result<[f64; NJ], ConfigError> {
            match v {
                Some(v) => self.arr::<NJ>(&format!("plant.{key}"), v),
                None => Ok(dflt),
            }
        };
        let torque_limits_nm = p6("torque_limits_nm", &p.torque_limits_nm, dp.torque_limits_nm)?;
        self.each("plant.torque_limits_nm", &torque_limits_nm, |x| x.is_finite() && x > 0.0, "must be positive and finite")?;
        for i in 0..NJ {
            if gains.torque_limits_nm[i] > torque_limits_nm[i] {
                return Err(self.bad(
                    format!("controller.torque_limits_nm[{i}]"),
                    gains.torque_limits_nm[i],
                    format!("exceeds plant.torque_limits_nm[{i}] = {}: the plant refuses torques beyond its limits", torque_limits_nm[i]),
                ));
            }
        }
        let safe_damping_nms = p6("safe_damping_nms", &p.safe_damping_nms, dp.safe_damping_nms)?;
        self.each("plant.safe_damping_nms", &safe_damping_nms, |x| x.is_finite() && x >= 0.0, "must be finite and >= 0")?;
        let armature_kgm2 = p6("armature_kgm2", &p.armature_kgm2, dp.armature_kgm2)?;
        self.each("plant.armature_kgm2", &armature_kgm2, |x| x.is_finite() && x >= 0.0, "must be finite and >= 0")?;
        let integrator = match &p.integrator {
            Some(name) => crate::plant_config::Integrator::from_name(name).ok_or_else(|| self.bad("plant.integrator", format!("{name:?}"), "must be \"rk3\" or \"rk4\""))?,
            None => dp.integrator,
        };
        let substeps = match p.substeps {
            Some(n) => self.int("plant.substeps", n, 1, 10_000)? as u32,
            None => integrator.default_substeps(),
        };
        let pe = &p.perturbation;
        let mass_scale = match &pe.mass_scale {
            Some(v) => self.arr::<NJ>("plant.perturbation.mass_scale", v)?,
            None => dp.perturbation.mass_scale,
        };
        self.each("plant.perturbation.mass_scale", &mass_scale, |x| x.is_finite() && x > 0.0, "must be positive and finite")?;
        let inertia_scale = match &pe.inertia_scale {
            Some(v) => self.arr::<NJ>("plant.perturbation.inertia_scale", v)?,
            None => dp.perturbation.inertia_scale,
        };
        self.each("plant.perturbation.inertia_scale", &inertia_scale, |x| x.is_finite() && x > 0.0, "must be positive and finite")?;
        let com_shift_m = match &pe.com_shift_m {
            Some(rows) => self.matrix::<3>("plant.perturbation.com_shift_m", rows)?,
            None => dp.perturbation.com_shift_m,
        };
        let coefficients = match &p.friction.coefficients {
            Some(rows) => self.matrix::<5>("plant.friction.coefficients", rows)?,
            None => dp.friction.coefficients,
        };
        let plant = PlantConfig {
            arm: dp.arm,
            speed_limits_rad_s: dp.speed_limits_rad_s,
            perturbation: Perturbation { mass_scale, com_shift_m, inertia_scale },
            friction: Friction { coefficients },
            disturbance_amplitude_nm: match p.disturbance_amplitude_nm {
                Some(x) => self.non_negative("plant.disturbance_amplitude_nm", x)?,
                None => dp.disturbance_amplitude_nm,
            },
            disturbance_frequency_hz: match p.disturbance_frequency_hz {
                Some(x) => self.non_negative("plant.disturbance_frequency_hz", x)?,
                None => dp.disturbance_frequency_hz,
            },
            torque_limits_nm,
            integrator,
            substeps,
            safe_damping_nms,
            brake_delay_s: match p.brake_delay_s {
                Some(0.0) => 0.0,
                Some(x) => self.seconds("plant.brake_delay_s", x, MAX_BRAKE_DELAY_S)?,
                None => dp.brake_delay_s,
            },
            armature_kgm2,
        };
        // rt
        let r = &raw.rt;
        let ncpu = core_affinity::get_core_ids().map_or(1, |v| v.len()).max(1) as i64;
        let cpu = |key: &str, v: Option<i64>| -> Result<Option<usize>, ConfigError> {
            v.map(|c| if (0..ncpu).contains(&c) { Ok(c as usize) } else { Err(self.bad(key, c, format!("this machine has CPUs 0 to {}", ncpu - 1))) }).transpose()
        };
        let prio = |key: &str, v: Option<i64>, dflt: i32| -> Result<i32, ConfigError> { v.map(|p| self.int(key, p, 1, 99).map(|p| p as i32)).unwrap_or(Ok(dflt)) };
        let rt = RtConfig {
            enabled: r.enabled.unwrap_or(d.rt.enabled),
            pin: r.pin.unwrap_or(d.rt.pin),
            plant_cpu: cpu("rt.plant_cpu", r.plant_cpu)?,
            controller_cpu: cpu("rt.controller_cpu", r.controller_cpu)?,
            plant_priority: prio("rt.plant_priority", r.plant_priority, d.rt.plant_priority)?,
            controller_priority: prio("rt.controller_priority", r.controller_priority, d.rt.controller_priority)?,
        };
        let robot_args = RobotArgs { robot: raw.robot.clone(), urdf: raw.urdf.as_ref().map(PathBuf::from), calibration: raw.calibration.as_ref().map(PathBuf::from) };
        Ok(RunConfig {
            prefix: raw.prefix,
            robot,
            robot_args,
            scenario: ScenarioConfig { controller, trajectory, duration_s },
            timing,
            controller: ControllerConfig { gains, rbf_nodes, rejoin_s, rejoin_above_s, rejoin_acc_rad_s2 },
            plant,
            rt,
            telemetry: self.telemetry(&raw.telemetry)?,
        })
    }

    fn matrix<const C: usize>(&self, key: &str, rows: &[Vec<f64>]) -> Result<[[f64; C]; NJ], ConfigError> {
        if rows.len() != NJ {
            return Err(self.bad(key, format!("({} rows)", rows.len()), format!("expected {NJ} rows of {C} values, got {} rows", rows.len())));
        }
        let mut out = [[0.0; C]; NJ];
        for (j, row) in rows.iter().enumerate() {
            let k = format!("{key}[{j}]");
            out[j] = self.arr::<C>(&k, row)?;
            self.each(&k, row, f64::is_finite, "must be finite")?;
        }
        Ok(out)
    }
}

impl RunConfig {
    /// The configuration of a run: the file (if any), then the command line's `overrides` over
    /// it, every value checked once ([`ConfigError`] names the file's key or the flag).
    pub fn resolve(path: Option<&Path>, overrides: &Overrides) -> Result<Self, ConfigError> {
        let (name, text) = match path {
            Some(p) => {
                let name = p.display().to_string();
                let text = std::fs::read_to_string(p).map_err(|source| ConfigError::Io { path: name.clone(), source })?;
                (name, text)
            }
            None => ("command line".to_owned(), String::new()),
        };
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| ConfigError::Parse { path: name.clone(), message: e.to_string().trim_end().to_owned() })?;
        for (key, _, value) in &overrides.entries {
            // The arm is chosen by a name or a file: the command line's choice replaces the file's.
            match *key {
                "robot" => drop(table.remove("urdf")),
                "urdf" => drop(table.remove("robot")),
                _ => {}
            }
            set_dotted(&mut table, key, value.clone());
        }
        let raw: RawFile = toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| ConfigError::Parse { path: name.clone(), message: e.to_string().trim_end().to_owned() })?;
        Checker { path: &name, flags: Some(overrides) }.build(raw)
    }

    /// Parses and checks TOML text; `path` names it in the messages.
    pub fn from_toml(path: &str, text: &str) -> Result<Self, ConfigError> {
        let raw: RawFile = toml::from_str(text).map_err(|e| ConfigError::Parse { path: path.to_owned(), message: e.to_string().trim_end().to_owned() })?;
        Checker { path, flags: None }.build(raw)
    }

    /// Reads, parses and checks a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: p.clone(), source })?;
        Self::from_toml(&p, &text)
    }

    /// `load(path)` when a path is given, else the defaults.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, ConfigError> {
        match path {
            Some(p) => Self::load(p),
            None => Ok(Self::default()),
        }
    }

    /// The period, s.
    pub fn period_s(&self) -> f64 {
        self.timing.period_ns as f64 / 1e9
    }
}

#[cfg(test)]
#[path = "config_tests.rs"]
mod tests;
