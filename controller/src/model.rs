//! The immutable robot model (Pinocchio's `Model`): joint placements, axes, link inertias,
//! armature, gravity and the tool0 frame, as plain fixed-size data generated from the URDF
//! (`rbfst gen-model` writes [`crate::ur10_data`]; [`Model::from_data`] casts it).

use crate::{Arithmetic, Mat3, Real, Vec3, NJ};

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

/// How a joint's rotation at `q` is formed, classified once from its placement rotation `P`
/// and axis ([`JointFrame::classify`], called by [`Model::new`]): the joint's type.
///
/// When the axis is a coordinate axis `e_k` of the joint frame and `P` is a rotation by some
/// `theta0` about that same axis (the UR10's case: `P` is identity or `Ry(1.57079632679)`,
/// axes y or z), the joint rotation `P Rot(e_k, q)` is the plane rotation `R_k(theta0 + q)`:
/// applying it to a 3-vector takes 4 multiplications, and `v x S` with `S = e_k` is a swap.
/// `(c0, s0) = (cos theta0, sin theta0)` are read from `P` itself, so `R_k` is formed with the
/// same products as `P * Rot(e_k, q)` would be.
/// `repr(u8)`: a defined layout whose all-zero bits are `X { c0: 0, s0: 0 }` (a firmware may
/// zero-initialise a static controller and reconfigure it in place).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(u8)]
pub enum JointFrame<T: Arithmetic> {
    /// Axis `e_x`, `P` a rotation about x.
    X {
        /// `cos theta0` (`P[(1, 1)]`).
        c0: T,
        /// `sin theta0` (`P[(2, 1)]`).
        s0: T,
    },
    /// Axis `e_y`, `P` a rotation about y.
    Y {
        /// `cos theta0` (`P[(2, 2)]`).
        c0: T,
        /// `sin theta0` (`P[(0, 2)]`).
        s0: T,
    },
    /// Axis `e_z`, `P` a rotation about z.
    Z {
        /// `cos theta0` (`P[(0, 0)]`).
        c0: T,
        /// `sin theta0` (`P[(1, 0)]`).
        s0: T,
    },
    /// Anything else (skew or negative axis, `P` not about the axis): the dense
    /// `P * Rot(axis, q)`.
    General,
}

impl<T: Arithmetic> JointFrame<T> {
    /// Classifies a joint by exact comparisons (no tolerance: a joint is specialised only
    /// when the specialised formulas are the dense ones with exact zeros and ones dropped).
    /// Not real-time relevant (called once at configure).
    pub fn classify(placement_rotation: &Mat3<T>, axis: &Vec3<T>) -> Self {
        let (o, z) = (T::one(), T::zero());
        let p = placement_rotation;
        for k in 0..3 {
            // (k, a, b) cyclic: R_k rotates the (a, b) plane.
            let (a, b) = ((k + 1) % 3, (k + 2) % 3);
            let is_axis = axis[k] == o && axis[a] == z && axis[b] == z;
            let about_axis = p[(k, k)] == o && p[(k, a)] == z && p[(k, b)] == z && p[(a, k)] == z && p[(b, k)] == z && p[(a, a)] == p[(b, b)] && p[(b, a)] == -p[(a, b)];
            if is_axis && about_axis {
                let (c0, s0) = (p[(a, a)], p[(b, a)]);
                return match k {
                    0 => JointFrame::X { c0, s0 },
                    1 => JointFrame::Y { c0, s0 },
                    _ => JointFrame::Z { c0, s0 },
                };
            }
        }
        JointFrame::General
    }
}

/// The immutable model: joints, gravity and the tool frame, plus each joint's
/// [`JointFrame`] classification (derived by [`Model::new`]; after editing a joint's
/// `placement_rotation` or `axis`, rebuild the model with [`Model::new`]).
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
    /// Classification of each joint (derived from `joints` by [`Model::new`]).
    frames: [JointFrame<T>; NJ],
}

