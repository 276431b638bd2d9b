//! The biharmonic system's linear algebra: one sparse Cholesky factorisation (faer) of the free
//! block and the solve of every marker's right-hand side with it.

use crate::error::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, SymmetricOrdering};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Conj, Mat, Par, Side};
use rayon::prelude::*;

/// Cholesky of the free block (lower triangle, faer's minimum-degree ordering) and the solve
/// of every marker's right-hand side in place, blocks of them in parallel.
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
    let out_of_memory = |what: &str| {
        Error::invalid(
            "bind",
            format!("the biharmonic system's {what} does not fit in memory"),
        )
    };
    let symbolic = factorize_symbolic_cholesky(
        q.symbolic(),
        Side::Lower,
        SymmetricOrdering::Amd,
        Default::default(),
    )
    .map_err(|e| {
        Error::invalid(
            "bind",
            format!("the biharmonic system cannot be ordered ({e:?})"),
        )
    })?;
    // Sequential on two threads or fewer: there faer's parallel numeric factorisation took
    // 3.5–4.0 s where the sequential one took 2.5–2.7 s at 1.07 M vertices (README); the solves
    // below use every thread instead. More threads keep faer's own parallelism (not measured).
    let par = if rayon::current_num_threads() > 2 {
        Par::rayon(0)
    } else {
        Par::Seq
    };
    let mut factor = Vec::new();
    factor
        .try_reserve_exact(symbolic.len_val())
        .map_err(|_| out_of_memory("factor"))?;
    factor.resize(symbolic.len_val(), 0.0);
    let mut scratch =
        MemBuffer::try_new(symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()))
            .map_err(|_| out_of_memory("workspace"))?;
    // A part of the surface with neither a marker nor an anchor has no unique field.
    let llt = symbolic
        .factorize_numeric_llt::<f64>(
            &mut factor,
            q.as_ref(),
            Side::Lower,
            Default::default(),
            par,
            MemStack::new(&mut scratch),
            Default::default(),
        )
        .map_err(|e| {
            Error::invalid(
                "bind",
                format!(
                    "the biharmonic system cannot be factorised ({e:?}): a part of the mesh \
                 has no marker"
                ),
            )
        })?;
    // One block of right-hand sides per thread, each solved sequentially: faer's solve of all
    // 41 at once runs 3.6 times slower than two halves side by side at 1 M vertices (README).
    let per_thread = b.ncols().div_ceil(rayon::current_num_threads()).max(1);
    let mut blocks = Vec::new();
    let mut rest = b.as_mut();
    while rest.ncols() > 0 {
        let take = per_thread.min(rest.ncols());
        let (block, tail) = rest.split_at_col_mut(take);
        blocks.push(block);
        rest = tail;
    }
    blocks.into_par_iter().try_for_each(|block| {
        let mut scratch =
            MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(block.ncols(), Par::Seq))
                .map_err(|_| out_of_memory("solve workspace"))?;
        llt.solve_in_place_with_conj(Conj::No, block, Par::Seq, MemStack::new(&mut scratch));
        Ok(())
    })
}
