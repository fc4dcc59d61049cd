//! Forward dynamics by the articulated-body algorithm (ABA; Featherstone, *Rigid Body Dynamics
//! Algorithms*, 2008, Table 7.1): `qdd = M(q)^-1 (tau - C(q, qd) qd - g(q))` in O(n), without
//! forming or factorising M. What the plant's integrator evaluates several times per
//! millisecond; the controller keeps the CRBA (it needs M itself, eq. 6).
//!
//! The model is preprocessed once ([`AbaModel::new`]): every joint frame is re-expressed in an
//! *aligned* frame whose z axis is the joint axis (`frame_i' = frame_i A_i`, `A_i e_z = axis_i`,
//! exact signed permutations for coordinate axes). Then every joint is a rotation about z —
//! `X_i = (A_{i-1}^T P_i A_i) Rz(q_i)` — and the motion subspace is `S = e_z` (angular), so the
//! algorithm reads single matrix columns instead of multiplying by S. Accelerations are
//! frame-independent, so the result equals [`crate::dynamics::forward_dynamics`] (tested to
//! 1e-10, and against Pinocchio's `aba` to 1e-9).
//!
//! Conventions are those of [`crate::dynamics`]: spatial vectors (linear, angular) in the
//! body frame at its origin, gravity as a base acceleration `-g`, armature `a_i` adds to the
//! joint's articulated inertia `D_i` (= adding `diag(a)` to M).
//!
//! Real-time safe: no allocation, no locks, no syscalls, no panics, constant work whatever
//! the input (non-finite inputs give non-finite outputs).

use crate::{JointVec, Mat3, Model, Real, Vec3, NJ};

/// One joint of the preprocessed model, in aligned frames (joint axis = z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AbaJoint<T: Real> {
    /// Rotation of the aligned joint frame at q = 0 in the parent's aligned frame: `A_{i-1}^T P_i A_i`.
    pub rot0: Mat3<T>,
    /// Origin of the joint frame in the parent's aligned frame, m.
    pub trans: Vec3<T>,
    /// Link mass, kg.
    pub mass: T,
    /// First moment `m c` (c: centre of mass in the aligned frame), kg m.
    pub mass_com: Vec3<T>,
    /// Rotational inertia about the joint origin, aligned axes: `I_c + m (|c|^2 E - c c^T)`, kg m^2.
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

/// A rotation `A` with `A e_z = k` for a unit `k`: an exact signed permutation when `k` is a
/// coordinate axis (the URDF's case), otherwise the rotation about `e_z x k`.
fn align_z_to<T: Real>(k: &Vec3<T>) -> Mat3<T> {
    let (o, z) = (T::one(), T::zero());
    let exact = |x: T| x == o || x == -o;
    if exact(k[2]) && k[0] == z && k[1] == z {
        // z -> +-z: identity, or a half turn about x.
        return if k[2] == o { Mat3::identity() } else { Mat3::new(o, z, z, z, -o, z, z, z, -o) };
    }
    if exact(k[1]) && k[0] == z && k[2] == z {
        // z -> +-y: a quarter turn about -+x. Columns: e_x, -+e_z, +-e_y.
        let s = k[1];
        return Mat3::new(o, z, z, z, z, s, z, -s, z);
    }
    if exact(k[0]) && k[1] == z && k[2] == z {
        // z -> +-x: a quarter turn about +-y. Columns: -+e_z, e_y, +-e_x.
        let s = k[0];
        return Mat3::new(z, z, s, z, o, z, -s, z, z);
    }
    // General axis: Rodrigues rotation taking e_z to k (k not +-e_z here).
    let ez = Vec3::new(z, z, o);
    let axis = ez.cross(k);
    let s = axis.norm();
    let c = k[2];
    let n = axis / s;
    let kx = Mat3::new(z, -n[2], n[1], n[2], z, -n[0], -n[1], n[0], z);
    Mat3::identity() + kx * s + kx * kx * (o - c)
}

