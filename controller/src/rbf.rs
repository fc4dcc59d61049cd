//! The RBF network of eq. (3), `Phi_j(x) = exp(-||x - c_j||^2 / (2 b^2))` over x = [q, qd]
//! (12 inputs), the weights W (N x 6, stored node-major), the adaptive law and the projection
//! of eq. (8). Const-generic in the number of nodes N; everything on the stack or in place.

use crate::{JointVec, Real, NJ};
use nalgebra::SVector;

/// Inputs of the network: x = [q, qd].
pub const RBF_INPUTS: usize = 2 * NJ;

/// Centres and width of the Gaussian basis (computed offline on the std side, k-means).
#[derive(Clone, Debug, PartialEq)]
pub struct RbfNetwork<T: Real, const N: usize> {
    centres: [[T; RBF_INPUTS]; N],
    width: T,
    /// `2 b^2`, the denominator of eq. (3).
    two_b_sq: T,
}

/// Why an RBF network was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RbfError {
    /// The width b is not positive and finite.
    Width(f64),
    /// Centre `node`, coordinate `coord` is not finite.
    Centre {
        /// Node index.
        node: usize,
        /// Coordinate index (0..12).
        coord: usize,
        /// The value.
        value: f64,
    },
}

impl core::fmt::Display for RbfError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            RbfError::Width(b) => write!(f, "rbf width b = {b}: must be positive and finite"),
            RbfError::Centre { node, coord, value } => write!(f, "rbf centres[{node}][{coord}] = {value}: must be finite"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for RbfError {}

impl<T: Real, const N: usize> RbfNetwork<T, N> {
    /// Validating constructor: finite centres, positive finite width. Not real-time relevant.
    pub fn new(centres: [[T; RBF_INPUTS]; N], width: T) -> Result<Self, RbfError> {
        Self::validate(&centres, width)?;
        Ok(<Self as RbfBasis<T, N>>::new(&centres, width))
    }

    /// Checks what [`RbfNetwork::new`] checks, without building anything.
    pub fn validate(centres: &[[T; RBF_INPUTS]; N], width: T) -> Result<(), RbfError> {
        if !(width.finite() && width > T::zero()) {
            return Err(RbfError::Width(width.to_f64()));
        }
        for (j, c) in centres.iter().enumerate() {
            for (k, x) in c.iter().enumerate() {
                if !x.finite() {
                    return Err(RbfError::Centre { node: j, coord: k, value: x.to_f64() });
                }
            }
        }
        Ok(())
    }

    /// The centres c_j.
    pub fn centres(&self) -> &[[T; RBF_INPUTS]; N] {
        &self.centres
    }
    /// The width b.
    pub fn width(&self) -> T {
        self.width
    }

    /// `Phi(x)` of eq. (3) written into `phi`, `Phi_j = exp(-||x - c_j||^2 / (2 b^2))`; returns
    /// ||Phi||^2. Real-time safe; constant work.
    #[inline]
    pub fn activations_into(&self, q: &JointVec<T>, qd: &JointVec<T>, phi: &mut SVector<T, N>) -> T {
        let x: [T; RBF_INPUTS] = core::array::from_fn(|k| if k < NJ { q[k] } else { qd[k - NJ] });
        let mut sq = T::zero();
        for (p, c) in phi.iter_mut().zip(self.centres.iter()) {
            let mut d2 = T::zero();
            for k in 0..RBF_INPUTS {
                let d = x[k] - c[k];
                d2 += d * d;
            }
            *p = (-d2 / self.two_b_sq).exp_();
            sq += *p * *p;
        }
        sq
    }
}

/// The evaluation of eq. (3) a controller runs: [`RbfNetwork`] itself in the reference, a
/// kernel's preprocessed form of it otherwise ([`crate::kernels::Kernels::Basis`]). Built from
/// centres and a width that [`RbfNetwork::validate`] accepted (configure; not real-time).
pub trait RbfBasis<T: Real, const N: usize>: Clone + core::fmt::Debug {
    /// The basis of these centres and width.
    fn new(centres: &[[T; RBF_INPUTS]; N], width: T) -> Self;
    /// [`RbfBasis::new`] in place, without a temporary of the basis' size.
    fn rebuild(&mut self, centres: &[[T; RBF_INPUTS]; N], width: T);
    /// `Phi(x)`, x = [q, qd], into `phi`; returns ||Phi||^2. Real-time safe.
    fn activations_into(&self, q: &JointVec<T>, qd: &JointVec<T>, phi: &mut SVector<T, N>) -> T;
    /// `Phi(x)` returned by value. Real-time safe.
    fn activations(&self, q: &JointVec<T>, qd: &JointVec<T>) -> SVector<T, N> {
        let mut phi = SVector::zeros();
        self.activations_into(q, qd, &mut phi);
        phi
    }
}

impl<T: Real, const N: usize> RbfBasis<T, N> for RbfNetwork<T, N> {
    fn new(centres: &[[T; RBF_INPUTS]; N], width: T) -> Self {
        RbfNetwork { centres: *centres, width, two_b_sq: T::of_f64(2.0) * width * width }
    }
    fn rebuild(&mut self, centres: &[[T; RBF_INPUTS]; N], width: T) {
        self.centres = *centres;
        self.width = width;
        self.two_b_sq = T::of_f64(2.0) * width * width;
    }
    #[inline]
    fn activations_into(&self, q: &JointVec<T>, qd: &JointVec<T>, phi: &mut SVector<T, N>) -> T {
        RbfNetwork::activations_into(self, q, qd, phi)
    }
}

/// The weight matrix W (N x 6), stored node-major: row j (node j's weights on the six
/// joints) is contiguous.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights<T: Real, const N: usize> {
    rows: [[T; NJ]; N],
}

