//! The chains with unrolled joint loops, one generated file each (`rbfst gen-model --kinds`).

mod ur10_kinds;
pub use ur10_kinds::ur10;
