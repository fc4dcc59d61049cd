//! Forward dynamics by the articulated-body algorithm (ABA; Featherstone, *Rigid Body Dynamics
//! Algorithms*, 2008, Table 7.1): `qdd = M(q)^-1 (tau - C(q, qd) qd - g(q))` in O(n), without
//! forming or factorising M. What the plant's integrator evaluates several times per
//! millisecond; the controller keeps the CRBA (it needs M itself, eq. 6).
//!
//! The model is preprocessed once ([`AbaModel::new`]): link inertias about the joint origins
//! and first moments `m c`. Joints classified [`JointFrame::X`]/`Y`/`Z` (axis `e_k`,
//! placement a rotation about it: every UR10 joint; see [`crate::model::JointFrame`]) move by
//! the plane rotation `X_i = R_k(theta0 + q_i)` and have the motion subspace `S = e_k`
//! (angular): a rotation of a 3-vector is 4 multiplications, of a symmetric 3x3 block 11, of
//! a general one 24 (instead of 9, 45 and 54), and `U = I^A S` is a column. Other joints take
//! the dense path. The result equals [`crate::dynamics::forward_dynamics`] (tested to 1e-10,
//! also with skew and negative axes) and Pinocchio's `aba` to 1e-9.
//!
//! Conventions are those of [`crate::dynamics`]: spatial vectors (linear, angular) in the
//! body frame at its origin, gravity as a base acceleration `-g`, armature `a_i` adds to the
//! joint's articulated inertia `D_i` (= adding `diag(a)` to M).
//!
//! Real-time safe: no allocation, no locks, no syscalls, no panics, constant work whatever
//! the input (non-finite inputs give non-finite outputs).

use crate::dynamics::{axis_angle_sc, axis_index, compose_sc, with_rot, AxisRot, DenseRot, JointRot, UR10_AXES};
use crate::model::JointFrame;
use crate::{JointVec, Mat3, Model, Real, Vec3, NJ};

/// One joint of the preprocessed model, in its joint frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AbaJoint<T: Real> {
    /// How the joint rotation is formed (from [`Model::frames`]).
    pub frame: JointFrame<T>,
    /// Rotation of the joint frame at q = 0 in the parent's frame (dense path only).
    pub placement_rotation: Mat3<T>,
    /// Unit axis in the joint frame (dense path only).
    pub axis: Vec3<T>,
    /// Origin of the joint frame in the parent's frame, m.
    pub trans: Vec3<T>,
    /// Which components of `trans` are non-zero (bit 0: x, 1: y, 2: z): the ABA's cross
    /// products with `trans` leave out the others (`Trans`). Derived by [`AbaModel::new`]:
    /// a changed `trans` needs a new model (or `0b111`, always correct).
    pub trans_mask: u8,
    /// Link mass, kg.
    pub mass: T,
    /// First moment `m c` (c: centre of mass in the joint frame), kg m.
    pub mass_com: Vec3<T>,
    /// Rotational inertia about the joint origin, joint-frame axes: `I_c + m (|c|^2 E - c c^T)`, kg m^2.
    pub inertia_origin: Mat3<T>,
    /// Armature (reflected rotor inertia), kg m^2.
    pub armature: T,
}

/// The model preprocessed for the ABA. Built once at configure ([`AbaModel::new`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AbaModel<T: Real> {
    /// Joints from the base outwards.
    pub joints: [AbaJoint<T>; NJ],
    /// Gravity in the base frame, m/s^2.
    pub gravity: Vec3<T>,
}

impl<T: Real> AbaModel<T> {
    /// Preprocesses `model` (joint axes must be unit vectors, as [`Model`] has them).
    /// Not real-time relevant (called once at configure).
    pub fn new(model: &Model<T>) -> Self {
        let joints = core::array::from_fn(|i| {
            let j = &model.joints[i];
            let c = j.com;
            let inertia_origin =
                j.inertia + (Mat3::identity() * c.norm_squared() - c * c.transpose()) * j.mass;
            AbaJoint {
                frame: model.frames()[i],
                placement_rotation: j.placement_rotation,
                axis: j.axis,
                trans: j.placement_translation,
                trans_mask: (0..3).map(|k| ((j.placement_translation[k] != T::zero()) as u8) << k).sum(),
                mass: j.mass,
                mass_com: c * j.mass,
                inertia_origin,
                armature: j.armature,
            }
        });
        AbaModel {
            joints,
            gravity: model.gravity,
        }
    }
}

