//! Uniform (linear) subdivision: each triangle becomes n² triangles on a barycentric grid.
//! Original vertices keep their indices 0..V0 so correspondences stay valid; points on an edge
//! are created once per edge (by original index pair, so UV seams stay split), then come the
//! interior points of each triangle. Attributes (positions, normals, UVs, morph deltas) are
//! interpolated linearly; normals are renormalised.

use super::{Mesh, MorphTarget};

/// Unique undirected edges (by original index pair) and, per triangle corner k, the id of edge
/// (tri[k], tri[(k + 1) % 3]).
fn edges(mesh: &Mesh) -> (Vec<[u32; 2]>, Vec<u32>) {
    let mut keyed: Vec<(u64, u32)> = Vec::with_capacity(mesh.triangles.len() * 3);
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            keyed.push((
                ((a.min(b) as u64) << 32) | a.max(b) as u64,
                (t * 3 + k) as u32,
            ));
        }
    }
    keyed.sort_unstable();
    let mut unique = Vec::new();
    let mut corner_edge = vec![0u32; keyed.len()];
    for (i, &(key, corner)) in keyed.iter().enumerate() {
        if i == 0 || keyed[i - 1].0 != key {
            unique.push([(key >> 32) as u32, key as u32]);
        }
        corner_edge[corner as usize] = unique.len() as u32 - 1;
    }
    (unique, corner_edge)
}

/// Vertex count after `subdivide_uniform(mesh, n)` for a mesh with `v` vertices, `e` unique
/// edges and `f` triangles.
pub fn subdivided_vertex_count(v: usize, e: usize, f: usize, n: u32) -> u64 {
    let n = n.max(1) as u64;
    v as u64 + e as u64 * (n - 1) + f as u64 * (n - 1) * n.saturating_sub(2) / 2
}

/// Unique edges of a mesh (by original index pair).
pub fn edge_count(mesh: &Mesh) -> usize {
    edges(mesh).0.len()
}

/// The mesh subdivided with the smallest n whose vertex count reaches `target_vertices`
/// (the mesh itself when it already has that many).
pub fn subdivide_to(mesh: &Mesh, target_vertices: usize) -> Mesh {
    if mesh.triangles.is_empty() || mesh.vertex_count() >= target_vertices {
        return mesh.clone();
    }
    let e = edge_count(mesh);
    let mut n = 2;
    while subdivided_vertex_count(mesh.vertex_count(), e, mesh.triangle_count(), n)
        < target_vertices as u64
    {
        n += 1;
    }
    subdivide_uniform(mesh, n)
}

/// Linear interpolation of every per-vertex attribute.
struct Attrs<'a> {
    mesh: &'a Mesh,
    out: Mesh,
}

impl Attrs<'_> {
    /// Appends the point sum(w_k * vertex_k).
    fn push(&mut self, vs: [u32; 3], w: [f32; 3]) {
        fn mix<const N: usize>(data: &[[f32; N]], vs: [u32; 3], w: [f32; 3]) -> [f32; N] {
            std::array::from_fn(|c| (0..3).map(|k| w[k] * data[vs[k] as usize][c]).sum())
        }
        let m = self.mesh;
        self.out.positions.push(mix(&m.positions, vs, w));
        if let (Some(src), Some(dst)) = (&m.normals, &mut self.out.normals) {
            let n = glam::Vec3::from(mix(src, vs, w));
            dst.push(n.try_normalize().unwrap_or(n).to_array());
        }
        if let (Some(src), Some(dst)) = (&m.uvs, &mut self.out.uvs) {
            dst.push(mix(src, vs, w));
        }
        for (src, dst) in m.morph_targets.iter().zip(&mut self.out.morph_targets) {
            dst.position_deltas.push(mix(&src.position_deltas, vs, w));
        }
    }
}

