//! The immutable robot model (Pinocchio's `Model`): joint placements, axes, link inertias,
//! armature, gravity and the tool0 frame, as plain fixed-size data.
//!
//! The numbers come from the URDF through a generator (`rbfst gen-model`), which writes
//! [`crate::ur10_data`]; nothing here is hand-typed. [`Model::from_data`] turns that `f64`
//! data into the scalar the core computes in.

use crate::{Mat3, Real, Vec3, NJ};

/// One movable joint and the rigid body it moves, as the generator writes it (f64, verbatim
/// from the URDF where the URDF has the number; merged inertias where fixed joints were folded in).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointData {
    /// URDF joint name.
    pub name: &'static str,
    /// `<origin xyz>` of the joint in its parent joint's frame, m.
    pub origin_xyz: [f64; 3],
    /// `<origin rpy>` of the joint, rad (URDF convention: R = Rz(y) Ry(p) Rx(r)).
    pub origin_rpy: [f64; 3],
    /// Joint axis in the joint frame (unit vector).
    pub axis: [f64; 3],
    /// URDF effort limit, N m (the URDF says 54 for the wrists; see [`crate::TORQUE_LIMITS_NM`]).
    pub effort_limit: f64,
    /// URDF velocity limit, rad/s.
    pub velocity_limit: f64,
    /// URDF position limits `[lower, upper]`, rad.
    pub position_limit: [f64; 2],
    /// Mass of everything rigidly attached to this joint, kg.
    pub mass: f64,
    /// Centre of mass in the joint frame, m.
    pub com: [f64; 3],
    /// Rotational inertia about the centre of mass, in the joint frame axes, kg m^2.
    pub inertia: [[f64; 3]; 3],
}

/// A whole serial chain as the generator writes it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelData {
    /// URDF robot name.
    pub name: &'static str,
    /// Movable joints from the base outwards.
    pub joints: [JointData; NJ],
    /// Placement of the tool0 frame in the last joint's frame: xyz, m.
    pub tool0_xyz: [f64; 3],
    /// Placement of the tool0 frame in the last joint's frame: rpy, rad.
    pub tool0_rpy: [f64; 3],
}

/// One joint of the model, in the core's scalar.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Joint<T: Real> {
    /// Rotation of the joint frame (at q = 0) in the parent joint frame.
    pub placement_rotation: Mat3<T>,
    /// Origin of the joint frame in the parent joint frame, m.
    pub placement_translation: Vec3<T>,
    /// Unit axis in the joint frame.
    pub axis: Vec3<T>,
    /// Link mass, kg.
    pub mass: T,
    /// Link centre of mass in the joint frame, m.
    pub com: Vec3<T>,
    /// Link inertia about its centre of mass, joint-frame axes, kg m^2.
    pub inertia: Mat3<T>,
    /// Reflected rotor inertia (armature), kg m^2: adds `armature` to `M[i][i]` and
    /// `armature * qdd_i` to the inverse-dynamics torque.
    pub armature: T,
}

/// The immutable model: joints, gravity and the tool frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model<T: Real> {
    /// Joints from the base outwards.
    pub joints: [Joint<T>; NJ],
    /// Gravity in the base frame, m/s^2 (`[0, 0, -9.81]`).
    pub gravity: Vec3<T>,
    /// tool0 rotation in the last joint frame.
    pub tool0_rotation: Mat3<T>,
    /// tool0 origin in the last joint frame, m.
    pub tool0_translation: Vec3<T>,
}

/// URDF roll-pitch-yaw to a rotation matrix: `R = Rz(yaw) * Ry(pitch) * Rx(roll)`.
pub fn rpy_to_rotation<T: Real>(rpy: [f64; 3]) -> Mat3<T> {
    let (sr, cr) = (T::c(rpy[0]).sin(), T::c(rpy[0]).cos());
    let (sp, cp) = (T::c(rpy[1]).sin(), T::c(rpy[1]).cos());
    let (sy, cy) = (T::c(rpy[2]).sin(), T::c(rpy[2]).cos());
    Mat3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

fn v3<T: Real>(a: [f64; 3]) -> Vec3<T> {
    Vec3::new(T::c(a[0]), T::c(a[1]), T::c(a[2]))
}

fn m3<T: Real>(a: [[f64; 3]; 3]) -> Mat3<T> {
    Mat3::from_fn(|r, c| T::c(a[r][c]))
}

impl<T: Real> Model<T> {
    /// Builds the model from generated data, with the given armature per joint (kg m^2) and
    /// gravity `[0, 0, -9.81]` m/s^2. Not real-time relevant (called once at configure).
    pub fn from_data(data: &ModelData, armature: [f64; NJ]) -> Self {
        let joints = core::array::from_fn(|i| {
            let j = &data.joints[i];
            Joint {
                placement_rotation: rpy_to_rotation(j.origin_rpy),
                placement_translation: v3(j.origin_xyz),
                axis: v3(j.axis),
                mass: T::c(j.mass),
                com: v3(j.com),
                inertia: m3(j.inertia),
                armature: T::c(armature[i]),
            }
        });
        Model {
            joints,
            gravity: Vec3::new(T::zero(), T::zero(), T::c(-crate::GRAVITY_MPS2)),
            tool0_rotation: rpy_to_rotation(data.tool0_rpy),
            tool0_translation: v3(data.tool0_xyz),
        }
    }

    /// The nominal UR10 of `data/ur10.urdf` with the default armature
    /// ([`crate::DEFAULT_ARMATURE_KGM2`] on every joint).
    pub fn ur10() -> Self {
        Self::from_data(&crate::ur10_data::UR10, [crate::DEFAULT_ARMATURE_KGM2; NJ])
    }

    /// The UR10 without armature: the model Pinocchio's reference values are computed on.
    pub fn ur10_without_armature() -> Self {
        Self::from_data(&crate::ur10_data::UR10, [0.0; NJ])
    }

    /// The same model in another scalar (e.g. the f64 model as f32 for the MCU).
    pub fn cast<U: Real>(&self) -> Model<U> {
        let cv = |v: &Vec3<T>| Vec3::new(U::c(v[0].to_f64()), U::c(v[1].to_f64()), U::c(v[2].to_f64()));
        let cm = |m: &Mat3<T>| Mat3::from_fn(|r, c| U::c(m[(r, c)].to_f64()));
        Model {
            joints: core::array::from_fn(|i| {
                let j = &self.joints[i];
                Joint {
                    placement_rotation: cm(&j.placement_rotation),
                    placement_translation: cv(&j.placement_translation),
                    axis: cv(&j.axis),
                    mass: U::c(j.mass.to_f64()),
                    com: cv(&j.com),
                    inertia: cm(&j.inertia),
                    armature: U::c(j.armature.to_f64()),
                }
            }),
            gravity: cv(&self.gravity),
            tool0_rotation: cm(&self.tool0_rotation),
            tool0_translation: cv(&self.tool0_translation),
        }
    }
}
