//! Four `f64` lanes as one scalar of `+ - * /` ([`F64x4`]), and the articulated-body algorithm
//! on four arms' states at once ([`aba_sin_cos_x4`]): the reference's passes instantiated on
//! lanes, so each lane does the `f64` operations in the same order and keeps their bits.
//! SSE2 registers (two a lane value) on x86-64, where SSE2 is the baseline; an array elsewhere.

use core::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};
use nalgebra::SMatrix;
use rbfst_controller::aba::{AbaJoint, AbaModel, AbaWorkspace};
use rbfst_controller::model::JointFrame;
use rbfst_controller::{JointVec, NJ};

/// Four `f64`, each operation done on each lane as `f64` does it (IEEE 754, rounded to
/// nearest; negation flips the sign bit). Equality holds when every lane is equal.
#[derive(Clone, Copy)]
#[repr(C, align(16))]
pub struct F64x4(imp::Lanes);

impl F64x4 {
    /// The lanes `x`.
    #[inline(always)]
    pub fn new(x: [f64; 4]) -> Self {
        F64x4(imp::from_array(x))
    }
    /// Every lane `x`.
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        F64x4::new([x; 4])
    }
    /// The lanes.
    #[inline(always)]
    pub fn to_array(self) -> [f64; 4] {
        imp::to_array(self.0)
    }
}

