//! The "true" arm (the UR10 by default) that the controller does not know exactly (SPEC §1): the nominal model
//! with perturbed masses, centres of mass and inertias, the paper's joint friction (typo
//! fixed), a sinusoidal disturbance, torque saturation, and a Runge-Kutta integrator
//! (RK3, one step per ms, by default; RK4 with 4 substeps per ms as the reference;
//! docs/integration.md).
//!
//! Equation (1) of the paper: `M(q) qdd + C(q, qd) qd + G(q) + tau_f(qd) = tau + tau_d`,
//! solved for `qdd` by the articulated-body algorithm ([`rbfst_controller::aba`]).
// User input reaches these paths: no unwrap outside tests (issue 23); an invariant the code
// itself keeps says so with `expect`.
#![cfg_attr(not(test), deny(clippy::unwrap_used))]

use rbfst_controller::aba::{AbaModel, AbaWorkspace};
use rbfst_controller::{JointVec, Kernels, Model, ReferenceKernels, Vec3, NJ};
pub use rbfst_scenario::plant_config::{Friction, Integrator, Perturbation, PlantConfig};

pub mod fastmath;

/// The friction torque of the paper's model at joint velocity `qd` (rad/s), N m:
/// `c1 + c2 qd + c3 / (1 + exp(-c4 (qd + c5)))` per joint, the `exp` inlined ([`fastmath::exp`]).
pub fn friction_torque(f: &Friction, qd: &JointVec<f64>) -> JointVec<f64> {
    JointVec::from_fn(|i, _| {
        let [c1, c2, c3, c4, c5] = f.coefficients[i];
        c1 + c2 * qd[i] + c3 / (1.0 + fastmath::exp(-c4 * (qd[i] + c5)))
    })
}

/// The nominal model with a perturbation applied (armature unchanged).
pub fn perturbed_model(nominal: &Model<f64>, p: &Perturbation) -> Model<f64> {
    let mut m = *nominal;
    for (i, j) in m.joints.iter_mut().enumerate() {
        j.mass *= p.mass_scale[i];
        j.com += Vec3::from(p.com_shift_m[i]);
        j.inertia *= p.inertia_scale[i];
    }
    m
}

/// What one plant step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Torque actually applied after saturation, N m.
    pub applied_nm: JointVec<f64>,
    /// Which joints were saturated.
    pub saturated: [bool; NJ],
    /// The state became non-finite or M singular (the integration was refused and the state kept).
    pub diverged: bool,
}

/// The true UR10 with its state. Model + workspace + state, stepped by [`Plant::step`]. `K`
/// is the seam to a fast layer for the ABA and the joints' `sincos` (the same bits either way).
#[derive(Clone, Debug)]
pub struct Plant<K: Kernels<f64> = ReferenceKernels> {
    model: Model<f64>,
    aba: AbaModel<f64>,
    ws: AbaWorkspace<f64>,
    cfg: PlantConfig,
    /// Joint positions, rad.
    pub q: JointVec<f64>,
    /// Joint velocities, rad/s.
    pub qd: JointVec<f64>,
    kernels: core::marker::PhantomData<K>,
}

impl Plant {
    /// A plant at rest at `q0` (rad), on the reference kernels.
    pub fn new(cfg: PlantConfig, q0: JointVec<f64>) -> Self {
        Self::with_kernels(cfg, q0)
    }
}

impl<K: Kernels<f64>> Plant<K> {
    /// A plant at rest at `q0` (rad), on the kernels `K`: `cfg.arm` (armature `cfg.armature_kgm2`)
    /// perturbed by `cfg.perturbation` (SPEC §1).
    pub fn with_kernels(cfg: PlantConfig, q0: JointVec<f64>) -> Self {
        let nominal = Model::from_data(&cfg.arm, cfg.armature_kgm2);
        let model = perturbed_model(&nominal, &cfg.perturbation);
        Plant { aba: AbaModel::new(&model), model, ws: AbaWorkspace::new(), cfg, q: q0, qd: JointVec::zeros(), kernels: core::marker::PhantomData }
    }

