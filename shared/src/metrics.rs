//! Tracking metrics of SPEC §4, accumulated sample by sample (no allocation after
//! construction, so the plant process can feed it from its loop), and their JSON form (§6).

use rbfst_controller::{dynamics, JointVec, Model, Workspace, NJ};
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
    ee_last: f64,
}

impl TrackingMetrics {
    /// For a run of `duration_s` sampled every `dt_s`; the steady state is the last 0.5 s.
    pub fn new(duration_s: f64, dt_s: f64) -> Self {
        let z = JointVec::zeros();
        TrackingMetrics {
            model: Model::ur10(),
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
            ee_last: 0.0,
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
        let p = dynamics::tool0_position(&self.model, &mut self.ws, q);
        let pd = dynamics::tool0_position(&self.model, &mut self.ws, q_des);
        let ee = (p - pd).norm();
        self.ee_max = self.ee_max.max(ee);
        self.ee_last = ee;
    }

    /// Number of samples pushed.
    pub fn samples(&self) -> u64 {
        self.n
    }

    /// The report.
    pub fn finish(&self, controller: &str) -> TrackingReport {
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
            ee_final_error_m: self.ee_last,
            ee_max_error_m: self.ee_max,
        }
    }
}