/// `((a0 + a2) + a4) + ((a1 + a3) + a5)`: the one order in which the six joint sums of
/// ||W||_F^2 are combined.
#[inline(always)]
fn sum_joints<T: Real>(a: &[T; NJ]) -> T {
    ((a[0] + a[2]) + a[4]) + ((a[1] + a[3]) + a[5])
}

impl<T: Real, const N: usize> Weights<T, N> {
    /// W = 0.
    pub fn zeros() -> Self {
        Weights { rows: [[T::zero(); NJ]; N] }
    }
    /// W from an N x 6 matrix.
    pub fn from_matrix(w: &nalgebra::SMatrix<T, N, NJ>) -> Self {
        Weights { rows: core::array::from_fn(|j| core::array::from_fn(|k| w[(j, k)])) }
    }
    /// W as an N x 6 matrix (a copy: off the real-time path).
    pub fn matrix(&self) -> nalgebra::SMatrix<T, N, NJ> {
        nalgebra::SMatrix::from_fn(|j, k| self.rows[j][k])
    }
    /// `W[j][k]`: node j's weight on joint k.
    #[inline]
    pub fn get(&self, node: usize, joint: usize) -> T {
        self.rows[node][joint]
    }
    /// The rows of W, node by node, for a kernel's sweep over them.
    #[inline]
    pub fn rows_mut(&mut self) -> &mut [[T; NJ]; N] {
        &mut self.rows
    }
    /// Node j's weights on the six joints (row j of W).
    #[inline]
    pub fn row(&self, node: usize) -> &[T; NJ] {
        &self.rows[node]
    }
    /// W = 0, in place. Real-time safe.
    #[inline]
    pub fn set_zero(&mut self) {
        for r in self.rows.iter_mut() {
            *r = [T::zero(); NJ];
        }
    }
    /// W *= `factor`, in place. Real-time safe.
    #[inline]
    pub fn scale(&mut self, factor: T) {
        for r in self.rows.iter_mut() {
            for w in r.iter_mut() {
                *w *= factor;
            }
        }
    }
    /// ||W||_F^2. Real-time safe.
    #[inline]
    pub fn norm_squared(&self) -> T {
        let mut acc = [T::zero(); NJ];
        for r in self.rows.iter() {
            for k in 0..NJ {
                acc[k] += r[k] * r[k];
            }
        }
        sum_joints(&acc)
    }
    /// Frobenius norm ||W||_F. Real-time safe.
    #[inline]
    pub fn norm(&self) -> T {
        self.norm_squared().sqrt_()
    }
    /// `W^T Phi`, N m. Real-time safe.
    #[inline]
    pub fn output(&self, phi: &SVector<T, N>) -> JointVec<T> {
        let phi: &[T; N] = &phi.data.0[0];
        let mut out = [T::zero(); NJ];
        for (r, &p) in self.rows.iter().zip(phi.iter()) {
            for k in 0..NJ {
                out[k] += r[k] * p;
            }
        }
        JointVec::from(out)
    }
    /// The Euler step of the adaptive law: `W += gain_dt * Phi s^T` with `gain_dt = gamma dt`
    /// (the raw direction Y = Gamma Phi s^T of eq. 8): `W[j][k] += (gain_dt s_k) Phi_j`.
    /// Real-time safe.
    #[inline]
    pub fn adapt(&mut self, phi: &SVector<T, N>, s: &JointVec<T>, gain_dt: T) {
        let phi: &[T; N] = &phi.data.0[0];
        let c: [T; NJ] = core::array::from_fn(|k| gain_dt * s[k]);
        for (r, &p) in self.rows.iter_mut().zip(phi.iter()) {
            for k in 0..NJ {
                r[k] += c[k] * p;
            }
        }
    }
    /// [`Weights::adapt`] with `phi_prev`, then `(W^T phi, ||W||_F^2)` of the updated W, in
    /// one sweep over W. Bit for bit what `adapt`, then `output` and `norm_squared` give.
    /// Real-time safe.
    #[inline]
    pub fn adapt_and_output(&mut self, phi_prev: &SVector<T, N>, s: &JointVec<T>, gain_dt: T, phi: &SVector<T, N>) -> (JointVec<T>, T) {
        let (pp, phi): (&[T; N], &[T; N]) = (&phi_prev.data.0[0], &phi.data.0[0]);
        let c: [T; NJ] = core::array::from_fn(|k| gain_dt * s[k]);
        let mut out = [T::zero(); NJ];
        let mut nsq = [T::zero(); NJ];
        for ((r, &a), &p) in self.rows.iter_mut().zip(pp.iter()).zip(phi.iter()) {
            for k in 0..NJ {
                let w = r[k] + c[k] * a;
                r[k] = w;
                nsq[k] += w * w;
                out[k] += w * p;
            }
        }
        (JointVec::from(out), sum_joints(&nsq))
    }
    /// W *= `factor`, then `(W^T phi, ||W||_F^2)` of the scaled W, in one sweep. Bit for bit
    /// what `scale`, then `output` and `norm_squared` give. Real-time safe.
    #[inline]
    pub fn scale_and_output(&mut self, factor: T, phi: &SVector<T, N>) -> (JointVec<T>, T) {
        let phi: &[T; N] = &phi.data.0[0];
        let mut out = [T::zero(); NJ];
        let mut nsq = [T::zero(); NJ];
        for (r, &p) in self.rows.iter_mut().zip(phi.iter()) {
            for k in 0..NJ {
                let w = r[k] * factor;
                r[k] = w;
                nsq[k] += w * w;
                out[k] += w * p;
            }
        }
        (JointVec::from(out), sum_joints(&nsq))
    }
}

