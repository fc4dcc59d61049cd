//! The fast layer beside the reference core: [`Tuned`], the [`Kernels`] the binaries and the
//! firmware opt into: AVX2 builds, Thumb-2 assembly, the subspace basis, the ||W||^2
//! recurrence and generated unrolls, each tested against its reference twin (tests/twins.rs).
#![cfg_attr(not(feature = "std"), no_std)]

pub mod chains;
pub mod exp;
pub mod lanes;
pub mod libm_consts;
#[cfg(all(feature = "m4f-asm", target_arch = "arm", target_abi = "eabihf"))]
mod m4f;
#[cfg(all(feature = "m4f-asm", not(all(target_arch = "arm", target_abi = "eabihf"))))]
compile_error!("feature `m4f-asm` is the Cortex-M4F (thumbv7em-none-eabihf, hard-float ABI) assembly: build it for that target only");
pub mod portable;
pub mod recurrence;
pub mod subspace;
pub mod unrolled;
#[cfg(all(feature = "std", target_arch = "x86_64"))]
pub mod x86;

use exp::ExpNonPositive;
use rbfst_controller::aba::{AbaModel, AbaWorkspace};
use rbfst_controller::{JointVec, Kernels, Model, Vec3, Workspace, NJ};

/// The fast layer: [`subspace::SubspaceBasis`] for eq. (3), [`recurrence::RecurrentNorm`] for
/// eq. (8), the unrolled and target-specific dynamics. Same bits as the reference for the
/// dynamics, the sweep and the square root; within the bounds of its tests for Phi and ||W||_F.
#[derive(Clone, Copy, Debug, Default)]
pub struct Tuned;

impl<T: FastReal> Kernels<T> for Tuned {
    type Basis<const N: usize> = subspace::SubspaceBasis<T, N>;
    type Law<const N: usize> = recurrence::RecurrentNorm<T>;
    #[inline(always)]
    fn rnea(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>, qd: &JointVec<T>, qdd: &JointVec<T>) -> JointVec<T> {
        T::rnea(model, ws, q, qd, qdd)
    }
    #[inline(always)]
    fn tool0_position(model: &Model<T>, ws: &mut Workspace<T>, q: &JointVec<T>) -> Vec3<T> {
        T::tool0_position(model, ws, q)
    }
    #[inline(always)]
    fn aba_sin_cos(model: &AbaModel<T>, ws: &mut AbaWorkspace<T>, sc: &[(T, T); NJ], qd: &JointVec<T>, tau: &JointVec<T>) -> JointVec<T> {
        T::aba_sin_cos(model, ws, sc, qd, tau)
    }
    #[inline(always)]
    fn joint_sin_cos(q: &JointVec<T>) -> [(T, T); NJ] {
        T::joint_sin_cos(q)
    }
    #[inline(always)]
    fn sqrt(x: T) -> T {
        T::sqrt_fast(x)
    }
}

/// The per-scalar choice of kernel (f64: AVX2 where the CPU has it; f32: the Cortex-M4F
/// assembly with `m4f-asm`), each default the portable code. Real-time safe, every method.
pub trait FastReal: ExpNonPositive {
    /// [`rbfst_controller::Real::sqrt_`].
    #[inline(always)]
    fn sqrt_fast(self) -> Self {
        self.sqrt_()
    }
    /// `phi_j = exp_nonpositive(phi_j)` in place; returns ||phi||^2 summed node j into partial
    /// sum j mod 4, combined as (0 + 2) + (1 + 3): [`exp::exp_nonpositive_in_place_loop`].
    #[inline(always)]
    fn exp_nonpositive_in_place<const N: usize>(phi: &mut [Self; N]) -> Self {
        exp::exp_nonpositive_in_place_loop(phi)
    }
    /// One sweep over W: per node i, per joint k, `w = W_ik + c_k a_i`, stored, and
    /// `out_k += w phi_i`: [`exp::adapt_rows_and_output_loop`].
    #[inline(always)]
    fn adapt_rows_and_output<const N: usize>(rows: &mut [[Self; NJ]; N], a: &[Self; N], phi: &[Self; N], c: &[Self; NJ]) -> [Self; NJ] {
        exp::adapt_rows_and_output_loop(rows, a, phi, c)
    }
    /// The whole Gaussian basis in one kernel, where the target has one: `phi_j =
    /// exp_nonpositive((x_term + ct_j) + sum_k xs_k coords_kj)` and ||phi||^2 as
    /// [`FastReal::exp_nonpositive_in_place`] sums it. `None`: the caller runs its loops.
    #[inline(always)]
    fn rbf_basis_kernel<const N: usize>(x_term: Self, ct: &[Self; N], ct_min: Self, coords: &[[Self; N]; 2 * NJ], xs: &[Self], phi: &mut [Self; N]) -> Option<Self> {
        let _ = (x_term, ct, ct_min, coords, xs, phi);
        None
    }
    /// [`portable::rnea`].
    #[inline(always)]
    fn rnea(model: &Model<Self>, ws: &mut Workspace<Self>, q: &JointVec<Self>, qd: &JointVec<Self>, qdd: &JointVec<Self>) -> JointVec<Self> {
        portable::rnea(model, ws, q, qd, qdd)
    }
    /// [`rbfst_controller::dynamics::tool0_position`].
    #[inline(always)]
    fn tool0_position(model: &Model<Self>, ws: &mut Workspace<Self>, q: &JointVec<Self>) -> Vec3<Self> {
        rbfst_controller::dynamics::tool0_position(model, ws, q)
    }
    /// [`portable::aba_sin_cos`].
    #[inline(always)]
    fn aba_sin_cos(model: &AbaModel<Self>, ws: &mut AbaWorkspace<Self>, sc: &[(Self, Self); NJ], qd: &JointVec<Self>, tau: &JointVec<Self>) -> JointVec<Self> {
        portable::aba_sin_cos(model, ws, sc, qd, tau)
    }
    /// [`rbfst_controller::aba::joint_sin_cos`].
    #[inline(always)]
    fn joint_sin_cos(q: &JointVec<Self>) -> [(Self, Self); NJ] {
        rbfst_controller::aba::joint_sin_cos(q)
    }
}

