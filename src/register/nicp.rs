//! Optimal-step non-rigid ICP (Amberg, Romdhani & Vetter 2007, "Optimal Step Nonrigid ICP
//! Algorithms for Surface Registration"): every template vertex gets its own affine map X_i
//! (4 × 3), and for a decreasing stiffness α each step solves exactly
//!
//!   min ‖W (D X − U)‖² + α² ‖(M ⊗ G) X‖² + β² ‖D_L X − U_L‖²
//!
//! (eq. 12 of the paper: data term to the closest target points U with weights W, stiffness over
//! the template's edges M with G = diag(1, 1, 1, γ), landmark term), then finds new closest
//! points, until the fit stops moving. The normal equations share one sparsity pattern for the
//! whole schedule, so faer's symbolic Cholesky is computed once.

use super::surface::Surface;
use crate::error::{Error, Result};
use crate::sparse::{solve_in_place, Cholesky, CholeskyError};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::Mat;
use glam::DVec3;
use rayon::prelude::*;

/// The knobs of the fit, in units of the landmarks' RMS radius about their centroid.
#[derive(Clone, Debug)]
pub struct NicpOptions {
    /// Stiffness α per step, stiff (nearly one affine map) to supple.
    pub stiffness: Vec<f64>,
    /// Landmark weight β relative to one vertex's data term.
    pub landmark_weight: f64,
    /// Weight γ of the translation column against the linear part.
    pub gamma: f64,
    /// Most ICP rounds per stiffness.
    pub rounds: usize,
    /// A round that moves the template less than this (RMS) ends the step.
    pub converged: f64,
    /// Correspondences farther than this are dropped.
    pub max_distance: f64,
    /// Correspondences whose normals differ by more than this many degrees are dropped.
    pub max_normal_angle_deg: f64,
}

impl Default for NicpOptions {
    fn default() -> NicpOptions {
        NicpOptions {
            stiffness: vec![50.0, 20.0, 10.0, 5.0, 2.0, 1.0],
            landmark_weight: 10.0,
            gamma: 1.0,
            rounds: 8,
            converged: 1e-3,
            max_distance: 0.5,
            max_normal_angle_deg: 60.0,
        }
    }
}

/// The template graph the fit runs on: compact vertices, their rest positions (after the
/// landmark similarity, normalised), edges and triangles.
pub struct TemplateGraph {
    /// Rest position of each compact vertex, normalised.
    pub rest: Vec<DVec3>,
    /// Edges between compact vertices, each once; the stiffness term runs over them.
    pub edges: Vec<(u32, u32)>,
    /// Triangles over compact vertices, for the normals.
    pub triangles: Vec<[u32; 3]>,
}

/// Where the fit ended.
pub struct Fit {
    /// Fitted position of each compact template vertex, normalised like `TemplateGraph::rest`.
    pub positions: Vec<DVec3>,
    /// Unit area-weighted normals at the fitted positions (zero for a vertex in no triangle).
    pub normals: Vec<DVec3>,
    /// ICP rounds run over the whole schedule.
    pub rounds: usize,
    /// Share of template vertices with a kept correspondence in the last round.
    pub matched: f64,
}

/// Per-vertex area-weighted normals of `positions` over `triangles`.
pub fn vertex_normals(positions: &[DVec3], triangles: &[[u32; 3]]) -> Vec<DVec3> {
    let mut acc = vec![DVec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let n = (b - a).cross(c - a);
        for &i in t {
            acc[i as usize] += n;
        }
    }
    acc.into_iter().map(|n| n.normalize_or_zero()).collect()
}

/// Lower-triangle pattern of the 4n × 4n normal matrix: each vertex's 4 × 4 block and each
/// edge's block, columns sorted by row. Returns (column pointers, rows, where each vertex's and
/// edge's blocks start in the values).
struct Pattern {
    col_ptr: Vec<usize>,
    rows: Vec<usize>,
    /// Value index of entry (4i+r, 4i+c), r ≥ c, for vertex i: `diag[i] + offset`.
    diag: Vec<Vec<usize>>,
    /// Value index of the block (row vertex j > column vertex i) per edge, 16 entries (r, c).
    edge: Vec<[usize; 16]>,
}

fn pattern(n: usize, edges: &[(u32, u32)]) -> Pattern {
    // Neighbours above each vertex, sorted.
    let mut above: Vec<Vec<(u32, usize)>> = vec![Vec::new(); n];
    for (e, &(a, b)) in edges.iter().enumerate() {
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        above[lo as usize].push((hi, e));
    }
    let mut col_ptr = vec![0usize];
    let mut rows = Vec::new();
    let mut diag = vec![Vec::new(); n];
    let mut edge = vec![[0usize; 16]; edges.len()];
    for (i, up) in above.iter_mut().enumerate() {
        up.sort_unstable();
        for c in 0..4 {
            for r in c..4 {
                diag[i].push(rows.len());
                rows.push(4 * i + r);
            }
            for &(j, e) in up.iter() {
                for r in 0..4 {
                    edge[e][r * 4 + c] = rows.len();
                    rows.push(4 * j as usize + r);
                }
            }
            col_ptr.push(rows.len());
        }
    }
    Pattern {
        col_ptr,
        rows,
        diag,
        edge,
    }
}

/// Index into a vertex's lower 4 × 4 block (column-major over r ≥ c).
fn diag_index(r: usize, c: usize) -> usize {
    let (r, c) = if r >= c { (r, c) } else { (c, r) };
    // Column c starts after columns 0..c, which hold 4, 3, 2 entries.
    [0, 4, 7, 9][c] + (r - c)
}

