//! Geometry the improved retargeting mode adds to the thesis: a similarity pre-alignment of the
//! marker cloud onto the mesh, and snapping points onto the mesh surface.

use crate::clean::rigid::kabsch;
use crate::mesh::Mesh;
use glam::{DQuat, DVec3};
use serde::{Deserialize, Serialize};

/// `p ↦ scale · R p + t`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Similarity {
    /// Uniform scale, target units per source unit (positive).
    pub scale: f64,
    /// Rotation R, applied before the scale.
    pub rotation: DQuat,
    /// Translation t, in target units.
    pub translation: DVec3,
}

impl Similarity {
    /// The map that leaves every point where it is.
    pub const IDENTITY: Similarity = Similarity {
        scale: 1.0,
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
    };

    /// Maps one point: `scale · R p + t`.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.rotation * p * self.scale + self.translation
    }

    /// Least-squares similarity from `from` onto `to` (Umeyama): the rotation of the Kabsch fit,
    /// then the scale that best maps the centred, rotated source onto the centred target. `None`
    /// for fewer than 3 non-collinear points.
    pub fn fit(from: &[DVec3], to: &[DVec3]) -> Option<Similarity> {
        let rigid = kabsch(from, to)?;
        let n = from.len() as f64;
        let cf = from.iter().copied().sum::<DVec3>() / n;
        let ct = to.iter().copied().sum::<DVec3>() / n;
        let (mut num, mut den) = (0.0, 0.0);
        for (p, q) in from.iter().zip(to) {
            let a = rigid.rotation * (*p - cf);
            num += a.dot(*q - ct);
            den += a.length_squared();
        }
        let scale = num / den;
        if !(scale.is_finite() && scale > 0.0) {
            return None;
        }
        Some(Similarity {
            scale,
            rotation: rigid.rotation,
            translation: ct - rigid.rotation * cf * scale,
        })
    }
}

/// The closest point of triangle (a, b, c) to p (Ericson, Real-Time Collision Detection §5.1.5:
/// Voronoi regions of the vertices, edges and face).
pub(crate) fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// The nearest point on the mesh surface and the nearest vertex to that point. A scan over all
/// triangles: retargeting snaps tens of markers, so 41 × 20 k triangle tests take milliseconds
/// and a BVH would buy nothing. `None` for a mesh without triangles.
pub fn snap_to_surface(mesh: &Mesh, p: DVec3) -> Option<(DVec3, u32)> {
    let v = |i: u32| DVec3::from(glam::Vec3::from(mesh.positions[i as usize]));
    let mut best: Option<(f64, DVec3, [u32; 3])> = None;
    for tri in &mesh.triangles {
        if tri.iter().any(|&i| i as usize >= mesh.positions.len()) {
            continue;
        }
        let q = closest_on_triangle(p, v(tri[0]), v(tri[1]), v(tri[2]));
        let d = (q - p).length_squared();
        if best.is_none_or(|(bd, _, _)| d < bd) {
            best = Some((d, q, *tri));
        }
    }
    let (_, q, tri) = best?;
    let vertex = tri.iter().copied().min_by(|&a, &b| {
        (v(a) - q)
            .length_squared()
            .total_cmp(&(v(b) - q).length_squared())
    })?;
    Some((q, vertex))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn similarity_is_recovered_exactly() {
        let from: Vec<DVec3> = (0..8)
            .map(|i| {
                let t = i as f64;
                DVec3::new(t.sin(), (t * 0.7).cos(), (t * 1.9).sin() * 0.5)
            })
            .collect();
        let truth = Similarity {
            scale: 23.5,
            rotation: DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -1.2, 2.0),
            translation: DVec3::new(1.0, -2.0, 0.5),
        };
        let to: Vec<DVec3> = from.iter().map(|p| truth.apply(*p)).collect();
        let fit = Similarity::fit(&from, &to).unwrap();
        assert!((fit.scale - truth.scale).abs() < 1e-9);
        for (p, q) in from.iter().zip(&to) {
            assert!((fit.apply(*p) - *q).length() < 1e-9);
        }
    }

    #[test]
    fn snaps_onto_faces_edges_and_vertices() {
        let mesh = Mesh {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            triangles: vec![[0, 1, 2]],
            ..Mesh::default()
        };
        let (q, v) = snap_to_surface(&mesh, DVec3::new(0.2, 0.2, 3.0)).unwrap();
        assert!((q - DVec3::new(0.2, 0.2, 0.0)).length() < 1e-12 && v == 0);
        let (q, _) = snap_to_surface(&mesh, DVec3::new(1.0, 1.0, 0.0)).unwrap();
        assert!((q - DVec3::new(0.5, 0.5, 0.0)).length() < 1e-12);
        let (q, v) = snap_to_surface(&mesh, DVec3::new(2.0, -1.0, 0.0)).unwrap();
        assert!((q - DVec3::X).length() < 1e-12 && v == 1);
        assert!(snap_to_surface(&Mesh::default(), DVec3::ZERO).is_none());
    }
}
