//! Template registration (beyond the thesis, whose §8.7 leaves the correspondence to the user):
//! a template head that already has a full correspondence is fitted onto a new mesh from a few
//! landmarks (a similarity from the landmark pairs, then non-rigid ICP, `nicp`), and each
//! template marker vertex is carried to the nearest vertex of the new surface, upper lip and lid
//! markers kept above their lines and lower ones below (`sides`). Every marker gets a confidence.

pub mod nicp;
pub mod sides;
pub mod surface;

use crate::error::{Error, Result};
use crate::face_frame::FaceFrame;
use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use crate::retarget::align::Similarity;
use glam::DVec3;
use nicp::{NicpOptions, TemplateGraph};
use serde::Serialize;
use std::path::Path;
use surface::{parts_holding, Surface};

/// Fewest landmarks accepted, as for the network's proposal.
pub use crate::retarget::propose::MIN_LANDMARKS;

/// A head with a full correspondence to fit onto new meshes.
pub struct Template<'a> {
    /// The template head.
    pub mesh: &'a Mesh,
    /// The template mesh's topology (welded vertices, neighbours).
    pub topo: &'a Topology,
    /// The template's full correspondence: marker name → template vertex.
    pub correspondence: &'a Correspondence,
    /// Where the correspondence was read from, to name it in errors.
    pub correspondence_path: &'a Path,
}

/// When a carried marker is flagged, in median marker spacings on the new mesh (and the
/// cosine of the angle between the fitted template's and the surface's normals).
#[derive(Clone, Debug, Serialize)]
pub struct Thresholds {
    /// Flag a marker farther than this from the surface, marker spacings.
    pub distance: f64,
    /// Flag a marker whose normals agree less than this, a cosine.
    pub normal: f64,
    /// Flag a marker the non-rigid fit moved farther than this, marker spacings.
    pub moved: f64,
}

impl Default for Thresholds {
    fn default() -> Thresholds {
        Thresholds {
            distance: 0.25,
            normal: 0.5,
            moved: 1.5,
        }
    }
}

/// Settings of template registration.
#[derive(Clone, Debug, Default)]
pub struct RegisterOptions {
    /// The non-rigid ICP fit.
    pub nicp: NicpOptions,
    /// When a carried marker gets a warning.
    pub thresholds: Thresholds,
}

/// How much to trust one marker of the proposal.
#[derive(Clone, Debug, Serialize)]
pub struct MarkerConfidence {
    /// The marker's name.
    pub name: String,
    /// Its proposed vertex on the new mesh.
    pub vertex: u32,
    /// Given by the user, not carried.
    pub landmark: bool,
    /// From the fitted template point to the new surface, in marker spacings.
    pub distance: f64,
    /// Cosine between the fitted template's normal and the surface's there.
    pub normal_agreement: f64,
    /// How far the non-rigid fit moved the marker from where the similarity put it, in marker
    /// spacings.
    pub moved: f64,
    /// The nearest vertex was on the wrong side of a lip or lid line and was replaced.
    pub side_corrected: bool,
    /// Why the marker is doubtful, if it is.
    pub warnings: Vec<String>,
}

/// A whole correspondence proposed by registration, with its confidence.
#[derive(Clone, Debug, Serialize)]
pub struct Proposal {
    /// The proposed correspondence for the new mesh.
    #[serde(skip)]
    pub correspondence: Correspondence,
    /// One confidence per marker, in name order.
    pub markers: Vec<MarkerConfidence>,
    /// Median distance between neighbouring markers on the new mesh (mesh units).
    pub marker_spacing: f64,
    /// Non-rigid ICP rounds the fit ran.
    pub icp_rounds: usize,
    /// Share of template vertices matched to the surface in the last round.
    pub matched: f64,
    /// Wall-clock time of the whole registration, seconds.
    pub seconds: f64,
}

fn at(mesh: &Mesh, v: u32) -> DVec3 {
    glam::Vec3::from(mesh.positions[v as usize]).as_dvec3()
}

