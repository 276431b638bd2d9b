//! Rigid head motion (thesis §7.3.2): per frame, the least-squares rotation and translation of the
//! rigid (skull) markers relative to a reference frame (Arun et al., eqs. 7.1-7.10, with the
//! reflection fix), Euler angles as eq. 7.11, and its removal from every marker.

use crate::error::{Error, Result};
use crate::mocap::Take;
use glam::{DMat3, DQuat, DVec3};
use nalgebra::{Matrix3, Vector3};

pub use super::head_track_csv::{read_head_track_csv, write_head_track_csv, HEAD_TRACK_HEADER};

/// A rotation followed by a translation: `p ↦ R p + t`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RigidTransform {
    /// Rotation R, a unit quaternion.
    pub rotation: DQuat,
    /// Translation t, metres.
    pub translation: DVec3,
}

impl RigidTransform {
    /// The transform that moves nothing.
    pub const IDENTITY: RigidTransform = RigidTransform {
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
    };

    /// `R p + t` (eq. 7.1 without noise).
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    /// The exact inverse, `p ↦ R⁻¹ (p − t)`.
    pub fn inverse(&self) -> RigidTransform {
        let r = self.rotation.inverse();
        RigidTransform {
            rotation: r,
            translation: -(r * self.translation),
        }
    }

    /// `self ∘ inner`: applies `inner` first.
    pub fn compose(&self, inner: &RigidTransform) -> RigidTransform {
        RigidTransform {
            rotation: (self.rotation * inner.rotation).normalize(),
            translation: self.apply(inner.translation),
        }
    }

    /// Rotation angle in radians, in [0, π].
    pub fn angle(&self) -> f64 {
        let q = self.rotation;
        2.0 * DVec3::new(q.x, q.y, q.z).length().atan2(q.w.abs())
    }

    /// Root-mean-square distance between `apply(from[i])` and `to[i]` (0 when empty).
    pub fn rms(&self, from: &[DVec3], to: &[DVec3]) -> f64 {
        let n = from.len().min(to.len());
        if n == 0 {
            return 0.0;
        }
        let sum: f64 = from
            .iter()
            .zip(to)
            .map(|(p, q)| (self.apply(*p) - *q).length_squared())
            .sum();
        (sum / n as f64).sqrt()
    }
}

/// Least-squares rigid transform with `to[i] ≈ R from[i] + t` (Arun et al., eqs. 7.3-7.10).
/// None for fewer than 3 pairs, unequal lengths, non-finite points, or collinear / coincident
/// points (the rotation about their line would be arbitrary).
pub fn kabsch(from: &[DVec3], to: &[DVec3]) -> Option<RigidTransform> {
    kabsch_weighted(from, to, &vec![1.0; from.len()])
}

