//! Shared.
pub mod samples;
pub mod transport;
