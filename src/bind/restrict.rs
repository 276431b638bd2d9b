//! Surface restriction (thesis §8.4.3): a vertex takes no weight from a marker on the other side
//! of the mouth or of an eye. Sides are decided on the surface, not in the projection: a vertex
//! belongs to the lip (or eyelid) whose markers are nearer along the mesh's edges. Where the
//! mesh has a hole there, paths must go around it, so the hole splits the surface. A closed
//! mouth or eye is cut open first along the shortest surface path between its corners (the
//! lip or lid line), so paths must go around that slit the same way.

use super::voronoi::dist;
use crate::markerset::{MarkerSet, Region};
use crate::mesh::geodesic::{shortest_path, surface_distances};
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use glam::Vec3;
use rayon::prelude::*;

/// Side of a pair per vertex.
const UPPER: i8 = 1;
const LOWER: i8 = -1;
const FAR: i8 = 0;

struct Pair {
    /// Per vertex: UPPER, LOWER or FAR (beyond the search, unrestricted).
    side: Vec<i8>,
    /// The slit's canonical vertices (the corner-to-corner path), empty when there is none.
    slit: Vec<u32>,
}

/// The elliptical re-weighting of one eyelid marker (eq. 8.31), in the projection.
struct Eyelid {
    marker: u32,
    pair: usize,
    side: i8,
    centre: [f64; 2],
    axis: [f64; 2],
    sigma: [f64; 2],
    /// Factor that brings the ellipse to 1 at the marker.
    peak: f64,
}

/// The surface restriction of one binding (§8.4.3): the side of the mouth and of each eye
/// every vertex lies on, and the eyelid ellipses.
pub struct Restriction {
    pairs: Vec<Pair>,
    /// Per marker: (pair, side) of its group, if any.
    group: Vec<Option<(usize, i8)>>,
    eyelids: Vec<Eyelid>,
    /// One line per mouth or eye saying how it was split, or why it was not restricted.
    pub notes: Vec<String>,
}

/// What restriction did to one vertex.
#[derive(Default, Clone, Copy)]
pub struct Effect {
    /// Candidates from across the mouth or an eye were dropped.
    pub restricted: bool,
    /// An eyelid marker's ellipse re-weighted the vertex.
    pub reweighted: bool,
}

impl Restriction {
    /// Sets up the mouth and both eyes from the marker set's lip and eyelid groups.
    /// `marker_vertex` is each marker's vertex, `marker_2d` its projection.
    pub fn new(
        mesh: &Mesh,
        topo: &Topology,
        set: &MarkerSet,
        names: &[String],
        marker_vertex: &[u32],
        marker_2d: &[[f64; 2]],
    ) -> Restriction {
        let groups = groups(set, names);
        let mut out = Restriction {
            pairs: Vec::new(),
            group: vec![None; names.len()],
            eyelids: Vec::new(),
            notes: Vec::new(),
        };
        let at = |m: u32| Vec3::from(mesh.positions[marker_vertex[m as usize] as usize]);
        // Only the skin's own holes open a mouth or an eye: not the rim of teeth, a mouth bag
        // or an eyeball modelled apart.
        let skin = crate::register::surface::parts_holding(mesh, topo, marker_vertex);
        // The three pairs' surface searches are independent: one thread each.
        let parted: Vec<Option<(Pair, Option<usize>)>> = groups
            .par_iter()
            .map(|(_, upper, lower, eye)| {
                if upper.is_empty() || lower.is_empty() {
                    return None;
                }
                let span = pair_span(upper, lower, &at);
                let hole = hole_between(mesh, topo, &skin, (upper, lower), &at, span);
                // A hole already parts the sides; a closed mouth or eye is cut along its line.
                let slit = match hole {
                    Some(_) => Vec::new(),
                    None => slit(mesh, topo, set, names, marker_vertex, (upper, lower, *eye)),
                };
                let side = pair_sides(mesh, topo, marker_vertex, (upper, lower), span, &slit);
                Some((Pair { side, slit }, hole))
            })
            .collect();
        for ((name, upper, lower, eye), parted) in groups.into_iter().zip(parted) {
            let Some((pair, hole)) = parted else {
                out.notes.push(format!(
                    "{name}: the marker set names no upper or lower markers here; not restricted"
                ));
                continue;
            };
            out.notes.push(hole_note(name, hole));
            let p = out.pairs.len();
            out.pairs.push(pair);
            for &m in &upper {
                out.group[m as usize] = Some((p, UPPER));
            }
            for &m in &lower {
                out.group[m as usize] = Some((p, LOWER));
            }
            if eye {
                out.eyelids
                    .extend(eyelids(p, &upper, &lower, set, names, marker_2d));
            }
        }
        out
    }

