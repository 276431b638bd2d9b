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
use super::merge_events::{compare, list_events, Candidate};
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
    let (frames, markers) = (raw.frames(), raw.markers());
    let mut report = MergeReport {
        markers_in: markers,
        markers_out: markers,
        merges: Vec::new(),
        erased: Vec::new(),
        unresolved: Vec::new(),
    };
    if frames == 0 || markers == 0 {
        return (raw.clone(), report);
    }
    let present = |f: usize, m: usize| !raw.is_missing(f, m);

    // One track per non-empty raw marker; its runs are the raw marker's runs.
    let mut tracks: Vec<Track> = Vec::new();
    let mut track_of = vec![usize::MAX; markers];
    let mut first_raw = vec![usize::MAX; markers];
    for m in 0..markers {
        let mut runs = Vec::new();
        let mut start = None;
        for f in 0..frames {
            match (present(f, m), start) {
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
            report.erased.push(raw.labels[m].clone());
            continue;
        }
        first_raw[m] = runs[0].0;
        track_of[m] = tracks.len();
        tracks.push(Track {
            members: vec![m],
            runs,
            alive: true,
        });
    }
    // Raw markers present per frame, fixed; tracks are found through `track_of`.
    let on_frame: Vec<Vec<usize>> = (0..frames)
        .map(|f| (0..markers).filter(|&m| present(f, m)).collect())
        .collect();
    let mut criteria = opts.criteria.clone();
    criteria.retain(|c| c.is_finite());
    criteria.sort_by(|a, b| b.total_cmp(a));
    // Last resort while the stop criterion is unmet: a fast marker (a brow raise) outruns its
    // neighbours over a long gap and fails 85 %; the thesis leaves it to manual revision. The
    // record's criterion says which merges were taken this way.
    if opts.expected_markers > 0 && criteria.last().is_some_and(|&c| c > LAST_RESORT_FRACTION) {
        criteria.push(LAST_RESORT_FRACTION);
    }
    let first_frame = |t: &Track| t.runs[0].0;
    let earliest = |t: &Track| {
        t.members
            .iter()
            .copied()
            .min_by_key(|&m| (first_raw[m], m))
            .expect("a track has at least one member")
    };
    let name = |t: &Track| raw.labels[earliest(t)].clone();
    let mut alive = tracks.len();
    let done = |alive: usize| opts.expected_markers > 0 && alive <= opts.expected_markers;

    // Rounds: list events, score all candidates, merge the best ones of the strictest level
    // that has any, and start over (merged tracks give better references next round).
    while !done(alive) && !criteria.is_empty() {
        let (vanish, appear) = list_events(raw, &tracks, &track_of, &on_frame, frames);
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
                if let Some(c) = compare(v, a, raw.rate_hz, opts, &criteria) {
                    if disjoint(&tracks[v.track].runs, &tracks[a.track].runs) {
                        candidates.push(Candidate {
                            vanish: vi,
                            appear: ai,
                            ..c
                        });
                    }
                }
            }
        }
        // Drop a candidate that another one for the same event beats on both gap and
        // agreement: a long gap must not steal a marker from its own recent vanish.
        let gap = |c: &Candidate| appear[c.appear].frame - vanish[c.vanish].frame;
        let beaten = |c: &Candidate| {
            candidates.iter().any(|d| {
                (d.appear == c.appear || d.vanish == c.vanish)
                    && gap(d) < gap(c)
                    && d.score < c.score
            })
        };
        let keep: Vec<bool> = candidates.iter().map(|c| !beaten(c)).collect();
        let mut keep = keep.into_iter();
        candidates.retain(|_| keep.next().unwrap_or(false));
        let Some(level) = candidates.iter().map(|c| c.level).min() else {
            break;
        };
        candidates.retain(|c| c.level == level);
        // Within a level, the smallest mean disagreement first.
        candidates.sort_by(|a, b| a.score.total_cmp(&b.score));
        // Each track takes part in one merge per round, so the scores stay valid.
        let mut used = vec![false; tracks.len()];
        for c in &candidates {
            if done(alive) {
                break;
            }
            let (ta, tb) = (vanish[c.vanish].track, appear[c.appear].track);
            if used[ta] || used[tb] {
                continue;
            }
            used[ta] = true;
            used[tb] = true;
            report.merges.push(MergeRecord {
                into: name(&tracks[ta]),
                from: name(&tracks[tb]),
                at_frame: appear[c.appear].frame,
                criterion: criteria[level],
                match_fraction: c.fraction,
            });
            absorb(&mut tracks, &mut track_of, ta, tb);
            alive -= 1;
        }
    }

    // With a stop criterion, fragments still left over go into the track whose gap they fit
    // best (no overlap, the path continuous at every junction): what the neighbourhood rounds
    // could not decide, e.g. a marker back after a dropout that overlapped its neighbours' own.
    while opts.expected_markers > 0 && !done(alive) {
        let best = best_gap_fit(&tracks, raw);
        let Some((cost, ta, tb)) = best else {
            break;
        };
        report.merges.push(MergeRecord {
            into: name(&tracks[ta]),
            from: name(&tracks[tb]),
            at_frame: tracks[tb].runs[0].0,
            criterion: 0.0,
            match_fraction: 1.0 - cost,
        });
        absorb(&mut tracks, &mut track_of, ta, tb);
        alive -= 1;
    }

    // Output: one marker per live track, by first appearance, named after its earliest part.
    let mut order: Vec<usize> = (0..tracks.len()).filter(|&t| tracks[t].alive).collect();
    order.sort_by_key(|&t| (first_frame(&tracks[t]), tracks[t].members[0]));
    let labels: Vec<String> = order.iter().map(|&t| name(&tracks[t])).collect();
    let out_markers = order.len();
    let mut positions = vec![[f64::NAN; 3]; frames * out_markers];
    let mut base = vec![usize::MAX; out_markers];
    for (o, &t) in order.iter().enumerate() {
        base[o] = earliest(&tracks[t]);
        for &m in &tracks[t].members {
            if m != base[o] {
                report.erased.push(raw.labels[m].clone());
            }
        }
    }
    for (o, &t) in order.iter().enumerate() {
        for &m in &tracks[t].members {
            for f in 0..frames {
                if present(f, m) {
                    positions[f * out_markers + o] = raw.position(f, m);
                }
            }
        }
    }
    let mut out = Take::new(labels, raw.rate_hz, positions).expect("shape kept from a take");
    out.first_frame = raw.first_frame;
    out.source_units = raw.source_units;
    for (o, &t) in order.iter().enumerate() {
        for &m in &tracks[t].members {
            for f in 0..frames {
                if !present(f, m) {
                    continue;
                }
                let p = raw.position(f, m);
                let prov = if m == base[o] {
                    raw.provenance(f, m)
                } else {
                    Provenance::Merged
                };
                if prov != Provenance::Measured {
                    out.set(f, o, Some(p), prov);
                }
            }
        }
    }
    report.markers_out = out_markers;
    if opts.expected_markers > 0 && out_markers != opts.expected_markers {
        report.unresolved.push(format!(
            "expected {} markers, {} remain",
            opts.expected_markers, out_markers
        ));
    }
    (out, report)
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