/// A symmetric 3x3 matrix by its six entries (the linear-linear and angular-angular blocks
/// of an articulated inertia).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Sym3<T: Real> {
    xx: T,
    yy: T,
    zz: T,
    xy: T,
    xz: T,
    yz: T,
}

impl<T: Real> Sym3<T> {
    #[inline(always)]
    fn zero() -> Self {
        let z = T::zero();
        Sym3 {
            xx: z,
            yy: z,
            zz: z,
            xy: z,
            xz: z,
            yz: z,
        }
    }
    /// The symmetric part's entries of a matrix that is symmetric.
    #[inline(always)]
    fn from_mat(m: &Mat3<T>) -> Self {
        Sym3 {
            xx: m[(0, 0)],
            yy: m[(1, 1)],
            zz: m[(2, 2)],
            xy: m[(0, 1)],
            xz: m[(0, 2)],
            yz: m[(1, 2)],
        }
    }
    /// Column `k` (`k < 3`; a constant at every call site).
    #[inline(always)]
    fn col(&self, k: usize) -> Vec3<T> {
        match k {
            0 => Vec3::new(self.xx, self.xy, self.xz),
            1 => Vec3::new(self.xy, self.yy, self.yz),
            _ => Vec3::new(self.xz, self.yz, self.zz),
        }
    }
    /// `S v`.
    #[inline(always)]
    fn mul(&self, v: &Vec3<T>) -> Vec3<T> {
        Vec3::new(
            self.xx * v[0] + self.xy * v[1] + self.xz * v[2],
            self.xy * v[0] + self.yy * v[1] + self.yz * v[2],
            self.xz * v[0] + self.yz * v[1] + self.zz * v[2],
        )
    }
    /// Entry `(i, j)` (constants at every call site).
    #[inline(always)]
    fn at(&self, i: usize, j: usize) -> T {
        match (i.min(j), i.max(j)) {
            (0, 0) => self.xx,
            (1, 1) => self.yy,
            (2, 2) => self.zz,
            (0, 1) => self.xy,
            (0, 2) => self.xz,
            _ => self.yz,
        }
    }
    /// Sets entry `(i, j)` and `(j, i)`.
    #[inline(always)]
    fn set(&mut self, i: usize, j: usize, x: T) {
        match (i.min(j), i.max(j)) {
            (0, 0) => self.xx = x,
            (1, 1) => self.yy = x,
            (2, 2) => self.zz = x,
            (0, 1) => self.xy = x,
            (0, 2) => self.xz = x,
            _ => self.yz = x,
        }
    }
    /// `S - a b^T` where `a b^T` is symmetric (`a` parallel to `b`).
    #[inline(always)]
    fn sub_outer(&self, a: &Vec3<T>, b: &Vec3<T>) -> Self {
        Sym3 {
            xx: self.xx - a[0] * b[0],
            yy: self.yy - a[1] * b[1],
            zz: self.zz - a[2] * b[2],
            xy: self.xy - a[0] * b[1],
            xz: self.xz - a[0] * b[2],
            yz: self.yz - a[1] * b[2],
        }
    }
    #[inline(always)]
    fn add(&mut self, o: &Self) {
        self.xx += o.xx;
        self.yy += o.yy;
        self.zz += o.zz;
        self.xy += o.xy;
        self.xz += o.xz;
        self.yz += o.yz;
    }
    /// `R S R^T`.
    #[inline(always)]
    fn rotate(&self, r: &Mat3<T>) -> Self {
        // T = S R^T (columns t_j = S r_j, r_j the j-th row of R), then (R T)_ij for i <= j.
        let row = |i: usize| Vec3::new(r[(i, 0)], r[(i, 1)], r[(i, 2)]);
        let s_mul = |v: &Vec3<T>| {
            Vec3::new(
                self.xx * v[0] + self.xy * v[1] + self.xz * v[2],
                self.xy * v[0] + self.yy * v[1] + self.yz * v[2],
                self.xz * v[0] + self.yz * v[1] + self.zz * v[2],
            )
        };
        let (r0, r1, r2) = (row(0), row(1), row(2));
        let (t0, t1, t2) = (s_mul(&r0), s_mul(&r1), s_mul(&r2));
        Sym3 {
            xx: r0.dot(&t0),
            yy: r1.dot(&t1),
            zz: r2.dot(&t2),
            xy: r0.dot(&t1),
            xz: r0.dot(&t2),
            yz: r1.dot(&t2),
        }
    }
    /// `[p]x M` for a symmetric `M` (a general matrix).
    #[inline(always)]
    fn cross_left<const M: u8>(&self, p: &Trans<T, M>) -> Mat3<T> {
        let c0 = Vec3::new(self.xx, self.xy, self.xz);
        let c1 = Vec3::new(self.xy, self.yy, self.yz);
        let c2 = Vec3::new(self.xz, self.yz, self.zz);
        Mat3::from_columns(&[p.cross(&c0), p.cross(&c1), p.cross(&c2)])
    }
}

