//! One vertex's influences, as `bind` weighs every vertex: the biharmonic field where it
//! reaches, the jaw's virtual markers for the parts inside the mouth it does not, else the
//! thesis' weights in the projection (eq. 8.25–8.31), the surface restriction (§8.4.3) after
//! either, and the strongest `k` kept.

use super::biharmonic::BiharmonicField;
use super::restrict::Restriction;
use super::voronoi::MarkerDiagram;
use super::weights::{self, Weighting};
use crate::mesh::Mesh;
use crate::retarget::jaw::Jaw;
use glam::DVec3;

/// What one binding's vertices are weighed with.
pub(super) struct Weigher<'a> {
    pub mesh: &'a Mesh,
    pub frame: &'a crate::face_frame::FaceFrame,
    pub field: Option<&'a BiharmonicField>,
    /// The jaw hinge, where parts inside the mouth follow it.
    pub jaw: Option<&'a Jaw>,
    /// The first jaw virtual marker's index (after the kept markers).
    pub jaw_base: u32,
    /// Each kept marker's rest position and whether it is on the mouth or chin.
    pub mouth_marker: &'a [(DVec3, bool)],
    pub restriction: Option<&'a Restriction>,
    pub weighting: &'a Weighting<'a>,
    pub diagram: &'a MarkerDiagram,
    pub k: usize,
}

/// A worker's buffers, reused from vertex to vertex.
#[derive(Default)]
pub(super) struct Scratch {
    candidates: Vec<(u32, f64)>,
    sibson: Vec<(usize, f64)>,
}

impl Weigher<'_> {
    /// Whether the kept marker nearest `at` is on the mouth or chin.
    fn inside_mouth(&self, at: DVec3) -> bool {
        self.mouth_marker
            .iter()
            .min_by(|a, b| {
                a.0.distance_squared(at)
                    .total_cmp(&b.0.distance_squared(at))
            })
            .is_some_and(|m| m.1)
    }

    /// Vertex `v`'s `k` influences into `markers` and `weights`, its counts added to `s`
    /// (bound, outside the ring, restricted, reweighted, over 1 before normalising, the rigid
    /// share, on the jaw: `BindReport`'s).
    pub fn weigh(
        &self,
        v: usize,
        scratch: &mut Scratch,
        markers: &mut [u32],
        weights: &mut [f32],
        s: &mut [f64; 7],
    ) {
        let cands = &mut scratch.candidates;
        let at = glam::Vec3::from(self.mesh.positions[v]).as_dvec3();
        let p = super::project(self.frame, at);
        let on_field = self.field.filter(|f| !f.is_detached(v));
        let on_jaw = match (self.jaw, self.field) {
            (Some(j), Some(f)) if f.is_detached(v) && self.inside_mouth(at) => Some(j),
            _ => None,
        };
        if let Some(f) = on_field {
            f.candidates(v, cands);
            if cands.is_empty() {
                s[1] += 1.0;
            }
            // What reaches a lip from the other lip around the mouth corners is taken off too,
            // and the rest keeps the whole sum (the field does not damp).
            if let Some(r) = self.restriction {
                let sum: f64 = cands.iter().map(|c| c.1).sum();
                if r.filter(v, cands) {
                    s[2] += 1.0;
                    let kept: f64 = cands.iter().map(|c| c.1).sum();
                    if kept > 0.0 {
                        cands.iter_mut().for_each(|c| c.1 *= sum / kept);
                    }
                }
            }
        } else if let Some(j) = on_jaw {
            // The jaw's share by the hinge's barycentric weights, the rest the head's.
            let share = j.share(at);
            cands.clear();
            for (m, w) in (self.jaw_base..).zip(j.barycentric(at)) {
                if share * w > 0.0 {
                    cands.push((m, share * w));
                }
            }
            s[6] += 1.0;
        } else if !self.diagram.inside_ring(p) {
            s[1] += 1.0;
            markers.fill(0);
            weights.fill(0.0);
            return;
        } else {
            self.weighting.candidates(p, cands, &mut scratch.sibson);
        }
        let projected = on_field.is_none() && on_jaw.is_none();
        if let Some(r) = self.restriction.filter(|_| projected) {
            let e = r.apply(v, p, cands);
            s[2] += f64::from(u8::from(e.restricted));
            s[3] += f64::from(u8::from(e.reweighted));
        }
        let raw: f64 = cands.iter().map(|c| c.1).sum();
        let sum = weights::top_k(cands, self.k, markers, weights);
        if sum > 0.0 {
            s[0] += 1.0;
            s[5] += 1.0 - sum;
        }
        s[4] += f64::from(u8::from(raw > 1.0 + 1e-9));
    }
}
