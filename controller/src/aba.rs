//! Forward dynamics by the articulated-body algorithm (Featherstone, *Rigid Body Dynamics
//! Algorithms*, 2008, Table 7.1): `qdd = M(q)^-1 (tau - C qd - g)` in O(n), what the plant
//! integrates; three passes over per-joint steps specialised by the joint's axis.

use crate::dynamics::{axis_angle_sc, compose_sc, with_rot, AxisRot, DenseRot, JointRot};
use crate::model::JointFrame;
use crate::{Arithmetic, JointVec, Mat3, Model, Real, Vec3, NJ};

/// One joint of the preprocessed model, in its joint frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AbaJoint<T: Arithmetic> {
    /// How the joint rotation is formed (from [`Model::frames`]).
    pub frame: JointFrame<T>,
    /// Rotation of the joint frame at q = 0 in the parent's frame (dense path only).
    pub placement_rotation: Mat3<T>,
    /// Unit axis in the joint frame (dense path only).
    pub axis: Vec3<T>,
    /// Origin of the joint frame in the parent's frame, m.
    pub trans: Vec3<T>,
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
pub struct AbaModel<T: Arithmetic> {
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
            let inertia_origin = j.inertia + (Mat3::identity() * c.norm_squared() - c * c.transpose()) * j.mass;
            AbaJoint {
                frame: model.frames()[i],
                placement_rotation: j.placement_rotation,
                axis: j.axis,
                trans: j.placement_translation,
                mass: j.mass,
                mass_com: c * j.mass,
                inertia_origin,
                armature: j.armature,
            }
        });
        AbaModel { joints, gravity: model.gravity }
    }
}

/// A symmetric 3x3 matrix by its six entries (the linear-linear and angular-angular blocks
/// of an articulated inertia).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sym3<T: Arithmetic> {
    xx: T,
    yy: T,
    zz: T,
    xy: T,
    xz: T,
    yz: T,
}

impl<T: Arithmetic> Sym3<T> {
    #[inline(always)]
    fn zero() -> Self {
        let z = T::zero();
        Sym3 { xx: z, yy: z, zz: z, xy: z, xz: z, yz: z }
    }
    /// The symmetric part's entries of a matrix that is symmetric.
    #[inline(always)]
    fn from_mat(m: &Mat3<T>) -> Self {
        Sym3 { xx: m[(0, 0)], yy: m[(1, 1)], zz: m[(2, 2)], xy: m[(0, 1)], xz: m[(0, 2)], yz: m[(1, 2)] }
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
        Vec3::new(self.xx * v[0] + self.xy * v[1] + self.xz * v[2], self.xy * v[0] + self.yy * v[1] + self.yz * v[2], self.xz * v[0] + self.yz * v[1] + self.zz * v[2])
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
        Sym3 { xx: self.xx - a[0] * b[0], yy: self.yy - a[1] * b[1], zz: self.zz - a[2] * b[2], xy: self.xy - a[0] * b[1], xz: self.xz - a[0] * b[2], yz: self.yz - a[1] * b[2] }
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
        let s_mul = |v: &Vec3<T>| Vec3::new(self.xx * v[0] + self.xy * v[1] + self.xz * v[2], self.xy * v[0] + self.yy * v[1] + self.yz * v[2], self.xz * v[0] + self.yz * v[1] + self.zz * v[2]);
        let (r0, r1, r2) = (row(0), row(1), row(2));
        let (t0, t1, t2) = (s_mul(&r0), s_mul(&r1), s_mul(&r2));
        Sym3 { xx: r0.dot(&t0), yy: r1.dot(&t1), zz: r2.dot(&t2), xy: r0.dot(&t1), xz: r0.dot(&t2), yz: r1.dot(&t2) }
    }
    /// `[p]x M` for a symmetric `M` (a general matrix).
    #[inline(always)]
    fn cross_left<P: Translation<T>>(&self, p: &P) -> Mat3<T> {
        let c0 = Vec3::new(self.xx, self.xy, self.xz);
        let c1 = Vec3::new(self.xy, self.yy, self.yz);
        let c2 = Vec3::new(self.xz, self.yz, self.zz);
        Mat3::from_columns(&[p.cross(&c0), p.cross(&c1), p.cross(&c2)])
    }
}

