//! Labelling against a neutral reference (thesis §7.3.3, §7.4.3): every sampled frame is
//! aligned rigidly to the reference, projected into the reference's frontal plane, and each
//! marker takes the name of the reference Voronoi cell it hits most often.
//!
//! The thesis aligns with known head-marker names; a cleaned take has only meaningless names,
//! so a tentative correspondence comes first from registering one frame's cloud to the
//! reference cloud (PCA starts + ICP with a one-to-one assignment).

use super::register::{assign, kabsch, principal_axes, register};
use crate::error::{Error, Result};
use crate::face_frame::FaceFrame;
use crate::markerset::MarkerSet;
use crate::mocap::Take;
use glam::DVec3;
use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation};
use std::collections::HashSet;

/// Options of [`label_take`].
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct LabelOptions {
    /// Label from every n-th frame only; the thesis found one in 300 stable (§7.4.3), 10 is
    /// still cheap and tolerates short takes.
    pub every_nth_frame: usize,
}

impl Default for LabelOptions {
    fn default() -> Self {
        LabelOptions {
            every_nth_frame: 10,
        }
    }
}

/// Named marker positions of a neutral pose (the thesis's per-actor reference file).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Reference {
    /// Marker names; `validate` requires them unique and in the marker set.
    pub labels: Vec<String>,
    /// Neutral position of each labelled marker, metres.
    pub positions: Vec<[f64; 3]>,
}

impl Reference {
    /// One frame of a labelled take; every marker must be present in it.
    pub fn from_take_frame(take: &Take, frame: usize) -> Result<Reference> {
        if frame >= take.frames() {
            return Err(Error::invalid_field(
                "labelling",
                "frame",
                format!(
                    "reference frame {frame} is past the take's {} frames",
                    take.frames()
                ),
            ));
        }
        let missing: Vec<&str> = (0..take.markers())
            .filter(|&m| take.is_missing(frame, m))
            .map(|m| take.labels[m].as_str())
            .collect();
        if !missing.is_empty() {
            return Err(Error::invalid_field(
                "labelling",
                "frame",
                format!(
                    "reference frame {frame} lacks markers: {}",
                    missing.join(", ")
                ),
            ));
        }
        Ok(Reference {
            labels: take.labels.clone(),
            positions: take.frame(frame).to_vec(),
        })
    }

    /// Every label must be a unique marker of `set`, every position finite.
    pub fn validate(&self, set: &MarkerSet) -> Result<()> {
        if self.labels.len() != self.positions.len() {
            return Err(Error::invalid(
                "labelling",
                format!(
                    "reference has {} labels but {} positions",
                    self.labels.len(),
                    self.positions.len()
                ),
            ));
        }
        let unknown: Vec<&str> = self
            .labels
            .iter()
            .filter(|l| set.get(l).is_none())
            .map(String::as_str)
            .collect();
        if !unknown.is_empty() {
            return Err(Error::invalid(
                "labelling",
                format!(
                    "reference markers not in marker set '{}': {}",
                    set.name,
                    unknown.join(", ")
                ),
            ));
        }
        let mut seen = HashSet::new();
        for (l, p) in self.labels.iter().zip(&self.positions) {
            if !seen.insert(l.as_str()) {
                return Err(Error::invalid_field(
                    "labelling",
                    format!("labels[{l}]"),
                    format!("reference names '{l}' twice"),
                ));
            }
            if !p.iter().all(|v| v.is_finite()) {
                return Err(Error::invalid_field(
                    "labelling",
                    format!("labels[{l}]"),
                    format!("reference position of '{l}' is not finite"),
                ));
            }
        }
        Ok(())
    }
}

/// A take marker and the reference label it took.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LabelHit {
    /// The take's name of the marker.
    pub marker: String,
    /// The reference label it took.
    pub label: String,
    /// Share of sampled frames in which the marker hit that label's cell.
    pub frequency: f64,
}

/// What [`label_take`] decided.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Labelling {
    /// The reference label of every take marker, `None` where unresolved.
    pub names: Vec<Option<String>>,
    /// One entry per named take marker, with how often it hit its cell.
    pub hits: Vec<LabelHit>,
    /// Take markers left without a name: no majority, a tie, or no cell of their own.
    pub unresolved: Vec<String>,
}