/// Weighted least squares (Arun's method with per-point weights): points the caller trusts less,
/// such as gap fills, pull the fit less.
pub fn kabsch_weighted(from: &[DVec3], to: &[DVec3], weights: &[f64]) -> Option<RigidTransform> {
    if from.len() != to.len() || from.len() != weights.len() || from.len() < 3 {
        return None;
    }
    if !from.iter().chain(to).all(|p| p.is_finite())
        || !weights.iter().all(|w| w.is_finite() && *w >= 0.0)
    {
        return None;
    }
    let n: f64 = weights.iter().sum();
    if n <= 0.0 {
        return None;
    }
    // Centroids, eq. 7.4 (weighted).
    let cf = from
        .iter()
        .zip(weights)
        .map(|(p, w)| *p * *w)
        .sum::<DVec3>()
        / n;
    let ct = to.iter().zip(weights).map(|(p, w)| *p * *w).sum::<DVec3>() / n;
    // H = Σ w_i q_i q_i*ᵀ with column vectors (eqs. 7.6-7.7 use row vectors: H = Qᵀ Q*).
    let mut h = Matrix3::<f64>::zeros();
    for ((p, q), w) in from.iter().zip(to).zip(weights) {
        let a = (*p - cf) * *w;
        let b = *q - ct;
        h += Vector3::new(a.x, a.y, a.z) * Vector3::new(b.x, b.y, b.z).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let s = svd.singular_values;
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| s[j].total_cmp(&s[i]));
    let (s0, s1) = (s[order[0]], s[order[1]]);
    // Rank < 2 means collinear (or coincident) points.
    if !(s0 > 0.0 && s1 > 1e-10 * s0) {
        return None;
    }
    // R = V Uᵀ (eq. 7.9); a reflection (det = −1) is fixed by negating the singular vector of
    // the smallest singular value (V* = [v1, v2, −v3]).
    let v = v_t.transpose();
    let mut d = Matrix3::<f64>::identity();
    if (v * u.transpose()).determinant() < 0.0 {
        d[(order[2], order[2])] = -1.0;
    }
    let r = v * d * u.transpose();
    let m = DMat3::from_cols_slice(r.as_slice());
    let rotation = DQuat::from_mat3(&m).normalize();
    if !rotation.is_finite() {
        return None;
    }
    // T = p* − R p, eq. 7.10.
    Some(RigidTransform {
        rotation,
        translation: ct - rotation * cf,
    })
}

/// Euler angles `[θx, θy, θz]` in radians exactly as eq. 7.11 reads them off R:
/// θx = atan2(R\[2,1\], R\[2,2\]), θy = atan2(−R\[2,0\], √(R\[2,1\]² + R\[2,2\]²)),
/// θz = atan2(R\[1,0\], R\[0,0\]) (0-based row, column). That is the decomposition
/// R = Rz(θz) · Ry(θy) · Rx(θx): rotate about x, then y, then z, all about fixed axes.
pub fn euler_angles(q: DQuat) -> [f64; 3] {
    let m = DMat3::from_quat(q.normalize());
    // glam is column-major: R[i, j] = m.col(j)[i].
    let r = |i: usize, j: usize| m.col(j)[i];
    [
        r(2, 1).atan2(r(2, 2)),
        (-r(2, 0)).atan2(r(2, 1).hypot(r(2, 2))),
        r(1, 0).atan2(r(0, 0)),
    ]
}

/// Per-frame head motion: `p_f ≈ R p_ref + t` for the rigid markers.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct HeadTrack {
    /// Frame rate of the take, Hz.
    pub rate_hz: f64,
    /// The frame every pose is referred to (0-based); its pose is the identity.
    pub reference_frame: usize,
    /// None where fewer than 3 rigid markers are present in both this and the reference frame
    /// (or they are collinear).
    pub frames: Vec<Option<RigidTransform>>,
    /// RMS residual of the rigid markers after the fit, metres.
    pub residual_m: Vec<Option<f64>>,
}

pub(super) fn present(take: &Take, frame: usize, marker: usize) -> Option<DVec3> {
    let p = DVec3::from(take.position(frame, marker));
    (!take.is_missing(frame, marker) && p.is_finite()).then_some(p)
}

fn marker_name(take: &Take, m: usize) -> String {
    take.labels
        .get(m)
        .cloned()
        .unwrap_or_else(|| format!("#{m}"))
}