/// The landmark pairs: (name, template vertex, target vertex), checked against both meshes.
fn landmark_pairs(
    template: &Template,
    target: &Mesh,
    landmarks: &Correspondence,
    landmarks_path: &Path,
) -> Result<Vec<(String, u32, u32)>> {
    landmarks.check_on_surface(landmarks_path, target)?;
    let mut pairs = Vec::new();
    for (name, &v) in &landmarks.vertices {
        if v as usize >= target.vertex_count() {
            return Err(Error::format(
                landmarks_path,
                format!("vertices.{name}"),
                format!("vertex {v}, but the mesh has {}", target.vertex_count()),
            ));
        }
        let Some(&t) = template.correspondence.vertices.get(name) else {
            return Err(Error::format(
                landmarks_path,
                format!("vertices.{name}"),
                "the template's correspondence has no such marker",
            ));
        };
        if t as usize >= template.mesh.vertex_count() {
            return Err(Error::format(
                template.correspondence_path,
                format!("vertices.{name}"),
                format!(
                    "vertex {t}, but the template has {}",
                    template.mesh.vertex_count()
                ),
            ));
        }
        if let Some((other, _, _)) = pairs.iter().find(|p: &&(String, u32, u32)| p.2 == v) {
            return Err(Error::format(
                landmarks_path,
                format!("vertices.{name}"),
                format!("vertex {v} is also landmark {other}'s: each landmark needs its own"),
            ));
        }
        pairs.push((name.clone(), t, v));
    }
    if pairs.len() < MIN_LANDMARKS {
        return Err(Error::format(
            landmarks_path,
            "vertices",
            format!(
                "{} landmark pairs; at least {MIN_LANDMARKS} are needed",
                pairs.len()
            ),
        ));
    }
    Ok(pairs)
}

/// The template's compact graph over the parts that hold its markers, placed by `place`.
fn template_graph(
    template: &Template,
    place: impl Fn(DVec3) -> DVec3,
) -> (TemplateGraph, Vec<u32>) {
    let (mesh, topo) = (template.mesh, template.topo);
    let seeds: Vec<u32> = template.correspondence.vertices.values().copied().collect();
    // The whole head takes part: with only the face, the forehead slides on a reshaped
    // cranium (16 mm on the `alien` head against 7.5 mm with the back of the head).
    let keep = parts_holding(mesh, topo, &seeds);
    let mut compact = vec![u32::MAX; mesh.vertex_count()];
    let mut rest = Vec::new();
    for v in 0..mesh.vertex_count() as u32 {
        if topo.weld[v as usize] == v && keep[v as usize] {
            compact[v as usize] = rest.len() as u32;
            rest.push(place(at(mesh, v)));
        }
    }
    let id = |v: u32| compact[topo.weld[v as usize] as usize];
    let mut edges = Vec::new();
    for v in 0..mesh.vertex_count() as u32 {
        if compact[v as usize] == u32::MAX {
            continue;
        }
        for &n in topo.neighbours(v) {
            if n > v && compact[n as usize] != u32::MAX {
                edges.push((compact[v as usize], compact[n as usize]));
            }
        }
    }
    let triangles = mesh
        .triangles
        .iter()
        .map(|t| t.map(id))
        .filter(|t| {
            t.iter().all(|&i| i != u32::MAX) && t[0] != t[1] && t[1] != t[2] && t[0] != t[2]
        })
        .collect();
    let vertex_id = (0..mesh.vertex_count() as u32).map(id).collect();
    (
        TemplateGraph {
            rest,
            edges,
            triangles,
        },
        vertex_id,
    )
}

/// Median distance from each point to its nearest other point (1 where there is none).
fn median_spacing(points: &[DVec3]) -> f64 {
    crate::markerset::median_spacing(points).unwrap_or(1.0)
}

/// Refuses landmarks whose left and right are swapped against the template's (or a mesh
/// mirrored with its labels kept): the landmarks' mirror image then fits the template far
/// better than they do, and a fit from them would carry every marker to the other side.
fn check_handedness(
    from: &[DVec3],
    to: &[DVec3],
    fit: &Similarity,
    landmarks_path: &Path,
) -> Result<()> {
    let residual = |s: &Similarity, to: &[DVec3]| {
        from.iter()
            .zip(to)
            .map(|(a, b)| s.apply(*a).distance_squared(*b))
            .sum::<f64>()
    };
    let mirrored: Vec<DVec3> = to.iter().map(|p| DVec3::new(-p.x, p.y, p.z)).collect();
    let Some(mirror_fit) = Similarity::fit(from, &mirrored) else {
        return Ok(());
    };
    // A quarter: six landmarks a few millimetres off each still fit either way within a
    // factor of two; mirrored ones miss by the face's width.
    if residual(&mirror_fit, &mirrored) < 0.25 * residual(fit, to) {
        return Err(Error::format(
            landmarks_path,
            "vertices",
            "the landmarks are mirrored against the template's: their left and right markers \
             (Leye/Reye, Mouth_Lend/Rend, ...) are swapped, or the mesh is a mirror image with \
             its labels kept",
        ));
    }
    Ok(())
}

