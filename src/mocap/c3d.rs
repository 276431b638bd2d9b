//! C3D reader and writer (placeholder until the C3D work lands).
use super::Take;
use crate::error::{Error, Result};
use std::path::Path;
pub fn read_c3d(path: &Path) -> Result<Take> {
    Err(Error::format(path, "file", "C3D reading not yet available"))
}
pub fn write_c3d(_take: &Take, path: &Path) -> Result<()> {
    Err(Error::format(path, "file", "C3D writing not yet available"))
}
