//! Biharmonic weights (beyond the thesis' §8.4.2): each marker's weight is the smooth field
//! that minimises the discrete Laplacian energy ∫(Δw)² over the surface, 1 at the marker and 0
//! at the others (Botsch & Kobbelt 2004; Jacobson et al. 2011, "Bounded Biharmonic Weights",
//! with point handles). The fields sum to 1 everywhere (constants have no energy), are exact at
//! the markers and do not sag between them, unlike Gaussians. The lip and lid lines are cut
//! open first (`Restriction::slit_edges`), so no weight passes across the mouth or an eye, and the
//! surface farther than a few marker spacings from every marker is held to the rigid head
//! motion. One sparse Cholesky factorisation (faer) serves every marker; on a mesh far finer
//! than the markers' spacing it is made on a coarser level (`level`).

use crate::error::{Error, Result};
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use glam::DVec3;
use level::{coarsen, Role, Solved, COARSEN_EDGES_PER_SPACING};
use solve::solve;

mod level;
mod solve;
mod system;

/// Surface held to the rigid motion: farther than this many median marker spacings from every
/// marker. Measured on the fidelity benchmark (README).
pub const ANCHOR_SPACINGS: f64 = 6.0;

/// The same above the top row of markers (the forehead's, or the brows' without them), where
/// the scalp lies on the skull: the jaw carries the lower face far below its markers, nothing
/// carries the cranium's skin far above them. Measured on the fidelity benchmark (README):
/// facecap's forehead 0.53 with 4 spacings above the brows' mean height, 0.38 with 2 above the
/// highest forehead marker (1.5 to 3 all near it); the embedded head's 0.45 → 0.23.
pub const CRANIUM_SPACINGS: f64 = 2.0;

/// How far the fields reach from the markers before the surface is held to the head.
#[derive(Clone, Copy, Debug)]
pub struct Reach {
    /// The face frame's up axis and the height along it of the top row of markers; `None`:
    /// the same reach everywhere.
    pub cranium: Option<(DVec3, f64)>,
}

impl Reach {
    /// Everywhere `ANCHOR_SPACINGS`.
    pub const UNIFORM: Reach = Reach { cranium: None };

    /// Median marker spacings a field reaches at `p`.
    fn spacings(&self, p: DVec3) -> f64 {
        match self.cranium {
            Some((up, level)) if p.dot(up) > level => CRANIUM_SPACINGS,
            _ => ANCHOR_SPACINGS,
        }
    }
}

/// A triangle whose area is below this share of its longest edge squared (a height of two
/// millionths of that edge) is degenerate: skipped by the Laplacian.
const DEGENERATE_AREA: f64 = 1e-6;

/// The largest half-cotangent an edge takes from one corner (an angle of 0.03°): a sliver
/// just above `DEGENERATE_AREA` would otherwise weigh its edges a million times the rest and
/// leave the bi-Laplacian too ill-conditioned to factorise. No angle of the meshes measured
/// comes near it (the fidelity scores are the same to three digits at 100).
const MAX_HALF_COT: f64 = 1e3;

/// An undershoot worth counting in the binding's notes.
pub const UNDERSHOOT: f64 = 0.05;

/// `row` of a vertex on a part with no marker.
const DETACHED: u32 = u32::MAX - 1;

/// Each canonical vertex's weight for every marker.
pub struct BiharmonicField {
    markers: usize,
    /// Vertex → row of `weights` (through the weld); `u32::MAX`: no weight (held still);
    /// `DETACHED`: on a part no marker reaches.
    row: Vec<u32>,
    weights: Vec<f32>,
    /// Vertices held to the rigid motion (far from every marker).
    pub anchored: usize,
    /// Canonical vertices of parts no marker reaches along the surface.
    pub detached: usize,
    /// Most negative weight before clipping (how far the field undershoots).
    pub min_weight: f64,
    /// Canonical vertices with a weight below −`UNDERSHOOT` before clipping.
    pub undershooting: usize,
    /// Coarser levels the fields were solved on (0: on the mesh itself).
    pub levels: usize,
    /// Unknowns of the system solved (on the coarsest level).
    pub unknowns: usize,
}

