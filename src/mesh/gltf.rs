use super::Mesh;
use crate::error::{Error, Result};
use std::path::Path;
pub fn load_gltf(path: &Path, _node: Option<&str>) -> Result<Mesh> {
    Err(Error::format(
        path,
        "file",
        "glTF loading not yet available",
    ))
}
