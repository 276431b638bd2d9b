//! The cleaning pipeline (thesis §7.3) from a raw take to a clean, labelled, head-stabilised one:
//! merge re-registered trajectories → fill gaps → label against the neutral reference →
//! low-pass → estimate and remove the rigid head motion.
//!
//! Labelling comes before the head motion here (the thesis does it after): the rigid markers
//! are only known by name once the trajectories are labelled, and the labeller aligns each frame
//! to the reference itself, so it needs no stabilised input.

use super::filter::{butter_lowpass, filtfilt, lowpass_take, FilterReport};
use super::gaps::{fill_gaps, FillOptions, FillReport};
use super::label::{apply_labels, label_take, LabelOptions, Labelling, Reference};
use super::merge::{merge_trajectories, MergeOptions, MergeReport};
use super::rigid::{
    best_reference_frame, estimate_head_motion, kabsch, kabsch_weighted, stabilise, HeadTrack,
    RigidTransform,
};
use crate::error::{Error, Result};
use crate::markerset::MarkerSet;
use crate::mocap::{Provenance, Take};
use glam::DVec3;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CleanOptions {
    pub merge: MergeOptions,
    pub fill: FillOptions,
    pub label: LabelOptions,
    /// Butterworth order and normalised cut-off (DESIGN: 2, 0.08); None skips the low-pass.
    pub lowpass: Option<(usize, f64)>,
    /// Estimate and remove the rigid head motion.
    pub remove_head_motion: bool,
    /// Frames searched for the reference frame: every Nth.
    pub reference_search_every: usize,
}

impl Default for CleanOptions {
    fn default() -> Self {
        CleanOptions {
            merge: MergeOptions::default(),
            fill: FillOptions::default(),
            label: LabelOptions::default(),
            lowpass: Some((2, 0.08)),
            remove_head_motion: true,
            reference_search_every: 5,
        }
    }
}

/// Everything the pipeline decided, for `--report`.
#[derive(Debug, Clone, Serialize)]
pub struct CleanReport {
    pub markers_in: usize,
    pub markers_out: usize,
    pub frames: usize,
    pub merge: MergeReport,
    pub fill: FillReport,
    pub labels: Option<Labelling>,
    pub filter: Option<FilterReport>,
    pub reference_frame: Option<usize>,
    /// RMS residual of the rigid fit per frame, metres (null where no fit was possible).
    pub head_motion_residual_m: Vec<Option<f64>>,
    /// What the pipeline could not resolve; empty for a fully cleaned take.
    pub unresolved: Vec<String>,
}

pub struct CleanResult {
    /// The clean take: labelled, filled, filtered and (unless switched off) head-stabilised.
    pub take: Take,
    /// After merging, filling and labelling, before filtering and stabilisation: raw sample
    /// values are untouched here, which is what ground-truth checks compare against.
    pub labelled: Take,
    pub head_track: Option<HeadTrack>,
    pub report: CleanReport,
}

/// Cleans `raw` for marker set `set`. Without a `reference`, the raw labels must already be the
/// set's names (a take that only needs gaps filled and head motion removed).
pub fn clean_take(
    raw: &Take,
    set: &MarkerSet,
    reference: Option<&Reference>,
    opts: &CleanOptions,
) -> Result<CleanResult> {
    if let Some(r) = reference {
        r.validate(set)?;
    }
    let mut merge_opts = opts.merge.clone();
    if merge_opts.expected_markers == 0 {
        merge_opts.expected_markers = reference.map_or(set.markers.len(), |r| r.labels.len());
    }
    let (mut take, merge) = merge_trajectories(raw, &merge_opts);
    let mut fill = fill_gaps(&mut take, &opts.fill);
    let mut unresolved: Vec<String> = merge.unresolved.clone();
    unresolved.extend(fill.unresolved.iter().map(|g| {
        format!(
            "gap in {} frames {}..={}: {}",
            g.marker, g.first_frame, g.last_frame, g.reason
        )
    }));

    let labels = match reference {
        Some(r) => {
            let labelling = label_take(&take, r, set, &opts.label)?;
            rename_fills(&mut fill, &take.labels, &labelling);
            take = apply_labels(&take, &labelling, r);
            unresolved.extend(labelling.unresolved.iter().map(|u| format!("label: {u}")));
            Some(labelling)
        }
        None => {
            let missing = set.missing_from(&take);
            if !missing.is_empty() {
                return Err(Error::Invalid(format!(
                    "the take lacks markers of set '{}' ({}); give a neutral --reference to label it",
                    set.name,
                    missing.join(", ")
                )));
            }
            None
        }
    };
    let labelled = take.clone();

    let filter = opts
        .lowpass
        .map(|(order, wn)| lowpass_take(&mut take, order, wn));

    let (head_track, reference_frame, residual) = if opts.remove_head_motion {
        let rigid = rigid_indices(&take, set)?;
        // The pose is fitted to measured samples only, each run low-passed on its own: filtered
        // across a gap, a fill (moved with its neighbours' expression) would leak into the
        // measured samples beside it.
        let mut measured_rigid = labelled.clone();
        for f in 0..measured_rigid.frames() {
            for &m in &rigid {
                if !matches!(
                    measured_rigid.provenance(f, m),
                    Provenance::Measured | Provenance::Merged
                ) {
                    measured_rigid.set(f, m, None, Provenance::Missing);
                }
            }
        }
        if let Some((order, wn)) = opts.lowpass {
            lowpass_take(&mut measured_rigid, order, wn);
        }
        let (mut track, reference_frame) = head_motion(
            &measured_rigid,
            &rigid,
            reference,
            opts.reference_search_every.max(1),
        )?;
        if let Some((order, wn)) = opts.lowpass {
            smooth_head_track(&mut track, order, wn);
        }
        take = stabilise(&take, &track);
        let missing = track.frames.iter().filter(|t| t.is_none()).count();
        if missing > 0 {
            unresolved.push(format!(
                "head motion: {missing} frames lack 3 rigid markers and were not stabilised"
            ));
        }
        let residual = track.residual_m.clone();
        (Some(track), Some(reference_frame), residual)
    } else {
        (None, None, Vec::new())
    };

    let report = CleanReport {
        markers_in: raw.markers(),
        markers_out: take.markers(),
        frames: take.frames(),
        merge,
        fill,
        labels,
        filter,
        reference_frame,
        head_motion_residual_m: residual,
        unresolved,
    };
    Ok(CleanResult {
        take,
        labelled,
        head_track,
        report,
    })
}

