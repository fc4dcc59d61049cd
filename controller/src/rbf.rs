//! The RBF network of eq. (3): Gaussian basis `Phi_j(x) = exp(-||x - c_j||^2 / (2 b^2))`
//! over x = [q, qd] (12 inputs), weights W (N x 6), the adaptive law and the projection of
//! eq. (8). Const-generic in the number of nodes N; everything on the stack or in place.
//!
//! The loops are written for speed on both targets the core has (x86-64 with SSE2, and AVX2
//! at run time for f64 where the CPU has it, [`crate::real::f64_rbf_kernels`]; a Cortex-M4F
//! without SIMD) and with one summation order each, so that every target computes the same
//! bits:
//! - the basis (eq. 3) works in the centres' own affine subspace. With m the mean of the
//!   centres, d_j = c_j - m, U (12 x r, orthonormal columns) spanning the d_j, z_j = U^T d_j,
//!   y = x - m, u = U^T y and s = -1 / (2 b^2):
//!   `-||x - c_j||^2 / (2 b^2) = s (||y||^2 + ||z_j||^2) + sum_i (-2 s u_i) z_ji`,
//!   exact when d_j lies in span(U) (||y||^2 carries the part of y off the subspace).
//!   `s ||z_j||^2` is computed once, so a node costs r multiply-adds. The k-means centres of
//!   a quintic point-to-point motion lie in a plane (q_d = q0 + D p(t), qd_d = D p'(t): x is
//!   [q0, 0] + p [D, 0] + p' [0, D], and means of such points too): r = 2 instead of 12.
//!   U and r come from a Gram-Schmidt with pivoting at configure
//!   ([`RbfNetwork::init_in_place`]: `+ - * /` and the correctly rounded `sqrt_` in a fixed
//!   order, so host f32 and the MCU build the same bits), keeping a direction while some
//!   centre's residual exceeds [`SUBSPACE_TOL_EPS`]` * eps * max_j ||c_j||`. The centres are
//!   then projected onto m + span(U), each moving by at most that tolerance plus rounding
//!   (f32 default scenario: 3.7e-7 rad or rad/s, 1.4 eps max ||c_j||); [`RbfNetwork::centres`]
//!   returns the projected centres, which are the ones the step computes with. When r = 12
//!   (e.g. per-joint sinusoids of different frequencies) U = I and the loop is the old one:
//!   the same cost and bits as the expansion about m alone.
//!   Nodes are taken in blocks of [`LANES`]: a block's exponents are accumulated in
//!   registers (vectorised across the block's nodes on x86), then all N exponentials are
//!   taken in one loop. The rounding is relative to `|s| (||y||^2 + ||z_j||^2)` instead of
//!   to the exponent itself; with the width rule b = mean pairwise centre distance and x
//!   within the cloud of centres that is a few ulps of Phi (tested against the direct
//!   formula on `centres()`, f32: within 1e-6 relative);
//! - W is stored node-major (row j of W, the node's 6 weights, contiguous), and one sweep over
//!   it does the Euler step of the adaptive law of eq. (8) and computes W^T Phi
//!   ([`Weights::adapt_and_output_only`]). ||W||_F^2 for the projection of eq. (8) then
//!   follows from the previous step's output f_{k-1} = W_{k-1}^T a (a = Phi_{k-1},
//!   c = gamma dt s_{k-1}, `W_k = W_{k-1} + a c^T`):
//!   `||W_k||_F^2 = ||W_{k-1}||_F^2 + 2 c . f_{k-1} + ||a||^2 ||c||^2`, O(N) instead of a
//!   multiply-add per weight. The controller uses it only while a bound on its rounding
//!   proves ||W||_F <= W_max; otherwise [`Weights::adapt_and_output`] also accumulates
//!   ||W||_F^2 exactly and [`project_weights_and_output`] scales W back onto the ball, the new
//!   norm and the output in one sweep. Sums over nodes run in node order, one accumulator
//!   per joint; the six joint sums of ||W||_F^2 are combined as
//!   `((a0 + a2) + a4) + ((a1 + a3) + a5)`.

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
    /// that no exponent can reach the exp's flush threshold (`m4f.rs`).
    centre_term_min: T,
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

/// The subspace tolerance in units of the scalar's epsilon: a direction is kept while some
/// centre's residual (its distance from the span of the directions kept so far) exceeds
/// `SUBSPACE_TOL_EPS * eps * max_j ||c_j||`. The f32 cast of f64 centres that lie in a plane
/// leaves residuals of about `eps / 2 * ||c_j||` (the default scenario's f32 centres move by
/// at most 1.4 eps max ||c_j||, the rounding of `m + U z_j` included), so 16 leaves a wide
/// margin; it is also the bound on how far a centre moves when it is projected onto the
/// subspace (plus rounding).
pub const SUBSPACE_TOL_EPS: f64 = 16.0;

