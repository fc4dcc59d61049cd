//! Rigid-body dynamics of a serial chain of revolute joints, in the core's scalar:
//! forward kinematics, RNEA (inverse dynamics, `nle`, gravity), CRBA (joint-space inertia,
//! armature included) and forward dynamics (Cholesky solve of M).
//!
//! Conventions are Pinocchio's: each joint frame is `parent * placement * Rot(axis, q)`;
//! spatial vectors are (linear, angular) expressed in the body frame at its origin;
//! gravity enters RNEA as a base acceleration `-g`.
//!
//! Joints classified [`JointFrame::X`]/`Y`/`Z` at configure (axis `e_k`, placement a rotation
//! about it: every UR10 joint) are applied as plane rotations `R_k(theta0 + q)` (4
//! multiplications per 3-vector instead of 9, `v x S` a swap, no 3x3 products to form the
//! joint rotation); other joints take the dense path. The specialised formulas are the dense
//! ones with the exact zeros and ones of `P` and `Rot(e_k, q)` dropped.
//!
//! Every function here is real-time safe: no allocation, no locks, no syscalls, no panics,
//! constant work whatever the input (non-finite inputs give non-finite outputs; callers
//! check, see [`crate::controller`]).

use crate::model::JointFrame;
use crate::{JointMat, JointVec, Mat3, Model, Real, Vec3, NJ};
use nalgebra::Cholesky;

/// Preallocated data for the algorithms (Pinocchio's `Data`). Create once, reuse every cycle.
#[derive(Clone, Debug)]
pub struct Workspace<T: Real> {
    /// Rotation of joint frame i in its parent's frame at the current q. Filled for every
    /// joint by [`joint_placements`] and [`forward_kinematics`]; RNEA and CRBA fill it only for
    /// [`JointFrame::General`] joints (the others use `(sin, cos)` of their plane rotation).
    pub rot: [Mat3<T>; NJ],
    /// Origin of joint frame i in its parent's frame, m (filled by [`joint_placements`]).
    pub trans: [Vec3<T>; NJ],
    /// Rotation of joint frame i in the world (base) frame.
    pub world_rot: [Mat3<T>; NJ],
    /// Origin of joint frame i in the world frame, m.
    pub world_pos: [Vec3<T>; NJ],
    // (sin, cos) of the plane rotation R_k(theta0 + q_i) of X/Y/Z joints.
    sc: [(T, T); NJ],
    // RNEA scratch: body forces (linear, moment), in the joint frames.
    f: [Vec3<T>; NJ],
    n: [Vec3<T>; NJ],
    // CRBA scratch: composite mass, com and inertia about the com, in joint frames.
    cm: [T; NJ],
    cc: [Vec3<T>; NJ],
    ci: [Mat3<T>; NJ],
}

impl<T: Real> Default for Workspace<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real> Workspace<T> {
    /// A zeroed workspace. Real-time safe (stack only), but meant to be created at configure.
    pub fn new() -> Self {
        let z3 = Vec3::zeros();
        let i3 = Mat3::identity();
        Workspace {
            rot: [i3; NJ],
            trans: [z3; NJ],
            world_rot: [i3; NJ],
            world_pos: [z3; NJ],
            sc: [(T::zero(), T::one()); NJ],
            f: [z3; NJ],
            n: [z3; NJ],
            cm: [T::zero(); NJ],
            cc: [z3; NJ],
            ci: [Mat3::zeros(); NJ],
        }
    }
}

/// Rotation by `angle` about the unit `axis` (Rodrigues, written out:
/// `R = c I + s [k]x + (1 - c) k k^T`).
/// Also the ABA's dense path ([`crate::aba`]).
#[inline]
pub(crate) fn axis_angle<T: Real>(k: &Vec3<T>, angle: T) -> Mat3<T> {
    let (s, c) = angle.sin_cos_();
    axis_angle_sc(k, s, c)
}

/// [`axis_angle`] from the angle's `(sin, cos)`.
#[inline]
pub(crate) fn axis_angle_sc<T: Real>(k: &Vec3<T>, s: T, c: T) -> Mat3<T> {
    let v = T::one() - c;
    let (x, y, z) = (k[0], k[1], k[2]);
    Mat3::new(
        c + v * x * x,
        v * x * y - s * z,
        v * x * z + s * y,
        v * x * y + s * z,
        c + v * y * y,
        v * y * z - s * x,
        v * x * z - s * y,
        v * y * z + s * x,
        c + v * z * z,
    )
}

