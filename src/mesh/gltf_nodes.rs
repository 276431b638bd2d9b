//! A glTF file's node graph, as the loader walks it: the scene's roots, the nodes with a mesh
//! under them, each node's parent and ancestry (a cycle or a second parent refused), the
//! instance a name picks or the largest one, and node transforms that are not ones refused.

use crate::error::{Error, Result};
use glam::Mat4;
use gltf::mesh::{Mode, Semantic};
use gltf::{Document, Node};
use std::path::Path;

/// Refuses a node transform that is not one: a rotation that is not a unit quaternion (glTF
/// requires one; a zero one would silently read as no rotation), or a scale or matrix that
/// flattens the mesh.
pub(super) fn check_transform(path: &Path, node: &Node) -> Result<()> {
    let at = |field: &str| format!("nodes[{}].{field}", node.index());
    match node.transform() {
        gltf::scene::Transform::Decomposed {
            rotation, scale, ..
        } => {
            let norm = rotation.iter().map(|c| c * c).sum::<f32>().sqrt();
            if !((norm - 1.0).abs() <= 1e-2) {
                return Err(Error::format(
                    path,
                    at("rotation"),
                    format!("{rotation:?} is not a unit quaternion (length {norm})"),
                ));
            }
            if !scale.iter().all(|s| s.is_finite() && *s != 0.0) {
                return Err(Error::format(
                    path,
                    at("scale"),
                    format!("{scale:?} flattens the mesh"),
                ));
            }
        }
        gltf::scene::Transform::Matrix { matrix } => {
            let m = Mat4::from_cols_array_2d(&matrix);
            if !(m.determinant().is_finite() && m.determinant() != 0.0) {
                return Err(Error::format(
                    path,
                    at("matrix"),
                    "the matrix is singular or not finite: it flattens the mesh",
                ));
            }
        }
    }
    Ok(())
}

/// Roots of the default scene, else of all scenes, else every parentless node.
pub(super) fn scene_roots(doc: &Document, parents: &[Option<usize>]) -> Vec<usize> {
    if let Some(scene) = doc.default_scene() {
        scene.nodes().map(|n| n.index()).collect()
    } else if doc.scenes().len() > 0 {
        doc.scenes()
            .flat_map(|s| s.nodes().map(|n| n.index()))
            .collect()
    } else {
        (0..parents.len())
            .filter(|&n| parents[n].is_none())
            .collect()
    }
}

/// Nodes with a mesh at or below `roots`, depth first in file order, each once.
pub(super) fn mesh_instances(doc: &Document, roots: &[usize]) -> Vec<usize> {
    let nodes: Vec<Node> = doc.nodes().collect();
    let mut seen = vec![false; nodes.len()];
    let mut out = Vec::new();
    let mut stack: Vec<usize> = roots.iter().rev().copied().collect();
    while let Some(n) = stack.pop() {
        if std::mem::replace(&mut seen[n], true) {
            continue;
        }
        if nodes[n].mesh().is_some() {
            out.push(n);
        }
        let children: Vec<usize> = nodes[n].children().map(|c| c.index()).collect();
        stack.extend(children.into_iter().rev());
    }
    out
}

/// Parent of each node; a node listed as a child twice makes the hierarchy invalid.
pub(super) fn parents(path: &Path, doc: &Document) -> Result<Vec<Option<usize>>> {
    let mut parents = vec![None; doc.nodes().len()];
    for node in doc.nodes() {
        for child in node.children() {
            if parents[child.index()].replace(node.index()).is_some() {
                let at = format!("nodes[{}]", child.index());
                return Err(Error::format(path, at, "node has more than one parent"));
            }
        }
    }
    Ok(parents)
}

/// The node and its ancestors, nearest first.
pub(super) fn ancestry(path: &Path, parents: &[Option<usize>], node: usize) -> Result<Vec<usize>> {
    let mut chain = vec![node];
    while let Some(p) = parents[*chain.last().expect("non-empty")] {
        if chain.len() > parents.len() {
            let at = format!("nodes[{node}]");
            return Err(Error::format(path, at, "node hierarchy has a cycle"));
        }
        chain.push(p);
    }
    Ok(chain)
}

/// Node name, else mesh name, else the nearest named ancestor, else "mesh{i}".
pub(super) fn display_name(nodes: &[Node], chain: &[usize]) -> String {
    let node = &nodes[chain[0]];
    let mesh = node.mesh().expect("instance has a mesh");
    node.name()
        .or(mesh.name())
        .or_else(|| chain.iter().find_map(|&n| nodes[n].name()))
        .map_or_else(|| format!("mesh{}", mesh.index()), str::to_string)
}

/// The instance with the most vertices (the first on ties).
pub(super) fn largest(doc: &Document, instances: &[usize]) -> Option<usize> {
    let mut best: Option<(usize, usize)> = None;
    for &n in instances {
        let count = vertex_count(doc, n);
        if best.is_none_or(|(_, c)| count > c) {
            best = Some((n, count));
        }
    }
    best.map(|(n, _)| n)
}

pub(super) fn pick_named(
    path: &Path,
    doc: &Document,
    parents: &[Option<usize>],
    instances: &[usize],
    name: &str,
) -> Result<usize> {
    if let Some(node) = doc.nodes().find(|n| n.name() == Some(name)) {
        return largest(doc, &mesh_instances(doc, &[node.index()])).ok_or_else(|| {
            Error::format(
                path,
                "node",
                format!("node '{name}' has no mesh at or below it"),
            )
        });
    }
    let by_mesh = instances.iter().copied().find(|&n| {
        doc.nodes()
            .nth(n)
            .and_then(|n| n.mesh())
            .and_then(|m| m.name())
            == Some(name)
    });
    by_mesh.ok_or_else(|| {
        let nodes: Vec<Node> = doc.nodes().collect();
        let names: Vec<String> = instances
            .iter()
            .filter_map(|&n| ancestry(path, parents, n).ok())
            .map(|chain| format!("'{}'", display_name(&nodes, &chain)))
            .collect();
        let msg = format!(
            "no node or mesh named '{name}'; meshes: {}",
            names.join(", ")
        );
        Error::format(path, "node", msg)
    })
}

/// Vertices of the triangle primitives of a node's mesh (POSITION counts).
fn vertex_count(doc: &Document, node: usize) -> usize {
    let Some(mesh) = doc.nodes().nth(node).and_then(|n| n.mesh()) else {
        return 0;
    };
    mesh.primitives()
        .filter(|p| p.mode() == Mode::Triangles)
        .filter_map(|p| p.get(&Semantic::Positions))
        .map(|a| a.count())
        .sum()
}
