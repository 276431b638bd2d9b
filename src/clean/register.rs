//! Rigid registration of an unlabelled marker cloud onto a labelled one (for labelling, thesis
//! §7.3.3): ICP over principal-axis starts and a minimum-cost one-to-one assignment.

use glam::{DMat3, DVec3};

/// Rigid registration without correspondence: ICP from the centroid-aligned identity and from
/// the 24 proper maps between the two clouds' principal axes; the start with the smallest
/// residual wins, then a Hungarian pass makes the assignment optimal.
pub(super) fn register(src: &[DVec3], dst: &[DVec3]) -> Vec<Option<usize>> {
    let (cs, es) = principal_axes(src);
    let (cd, ed) = principal_axes(dst);
    let mut starts = vec![DMat3::IDENTITY];
    for perm in [
        [0, 1, 2],
        [1, 2, 0],
        [2, 0, 1],
        [0, 2, 1],
        [2, 1, 0],
        [1, 0, 2],
    ] {
        for signs in 0..8 {
            let mut p = DMat3::ZERO;
            for (row, &col) in perm.iter().enumerate() {
                let s = if signs >> row & 1 == 1 { -1.0 } else { 1.0 };
                p.col_mut(col)[row] = s;
            }
            if p.determinant() > 0.0 {
                starts.push(ed * p * es.transpose());
            }
        }
    }
    let mut best: Option<(f64, DMat3, DVec3)> = None;
    for r0 in starts {
        let (r, t, score) = icp(src, dst, r0, cd - r0 * cs, greedy);
        if best.as_ref().is_none_or(|b| score < b.0) {
            best = Some((score, r, t));
        }
    }
    let (_, r, t) = best.expect("at least the identity start");
    let (r, t, _) = icp(src, dst, r, t, hungarian_nearest);
    let moved: Vec<DVec3> = src.iter().map(|p| r * *p + t).collect();
    hungarian_nearest(&moved, dst)
}

/// Iterates assignment and Kabsch until the assignment is stable; returns the transform and
/// the mean squared distance of the matched pairs.
fn icp(
    src: &[DVec3],
    dst: &[DVec3],
    mut r: DMat3,
    mut t: DVec3,
    matcher: fn(&[DVec3], &[DVec3]) -> Vec<Option<usize>>,
) -> (DMat3, DVec3, f64) {
    let mut prev: Vec<Option<usize>> = Vec::new();
    let mut score = f64::INFINITY;
    for _ in 0..50 {
        let moved: Vec<DVec3> = src.iter().map(|p| r * *p + t).collect();
        let a = matcher(&moved, dst);
        let mut d2: Vec<(f64, usize, usize)> = a
            .iter()
            .enumerate()
            .filter_map(|(i, j)| j.map(|j| (moved[i].distance_squared(dst[j]), i, j)))
            .collect();
        score = d2.iter().map(|e| e.0).sum::<f64>() / d2.len().max(1) as f64;
        if a == prev || d2.is_empty() {
            break;
        }
        // Trim far pairs (extra or missing markers) so they do not pull the fit.
        d2.sort_by(|x, y| x.0.total_cmp(&y.0));
        let cut = 9.0 * d2[d2.len() / 2].0;
        let keep = d2
            .iter()
            .enumerate()
            .take_while(|(k, e)| *k < 3 || e.0 <= cut)
            .count();
        let s: Vec<DVec3> = d2[..keep].iter().map(|e| src[e.1]).collect();
        let d: Vec<DVec3> = d2[..keep].iter().map(|e| dst[e.2]).collect();
        (r, t) = kabsch(&s, &d);
        prev = a;
    }
    (r, t, score)
}

/// One-to-one assignment, closest pairs first.
fn greedy(a: &[DVec3], b: &[DVec3]) -> Vec<Option<usize>> {
    let mut pairs: Vec<(f64, usize, usize)> = Vec::with_capacity(a.len() * b.len());
    for (i, p) in a.iter().enumerate() {
        for (j, q) in b.iter().enumerate() {
            pairs.push((p.distance_squared(*q), i, j));
        }
    }
    pairs.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
    let mut out = vec![None; a.len()];
    let mut used = vec![false; b.len()];
    let mut left = a.len().min(b.len());
    for (_, i, j) in pairs {
        if left == 0 {
            break;
        }
        if out[i].is_none() && !used[j] {
            out[i] = Some(j);
            used[j] = true;
            left -= 1;
        }
    }
    out
}

fn hungarian_nearest(a: &[DVec3], b: &[DVec3]) -> Vec<Option<usize>> {
    assign(a.len(), b.len(), |i, j| a[i].distance_squared(b[j]))
}

/// Minimum-cost one-to-one assignment of `rows` to `cols` (Hungarian, shortest augmenting
/// paths, O(n²m)); the larger side keeps some entries unassigned.
pub(super) fn assign(
    rows: usize,
    cols: usize,
    cost: impl Fn(usize, usize) -> f64,
) -> Vec<Option<usize>> {
    if rows > cols {
        let t = assign_square_or_wide(cols, rows, &|i, j| cost(j, i));
        let mut out = vec![None; rows];
        for (j, i) in t.into_iter().enumerate() {
            if let Some(i) = i {
                out[i] = Some(j);
            }
        }
        return out;
    }
    assign_square_or_wide(rows, cols, &cost)
}

fn assign_square_or_wide(
    n: usize,
    m: usize,
    cost: &dyn Fn(usize, usize) -> f64,
) -> Vec<Option<usize>> {
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; m + 1];
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let (mut delta, mut j1) = (f64::INFINITY, 0);
            for j in 1..=m {
                if !used[j] {
                    let cur = cost(i0 - 1, j - 1) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![None; n];
    for j in 1..=m {
        if p[j] != 0 {
            out[p[j] - 1] = Some(j - 1);
        }
    }
    out
}

/// The rigid fit of `clean::rigid` (Kabsch/Arun, reflection fixed) as a matrix and translation;
/// fewer than three (or collinear) pairs give a translation only.
pub(super) fn kabsch(src: &[DVec3], dst: &[DVec3]) -> (DMat3, DVec3) {
    match super::rigid::kabsch(src, dst) {
        Some(t) => (DMat3::from_quat(t.rotation), t.translation),
        None => {
            let k = src.len().min(dst.len()).max(1) as f64;
            let cs = src.iter().copied().sum::<DVec3>() / k;
            let cd = dst.iter().copied().sum::<DVec3>() / k;
            (DMat3::IDENTITY, cd - cs)
        }
    }
}

/// Centroid and principal axes (columns, largest variance first, right-handed).
pub(super) fn principal_axes(pts: &[DVec3]) -> (DVec3, DMat3) {
    let c = pts.iter().copied().sum::<DVec3>() / pts.len().max(1) as f64;
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    for p in pts {
        let d = *p - c;
        let d = nalgebra::Vector3::new(d.x, d.y, d.z);
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let mut order = [0, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let col = |k: usize| {
        let v = eig.eigenvectors.column(order[k]);
        DVec3::new(v[0], v[1], v[2])
    };
    let (x, y) = (col(0), col(1));
    let e = DMat3::from_cols(x, y, x.cross(y));
    if e.is_finite() && e.determinant() > 0.5 {
        (c, e)
    } else {
        (c, DMat3::IDENTITY)
    }
}
