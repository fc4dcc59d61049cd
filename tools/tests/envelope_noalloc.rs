//! The bridge's envelope is real-time safe: a counting global allocator sees no allocation in
//! thousands of cycles of guards, FK, ramp in, tracking, trip and ramp out, with a negative
//! control proving the counter catches one.

use rbfst_test_support::alloc::{measure, CountingAlloc};
use rbfst_tools::envelope::{check_guards, parse_joint_speeds, tool0_in_base, Command, Envelope, Limits, Settings, StopReason, WorkspaceBox};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

#[test]
fn the_envelope_cycle_does_not_allocate() {
    let boxed = Some(WorkspaceBox { min: [-2.0, -2.0, -1.0], max: [2.0, 2.0, 2.0] });
    let s = Settings::new(0.3, 200.0, parse_joint_speeds(None, &rbfst_tools::envelope::JOINT_SPEED_LIMITS_RAD_S).unwrap(), boxed).unwrap();
    let lim = Limits::new(&s, 0.002);
    let model = rbfst_controller::Model::ur10();
    let mut ws = rbfst_controller::Workspace::new();
    let mut env = Envelope::new();
    let q0 = [0.0, -std::f64::consts::FRAC_PI_2, 0.0, -std::f64::consts::FRAC_PI_2, 0.0, 0.0];
    let ((writes, stopped), n) = measure(|| {
        let (mut writes, mut stopped) = (0u32, false);
        for k in 0..3000u32 {
            let x = k as f64 * 1e-3;
            let q = q0.map(|v| v + 0.1 * x.sin());
            let qd = [0.1 * x.cos(); 6];
            let p = tool0_in_base(&model, &mut ws, &q);
            if check_guards(&lim, &qd, Some(p)).is_some() || k == 2000 {
                env.trip(StopReason::Signal);
            }
            let tau = [200.0 * x.sin(), -50.0, 20.0 * x.cos(), 5.0, -5.0, 1.0];
            match env.step(&lim, if k % 7 == 3 { None } else { Some(&tau) }) {
                Command::Write(_) => writes += 1,
                Command::Stopped => stopped = true,
                Command::Skip => {}
            }
        }
        (writes, stopped)
    });
    assert!(stopped && writes > 1500, "the cycle ran through every phase: {writes} writes");
    assert_eq!(n, 0, "{n} allocations in the envelope's cycle");
    // Negative control: the counter sees an allocation.
    let (v, n) = measure(|| vec![1u8; 16]);
    assert_eq!(v.len(), 16);
    assert!(n >= 1);
}