/// The surface graph on canonical vertices: compact ids, neighbours and edge weights (the
/// cotangent weights on the finest level, Galerkin weights on a coarser one, `level`).
struct Graph {
    /// Compact id → canonical vertex.
    canon: Vec<u32>,
    /// Vertex → compact id (via the weld); the finest level's only (empty on a coarser one).
    id: Vec<u32>,
    /// CSR of neighbours (compact ids, sorted) with their non-negative edge weights.
    offsets: Vec<usize>,
    nbrs: Vec<u32>,
    w: Vec<f64>,
    /// Lumped (barycentric) vertex areas.
    mass: Vec<f64>,
}

fn graph(mesh: &Mesh, topo: &Topology, cut: &[(u32, u32)]) -> Graph {
    let n = mesh.vertex_count();
    let canon: Vec<u32> = (0..n as u32)
        .filter(|&v| topo.weld[v as usize] == v)
        .collect();
    let mut id = vec![u32::MAX; n];
    for (i, &c) in canon.iter().enumerate() {
        id[c as usize] = i as u32;
    }
    for v in 0..n {
        id[v] = id[topo.weld[v] as usize];
    }
    let mut offsets = Vec::with_capacity(canon.len() + 1);
    offsets.push(0);
    let mut nbrs = Vec::new();
    for &c in &canon {
        nbrs.extend(topo.neighbours(c).iter().map(|&u| id[u as usize]));
        offsets.push(nbrs.len());
    }
    let mut w = vec![0.0f64; nbrs.len()];
    let mut mass = vec![0.0f64; canon.len()];
    let pos = |i: u32| glam::Vec3::from(mesh.positions[canon[i as usize] as usize]).as_dvec3();
    let slot = |a: u32, b: u32| -> Option<usize> {
        let (s, e) = (offsets[a as usize], offsets[a as usize + 1]);
        nbrs[s..e].binary_search(&b).ok().map(|k| s + k)
    };
    for t in &mesh.triangles {
        let c = t.map(|v| id[v as usize]);
        if c[0] == c[1] || c[1] == c[2] || c[0] == c[2] {
            continue;
        }
        let p = c.map(pos);
        let area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
        // A triangle of (nearly) no area has cotangents without bound (its angles are 0 and
        // 180°): it carries no surface, so it weighs nothing, and a vertex only it reaches is
        // left to the projection as a part no marker reaches.
        let longest = (0..3)
            .map(|k| p[k].distance_squared(p[(k + 1) % 3]))
            .fold(0.0, f64::max);
        if !(area > DEGENERATE_AREA * longest) {
            continue;
        }
        for k in 0..3 {
            mass[c[k] as usize] += area / 3.0;
            // Half the cotangent of the angle at corner k weighs the opposite edge.
            let (a, b) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
            let cross = a.cross(b).length();
            if cross <= 0.0 {
                continue;
            }
            let cot = (0.5 * a.dot(b) / cross).min(MAX_HALF_COT);
            let (i, j) = (c[(k + 1) % 3], c[(k + 2) % 3]);
            for (x, y) in [(i, j), (j, i)] {
                if let Some(s) = slot(x, y) {
                    w[s] += cot;
                }
            }
        }
    }
    // Obtuse triangles make cotangent weights negative; clipped, the operator stays an
    // M-matrix, so the fields cannot oscillate from it.
    for x in &mut w {
        *x = x.max(0.0);
    }
    for &(a, b) in cut {
        let (a, b) = (id[a as usize], id[b as usize]);
        for (x, y) in [(a, b), (b, a)] {
            if let Some(s) = slot(x, y) {
                w[s] = 0.0;
            }
        }
    }
    floor_masses(&mut mass);
    Graph {
        canon,
        id,
        offsets,
        nbrs,
        w,
        mass,
    }
}

/// Floors each vertex area at a millionth of the mean: a vertex only degenerate triangles
/// touch has none, and M⁻¹ in K M⁻¹ K would be unbounded there.
fn floor_masses(mass: &mut [f64]) {
    let mean = mass.iter().sum::<f64>() / mass.len().max(1) as f64;
    for m in mass {
        *m = m.max(1e-6 * mean).max(f64::MIN_POSITIVE);
    }
}

