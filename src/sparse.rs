//! faer's sparse Cholesky as the stages use it (the biharmonic binding's one factorisation, the
//! registration's one per ICP round): a single symbolic analysis with faer's minimum-degree
//! ordering, numeric factorisations into a factor buffer kept between them, one parallelism
//! policy, and a solve for right-hand sides that are mostly zero.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::matmul::matmul;
use faer::linalg::temp_mat_zeroed;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::mat::AsMatMut;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, supernodal::SupernodalLltRef, LltRef, SymbolicCholesky,
    SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Accum, Conj, Par, Side};
use rayon::iter::ParallelExtend;

/// Why a factorisation could not be made; the stage says what it was factorising.
#[derive(Debug)]
pub enum CholeskyError {
    /// The factor or its workspace (named) does not fit in memory.
    OutOfMemory(&'static str),
    /// The symbolic analysis (ordering) failed.
    Ordering(String),
    /// The matrix is not positive definite.
    Numeric(String),
}

impl CholeskyError {
    /// What failed, for `what` (the system the stage was factorising).
    pub fn describe(&self, what: &str) -> String {
        match self {
            CholeskyError::OutOfMemory(part) => format!("{what}'s {part} does not fit in memory"),
            CholeskyError::Ordering(e) => format!("{what} cannot be ordered ({e})"),
            CholeskyError::Numeric(e) => format!("{what} cannot be factorised ({e})"),
        }
    }
}

/// Parallelism of a numeric factorisation: sequential on two threads or fewer. There faer's
/// parallel factorisation took 3.5–4.0 s where the sequential one took 2.5–2.7 s (the
/// biharmonic system at 1.07 M vertices), and a registration onto the embedded head's `alien`
/// reshaping 6.2 s against 4.1 s, half of it spent by its threads waiting on each other
/// (README). More threads keep faer's own parallelism (not measured).
fn factor_par() -> Par {
    if rayon::current_num_threads() > 2 {
        Par::rayon(0)
    } else {
        Par::Seq
    }
}

/// A sparse matrix's Cholesky factorisation, analysed once for its pattern and refactorised
/// as often as its values change.
pub struct Cholesky {
    symbolic: SymbolicCholesky<usize>,
    factor: Vec<f64>,
    workspace: MemBuffer,
    par: Par,
}

impl Cholesky {
    /// Analyses `pattern` (the lower triangle of a symmetric matrix).
    pub fn analyse(pattern: SymbolicSparseColMatRef<'_, usize>) -> Result<Cholesky, CholeskyError> {
        let symbolic = factorize_symbolic_cholesky(
            pattern,
            Side::Lower,
            SymmetricOrdering::Amd,
            Default::default(),
        )
        .map_err(|e| CholeskyError::Ordering(format!("{e:?}")))?;
        let par = factor_par();
        let mut factor = Vec::new();
        factor
            .try_reserve_exact(symbolic.len_val())
            .map_err(|_| CholeskyError::OutOfMemory("factor"))?;
        // Zeroed on every thread: first touching the pages is most of it (0.15–0.23 s for the
        // binding's 100 M values at 1.07 M vertices against 0.31–0.40 s on one thread).
        factor.par_extend(rayon::iter::repeat_n(0.0f64, symbolic.len_val()));
        let workspace = MemBuffer::try_new(
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()),
        )
        .map_err(|_| CholeskyError::OutOfMemory("workspace"))?;
        Ok(Cholesky {
            symbolic,
            factor,
            workspace,
            par,
        })
    }

    /// Workspace for solving `columns` right-hand sides at once with `solve_in_place`.
    pub fn solve_workspace(&self, columns: usize) -> Result<MemBuffer, CholeskyError> {
        MemBuffer::try_new(
            self.symbolic
                .solve_in_place_scratch::<f64>(columns, Par::Seq),
        )
        .map_err(|_| CholeskyError::OutOfMemory("solve workspace"))
    }

    /// Factorises `lower` (values on the analysed pattern); the factor is valid until the next
    /// call.
    pub fn factorize(
        &mut self,
        lower: SparseColMatRef<'_, usize, f64>,
    ) -> Result<LltRef<'_, usize, f64>, CholeskyError> {
        self.symbolic
            .factorize_numeric_llt::<f64>(
                &mut self.factor,
                lower,
                Side::Lower,
                Default::default(),
                self.par,
                MemStack::new(&mut self.workspace),
                Default::default(),
            )
            .map_err(|e| CholeskyError::Numeric(format!("{e:?}")))
    }
}

