//! Scenario building for the rbfst processes and tools: the one TOML configuration, the desired
//! trajectories (CSV included), the RBF centres (k-means), the tracking metrics, the replay of a
//! run's timing, and output paths checked before a run.
pub mod config;
pub mod kmeans;
pub mod metrics;
pub mod outputs;
pub mod plant_config;
pub mod replay;
pub mod scenario;