/// A joint rotation `X` (child frame in its parent's frame) at the current q, and its motion
/// subspace `S` (the unit axis), as the algorithms apply them.
pub(crate) trait JointRot<T: Real> {
    /// `X v`.
    fn rot(&self, v: &Vec3<T>) -> Vec3<T>;
    /// `X^T v`.
    fn rot_t(&self, v: &Vec3<T>) -> Vec3<T>;
    /// `S x`.
    fn s(&self, x: T) -> Vec3<T>;
    /// `S^T f`.
    fn s_dot(&self, f: &Vec3<T>) -> T;
    /// `v x (S x)`.
    fn cross_s(&self, v: &Vec3<T>, x: T) -> Vec3<T>;
    /// `X M X^T`.
    fn rot_mat(&self, m: &Mat3<T>) -> Mat3<T>;
}

/// `R_k(phi)`, the plane rotation about `e_K` (`(K, A, B)` cyclic) with `(sin, cos) = (s, c)`.
#[derive(Clone, Copy)]
pub(crate) struct AxisRot<T: Real, const K: usize> {
    pub(crate) s: T,
    pub(crate) c: T,
}

impl<T: Real, const K: usize> AxisRot<T, K> {
    pub(crate) const A: usize = (K + 1) % 3;
    pub(crate) const B: usize = (K + 2) % 3;
    #[inline(always)]
    pub(crate) fn new(sc: (T, T)) -> Self {
        AxisRot { s: sc.0, c: sc.1 }
    }
}

impl<T: Real, const K: usize> JointRot<T> for AxisRot<T, K> {
    #[inline(always)]
    fn rot(&self, v: &Vec3<T>) -> Vec3<T> {
        let mut o = *v;
        o[Self::A] = self.c * v[Self::A] - self.s * v[Self::B];
        o[Self::B] = self.s * v[Self::A] + self.c * v[Self::B];
        o
    }
    #[inline(always)]
    fn rot_t(&self, v: &Vec3<T>) -> Vec3<T> {
        let mut o = *v;
        o[Self::A] = self.c * v[Self::A] + self.s * v[Self::B];
        o[Self::B] = self.c * v[Self::B] - self.s * v[Self::A];
        o
    }
    #[inline(always)]
    fn s(&self, x: T) -> Vec3<T> {
        let mut o = Vec3::zeros();
        o[K] = x;
        o
    }
    #[inline(always)]
    fn s_dot(&self, f: &Vec3<T>) -> T {
        f[K]
    }
    #[inline(always)]
    fn cross_s(&self, v: &Vec3<T>, x: T) -> Vec3<T> {
        // v x e_K = e_A v_B - e_B v_A.
        let mut o = Vec3::zeros();
        o[Self::A] = v[Self::B] * x;
        o[Self::B] = -(v[Self::A] * x);
        o
    }
    #[inline(always)]
    fn rot_mat(&self, m: &Mat3<T>) -> Mat3<T> {
        // X M (columns rotated), then (X (X M)^T)^T.
        let xm = Mat3::from_columns(&[
            self.rot(&m.column(0).into_owned()),
            self.rot(&m.column(1).into_owned()),
            self.rot(&m.column(2).into_owned()),
        ]);
        let t = xm.transpose();
        Mat3::from_columns(&[
            self.rot(&t.column(0).into_owned()),
            self.rot(&t.column(1).into_owned()),
            self.rot(&t.column(2).into_owned()),
        ])
        .transpose()
    }
}

/// The dense rotation of a [`JointFrame::General`] joint.
pub(crate) struct DenseRot<T: Real> {
    pub(crate) r: Mat3<T>,
    pub(crate) axis: Vec3<T>,
}

