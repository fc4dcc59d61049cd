//! Scenario building on the std side: the desired trajectory (quintic, sinusoid or a CSV
//! file), the RBF centres by k-means on the desired states, and the controller built from
//! validated gains. Everything a process or tool needs before its loop starts (configure).

use crate::kmeans;
use rbfst_controller::rbf::RBF_INPUTS;
use rbfst_controller::{ControllerKind, Gains, JointVec, Model, Quintic, RbfNetwork, Reference, Sinusoid, SlidingModeController, Trajectory, NJ};
use thiserror::Error;

/// Number of RBF nodes the binaries are built with (the paper's N = 120).
pub const RBF_NODES: usize = 120;

/// The host controller: f64, N = 120, on the fast layer.
pub type HostController = SlidingModeController<f64, RBF_NODES, rbfst_kernels::Tuned>;

/// The longest trajectory accepted, s (one day): a CSV's times lie within ±this.
pub const MAX_TRAJECTORY_S: f64 = 86_400.0;

/// The shortest step between a CSV's consecutive times, s (1 µs): the spline divides by it.
pub const MIN_CSV_STEP_S: f64 = 1e-6;

/// Seed of the k-means initialisation (fixed: centres are the same run to run).
pub const KMEANS_SEED: u64 = 20260727;

/// Errors while building a scenario: each names the file, line, field or value.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// A CSV trajectory line that cannot be used.
    #[error("{path}: line {line}: {msg}")]
    Csv {
        /// File name.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// The CSV file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// File name.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// A controller parameter is invalid.
    #[error("controller parameter {0}")]
    Param(#[from] rbfst_controller::ParamError),
    /// The RBF network is invalid.
    #[error("{0}")]
    Rbf(#[from] rbfst_controller::rbf::RbfError),
    /// A number outside its accepted range.
    #[error("{what} = {value}: accepted {expected}")]
    Range {
        /// Which quantity (with its unit).
        what: &'static str,
        /// The value.
        value: f64,
        /// The accepted range.
        expected: String,
    },
    /// k-means failed.
    #[error("k-means for the RBF centres failed: {0}")]
    KMeans(String),
    /// An unknown name.
    #[error("unknown {what} '{value}' (expected one of: {expected})")]
    Unknown {
        /// Which option.
        what: &'static str,
        /// Given value.
        value: String,
        /// Accepted values.
        expected: &'static str,
    },
}

/// A trajectory given as samples (t, q1..q6) with derivatives from a natural cubic spline.
///
/// Derivatives: per joint, the natural cubic spline through the samples (C2, zero second
/// derivative at both ends) gives q_d, qd_d and qdd_d between samples. Before the first
/// sample and after the last, the end position is held at rest (qd = qdd = 0).
/// [`Trajectory::sample`] is real-time safe (binary search, no allocation).
#[derive(Clone, Debug, PartialEq)]
pub struct TableTrajectory {
    t: Vec<f64>,
    q: Vec<[f64; NJ]>,
    /// Second derivatives at the knots.
    m: Vec<[f64; NJ]>,
}

impl TableTrajectory {
    /// Parses CSV text: `t,q1,...,q6` per line, an optional header line, `#` comments and
    /// blank lines allowed. `path` is used in error messages only.
    pub fn from_csv(path: &str, text: &str) -> Result<Self, ScenarioError> {
        let err = |line: usize, msg: String| ScenarioError::Csv { path: path.to_string(), line, msg };
        let mut t = Vec::new();
        let mut q = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line = i + 1;
            let l = raw.trim();
            if l.is_empty() || l.starts_with('#') {
                continue;
            }
            let fields: Vec<&str> = l.split(',').map(str::trim).collect();
            if t.is_empty() && q.is_empty() && fields.first().is_some_and(|f| f.parse::<f64>().is_err() && f.chars().any(|c| c.is_alphabetic())) {
                continue; // header
            }
            if fields.len() != NJ + 1 {
                return Err(err(line, format!("expected {} comma-separated values (t, q1..q6), got {}", NJ + 1, fields.len())));
            }
            let mut row = [0.0; NJ + 1];
            for (k, f) in fields.iter().enumerate() {
                let name = if k == 0 { "t".to_string() } else { format!("q{k}") };
                let x: f64 = f.parse().map_err(|_| err(line, format!("{name} = '{f}' is not a number")))?;
                if !x.is_finite() {
                    return Err(err(line, format!("{name} = '{f}' is not finite")));
                }
                row[k] = x;
            }
            if row[0].abs() > MAX_TRAJECTORY_S {
                return Err(err(line, format!("t = {} s is out of range (accepted: |t| <= {MAX_TRAJECTORY_S} s)", fields[0])));
            }
            if let Some(&last) = t.last() {
                if row[0] <= last {
                    return Err(err(line, format!("t = {} does not increase (previous t = {last})", row[0])));
                }
                if row[0] - last < MIN_CSV_STEP_S {
                    return Err(err(line, format!("t = {} s is {:e} s after the previous sample (accepted: steps >= {MIN_CSV_STEP_S:e} s)", fields[0], row[0] - last)));
                }
            }
            t.push(row[0]);
            q.push(core::array::from_fn(|j| row[j + 1]));
        }
        if t.len() < 2 {
            return Err(err(text.lines().count().max(1), format!("need at least 2 samples, found {}", t.len())));
        }
        let m = natural_spline_second_derivatives(&t, &q);
        Ok(TableTrajectory { t, q, m })
    }

    /// Reads and parses a CSV file.
    pub fn from_file(path: &std::path::Path) -> Result<Self, ScenarioError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io { path: p.clone(), source })?;
        Self::from_csv(&p, &text)
    }
}

