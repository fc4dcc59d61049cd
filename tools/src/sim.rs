//! The experiment in one process, as fast as the machine allows (`rbfst sim`): the plant
//! integrated by its configured scheme (RK3, one step per ms, by default; RK4 with 4 substeps
//! as the reference; docs/integration.md), the controller at 1 kHz with zero-order hold,
//! optionally one sample of delay (the two-process loop's), metrics and an optional full trace.
//! Of a 10 s run's cost (tools/benches/experiment.rs) the plant and the controller take nearly
//! all; this loop itself (state copies, reference sampling, the delay) is below 0.5 %, the
//! metrics about 1 % ([`simulate_with`]).

use rbfst_controller::{ControllerKind, Gains, JointController, JointVec, Model, State, Trajectory, NJ};
use rbfst_kernels::Tuned;
use rbfst_plant::lanes::PlantLanes;
use rbfst_plant::{Plant, PlantConfig};
use rbfst_scenario::config::RunConfig;
use rbfst_scenario::metrics::{TrackingMetrics, TrackingReport};
use rbfst_scenario::replay::RunSchedule;
use rbfst_scenario::scenario::{build_controller, tick_time_s, DesiredTrajectory, RunSpan, ScenarioError};
use rbfst_urdf::Robot;

/// Everything that defines one simulated experiment.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// Which controller.
    pub kind: ControllerKind,
    /// Desired trajectory.
    pub trajectory: DesiredTrajectory,
    /// The controller's nominal model (the arm's, armature included).
    pub model: Model<f64>,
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
    /// Run length, s (`None`: the trajectory's duration). The RBF centres are clustered over
    /// the part of the trajectory the run covers, as the controller process does.
    pub duration_s: Option<f64>,
}

impl SimConfig {
    /// The paper's scenario for `kind` on `trajectory`: the UR10.
    pub fn paper(kind: ControllerKind, trajectory: DesiredTrajectory) -> Self {
        Self::for_robot(kind, trajectory, &Robot::default_arm())
    }
    /// The paper's scenario on another arm: its nominal model for the controller, the same
    /// arm perturbed by SPEC §1's rules for the plant, the arm's torque limits for both
    /// ([`RunConfig::for_robot`]); the UR10's gains.
    pub fn for_robot(kind: ControllerKind, trajectory: DesiredTrajectory, robot: &Robot) -> Self {
        let c = RunConfig::for_robot(robot.clone());
        SimConfig { kind, trajectory, model: robot.model(), gains: c.controller.gains, plant: c.plant, delay_samples: 0, period_ns: 1_000_000, replay: None, duration_s: None }
    }
    /// Number of control steps over the run (the plant's rule: ticks 0..=steps).
    pub fn steps(&self) -> u64 {
        (self.duration_s.unwrap_or_else(|| self.trajectory.duration()) / (self.period_ns as f64 / 1e9)).round() as u64
    }
}

/// Every sample of a run (for figures).
#[derive(Clone, Debug, Default)]
pub struct Trace {
    /// Tick index k (t = k x period).
    pub tick: Vec<u64>,
    /// Time, s.
    pub t: Vec<f64>,
    /// Measured q, rad.
    pub q: Vec<[f64; NJ]>,
    /// Desired q, rad.
    pub q_des: Vec<[f64; NJ]>,
    /// Measured qd, rad/s.
    pub qd: Vec<[f64; NJ]>,
    /// Desired qd, rad/s.
    pub qd_des: Vec<[f64; NJ]>,
    /// Commanded torque, N m.
    pub tau: Vec<[f64; NJ]>,
    /// Sliding variable, rad/s.
    pub s: Vec<[f64; NJ]>,
    /// ||W||_F.
    pub weight_norm: Vec<f64>,
    /// The robust term u of eq. (6) (u_st of eq. (7)), rad/s² (the recording's, not the CSV's).
    pub u_st: Vec<[f64; NJ]>,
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
    let mut ctrl = build_controller(cfg.kind, &cfg.model, &cfg.gains, &RunSpan::new(&cfg.trajectory, cfg.duration_s), cfg.period_ns as f64 / 1e9)?;
    Ok(simulate_with(cfg, &mut ctrl, record))
}