impl Cholesky {
    /// Solves `A · x = rhs` in place, sequentially, with the factor of the last `factorize`, for
    /// right-hand sides that are mostly zero (the biharmonic system's, nonzero only around the
    /// markers): the forward pass skips every supernode whose rows are still zero in every
    /// column, as a sparse triangular solve does (Gilbert & Peierls 1988), since a zero block
    /// solves to zero and updates nothing. The backward pass is faer's. faer has no such solve,
    /// hence this loop over its supernodes; without supernodes (small systems) faer's own solve
    /// runs. `workspace` is from `solve_workspace` for at least `rhs`'s columns.
    pub fn solve_sparse_in_place(&self, mut rhs: faer::MatMut<'_, f64>, workspace: &mut MemBuffer) {
        let SymbolicCholeskyRaw::Supernodal(symbolic) = self.symbolic.raw() else {
            let llt = LltRef::new(&self.symbolic, &self.factor);
            return solve_in_place(llt, rhs, workspace);
        };
        let (n, k) = (rhs.nrows(), rhs.ncols());
        let stack = MemStack::new(workspace);
        // The permuted right-hand side, as faer's own solve makes it.
        let (mut x, stack) = temp_mat_zeroed::<f64, _, _>(n, k, stack);
        let mut x = x.as_mat_mut();
        let perm = self.symbolic.perm().map(|p| p.arrays());
        for j in 0..k {
            for i in 0..n {
                x[(i, j)] = rhs[(perm.map_or(i, |(fwd, _)| fwd[i]), j)];
            }
        }
        let l = SupernodalLltRef::new(symbolic, &self.factor);
        for s in 0..symbolic.n_supernodes() {
            let node = l.supernode(s);
            let (start, size) = (node.start(), node.val().ncols());
            let top = x.rb().subrows(start, size);
            if (0..k).all(|j| top.col(j).iter().all(|&v| v == 0.0)) {
                continue;
            }
            let (l_top, l_bottom) = node.val().split_at_row(size);
            solve_lower_triangular_in_place(l_top, x.rb_mut().subrows_mut(start, size), Par::Seq);
            let pattern = node.pattern();
            let (mut update, _) = temp_mat_zeroed::<f64, _, _>(pattern.len(), k, stack);
            let mut update = update.as_mat_mut();
            matmul(
                update.rb_mut(),
                Accum::Replace,
                l_bottom,
                x.rb().subrows(start, size),
                1.0,
                Par::Seq,
            );
            for j in 0..k {
                for (r, &i) in pattern.iter().enumerate() {
                    x[(i, j)] -= update[(r, j)];
                }
            }
        }
        l.l_transpose_solve_with_conj(Conj::No, x.rb_mut(), Par::Seq, stack);
        for j in 0..k {
            for i in 0..n {
                rhs[(i, j)] = x[(perm.map_or(i, |(_, inv)| inv[i]), j)];
            }
        }
    }
}

