//! Coarser levels for meshes far finer than the markers. The fields vary over a marker
//! spacing; on a scan or a subdivided head of a million vertices that is forty edges or more,
//! and the exact system's factorisation is most of the binding's time. There the fields are
//! solved on a coarser level and interpolated back, in the way of algebraic multigrid's
//! Galerkin coarse operators (Ruge & Stüben 1987), here with a plain greedy independent set
//! and geometric interpolation: a maximal independent set of the vertices (the markers'
//! first) is kept, every other vertex interpolates its kept neighbours, and the coarse
//! Laplacian is the Galerkin product Pᵀ K P (its negative off-diagonals clipped, as the
//! finest level's are) with lumped areas Pᵀ M 1. Its K M⁻¹ K is then the same mixed
//! discretisation of the bi-Laplacian one level coarser (a Galerkin product of the fine
//! bi-Laplacian itself would not do: piecewise-linear fields have kinks whose Laplacian energy
//! grows without bound as the fine edges shorten). Only kept edges interpolate, so the cuts
//! stay cut; the markers stay exact and the held surface at zero.

use super::Graph;
use crate::mesh::Mesh;
use faer::Mat;
use rayon::prelude::*;

/// A vertex's role in the solve.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) enum Role {
    /// Solved for.
    Free,
    /// Marker `j`'s vertex: 1 in its own field, 0 in the others.
    Handle(u32),
    /// Held to the head: 0 in every field.
    Anchor,
}

/// A level is coarsened while the markers' median spacing spans more than this many of its
/// mean free edges (a level lengthens the mean edge 1.5–2 times). Measured on the embedded
/// head subdivided to 1.07 M vertices (README): its 41 edges per spacing are solved one level
/// coarser, at 22, with the fidelity as exact; the benchmark's own heads (3.8 and 2.6) never.
pub(super) const COARSEN_EDGES_PER_SPACING: f64 = 30.0;

/// One level coarser than a graph: its own graph and roles, and how the finer vertices
/// interpolate it.
pub(super) struct Coarser {
    /// The coarse graph; `canon` names each coarse vertex's mesh vertex, `id` is empty.
    pub graph: Graph,
    /// Each coarse vertex's role (its finer vertex's).
    pub role: Vec<Role>,
    /// Finer vertex → (coarse vertex, coefficient), CSR.
    offsets: Vec<usize>,
    terms: Vec<(u32, f64)>,
}

impl Coarser {
    /// One level coarser than `g` (roles `role`), or `None` when it would not shrink.
    pub fn new(mesh: &Mesh, g: &Graph, role: &[Role]) -> Option<Coarser> {
        let (coarse, kept_vertices) = independent_set(g, role);
        if kept_vertices.len() >= g.len() {
            return None;
        }
        let (offsets, terms) = interpolation(mesh, g, role, &coarse);
        let mut level = Coarser {
            graph: Graph {
                canon: kept_vertices.iter().map(|&i| g.canon[i]).collect(),
                id: Vec::new(),
                offsets: Vec::new(),
                nbrs: Vec::new(),
                w: Vec::new(),
                mass: Vec::new(),
            },
            role: kept_vertices.iter().map(|&i| role[i]).collect(),
            offsets,
            terms,
        };
        level.galerkin(g, kept_vertices.len());
        Some(level)
    }

    /// Finer vertex `i`'s coarse vertices with their coefficients.
    pub fn row(&self, i: usize) -> &[(u32, f64)] {
        &self.terms[self.offsets[i]..self.offsets[i + 1]]
    }