/// A joint's translation `p` as the ABA applies it: `p x v` and `v x p`. A kernel may
/// implement it with the products by known zeros left out (the same non-zero results).
pub trait Translation<T: Arithmetic> {
    /// `p x v`.
    fn cross(&self, v: &Vec3<T>) -> Vec3<T>;
    /// `v x p`.
    fn rcross(&self, v: &Vec3<T>) -> Vec3<T>;
}

impl<T: Arithmetic> Translation<T> for Vec3<T> {
    #[inline(always)]
    fn cross(&self, v: &Vec3<T>) -> Vec3<T> {
        nalgebra::Matrix::cross(self, v)
    }
    #[inline(always)]
    fn rcross(&self, v: &Vec3<T>) -> Vec3<T> {
        v.cross(self)
    }
}

/// What the ABA needs of a joint rotation beyond [`JointRot`]: rotations of the articulated
/// inertia's blocks and the columns `U = I^A S`.
pub trait AbaRot<T: Arithmetic>: JointRot<T> {
    /// `X S X^T` for a symmetric `S`.
    fn rot_sym(&self, m: &Sym3<T>) -> Sym3<T>;
    /// `M S` for a symmetric `M`.
    fn sym_s(&self, m: &Sym3<T>) -> Vec3<T>;
    /// `M S` for a general `M`.
    fn mat_s(&self, m: &Mat3<T>) -> Vec3<T>;
}

impl<T: Arithmetic, const K: usize> AbaRot<T> for AxisRot<T, K> {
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

impl<T: Arithmetic> AbaRot<T> for DenseRot<T> {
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
        with_rot!($model.joints[$i].frame, $ws.sc[$i], $ws.rot[$i], $model.joints[$i].axis, |$x| $body)
    };
}

