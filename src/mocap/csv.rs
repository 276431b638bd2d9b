use super::Take;
use crate::error::{Error, Result};
use std::path::Path;
pub fn read_csv(path: &Path) -> Result<Take> { Err(Error::format(path, "file", "CSV reading not yet available")) }