/// Solves `llt · x = rhs` in place, sequentially, in `workspace` (from
/// `Cholesky::solve_workspace` for at least `rhs`'s columns).
pub fn solve_in_place(
    llt: LltRef<'_, usize, f64>,
    rhs: faer::MatMut<'_, f64>,
    workspace: &mut MemBuffer,
) {
    llt.solve_in_place_with_conj(faer::Conj::No, rhs, Par::Seq, MemStack::new(workspace));
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::sparse::{SparseColMat, SymbolicSparseColMat};
    use faer::Mat;

    /// The lower triangle of the n × n tridiagonal matrix with `diag` on its diagonal and −1
    /// beside it.
    fn tridiagonal(n: usize, diag: f64) -> SparseColMat<usize, f64> {
        let (mut col_ptr, mut rows, mut vals) = (vec![0], Vec::new(), Vec::new());
        for j in 0..n {
            rows.push(j);
            vals.push(diag);
            if j + 1 < n {
                rows.push(j + 1);
                vals.push(-1.0);
            }
            col_ptr.push(rows.len());
        }
        SparseColMat::new(
            SymbolicSparseColMat::new_checked(n, n, col_ptr, None, rows),
            vals,
        )
    }

    /// The lower triangle of a w × w grid's 25-point stencil (the two rings a bi-Laplacian
    /// couples), 24.5 on the diagonal and −1 to each neighbour (positive definite): dense
    /// enough for faer's supernodal factor.
    fn grid(w: usize) -> SparseColMat<usize, f64> {
        let (mut col_ptr, mut rows, mut vals) = (vec![0], Vec::new(), Vec::new());
        for j in 0..w * w {
            let (x, y) = (j % w, j / w);
            rows.push(j);
            vals.push(24.5);
            let later = (-2i64..=2)
                .flat_map(|dy| (-2i64..=2).map(move |dx| (dx, dy)))
                .filter(|&(dx, dy)| dy > 0 || (dy == 0 && dx > 0));
            for (dx, dy) in later {
                let (u, v) = (x as i64 + dx, y as i64 + dy);
                if (0..w as i64).contains(&u) && (0..w as i64).contains(&v) {
                    rows.push(v as usize * w + u as usize);
                    vals.push(-1.0);
                }
            }
            let start = col_ptr[j];
            let mut column: Vec<(usize, f64)> = rows[start..]
                .iter()
                .copied()
                .zip(vals[start..].iter().copied())
                .collect();
            column.sort_by_key(|e| e.0);
            for (k, (r, v)) in column.into_iter().enumerate() {
                rows[start + k] = r;
                vals[start + k] = v;
            }
            col_ptr.push(rows.len());
        }
        let n = w * w;
        SparseColMat::new(
            SymbolicSparseColMat::new_checked(n, n, col_ptr, None, rows),
            vals,
        )
    }

    #[test]
    fn the_sparse_solve_equals_the_dense_one_on_supernodes() {
        let a = grid(80);
        let n = a.nrows();
        let mut cholesky = Cholesky::analyse(a.symbolic()).unwrap();
        assert!(
            matches!(cholesky.symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_)),
            "the test needs a supernodal factor ({} values, n {n})",
            cholesky.symbolic.len_val()
        );
        let mut workspace = cholesky.solve_workspace(3).unwrap();
        // Three right-hand sides, each nonzero at a few rows only, one of them all zero.
        let b = Mat::<f64>::from_fn(n, 3, |i, c| match (c, i) {
            (0, 17) | (0, 18) => 1.0,
            (1, 1200) => -2.0,
            (1, 41) => 0.5,
            _ => 0.0,
        });
        let (mut dense, mut sparse) = (b.clone(), b.clone());
        let llt = cholesky.factorize(a.as_ref()).unwrap();
        solve_in_place(llt, dense.as_mut(), &mut workspace);
        cholesky.solve_sparse_in_place(sparse.as_mut(), &mut workspace);
        let worst = (0..n)
            .flat_map(|i| (0..3).map(move |c| (i, c)))
            .map(|(i, c)| (dense[(i, c)] - sparse[(i, c)]).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-14, "worst {worst:e}");
        assert!(dense[(0, 0)] != 0.0 && dense.col(2).iter().all(|&v| v == 0.0));
    }

    #[test]
    fn one_analysis_serves_refactorisations_and_a_matrix_that_is_not_positive_definite_is_refused()
    {
        let n = 50;
        let mut cholesky = Cholesky::analyse(tridiagonal(n, 3.0).symbolic()).unwrap();
        let mut workspace = cholesky.solve_workspace(2).unwrap();
        for diag in [3.0, 2.5] {
            let a = tridiagonal(n, diag);
            // b = A x for a known x (two columns), through the full symmetric product.
            let x = Mat::<f64>::from_fn(n, 2, |i, c| (i as f64 * 0.37 + c as f64).sin());
            let mut b = Mat::<f64>::from_fn(n, 2, |i, c| {
                let at = |k: usize| x[(k, c)];
                diag * at(i)
                    - if i > 0 { at(i - 1) } else { 0.0 }
                    - if i + 1 < n { at(i + 1) } else { 0.0 }
            });
            let llt = cholesky.factorize(a.as_ref()).unwrap();
            solve_in_place(llt, b.as_mut(), &mut workspace);
            let worst = (0..n)
                .flat_map(|i| (0..2).map(move |c| (i, c)))
                .map(|(i, c)| (b[(i, c)] - x[(i, c)]).abs())
                .fold(0.0, f64::max);
            assert!(worst < 1e-12, "diagonal {diag}: worst {worst:e}");
        }
        // A diagonal of 1 with −1 beside it is indefinite for n = 50.
        let refused = cholesky.factorize(tridiagonal(n, 1.0).as_ref());
        assert!(matches!(refused, Err(CholeskyError::Numeric(_))));
    }
}
