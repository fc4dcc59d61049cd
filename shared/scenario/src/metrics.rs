//! Tracking metrics of SPEC §4, accumulated sample by sample (no allocation after
//! construction, so the plant process can feed it from its loop), and their JSON form (§6).

use rbfst_controller::{JointVec, Kernels, Model, Workspace, NJ};
use rbfst_kernels::Tuned;
use serde::{Deserialize, Serialize};

/// Per-joint metrics (arrays of 6), SPEC §6 `joints`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointMetrics {
    /// Root-mean-square of e, rad.
    pub rmse: [f64; NJ],
    /// max |e|, rad.
    pub max_abs_error: [f64; NJ],
    /// |e| at the last sample, rad.
    pub final_abs_error: [f64; NJ],
    /// Mean |e| over the last 0.5 s, rad.
    pub ss_abs_error: [f64; NJ],
    /// Integral of t |e| dt, rad s^2.
    pub itae: [f64; NJ],
    /// Sum of t_k |e_k| without dt (the paper's Table 1 scale), rad s.
    pub itae_paper_scale: [f64; NJ],
    /// max |tau|, N m.
    pub peak_torque: [f64; NJ],
    /// Mean |tau_k - tau_(k-1)|, N m.
    pub chattering: [f64; NJ],
    /// max |s|, rad/s.
    pub max_abs_s: [f64; NJ],
}

/// The tracking part of a run's or simulation's JSON (SPEC §6).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackingReport {
    /// Controller name.
    pub controller: String,
    /// Per-joint metrics.
    pub joints: JointMetrics,
    /// max ||W||_F over the run.
    pub weight_norm_max: f64,
    /// ||W||_F at the end.
    pub weight_norm_final: f64,
    /// End-effector (tool0) position error at the end, m.
    pub ee_final_error_m: f64,
    /// max end-effector position error, m.
    pub ee_max_error_m: f64,
}

/// Streaming accumulator of the metrics. [`TrackingMetrics::push`] is real-time safe.
#[derive(Clone, Debug)]
pub struct TrackingMetrics {
    model: Model<f64>,
    ws: Workspace<f64>,
    dt: f64,
    ss_from_s: f64,
    n: u64,
    n_ss: u64,
    n_diff: u64,
    sum_e2: JointVec<f64>,
    max_e: JointVec<f64>,
    last_e: JointVec<f64>,
    sum_ss: JointVec<f64>,
    itae_sum: JointVec<f64>,
    peak: JointVec<f64>,
    sum_dtau: JointVec<f64>,
    prev_tau: Option<JointVec<f64>>,
    max_s: JointVec<f64>,
    w_max: f64,
    w_last: f64,
    ee_max: f64,
    /// The last sample's (q, q_d): its end-effector error is taken at [`TrackingMetrics::finish`].
    last_q: Option<(JointVec<f64>, JointVec<f64>)>,
    /// `reach_m[i]`: an upper bound on the distance from joint i's axis to tool0 in any
    /// configuration (the lengths of the translations after joint i and of the tool's), m.
    reach_m: [f64; NJ],
    /// Samples whose forward kinematics the bound made unnecessary ([`TrackingMetrics::push`]).
    ee_skipped: u64,
}

/// |p(q) - p(q_d)|, tool0 positions, m. Real-time safe.
fn ee_error(model: &Model<f64>, ws: &mut Workspace<f64>, q: &JointVec<f64>, q_des: &JointVec<f64>) -> f64 {
    let p = <Tuned as Kernels<f64>>::tool0_position(model, ws, q);
    let pd = <Tuned as Kernels<f64>>::tool0_position(model, ws, q_des);
    (p - pd).norm()
}

impl TrackingMetrics {
    /// For a run of `duration_s` sampled every `dt_s` on the UR10; the steady state is the
    /// last 0.5 s.
    pub fn new(duration_s: f64, dt_s: f64) -> Self {
        Self::for_model(Model::ur10(), duration_s, dt_s)
    }

    /// [`TrackingMetrics::new`] on another arm: `model` gives the end-effector error (tool0).
    pub fn for_model(model: Model<f64>, duration_s: f64, dt_s: f64) -> Self {
        let z = JointVec::zeros();
        let reach_m = core::array::from_fn(|i| model.joints[i + 1..].iter().map(|j| j.placement_translation.norm()).sum::<f64>() + model.tool0_translation.norm());
        TrackingMetrics {
            model,
            ws: Workspace::new(),
            dt: dt_s,
            ss_from_s: duration_s - 0.5 - 1e-9,
            n: 0,
            n_ss: 0,
            n_diff: 0,
            sum_e2: z,
            max_e: z,
            last_e: z,
            sum_ss: z,
            itae_sum: z,
            peak: z,
            sum_dtau: z,
            prev_tau: None,
            max_s: z,
            w_max: 0.0,
            w_last: 0.0,
            ee_max: 0.0,
            last_q: None,
            reach_m,
            ee_skipped: 0,
        }
    }

