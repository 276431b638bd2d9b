//! Motion retargeting (thesis §8.3.2): a marker's displacement from its rest pose in the take is
//! scaled into the mesh's range of motion. Boxes are measured in each side's face frame (x left,
//! y up, z forward): the thesis' Blender scenes shared one set of axes, here the take and the
//! mesh need not. Each marker gets one 3 × 3 map, take displacement (metres) → mesh units.

use crate::face_frame::FaceFrame;
use crate::markerset::{MarkerSet, Region};
use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

/// How displacements are scaled.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum MotionScaling {
    /// The global face box of eq. 8.18 for every marker.
    Global,
    /// Oriented boxes (eq. 8.19–8.24) for the mouth, eye and forehead areas, the global box
    /// for the rest.
    Regions,
    /// One least-squares similarity (rotation and uniform scale, Umeyama) of the rest markers
    /// of the take onto the mesh for every marker. Not in the thesis: a box is measured from a
    /// few extreme markers, so an expression in the take's rest frame (a parted lip, a raised
    /// brow) changes its gain; a fit to every marker averages that out, and a take sampled
    /// from the mesh itself moves each marker vertex as the marker moved.
    Similarity,
}

/// The global box (eq. 8.18): extents before (take, metres) and after (mesh units) along the
/// face frame's left, up and forward axes, and their ratios.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GlobalBox {
    /// Extents in the take along left, up, forward, metres.
    pub before: [f64; 3],
    /// Extents on the mesh along left, up, forward, mesh units.
    pub after: [f64; 3],
    /// `after / before` per axis: the scaling factors s_x, s_y, s_z, mesh units per metre.
    pub factors: [f64; 3],
    /// Which markers span each axis, e.g. "cheeks x".
    pub spans: [String; 3],
}

/// One area's oriented box (eq. 8.19–8.24).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionBox {
    /// The area it scales: "mouth", "eyes" or "forehead".
    pub area: String,
    /// The markers it was measured from, and whose displacements it scales.
    pub markers: Vec<String>,
    /// Principal axes of the take's markers in the take's face frame, by decreasing spread.
    pub axes: [[f64; 3]; 3],
    /// Spread of the take's markers along each axis, metres.
    pub before: [f64; 3],
    /// Spread of the mesh's markers along the matching mesh axis, mesh units.
    pub after: [f64; 3],
    /// Scale per axis, mesh units per metre: `after / before`, or the global box's for a thin axis.
    pub factors: [f64; 3],
    /// Axes too thin to measure (fewer than 4 markers, or a spread under 10 % of the widest)
    /// take the global box's factor along them instead.
    pub from_global: [bool; 3],
}

/// The areas of §8.3.2 and the marker-set regions each is made of.
const AREAS: [(&str, &[Region]); 3] = [
    ("mouth", &[Region::Mouth]),
    ("eyes", &[Region::Brows, Region::Eyelids, Region::Eyes]),
    ("forehead", &[Region::Forehead]),
];

/// Markers named on both sides with their rest positions: take (metres) and mesh (mesh units).
pub struct RestPairs<'a> {
    /// Marker names; the two position slices are in this order.
    pub names: &'a [String],
    /// Rest positions in the take, metres.
    pub take: &'a [DVec3],
    /// Rest positions on the mesh, mesh units.
    pub mesh: &'a [DVec3],
}

fn local(frame: &FaceFrame, p: DVec3) -> DVec3 {
    frame.to_local(p)
}

/// Face-frame basis as columns (left, up, forward): local → world.
fn basis(frame: &FaceFrame) -> DMat3 {
    DMat3::from_cols(frame.left(), frame.up, frame.forward)
}

/// The global box of eq. 8.18 from the marker set's regions: width across the cheeks, height
/// from the highest forehead marker to the lowest chin marker, depth from the most frontal nose
/// marker back to the ears (to the rearmost cheek marker when the set has no ear markers, as
/// the AnimFace layout has none). `None` when a region is missing.
pub fn global_box(
    pairs: &RestPairs,
    set: &MarkerSet,
    take_frame: &FaceFrame,
    mesh_frame: &FaceFrame,
) -> Option<GlobalBox> {
    let in_region = |r: Region| -> Vec<usize> {
        (0..pairs.names.len())
            .filter(|&i| set.get(&pairs.names[i]).is_some_and(|m| m.region == r))
            .collect()
    };
    let (cheeks, forehead, chin, nose, ears) = (
        in_region(Region::Cheeks),
        in_region(Region::Forehead),
        in_region(Region::Chin),
        in_region(Region::Nose),
        in_region(Region::Ears),
    );
    if cheeks.len() < 2 || forehead.is_empty() || chin.is_empty() || nose.is_empty() {
        return None;
    }
    let back = if ears.is_empty() { &cheeks } else { &ears };
    let extents = |pts: &[DVec3], frame: &FaceFrame| -> [f64; 3] {
        let l = |i: usize| local(frame, pts[i]);
        let max = |ids: &[usize], k: usize| ids.iter().map(|&i| l(i)[k]).fold(f64::MIN, f64::max);
        let min = |ids: &[usize], k: usize| ids.iter().map(|&i| l(i)[k]).fold(f64::MAX, f64::min);
        [
            max(&cheeks, 0) - min(&cheeks, 0),
            max(&forehead, 1) - min(&chin, 1),
            max(&nose, 2) - min(back, 2),
        ]
    };
    let before = extents(pairs.take, take_frame);
    let after = extents(pairs.mesh, mesh_frame);
    if before.iter().any(|d| !(*d > 0.0)) || after.iter().any(|d| !(*d > 0.0)) {
        return None;
    }
    Some(GlobalBox {
        before,
        after,
        factors: [0, 1, 2].map(|k| after[k] / before[k]),
        spans: [
            "cheeks x".to_string(),
            "forehead top to chin bottom y".to_string(),
            format!(
                "nose front to {} z",
                if ears.is_empty() {
                    "cheeks back"
                } else {
                    "ears"
                }
            ),
        ],
    })
}

