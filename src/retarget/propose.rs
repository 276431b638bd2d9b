//! The one manual step of the method made short: from a few landmark pairs, propose the whole
//! correspondence file (RBF network, then the nearest surface point and its nearest vertex).

use super::align::snap_to_surface;
use super::rbf::Kernel;
use super::{correspondence_pairs, rest_positions, Mapping, Mode};
use crate::error::{Error, Result};
use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::Mesh;
use crate::mocap::Take;
use std::path::Path;

/// Fewest landmarks accepted: with fewer the network is barely more than the alignment.
pub const MIN_LANDMARKS: usize = 6;

/// Every marker of `set` that `take` has, placed on `mesh`; landmarks keep their vertices.
#[allow(clippy::too_many_arguments)]
pub fn propose_correspondence(
    take: &Take,
    rest_frame: usize,
    mesh: &Mesh,
    landmarks: &Correspondence,
    landmarks_path: &Path,
    set: &MarkerSet,
    kernel: Kernel,
    mode: Mode,
    length_unit_m: f64,
) -> Result<Correspondence> {
    if landmarks.vertices.len() < MIN_LANDMARKS {
        return Err(Error::format(
            landmarks_path,
            "vertices",
            format!(
                "{} landmark pairs; at least {MIN_LANDMARKS} are needed",
                landmarks.vertices.len()
            ),
        ));
    }
    let (names, targets) = correspondence_pairs(landmarks, landmarks_path, take, mesh)?;
    let sources = rest_positions(take, &names, rest_frame)?;
    let mapping = Mapping::train(kernel, mode, length_unit_m, &names, &sources, &targets)?;
    let mut out = Correspondence {
        mesh: landmarks.mesh.clone(),
        mesh_node: landmarks.mesh_node.clone(),
        markerset: set.name.clone(),
        jaw_hinge: None,
        vertex_count: None,
        vertices: landmarks.vertices.clone(),
    };
    let wanted: Vec<String> = set
        .names()
        .filter(|n| take.marker_index(n).is_some() && !landmarks.vertices.contains_key(*n))
        .map(str::to_string)
        .collect();
    let rest = rest_positions(take, &wanted, rest_frame)?;
    for (name, p) in wanted.iter().zip(rest) {
        let (_, v) = snap_to_surface(mesh, mapping.map(p))
            .ok_or_else(|| Error::invalid("propose", "the mesh has no triangles"))?;
        out.vertices.insert(name.clone(), v);
    }
    Ok(out)
}