fn names(take: &Take, markers: &[usize]) -> String {
    markers
        .iter()
        .map(|&m| marker_name(take, m))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Estimates the head motion of every frame relative to `reference_frame` from the rigid markers
/// (indices into the take), computed from the reference frame to all others as the thesis does,
/// every marker weighing the same (the chain weighs them by their rigidity instead:
/// `clean::rigidity`).
pub fn estimate_head_motion(
    take: &Take,
    rigid: &[usize],
    reference_frame: usize,
) -> Result<HeadTrack> {
    let reference = reference_markers(take, rigid, reference_frame)?;
    Ok(fit_to_reference(
        take,
        rigid,
        &reference,
        reference_frame,
        &vec![1.0; rigid.len()],
    ))
}

/// The rigid markers at `reference_frame` (None where missing there), once `rigid` is checked:
/// three or more markers, each once and in range, three of them present at the reference.
pub(super) fn reference_markers(
    take: &Take,
    rigid: &[usize],
    reference_frame: usize,
) -> Result<Vec<Option<DVec3>>> {
    if rigid.len() < 3 {
        return Err(Error::invalid(
            "head motion",
            format!(
                "needs at least 3 rigid markers, got {} ({})",
                rigid.len(),
                names(take, rigid)
            ),
        ));
    }
    if let Some(&bad) = rigid.iter().find(|&&m| m >= take.markers()) {
        return Err(Error::invalid_field(
            "head motion",
            format!("rigid[{bad}]"),
            format!(
                "rigid marker index {bad} is out of range: the take has {} markers",
                take.markers()
            ),
        ));
    }
    for (i, m) in rigid.iter().enumerate() {
        if rigid[..i].contains(m) {
            return Err(Error::invalid(
                "head motion",
                format!("rigid marker {} is listed twice", marker_name(take, *m)),
            ));
        }
    }
    if reference_frame >= take.frames() {
        return Err(Error::invalid_field(
            "head motion",
            "reference_frame",
            format!(
                "reference frame {reference_frame} is out of range: the take has {} frames",
                take.frames()
            ),
        ));
    }
    let reference: Vec<Option<DVec3>> = rigid
        .iter()
        .map(|&m| present(take, reference_frame, m))
        .collect();
    let absent: Vec<usize> = rigid
        .iter()
        .zip(&reference)
        .filter(|(_, p)| p.is_none())
        .map(|(m, _)| *m)
        .collect();
    if rigid.len() - absent.len() < 3 {
        return Err(Error::invalid_field(
            "head motion",
            "reference_frame",
            format!(
                "reference frame {reference_frame} has fewer than 3 rigid markers: missing {}",
                names(take, &absent)
            ),
        ));
    }
    Ok(reference)
}

/// Every frame's fit of the `reference` rigid markers onto that frame's, marker i weighted by
/// `weights[i]`; the residual is the plain RMS distance.
pub(super) fn fit_to_reference(
    take: &Take,
    rigid: &[usize],
    reference: &[Option<DVec3>],
    reference_frame: usize,
    weights: &[f64],
) -> HeadTrack {
    let mut frames = Vec::with_capacity(take.frames());
    let mut residual_m = Vec::with_capacity(take.frames());
    for f in 0..take.frames() {
        if f == reference_frame {
            // Exactly identity, so a written track names its reference frame.
            frames.push(Some(RigidTransform::IDENTITY));
            residual_m.push(Some(0.0));
            continue;
        }
        let ((from, to), w): ((Vec<DVec3>, Vec<DVec3>), Vec<f64>) = rigid
            .iter()
            .zip(reference)
            .zip(weights)
            .filter_map(|((&m, r), &w)| Some((((*r)?, present(take, f, m)?), w)))
            .unzip();
        let t = kabsch_weighted(&from, &to, &w);
        residual_m.push(t.map(|t| t.rms(&from, &to)));
        frames.push(t);
    }
    HeadTrack {
        rate_hz: take.rate_hz,
        reference_frame,
        frames,
        residual_m,
    }
}

/// The take with the head motion removed, `p' = R⁻¹ (p − t)`, which maps every frame back onto
/// the reference head pose. The thesis' eq. 7.13 instead subtracts the head-motion displacement,
/// `p − (R p_ref + t) + p_ref`; that equals this only for small angles (it leaves the expression
/// displacement rotated with the head). Samples keep their provenance; frames without a
/// transform (and frames past the track's end) are left unchanged — callers should report them.
pub fn stabilise(take: &Take, track: &HeadTrack) -> Take {
    let mut out = take.clone();
    for (f, t) in track.frames.iter().enumerate().take(take.frames()) {
        let Some(t) = t else { continue };
        let r_inv = t.rotation.inverse();
        for m in 0..take.markers() {
            if let Some(p) = present(take, f, m) {
                let q = r_inv * (p - t.translation);
                out.set(f, m, Some(q.to_array()), take.provenance(f, m));
            }
        }
    }
    out
}

/// The frame whose rigid markers are closest to a neutral reference up to a rigid motion:
/// `reference[i]` is the neutral position of `rigid[i]`. Looks at every `every`-th frame (0 is
/// taken as 1) in which all rigid markers are present; returns the frame with the smallest RMS
/// residual after the Kabsch alignment, and that residual (metres). The thesis (§7.3.2) then
/// ranks candidates by Voronoi hit rate; this is the rigid part of that search.
pub fn best_reference_frame(
    take: &Take,
    rigid: &[usize],
    reference: &[DVec3],
    every: usize,
) -> Option<(usize, f64)> {
    if rigid.len() < 3
        || rigid.len() != reference.len()
        || rigid.iter().any(|&m| m >= take.markers())
    {
        return None;
    }
    let mut best: Option<(usize, f64)> = None;
    for f in (0..take.frames()).step_by(every.max(1)) {
        let Some(pts) = rigid
            .iter()
            .map(|&m| present(take, f, m))
            .collect::<Option<Vec<DVec3>>>()
        else {
            continue;
        };
        let Some(t) = kabsch(&pts, reference) else {
            continue;
        };
        let rms = t.rms(&pts, reference);
        if best.is_none_or(|(_, b)| rms < b) {
            best = Some((f, rms));
        }
    }
    best
}

/// Names of the head-track points `with_head_points` adds.
pub const HEAD_POINTS: [&str; 4] = ["HEAD_ORIGIN", "HEAD_X", "HEAD_Y", "HEAD_Z"];

/// `take` with the head track as four more trajectories any mocap tool reads: the rigid markers'
/// centroid at the track's reference frame and points 5 cm along x, y and z from it, each moved
/// by the frame's head transform (missing where the track is).
pub fn with_head_points(take: &Take, track: &HeadTrack, rigid: &[usize]) -> Result<Take> {
    let r = track.reference_frame;
    let at_ref: Vec<DVec3> = rigid
        .iter()
        .filter_map(|&m| present(take, r.min(take.frames().saturating_sub(1)), m))
        .collect();
    if at_ref.is_empty() || track.frames.len() != take.frames() {
        return Err(Error::invalid(
            "head points",
            format!(
                "{} rigid markers at reference frame {r}, a track of {} frames for {}",
                at_ref.len(),
                track.frames.len(),
                take.frames()
            ),
        ));
    }
    let origin = at_ref.iter().sum::<DVec3>() / at_ref.len() as f64;
    let points = [
        origin,
        origin + DVec3::X * 0.05,
        origin + DVec3::Y * 0.05,
        origin + DVec3::Z * 0.05,
    ];
    let m = take.markers();
    let mut labels = take.labels.clone();
    labels.extend(HEAD_POINTS.iter().map(|s| s.to_string()));
    let mut positions = Vec::with_capacity(take.frames() * (m + 4));
    for f in 0..take.frames() {
        positions.extend_from_slice(take.frame(f));
        for p in points {
            positions.push(track.frames[f].map_or([f64::NAN; 3], |t| t.apply(p).to_array()));
        }
    }
    let mut out = Take::new(labels, take.rate_hz, positions)?;
    out.first_frame = take.first_frame;
    out.source_units = take.source_units;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud() -> Vec<DVec3> {
        [
            [0.1, 0.02, 0.03],
            [-0.05, 0.11, 0.0],
            [0.02, -0.08, 0.06],
            [0.07, 0.05, -0.04],
            [-0.03, -0.02, 0.09],
            [0.0, 0.0, 0.0],
        ]
        .map(DVec3::from)
        .to_vec()
    }

    fn rotation_error_deg(a: DQuat, b: DQuat) -> f64 {
        let d = RigidTransform {
            rotation: a * b.inverse(),
            translation: DVec3::ZERO,
        };
        d.angle().to_degrees()
    }

    #[test]
    fn kabsch_recovers_a_known_motion() {
        let axis = DVec3::new(1.0, -2.0, 0.7).normalize();
        let truth = RigidTransform {
            rotation: DQuat::from_axis_angle(axis, 5f64.to_radians()),
            translation: DVec3::new(0.013, -0.2, 0.05),
        };
        let from = cloud();
        let to: Vec<DVec3> = from.iter().map(|p| truth.apply(*p)).collect();
        let t = kabsch(&from, &to).unwrap();
        let q = if t.rotation.dot(truth.rotation) < 0.0 {
            -t.rotation
        } else {
            t.rotation
        };
        assert!((q - truth.rotation).length() < 1e-12, "{q:?}");
        assert!((t.translation - truth.translation).length() < 1e-12);
        assert!(t.rms(&from, &to) < 1e-12);
        let back = t.inverse().compose(&t);
        assert!(back.angle() < 1e-12 && back.translation.length() < 1e-12);
        // Coplanar points still determine the rotation (the det fix picks the proper one).
        let flat: Vec<DVec3> = from.iter().map(|p| DVec3::new(p.x, p.y, 0.0)).collect();
        let to: Vec<DVec3> = flat.iter().map(|p| truth.apply(*p)).collect();
        let t = kabsch(&flat, &to).unwrap();
        assert!(rotation_error_deg(t.rotation, truth.rotation) < 1e-9);
    }

    #[test]
    fn kabsch_fixes_reflections_and_rejects_degenerate_input() {
        // A mirror image: the best orthogonal map is a reflection; the fix returns a rotation.
        let from = cloud();
        let to: Vec<DVec3> = from.iter().map(|p| DVec3::new(p.x, p.y, -p.z)).collect();
        let t = kabsch(&from, &to).unwrap();
        let m = DMat3::from_quat(t.rotation);
        assert!((m.determinant() - 1.0).abs() < 1e-12);
        // ... and it is the best rotation: small perturbations only make it worse.
        let best = t.rms(&from, &to);
        for axis in [DVec3::X, DVec3::Y, DVec3::Z, DVec3::ONE.normalize()] {
            for angle in [-0.01, 0.01] {
                let mut p = t;
                p.rotation = DQuat::from_axis_angle(axis, angle) * t.rotation;
                p.translation = to.iter().sum::<DVec3>() / 6.0
                    - p.rotation * (from.iter().sum::<DVec3>() / 6.0);
                assert!(p.rms(&from, &to) >= best - 1e-15);
            }
        }
        let line: Vec<DVec3> = (0..5)
            .map(|i| DVec3::new(1.0, 2.0, 3.0) * i as f64)
            .collect();
        assert!(kabsch(&line, &line).is_none());
        assert!(kabsch(&from[..2], &from[..2]).is_none());
        assert!(kabsch(&from, &from[..5]).is_none());
        let mut nan = from.clone();
        nan[1].x = f64::NAN;
        assert!(kabsch(&nan, &from).is_none());
        assert!(kabsch(&[DVec3::ONE; 4], &[DVec3::ONE; 4]).is_none());
    }

    #[test]
    fn euler_angles_follow_eq_7_11() {
        let (a, b, c) = (0.1, -0.25, 0.4);
        let q = DQuat::from_rotation_z(c) * DQuat::from_rotation_y(b) * DQuat::from_rotation_x(a);
        let e = euler_angles(q);
        assert!((e[0] - a).abs() < 1e-12 && (e[1] - b).abs() < 1e-12 && (e[2] - c).abs() < 1e-12);
        let (z, y, x) = q.to_euler(glam::EulerRot::ZYX);
        assert!((x - a).abs() < 1e-12 && (y - b).abs() < 1e-12 && (z - c).abs() < 1e-12);
    }
}
