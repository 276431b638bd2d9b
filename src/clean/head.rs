//! The head pose of a cleaned take (thesis §7.3.2), beyond the thesis' per-frame fit to one
//! reference frame: the skull's rigid shape is estimated from every measured frame, each frame's
//! pose is fitted to its measured rigid samples only, markers weighted by how rigid they proved,
//! and the pose track (not the markers) is low-passed.

use super::filter::{butter_lowpass, filtfilt};
use super::label::Reference;
use super::rigid::{best_reference_frame, kabsch_weighted, HeadTrack, RigidTransform};
use crate::error::{Error, Result};
use crate::mocap::{Provenance, Take};
use glam::{DQuat, DVec3};

/// A gap's key (the next complete frame) and the skull as seen from its two ends.
type GapViews = (usize, Option<Vec<DVec3>>, Option<Vec<DVec3>>);

/// Weight of a gap fill where a frame has fewer than three measured rigid markers: a fill is
/// derived from its neighbours' motion, expression included.
const FILLED_WEIGHT: f64 = 0.05;
/// Rounds of shape estimation (generalised Procrustes); the second one only refines.
const SHAPE_ROUNDS: usize = 2;
/// Frames with every rigid marker measured, on each side, whose view of the shape a frame
/// missing some of them fits to: enough to average their noise out (30 halved the error of
/// one on an exactly rigid head), near enough in time to follow the expression.
const LOCAL_ANCHORS: usize = 30;
/// Residual beyond which a sample's weight falls (Huber), metres: far above capture noise, so
/// only a gross error (a mislabelled sample) is weighted down and a plain fit stays plain.
const HUBER_M: f64 = 0.003;

/// The head track of `take` (its labelled, unfiltered samples) over the `rigid` markers and
/// the frame it is referred to. With `lowpass`, the pose is low-passed with that Butterworth.
pub(super) fn head_motion(
    take: &Take,
    rigid: &[usize],
    reference: Option<&Reference>,
    every: usize,
    lowpass: Option<(usize, f64)>,
) -> Result<(HeadTrack, usize)> {
    let skull = Skull { take, rigid };
    let reference_frame =
        reference_frame(take, rigid, reference, every, &|f, m| skull.measured(f, m))?;
    let shape = skull.shape(reference_frame);
    let mut frames = skull.poses(&shape);
    if let Some((order, wn)) = lowpass {
        smooth_poses(&mut frames, order, wn);
    }
    let residual_m = skull.residuals(&shape, &frames);
    let to_reference = frames[reference_frame]
        .ok_or_else(|| {
            Error::invalid_field(
                "head motion",
                "reference_frame",
                format!("reference frame {reference_frame} has fewer than 3 rigid markers to fit"),
            )
        })?
        .inverse();
    // Referred to the reference frame, which is then exactly the identity (a written track
    // names its reference frame by it).
    for (f, t) in frames.iter_mut().enumerate() {
        if f == reference_frame {
            *t = Some(RigidTransform::IDENTITY);
        } else if let Some(t) = t {
            *t = t.compose(&to_reference);
        }
    }
    let track = HeadTrack {
        rate_hz: take.rate_hz,
        reference_frame,
        frames,
        residual_m,
    };
    Ok((track, reference_frame))
}

/// The rigid markers of a take, and the steps of fitting the skull to them.
struct Skull<'a> {
    take: &'a Take,
    rigid: &'a [usize],
}

