//! The head motion with each rigid marker weighted by how rigid it proves over the take. The
//! "rigid" markers of a face are not all rigid: a forehead marker rises with the brows (facecap's
//! own performance moves its outer forehead markers by 0.44 of the face's RMS marker motion, its
//! inner eye corners by 0.01), and the thesis' plain fit (`estimate_head_motion`) turns that rise
//! into a head rotation the take does not have. Here marker i's weight is 1 / (σᵢ² + σ₀²): σᵢ its
//! RMS distance from where the plain fit carries it over the take, σ₀ the capture noise (a
//! weighted Procrustes fit with a variance per landmark, Goodall 1991, "Procrustes methods in
//! the statistical analysis of shape", estimated in one reweighting step).

use super::rigid::{fit_to_reference, present, reference_markers, HeadTrack};
use crate::error::Result;
use crate::mocap::Take;
use glam::DVec3;

/// Capture noise σ₀, metres: a marker that moves this much with expression weighs half what a
/// still one does, and the stillest cannot take the whole fit (1 mm measured worse on facecap
/// and `asymmetric`; README, "Head motion in the chain").
pub const CAPTURE_NOISE_M: f64 = 0.0005;

/// How rigid each rigid marker proved, and its weight in the head pose.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Rigidity {
    /// The rigid markers' labels, in the order given.
    pub labels: Vec<String>,
    /// Each one's RMS distance from where the plain fit carries it, over the frames other than
    /// the reference, metres: its motion with expression (and noise). NaN for a marker missing
    /// at the reference frame or in every other frame: not measured.
    pub motion_m: Vec<f64>,
    /// Each one's weight in the fit, the largest 1; a marker not measured weighs what the
    /// median measured motion would (it takes part where a live rest pose has it).
    pub weights: Vec<f64>,
}

/// `estimate_head_motion` with the rigid markers weighted by their rigidity over the take: the
/// plain fit, then one weighted refit. One step only: refitting again lets the fit follow the
/// markers it trusts most, whose residuals then shrink and whose weights grow (on facecap's
/// performance, iterated to convergence, it leant on the nose bridge and the inner eye corners,
/// three points nearly in a line, and turned the head more than the plain fit).
pub fn estimate_head_motion_by_rigidity(
    take: &Take,
    rigid: &[usize],
    reference_frame: usize,
) -> Result<(HeadTrack, Rigidity)> {
    let reference = reference_markers(take, rigid, reference_frame)?;
    let plain = fit_to_reference(
        take,
        rigid,
        &reference,
        reference_frame,
        &vec![1.0; rigid.len()],
    );
    let motion_m = marker_motion(take, rigid, &reference, &plain);
    let weights = weights_of(&motion_m);
    let track = fit_to_reference(take, rigid, &reference, reference_frame, &weights);
    let labels = rigid
        .iter()
        .map(|&m| take.labels.get(m).cloned().unwrap_or_default())
        .collect();
    Ok((
        track,
        Rigidity {
            labels,
            motion_m,
            weights,
        },
    ))
}

/// 1 / (σᵢ² + σ₀²), scaled so the largest is 1.
fn weights_of(motion_m: &[f64]) -> Vec<f64> {
    let mut measured: Vec<f64> = motion_m.iter().copied().filter(|s| s.is_finite()).collect();
    measured.sort_by(f64::total_cmp);
    let median = measured.get(measured.len() / 2).copied().unwrap_or(0.0);
    let raw: Vec<f64> = motion_m
        .iter()
        .map(|&s| if s.is_finite() { s } else { median })
        .map(|s| 1.0 / (s * s + CAPTURE_NOISE_M * CAPTURE_NOISE_M))
        .collect();
    let top = raw.iter().copied().fold(0.0, f64::max);
    raw.iter().map(|w| w / top).collect()
}