/// Farthest a labelled marker may lie from its reference site in most frames, in median
/// reference spacings: expressions move facial markers a spacing or so; a marker two spacings
/// off is another marker.
const MAX_SPACINGS: f64 = 2.0;

/// Names every trajectory of `take` after the reference cell it hits most often.
pub fn label_take(
    take: &Take,
    reference: &Reference,
    set: &MarkerSet,
    opts: &LabelOptions,
) -> Result<Labelling> {
    reference.validate(set)?;
    let (n, m) = (take.markers(), reference.labels.len());
    let unlabelled = || Labelling {
        names: vec![None; n],
        hits: Vec::new(),
        unresolved: take.labels.clone(),
    };
    if n == 0 || m == 0 || take.frames() == 0 {
        return Ok(unlabelled());
    }
    let ref_pts: Vec<DVec3> = reference
        .positions
        .iter()
        .map(|p| DVec3::from(*p))
        .collect();

    // (1) Tentative correspondence from the fullest frame.
    let reg_frame = (0..take.frames())
        .max_by_key(|&f| {
            let present = (0..n).filter(|&i| !take.is_missing(f, i)).count();
            (present, std::cmp::Reverse(f))
        })
        .unwrap_or(0);
    let (src_idx, src_pts) = present_points(take, reg_frame);
    if src_pts.is_empty() {
        return Ok(unlabelled());
    }
    let tentative_src = register(&src_pts, &ref_pts);
    let mut tentative = vec![None; n];
    for (k, j) in tentative_src.into_iter().enumerate() {
        tentative[src_idx[k]] = j;
    }
    // Rigid-set pairs carry the per-frame alignment (thesis: head and ear markers).
    let rigid: HashSet<&str> = set.rigid_markers().collect();
    let rigid_pairs: Vec<(usize, usize)> = (0..n)
        .filter_map(|i| tentative[i].map(|j| (i, j)))
        .filter(|&(_, j)| rigid.contains(reference.labels[j].as_str()))
        .collect();
    let all_pairs: Vec<(usize, usize)> = (0..n)
        .filter_map(|i| tentative[i].map(|j| (i, j)))
        .collect();

    // (2) Reference Voronoi mask in the reference face frame, bounded by a ring of sites.
    let frame = FaceFrame::from_markers(&reference.labels, &reference.positions, set)
        .or_else(|_| pca_face_frame(&ref_pts))?;
    let mask = Mask::new(&ref_pts, &frame)?;

    // Hit counts per (take marker, reference label), and where each marker lay once aligned.
    let mut counts = vec![vec![0u32; m]; n];
    let mut sampled = 0u32;
    let mut aligned: Vec<Vec<Option<DVec3>>> = vec![Vec::new(); n];
    for f in (0..take.frames()).step_by(opts.every_nth_frame.max(1)) {
        let present = |pairs: &[(usize, usize)]| -> Vec<(usize, usize)> {
            pairs
                .iter()
                .copied()
                .filter(|&(i, _)| !take.is_missing(f, i))
                .collect()
        };
        let mut pairs = present(&rigid_pairs);
        if pairs.len() < 3 {
            pairs = present(&all_pairs);
        }
        if pairs.is_empty() {
            continue;
        }
        let src: Vec<DVec3> = pairs
            .iter()
            .map(|&(i, _)| DVec3::from(take.position(f, i)))
            .collect();
        let dst: Vec<DVec3> = pairs.iter().map(|&(_, j)| ref_pts[j]).collect();
        let (r, t) = kabsch(&src, &dst);
        sampled += 1;
        for (i, row) in counts.iter_mut().enumerate() {
            if take.is_missing(f, i) {
                aligned[i].push(None);
                continue;
            }
            let p = r * DVec3::from(take.position(f, i)) + t;
            aligned[i].push(Some(p));
            if let Some(j) = mask.cell(frame.project_2d(p)) {
                row[j] += 1;
            }
        }
    }

    // (3) One-to-one names by hit frequency (Hungarian on −count).
    let assigned = assign(n, m, |i, j| -(counts[i][j] as f64));
    // A cell at the edge of the mask reaches far past its site: a marker that lies there in
    // most frames, farther than `MAX_SPACINGS` reference spacings from the site, is not that
    // marker (a body marker aligned onto a face, say), however often it hits the cell.
    let spacing = crate::markerset::median_spacing(&ref_pts).unwrap_or(f64::INFINITY);
    let near_its_site = |i: usize, j: usize| {
        let mut d: Vec<f64> = aligned[i]
            .iter()
            .flatten()
            .map(|p| p.distance(ref_pts[j]))
            .collect();
        d.sort_by(f64::total_cmp);
        d.get(d.len() / 2)
            .is_some_and(|&median| median <= MAX_SPACINGS * spacing)
    };
    let mut names = vec![None; n];
    let mut hits = Vec::new();
    let mut unresolved = Vec::new();
    for i in 0..n {
        let label = assigned[i].filter(|&j| {
            let c = counts[i][j];
            // No majority of the sampled frames, or another marker hits the cell as often
            // and has it as its own best: ambiguous, leave it to the user.
            let majority = 2 * c > sampled;
            let tie =
                (0..n).any(|k| k != i && counts[k][j] == c && counts[k].iter().all(|&o| o <= c));
            majority && !tie && near_its_site(i, j)
        });
        match label {
            Some(j) => {
                names[i] = Some(reference.labels[j].clone());
                hits.push(LabelHit {
                    marker: take.labels[i].clone(),
                    label: reference.labels[j].clone(),
                    frequency: counts[i][j] as f64 / sampled.max(1) as f64,
                });
            }
            None => unresolved.push(take.labels[i].clone()),
        }
    }
    Ok(Labelling {
        names,
        hits,
        unresolved,
    })
}

