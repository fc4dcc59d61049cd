//! Test support shared by the rbfst crates: the counting allocator with which the
//! no-allocation tests prove a loop allocation-free.
pub mod alloc;