    /// The coarse graph: edge weights −(Pᵀ K P) off the diagonal, symmetrised (rows add up
    /// in different orders) and clipped at zero as the finest level's obtuse cotangents are,
    /// so the operator stays an M-matrix whose diagonal `k_row` sums from them (Pᵀ K P's own,
    /// since P·1 = 1 and K·1 = 0); lumped areas Pᵀ M 1.
    fn galerkin(&mut self, g: &Graph, nc: usize) {
        // Pᵀ: coarse vertex → finer vertices interpolating it.
        let mut spread: Vec<Vec<(u32, f64)>> = vec![Vec::new(); nc];
        let mut mass = vec![0.0f64; nc];
        for i in 0..g.len() {
            for &(c, p) in self.row(i) {
                spread[c as usize].push((i as u32, p));
                mass[c as usize] += p * g.mass[i];
            }
        }
        let rows: Vec<Vec<(u32, f64)>> = spread
            .par_iter()
            .enumerate()
            .map_init(
                || {
                    (
                        vec![0.0f64; g.len()],
                        Vec::new(),
                        vec![0.0f64; nc],
                        Vec::new(),
                        Vec::new(),
                    )
                },
                |(fine, fine_touched, acc, touched, k_row), (c, column)| {
                    // K P e_c on the finer vertices, then Pᵀ of it.
                    for &(i, p) in column {
                        g.k_row(i as usize, k_row);
                        for &(l, k) in k_row.iter() {
                            if fine[l as usize] == 0.0 {
                                fine_touched.push(l);
                            }
                            fine[l as usize] += p * k;
                        }
                    }
                    for &l in fine_touched.iter() {
                        let v = std::mem::take(&mut fine[l as usize]);
                        for &(d, q) in self.row(l as usize) {
                            if d as usize != c {
                                if acc[d as usize] == 0.0 {
                                    touched.push(d);
                                }
                                acc[d as usize] += q * v;
                            }
                        }
                    }
                    fine_touched.clear();
                    let mut row: Vec<(u32, f64)> = touched
                        .drain(..)
                        .map(|d| (d, -std::mem::take(&mut acc[d as usize])))
                        .filter(|e| e.1 != 0.0) // listed twice after cancelling to zero
                        .collect();
                    row.sort_unstable_by_key(|e| e.0);
                    row
                },
            )
            .collect();
        let weight = |c: usize, d: u32| {
            rows[c]
                .binary_search_by_key(&d, |e| e.0)
                .map_or(0.0, |k| rows[c][k].1)
        };
        let symmetric: Vec<Vec<(u32, f64)>> = (0..nc)
            .into_par_iter()
            .map(|c| {
                rows[c]
                    .iter()
                    .map(|&(d, w)| (d, 0.5 * (w + weight(d as usize, c as u32))))
                    .filter(|e| e.1 > 0.0)
                    .collect()
            })
            .collect();
        let coarse = &mut self.graph;
        coarse.offsets = Vec::with_capacity(nc + 1);
        coarse.offsets.push(0);
        for row in symmetric {
            for (d, w) in row {
                coarse.nbrs.push(d);
                coarse.w.push(w);
            }
            coarse.offsets.push(coarse.nbrs.len());
        }
        super::floor_masses(&mut mass);
        coarse.mass = mass;
    }
}

/// The vertices a coarser level keeps (vertex → coarse id, and the kept in coarse order): the
/// markers first, then in order every free vertex none of whose neighbours over kept edges is
/// kept yet, and every held one none of whose held neighbours is; so each vertex not kept has
/// a kept neighbour to interpolate, and a held one a held neighbour.
fn independent_set(g: &Graph, role: &[Role]) -> (Vec<u32>, Vec<usize>) {
    let n = g.len();
    let mut coarse = vec![u32::MAX; n];
    let mut kept_vertices = Vec::new();
    for i in (0..n).filter(|&i| matches!(role[i], Role::Handle(_))) {
        coarse[i] = kept_vertices.len() as u32;
        kept_vertices.push(i);
    }
    for i in 0..n {
        let blocked = g
            .kept(i)
            .any(|u| coarse[u] != u32::MAX && (role[i] != Role::Anchor || role[u] == Role::Anchor));
        if coarse[i] == u32::MAX && !blocked {
            coarse[i] = kept_vertices.len() as u32;
            kept_vertices.push(i);
        }
    }
    (coarse, kept_vertices)
}

/// The prolongation P as CSR over the finer vertices: a kept vertex its coarse self; another
/// free vertex every kept neighbour, a held one only held ones (it stays zero), by inverse
/// edge length, which is linear at the midpoint of an edge between two kept vertices. Every
/// row sums to 1 (`independent_set` leaves none empty).
fn interpolation(
    mesh: &Mesh,
    g: &Graph,
    role: &[Role],
    coarse: &[u32],
) -> (Vec<usize>, Vec<(u32, f64)>) {
    let pos = |i: usize| glam::Vec3::from(mesh.positions[g.canon[i] as usize]).as_dvec3();
    let mut offsets = vec![0usize];
    let mut terms = Vec::new();
    for i in 0..g.len() {
        if coarse[i] != u32::MAX {
            terms.push((coarse[i], 1.0));
        } else {
            let start = terms.len();
            for u in g.kept(i).filter(|&u| coarse[u] != u32::MAX) {
                if role[i] == Role::Anchor && role[u] != Role::Anchor {
                    continue;
                }
                let w = 1.0 / pos(i).distance(pos(u)).max(f64::MIN_POSITIVE);
                terms.push((coarse[u], w));
            }
            let total: f64 = terms[start..].iter().map(|t| t.1).sum();
            for t in &mut terms[start..] {
                t.1 /= total;
            }
        }
        offsets.push(terms.len());
    }
    (offsets, terms)
}

