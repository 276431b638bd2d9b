//! Pattern fill of a long gap (beyond the thesis' rigid fill, §7.3.1): over seconds, a marker
//! moves with the expression, not only with its neighbours' rigid motion. How it moves is
//! learnt from the rest of the take: in the neighbours' rigid frame, the marker's position as a
//! linear (ridge) function of the neighbours' own deformation, fitted on every frame where all
//! of them are measured (the intercorrelation idea of Gløersen & Federolf 2016, local and
//! linear).

use glam::DVec3;
use nalgebra::{DMatrix, DVector};

use super::gaps::FillOptions;
use super::neighbours::{neighbours, rigid_ok, Scratch};
use super::rigid::{kabsch, RigidTransform};
use crate::mocap::Take;

/// Frames a model is fitted on, at most (evenly spread over the take).
const MAX_TRAINING_FRAMES: usize = 400;
/// Ridge strength relative to the mean feature variance: the neighbours' deformations are
/// correlated with one another and partly noise; at 1 the fit generalises across seeds best
/// (0.01 and 0.1 chased the training frames: up to 2.6 mm against 1.9 mm on long gaps).
const RIDGE: f64 = 1.0;
/// The ring a pattern fill learns from, as a multiple of the fill's radius and neighbour count
/// (1.6: gaps past 1 s at 0.7–1.5 mm RMS over nine corruptions, against 1.3–3.5 mm from the
/// rigid neighbours alone; 3 pulled in markers that move otherwise).
const PATTERN_WIDENING: f64 = 1.6;

/// The marker `m`'s positions over `first..=last`, learnt from neighbours `near` (good in every
/// gap frame) and blended onto its samples at `prev` / `next`; None where too few frames show
/// the marker and all its neighbours together to learn from.
pub(super) fn pattern_fill(
    take: &Take,
    good: &dyn Fn(usize, usize) -> bool,
    m: usize,
    near: &[usize],
    ends: (Option<usize>, Option<usize>),
    (first, last): (usize, usize),
) -> Option<Vec<DVec3>> {
    let anchor = ends.0.or(ends.1)?;
    let at = |f: usize, n: usize| DVec3::from(take.position(f, n));
    let rest: Vec<DVec3> = near.iter().map(|&n| at(anchor, n)).collect();
    // The neighbours' rigid motion from the anchor frame, and their deformation beyond it.
    let local = |f: usize| -> Option<(RigidTransform, Vec<f64>)> {
        let now: Vec<DVec3> = near.iter().map(|&n| at(f, n)).collect();
        let t = kabsch(&rest, &now)?;
        let back = t.inverse();
        let x = now
            .iter()
            .zip(&rest)
            .flat_map(|(p, r)| (back.apply(*p) - *r).to_array())
            .collect();
        Some((t, x))
    };
    let usable: Vec<usize> = (0..take.frames())
        .filter(|&f| (f < first || f > last) && good(f, m) && near.iter().all(|&n| good(f, n)))
        .collect();
    let d = 3 * near.len();
    if usable.len() < 3 * d + 10 {
        return None;
    }
    let stride = usable.len().div_ceil(MAX_TRAINING_FRAMES);
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for &f in usable.iter().step_by(stride) {
        if let Some((t, x)) = local(f) {
            xs.push(x);
            ys.push(t.inverse().apply(at(f, m)));
        }
    }
    let model = Model::fit(&xs, &ys)?;
    // The model's miss at each measured end, in the local frame, blended across the gap: the
    // fill meets the marker's own samples exactly.
    let miss = |e: usize| -> Option<DVec3> {
        let (t, x) = local(e)?;
        Some(t.inverse().apply(at(e, m)) - model.predict(&x))
    };
    let (miss_prev, miss_next) = (ends.0.and_then(miss), ends.1.and_then(miss));
    (first..=last)
        .map(|f| {
            let (t, x) = local(f)?;
            let correction = match (ends, miss_prev, miss_next) {
                ((Some(p), Some(n)), Some(a), Some(b)) => {
                    a.lerp(b, (f - p) as f64 / (n - p) as f64)
                }
                (_, Some(a), None) | (_, None, Some(a)) => a,
                _ => DVec3::ZERO,
            };
            Some(t.apply(model.predict(&x) + correction))
        })
        .collect()
}

/// A gap `first..=last` with its good ends and the frames its neighbours must span.
pub(super) struct Span {
    pub(super) anchor: usize,
    pub(super) lo: usize,
    pub(super) hi: usize,
    pub(super) prev: Option<usize>,
    pub(super) next: Option<usize>,
    pub(super) first: usize,
    pub(super) last: usize,
}

