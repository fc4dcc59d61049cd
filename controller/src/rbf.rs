//! The RBF network of eq. (3): Gaussian basis `Phi_j(x) = exp(-||x - c_j||^2 / (2 b^2))`
//! over x = [q, qd] (12 inputs), weights W (N x 6), the adaptive law and the projection of
//! eq. (8). Const-generic in the number of nodes N; everything on the stack.

use crate::{JointVec, Real, NJ};
use nalgebra::SVector;

/// Inputs of the network: x = [q, qd].
pub const RBF_INPUTS: usize = 2 * NJ;

/// Centres and width of the Gaussian basis (computed offline on the std side, k-means).
#[derive(Clone, Debug, PartialEq)]
pub struct RbfNetwork<T: Real, const N: usize> {
    /// The centres, coordinate-major (`[k][j]`), so that the distance loop vectorises.
    centres_by_coord: [[T; N]; RBF_INPUTS],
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
    /// Validating constructor: finite centres, positive finite width.
    pub fn new(centres: [[T; RBF_INPUTS]; N], width: T) -> Result<Self, RbfError> {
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
        let centres_by_coord = core::array::from_fn(|k| core::array::from_fn(|j| centres[j][k]));
        Ok(RbfNetwork { centres_by_coord, width, neg_inv_2b2: -T::one() / (T::c(2.0) * width * width) })
    }
    /// The centres c_j.
    pub fn centres(&self) -> [[T; RBF_INPUTS]; N] {
        core::array::from_fn(|j| core::array::from_fn(|k| self.centres_by_coord[k][j]))
    }
    /// The width b.
    pub fn width(&self) -> T {
        self.width
    }
    /// `Phi(x)`, x = [q, qd]. Real-time safe; constant work.
    #[inline]
    pub fn activations(&self, q: &JointVec<T>, qd: &JointVec<T>) -> SVector<T, N> {
        let mut x = [T::zero(); RBF_INPUTS];
        for i in 0..NJ {
            x[i] = q[i];
            x[NJ + i] = qd[i];
        }
        // ||x - c_j||^2 for all j, one coordinate at a time (vectorises across nodes).
        let mut d2 = [T::zero(); N];
        for k in 0..RBF_INPUTS {
            let (xk, ck) = (x[k], &self.centres_by_coord[k]);
            for j in 0..N {
                let d = xk - ck[j];
                d2[j] += d * d;
            }
        }
        SVector::from_fn(|j, _| (d2[j] * self.neg_inv_2b2).exp_nonpositive())
    }
}

/// The weight matrix W (N x 6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights<T: Real, const N: usize>(pub nalgebra::SMatrix<T, N, NJ>);

impl<T: Real, const N: usize> Weights<T, N> {
    /// W = 0.
    pub fn zeros() -> Self {
        Weights(nalgebra::SMatrix::zeros())
    }
    /// `W^T Phi`, N m. Real-time safe.
    #[inline]
    pub fn output(&self, phi: &SVector<T, N>) -> JointVec<T> {
        self.0.tr_mul(phi)
    }
    /// Frobenius norm ||W||_F. Real-time safe.
    #[inline]
    pub fn norm(&self) -> T {
        self.0.norm()
    }
    /// The Euler step of the adaptive law: `W += gain_dt * Phi s^T` with `gain_dt = gamma dt`
    /// (the raw direction Y = Gamma Phi s^T of eq. 8). Real-time safe.
    #[inline]
    pub fn adapt(&mut self, phi: &SVector<T, N>, s: &JointVec<T>, gain_dt: T) {
        self.0.ger(gain_dt, phi, s, T::one());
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
    if !n.finite() {
        *w = Weights::zeros();
        return (true, T::zero());
    }
    if n <= w_max {
        return (false, n);
    }
    w.0 *= w_max / n;
    // Rounding can leave the norm a few ulps above W_max: shrink until it is not.
    let shrink = T::one() - T::default_epsilon() * T::c(4.0);
    let mut n = w.norm();
    for _ in 0..4 {
        if n <= w_max {
            break;
        }
        w.0 *= shrink;
        n = w.norm();
    }
    (true, n)
}