/// Second derivatives of the natural cubic spline, per joint (Thomas algorithm).
fn natural_spline_second_derivatives(t: &[f64], q: &[[f64; NJ]]) -> Vec<[f64; NJ]> {
    let n = t.len();
    let mut m = vec![[0.0; NJ]; n];
    if n < 3 {
        return m;
    }
    for j in 0..NJ {
        // Interior equations: h_{i-1} m_{i-1} + 2 (h_{i-1} + h_i) m_i + h_i m_{i+1} = 6 (d_i - d_{i-1})
        let mut c = vec![0.0; n];
        let mut d = vec![0.0; n];
        for i in 1..n - 1 {
            let h0 = t[i] - t[i - 1];
            let h1 = t[i + 1] - t[i];
            let rhs = 6.0 * ((q[i + 1][j] - q[i][j]) / h1 - (q[i][j] - q[i - 1][j]) / h0);
            let b = 2.0 * (h0 + h1) - h0 * c[i - 1];
            c[i] = h1 / b;
            d[i] = (rhs - h0 * d[i - 1]) / b;
        }
        for i in (1..n - 1).rev() {
            m[i][j] = d[i] - c[i] * m[i + 1][j];
        }
    }
    m
}

impl Trajectory<f64> for TableTrajectory {
    fn sample(&self, t: f64) -> Reference<f64> {
        let n = self.t.len();
        if !matches!(t.partial_cmp(&self.t[0]), Some(core::cmp::Ordering::Greater)) {
            return Reference::at_rest(JointVec::from(self.q[0]));
        }
        if t >= self.t[n - 1] {
            return Reference::at_rest(JointVec::from(self.q[n - 1]));
        }
        // Interval i with t[i] <= t < t[i+1].
        let i = self.t.partition_point(|&x| x <= t) - 1;
        let h = self.t[i + 1] - self.t[i];
        let (a, b) = ((self.t[i + 1] - t) / h, (t - self.t[i]) / h);
        let mut r = Reference::at_rest(JointVec::zeros());
        for j in 0..NJ {
            let (y0, y1, m0, m1) = (self.q[i][j], self.q[i + 1][j], self.m[i][j], self.m[i + 1][j]);
            r.q[j] = a * y0 + b * y1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0;
            r.qd[j] = (y1 - y0) / h + ((1.0 - 3.0 * a * a) * m0 + (3.0 * b * b - 1.0) * m1) * h / 6.0;
            r.qdd[j] = a * m0 + b * m1;
        }
        r
    }
    fn duration(&self) -> f64 {
        self.t[self.t.len() - 1]
    }
}

