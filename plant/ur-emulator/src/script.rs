//! The URScript program `ur/rbfst_direct_torque.script` over the simulated UR10, one
//! controller cycle at a time: read the registers, supervise (the script's watchdog and the
//! robot's protective stop, through the plant's [`Supervisor`]), write the outputs, integrate.

use crate::net::{Registers, Server};
use crate::stats::Note;
use rbfst_controller::{dynamics, JointVec, Mat3, Model, Workspace, NJ};
use rbfst_ipc::rt::now_ns;
use rbfst_plant::limits::{check_joint_limits, LimitViolation};
use rbfst_plant::supervisor::{Answer, Cause, Command, Latch, Mode as SupervisorMode, Supervisor, SupervisorParams};
use rbfst_plant::Plant;
use rbfst_rtde::{Value, VariableStore};
use rbfst_scenario::scenario::tick_time_s;

/// Below this joint speed (rad/s) a stopping arm is at rest.
const REST_SPEED: f64 = 1e-3;
/// A stop lasts at most this long before the arm is held, s.
const MAX_STOP_S: f64 = 0.5;

/// The program's state (the emulated URScript thread).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Program started, no torque yet: the arm stands still.
    Waiting = 0,
    /// `direct_torque` every cycle.
    Torque = 1,
    /// Watchdog stale: `stopj`, decelerating.
    Stopping = 2,
    /// Stopped: the arm stands still until the watchdog moves.
    Holding = 3,
}

/// What one controller cycle did (to the statistics thread).
#[derive(Clone, Copy, Debug)]
pub struct Rec {
    pub tick: u64,
    pub q: [f64; NJ],
    pub qd: [f64; NJ],
    /// Torque applied over [t_k, t_k+1), N m.
    pub tau: [f64; NJ],
    /// The `direct_torque` argument of this cycle (the registers, clamped; gravity excluded),
    /// N m; 0 when the program is not in torque control.
    pub direct: [f64; NJ],
    /// Robot tick of the state the applied registers answer (-1: none).
    pub echo_tick: i64,
    pub mode: Mode,
    pub lateness_ns: u64,
    pub work_ns: u64,
    /// In the run window: trajectory time, s.
    pub run_t: Option<f64>,
    /// Robot tick of the controller's t = 0, once torque control started.
    pub run_from: Option<u64>,
    /// Torque mode and the registers do not answer state k-1.
    pub missed: bool,
    /// Non-finite register values replaced by 0.
    pub rejected: bool,
    pub entered_torque: bool,
    pub entered_stop: bool,
    pub consecutive_misses: u64,
    /// Input packages received so far (any client).
    pub input_packages: u64,
}

/// Rotation matrix → rotation vector (UR's pose convention), rad.
fn rotvec(r: &Mat3<f64>) -> [f64; 3] {
    let c = ((r[(0, 0)] + r[(1, 1)] + r[(2, 2)] - 1.0) / 2.0).clamp(-1.0, 1.0);
    let angle = c.acos();
    let v = [r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]];
    if angle < 1e-9 {
        return [v[0] / 2.0, v[1] / 2.0, v[2] / 2.0];
    }
    let s = angle.sin();
    if s > 1e-6 {
        let k = angle / (2.0 * s);
        return [v[0] * k, v[1] * k, v[2] * k];
    }
    // angle ~ pi: axis from the diagonal.
    let axis = [((r[(0, 0)] + 1.0) / 2.0).max(0.0).sqrt(), ((r[(1, 1)] + 1.0) / 2.0).max(0.0).sqrt(), ((r[(2, 2)] + 1.0) / 2.0).max(0.0).sqrt()];
    let sx = if r[(0, 1)] + r[(1, 0)] >= 0.0 { 1.0 } else { -1.0 };
    let sz = if r[(0, 2)] + r[(2, 0)] >= 0.0 { 1.0 } else { -1.0 };
    [axis[0] * angle, axis[1] * sx * angle, axis[2] * sz * angle]
}

