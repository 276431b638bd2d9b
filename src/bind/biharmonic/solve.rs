//! The biharmonic system's linear algebra: one sparse Cholesky factorisation (faer) of the free
//! block and the solve of every marker's right-hand side with it.

use crate::error::{Error, Result};
use crate::sparse::{Cholesky, CholeskyError};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::Mat;
use rayon::prelude::*;

/// Cholesky of the free block (lower triangle, faer's minimum-degree ordering) and the solve
/// of every marker's right-hand side in place, blocks of them in parallel. The right-hand
/// sides are nonzero only within two rings of their markers, so the forward pass skips what
/// they never reach (0.34–0.43 s for the 41 solves at 1.07 M vertices against 0.51–0.61).
pub(super) fn solve(
    nf: usize,
    col_ptr: Vec<usize>,
    rows: Vec<usize>,
    vals: Vec<f64>,
    b: &mut Mat<f64>,
) -> Result<()> {
    let q = SparseColMat::new(
        SymbolicSparseColMat::new_checked(nf, nf, col_ptr, None, rows),
        vals,
    );
    let refused = |e: CholeskyError| {
        let hint = match e {
            // A part of the surface with neither a marker nor an anchor has no unique field.
            CholeskyError::Numeric(_) => ": a part of the mesh has no marker",
            _ => "",
        };
        Error::invalid("bind", e.describe("the biharmonic system") + hint)
    };
    let mut cholesky = Cholesky::analyse(q.symbolic()).map_err(refused)?;
    // One block of right-hand sides per thread, each solved sequentially: faer's solve of all
    // 41 at once runs 3.6 times slower than two halves side by side at 1 M vertices (README).
    let per_thread = b.ncols().div_ceil(rayon::current_num_threads()).max(1);
    let workspaces: Vec<_> = (0..b.ncols().div_ceil(per_thread))
        .map(|_| cholesky.solve_workspace(per_thread))
        .collect::<std::result::Result<_, _>>()
        .map_err(refused)?;
    cholesky.factorize(q.as_ref()).map_err(refused)?;
    let mut blocks = Vec::new();
    let mut rest = b.as_mut();
    while rest.ncols() > 0 {
        let take = per_thread.min(rest.ncols());
        let (block, tail) = rest.split_at_col_mut(take);
        blocks.push(block);
        rest = tail;
    }
    blocks
        .into_par_iter()
        .zip(workspaces)
        .for_each(|(block, mut workspace)| cholesky.solve_sparse_in_place(block, &mut workspace));
    Ok(())
}