/// The desired trajectory of a scenario.
#[derive(Clone, Debug, PartialEq)]
pub enum DesiredTrajectory {
    /// The paper's quintic point-to-point motion.
    Quintic(Quintic<f64>),
    /// Table 2's sinusoids.
    Sine(Sinusoid<f64>),
    /// A user's CSV file.
    Table(TableTrajectory),
}

impl DesiredTrajectory {
    /// `quintic`, `sine`, or a path to a CSV file (`csv:PATH` or any name ending in `.csv`).
    pub fn from_name(name: &str) -> Result<Self, ScenarioError> {
        match name {
            "quintic" => Ok(DesiredTrajectory::Quintic(Quintic::paper())),
            "sine" => Ok(DesiredTrajectory::Sine(Sinusoid::paper())),
            other => {
                let path = other.strip_prefix("csv:").unwrap_or(other);
                if other.starts_with("csv:") || path.ends_with(".csv") {
                    Ok(DesiredTrajectory::Table(TableTrajectory::from_file(std::path::Path::new(path))?))
                } else {
                    Err(ScenarioError::Unknown { what: "trajectory", value: other.to_string(), expected: "quintic, sine, csv:PATH, PATH.csv" })
                }
            }
        }
    }
    /// Start pose q_d(0), rad: where the plant starts at rest.
    pub fn start(&self) -> JointVec<f64> {
        self.sample(0.0).q
    }
}

impl Trajectory<f64> for DesiredTrajectory {
    fn sample(&self, t: f64) -> Reference<f64> {
        match self {
            DesiredTrajectory::Quintic(x) => x.sample(t),
            DesiredTrajectory::Sine(x) => x.sample(t),
            DesiredTrajectory::Table(x) => x.sample(t),
        }
    }
    fn duration(&self) -> f64 {
        match self {
            DesiredTrajectory::Quintic(x) => x.duration(),
            DesiredTrajectory::Sine(x) => x.duration(),
            DesiredTrajectory::Table(x) => x.duration(),
        }
    }
}

/// The part of a desired trajectory a run covers: its first `until_s` seconds (the run's
/// `--duration`, `scenario.duration_s`; at least [`MIN_CLUSTER_SPAN_S`]), or all of it. The RBF
/// centres are clustered over this part only, so a long CSV run for 10 s costs the k-means of 10 s, and a run of the
/// trajectory's whole length (the default) clusters exactly what it did before.
#[derive(Clone, Copy)]
pub struct RunSpan<'a> {
    trajectory: &'a dyn Trajectory<f64>,
    until_s: f64,
}

impl<'a> RunSpan<'a> {
    /// The first `until_s` seconds of `trajectory` (`None` or a longer span: all of it).
    pub fn new(trajectory: &'a dyn Trajectory<f64>, until_s: Option<f64>) -> Self {
        Self { trajectory, until_s: until_s.unwrap_or(f64::INFINITY) }
    }
}

/// The shortest span the RBF centres are clustered over, s: the paper's scenario length. A
/// shorter run (a start-up check of 1 ms, a 3 s test) clusters like a 10 s one, so that it has
/// the full run's centres and 120 centres always find enough distinct states.
pub const MIN_CLUSTER_SPAN_S: f64 = 10.0;