/// Robot tick at which the controller's time was 0, from the registers of the first torque:
/// (tick of the state answered) - (controller time of that state) / period. Falls back to the
/// previous tick when a client does not write those registers.
fn run_origin(regs: &Registers, k: u64, dt: f64) -> u64 {
    let fallback = k.saturating_sub(1);
    if !(regs.echo_ts.is_finite() && regs.ctrl_t.is_finite()) || (regs.echo_ts == 0.0 && regs.ctrl_t == 0.0) {
        return fallback;
    }
    let answered = (regs.echo_ts / dt).round();
    let origin = answered - (regs.ctrl_t / dt).round();
    if origin >= 0.0 && origin <= k as f64 {
        origin as u64
    } else {
        fallback
    }
}

/// How a run of the emulator ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum End {
    /// The run window is over.
    Done,
    /// No torque control within the handshake timeout.
    TimedOut,
}

/// Settings of the program.
#[derive(Clone, Copy, Debug)]
pub struct ScriptSettings {
    /// The robot's period, ns.
    pub period_ns: u64,
    /// Watchdog: cycles without a new watchdog value before `stopj`.
    pub miss_limit: u32,
    /// Ticks of the run window after the controller's t = 0.
    pub last: u64,
    /// Ticks to wait for torque control.
    pub handshake_ticks: u64,
    /// A protective stop at this run time, s.
    pub protective_stop_at: Option<f64>,
}

/// The emulated controller: the arm, the program's state, the registers and the outputs.
pub struct Emulator {
    set: ScriptSettings,
    dt: f64,
    /// The simulated arm.
    pub plant: Plant,
    nominal: Model<f64>,
    truth: Model<f64>,
    ws: Workspace<f64>,
    /// The output variables.
    pub store: VariableStore,
    /// The input registers.
    pub regs: Registers,
    sup: Supervisor,
    wd_prev: i32,
    /// Robot tick of the controller's t = 0, once torque control started.
    pub run_from: Option<u64>,
    /// Consecutive cycles whose registers do not answer the previous state.
    consecutive: u64,
    /// Watchdog stops (`stopj` by the script).
    pub safe_stops: u64,
    /// Misses over every tick (the window's are counted by the statistics).
    pub total_misses: u64,
    engaged_ever: bool,
    protective: bool,
    /// The arm's own limit stop: tick and violation.
    pub limit_stop: Option<(u64, LimitViolation)>,
}

/// Ticks of a `stopj` before the arm is held: the first n with n periods >= [`MAX_STOP_S`].
fn stop_ticks(dt: f64) -> u64 {
    let mut n = 1u64;
    while (n as f64) * dt < MAX_STOP_S {
        n += 1;
    }
    n
}

impl Emulator {
    /// The program waiting for torque control, the arm at rest in `plant`'s state.
    pub fn new(plant: Plant, set: ScriptSettings) -> Self {
        let dt = set.period_ns as f64 / 1e9;
        let mut store = VariableStore::idle_robot();
        store.set("runtime_state", Value::UInt32(2)); // the program is playing
        store.set("joint_mode", Value::Vector6Int32([253; NJ])); // JOINT_RUNNING
        let regs = Registers::default();
        // Waiting is braked; a stopj (damping) runs to its end before the program resumes.
        let sup = Supervisor::new(SupervisorParams { miss_limit: set.miss_limit, brake_ticks: stop_ticks(dt), resume_from_damping: false, start_braked: true });
        let truth = *plant.model();
        let nominal = Model::from_data(&plant.config().arm, plant.config().armature_kgm2);
        Emulator {
            set,
            dt,
            plant,
            nominal,
            truth,
            ws: Workspace::new(),
            store,
            regs,
            sup,
            wd_prev: regs.watchdog,
            run_from: None,
            consecutive: 0,
            safe_stops: 0,
            total_misses: 0,
            engaged_ever: false,
            protective: false,
            limit_stop: None,
        }
    }

