//! Takes in and out: the take model and its C3D, TRC and CSV readers and writers.

pub mod c3d;
pub mod csv;
mod take;
pub mod trc;
mod warnings;

pub use take::{duplicate_label, Provenance, Take, Units};

use crate::error::{Error, Result};
use std::path::Path;

/// How readers treat what a file marks ambiguously.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// Keep exact (0, 0, 0) samples of TRC and CSV files as positions. By default they are
    /// missing: Vicon-era exporters and the thesis' data write lost samples so (§7.3).
    pub keep_zeros: bool,
}

/// Reads a take, choosing the reader by file extension (.c3d, .trc, .csv). Damage the reader
/// could read past is listed in `Take::warnings`.
pub fn read_take(path: &Path) -> Result<Take> {
    read_take_with(path, &ReadOptions::default())
}

/// `read_take` with explicit options. A take whose markers lie too close or too far apart
/// for a face in the units read carries a warning saying so (`Take::scale_warning`).
pub fn read_take_with(path: &Path, opts: &ReadOptions) -> Result<Take> {
    let mut take = match extension(path).as_str() {
        "c3d" => c3d::read_c3d(path),
        "trc" => trc::read_trc_with(path, opts),
        "csv" => csv::read_csv_with(path, opts),
        _ => Err(crate::io::unknown_format(
            path,
            "take",
            "expected .c3d, .trc or .csv",
        )),
    }?;
    if let Some(w) = take.scale_warning() {
        take.warnings.push(format!("{}: {w}", path.display()));
    }
    Ok(take)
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