/// The rigid head motion (thesis §7.3.2). A gap fill of a rigid marker is derived from its
/// neighbours' motion, expression included, so it would bias the head pose: frames with every
/// rigid marker measured are fitted directly; the others are carried from those anchor frames.
fn head_motion(
    take: &Take,
    rigid: &[usize],
    reference: Option<&Reference>,
    every: usize,
) -> Result<(HeadTrack, usize)> {
    const FILLED_WEIGHT: f64 = 0.05;
    let measured = |f: usize, m: usize| {
        matches!(
            take.provenance(f, m),
            Provenance::Measured | Provenance::Merged | Provenance::Filtered
        )
    };
    let mut only_measured = take.clone();
    for f in 0..take.frames() {
        for &m in rigid {
            if !measured(f, m) {
                only_measured.set(f, m, None, Provenance::Missing);
            }
        }
    }
    let reference_frame = match reference {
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
                    Error::Invalid("the reference lacks a rigid marker of the take".into())
                })?;
            best_reference_frame(&only_measured, rigid, &neutral, every)
                .or_else(|| best_reference_frame(take, rigid, &neutral, every))
                .map(|(f, _)| f)
        }
        None => (0..take.frames())
            .find(|&f| rigid.iter().all(|&m| measured(f, m)))
            .or_else(|| {
                (0..take.frames()).find(|&f| rigid.iter().all(|&m| !take.is_missing(f, m)))
            }),
    }
    .ok_or_else(|| {
        Error::Invalid(
            "no frame has all rigid markers present, so no reference frame for the head motion"
                .into(),
        )
    })?;
    let mut track = estimate_head_motion(take, rigid, reference_frame)?;
    // Anchors: frames whose rigid markers are all measured; their full fits are trusted.
    let anchor: Vec<bool> = (0..take.frames())
        .map(|f| rigid.iter().all(|&m| measured(f, m)))
        .collect();
    let from: Vec<DVec3> = rigid
        .iter()
        .map(|&m| DVec3::from(take.position(reference_frame, m)))
        .collect();
    let mut previous: Option<usize> = None;
    let next_anchor: Vec<Option<usize>> = {
        let mut next = vec![None; take.frames()];
        let mut n = None;
        for f in (0..take.frames()).rev() {
            if anchor[f] {
                n = Some(f);
            }
            next[f] = n;
        }
        next
    };
    for f in 0..take.frames() {
        if anchor[f] {
            previous = Some(f);
            continue;
        }
        // Between anchors the pose is carried from the nearest anchors by the motion of the
        // rigid markers measured on both frames: over a short span their non-rigid (expression)
        // change is far smaller than against a distant reference frame. Both ends are blended
        // by time, as the gap fill does.
        let carried = |a: usize| -> Option<RigidTransform> {
            let shared: Vec<usize> = rigid
                .iter()
                .copied()
                .filter(|&m| measured(f, m) && measured(a, m))
                .collect();
            let src: Vec<DVec3> = shared
                .iter()
                .map(|&m| DVec3::from(take.position(a, m)))
                .collect();
            let dst: Vec<DVec3> = shared
                .iter()
                .map(|&m| DVec3::from(take.position(f, m)))
                .collect();
            Some(kabsch(&src, &dst)?.compose(&track.frames[a]?))
        };
        let blended = match (
            previous.and_then(|a| carried(a).map(|t| (a, t))),
            next_anchor[f].and_then(|b| carried(b).map(|t| (b, t))),
        ) {
            (Some((a, ta)), Some((b, tb))) => {
                let w = (f - a) as f64 / (b - a) as f64;
                Some(RigidTransform {
                    rotation: ta.rotation.slerp(tb.rotation, w).normalize(),
                    translation: ta.translation.lerp(tb.translation, w),
                })
            }
            (Some((_, t)), None) | (None, Some((_, t))) => Some(t),
            (None, None) => None,
        };
        let fit = blended.or_else(|| {
            // Fewer than three rigid markers measured: all of them, fills weighted down.
            let (mut src, mut dst, mut w) = (Vec::new(), Vec::new(), Vec::new());
            for (i, &m) in rigid.iter().enumerate() {
                let p = DVec3::from(take.position(f, m));
                if p.is_finite() && from[i].is_finite() {
                    src.push(from[i]);
                    dst.push(p);
                    w.push(if measured(f, m) { 1.0 } else { FILLED_WEIGHT });
                }
            }
            kabsch_weighted(&src, &dst, &w)
        });
        if let Some(t) = fit {
            track.frames[f] = Some(t);
            let pts: Vec<(DVec3, DVec3)> = rigid
                .iter()
                .enumerate()
                .map(|(i, &m)| (from[i], DVec3::from(take.position(f, m))))
                .filter(|(a, b)| a.is_finite() && b.is_finite())
                .collect();
            let ss: f64 = pts
                .iter()
                .map(|(a, b)| (t.apply(*a) - *b).length_squared())
                .sum();
            track.residual_m[f] = Some((ss / pts.len().max(1) as f64).sqrt());
        }
    }
    Ok((track, reference_frame))
}