    /// The script's mode from the supervisor's.
    fn mode(&self) -> Mode {
        match self.sup.mode() {
            SupervisorMode::Normal | SupervisorMode::Holding => Mode::Torque,
            SupervisorMode::Safe => Mode::Stopping,
            SupervisorMode::Braked if self.engaged_ever => Mode::Holding,
            SupervisorMode::Braked => Mode::Waiting,
        }
    }

    /// One controller cycle at tick `k` (woken at `woke` for `deadline`): the protective stops,
    /// the program, the outputs of state k, the physics over [t_k, t_k+1). Allocates only for
    /// the log line of a protective stop.
    pub fn cycle(&mut self, server: &mut Server, notes: &mut rtrb::Producer<Note>, k: u64, deadline: u64, woke: u64) -> Rec {
        self.protective_stops(k, notes);
        let mut rec = Rec {
            tick: k,
            q: self.plant.q.into(),
            qd: self.plant.qd.into(),
            tau: [0.0; NJ],
            direct: [0.0; NJ],
            echo_tick: -1,
            mode: self.mode(),
            lateness_ns: woke.saturating_sub(deadline),
            work_ns: 0,
            run_t: None,
            run_from: None,
            missed: false,
            rejected: false,
            entered_torque: false,
            entered_stop: false,
            consecutive_misses: 0,
            input_packages: 0,
        };
        self.supervise(&mut rec, k);
        let tau = self.torque(&mut rec, k);
        rec.consecutive_misses = self.consecutive;
        rec.input_packages = server.net.input_packages;
        rec.tau = tau.into();
        rec.run_from = self.run_from;
        if let Some(k0) = self.run_from {
            if k >= k0 {
                rec.run_t = Some(tick_time_s(k - k0, self.set.period_ns));
            }
        }
        self.write_outputs(&rec, k);
        server.publish(k, &self.store);
        server.reap(notes);
        // -- physics over [t_k, t_k+1)
        match rec.mode {
            Mode::Torque | Mode::Stopping => {
                let _ = self.plant.step(&tau, tick_time_s(k, self.set.period_ns), self.dt);
            }
            Mode::Waiting | Mode::Holding => self.plant.qd = JointVec::zeros(),
        }
        rec.work_ns = now_ns().saturating_sub(woke);
        self.store.set("actual_execution_time", Value::Double(rec.work_ns as f64 / 1e6));
        rec
    }

    /// The robot's protective stops (safety_mode 3): the one asked for at a run time, and the
    /// arm's own speed and position limits (robot_mode stays RUNNING, the program stops).
    fn protective_stops(&mut self, k: u64, notes: &mut rtrb::Producer<Note>) {
        if let (Some(at), Some(k0), false) = (self.set.protective_stop_at, self.run_from, self.protective) {
            if k >= k0 && tick_time_s(k - k0, self.set.period_ns) >= at {
                self.protective = true;
                self.sup.latch(k, Latch::ProtectiveStop);
                self.store.set("safety_mode", Value::Int32(3));
                let _ = notes.push(Note::ProtectiveStop { tick: k, at_s: Some(at), violation: None });
            }
        }
        if self.limit_stop.is_none() {
            if let Some(v) = check_joint_limits(&self.plant.q, &self.plant.qd, &self.plant.config().speed_limits_rad_s) {
                self.limit_stop = Some((k, v));
                if !self.protective {
                    self.protective = true;
                    self.sup.latch(k, Latch::ProtectiveStop);
                    self.store.set("safety_mode", Value::Int32(3));
                    self.store.set("runtime_state", Value::UInt32(1));
                    let _ = notes.push(Note::ProtectiveStop { tick: k, at_s: None, violation: Some(v) });
                }
            }
        }
    }