impl<T: Real> JointRot<T> for DenseRot<T> {
    #[inline(always)]
    fn rot(&self, v: &Vec3<T>) -> Vec3<T> {
        self.r * v
    }
    #[inline(always)]
    fn rot_t(&self, v: &Vec3<T>) -> Vec3<T> {
        self.r.tr_mul(v)
    }
    #[inline(always)]
    fn s(&self, x: T) -> Vec3<T> {
        self.axis * x
    }
    #[inline(always)]
    fn s_dot(&self, f: &Vec3<T>) -> T {
        self.axis.dot(f)
    }
    #[inline(always)]
    fn cross_s(&self, v: &Vec3<T>, x: T) -> Vec3<T> {
        v.cross(&(self.axis * x))
    }
    #[inline(always)]
    fn rot_mat(&self, m: &Mat3<T>) -> Mat3<T> {
        self.r * m * self.r.transpose()
    }
}

/// Runs `$body` with `$x` bound to a joint's rotation at the current q, given its frame
/// classification, `(sin, cos)` (X/Y/Z) and dense rotation and axis (General): one match per
/// joint, the body monomorphised per kind.
macro_rules! with_rot {
    ($frame:expr, $sc:expr, $rot:expr, $axis:expr, |$x:ident| $body:expr) => {
        match $frame {
            $crate::model::JointFrame::X { .. } => {
                let $x = $crate::dynamics::AxisRot::<T, 0>::new($sc);
                $body
            }
            $crate::model::JointFrame::Y { .. } => {
                let $x = $crate::dynamics::AxisRot::<T, 1>::new($sc);
                $body
            }
            $crate::model::JointFrame::Z { .. } => {
                let $x = $crate::dynamics::AxisRot::<T, 2>::new($sc);
                $body
            }
            $crate::model::JointFrame::General => {
                let $x = $crate::dynamics::DenseRot {
                    r: $rot,
                    axis: $axis,
                };
                $body
            }
        }
    };
}
pub(crate) use with_rot;

/// [`with_rot`] for joint `$i` of a [`Model`] whose rotations [`joint_rotations`] filled.
macro_rules! joint_rot {
    ($model:expr, $ws:expr, $i:expr, |$x:ident| $body:expr) => {
        with_rot!(
            $model.frames()[$i],
            $ws.sc[$i],
            $ws.rot[$i],
            $model.joints[$i].axis,
            |$x| $body
        )
    };
}

/// `(sin, cos)` of `theta0 + q` from `(c0, s0)` and `q`'s `(s, c)`: the entries of
/// `R_k(theta0) R_k(q)`, formed exactly as the dense product forms them.
#[inline(always)]
pub(crate) fn compose_sc<T: Real>(c0: T, s0: T, s: T, c: T) -> (T, T) {
    (s0 * c + c0 * s, c0 * c - s0 * s)
}

/// What RNEA and CRBA need of the joint rotations at `q`: `ws.sc` of X/Y/Z joints, `ws.rot`
/// of General ones. Real-time safe.
#[inline(always)]
fn joint_rotations<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) {
    // On x86-64 all six at once: [`Real::sin_cos_joints`] (libm's bits, four per AVX2
    // register). Elsewhere joint by joint, interleaved with the composition: the same bits,
    // 73 Cortex-M4 cycles per step fewer than forming all six first (tools/mcu/run-qemu).
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    let sc = T::sin_cos_joints(&(*q).into());
    for i in 0..NJ {
        match model.frames()[i] {
            JointFrame::X { c0, s0 } | JointFrame::Y { c0, s0 } | JointFrame::Z { c0, s0 } => {
                #[cfg(all(feature = "std", target_arch = "x86_64"))]
                let (s, c) = sc[i];
                #[cfg(not(all(feature = "std", target_arch = "x86_64")))]
                let (s, c) = q[i].sin_cos_();
                ws.sc[i] = compose_sc(c0, s0, s, c)
            }
            JointFrame::General => {
                let j = &model.joints[i];
                ws.rot[i] = j.placement_rotation * axis_angle(&j.axis, q[i]);
            }
        }
    }
}

/// The dense matrix of joint `i`'s rotation, from [`joint_rotations`]' result.
#[inline(always)]
fn rot_matrix<T: Real>(model: &Model<T>, ws: &Workspace<T>, i: usize) -> Mat3<T> {
    let (s, c) = ws.sc[i];
    let (o, z) = (T::one(), T::zero());
    match model.frames()[i] {
        JointFrame::X { .. } => Mat3::new(o, z, z, z, c, -s, z, s, c),
        JointFrame::Y { .. } => Mat3::new(c, z, s, z, o, z, -s, z, c),
        JointFrame::Z { .. } => Mat3::new(c, -s, z, s, c, z, z, z, o),
        JointFrame::General => ws.rot[i],
    }
}

