//! The lower jaw as a hinge. Teeth, gums and the mouth's inside are often separate parts no
//! marker sits on (facecap: 27 % of the head's vertices, half the motion of its performance),
//! and no weights over the skin markers make them follow a rigid jaw. So the jaw's opening is
//! estimated in every frame from the chin and lower-lip markers as one angle about a hinge
//! across the face, and carried by three virtual markers in the hinge's plane: a vertex's
//! barycentric weights over them reproduce the hinge's displacement field exactly (it is
//! affine across the axis and constant along it), so the deformation stays one sparse skinning
//! pass on the GPU and one joint per virtual marker in a glTF skin.
//!
//! The displacement is the linear field θ·a × (p − c) (a blendshape's straight-line motion,
//! not an arc). The hinge axis is the face frame's lateral axis; its line lies a third of the
//! way from the mouth up to the eyes and half the eye markers' span behind them, near the
//! middle of the ramus, about which the mandible turns as it opens (the condyle slides forward
//! while it does). That placement was read off one head, facecap's: fitted as a hinge to its
//! jawOpen shape, the line lies 0.007 eye spans from it. The take cannot place it instead: the
//! chin skin's motion barely prefers any line (README, "The jaw hinge").

use super::RetargetedMarker;
use crate::face_frame::FaceFrame;
use crate::markerset::{MarkerSet, Region};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Names of the virtual markers, in order.
pub const JAW_MARKERS: [&str; 3] = ["Jaw_A", "Jaw_B", "Jaw_C"];

/// The hinge, the markers that drive it and the virtual markers that carry it (mesh units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Jaw {
    /// The hinge axis: the face frame's lateral (left) axis, a unit vector.
    pub axis: [f64; 3],
    /// A point on the hinge line.
    pub centre: [f64; 3],
    /// The markers whose motion gives the opening angle (chin and lower lip).
    pub drivers: Vec<String>,
    /// Rest positions of `JAW_MARKERS`: a triangle across the axis around the whole mesh.
    pub markers: [[f64; 3]; 3],
    /// The face frame's up axis, a unit vector.
    pub up: [f64; 3],
    /// The angles (radians) below the forward axis about the hinge between which the inside of
    /// the mouth goes from the jaw (below the line to the mouth corners) to the head (above the
    /// line to the upper lip).
    pub share_angles: [f64; 2],
}

impl Jaw {
    /// The hinge for markers placed on a mesh, through `hinge` when given (a correspondence's
    /// `jaw_hinge`), or none when the marker set lacks the chin or lower-lip markers (two at
    /// least), the eyes or the mouth.
    pub fn place(
        markers: &[RetargetedMarker],
        set: &MarkerSet,
        frame: &FaceFrame,
        mesh_positions: &[[f32; 3]],
        hinge: Option<DVec3>,
    ) -> Option<Jaw> {
        let local = |m: &RetargetedMarker| frame.to_local(DVec3::from(m.position));
        let of = |keep: &dyn Fn(&RetargetedMarker) -> bool| -> Vec<DVec3> {
            markers.iter().filter(|m| keep(m)).map(local).collect()
        };
        let region =
            |m: &RetargetedMarker, r: Region| set.get(&m.name).is_some_and(|d| d.region == r);
        let lips = &set.surface;
        let eyes = of(&|m| region(m, Region::Eyes) || region(m, Region::Eyelids));
        let mouth = of(&|m| region(m, Region::Mouth));
        let corners = of(&|m| {
            region(m, Region::Mouth)
                && !lips.upper_lip.contains(&m.name)
                && !lips.lower_lip.contains(&m.name)
        });
        let upper = of(&|m| lips.upper_lip.contains(&m.name));
        let drivers: Vec<String> = markers
            .iter()
            .filter(|m| region(m, Region::Chin) || lips.lower_lip.contains(&m.name))
            .map(|m| m.name.clone())
            .collect();
        if drivers.len() < 2 || eyes.len() < 2 || mouth.is_empty() {
            return None;
        }
        let mean = |ps: &[DVec3]| ps.iter().sum::<DVec3>() / ps.len() as f64;
        let (eye, mouth_mean) = (mean(&eyes), mean(&mouth));
        let span = eyes.iter().map(|p| p.x).fold(f64::MIN, f64::max)
            - eyes.iter().map(|p| p.x).fold(f64::MAX, f64::min);
        let centre = match hinge {
            Some(h) => DVec3::new(eye.x, frame.to_local(h).y, frame.to_local(h).z),
            None => DVec3::new(
                eye.x,
                mouth_mean.y + (eye.y - mouth_mean.y) / 3.0,
                eye.z - 0.5 * span,
            ),
        };
        // Share angles: to the corners' mean, to the upper lip's mean (a step without either).
        let below = |p: DVec3| (centre.y - p.y).atan2(p.z - centre.z);
        let full = below(if corners.is_empty() {
            mouth_mean
        } else {
            mean(&corners)
        });
        let none = if upper.is_empty() {
            full
        } else {
            below(mean(&upper)).min(full)
        };
        // A right triangle whose legs are twice the mesh's extent across the axis holds it.
        let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
        for p in mesh_positions {
            let l = frame.to_local(glam::Vec3::from(*p).as_dvec3());
            (lo, hi) = (lo.min(l), hi.max(l));
        }
        let pad = 0.05 * (hi - lo);
        let (lo, hi) = (lo - pad, hi + pad);
        let corner = |y: f64, z: f64| DVec3::new(centre.x, y, z);
        let triangle = [
            corner(lo.y, lo.z),
            corner(lo.y + 2.0 * (hi.y - lo.y), lo.z),
            corner(lo.y, lo.z + 2.0 * (hi.z - lo.z)),
        ];
        Some(Jaw {
            axis: frame.left().to_array(),
            centre: frame.from_local(centre).to_array(),
            drivers,
            markers: triangle.map(|c| frame.from_local(c).to_array()),
            up: frame.up.to_array(),
            share_angles: [full, none],
        })
    }