/// URDF roll-pitch-yaw to a rotation matrix: `R = Rz(yaw) * Ry(pitch) * Rx(roll)`.
pub fn rpy_to_rotation<T: Real>(rpy: [f64; 3]) -> Mat3<T> {
    let (sr, cr) = T::of_f64(rpy[0]).sin_cos_();
    let (sp, cp) = T::of_f64(rpy[1]).sin_cos_();
    let (sy, cy) = T::of_f64(rpy[2]).sin_cos_();
    Mat3::new(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr, sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr, -sp, cp * sr, cp * cr)
}

fn v3<T: Real>(a: [f64; 3]) -> Vec3<T> {
    Vec3::new(T::of_f64(a[0]), T::of_f64(a[1]), T::of_f64(a[2]))
}

fn m3<T: Real>(a: [[f64; 3]; 3]) -> Mat3<T> {
    Mat3::from_fn(|r, c| T::of_f64(a[r][c]))
}

impl<T: Real> Model<T> {
    /// The model of these joints, gravity (base frame, m/s^2) and tool0 placement (in the
    /// last joint frame), with the joints classified ([`JointFrame::classify`]).
    /// Not real-time relevant (called once at configure).
    pub fn new(joints: [Joint<T>; NJ], gravity: Vec3<T>, tool0_rotation: Mat3<T>, tool0_translation: Vec3<T>) -> Self {
        let frames = core::array::from_fn(|i| JointFrame::classify(&joints[i].placement_rotation, &joints[i].axis));
        Model { joints, gravity, tool0_rotation, tool0_translation, frames }
    }

    /// The same model with every joint on the dense path ([`JointFrame::General`]): the
    /// reference the specialised formulas are tested against. Not real-time relevant.
    pub fn with_dense_frames(mut self) -> Self {
        self.frames = [JointFrame::General; NJ];
        self
    }

    /// Each joint's classification.
    pub fn frames(&self) -> &[JointFrame<T>; NJ] {
        &self.frames
    }

    /// Builds the model from generated data, with the given armature per joint (kg m^2) and
    /// gravity `[0, 0, -9.81]` m/s^2. Not real-time relevant (called once at configure).
    pub fn from_data(data: &ModelData, armature: [f64; NJ]) -> Self {
        let joints = core::array::from_fn(|i| {
            let j = &data.joints[i];
            Joint {
                placement_rotation: rpy_to_rotation(j.origin_rpy),
                placement_translation: v3(j.origin_xyz),
                axis: v3(j.axis),
                mass: T::of_f64(j.mass),
                com: v3(j.com),
                inertia: m3(j.inertia),
                armature: T::of_f64(armature[i]),
            }
        });
        Model::new(joints, Vec3::new(T::zero(), T::zero(), T::of_f64(-crate::GRAVITY_MPS2)), rpy_to_rotation(data.tool0_rpy), v3(data.tool0_xyz))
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
        let cv = |v: &Vec3<T>| Vec3::new(U::of_f64(v[0].to_f64()), U::of_f64(v[1].to_f64()), U::of_f64(v[2].to_f64()));
        let cm = |m: &Mat3<T>| Mat3::from_fn(|r, c| U::of_f64(m[(r, c)].to_f64()));
        Model::new(
            core::array::from_fn(|i| {
                let j = &self.joints[i];
                Joint {
                    placement_rotation: cm(&j.placement_rotation),
                    placement_translation: cv(&j.placement_translation),
                    axis: cv(&j.axis),
                    mass: U::of_f64(j.mass.to_f64()),
                    com: cv(&j.com),
                    inertia: cm(&j.inertia),
                    armature: U::of_f64(j.armature.to_f64()),
                }
            }),
            cv(&self.gravity),
            cm(&self.tool0_rotation),
            cv(&self.tool0_translation),
        )
    }
}