/// A joint translation `p` whose zero components are known at compile time (`M`: bit 0 x,
/// bit 1 y, bit 2 z non-zero; 7 = dense). The UR10's are all of one or two components (z, y,
/// yz, z, y, z), so its twelve cross products per joint and evaluation drop their products
/// with zero. Every remaining product and difference is the dense formula's, so a result
/// differs from the dense one at most in the sign of a zero (`-(a b)` for `0 - a b`), which no
/// later operation of the ABA turns into a different non-zero value (no division by, or
/// product with, an infinity). Tested against the dense `M = 7` path (bits) and the CRBA.
#[derive(Clone, Copy)]
pub(crate) struct Trans<T: Real, const M: u8>(Vec3<T>);

impl<T: Real, const M: u8> Trans<T, M> {
    #[inline(always)]
    fn product(&self, k: usize, x: T) -> Option<T> {
        (M & (1 << k) != 0).then(|| self.0[k] * x)
    }
    /// `p x v` (nalgebra's formula, without the zero products).
    #[inline(always)]
    fn cross(&self, v: &Vec3<T>) -> Vec3<T> {
        let m = |k, x| self.product(k, x);
        Vec3::new(diff(m(1, v[2]), m(2, v[1])), diff(m(2, v[0]), m(0, v[2])), diff(m(0, v[1]), m(1, v[0])))
    }
    /// `v x p`.
    #[inline(always)]
    fn rcross(&self, v: &Vec3<T>) -> Vec3<T> {
        let m = |k, x| self.product(k, x);
        Vec3::new(diff(m(2, v[1]), m(1, v[2])), diff(m(0, v[2]), m(2, v[0])), diff(m(1, v[0]), m(0, v[1])))
    }
}

/// `a - b` where an absent term is a zero product.
#[inline(always)]
fn diff<T: Real>(a: Option<T>, b: Option<T>) -> T {
    match (a, b) {
        (Some(a), Some(b)) => a - b,
        (Some(a), None) => a,
        (None, Some(b)) => -b,
        (None, None) => T::zero(),
    }
}

/// What the ABA needs of a joint rotation beyond [`JointRot`]: rotations of the articulated
/// inertia's blocks and the columns `U = I^A S`.
trait AbaRot<T: Real>: JointRot<T> {
    /// `X S X^T` for a symmetric `S`.
    fn rot_sym(&self, m: &Sym3<T>) -> Sym3<T>;
    /// `M S` for a symmetric `M`.
    fn sym_s(&self, m: &Sym3<T>) -> Vec3<T>;
    /// `M S` for a general `M`.
    fn mat_s(&self, m: &Mat3<T>) -> Vec3<T>;
}

impl<T: Real, const K: usize> AbaRot<T> for AxisRot<T, K> {
    #[inline(always)]
    fn rot_sym(&self, m: &Sym3<T>) -> Sym3<T> {
        let (a, b) = (Self::A, Self::B);
        let (s, c) = (self.s, self.c);
        let mut o = *m;
        // Column k: R (m_ak, m_bk) in the (a, b) plane; the (a, b) block: R2 M2 R2^T.
        let (mka, mkb) = (m.at(K, a), m.at(K, b));
        o.set(K, a, c * mka - s * mkb);
        o.set(K, b, s * mka + c * mkb);
        let (maa, mbb, mab) = (m.at(a, a), m.at(b, b), m.at(a, b));
        let (cc, ss, cs) = (c * c, s * s, c * s);
        let cs2 = cs + cs;
        o.set(a, a, cc * maa + ss * mbb - cs2 * mab);
        o.set(b, b, ss * maa + cc * mbb + cs2 * mab);
        o.set(a, b, cs * (maa - mbb) + (cc - ss) * mab);
        o
    }
    #[inline(always)]
    fn sym_s(&self, m: &Sym3<T>) -> Vec3<T> {
        m.col(K)
    }
    #[inline(always)]
    fn mat_s(&self, m: &Mat3<T>) -> Vec3<T> {
        m.column(K).into_owned()
    }
}