/// Principal axes and spreads (max − min along each) of points, by decreasing variance.
fn principal(points: &[DVec3]) -> ([DVec3; 3], [f64; 3]) {
    let c = points.iter().copied().sum::<DVec3>() / points.len().max(1) as f64;
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    for p in points {
        let d = nalgebra::Vector3::new(p.x - c.x, p.y - c.y, p.z - c.z);
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let axes = order.map(|k| {
        let v = eig.eigenvectors.column(k);
        DVec3::new(v[0], v[1], v[2])
    });
    let spread = axes.map(|a| {
        let (lo, hi) = points.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
            let x = (*p - c).dot(a);
            (lo.min(x), hi.max(x))
        });
        (hi - lo).max(0.0)
    });
    (axes, spread)
}

/// The oriented box of one area: the take's principal axes, matched to the mesh's by direction
/// (the face frames make both sides' local axes anatomical), with a factor per axis.
pub fn region_box(
    area: &str,
    regions: &[Region],
    pairs: &RestPairs,
    set: &MarkerSet,
    take_frame: &FaceFrame,
    mesh_frame: &FaceFrame,
    global: &[f64; 3],
) -> Option<RegionBox> {
    let ids: Vec<usize> = (0..pairs.names.len())
        .filter(|&i| {
            set.get(&pairs.names[i])
                .is_some_and(|m| regions.contains(&m.region))
        })
        .collect();
    if ids.len() < 2 {
        return None;
    }
    let before_pts: Vec<DVec3> = ids
        .iter()
        .map(|&i| local(take_frame, pairs.take[i]))
        .collect();
    let after_pts: Vec<DVec3> = ids
        .iter()
        .map(|&i| local(mesh_frame, pairs.mesh[i]))
        .collect();
    let (axes_b, spread_b) = principal(&before_pts);
    let (axes_a, spread_a) = principal(&after_pts);
    let widest = spread_b[0].max(f64::MIN_POSITIVE);
    let mut used = [false; 3];
    let mut out = RegionBox {
        area: area.to_string(),
        markers: ids.iter().map(|&i| pairs.names[i].clone()).collect(),
        axes: axes_b.map(|a| a.to_array()),
        before: spread_b,
        after: [0.0; 3],
        factors: [1.0; 3],
        from_global: [false; 3],
    };
    for (k, axis) in axes_b.iter().enumerate() {
        let j = (0..3)
            .filter(|&j| !used[j])
            .max_by(|&x, &y| {
                axis.dot(axes_a[x])
                    .abs()
                    .total_cmp(&axis.dot(axes_a[y]).abs())
            })
            .unwrap_or(k);
        used[j] = true;
        out.after[k] = spread_a[j];
        let thin = ids.len() < 4 || spread_b[k] < 0.1 * widest || !(spread_a[j] > 0.0);
        out.from_global[k] = thin;
        // Along a thin axis: the global factor in that direction, aᵀ diag(g) a.
        out.factors[k] = if thin {
            (0..3).map(|c| axis[c] * axis[c] * global[c]).sum()
        } else {
            spread_a[j] / spread_b[k]
        };
    }
    Some(out)
}

/// The displacement map of a global box: B_mesh · diag(s) · B_takeᵀ.
pub fn global_map(factors: &[f64; 3], take_frame: &FaceFrame, mesh_frame: &FaceFrame) -> DMat3 {
    basis(mesh_frame)
        * DMat3::from_diagonal(DVec3::from_array(*factors))
        * basis(take_frame).transpose()
}

/// The displacement map of an oriented box: B_mesh · (E diag(s) Eᵀ) · B_takeᵀ, E its axes in the
/// take's face frame.
pub fn region_map(b: &RegionBox, take_frame: &FaceFrame, mesh_frame: &FaceFrame) -> DMat3 {
    let e = DMat3::from_cols_array_2d(&b.axes);
    let s = e * DMat3::from_diagonal(DVec3::from_array(b.factors)) * e.transpose();
    basis(mesh_frame) * s * basis(take_frame).transpose()
}

/// Every area's box that can be measured.
pub fn region_boxes(
    pairs: &RestPairs,
    set: &MarkerSet,
    take_frame: &FaceFrame,
    mesh_frame: &FaceFrame,
    global: &[f64; 3],
) -> Vec<RegionBox> {
    AREAS
        .iter()
        .filter_map(|(area, regions)| {
            region_box(area, regions, pairs, set, take_frame, mesh_frame, global)
        })
        .collect()
}

/// The area (of `AREAS`) a marker's displacement is scaled by, if any.
pub fn area_of(set: &MarkerSet, name: &str) -> Option<&'static str> {
    let region = set.get(name)?.region;
    AREAS
        .iter()
        .find(|(_, regions)| regions.contains(&region))
        .map(|(a, _)| *a)
}
