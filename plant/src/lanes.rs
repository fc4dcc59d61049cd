//! Four plants of one arm stepped together ([`PlantLanes`]), for studies that run many closed
//! loops: each Runge-Kutta stage's four ABAs in one lane kernel (`rbfst_kernels::lanes`),
//! the rest per plant as [`Plant::step`] does it, so each state is that plant's alone, to the bit.

use crate::{combine, shifted_sin_cos, Plant, SinCos, StepReport, Tableau, RK3, RK4};
use rbfst_controller::aba::{AbaModel, AbaWorkspace};
use rbfst_controller::{JointVec, Kernels};
use rbfst_kernels::lanes::{aba_sin_cos_x4, gather_joints, gather_sin_cos, lane, lanes_model, F64x4};
use rbfst_kernels::Tuned;
use rbfst_scenario::plant_config::Integrator;

/// Four plants and their ABA model on lanes. Built once per group ([`PlantLanes::new`]).
#[derive(Debug)]
pub struct PlantLanes {
    plants: [Plant<Tuned>; 4],
    aba: AbaModel<F64x4>,
    ws: AbaWorkspace<F64x4>,
}

impl PlantLanes {
    /// The four plants as one group, if they can step together: one chain (the same joint
    /// kinds and zero translations, `rbfst_kernels::lanes::lanes_model`) and the same
    /// integrator and substeps; `None` otherwise. Not real-time relevant.
    pub fn new(plants: [Plant<Tuned>; 4]) -> Option<Self> {
        let same_scheme = plants.iter().all(|p| p.cfg.integrator == plants[0].cfg.integrator && p.cfg.substeps == plants[0].cfg.substeps);
        match lanes_model([&plants[0].aba, &plants[1].aba, &plants[2].aba, &plants[3].aba]) {
            Some(aba) if same_scheme => Some(PlantLanes { plants, aba, ws: AbaWorkspace::new() }),
            _ => None,
        }
    }

    /// Plant `l`.
    pub fn plant(&self, l: usize) -> &Plant<Tuned> {
        &self.plants[l]
    }

    /// [`Plant::step`] of each plant `l` with `tau_cmd[l]`, from `t0` over `dt` (s): the same
    /// states and reports, to the bit. Real-time safe.
    pub fn step(&mut self, tau_cmd: &[JointVec<f64>; 4], t0: f64, dt: f64) -> [StepReport; 4] {
        let substeps = self.plants[0].cfg.substeps.max(1);
        match self.plants[0].cfg.integrator {
            Integrator::Rk3 => self.step_tableau(&RK3, tau_cmd, t0, dt, substeps),
            Integrator::Rk4 => self.step_tableau(&RK4, tau_cmd, t0, dt, substeps),
        }
    }

    /// [`Plant::step_tableau`] in four lanes: a lane whose stage diverges is computed on and
    /// then refused, as the plant alone refuses it at that stage (its state kept).
    fn step_tableau<const S: usize>(&mut self, tab: &Tableau<S>, tau_cmd: &[JointVec<f64>; 4], t0: f64, dt: f64, substeps: u32) -> [StepReport; 4] {
        let sat: [_; 4] = core::array::from_fn(|l| self.plants[l].saturate(&tau_cmd[l]));
        let applied = sat.map(|s| s.0);
        let h = dt / substeps as f64;
        let (mut q, mut qd) = (self.plants.each_ref().map(|p| p.q), self.plants.each_ref().map(|p| p.qd));
        let mut diverged = [false; 4];
        for k in 0..substeps {
            let t = t0 + k as f64 * h;
            let sc = q.map(|q| <Tuned as Kernels<f64>>::joint_sin_cos(&q));
            let mut kq = [[JointVec::zeros(); S]; 4];
            let mut kqd = [[JointVec::zeros(); S]; 4];
            let a0 = self.accelerations(t, &sc, &qd, &applied, &mut diverged);
            for l in 0..4 {
                (kq[l][0], kqd[l][0]) = (qd[l], a0[l]);
            }
            for i in 1..S {
                let m = h / tab.a_div[i];
                let qi: [_; 4] = core::array::from_fn(|l| q[l] + combine(&tab.a[i][..i], &kq[l][..i]) * m);
                let qdi: [_; 4] = core::array::from_fn(|l| qd[l] + combine(&tab.a[i][..i], &kqd[l][..i]) * m);
                let sci: [_; 4] = core::array::from_fn(|l| shifted_sin_cos(&sc[l], &q[l], &qi[l]));
                let ai = self.accelerations(t + h / tab.c_div[i], &sci, &qdi, &applied, &mut diverged);
                for l in 0..4 {
                    (kq[l][i], kqd[l][i]) = (qdi[l], ai[l]);
                }
            }
            for l in 0..4 {
                q[l] += combine(&tab.b, &kq[l]) * (h / tab.b_div);
                qd[l] += combine(&tab.b, &kqd[l]) * (h / tab.b_div);
            }
        }
        core::array::from_fn(|l| {
            let (applied, saturated) = sat[l];
            let p = &mut self.plants[l];
            if diverged[l] {
                p.diverged(applied, saturated)
            } else {
                p.accept(q[l], qd[l], applied, saturated)
            }
        })
    }