impl<T: Real> AbaRot<T> for DenseRot<T> {
    #[inline(always)]
    fn rot_sym(&self, m: &Sym3<T>) -> Sym3<T> {
        m.rotate(&self.r)
    }
    #[inline(always)]
    fn sym_s(&self, m: &Sym3<T>) -> Vec3<T> {
        m.mul(&self.axis)
    }
    #[inline(always)]
    fn mat_s(&self, m: &Mat3<T>) -> Vec3<T> {
        m * self.axis
    }
}

/// [`with_rot`] for joint `$i` of an [`AbaModel`] with the rotations of this call.
macro_rules! aba_rot {
    ($model:expr, $ws:expr, $i:expr, |$x:ident| $body:expr) => {
        with_rot!(
            $model.joints[$i].frame,
            $ws.sc[$i],
            $ws.rot[$i],
            $model.joints[$i].axis,
            |$x| $body
        )
    };
    ($model:expr, $ws:expr, $i:expr, |$x:ident, $p:ident| $body:expr) => {
        match $model.joints[$i].trans_mask {
            0b100 => {
                let $p = Trans::<T, 0b100>($model.joints[$i].trans);
                aba_rot!($model, $ws, $i, |$x| $body)
            }
            0b010 => {
                let $p = Trans::<T, 0b010>($model.joints[$i].trans);
                aba_rot!($model, $ws, $i, |$x| $body)
            }
            0b110 => {
                let $p = Trans::<T, 0b110>($model.joints[$i].trans);
                aba_rot!($model, $ws, $i, |$x| $body)
            }
            _ => {
                let $p = Trans::<T, 0b111>($model.joints[$i].trans);
                aba_rot!($model, $ws, $i, |$x| $body)
            }
        }
    };
}

/// Preallocated data of the ABA. Create once, reuse every call.
#[derive(Clone, Debug)]
pub struct AbaWorkspace<T: Real> {
    // Joint rotations: (sin, cos) of X/Y/Z joints, the matrix of General ones.
    sc: [(T, T); NJ],
    rot: [Mat3<T>; NJ],
    // Velocity-product accelerations c_i (linear, angular).
    c_lin: [Vec3<T>; NJ],
    c_ang: [Vec3<T>; NJ],
    // Articulated inertias [[a, b], [b^T, cc]] and bias forces (linear, angular).
    ia_a: [Sym3<T>; NJ],
    ia_b: [Mat3<T>; NJ],
    ia_c: [Sym3<T>; NJ],
    pa_lin: [Vec3<T>; NJ],
    pa_ang: [Vec3<T>; NJ],
    // U_i = I^A_i S_i (linear, angular), 1 / D_i, u_i.
    u_lin: [Vec3<T>; NJ],
    u_ang: [Vec3<T>; NJ],
    dinv: [T; NJ],
    u: [T; NJ],
}

impl<T: Real> Default for AbaWorkspace<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real> AbaWorkspace<T> {
    /// A zeroed workspace. Real-time safe (stack only), but meant to be created at configure.
    pub fn new() -> Self {
        let z3 = Vec3::zeros();
        let m3 = Mat3::zeros();
        AbaWorkspace {
            sc: [(T::zero(), T::one()); NJ],
            rot: [m3; NJ],
            c_lin: [z3; NJ],
            c_ang: [z3; NJ],
            ia_a: [Sym3::zero(); NJ],
            ia_b: [m3; NJ],
            ia_c: [Sym3::zero(); NJ],
            pa_lin: [z3; NJ],
            pa_ang: [z3; NJ],
            u_lin: [z3; NJ],
            u_ang: [z3; NJ],
            dinv: [T::zero(); NJ],
            u: [T::zero(); NJ],
        }
    }
}

/// `[p]x M`: the cross product of `p` with each column of `m`.
#[inline(always)]
fn cross_mat<T: Real, const M: u8>(p: &Trans<T, M>, m: &Mat3<T>) -> Mat3<T> {
    Mat3::from_columns(&[
        p.cross(&m.column(0).into_owned()),
        p.cross(&m.column(1).into_owned()),
        p.cross(&m.column(2).into_owned()),
    ])
}