impl Graph {
    fn len(&self) -> usize {
        self.canon.len()
    }
    /// Neighbours of `i` over kept edges (not cut, positive weight).
    fn kept(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        (self.offsets[i]..self.offsets[i + 1])
            .filter(|&t| self.w[t] > 0.0)
            .map(|t| self.nbrs[t] as usize)
    }
    /// Row i of K = D − W (the positive semi-definite Laplacian), as (column, value).
    fn k_row(&self, i: usize, out: &mut Vec<(u32, f64)>) {
        out.clear();
        let (s, e) = (self.offsets[i], self.offsets[i + 1]);
        let mut diag = 0.0;
        for t in s..e {
            if self.w[t] > 0.0 {
                out.push((self.nbrs[t], -self.w[t]));
                diag += self.w[t];
            }
        }
        out.push((i as u32, diag));
    }
}

/// Surface distance to the nearest marker over the graph's edges (Dijkstra, edge lengths).
/// Not `mesh::geodesic`: what counts as reached must follow the edges the solve keeps (cut and
/// zero-weight edges dropped), or a part joined only through them would make Q singular.
fn nearest_marker_distance(mesh: &Mesh, g: &Graph, sources: &[u32]) -> Vec<f64> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let pos = |i: u32| glam::Vec3::from(mesh.positions[g.canon[i as usize] as usize]).as_dvec3();
    let mut d = vec![f64::INFINITY; g.len()];
    let mut heap = BinaryHeap::new();
    for &s in sources {
        d[s as usize] = 0.0;
        heap.push(Reverse((0u64, s)));
    }
    while let Some(Reverse((bits, v))) = heap.pop() {
        let dv = f64::from_bits(bits);
        if dv > d[v as usize] {
            continue;
        }
        for t in g.offsets[v as usize]..g.offsets[v as usize + 1] {
            if g.w[t] <= 0.0 {
                continue;
            }
            let u = g.nbrs[t];
            let du = dv + pos(v).distance(pos(u));
            if du < d[u as usize] {
                d[u as usize] = du;
                // Non-negative f64 bit patterns order as the numbers do.
                heap.push(Reverse((du.to_bits(), u)));
            }
        }
    }
    d
}

impl BiharmonicField {
    /// Solves the fields for markers at `marker_vertex`, with the edges of `cut` removed and
    /// the surface beyond `reach` held to the head; on a mesh far finer than the markers'
    /// spacing, on coarser levels (`level`).
    pub fn new(
        mesh: &Mesh,
        topo: &Topology,
        marker_vertex: &[u32],
        cut: &[(u32, u32)],
        reach: Reach,
    ) -> Result<BiharmonicField> {
        Self::coarsened_above(
            mesh,
            topo,
            marker_vertex,
            cut,
            reach,
            COARSEN_EDGES_PER_SPACING,
        )
    }