impl Trajectory<f64> for RunSpan<'_> {
    fn sample(&self, t: f64) -> Reference<f64> {
        self.trajectory.sample(t)
    }
    fn duration(&self) -> f64 {
        self.trajectory.duration().min(self.until_s.max(MIN_CLUSTER_SPAN_S))
    }
}

/// Parses a controller name (`rbf-stsmc`, `smc`, `rbf`, `stsmc`).
pub fn controller_kind(name: &str) -> Result<ControllerKind, ScenarioError> {
    ControllerKind::from_name(name).ok_or_else(|| ScenarioError::Unknown { what: "controller", value: name.to_string(), expected: "rbf-stsmc, smc, rbf, stsmc" })
}

/// The densest sampling of the desired trajectory for the RBF centres' k-means, s (the
/// paper's 1 kHz control period).
pub const KMEANS_SAMPLE_MIN_S: f64 = 1e-3;

/// The sampling of the desired trajectory for the centres' k-means where the trajectory is long
/// enough, s: in 10 ms the states move by less than a quarter of the distance between
/// neighbouring centres (`kmeans_samples_are_dense_against_the_centres`), so the 1 ms samples in
/// between add no shape, only time (docs/performance.md, "The centres").
pub const KMEANS_SAMPLE_S: f64 = 1e-2;

/// The fewest k-means samples per centre that the sparser [`KMEANS_SAMPLE_S`] may leave: a
/// shorter trajectory is sampled more densely (down to [`KMEANS_SAMPLE_MIN_S`]).
pub const KMEANS_SAMPLES_PER_CENTRE: usize = 8;

/// The spacing of the k-means samples for `n` centres on a trajectory `duration` s long under a
/// controller of period `dt` s: every [`KMEANS_SAMPLE_S`], denser where that leaves fewer than
/// [`KMEANS_SAMPLES_PER_CENTRE`] samples per centre, never denser than `dt` nor
/// [`KMEANS_SAMPLE_MIN_S`]. A `dt` that is not positive and finite is handed on, for
/// [`kmeans_data`] to refuse.
pub fn kmeans_spacing_s(duration: f64, dt: f64, n: usize) -> f64 {
    if !(dt.is_finite() && dt > 0.0) {
        return dt;
    }
    let per_centre = duration / (KMEANS_SAMPLES_PER_CENTRE * n.max(1)) as f64;
    dt.max(KMEANS_SAMPLE_MIN_S).max(per_centre.min(KMEANS_SAMPLE_S))
}

/// The most trajectory samples the centres are computed from (250 s at 1 kHz): a longer
/// trajectory is sampled more sparsely (spacing duration / KMEANS_MAX_SAMPLES), so that memory
/// (about 30 MB at most) and time stay bounded whatever its duration.
pub const KMEANS_MAX_SAMPLES: usize = 250_000;

/// Lloyd iterations at most (linfa's default, kept).
pub const KMEANS_MAX_ITERATIONS: usize = 300;

/// The samples the RBF centres are clustered from: the desired states x = [q_d, qd_d] at
/// t_k = k h, k = 0..=round(duration / h), h = max(dt, duration / KMEANS_MAX_SAMPLES), each
/// of weight 1 (the time the trajectory spends near a state is its weight in k-means).
/// Refuses a duration outside [0, MAX_TRAJECTORY_S], a period that is not positive and
/// finite, and a non-finite state, naming the value and the accepted range.
pub fn kmeans_data(traj: &dyn Trajectory<f64>, dt: f64) -> Result<Vec<[f64; RBF_INPUTS]>, ScenarioError> {
    let duration = traj.duration();
    if !(duration.is_finite() && (0.0..=MAX_TRAJECTORY_S).contains(&duration)) {
        return Err(ScenarioError::Range { what: "trajectory duration (s)", value: duration, expected: format!("0 <= duration <= {MAX_TRAJECTORY_S} s") });
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(ScenarioError::Range { what: "k-means sample period (s)", value: dt, expected: "a finite period > 0 s".into() });
    }
    let h = dt.max(duration / KMEANS_MAX_SAMPLES as f64);
    let steps = ((duration / h).round() as usize).min(KMEANS_MAX_SAMPLES);
    let mut points = Vec::with_capacity(steps + 1);
    for k in 0..=steps {
        let t = k as f64 * h;
        let r = traj.sample(t);
        let x: [f64; RBF_INPUTS] = core::array::from_fn(|i| if i < NJ { r.q[i] } else { r.qd[i - NJ] });
        if !x.iter().all(|v| v.is_finite()) {
            return Err(ScenarioError::Range { what: "desired state [q_d, qd_d] at t (s)", value: t, expected: "finite positions (rad) and velocities (rad/s)".into() });
        }
        points.push(x);
    }
    Ok(points)
}

