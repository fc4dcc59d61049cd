//! The std side of rbfst's command line: URDF generation, the dynamics inspector, the
//! one-process simulation, metrics, the paper's experiments and plots.

pub mod urdf;