impl<T: Real, const N: usize> RbfNetwork<T, N> {
    /// Validating constructor: finite centres, positive finite width. The network is returned
    /// by value (N x 12 scalars); on a small stack use [`RbfNetwork::init_in_place`].
    /// The centres are projected onto their own affine subspace (see the module docs).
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
    /// uninitialised. Not on the real-time path (allocation-free; O(12 r N) work, r the rank).
    ///
    /// Finds U by Gram-Schmidt with pivoting on the deviations `d_j = c_j - m`: the next
    /// direction is that of the largest residual (ties: lowest j), orthogonalised twice
    /// against the directions kept, until every residual is at most
    /// [`SUBSPACE_TOL_EPS`]` * eps * max_j ||c_j||`. Only `+ - * /` and the correctly rounded
    /// `sqrt_` in fixed order: host and MCU build the same bits.
    pub fn init_in_place<'a>(slot: &'a mut MaybeUninit<Self>, centres: &[[T; RBF_INPUTS]; N], width: T) -> Result<&'a mut Self, RbfError> {
        Self::validate(centres, width)?;
        let p = slot.as_mut_ptr();
        // SAFETY: `p` points to writable memory for one Self; every field is written once
        // through a raw pointer before the slot is read (no reference to uninitialised memory
        // is made), the centres element by element ([[T; N]; 12] is contiguous: (k, j) at
        // k * N + j), the residuals of the pivoting written there first and then overwritten.
        unsafe {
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
            let n = T::c(N as f64);
            for m in mean.iter_mut() {
                *m /= n;
            }
            addr_of_mut!((*p).mean).write(mean);
            let c = addr_of_mut!((*p).centres_by_coord) as *mut T;
            let at = |k: usize, j: usize| c.add(k * N + j);
            // The residuals r_j, first d_j.
            for k in 0..RBF_INPUTS {
                for (j, cj) in centres.iter().enumerate() {
                    at(k, j).write(cj[k] - mean[k]);
                }
            }
            let tol = T::c(SUBSPACE_TOL_EPS) * T::default_epsilon() * scale.sqrt_();
            let tol_sq = tol * tol;
            let mut basis = [[T::zero(); RBF_INPUTS]; RBF_INPUTS];
            let mut rank = 0;
            while rank < RBF_INPUTS {
                let (mut best, mut best_sq) = (0, T::zero());
                for j in 0..N {
                    let mut a = T::zero();
                    for k in 0..RBF_INPUTS {
                        let v = *at(k, j);
                        a += v * v;
                    }
                    if a > best_sq {
                        best = j;
                        best_sq = a;
                    }
                }
                if best_sq <= tol_sq {
                    break;
                }
                let mut v: [T; RBF_INPUTS] = core::array::from_fn(|k| *at(k, best));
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
                        d += v[k] * *at(k, j);
                    }
                    for k in 0..RBF_INPUTS {
                        *at(k, j) -= d * v[k];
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
            let s = -T::one() / (T::c(2.0) * width * width);
            let e = addr_of_mut!((*p).centre_terms) as *mut T;
            let mut ct_min = T::zero();
            for (j, cj) in centres.iter().enumerate() {
                let d: [T; RBF_INPUTS] = core::array::from_fn(|k| cj[k] - mean[k]);
                let z: [T; RBF_INPUTS] = if rotated { core::array::from_fn(|i| if i < rank { dot(&basis[i], &d) } else { T::zero() }) } else { d };
                for (i, &zi) in z.iter().enumerate() {
                    at(i, j).write(zi);
                }
                let ct = s * squared_norm(&z);
                e.add(j).write(ct);
                if ct < ct_min {
                    ct_min = ct;
                }
            }
            addr_of_mut!((*p).centre_term_min).write(ct_min);
            addr_of_mut!((*p).basis).write(basis);
            addr_of_mut!((*p).rank).write(rank);
            addr_of_mut!((*p).rotated).write(rotated);
            addr_of_mut!((*p).width).write(width);
            addr_of_mut!((*p).neg_inv_2b2).write(s);
            Ok(slot.assume_init_mut())
        }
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

    /// `Phi(x)`, x = [q, qd], returned by value. Real-time safe; constant work.
    /// The controller uses [`RbfNetwork::activations_into`] (no N-vector copy).
    #[inline]
    pub fn activations(&self, q: &JointVec<T>, qd: &JointVec<T>) -> SVector<T, N> {
        let mut phi = SVector::zeros();
        self.activations_into(q, qd, &mut phi);
        phi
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
        // The exponentials in their own loop over all nodes (4-wide on x86 with AVX2), the
        // polynomial's constants held in registers. ||Phi||^2 on the way, in four partial
        // sums (node j into sum j mod 4), combined as (0 + 2) + (1 + 3).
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

impl<T: Real, const N: usize> RbfNetwork<T, N> {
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
    /// [`Weights::adapt`] with `phi_prev`, then `W^T phi` of the updated W, in one sweep over
    /// W, without ||W||_F^2 (the controller tracks it by the recurrence of the module docs).
    /// Bit for bit what `adapt`, then `output` give. Real-time safe.
    #[inline]
    pub fn adapt_and_output_only(&mut self, phi_prev: &SVector<T, N>, s: &JointVec<T>, gain_dt: T, phi: &SVector<T, N>) -> JointVec<T> {
        let (pp, phi): (&[T; N], &[T; N]) = (&phi_prev.data.0[0], &phi.data.0[0]);
        let c: [T; NJ] = core::array::from_fn(|k| gain_dt * s[k]);
        JointVec::from(T::adapt_rows_and_output(&mut self.rows, pp, phi, &c))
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
    let shrink = T::one() - T::default_epsilon() * T::c(4.0);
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