    /// The program's state: a new watchdog value is a valid answer, a stale one counts towards
    /// `stopj`; the arm at rest ends a stop early.
    fn supervise(&mut self, rec: &mut Rec, k: u64) {
        let fresh = self.regs.watchdog != self.wd_prev;
        self.wd_prev = self.regs.watchdog;
        let answer = if fresh { Answer::Valid(JointVec::from(self.regs.tau)) } else { Answer::Missing { due: false } };
        let at_rest = self.plant.qd.iter().all(|v| v.abs() < REST_SPEED);
        let tr = self.sup.supervise(k, answer, || false);
        if tr.left_safe {
            rec.entered_torque = true;
            if self.run_from.is_none() {
                self.run_from = Some(run_origin(&self.regs, k, self.dt));
            }
            self.engaged_ever = true;
            self.consecutive = 0;
        }
        if tr.entered == Some(Cause::MissLimit) {
            rec.entered_stop = true;
            self.safe_stops += 1;
        }
        let _: Command = self.sup.command(k, at_rest);
        rec.mode = self.mode();
    }

    /// The torque over [t_k, t_k+1), N m: in torque control `direct_torque(tau,
    /// friction_comp=False)` (the registers, clamped, plus the nominal model's gravity), while
    /// stopping damping on top of holding gravity, else holding gravity.
    fn torque(&mut self, rec: &mut Rec, k: u64) -> JointVec<f64> {
        let q = self.plant.q;
        match rec.mode {
            Mode::Torque => {
                let mut reg = JointVec::from(self.regs.tau);
                for j in 0..NJ {
                    if !reg[j].is_finite() {
                        reg[j] = 0.0;
                        rec.rejected = true;
                    }
                    let limit = self.plant.config().torque_limits_nm[j];
                    reg[j] = reg[j].clamp(-limit, limit);
                }
                rec.direct = reg.into();
                let echo_ts = self.regs.echo_ts;
                if echo_ts.is_finite() && echo_ts >= 0.0 {
                    rec.echo_tick = (echo_ts / self.dt).round() as i64;
                }
                if !rec.entered_torque {
                    // The registers should answer state k-1 (NaN echo: a miss too).
                    let answered = (echo_ts / self.dt).round();
                    if answered >= (k - 1) as f64 {
                        self.consecutive = 0;
                    } else {
                        rec.missed = true;
                        self.consecutive += 1;
                        self.total_misses += 1;
                    }
                }
                reg + dynamics::gravity(&self.nominal, &mut self.ws, &q)
            }
            // stopj: damping on top of holding gravity (the position controller's work).
            Mode::Stopping => dynamics::gravity(&self.truth, &mut self.ws, &q) + self.plant.safe_torque(),
            Mode::Waiting | Mode::Holding => dynamics::gravity(&self.truth, &mut self.ws, &q),
        }
    }

    /// The output variables of state k.
    fn write_outputs(&mut self, rec: &Rec, k: u64) {
        let s = &mut self.store;
        s.set("timestamp", Value::Double(tick_time_s(k, self.set.period_ns)));
        s.set("actual_q", Value::Vector6D(rec.q));
        s.set("actual_qd", Value::Vector6D(rec.qd));
        s.set("target_q", Value::Vector6D(rec.q));
        s.set("target_qd", Value::Vector6D(rec.qd));
        s.set("target_moment", Value::Vector6D(rec.tau));
        s.set("actual_current_as_torque", Value::Vector6D(rec.tau));
        let (r, p) = dynamics::tool0_pose(&self.nominal, &mut self.ws, &self.plant.q);
        let rv = rotvec(&r);
        let pose = Value::Vector6D([p[0], p[1], p[2], rv[0], rv[1], rv[2]]);
        s.set("actual_TCP_pose", pose);
        s.set("target_TCP_pose", pose);
    }

    /// The run is over at tick `k`: the run window has passed, or torque control never started.
    pub fn over(&self, k: u64) -> Option<End> {
        if self.run_from.is_some_and(|k0| k >= k0 + self.set.last) {
            return Some(End::Done);
        }
        if !self.engaged_ever && k >= self.set.handshake_ticks {
            return Some(End::TimedOut);
        }
        None
    }
}