    /// The plant's (perturbed) model.
    pub fn model(&self) -> &Model<f64> {
        &self.model
    }

    /// The plant's configuration.
    pub fn config(&self) -> &PlantConfig {
        &self.cfg
    }

    /// Disturbance torque at simulated time `t` (s), N m. The sine is libm's kernel inlined
    /// ([`fastmath::sin_cos`], within 1 ulp of libm).
    pub fn disturbance(&self, t: f64) -> JointVec<f64> {
        let a = self.cfg.disturbance_amplitude_nm * fastmath::sin_cos(2.0 * core::f64::consts::PI * self.cfg.disturbance_frequency_hz * t).0;
        JointVec::repeat(a)
    }

    /// Saturates a commanded torque to the limits; non-finite entries become 0.
    pub fn saturate(&self, tau: &JointVec<f64>) -> (JointVec<f64>, [bool; NJ]) {
        let mut sat = [false; NJ];
        let out = JointVec::from_fn(|i, _| {
            let l = self.cfg.torque_limits_nm[i];
            let x = if tau[i].is_finite() { tau[i] } else { 0.0 };
            if x > l || x < -l {
                sat[i] = true;
            }
            x.clamp(-l, l)
        });
        (out, sat)
    }

    /// Joint accelerations of eq. (1) at (t, q, qd) under the applied torque, rad/s^2, by
    /// the articulated-body algorithm; `None` when the result is not finite. Real-time safe.
    pub fn acceleration(&mut self, t: f64, q: &JointVec<f64>, qd: &JointVec<f64>, applied: &JointVec<f64>) -> Option<JointVec<f64>> {
        self.acceleration_sc(t, &K::joint_sin_cos(q), qd, applied)
    }

    /// [`Plant::acceleration`] at the configuration whose joint angles have the sines and
    /// cosines `sc` (`(sin q_i, cos q_i)`).
    #[inline]
    fn acceleration_sc(&mut self, t: f64, sc: &SinCos, qd: &JointVec<f64>, applied: &JointVec<f64>) -> Option<JointVec<f64>> {
        let rhs = self.rhs(t, qd, applied);
        let qdd = K::aba_sin_cos(&self.aba, &mut self.ws, sc, qd, &rhs);
        qdd.iter().all(|x| x.is_finite()).then_some(qdd)
    }

    /// The torque eq. (1)'s `qdd` answers to at (t, qd): applied + disturbance - friction, N m.
    #[inline(always)]
    fn rhs(&self, t: f64, qd: &JointVec<f64>, applied: &JointVec<f64>) -> JointVec<f64> {
        applied + self.disturbance(t) - friction_torque(&self.cfg.friction, qd)
    }

    /// The safe state's torque: zero command plus joint damping `-D qd`, N m.
    pub fn safe_torque(&self) -> JointVec<f64> {
        JointVec::from_fn(|i, _| -self.cfg.safe_damping_nms[i] * self.qd[i])
    }

    /// Advances the state from `t0` over `dt` (s) with the commanded torque held constant
    /// (zero-order hold), by `substeps` steps of the configured integrator. The state
    /// depends on (state, torque, t0, dt) alone: no history is carried between calls.
    /// Real-time safe.
    pub fn step(&mut self, tau_cmd: &JointVec<f64>, t0: f64, dt: f64) -> StepReport {
        self.step_with(tau_cmd, t0, dt, self.cfg.substeps.max(1))
    }

    /// [`Plant::step`] with an explicit number of substeps (convergence tests).
    pub fn step_with(&mut self, tau_cmd: &JointVec<f64>, t0: f64, dt: f64, substeps: u32) -> StepReport {
        let substeps = substeps.max(1);
        match self.cfg.integrator {
            Integrator::Rk3 => self.step_rk3(tau_cmd, t0, dt, substeps),
            Integrator::Rk4 => self.step_rk4(tau_cmd, t0, dt, substeps),
        }
    }

