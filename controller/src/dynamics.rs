//! Rigid-body dynamics of a serial chain of revolute joints, in the core's scalar:
//! forward kinematics, RNEA (inverse dynamics, `nle`, gravity), CRBA (joint-space inertia,
//! armature included) and forward dynamics (Cholesky solve of M).
//!
//! Conventions are Pinocchio's: each joint frame is `parent * placement * Rot(axis, q)`;
//! spatial vectors are (linear, angular) expressed in the body frame at its origin;
//! gravity enters RNEA as a base acceleration `-g`.
//!
//! Every function here is real-time safe: no allocation, no locks, no syscalls, no panics,
//! constant work whatever the input (non-finite inputs give non-finite outputs; callers
//! check, see [`crate::controller`]).

use crate::{JointMat, JointVec, Mat3, Model, Real, Vec3, NJ};
use nalgebra::Cholesky;

/// Preallocated data for the algorithms (Pinocchio's `Data`). Create once, reuse every cycle.
#[derive(Clone, Debug)]
pub struct Workspace<T: Real> {
    /// Rotation of joint frame i in its parent's frame at the current q.
    pub rot: [Mat3<T>; NJ],
    /// Origin of joint frame i in its parent's frame, m.
    pub trans: [Vec3<T>; NJ],
    /// Rotation of joint frame i in the world (base) frame.
    pub world_rot: [Mat3<T>; NJ],
    /// Origin of joint frame i in the world frame, m.
    pub world_pos: [Vec3<T>; NJ],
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
#[inline]
fn axis_angle<T: Real>(k: &Vec3<T>, angle: T) -> Mat3<T> {
    let (s, c) = angle.sin_cos_();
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

/// Joint placements relative to their parents at configuration `q`: fills `ws.rot` and
/// `ws.trans` (what RNEA and CRBA need). Real-time safe.
#[inline]
pub fn joint_placements<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) {
    for i in 0..NJ {
        let j = &model.joints[i];
        ws.rot[i] = j.placement_rotation * axis_angle(&j.axis, q[i]);
        ws.trans[i] = j.placement_translation;
    }
}

/// Joint placements at configuration `q`, relative and in the world: fills `ws.rot`,
/// `ws.trans`, `ws.world_rot`, `ws.world_pos`. Real-time safe.
pub fn forward_kinematics<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) {
    joint_placements(model, ws, q);
    let mut r_world = Mat3::identity();
    let mut p_world = Vec3::zeros();
    for i in 0..NJ {
        p_world += r_world * ws.trans[i];
        r_world *= ws.rot[i];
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

/// RNEA on placements already computed by [`forward_kinematics`].
fn rnea_from_kinematics<T: Real>(
    model: &Model<T>,
    ws: &mut Workspace<T>,
    qd: &JointVec<T>,
    qdd: &JointVec<T>,
    with_gravity: bool,
) -> JointVec<T> {
    let mut v_p = Vec3::zeros();
    let mut w_p = Vec3::zeros();
    // Gravity as a fictitious base acceleration -g (Featherstone / Pinocchio).
    let mut a_p = if with_gravity { -model.gravity } else { Vec3::zeros() };
    let mut alpha_p = Vec3::zeros();
    for i in 0..NJ {
        let j = &model.joints[i];
        let rt = ws.rot[i].transpose();
        let t = ws.trans[i];
        let sqd = j.axis * qd[i];
        // v_i = X_i v_{i-1} + S qd_i
        let w = rt * w_p + sqd;
        let v = rt * (v_p + w_p.cross(&t));
        // a_i = X_i a_{i-1} + S qdd_i + v_i x S qd_i   (spatial acceleration)
        let a = rt * (a_p + alpha_p.cross(&t)) + v.cross(&sqd);
        let alpha = rt * alpha_p + j.axis * qdd[i] + w.cross(&sqd);
        // f_i = I_i a_i + v_i x* I_i v_i
        let m = j.mass;
        let c = j.com;
        let f_ia = (a + alpha.cross(&c)) * m;
        let n_ia = j.inertia * alpha + c.cross(&f_ia);
        let h = (v + w.cross(&c)) * m;
        let l = j.inertia * w + c.cross(&h);
        ws.f[i] = f_ia + w.cross(&h);
        ws.n[i] = n_ia + w.cross(&l) + v.cross(&h);
        v_p = v;
        w_p = w;
        a_p = a;
        alpha_p = alpha;
    }
    let mut tau = JointVec::zeros();
    for i in (0..NJ).rev() {
        let j = &model.joints[i];
        tau[i] = j.axis.dot(&ws.n[i]) + j.armature * qdd[i];
        if i > 0 {
            let fp = ws.rot[i] * ws.f[i];
            let np = ws.rot[i] * ws.n[i] + ws.trans[i].cross(&fp);
            ws.f[i - 1] += fp;
            ws.n[i - 1] += np;
        }
    }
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
    joint_placements(model, ws, q);
    rnea_from_kinematics(model, ws, qd, qdd, true)
}

/// Nonlinear effects `C(q, qd) qd + g(q)`, N m. Real-time safe.
pub fn nonlinear_effects<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, qd: &JointVec<T>) -> JointVec<T> {
    joint_placements(model, ws, q);
    rnea_from_kinematics(model, ws, qd, &JointVec::zeros(), true)
}

/// Generalised gravity `g(q)`, N m. Real-time safe.
pub fn gravity<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) -> JointVec<T> {
    joint_placements(model, ws, q);
    let z = JointVec::zeros();
    rnea_from_kinematics(model, ws, &z, &z, true)
}

/// CRBA on placements already computed by [`forward_kinematics`].
fn crba_from_kinematics<T: Real>(model: &Model<T>, ws: &mut Workspace<T>) -> JointMat<T> {
    // Composite rigid bodies, from the tip inwards, each in its own joint frame.
    for i in (0..NJ).rev() {
        let j = &model.joints[i];
        let (mut m, mut c, mut ic) = (j.mass, j.com, j.inertia);
        if i + 1 < NJ {
            // Child composite, moved into this frame: c' = R c + t, I' = R I R^T.
            let r = ws.rot[i + 1];
            let m2 = ws.cm[i + 1];
            let c2 = r * ws.cc[i + 1] + ws.trans[i + 1];
            let i2 = r * ws.ci[i + 1] * r.transpose();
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
        let axis = model.joints[jx].axis;
        let (m, c) = (ws.cm[jx], ws.cc[jx]);
        // F = I^c_j S_j (spatial force of a unit acceleration of joint j on its subtree).
        let mut f = axis.cross(&c) * m;
        let mut n = ws.ci[jx] * axis + c.cross(&f);
        mm[(jx, jx)] = axis.dot(&n) + model.joints[jx].armature;
        for i in (0..jx).rev() {
            let fp = ws.rot[i + 1] * f;
            n = ws.rot[i + 1] * n + ws.trans[i + 1].cross(&fp);
            f = fp;
            let mij = model.joints[i].axis.dot(&n);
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
    joint_placements(model, ws, q);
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
    joint_placements(model, ws, q);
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
pub fn total_energy<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, qd: &JointVec<T>) -> T {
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
