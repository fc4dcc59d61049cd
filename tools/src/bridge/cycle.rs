//! One robot session and one torque cycle: read a package, publish the state, check the
//! guards, take the controller's answer through the envelope, write the registers.

use super::*;
use rbfst_wire::eprintln_line as eprintln;

/// One robot session: read a package, publish the state, check the guards, take the
/// controller's answer through the envelope, write the registers. Real-time safe per package
/// (no allocation, no lock; log lines only on rare connection events).
pub(super) fn run_session(cfg: &Config, s: &mut Session, lp: &mut Loop, stop: &AtomicBool) -> SessionEnd {
    let period_ns = s.period_ns;
    let period_s = period_ns as f64 / 1e9;
    let poll = Duration::from_millis(100);
    let mut silent = Duration::ZERO;
    let mut bad_run = 0u32;
    let mut last_arrival = 0u64;
    let mut was_safe = false;
    let mut tc = TorqueCycle { period_s, answer_wait: Duration::from_nanos(period_ns * 8 / 10), values: [Value::Double(0.0); NJ + 3], unanswered: 0, told_speed: false, told_box: false };
    let mut pending = None;
    loop {
        if stop.load(Ordering::Relaxed) {
            if s.input_id.is_none() || !lp.env.engaged() {
                return SessionEnd::Stop;
            }
            // Soft stop: the loop goes on until the envelope reaches zero.
            if lp.env.trip(StopReason::Signal) {
                pending = Some(Event::Tripped { reason: StopReason::Signal, ramp: true });
            }
        }
        let pkg = match s.client.receive_data(poll) {
            Ok(p) => p,
            Err(RtdeError::Timeout(_)) => {
                silent += poll;
                if silent.as_secs_f64() >= cfg.data_timeout {
                    return SessionEnd::Lost(format!("no data package for {:.1} s", silent.as_secs_f64()));
                }
                continue;
            }
            Err(e) if e.is_fatal() => return SessionEnd::Lost(e.to_string()),
            Err(_) => {
                lp.c.bad_packages += 1;
                bad_run += 1;
                if bad_run >= 100 {
                    return SessionEnd::Lost("100 undecodable data packages in a row".into());
                }
                continue;
            }
        };
        let arrived = monotonic_ns();
        silent = Duration::ZERO;
        let v = &pkg.values;
        let (Some(ts), Some(q), Some(qd)) = (v.first().and_then(Value::as_f64), v.get(1).and_then(Value::as_vector6d), v.get(2).and_then(Value::as_vector6d)) else {
            lp.c.bad_packages += 1;
            bad_run += 1;
            continue;
        };
        bad_run = 0;
        let robot_mode = v.get(3).and_then(Value::as_i64).unwrap_or(-1);
        let safety_mode = v.get(4).and_then(Value::as_i64).unwrap_or(-1);
        if !ts.is_finite() {
            lp.c.bad_packages += 1;
            continue;
        }
        let tb = &mut *lp.tb;
        // The robot's clock: a step back means the controller restarted.
        if tb.t0.is_none() || ts < tb.last_ts - 0.5 * period_s {
            if tb.t0.is_some() {
                lp.c.time_rebases += 1;
                eprintln!("rtde-bridge: robot timestamp went back ({:.3} s -> {ts:.3} s): controller restarted; new time origin", tb.last_ts);
            }
            tb.t0 = Some(ts);
            tb.last_tick = None;
        }
        tb.last_ts = ts;
        let tick = ((ts - tb.t0.expect("t0 is set by the first package")) / period_s).round().max(0.0) as u64;
        if tb.last_tick.is_some_and(|t| tick <= t) {
            lp.c.duplicates += 1;
            continue;
        }
        tb.last_tick = Some(tick);
        tb.q = q;
        tb.qd = qd;
        let safe = robot_mode != 7 || safety_mode != 1;
        if safe != was_safe {
            if safe {
                eprintln!("rtde-bridge: {}", robot_stop_message(robot_mode, safety_mode));
            } else {
                eprintln!("rtde-bridge: robot_mode {robot_mode}, safety_mode {safety_mode}: running normally again");
            }
            was_safe = safe;
        }
        if safe {
            lp.c.safe_state_samples += 1;
        }
        let flags = if safe { state_flags::SAFE_STATE } else { 0 };
        let interval_ns = if last_arrival == 0 { 0 } else { arrived.saturating_sub(last_arrival) };
        last_arrival = arrived;
        let stamp = match lp.ep.publish_state(tick, period_ns, &q, &qd, flags) {
            Ok(st) => st,
            Err(_) => {
                lp.c.transport_errors += 1;
                continue;
            }
        };
        lp.c.states_published += 1;
        let mut rec = CycleRec { interval_ns, safe, tick, ts, events: [pending.take(), None], ..CycleRec::default() };
        if let Some(id) = s.input_id {
            let st = Sample { ts, tick, q, qd, safe, robot_mode, safety_mode, arrived };
            if let Err(end) = torque_cycle(cfg, s.writes, &mut s.client, id, lp, &mut tc, &st, &stamp, &mut rec) {
                return end;
            }
        }
        // State only: `--duration` simply ends the run.
        let over = s.input_id.is_none() && cfg.duration.is_some_and(|d| tick as f64 * period_s >= d);
        let done = over || (lp.env.phase() == Phase::Stopped && lp.env.reason().is_some());
        push(lp, rec);
        if done {
            return SessionEnd::Stop;
        }
    }
}

/// One robot state, as the torque half of the cycle needs it.
pub(super) struct Sample {
    pub(super) ts: f64,
    pub(super) tick: u64,
    pub(super) q: [f64; NJ],
    pub(super) qd: [f64; NJ],
    pub(super) safe: bool,
    pub(super) robot_mode: i64,
    pub(super) safety_mode: i64,
    /// Package decoded, monotonic ns.
    pub(super) arrived: u64,
}