    /// `substeps` steps of Kutta's third-order method ([`RK3`]).
    fn step_rk3(&mut self, tau_cmd: &JointVec<f64>, t0: f64, dt: f64, substeps: u32) -> StepReport {
        self.step_tableau(&RK3, tau_cmd, t0, dt, substeps)
    }

    /// `substeps` classical RK4 steps ([`RK4`]).
    fn step_rk4(&mut self, tau_cmd: &JointVec<f64>, t0: f64, dt: f64, substeps: u32) -> StepReport {
        self.step_tableau(&RK4, tau_cmd, t0, dt, substeps)
    }

    /// `substeps` steps of the explicit Runge-Kutta method `tab` on `y = (q, qd)`,
    /// `y' = (qd, qdd(t, q, qd))`: stage i at `t + h / c_div_i`, `y_i = y + h / a_div_i
    /// sum_j a_ij k_j`, then `y+ = y + h / b_div sum_j b_j k_j`. Real-time safe.
    #[inline(always)]
    fn step_tableau<const S: usize>(&mut self, tab: &Tableau<S>, tau_cmd: &JointVec<f64>, t0: f64, dt: f64, substeps: u32) -> StepReport {
        let (applied, saturated) = self.saturate(tau_cmd);
        let h = dt / substeps as f64;
        let (mut q, mut qd) = (self.q, self.qd);
        for k in 0..substeps {
            let t = t0 + k as f64 * h;
            let sc = K::joint_sin_cos(&q);
            // The stage derivatives: of q (the stage velocities) and of qd (the accelerations).
            let mut kq = [JointVec::zeros(); S];
            let mut kqd = [JointVec::zeros(); S];
            kq[0] = qd;
            let Some(a0) = self.acceleration_sc(t, &sc, &qd, &applied) else { return self.diverged(applied, saturated) };
            kqd[0] = a0;
            for i in 1..S {
                let m = h / tab.a_div[i];
                let (qi, qdi) = (q + combine(&tab.a[i][..i], &kq[..i]) * m, qd + combine(&tab.a[i][..i], &kqd[..i]) * m);
                let Some(ai) = self.acceleration_sc(t + h / tab.c_div[i], &shifted_sin_cos(&sc, &q, &qi), &qdi, &applied) else { return self.diverged(applied, saturated) };
                (kq[i], kqd[i]) = (qdi, ai);
            }
            q += combine(&tab.b, &kq) * (h / tab.b_div);
            qd += combine(&tab.b, &kqd) * (h / tab.b_div);
        }
        self.accept(q, qd, applied, saturated)
    }

    /// Takes the new state if it is finite; otherwise keeps the old one and reports divergence.
    fn accept(&mut self, q: JointVec<f64>, qd: JointVec<f64>, applied: JointVec<f64>, saturated: [bool; NJ]) -> StepReport {
        if q.iter().chain(qd.iter()).all(|x| x.is_finite()) {
            self.q = q;
            self.qd = qd;
            StepReport { applied_nm: applied, saturated, diverged: false }
        } else {
            self.diverged(applied, saturated)
        }
    }

    fn diverged(&self, applied: JointVec<f64>, saturated: [bool; NJ]) -> StepReport {
        StepReport { applied_nm: applied, saturated, diverged: true }
    }
}

/// An explicit Runge-Kutta method's Butcher tableau, each row as small integer numerators over
/// one divisor (`a_ij = a[i][j] / a_div[i]`, `c_i = 1 / c_div[i]`, `b_j = b[j] / b_div`), so
/// that a step does the textbook formulas' operations, rounding included.
struct Tableau<const S: usize> {
    a: [[f64; S]; S],
    a_div: [f64; S],
    c_div: [f64; S],
    b: [f64; S],
    b_div: f64,
}

