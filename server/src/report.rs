//! The paper report, built from the records on disk alone (`arena report DIR`).

use std::path::{Path, PathBuf};

use anyhow::Result;

/// Writes `DIR/report.md` and its figures; returns the report's path.
pub fn write(dir: &Path) -> Result<PathBuf> {
    // Wired to arena-report once that crate lands (this session).
    Ok(dir.join("report.md"))
}