impl Skull<'_> {
    /// A measured (not filled, not filtered) sample.
    fn measured(&self, f: usize, m: usize) -> Option<DVec3> {
        let p = DVec3::from(self.take.position(f, m));
        let prov = self.take.provenance(f, m);
        (matches!(prov, Provenance::Measured | Provenance::Merged) && p.is_finite()).then_some(p)
    }

    /// Any sample, fills included.
    fn present(&self, f: usize, m: usize) -> Option<DVec3> {
        let p = DVec3::from(self.take.position(f, m));
        (!self.take.is_missing(f, m) && p.is_finite()).then_some(p)
    }

    /// The skull's shape, centred: the reference frame's rigid markers first, then the mean of
    /// every frame's measured samples carried back by that frame's fit (noise of one frame no
    /// longer biases every pose).
    fn shape(&self, reference_frame: usize) -> Vec<DVec3> {
        let n = self.rigid.len();
        let mut shape: Vec<DVec3> = self
            .rigid
            .iter()
            .map(|&m| self.present(reference_frame, m).unwrap_or(DVec3::NAN))
            .collect();
        center(&mut shape);
        for _ in 0..SHAPE_ROUNDS {
            let (mut sum, mut count) = (vec![DVec3::ZERO; n], vec![0usize; n]);
            for f in 0..self.take.frames() {
                let Some((t, seen)) = self.fit(&shape, f) else {
                    continue;
                };
                let back = t.inverse();
                for (i, p) in seen {
                    sum[i] += back.apply(p);
                    count[i] += 1;
                }
            }
            for i in (0..n).filter(|&i| count[i] > 0) {
                shape[i] = sum[i] / count[i] as f64;
            }
            center(&mut shape);
        }
        shape
    }

    /// Each frame's pose. Frames with every rigid marker measured fit the shape itself; the
    /// others fit what they measured to the shape as the nearest such frames saw it: a "rigid"
    /// marker that moves with expression (a forehead marker in a brow raise) would otherwise
    /// tilt a fit it is missing from.
    fn poses(&self, shape: &[DVec3]) -> Vec<Option<RigidTransform>> {
        let frames = self.take.frames();
        let anchors: Vec<(usize, RigidTransform)> = (0..frames)
            .filter(|&f| self.rigid.iter().all(|&m| self.measured(f, m).is_some()))
            .filter_map(|f| Some((f, self.fit(shape, f)?.0)))
            .collect();
        let mut poses: Vec<Option<RigidTransform>> = vec![None; frames];
        for (f, t) in &anchors {
            poses[*f] = Some(*t);
        }
        // The frames of one gap between complete frames share both views: computed once a gap.
        let mut views: Option<GapViews> = None;
        for f in 0..frames {
            if poses[f].is_some() {
                continue;
            }
            let after = anchors.partition_point(|a| a.0 < f);
            let before = &anchors[after.saturating_sub(LOCAL_ANCHORS)..after];
            let next = &anchors[after..(after + LOCAL_ANCHORS).min(anchors.len())];
            if views.as_ref().is_none_or(|v| v.0 != after) {
                views = Some((after, self.seen_shape(before), self.seen_shape(next)));
            }
            let (_, seen_before, seen_next) = views.as_ref().expect("set just above");
            let local = match (seen_before.clone(), seen_next.clone()) {
                (Some(b), Some(n)) => {
                    let (fa, fb) = (before[before.len() - 1].0, next[0].0);
                    let w = (f - fa) as f64 / (fb - fa) as f64;
                    b.iter().zip(&n).map(|(p, q)| p.lerp(*q, w)).collect()
                }
                (Some(s), None) | (None, Some(s)) => s,
                (None, None) => shape.to_vec(),
            };
            poses[f] = self
                .fit(&local, f)
                .map(|(t, _)| t)
                .or_else(|| self.fit_with_fills(&local, f));
        }
        poses
    }

    /// The shape as complete frames `group` saw it: their samples carried back by their fits.
    fn seen_shape(&self, group: &[(usize, RigidTransform)]) -> Option<Vec<DVec3>> {
        let n = group.len();
        (n > 0).then(|| {
            let mut sum = vec![DVec3::ZERO; self.rigid.len()];
            for (f, t) in group {
                let back = t.inverse();
                for (s, &m) in sum.iter_mut().zip(self.rigid) {
                    *s += back.apply(DVec3::from(self.take.position(*f, m)));
                }
            }
            sum.into_iter().map(|s| s / n as f64).collect()
        })
    }

    /// The fit of `shape` to frame `f`'s measured rigid samples, with those samples (index into
    /// `rigid`, position); None below three or when they are collinear.
    fn fit(&self, shape: &[DVec3], f: usize) -> Option<(RigidTransform, Vec<(usize, DVec3)>)> {
        let seen: Vec<(usize, DVec3)> = self
            .rigid
            .iter()
            .enumerate()
            .filter(|(i, _)| shape[*i].is_finite())
            .filter_map(|(i, &m)| Some((i, self.measured(f, m)?)))
            .collect();
        let src: Vec<DVec3> = seen.iter().map(|&(i, _)| shape[i]).collect();
        let dst: Vec<DVec3> = seen.iter().map(|&(_, p)| p).collect();
        Some((huber_fit(&src, &dst)?, seen))
    }

    /// Fewer than three measured: every present sample, fills weighted down.
    fn fit_with_fills(&self, shape: &[DVec3], f: usize) -> Option<RigidTransform> {
        let (mut src, mut dst, mut w) = (Vec::new(), Vec::new(), Vec::new());
        for (i, &m) in self.rigid.iter().enumerate() {
            if let (Some(p), true) = (self.present(f, m), shape[i].is_finite()) {
                src.push(shape[i]);
                dst.push(p);
                let filled = self.measured(f, m).is_none();
                w.push(if filled { FILLED_WEIGHT } else { 1.0 });
            }
        }
        kabsch_weighted(&src, &dst, &w)
    }

    /// RMS distance per frame of the rigid samples from the posed shape, metres.
    fn residuals(&self, shape: &[DVec3], poses: &[Option<RigidTransform>]) -> Vec<Option<f64>> {
        poses
            .iter()
            .enumerate()
            .map(|(f, t)| {
                let t = (*t)?;
                let (ss, n) = self
                    .rigid
                    .iter()
                    .enumerate()
                    .filter_map(|(i, &m)| {
                        Some((t.apply(shape[i]) - self.present(f, m)?).length_squared())
                    })
                    .filter(|d| d.is_finite())
                    .fold((0.0, 0usize), |(s, n), d| (s + d, n + 1));
                (n > 0).then(|| (ss / n as f64).sqrt())
            })
            .collect()
    }
}

