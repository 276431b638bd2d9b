//! Merging of distributed marker trajectories (thesis §7.3.1).
//!
//! A Vicon-like system registers a marker that comes back after an occlusion under a new name
//! (§7.2), so one face marker's motion is spread over several raw markers. We list the
//! "motion to zero" (vanish) and "zero to motion" (appear) events, compare the distances of the
//! vanishing and the appearing marker to reference markers seen at both frames (the thesis'
//! neighbourhood distance matrices), and glue the best matches at 95 %, then 90 %, then 85 %
//! agreement until the marker set's count is reached. Emptied markers are erased.
//!
//! Made robust against the thesis' version: references are chosen per candidate pair (markers
//! present at both frames, nearest first) instead of markers tracked through the whole take,
//! which rarely exist with many dropouts; the tolerance grows with the gap because faces move;
//! candidates compete globally, best first, instead of first come first served.

use super::gap_fit::best_gap_fit;
use super::merge_events::{compare, list_events, Candidate, Event};
use crate::mocap::{Provenance, Take};

/// Match fraction accepted after all criteria when markers are still too many.
const LAST_RESORT_FRACTION: f64 = 0.5;
/// Options of [`merge_trajectories`].
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct MergeOptions {
    /// The marker set's count: merging stops when no more markers than this remain
    /// (thesis "stop criterion"). 0: no stop criterion, merge until nothing matches.
    pub expected_markers: usize,
    /// First guess (thesis: "magnitude < 10"): how far the appearing marker may be from where
    /// the vanished one is expected, in metres; grows with the gap.
    pub candidate_radius_m: f64,
    /// A neighbourhood distance "matches" when it agrees within this, in metres; grows with
    /// the gap.
    pub distance_tolerance_m: f64,
    /// Match fractions, strictest first (thesis: 95 %, 90 %, 85 %).
    pub criteria: Vec<f64>,
    /// Fewer references than this: no stable comparison (thesis: "at least three").
    pub min_reference_markers: usize,
}

impl Default for MergeOptions {
    fn default() -> Self {
        MergeOptions {
            expected_markers: 0,
            candidate_radius_m: 0.01,
            distance_tolerance_m: 0.002,
            criteria: vec![0.95, 0.90, 0.85],
            min_reference_markers: 3,
        }
    }
}

/// One merge: the trajectory `from` continued the trajectory `into` at frame `at_frame`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MergeRecord {
    /// Label of the trajectory that continues.
    pub into: String,
    /// Label of the trajectory merged into it (erased afterwards).
    pub from: String,
    /// 0-based frame where `from` appeared.
    pub at_frame: usize,
    /// The criterion level the merge passed.
    pub criterion: f64,
    /// Share of reference distances that agreed.
    pub match_fraction: f64,
}

/// What [`merge_trajectories`] did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MergeReport {
    /// Number of raw markers in the take.
    pub markers_in: usize,
    /// Number of markers after merging and erasing.
    pub markers_out: usize,
    /// Every merge made, in order.
    pub merges: Vec<MergeRecord>,
    /// Raw markers emptied by merging, or empty from the start, and dropped.
    pub erased: Vec<String>,
    /// Problems left, e.g. "expected 41 markers, 43 remain".
    pub unresolved: Vec<String>,
}

/// A merged trajectory: raw markers that never overlap in time, and its runs of presence.
pub(super) struct Track {
    pub(super) members: Vec<usize>,
    /// Inclusive frame ranges, sorted, not touching.
    pub(super) runs: Vec<(usize, usize)>,
    pub(super) alive: bool,
}

/// Merges re-registered trajectories of `raw` (thesis §7.3.1). Measured samples are never
/// overwritten; samples taken over from another raw marker get [`Provenance::Merged`].
/// Output markers keep the name of their earliest raw marker and are ordered by first
/// appearance.
pub fn merge_trajectories(raw: &Take, opts: &MergeOptions) -> (Take, MergeReport) {
    let markers = raw.markers();
    let mut report = MergeReport {
        markers_in: markers,
        markers_out: markers,
        merges: Vec::new(),
        erased: Vec::new(),
        unresolved: Vec::new(),
    };
    if raw.frames() == 0 || markers == 0 {
        return (raw.clone(), report);
    }
    let mut tracks = Tracks::of_raw(raw, &mut report.erased);
    neighbourhood_rounds(raw, opts, &mut tracks, &mut report.merges);
    gap_fit_rounds(raw, opts, &mut tracks, &mut report.merges);
    let out = tracks.into_take(raw, &mut report.erased);
    report.markers_out = out.markers();
    if opts.expected_markers > 0 && out.markers() != opts.expected_markers {
        report.unresolved.push(format!(
            "expected {} markers, {} remain",
            opts.expected_markers,
            out.markers()
        ));
    }
    (out, report)
}

