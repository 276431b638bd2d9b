//! The events merging works on (thesis §7.3.1): each trajectory's vanish (motion to zero) and
//! appear (zero to motion), with the markers seen around it, and the comparison of a vanish
//! with an appear by their neighbourhood distances, which `merge` ranks and glues.

use super::merge::{dist, MergeOptions, Track};
use crate::mocap::Take;

/// How many reference markers, nearest to the vanish point first, enter a comparison
/// (the thesis' gap filling also uses "3 - 10 neighbouring markers").
const MAX_REFERENCES: usize = 10;
/// Tolerance growth per second of gap, as a multiple of `distance_tolerance_m`: at 60 Hz the
/// AnimFace neighbours' distances drift by a few millimetres over a second.
const TOLERANCE_GROWTH_PER_S: f64 = 4.0;
/// Candidate radius growth in metres per second of gap (after moving the vanish point with
/// its references, what is left is local skin motion).
const RADIUS_GROWTH_M_PER_S: f64 = 0.02;
/// Gaps longer than this do not widen the tolerances further.
const MAX_GROWTH_S: f64 = 1.0;
/// Rank cost per second of gap, metres: a neighbourhood seen many seconds ago agrees by
/// chance as often as by identity (a lip corner comes back where its lower neighbour was
/// 14 s before), so of two candidates that agree alike, the recent one wins.
const RANK_DRIFT_M_PER_S: f64 = 0.000_5;

/// A vanish (m-t-z) at the end of a run, or an appear (z-t-m) at its start.
pub(super) struct Event {
    pub(super) track: usize,
    pub(super) frame: usize,
    /// Vanish: start of the track's next run (or `frames`); appear: end of the previous run
    /// (or `None`).
    pub(super) next_start: usize,
    pub(super) prev_end: Option<usize>,
    /// (track, position) of every other track present at `frame`, sorted by track.
    pub(super) seen: Vec<(usize, [f64; 3])>,
    pub(super) position: [f64; 3],
}

pub(super) struct Candidate {
    pub(super) vanish: usize,
    pub(super) appear: usize,
    pub(super) level: usize,
    pub(super) fraction: f64,
    pub(super) score: f64,
}

/// The m-t-z and z-t-m lists (thesis §7.3.1); a track with several runs is in both. Sorted by
/// frame, so candidates are searched in temporal order.
pub(super) fn list_events(
    raw: &Take,
    tracks: &[Track],
    track_of: &[usize],
    on_frame: &[Vec<usize>],
    frames: usize,
) -> (Vec<Event>, Vec<Event>) {
    let seen_at = |f: usize, own: usize| {
        let mut seen: Vec<(usize, [f64; 3])> = on_frame[f]
            .iter()
            .filter(|&&m| track_of[m] != own)
            .map(|&m| (track_of[m], raw.position(f, m)))
            .collect();
        seen.sort_unstable_by_key(|s| s.0);
        seen
    };
    let position = |t: &Track, f: usize| {
        let m = t
            .members
            .iter()
            .find(|&&m| !raw.is_missing(f, m))
            .expect("asked only for frames inside one of the track's runs");
        raw.position(f, *m)
    };
    let (mut vanish, mut appear) = (Vec::new(), Vec::new());
    for (ti, t) in tracks.iter().enumerate().filter(|(_, t)| t.alive) {
        for (k, &(s, e)) in t.runs.iter().enumerate() {
            if e + 1 < frames {
                vanish.push(Event {
                    track: ti,
                    frame: e,
                    next_start: t.runs.get(k + 1).map_or(frames, |r| r.0),
                    prev_end: None,
                    seen: seen_at(e, ti),
                    position: position(t, e),
                });
            }
            if s > 0 {
                appear.push(Event {
                    track: ti,
                    frame: s,
                    next_start: frames,
                    prev_end: k.checked_sub(1).map(|j| t.runs[j].1),
                    seen: seen_at(s, ti),
                    position: position(t, s),
                });
            }
        }
    }
    vanish.sort_by_key(|e| (e.frame, e.track));
    appear.sort_by_key(|e| (e.frame, e.track));
    (vanish, appear)
}