/// Moves the shape's centroid to the origin: the pose's translation is then the skull's
/// centre, and low-passing rotation and translation apart stays consistent.
fn center(shape: &mut [DVec3]) {
    let finite: Vec<DVec3> = shape.iter().copied().filter(|p| p.is_finite()).collect();
    if finite.is_empty() {
        return;
    }
    let c = finite.iter().sum::<DVec3>() / finite.len() as f64;
    shape.iter_mut().for_each(|p| *p -= c);
}

/// The frame the track is referred to: the one nearest the neutral `reference` up to a rigid
/// motion, else the first with every rigid marker measured (else present).
fn reference_frame(
    take: &Take,
    rigid: &[usize],
    reference: Option<&Reference>,
    every: usize,
    measured_at: &dyn Fn(usize, usize) -> Option<DVec3>,
) -> Result<usize> {
    let all_measured = |f: usize| rigid.iter().all(|&m| measured_at(f, m).is_some());
    let found = match reference {
        Some(r) => {
            let neutral: Vec<DVec3> = rigid
                .iter()
                .map(|&i| {
                    r.labels
                        .iter()
                        .position(|l| *l == take.labels[i])
                        .map(|j| DVec3::from(r.positions[j]))
                })
                .collect::<Option<_>>()
                .ok_or_else(|| {
                    Error::invalid(
                        "head motion",
                        "the reference lacks a rigid marker of the take",
                    )
                })?;
            let mut only_measured = take.clone();
            for f in 0..take.frames() {
                for &m in rigid {
                    if measured_at(f, m).is_none() {
                        only_measured.set(f, m, None, Provenance::Missing);
                    }
                }
            }
            best_reference_frame(&only_measured, rigid, &neutral, every)
                .or_else(|| best_reference_frame(take, rigid, &neutral, every))
                .map(|(f, _)| f)
        }
        None => (0..take.frames()).find(|&f| all_measured(f)).or_else(|| {
            (0..take.frames()).find(|&f| rigid.iter().all(|&m| !take.is_missing(f, m)))
        }),
    };
    found.ok_or_else(|| {
        Error::invalid(
            "head motion",
            "no frame has all rigid markers present, so no reference frame for the head motion",
        )
    })
}

/// The rigid fit of `src` onto `dst`, samples far off the first fit weighted down by their
/// residual (Huber): a mislabelled sample or a "rigid" marker pulled by expression then tilts
/// the pose less. None below three points or when they are collinear.
fn huber_fit(src: &[DVec3], dst: &[DVec3]) -> Option<RigidTransform> {
    let first = kabsch_weighted(src, dst, &vec![1.0; src.len()])?;
    let w: Vec<f64> = src
        .iter()
        .zip(dst)
        .map(|(a, b)| {
            let r = (first.apply(*a) - *b).length();
            if r <= HUBER_M {
                1.0
            } else {
                HUBER_M / r
            }
        })
        .collect();
    Some(kabsch_weighted(src, dst, &w).unwrap_or(first))
}

