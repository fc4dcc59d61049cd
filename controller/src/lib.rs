//! rbfst controller core, the reference: `no_std`, allocation-free, fixed-size. Pinocchio's
//! split (an immutable [`Model`], a preallocated [`Workspace`], algorithms as free functions),
//! generic over the scalar ([`Real`]); a fast layer plugs in through [`kernels::Kernels`].
#![cfg_attr(not(feature = "std"), no_std)]

pub mod aba;
pub mod dynamics;
pub mod kernels;
pub mod model;
pub mod real;
/// The URDF's numbers are kept as written (1.57079632679, not pi/2): Pinocchio uses them too.
#[allow(clippy::approx_constant, clippy::excessive_precision)]
pub mod ur10_data;

pub use dynamics::Workspace;
pub use model::Model;
pub use real::{Arithmetic, Real};

/// The number of joints of the chain (the UR10's six): the one name for it.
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
pub mod rbf;
pub mod trajectory;

pub use controller::{ConfigError, ControllerKind, ControllerState, Gains, JointController, ParamError, Parameters, SlidingModeController, State, Torque};
pub use kernels::{Kernels, ReferenceKernels};
pub use rbf::{RbfNetwork, Weights};
pub use trajectory::{Quintic, Reference, Sinusoid, Trajectory};