/// RBF centres by k-means (fixed seed, [`kmeans::kmeans_on_hull`]) on the desired trajectory's states
/// x = [q_d, qd_d] sampled over its duration ([`kmeans_data`]) every [`kmeans_spacing_s`] for a
/// controller of period `dt` s, and the width b = mean pairwise distance between the centres
/// (SPEC §2). The same trajectory, `n` and `dt` give the same bits on every run and machine.
/// Not real-time safe (allocates; configure).
pub fn rbf_centres(traj: &dyn Trajectory<f64>, n: usize, dt: f64) -> Result<(Vec<[f64; RBF_INPUTS]>, f64), ScenarioError> {
    centres_of(&centre_samples(traj, n, dt)?, n, traj.duration())
}

/// The k-means samples of `traj` for `n` centres under a controller of period `dt` s: every
/// [`kmeans_spacing_s`] ([`kmeans_data`]).
fn centre_samples(traj: &dyn Trajectory<f64>, n: usize, dt: f64) -> Result<Vec<[f64; RBF_INPUTS]>, ScenarioError> {
    kmeans_data(traj, kmeans_spacing_s(traj.duration(), dt, n))
}

/// The centres and width of [`rbf_centres`] from its samples (of a trajectory `duration` s long).
fn centres_of(points: &[[f64; RBF_INPUTS]], n: usize, duration: f64) -> Result<(Vec<[f64; RBF_INPUTS]>, f64), ScenarioError> {
    let weights = vec![1.0; points.len()];
    let km = kmeans::kmeans_on_hull(points, &weights, n, KMEANS_SEED, KMEANS_MAX_ITERATIONS).map_err(|e| ScenarioError::KMeans(format!("{e} (desired trajectory over {duration} s)")))?;
    let centres = km.centres;
    let mut sum = 0.0;
    let mut count = 0usize;
    for a in 0..n {
        for b in a + 1..n {
            sum += kmeans::dist2(&centres[a], &centres[b]).sqrt();
            count += 1;
        }
    }
    let width = if count > 0 { sum / count as f64 } else { 1.0 };
    Ok((centres, width))
}

/// The version of the centres' algorithm, part of every cache key: bump it with any change that
/// moves the centres' bits (`kmeans_centres_are_the_same_bits_on_every_machine` pins the two
/// together), so that no cache hands out centres of an older algorithm.
pub const CENTRES_VERSION: u32 = 3;

/// The cache key of the centres of `points` for `n` centres: the version, N, the seed, the
/// iteration cap, the sample count and a 64-bit hash of the bits of every sample (the data
/// itself, not the trajectory's name: an edited CSV file or another duration is another key).
fn centres_key(points: &[[f64; RBF_INPUTS]], n: usize) -> String {
    // FNV-1a's prime over whole words, each product folded down.
    let h = points.iter().flatten().fold(0xcbf29ce484222325u64, |h, x| {
        let m = (h ^ x.to_bits()).wrapping_mul(0x100000001b3);
        m ^ (m >> 29)
    });
    format!("v{CENTRES_VERSION};N={n};seed={KMEANS_SEED};iterations<={KMEANS_MAX_ITERATIONS};samples={};hash={h:016x}", points.len())
}