/// Low-passes the poses (quaternion kept in one hemisphere, then renormalised) with the take's
/// Butterworth, forwards and backwards. Only a gap-free track is smoothed: filtering across
/// missing poses would invent them.
fn smooth_poses(frames: &mut [Option<RigidTransform>], order: usize, wn: f64) {
    let (b, a) = butter_lowpass(order, wn);
    if frames.iter().any(|t| t.is_none()) || b.is_empty() {
        return;
    }
    let mut series: Vec<[f64; 7]> = Vec::with_capacity(frames.len());
    let mut prev = DQuat::IDENTITY;
    for t in frames.iter().flatten() {
        let r = if t.rotation.dot(prev) < 0.0 {
            -t.rotation
        } else {
            t.rotation
        };
        prev = r;
        let p = t.translation;
        series.push([r.x, r.y, r.z, r.w, p.x, p.y, p.z]);
    }
    let mut out = series.clone();
    for c in 0..7 {
        let channel: Vec<f64> = series.iter().map(|v| v[c]).collect();
        let Some(smooth) = filtfilt(&b, &a, &channel) else {
            return;
        };
        for (o, v) in out.iter_mut().zip(smooth) {
            o[c] = v;
        }
    }
    for (t, v) in frames.iter_mut().flatten().zip(out) {
        t.rotation = DQuat::from_xyzw(v[0], v[1], v[2], v[3]).normalize();
        t.translation = DVec3::new(v[4], v[5], v[6]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Six skull markers turning and nodding, with jitter; two of them hidden for a while.
    fn skull(jitter_m: f64) -> (Take, Vec<DQuat>) {
        let base = [
            DVec3::new(-0.05, 0.08, 0.05),
            DVec3::new(0.05, 0.08, 0.05),
            DVec3::new(0.0, 0.09, 0.07),
            DVec3::new(-0.04, 0.03, 0.09),
            DVec3::new(0.04, 0.03, 0.09),
            DVec3::new(0.0, 0.0, 0.11),
        ];
        let (mut p, mut truth) = (Vec::new(), Vec::new());
        let mut seed = 7u64;
        let mut noise = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * jitter_m
        };
        for f in 0..300 {
            let t = f as f64 / 60.0;
            let q = DQuat::from_rotation_y(0.2 * t.sin()) * DQuat::from_rotation_x(0.1 * t);
            truth.push(q);
            for b in &base {
                let d = DVec3::new(noise(), noise(), noise());
                p.push((q * *b + DVec3::new(0.0, 1.5, 0.0) + d).to_array());
            }
        }
        let labels = (0..6).map(|i| format!("r{i}")).collect();
        let mut take = Take::new(labels, 60.0, p).unwrap();
        for f in 100..160 {
            take.set(f, 0, None, Provenance::Missing);
        }
        for f in 140..200 {
            take.set(f, 4, None, Provenance::Missing);
        }
        (take, truth)
    }

    fn worst_deg(track: &HeadTrack, truth: &[DQuat]) -> f64 {
        let q0 = truth[track.reference_frame];
        (0..truth.len())
            .map(|f| {
                let est = track.frames[f].unwrap().rotation;
                let err = (est.inverse() * truth[f] * q0.inverse()).normalize();
                2.0 * err.w.abs().min(1.0).acos().to_degrees()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn an_exactly_rigid_head_is_recovered_through_missing_markers() {
        let rigid: Vec<usize> = (0..6).collect();
        let (take, truth) = skull(0.0);
        let (track, reference) = head_motion(&take, &rigid, None, 1, None).unwrap();
        assert_eq!(reference, 0);
        assert_eq!(track.frames[0], Some(RigidTransform::IDENTITY));
        assert!(
            worst_deg(&track, &truth) < 1e-9,
            "{}",
            worst_deg(&track, &truth)
        );
        // With 0.15 mm jitter the pose is limited by noise: measured worst 0.18°, of which
        // 0.08° is the reference frame's own (every pose is referred to it).
        let (take, truth) = skull(0.000_15);
        let (track, _) = head_motion(&take, &rigid, None, 1, Some((2, 0.08))).unwrap();
        assert!(
            worst_deg(&track, &truth) < 0.25,
            "{}",
            worst_deg(&track, &truth)
        );
    }
}
