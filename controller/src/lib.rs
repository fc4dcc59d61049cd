//! rbfst controller core: `no_std`, allocation-free, fixed-size.
//!
//! Pinocchio's split: an immutable [`model::Model`] (parameters) and a preallocated
//! [`dynamics::Workspace`] (data); algorithms are plain functions over
//! (model, workspace, inputs). Generic over the scalar ([`Real`]: `f64` on the host,
//! `f32` on the MCU) and sized by const generics.
#![cfg_attr(not(feature = "std"), no_std)]

pub mod real;

pub use real::Real;

/// Number of joints of the UR10.
pub const NJ: usize = 6;
