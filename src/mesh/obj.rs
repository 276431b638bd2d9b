use super::Mesh;
use crate::error::{Error, Result};
use std::path::Path;
pub fn load_obj(path: &Path) -> Result<Mesh> {
    Err(Error::format(path, "file", "OBJ loading not yet available"))
}