impl<T: Real> AbaModel<T> {
    /// Preprocesses `model` (joint axes must be unit vectors, as [`Model`] has them).
    /// Not real-time relevant (called once at configure).
    pub fn new(model: &Model<T>) -> Self {
        let mut prev = Mat3::identity();
        let joints = core::array::from_fn(|i| {
            let j = &model.joints[i];
            let a = align_z_to(&j.axis);
            let at = a.transpose();
            let c = at * j.com;
            let ic = at * j.inertia * a;
            let inertia_origin = ic + (Mat3::identity() * c.norm_squared() - c * c.transpose()) * j.mass;
            let joint = AbaJoint {
                rot0: prev.transpose() * j.placement_rotation * a,
                trans: prev.transpose() * j.placement_translation,
                mass: j.mass,
                mass_com: c * j.mass,
                inertia_origin,
                armature: j.armature,
            };
            prev = a;
            joint
        });
        AbaModel { joints, gravity: model.gravity }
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
        Sym3 { xx: z, yy: z, zz: z, xy: z, xz: z, yz: z }
    }
    /// The symmetric part's entries of a matrix that is symmetric.
    #[inline(always)]
    fn from_mat(m: &Mat3<T>) -> Self {
        Sym3 { xx: m[(0, 0)], yy: m[(1, 1)], zz: m[(2, 2)], xy: m[(0, 1)], xz: m[(0, 2)], yz: m[(1, 2)] }
    }
    #[inline(always)]
    fn col2(&self) -> Vec3<T> {
        Vec3::new(self.xz, self.yz, self.zz)
    }
    /// `S v` for `v = (x, y, 0)`.
    #[inline(always)]
    fn mul_xy(&self, v: &Vec3<T>) -> Vec3<T> {
        Vec3::new(self.xx * v[0] + self.xy * v[1], self.xy * v[0] + self.yy * v[1], self.xz * v[0] + self.yz * v[1])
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
        Sym3 { xx: r0.dot(&t0), yy: r1.dot(&t1), zz: r2.dot(&t2), xy: r0.dot(&t1), xz: r0.dot(&t2), yz: r1.dot(&t2) }
    }
    /// `[p]x M` for a symmetric `M` (a general matrix).
    #[inline(always)]
    fn cross_left(&self, p: &Vec3<T>) -> Mat3<T> {
        let c0 = Vec3::new(self.xx, self.xy, self.xz);
        let c1 = Vec3::new(self.xy, self.yy, self.yz);
        let c2 = Vec3::new(self.xz, self.yz, self.zz);
        Mat3::from_columns(&[p.cross(&c0), p.cross(&c1), p.cross(&c2)])
    }
}

/// Preallocated data of the ABA. Create once, reuse every call.
#[derive(Clone, Debug)]
pub struct AbaWorkspace<T: Real> {
    rot: [Mat3<T>; NJ],
    // Velocity-product accelerations c_i (linear, angular); their z components are 0.
    c_lin: [Vec3<T>; NJ],
    c_ang: [Vec3<T>; NJ],
    // Articulated inertias [[a, b], [b^T, cc]] and bias forces (linear, angular).
    ia_a: [Sym3<T>; NJ],
    ia_b: [Mat3<T>; NJ],
    ia_c: [Sym3<T>; NJ],
    pa_lin: [Vec3<T>; NJ],
    pa_ang: [Vec3<T>; NJ],
    // U_i = I^A_i S_i (linear, angular), D_i, u_i.
    u_lin: [Vec3<T>; NJ],
    u_ang: [Vec3<T>; NJ],
    d: [T; NJ],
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
            d: [T::zero(); NJ],
            u: [T::zero(); NJ],
        }
    }
}

/// `[p]x M`: the cross product of `p` with each column of `m`.
#[inline(always)]
fn cross_mat<T: Real>(p: &Vec3<T>, m: &Mat3<T>) -> Mat3<T> {
    Mat3::from_columns(&[p.cross(&m.column(0)), p.cross(&m.column(1)), p.cross(&m.column(2))])
}