/// Joint placements relative to their parents at configuration `q`: fills `ws.rot` and
/// `ws.trans`. Real-time safe.
#[inline]
pub fn joint_placements<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) {
    joint_rotations(model, ws, q);
    for i in 0..NJ {
        ws.rot[i] = rot_matrix(model, ws, i);
        ws.trans[i] = model.joints[i].placement_translation;
    }
}

/// `r X`, right-multiplication by joint `i`'s rotation (two columns mixed for X/Y/Z joints).
#[inline(always)]
fn mul_rot<T: Real>(model: &Model<T>, ws: &Workspace<T>, i: usize, r: &Mat3<T>) -> Mat3<T> {
    #[inline(always)]
    fn plane<T: Real, const K: usize>(r: &Mat3<T>, (s, c): (T, T)) -> Mat3<T> {
        // Columns of R_K: e_A c + e_B s, -e_A s + e_B c.
        let (a, b) = ((K + 1) % 3, (K + 2) % 3);
        let (ra, rb) = (r.column(a).into_owned(), r.column(b).into_owned());
        let mut o = *r;
        o.set_column(a, &(ra * c + rb * s));
        o.set_column(b, &(rb * c - ra * s));
        o
    }
    match model.frames()[i] {
        JointFrame::X { .. } => plane::<T, 0>(r, ws.sc[i]),
        JointFrame::Y { .. } => plane::<T, 1>(r, ws.sc[i]),
        JointFrame::Z { .. } => plane::<T, 2>(r, ws.sc[i]),
        JointFrame::General => r * ws.rot[i],
    }
}

/// tool0's origin in the world frame, m, without filling the workspace's placements (what
/// the tracking metrics need, twice per step). Evaluated from the tool inwards, Horner-like:
/// `p = t_1 + R_1 (t_2 + R_2 (... (t_6 + R_6 t_tool)))`, a joint rotation applied to a
/// vector (4 multiplications for an X/Y/Z joint) instead of composed into the world
/// rotation (12, plus a dense product with each translation). Equal to [`tool0_pose`]'s
/// position to rounding (the operations differ: a few 1e-16 m; tested). Real-time safe.
pub fn tool0_position<T: Real>(
    model: &Model<T>,
    ws: &mut Workspace<T>,
    q: &JointVec<T>,
) -> Vec3<T> {
    T::tool0_position_kernel(model, ws, q)
}

/// The body of [`tool0_position`], inlined into each build of it
/// ([`Real::tool0_position_kernel`]). Real-time safe.
#[inline(always)]
pub fn tool0_position_body<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) -> Vec3<T> {
    joint_rotations(model, ws, q);
    let mut p = model.tool0_translation;
    for i in (0..NJ).rev() {
        p = model.joints[i].placement_translation + joint_rot!(model, ws, i, |x| x.rot(&p));
    }
    p
}

/// Joint placements at configuration `q`, relative and in the world: fills `ws.rot`,
/// `ws.trans`, `ws.world_rot`, `ws.world_pos`. Real-time safe.
pub fn forward_kinematics<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) {
    joint_placements(model, ws, q);
    let mut r_world = Mat3::identity();
    let mut p_world = Vec3::zeros();
    for i in 0..NJ {
        p_world += r_world * ws.trans[i];
        r_world = mul_rot(model, ws, i, &r_world);
        ws.world_rot[i] = r_world;
        ws.world_pos[i] = p_world;
    }
}

/// Pose of the tool0 frame in the world frame: (rotation, position in m).
/// Real-time safe.
pub fn tool0_pose<T: Real>(
    model: &Model<T>,
    ws: &mut Workspace<T>,
    q: &JointVec<T>,
) -> (Mat3<T>, Vec3<T>) {
    forward_kinematics(model, ws, q);
    let r6 = ws.world_rot[NJ - 1];
    let p = ws.world_pos[NJ - 1] + r6 * model.tool0_translation;
    (r6 * model.tool0_rotation, p)
}

