//! Eq. (3) in the centres' own affine subspace: with m the mean of the centres and U (12 x r)
//! an orthonormal basis of the `c_j - m`, a node costs r multiply-adds instead of 12 (r = 2 for
//! a quintic point-to-point motion). Bound against the reference: [`SubspaceBasis`].

use crate::FastReal;
use nalgebra::SVector;
use rbfst_controller::rbf::{RbfBasis, RbfNetwork, RBF_INPUTS};
use rbfst_controller::{JointVec, Real, NJ};

/// Nodes per block in the basis loop: the block's 12 exponents stay in registers, so each input
/// coordinate is loaded once per block (12 of the Cortex-M4F's 32 single-precision registers).
pub const LANES: usize = 12;

/// The Gaussian basis of an [`RbfNetwork`] prepared for evaluation in its centres' subspace.
///
/// With `z_j = U^T (c_j - m)`, `y = x - m`, `u = U^T y` and `s = -1 / (2 b^2)`, the exponent of
/// eq. (3) is `s (||y||^2 + ||z_j||^2) + sum_i (-2 s u_i) z_ji`, exact when `c_j - m` lies in
/// span(U). The centres are projected onto m + span(U), each moving by at most
/// [`SUBSPACE_TOL_EPS`]` * eps * max_j ||c_j||` plus rounding, and the exponent's rounding is
/// relative to `|s| (||y||^2 + ||z_j||^2)`: Phi within 1e-6 relative of the reference in f32
/// over the UR10's range with the width rule (tests/twins.rs).
#[derive(Clone, Debug, PartialEq)]
pub struct SubspaceBasis<T: Real, const N: usize> {
    /// The centres' coordinates in the basis U of their own subspace, `z_j = U^T (c_j - m)`,
    /// coordinate-major (`[i][j]`, rows `rank..` zero), so that a block of nodes is
    /// contiguous. Without rotation (rank 12) U = I and these are `d_j = c_j - m`.
    centres_by_coord: [[T; N]; RBF_INPUTS],
    /// U^T: row i is the i-th orthonormal direction of the centres' subspace (rows
    /// `rank..` zero; the identity when `rotated` is false).
    basis: [[T; RBF_INPUTS]; RBF_INPUTS],
    /// r = dim span{c_j - m} to rounding (see [`RbfNetwork::rank`]).
    rank: usize,
    /// `false` when r = 12: then U = I and the step skips `u = U^T y`.
    rotated: bool,
    /// The mean m of the centres.
    mean: [T; RBF_INPUTS],
    /// `s ||z_j||^2`, s = -1 / (2 b^2): the centre's part of the expanded exponent.
    centre_terms: [T; N],
    /// min_j of `centre_terms` (the most negative): the Cortex-M4F basis kernel proves with it
    /// that no exponent can reach the exp's flush threshold.
    centre_term_min: T,
    width: T,
    neg_inv_2b2: T,
}

/// The subspace tolerance in units of the scalar's epsilon: a direction is kept while some
/// centre's residual (its distance from the span of the directions kept so far) exceeds
/// `SUBSPACE_TOL_EPS * eps * max_j ||c_j||`. The f32 cast of f64 centres that lie in a plane
/// leaves residuals of about `eps / 2 * ||c_j||` (the default scenario's f32 centres move by
/// at most 1.4 eps max ||c_j||, the rounding of `m + U z_j` included), so 16 leaves a wide
/// margin; it is also the bound on how far a centre moves when it is projected onto the
/// subspace (plus rounding).
pub const SUBSPACE_TOL_EPS: f64 = 16.0;

impl<T: FastReal, const N: usize> SubspaceBasis<T, N> {
    /// The basis of `net`: U by Gram-Schmidt with pivoting on the deviations `d_j = c_j - m`
    /// (the next direction that of the largest residual, ties to the lowest j, orthogonalised
    /// twice against those kept), until every residual is at most
    /// [`SUBSPACE_TOL_EPS`]` * eps * max_j ||c_j||`. Only `+ - * /` and the correctly rounded
    /// `sqrt_` in fixed order: host and MCU build the same bits. Not real-time relevant.
    pub fn new(net: &RbfNetwork<T, N>) -> Self {
        <Self as RbfBasis<T, N>>::new(net.centres(), net.width())
    }

