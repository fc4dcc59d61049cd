//! Rigid-body dynamics of a serial chain of revolute joints in Pinocchio's conventions: FK,
//! RNEA, CRBA and forward dynamics, short drivers over per-joint steps specialised by the
//! joint's axis ([`JointFrame`]). All real-time safe: no allocation, lock, syscall or panic.

use crate::model::JointFrame;
use crate::{Arithmetic, JointMat, JointVec, Mat3, Model, Real, Vec3, NJ};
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

impl<T: Real> Workspace<T> {
    /// `(sin, cos)` of each X/Y/Z joint's plane rotation, as [`joint_rotations`] left them.
    #[inline(always)]
    pub fn plane_sin_cos(&self) -> &[(T, T); NJ] {
        &self.sc
    }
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
fn axis_angle<T: Real>(k: &Vec3<T>, angle: T) -> Mat3<T> {
    let (s, c) = angle.sin_cos_();
    axis_angle_sc(k, s, c)
}

/// [`axis_angle`] from the angle's `(sin, cos)`.
#[inline]
pub fn axis_angle_sc<T: Arithmetic>(k: &Vec3<T>, s: T, c: T) -> Mat3<T> {
    let v = T::one() - c;
    let (x, y, z) = (k[0], k[1], k[2]);
    Mat3::new(c + v * x * x, v * x * y - s * z, v * x * z + s * y, v * x * y + s * z, c + v * y * y, v * y * z - s * x, v * x * z - s * y, v * y * z + s * x, c + v * z * z)
}

/// A joint rotation `X` (child frame in its parent's frame) at the current q, and its motion
/// subspace `S` (the unit axis), as the algorithms apply them.
pub trait JointRot<T: Arithmetic> {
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
pub struct AxisRot<T: Arithmetic, const K: usize> {
    /// `sin phi`.
    pub s: T,
    /// `cos phi`.
    pub c: T,
}

impl<T: Arithmetic, const K: usize> AxisRot<T, K> {
    /// The first axis of the rotated plane.
    pub const A: usize = (K + 1) % 3;
    /// The second axis of the rotated plane.
    pub const B: usize = (K + 2) % 3;
    /// The rotation with `(sin, cos)` = `sc`.
    #[inline(always)]
    pub fn new(sc: (T, T)) -> Self {
        AxisRot { s: sc.0, c: sc.1 }
    }
}

impl<T: Arithmetic, const K: usize> JointRot<T> for AxisRot<T, K> {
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
        let xm = Mat3::from_columns(&[self.rot(&m.column(0).into_owned()), self.rot(&m.column(1).into_owned()), self.rot(&m.column(2).into_owned())]);
        let t = xm.transpose();
        Mat3::from_columns(&[self.rot(&t.column(0).into_owned()), self.rot(&t.column(1).into_owned()), self.rot(&t.column(2).into_owned())]).transpose()
    }
}

/// The dense rotation of a [`JointFrame::General`] joint.
pub struct DenseRot<T: Arithmetic> {
    /// The rotation matrix.
    pub r: Mat3<T>,
    /// The unit axis (the motion subspace).
    pub axis: Vec3<T>,
}

impl<T: Arithmetic> JointRot<T> for DenseRot<T> {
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
                let $x = $crate::dynamics::DenseRot { r: $rot, axis: $axis };
                $body
            }
        }
    };
}
pub(crate) use with_rot;

/// [`with_rot`] for joint `$i` of a [`Model`] whose rotations [`joint_rotations`] filled.
macro_rules! joint_rot {
    ($model:expr, $ws:expr, $i:expr, |$x:ident| $body:expr) => {
        with_rot!($model.frames()[$i], $ws.sc[$i], $ws.rot[$i], $model.joints[$i].axis, |$x| $body)
    };
}

/// `(sin, cos)` of `theta0 + q` from `(c0, s0)` and `q`'s `(s, c)`: the entries of
/// `R_k(theta0) R_k(q)`, formed exactly as the dense product forms them.
#[inline(always)]
pub fn compose_sc<T: Arithmetic>(c0: T, s0: T, s: T, c: T) -> (T, T) {
    (s0 * c + c0 * s, c0 * c - s0 * s)
}

/// What RNEA and CRBA need of the joint rotations at `q`: `ws.sc` of X/Y/Z joints, `ws.rot`
/// of General ones. Real-time safe.
#[inline(always)]
pub fn joint_rotations<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) {
    for i in 0..NJ {
        joint_rotation(model, ws, i, q[i], q[i].sin_cos_());
    }
}