/// Forward dynamics `qdd = M(q)^-1 (tau - C(q, qd) qd - g(q))`, rad/s^2 (armature included),
/// by the ABA. Non-finite inputs give non-finite outputs; a non-positive articulated inertia
/// `D_i` (impossible for a physical model) gives a non-finite result too. Real-time safe.
pub fn aba<T: Real>(
    model: &AbaModel<T>,
    ws: &mut AbaWorkspace<T>,
    q: &JointVec<T>,
    qd: &JointVec<T>,
    tau: &JointVec<T>,
) -> JointVec<T> {
    aba_sin_cos(model, ws, &joint_sin_cos(q), qd, tau)
}

/// `(sin q_i, cos q_i)` of every joint, as [`aba_sin_cos`] takes them. Real-time safe.
#[inline]
pub fn joint_sin_cos<T: Real>(q: &JointVec<T>) -> [(T, T); NJ] {
    T::sin_cos_joints(&(*q).into())
}

/// [`aba`] at the configuration whose joint angles have the sines and cosines `sc`
/// (`sc[i] = (sin q_i, cos q_i)`): for a caller that has them already (the plant's
/// Runge-Kutta stages, `rbfst_plant`). `aba(q)` is `aba_sin_cos(joint_sin_cos(q))` to the
/// bit. Real-time safe.
pub fn aba_sin_cos<T: Real>(
    model: &AbaModel<T>,
    ws: &mut AbaWorkspace<T>,
    sc: &[(T, T); NJ],
    qd: &JointVec<T>,
    tau: &JointVec<T>,
) -> JointVec<T> {
    T::aba_kernel(model, ws, sc, qd, tau)
}

/// The body of [`aba_sin_cos`], inlined into each build of it ([`Real::aba_kernel`]: the f64
/// build on x86-64 compiles it for AVX2 too). Real-time safe.
#[inline(always)]
pub fn aba_sin_cos_body<T: Real>(
    model: &AbaModel<T>,
    ws: &mut AbaWorkspace<T>,
    sc: &[(T, T); NJ],
    qd: &JointVec<T>,
    tau: &JointVec<T>,
) -> JointVec<T> {
    for i in 0..NJ {
        let j = &model.joints[i];
        let (s, c) = sc[i];
        match j.frame {
            // (sin, cos) of theta0 + q: the entries of R_k(theta0) R_k(q).
            JointFrame::X { c0, s0 } | JointFrame::Y { c0, s0 } | JointFrame::Z { c0, s0 } => {
                ws.sc[i] = compose_sc(c0, s0, s, c)
            }
            JointFrame::General => {
                ws.rot[i] = j.placement_rotation * axis_angle_sc(&j.axis, s, c)
            }
        }
    }
    if has_ur10_joint_kinds(model) {
        return aba_ur10_kinds(model, ws, qd, tau);
    }
    // Pass 1, outwards.
    let mut v_p = Vec3::zeros();
    let mut w_p = Vec3::zeros();
    for i in 0..NJ {
        aba_rot!(model, ws, i, |x, p| aba_pass1(
            &x,
            &p,
            &model.joints[i],
            ws,
            i,
            &mut v_p,
            &mut w_p,
            qd[i]
        ));
    }
    // Pass 2, inwards.
    for i in (0..NJ).rev() {
        aba_rot!(model, ws, i, |x, p| aba_pass2::<T, _, _, 3>(&x, &p, model, ws, i, tau[i]));
    }
    // Pass 3, outwards: accelerations.
    let mut a_p = -model.gravity;
    let mut alpha_p = Vec3::zeros();
    let mut qdd = JointVec::zeros();
    for i in 0..NJ {
        qdd[i] = aba_rot!(model, ws, i, |x, p| aba_pass3(
            &x,
            &p,
            ws,
            i,
            &mut a_p,
            &mut alpha_p
        ));
    }
    qdd
}

/// The UR10's joint kinds: axis index ([`crate::dynamics::UR10_AXES`]) and translation
/// sparsity ([`AbaJoint::trans_mask`]), joint by joint.
const UR10_TRANS_MASKS: [u8; NJ] = [0b100, 0b010, 0b110, 0b100, 0b010, 0b100];