/// Runs with a given controller (any [`JointController`]).
///
/// The tracking metrics are pushed in the loop, sample by sample, as the two-process loop's
/// statistics thread pushes them ([`TrackingMetrics`], so the same report to the bit). They
/// cost ~0.24 k instructions per step: the end-effector error's two forward kinematics are
/// left out of every sample whose error bound shows it cannot raise the max (nearly all after
/// the first transient; `TrackingMetrics::push`). Before that bound they ran on a second
/// thread fed by a ring, which cost more wall time than it saved once they were cheap.
pub fn simulate_with<C: JointController<f64>>(cfg: &SimConfig, ctrl: &mut C, record: bool) -> SimResult {
    simulate_on::<Tuned, C>(cfg, ctrl, record)
}

/// [`simulate_with`] with the plant on the kernels `K` (the same bits with either; the
/// reference's figures in docs/performance.md).
pub fn simulate_on<K: rbfst_controller::Kernels<f64>, C: JointController<f64>>(cfg: &SimConfig, ctrl: &mut C, record: bool) -> SimResult {
    let dt = cfg.period_ns as f64 / 1e9;
    let n = cfg.steps();
    let mut metrics = TrackingMetrics::for_model(cfg.model, n as f64 * dt, dt);
    let mut trace = record.then(Trace::default);
    let model = cfg.model;
    let mut ws = rbfst_controller::Workspace::new();
    let mut plant = Plant::<K>::with_kernels(cfg.plant.clone(), cfg.trajectory.start());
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
        metrics.push(t, &state.q, &r.q, &out.tau, &out.report.s, out.report.weight_norm.to_f64());
        if let Some(tr) = trace.as_mut() {
            tr.tick.push(k);
            tr.t.push(t);
            tr.q.push(state.q.into());
            tr.q_des.push(r.q.into());
            tr.qd.push(state.qd.into());
            tr.qd_des.push(r.qd.into());
            tr.tau.push(out.tau.into());
            tr.s.push(out.report.s.into());
            tr.weight_norm.push(out.report.weight_norm);
            tr.u_st.push(out.report.u.into());
            let p = <Tuned as rbfst_controller::Kernels<f64>>::tool0_position(&model, &mut ws, &state.q);
            let pd = <Tuned as rbfst_controller::Kernels<f64>>::tool0_position(&model, &mut ws, &r.q);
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
    SimResult { report: metrics.finish(cfg.kind.name()), trace, plant_failures: failures }
}

/// Four runs stepped together, their plants in the lanes of one ABA ([`PlantLanes`]): lane `l`'s
/// result is [`simulate_with`]`(cfgs[l], ctrls[l], false)`'s, to the bit. For studies of many
/// runs on one arm. `None` (nothing run) when the four cannot go together: a replay, different
/// lengths, periods or trajectories, or plants that are not one chain.
pub fn simulate_lanes<C: JointController<f64>>(cfgs: [&SimConfig; 4], ctrls: [&mut C; 4]) -> Option<[SimResult; 4]> {
    let c0 = cfgs[0];
    let alike = |c: &&SimConfig| c.replay.is_none() && c.period_ns == c0.period_ns && c.steps() == c0.steps() && c.delay_samples == c0.delay_samples && c.trajectory == c0.trajectory;
    if !cfgs.iter().all(alike) {
        return None;
    }
    let mut plants = PlantLanes::new(cfgs.map(|c| Plant::<Tuned>::with_kernels(c.plant.clone(), c.trajectory.start())))?;
    let (dt, n) = (c0.period_ns as f64 / 1e9, c0.steps());
    let mut metrics = cfgs.map(|c| TrackingMetrics::for_model(c.model, n as f64 * dt, dt));
    let (mut pending, mut apply) = ([JointVec::zeros(); 4], [JointVec::zeros(); 4]);
    let mut failures = [0u64; 4];
    for k in 0..=n {
        let t = tick_time_s(k, c0.period_ns);
        let r = c0.trajectory.sample(t);
        for l in 0..4 {
            let p = plants.plant(l);
            let state = State { q: p.q, qd: p.qd };
            if k == 0 {
                ctrls[l].activate(t, &state);
            }
            let out = ctrls[l].step(t, &state, &r);
            metrics[l].push(t, &state.q, &r.q, &out.tau, &out.report.s, out.report.weight_norm.to_f64());
            apply[l] = if c0.delay_samples == 0 { out.tau } else { pending[l] };
            pending[l] = out.tau;
        }
        if k == n {
            break;
        }
        for (f, report) in failures.iter_mut().zip(plants.step(&apply, t, dt)) {
            *f += u64::from(report.diverged);
        }
    }
    let mut results = metrics.iter().zip(cfgs).zip(failures).map(|((m, c), f)| SimResult { report: m.finish(c.kind.name()), trace: None, plant_failures: f });
    Some(core::array::from_fn(|_| results.next().expect("four lanes")))
}

use rbfst_controller::Real as _;

/// The firmware's core on the host: RBF-STSMC in f32, N = 120, on the fast layer.
pub type F32Controller = rbfst_controller::SlidingModeController<f32, { rbfst_scenario::scenario::RBF_NODES }, Tuned>;

/// The f32 controller of the firmware for `cfg`: the nominal model cast to f32, the scenario's
/// gains, the k-means centres over the whole trajectory ([`rbf_centres`], whatever
/// `cfg.duration_s`) cast to f32, as `mcu_data gen` bakes them into the firmware. Not
/// real-time relevant (k-means).
pub fn f32_controller(cfg: &SimConfig) -> anyhow::Result<F32Controller> {
    use rbfst_controller::rbf::RBF_INPUTS;
    use rbfst_scenario::scenario::{rbf_centres, RBF_NODES};
    let (c64, w64) = rbf_centres(&cfg.trajectory, RBF_NODES, cfg.period_ns as f64 / 1e9)?;
    let centres: [[f32; RBF_INPUTS]; RBF_NODES] = core::array::from_fn(|j| c64[j].map(|x| x as f32));
    let rbf = rbfst_controller::RbfNetwork::new(centres, w64 as f32)?;
    Ok(F32Controller::new(ControllerKind::RbfStsmc, cfg.model.cast::<f32>(), &cfg.gains, rbf)?)
}

/// An f32 controller inside the f64 loop, converting at the boundary (`as f32` in, `as f64`
/// out: what a board that receives f64 samples does, and what `plant --serial` sends it).
/// Real-time safe when `C` is.
pub struct F32Core<C>(pub C);

/// A state cast to f32. Real-time safe.
pub fn state_f32(s: &State<f64>) -> State<f32> {
    State { q: s.q.map(|x| x as f32), qd: s.qd.map(|x| x as f32) }
}

/// A reference cast to f32. Real-time safe.
pub fn reference_f32(r: &rbfst_controller::Reference<f64>) -> rbfst_controller::Reference<f32> {
    rbfst_controller::Reference { q: r.q.map(|x| x as f32), qd: r.qd.map(|x| x as f32), qdd: r.qdd.map(|x| x as f32) }
}

/// An f32 controller's output widened to f64. Real-time safe.
pub fn widen(o: &rbfst_controller::Torque<f32>) -> rbfst_controller::Torque<f64> {
    let r = &o.report;
    let w = |v: &JointVec<f32>| v.map(f64::from);
    rbfst_controller::Torque {
        tau: w(&o.tau),
        report: rbfst_controller::controller::Report { s: w(&r.s), e: w(&r.e), weight_norm: r.weight_norm.into(), u: w(&r.u), saturated_mask: r.saturated_mask, flags: r.flags },
    }
}

impl<C: JointController<f32>> JointController<f64> for F32Core<C> {
    fn activate(&mut self, t: f64, s: &State<f64>) {
        self.0.activate(t as f32, &state_f32(s));
    }
    fn step(&mut self, t: f64, s: &State<f64>, r: &rbfst_controller::Reference<f64>) -> rbfst_controller::Torque<f64> {
        widen(&self.0.step(t as f32, &state_f32(s), &reference_f32(r)))
    }
    fn deactivate(&mut self) -> rbfst_controller::Torque<f64> {
        widen(&self.0.deactivate())
    }
}
