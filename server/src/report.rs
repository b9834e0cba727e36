//! The paper report, built from the records on disk alone (`arena report DIR`): see the
//! `arena-report` crate.

use std::path::{Path, PathBuf};

use anyhow::Result;

/// Writes `DIR/report.md`, `DIR/report.json` and `DIR/figures/*.png`; returns the report's path.
pub fn write(dir: &Path) -> Result<PathBuf> {
    Ok(arena_report::write_report(dir)?.markdown)
}