/// Each rigid marker's RMS distance from where `track` carries its reference position, over the
/// frames other than the reference that have both (NaN where there are none).
fn marker_motion(
    take: &Take,
    rigid: &[usize],
    reference: &[Option<DVec3>],
    track: &HeadTrack,
) -> Vec<f64> {
    rigid
        .iter()
        .zip(reference)
        .map(|(&m, r)| {
            let Some(r) = r else { return f64::NAN };
            let (sum, n) = track
                .frames
                .iter()
                .enumerate()
                .filter(|(f, _)| *f != track.reference_frame)
                .filter_map(|(f, t)| {
                    Some((t.as_ref()?.apply(*r) - present(take, f, m)?).length_squared())
                })
                .fold((0.0, 0usize), |(s, n), d| (s + d, n + 1));
            if n == 0 {
                f64::NAN
            } else {
                (sum / n as f64).sqrt()
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clean::rigid::estimate_head_motion;
    use glam::DQuat;

    /// Six markers on a skull turning about its neck, the first two also rising with a "brow"
    /// (4 mm at most), with 0.1 mm of jitter.
    fn take(brow_m: f64) -> (Take, Vec<DQuat>) {
        let skull = [
            DVec3::new(-0.03, 0.06, 0.09),
            DVec3::new(0.03, 0.06, 0.09),
            DVec3::new(0.0, 0.065, 0.095),
            DVec3::new(0.0, 0.02, 0.11),
            DVec3::new(-0.015, 0.015, 0.1),
            DVec3::new(0.015, 0.015, 0.1),
        ];
        let (frames, rate) = (200, 100.0);
        let labels: Vec<String> = (0..6).map(|i| format!("R{i}")).collect();
        let mut positions = Vec::with_capacity(frames * skull.len());
        let mut truth = Vec::new();
        let mut jitter = 0u64;
        let mut noise = || {
            // A small linear congruential generator: reproducible, no dependency.
            jitter = jitter
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((jitter >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.0002
        };
        for f in 0..frames {
            let s = f as f64 / rate;
            let q = DQuat::from_rotation_y(0.2 * (1.3 * s).sin())
                * DQuat::from_rotation_x(0.1 * (2.1 * s).sin());
            let rise = brow_m * (0.5 - 0.5 * (3.0 * s).cos());
            for (m, p) in skull.iter().enumerate() {
                let lifted = *p + DVec3::Y * if m < 2 { rise } else { 0.0 };
                positions.push((q * lifted + DVec3::new(noise(), noise(), noise())).to_array());
            }
            truth.push(q);
        }
        let t = Take::new(labels, rate, positions).unwrap();
        (t, truth)
    }

    fn worst_deg(track: &HeadTrack, truth: &[DQuat]) -> f64 {
        track
            .frames
            .iter()
            .zip(truth)
            .map(|(t, q)| {
                let e = (t.unwrap().rotation.inverse() * *q).normalize();
                2.0 * e.w.abs().min(1.0).acos().to_degrees()
            })
            .fold(0.0, f64::max)
    }

    /// The worst error of the plain fit and of the weighted one on `take(brow_m)`, degrees.
    fn both_fits(brow_m: f64) -> (f64, f64, Rigidity) {
        let rigid: Vec<usize> = (0..6).collect();
        let (t, truth) = take(brow_m);
        let plain = worst_deg(&estimate_head_motion(&t, &rigid, 0).unwrap(), &truth);
        let (track, rigidity) = estimate_head_motion_by_rigidity(&t, &rigid, 0).unwrap();
        (plain, worst_deg(&track, &truth), rigidity)
    }

    #[test]
    fn a_marker_that_moves_with_expression_tilts_the_head_less() {
        let (plain, weighted, rigidity) = both_fits(0.004);
        assert!(plain > 1.0, "the rise tilts the plain fit: {plain:.3}°");
        // Measured: 0.78° against 1.13°, the rising pair weighted 0.30, the rest 0.81–1.
        assert!(weighted < 0.8 * plain, "{weighted:.3}° against {plain:.3}°");
        let (moving, still) = rigidity.weights.split_at(2);
        assert!(
            moving.iter().all(|&w| w < 0.5) && still.iter().all(|&w| w > 0.7),
            "{rigidity:?}"
        );
    }

    #[test]
    fn a_rigid_head_is_fitted_as_the_plain_fit_fits_it() {
        let (plain, weighted, rigidity) = both_fits(0.0);
        assert!(rigidity.weights.iter().all(|&w| w > 0.9), "{rigidity:?}");
        assert!(
            weighted < plain * 1.05 + 1e-3,
            "{weighted:.4}° against {plain:.4}°"
        );
    }
}
