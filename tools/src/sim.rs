//! The experiment in one process, as fast as the machine allows (`rbfst sim`): the plant
//! integrated by its configured scheme (RK3, one step per ms, by default; RK4 with 4 substeps
//! as the reference; docs/integration.md), the controller at 1 kHz with zero-order hold,
//! optionally one sample of delay (the two-process loop's), metrics and an optional full trace.
//! Of a 10 s run's cost (tools/benches/experiment.rs) the plant and the controller take nearly
//! all; this loop itself (state copies, reference sampling, the delay) is below 0.5 %; the
//! metrics run on a second thread ([`simulate_with`]).

use rbfst_controller::{ControllerKind, Gains, JointController, JointVec, State, Trajectory, NJ};
use rbfst_plant::{Plant, PlantConfig};
use rbfst_shared::metrics::{TrackingMetrics, TrackingReport};
use rbfst_shared::replay::RunSchedule;
use rbfst_shared::scenario::{build_controller, tick_time_s, DesiredTrajectory, ScenarioError};
use std::sync::atomic::{AtomicBool, Ordering};

/// Everything that defines one simulated experiment.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// Which controller.
    pub kind: ControllerKind,
    /// Desired trajectory.
    pub trajectory: DesiredTrajectory,
    /// Controller gains.
    pub gains: Gains,
    /// The true plant.
    pub plant: PlantConfig,
    /// 0: the torque computed from state k acts over [t_k, t_k+1) (the paper's);
    /// 1: it acts over [t_k+1, t_k+2) (the two-process loop's).
    pub delay_samples: u32,
    /// Control period, ns.
    pub period_ns: u64,
    /// Replay a real-time run's timing (one sample of delay, whatever `delay_samples` says):
    /// the controller answers only the states it answered in the run, and the plant applies
    /// an answer only if it reached the run's plant in time, else holds the previous torque
    /// ([`RunSchedule`]).
    pub replay: Option<RunSchedule>,
}

impl SimConfig {
    /// The paper's scenario for `kind` on `trajectory`.
    pub fn paper(kind: ControllerKind, trajectory: DesiredTrajectory) -> Self {
        SimConfig { kind, trajectory, gains: Gains::default(), plant: PlantConfig::default(), delay_samples: 0, period_ns: 1_000_000, replay: None }
    }
    /// Number of control steps over the trajectory's duration.
    pub fn steps(&self) -> u64 {
        (self.trajectory.duration() / (self.period_ns as f64 / 1e9)).round() as u64
    }
}

/// Every sample of a run (for figures).
#[derive(Clone, Debug, Default)]
pub struct Trace {
    /// Time, s.
    pub t: Vec<f64>,
    /// Measured q, rad.
    pub q: Vec<[f64; NJ]>,
    /// Desired q, rad.
    pub q_des: Vec<[f64; NJ]>,
    /// Commanded torque, N m.
    pub tau: Vec<[f64; NJ]>,
    /// Sliding variable, rad/s.
    pub s: Vec<[f64; NJ]>,
    /// ||W||_F.
    pub weight_norm: Vec<f64>,
    /// tool0 position, measured and desired, m.
    pub ee: Vec<[f64; 3]>,
    /// Desired tool0 position, m.
    pub ee_des: Vec<[f64; 3]>,
}

/// A finished simulation.
#[derive(Clone, Debug)]
pub struct SimResult {
    /// The metrics of SPEC §4.
    pub report: TrackingReport,
    /// Every sample, if asked for.
    pub trace: Option<Trace>,
    /// Steps where the plant's integration failed (should be 0).
    pub plant_failures: u64,
}

/// Builds the controller (k-means centres included) and runs.
pub fn simulate(cfg: &SimConfig, record: bool) -> Result<SimResult, ScenarioError> {
    let mut ctrl = build_controller(cfg.kind, &cfg.gains, &cfg.trajectory, cfg.period_ns as f64 / 1e9)?;
    Ok(simulate_with(cfg, &mut ctrl, record))
}

/// One sample for the metrics thread.
#[derive(Clone, Copy)]
struct MetricsSample {
    t: f64,
    q: JointVec<f64>,
    q_des: JointVec<f64>,
    tau: JointVec<f64>,
    s: JointVec<f64>,
    weight_norm: f64,
}

/// Samples in flight to the metrics thread; the loop wakes it every [`METRICS_BATCH`] samples.
const METRICS_RING: usize = 4096;
const METRICS_BATCH: usize = 512;