/// Compares the neighbourhood distances of vanish `v` and appear `a` (thesis: "neighbourhood
/// matrix to all continuous markers"). `None` when it is no candidate at any level.
pub(super) fn compare(
    v: &Event,
    a: &Event,
    rate_hz: f64,
    opts: &MergeOptions,
    criteria: &[f64],
) -> Option<Candidate> {
    let full_gap_s = (a.frame - v.frame) as f64 / rate_hz;
    let gap_s = full_gap_s.min(MAX_GROWTH_S);
    let radius = opts.candidate_radius_m + RADIUS_GROWTH_M_PER_S * gap_s;
    // Loose first guess before any work: the head may have moved ~1 cm.
    if dist(v.position, a.position) > radius + 0.02 {
        return None;
    }
    // References: tracks seen at both frames (other than the two), nearest first.
    let mut refs: Vec<(f64, [f64; 3], [f64; 3])> = Vec::with_capacity(v.seen.len());
    let (mut i, mut j) = (0, 0);
    while i < v.seen.len() && j < a.seen.len() {
        let (tv, ta) = (v.seen[i].0, a.seen[j].0);
        if tv < ta {
            i += 1;
        } else if ta < tv {
            j += 1;
        } else {
            if tv != a.track {
                let (pv, pa) = (v.seen[i].1, a.seen[j].1);
                refs.push((dist(v.position, pv), pv, pa));
            }
            i += 1;
            j += 1;
        }
    }
    if refs.len() < opts.min_reference_markers.max(1) {
        return None;
    }
    if refs.len() > MAX_REFERENCES {
        refs.select_nth_unstable_by(MAX_REFERENCES - 1, |x, y| x.0.total_cmp(&y.0));
        refs.truncate(MAX_REFERENCES);
    }
    // First guess after moving the vanish point with its references (head and skin motion).
    // Nearer references move more like A: weight them up.
    let (mut shift, mut weights) = ([0.0; 3], 0.0);
    for (d, pv, pa) in &refs {
        let w = 1.0 / (d + 0.005);
        weights += w;
        for k in 0..3 {
            shift[k] += w * (pa[k] - pv[k]);
        }
    }
    shift.iter_mut().for_each(|s| *s /= weights);
    let predicted = [
        v.position[0] + shift[0],
        v.position[1] + shift[1],
        v.position[2] + shift[2],
    ];
    // Either guess may pass: where A vanished (the thesis) or where its neighbours carried it.
    if dist(predicted, a.position).min(dist(v.position, a.position)) > radius {
        return None;
    }
    let tolerance = opts.distance_tolerance_m * (1.0 + TOLERANCE_GROWTH_PER_S * gap_s);
    // Vanish side's distances as the thesis takes them, |A(fa) - R(fa)|, and from where the
    // neighbourhood's motion has carried A by `fb`; the better agreement counts (skin does
    // not always move with its neighbours, e.g. brows against eyelids).
    let agreement = |from: [f64; 3], at_fb: bool| {
        let (mut matched, mut residual) = (0usize, 0.0);
        for (_, pv, pa) in &refs {
            let d_vanish = dist(from, if at_fb { *pa } else { *pv });
            let d = (d_vanish - dist(a.position, *pa)).abs();
            matched += usize::from(d <= tolerance);
            residual += d;
        }
        (matched, residual)
    };
    let (plain, carried) = (agreement(v.position, false), agreement(predicted, true));
    let (matched, residual) = if carried.1 < plain.1 { carried } else { plain };
    let fraction = matched as f64 / refs.len() as f64;
    let level = criteria.iter().position(|&c| fraction >= c - 1e-9)?;
    Some(Candidate {
        vanish: 0,
        appear: 0,
        level,
        fraction,
        // Mean disagreement in metres: a long gap's wider tolerance earns it no rank, and
        // its age costs some.
        score: residual / refs.len() as f64 + RANK_DRIFT_M_PER_S * full_gap_s,
    })
}
