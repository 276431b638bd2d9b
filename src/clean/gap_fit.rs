//! The last step of merging (beyond the thesis' §7.3.1): fragments the neighbourhood rounds
//! leave over are fitted into the gap of the track they continue best.

use super::merge::{disjoint, dist, Track};
use crate::mocap::Take;

/// A gap fit is taken below this cost (the worst junction's jump over what it may move).
const GAP_FIT_LIMIT: f64 = 1.0;
/// What a marker may move across a junction: this much plus `GAP_FIT_SPEED_M_PER_S` per second
/// of gap (head motion of 17° moves face markers by up to about 0.1 m/s).
const GAP_FIT_BASE_M: f64 = 0.004;
const GAP_FIT_SPEED_M_PER_S: f64 = 0.08;

/// The live pair of disjoint tracks of `raw` that joins best, (cost, into, from), when one joins
/// below `GAP_FIT_LIMIT`.
pub(super) fn best_gap_fit(tracks: &[Track], raw: &Take) -> Option<(f64, usize, usize)> {
    let track_at = |t: &Track, f: usize| {
        t.members
            .iter()
            .find(|&&m| !raw.is_missing(f, m))
            .map(|&m| raw.position(f, m))
    };
    let mut best: Option<(f64, usize, usize)> = None;
    for ta in (0..tracks.len()).filter(|&t| tracks[t].alive) {
        for tb in (0..tracks.len()).filter(|&t| t != ta && tracks[t].alive) {
            if !disjoint(&tracks[ta].runs, &tracks[tb].runs) {
                continue;
            }
            let cost = junction_cost(&tracks[ta], &tracks[tb], raw.rate_hz, &track_at);
            if cost < GAP_FIT_LIMIT && best.is_none_or(|b| cost < b.0) {
                best = Some((cost, ta, tb));
            }
        }
    }
    best
}

/// How badly two disjoint tracks join: at every switch from one to the other, the distance from
/// where the first was heading (its last velocity, damped by half) to where the second starts,
/// over what may move in that gap; the worst junction counts.
fn junction_cost(
    a: &Track,
    b: &Track,
    rate_hz: f64,
    at: &dyn Fn(&Track, usize) -> Option<[f64; 3]>,
) -> f64 {
    let mut runs: Vec<(usize, usize, bool)> = a
        .runs
        .iter()
        .map(|r| (r.0, r.1, false))
        .chain(b.runs.iter().map(|r| (r.0, r.1, true)))
        .collect();
    runs.sort_unstable();
    let mut worst: f64 = 0.0;
    for w in runs.windows(2) {
        let (end, from_b, start, to_b) = (w[0].1, w[0].2, w[1].0, w[1].2);
        if from_b == to_b {
            continue;
        }
        let (from, to) = if from_b { (b, a) } else { (a, b) };
        let (Some(p), Some(q)) = (at(from, end), at(to, start)) else {
            return f64::INFINITY;
        };
        let dt = (start - end) as f64 / rate_hz;
        let v = end
            .checked_sub(2)
            .and_then(|e| at(from, e))
            .map_or([0.0; 3], |o| {
                std::array::from_fn(|k| (p[k] - o[k]) * rate_hz / 2.0)
            });
        let predicted: [f64; 3] = std::array::from_fn(|k| p[k] + 0.5 * v[k] * dt);
        let allowed = GAP_FIT_BASE_M + GAP_FIT_SPEED_M_PER_S * dt;
        worst = worst.max(dist(predicted, q) / allowed);
    }
    worst
}

#[cfg(test)]
mod tests {
    use crate::clean::merge::{merge_trajectories, MergeOptions};
    use crate::mocap::Take;

    /// One marker moving slowly in x, seen as two fragments, plus a far fragment that jumps;
    /// no reference markers, so only the gap fit can join them.
    fn fragments(jump_m: f64) -> Take {
        let frames = 120;
        let mut p = vec![[f64::NAN; 3]; frames * 3];
        for f in 0..frames {
            let x = 0.0005 * f as f64;
            if f < 50 {
                p[f * 3] = [x, 0.0, 0.0];
            }
            if f >= 70 {
                p[f * 3 + 1] = [x, 0.0, 0.0];
            }
            p[f * 3 + 2] = [jump_m, 0.3, 0.0]; // a steady marker elsewhere
        }
        Take::new(vec!["a".into(), "b".into(), "c".into()], 60.0, p).unwrap()
    }

    #[test]
    fn a_continuing_fragment_is_fitted_into_the_gap_and_a_jump_is_not() {
        let opts = MergeOptions {
            expected_markers: 2,
            ..MergeOptions::default()
        };
        let (out, report) = merge_trajectories(&fragments(0.0), &opts);
        assert_eq!(out.markers(), 2, "{report:?}");
        assert_eq!(report.merges.last().unwrap().criterion, 0.0);
        // The second fragment far from where the first was heading stays apart.
        let mut far = fragments(0.0);
        for f in 70..120 {
            let mut q = far.position(f, 1);
            q[1] += 0.05;
            far.set(f, 1, Some(q), crate::mocap::Provenance::Measured);
        }
        let (out, _) = merge_trajectories(&far, &opts);
        assert_eq!(out.markers(), 3);
        // Without a stop criterion nothing is glued by fit.
        let (out, _) = merge_trajectories(&fragments(0.0), &MergeOptions::default());
        assert_eq!(out.markers(), 3);
    }
}
