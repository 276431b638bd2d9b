//! Upper markers stay above the lip or lid line, lower markers below, whether the new mesh's
//! mouth and eyes are open or closed. The lines are those the binding finds
//! (`bind::restrict::slit`: the shortest surface path between the corners), seen in the face
//! frame: a vertex is on the upper side when it lies above the line at its own lateral place.

use crate::bind::restrict::{groups, slit};
use crate::face_frame::FaceFrame;
use crate::markerset::MarkerSet;
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use glam::DVec3;

/// One lip or lid line and the markers that must stay on either side of it.
pub struct Line {
    /// Which line: "mouth", "left eye" or "right eye".
    pub name: &'static str,
    /// Marker indices (into the names given) that must stay above the line.
    pub upper: Vec<u32>,
    /// Marker indices (into the names given) that must stay below the line.
    pub lower: Vec<u32>,
    /// The line in the frontal plane (x left, y up), sorted by x.
    points: Vec<[f64; 2]>,
}

impl Line {
    /// Height of `p` above the line at p's lateral place (the line's ends extend flat).
    pub fn height(&self, frame: &FaceFrame, p: DVec3) -> f64 {
        let [x, y] = frame.project_2d(p);
        let pts = &self.points;
        let k = pts.partition_point(|q| q[0] < x);
        let line_y = if k == 0 {
            pts[0][1]
        } else if k == pts.len() {
            pts[pts.len() - 1][1]
        } else {
            let (a, b) = (pts[k - 1], pts[k]);
            let t = if b[0] > a[0] {
                (x - a[0]) / (b[0] - a[0])
            } else {
                0.5
            };
            a[1] + t * (b[1] - a[1])
        };
        y - line_y
    }

    /// Whether marker `m` (an upper or lower one of this line) may sit at `p`.
    pub fn allows(&self, frame: &FaceFrame, m: u32, p: DVec3) -> bool {
        let h = self.height(frame, p);
        if self.upper.contains(&m) {
            h > 0.0
        } else if self.lower.contains(&m) {
            h < 0.0
        } else {
            true
        }
    }
}

/// The mouth's and both eyes' lines on `mesh` for markers `names` at `marker_vertex`; a pair
/// without two corners or a path between them has no line.
pub fn lines(
    mesh: &Mesh,
    topo: &Topology,
    set: &MarkerSet,
    names: &[String],
    marker_vertex: &[u32],
    frame: &FaceFrame,
) -> Vec<Line> {
    groups(set, names)
        .into_iter()
        .filter(|(_, upper, lower, _)| !upper.is_empty() && !lower.is_empty())
        .filter_map(|(name, upper, lower, eye)| {
            let path = slit(mesh, topo, set, names, marker_vertex, (&upper, &lower, eye));
            let mut points: Vec<[f64; 2]> = path
                .iter()
                .map(|&v| frame.project_2d(glam::Vec3::from(mesh.positions[v as usize]).as_dvec3()))
                .collect();
            points.sort_by(|a, b| a[0].total_cmp(&b[0]));
            (points.len() >= 2).then_some(Line {
                name,
                upper,
                lower,
                points,
            })
        })
        .collect()
}