/// Splits every triangle into n² triangles (n = 0 or 1 returns a copy).
pub fn subdivide_uniform(mesh: &Mesh, n: u32) -> Mesh {
    if n <= 1 || mesh.triangles.is_empty() {
        return mesh.clone();
    }
    let (unique, corner_edge) = edges(mesh);
    let (v0, f) = (mesh.vertex_count(), mesh.triangle_count());
    let total = subdivided_vertex_count(v0, unique.len(), f, n) as usize;
    let mut out = Mesh {
        name: mesh.name.clone(),
        positions: Vec::with_capacity(total),
        normals: mesh.normals.as_ref().map(|_| Vec::with_capacity(total)),
        uvs: mesh.uvs.as_ref().map(|_| Vec::with_capacity(total)),
        triangles: Vec::with_capacity(f * (n * n) as usize),
        morph_targets: mesh
            .morph_targets
            .iter()
            .map(|t| MorphTarget {
                name: t.name.clone(),
                position_deltas: Vec::with_capacity(total),
            })
            .collect(),
    };
    out.positions.extend_from_slice(&mesh.positions);
    if let (Some(src), Some(dst)) = (&mesh.normals, &mut out.normals) {
        dst.extend_from_slice(src);
    }
    if let (Some(src), Some(dst)) = (&mesh.uvs, &mut out.uvs) {
        dst.extend_from_slice(src);
    }
    for (src, dst) in mesh.morph_targets.iter().zip(&mut out.morph_targets) {
        dst.position_deltas.extend_from_slice(&src.position_deltas);
    }
    let mut attrs = Attrs { mesh, out };
    let nf = n as f32;
    // Edge points: s/n of the way from the lower to the higher index. The arithmetic runs
    // from the endpoint with the smaller position, so both copies of a UV-seam edge get
    // bit-identical points and still weld.
    let key = |v: u32| mesh.positions[v as usize].map(|x| (x + 0.0).to_bits());
    for &[a, b] in &unique {
        for s in 1..n {
            let (from, to, k) = if key(a) <= key(b) {
                (a, b, s)
            } else {
                (b, a, n - s)
            };
            let t = k as f32 / nf;
            attrs.push([from, to, from], [1.0 - t, t, 0.0]);
        }
    }
    let n1 = (n - 1) as usize;
    let edge_base = v0 as u32;
    let interior_base = v0 + unique.len() * n1;
    let per_tri = n1 * (n as usize - 2) / 2;
    // Grid point (i, j) of triangle (a, b, c): weight i/n on b, j/n on c.
    let point = |t: usize, tri: &[u32; 3], i: u32, j: u32| -> u32 {
        let on_edge = |k: usize, s: u32| {
            // s steps from tri[k] towards tri[k + 1]; edge points run from the lower index.
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let s = if a < b { s } else { n - s };
            edge_base + corner_edge[t * 3 + k] * (n - 1) + s - 1
        };
        match (i, j) {
            (0, 0) => tri[0],
            (_, 0) if i == n => tri[1],
            (0, _) if j == n => tri[2],
            (_, 0) => on_edge(0, i),
            _ if i + j == n => on_edge(1, j),
            (0, _) => on_edge(2, n - j),
            _ => {
                // Interior rows j = 1..n-2 hold i = 1..n-1-j.
                let before: u32 = (1..j).map(|r| n - 1 - r).sum();
                (interior_base + t * per_tri) as u32 + before + (i - 1)
            }
        }
    };
    let mut tris = Vec::with_capacity(f * (n * n) as usize);
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for j in 1..n.saturating_sub(1) {
            for i in 1..n - j {
                let (bi, bj) = (i as f32 / nf, j as f32 / nf);
                attrs.push(*tri, [1.0 - bi - bj, bi, bj]);
            }
        }
        for j in 0..n {
            for i in 0..n - j {
                let p = |i, j| point(t, tri, i, j);
                tris.push([p(i, j), p(i + 1, j), p(i, j + 1)]);
                if i + j + 1 < n {
                    tris.push([p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)]);
                }
            }
        }
    }
    let mut out = attrs.out;
    out.triangles = tris;
    debug_assert_eq!(out.positions.len(), total);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::topology::Topology;
    use glam::Vec3;

    fn two_triangles() -> Mesh {
        Mesh {
            name: "quad".into(),
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.5],
            ],
            normals: Some(vec![[0.0, 0.0, 1.0]; 4]),
            uvs: Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            morph_targets: vec![MorphTarget {
                name: "up".into(),
                position_deltas: vec![[0.0, 0.0, 1.0]; 4],
            }],
        }
    }

    #[test]
    fn counts_originals_and_positions() {
        let m = two_triangles();
        for n in 1..7u32 {
            let s = subdivide_uniform(&m, n);
            assert_eq!(
                s.vertex_count() as u64,
                subdivided_vertex_count(4, 5, 2, n),
                "n = {n}"
            );
            assert_eq!(s.triangle_count(), 2 * (n * n) as usize);
            assert_eq!(&s.positions[..4], &m.positions[..]);
            assert_eq!(s.uvs.as_ref().unwrap().len(), s.vertex_count());
            assert_eq!(s.morph_targets[0].position_deltas.len(), s.vertex_count());
            // Every triangle is used, none degenerate, all face +Z like the input.
            let mut used = vec![false; s.vertex_count()];
            for t in &s.triangles {
                t.iter().for_each(|&v| used[v as usize] = true);
                let p = t.map(|v| Vec3::from(s.positions[v as usize]));
                let c = (p[1] - p[0]).cross(p[2] - p[0]);
                assert!(c.z > 1e-6, "n = {n}, triangle {t:?}");
            }
            assert!(used.iter().all(|&u| u));
            // Same surface area, same topology class (one boundary loop, no welds).
            let area = |m: &Mesh| -> f32 {
                m.triangles
                    .iter()
                    .map(|t| {
                        let p = t.map(|v| Vec3::from(m.positions[v as usize]));
                        (p[1] - p[0]).cross(p[2] - p[0]).length() / 2.0
                    })
                    .sum()
            };
            assert!((area(&s) - area(&m)).abs() < 1e-4);
            let topo = Topology::new(&s);
            assert_eq!(topo.distinct_positions, s.vertex_count());
            assert_eq!(topo.boundary_loops().len(), 1);
            assert_eq!(topo.boundary_edges.len(), 4 * n as usize);
            assert_eq!(topo.non_manifold_edges, 0);
        }
    }

    #[test]
    fn new_points_lie_on_the_plane_and_interpolate() {
        let s = subdivide_uniform(&two_triangles(), 5);
        for (k, p) in s.positions.iter().enumerate() {
            // Both triangles lie on planes through the diagonal: check against uv (the same map).
            let uv = s.uvs.as_ref().unwrap()[k];
            assert!((p[0] - uv[0]).abs() < 1e-5 && (p[1] - uv[1]).abs() < 1e-5);
            let expected_z = if uv[0] >= uv[1] {
                0.0
            } else {
                0.5 * (uv[1] - uv[0])
            };
            assert!((p[2] - expected_z).abs() < 1e-5, "{p:?}");
            assert!((s.morph_targets[0].position_deltas[k][2] - 1.0).abs() < 1e-6);
            assert!((Vec3::from(s.normals.as_ref().unwrap()[k]).length() - 1.0).abs() < 1e-5);
        }
    }

    #[test]
    fn subdivide_to_reaches_target_with_smallest_n() {
        let m = two_triangles();
        let s = subdivide_to(&m, 100);
        assert!(s.vertex_count() >= 100);
        let n = ((s.triangle_count() / 2) as f64).sqrt() as u32;
        assert!(subdivided_vertex_count(4, 5, 2, n - 1) < 100);
        assert_eq!(subdivide_to(&m, 3).vertex_count(), 4);
    }
}
