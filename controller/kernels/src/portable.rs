//! The dynamics kernels without target features: the unrolled chain where the model has its
//! joint kinds, the reference's joint loops otherwise.

use crate::chains::ur10;
use rbfst_controller::aba::{self, AbaModel, AbaWorkspace};
use rbfst_controller::dynamics;
use rbfst_controller::{Arithmetic, JointVec, Model, Real, Workspace, NJ};

/// [`dynamics::rnea`]. Real-time safe.
#[inline(always)]
pub fn rnea<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, qd: &JointVec<T>, qdd: &JointVec<T>) -> JointVec<T> {
    dynamics::joint_rotations(model, ws, q);
    rnea_from_rotations(model, ws, qd, qdd)
}

/// [`dynamics::rnea`] with the joints' `(sin, cos)` given. Real-time safe.
#[inline(always)]
pub fn rnea_from_sin_cos<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, sc: &[(T, T); NJ], qd: &JointVec<T>, qdd: &JointVec<T>) -> JointVec<T> {
    dynamics::joint_rotations_from_sin_cos(model, ws, q, sc);
    rnea_from_rotations(model, ws, qd, qdd)
}

#[inline(always)]
fn rnea_from_rotations<T: Real>(model: &Model<T>, ws: &mut Workspace<T>, qd: &JointVec<T>, qdd: &JointVec<T>) -> JointVec<T> {
    if ur10::matches_rnea(model) {
        ur10::rnea_from_rotations(model, ws, qd, qdd)
    } else {
        dynamics::rnea_from_rotations(model, ws, qd, qdd, true)
    }
}

/// [`aba::aba_sin_cos`]. Real-time safe.
#[inline(always)]
pub fn aba_sin_cos<T: Arithmetic>(model: &AbaModel<T>, ws: &mut AbaWorkspace<T>, sc: &[(T, T); NJ], qd: &JointVec<T>, tau: &JointVec<T>) -> JointVec<T> {
    if ur10::matches_aba(model) {
        aba::aba_rotations(model, ws, sc);
        ur10::aba_from_rotations(model, ws, qd, tau)
    } else {
        aba::aba_sin_cos(model, ws, sc, qd, tau)
    }
}
