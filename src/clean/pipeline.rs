//! The cleaning pipeline (thesis §7.3) from a raw take to a clean, labelled, head-stabilised one:
//! merge re-registered trajectories → take out spikes → fill gaps → label against the neutral
//! reference → low-pass → estimate and remove the rigid head motion.
//!
//! Labelling comes before the head motion here (the thesis does it after): the rigid markers
//! are only known by name once the trajectories are labelled, and the labeller aligns each frame
//! to the reference itself, so it needs no stabilised input.

use super::filter::{lowpass_take, FilterReport};
use super::gaps::{fill_gaps, FillOptions, FillReport};
use super::head::head_motion;
use super::integrity::{check_labels, IntegrityOptions, IntegrityReport};
use super::label::{apply_labels, label_take, LabelOptions, Labelling, Reference};
use super::merge::{merge_trajectories, MergeOptions, MergeReport};
use super::rigid::{stabilise, HeadTrack};
use super::spikes::{remove_spikes, SpikeOptions, SpikeReport};
use crate::error::{Error, Result};
use crate::markerset::MarkerSet;
use crate::mocap::Take;
use serde::{Deserialize, Serialize};

/// Options of [`clean_take`], one set per pipeline step.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CleanOptions {
    /// Merging of re-registered trajectories.
    pub merge: MergeOptions,
    /// Exchanged, frozen and copied stretches repaired after merging; None keeps them.
    #[serde(default = "default_integrity")]
    pub integrity: Option<IntegrityOptions>,
    /// Spikes taken out before gap filling; None keeps every sample.
    #[serde(default = "default_spikes")]
    pub spikes: Option<SpikeOptions>,
    /// Gap filling.
    pub fill: FillOptions,
    /// Labelling against the neutral reference.
    pub label: LabelOptions,
    /// Butterworth order and normalised cut-off (default 2, 0.08); None skips the low-pass.
    pub lowpass: Option<(usize, f64)>,
    /// Estimate and remove the rigid head motion.
    pub remove_head_motion: bool,
    /// Frames searched for the reference frame: every Nth.
    pub reference_search_every: usize,
}

fn default_integrity() -> Option<IntegrityOptions> {
    Some(IntegrityOptions::default())
}

fn default_spikes() -> Option<SpikeOptions> {
    Some(SpikeOptions::default())
}

