//! The RBF network of eq. (3): Gaussian basis `Phi_j(x) = exp(-||x - c_j||^2 / (2 b^2))`
//! over x = [q, qd] (12 inputs), weights W (N x 6), the adaptive law and the projection of
//! eq. (8). Const-generic in the number of nodes N; everything on the stack or in place.
//!
//! The loops are written for speed on both targets the core has (x86-64 with SSE2, a
//! Cortex-M4F without SIMD) and with one summation order each, so that every target computes
//! the same bits:
//! - the basis works on blocks of [`LANES`] nodes: the exponents of a block are accumulated in
//!   registers (vectorised across the block's nodes on x86), then all N exponentials are
//!   taken in one loop.
//!   The exponent is expanded about the mean m of the centres (y = x - m, d_j = c_j - m):
//!   `-||x - c_j||^2 / (2 b^2) = s ||y||^2 + s ||d_j||^2 + sum_k (-2 s y_k) d_jk` with
//!   `s = -1 / (2 b^2)`; `s ||d_j||^2` is computed once, so a node costs one multiply-add per
//!   coordinate instead of a subtraction and a multiply-add. The price is rounding relative
//!   to `|s| (||y||^2 + ||d_j||^2)` instead of to the exponent itself; with the width rule
//!   b = mean pairwise centre distance and x within the cloud of centres that is a few ulps
//!   of Phi (tested against the direct formula, f32: within 1e-6 relative);
//! - W is stored node-major (row j of W, the node's 6 weights, contiguous), and one sweep over
//!   it does the Euler step of the adaptive law, accumulates ||W||_F^2 and computes W^T Phi
//!   ([`Weights::adapt_and_output`]). Sums over nodes run in node order, one accumulator per
//!   joint; the six joint sums of ||W||_F^2 are combined as `((a0 + a2) + a4) + ((a1 + a3) + a5)`.

use crate::{JointVec, Real, NJ};
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;
use nalgebra::SVector;

/// Inputs of the network: x = [q, qd].
pub const RBF_INPUTS: usize = 2 * NJ;

/// Nodes per block in the basis loop: the block's 12 exponents stay in registers (6 SSE2
/// registers in f64, 3 in f32; 12 of the Cortex-M4F's 32 single-precision registers), so each
/// input coordinate is loaded once per block. 12 measured best of 8 and 12 on the M4F
/// (N = 120: 10 blocks, no tail), equal on x86.
pub const LANES: usize = 12;

/// Centres and width of the Gaussian basis (computed offline on the std side, k-means).
#[derive(Clone, Debug, PartialEq)]
pub struct RbfNetwork<T: Real, const N: usize> {
    /// The centres relative to their mean, `d_j = c_j - m`, coordinate-major (`[k][j]`), so
    /// that a block of nodes is contiguous.
    centres_by_coord: [[T; N]; RBF_INPUTS],
    /// The mean m of the centres.
    mean: [T; RBF_INPUTS],
    /// `s ||d_j||^2`, s = -1 / (2 b^2): the centre's part of the expanded exponent.
    centre_terms: [T; N],
    width: T,
    neg_inv_2b2: T,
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
    /// Validating constructor: finite centres, positive finite width. The network is returned
    /// by value (N x 12 scalars); on a small stack use [`RbfNetwork::init_in_place`].
    pub fn new(centres: [[T; RBF_INPUTS]; N], width: T) -> Result<Self, RbfError> {
        let mut slot = MaybeUninit::uninit();
        Self::init_in_place(&mut slot, &centres, width)?;
        // SAFETY: init_in_place returned Ok, so every field of `slot` is written.
        Ok(unsafe { slot.assume_init() })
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

    /// The validating constructor building the network in `slot` (a `static`, a field of a
    /// bigger object) without a temporary copy on the stack. On `Err` the slot is left
    /// uninitialised. Not on the real-time path (allocation-free).
    pub fn init_in_place<'a>(slot: &'a mut MaybeUninit<Self>, centres: &[[T; RBF_INPUTS]; N], width: T) -> Result<&'a mut Self, RbfError> {
        Self::validate(centres, width)?;
        let p = slot.as_mut_ptr();
        // SAFETY: `p` points to writable memory for one Self; every field is written once
        // through a raw pointer (no reference to uninitialised memory is made), the centres
        // element by element ([[T; N]; 12] is contiguous: (k, j) at k * N + j).
        unsafe {
            let mut mean = [T::zero(); RBF_INPUTS];
            for cj in centres.iter() {
                for k in 0..RBF_INPUTS {
                    mean[k] += cj[k];
                }
            }
            let n = T::c(N as f64);
            for m in mean.iter_mut() {
                *m /= n;
            }
            addr_of_mut!((*p).mean).write(mean);
            let c = addr_of_mut!((*p).centres_by_coord) as *mut T;
            for k in 0..RBF_INPUTS {
                for (j, cj) in centres.iter().enumerate() {
                    c.add(k * N + j).write(cj[k] - mean[k]);
                }
            }
            let s = -T::one() / (T::c(2.0) * width * width);
            let e = addr_of_mut!((*p).centre_terms) as *mut T;
            for (j, cj) in centres.iter().enumerate() {
                let d: [T; RBF_INPUTS] = core::array::from_fn(|k| cj[k] - mean[k]);
                e.add(j).write(s * squared_norm(&d));
            }
            addr_of_mut!((*p).width).write(width);
            addr_of_mut!((*p).neg_inv_2b2).write(s);
            Ok(slot.assume_init_mut())
        }
    }

    /// The centres c_j, to rounding (the network keeps them relative to their mean:
    /// `(c_j - m) + m`).
    pub fn centres(&self) -> [[T; RBF_INPUTS]; N] {
        core::array::from_fn(|j| core::array::from_fn(|k| self.centres_by_coord[k][j] + self.mean[k]))
    }
    /// The width b.
    pub fn width(&self) -> T {
        self.width
    }

    /// `Phi(x)`, x = [q, qd], returned by value. Real-time safe; constant work.
    /// The controller uses [`RbfNetwork::activations_into`] (no N-vector copy).
    #[inline]
    pub fn activations(&self, q: &JointVec<T>, qd: &JointVec<T>) -> SVector<T, N> {
        let mut phi = SVector::zeros();
        self.activations_into(q, qd, &mut phi);
        phi
    }

    /// `Phi(x)` written into `phi`. Real-time safe; constant work.
    ///
    /// `Phi_j = exp_nonpositive(a_j)` with the exponent of eq. (3) expanded about the mean m of
    /// the centres: `a_j = (s ||y||^2 + s ||d_j||^2) + sum_k (-2 s y_k) d_jk`, y = x - m,
    /// d_j = c_j - m, s = -1 / (2 b^2), the sum taken in coordinate order k = 0..12 (see the
    /// module docs for its rounding).
    #[inline]
    pub fn activations_into(&self, q: &JointVec<T>, qd: &JointVec<T>, phi: &mut SVector<T, N>) {
        let s = self.neg_inv_2b2;
        let mut x = [T::zero(); RBF_INPUTS];
        for i in 0..NJ {
            x[i] = q[i] - self.mean[i];
            x[NJ + i] = qd[i] - self.mean[NJ + i];
        }
        let x_term = s * squared_norm(&x);
        let minus_2s = -(s + s);
        let xs: [T; RBF_INPUTS] = core::array::from_fn(|k| minus_2s * x[k]);
        let phi: &mut [T; N] = &mut phi.data.0[0];
        let blocks = N / LANES;
        for b in 0..blocks {
            let j0 = b * LANES;
            let mut a: [T; LANES] = core::array::from_fn(|l| x_term + self.centre_terms[j0 + l]);
            for k in 0..RBF_INPUTS {
                let (xk, c) = (xs[k], &self.centres_by_coord[k]);
                for l in 0..LANES {
                    a[l] += xk * c[j0 + l];
                }
            }
            phi[j0..j0 + LANES].copy_from_slice(&a);
        }
        for j in blocks * LANES..N {
            let mut a = x_term + self.centre_terms[j];
            for k in 0..RBF_INPUTS {
                a += xs[k] * self.centres_by_coord[k][j];
            }
            phi[j] = a;
        }
        // The exponentials in their own loop over all nodes: it vectorises (x86) with the
        // polynomial's constants held in registers.
        for p in phi.iter_mut() {
            *p = p.exp_nonpositive();
        }
    }
}

