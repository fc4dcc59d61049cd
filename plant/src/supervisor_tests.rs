//! The supervisor's transition table: every transition of [`Supervisor`] from a given history.

use super::*;

const K: u32 = 3;
const BRAKE: u64 = 2;

fn plant_params() -> SupervisorParams {
    SupervisorParams { miss_limit: K, brake_ticks: BRAKE, resume_from_damping: true, start_braked: false }
}

fn tau(x: f64) -> JointVec<f64> {
    JointVec::repeat(x)
}

/// One tick's input.
#[derive(Clone, Copy)]
enum In {
    Ok(f64),
    Rej,
    Miss,
    Stale,
    MissPeerDead,
    Fault(Latch),
    AtRest,
}

use In::*;

/// Runs `history` from tick 0 (one tick per entry, a latch in the same tick as the next
/// entry) and returns the supervisor, the last tick's transition and command.
fn run(params: SupervisorParams, history: &[In]) -> (Supervisor, Transition, Command) {
    let mut s = Supervisor::new(params);
    let (mut tr, mut cmd) = (Transition::default(), Command::Brakes);
    let mut k = 0u64;
    let mut latch_entry = None;
    for i in history {
        let (answer, dead, at_rest) = match *i {
            Ok(x) => (Answer::Valid(tau(x)), false, false),
            Rej => (Answer::Rejected, false, false),
            Miss => (Answer::Missing { due: true }, false, false),
            Stale => (Answer::Missing { due: false }, false, false),
            MissPeerDead => (Answer::Missing { due: true }, true, false),
            AtRest => (Answer::Missing { due: false }, false, true),
            Fault(l) => {
                latch_entry = s.latch(k, l);
                continue;
            }
        };
        tr = s.supervise(k, answer, || dead);
        if let Some(c) = latch_entry.take() {
            tr.entered = Some(c);
        }
        cmd = s.command(k, at_rest);
        k += 1;
    }
    (s, tr, cmd)
}

