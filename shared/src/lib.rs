//! Shared by the rbfst processes and tools: the samples exchanged over iceoryx2, service
//! names, configuration, scenario building (trajectories, RBF centres) and tracking metrics.
pub mod samples;
pub mod transport;
pub mod plant_config;
pub mod scenario;
pub mod metrics;
pub mod rt;
pub mod config;
pub mod peer;
pub mod replay;