/// The discrete projection (SPEC §2, eq. 8 in discrete time): where ||W||_F > W_max, scale W
/// back onto the ball, so that `||W||_F <= W_max` holds after every step (also under
/// rounding). A non-finite W is reset to 0. Returns whether W was changed. Real-time safe.
pub fn project_weights<T: Real, const N: usize>(w: &mut Weights<T, N>, w_max: T) -> bool {
    project_weights_norm(w, w_max).0
}

/// [`project_weights`], also returning ||W||_F after the projection: the controller's own
/// [`project_weights_and_output`] (its output for a zero Phi is discarded), so the tests of
/// this function test the projection the step runs.
pub fn project_weights_norm<T: Real, const N: usize>(w: &mut Weights<T, N>, w_max: T) -> (bool, T) {
    let (projected, n, _, _) = project_weights_and_output(w, w.norm_squared(), w_max, &SVector::zeros());
    (projected, n)
}

/// The projection for a W whose `nsq` = ||W||_F^2 is known, also returning `W^T phi` of the
/// projected W: scale W onto the ball (a non-finite W is reset to 0), then, since rounding can
/// leave the norm a few ulps above W_max, shrink by `1 - 4 eps` until it is not (at most 4
/// times); the scaling, the norm and the output in one sweep per scaling
/// ([`Weights::scale_and_output`]). Returns `(projected, ||W||_F,
/// ||W||_F^2, W^T phi)`, the output `None` when W is inside the ball (the caller has it).
/// Real-time safe.
pub fn project_weights_and_output<T: Real, const N: usize>(w: &mut Weights<T, N>, nsq: T, w_max: T, phi: &SVector<T, N>) -> (bool, T, T, Option<JointVec<T>>) {
    let n = nsq.sqrt_();
    if !n.finite() {
        w.set_zero();
        return (true, T::zero(), T::zero(), Some(JointVec::zeros()));
    }
    if n <= w_max {
        return (false, n, nsq, None);
    }
    let (mut out, mut nsq) = w.scale_and_output(w_max / n, phi);
    let shrink = T::one() - T::default_epsilon() * T::of_f64(4.0);
    let mut n = nsq.sqrt_();
    for _ in 0..4 {
        if n <= w_max {
            break;
        }
        (out, nsq) = w.scale_and_output(shrink, phi);
        n = nsq.sqrt_();
    }
    (true, n, nsq, Some(out))
}