    /// [`SubspaceBasis::new`] of these centres and width, in place (the residuals of the
    /// pivoting are kept in `centres_by_coord`, then overwritten by the coordinates).
    fn rebuild_in_place(&mut self, centres: &[[T; RBF_INPUTS]; N], width: T) {
        let mut mean = [T::zero(); RBF_INPUTS];
        let mut scale = T::zero();
        for cj in centres.iter() {
            for k in 0..RBF_INPUTS {
                mean[k] += cj[k];
            }
            let n = squared_norm(cj);
            if n > scale {
                scale = n;
            }
        }
        let n = T::of_f64(N as f64);
        for m in mean.iter_mut() {
            *m /= n;
        }
        // The residuals r_j, coordinate-major, first d_j.
        let res = &mut self.centres_by_coord;
        for k in 0..RBF_INPUTS {
            for (j, cj) in centres.iter().enumerate() {
                res[k][j] = cj[k] - mean[k];
            }
        }
        let tol = T::of_f64(SUBSPACE_TOL_EPS) * T::default_epsilon() * scale.sqrt_();
        let tol_sq = tol * tol;
        let mut basis = [[T::zero(); RBF_INPUTS]; RBF_INPUTS];
        let mut rank = 0;
        while rank < RBF_INPUTS {
            let (mut best, mut best_sq) = (0, T::zero());
            for j in 0..N {
                let mut a = T::zero();
                for r in res.iter() {
                    a += r[j] * r[j];
                }
                if a > best_sq {
                    best = j;
                    best_sq = a;
                }
            }
            if best_sq <= tol_sq {
                break;
            }
            let mut v: [T; RBF_INPUTS] = core::array::from_fn(|k| res[k][best]);
            for _ in 0..2 {
                for u in basis[..rank].iter() {
                    let d = dot(u, &v);
                    for k in 0..RBF_INPUTS {
                        v[k] -= d * u[k];
                    }
                }
                let inv = T::one() / squared_norm(&v).sqrt_();
                for x in v.iter_mut() {
                    *x *= inv;
                }
            }
            for j in 0..N {
                let mut d = T::zero();
                for k in 0..RBF_INPUTS {
                    d += v[k] * res[k][j];
                }
                for k in 0..RBF_INPUTS {
                    res[k][j] -= d * v[k];
                }
            }
            basis[rank] = v;
            rank += 1;
        }
        let rotated = rank < RBF_INPUTS;
        if !rotated {
            basis = core::array::from_fn(|i| core::array::from_fn(|k| if i == k { T::one() } else { T::zero() }));
        }
        // z_j = U^T d_j (d_j itself without rotation), then s ||z_j||^2.
        let s = -T::one() / (T::of_f64(2.0) * width * width);
        let centre_terms = &mut self.centre_terms;
        let mut ct_min = T::zero();
        for (j, cj) in centres.iter().enumerate() {
            let d: [T; RBF_INPUTS] = core::array::from_fn(|k| cj[k] - mean[k]);
            let z: [T; RBF_INPUTS] = if rotated { core::array::from_fn(|i| if i < rank { dot(&basis[i], &d) } else { T::zero() }) } else { d };
            for (i, &zi) in z.iter().enumerate() {
                res[i][j] = zi;
            }
            let ct = s * squared_norm(&z);
            centre_terms[j] = ct;
            if ct < ct_min {
                ct_min = ct;
            }
        }
        self.basis = basis;
        self.rank = rank;
        self.rotated = rotated;
        self.mean = mean;
        self.centre_term_min = ct_min;
        self.width = width;
        self.neg_inv_2b2 = s;
    }

    /// The centres the network computes with, `m + U z_j`: the given centres projected onto
    /// their affine subspace (each moved by at most [`SUBSPACE_TOL_EPS`]` * eps * max ||c_j||`
    /// plus rounding; without rotation `(c_j - m) + m`, the given centres to rounding).
    pub fn centres(&self) -> [[T; RBF_INPUTS]; N] {
        core::array::from_fn(|j| {
            core::array::from_fn(|k| {
                if !self.rotated {
                    return self.centres_by_coord[k][j] + self.mean[k];
                }
                let mut x = T::zero();
                for i in 0..self.rank {
                    x += self.basis[i][k] * self.centres_by_coord[i][j];
                }
                x + self.mean[k]
            })
        })
    }
    /// The width b.
    pub fn width(&self) -> T {
        self.width
    }
    /// r, the dimension of the centres' affine subspace to rounding (0..=12): the number of
    /// multiply-adds per node in the basis. 2 for the k-means centres of a quintic
    /// point-to-point motion (its states lie in a plane), 12 for per-joint sinusoids.
    pub fn rank(&self) -> usize {
        self.rank
    }
    /// The mean m of the centres.
    pub fn mean(&self) -> &[T; RBF_INPUTS] {
        &self.mean
    }