    /// [`Plant::acceleration_sc`] of each lane in one lane ABA; a lane whose result is not
    /// finite is marked in `diverged`.
    #[inline(always)]
    fn accelerations(&mut self, t: f64, sc: &[SinCos; 4], qd: &[JointVec<f64>; 4], applied: &[JointVec<f64>; 4], diverged: &mut [bool; 4]) -> [JointVec<f64>; 4] {
        let rhs: [_; 4] = core::array::from_fn(|l| self.plants[l].rhs(t, &qd[l], &applied[l]));
        let qdd = aba_sin_cos_x4(&self.aba, &mut self.ws, &gather_sin_cos(sc), &gather_joints(qd.each_ref()), &gather_joints(rhs.each_ref()));
        core::array::from_fn(|l| {
            let a = lane(&qdd, l);
            diverged[l] |= !a.iter().all(|x| x.is_finite());
            a
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PlantConfig;
    use rbfst_scenario::draw::Draw;

    /// Four plants of four draws stepped together give each plant's states alone, bit for
    /// bit, over 2 s of random torques (RK3 and RK4 with substeps), a lane that diverges
    /// included.
    #[test]
    fn lanes_step_each_plant_as_it_steps_alone() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for (integrator, substeps) in [(Integrator::Rk3, 1), (Integrator::Rk4, 4)] {
            let cfgs: [PlantConfig; 4] = core::array::from_fn(|l| {
                let mut c = Draw::sample(3, l as u64).plant_config(&PlantConfig::default()).with_integrator(integrator);
                c.substeps = substeps;
                c
            });
            let q0 = JointVec::from([0.1, -1.5, 1.2, -0.4, 0.3, 0.0]);
            let mut alone = cfgs.clone().map(|c| Plant::<Tuned>::with_kernels(c, q0));
            let mut lanes = PlantLanes::new(cfgs.map(|c| Plant::<Tuned>::with_kernels(c, q0))).expect("one arm");
            for k in 0..2000 {
                let mut tau: [JointVec<f64>; 4] = core::array::from_fn(|_| JointVec::from_fn(|i, _| 200.0 * uniform() * [1.0, 1.0, 0.5, 0.1, 0.1, 0.1][i]));
                if k == 700 {
                    // Lane 2 is sent far away: its stages overflow and it must be refused alone.
                    lanes.plants[2].qd[1] = 1e300;
                    alone[2].qd[1] = 1e300;
                    tau[2][1] = f64::NAN;
                }
                let t = k as f64 * 1e-3;
                let got = lanes.step(&tau, t, 1e-3);
                for l in 0..4 {
                    let want = alone[l].step(&tau[l], t, 1e-3);
                    assert_eq!(got[l], want, "{integrator:?} step {k} lane {l}");
                    let bits = |p: &Plant<Tuned>| (p.q.map(f64::to_bits), p.qd.map(f64::to_bits));
                    assert_eq!(bits(lanes.plant(l)), bits(&alone[l]), "{integrator:?} step {k} lane {l}");
                }
            }
        }
    }

    #[test]
    fn lanes_refuse_plants_that_do_not_step_alike() {
        let q0 = JointVec::zeros();
        let p = || Plant::<Tuned>::with_kernels(PlantConfig::default(), q0);
        let rk4 = Plant::<Tuned>::with_kernels(PlantConfig::default().with_integrator(Integrator::Rk4), q0);
        assert!(PlantLanes::new([p(), p(), p(), p()]).is_some());
        assert!(PlantLanes::new([p(), rk4, p(), p()]).is_none());
    }
}