impl Default for CleanOptions {
    fn default() -> Self {
        CleanOptions {
            merge: MergeOptions::default(),
            integrity: default_integrity(),
            spikes: default_spikes(),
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
    /// Markers in the raw take.
    pub markers_in: usize,
    /// Markers in the clean take.
    pub markers_out: usize,
    /// Frames of the take.
    pub frames: usize,
    /// What merging did.
    pub merge: MergeReport,
    /// The stretches exchanged back or made missing (marker names after labelling).
    pub integrity: IntegrityReport,
    /// The spikes taken out (marker names after labelling).
    pub spikes: SpikeReport,
    /// What gap filling did (marker names after labelling).
    pub fill: FillReport,
    /// What labelling did; `None` without a reference.
    pub labels: Option<Labelling>,
    /// What the low-pass did; `None` when it was skipped.
    pub filter: Option<FilterReport>,
    /// The frame the head motion is referred to (0-based); `None` when it was not removed.
    pub reference_frame: Option<usize>,
    /// RMS residual of the rigid fit per frame, metres (null where no fit was possible).
    pub head_motion_residual_m: Vec<Option<f64>>,
    /// What the pipeline could not resolve; empty for a fully cleaned take.
    pub unresolved: Vec<String>,
}

/// What [`clean_take`] returns: the clean take, its labelled stage and the head track.
pub struct CleanResult {
    /// The clean take: labelled, filled, filtered and (unless switched off) head-stabilised.
    pub take: Take,
    /// After merging, filling and labelling, before filtering and stabilisation: raw sample
    /// values are untouched here, which is what ground-truth checks compare against.
    pub labelled: Take,
    /// The rigid head motion removed; `None` when it was not estimated.
    pub head_track: Option<HeadTrack>,
    /// What the pipeline decided.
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
    if raw.frames() == 0 {
        return Err(Error::invalid_field(
            "clean",
            "frames",
            "the take has no frames: nothing to clean",
        ));
    }
    let mut merge_opts = opts.merge.clone();
    if merge_opts.expected_markers == 0 {
        merge_opts.expected_markers = reference.map_or(set.markers.len(), |r| r.labels.len());
    }
    let (mut take, merge) = merge_trajectories(raw, &merge_opts);
    let mut integrity = opts
        .integrity
        .as_ref()
        .map(|o| check_labels(&mut take, o))
        .unwrap_or_default();
    let mut spikes = opts
        .spikes
        .as_ref()
        .map(|o| remove_spikes(&mut take, o))
        .unwrap_or_default();
    let mut fill = fill_gaps(&mut take, &opts.fill);
    let mut unresolved: Vec<String> = merge.unresolved.clone();
    unresolved.extend(integrity.unresolved.iter().cloned());
    unresolved.extend(fill.unresolved.iter().map(|g| {
        format!(
            "gap in {} frames {}..={}: {}",
            g.marker, g.first_frame, g.last_frame, g.reason
        )
    }));

    let labels = match reference {
        Some(r) => Some(relabel(
            &mut take,
            r,
            set,
            opts,
            (&mut fill, &mut spikes, &mut integrity),
            &mut unresolved,
        )?),
        None => {
            named_as_set(&take, set)?;
            None
        }
    };
    let labelled = take.clone();

    let filter = opts
        .lowpass
        .map(|(order, wn)| lowpass_take(&mut take, order, wn));

    let (head_track, reference_frame, residual) = if opts.remove_head_motion {
        let (track, reference_frame) =
            remove_head_motion(&mut take, &labelled, set, reference, opts, &mut unresolved)?;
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
        integrity,
        spikes,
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

/// The labelling step: the take's trajectories named after the reference's markers (the
/// reports renamed with them), refused when fewer than half of them are found.
fn relabel(
    take: &mut Take,
    r: &Reference,
    set: &MarkerSet,
    opts: &CleanOptions,
    (fill, spikes, integrity): (&mut FillReport, &mut SpikeReport, &mut IntegrityReport),
    unresolved: &mut Vec<String>,
) -> Result<Labelling> {
    let labelling = label_take(take, r, set, &opts.label)?;
    // A take of another marker set (a body take against a face reference) still names a few
    // trajectories that happen to sit where face markers would; fewer than half of the
    // reference's markers found is not this set's take.
    if 2 * labelling.hits.len() < r.labels.len() {
        return Err(Error::invalid_field(
            "clean",
            "reference",
            format!(
                "only {} of the reference's {} markers were found in the take{}: it does \
                 not look like a take of this marker set",
                labelling.hits.len(),
                r.labels.len(),
                match labelling.hits.is_empty() {
                    true => String::new(),
                    false => format!(
                        " ({})",
                        labelling
                            .hits
                            .iter()
                            .map(|h| format!("{} as {}", h.marker, h.label))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                }
            ),
        ));
    }
    rename_reports(fill, spikes, integrity, &take.labels, &labelling);
    *take = apply_labels(take, &labelling, r);
    unresolved.extend(labelling.unresolved.iter().map(|u| format!("label: {u}")));
    Ok(labelling)
}

/// Without a reference the take must already carry the set's names.
fn named_as_set(take: &Take, set: &MarkerSet) -> Result<()> {
    let missing = set.missing_from(take);
    if missing.is_empty() {
        return Ok(());
    }
    Err(Error::invalid(
        "clean",
        format!(
            "the take lacks markers of set '{}' ({}); give a neutral --reference to label it",
            set.name,
            missing.join(", ")
        ),
    ))
}

/// The stabilisation step: the head motion estimated from the labelled take's rigid markers
/// and removed from `take`; the track and its reference frame.
fn remove_head_motion(
    take: &mut Take,
    labelled: &Take,
    set: &MarkerSet,
    reference: Option<&Reference>,
    opts: &CleanOptions,
    unresolved: &mut Vec<String>,
) -> Result<(HeadTrack, usize)> {
    let rigid = rigid_indices(take, set)?;
    let (track, reference_frame) = head_motion(
        labelled,
        &rigid,
        reference,
        opts.reference_search_every.max(1),
        opts.lowpass,
    )?;
    *take = stabilise(take, &track);
    let missing = track.frames.iter().filter(|t| t.is_none()).count();
    if missing > 0 {
        unresolved.push(format!(
            "head motion: {missing} frames lack 3 rigid markers and were not stabilised"
        ));
    }
    Ok((track, reference_frame))
}

/// Fills and spikes were recorded under the raw names; report them under the labels given
/// since.
fn rename_reports(
    fill: &mut FillReport,
    spikes: &mut SpikeReport,
    integrity: &mut IntegrityReport,
    old_labels: &[String],
    labelling: &Labelling,
) {
    let renamed = |old: &str| -> Option<String> {
        let i = old_labels.iter().position(|l| l == old)?;
        labelling.names.get(i).cloned().flatten()
    };
    for s in &mut spikes.spikes {
        if let Some(new) = renamed(&s.marker) {
            s.marker = new;
        }
    }
    for e in &mut integrity.exchanges {
        for name in [&mut e.marker, &mut e.from] {
            if let Some(new) = renamed(name) {
                *name = new;
            }
        }
    }
    for d in &mut integrity.dropped {
        if let Some(new) = renamed(&d.marker) {
            d.marker = new;
        }
    }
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
        return Err(Error::invalid(
            "clean",
            format!(
                "head motion needs 3 rigid markers; set '{}' marks {} rigid and the take lacks {}",
                set.name,
                names.len(),
                if missing.is_empty() {
                    "none, but the set marks too few".to_string()
                } else {
                    missing.join(", ")
                }
            ),
        ));
    }
    Ok(found)
}