/// Low-passes the head track (quaternion kept in one hemisphere, then renormalised) with the
/// take's Butterworth: the pose is as smooth as the markers it was fitted to, and single frames
/// with several filled rigid markers stop standing out.
fn smooth_head_track(track: &mut HeadTrack, order: usize, wn: f64) {
    let (b, a) = butter_lowpass(order, wn);
    let frames: Vec<usize> = (0..track.frames.len())
        .filter(|&f| track.frames[f].is_some())
        .collect();
    // Only a gap-free track is smoothed: filtering across missing poses would invent them.
    if frames.len() != track.frames.len() || b.is_empty() {
        return;
    }
    let mut q: Vec<[f64; 7]> = Vec::with_capacity(frames.len());
    let mut prev = glam::DQuat::IDENTITY;
    for t in track.frames.iter().flatten() {
        let r = if t.rotation.dot(prev) < 0.0 {
            -t.rotation
        } else {
            t.rotation
        };
        prev = r;
        q.push([
            r.x,
            r.y,
            r.z,
            r.w,
            t.translation.x,
            t.translation.y,
            t.translation.z,
        ]);
    }
    let mut out = q.clone();
    for c in 0..7 {
        let series: Vec<f64> = q.iter().map(|v| v[c]).collect();
        let Some(smooth) = filtfilt(&b, &a, &series) else {
            return;
        };
        for (o, v) in out.iter_mut().zip(smooth) {
            o[c] = v;
        }
    }
    for (t, v) in track.frames.iter_mut().flatten().zip(out) {
        t.rotation = glam::DQuat::from_xyzw(v[0], v[1], v[2], v[3]).normalize();
        t.translation = DVec3::new(v[4], v[5], v[6]);
    }
}

/// Fills were recorded under the raw names; report them under the labels given since.
fn rename_fills(fill: &mut FillReport, old_labels: &[String], labelling: &Labelling) {
    let renamed = |old: &str| -> Option<String> {
        let i = old_labels.iter().position(|l| l == old)?;
        labelling.names.get(i).cloned().flatten()
    };
    for f in &mut fill.fills {
        if let Some(new) = renamed(&f.marker) {
            f.marker = new;
        }
        for n in &mut f.neighbours {
            if let Some(new) = renamed(n) {
                *n = new;
            }
        }
    }
    for g in &mut fill.unresolved {
        if let Some(new) = renamed(&g.marker) {
            g.marker = new;
        }
    }
}

/// Indices of the set's rigid markers in `take`; an error naming what is missing when fewer
/// than three are there.
pub fn rigid_indices(take: &Take, set: &MarkerSet) -> Result<Vec<usize>> {
    let names: Vec<&str> = set.rigid_markers().collect();
    let found: Vec<usize> = names.iter().filter_map(|n| take.marker_index(n)).collect();
    if found.len() < 3 {
        let missing: Vec<&str> = names
            .iter()
            .copied()
            .filter(|n| take.marker_index(n).is_none())
            .collect();
        return Err(Error::Invalid(format!(
            "head motion needs 3 rigid markers; set '{}' marks {} rigid and the take lacks {}",
            set.name,
            names.len(),
            if missing.is_empty() {
                "none, but the set marks too few".to_string()
            } else {
                missing.join(", ")
            }
        )));
    }
    Ok(found)
}