    /// The hinge's displacement per unit angle at `p`: a × (p − c).
    fn field(&self, p: DVec3) -> DVec3 {
        DVec3::from(self.axis).cross(p - DVec3::from(self.centre))
    }

    /// The opening angle, least squares over the drivers' displacements from rest.
    pub fn opening(&self, rest: &[DVec3], now: &[DVec3]) -> f64 {
        let (mut num, mut den) = (0.0, 0.0);
        for (r, n) in rest.iter().zip(now) {
            let g = self.field(*r);
            num += g.dot(*n - *r);
            den += g.length_squared();
        }
        if den > 0.0 && num.is_finite() {
            num / den
        } else {
            0.0
        }
    }

    /// The virtual markers at opening `angle`.
    pub fn positions(&self, angle: f64) -> [DVec3; 3] {
        self.markers.map(|m| {
            let m = DVec3::from(m);
            m + angle * self.field(m)
        })
    }

    /// How much of a vertex inside the mouth follows the jaw, by its angle about the hinge:
    /// 1 below the line to the mouth corners, 0 above the line to the upper lip, linear
    /// between (the occlusal plane rises towards the hinge, so a height would not do).
    pub fn share(&self, p: DVec3) -> f64 {
        let (up, axis) = (DVec3::from(self.up), DVec3::from(self.axis));
        let d = p - DVec3::from(self.centre);
        let below = (-d.dot(up)).atan2(d.dot(axis.cross(up)));
        let [full, none] = self.share_angles;
        if below >= full {
            1.0
        } else if below <= none {
            0.0
        } else {
            (below - none) / (full - none)
        }
    }

    /// Barycentric weights of `p` over the virtual markers, taken across the axis (all in
    /// [0, 1] for any point of the mesh the triangle was drawn around).
    pub fn barycentric(&self, p: DVec3) -> [f64; 3] {
        let axis = DVec3::from(self.axis);
        let flat = |q: DVec3| q - axis * axis.dot(q);
        let [a, b, c] = self.markers.map(|m| flat(DVec3::from(m)));
        let (e1, e2, d) = (b - a, c - a, flat(p) - a);
        let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
        let det = d11 * d22 - d12 * d12;
        if det.abs() < f64::MIN_POSITIVE {
            return [1.0, 0.0, 0.0];
        }
        let (d1, d2) = (d.dot(e1), d.dot(e2));
        let v = (d22 * d1 - d12 * d2) / det;
        let w = (d11 * d2 - d12 * d1) / det;
        [1.0 - v - w, v, w]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jaw() -> Jaw {
        Jaw {
            axis: [1.0, 0.0, 0.0],
            centre: [0.0, 0.0, -1.0],
            drivers: vec!["Chin".into(), "Mouth_Down".into()],
            markers: [[0.0, -2.0, -2.0], [0.0, 4.0, -2.0], [0.0, -2.0, 4.0]],
            up: [0.0, 1.0, 0.0],
            share_angles: [0.4, 0.2],
        }
    }

    #[test]
    fn barycentric_weights_reproduce_the_hinge_field() {
        let j = jaw();
        let moved = j.positions(0.1);
        for p in [DVec3::new(0.3, -1.0, 0.5), DVec3::new(-0.2, 0.4, 1.2)] {
            let w = j.barycentric(p);
            assert!(w.iter().all(|&x| (0.0..=1.0).contains(&x)), "{w:?}");
            let carried: DVec3 = (0..3)
                .map(|k| w[k] * (moved[k] - DVec3::from(j.markers[k])))
                .sum();
            let exact = 0.1 * j.field(p);
            assert!((carried - exact).length() < 1e-12, "{carried} vs {exact}");
        }
    }

    #[test]
    fn the_opening_is_recovered_from_the_drivers() {
        let j = jaw();
        let rest = [DVec3::new(0.0, -1.0, 1.0), DVec3::new(0.1, -0.6, 1.1)];
        let now: Vec<DVec3> = rest.iter().map(|&r| r + 0.07 * j.field(r)).collect();
        assert!((j.opening(&rest, &now) - 0.07).abs() < 1e-12);
        assert_eq!(j.opening(&rest, &rest), 0.0);
    }

    #[test]
    fn the_share_falls_from_the_corners_to_the_upper_lip() {
        let j = jaw();
        // Forward is +z here; the hinge sits at z = −1.
        let at = |angle: f64| DVec3::new(0.0, -angle.tan(), 0.0);
        assert_eq!(j.share(at(0.5)), 1.0);
        assert!((j.share(at(0.3)) - 0.5).abs() < 1e-12);
        assert_eq!(j.share(at(0.1)), 0.0);
    }
}