/// Which f64 kernels this build runs on this CPU: `"avx2"` (x86-64 with `std`, the CPU has
/// AVX2) or `"portable"`. For reports, benches and the tests' skip messages.
pub fn f64_kernels() -> &'static str {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    if x86::avx2() {
        return "avx2";
    }
    "portable"
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
impl FastReal for f64 {
    #[inline(always)]
    fn exp_nonpositive_in_place<const N: usize>(phi: &mut [f64; N]) -> f64 {
        if x86::avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { x86::exp_nonpositive_in_place_avx2(phi) }
        } else {
            exp::exp_nonpositive_in_place_loop(phi)
        }
    }
    #[inline(always)]
    fn adapt_rows_and_output<const N: usize>(rows: &mut [[f64; NJ]; N], a: &[f64; N], phi: &[f64; N], c: &[f64; NJ]) -> [f64; NJ] {
        if x86::avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { x86::adapt_rows_and_output_avx2(rows, a, phi, c) }
        } else {
            exp::adapt_rows_and_output_loop(rows, a, phi, c)
        }
    }
    #[inline(always)]
    fn rnea(model: &Model<f64>, ws: &mut Workspace<f64>, q: &JointVec<f64>, qd: &JointVec<f64>, qdd: &JointVec<f64>) -> JointVec<f64> {
        if x86::avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { x86::rnea_avx2(model, ws, q, qd, qdd) }
        } else {
            portable::rnea(model, ws, q, qd, qdd)
        }
    }
    #[inline(always)]
    fn tool0_position(model: &Model<f64>, ws: &mut Workspace<f64>, q: &JointVec<f64>) -> Vec3<f64> {
        if x86::avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { x86::tool0_position_avx2(model, ws, q) }
        } else {
            rbfst_controller::dynamics::tool0_position(model, ws, q)
        }
    }
    #[inline(always)]
    fn aba_sin_cos(model: &AbaModel<f64>, ws: &mut AbaWorkspace<f64>, sc: &[(f64, f64); NJ], qd: &JointVec<f64>, tau: &JointVec<f64>) -> JointVec<f64> {
        if x86::avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { x86::aba_sin_cos_avx2(model, ws, sc, qd, tau) }
        } else {
            portable::aba_sin_cos(model, ws, sc, qd, tau)
        }
    }
    #[inline(always)]
    fn joint_sin_cos(q: &JointVec<f64>) -> [(f64, f64); NJ] {
        if x86::avx2() {
            // SAFETY: the CPU has AVX2.
            unsafe { x86::sin_cos_joints_avx2(&(*q).into()) }
        } else {
            rbfst_controller::aba::joint_sin_cos(q)
        }
    }
}

#[cfg(not(all(feature = "std", target_arch = "x86_64")))]
impl FastReal for f64 {}

#[cfg(all(feature = "m4f-asm", target_arch = "arm", target_abi = "eabihf"))]
impl FastReal for f32 {
    #[inline(always)]
    fn sqrt_fast(self) -> f32 {
        m4f::sqrt(self)
    }
    #[inline(always)]
    fn adapt_rows_and_output<const N: usize>(rows: &mut [[f32; NJ]; N], a: &[f32; N], phi: &[f32; N], c: &[f32; NJ]) -> [f32; NJ] {
        if N >= 2 && N % 2 == 0 {
            m4f::adapt_rows_and_output(rows, a, phi, c)
        } else {
            exp::adapt_rows_and_output_loop(rows, a, phi, c)
        }
    }
    #[inline(always)]
    fn rbf_basis_kernel<const N: usize>(x_term: f32, ct: &[f32; N], ct_min: f32, coords: &[[f32; N]; 2 * NJ], xs: &[f32], phi: &mut [f32; N]) -> Option<f32> {
        if N >= 4 && N % 4 == 0 {
            Some(m4f::rbf_basis(x_term, ct, ct_min, coords, xs, phi))
        } else {
            None
        }
    }
}

#[cfg(not(all(feature = "m4f-asm", target_arch = "arm", target_abi = "eabihf")))]
impl FastReal for f32 {}