/// Spatial velocity and acceleration of a body (linear, angular), in its joint frame.
#[derive(Clone, Copy)]
struct Motion<T: Real> {
    v: Vec3<T>,
    w: Vec3<T>,
    a: Vec3<T>,
    alpha: Vec3<T>,
}

/// One joint of the RNEA's forward pass: the body's motion from its parent's, and the body
/// force `(f, n)` it needs.
#[inline(always)]
fn rnea_forward_joint<T: Real, R: JointRot<T>>(
    x: &R,
    j: &crate::model::Joint<T>,
    p: &Motion<T>,
    qd: T,
    qdd: T,
) -> (Motion<T>, Vec3<T>, Vec3<T>) {
    let t = j.placement_translation;
    // v_i = X_i v_{i-1} + S qd_i
    let w = x.rot_t(&p.w) + x.s(qd);
    let v = x.rot_t(&(p.v + p.w.cross(&t)));
    // a_i = X_i a_{i-1} + S qdd_i + v_i x S qd_i   (spatial acceleration)
    let a = x.rot_t(&(p.a + p.alpha.cross(&t))) + x.cross_s(&v, qd);
    let alpha = x.rot_t(&p.alpha) + x.s(qdd) + x.cross_s(&w, qd);
    // f_i = I_i a_i + v_i x* I_i v_i
    let m = j.mass;
    let c = j.com;
    let f_ia = (a + alpha.cross(&c)) * m;
    let n_ia = j.inertia * alpha + c.cross(&f_ia);
    let h = (v + w.cross(&c)) * m;
    let l = j.inertia * w + c.cross(&h);
    (
        Motion { v, w, a, alpha },
        f_ia + w.cross(&h),
        n_ia + w.cross(&l) + v.cross(&h),
    )
}

/// RNEA on rotations already computed by [`joint_rotations`].
fn rnea_from_kinematics<T: Real>(
    model: &Model<T>,
    ws: &mut Workspace<T>,
    qd: &JointVec<T>,
    qdd: &JointVec<T>,
    with_gravity: bool,
) -> JointVec<T> {
    rnea_from_kinematics_body(model, ws, qd, qdd, with_gravity)
}

#[inline(always)]
fn rnea_from_kinematics_body<T: Real>(
    model: &Model<T>,
    ws: &mut Workspace<T>,
    qd: &JointVec<T>,
    qdd: &JointVec<T>,
    with_gravity: bool,
) -> JointVec<T> {
    let z = Vec3::zeros();
    // Gravity as a fictitious base acceleration -g (Featherstone / Pinocchio).
    let p = Motion {
        v: z,
        w: z,
        a: if with_gravity { -model.gravity } else { z },
        alpha: z,
    };
    if has_ur10_axes(model) {
        return rnea_ur10_axes(model, ws, p, qd, qdd);
    }
    rnea_loop(model, ws, p, qd, qdd)
}

/// The RNEA's two passes as joint loops, each joint dispatched on its kind.
#[inline(always)]
fn rnea_loop<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, mut p: Motion<T>, qd: &JointVec<T>, qdd: &JointVec<T>) -> JointVec<T> {
    for i in 0..NJ {
        let j = &model.joints[i];
        let (m, f, n) = joint_rot!(model, ws, i, |x| rnea_forward_joint(
            &x, j, &p, qd[i], qdd[i]
        ));
        ws.f[i] = f;
        ws.n[i] = n;
        p = m;
    }
    let mut tau = JointVec::zeros();
    for i in (0..NJ).rev() {
        tau[i] = joint_rot!(model, ws, i, |x| rnea_backward_joint::<T, _, 3>(&x, model, ws, i, qdd[i]));
    }
    tau
}