#[cfg(target_arch = "x86_64")]
mod imp {
    use core::arch::x86_64::*;
    /// Lanes 0-1 and 2-3.
    pub type Lanes = (__m128d, __m128d);
    #[inline(always)]
    pub fn from_array(x: [f64; 4]) -> Lanes {
        // SAFETY (here and below): SSE2 is part of x86-64's baseline, every x86-64 CPU has it.
        unsafe { (_mm_set_pd(x[1], x[0]), _mm_set_pd(x[3], x[2])) }
    }
    #[inline(always)]
    pub fn to_array(x: Lanes) -> [f64; 4] {
        // SAFETY: two __m128d are 32 bytes of four f64 in lane order.
        unsafe { core::mem::transmute::<Lanes, [f64; 4]>(x) }
    }
    macro_rules! binary {
        ($name:ident, $op:ident) => {
            #[inline(always)]
            pub fn $name(a: Lanes, b: Lanes) -> Lanes {
                // SAFETY: SSE2 (above).
                unsafe { ($op(a.0, b.0), $op(a.1, b.1)) }
            }
        };
    }
    binary!(add, _mm_add_pd);
    binary!(sub, _mm_sub_pd);
    binary!(mul, _mm_mul_pd);
    binary!(div, _mm_div_pd);
    #[inline(always)]
    pub fn neg(a: Lanes) -> Lanes {
        // SAFETY: SSE2 (above).
        unsafe {
            let sign = _mm_set1_pd(-0.0);
            (_mm_xor_pd(a.0, sign), _mm_xor_pd(a.1, sign))
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod imp {
    pub type Lanes = [f64; 4];
    #[inline(always)]
    pub fn from_array(x: [f64; 4]) -> Lanes {
        x
    }
    #[inline(always)]
    pub fn to_array(x: Lanes) -> [f64; 4] {
        x
    }
    macro_rules! binary {
        ($name:ident, $op:tt) => {
            #[inline(always)]
            pub fn $name(a: Lanes, b: Lanes) -> Lanes {
                core::array::from_fn(|l| a[l] $op b[l])
            }
        };
    }
    binary!(add, +);
    binary!(sub, -);
    binary!(mul, *);
    binary!(div, /);
    #[inline(always)]
    pub fn neg(a: Lanes) -> Lanes {
        a.map(|x| -x)
    }
}

macro_rules! operator {
    ($trait:ident, $method:ident, $assign:ident, $assign_method:ident, $f:ident) => {
        impl $trait for F64x4 {
            type Output = F64x4;
            #[inline(always)]
            fn $method(self, o: F64x4) -> F64x4 {
                F64x4(imp::$f(self.0, o.0))
            }
        }
        impl $assign for F64x4 {
            #[inline(always)]
            fn $assign_method(&mut self, o: F64x4) {
                *self = F64x4(imp::$f(self.0, o.0));
            }
        }
    };
}
operator!(Add, add, AddAssign, add_assign, add);
operator!(Sub, sub, SubAssign, sub_assign, sub);
operator!(Mul, mul, MulAssign, mul_assign, mul);
operator!(Div, div, DivAssign, div_assign, div);

impl Neg for F64x4 {
    type Output = F64x4;
    #[inline(always)]
    fn neg(self) -> F64x4 {
        F64x4(imp::neg(self.0))
    }
}

impl PartialEq for F64x4 {
    #[inline(always)]
    fn eq(&self, o: &F64x4) -> bool {
        self.to_array() == o.to_array()
    }
}

impl core::fmt::Debug for F64x4 {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "F64x4({:?})", self.to_array())
    }
}

impl num_traits::Zero for F64x4 {
    #[inline(always)]
    fn zero() -> Self {
        F64x4::splat(0.0)
    }
    #[inline(always)]
    fn is_zero(&self) -> bool {
        self.to_array().iter().all(|x| *x == 0.0)
    }
}

impl num_traits::One for F64x4 {
    #[inline(always)]
    fn one() -> Self {
        F64x4::splat(1.0)
    }
}

/// Lane `l` of `m`'s entries from `ms[l]`.
fn gather<const R: usize, const C: usize>(ms: [&SMatrix<f64, R, C>; 4]) -> SMatrix<F64x4, R, C> {
    SMatrix::from_fn(|r, c| F64x4::new(ms.map(|m| m[(r, c)])))
}

/// One joint's frame from the four lanes' (the same kind in each), or `None`.
fn gather_frame(fs: [&JointFrame<f64>; 4]) -> Option<JointFrame<F64x4>> {
    let plane = |f: &JointFrame<f64>| match *f {
        JointFrame::X { c0, s0 } => Some((0, c0, s0)),
        JointFrame::Y { c0, s0 } => Some((1, c0, s0)),
        JointFrame::Z { c0, s0 } => Some((2, c0, s0)),
        JointFrame::General => None,
    };
    let p = fs.map(plane);
    if p.iter().all(Option::is_none) {
        return Some(JointFrame::General);
    }
    let p = [p[0]?, p[1]?, p[2]?, p[3]?];
    if p.iter().any(|x| x.0 != p[0].0) {
        return None;
    }
    let (c0, s0) = (F64x4::new(p.map(|x| x.1)), F64x4::new(p.map(|x| x.2)));
    Some(match p[0].0 {
        0 => JointFrame::X { c0, s0 },
        1 => JointFrame::Y { c0, s0 },
        _ => JointFrame::Z { c0, s0 },
    })
}

/// The four models as one on lanes, when they are one chain: the same joint kinds and the
/// same zero components of each joint's translation (so the ABA takes in every lane the path
/// it takes for that lane's model alone: the unrolled chain or the joint loops). `None`
/// otherwise. Not real-time relevant (built once per group of plants).
pub fn lanes_model(models: [&AbaModel<f64>; 4]) -> Option<AbaModel<F64x4>> {
    let mut joints = [None; NJ];
    for (i, slot) in joints.iter_mut().enumerate() {
        let js: [&AbaJoint<f64>; 4] = models.map(|m| &m.joints[i]);
        let zeros = |j: &AbaJoint<f64>| j.trans.map(|x| x == 0.0);
        if js.iter().any(|j| zeros(j) != zeros(js[0])) {
            return None;
        }
        let scalar = |f: fn(&AbaJoint<f64>) -> f64| F64x4::new(js.map(f));
        *slot = Some(AbaJoint {
            frame: gather_frame(js.map(|j| &j.frame))?,
            placement_rotation: gather(js.map(|j| &j.placement_rotation)),
            axis: gather(js.map(|j| &j.axis)),
            trans: gather(js.map(|j| &j.trans)),
            mass: scalar(|j| j.mass),
            mass_com: gather(js.map(|j| &j.mass_com)),
            inertia_origin: gather(js.map(|j| &j.inertia_origin)),
            armature: scalar(|j| j.armature),
        });
    }
    let joints = joints.map(|j| j.expect("every joint was set above"));
    Some(AbaModel { joints, gravity: gather(models.map(|m| &m.gravity)) })
}

/// Lane `l` of each joint's value from `xs[l]`.
#[inline(always)]
pub fn gather_joints(xs: [&JointVec<f64>; 4]) -> JointVec<F64x4> {
    gather(xs)
}

/// Lane `l` of each joint's `(sin, cos)` from `sc[l]`.
#[inline(always)]
pub fn gather_sin_cos(sc: &[[(f64, f64); NJ]; 4]) -> [(F64x4, F64x4); NJ] {
    core::array::from_fn(|i| (F64x4::new(sc.map(|s| s[i].0)), F64x4::new(sc.map(|s| s[i].1))))
}

/// Lane `l` of the result: `[x[0][l], ..., x[NJ-1][l]]`.
#[inline(always)]
pub fn lane(x: &JointVec<F64x4>, l: usize) -> JointVec<f64> {
    JointVec::from_fn(|i, _| x[i].to_array()[l])
}

/// [`rbfst_controller::aba::aba_sin_cos`] of four states of [`lanes_model`]'s four models:
/// lane `l` of the result is, to the bit, [`crate::portable::aba_sin_cos`] (the unrolled
/// chain or the reference's joint loops, as for `models[l]` alone) of lane `l` of the inputs.
/// The AVX2 build where the CPU has it (`crate::x86::aba_sin_cos_x4_avx2`), else
/// [`aba_sin_cos_x4_portable`]. Real-time safe.
#[inline(always)]
pub fn aba_sin_cos_x4(model: &AbaModel<F64x4>, ws: &mut AbaWorkspace<F64x4>, sc: &[(F64x4, F64x4); NJ], qd: &JointVec<F64x4>, tau: &JointVec<F64x4>) -> JointVec<F64x4> {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    if crate::x86::avx2() {
        // SAFETY: the CPU has AVX2 (checked).
        return unsafe { crate::x86::aba_sin_cos_x4_avx2(model, ws, sc, qd, tau) };
    }
    aba_sin_cos_x4_portable(model, ws, sc, qd, tau)
}

/// [`aba_sin_cos_x4`] without target features. Real-time safe.
#[inline(never)]
pub fn aba_sin_cos_x4_portable(model: &AbaModel<F64x4>, ws: &mut AbaWorkspace<F64x4>, sc: &[(F64x4, F64x4); NJ], qd: &JointVec<F64x4>, tau: &JointVec<F64x4>) -> JointVec<F64x4> {
    crate::portable::aba_sin_cos(model, ws, sc, qd, tau)
}