/// Renames the labelled markers and puts them in the reference's order; unlabelled markers
/// follow in their original order with their names. Samples and provenance are kept.
pub fn apply_labels(take: &Take, labelling: &Labelling, reference: &Reference) -> Take {
    let mut order: Vec<usize> = Vec::with_capacity(take.markers());
    let mut labels = Vec::with_capacity(take.markers());
    for l in &reference.labels {
        if let Some(i) = (0..take.markers())
            .find(|&i| labelling.names.get(i).and_then(|n| n.as_deref()) == Some(l.as_str()))
        {
            order.push(i);
            labels.push(l.clone());
        }
    }
    let taken: HashSet<String> = labels.iter().cloned().collect();
    for i in 0..take.markers() {
        if !order.contains(&i) {
            order.push(i);
            // Keep the name unless it now belongs to a labelled marker.
            let name = &take.labels[i];
            labels.push(if taken.contains(name) {
                format!("{name} (unlabelled)")
            } else {
                name.clone()
            });
        }
    }
    let positions: Vec<[f64; 3]> = (0..take.frames())
        .flat_map(|f| order.iter().map(move |&i| take.position(f, i)))
        .collect();
    let mut out =
        Take::new(labels, take.rate_hz, positions).expect("same shape and rate as a valid take");
    out.first_frame = take.first_frame;
    out.source_units = take.source_units;
    for f in 0..take.frames() {
        for (k, &i) in order.iter().enumerate() {
            if !take.is_missing(f, i) {
                out.set(f, k, Some(take.position(f, i)), take.provenance(f, i));
            }
        }
    }
    out
}

fn present_points(take: &Take, f: usize) -> (Vec<usize>, Vec<DVec3>) {
    (0..take.markers())
        .filter(|&i| !take.is_missing(f, i))
        .map(|i| (i, DVec3::from(take.position(f, i))))
        .unzip()
}

/// Fallback when the reference lacks the regions the face frame needs: project along the
/// cloud's thinnest direction.
fn pca_face_frame(pts: &[DVec3]) -> Result<FaceFrame> {
    let (c, e) = principal_axes(pts);
    FaceFrame::new(c, e.y_axis, e.z_axis)
}

/// A reference site: its label index, or `None` for a bounding site.
struct Site {
    at: Point2<f64>,
    label: Option<usize>,
}