/// The backward pass of the RNEA at joint `i`: its torque `S^T n_i + a_i qdd_i`, and its
/// force moved into the parent's frame and added to the parent's. `PARENT_K < 3`: the
/// parent is the root, of axis `e_PARENT_K`, whose torque reads only that component of its
/// moment; only it is formed (by the same operations: the same bits).
#[inline(always)]
fn rnea_backward_joint<T: Real, R: JointRot<T>, const PARENT_K: usize>(x: &R, model: &Model<T>, ws: &mut Workspace<T>, i: usize, qdd: T) -> T {
    let j = &model.joints[i];
    let (f, n) = (ws.f[i], ws.n[i]);
    if i > 0 {
        let fp = x.rot(&f);
        let np = x.rot(&n) + j.placement_translation.cross(&fp);
        if PARENT_K < 3 {
            debug_assert!(i == 1);
            ws.n[0][PARENT_K] += np[PARENT_K];
        } else {
            ws.f[i - 1] += fp;
            ws.n[i - 1] += np;
        }
    }
    x.s_dot(&n) + j.armature * qdd
}

/// The UR10's joint axes (`e_x`, `e_y`, `e_z` of each joint frame: 0, 1, 2).
pub(crate) const UR10_AXES: [usize; NJ] = [2, 1, 1, 1, 2, 1];

/// Whether every joint of `model` is an X/Y/Z joint with the UR10's axis at its place.
#[inline(always)]
fn has_ur10_axes<T: Real>(model: &Model<T>) -> bool {
    (0..NJ).all(|i| axis_index(&model.frames()[i]) == UR10_AXES[i])
}

/// 0, 1, 2 for an X, Y, Z joint, 3 for a General one.
#[inline(always)]
pub(crate) fn axis_index<T: Real>(f: &JointFrame<T>) -> usize {
    match f {
        JointFrame::X { .. } => 0,
        JointFrame::Y { .. } => 1,
        JointFrame::Z { .. } => 2,
        JointFrame::General => 3,
    }
}

/// [`rnea_from_kinematics`] for a model with the UR10's axes ([`has_ur10_axes`]), unrolled
/// with each joint's axis known at compile time: the same functions with the same
/// arguments as the loops' (the same bits), without the per-joint dispatch, and the root's
/// moment formed only along its axis.
#[inline(always)]
fn rnea_ur10_axes<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, mut p: Motion<T>, qd: &JointVec<T>, qdd: &JointVec<T>) -> JointVec<T> {
    #[inline(always)]
    fn fwd<T: Real, const K: usize>(model: &Model<T>, ws: &mut Workspace<T>, i: usize, p: &mut Motion<T>, qd: T, qdd: T) {
        debug_assert!(UR10_AXES[i] == K);
        let (m, f, n) = rnea_forward_joint(&AxisRot::<T, K>::new(ws.sc[i]), &model.joints[i], p, qd, qdd);
        ws.f[i] = f;
        ws.n[i] = n;
        *p = m;
    }
    #[inline(always)]
    fn bwd<T: Real, const K: usize, const PARENT_K: usize>(model: &Model<T>, ws: &mut Workspace<T>, i: usize, qdd: T) -> T {
        rnea_backward_joint::<T, _, PARENT_K>(&AxisRot::<T, K>::new(ws.sc[i]), model, ws, i, qdd)
    }
    fwd::<T, 2>(model, ws, 0, &mut p, qd[0], qdd[0]);
    fwd::<T, 1>(model, ws, 1, &mut p, qd[1], qdd[1]);
    fwd::<T, 1>(model, ws, 2, &mut p, qd[2], qdd[2]);
    fwd::<T, 1>(model, ws, 3, &mut p, qd[3], qdd[3]);
    fwd::<T, 2>(model, ws, 4, &mut p, qd[4], qdd[4]);
    fwd::<T, 1>(model, ws, 5, &mut p, qd[5], qdd[5]);
    let mut tau = JointVec::zeros();
    tau[5] = bwd::<T, 1, 3>(model, ws, 5, qdd[5]);
    tau[4] = bwd::<T, 2, 3>(model, ws, 4, qdd[4]);
    tau[3] = bwd::<T, 1, 3>(model, ws, 3, qdd[3]);
    tau[2] = bwd::<T, 1, 3>(model, ws, 2, qdd[2]);
    tau[1] = bwd::<T, 1, { UR10_AXES[0] }>(model, ws, 1, qdd[1]);
    tau[0] = bwd::<T, 2, 3>(model, ws, 0, qdd[0]);
    tau
}

