//! The std side of rbfst's command line: URDF generation, the dynamics inspector, the
//! one-process simulation, metrics tables, the paper's experiments and plots.

pub mod envelope;
pub mod plots;
pub mod reproduce;
pub mod sim;
pub mod table;
pub mod urdf;