impl HasPosition for Site {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.at
    }
}

/// The reference Voronoi mask: the cell containing a point is that of its nearest site.
struct Mask {
    tri: DelaunayTriangulation<Site>,
}

impl Mask {
    fn new(ref_pts: &[DVec3], frame: &FaceFrame) -> Result<Mask> {
        let flat: Vec<[f64; 2]> = ref_pts.iter().map(|p| frame.project_2d(*p)).collect();
        let k = flat.len().max(1) as f64;
        let c = flat
            .iter()
            .fold([0.0, 0.0], |a, p| [a[0] + p[0] / k, a[1] + p[1] / k]);
        let radius = flat
            .iter()
            .map(|p| (p[0] - c[0]).hypot(p[1] - c[1]))
            .fold(0.0, f64::max)
            .max(1e-3);
        let mut tri = DelaunayTriangulation::<Site>::new();
        let mut insert = |at: [f64; 2], label| {
            tri.insert(Site {
                at: Point2::new(at[0], at[1]),
                label,
            })
            .map_err(|e| Error::invalid("reference Voronoi mask", format!("{e:?}")))
        };
        for (j, p) in flat.iter().enumerate() {
            insert(*p, Some(j))?;
        }
        // The thesis bounds the outer cells with extra sites (§7.4.3); a ring at 1.5 radii
        // makes points well outside the face hit no marker's cell.
        for s in 0..16 {
            let a = s as f64 * std::f64::consts::TAU / 16.0;
            let r = 1.5 * radius;
            insert([c[0] + r * a.cos(), c[1] + r * a.sin()], None)?;
        }
        Ok(Mask { tri })
    }

    fn cell(&self, p: [f64; 2]) -> Option<usize> {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return None;
        }
        self.tri
            .nearest_neighbor(Point2::new(p[0], p[1]))
            .and_then(|v| v.data().label)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    #[test]
    fn hungarian_beats_greedy_and_handles_rectangles() {
        // Greedy would take (0,0)=1 then (1,1)=10; the optimum is (0,1)+(1,0)=2+2.
        let c = [[1.0, 2.0], [2.0, 10.0]];
        assert_eq!(assign(2, 2, |i, j| c[i][j]), vec![Some(1), Some(0)]);
        let wide = [[5.0, 1.0, 3.0]];
        assert_eq!(assign(1, 3, |i, j| wide[i][j]), vec![Some(1)]);
        assert_eq!(assign(3, 1, |i, j| wide[j][i]), vec![None, Some(0), None]);
    }

    #[test]
    fn kabsch_recovers_a_rigid_motion() {
        let src: Vec<DVec3> = (0..7)
            .map(|k| DVec3::new(k as f64, (k * k % 5) as f64, (k % 3) as f64 * 0.5))
            .collect();
        let r = DMat3::from_quat(glam::DQuat::from_axis_angle(
            DVec3::new(1.0, 2.0, 0.5).normalize(),
            0.4,
        ));
        let t = DVec3::new(0.1, -2.0, 3.0);
        let dst: Vec<DVec3> = src.iter().map(|p| r * *p + t).collect();
        let (r2, t2) = kabsch(&src, &dst);
        assert!(r2.abs_diff_eq(r, 1e-9));
        assert!(t2.abs_diff_eq(t, 1e-9));
    }

    #[test]
    fn registration_finds_a_shuffled_rotated_cloud() {
        let dst: Vec<DVec3> = (0..12)
            .map(|k| {
                let a = k as f64 * 0.7;
                DVec3::new(a.cos() * (1.0 + k as f64 * 0.1), a.sin(), 0.05 * k as f64)
            })
            .collect();
        let r = DMat3::from_rotation_y(2.5) * DMat3::from_rotation_x(0.3);
        let perm: Vec<usize> = (0..12).map(|k| (k * 5) % 12).collect();
        let src: Vec<DVec3> = perm
            .iter()
            .map(|&j| r * dst[j] + DVec3::new(3.0, 1.0, 0.0))
            .collect();
        let a = register(&src, &dst);
        assert_eq!(a, perm.iter().map(|&j| Some(j)).collect::<Vec<_>>());
    }
}
