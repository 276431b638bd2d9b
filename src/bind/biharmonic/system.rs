//! The biharmonic system of one level: Q y = −Q x_markers over the free vertices, Q = K M⁻¹ K
//! (Jacobson et al. 2011, eq. 2, with lumped areas), the markers' vertices fixed at 1 in their
//! own field and 0 in the others, the held surface at 0.

use super::level::Role;
use super::Graph;
use faer::Mat;
use rayon::prelude::*;

/// A sparse column: (row, value) pairs.
type SparseColumn = Vec<(u32, f64)>;

/// The lower triangle of the system (compressed columns over the free vertices, numbered in
/// order) and its right-hand sides, one column per marker.
pub(super) struct System {
    pub col_ptr: Vec<usize>,
    pub rows: Vec<usize>,
    pub vals: Vec<f64>,
    pub rhs: Mat<f64>,
    /// Each vertex's unknown (its row and column); `u32::MAX` for a vertex not free.
    pub unknown: Vec<u32>,
}

/// Each vertex's unknown: the free vertices numbered densely in order (faer orders the
/// factorisation by minimum degree); `u32::MAX` for the rest.
fn unknowns(role: &[Role]) -> (Vec<u32>, usize) {
    let mut next = 0u32;
    let unknown = role
        .iter()
        .map(|r| {
            if *r == Role::Free {
                next += 1;
                next - 1
            } else {
                u32::MAX
            }
        })
        .collect();
    (unknown, next as usize)
}

/// Assembles Q's free block column by column (lower triangle) and the free rows of
/// −Q·(the markers' columns) as right-hand sides, in parallel.
pub(super) fn assemble(g: &Graph, role: &[Role], markers: usize) -> System {
    let n = g.len();
    let (unknown, nf) = unknowns(role);
    let free: Vec<usize> = (0..n).filter(|&i| role[i] == Role::Free).collect();
    let columns: Vec<(SparseColumn, SparseColumn)> = free
        .par_iter()
        .map_init(
            || (vec![0.0f64; n], Vec::<u32>::new(), Vec::new(), Vec::new()),
            |(acc, touched, kj, kk), &j| {
                g.k_row(j, kj);
                for &(k, a) in kj.iter() {
                    let scale = a / g.mass[k as usize];
                    g.k_row(k as usize, kk);
                    for &(i, b) in kk.iter() {
                        if acc[i as usize] == 0.0 {
                            touched.push(i);
                        }
                        acc[i as usize] += scale * b;
                        if acc[i as usize] == 0.0 {
                            acc[i as usize] = f64::MIN_POSITIVE; // keep it listed
                        }
                    }
                }
                let (mut lower, mut rhs) = (Vec::new(), Vec::new());
                for &i in touched.iter() {
                    let v = std::mem::take(&mut acc[i as usize]);
                    match role[i as usize] {
                        Role::Handle(h) => rhs.push((h, -v)),
                        Role::Anchor => {}
                        Role::Free if unknown[i as usize] >= unknown[j] => {
                            lower.push((unknown[i as usize], v))
                        }
                        Role::Free => {}
                    }
                }
                touched.clear();
                lower.sort_unstable_by_key(|e| e.0);
                (lower, rhs)
            },
        )
        .collect();
    let mut col_ptr = Vec::with_capacity(nf + 1);
    col_ptr.push(0usize);
    let (mut rows, mut vals) = (Vec::new(), Vec::new());
    let mut rhs = Mat::<f64>::zeros(nf, markers);
    for (j, (lower, column_rhs)) in columns.into_iter().enumerate() {
        for (i, v) in lower {
            rows.push(i as usize);
            vals.push(v);
        }
        col_ptr.push(rows.len());
        for (h, v) in column_rhs {
            rhs[(j, h as usize)] = v;
        }
    }
    System {
        col_ptr,
        rows,
        vals,
        rhs,
        unknown,
    }
}