/// Sum of squared distances from `fit(from)` to `to`.
fn residual(fit: &Similarity, from: &[DVec3], to: &[DVec3]) -> f64 {
    from.iter()
        .zip(to)
        .map(|(a, b)| fit.apply(*a).distance_squared(*b))
        .sum()
}

/// Refuses two landmarks whose vertices look exchanged (one pair of left and right swapped, or
/// the nose tip given as the chin): with the two exchanged, the similarity fits the template
/// `SWAP_GAIN` times better than as given. Landmarks picked right gain nothing from an
/// exchange, which moves two points by the distance between them (on facecap and the embedded
/// head an exchange fits 80 times worse; one swapped pair, 84–188 times better once exchanged
/// back); `check_handedness` sees a whole mirror image, this a single pair of it.
fn check_swapped_pairs(
    names: &[&str],
    from: &[DVec3],
    to: &[DVec3],
    fit: &Similarity,
    landmarks_path: &Path,
) -> Result<()> {
    let given = residual(fit, from, to);
    let mut exchanged = to.to_vec();
    for i in 0..to.len() {
        for j in i + 1..to.len() {
            exchanged.swap(i, j);
            let better = Similarity::fit(from, &exchanged)
                .map(|f| given / residual(&f, from, &exchanged).max(f64::MIN_POSITIVE));
            exchanged.swap(i, j);
            if let Some(gain) = better.filter(|&g| g > SWAP_GAIN) {
                return Err(Error::format(
                    landmarks_path,
                    format!("vertices.{}", names[i]),
                    format!(
                        "{} and {} look swapped: with their vertices exchanged the landmarks fit \
                         the template's {}",
                        names[i],
                        names[j],
                        if gain < 1e4 {
                            format!("{gain:.0} times better")
                        } else {
                            "exactly".to_string()
                        }
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// How much better an exchange of two landmarks must fit for `check_swapped_pairs` to refuse
/// them.
const SWAP_GAIN: f64 = 4.0;

/// Fits `template` onto `target` from `landmarks` (target vertices by marker name) and carries
/// every marker of the template's correspondence that `set` names onto the target. Landmarks
/// keep their vertices.
pub fn register(
    template: &Template,
    target: &Mesh,
    target_topo: &Topology,
    landmarks: &Correspondence,
    landmarks_path: &Path,
    set: &MarkerSet,
    opts: &RegisterOptions,
) -> Result<Proposal> {
    let start = std::time::Instant::now();
    let pairs = landmark_pairs(template, target, landmarks, landmarks_path)?;
    let from: Vec<DVec3> = pairs.iter().map(|p| at(template.mesh, p.1)).collect();
    let to: Vec<DVec3> = pairs.iter().map(|p| at(target, p.2)).collect();
    let similarity = Similarity::fit(&from, &to).ok_or_else(|| {
        Error::format(
            landmarks_path,
            "vertices",
            "the landmarks are collinear or coincide: no similarity fits them",
        )
    })?;
    check_handedness(&from, &to, &similarity, landmarks_path)?;
    let names: Vec<&str> = pairs.iter().map(|p| p.0.as_str()).collect();
    check_swapped_pairs(&names, &from, &to, &similarity, landmarks_path)?;
    // Normalised space: the target's landmarks centred, RMS radius 1.
    let centre = to.iter().copied().sum::<DVec3>() / to.len() as f64;
    let radius = (to.iter().map(|p| p.distance_squared(centre)).sum::<f64>() / to.len() as f64)
        .sqrt()
        .max(f64::MIN_POSITIVE);
    let norm = |p: DVec3| (p - centre) / radius;
    let denorm = |p: DVec3| p * radius + centre;
    let (graph, vertex_id) = template_graph(template, |p| norm(similarity.apply(p)));
    let aligned = graph.rest.clone();
    let seeds: Vec<u32> = pairs.iter().map(|p| p.2).collect();
    let surface = Surface::new(
        target,
        target_topo,
        &parts_holding(target, target_topo, &seeds),
    );
    let landmark_points: Vec<(u32, DVec3)> = pairs
        .iter()
        .map(|p| (vertex_id[p.1 as usize], norm(at(target, p.2))))
        .collect();
    let fit = nicp::fit(&graph, &surface, denorm, norm, &landmark_points, &opts.nicp)?;
    carry(
        template,
        target,
        target_topo,
        landmarks,
        set,
        &surface,
        &fit,
        &aligned,
        &vertex_id,
        denorm,
        opts,
        start,
    )
}

/// Each template marker to the nearest target vertex, then the side check and the confidence.
#[allow(clippy::too_many_arguments)]
fn carry(
    template: &Template,
    target: &Mesh,
    target_topo: &Topology,
    landmarks: &Correspondence,
    set: &MarkerSet,
    surface: &Surface,
    fit: &nicp::Fit,
    aligned: &[DVec3],
    vertex_id: &[u32],
    denorm: impl Fn(DVec3) -> DVec3,
    opts: &RegisterOptions,
    start: std::time::Instant,
) -> Result<Proposal> {
    let names: Vec<String> = template
        .correspondence
        .vertices
        .keys()
        .filter(|n| set.get(n).is_some())
        .cloned()
        .collect();
    let mut fitted = Vec::new();
    let mut vertex = Vec::new();
    for name in &names {
        let c = vertex_id[template.correspondence.vertices[name] as usize];
        let p = denorm(fit.positions[c as usize]);
        let hit = surface
            .closest(p)
            .ok_or_else(|| Error::invalid("register", "the new mesh has no surface"))?;
        fitted.push((c, p, hit.point));
        vertex.push(match landmarks.vertices.get(name) {
            Some(&v) => v,
            None => hit.vertex,
        });
    }
    let points: Vec<[f64; 3]> = vertex.iter().map(|&v| at(target, v).to_array()).collect();
    let frame = FaceFrame::from_markers(&names, &points, set)?;
    let lines = sides::lines(target, target_topo, set, &names, &vertex, &frame);
    let mut corrected = vec![false; names.len()];
    for line in &lines {
        for &m in line.upper.iter().chain(&line.lower) {
            let (i, p) = (m as usize, fitted[m as usize].1);
            if landmarks.vertices.contains_key(&names[i])
                || line.allows(&frame, m, at(target, vertex[i]))
            {
                continue;
            }
            if let Some(hit) =
                surface.nearest_accepted(p, 20_000, |v| line.allows(&frame, m, surface.position(v)))
            {
                vertex[i] = hit.vertex;
                corrected[i] = true;
            }
        }
    }
    // Each marker on a vertex of its own (the binding needs one each): where two landed on one,
    // a landmark keeps it, else the first in name order, and the other moves to the nearest
    // vertex no marker holds.
    let mut order: Vec<usize> = (0..names.len()).collect();
    order.sort_by_key(|&i| !landmarks.vertices.contains_key(&names[i]));
    let mut taken = std::collections::HashSet::new();
    for i in order {
        if taken.insert(vertex[i]) {
            continue;
        }
        let here = at(target, vertex[i]);
        if let Some(hit) = surface.nearest_accepted(here, 20_000, |v| !taken.contains(&v)) {
            vertex[i] = hit.vertex;
            corrected[i] = true;
            taken.insert(hit.vertex);
        }
    }
    let marker_points: Vec<DVec3> = vertex.iter().map(|&v| at(target, v)).collect();
    let spacing = median_spacing(&marker_points);
    let th = &opts.thresholds;
    let mut markers = Vec::new();
    let mut correspondence = Correspondence {
        mesh: landmarks.mesh.clone(),
        mesh_node: landmarks.mesh_node.clone(),
        markerset: set.name.clone(),
        jaw_hinge: None,
        vertex_count: None,
        vertices: Default::default(),
    };
    for (i, name) in names.iter().enumerate() {
        let (c, p, on_surface) = fitted[i];
        let q = at(target, vertex[i]);
        let normal = surface.closest(q).map_or(DVec3::ZERO, |h| h.normal);
        let mut m = MarkerConfidence {
            name: name.clone(),
            vertex: vertex[i],
            landmark: landmarks.vertices.contains_key(name),
            distance: p.distance(on_surface) / spacing,
            normal_agreement: fit.normals[c as usize].dot(normal),
            moved: p.distance(denorm(aligned[c as usize])) / spacing,
            side_corrected: corrected[i],
            warnings: Vec::new(),
        };
        if !m.landmark {
            if m.distance > th.distance {
                m.warnings
                    .push(format!("{:.2} marker spacings off the surface", m.distance));
            }
            if m.normal_agreement < th.normal {
                m.warnings.push(format!(
                    "normals disagree (cosine {:.2})",
                    m.normal_agreement
                ));
            }
            if m.moved > th.moved {
                m.warnings.push(format!(
                    "the fit moved it {:.2} marker spacings from the landmark alignment",
                    m.moved
                ));
            }
            if m.side_corrected {
                m.warnings
                    .push("nearest vertex was across its lip or lid line".into());
            }
        }
        correspondence.vertices.insert(name.clone(), vertex[i]);
        markers.push(m);
    }
    Ok(Proposal {
        correspondence,
        markers,
        marker_spacing: spacing,
        icp_rounds: fit.rounds,
        matched: fit.matched,
        seconds: start.elapsed().as_secs_f64(),
    })
}