/// The criteria, strictest first, with the last resort appended: a fast marker (a brow raise)
/// outruns its neighbours over a long gap and fails 85 %, which the thesis leaves to manual
/// revision. The record's criterion says which merges were taken this way.
fn merge_criteria(opts: &MergeOptions) -> Vec<f64> {
    let mut criteria = opts.criteria.clone();
    criteria.retain(|c| c.is_finite());
    criteria.sort_by(|a, b| b.total_cmp(a));
    if opts.expected_markers > 0 && criteria.last().is_some_and(|&c| c > LAST_RESORT_FRACTION) {
        criteria.push(LAST_RESORT_FRACTION);
    }
    criteria
}

/// The neighbourhood rounds: list events, score all candidates, merge the best ones of the
/// strictest level that has any, and start over (merged tracks give better references next
/// round).
fn neighbourhood_rounds(
    raw: &Take,
    opts: &MergeOptions,
    tracks: &mut Tracks,
    merges: &mut Vec<MergeRecord>,
) {
    let criteria = merge_criteria(opts);
    let frames = raw.frames();
    // Raw markers present per frame, fixed; tracks are found through `track_of`.
    let on_frame: Vec<Vec<usize>> = (0..frames)
        .map(|f| {
            (0..raw.markers())
                .filter(|&m| !raw.is_missing(f, m))
                .collect()
        })
        .collect();
    while !tracks.done(opts) && !criteria.is_empty() {
        let (vanish, appear) = list_events(raw, &tracks.all, &tracks.track_of, &on_frame, frames);
        let candidates = round_candidates(raw, opts, &criteria, tracks, &vanish, &appear);
        if candidates.is_empty() {
            break;
        }
        // Each track takes part in one merge per round, so the scores stay valid.
        let mut used = vec![false; tracks.all.len()];
        for c in &candidates {
            if tracks.done(opts) {
                break;
            }
            let (ta, tb) = (vanish[c.vanish].track, appear[c.appear].track);
            if used[ta] || used[tb] {
                continue;
            }
            used[ta] = true;
            used[tb] = true;
            let at = appear[c.appear].frame;
            merges.push(tracks.merge(raw, ta, tb, at, criteria[c.level], c.fraction));
        }
    }
}

/// One round's merges to try, best first: every vanish paired with each track appearing in
/// its gap, those beaten by another for the same event on both gap and agreement dropped (a
/// long gap must not steal a marker from its own recent vanish), and of the rest those of
/// the strictest level, by mean disagreement.
fn round_candidates(
    raw: &Take,
    opts: &MergeOptions,
    criteria: &[f64],
    tracks: &Tracks,
    vanish: &[Event],
    appear: &[Event],
) -> Vec<Candidate> {
    let mut candidates = Vec::new();
    for (vi, v) in vanish.iter().enumerate() {
        let start = appear.partition_point(|a| a.frame <= v.frame);
        for (ai, a) in appear.iter().enumerate().skip(start) {
            if a.frame >= v.next_start {
                break; // A itself is back before B appears: not this gap.
            }
            if a.track == v.track || a.prev_end.is_some_and(|e| e >= v.frame) {
                continue;
            }
            if let Some(c) = compare(v, a, raw.rate_hz, opts, criteria) {
                if disjoint(&tracks.all[v.track].runs, &tracks.all[a.track].runs) {
                    candidates.push(Candidate {
                        vanish: vi,
                        appear: ai,
                        ..c
                    });
                }
            }
        }
    }
    let gap = |c: &Candidate| appear[c.appear].frame - vanish[c.vanish].frame;
    let beaten = |c: &Candidate| {
        candidates.iter().any(|d| {
            (d.appear == c.appear || d.vanish == c.vanish) && gap(d) < gap(c) && d.score < c.score
        })
    };
    let keep: Vec<bool> = candidates.iter().map(|c| !beaten(c)).collect();
    let mut keep = keep.into_iter();
    candidates.retain(|_| keep.next().unwrap_or(false));
    let Some(level) = candidates.iter().map(|c| c.level).min() else {
        return candidates;
    };
    candidates.retain(|c| c.level == level);
    candidates.sort_by(|a, b| a.score.total_cmp(&b.score));
    candidates
}

/// With a stop criterion, fragments still left over go into the track whose gap they fit best
/// (no overlap, the path continuous at every junction): what the neighbourhood rounds could
/// not decide, e.g. a marker back after a dropout that overlapped its neighbours' own.
fn gap_fit_rounds(
    raw: &Take,
    opts: &MergeOptions,
    tracks: &mut Tracks,
    merges: &mut Vec<MergeRecord>,
) {
    while opts.expected_markers > 0 && !tracks.done(opts) {
        let Some((cost, ta, tb)) = best_gap_fit(&tracks.all, raw) else {
            break;
        };
        let at = tracks.all[tb].runs[0].0;
        merges.push(tracks.merge(raw, ta, tb, at, 0.0, 1.0 - cost));
    }
}