/// Runs the schedule on `graph` towards `target`. `landmarks` pairs compact template vertices
/// with target points (both normalised). `to_target` maps a normalised point into the target's
/// space for the closest-point query, `from_target` back.
pub fn fit(
    graph: &TemplateGraph,
    target: &Surface,
    to_target: impl Fn(DVec3) -> DVec3 + Sync,
    from_target: impl Fn(DVec3) -> DVec3 + Sync,
    landmarks: &[(u32, DVec3)],
    opts: &NicpOptions,
) -> Result<Fit> {
    let n = graph.rest.len();
    let pat = pattern(n, &graph.edges);
    let symbolic = SymbolicSparseColMat::new_checked(
        4 * n,
        4 * n,
        pat.col_ptr.clone(),
        None,
        pat.rows.clone(),
    );
    let refused = |e: CholeskyError| Error::invalid("register", e.describe("the fit"));
    let mut cholesky = Cholesky::analyse(symbolic.as_ref()).map_err(refused)?;
    let mut workspace = cholesky.solve_workspace(3).map_err(refused)?;
    let v4 = |i: usize| {
        let p = graph.rest[i];
        [p.x, p.y, p.z, 1.0]
    };
    // X starts as the identity map on every vertex.
    let mut x = Mat::<f64>::zeros(4 * n, 3);
    for i in 0..n {
        for a in 0..3 {
            x[(4 * i + a, a)] = 1.0;
        }
    }
    let apply = |x: &Mat<f64>, i: usize| {
        let v = v4(i);
        DVec3::from_array(std::array::from_fn(|c| {
            (0..4).map(|a| v[a] * x[(4 * i + a, c)]).sum()
        }))
    };
    let mut positions: Vec<DVec3> = (0..n).map(|i| apply(&x, i)).collect();
    let cos_limit = opts.max_normal_angle_deg.to_radians().cos();
    let g2 = [1.0, 1.0, 1.0, opts.gamma * opts.gamma];
    let regulariser = 1e-8;
    let (mut rounds, mut matched) = (0usize, 0.0);
    for &alpha in &opts.stiffness {
        for _ in 0..opts.rounds {
            rounds += 1;
            let normals = vertex_normals(&positions, &graph.triangles);
            let mut vals = vec![0.0f64; pat.rows.len()];
            let mut rhs = Mat::<f64>::zeros(4 * n, 3);
            let mut kept = 0usize;
            let add_point = |vals: &mut [f64], rhs: &mut Mat<f64>, i: usize, w2: f64, u: DVec3| {
                let v = v4(i);
                for c in 0..4 {
                    for r in c..4 {
                        vals[pat.diag[i][diag_index(r, c)]] += w2 * v[r] * v[c];
                    }
                    for k in 0..3 {
                        rhs[(4 * i + c, k)] += w2 * v[c] * u[k];
                    }
                }
            };
            // The closest points in parallel (the queries are most of a round's own work),
            // then added in vertex order.
            let data: Vec<Option<DVec3>> = (0..n)
                .into_par_iter()
                .map(|i| {
                    let hit = target.closest(to_target(positions[i]))?;
                    let u = from_target(hit.point);
                    let far = u.distance(positions[i]) > opts.max_distance;
                    let turned = normals[i].dot(hit.normal) < cos_limit;
                    (!(hit.on_boundary || far || turned)).then_some(u)
                })
                .collect();
            for (i, u) in data.into_iter().enumerate() {
                if let Some(u) = u {
                    kept += 1;
                    add_point(&mut vals, &mut rhs, i, 1.0, u);
                }
            }
            matched = kept as f64 / n.max(1) as f64;
            let beta2 = opts.landmark_weight * opts.landmark_weight;
            for &(i, u) in landmarks {
                add_point(&mut vals, &mut rhs, i as usize, beta2, u);
            }
            let a2 = alpha * alpha;
            for (e, &(a, b)) in graph.edges.iter().enumerate() {
                for r in 0..4 {
                    let s = a2 * g2[r];
                    vals[pat.diag[a as usize][diag_index(r, r)]] += s;
                    vals[pat.diag[b as usize][diag_index(r, r)]] += s;
                    vals[pat.edge[e][r * 4 + r]] -= s;
                }
            }
            // A small pull to the last solution keeps parts with no data or landmark unique.
            for i in 0..n {
                for r in 0..4 {
                    vals[pat.diag[i][diag_index(r, r)]] += regulariser;
                    for k in 0..3 {
                        rhs[(4 * i + r, k)] += regulariser * x[(4 * i + r, k)];
                    }
                }
            }
            let matrix = SparseColMat::new(symbolic.clone(), vals);
            let llt = cholesky.factorize(matrix.as_ref()).map_err(refused)?;
            solve_in_place(llt, rhs.as_mut(), &mut workspace);
            x = rhs;
            let next: Vec<DVec3> = (0..n).map(|i| apply(&x, i)).collect();
            let change = (next
                .iter()
                .zip(&positions)
                .map(|(a, b)| a.distance_squared(*b))
                .sum::<f64>()
                / n.max(1) as f64)
                .sqrt();
            positions = next;
            if change < opts.converged {
                break;
            }
        }
    }
    let normals = vertex_normals(&positions, &graph.triangles);
    Ok(Fit {
        positions,
        normals,
        rounds,
        matched,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_block_index_covers_the_lower_triangle_once() {
        let mut seen: Vec<usize> = (0..4)
            .flat_map(|c| (c..4).map(move |r| diag_index(r, c)))
            .collect();
        seen.sort_unstable();
        assert_eq!(seen, (0..10).collect::<Vec<_>>());
        assert_eq!(diag_index(1, 3), diag_index(3, 1));
    }
}
