//! The std side of rbfst's command line: URDF generation, the dynamics inspector, the
//! one-process simulation, metrics tables, the paper's experiments and plots.
// User input reaches these paths: no unwrap outside tests (issue 23); an invariant the code
// itself keeps says so with `expect`.
#![cfg_attr(not(test), deny(clippy::unwrap_used))]

pub mod envelope;
pub mod misses;
pub mod plots;
pub mod record;
pub mod reproduce;
pub mod sim;
pub mod study;
pub mod table;
pub mod urdf;