/// Inverse dynamics `tau = M(q) qdd + C(q, qd) qd + g(q)` (armature included), N m.
/// One pass, no M: this is how the controller evaluates `M0 a + C0 qd + G0` of eq. (6)
/// (half the work of [`mass_matrix_and_nle`] followed by `M0 * a + nle`; equal to it to
/// rounding, tested). Real-time safe.
pub fn rnea<T: Real>(
    model: &Model<T>,
    ws: &mut Workspace<T>,
    q: &JointVec<T>,
    qd: &JointVec<T>,
    qdd: &JointVec<T>,
) -> JointVec<T> {
    T::rnea_kernel(model, ws, q, qd, qdd)
}

/// The body of [`rnea`], inlined into each build of it ([`Real::rnea_kernel`]: the f64 build
/// on x86-64 compiles it for AVX2 too). Real-time safe.
#[inline(always)]
pub fn rnea_body<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, qd: &JointVec<T>, qdd: &JointVec<T>) -> JointVec<T> {
    joint_rotations(model, ws, q);
    rnea_from_kinematics_body(model, ws, qd, qdd, true)
}

/// Nonlinear effects `C(q, qd) qd + g(q)`, N m. Real-time safe.
pub fn nonlinear_effects<T: Real>(
    model: &Model<T>,
    ws: &mut Workspace<T>,
    q: &JointVec<T>,
    qd: &JointVec<T>,
) -> JointVec<T> {
    joint_rotations(model, ws, q);
    rnea_from_kinematics(model, ws, qd, &JointVec::zeros(), true)
}

/// Generalised gravity `g(q)`, N m. Real-time safe.
pub fn gravity<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) -> JointVec<T> {
    joint_rotations(model, ws, q);
    let z = JointVec::zeros();
    rnea_from_kinematics(model, ws, &z, &z, true)
}

/// CRBA on rotations already computed by [`joint_rotations`].
fn crba_from_kinematics<T: Real>(model: &Model<T>, ws: &mut Workspace<T>) -> JointMat<T> {
    // Composite rigid bodies, from the tip inwards, each in its own joint frame.
    for i in (0..NJ).rev() {
        let j = &model.joints[i];
        let (mut m, mut c, mut ic) = (j.mass, j.com, j.inertia);
        if i + 1 < NJ {
            // Child composite, moved into this frame: c' = R c + t, I' = R I R^T.
            let m2 = ws.cm[i + 1];
            let (c2, i2) = joint_rot!(model, ws, i + 1, |x| (
                x.rot(&ws.cc[i + 1]) + model.joints[i + 1].placement_translation,
                x.rot_mat(&ws.ci[i + 1])
            ));
            let mt = m + m2;
            let ct = if mt > T::zero() {
                (c * m + c2 * m2) / mt
            } else {
                Vec3::zeros()
            };
            let d1 = c - ct;
            let d2 = c2 - ct;
            ic = ic + i2 + parallel_axis(m, &d1) + parallel_axis(m2, &d2);
            m = mt;
            c = ct;
        }
        ws.cm[i] = m;
        ws.cc[i] = c;
        ws.ci[i] = ic;
    }
    let mut mm = JointMat::zeros();
    for jx in 0..NJ {
        let (m, c) = (ws.cm[jx], ws.cc[jx]);
        // F = I^c_j S_j (spatial force of a unit acceleration of joint j on its subtree).
        let (mut f, mut n) = joint_rot!(model, ws, jx, |x| {
            let f = x.cross_s(&c, T::one()) * -m;
            let n = ws.ci[jx] * x.s(T::one()) + c.cross(&f);
            mm[(jx, jx)] = x.s_dot(&n) + model.joints[jx].armature;
            (f, n)
        });
        for i in (0..jx).rev() {
            // To joint i's frame through joint i+1's placement, then S_i^T n.
            let (fp, np) = joint_rot!(model, ws, i + 1, |x| {
                let fp = x.rot(&f);
                (
                    fp,
                    x.rot(&n) + model.joints[i + 1].placement_translation.cross(&fp),
                )
            });
            f = fp;
            n = np;
            let mij = joint_rot!(model, ws, i, |x| x.s_dot(&n));
            mm[(i, jx)] = mij;
            mm[(jx, i)] = mij;
        }
    }
    mm
}