/// (name, parameters, history, mode, command and transition of the last tick).
type Row = (&'static str, SupervisorParams, Vec<In>, Mode, Command, Transition);

#[test]
fn transition_table() {
    let p = plant_params();
    let emu = SupervisorParams { resume_from_damping: false, start_braked: true, brake_ticks: 250, ..p };
    let none = Transition::default();
    let entered = |c, n| Transition { entered: Some(c), detect_periods: n, ..none };
    let missed = Transition { missed: true, ..none };
    let left = Transition { left_safe: true, ..none };
    #[rustfmt::skip]
    let table: Vec<Row> = vec![
        ("valid torque: normal, applied", p, vec![Ok(1.0)], Mode::Normal, Command::Torque(tau(1.0)), none),
        ("one miss: holding the last torque", p, vec![Ok(1.0), Miss], Mode::Holding, Command::Torque(tau(1.0)), missed),
        ("a rejected torque is held, not applied", p, vec![Ok(1.0), Rej], Mode::Holding, Command::Torque(tau(1.0)), none),
        ("a stale tick counts, is no miss", p, vec![Ok(1.0), Stale], Mode::Holding, Command::Torque(tau(1.0)), none),
        ("holding -> normal at the next valid torque", p, vec![Ok(1.0), Miss, Ok(2.0)], Mode::Normal, Command::Torque(tau(2.0)), none),
        ("K - 1 misses: still holding", p, vec![Ok(1.0), Miss, Miss], Mode::Holding, Command::Torque(tau(1.0)), missed),
        ("K misses: safe (damping)", p, vec![Ok(1.0), Miss, Miss, Miss], Mode::Safe, Command::Damping, Transition { missed: true, ..entered(Cause::MissLimit, K) }),
        ("K rejected: safe", p, vec![Ok(1.0), Rej, Rej, Rej], Mode::Safe, Command::Damping, entered(Cause::MissLimit, K)),
        ("misses and rejections count together", p, vec![Ok(1.0), Rej, Miss, Stale], Mode::Safe, Command::Damping, entered(Cause::MissLimit, K)),
        ("peer dead: safe at the first miss", p, vec![Ok(1.0), MissPeerDead], Mode::Safe, Command::Damping, Transition { missed: true, ..entered(Cause::PeerDead, 1) }),
        ("damping until the brake delay", p, vec![Ok(1.0), Miss, Miss, Miss, Miss], Mode::Safe, Command::Damping, missed),
        ("brakes after the brake delay", p, vec![Ok(1.0), Miss, Miss, Miss, Miss, Miss], Mode::Braked, Command::Brakes, missed),
        ("brake delay 0: brakes at the entry", SupervisorParams { brake_ticks: 0, ..p }, vec![Ok(1.0), Miss, Miss, Miss], Mode::Braked, Command::Brakes, Transition { missed: true, ..entered(Cause::MissLimit, K) }),
        ("safe -> normal at the first valid torque", p, vec![Ok(1.0), Miss, Miss, Miss, Ok(3.0)], Mode::Normal, Command::Torque(tau(3.0)), left),
        ("braked -> normal at the first valid torque", p, vec![Ok(1.0), Miss, Miss, Miss, Miss, Miss, Ok(3.0)], Mode::Normal, Command::Torque(tau(3.0)), left),
        ("a rejected torque does not leave safe", p, vec![Ok(1.0), Miss, Miss, Miss, Rej], Mode::Safe, Command::Damping, none),
        ("protective stop: safe, latched", p, vec![Ok(1.0), Fault(Latch::ProtectiveStop), Ok(2.0)], Mode::Safe, Command::Damping, entered(Cause::ProtectiveStop, 0)),
        ("protective stop: a valid torque never leaves it", p, vec![Ok(1.0), Fault(Latch::ProtectiveStop), Ok(2.0), Ok(2.0), Ok(2.0)], Mode::Braked, Command::Brakes, none),
        ("diverged: safe, brakes at the next tick", p, vec![Ok(1.0), Fault(Latch::Diverged), Ok(2.0)], Mode::Braked, Command::Brakes, entered(Cause::Diverged, 0)),
        ("a latch while safe: no second entry", p, vec![Ok(1.0), Miss, Miss, Miss, Fault(Latch::ProtectiveStop), Miss], Mode::Safe, Command::Damping, missed),
        ("emulator: starts braked, waits", emu, vec![Stale, Stale], Mode::Braked, Command::Brakes, none),
        ("emulator: braked -> normal at the first valid torque", emu, vec![Stale, Ok(1.0)], Mode::Normal, Command::Torque(tau(1.0)), left),
        ("emulator: K stale cycles: stopping", emu, vec![Ok(1.0), Stale, Stale, Stale], Mode::Safe, Command::Damping, entered(Cause::MissLimit, K)),
        ("emulator: a valid torque does not end stopj", emu, vec![Ok(1.0), Stale, Stale, Stale, Ok(2.0)], Mode::Safe, Command::Damping, none),
        ("emulator: at rest brakes from the tick after the entry", emu, vec![Ok(1.0), Stale, Stale, AtRest, AtRest], Mode::Braked, Command::Brakes, none),
        ("emulator: at rest at the entry tick is no brake", emu, vec![Ok(1.0), Stale, Stale, AtRest], Mode::Safe, Command::Damping, entered(Cause::MissLimit, K)),
        ("emulator: held -> torque at the next valid one", emu, vec![Ok(1.0), Stale, Stale, Stale, AtRest, Ok(2.0)], Mode::Normal, Command::Torque(tau(2.0)), left),
        ("emulator: protective stop while waiting: never starts", emu, vec![Fault(Latch::ProtectiveStop), Stale, Ok(1.0)], Mode::Braked, Command::Brakes, none),
    ];
    for (name, params, history, mode, cmd, tr) in table {
        let (s, got_tr, got_cmd) = run(params, &history);
        assert_eq!((s.mode(), got_cmd, got_tr), (mode, cmd, tr), "{name}");
    }
}

#[test]
fn counters() {
    let (s, _, _) = run(plant_params(), &[Ok(1.0), Miss, Rej, Stale, Ok(1.0), MissPeerDead, Miss, Fault(Latch::Diverged), Ok(1.0)]);
    assert_eq!(s.counters(), Counters { misses: 3, rejected_torques: 1, safe_stops: 2, detect_periods_max: 3 });
    assert!(s.is_latched() && s.is_safe());
}

/// The peer's liveness is asked only on a tick without an applicable torque outside the safe
/// state (where the plant pokes its watch thread).
#[test]
fn peer_asked_only_when_it_matters() {
    let mut s = Supervisor::new(plant_params());
    let mut asked = 0;
    s.supervise(0, Answer::Valid(tau(1.0)), || {
        asked += 1;
        false
    });
    assert_eq!(asked, 0);
    for k in 1..=4 {
        s.supervise(k, Answer::Missing { due: true }, || {
            asked += 1;
            false
        });
    }
    assert_eq!(asked, K as usize, "asked on the K ticks before the entry, not after");
}