/// The tracks being merged, with which track holds each raw marker.
struct Tracks {
    all: Vec<Track>,
    /// Track of each raw marker (`usize::MAX` for an empty one).
    track_of: Vec<usize>,
    /// First frame of each raw marker.
    first_raw: Vec<usize>,
    /// Tracks still alive.
    alive: usize,
}

impl Tracks {
    /// One track per non-empty raw marker, its runs the raw marker's; empty ones are erased.
    fn of_raw(raw: &Take, erased: &mut Vec<String>) -> Tracks {
        let (frames, markers) = (raw.frames(), raw.markers());
        let mut tracks = Tracks {
            all: Vec::new(),
            track_of: vec![usize::MAX; markers],
            first_raw: vec![usize::MAX; markers],
            alive: 0,
        };
        for m in 0..markers {
            let mut runs = Vec::new();
            let mut start = None;
            for f in 0..frames {
                match (!raw.is_missing(f, m), start) {
                    (true, None) => start = Some(f),
                    (false, Some(s)) => {
                        runs.push((s, f - 1));
                        start = None;
                    }
                    _ => {}
                }
            }
            if let Some(s) = start {
                runs.push((s, frames - 1));
            }
            if runs.is_empty() {
                erased.push(raw.labels[m].clone());
                continue;
            }
            tracks.first_raw[m] = runs[0].0;
            tracks.track_of[m] = tracks.all.len();
            tracks.all.push(Track {
                members: vec![m],
                runs,
                alive: true,
            });
        }
        tracks.alive = tracks.all.len();
        tracks
    }

    /// Whether the stop criterion is met.
    fn done(&self, opts: &MergeOptions) -> bool {
        opts.expected_markers > 0 && self.alive <= opts.expected_markers
    }

    /// The raw marker that appears first in track `t`.
    fn earliest(&self, t: usize) -> usize {
        self.all[t]
            .members
            .iter()
            .copied()
            .min_by_key(|&m| (self.first_raw[m], m))
            .expect("a track has at least one member")
    }

    /// Track `tb` glued into `ta`, as the record says.
    fn merge(
        &mut self,
        raw: &Take,
        ta: usize,
        tb: usize,
        at_frame: usize,
        criterion: f64,
        match_fraction: f64,
    ) -> MergeRecord {
        let record = MergeRecord {
            into: raw.labels[self.earliest(ta)].clone(),
            from: raw.labels[self.earliest(tb)].clone(),
            at_frame,
            criterion,
            match_fraction,
        };
        absorb(&mut self.all, &mut self.track_of, ta, tb);
        self.alive -= 1;
        record
    }

    /// One marker per live track, named after its earliest part and in that part's column order
    /// of the raw take (a labelled take keeps its columns, whichever are missing at its start);
    /// the other raw markers are erased.
    fn into_take(self, raw: &Take, erased: &mut Vec<String>) -> Take {
        let frames = raw.frames();
        let mut order: Vec<usize> = (0..self.all.len()).filter(|&t| self.all[t].alive).collect();
        order.sort_by_key(|&t| self.earliest(t));
        let base: Vec<usize> = order.iter().map(|&t| self.earliest(t)).collect();
        let labels: Vec<String> = base.iter().map(|&m| raw.labels[m].clone()).collect();
        let out_markers = order.len();
        for (o, &t) in order.iter().enumerate() {
            for &m in self.all[t].members.iter().filter(|&&m| m != base[o]) {
                erased.push(raw.labels[m].clone());
            }
        }
        let mut positions = vec![[f64::NAN; 3]; frames * out_markers];
        for (o, &t) in order.iter().enumerate() {
            for &m in &self.all[t].members {
                for f in (0..frames).filter(|&f| !raw.is_missing(f, m)) {
                    positions[f * out_markers + o] = raw.position(f, m);
                }
            }
        }
        let mut out = Take::new(labels, raw.rate_hz, positions).expect("shape kept from a take");
        out.first_frame = raw.first_frame;
        out.source_units = raw.source_units;
        for (o, &t) in order.iter().enumerate() {
            for &m in &self.all[t].members {
                for f in (0..frames).filter(|&f| !raw.is_missing(f, m)) {
                    let prov = if m == base[o] {
                        raw.provenance(f, m)
                    } else {
                        Provenance::Merged
                    };
                    if prov != Provenance::Measured {
                        out.set(f, o, Some(raw.position(f, m)), prov);
                    }
                }
            }
        }
        out
    }
}