/// `m (|d|^2 I - d d^T)`: Steiner's term moving an inertia by `d` from the com.
#[inline]
fn parallel_axis<T: Real>(m: T, d: &Vec3<T>) -> Mat3<T> {
    (Mat3::identity() * d.norm_squared() - d * d.transpose()) * m
}

/// Joint-space inertia matrix `M(q)` (armature on the diagonal), kg m^2. Real-time safe.
pub fn crba<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) -> JointMat<T> {
    joint_rotations(model, ws, q);
    crba_from_kinematics(model, ws)
}

/// `M(q)` and `C(q, qd) qd + g(q)` together, sharing one kinematics pass: what the
/// controller needs every cycle. Real-time safe.
pub fn mass_matrix_and_nle<T: Real>(
    model: &Model<T>,
    ws: &mut Workspace<T>,
    q: &JointVec<T>,
    qd: &JointVec<T>,
) -> (JointMat<T>, JointVec<T>) {
    joint_rotations(model, ws, q);
    let nle = rnea_from_kinematics(model, ws, qd, &JointVec::zeros(), true);
    let m = crba_from_kinematics(model, ws);
    (m, nle)
}

/// Forward dynamics `qdd = M(q)^-1 (tau - C(q, qd) qd - g(q))`, rad/s^2, by a Cholesky
/// solve. `None` when M is not numerically positive definite (non-finite input).
/// Real-time safe.
pub fn forward_dynamics<T: Real>(
    model: &Model<T>,
    ws: &mut Workspace<T>,
    q: &JointVec<T>,
    qd: &JointVec<T>,
    tau: &JointVec<T>,
) -> Option<JointVec<T>> {
    let (m, nle) = mass_matrix_and_nle(model, ws, q, qd);
    let chol = Cholesky::new(m)?;
    Some(chol.solve(&(tau - nle)))
}

/// Kinetic energy `1/2 qd^T M qd` plus potential energy `sum m_i g_z z_i`, J, of the chain
/// (armature's kinetic energy included). Used by the energy-conservation tests. Real-time safe.
pub fn total_energy<T: Real>(
    model: &Model<T>,
    ws: &mut Workspace<T>,
    q: &JointVec<T>,
    qd: &JointVec<T>,
) -> T {
    let m = crba(model, ws, q);
    forward_kinematics(model, ws, q);
    let ke = (qd.transpose() * m * qd)[(0, 0)] * T::c(0.5);
    let mut pe = T::zero();
    for i in 0..NJ {
        let j = &model.joints[i];
        let com_world = ws.world_pos[i] + ws.world_rot[i] * j.com;
        pe -= j.mass * model.gravity.dot(&com_world);
    }
    ke + pe
}

#[cfg(test)]
mod unrolled_tests {
    use super::*;

    /// The RNEA unrolled for the UR10's axes equals the joint loop to the bit (f64 and f32),
    /// with and without gravity, over states across the joint range.
    #[test]
    fn rnea_unrolled_equals_the_loop_to_the_bit() {
        fn check<T: Real + core::fmt::Debug>() {
            let model = Model::<T>::ur10();
            assert!(has_ur10_axes(&model));
            let (mut wa, mut wb) = (Workspace::new(), Workspace::new());
            for k in 0..500 {
                let x = k as f64 * 0.37;
                let q = JointVec::from_fn(|i, _| T::c((x + i as f64).sin() * 6.0));
                let qd = JointVec::from_fn(|i, _| T::c((x * 1.3 + i as f64).cos() * 3.0));
                let qdd = JointVec::from_fn(|i, _| T::c((x * 0.7 - i as f64).sin() * 50.0));
                let z = Vec3::zeros();
                let p = Motion { v: z, w: z, a: if k % 2 == 0 { -model.gravity } else { z }, alpha: z };
                joint_rotations(&model, &mut wa, &q);
                joint_rotations(&model, &mut wb, &q);
                let a = rnea_ur10_axes(&model, &mut wa, p, &qd, &qdd);
                let b = rnea_loop(&model, &mut wb, p, &qd, &qdd);
                assert!(a.iter().zip(b.iter()).all(|(a, b)| a.to_f64().to_bits() == b.to_f64().to_bits()), "state {k}: {a:?} vs {b:?}");
            }
        }
        check::<f64>();
        check::<f32>();
    }
}
