//! The one seam between the reference core and a fast layer: [`Kernels`], the functions a
//! step and the plant call, with [`ReferenceKernels`] (this crate's plain code) as default.
//! A kernels crate implements it; the core never depends on one.

use crate::aba::{self, AbaModel, AbaWorkspace};
use crate::rbf::{AdaptiveLaw, ExactNorm, RbfBasis, RbfNetwork};
use crate::{dynamics, JointVec, Model, Real, Vec3, Workspace, NJ};

/// The hot functions of the controller and the plant, as one implementation runs them. Each
/// default is the reference; an implementation computes the same function, to the bit or
/// within a bound its tests state.
pub trait Kernels<T: Real>: Clone + core::fmt::Debug + 'static {
    /// How eq. (3) is evaluated.
    type Basis<const N: usize>: RbfBasis<T, N>;
    /// How eq. (8)'s Euler step and projection are run.
    type Law<const N: usize>: AdaptiveLaw<T, N>;
    /// [`dynamics::rnea`]. Real-time safe.
    #[inline(always)]
    fn rnea(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, qd: &JointVec<T>, qdd: &JointVec<T>) -> JointVec<T> {
        dynamics::rnea(model, ws, q, qd, qdd)
    }
    /// [`dynamics::tool0_position`]. Real-time safe.
    #[inline(always)]
    fn tool0_position(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) -> Vec3<T> {
        dynamics::tool0_position(model, ws, q)
    }
    /// [`aba::aba_sin_cos`]. Real-time safe.
    #[inline(always)]
    fn aba_sin_cos(model: &AbaModel<T>, ws: &mut AbaWorkspace<T>, sc: &[(T, T); NJ], qd: &JointVec<T>, tau: &JointVec<T>) -> JointVec<T> {
        aba::aba_sin_cos(model, ws, sc, qd, tau)
    }
    /// [`aba::joint_sin_cos`]. Real-time safe.
    #[inline(always)]
    fn joint_sin_cos(q: &JointVec<T>) -> [(T, T); NJ] {
        aba::joint_sin_cos(q)
    }
    /// [`Real::sqrt_`] (correctly rounded either way: the same bits). Real-time safe.
    #[inline(always)]
    fn sqrt(x: T) -> T {
        x.sqrt_()
    }
}

/// The reference: the core's own functions, [`RbfNetwork`]'s direct eq. (3) and the exact
/// norm of [`ExactNorm`].
#[derive(Clone, Copy, Debug, Default)]
pub struct ReferenceKernels;

impl<T: Real> Kernels<T> for ReferenceKernels {
    type Basis<const N: usize> = RbfNetwork<T, N>;
    type Law<const N: usize> = ExactNorm;
}