/// Kutta's third-order method (Kutta 1901; Hairer, Norsett & Wanner, *Solving ODEs I*,
/// Table II.1.1): `k1 = f(t, y)`, `k2 = f(t + h/2, y + h/2 k1)`, `k3 = f(t + h, y - h k1 +
/// 2h k2)`, `y+ = y + h/6 (k1 + 4 k2 + k3)`.
const RK3: Tableau<3> = Tableau { a: [[0.0; 3], [1.0, 0.0, 0.0], [-1.0, 2.0, 0.0]], a_div: [1.0, 2.0, 1.0], c_div: [1.0, 2.0, 1.0], b: [1.0, 4.0, 1.0], b_div: 6.0 };

/// The classical RK4: `k2 = f(t + h/2, y + h/2 k1)`, `k3 = f(t + h/2, y + h/2 k2)`,
/// `k4 = f(t + h, y + h k3)`, `y+ = y + h/6 (k1 + 2 k2 + 2 k3 + k4)`.
const RK4: Tableau<4> =
    Tableau { a: [[0.0; 4], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]], a_div: [1.0, 2.0, 2.0, 1.0], c_div: [1.0, 2.0, 2.0, 1.0], b: [1.0, 2.0, 2.0, 1.0], b_div: 6.0 };

/// `sum_j coeffs_j ks_j` over the non-zero coefficients, left to right (a unit coefficient
/// multiplies by nothing): the same sums, in the same order, as the formulas written out.
#[inline(always)]
fn combine(coeffs: &[f64], ks: &[JointVec<f64>]) -> JointVec<f64> {
    let term = |c: f64, k: &JointVec<f64>| if c == 1.0 { *k } else { *k * c };
    let mut terms = coeffs.iter().zip(ks).filter(|(c, _)| **c != 0.0);
    let Some((c0, k0)) = terms.next() else { return JointVec::zeros() };
    terms.fold(term(*c0, k0), |acc, (c, k)| acc + term(*c, k))
}

/// `(sin q_i, cos q_i)` of every joint.
type SinCos = [(f64, f64); NJ];

/// `(sin, cos)` of the stage angles `q_new` from those of the step's start `q` (`sc`), by the
/// angle-addition formulas with `d = q_new - q`: the Runge-Kutta stages move each joint by
/// `|d| <= h |qd|` (1e-3 rad at 1 rad/s), so `sin d`, `cos d - 1` are short Taylor series
/// (truncation below 1e-19 for `|d| <= 1/32`; a larger `d` takes libm). Absolute error a few
/// 1e-17, the order of the rounding of `sin(theta0 + q)` that the joint rotation composes
/// anyway (`dynamics::compose`); 12 of a step's 18 libm `sincos` calls saved.
#[inline]
fn shifted_sin_cos(sc: &SinCos, q: &JointVec<f64>, q_new: &JointVec<f64>) -> SinCos {
    core::array::from_fn(|i| {
        let d = q_new[i] - q[i];
        if d.is_nan() || d.abs() > 1.0 / 32.0 {
            return rbfst_controller::Real::sin_cos_(q_new[i]);
        }
        let (s, c) = sc[i];
        let d2 = d * d;
        // sin d = d (1 - d^2/3! + d^4/5! - d^6/7!), cos d - 1 = -d^2/2! + d^4/4! - d^6/6! + d^8/8!.
        let sd = d + d * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0)));
        let cdm1 = d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0))));
        (s + (s * cdm1 + c * sd), c + (c * cdm1 - s * sd))
    })
}

pub mod lanes;
pub mod limits;
pub mod summary;
pub mod supervisor;

#[cfg(test)]
mod tests {
    use super::*;
    use rbfst_controller::aba;

