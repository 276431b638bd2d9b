//! The markers a gap fill moves with (thesis §7.3.1: "only considers markers ... which show a
//! coherent trajectory"): tracked through the gap or at the frames used, near, and spanning a
//! plane so that their rigid motion is defined.

use super::gaps::FillOptions;
use crate::mocap::Take;
use glam::DVec3;

/// Reused across gaps: no allocation per frame.
#[derive(Default)]
pub(super) struct Scratch {
    pub(super) near: Vec<usize>,
    pub(super) by_dist: Vec<(f64, usize)>,
    pub(super) src: Vec<DVec3>,
    pub(super) dst: Vec<DVec3>,
}

pub(super) fn pos(take: &Take, f: usize, m: usize) -> DVec3 {
    DVec3::from_array(take.position(f, m))
}

/// Into `s.near`: markers usable through frames lo..=hi, within the radius at `anchor`,
/// nearest first.
pub(super) fn neighbours(
    take: &Take,
    good: &[bool],
    m: usize,
    (anchor, lo, hi): (usize, usize, usize),
    opts: &FillOptions,
    s: &mut Scratch,
) {
    let nm = take.markers();
    let here = pos(take, anchor, m);
    s.by_dist.clear();
    for n in (0..nm).filter(|&n| n != m) {
        let d = pos(take, anchor, n).distance(here);
        if d <= opts.radius_m && (lo..=hi).all(|f| good[f * nm + n]) {
            s.by_dist.push((d, n));
        }
    }
    s.by_dist.sort_by(|x, y| x.0.total_cmp(&y.0));
    s.near.clear();
    s.near
        .extend(s.by_dist.iter().take(opts.max_neighbours).map(|x| x.1));
}

/// Into `s.near`: markers good at both `from` and `f`, within the radius at `from`, nearest
/// first; true when they are enough for a rigid fit.
pub(super) fn per_frame_neighbours(
    take: &Take,
    good: &[bool],
    m: usize,
    from: usize,
    f: usize,
    opts: &FillOptions,
    s: &mut Scratch,
) -> bool {
    let nm = take.markers();
    let here = pos(take, from, m);
    s.by_dist.clear();
    for n in (0..nm).filter(|&n| n != m && good[from * nm + n] && good[f * nm + n]) {
        let d = pos(take, from, n).distance(here);
        if d <= opts.radius_m {
            s.by_dist.push((d, n));
        }
    }
    s.by_dist.sort_by(|x, y| x.0.total_cmp(&y.0));
    s.near.clear();
    s.near
        .extend(s.by_dist.iter().take(opts.max_neighbours).map(|x| x.1));
    s.near.len() >= opts.min_neighbours.max(3) && rigid_ok(take, &s.near, from)
}

/// Rigid fit is defined only when the neighbours span a plane at the reference frame.
pub(super) fn rigid_ok(take: &Take, near: &[usize], f: usize) -> bool {
    let c = near.iter().map(|&n| pos(take, f, n)).sum::<DVec3>() / near.len() as f64;
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    for &n in near {
        let d = pos(take, f, n) - c;
        let v = nalgebra::Vector3::new(d.x, d.y, d.z);
        cov += v * v.transpose();
    }
    let mut e = [0.0; 3];
    e.copy_from_slice(cov.symmetric_eigenvalues().as_slice());
    e.sort_by(f64::total_cmp);
    e[1] > 1e-6 * e[2].max(f64::MIN_POSITIVE)
}
