//! Takes in and out: the take model and its C3D, TRC and CSV readers and writers.

pub mod c3d;
pub mod csv;
mod take;
pub mod trc;

pub use take::{Provenance, Take, Units};

use crate::error::{Error, Result};
use std::path::Path;

/// Reads a take, choosing the reader by file extension (.c3d, .trc, .csv).
pub fn read_take(path: &Path) -> Result<Take> {
    match extension(path).as_str() {
        "c3d" => c3d::read_c3d(path),
        "trc" => trc::read_trc(path),
        "csv" => csv::read_csv(path),
        other => Err(Error::format(
            path,
            "extension",
            format!("unknown take format '.{other}' (expected .c3d, .trc or .csv)"),
        )),
    }
}

/// Writes a take, choosing the writer by file extension (.c3d or .trc).
pub fn write_take(take: &Take, path: &Path) -> Result<()> {
    match extension(path).as_str() {
        "c3d" => c3d::write_c3d(take, path),
        "trc" => trc::write_trc(take, path),
        other => Err(Error::format(
            path,
            "extension",
            format!("cannot write takes as '.{other}' (use .c3d or .trc)"),
        )),
    }
}

pub(crate) fn extension(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}
