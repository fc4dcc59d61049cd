//! The true plant.
