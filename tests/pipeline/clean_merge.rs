//! Merging of re-registered trajectories (thesis §7.3.1) on the AnimFace takes, corrupted here
//! the way a Vicon-like system records them: gaps of 3-60 frames (~10 % of samples), every
//! post-gap segment under a new name, 0.2 mm jitter, a small rigid head motion, shuffled order.

use crate::shared::embedded_take;
use markerskin::clean::corrupt::Rng;
use markerskin::clean::merge::{merge_trajectories, MergeOptions};
use markerskin::mocap::{Provenance, Take};
use std::collections::HashMap;
use std::time::Instant;

/// The corrupted take and, per raw marker, the index of the true marker it holds.
fn corrupt(clean: &Take, seed: u64) -> (Take, Vec<usize>) {
    let mut rng = Rng::from_state(seed);
    let (frames, markers) = (clean.frames(), clean.markers());
    // Segments (true marker, first, last) separated by gaps of 3-60 frames.
    let mut segments = Vec::new();
    for m in 0..markers {
        let mut f = if rng.uniform() < 0.15 {
            rng.range(3, 60)
        } else {
            0
        };
        while f < frames {
            let end = (f + rng.range(5, 550)).min(frames) - 1;
            segments.push((m, f, end));
            f = end + 1 + rng.range(3, 60);
        }
    }
    // Shuffled order, arbitrary names.
    for i in (1..segments.len()).rev() {
        segments.swap(i, rng.range(0, i));
    }
    let centre = {
        let mut c = [0.0; 3];
        for p in clean.frame(0) {
            (0..3).for_each(|k| c[k] += p[k] / markers as f64);
        }
        c
    };
    let n = segments.len();
    let mut positions = vec![[f64::NAN; 3]; frames * n];
    for f in 0..frames {
        // Rigid head motion: up to 3 degrees about the vertical axis and 1 cm sideways.
        let phase = std::f64::consts::TAU * f as f64 / frames as f64;
        let (s, c) = (3f64.to_radians() * phase.sin()).sin_cos();
        let shift = 0.01 * (0.7 * phase).sin();
        for (r, &(m, a, b)) in segments.iter().enumerate() {
            if f < a || f > b {
                continue;
            }
            let p = clean.position(f, m);
            let (x, z) = (p[0] - centre[0], p[2] - centre[2]);
            let q = [
                centre[0] + c * x + s * z + shift,
                p[1],
                centre[2] - s * x + c * z,
            ];
            positions[f * n + r] = [
                q[0] + 0.0002 * rng.gaussian(),
                q[1] + 0.0002 * rng.gaussian(),
                q[2] + 0.0002 * rng.gaussian(),
            ];
        }
    }
    let labels = (0..n).map(|r| format!("Unlabeled {}", 1000 + r)).collect();
    let take = Take::new(labels, clean.rate_hz, positions).unwrap();
    (take, segments.iter().map(|s| s.0).collect())
}

struct Score {
    samples_right: f64,
    segments_right: f64,
    wrong_merges: usize,
}

/// A sample is right when it lies in the output marker holding most of its true marker.
fn score(raw: &Take, truth: &[usize], out: &Take, merges: &[(String, String)]) -> Score {
    let mut owner = HashMap::new();
    for f in 0..raw.frames() {
        for r in 0..raw.markers() {
            if !raw.is_missing(f, r) {
                owner.insert((f, raw.position(f, r)[0].to_bits()), r);
            }
        }
    }
    let true_markers = truth.iter().max().unwrap() + 1;
    let mut held = vec![vec![0usize; out.markers()]; true_markers];
    let mut segment_in = vec![usize::MAX; raw.markers()];
    let mut split = 0;
    for o in 0..out.markers() {
        for f in 0..out.frames() {
            if out.is_missing(f, o) {
                continue;
            }
            let r = owner[&(f, out.position(f, o)[0].to_bits())];
            held[truth[r]][o] += 1;
            if segment_in[r] != usize::MAX && segment_in[r] != o {
                split += 1;
            }
            segment_in[r] = o;
        }
    }
    assert_eq!(split, 0, "a raw segment was split");
    let home: Vec<usize> = held
        .iter()
        .map(|h| (0..h.len()).max_by_key(|&o| h[o]).unwrap())
        .collect();
    let right: usize = (0..true_markers).map(|t| held[t][home[t]]).sum();
    let total: usize = held.iter().flatten().sum();
    let segments_right = (0..raw.markers())
        .filter(|&r| segment_in[r] == home[truth[r]])
        .count();
    let truth_of = |name: &str| truth[raw.marker_index(name).unwrap()];
    let wrong_merges = merges
        .iter()
        .filter(|(a, b)| truth_of(a) != truth_of(b))
        .count();
    Score {
        samples_right: right as f64 / total as f64,
        segments_right: segments_right as f64 / raw.markers() as f64,
        wrong_merges,
    }
}

#[test]
fn animface_takes_merge_back_to_41_markers() {
    for (i, name) in ["CheeksMoCap.trc", "EyebrowsMoCap.trc", "NoseMoCap.trc"]
        .iter()
        .enumerate()
    {
        let clean = embedded_take(name);
        for seed in [7, 100, 700] {
            let (raw, truth) = corrupt(&clean, seed + i as u64);
            let count = |t: &Take| {
                t.provenances()
                    .iter()
                    .filter(|p| **p != Provenance::Missing)
                    .count()
            };
            let opts = MergeOptions {
                expected_markers: 41,
                ..MergeOptions::default()
            };
            let t0 = Instant::now();
            let (out, report) = merge_trajectories(&raw, &opts);
            let elapsed = t0.elapsed();
            let merges: Vec<(String, String)> = report
                .merges
                .iter()
                .map(|m| (m.into.clone(), m.from.clone()))
                .collect();
            let s = score(&raw, &truth, &out, &merges);
            println!(
                "{name} seed {seed}: raw {} markers ({:.1} % of face samples missing) -> {}; \
                 samples right {:.2} %, segments right {:.2} %, wrong merges {} of {}; {:.0} ms; \
                 unresolved {:?}",
                report.markers_in,
                100.0 - 100.0 * count(&raw) as f64 / (raw.frames() * 41) as f64,
                report.markers_out,
                100.0 * s.samples_right,
                100.0 * s.segments_right,
                s.wrong_merges,
                report.merges.len(),
                elapsed.as_secs_f64() * 1e3,
                report.unresolved
            );
            assert_eq!(report.markers_in, raw.markers());
            assert_eq!(report.markers_out, out.markers());
            assert_eq!(report.markers_in - report.markers_out, report.erased.len());
            assert!(s.samples_right >= 0.99, "{name} seed {seed}");
            assert_eq!(s.wrong_merges, 0, "{name} seed {seed}");
            // No sample is lost or invented.
            assert_eq!(count(&raw), count(&out));
        }
    }
}

#[test]
fn a_take_with_nothing_to_merge_is_unchanged() {
    let clean = embedded_take("CheeksMoCap.trc");
    for expected in [0, 41] {
        let opts = MergeOptions {
            expected_markers: expected,
            ..MergeOptions::default()
        };
        let (out, report) = merge_trajectories(&clean, &opts);
        assert_eq!(out, clean);
        assert!(report.merges.is_empty() && report.erased.is_empty());
        assert!(report.unresolved.is_empty());
    }
}