/// `sum_k v_k^2` in index order.
#[inline(always)]
fn squared_norm<T: Real>(v: &[T; RBF_INPUTS]) -> T {
    let mut acc = T::zero();
    for &x in v.iter() {
        acc += x * x;
    }
    acc
}

/// The weight matrix W (N x 6), stored node-major: row j (node j's weights on the six
/// joints) is contiguous. `repr(transparent)`: the layout is that of `[[T; 6]; N]` (the
/// in-place constructor writes it scalar by scalar).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(transparent)]
pub struct Weights<T: Real, const N: usize> {
    rows: [[T; NJ]; N],
}

/// `((a0 + a2) + a4) + ((a1 + a3) + a5)`: the one order in which the six joint sums of
/// ||W||_F^2 are combined (on x86 two vertical adds of the joint pairs, then one horizontal).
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
}

/// The raw update direction of eq. (8), `Y = Gamma Phi s^T` (Gamma = gamma I).
pub fn adaptive_law_direction<T: Real, const N: usize>(gamma: T, phi: &SVector<T, N>, s: &JointVec<T>) -> nalgebra::SMatrix<T, N, NJ> {
    phi * s.transpose() * gamma
}

/// The discrete projection (SPEC §2, eq. 8 in discrete time): where ||W||_F > W_max, scale W
/// back onto the ball, so that `||W||_F <= W_max` holds after every step (also under
/// rounding). A non-finite W is reset to 0. Returns whether W was changed. Real-time safe.
pub fn project_weights<T: Real, const N: usize>(w: &mut Weights<T, N>, w_max: T) -> bool {
    project_weights_norm(w, w_max).0
}

/// [`project_weights`], also returning ||W||_F after the projection.
pub fn project_weights_norm<T: Real, const N: usize>(w: &mut Weights<T, N>, w_max: T) -> (bool, T) {
    let n = w.norm();
    project_weights_with_norm(w, n, w_max)
}

/// [`project_weights_norm`] for a W whose norm `n` = ||W||_F is already known (from
/// [`Weights::adapt_and_output`]). Real-time safe.
pub fn project_weights_with_norm<T: Real, const N: usize>(w: &mut Weights<T, N>, n: T, w_max: T) -> (bool, T) {
    if !n.finite() {
        w.set_zero();
        return (true, T::zero());
    }
    if n <= w_max {
        return (false, n);
    }
    w.scale(w_max / n);
    // Rounding can leave the norm a few ulps above W_max: shrink until it is not.
    let shrink = T::one() - T::default_epsilon() * T::c(4.0);
    let mut n = w.norm();
    for _ in 0..4 {
        if n <= w_max {
            break;
        }
        w.scale(shrink);
        n = w.norm();
    }
    (true, n)
}
