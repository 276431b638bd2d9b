use super::Take;
use crate::error::{Error, Result};
use std::path::Path;
pub fn read_trc(path: &Path) -> Result<Take> { Err(Error::format(path, "file", "TRC reading not yet available")) }
pub fn write_trc(_take: &Take, path: &Path) -> Result<()> { Err(Error::format(path, "file", "TRC writing not yet available")) }