    /// The tableau steps are the formulas written out, to the bit: RK3 and RK4 from random
    /// states and torques, against the stages spelled out as the docs give them.
    #[test]
    fn tableau_steps_are_the_written_out_formulas_bit_for_bit() {
        fn written_out(p: &mut Plant, tau: &JointVec<f64>, t: f64, h: f64, rk4: bool) -> (JointVec<f64>, JointVec<f64>) {
            let (applied, _) = p.saturate(tau);
            let (q, qd) = (p.q, p.qd);
            let sc = ReferenceKernels::joint_sin_cos(&q);
            let k1a = p.acceleration_sc(t, &sc, &qd, &applied).unwrap();
            let (q2, qd2) = (q + qd * (h / 2.0), qd + k1a * (h / 2.0));
            let k2a = p.acceleration_sc(t + h / 2.0, &shifted_sin_cos(&sc, &q, &q2), &qd2, &applied).unwrap();
            if !rk4 {
                let (q3, qd3) = (q + (qd2 * 2.0 - qd) * h, qd + (k2a * 2.0 - k1a) * h);
                let k3a = p.acceleration_sc(t + h, &shifted_sin_cos(&sc, &q, &q3), &qd3, &applied).unwrap();
                return (q + (qd + qd2 * 4.0 + qd3) * (h / 6.0), qd + (k1a + k2a * 4.0 + k3a) * (h / 6.0));
            }
            let (q3, qd3) = (q + qd2 * (h / 2.0), qd + k2a * (h / 2.0));
            let k3a = p.acceleration_sc(t + h / 2.0, &shifted_sin_cos(&sc, &q, &q3), &qd3, &applied).unwrap();
            let (q4, qd4) = (q + qd3 * h, qd + k3a * h);
            let k4a = p.acceleration_sc(t + h, &shifted_sin_cos(&sc, &q, &q4), &qd4, &applied).unwrap();
            (q + (qd + qd2 * 2.0 + qd3 * 2.0 + qd4) * (h / 6.0), qd + (k1a + k2a * 2.0 + k3a * 2.0 + k4a) * (h / 6.0))
        }
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for (integrator, rk4) in [(Integrator::Rk3, false), (Integrator::Rk4, true)] {
            for _ in 0..200 {
                let q0 = JointVec::from_fn(|_, _| 6.0 * uniform());
                let mut p = Plant::new(PlantConfig::default().with_integrator(integrator), q0);
                p.qd = JointVec::from_fn(|_, _| 4.0 * uniform());
                let tau = JointVec::from_fn(|i, _| 100.0 * uniform() * [1.0, 1.0, 0.5, 0.1, 0.1, 0.1][i]);
                let t = 10.0 * (uniform() + 0.5);
                let want = written_out(&mut p, &tau, t, 1e-3, rk4);
                let r = p.step_with(&tau, t, 1e-3, 1);
                assert!(!r.diverged);
                for i in 0..NJ {
                    assert_eq!((p.q[i].to_bits(), p.qd[i].to_bits()), (want.0[i].to_bits(), want.1[i].to_bits()), "{integrator:?} joint {i}");
                }
            }
        }
    }

    /// The stage rotations by angle addition agree with libm's sincos of the stage angle to
    /// 2e-16 (absolute), over the joint range and every shift up to the fallback bound, and a
    /// larger shift takes libm itself.
    #[test]
    fn shifted_sin_cos_matches_libm() {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut worst: f64 = 0.0;
        for _ in 0..20_000 {
            let q = JointVec::from_fn(|_, _| -7.0 + 14.0 * uniform());
            let q_new = q + JointVec::from_fn(|i, _| (2.0 * uniform() - 1.0) / 32.0 * [1.0, 1e-1, 1e-2, 1e-3, 1e-5, 1e-9][i]);
            let got = shifted_sin_cos(&aba::joint_sin_cos(&q), &q, &q_new);
            for i in 0..NJ {
                let (s, c) = rbfst_controller::Real::sin_cos_(q_new[i]); // libm::sincos
                worst = worst.max((got[i].0 - s).abs()).max((got[i].1 - c).abs());
            }
        }
        assert!(worst <= 2e-16, "worst absolute error {worst:e}");
        let q = JointVec::repeat(0.3);
        let q_new = q + JointVec::repeat(0.04);
        assert_eq!(shifted_sin_cos(&aba::joint_sin_cos(&q), &q, &q_new), aba::joint_sin_cos(&q_new));
    }
}
