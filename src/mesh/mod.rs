//! Meshes in: glTF/GLB and OBJ loaders, topology (adjacency, boundary loops) and subdivision.

pub mod geodesic;
pub mod gltf;
mod gltf_accessor;
pub mod gltf_animation;
mod gltf_nodes;
mod model;
pub mod morph;
pub mod obj;
pub mod subdivide;
pub mod topology;

pub use model::{Mesh, MorphTarget};

use crate::error::{Error, Result};
use std::path::Path;

/// A short SHA-256 of the mesh's positions and triangles: saved stages (RETARGET.json,
/// BINDING.bin) record it so they are never applied to another mesh.
pub fn content_hash(mesh: &Mesh) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    h.update((mesh.vertex_count() as u64).to_le_bytes());
    h.update(bytemuck::cast_slice::<[f32; 3], u8>(&mesh.positions));
    h.update(bytemuck::cast_slice::<[u32; 3], u8>(&mesh.triangles));
    h.finalize()[..8]
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Refuses `mesh` when a saved stage (`what`: "the retarget", "the binding") recorded another
/// mesh's content hash.
pub fn check_recorded_hash(
    what: &str,
    made_for: &str,
    recorded: Option<&str>,
    mesh: &Mesh,
    hash: &str,
) -> Result<()> {
    match recorded {
        // The mesh's own name is what its file calls it inside, which a reshaped copy keeps:
        // the file it was made for, and both hashes, say which is which.
        Some(h) if h != hash => Err(Error::invalid_field(
            "mesh",
            "content_hash",
            format!(
                "{what} was made for another mesh than the one given ({made_for}, content hash \
                 {h}; the mesh given, named '{}' inside its file, hashes to {hash})",
                mesh.name
            ),
        )),
        _ => Ok(()),
    }
}

/// Loads a mesh by extension (.glb, .gltf, .obj). For glTF, `node` picks the mesh of a named
/// node; by default the mesh with the most vertices is taken.
pub fn load_mesh(path: &Path, node: Option<&str>) -> Result<Mesh> {
    match crate::mocap::extension(path).as_str() {
        "glb" | "gltf" => gltf::load_gltf(path, node),
        "obj" => obj::load_obj(path),
        _ => Err(crate::io::unknown_format(
            path,
            "mesh",
            "expected .glb, .gltf or .obj",
        )),
    }
}