#[derive(serde::Serialize, serde::Deserialize)]
struct CentresCache {
    key: String,
    width: f64,
    centres: Vec<Vec<f64>>,
}

/// The centres in `file` if it holds them under `key` (N rows of finite values), else none.
fn read_centres(file: &std::path::Path, key: &str, n: usize) -> Option<(Vec<[f64; RBF_INPUTS]>, f64)> {
    let c: CentresCache = serde_json::from_str(&std::fs::read_to_string(file).ok()?).ok()?;
    let ok = c.key == key && c.centres.len() == n && c.centres.iter().all(|r| r.len() == RBF_INPUTS && r.iter().all(|x| x.is_finite())) && c.width.is_finite() && c.width > 0.0;
    ok.then(|| (c.centres.iter().map(|r| core::array::from_fn(|k| r[k])).collect(), c.width))
}

/// Writes the centres to `file`, best effort (a cache that cannot be written only costs the
/// next start its k-means): to a temporary file of this process and thread, then renamed, so
/// that a reader never sees half a file and two writers never mix theirs.
fn write_centres(file: &std::path::Path, key: &str, centres: &[[f64; RBF_INPUTS]], width: f64) {
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let c = CentresCache { key: key.to_string(), width, centres: centres.iter().map(|r| r.to_vec()).collect() };
    if let Ok(text) = serde_json::to_string(&c) {
        let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let tmp = file.with_extension(format!("tmp.{}.{n}", std::process::id()));
        if std::fs::write(&tmp, text).is_ok() && std::fs::rename(&tmp, file).is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
    }
}

/// [`rbf_centres`] through a cache file: when `cache` holds the centres of the same samples,
/// N, seed and algorithm ([`CENTRES_VERSION`]) they are read back (exactly: JSON keeps every
/// bit of an f64), else they are computed and written there. k-means is deterministic, so a
/// cached run equals a computed one to the bit. The controller's `--centres-cache` (a
/// restarted controller starts in milliseconds). Not real-time safe.
pub fn rbf_centres_cached(traj: &dyn Trajectory<f64>, n: usize, dt: f64, cache: &std::path::Path) -> Result<(Vec<[f64; RBF_INPUTS]>, f64), ScenarioError> {
    let (points, key) = samples_and_key(traj, n, dt)?;
    through_cache(&points, n, traj.duration(), &key, cache)
}

/// The k-means samples ([`centre_samples`], as [`rbf_centres`] takes them) and their cache key.
fn samples_and_key(traj: &dyn Trajectory<f64>, n: usize, dt: f64) -> Result<(Vec<[f64; RBF_INPUTS]>, String), ScenarioError> {
    let points = centre_samples(traj, n, dt)?;
    let key = centres_key(&points, n);
    Ok((points, key))
}

/// The centres of `points` from `file` if it holds them under `key`, else computed and written.
fn through_cache(points: &[[f64; RBF_INPUTS]], n: usize, duration: f64, key: &str, file: &std::path::Path) -> Result<(Vec<[f64; RBF_INPUTS]>, f64), ScenarioError> {
    if let Some(hit) = read_centres(file, key, n) {
        return Ok(hit);
    }
    let (centres, width) = centres_of(points, n, duration)?;
    write_centres(file, key, &centres, width);
    Ok((centres, width))
}

