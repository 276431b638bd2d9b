//! Mesh parts for the GPU engine (CPU preparation): a mesh whose per-frame buffers would pass
//! the adapter's binding limit is split into contiguous vertex ranges. A part holds its owned
//! range, the halo of vertices its triangles reach, and the triangles its owned vertices'
//! normals gather, in the global CSR's order, so every part computes exactly what the whole
//! mesh would (bit-identical outputs). Each triangle is drawn by one part: the one owning its
//! lowest vertex.

use crate::error::{Error, GpuFault, Result};
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use std::ops::Range;

/// One part of a mesh: a contiguous range of owned vertices, their halo and the triangles
/// they need, in local indices.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshPart {
    /// Global vertex ids by local index: the owned range first, in order, then the halo, sorted.
    pub vertices: Vec<u32>,
    /// The global vertex range this part writes (local `0..owned.len()`).
    pub owned: Range<usize>,
    /// Local triangles the owned vertices' normals need.
    pub triangles: Vec<[u32; 3]>,
    /// CSR over owned vertices into `gather`, local triangle ids in the global CSR's order.
    pub gather_offsets: Vec<u32>,
    /// Local triangle ids each owned vertex gathers, indexed by `gather_offsets`.
    pub gather: Vec<u32>,
    /// Local vertex indices, 3 per triangle, of the triangles this part draws.
    pub drawn: Vec<u32>,
}

impl MeshPart {
    /// Local vertices: the owned range plus the halo.
    pub fn vertex_count(&self) -> usize {
        self.vertices.len()
    }

    /// Vertices this part writes.
    pub fn owned_count(&self) -> usize {
        self.owned.len()
    }

    /// Bytes of the largest per-frame binding (face normals, or vertex tangents).
    pub fn bytes_per_frame(&self) -> u64 {
        (self.triangles.len() as u64 * 12).max(self.vertex_count() as u64 * 16)
    }

    /// Bytes of the largest binding uploaded once with `k` influences per vertex.
    pub fn static_bytes(&self, k: usize) -> u64 {
        let v = self.vertex_count() as u64;
        (v * k as u64 * 4)
            .max(self.triangles.len() as u64 * 12)
            .max(self.gather.len() as u64 * 4)
    }

    /// The whole mesh as one part (no halo): the common case, built without maps.
    fn whole(mesh: &Mesh, topo: &Topology) -> MeshPart {
        MeshPart {
            vertices: (0..mesh.vertex_count() as u32).collect(),
            owned: 0..mesh.vertex_count(),
            triangles: mesh.triangles.clone(),
            gather_offsets: topo.vertex_triangle_offsets.clone(),
            gather: topo.vertex_triangles.clone(),
            drawn: mesh.triangles.iter().flatten().copied().collect(),
        }
    }
}

/// Global → local maps reused across parts (dense, reset after each part: O(part) per part).
struct Scratch {
    vertex: Vec<u32>,
    triangle: Vec<u32>,
}

fn build(mesh: &Mesh, topo: &Topology, owned: Range<usize>, s: &mut Scratch) -> MeshPart {
    const NONE: u32 = u32::MAX;
    let offsets = &topo.vertex_triangle_offsets;
    let mut global_triangles = Vec::new();
    let mut gather = Vec::new();
    let mut gather_offsets = vec![0u32];
    for v in owned.clone() {
        for &t in &topo.vertex_triangles[offsets[v] as usize..offsets[v + 1] as usize] {
            if s.triangle[t as usize] == NONE {
                s.triangle[t as usize] = global_triangles.len() as u32;
                global_triangles.push(t);
            }
            gather.push(s.triangle[t as usize]);
        }
        gather_offsets.push(gather.len() as u32);
    }
    let mut vertices: Vec<u32> = owned.clone().map(|v| v as u32).collect();
    let mut halo: Vec<u32> = global_triangles
        .iter()
        .flat_map(|&t| mesh.triangles[t as usize])
        .filter(|&v| !owned.contains(&(v as usize)))
        .collect();
    halo.sort_unstable();
    halo.dedup();
    vertices.extend(halo);
    for (local, &g) in vertices.iter().enumerate() {
        s.vertex[g as usize] = local as u32;
    }
    let triangles: Vec<[u32; 3]> = global_triangles
        .iter()
        .map(|&t| mesh.triangles[t as usize].map(|g| s.vertex[g as usize]))
        .collect();
    let drawn = global_triangles
        .iter()
        .zip(&triangles)
        .filter(|(&t, _)| {
            let lowest = *mesh.triangles[t as usize].iter().min().unwrap_or(&0);
            owned.contains(&(lowest as usize))
        })
        .flat_map(|(_, local)| *local)
        .collect();
    for &g in &vertices {
        s.vertex[g as usize] = NONE;
    }
    for &t in &global_triangles {
        s.triangle[t as usize] = NONE;
    }
    MeshPart {
        vertices,
        owned,
        triangles,
        gather_offsets,
        gather,
        drawn,
    }
}

