//! Ground truth for cleaning: a clean real take corrupted in known
//! ways (`corrupt`), cleaned, and compared with what was done to it.

use super::corrupt::Truth;
use super::filter::lowpass_take;
use super::pipeline::{rigid_indices, CleanResult};
use super::rigid::estimate_head_motion;
use crate::error::Result;
use crate::markerset::MarkerSet;
use crate::mocap::{Provenance, Take};
use glam::DVec3;
use serde::Serialize;

/// Fill-error buckets by gap length, in milliseconds (upper bounds, inclusive).
pub const GAP_BUCKETS_MS: [f64; 3] = [250.0, 500.0, f64::INFINITY];

/// How well a cleaning recovered a corrupted take's truth.
#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    /// Share of present (measured or merged) samples whose marker got the right name.
    pub labelled_correctly: f64,
    /// RMS error of filled samples against the truth, metres, per bucket of GAP_BUCKETS_MS.
    pub fill_rms_m: Vec<Option<f64>>,
    /// Filled samples scored per bucket of GAP_BUCKETS_MS (the counts behind `fill_rms_m`).
    pub filled_samples: Vec<usize>,
    /// Head rotation error of the estimated track, degrees.
    pub head_rotation_error_max_deg: f64,
    /// Mean head rotation error over frames, degrees (0 when no frame was scored).
    pub head_rotation_error_mean_deg: f64,
    /// 95th percentile over frames.
    pub head_rotation_error_p95_deg: f64,
    /// Number of problems the pipeline left unresolved.
    pub unresolved: usize,
}

/// Scores a cleaning of `raw` (made by `corrupt` with `truth`) for marker set `set`.
pub fn evaluate(
    raw: &Take,
    truth: &Truth,
    result: &CleanResult,
    set: &MarkerSet,
) -> Result<Evaluation> {
    let clean = &truth.clean;
    let labelled = &result.labelled;
    let clean_index: Vec<Option<usize>> = labelled
        .labels
        .iter()
        .map(|l| clean.marker_index(l))
        .collect();
    // Raw markers of each clean marker.
    let mut raw_of: Vec<Vec<usize>> = vec![Vec::new(); clean.markers()];
    for (r, &c) in truth.raw_to_clean.iter().enumerate() {
        raw_of[c].push(r);
    }
    let (mut present, mut right) = (0usize, 0usize);
    let mut sq = [0.0f64; 3];
    let mut count = [0usize; 3];
    let gap_bucket = |frames: usize| -> usize {
        let ms = 1000.0 * frames as f64 / labelled.rate_hz;
        GAP_BUCKETS_MS
            .iter()
            .position(|&b| ms <= b)
            .unwrap_or(GAP_BUCKETS_MS.len() - 1)
    };
    for fill in &result.report.fill.fills {
        let (Some(m), bucket) = (
            labelled.marker_index(&fill.marker),
            gap_bucket(fill.last_frame + 1 - fill.first_frame),
        ) else {
            continue;
        };
        let Some(c) = clean_index[m] else { continue };
        for f in fill.first_frame..=fill.last_frame.min(labelled.frames().saturating_sub(1)) {
            let (q, t) = truth.head[f];
            let want = q * DVec3::from(clean.position(f, c)) + t;
            let got = DVec3::from(labelled.position(f, m));
            if got.is_finite() {
                sq[bucket] += (got - want).length_squared();
                count[bucket] += 1;
            }
        }
    }
    for f in 0..labelled.frames() {
        for m in 0..labelled.markers() {
            if !matches!(
                labelled.provenance(f, m),
                Provenance::Measured | Provenance::Merged
            ) {
                continue;
            }
            present += 1;
            let v = labelled.position(f, m);
            if let Some(c) = clean_index[m] {
                if raw_of[c].iter().any(|&r| raw.position(f, r) == v) {
                    right += 1;
                }
            }
        }
    }

    // The true head motion of the raw take: the applied motion composed with the performer's own,
    // estimated from the clean take over the same rigid markers and reference frame, after the
    // same low-pass the cleaning applied (the source's own jitter is not head motion either).
    let mut errors: Vec<f64> = Vec::new();
    if let (Some(track), Ok(rigid)) = (&result.head_track, rigid_indices(clean, set)) {
        let mut smooth = clean.clone();
        if let Some(f) = &result.report.filter {
            lowpass_take(&mut smooth, f.order, f.wn);
        }
        let own = estimate_head_motion(&smooth, &rigid, track.reference_frame)?;
        let (q_ref, _) = truth.head[track.reference_frame];
        for (f, est) in track.frames.iter().enumerate() {
            let (Some(est), Some(own_f)) = (est, own.frames[f]) else {
                continue;
            };
            let (q_f, _) = truth.head[f];
            let truth_rot = q_f * own_f.rotation * q_ref.inverse();
            let err = (est.rotation.inverse() * truth_rot).normalize();
            let deg = 2.0 * err.w.abs().min(1.0).acos().to_degrees();
            errors.push(deg);
        }
    }
    Ok(Evaluation {
        labelled_correctly: if present == 0 {
            0.0
        } else {
            right as f64 / present as f64
        },
        fill_rms_m: (0..3)
            .map(|b| (count[b] > 0).then(|| (sq[b] / count[b] as f64).sqrt()))
            .collect(),
        filled_samples: count.to_vec(),
        head_rotation_error_max_deg: errors.iter().copied().fold(0.0, f64::max),
        head_rotation_error_mean_deg: if errors.is_empty() {
            0.0
        } else {
            errors.iter().sum::<f64>() / errors.len() as f64
        },
        head_rotation_error_p95_deg: {
            errors.sort_by(f64::total_cmp);
            errors
                .get((errors.len() * 95 / 100).min(errors.len().saturating_sub(1)))
                .copied()
                .unwrap_or(0.0)
        },
        unresolved: result.report.unresolved.len(),
    })
}