/// [`joint_rotations`] from the joint angles' `(sin q_i, cos q_i)` computed elsewhere (the
/// same values as [`Real::sin_cos_`] of each). Real-time safe.
#[inline(always)]
pub fn joint_rotations_from_sin_cos<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, sc: &[(T, T); NJ]) {
    for i in 0..NJ {
        joint_rotation(model, ws, i, q[i], sc[i]);
    }
}

/// Joint `i`'s rotation at `q_i`, whose `(sin, cos)` is `(s, c)`.
#[inline(always)]
fn joint_rotation<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, i: usize, q: T, (s, c): (T, T)) {
    match model.frames()[i] {
        JointFrame::X { c0, s0 } | JointFrame::Y { c0, s0 } | JointFrame::Z { c0, s0 } => ws.sc[i] = compose_sc(c0, s0, s, c),
        JointFrame::General => {
            let j = &model.joints[i];
            ws.rot[i] = j.placement_rotation * axis_angle(&j.axis, q);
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

/// tool0's origin in the world frame, m, without filling the workspace's placements (the
/// tracking metrics' forward kinematics), from the tool inwards:
/// `p = t_1 + R_1 (t_2 + R_2 (... (t_6 + R_6 t_tool)))`. Equal to [`tool0_pose`]'s position to
/// rounding (tested). Real-time safe.
#[inline(always)]
pub fn tool0_position<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) -> Vec3<T> {
    joint_rotations(model, ws, q);
    tool0_position_from_rotations(model, ws)
}

/// [`tool0_position`] on rotations [`joint_rotations`] computed. Real-time safe.
#[inline(always)]
pub fn tool0_position_from_rotations<T: Real>(model: &Model<T>, ws: &Workspace<T>) -> Vec3<T> {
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
pub fn tool0_pose<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) -> (Mat3<T>, Vec3<T>) {
    forward_kinematics(model, ws, q);
    let r6 = ws.world_rot[NJ - 1];
    let p = ws.world_pos[NJ - 1] + r6 * model.tool0_translation;
    (r6 * model.tool0_rotation, p)
}

/// Spatial velocity and acceleration of a body (linear, angular), in its joint frame.
#[derive(Clone, Copy, Debug)]
pub struct Motion<T: Real> {
    v: Vec3<T>,
    w: Vec3<T>,
    a: Vec3<T>,
    alpha: Vec3<T>,
}

impl<T: Real> Motion<T> {
    /// The base's: at rest, with gravity as a fictitious base acceleration `-g` (Featherstone,
    /// Pinocchio) when `with_gravity`.
    #[inline(always)]
    pub fn base(model: &Model<T>, with_gravity: bool) -> Self {
        let z = Vec3::zeros();
        Motion { v: z, w: z, a: if with_gravity { -model.gravity } else { z }, alpha: z }
    }
}

/// The RNEA's forward step at joint `i`: the body's motion from its parent's `p` (updated in
/// place), and the body force it needs, stored in the workspace. Real-time safe.
#[inline(always)]
pub fn rnea_forward_step<T: Real, R: JointRot<T>>(x: &R, model: &Model<T>, ws: &mut Workspace<T>, i: usize, p: &mut Motion<T>, qd: T, qdd: T) {
    let j = &model.joints[i];
    let t = j.placement_translation;
    // v_i = X_i v_{i-1} + S qd_i
    let w = x.rot_t(&p.w) + x.s(qd);
    let v = x.rot_t(&(p.v + p.w.cross(&t)));
    // a_i = X_i a_{i-1} + S qdd_i + v_i x S qd_i   (spatial acceleration)
    let a = x.rot_t(&(p.a + p.alpha.cross(&t))) + x.cross_s(&v, qd);
    let alpha = x.rot_t(&p.alpha) + x.s(qdd) + x.cross_s(&w, qd);
    // f_i = I_i a_i + v_i x* I_i v_i
    let (m, c) = (j.mass, j.com);
    let f_ia = (a + alpha.cross(&c)) * m;
    let n_ia = j.inertia * alpha + c.cross(&f_ia);
    let h = (v + w.cross(&c)) * m;
    let l = j.inertia * w + c.cross(&h);
    ws.f[i] = f_ia + w.cross(&h);
    ws.n[i] = n_ia + w.cross(&l) + v.cross(&h);
    *p = Motion { v, w, a, alpha };
}

/// The RNEA's backward step at joint `i`: its torque `S^T n_i + a_i qdd_i`, and its force moved
/// into the parent's frame and added to the parent's. `PARENT_K < 3` says the parent is the
/// root, of axis `e_PARENT_K`, whose torque reads only that component of its moment: only it is
/// formed, by the same operations. The joint loop passes 3. Real-time safe.
#[inline(always)]
pub fn rnea_backward_step<T: Real, R: JointRot<T>, const PARENT_K: usize>(x: &R, model: &Model<T>, ws: &mut Workspace<T>, i: usize, qdd: T) -> T {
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

/// The RNEA's two passes on rotations [`joint_rotations`] computed. Real-time safe.
#[inline(always)]
pub fn rnea_from_rotations<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, qd: &JointVec<T>, qdd: &JointVec<T>, with_gravity: bool) -> JointVec<T> {
    let mut p = Motion::base(model, with_gravity);
    for i in 0..NJ {
        joint_rot!(model, ws, i, |x| rnea_forward_step(&x, model, ws, i, &mut p, qd[i], qdd[i]));
    }
    let mut tau = JointVec::zeros();
    for i in (0..NJ).rev() {
        tau[i] = joint_rot!(model, ws, i, |x| rnea_backward_step::<T, _, 3>(&x, model, ws, i, qdd[i]));
    }
    tau
}

/// Inverse dynamics `tau = M(q) qdd + C(q, qd) qd + g(q)` (armature included), N m: how the
/// controller evaluates `M0 a + C0 qd + G0` of eq. (6), one pass without M. Real-time safe.
#[inline(always)]
pub fn rnea<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, qd: &JointVec<T>, qdd: &JointVec<T>) -> JointVec<T> {
    joint_rotations(model, ws, q);
    rnea_from_rotations(model, ws, qd, qdd, true)
}

/// Nonlinear effects `C(q, qd) qd + g(q)`, N m. Real-time safe.
pub fn nonlinear_effects<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, qd: &JointVec<T>) -> JointVec<T> {
    joint_rotations(model, ws, q);
    rnea_from_rotations(model, ws, qd, &JointVec::zeros(), true)
}

