//! Mesh topology on welded positions. Loaders keep UV-seam duplicates (same position, several
//! vertices), so adjacency and boundaries are computed after welding vertices at identical
//! positions, while every output is still expressed in original vertex indices.

use super::Mesh;

/// Adjacency, boundaries and manifoldness of a mesh. All work is sorting: O(n log n).
#[derive(Clone, Debug)]
pub struct Topology {
    /// Vertex -> canonical vertex (the lowest original index at the same position).
    pub weld: Vec<u32>,
    /// Number of distinct positions (canonical vertices).
    pub distinct_positions: usize,
    /// CSR over original vertices: the triangles of `v` are
    /// `vertex_triangles[vertex_triangle_offsets[v]..vertex_triangle_offsets[v + 1]]`.
    /// They are the triangles of every vertex welded to `v`, so normals summed over them agree
    /// on both sides of a UV seam.
    pub vertex_triangle_offsets: Vec<u32>,
    /// Triangle indices of that CSR, grouped by vertex.
    pub vertex_triangles: Vec<u32>,
    /// Canonical vertex -> compact id (row of the neighbour CSR); `u32::MAX` if not canonical.
    compact: Vec<u32>,
    neighbour_offsets: Vec<u32>,
    neighbour_list: Vec<u32>,
    /// Edges used by exactly one triangle, as (canonical) vertex pairs in triangle winding.
    pub boundary_edges: Vec<[u32; 2]>,
    /// Edges used by more than two triangles.
    pub non_manifold_edges: usize,
    /// Interior edges whose two triangles use different original vertices (UV seams). Without
    /// welding each would count as two boundary edges.
    pub seam_edges: usize,
    loops: Vec<Vec<u32>>,
}

/// Welds vertices at bit-identical positions (-0.0 == 0.0): vertex -> lowest index there.
pub fn weld_map(positions: &[[f32; 3]]) -> Vec<u32> {
    // + 0.0 turns -0.0 into 0.0; keys are materialised so the sort does no indirection.
    let mut keyed: Vec<([u32; 3], u32)> = (0..positions.len())
        .map(|i| (positions[i].map(|x| (x + 0.0).to_bits()), i as u32))
        .collect();
    keyed.sort_unstable();
    let mut weld = vec![0u32; positions.len()];
    let mut start = 0;
    for k in 0..keyed.len() {
        if keyed[k].0 != keyed[start].0 {
            start = k;
        }
        weld[keyed[k].1 as usize] = keyed[start].1;
    }
    weld
}

/// CSR from (row, value) pairs: offsets of length `rows + 1`, values grouped by row in input order.
fn csr(rows: usize, pairs: impl Iterator<Item = (u32, u32)> + Clone) -> (Vec<u32>, Vec<u32>) {
    let mut offsets = vec![0u32; rows + 1];
    for (r, _) in pairs.clone() {
        offsets[r as usize + 1] += 1;
    }
    for i in 0..rows {
        offsets[i + 1] += offsets[i];
    }
    let mut fill = offsets.clone();
    let mut values = vec![0u32; offsets[rows] as usize];
    for (r, v) in pairs {
        values[fill[r as usize] as usize] = v;
        fill[r as usize] += 1;
    }
    (offsets, values)
}