/// Coarser levels of `g` while its mean free edge is shorter than `edge` (none when it is
/// not, or when a level would no longer shrink).
pub(super) fn coarsen(mesh: &Mesh, g: &Graph, role: &[Role], edge: f64) -> Vec<Coarser> {
    let mut levels: Vec<Coarser> = Vec::new();
    // One marker has no spacing: nothing to coarsen against.
    if !(edge.is_finite() && edge > 0.0) {
        return levels;
    }
    loop {
        let (lg, lrole) = levels.last().map_or((g, role), |l| (&l.graph, &l.role));
        if mean_free_edge(mesh, lg, lrole) >= edge {
            return levels;
        }
        match Coarser::new(mesh, lg, lrole) {
            Some(next) => levels.push(next),
            None => return levels,
        }
    }
}

/// The solved fields, read at the finest level's free vertices.
pub(super) enum Solved<'a> {
    /// Solved on the finest level: unknowns by vertex, the solution by unknown.
    Exact { unknown: &'a [u32], y: &'a Mat<f64> },
    /// Solved on a coarser level: the first coarser level, and every field at each of its
    /// vertices (`m` per vertex), prolonged from the coarsest.
    Coarse {
        level: &'a Coarser,
        values: Vec<f64>,
    },
}

impl<'a> Solved<'a> {
    pub fn new(
        levels: &'a [Coarser],
        solved_role: &[Role],
        unknown: &'a [u32],
        y: &'a Mat<f64>,
        m: usize,
    ) -> Solved<'a> {
        let Some(first) = levels.first() else {
            return Solved::Exact { unknown, y };
        };
        let mut values = by_role(solved_role, m, |i, row| solution(unknown, y, i, row));
        for pair in levels.windows(2).rev() {
            let (finer, coarse) = (&pair[0], &pair[1]);
            values = by_role(&finer.role, m, |i, row| {
                interpolate(coarse, i, &values, row)
            });
        }
        Solved::Coarse {
            level: first,
            values,
        }
    }

    /// Every field at free vertex `i` of the finest level, into `out`.
    pub fn field(&self, i: usize, out: &mut [f64]) {
        match self {
            Solved::Exact { unknown, y } => solution(unknown, y, i, out),
            Solved::Coarse { level, values } => interpolate(level, i, values, out),
        }
    }
}

/// Every field at each vertex of a level (`m` per vertex): 1 / 0 at the markers, 0 on the held
/// surface, `free` for the rest.
fn by_role(role: &[Role], m: usize, mut free: impl FnMut(usize, &mut [f64])) -> Vec<f64> {
    let mut values = vec![0.0f64; role.len() * m];
    for (i, row) in values.chunks_mut(m).enumerate() {
        match role[i] {
            Role::Free => free(i, row),
            Role::Handle(h) => row[h as usize] = 1.0,
            Role::Anchor => {}
        }
    }
    values
}

/// Free vertex `i`'s solved unknowns, every field, into `out`.
fn solution(unknown: &[u32], y: &Mat<f64>, i: usize, out: &mut [f64]) {
    for (j, x) in out.iter_mut().enumerate() {
        *x = y[(unknown[i] as usize, j)];
    }
}

/// Vertex `i` of the level finer than `coarse`, interpolated from `values` at its vertices.
fn interpolate(coarse: &Coarser, i: usize, values: &[f64], out: &mut [f64]) {
    let m = out.len();
    out.fill(0.0);
    for &(c, p) in coarse.row(i) {
        for (x, v) in out
            .iter_mut()
            .zip(&values[c as usize * m..(c as usize + 1) * m])
        {
            *x += p * v;
        }
    }
}