/// Generalised gravity `g(q)`, N m. Real-time safe.
pub fn gravity<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) -> JointVec<T> {
    joint_rotations(model, ws, q);
    let z = JointVec::zeros();
    rnea_from_rotations(model, ws, &z, &z, true)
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
            let (c2, i2) = joint_rot!(model, ws, i + 1, |x| (x.rot(&ws.cc[i + 1]) + model.joints[i + 1].placement_translation, x.rot_mat(&ws.ci[i + 1])));
            let mt = m + m2;
            let ct = if mt > T::zero() { (c * m + c2 * m2) / mt } else { Vec3::zeros() };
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
                (fp, x.rot(&n) + model.joints[i + 1].placement_translation.cross(&fp))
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
pub fn mass_matrix_and_nle<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, qd: &JointVec<T>) -> (JointMat<T>, JointVec<T>) {
    joint_rotations(model, ws, q);
    let nle = rnea_from_rotations(model, ws, qd, &JointVec::zeros(), true);
    let m = crba_from_kinematics(model, ws);
    (m, nle)
}

/// Forward dynamics `qdd = M(q)^-1 (tau - C(q, qd) qd - g(q))`, rad/s^2, by a Cholesky
/// solve. `None` when M is not numerically positive definite (non-finite input).
/// Real-time safe.
pub fn forward_dynamics<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, qd: &JointVec<T>, tau: &JointVec<T>) -> Option<JointVec<T>> {
    let (m, nle) = mass_matrix_and_nle(model, ws, q, qd);
    let chol = Cholesky::new(m)?;
    Some(chol.solve(&(tau - nle)))
}

/// Kinetic energy `1/2 qd^T M qd` plus potential energy `sum m_i g_z z_i`, J, of the chain
/// (armature's kinetic energy included). Used by the energy-conservation tests. Real-time safe.
pub fn total_energy<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, qd: &JointVec<T>) -> T {
    let m = crba(model, ws, q);
    forward_kinematics(model, ws, q);
    let ke = (qd.transpose() * m * qd)[(0, 0)] * T::of_f64(0.5);
    let mut pe = T::zero();
    for i in 0..NJ {
        let j = &model.joints[i];
        let com_world = ws.world_pos[i] + ws.world_rot[i] * j.com;
        pe -= j.mass * model.gravity.dot(&com_world);
    }
    ke + pe
}
