//! Bounded least squares as a box-constrained quadratic programme: minimise ½ wᵀQw − cᵀw with
//! lo ≤ w ≤ hi, Q symmetric positive definite. Written here rather than through clarabel: the
//! problems are small (one per frame, ≤ a few hundred unknowns), each warm-started from the last
//! frame's answer, and the real-time path must not allocate; projected Gauss–Seidel (coordinate
//! descent) finds the active set in a few sweeps, and one exact solve on the free unknowns
//! (nalgebra's Cholesky) then finishes the optimum instead of crawling to it.

use nalgebra::{DMatrix, DVector};

/// Q of a family of problems, with its scratch: every problem of the family shares Q and differs
/// in c (and the start).
#[derive(Clone, Debug)]
pub struct BoxQp {
    n: usize,
    /// Q, row-major (symmetric, so also column-major).
    q: Vec<f64>,
    gradient: Vec<f64>,
    free: Vec<usize>,
}

/// How one solve went.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpStats {
    /// Coordinate-descent sweeps run.
    pub sweeps: usize,
    /// Largest violation of the optimality conditions at the answer, in units of c.
    pub kkt: f64,
}

/// Sweeps of coordinate descent between exact free-set solves.
const SWEEPS: usize = 8;
/// Rounds of (sweeps, free-set solve) at most.
const ROUNDS: usize = 12;

impl BoxQp {
    /// The family with matrix `q` (n × n, row-major); `q`'s diagonal must be positive.
    pub fn new(n: usize, q: Vec<f64>) -> BoxQp {
        debug_assert_eq!(q.len(), n * n);
        BoxQp {
            n,
            q,
            gradient: vec![0.0; n],
            free: Vec::with_capacity(n),
        }
    }

    /// Solves for c in [lo, hi] (per unknown), starting from and writing into `w` (clamped into
    /// the box first).
    pub fn solve(&mut self, c: &[f64], lo: &[f64], hi: &[f64], w: &mut [f64]) -> QpStats {
        let n = self.n;
        debug_assert!(c.len() == n && lo.len() == n && hi.len() == n && w.len() == n);
        for i in 0..n {
            w[i] = w[i].clamp(lo[i], hi[i]);
        }
        self.refresh_gradient(c, w);
        let scale = c.iter().fold(1e-300f64, |m, x| m.max(x.abs()));
        let mut sweeps = 0;
        for _ in 0..ROUNDS {
            for _ in 0..SWEEPS {
                sweeps += 1;
                if self.sweep(lo, hi, w) <= 1e-12 {
                    break;
                }
            }
            self.free_set_step(c, lo, hi, w);
            if self.kkt(lo, hi, w) <= 1e-9 * scale {
                break;
            }
        }
        QpStats {
            sweeps,
            kkt: self.kkt(lo, hi, w) / scale,
        }
    }

    /// g = Qw − c.
    fn refresh_gradient(&mut self, c: &[f64], w: &[f64]) {
        let n = self.n;
        for i in 0..n {
            let row = &self.q[i * n..(i + 1) * n];
            self.gradient[i] = row.iter().zip(w).map(|(a, b)| a * b).sum::<f64>() - c[i];
        }
    }

    /// One Gauss–Seidel sweep, each unknown moved to its optimum given the others and clamped;
    /// returns the largest move.
    fn sweep(&mut self, lo: &[f64], hi: &[f64], w: &mut [f64]) -> f64 {
        let n = self.n;
        let mut largest = 0.0f64;
        for i in 0..n {
            let qii = self.q[i * n + i];
            let next = (w[i] - self.gradient[i] / qii).clamp(lo[i], hi[i]);
            let step = next - w[i];
            if step != 0.0 {
                w[i] = next;
                let col = &self.q[i * n..(i + 1) * n];
                for (g, q) in self.gradient.iter_mut().zip(col) {
                    *g += step * q;
                }
                largest = largest.max(step.abs());
            }
        }
        largest
    }