/// Whether every joint of `model` is of the UR10's kind at its place (checked on each call:
/// twelve comparisons instead of eighteen dispatches on the joint kinds).
#[inline(always)]
fn has_ur10_joint_kinds<T: Real>(model: &AbaModel<T>) -> bool {
    (0..NJ).all(|i| {
        let j = &model.joints[i];
        axis_index(&j.frame) == UR10_AXES[i] && j.trans_mask == UR10_TRANS_MASKS[i]
    })
}

/// Passes 1-3 of [`aba_sin_cos`] for a model with the UR10's joint kinds
/// ([`has_ur10_joint_kinds`]), unrolled with each joint's kind known at compile time: the
/// same functions with the same arguments as the loops' (so the same bits), without the
/// per-joint dispatch. `ws.sc` must hold the joint rotations.
#[inline(always)]
fn aba_ur10_kinds<T: Real>(model: &AbaModel<T>, ws: &mut AbaWorkspace<T>, qd: &JointVec<T>, tau: &JointVec<T>) -> JointVec<T> {
    #[inline(always)]
    fn p1<T: Real, const K: usize, const M: u8>(model: &AbaModel<T>, ws: &mut AbaWorkspace<T>, i: usize, v_p: &mut Vec3<T>, w_p: &mut Vec3<T>, qd: T) {
        debug_assert!(UR10_AXES[i] == K && UR10_TRANS_MASKS[i] == M);
        let (x, p) = (AxisRot::<T, K>::new(ws.sc[i]), Trans::<T, M>(model.joints[i].trans));
        aba_pass1(&x, &p, &model.joints[i], ws, i, v_p, w_p, qd)
    }
    #[inline(always)]
    fn p2<T: Real, const K: usize, const M: u8, const PARENT_K: usize>(model: &AbaModel<T>, ws: &mut AbaWorkspace<T>, i: usize, tau: T) {
        let (x, p) = (AxisRot::<T, K>::new(ws.sc[i]), Trans::<T, M>(model.joints[i].trans));
        aba_pass2::<T, _, M, PARENT_K>(&x, &p, model, ws, i, tau)
    }
    #[inline(always)]
    fn p3<T: Real, const K: usize, const M: u8>(model: &AbaModel<T>, ws: &AbaWorkspace<T>, i: usize, a_p: &mut Vec3<T>, alpha_p: &mut Vec3<T>) -> T {
        let (x, p) = (AxisRot::<T, K>::new(ws.sc[i]), Trans::<T, M>(model.joints[i].trans));
        aba_pass3(&x, &p, ws, i, a_p, alpha_p)
    }
    let (mut v_p, mut w_p) = (Vec3::zeros(), Vec3::zeros());
    p1::<T, 2, 0b100>(model, ws, 0, &mut v_p, &mut w_p, qd[0]);
    p1::<T, 1, 0b010>(model, ws, 1, &mut v_p, &mut w_p, qd[1]);
    p1::<T, 1, 0b110>(model, ws, 2, &mut v_p, &mut w_p, qd[2]);
    p1::<T, 1, 0b100>(model, ws, 3, &mut v_p, &mut w_p, qd[3]);
    p1::<T, 2, 0b010>(model, ws, 4, &mut v_p, &mut w_p, qd[4]);
    p1::<T, 1, 0b100>(model, ws, 5, &mut v_p, &mut w_p, qd[5]);
    // (PARENT_K 3: the parent's whole articulated inertia; joint 1's parent is the root.)
    p2::<T, 1, 0b100, 3>(model, ws, 5, tau[5]);
    p2::<T, 2, 0b010, 3>(model, ws, 4, tau[4]);
    p2::<T, 1, 0b100, 3>(model, ws, 3, tau[3]);
    p2::<T, 1, 0b110, 3>(model, ws, 2, tau[2]);
    p2::<T, 1, 0b010, { UR10_AXES[0] }>(model, ws, 1, tau[1]);
    p2::<T, 2, 0b100, 3>(model, ws, 0, tau[0]);
    let (mut a_p, mut alpha_p) = (-model.gravity, Vec3::zeros());
    let mut qdd = JointVec::zeros();
    qdd[0] = p3::<T, 2, 0b100>(model, ws, 0, &mut a_p, &mut alpha_p);
    qdd[1] = p3::<T, 1, 0b010>(model, ws, 1, &mut a_p, &mut alpha_p);
    qdd[2] = p3::<T, 1, 0b110>(model, ws, 2, &mut a_p, &mut alpha_p);
    qdd[3] = p3::<T, 1, 0b100>(model, ws, 3, &mut a_p, &mut alpha_p);
    qdd[4] = p3::<T, 2, 0b010>(model, ws, 4, &mut a_p, &mut alpha_p);
    qdd[5] = p3::<T, 1, 0b100>(model, ws, 5, &mut a_p, &mut alpha_p);
    qdd
}

