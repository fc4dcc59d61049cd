//! Figures (SVG and PNG) with plotters.

use crate::sim::Trace;
use anyhow::Result;
use std::path::Path;

/// Writes the figures of one run into `dir`.
pub fn run_figures(_dir: &Path, _name: &str, _trace: &Trace) -> Result<()> {
    anyhow::bail!("figures are not implemented yet")
}