/// Forward dynamics `qdd = M(q)^-1 (tau - C(q, qd) qd - g(q))`, rad/s^2 (armature included),
/// by the ABA. Non-finite inputs give non-finite outputs; a non-positive articulated inertia
/// `D_i` (impossible for a physical model) gives a non-finite result too. Real-time safe.
pub fn aba<T: Real>(model: &AbaModel<T>, ws: &mut AbaWorkspace<T>, q: &JointVec<T>, qd: &JointVec<T>, tau: &JointVec<T>) -> JointVec<T> {
    let mut sin_cos = [(T::zero(), T::one()); NJ];
    for i in 0..NJ {
        sin_cos[i] = q[i].sin_cos_();
    }
    aba_sin_cos(model, ws, &sin_cos, qd, tau)
}

/// [`aba`] with `(sin q_i, cos q_i)` given (callers that already have them). Real-time safe.
pub fn aba_sin_cos<T: Real>(
    model: &AbaModel<T>,
    ws: &mut AbaWorkspace<T>,
    sin_cos: &[(T, T); NJ],
    qd: &JointVec<T>,
    tau: &JointVec<T>,
) -> JointVec<T> {
    let z = T::zero();
    // Pass 1, outwards: placements, velocities, velocity-product accelerations, rigid-body
    // inertias and bias forces.
    let mut v_p = Vec3::zeros();
    let mut w_p = Vec3::zeros();
    for i in 0..NJ {
        let j = &model.joints[i];
        let (s, c) = sin_cos[i];
        // R = rot0 Rz(q): columns (r0 c + r1 s, -r0 s + r1 c, r2).
        let r0 = j.rot0.column(0).into_owned();
        let r1 = j.rot0.column(1).into_owned();
        let rot = Mat3::from_columns(&[r0 * c + r1 * s, r1 * c - r0 * s, j.rot0.column(2).into_owned()]);
        let rt = rot.transpose();
        let mut w = rt * w_p;
        w[2] += qd[i];
        let v = rt * (v_p + w_p.cross(&j.trans));
        // c = v x (S qd) with S = (0, e_z): (v x e_z qd, w x e_z qd).
        ws.c_lin[i] = Vec3::new(v[1] * qd[i], -v[0] * qd[i], z);
        ws.c_ang[i] = Vec3::new(w[1] * qd[i], -w[0] * qd[i], z);
        // h = I v: linear m v - mc x w, angular mc x v + I_o w.
        let m = j.mass;
        let mc = j.mass_com;
        let h_lin = v * m - mc.cross(&w);
        let h_ang = mc.cross(&v) + j.inertia_origin * w;
        // p = v x* h = (w x h_lin, w x h_ang + v x h_lin).
        ws.pa_lin[i] = w.cross(&h_lin);
        ws.pa_ang[i] = w.cross(&h_ang) + v.cross(&h_lin);
        // I = [[m E, -[mc]x], [[mc]x, I_o]].
        ws.ia_a[i] = Sym3 { xx: m, yy: m, zz: m, xy: z, xz: z, yz: z };
        ws.ia_b[i] = Mat3::new(z, mc[2], -mc[1], -mc[2], z, mc[0], mc[1], -mc[0], z);
        ws.ia_c[i] = Sym3::from_mat(&j.inertia_origin);
        ws.rot[i] = rot;
        v_p = v;
        w_p = w;
    }
    // Pass 2, inwards: articulated inertias and bias forces.
    for i in (0..NJ).rev() {
        let (a, b, cc) = (ws.ia_a[i], ws.ia_b[i], ws.ia_c[i]);
        // U = I^A S: the angular-z column.
        let u_lin = b.column(2).into_owned();
        let u_ang = cc.col2();
        let d = u_ang[2] + model.joints[i].armature;
        let u = tau[i] - ws.pa_ang[i][2];
        ws.u_lin[i] = u_lin;
        ws.u_ang[i] = u_ang;
        ws.d[i] = d;
        ws.u[i] = u;
        if i == 0 {
            break;
        }
        let dinv = T::one() / d;
        // I^a = I^A - U U^T / D.
        let ul_s = u_lin * dinv;
        let ua_s = u_ang * dinv;
        let a = a.sub_outer(&ul_s, &u_lin);
        let b = b - ul_s * u_ang.transpose();
        let cc = cc.sub_outer(&ua_s, &u_ang);
        // p^a = p^A + I^a c + U u / D (c has no z component).
        let (cl, ca) = (ws.c_lin[i], ws.c_ang[i]);
        let b_ca = b.column(0) * ca[0] + b.column(1) * ca[1];
        let bt_cl = Vec3::new(b[(0, 0)] * cl[0] + b[(1, 0)] * cl[1], b[(0, 1)] * cl[0] + b[(1, 1)] * cl[1], b[(0, 2)] * cl[0] + b[(1, 2)] * cl[1]);
        let pl = ws.pa_lin[i] + a.mul_xy(&cl) + b_ca + ul_s * u;
        let pn = ws.pa_ang[i] + bt_cl + cc.mul_xy(&ca) + ua_s * u;
        // To the parent: rotate by R, then move the origin by p (X^T I X, X^T f):
        // A' = A_r, B' = B_r - A_r [p]x = B_r + ([p]x A_r)^T,
        // C' = C_r + [p]x B_r + ([p]x B_r)^T - [p]x A_r [p]x, with -[p]x A_r [p]x = [p]x ([p]x A_r)^T.
        let rot = ws.rot[i];
        let rt = rot.transpose();
        let p = model.joints[i].trans;
        let ar = a.rotate(&rot);
        let br = rot * b * rt;
        let cr = cc.rotate(&rot);
        let k = ar.cross_left(&p); // [p]x A_r
        let l = cross_mat(&p, &br); // [p]x B_r
        // m = [p]x K^T: entry (i, j) = (p x K^T e_j)_i, K^T e_j = row j of K; only i <= j.
        let krow = |r: usize| Vec3::new(k[(r, 0)], k[(r, 1)], k[(r, 2)]);
        let (m0, m1, m2) = (p.cross(&krow(0)), p.cross(&krow(1)), p.cross(&krow(2)));
        let c_new = Sym3 {
            xx: cr.xx + l[(0, 0)] * (T::one() + T::one()) + m0[0],
            yy: cr.yy + l[(1, 1)] * (T::one() + T::one()) + m1[1],
            zz: cr.zz + l[(2, 2)] * (T::one() + T::one()) + m2[2],
            xy: cr.xy + l[(0, 1)] + l[(1, 0)] + m1[0],
            xz: cr.xz + l[(0, 2)] + l[(2, 0)] + m2[0],
            yz: cr.yz + l[(1, 2)] + l[(2, 1)] + m2[1],
        };
        ws.ia_a[i - 1].add(&ar);
        ws.ia_b[i - 1] += br + k.transpose();
        ws.ia_c[i - 1].add(&c_new);
        let fl = rot * pl;
        ws.pa_lin[i - 1] += fl;
        ws.pa_ang[i - 1] += rot * pn + p.cross(&fl);
    }
    // Pass 3, outwards: accelerations.
    let mut a_p = -model.gravity;
    let mut alpha_p = Vec3::zeros();
    let mut qdd = JointVec::zeros();
    for i in 0..NJ {
        let rt = ws.rot[i].transpose();
        let p = model.joints[i].trans;
        let a = rt * (a_p + alpha_p.cross(&p)) + ws.c_lin[i];
        let mut alpha = rt * alpha_p + ws.c_ang[i];
        let x = (ws.u[i] - ws.u_lin[i].dot(&a) - ws.u_ang[i].dot(&alpha)) / ws.d[i];
        alpha[2] += x;
        qdd[i] = x;
        a_p = a;
        alpha_p = alpha;
    }
    qdd
}