/// Pass 1 at joint `i`: velocity, velocity-product acceleration, rigid-body inertia and bias
/// force (Table 7.1, first loop).
#[inline(always)]
fn aba_pass1<T: Real, R: AbaRot<T>, const M: u8>(
    x: &R,
    p: &Trans<T, M>,
    j: &AbaJoint<T>,
    ws: &mut AbaWorkspace<T>,
    i: usize,
    v_p: &mut Vec3<T>,
    w_p: &mut Vec3<T>,
    qd: T,
) {
    let w = x.rot_t(w_p) + x.s(qd);
    let v = x.rot_t(&(*v_p + p.rcross(w_p)));
    // c = v x (S qd) with S = (0, axis): (v x axis qd, w x axis qd).
    ws.c_lin[i] = x.cross_s(&v, qd);
    ws.c_ang[i] = x.cross_s(&w, qd);
    // h = I v: linear m v - mc x w, angular mc x v + I_o w.
    let m = j.mass;
    let mc = j.mass_com;
    let h_lin = v * m - mc.cross(&w);
    let h_ang = mc.cross(&v) + j.inertia_origin * w;
    // p = v x* h = (w x h_lin, w x h_ang + v x h_lin).
    ws.pa_lin[i] = w.cross(&h_lin);
    ws.pa_ang[i] = w.cross(&h_ang) + v.cross(&h_lin);
    // The rigid-body inertia I is not stored here: pass 2 adds it where it needs it
    // ([`rigid_inertia`]), saving 21 stores per joint.
    *v_p = v;
    *w_p = w;
}

/// The body's rigid-body inertia about its joint origin, `I = [[m E, -[mc]x], [[mc]x, I_o]]`,
/// as the blocks `(a, b, c)` of an articulated inertia.
#[inline(always)]
fn rigid_inertia<T: Real>(j: &AbaJoint<T>) -> (Sym3<T>, Mat3<T>, Sym3<T>) {
    let (z, m, mc) = (T::zero(), j.mass, j.mass_com);
    (
        Sym3 {
            xx: m,
            yy: m,
            zz: m,
            xy: z,
            xz: z,
            yz: z,
        },
        Mat3::new(z, mc[2], -mc[1], -mc[2], z, mc[0], mc[1], -mc[0], z),
        Sym3::from_mat(&j.inertia_origin),
    )
}