/// Runs with a given controller (any [`JointController`]).
///
/// The tracking metrics (two tool0 forward kinematics per step, ~7 % of a run's instructions)
/// are computed on a second thread, off the loop's critical path: the loop hands each sample
/// over an SPSC ring and wakes the thread every [`METRICS_BATCH`] samples; the thread pushes
/// them into [`TrackingMetrics`] in order, so the report is the same, to the bit, as computing
/// it in the loop (and as the two-process loop's, which does the same in its stats thread).
pub fn simulate_with<C: JointController<f64>>(cfg: &SimConfig, ctrl: &mut C, record: bool) -> SimResult {
    let dt = cfg.period_ns as f64 / 1e9;
    let n = cfg.steps();
    let (mut tx, mut rx) = rtrb::RingBuffer::<MetricsSample>::new(METRICS_RING);
    let done = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let done = &done;
        let worker = scope.spawn(move || {
            let mut metrics = TrackingMetrics::new(n as f64 * dt, dt);
            loop {
                // `done` first: once it is seen, every sample is in the ring.
                let finished = done.load(Ordering::Acquire);
                while let Ok(x) = rx.pop() {
                    metrics.push(x.t, &x.q, &x.q_des, &x.tau, &x.s, x.weight_norm);
                }
                if finished {
                    return metrics;
                }
                std::thread::park();
            }
        });
        let wake = || worker.thread().unpark();
        let mut trace = record.then(Trace::default);
        let model = rbfst_controller::Model::ur10();
        let mut ws = rbfst_controller::Workspace::new();
        let mut plant = Plant::new(cfg.plant.clone(), cfg.trajectory.start());
        // Without a replay: every state answered, in time, from tick 0.
        let first_tick = cfg.replay.as_ref().map_or(0, |r| r.first_tick);
        let mut skipped = cfg.replay.as_ref().map(|r| r.skipped.cursor());
        let mut unanswered = cfg.replay.as_ref().map(|r| r.unanswered.cursor());
        // The torque acting over the next period with one sample of delay: the last answer
        // that reached the plant in time (zero before the first), N m.
        let mut pending = JointVec::zeros();
        let mut failures = 0;
        for k in 0..=n {
            let t = tick_time_s(k, cfg.period_ns);
            let state = State { q: plant.q, qd: plant.qd };
            // Replay: a state the run's controller never answered, or answered too late for
            // the run's plant (which held `pending` and has no metrics sample for the tick).
            let answered = if k < first_tick || skipped.as_mut().is_some_and(|c| c.contains(k)) {
                None
            } else {
                if k == first_tick {
                    ctrl.activate(t, &state);
                }
                let r = cfg.trajectory.sample(t);
                let out = ctrl.step(t, &state, &r);
                (!unanswered.as_mut().is_some_and(|c| c.contains(k))).then_some((r, out))
            };
            let Some((r, out)) = answered else {
                if k == n {
                    break;
                }
                if plant.step(&pending, t, dt).diverged {
                    failures += 1;
                }
                continue;
            };
            let mut sample = MetricsSample { t, q: state.q, q_des: r.q, tau: out.tau, s: out.report.s, weight_norm: out.report.weight_norm.to_f64() };
            loop {
                match tx.push(sample) {
                    Ok(()) => break,
                    // Full: the thread is behind (a busy machine); wake it and wait.
                    Err(rtrb::PushError::Full(x)) => {
                        sample = x;
                        wake();
                        std::thread::yield_now();
                    }
                }
            }
            if (k + 1).is_multiple_of(METRICS_BATCH as u64) {
                wake();
            }
            if let Some(tr) = trace.as_mut() {
                tr.t.push(t);
                tr.q.push(state.q.into());
                tr.q_des.push(r.q.into());
                tr.tau.push(out.tau.into());
                tr.s.push(out.report.s.into());
                tr.weight_norm.push(out.report.weight_norm);
                let p = rbfst_controller::dynamics::tool0_position(&model, &mut ws, &state.q);
                let pd = rbfst_controller::dynamics::tool0_position(&model, &mut ws, &r.q);
                tr.ee.push(p.into());
                tr.ee_des.push(pd.into());
            }
            if k == n {
                break;
            }
            let apply = if cfg.delay_samples == 0 && cfg.replay.is_none() { out.tau } else { pending };
            pending = out.tau;
            if plant.step(&apply, t, dt).diverged {
                failures += 1;
            }
        }
        done.store(true, Ordering::Release);
        wake();
        let metrics = worker.join().expect("the metrics thread panicked");
        SimResult { report: metrics.finish(cfg.kind.name()), trace, plant_failures: failures }
    })
}

use rbfst_controller::Real as _;
