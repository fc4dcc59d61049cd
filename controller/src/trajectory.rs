//! Desired trajectories (SPEC §3): quintic point-to-point and per-joint sinusoids.
//! A trajectory gives `(q_d, qd_d, qdd_d)` at a time; every `sample` is real-time safe.

use crate::{JointVec, Real, NJ};

/// Desired joint positions (rad), velocities (rad/s) and accelerations (rad/s^2) at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference<T: Real> {
    /// q_d, rad.
    pub q: JointVec<T>,
    /// dq_d/dt, rad/s.
    pub qd: JointVec<T>,
    /// d^2q_d/dt^2, rad/s^2.
    pub qdd: JointVec<T>,
}

impl<T: Real> Reference<T> {
    /// At rest at `q`.
    pub fn at_rest(q: JointVec<T>) -> Self {
        Reference { q, qd: JointVec::zeros(), qdd: JointVec::zeros() }
    }
}

/// Anything that gives a reference at a time (s). Implementations must be real-time safe.
pub trait Trajectory<T: Real> {
    /// The reference at time `t` (s). Real-time safe.
    fn sample(&self, t: T) -> Reference<T>;
    /// Duration of the motion, s.
    fn duration(&self) -> T;
}

/// The paper's start pose `q0 = [0, -pi/2, 0, -pi/2, 0, 0]` rad.
pub fn paper_q0<T: Real>() -> JointVec<T> {
    let h = T::of_f64(-core::f64::consts::FRAC_PI_2);
    JointVec::from([T::zero(), h, T::zero(), h, T::zero(), T::zero()])
}

/// The paper's goal pose `qf = [0.316, 0.672, 0.506, 0.672, 0, 1.255]` rad.
pub fn paper_qf<T: Real>() -> JointVec<T> {
    JointVec::from([0.316, 0.672, 0.506, 0.672, 0.0, 1.255].map(T::of_f64))
}

/// Fifth-order polynomial from `q0` to `qf` in `duration` s, with zero velocity and
/// acceleration at both ends; holds `qf` afterwards and `q0` before 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quintic<T: Real> {
    /// Start, rad.
    pub q0: JointVec<T>,
    /// Goal, rad.
    pub qf: JointVec<T>,
    /// Motion time T, s (> 0).
    pub duration: T,
}

impl<T: Real> Quintic<T> {
    /// The paper's point-to-point motion (section 4.1): q0 → qf in 10 s.
    pub fn paper() -> Self {
        Quintic { q0: paper_q0(), qf: paper_qf(), duration: T::of_f64(10.0) }
    }
}

impl<T: Real> Trajectory<T> for Quintic<T> {
    fn sample(&self, t: T) -> Reference<T> {
        let tt = self.duration;
        let tau = if t.finite() { (t / tt).max(T::zero()).min(T::one()) } else { T::zero() };
        let (t2, t3) = (tau * tau, tau * tau * tau);
        // s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5
        let s = t3 * (T::of_f64(10.0) - T::of_f64(15.0) * tau + T::of_f64(6.0) * t2);
        let ds = t2 * (T::of_f64(30.0) - T::of_f64(60.0) * tau + T::of_f64(30.0) * t2) / tt;
        let dds = tau * (T::of_f64(60.0) - T::of_f64(180.0) * tau + T::of_f64(120.0) * t2) / (tt * tt);
        let d = self.qf - self.q0;
        Reference { q: self.q0 + d * s, qd: d * ds, qdd: d * dds }
    }
    fn duration(&self) -> T {
        self.duration
    }
}

/// `q_d,i = q0_i + A_i (1 - cos(2 pi f_i t))` (Table 2's sinusoidal trajectory).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sinusoid<T: Real> {
    /// Offset (the start pose), rad.
    pub q0: JointVec<T>,
    /// Amplitudes A, rad.
    pub amplitude: JointVec<T>,
    /// Frequencies f, Hz.
    pub frequency_hz: JointVec<T>,
    /// Duration of the run, s.
    pub duration: T,
}

impl<T: Real> Sinusoid<T> {
    /// SPEC §3: A = [0.4, 0.3, 0.3, 0.5, 0.5, 0.6] rad, f = [0.10 .. 0.35] Hz, 10 s from q0.
    pub fn paper() -> Self {
        Sinusoid {
            q0: paper_q0(),
            amplitude: JointVec::from([0.4, 0.3, 0.3, 0.5, 0.5, 0.6].map(T::of_f64)),
            frequency_hz: JointVec::from([0.10, 0.15, 0.20, 0.25, 0.30, 0.35].map(T::of_f64)),
            duration: T::of_f64(10.0),
        }
    }
}

impl<T: Real> Trajectory<T> for Sinusoid<T> {
    fn sample(&self, t: T) -> Reference<T> {
        let t = if t.finite() { t } else { T::zero() };
        let mut r = Reference::at_rest(self.q0);
        for i in 0..NJ {
            let w = T::two_pi() * self.frequency_hz[i];
            let (s, c) = (w * t).sin_cos_();
            r.q[i] += self.amplitude[i] * (T::one() - c);
            r.qd[i] = self.amplitude[i] * w * s;
            r.qdd[i] = self.amplitude[i] * w * w * c;
        }
        r
    }
    fn duration(&self) -> T {
        self.duration
    }
}