    /// `new`, with levels coarsened while a marker spacing spans more than `edges` edges.
    fn coarsened_above(
        mesh: &Mesh,
        topo: &Topology,
        marker_vertex: &[u32],
        cut: &[(u32, u32)],
        reach: Reach,
        edges: f64,
    ) -> Result<BiharmonicField> {
        let g = graph(mesh, topo, cut);
        let n = g.len();
        let m = marker_vertex.len();
        let handles: Vec<u32> = marker_vertex.iter().map(|&v| g.id[v as usize]).collect();
        for (a, &h) in handles.iter().enumerate() {
            if handles[..a].contains(&h) {
                return Err(Error::invalid(
                    "bind",
                    format!(
                        "two markers share vertex {}; biharmonic weights need one vertex each",
                        g.canon[h as usize]
                    ),
                ));
            }
        }
        let pos =
            |i: u32| glam::Vec3::from(mesh.positions[g.canon[i as usize] as usize]).as_dvec3();
        let mut spacing: Vec<f64> = handles
            .iter()
            .map(|&a| {
                handles
                    .iter()
                    .filter(|&&b| b != a)
                    .map(|&b| pos(a).distance(pos(b)))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        spacing.sort_by(f64::total_cmp);
        let spacing = spacing[m / 2];
        let near = nearest_marker_distance(mesh, &g, &handles);
        // Anchors: far from every marker (or never reached), held at weight 0.
        let mut role: Vec<Role> = near
            .iter()
            .enumerate()
            .map(|(i, &d)| {
                if d > reach.spacings(pos(i as u32)) * spacing {
                    Role::Anchor
                } else {
                    Role::Free
                }
            })
            .collect();
        for (j, &h) in handles.iter().enumerate() {
            role[h as usize] = Role::Handle(j as u32);
        }
        let levels = coarsen(mesh, &g, &role, spacing / edges);
        let (lg, lrole) = levels.last().map_or((&g, &role), |l| (&l.graph, &l.role));
        let mut system = system::assemble(lg, lrole, m);
        let nf = system.col_ptr.len() - 1;
        if nf > 0 {
            solve(
                nf,
                system.col_ptr,
                system.rows,
                system.vals,
                &mut system.rhs,
            )?;
        }
        let solved = Solved::new(&levels, lrole, &system.unknown, &system.rhs, m);
        let mut weights = vec![0.0f32; n * m];
        let (mut min_weight, mut undershooting) = (0.0f64, 0usize);
        let mut field = vec![0.0f64; m];
        for i in (0..n).filter(|&i| role[i] == Role::Free) {
            solved.field(i, &mut field);
            let low = field.iter().fold(0.0f64, |a, &x| a.min(x));
            for (w, &x) in weights[i * m..(i + 1) * m].iter_mut().zip(&field) {
                *w = x as f32;
            }
            min_weight = min_weight.min(low);
            undershooting += usize::from(low < -UNDERSHOOT);
        }
        for (j, &h) in handles.iter().enumerate() {
            weights[h as usize * m + j] = 1.0;
        }
        // A part of the mesh no marker reaches along the surface (teeth, a mouth bag or lashes
        // modelled apart from the skin) has no field: `bind` weighs it in the projection.
        let part_row: Vec<u32> = (0..n)
            .map(|i| match (near[i].is_finite(), role[i]) {
                (false, _) => DETACHED,
                (true, Role::Anchor) => u32::MAX,
                _ => i as u32,
            })
            .collect();
        let anchored = part_row.iter().filter(|&&r| r == u32::MAX).count();
        let detached = part_row.iter().filter(|&&r| r == DETACHED).count();
        let row = (0..mesh.vertex_count())
            .map(|v| part_row[g.id[v] as usize])
            .collect();
        Ok(BiharmonicField {
            markers: m,
            row,
            weights,
            anchored,
            detached,
            min_weight,
            undershooting,
            levels: levels.len(),
            unknowns: nf,
        })
    }

    /// Whether vertex `v` lies on a part of the mesh that no marker reaches along the surface.
    pub fn is_detached(&self, v: usize) -> bool {
        self.row[v] == DETACHED
    }

    /// Weights of vertex `v`, written into `out` (cleared first): the field's values with the
    /// negative undershoot clipped and the rest rescaled to the same sum (glTF skins and
    /// BINDING.bin take weights in [0, 1]; the markers' own vertices stay exact).
    pub fn candidates(&self, v: usize, out: &mut Vec<(u32, f64)>) {
        out.clear();
        let r = self.row[v];
        if r == u32::MAX || r == DETACHED {
            return;
        }
        let w = &self.weights[r as usize * self.markers..(r as usize + 1) * self.markers];
        let total: f64 = w.iter().map(|&x| f64::from(x)).sum();
        let positive: f64 = w.iter().filter(|x| **x > 0.0).map(|&x| f64::from(x)).sum();
        if !(positive > 0.0) {
            return;
        }
        let scale = total.clamp(0.0, 1.0) / positive;
        out.extend(
            w.iter()
                .enumerate()
                .filter(|(_, x)| **x > 0.0)
                .map(|(j, &x)| (j as u32, f64::from(x) * scale))
                .filter(|(_, x)| *x > super::weights::NEGLIGIBLE),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat n × n grid of unit squares, two triangles each.
    pub(super) fn grid(n: u32) -> Mesh {
        let mut positions = Vec::new();
        for y in 0..n {
            for x in 0..n {
                positions.push([x as f32, y as f32, 0.0]);
            }
        }
        let mut triangles = Vec::new();
        for y in 0..n - 1 {
            for x in 0..n - 1 {
                let v = y * n + x;
                triangles.push([v, v + 1, v + n + 1]);
                triangles.push([v, v + n + 1, v + n]);
            }
        }
        Mesh {
            positions,
            triangles,
            ..Mesh::default()
        }
    }

    /// Vertex `v`'s weight for each of `m` markers, as `bind` reads them.
    pub(super) fn weights_of(f: &BiharmonicField, v: usize, m: usize) -> Vec<f64> {
        let mut out = Vec::new();
        f.candidates(v, &mut out);
        let mut w = vec![0.0; m];
        for (j, x) in out {
            w[j as usize] = x;
        }
        w
    }

    #[test]
    fn fields_are_exact_at_the_markers_and_sum_to_one() {
        let n = 21;
        let mesh = grid(n);
        let topo = Topology::new(&mesh);
        let at = |x: u32, y: u32| y * n + x;
        let markers = [at(3, 3), at(17, 3), at(10, 10), at(3, 17), at(17, 17)];
        let f = BiharmonicField::new(&mesh, &topo, &markers, &[], Reach::UNIFORM).unwrap();
        assert_eq!(f.detached, 0);
        for (j, &v) in markers.iter().enumerate() {
            let w = weights_of(&f, v as usize, markers.len());
            assert!((w[j] - 1.0).abs() < 1e-9, "marker {j}: {w:?}");
        }
        let mut min_raw = 0.0f64;
        for v in 0..mesh.vertex_count() {
            let w = weights_of(&f, v, markers.len());
            let sum: f64 = w.iter().sum();
            if sum > 0.0 {
                assert!((sum - 1.0).abs() < 1e-6, "vertex {v}: Σw = {sum}");
            }
            assert!(w.iter().all(|x| *x >= 0.0));
            min_raw = min_raw.min(f.min_weight);
        }
        // Smooth between markers: the centre marker's weight falls off with distance.
        let centre = |x: u32| weights_of(&f, at(x, 10) as usize, 5)[2];
        assert!(centre(10) > centre(8) && centre(8) > centre(6) && centre(6) > centre(4));
        assert!(min_raw > -0.2, "{min_raw}");
    }

    #[test]
    fn a_cut_keeps_one_side_from_the_other() {
        let n = 21;
        let mesh = grid(n);
        let topo = Topology::new(&mesh);
        let at = |x: u32, y: u32| y * n + x;
        // A slit along y = 10 from x = 4 to 16: row 10 keeps its edges to row 11 (above) and
        // loses those to row 9 (below), as `Restriction::slit_edges` cuts a closed mouth.
        let mut cut = Vec::new();
        for x in 4..=16 {
            for dx in [-1i32, 0] {
                let below = (x as i32 + dx) as u32;
                cut.push((at(x, 10), at(below, 9)));
            }
            cut.push((at(x, 10), at(x, 9)));
        }
        let markers = [at(10, 12), at(10, 8), at(2, 10), at(18, 10)];
        let open = BiharmonicField::new(&mesh, &topo, &markers, &cut, Reach::UNIFORM).unwrap();
        let closed = BiharmonicField::new(&mesh, &topo, &markers, &[], Reach::UNIFORM).unwrap();
        // Just below the slit, the marker above it: nearly nothing once cut.
        let v = at(10, 9) as usize;
        let (w_cut, w_whole) = (weights_of(&open, v, 4)[0], weights_of(&closed, v, 4)[0]);
        eprintln!("below the slit, the marker above it: {w_cut:.4} cut, {w_whole:.4} whole");
        assert!(w_whole > 0.1, "{w_whole}");
        assert!(w_cut < 0.25 * w_whole, "{w_cut} vs {w_whole}");
    }

    #[test]
    fn two_markers_on_one_vertex_are_refused() {
        let mesh = grid(5);
        let topo = Topology::new(&mesh);
        assert!(BiharmonicField::new(&mesh, &topo, &[3, 3, 7, 12], &[], Reach::UNIFORM).is_err());
    }
}