impl Topology {
    /// Welds `mesh` and computes its adjacency, boundary loops and edge counts.
    pub fn new(mesh: &Mesh) -> Topology {
        let n = mesh.vertex_count();
        let weld = weld_map(&mesh.positions);
        let mut compact = vec![u32::MAX; n];
        let mut canon = 0u32;
        for v in 0..n {
            if weld[v] as usize == v {
                compact[v] = canon;
                canon += 1;
            }
        }
        let groups = canon as usize;
        let group = |v: u32| compact[weld[v as usize] as usize];

        // Triangles per welded group, then expanded to every original vertex.
        let tri_pairs = mesh
            .triangles
            .iter()
            .enumerate()
            .flat_map(|(t, tri)| tri.map(|v| (group(v), t as u32)));
        let (g_off, g_tris) = csr(groups, tri_pairs.clone());
        let mut vertex_triangle_offsets = Vec::with_capacity(n + 1);
        let mut vertex_triangles = Vec::new();
        vertex_triangle_offsets.push(0);
        for v in 0..n as u32 {
            let g = group(v) as usize;
            let tris = &g_tris[g_off[g] as usize..g_off[g + 1] as usize];
            // A triangle touching two welded copies of a vertex is degenerate; list it once.
            vertex_triangles.extend(
                tris.iter()
                    .enumerate()
                    .filter(|&(k, t)| k == 0 || tris[k - 1] != *t)
                    .map(|(_, t)| t),
            );
            vertex_triangle_offsets.push(vertex_triangles.len() as u32);
        }

        // Half-edges on welded ids, bucketed by their lower endpoint (a counting sort), then
        // sorted within each small bucket: near-linear. The original pair is kept to tell UV
        // seams (same welded edge, other original vertices) apart.
        let half = |h: u32| -> ([u32; 2], u64) {
            let tri = mesh.triangles[h as usize / 3];
            let (a, b) = (tri[h as usize % 3], tri[(h as usize + 1) % 3]);
            let raw = ((a.min(b) as u64) << 32) | a.max(b) as u64;
            ([weld[a as usize], weld[b as usize]], raw)
        };
        let halves = (0..mesh.triangles.len() as u32 * 3).filter_map(|h| {
            let ([a, b], _) = half(h);
            (a != b).then_some((a.min(b), h))
        });
        let (bucket_off, mut buckets) = csr(n, halves);
        let mut boundary_edges = Vec::new();
        let mut non_manifold_edges = 0;
        let mut seam_edges = 0;
        let mut unique: Vec<[u32; 2]> = Vec::new();
        for v in 0..n {
            let bucket = &mut buckets[bucket_off[v] as usize..bucket_off[v + 1] as usize];
            let other = |h: u32| {
                let ([a, b], raw) = half(h);
                (a.max(b), raw)
            };
            bucket.sort_unstable_by_key(|&h| other(h));
            let mut i = 0;
            while i < bucket.len() {
                let hi = other(bucket[i]).0;
                let mut j = i + 1;
                while j < bucket.len() && other(bucket[j]).0 == hi {
                    j += 1;
                }
                match j - i {
                    1 => boundary_edges.push(half(bucket[i]).0),
                    2 => seam_edges += usize::from(half(bucket[i]).1 != half(bucket[i + 1]).1),
                    _ => non_manifold_edges += 1,
                }
                unique.push([v as u32, hi]);
                i = j;
            }
        }
        drop(buckets);

        let nb_pairs = unique
            .iter()
            .flat_map(|&[a, b]| [(compact[a as usize], b), (compact[b as usize], a)]);
        let (neighbour_offsets, mut neighbour_list) = csr(groups, nb_pairs);
        for g in 0..groups {
            neighbour_list[neighbour_offsets[g] as usize..neighbour_offsets[g + 1] as usize]
                .sort_unstable();
        }
        let loops = boundary_loops(n, &boundary_edges);
        Topology {
            weld,
            distinct_positions: groups,
            vertex_triangle_offsets,
            vertex_triangles,
            compact,
            neighbour_offsets,
            neighbour_list,
            boundary_edges,
            non_manifold_edges,
            seam_edges,
            loops,
        }
    }

    /// Neighbours of `v` (through the weld: across UV seams too), as canonical vertex ids, sorted.
    pub fn neighbours(&self, v: u32) -> &[u32] {
        let g = self.compact[self.weld[v as usize] as usize] as usize;
        &self.neighbour_list
            [self.neighbour_offsets[g] as usize..self.neighbour_offsets[g + 1] as usize]
    }

    /// Triangles around `v` and every vertex welded to it.
    pub fn triangles_of(&self, v: u32) -> &[u32] {
        let (a, b) = (
            self.vertex_triangle_offsets[v as usize],
            self.vertex_triangle_offsets[v as usize + 1],
        );
        &self.vertex_triangles[a as usize..b as usize]
    }

    /// Boundary chains of canonical vertex ids, longest first. A closed loop lists each vertex
    /// once (the edge back to the first is implied); a chain broken at a non-manifold vertex is
    /// returned open.
    pub fn boundary_loops(&self) -> &[Vec<u32>] {
        &self.loops
    }

    /// Whether the mesh has no boundary edges (after welding).
    pub fn is_closed(&self) -> bool {
        self.boundary_edges.is_empty()
    }
}

/// Chains directed boundary edges into loops by following each edge's end to an unused edge
/// starting there.
fn boundary_loops(vertices: usize, edges: &[[u32; 2]]) -> Vec<Vec<u32>> {
    let (off, out) = csr(
        vertices,
        edges.iter().enumerate().map(|(k, e)| (e[0], k as u32)),
    );
    let mut used = vec![false; edges.len()];
    let mut cursor = off.clone(); // next unused out-edge per vertex
    let mut next_edge = |v: u32, used: &mut Vec<bool>| -> Option<usize> {
        let v = v as usize;
        while cursor[v] < off[v + 1] {
            let e = out[cursor[v] as usize] as usize;
            cursor[v] += 1;
            if !used[e] {
                used[e] = true;
                return Some(e);
            }
        }
        None
    };
    let mut loops = Vec::new();
    for start in 0..edges.len() {
        if used[start] {
            continue;
        }
        used[start] = true;
        let first = edges[start][0];
        let mut chain = vec![first];
        let mut end = edges[start][1];
        while end != first {
            chain.push(end);
            match next_edge(end, &mut used) {
                Some(e) => end = edges[e][1],
                None => break,
            }
        }
        loops.push(chain);
    }
    loops.sort_by_key(|l| std::cmp::Reverse(l.len()));
    loops
}

