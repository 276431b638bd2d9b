//! Spikes (thesis §7.1: "spikes need to be eliminated"): a sample far from its own marker's
//! samples just before and after it is a mis-reconstruction, not motion. Hampel's identifier
//! (Hampel 1974; Pearson 2002, "Outliers in process modeling and identification"): a sample is
//! a spike when its distance from the componentwise median of the marker's samples within
//! ±`half_window` frames exceeds both `k` scaled median absolute deviations of that window's
//! distances and a floor. The floor is a share of the take's median marker spacing, since a
//! still marker's deviation is near zero and its noise alone would otherwise count. A spike is
//! made missing, so gap filling replaces it as it replaces a lost sample.

use crate::mocap::{Provenance, Take};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// How spikes are told from motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpikeOptions {
    /// Frames either side a sample is judged against (3: up to three frames in a row of a spike
    /// still leave the median on the motion).
    pub half_window: usize,
    /// Scaled median absolute deviations past which a sample is a spike.
    pub k: f64,
    /// The floor, in median marker spacings of the take.
    pub floor_spacings: f64,
}

impl Default for SpikeOptions {
    fn default() -> Self {
        SpikeOptions {
            half_window: 3,
            k: 6.0,
            floor_spacings: 0.5,
        }
    }
}

/// One sample taken out.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Spike {
    /// The marker's label.
    pub marker: String,
    /// The frame (0-based).
    pub frame: usize,
    /// How far it lay from its window's median, metres.
    pub distance_m: f64,
}

/// What [`remove_spikes`] took out.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SpikeReport {
    /// Every spike, by marker then frame.
    pub spikes: Vec<Spike>,
    /// The floor used, metres (infinite where the take has too few markers to measure one).
    pub floor_m: f64,
}

/// 1.4826 · MAD estimates the standard deviation of normally distributed samples.
const MAD_TO_SIGMA: f64 = 1.4826;

/// Takes the spikes out of `take` (made missing) and says which.
pub fn remove_spikes(take: &mut Take, opts: &SpikeOptions) -> SpikeReport {
    let floor_m = opts.floor_spacings * median_spacing(take);
    let mut report = SpikeReport {
        spikes: Vec::new(),
        floor_m,
    };
    if !floor_m.is_finite() {
        return report;
    }
    let frames = take.frames();
    for m in 0..take.markers() {
        let mut path: Vec<Option<DVec3>> = (0..frames)
            .map(|f| {
                let p = DVec3::from(take.position(f, m));
                (!take.is_missing(f, m) && p.is_finite()).then_some(p)
            })
            .collect();
        // A spike of several frames widens its own window's spread, so Hampel's test may take
        // only its worst samples: the frames beside those are then judged again without them,
        // against their window's median and the floor alone (a few rounds).
        let mut found: Vec<(usize, f64)> = Vec::new();
        let mut near: Option<Vec<bool>> = None;
        for _ in 0..SPIKE_ROUNDS {
            let k = near.is_none().then_some(opts.k);
            let out = hampel(&path, near.as_deref(), k, opts.half_window, floor_m);
            if out.is_empty() {
                break;
            }
            let mut next = vec![false; frames];
            for &(f, _) in &out {
                path[f] = None;
                let w = f.saturating_sub(opts.half_window)..(f + opts.half_window + 1).min(frames);
                next[w].iter_mut().for_each(|n| *n = true);
            }
            found.extend(out);
            near = Some(next);
        }
        found.sort_by_key(|s| s.0);
        for (f, d) in found {
            take.set(f, m, None, Provenance::Missing);
            report.spikes.push(Spike {
                marker: take.labels[m].clone(),
                frame: f,
                distance_m: d,
            });
        }
    }
    report
}

/// Rounds of `remove_spikes`; the first judges every sample, the others those beside a spike.
const SPIKE_ROUNDS: usize = 4;

/// The samples of `path` (those `near` marks, when given) farther from their window's median
/// (±`half_window` frames) than the floor and, with `k`, than `k` scaled median absolute
/// deviations (Hampel's identifier), with that distance.
fn hampel(
    path: &[Option<DVec3>],
    near: Option<&[bool]>,
    k: Option<f64>,
    half_window: usize,
    floor_m: f64,
) -> Vec<(usize, f64)> {
    let frames = path.len();
    let mut out = Vec::new();
    for f in 0..frames {
        if near.is_some_and(|n| !n[f]) {
            continue;
        }
        let Some(p) = path[f] else { continue };
        let window: Vec<DVec3> = path
            [f.saturating_sub(half_window)..(f + half_window + 1).min(frames)]
            .iter()
            .flatten()
            .copied()
            .collect();
        // Too few samples around it to tell a spike from the motion.
        if window.len() < half_window + 2 {
            continue;
        }
        let centre = DVec3::new(
            median(window.iter().map(|q| q.x).collect()),
            median(window.iter().map(|q| q.y).collect()),
            median(window.iter().map(|q| q.z).collect()),
        );
        let mad = median(window.iter().map(|q| q.distance(centre)).collect());
        let d = p.distance(centre);
        if d > floor_m && k.is_none_or(|k| d > k * MAD_TO_SIGMA * mad) {
            out.push((f, d));
        }
    }
    out
}

fn median(mut x: Vec<f64>) -> f64 {
    x.sort_by(f64::total_cmp);
    let n = x.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => x[n / 2],
        _ => 0.5 * (x[n / 2 - 1] + x[n / 2]),
    }
}

/// `Take::median_spacing`, infinite where it has none.
pub(super) fn median_spacing(take: &Take) -> f64 {
    take.median_spacing().map_or(f64::INFINITY, |(s, _)| s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three markers 2 cm apart moving smoothly; one of them thrown 30 cm off for three frames.
    fn take_with_spike() -> Take {
        let frames = 120;
        let mut p = Vec::new();
        for f in 0..frames {
            let t = f as f64 / 60.0;
            for m in 0..3 {
                let mut q = [0.02 * m as f64, 0.01 * (3.0 * t).sin(), 0.005 * t];
                if m == 1 && (60..63).contains(&f) {
                    q[1] += 0.3;
                }
                p.push(q);
            }
        }
        Take::new(vec!["a".into(), "b".into(), "c".into()], 60.0, p).unwrap()
    }

    #[test]
    fn a_three_frame_spike_is_taken_out_and_the_motion_is_not() {
        let mut take = take_with_spike();
        let report = remove_spikes(&mut take, &SpikeOptions::default());
        let frames: Vec<(String, usize)> = report
            .spikes
            .iter()
            .map(|s| (s.marker.clone(), s.frame))
            .collect();
        assert_eq!(
            frames,
            vec![("b".into(), 60), ("b".into(), 61), ("b".into(), 62)]
        );
        assert!((report.floor_m - 0.01).abs() < 1e-12);
        assert!(take.is_missing(61, 1) && !take.is_missing(59, 1) && !take.is_missing(61, 0));
    }

    #[test]
    fn smooth_fast_motion_keeps_every_sample() {
        // 5 cm swings at 4 Hz (faster than a jaw), sampled at 60 Hz.
        let p: Vec<[f64; 3]> = (0..240)
            .flat_map(|f| {
                let t = f as f64 / 60.0;
                let s = 0.05 * (std::f64::consts::TAU * 4.0 * t).sin();
                [[0.0, s, 0.0], [0.02, 0.0, 0.0]]
            })
            .collect();
        let mut take = Take::new(vec!["a".into(), "b".into()], 60.0, p).unwrap();
        let report = remove_spikes(&mut take, &SpikeOptions::default());
        assert!(report.spikes.is_empty(), "{:?}", report.spikes);
    }
}