    /// One sample at time `t` (s): measured q, desired q_d, commanded torque, s, ||W||_F.
    /// Real-time safe.
    pub fn push(&mut self, t: f64, q: &JointVec<f64>, q_des: &JointVec<f64>, tau: &JointVec<f64>, s: &JointVec<f64>, weight_norm: f64) {
        let e = q - q_des;
        let ae = e.abs();
        self.n += 1;
        self.sum_e2 += e.component_mul(&e);
        self.max_e = self.max_e.sup(&ae);
        self.last_e = ae;
        if t >= self.ss_from_s {
            self.sum_ss += ae;
            self.n_ss += 1;
        }
        self.itae_sum += ae * t;
        self.peak = self.peak.sup(&tau.abs());
        if let Some(p) = self.prev_tau {
            self.sum_dtau += (tau - p).abs();
            self.n_diff += 1;
        }
        self.prev_tau = Some(*tau);
        self.max_s = self.max_s.sup(&s.abs());
        self.w_max = self.w_max.max(weight_norm);
        self.w_last = weight_norm;
        self.last_q = Some((*q, *q_des));
        // The end-effector error: tool0 moves by at most reach_m[i] |dq_i| when joint i turns
        // by dq_i alone (a rotation about its axis), so |p(q) - p(q_d)| <= sum_i reach_m[i]
        // |e_i| (one joint after the other, triangle inequality). When that bound, with room
        // for the rounding of both sides (1e-9 relative, 1e-12 m; the forward kinematics
        // rounds at 1e-15 m), is below the max so far, this sample cannot raise it: its two
        // forward kinematics are left out, and the max is the same to the bit. (After the
        // first transient nearly every sample: the errors are 1e-6 rad, the max 1e-4 m.)
        let bound: f64 = (0..NJ).map(|i| self.reach_m[i] * ae[i]).sum();
        if bound * (1.0 + 1e-9) + 1e-12 < self.ee_max {
            self.ee_skipped += 1;
        } else {
            let ee = ee_error(&self.model, &mut self.ws, q, q_des);
            self.ee_max = self.ee_max.max(ee);
        }
    }

    /// Samples whose end-effector error the bound in [`TrackingMetrics::push`] showed
    /// unnecessary for the max (their forward kinematics left out).
    pub fn ee_skipped(&self) -> u64 {
        self.ee_skipped
    }

    /// Number of samples pushed.
    pub fn samples(&self) -> u64 {
        self.n
    }

    /// The report. (The last sample's end-effector error is computed here: two forward
    /// kinematics.)
    pub fn finish(&self, controller: &str) -> TrackingReport {
        let ee_last = match self.last_q {
            Some((q, qd)) => ee_error(&self.model, &mut Workspace::new(), &q, &qd),
            None => 0.0,
        };
        let n = self.n.max(1) as f64;
        let a = |v: JointVec<f64>| -> [f64; NJ] { v.into() };
        TrackingReport {
            controller: controller.to_string(),
            joints: JointMetrics {
                rmse: a((self.sum_e2 / n).map(f64::sqrt)),
                max_abs_error: a(self.max_e),
                final_abs_error: a(self.last_e),
                ss_abs_error: a(self.sum_ss / self.n_ss.max(1) as f64),
                itae: a(self.itae_sum * self.dt),
                itae_paper_scale: a(self.itae_sum),
                peak_torque: a(self.peak),
                chattering: a(self.sum_dtau / self.n_diff.max(1) as f64),
                max_abs_s: a(self.max_s),
            },
            weight_norm_max: self.w_max,
            weight_norm_final: self.w_last,
            ee_final_error_m: ee_last,
            ee_max_error_m: self.ee_max,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rbfst_controller::{Quintic, Trajectory};

    fn lcg(x: &mut u64) -> f64 {
        *x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// The reach bound of `push` holds: |p(q) - p(q')| <= sum_i reach_m[i] |q_i - q'_i|, for
    /// differences from 1e-9 to several rad, in random configurations.
    #[test]
    fn the_reach_bound_bounds_the_end_effector_error() {
        let m = TrackingMetrics::new(10.0, 1e-3);
        let mut ws = Workspace::new();
        let mut x = 7u64;
        let mut tightest: f64 = 0.0;
        for k in 0..20_000 {
            let scale = 10f64.powi(-(k % 10));
            let q = JointVec::from_fn(|_, _| 6.0 * lcg(&mut x));
            let q2 = q + JointVec::from_fn(|_, _| scale * lcg(&mut x));
            let ee = ee_error(&m.model, &mut ws, &q, &q2);
            let bound: f64 = (0..NJ).map(|i| m.reach_m[i] * (q[i] - q2[i]).abs()).sum();
            assert!(ee <= bound, "state {k}: |dp| = {ee:e} > bound {bound:e}");
            tightest = tightest.max(ee / bound);
        }
        assert!(tightest > 0.3, "the bound is not vacuous: best ratio {tightest}");
    }

    /// Leaving out the forward kinematics where the bound shows they cannot raise the max
    /// changes no bit of the report: ee_max against the max of every sample's error, ee_final
    /// against the last sample's, on a run-like error history (a transient, then noise).
    #[test]
    fn the_pruned_end_effector_max_is_exact() {
        let traj = Quintic::<f64>::paper();
        let mut m = TrackingMetrics::new(10.0, 1e-3);
        let mut ws = Workspace::new();
        let (mut x, mut direct_max, mut last) = (3u64, 0.0f64, 0.0);
        let z = JointVec::zeros();
        for k in 0..=10_000u64 {
            let t = k as f64 * 1e-3;
            let qd = traj.sample(t).q;
            let amp = 2e-3 * (-t / 0.3).exp() + 1e-6;
            let q = qd + JointVec::from_fn(|_, _| amp * lcg(&mut x));
            m.push(t, &q, &qd, &z, &z, 0.0);
            last = ee_error(&m.model, &mut ws, &q, &qd);
            direct_max = direct_max.max(last);
        }
        let r = m.finish("x");
        assert_eq!(r.ee_max_error_m.to_bits(), direct_max.to_bits());
        assert_eq!(r.ee_final_error_m.to_bits(), last.to_bits());
        assert!(m.ee_skipped() > 9_000, "the bound left out {} of 10001 samples", m.ee_skipped());
    }
}