/// Pass 2 at joint `i`: `U`, `D`, `u`, and the articulated inertia and bias force added to the
/// parent's (Table 7.1, second loop). The workspace's `ia_*[i]` hold `I^A_i` once joint `i + 1`
/// has passed (the rigid-body inertia plus the child's share); the last body's is its
/// rigid-body inertia.
#[inline(always)]
fn aba_pass2<T: Real, R: AbaRot<T>, const M: u8, const PARENT_K: usize>(
    x: &R,
    p: &Trans<T, M>,
    model: &AbaModel<T>,
    ws: &mut AbaWorkspace<T>,
    i: usize,
    tau: T,
) {
    let (a, b, cc) = if i + 1 == NJ { rigid_inertia(&model.joints[i]) } else { (ws.ia_a[i], ws.ia_b[i], ws.ia_c[i]) };
    // U = I^A S, D = S^T U + armature, u = tau - S^T p^A.
    let u_lin = x.mat_s(&b);
    let u_ang = x.sym_s(&cc);
    let d = x.s_dot(&u_ang) + model.joints[i].armature;
    let u = tau - x.s_dot(&ws.pa_ang[i]);
    ws.u_lin[i] = u_lin;
    ws.u_ang[i] = u_ang;
    // 1 / D once: pass 2 scales U by it, pass 3 multiplies by it (off pass 3's chain).
    let dinv = T::one() / d;
    ws.dinv[i] = dinv;
    ws.u[i] = u;
    if i == 0 {
        return;
    }
    // I^a = I^A - U U^T / D.
    let ul_s = u_lin * dinv;
    let ua_s = u_ang * dinv;
    let a = a.sub_outer(&ul_s, &u_lin);
    let b = b - ul_s * u_ang.transpose();
    let cc = cc.sub_outer(&ua_s, &u_ang);
    // p^a = p^A + I^a c + U u / D.
    let (cl, ca) = (ws.c_lin[i], ws.c_ang[i]);
    let pl = ws.pa_lin[i] + a.mul(&cl) + b * ca + ul_s * u;
    let pn = ws.pa_ang[i] + b.tr_mul(&cl) + cc.mul(&ca) + ua_s * u;
    // To the parent: rotate by X, then move the origin by p (X^T I X, X^T f):
    // A' = A_r, B' = B_r - A_r [p]x = B_r + ([p]x A_r)^T,
    // C' = C_r + [p]x B_r + ([p]x B_r)^T - [p]x A_r [p]x, with -[p]x A_r [p]x = [p]x ([p]x A_r)^T.
    let ar = x.rot_sym(&a);
    let br = x.rot_mat(&b);
    let cr = x.rot_sym(&cc);
    let k = ar.cross_left(p); // [p]x A_r
    let l = cross_mat(p, &br); // [p]x B_r
                                // m = [p]x K^T: entry (i, j) = (p x K^T e_j)_i, K^T e_j = row j of K; only i <= j.
    let krow = |r: usize| Vec3::new(k[(r, 0)], k[(r, 1)], k[(r, 2)]);
    let (m0, m1, m2) = (p.cross(&krow(0)), p.cross(&krow(1)), p.cross(&krow(2)));
    let two = T::one() + T::one();
    let c_new = Sym3 {
        xx: cr.xx + l[(0, 0)] * two + m0[0],
        yy: cr.yy + l[(1, 1)] * two + m1[1],
        zz: cr.zz + l[(2, 2)] * two + m2[2],
        xy: cr.xy + l[(0, 1)] + l[(1, 0)] + m1[0],
        xz: cr.xz + l[(0, 2)] + l[(2, 0)] + m2[0],
        yz: cr.yz + l[(1, 2)] + l[(2, 1)] + m2[1],
    };
    // I^A of the parent: its rigid-body inertia plus this share (a serial chain: one child).
    let (mut pa, pb, mut pc) = rigid_inertia(&model.joints[i - 1]);
    let fl = x.rot(&pl);
    if PARENT_K < 3 {
        // The parent is the root, its axis e_PARENT_K: its pass 2 reads only column PARENT_K
        // of the blocks b and c and component PARENT_K of the angular bias force, and pass 3
        // none of them (`U`, `D`, `u` carry it). Only those entries are formed and stored,
        // each by the same operations as below (so the same bits); the compiler drops the
        // rest (the block a, two thirds of b and c, the linear bias force).
        debug_assert!(i == 1);
        let kp = PARENT_K;
        ws.ia_b[0].set_column(kp, &(pb + (br + k.transpose())).column(kp));
        for r in 0..3 {
            ws.ia_c[0].set(r, kp, pc.at(r, kp) + c_new.at(r, kp));
        }
        ws.pa_ang[0][kp] += (x.rot(&pn) + p.cross(&fl))[kp];
        return;
    }
    pa.add(&ar);
    pc.add(&c_new);
    ws.ia_a[i - 1] = pa;
    ws.ia_b[i - 1] = pb + (br + k.transpose());
    ws.ia_c[i - 1] = pc;
    ws.pa_lin[i - 1] += fl;
    ws.pa_ang[i - 1] += x.rot(&pn) + p.cross(&fl);
}

/// Pass 3 at joint `i`: the joint acceleration and the body's (Table 7.1, third loop).
#[inline(always)]
fn aba_pass3<T: Real, R: AbaRot<T>, const M: u8>(
    x: &R,
    p: &Trans<T, M>,
    ws: &AbaWorkspace<T>,
    i: usize,
    a_p: &mut Vec3<T>,
    alpha_p: &mut Vec3<T>,
) -> T {
    let a = x.rot_t(&(*a_p + p.rcross(alpha_p))) + ws.c_lin[i];
    let alpha = x.rot_t(alpha_p) + ws.c_ang[i];
    let qdd = (ws.u[i] - ws.u_lin[i].dot(&a) - ws.u_ang[i].dot(&alpha)) * ws.dinv[i];
    *a_p = a;
    *alpha_p = alpha + x.s(qdd);
    qdd
}