    /// The exact optimum over the unknowns off their bounds (the others held), taken as far as
    /// the box allows along the way there.
    fn free_set_step(&mut self, c: &[f64], lo: &[f64], hi: &[f64], w: &mut [f64]) {
        let n = self.n;
        self.free.clear();
        self.free
            .extend((0..n).filter(|&i| w[i] > lo[i] && w[i] < hi[i]));
        let m = self.free.len();
        if m == 0 {
            return;
        }
        let f = &self.free;
        let a = DMatrix::from_fn(m, m, |r, s| self.q[f[r] * n + f[s]]);
        // Newton step on the free unknowns: Q_FF δ = −g_F.
        let b = DVector::from_fn(m, |r, _| -self.gradient[f[r]]);
        let Some(chol) = a.cholesky() else {
            return;
        };
        let delta = chol.solve(&b);
        // The longest step in [0, 1] that keeps every free unknown in its box.
        let mut t = 1.0f64;
        for (r, &i) in f.iter().enumerate() {
            let d = delta[r];
            if d > 0.0 {
                t = t.min((hi[i] - w[i]) / d);
            } else if d < 0.0 {
                t = t.min((lo[i] - w[i]) / d);
            }
        }
        for (r, &i) in f.iter().enumerate() {
            w[i] = (w[i] + t * delta[r]).clamp(lo[i], hi[i]);
        }
        self.refresh_gradient(c, w);
    }

    /// Largest violation of the optimality conditions: g = 0 inside the box, g ≥ 0 at a lower
    /// bound, g ≤ 0 at an upper bound.
    fn kkt(&self, lo: &[f64], hi: &[f64], w: &[f64]) -> f64 {
        (0..self.n)
            .map(|i| {
                let g = self.gradient[i];
                if w[i] <= lo[i] {
                    (-g).max(0.0)
                } else if w[i] >= hi[i] {
                    g.max(0.0)
                } else {
                    g.abs()
                }
            })
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random least-squares problem ‖Bw − y‖² + λ‖w‖² with correlated columns.
    fn problem(n: usize, rows: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = crate::clean::corrupt::Rng::new(seed);
        let base: Vec<f64> = (0..rows).map(|_| rng.gaussian()).collect();
        let b: Vec<f64> = (0..rows * n)
            .map(|i| 0.8 * base[i % rows] + rng.gaussian())
            .collect();
        let y: Vec<f64> = (0..rows).map(|_| 2.0 * rng.gaussian()).collect();
        let mut q = vec![0.0; n * n];
        let mut c = vec![0.0; n];
        for i in 0..n {
            for j in 0..n {
                q[i * n + j] = (0..rows).map(|r| b[i * rows + r] * b[j * rows + r]).sum();
            }
            q[i * n + i] += 1e-3;
            c[i] = (0..rows).map(|r| b[i * rows + r] * y[r]).sum();
        }
        (q, c)
    }

    #[test]
    fn the_answer_meets_the_optimality_conditions_from_any_start() {
        for seed in 0..20 {
            let n = 52;
            let (q, c) = problem(n, 123, seed);
            let mut qp = BoxQp::new(n, q);
            let (lo, hi) = (vec![0.0; n], vec![1.0; n]);
            for start in [0.0, 0.5, 1.0] {
                let mut w = vec![start; n];
                let stats = qp.solve(&c, &lo, &hi, &mut w);
                assert!(stats.kkt < 1e-8, "seed {seed} start {start}: {stats:?}");
                assert!(w.iter().all(|x| (0.0..=1.0).contains(x)));
            }
        }
    }

    #[test]
    fn an_unconstrained_optimum_inside_the_box_is_found_exactly() {
        // Q = diag(2, 4), c = (1, 1): w = (0.5, 0.25).
        let mut qp = BoxQp::new(2, vec![2.0, 0.0, 0.0, 4.0]);
        let mut w = vec![0.0; 2];
        qp.solve(&[1.0, 1.0], &[0.0; 2], &[1.0; 2], &mut w);
        assert!(
            (w[0] - 0.5).abs() < 1e-12 && (w[1] - 0.25).abs() < 1e-12,
            "{w:?}"
        );
        // c pushing past the box lands on its bounds.
        qp.solve(&[-1.0, 9.0], &[0.0; 2], &[1.0; 2], &mut w);
        assert_eq!(w, vec![0.0, 1.0]);
    }
}