/// Track `tb` glued into `ta`: its raw markers and runs.
fn absorb(tracks: &mut [Track], track_of: &mut [usize], ta: usize, tb: usize) {
    let moved = std::mem::take(&mut tracks[tb].members);
    let runs = std::mem::take(&mut tracks[tb].runs);
    tracks[tb].alive = false;
    for &m in &moved {
        track_of[m] = ta;
    }
    let t = &mut tracks[ta];
    t.members.extend(moved);
    t.runs.extend(runs);
    t.runs.sort_unstable();
    t.runs = join_runs(&t.runs);
}

pub(super) fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Two sorted run lists share no frame (overlapping trajectories are never one marker).
pub(super) fn disjoint(a: &[(usize, usize)], b: &[(usize, usize)]) -> bool {
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if a[i].1 < b[j].0 {
            i += 1;
        } else if b[j].1 < a[i].0 {
            j += 1;
        } else {
            return false;
        }
    }
    true
}

/// Joins sorted runs that touch (one ends the frame before the next starts).
fn join_runs(runs: &[(usize, usize)]) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::with_capacity(runs.len());
    for &(s, e) in runs {
        match out.last_mut() {
            Some(last) if last.1 + 1 == s => last.1 = e,
            _ => out.push((s, e)),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Six references on a 3 cm grid plus raw markers of one face point at (0.015, 0.015, 0.01)
    /// drifting slowly, each present in `spans` (inclusive).
    fn take_with(spans: &[(usize, usize)], frames: usize) -> Take {
        let n = 6 + spans.len();
        let mut labels: Vec<String> = (0..6).map(|i| format!("ref{i}")).collect();
        labels.extend((0..spans.len()).map(|i| format!("raw{i}")));
        let mut p = vec![[f64::NAN; 3]; frames * n];
        for f in 0..frames {
            let drift = 1e-5 * f as f64;
            for i in 0..6 {
                p[f * n + i] = [0.03 * (i % 3) as f64 + drift, 0.03 * (i / 3) as f64, 0.0];
            }
            for (k, &(a, b)) in spans.iter().enumerate() {
                if (a..=b).contains(&f) {
                    p[f * n + 6 + k] = [0.015 + drift, 0.015, 0.01];
                }
            }
        }
        Take::new(labels, 60.0, p).unwrap()
    }

    #[test]
    fn chains_merge_into_the_earliest_name() {
        let raw = take_with(&[(40, 70), (0, 30), (80, 99)], 100);
        let (out, report) = merge_trajectories(&raw, &MergeOptions::default());
        assert_eq!(out.markers(), 7, "{report:?}");
        assert_eq!(out.labels[6], "raw1");
        assert_eq!(report.merges.len(), 2);
        assert_eq!(report.erased, vec!["raw0".to_string(), "raw2".to_string()]);
        assert_eq!(out.provenance(10, 6), Provenance::Measured);
        assert_eq!(out.provenance(50, 6), Provenance::Merged);
        assert_eq!(out.provenance(90, 6), Provenance::Merged);
        assert!(out.is_missing(35, 6));
    }

    #[test]
    fn overlapping_trajectories_are_never_merged() {
        let raw = take_with(&[(0, 50), (45, 99)], 100);
        let opts = MergeOptions {
            expected_markers: 1,
            ..MergeOptions::default()
        };
        let (out, report) = merge_trajectories(&raw, &opts);
        assert_eq!(out.markers(), 8);
        assert!(report.merges.is_empty());
        assert_eq!(report.unresolved, vec!["expected 1 markers, 8 remain"]);
    }

    #[test]
    fn too_few_references_or_too_far_do_not_merge() {
        let opts = MergeOptions {
            min_reference_markers: 7,
            ..MergeOptions::default()
        };
        let (out, _) = merge_trajectories(&take_with(&[(0, 30), (40, 99)], 100), &opts);
        assert_eq!(out.markers(), 8);
    }

    #[test]
    fn empty_and_one_frame_takes_do_not_panic() {
        let empty = Take::new(vec![], 60.0, vec![]).unwrap();
        let (out, report) = merge_trajectories(&empty, &MergeOptions::default());
        assert_eq!((out.markers(), report.markers_out), (0, 0));
        let no_frames = Take::new(vec!["a".into()], 60.0, vec![]).unwrap();
        assert_eq!(
            merge_trajectories(&no_frames, &MergeOptions::default()).0,
            no_frames
        );
        let one = take_with(&[(0, 0)], 1);
        let (out, report) = merge_trajectories(&one, &MergeOptions::default());
        assert_eq!(out, one);
        assert!(report.merges.is_empty());
        let hollow = Take::new(
            vec!["a".into(), "b".into()],
            60.0,
            vec![[0.0; 3], [f64::NAN; 3]],
        );
        let (out, report) = merge_trajectories(&hollow.unwrap(), &MergeOptions::default());
        assert_eq!(out.labels, vec!["a".to_string()]);
        assert_eq!(report.erased, vec!["b".to_string()]);
    }
}