/// What the torque half of the cycle keeps through a session.
pub(super) struct TorqueCycle {
    pub(super) period_s: f64,
    pub(super) answer_wait: Duration,
    pub(super) values: [Value; NJ + 3],
    /// Consecutive cycles without a usable answer.
    pub(super) unanswered: u32,
    pub(super) told_speed: bool,
    pub(super) told_box: bool,
}

/// The torque half of one cycle: the envelope's reasons to stop (guards, robot mode,
/// `--duration`, a lost controller), the controller's answer minus gravity through the
/// envelope, the registers written (not in a dry run). Real-time safe (no allocation: the
/// error strings are built only when the session ends).
pub(super) fn torque_cycle(
    cfg: &Config,
    writes: bool,
    client: &mut RtdeClient,
    id: u8,
    lp: &mut Loop,
    tc: &mut TorqueCycle,
    x: &Sample,
    stamp: &StateStamp,
    rec: &mut CycleRec,
) -> Result<(), SessionEnd> {
    // -- the envelope's reasons to stop, before the answer is used
    let mut why = None;
    let p = lp.lim.workspace_box_m.map(|_| envelope::tool0_in_base(lp.model, lp.ws, &x.q));
    if let Some(g) = envelope::check_guards(lp.lim, &x.qd, p) {
        let first = match g {
            StopReason::Speed { .. } => {
                lp.c.speed_guard += 1;
                !std::mem::replace(&mut tc.told_speed, true)
            }
            _ => {
                lp.c.workspace_guard += 1;
                !std::mem::replace(&mut tc.told_box, true)
            }
        };
        if !cfg.dry_run {
            why = Some(g);
        } else if first {
            rec.note(Event::WouldTrip(g));
        }
    }
    if x.safe && lp.env.engaged() {
        why = why.or(Some(StopReason::RobotStopped { robot_mode: x.robot_mode, safety_mode: x.safety_mode }));
    }
    if cfg.duration.is_some_and(|d| x.tick as f64 * tc.period_s >= d) {
        why = why.or(Some(StopReason::EndOfRun));
    }
    // -- the controller's answer, gravity removed
    let answer = if lp.ep.controller_connected() { lp.ep.wait_torque(stamp.seq, tc.answer_wait) } else { Ok(None) };
    let mut request = None;
    match answer {
        Ok(Some(t)) if t.header.seq == stamp.seq => {
            rec.answer_ns = monotonic_ns().saturating_sub(stamp.t_ns).max(1);
            rec.compute_ns = t.compute_ns;
            if t.tau.iter().all(|x| x.is_finite()) {
                let g = match cfg.gravity {
                    Gravity::Robot => dynamics::gravity(lp.model, lp.ws, &JointVec::from(x.q)),
                    Gravity::None => JointVec::zeros(),
                };
                request = Some(std::array::from_fn::<f64, NJ, _>(|j| t.tau[j] - g[j]));
            } else {
                // Not written: the program keeps the last torque, its watchdog ages.
                lp.c.nonfinite_torques += 1;
            }
        }
        Ok(_) => lp.c.no_answer += 1,
        Err(_) => lp.c.transport_errors += 1,
    }
    tc.unanswered = if request.is_some() { 0 } else { tc.unanswered + 1 };
    if lp.env.engaged() && (tc.unanswered >= lp.lim.controller_timeout_cycles || !lp.ep.controller_connected()) {
        why = why.or(Some(StopReason::ControllerLost { cycles_unanswered: tc.unanswered }));
    }
    if let Some(w) = why {
        if lp.env.trip(w) {
            rec.note(Event::Tripped { reason: w, ramp: lp.env.phase() == Phase::RampOut });
        }
    }
    // The robot's hold: no soft start while it is not running normally.
    let use_answer = if x.safe && !lp.env.engaged() { None } else { request.as_ref() };
    // The phase that computes this cycle's torque (after any trip).
    let before = lp.env.phase();
    let cmd = lp.env.step(lp.lim, use_answer);
    rec.request = request;
    rec.phase = Some(before);
    match (before, lp.env.phase()) {
        (Phase::RampIn, Phase::Track) => rec.note(Event::Tracking { cycles: lp.env.counters().ramp_in_cycles }),
        (Phase::RampOut, Phase::Stopped) => rec.note(Event::Stopped { ramp_out_cycles: lp.env.counters().ramp_out_cycles }),
        _ => {}
    }
    if let Command::Write(tau) = cmd {
        rec.has_torque = true;
        rec.tau = tau;
        if !writes {
            lp.c.would_write += 1;
        } else {
            for j in 0..NJ {
                tc.values[j] = Value::Double(tau[j]);
            }
            *lp.watchdog = lp.watchdog.wrapping_add(1);
            tc.values[NJ] = Value::Double(x.ts);
            tc.values[NJ + 1] = Value::Double(x.tick as f64 * tc.period_s);
            tc.values[NJ + 2] = Value::Int32(*lp.watchdog);
            if let Err(e) = client.send_inputs(id, &tc.values) {
                if e.is_fatal() {
                    return Err(SessionEnd::Lost(format!("writing the registers: {e}")));
                }
                lp.c.transport_errors += 1;
            } else {
                lp.c.torques_written += 1;
                rec.written = true;
                rec.residence_ns = monotonic_ns().saturating_sub(x.arrived);
            }
        }
    }
    Ok(())
}

pub(super) fn push(lp: &mut Loop, rec: CycleRec) {
    if lp.stats.push(rec).is_err() {
        lp.c.records_dropped += 1;
    }
}