/// Splits the mesh into as few contiguous parts as `fits` allows, halving any range whose part
/// does not fit. One vertex that does not fit is an error.
pub fn partition(
    mesh: &Mesh,
    topo: &Topology,
    fits: impl Fn(&MeshPart) -> bool,
) -> Result<Vec<MeshPart>> {
    let v = mesh.vertex_count();
    if topo.vertex_triangle_offsets.len() != v + 1 {
        return Err(Error::invalid(
            "partition",
            format!(
                "a topology of {} vertices for a mesh of {v}",
                topo.vertex_triangle_offsets.len().saturating_sub(1)
            ),
        ));
    }
    let whole = MeshPart::whole(mesh, topo);
    if fits(&whole) {
        return Ok(vec![whole]);
    }
    drop(whole);
    let mut scratch = Scratch {
        vertex: vec![u32::MAX; v],
        triangle: vec![u32::MAX; mesh.triangle_count()],
    };
    let mut parts = Vec::new();
    // Ranges still to place, last popped first: halves are pushed right then left.
    let mut todo = vec![0..v / 2, v / 2..v];
    todo.reverse();
    while let Some(range) = todo.pop() {
        if range.is_empty() {
            continue;
        }
        let part = build(mesh, topo, range.clone(), &mut scratch);
        if fits(&part) {
            parts.push(part);
        } else if range.len() == 1 {
            return Err(Error::gpu(
                GpuFault::LimitsExceeded,
                format!(
                    "vertex {} alone needs {} B per frame, more than the device allows",
                    range.start,
                    part.bytes_per_frame()
                ),
            ));
        } else {
            let mid = range.start + range.len() / 2;
            todo.push(mid..range.end);
            todo.push(range.start..mid);
        }
    }
    Ok(parts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::topology::tests::grid;

    #[test]
    fn parts_cover_the_mesh_once_and_gather_as_the_whole() {
        let mesh = grid(19, 19);
        let topo = Topology::new(&mesh);
        let parts = partition(&mesh, &topo, |p| p.vertex_count() <= 90).unwrap();
        assert!(parts.len() >= 5, "{} parts", parts.len());
        let mut next = 0;
        let mut drawn = Vec::new();
        for p in &parts {
            assert_eq!(p.owned.start, next);
            next = p.owned.end;
            assert!(p.vertex_count() <= 90);
            for (i, v) in p.owned.clone().enumerate() {
                // The same triangles, in the same order, as the whole mesh's CSR.
                let local =
                    &p.gather[p.gather_offsets[i] as usize..p.gather_offsets[i + 1] as usize];
                let global = &topo.vertex_triangles[topo.vertex_triangle_offsets[v] as usize
                    ..topo.vertex_triangle_offsets[v + 1] as usize];
                assert_eq!(local.len(), global.len());
                for (&l, &g) in local.iter().zip(global) {
                    let back = p.triangles[l as usize].map(|x| p.vertices[x as usize]);
                    assert_eq!(back, mesh.triangles[g as usize]);
                }
            }
            drawn.extend(
                p.drawn
                    .chunks(3)
                    .map(|t| [0, 1, 2].map(|i| p.vertices[t[i] as usize])),
            );
        }
        assert_eq!(next, mesh.vertex_count());
        drawn.sort_unstable();
        let mut all = mesh.triangles.clone();
        all.sort_unstable();
        assert_eq!(drawn, all, "every triangle drawn exactly once");
    }

    #[test]
    fn a_mesh_that_fits_is_one_part_and_a_vertex_that_cannot_is_an_error() {
        let mesh = grid(3, 3);
        let topo = Topology::new(&mesh);
        let one = partition(&mesh, &topo, |_| true).unwrap();
        assert_eq!(one.len(), 1);
        assert_eq!(one[0].drawn.len(), mesh.triangle_count() * 3);
        let err = partition(&mesh, &topo, |_| false).unwrap_err().to_string();
        assert!(err.contains("vertex 0 alone"), "{err}");
    }
}