    /// `Phi(x)` written into `phi`; returns ||Phi||^2 (for the ||W||_F^2 recurrence of the
    /// next step). Real-time safe; constant work for a given network.
    ///
    /// `Phi_j = exp_nonpositive(a_j)` with the exponent of eq. (3) in the centres' subspace:
    /// `a_j = (s ||y||^2 + s ||z_j||^2) + sum_i (-2 s u_i) z_ji`, y = x - m, u = U^T y,
    /// z_j = U^T (c_j - m), s = -1 / (2 b^2), the sum taken in order i = 0..r (see the module
    /// docs for its rounding).
    #[inline]
    pub fn activations_into(&self, q: &JointVec<T>, qd: &JointVec<T>, phi: &mut SVector<T, N>) -> T {
        let s = self.neg_inv_2b2;
        let mut y = [T::zero(); RBF_INPUTS];
        for i in 0..NJ {
            y[i] = q[i] - self.mean[i];
            y[NJ + i] = qd[i] - self.mean[NJ + i];
        }
        let x_term = s * squared_norm(&y);
        let minus_2s = -(s + s);
        let phi: &mut [T; N] = &mut phi.data.0[0];
        if self.rotated {
            let r = self.rank.min(RBF_INPUTS);
            let mut xs = [T::zero(); RBF_INPUTS];
            for i in 0..r {
                xs[i] = minus_2s * dot(&self.basis[i], &y);
            }
            if let Some(sq) = T::rbf_basis_kernel(x_term, &self.centre_terms, self.centre_term_min, &self.centres_by_coord, &xs[..r], phi) {
                return sq;
            }
            self.exponents(x_term, &xs[..r], phi);
        } else {
            let mut xs = [T::zero(); RBF_INPUTS];
            for k in 0..RBF_INPUTS {
                xs[k] = minus_2s * y[k];
            }
            if let Some(sq) = T::rbf_basis_kernel(x_term, &self.centre_terms, self.centre_term_min, &self.centres_by_coord, &xs, phi) {
                return sq;
            }
            self.exponents_all(x_term, &xs, phi);
        }
        // The exponentials in their own loop over all nodes, ||Phi||^2 on the way in four
        // partial sums (node j into sum j mod 4), combined as (0 + 2) + (1 + 3).
        T::exp_nonpositive_in_place(phi)
    }

    /// `a_j = (x_term + s ||z_j||^2) + sum_i xs_i z_ji`, i in order, into `phi`: blocks of
    /// [`LANES`] nodes whose exponents stay in registers, then the tail.
    #[inline(always)]
    fn exponents(&self, x_term: T, xs: &[T], phi: &mut [T; N]) {
        let rows = &self.centres_by_coord[..xs.len()];
        for b in 0..N / LANES {
            let j0 = b * LANES;
            let ct = &self.centre_terms[j0..j0 + LANES];
            let mut a = [T::zero(); LANES];
            for l in 0..LANES {
                a[l] = x_term + ct[l];
            }
            for (&xk, c) in xs.iter().zip(rows.iter()) {
                let c = &c[j0..j0 + LANES];
                for l in 0..LANES {
                    a[l] += xk * c[l];
                }
            }
            phi[j0..j0 + LANES].copy_from_slice(&a);
        }
        for j in N / LANES * LANES..N {
            let mut a = x_term + self.centre_terms[j];
            for (&xk, c) in xs.iter().zip(rows.iter()) {
                a += xk * c[j];
            }
            phi[j] = a;
        }
    }
}

impl<T: FastReal, const N: usize> SubspaceBasis<T, N> {
    /// [`RbfNetwork::exponents`] for r = 12 (no rotation), with the coordinate loop of known
    /// length (unrolled: each block's 12 exponents stay in registers). The same sums.
    #[inline(always)]
    fn exponents_all(&self, x_term: T, xs: &[T; RBF_INPUTS], phi: &mut [T; N]) {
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
    }
}

/// `sum_k u_k v_k` in index order.
#[inline(always)]
fn dot<T: Real>(u: &[T; RBF_INPUTS], v: &[T; RBF_INPUTS]) -> T {
    let mut acc = T::zero();
    for k in 0..RBF_INPUTS {
        acc += u[k] * v[k];
    }
    acc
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

impl<T: FastReal, const N: usize> RbfBasis<T, N> for SubspaceBasis<T, N> {
    fn new(centres: &[[T; RBF_INPUTS]; N], width: T) -> Self {
        let z = T::zero();
        let mut b = SubspaceBasis {
            centres_by_coord: [[z; N]; RBF_INPUTS],
            basis: [[z; RBF_INPUTS]; RBF_INPUTS],
            rank: 0,
            rotated: false,
            mean: [z; RBF_INPUTS],
            centre_terms: [z; N],
            centre_term_min: z,
            width,
            neg_inv_2b2: z,
        };
        b.rebuild_in_place(centres, width);
        b
    }
    fn rebuild(&mut self, centres: &[[T; RBF_INPUTS]; N], width: T) {
        self.rebuild_in_place(centres, width);
    }
    #[inline]
    fn activations_into(&self, q: &JointVec<T>, qd: &JointVec<T>, phi: &mut SVector<T, N>) -> T {
        SubspaceBasis::activations_into(self, q, qd, phi)
    }
}