/// Area-weighted vertex normals, accumulated over welded groups so both sides of a UV seam get
/// the same normal. Vertices with no (non-degenerate) triangle keep their old normal, or +Z.
pub fn recompute_normals(mesh: &Mesh) -> Vec<[f32; 3]> {
    use glam::Vec3;
    let weld = weld_map(&mesh.positions);
    let mut acc = vec![Vec3::ZERO; mesh.vertex_count()];
    for tri in &mesh.triangles {
        let p = tri.map(|v| Vec3::from(mesh.positions[v as usize]));
        let n = (p[1] - p[0]).cross(p[2] - p[0]); // length = 2 * area: the weight
        for v in tri {
            acc[weld[*v as usize] as usize] += n;
        }
    }
    (0..mesh.vertex_count())
        .map(|v| {
            let n = acc[weld[v] as usize];
            let old = mesh.normals.as_ref().map_or([0.0, 0.0, 1.0], |ns| ns[v]);
            n.try_normalize().map_or(old, |n| n.to_array())
        })
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// (w+1) x (h+1) grid of vertices in the XY plane, two triangles per cell.
    pub(crate) fn grid(w: u32, h: u32) -> Mesh {
        let mut m = Mesh::default();
        for y in 0..=h {
            for x in 0..=w {
                m.positions.push([x as f32, y as f32, 0.0]);
            }
        }
        let id = |x: u32, y: u32| y * (w + 1) + x;
        for y in 0..h {
            for x in 0..w {
                m.triangles.push([id(x, y), id(x + 1, y), id(x + 1, y + 1)]);
                m.triangles.push([id(x, y), id(x + 1, y + 1), id(x, y + 1)]);
            }
        }
        m
    }

    #[test]
    fn tetrahedron_is_closed() {
        let m = Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            triangles: vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
            ..Mesh::default()
        };
        let t = Topology::new(&m);
        assert!(t.is_closed() && t.boundary_loops().is_empty());
        assert_eq!(t.non_manifold_edges, 0);
        assert_eq!(t.neighbours(0), &[1, 2, 3]);
        assert_eq!(t.triangles_of(3), &[1, 2, 3]);
        let n = recompute_normals(&m);
        assert!(
            (glam::Vec3::from(n[3]) - glam::Vec3::Z).length() < 1e-6,
            "{:?}",
            n[3]
        );
    }

    #[test]
    fn grid_has_one_boundary_loop() {
        let t = Topology::new(&grid(4, 3));
        assert_eq!(t.boundary_edges.len(), 14);
        assert_eq!(t.boundary_loops().len(), 1);
        assert_eq!(t.boundary_loops()[0].len(), 14);
        assert_eq!(t.distinct_positions, 20);
        // Consecutive loop vertices are neighbours.
        let l = &t.boundary_loops()[0];
        for k in 0..l.len() {
            assert!(t.neighbours(l[k]).contains(&l[(k + 1) % l.len()]));
        }
        assert_eq!(t.neighbours(6), &[0, 1, 5, 7, 11, 12]);
    }

    #[test]
    fn seam_column_is_welded() {
        // Split a 4x2 grid down x = 2: the right half uses duplicated vertices on the seam.
        let mut m = grid(4, 2);
        let seam: Vec<u32> = (0..3).map(|y| y * 5 + 2).collect();
        let mut dup = std::collections::HashMap::new();
        for &v in &seam {
            dup.insert(v, m.positions.len() as u32);
            m.positions.push(m.positions[v as usize]);
        }
        for tri in &mut m.triangles {
            let right = tri.iter().any(|&v| v % 5 > 2);
            for v in tri.iter_mut() {
                if right {
                    *v = dup.get(v).copied().unwrap_or(*v);
                }
            }
        }
        let t = Topology::new(&m);
        assert_eq!(t.distinct_positions, 15);
        assert_eq!(t.boundary_edges.len(), 12, "no boundary along the seam");
        assert_eq!(t.seam_edges, 2);
        assert_eq!(t.boundary_loops().len(), 1);
        assert_eq!(t.weld[15], 2);
        assert_eq!(t.neighbours(15), t.neighbours(2));
        assert_eq!(t.triangles_of(15), t.triangles_of(2));
        assert!(t.neighbours(2).contains(&3), "neighbour across the seam");
        let n = recompute_normals(&m);
        assert_eq!(n[15], n[2]);
        assert!(n.iter().all(|n| (n[2] - 1.0).abs() < 1e-6));
    }

    #[test]
    fn non_manifold_edge_counted() {
        let m = Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, -1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            triangles: vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
            ..Mesh::default()
        };
        assert_eq!(Topology::new(&m).non_manifold_edges, 1);
    }
}