    /// The edges (canonical vertex pairs) that cross the lip line or a lid line: from a vertex
    /// of a slit to a neighbour on the other side. Dropping them cuts a closed mouth or eye
    /// open, as an open one's hole does, so a field solved on the surface cannot pass across.
    pub fn slit_edges(&self, topo: &Topology) -> Vec<(u32, u32)> {
        let mut edges = Vec::new();
        for pair in &self.pairs {
            for &v in &pair.slit {
                for &n in topo.neighbours(v) {
                    let (a, b) = (pair.side[v as usize], pair.side[n as usize]);
                    if a != FAR && b != FAR && a != b {
                        edges.push((v, n));
                    }
                }
            }
        }
        edges
    }

    /// Drops the candidates of vertex `v` from the other side of the mouth or an eye; true when
    /// one was dropped.
    pub fn filter(&self, v: usize, cands: &mut Vec<(u32, f64)>) -> bool {
        let before = cands.len();
        cands.retain(|(m, _)| match self.group[*m as usize] {
            Some((pair, side)) => {
                let s = self.pairs[pair].side[v];
                s == FAR || s == side
            }
            None => true,
        });
        cands.len() != before
    }

    /// Drops candidates from across a hole, then applies the eyelid re-weighting.
    pub fn apply(&self, v: usize, p: [f64; 2], cands: &mut Vec<(u32, f64)>) -> Effect {
        let mut effect = Effect {
            restricted: self.filter(v, cands),
            ..Effect::default()
        };
        for e in &self.eyelids {
            if self.pairs[e.pair].side[v] != e.side {
                continue;
            }
            let d = [p[0] - e.centre[0], p[1] - e.centre[1]];
            let x = d[0] * e.axis[0] + d[1] * e.axis[1];
            let y = -d[0] * e.axis[1] + d[1] * e.axis[0];
            let w = (e.peak
                * (-(x * x) / (2.0 * e.sigma[0].powi(2)) - (y * y) / (2.0 * e.sigma[1].powi(2)))
                    .exp())
            .min(1.0);
            // Only the lid's own (restricted) support is re-weighted: elsewhere, and at other
            // markers' vertices, the method's weights stand.
            if !cands.iter().any(|c| c.0 == e.marker) {
                continue;
            }
            let others: f64 = cands.iter().filter(|c| c.0 != e.marker).map(|c| c.1).sum();
            // The eyelid marker takes the ellipse; the others share what is left.
            let scale = if others > 0.0 {
                ((1.0 - w) / others).min(1.0)
            } else {
                1.0
            };
            cands.retain(|c| c.0 != e.marker);
            for c in cands.iter_mut() {
                c.1 *= scale;
            }
            if w >= super::weights::NEGLIGIBLE {
                cands.push((e.marker, w));
            }
            effect.reweighted = true;
        }
        effect
    }
}