/// The user's cache of computed centres: `$RBFST_CACHE_DIR` (`off` or empty: no cache), else
/// `$XDG_CACHE_HOME/rbfst`, else `$HOME/.cache/rbfst`; none when neither is set.
pub fn user_cache_dir() -> Option<std::path::PathBuf> {
    use std::path::PathBuf;
    let home_cache = || std::env::var_os("HOME").filter(|v| !v.is_empty()).map(|h| PathBuf::from(h).join(".cache"));
    match std::env::var_os("RBFST_CACHE_DIR") {
        Some(v) if v.is_empty() || v == "off" => None,
        Some(v) => Some(PathBuf::from(v)),
        None => std::env::var_os("XDG_CACHE_HOME").filter(|v| !v.is_empty()).map(PathBuf::from).or_else(home_cache).map(|d| d.join("rbfst")),
    }
}

/// [`rbf_centres`] through the user's cache ([`user_cache_dir`], one file per key,
/// `centres-<hash>.json`): a repeated `rbfst sim`, `reproduce` or `run` of the same trajectory
/// skips its k-means and gets the same bits. Without a usable cache directory the centres are
/// computed. Not real-time safe.
pub fn rbf_centres_user_cached(traj: &dyn Trajectory<f64>, n: usize, dt: f64) -> Result<(Vec<[f64; RBF_INPUTS]>, f64), ScenarioError> {
    let Some(dir) = user_cache_dir().filter(|d| std::fs::create_dir_all(d).is_ok()) else {
        return rbf_centres(traj, n, dt);
    };
    let (points, key) = samples_and_key(traj, n, dt)?;
    let name = key.rsplit_once("hash=").map_or("", |(_, h)| h);
    through_cache(&points, n, traj.duration(), &key, &dir.join(format!("centres-{n}-{}-{name}.json", points.len())))
}

/// Configure: a controller of `kind` with the arm's nominal model (armature included:
/// `RunConfig::robot.model()`, [`Model::ur10`] for the default), the given gains and the RBF
/// centres computed for `traj`.
pub fn build_controller(kind: ControllerKind, model: &Model<f64>, gains: &Gains, traj: &dyn Trajectory<f64>, dt: f64) -> Result<HostController, ScenarioError> {
    // The k-means data: the desired trajectory every KMEANS_SAMPLE_S (kmeans_spacing_s), never
    // denser than `dt` or KMEANS_SAMPLE_MIN_S: the centres then do not depend on the loop's rate
    // above 1 kHz, and a 10 kHz controller does not cluster 10x as many points at start-up.
    // The user's cache of computed centres saves a repeated run its k-means (the same bits).
    // SMC and STSMC have no RBF term: no centres to compute (the network is never evaluated;
    // it is built on zero centres of width 1).
    let (centres, width) = if uses_rbf(kind) { rbf_centres_user_cached(traj, RBF_NODES, dt)? } else { (vec![[0.0; RBF_INPUTS]; RBF_NODES], 1.0) };
    build_controller_from_centres(kind, model, gains, centres, width)
}

/// Whether a controller of `kind` evaluates the RBF network (RBF-STSMC and RBF) and so
/// needs centres.
pub fn uses_rbf(kind: ControllerKind) -> bool {
    matches!(kind, ControllerKind::RbfStsmc | ControllerKind::Rbf)
}

/// Configure from given centres and width (see [`rbf_centres`]).
pub fn build_controller_from_centres(kind: ControllerKind, model: &Model<f64>, gains: &Gains, centres: Vec<[f64; RBF_INPUTS]>, width: f64) -> Result<HostController, ScenarioError> {
    let n = centres.len();
    let arr: [[f64; RBF_INPUTS]; RBF_NODES] = centres.try_into().map_err(|_| ScenarioError::KMeans(format!("{n} centres, the build needs {RBF_NODES}")))?;
    let rbf = RbfNetwork::new(arr, width)?;
    Ok(SlidingModeController::new(kind, *model, gains, rbf)?)
}

/// Simulated time of tick `k` for a period of `period_ns`, s. The one formula every process
/// and the one-process simulation use, so that they agree to the last bit.
#[inline]
pub fn tick_time_s(tick: u64, period_ns: u64) -> f64 {
    tick as f64 * (period_ns as f64 / 1e9)
}
