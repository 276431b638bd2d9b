//! The face frame (ARCHITECTURE.md "Conventions"): an origin near the head centre, an up axis and a
//! forward axis out of the face. Spherical projection and 2D Voronoi labelling are taken in it,
//! with the polar axis = up and azimuth 0 = forward, so the face never straddles the ±π seam.

use crate::error::{Error, Result};
use crate::markerset::{MarkerSet, Region};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// A face frame: origin, up and forward axes; x of the local frame is the performer's left.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaceFrame {
    /// Centre of the frame, near the head centre (the spherical projection's centre).
    pub origin: DVec3,
    /// Unit vector from chin towards forehead.
    pub up: DVec3,
    /// Unit vector out of the face, orthogonal to `up`.
    pub forward: DVec3,
}

impl FaceFrame {
    /// A frame with `up` normalised and `forward` made orthogonal to it; an error when they are
    /// not independent directions or `origin` is not finite.
    pub fn new(origin: DVec3, up: DVec3, forward: DVec3) -> Result<FaceFrame> {
        let up = up.normalize_or_zero();
        let forward = (forward - up * forward.dot(up)).normalize_or_zero();
        if up == DVec3::ZERO || forward == DVec3::ZERO || !origin.is_finite() {
            return Err(Error::invalid(
                "face frame",
                "up and forward must be independent, finite directions",
            ));
        }
        Ok(FaceFrame {
            origin,
            up,
            forward,
        })
    }

    /// The performer's left (`up × forward`): +x of the local frame.
    pub fn left(&self) -> DVec3 {
        self.up.cross(self.forward)
    }

    /// Local coordinates: x to the performer's left, y up, z forward.
    pub fn to_local(&self, p: DVec3) -> DVec3 {
        let d = p - self.origin;
        DVec3::new(d.dot(self.left()), d.dot(self.up), d.dot(self.forward))
    }

    /// World coordinates of local `l` (the inverse of `to_local`).
    pub fn from_local(&self, l: DVec3) -> DVec3 {
        self.origin + self.left() * l.x + self.up * l.y + self.forward * l.z
    }

    /// The frontal-plane projection (x left, y up) used for 2D Voronoi labelling.
    pub fn project_2d(&self, p: DVec3) -> [f64; 2] {
        let l = self.to_local(p);
        [l.x, l.y]
    }

    /// Spherical angles about the origin: polar from `up` in [0, π], azimuth from `forward`
    /// towards the performer's left in (−π, π].
    pub fn spherical(&self, p: DVec3) -> (f64, f64) {
        let l = self.to_local(p);
        let polar = (l.y / l.length().max(f64::MIN_POSITIVE))
            .clamp(-1.0, 1.0)
            .acos();
        (polar, l.x.atan2(l.z))
    }

    /// Estimates the frame from named marker positions: up from the chin towards the forehead,
    /// the lateral axis as the cloud's widest direction across `up`, forward chosen so the nose
    /// lies in front; the origin sits behind the nose by half the face width (near the head
    /// centre). Markers that are missing (NaN) are ignored.
    pub fn from_markers(
        labels: &[String],
        points: &[[f64; 3]],
        set: &MarkerSet,
    ) -> Result<FaceFrame> {
        let region_centroid = |region: Region| -> Option<DVec3> {
            let pts: Vec<DVec3> = labels
                .iter()
                .zip(points)
                .filter(|(l, _)| set.get(l).is_some_and(|m| m.region == region))
                .map(|(_, p)| DVec3::from(*p))
                .filter(|p| p.is_finite())
                .collect();
            (!pts.is_empty()).then(|| pts.iter().copied().sum::<DVec3>() / pts.len() as f64)
        };
        let need = |region: Region| {
            region_centroid(region).ok_or_else(|| {
                Error::invalid("face frame", format!("no {region:?} marker present"))
            })
        };
        let top = region_centroid(Region::Forehead)
            .or_else(|| region_centroid(Region::Brows))
            .ok_or_else(|| Error::invalid("face frame", "no forehead or brow marker present"))?;
        let bottom = region_centroid(Region::Chin)
            .or_else(|| region_centroid(Region::Mouth))
            .ok_or_else(|| Error::invalid("face frame", "no chin or mouth marker present"))?;
        let nose = need(Region::Nose)?;
        let all: Vec<DVec3> = points
            .iter()
            .map(|p| DVec3::from(*p))
            .filter(|p| p.is_finite())
            .collect();
        let centroid = all.iter().copied().sum::<DVec3>() / all.len().max(1) as f64;
        let up = (top - bottom).normalize_or_zero();
        // Widest direction across `up`: power iteration on the in-plane covariance.
        let flat: Vec<DVec3> = all
            .iter()
            .map(|p| (*p - centroid) - up * (*p - centroid).dot(up))
            .collect();
        let mut lateral = up.any_orthonormal_vector();
        for _ in 0..50 {
            let next: DVec3 = flat.iter().map(|d| *d * d.dot(lateral)).sum();
            lateral = (next - up * next.dot(up)).normalize_or(lateral);
        }
        let mut forward = lateral.cross(up);
        if forward.dot(nose - centroid) < 0.0 {
            forward = -forward;
        }
        let width = flat
            .iter()
            .map(|d| d.dot(lateral).abs())
            .fold(0.0, f64::max);
        FaceFrame::new(nose - forward * width, up, forward)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn animface_frame_is_y_up_z_forward() {
        let take = crate::mocap::read_take(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/assets/takes/CheeksMoCap.trc"
        )))
        .unwrap();
        let set = MarkerSet::preset("animface41").unwrap();
        let f = FaceFrame::from_markers(&take.labels, take.frame(0), &set).unwrap();
        // The takes are Y up with the face towards +Z (Maya); the head is tilted a little.
        assert!(f.up.dot(DVec3::Y) > 0.95, "{f:?}");
        assert!(f.forward.dot(DVec3::Z) > 0.9, "{f:?}");
        // Left markers map to +x, the nose tip to azimuth ≈ 0.
        let at = |n: &str| DVec3::from(take.position(0, take.marker_index(n).unwrap()));
        assert!(
            f.to_local(at("Lcheek_Outside")).x > 0.0 && f.to_local(at("Rcheek_Outside")).x < 0.0
        );
        assert!(f.spherical(at("NoseHead")).1.abs() < 0.2);
    }
}
