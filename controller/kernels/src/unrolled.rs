//! Joint loops unrolled for one chain's joint kinds, known at compile time: the reference's
//! per-joint steps with the same arguments (so the same bits), without the per-joint dispatch.
//! [`unrolled_chain!`] writes them from a list of kinds that `rbfst gen-model` generates.

use rbfst_controller::aba::Translation;
use rbfst_controller::model::JointFrame;
use rbfst_controller::{Arithmetic, Vec3};

/// A joint translation whose zero components are known at compile time (`M`: bit 0 x, bit 1
/// y, bit 2 z non-zero). Its cross products leave out the products with zero; every other
/// product and difference is the dense formula's, so a result differs from the dense one at
/// most in the sign of a zero, which no later operation of the ABA turns into a different
/// non-zero value (tested against the reference, bit for bit up to the sign of zeros).
#[derive(Clone, Copy, Debug)]
pub struct SparseTrans<T: Arithmetic, const M: u8>(pub Vec3<T>);

impl<T: Arithmetic, const M: u8> SparseTrans<T, M> {
    #[inline(always)]
    fn product(&self, k: usize, x: T) -> Option<T> {
        (M & (1 << k) != 0).then(|| self.0[k] * x)
    }
}

/// `a - b` where an absent term is a zero product.
#[inline(always)]
fn diff<T: Arithmetic>(a: Option<T>, b: Option<T>) -> T {
    match (a, b) {
        (Some(a), Some(b)) => a - b,
        (Some(a), None) => a,
        (None, Some(b)) => -b,
        (None, None) => T::zero(),
    }
}

impl<T: Arithmetic, const M: u8> Translation<T> for SparseTrans<T, M> {
    #[inline(always)]
    fn cross(&self, v: &Vec3<T>) -> Vec3<T> {
        let m = |k, x| self.product(k, x);
        Vec3::new(diff(m(1, v[2]), m(2, v[1])), diff(m(2, v[0]), m(0, v[2])), diff(m(0, v[1]), m(1, v[0])))
    }
    #[inline(always)]
    fn rcross(&self, v: &Vec3<T>) -> Vec3<T> {
        let m = |k, x| self.product(k, x);
        Vec3::new(diff(m(2, v[1]), m(1, v[2])), diff(m(0, v[2]), m(2, v[0])), diff(m(1, v[0]), m(0, v[1])))
    }
}

/// 0, 1, 2 for an X, Y, Z joint, 3 for a General one.
#[inline(always)]
pub fn axis_index<T: Arithmetic>(f: &JointFrame<T>) -> usize {
    match f {
        JointFrame::X { .. } => 0,
        JointFrame::Y { .. } => 1,
        JointFrame::Z { .. } => 2,
        JointFrame::General => 3,
    }
}

/// Which components of `t` are non-zero (bit 0 x, 1 y, 2 z).
#[inline(always)]
pub fn translation_mask<T: Arithmetic>(t: &Vec3<T>) -> u8 {
    (0..3).map(|k| ((t[k] != T::zero()) as u8) << k).sum()
}

/// A module of RNEA and ABA passes unrolled for one chain: `forward` lists `(joint, axis,
/// translation mask)` from the base, `backward` `(joint, axis, translation mask, PARENT_K)`
/// from the tip (`PARENT_K` the root's axis for joint 1, else 3; see
/// `rbfst_controller::dynamics::rnea_backward_step`).
#[macro_export]
macro_rules! unrolled_chain {
    ($(#[$doc:meta])* $name:ident, forward [$(($fi:literal, $fk:literal, $fm:literal)),* $(,)?], backward [$(($bi:literal, $bk:literal, $bm:literal, $bp:literal)),* $(,)?]) => {
        $(#[$doc])*
        pub mod $name {
            use rbfst_controller::aba::{aba_pass1, aba_pass2, aba_pass3, AbaModel, AbaWorkspace};
            use rbfst_controller::dynamics::{rnea_backward_step, rnea_forward_step, AxisRot, Motion};
            use rbfst_controller::{Arithmetic, JointVec, Model, Real, Vec3, Workspace, NJ};
            use $crate::unrolled::{axis_index, translation_mask, SparseTrans};

            /// Each joint's axis (0, 1, 2: x, y, z of its frame).
            pub const AXES: [usize; NJ] = [$($fk),*];
            /// Each joint's translation sparsity (bit 0 x, 1 y, 2 z non-zero).
            pub const TRANSLATION_MASKS: [u8; NJ] = [$($fm),*];

            /// Whether `model`'s joints have these axes (the RNEA's kinds).
            #[inline(always)]
            pub fn matches_rnea<T: Real>(model: &Model<T>) -> bool {
                (0..NJ).all(|i| axis_index(&model.frames()[i]) == AXES[i])
            }

            /// Whether `model`'s joints have these axes and translation sparsities.
            #[inline(always)]
            pub fn matches_aba<T: Arithmetic>(model: &AbaModel<T>) -> bool {
                (0..NJ).all(|i| axis_index(&model.joints[i].frame) == AXES[i] && translation_mask(&model.joints[i].trans) == TRANSLATION_MASKS[i])
            }

            /// `rbfst_controller::dynamics::rnea_from_rotations` (with gravity) unrolled.
            #[inline(always)]
            pub fn rnea_from_rotations<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, qd: &JointVec<T>, qdd: &JointVec<T>) -> JointVec<T> {
                let mut p = Motion::base(model, true);
                $(rnea_forward_step(&AxisRot::<T, $fk>::new(ws.plane_sin_cos()[$fi]), model, ws, $fi, &mut p, qd[$fi], qdd[$fi]);)*
                let mut tau = JointVec::zeros();
                $(tau[$bi] = rnea_backward_step::<T, _, $bp>(&AxisRot::<T, $bk>::new(ws.plane_sin_cos()[$bi]), model, ws, $bi, qdd[$bi]);)*
                tau
            }

            /// The three passes of `rbfst_controller::aba::aba_sin_cos` unrolled (after
            /// `aba_rotations`).
            #[inline(always)]
            pub fn aba_from_rotations<T: Arithmetic>(model: &AbaModel<T>, ws: &mut AbaWorkspace<T>, qd: &JointVec<T>, tau: &JointVec<T>) -> JointVec<T> {
                let (mut v_p, mut w_p) = (Vec3::zeros(), Vec3::zeros());
                $(aba_pass1(&AxisRot::<T, $fk>::new(ws.plane_sin_cos()[$fi]), &SparseTrans::<T, $fm>(model.joints[$fi].trans), &model.joints[$fi], ws, $fi, &mut v_p, &mut w_p, qd[$fi]);)*
                $(aba_pass2::<T, _, _, $bp>(&AxisRot::<T, $bk>::new(ws.plane_sin_cos()[$bi]), &SparseTrans::<T, $bm>(model.joints[$bi].trans), model, ws, $bi, tau[$bi]);)*
                let (mut a_p, mut alpha_p) = (-model.gravity, Vec3::zeros());
                let mut qdd = JointVec::zeros();
                $(qdd[$fi] = aba_pass3(&AxisRot::<T, $fk>::new(ws.plane_sin_cos()[$fi]), &SparseTrans::<T, $fm>(model.joints[$fi].trans), ws, $fi, &mut a_p, &mut alpha_p);)*
                qdd
            }
        }
    };
}
