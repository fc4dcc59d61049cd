//! rbfst controller core: `no_std`, allocation-free, fixed-size.
//!
//! Pinocchio's split: an immutable [`Model`] (parameters) and a preallocated
//! [`Workspace`] (data); algorithms are plain functions over (model, workspace, inputs).
//! Generic over the scalar ([`Real`]: `f64` on the host, `f32` on the MCU) and sized by
//! const generics.
#![cfg_attr(not(feature = "std"), no_std)]

pub mod aba;
pub mod dynamics;
#[cfg(all(feature = "m4f-asm", target_arch = "arm", target_abi = "eabihf"))]
mod m4f;
#[cfg(all(feature = "m4f-asm", not(all(target_arch = "arm", target_abi = "eabihf"))))]
compile_error!("feature `m4f-asm` is the Cortex-M4F (thumbv7em-none-eabihf, hard-float ABI) assembly of the weight sweep and the RBF basis: build it for that target only");
pub mod model;
pub mod real;
/// The URDF's numbers are kept as written (1.57079632679, not pi/2): Pinocchio uses them too.
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod ur10_data;

pub use dynamics::Workspace;
pub use model::Model;
pub use real::Real;

/// Number of joints of the UR10.
pub const NJ: usize = 6;

/// Standard gravity used by the model, m/s^2 (along -z of the base frame).
pub const GRAVITY_MPS2: f64 = 9.81;

/// Armature added to every joint, kg m^2 (SPEC §1: the URDF omits the reflected rotor
/// inertia; MuJoCo Menagerie's UR10e uses the same 0.1).
pub const DEFAULT_ARMATURE_KGM2: f64 = 0.1;

/// UR10 (CB3) joint torque limits, N m (SPEC §1). The URDF's `effort` says 54 for the
/// wrists; the UR10 datasheet value 56 is what the plant saturates to.
pub const TORQUE_LIMITS_NM: [f64; NJ] = [330.0, 330.0, 150.0, 56.0, 56.0, 56.0];

/// 3-vector.
pub type Vec3<T> = nalgebra::SVector<T, 3>;
/// 3x3 matrix.
pub type Mat3<T> = nalgebra::SMatrix<T, 3, 3>;
/// Joint-space vector (q, qd, qdd, tau).
pub type JointVec<T> = nalgebra::SVector<T, NJ>;
/// Joint-space matrix (M, C).
pub type JointMat<T> = nalgebra::SMatrix<T, NJ, NJ>;

pub mod controller;
pub mod fastmath;
pub mod rbf;
pub mod trajectory;

pub use controller::{ConfigError, ControllerKind, Gains, JointController, ParamError, SlidingModeController, State, Torque};
pub use rbf::{RbfNetwork, Weights};
pub use trajectory::{Quintic, Reference, Sinusoid, Trajectory};