/// The gap's pattern fill, from a wider ring of markers tracked through it (their
/// deformation says more than the nearest few's), else from the rigid fill's own neighbours.
pub(super) fn learn_gap(
    take: &Take,
    good: &[bool],
    m: usize,
    span: &Span,
    opts: &FillOptions,
    rigid_near: Option<&[usize]>,
) -> Option<Vec<DVec3>> {
    let nm = take.markers();
    let good_at = |f: usize, n: usize| good[f * nm + n];
    let wide_opts = FillOptions {
        radius_m: opts.radius_m * PATTERN_WIDENING,
        max_neighbours: (opts.max_neighbours as f64 * PATTERN_WIDENING) as usize,
        ..opts.clone()
    };
    let mut wide = Scratch::default();
    neighbours(
        take,
        good,
        m,
        (span.anchor, span.lo, span.hi),
        &wide_opts,
        &mut wide,
    );
    let ends = [span.prev, span.next];
    let learn = |near: &[usize]| {
        let spans = near.len() >= 3 && ends.iter().flatten().all(|&e| rigid_ok(take, near, e));
        let gap = (span.first, span.last);
        spans
            .then(|| pattern_fill(take, &good_at, m, near, (span.prev, span.next), gap))
            .flatten()
    };
    learn(&wide.near).or_else(|| rigid_near.and_then(learn))
}

/// `y ≈ ȳ + W (x − x̄)`, ridge least squares.
struct Model {
    x_mean: DVector<f64>,
    y_mean: DVec3,
    w: DMatrix<f64>,
}

impl Model {
    fn fit(xs: &[Vec<f64>], ys: &[DVec3]) -> Option<Model> {
        let (n, d) = (xs.len(), xs.first()?.len());
        let x = DMatrix::from_fn(n, d, |i, j| xs[i][j]);
        let y = DMatrix::from_fn(n, 3, |i, j| ys[i][j]);
        let x_mean = DVector::from_fn(d, |j, _| x.column(j).mean());
        let y_mean = DVec3::from_array(std::array::from_fn(|j| y.column(j).mean()));
        let xc = DMatrix::from_fn(n, d, |i, j| x[(i, j)] - x_mean[j]);
        let yc = DMatrix::from_fn(n, 3, |i, j| y[(i, j)] - y_mean[j]);
        let mut gram = xc.transpose() * &xc;
        let lambda = RIDGE * gram.trace() / d as f64 + 1e-12;
        for j in 0..d {
            gram[(j, j)] += lambda;
        }
        let w = gram.cholesky()?.solve(&(xc.transpose() * yc));
        Some(Model { x_mean, y_mean, w })
    }

    fn predict(&self, x: &[f64]) -> DVec3 {
        let xc = DVector::from_iterator(
            x.len(),
            x.iter().zip(self.x_mean.iter()).map(|(a, b)| a - b),
        );
        let y = self.w.transpose() * xc;
        self.y_mean + DVec3::new(y[0], y[1], y[2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::Provenance;

    /// Four neighbours on a turning plate, one of which bulges by `s(t)`; the marker bulges
    /// twice as far, so only a fill that learnt the relation follows it through a gap.
    fn bulging(frames: usize) -> Take {
        let base = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.03, 0.0, 0.0),
            DVec3::new(0.0, 0.03, 0.0),
            DVec3::new(0.03, 0.03, 0.0),
            DVec3::new(0.015, 0.015, 0.0),
        ];
        let mut p = Vec::new();
        for f in 0..frames {
            let s = 0.004 * (f as f64 * 0.05).sin();
            let q = glam::DQuat::from_rotation_z(0.002 * f as f64);
            for (i, b) in base.iter().enumerate() {
                let bulge = match i {
                    3 => s,
                    4 => 2.0 * s,
                    _ => 0.0,
                };
                p.push((q * (*b + DVec3::Z * bulge)).to_array());
            }
        }
        let labels = (0..5).map(|i| format!("m{i}")).collect();
        Take::new(labels, 60.0, p).unwrap()
    }

    #[test]
    fn a_learnt_relation_carries_the_marker_through_a_long_gap() {
        let mut take = bulging(600);
        let truth = take.clone();
        for f in 200..=320 {
            take.set(f, 4, None, Provenance::Missing);
        }
        let good = |f: usize, n: usize| !take.is_missing(f, n);
        let filled = pattern_fill(
            &take,
            &good,
            4,
            &[0, 1, 2, 3],
            (Some(199), Some(321)),
            (200, 320),
        )
        .unwrap();
        let worst = (200..=320)
            .map(|f| filled[f - 200].distance(DVec3::from(truth.position(f, 4))))
            .fold(0.0, f64::max);
        // Ridge shrinks the learnt gain a little; the rigid fill misses by up to 8 mm here.
        assert!(worst < 0.001, "{worst}");
        // Too few frames to learn from: no fill.
        let short = bulging(20);
        let good = |f: usize, n: usize| !short.is_missing(f, n) && !(5..=10).contains(&f);
        assert!(pattern_fill(
            &short,
            &good,
            4,
            &[0, 1, 2, 3],
            (Some(4), Some(11)),
            (5, 10)
        )
        .is_none());
    }
}