/// The mouth and both eyes: (name, upper markers, lower markers, is an eye), as indices into
/// `names`.
pub(crate) fn groups(
    set: &MarkerSet,
    names: &[String],
) -> [(&'static str, Vec<u32>, Vec<u32>, bool); 3] {
    let index = |list: &[String]| -> Vec<u32> {
        list.iter()
            .filter_map(|n| names.iter().position(|m| m == n).map(|i| i as u32))
            .collect()
    };
    let s = &set.surface;
    [
        ("mouth", index(&s.upper_lip), index(&s.lower_lip), false),
        (
            "left eye",
            index(&s.left_upper_eyelid),
            index(&s.left_lower_eyelid),
            true,
        ),
        (
            "right eye",
            index(&s.right_upper_eyelid),
            index(&s.right_lower_eyelid),
            true,
        ),
    ]
}

/// One pair's slit: the shortest surface path between its corners (the lip or lid line), as
/// canonical vertices; empty without two corner markers or a path between them.
pub(crate) fn slit(
    mesh: &Mesh,
    topo: &Topology,
    set: &MarkerSet,
    names: &[String],
    marker_vertex: &[u32],
    (upper, lower, eye): (&[u32], &[u32], bool),
) -> Vec<u32> {
    let at = |m: u32| Vec3::from(mesh.positions[marker_vertex[m as usize] as usize]);
    corners(set, names, upper, lower, eye, &at)
        .and_then(|(a, b)| {
            let (va, vb) = (marker_vertex[a as usize], marker_vertex[b as usize]);
            shortest_path(mesh, topo, va, vb, 3.0 * at(a).distance(at(b)))
        })
        .unwrap_or_default()
}

/// Each vertex's side of one pair (UPPER, LOWER or FAR) by which lip (or lid) is nearer along
/// the surface, which does not pass the slit (empty where a hole parts them).
fn pair_sides(
    mesh: &Mesh,
    topo: &Topology,
    marker_vertex: &[u32],
    (upper, lower): (&[u32], &[u32]),
    span: f32,
    slit: &[u32],
) -> Vec<i8> {
    // Search as far as the pair's own size times five: beyond, no marker of the pair holds
    // weight worth restricting.
    let limit = 5.0 * span.max(1e-6);
    let src = |g: &[u32]| {
        g.iter()
            .map(|&m| marker_vertex[m as usize])
            .collect::<Vec<_>>()
    };
    let cut = (!slit.is_empty()).then(|| {
        let mut mask = vec![false; mesh.vertex_count()];
        for &v in slit {
            mask[v as usize] = true;
        }
        mask
    });
    let du = surface_distances(mesh, topo, &src(upper), limit, cut.as_deref());
    let dl = surface_distances(mesh, topo, &src(lower), limit, cut.as_deref());
    du.iter()
        .zip(&dl)
        .map(|(u, l)| match (u.is_finite(), l.is_finite()) {
            (false, false) => FAR,
            _ if u <= l => UPPER,
            _ => LOWER,
        })
        .collect()
}

/// The pair's size: the largest distance from an upper to a lower marker.
fn pair_span(upper: &[u32], lower: &[u32], at: &dyn Fn(u32) -> Vec3) -> f32 {
    upper
        .iter()
        .flat_map(|&a| lower.iter().map(move |&b| (a, b)))
        .map(|(a, b)| at(a).distance(at(b)))
        .fold(0.0f32, f32::max)
}

/// The two markers at the ends of the pair's slit: the mouth's corners (mouth markers in
/// neither lip) or the eye's corners (eye-region markers), nearest the pair.
fn corners(
    set: &MarkerSet,
    names: &[String],
    upper: &[u32],
    lower: &[u32],
    eye: bool,
    at: &dyn Fn(u32) -> Vec3,
) -> Option<(u32, u32)> {
    let centre = upper.iter().chain(lower).map(|&m| at(m)).sum::<Vec3>()
        / (upper.len() + lower.len()) as f32;
    let region = if eye { Region::Eyes } else { Region::Mouth };
    let mut c: Vec<u32> = (0..names.len() as u32)
        .filter(|m| !upper.contains(m) && !lower.contains(m))
        .filter(|&m| {
            set.get(&names[m as usize])
                .is_some_and(|d| d.region == region)
        })
        .collect();
    c.sort_by(|&a, &b| at(a).distance(centre).total_cmp(&at(b).distance(centre)));
    (c.len() >= 2).then(|| (c[0], c[1]))
}

/// The skin's hole between the pair's markers, if it has one (a boundary loop of a part in
/// `skin` whose centre is nearer the pair than its size): its number of boundary vertices.
fn hole_between(
    mesh: &Mesh,
    topo: &Topology,
    skin: &[bool],
    (upper, lower): (&[u32], &[u32]),
    at: &dyn Fn(u32) -> Vec3,
    span: f32,
) -> Option<usize> {
    let all: Vec<Vec3> = upper.iter().chain(lower).map(|&m| at(m)).collect();
    let centre = all.iter().copied().sum::<Vec3>() / all.len() as f32;
    topo.boundary_loops()
        .iter()
        .filter(|l| {
            l.first()
                .is_some_and(|&v| skin[topo.weld[v as usize] as usize])
        })
        .find(|l| {
            let c = l
                .iter()
                .map(|&v| Vec3::from(mesh.positions[v as usize]))
                .sum::<Vec3>()
                / l.len().max(1) as f32;
            c.distance(centre) < span
        })
        .map(|l| l.len())
}

/// What splits the pair's two sides, for the binding's notes.
fn hole_note(name: &str, hole: Option<usize>) -> String {
    match hole {
        Some(n) => format!("{name}: hole of {n} boundary vertices splits the surface"),
        None => format!(
            "{name}: no hole in the mesh here (closed scan); the surface is cut along the \
             shortest path between the corners instead"
        ),
    }
}

/// Eq. 8.31 for each eyelid marker: an ellipse centred on the eye (between its lid markers),
/// its long axis along the eye (through the two eye-region markers nearest the lids),
/// σ = half the eye's half-width along it and half the lid opening across it. Eq. 8.31's
/// constant 1/(σx σy √2π) is replaced by the one that gives the marker itself weight 1, and
/// the weight is capped at 1 between the marker and the lid line, which moves with the lid.
fn eyelids(
    pair: usize,
    upper: &[u32],
    lower: &[u32],
    set: &MarkerSet,
    names: &[String],
    marker_2d: &[[f64; 2]],
) -> Vec<Eyelid> {
    let mean = |g: &[u32]| {
        let s = g.iter().fold([0.0, 0.0], |a, &m| {
            [
                a[0] + marker_2d[m as usize][0],
                a[1] + marker_2d[m as usize][1],
            ]
        });
        [s[0] / g.len() as f64, s[1] / g.len() as f64]
    };
    let (u, l) = (mean(upper), mean(lower));
    let mid = [(u[0] + l[0]) / 2.0, (u[1] + l[1]) / 2.0];
    let opening = dist(u, l).max(1e-9);
    let mut corners: Vec<[f64; 2]> = (0..names.len())
        .filter(|&i| set.get(&names[i]).is_some_and(|m| m.region == Region::Eyes))
        .map(|i| marker_2d[i])
        .collect();
    corners.sort_by(|a, b| dist(*a, mid).total_cmp(&dist(*b, mid)));
    let (axis, half_width) = if corners.len() >= 2 && dist(corners[0], corners[1]) > 1e-9 {
        let d = [corners[1][0] - corners[0][0], corners[1][1] - corners[0][1]];
        let n = dist(corners[0], corners[1]);
        ([d[0] / n, d[1] / n], n / 2.0)
    } else {
        let d = [u[0] - l[0], u[1] - l[1]];
        ([d[1] / opening, -d[0] / opening], 2.0 * opening)
    };
    let sigma = [half_width / 2.0, opening / 2.0];
    let make = |m: u32, side: i8| {
        // Scaled so the marker itself gets 1, capped at 1 towards the lid line.
        let d = [
            marker_2d[m as usize][0] - mid[0],
            marker_2d[m as usize][1] - mid[1],
        ];
        let (x, y) = (
            d[0] * axis[0] + d[1] * axis[1],
            -d[0] * axis[1] + d[1] * axis[0],
        );
        Eyelid {
            marker: m,
            pair,
            side,
            centre: mid,
            axis,
            sigma,
            peak: (0.5 * ((x / sigma[0]).powi(2) + (y / sigma[1]).powi(2))).exp(),
        }
    };
    upper
        .iter()
        .map(|&m| make(m, UPPER))
        .chain(lower.iter().map(|&m| make(m, LOWER)))
        .collect()
}