/// Mean length of the kept edges at free vertices: the resolution the fields are solved at.
fn mean_free_edge(mesh: &Mesh, g: &Graph, role: &[Role]) -> f64 {
    let pos = |i: usize| glam::Vec3::from(mesh.positions[g.canon[i] as usize]).as_dvec3();
    let (mut total, mut count) = (0.0, 0usize);
    for i in (0..g.len()).filter(|&i| role[i] == Role::Free) {
        for u in g.kept(i) {
            total += pos(i).distance(pos(u));
            count += 1;
        }
    }
    if count == 0 {
        f64::INFINITY
    } else {
        total / count as f64
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{grid, weights_of};
    use super::super::{BiharmonicField, Reach, DETACHED};
    use crate::mesh::topology::Topology;

    /// The raw field sums (before clipping) of every vertex with a field.
    fn raw_sums(f: &BiharmonicField) -> Vec<f64> {
        let m = f.markers;
        f.row
            .iter()
            .filter(|&&r| r != u32::MAX && r != DETACHED)
            .map(|&r| {
                let w = &f.weights[r as usize * m..(r as usize + 1) * m];
                w.iter().map(|&x| f64::from(x)).sum()
            })
            .collect()
    }

    /// The largest difference in any marker's weight at any vertex of two solves.
    fn largest_difference(a: &BiharmonicField, b: &BiharmonicField, vertices: usize) -> f64 {
        let m = a.markers;

        (0..vertices)
            .flat_map(|v| {
                let (x, y) = (weights_of(a, v, m), weights_of(b, v, m));
                (0..m).map(move |j| (x[j] - y[j]).abs())
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn coarser_levels_keep_the_fields_of_a_fine_mesh() {
        // Markers 51 edges apart (their median spacing) on a 121 × 121 grid, two of them 16
        // apart across a slit, one off the grid's checkerboard: solved exactly, and on one and
        // on two coarser levels.
        let n = 121;
        let mesh = grid(n);
        let topo = Topology::new(&mesh);
        let at = |x: u32, y: u32| y * n + x;
        let markers = [
            at(21, 20),
            at(100, 20),
            at(60, 52),
            at(60, 68),
            at(20, 100),
            at(100, 100),
        ];
        let cut: Vec<(u32, u32)> = (40..=80)
            .flat_map(|x| [(at(x, 60), at(x, 59)), (at(x, 60), at(x - 1, 59))])
            .collect();
        let solve = |edges: f64| {
            BiharmonicField::coarsened_above(&mesh, &topo, &markers, &cut, Reach::UNIFORM, edges)
                .unwrap()
        };
        let exact = solve(f64::INFINITY);
        assert_eq!((exact.levels, exact.anchored), (0, 0));
        for (edges, levels, bound) in [(35.0, 1, 0.06), (20.0, 2, 0.15)] {
            let coarse = solve(edges);
            assert_eq!(coarse.levels, levels);
            assert!(coarse.unknowns < exact.unknowns / 2, "{}", coarse.unknowns);
            // Nothing is held here, so every field set sums to 1 as the exact one does.
            for sum in raw_sums(&coarse) {
                assert!((sum - 1.0).abs() < 1e-5, "Σw = {sum}");
            }
            let worst = largest_difference(&exact, &coarse, mesh.vertex_count());
            eprintln!("{levels} coarser levels: largest weight difference {worst:.4}");
            // Measured 0.039 and 0.097, just below the slit, whose free edge each level
            // discretises a little differently (K M⁻¹ K's implicit boundary condition; Stein
            // et al. 2018; two levels leave 15 edges per spacing); with every marker on the
            // grid's checkerboard, one level was 0.0015.
            assert!(worst > 0.0 && worst < bound, "{levels} levels: {worst}");
            // Across the slit: the marker below it barely reaches the vertex above it.
            let (w_exact, w_coarse) = (
                weights_of(&exact, at(60, 61) as usize, 6)[2],
                weights_of(&coarse, at(60, 61) as usize, 6)[2],
            );
            assert!(w_coarse < w_exact + 0.02, "{w_coarse} vs {w_exact}");
        }
    }

    #[test]
    fn coarser_levels_hold_the_far_surface_at_zero() {
        // Nine markers 10 edges apart in the middle of a 121 × 121 grid: beyond 6 spacings the
        // grid is held, and a coarser level must hold it as the exact solve does.
        let n = 121;
        let mesh = grid(n);
        let topo = Topology::new(&mesh);
        let at = |x: u32, y: u32| y * n + x;
        let markers: Vec<u32> = (0..9)
            .map(|k| at(50 + 10 * (k % 3), 50 + 10 * (k / 3)))
            .collect();
        let solve = |edges: f64| {
            BiharmonicField::coarsened_above(&mesh, &topo, &markers, &[], Reach::UNIFORM, edges)
                .unwrap()
        };
        let (exact, coarse) = (solve(f64::INFINITY), solve(7.0));
        assert!(exact.anchored > 1000, "{}", exact.anchored);
        assert_eq!((exact.levels, coarse.levels), (0, 1));
        assert_eq!(coarse.anchored, exact.anchored);
        // The field sets fall from 1 at the markers to 0 at the held surface.
        let sums = |f: &BiharmonicField| raw_sums(f).into_iter().fold(2.0f64, f64::min);
        let worst = largest_difference(&exact, &coarse, mesh.vertex_count());
        eprintln!(
            "held: {} vertices; smallest field sum {:.3} exact, {:.3} coarser; largest weight \
             difference {worst:.4}",
            exact.anchored,
            sums(&exact),
            sums(&coarse)
        );
        assert!(worst > 0.0 && worst < 0.05, "{worst}");
    }
}
