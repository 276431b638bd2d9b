//! Meshes in: glTF/GLB and OBJ loaders, topology (adjacency, boundary loops) and subdivision.

pub mod geodesic;
pub mod gltf;
mod gltf_accessor;
mod model;
pub mod morph;
pub mod obj;
pub mod subdivide;
pub mod topology;

pub use model::{Mesh, MorphTarget};

use crate::error::{Error, Result};
use std::path::Path;

/// Loads a mesh by extension (.glb, .gltf, .obj). For glTF, `node` picks the mesh of a named
/// node; by default the mesh with the most vertices is taken.
pub fn load_mesh(path: &Path, node: Option<&str>) -> Result<Mesh> {
    match crate::mocap::extension(path).as_str() {
        "glb" | "gltf" => gltf::load_gltf(path, node),
        "obj" => obj::load_obj(path),
        other => Err(Error::format(
            path,
            "extension",
            format!("unknown mesh format '.{other}' (expected .glb, .gltf or .obj)"),
        )),
    }
}
