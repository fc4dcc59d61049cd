//! Eq. (8)'s Euler step with ||W||_F^2 by a recurrence instead of a sum over the weights:
//! after `W_k = W_{k-1} + a c^T` (a = Phi_{k-1}, c = gamma dt s_{k-1}),
//! `||W_k||^2 = ||W_{k-1}||^2 + 2 c . f_{k-1} + ||a||^2 ||c||^2`, f_{k-1} = W_{k-1}^T a.

use crate::FastReal;
use nalgebra::SVector;
use rbfst_controller::rbf::{project_weights_and_output, AdaptiveLaw, Weights};
use rbfst_controller::{JointVec, NJ};

/// The recurrence's state. It carries a bound `nsq_err` on its distance from the exact
/// ||W||_F^2, grown each step by `(N + 16) eps` times
/// `(2 (nsq + err) + |pred| + 2 sum_k |c_k f_k| + 2 ||a||^2 ||c||^2)` (the rounding of f, of
/// the stored update and of the recurrence, each below half of that). It is trusted only while
/// `(pred + err) (1 + (N + 16) eps) <= W_max^2 (1 - 8 eps)`, which keeps the computed ||W||_F at
/// or below W_max; otherwise the sweep computes ||W||_F^2 exactly, the projection acts on it
/// ([`ExactNorm`](rbfst_controller::rbf::ExactNorm)'s path) and the recurrence restarts from it.
#[derive(Clone, Copy, Debug, Default)]
pub struct RecurrentNorm<T> {
    /// `W^T Phi` of the last step (f_{k-1}).
    f_prev: [T; NJ],
    /// ||W||_F^2 by the recurrence.
    nsq: T,
    /// The bound on its rounding.
    nsq_err: T,
}

impl<T: FastReal, const N: usize> AdaptiveLaw<T, N> for RecurrentNorm<T> {
    fn reset(&mut self) {
        *self = RecurrentNorm { f_prev: [T::zero(); NJ], nsq: T::zero(), nsq_err: T::zero() };
    }

    #[inline]
    fn adapt(&mut self, w: &mut Weights<T, N>, phi_prev: &SVector<T, N>, phi_prev_sq: T, s_prev: &JointVec<T>, g: T, w_max: T, phi: &SVector<T, N>) -> (JointVec<T>, T, bool) {
        let eps = T::default_epsilon();
        let coef = T::of_f64(N as f64 + 16.0) * eps;
        let limit = w_max * w_max * (T::one() - T::of_f64(8.0) * eps);
        let (mut cf, mut cf_abs, mut cc) = (T::zero(), T::zero(), T::zero());
        for k in 0..NJ {
            let ck = g * s_prev[k];
            let p = ck * self.f_prev[k];
            cf += p;
            cf_abs += p.abs();
            cc += ck * ck;
        }
        let ac = phi_prev_sq * cc;
        let pred = (self.nsq + (cf + cf)) + ac;
        let hi = self.nsq + self.nsq_err;
        let err = self.nsq_err + coef * (((hi + hi) + pred.abs()) + ((cf_abs + cf_abs) + (ac + ac)));
        let (f, norm, projected) = if (pred + err) * (T::one() + coef) <= limit {
            // Inside the ball with margin: no projection, one sweep for the step and W^T Phi.
            self.nsq = pred;
            self.nsq_err = err;
            let (pp, ph): (&[T; N], &[T; N]) = (&phi_prev.data.0[0], &phi.data.0[0]);
            let c: [T; NJ] = core::array::from_fn(|k| g * s_prev[k]);
            (JointVec::from(T::adapt_rows_and_output(w.rows_mut(), pp, ph, &c)), T::sqrt_fast(pred), false)
        } else {
            let (f, nsq) = w.adapt_and_output(phi_prev, s_prev, g, phi);
            let (projected, norm, nsq, out) = project_weights_and_output(w, nsq, w_max, phi);
            self.nsq = nsq;
            self.nsq_err = coef * nsq;
            (out.unwrap_or(f), norm, projected)
        };
        self.f_prev = f.into();
        (f, norm, projected)
    }

    #[inline]
    fn hold(&mut self, w: &Weights<T, N>, phi: &SVector<T, N>) -> JointVec<T> {
        let f = w.output(phi);
        self.f_prev = f.into();
        f
    }
}