/// Preallocated data of the ABA. Create once, reuse every call.
#[derive(Clone, Debug)]
pub struct AbaWorkspace<T: Arithmetic> {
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

impl<T: Arithmetic> AbaWorkspace<T> {
    /// `(sin, cos)` of each X/Y/Z joint's plane rotation, as [`aba_rotations`] left them.
    #[inline(always)]
    pub fn plane_sin_cos(&self) -> &[(T, T); NJ] {
        &self.sc
    }
}

impl<T: Arithmetic> Default for AbaWorkspace<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Arithmetic> AbaWorkspace<T> {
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
fn cross_mat<T: Arithmetic, P: Translation<T>>(p: &P, m: &Mat3<T>) -> Mat3<T> {
    Mat3::from_columns(&[p.cross(&m.column(0).into_owned()), p.cross(&m.column(1).into_owned()), p.cross(&m.column(2).into_owned())])
}

/// Forward dynamics `qdd = M(q)^-1 (tau - C(q, qd) qd - g(q))`, rad/s^2 (armature included),
/// by the ABA. Non-finite inputs give non-finite outputs; a non-positive articulated inertia
/// `D_i` (impossible for a physical model) gives a non-finite result too. Real-time safe.
pub fn aba<T: Real>(model: &AbaModel<T>, ws: &mut AbaWorkspace<T>, q: &JointVec<T>, qd: &JointVec<T>, tau: &JointVec<T>) -> JointVec<T> {
    aba_sin_cos(model, ws, &joint_sin_cos(q), qd, tau)
}

/// `(sin q_i, cos q_i)` of every joint, as [`aba_sin_cos`] takes them. Real-time safe.
#[inline]
pub fn joint_sin_cos<T: Real>(q: &JointVec<T>) -> [(T, T); NJ] {
    core::array::from_fn(|i| q[i].sin_cos_())
}

/// [`aba`] at the configuration whose joint angles have the sines and cosines `sc`
/// (`sc[i] = (sin q_i, cos q_i)`): for a caller that has them already (the plant's
/// Runge-Kutta stages). `aba(q)` is `aba_sin_cos(joint_sin_cos(q))` to the bit. Real-time safe.
#[inline(always)]
pub fn aba_sin_cos<T: Arithmetic>(model: &AbaModel<T>, ws: &mut AbaWorkspace<T>, sc: &[(T, T); NJ], qd: &JointVec<T>, tau: &JointVec<T>) -> JointVec<T> {
    aba_rotations(model, ws, sc);
    // Pass 1, outwards.
    let (mut v_p, mut w_p) = (Vec3::zeros(), Vec3::zeros());
    for i in 0..NJ {
        let p = &model.joints[i].trans;
        aba_rot!(model, ws, i, |x| aba_pass1(&x, p, &model.joints[i], ws, i, &mut v_p, &mut w_p, qd[i]));
    }
    // Pass 2, inwards.
    for i in (0..NJ).rev() {
        let p = &model.joints[i].trans;
        aba_rot!(model, ws, i, |x| aba_pass2::<T, _, _, 3>(&x, p, model, ws, i, tau[i]));
    }
    // Pass 3, outwards: accelerations.
    let (mut a_p, mut alpha_p) = (-model.gravity, Vec3::zeros());
    let mut qdd = JointVec::zeros();
    for i in 0..NJ {
        let p = &model.joints[i].trans;
        qdd[i] = aba_rot!(model, ws, i, |x| aba_pass3(&x, p, ws, i, &mut a_p, &mut alpha_p));
    }
    qdd
}

/// The joint rotations of [`aba_sin_cos`] from `sc`: the plane rotations' `(sin, cos)` of
/// X/Y/Z joints, the dense matrices of General ones. Real-time safe.
#[inline(always)]
pub fn aba_rotations<T: Arithmetic>(model: &AbaModel<T>, ws: &mut AbaWorkspace<T>, sc: &[(T, T); NJ]) {
    for i in 0..NJ {
        let j = &model.joints[i];
        let (s, c) = sc[i];
        match j.frame {
            // (sin, cos) of theta0 + q: the entries of R_k(theta0) R_k(q).
            JointFrame::X { c0, s0 } | JointFrame::Y { c0, s0 } | JointFrame::Z { c0, s0 } => ws.sc[i] = compose_sc(c0, s0, s, c),
            JointFrame::General => ws.rot[i] = j.placement_rotation * axis_angle_sc(&j.axis, s, c),
        }
    }
}

/// Pass 1 at joint `i`: velocity, velocity-product acceleration and bias force (Table 7.1,
/// first loop). Real-time safe.
#[inline(always)]
pub fn aba_pass1<T: Arithmetic, R: AbaRot<T>, P: Translation<T>>(x: &R, p: &P, j: &AbaJoint<T>, ws: &mut AbaWorkspace<T>, i: usize, v_p: &mut Vec3<T>, w_p: &mut Vec3<T>, qd: T) {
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
    // The rigid-body inertia is added where pass 2 needs it ([`rigid_inertia`]).
    *v_p = v;
    *w_p = w;
}

/// The body's rigid-body inertia about its joint origin, `I = [[m E, -[mc]x], [[mc]x, I_o]]`,
/// as the blocks `(a, b, c)` of an articulated inertia.
#[inline(always)]
fn rigid_inertia<T: Arithmetic>(j: &AbaJoint<T>) -> (Sym3<T>, Mat3<T>, Sym3<T>) {
    let (z, m, mc) = (T::zero(), j.mass, j.mass_com);
    (Sym3 { xx: m, yy: m, zz: m, xy: z, xz: z, yz: z }, Mat3::new(z, mc[2], -mc[1], -mc[2], z, mc[0], mc[1], -mc[0], z), Sym3::from_mat(&j.inertia_origin))
}

/// Pass 2 at joint `i`: `U`, `D`, `u`, and the articulated inertia and bias force added to the
/// parent's (Table 7.1, second loop). The workspace's `ia_*[i]` hold `I^A_i` once joint `i + 1`
/// has passed (the rigid-body inertia plus the child's share); the last body's is its
/// rigid-body inertia. `PARENT_K < 3`: as [`crate::dynamics::rnea_backward_step`]'s (the joint
/// loop passes 3). Real-time safe.
#[inline(always)]
pub fn aba_pass2<T: Arithmetic, R: AbaRot<T>, P: Translation<T>, const PARENT_K: usize>(x: &R, p: &P, model: &AbaModel<T>, ws: &mut AbaWorkspace<T>, i: usize, tau: T) {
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
/// Real-time safe.
#[inline(always)]
pub fn aba_pass3<T: Arithmetic, R: AbaRot<T>, P: Translation<T>>(x: &R, p: &P, ws: &AbaWorkspace<T>, i: usize, a_p: &mut Vec3<T>, alpha_p: &mut Vec3<T>) -> T {
    let a = x.rot_t(&(*a_p + p.rcross(alpha_p))) + ws.c_lin[i];
    let alpha = x.rot_t(alpha_p) + ws.c_ang[i];
    let qdd = (ws.u[i] - ws.u_lin[i].dot(&a) - ws.u_ang[i].dot(&alpha)) * ws.dinv[i];
    *a_p = a;
    *alpha_p = alpha + x.s(qdd);
    qdd
}