/// The Euler step of eq. (8) and its projection as a controller runs them: the reference
/// [`ExactNorm`], or a kernel's ([`crate::kernels::Kernels::Law`]). Holds state only (what it
/// carries from step to step); the gains come with each call.
pub trait AdaptiveLaw<T: Real, const N: usize>: Clone + core::fmt::Debug + Default {
    /// Forgets the carried state (W is reset to 0 by the caller). Real-time safe.
    fn reset(&mut self);
    /// `W += gain_dt Phi_prev s_prev^T` (gain_dt = gamma dt), then W back onto the ball
    /// ||W||_F <= `w_max`; returns `(W^T phi, ||W||_F, projected)` of the new W.
    /// `phi_prev_sq` is ||Phi_prev||^2. Real-time safe.
    fn adapt(&mut self, w: &mut Weights<T, N>, phi_prev: &SVector<T, N>, phi_prev_sq: T, s_prev: &JointVec<T>, gain_dt: T, w_max: T, phi: &SVector<T, N>) -> (JointVec<T>, T, bool);
    /// `W^T phi` with W kept (a step without integration). Real-time safe.
    fn hold(&mut self, w: &Weights<T, N>, phi: &SVector<T, N>) -> JointVec<T>;
}

/// The reference law: one sweep for the Euler step, W^T Phi and the exact ||W||_F^2, then the
/// projection when ||W||_F > W_max ([`project_weights_and_output`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct ExactNorm;

impl<T: Real, const N: usize> AdaptiveLaw<T, N> for ExactNorm {
    fn reset(&mut self) {}
    #[inline]
    fn adapt(&mut self, w: &mut Weights<T, N>, phi_prev: &SVector<T, N>, _phi_prev_sq: T, s_prev: &JointVec<T>, gain_dt: T, w_max: T, phi: &SVector<T, N>) -> (JointVec<T>, T, bool) {
        let (f, nsq) = w.adapt_and_output(phi_prev, s_prev, gain_dt, phi);
        let (projected, norm, _, out) = project_weights_and_output(w, nsq, w_max, phi);
        (out.unwrap_or(f), norm, projected)
    }
    #[inline]
    fn hold(&mut self, w: &Weights<T, N>, phi: &SVector<T, N>) -> JointVec<T> {
        w.output(phi)
    }
}
