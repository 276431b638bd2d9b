//! Binding (thesis §8.4): the mesh's vertices and the retargeted markers are projected
//! spherically in the mesh's face frame, clustered by the markers' Voronoi diagram, weighted by
//! one of three methods, restricted at the mouth and eyes, and normalised. The result is the
//! `Binding` artifact (BINDING.bin), which `animate` reuses.

pub mod biharmonic;
mod file;
pub mod restrict;
pub mod rig_fit;
mod vertex;
pub mod voronoi;
pub mod weights;

use crate::deform::Influences;
use crate::error::{Error, Result};
use crate::markerset::{MarkerSet, Region};
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use crate::retarget::Retarget;
use glam::DVec3;
use rayon::prelude::*;
use restrict::Restriction;
use serde::{Deserialize, Serialize};
use voronoi::MarkerDiagram;
pub use weights::Method;

/// Options of the bind stage; saved with the binding.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BindOptions {
    /// How the weights are determined (§8.4.2).
    pub method: Method,
    /// Influences kept per vertex (default 8).
    pub k: usize,
    /// σ of the plain Gaussian, radians (eq. 8.26: 0.05).
    pub sigma_rad: f64,
    /// Surface restriction and eyelid re-weighting (§8.4.3).
    pub restrict: bool,
    /// Biharmonic only: parts no marker reaches inside the mouth follow the retarget's jaw
    /// hinge (`retarget::jaw`) instead of the projection.
    #[serde(default = "yes")]
    pub jaw: bool,
}

fn yes() -> bool {
    true
}

impl Default for BindOptions {
    fn default() -> Self {
        BindOptions {
            method: Method::default(),
            k: 8,
            sigma_rad: 0.05,
            restrict: true,
            jaw: true,
        }
    }
}

/// What the binding did, for the user and the tests.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BindReport {
    /// Vertices with some marker weight.
    pub bound_vertices: usize,
    /// Vertices outside the bounding ring: moved by the head motion alone.
    pub outside_ring: usize,
    /// Vertices that lost an influence from across the mouth or an eye (§8.4.3).
    pub restricted_vertices: usize,
    /// Vertices the eyelid ellipse re-weighted (eq. 8.31).
    pub reweighted_vertices: usize,
    /// Vertices whose weights summed past 1 and were scaled down (§8.4.4).
    pub normalised_vertices: usize,
    /// Mean over bound vertices of 1 − Σw: the share left to the rigid head motion, which is
    /// why normalised skinning damps the expression and amplification exists (§8.7).
    pub mean_rigid_share: f64,
    /// σ per marker of the cell Gaussian (gauss-voronoi), radians.
    pub cell_sigma_rad: Vec<f64>,
    /// Remarks for the user on what restriction, the method and the jaw did, one line each.
    pub notes: Vec<String>,
    /// Markers left out of the binding, each with why (outside the mesh's angular range).
    #[serde(default)]
    pub left_out: Vec<String>,
}

/// The artifact of the bind stage.
#[derive(Clone, Debug, PartialEq)]
pub struct Binding {
    /// The options the binding was made with.
    pub options: BindOptions,
    /// The markers the influences index: the bound retargeted markers, then any jaw markers.
    pub marker_names: Vec<String>,
    /// Path of the mesh file, as the retarget recorded it.
    pub mesh: String,
    /// `k` (marker, weight) slots per vertex, in mesh vertex order; markers index `marker_names`.
    pub influences: Influences,
    /// What the binding did.
    pub report: BindReport,
    /// `mesh::content_hash` of the mesh it was made for (`bind` records it), so a saved
    /// binding is never applied to another mesh.
    pub mesh_hash: Option<String>,
    /// `Retarget::marker_layout_hash` of the retarget it was made from (`bind` records it), so
    /// a saved binding is never applied with markers placed elsewhere on the same mesh.
    pub markers_hash: Option<String>,
}

impl Binding {
    /// Number of vertices the binding covers.
    pub fn vertex_count(&self) -> usize {
        self.influences.vertex_count()
    }

    /// Refuses a mesh other than the one this binding was made for.
    pub fn check_mesh(&self, mesh: &Mesh, hash: &str) -> Result<()> {
        if self.vertex_count() != mesh.vertex_count() {
            return Err(Error::invalid(
                "bind",
                format!(
                    "the binding was made for a mesh of {} vertices, '{}' has {}",
                    self.vertex_count(),
                    mesh.name,
                    mesh.vertex_count()
                ),
            ));
        }
        crate::mesh::check_recorded_hash(
            "the binding",
            &self.mesh,
            self.mesh_hash.as_deref(),
            mesh,
            hash,
        )
    }

    /// Refuses a retarget that places the markers elsewhere than the one this binding was
    /// made from (another correspondence, or network-placed markers of another take): its
    /// weights would pull each vertex towards markers that are not where they were bound.
    pub fn check_retarget(&self, retarget: &Retarget) -> Result<()> {
        let Some(recorded) = &self.markers_hash else {
            return Ok(());
        };
        let now = retarget.marker_layout_hash();
        if *recorded == now {
            return Ok(());
        }
        Err(Error::invalid_field(
            "bind",
            "markers_hash",
            format!(
                "the binding was made for markers placed elsewhere on the mesh than this \
                 retarget places them (markers {recorded}, the retarget's {now}): made from \
                 another correspondence or take; bind again with this one"
            ),
        ))
    }

    /// Σw of vertex `v`; `1 − Σw` is its rigid share.
    pub fn weight_sum(&self, v: usize) -> f32 {
        let k = self.influences.k;
        self.influences.weights[v * k..(v + 1) * k].iter().sum()
    }

    /// Weight of marker `m` at every vertex (a weight map).
    pub fn weight_map(&self, m: u32) -> Vec<f32> {
        let k = self.influences.k;
        (0..self.vertex_count())
            .map(|v| {
                (0..k)
                    .filter(|&s| self.influences.markers[v * k + s] == m)
                    .map(|s| self.influences.weights[v * k + s])
                    .sum()
            })
            .collect()
    }
}

/// 2D spherical coordinates (azimuth, polar) in radians: the plane of the thesis' projection.
fn project(frame: &crate::face_frame::FaceFrame, p: DVec3) -> [f64; 2] {
    let (polar, azimuth) = frame.spherical(p);
    [azimuth, polar]
}

/// Farthest a network-placed marker may sit off the surface before snapping, as a share of the
/// correspondence markers' extent.
const MAX_SNAP_SHARE: f64 = 0.25;

/// The retargeted markers the mesh reaches, and a reason for each one left out. A marker the
/// network places outside the mesh's angular range (the box of its vertices' azimuths and
/// polar angles), or far off its surface, lies where the mesh has no face (a mask without a
/// forehead, a stray unlisted marker): snapped to the border it would own a Voronoi cell there
/// and drag the border vertices after a motion that is not theirs.
fn reached_markers<'a>(
    mesh: &Mesh,
    retarget: &'a Retarget,
) -> Result<(Vec<&'a crate::retarget::RetargetedMarker>, Vec<String>)> {
    use crate::retarget::Placement;
    let frame = &retarget.mesh_frame;
    let none = || ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let grow = |(lo, hi): ([f64; 2], [f64; 2]), (a, b): ([f64; 2], [f64; 2])| {
        (
            [lo[0].min(a[0]), lo[1].min(a[1])],
            [hi[0].max(b[0]), hi[1].max(b[1])],
        )
    };
    let (lo, hi) = mesh
        .positions
        .par_iter()
        .map(|p| {
            let q = project(frame, glam::Vec3::from(*p).as_dvec3());
            (q, q)
        })
        .reduce(none, grow);
    let anchors = retarget
        .markers
        .iter()
        .filter(|m| m.placement == Placement::Correspondence)
        .map(|m| DVec3::from(m.position));
    let (a_lo, a_hi) = anchors.fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(l, h), p| {
        (l.min(p), h.max(p))
    });
    let extent = (a_hi - a_lo).length();
    let (mut kept, mut left_out) = (Vec::new(), Vec::new());
    for m in &retarget.markers {
        let Some(placed) = m.network_position.map(DVec3::from) else {
            kept.push(m);
            continue;
        };
        let q = project(frame, placed);
        let off = placed.distance(DVec3::from(m.position));
        let why = if !(0..2).all(|i| q[i] >= lo[i] && q[i] <= hi[i]) {
            format!(
                "projects to azimuth {:.0}°, polar {:.0}°, outside the mesh's range (azimuth \
                 {:.0}° to {:.0}°, polar {:.0}° to {:.0}°)",
                q[0].to_degrees(),
                q[1].to_degrees(),
                lo[0].to_degrees(),
                hi[0].to_degrees(),
                lo[1].to_degrees(),
                hi[1].to_degrees()
            )
        } else if extent.is_finite() && off > MAX_SNAP_SHARE * extent {
            format!(
                "lies {:.0} % of the face's extent off the surface",
                100.0 * off / extent
            )
        } else {
            kept.push(m);
            continue;
        };
        left_out.push(format!(
            "marker '{}' {why}: left out of the binding",
            m.name
        ));
    }
    if kept.len() < 3 {
        return Err(Error::invalid(
            "bind",
            format!(
                "only {} of {} markers lie on the mesh ({})",
                kept.len(),
                retarget.markers.len(),
                left_out.join("; ")
            ),
        ));
    }
    Ok((kept, left_out))
}

/// The fields' reach: shorter above the top row of markers in the face frame, the highest
/// forehead marker's height (the highest brow marker's without forehead markers; none without
/// either).
fn reach(
    frame: &crate::face_frame::FaceFrame,
    set: &MarkerSet,
    kept: &[&crate::retarget::RetargetedMarker],
) -> biharmonic::Reach {
    let top = |region: Region| {
        kept.iter()
            .filter(|m| set.get(&m.name).is_some_and(|d| d.region == region))
            .map(|m| DVec3::from(m.position).dot(frame.up))
            .reduce(f64::max)
    };
    biharmonic::Reach {
        cranium: top(Region::Forehead)
            .or_else(|| top(Region::Brows))
            .map(|level| (frame.up, level)),
    }
}

/// Binds `mesh` to the markers of `retarget` (thesis §8.4).
pub fn bind(
    mesh: &Mesh,
    topo: &Topology,
    retarget: &Retarget,
    set: &MarkerSet,
    opts: &BindOptions,
) -> Result<Binding> {
    check_options(opts, retarget)?;
    // The binding records the mesh it is for (a saved one is refused on any other).
    let mesh_hash = crate::mesh::content_hash(mesh);
    if opts.method == Method::Rig {
        return rig_fit::bind_to_rig(mesh, topo, retarget, set, opts);
    }
    let frame = &retarget.mesh_frame;
    let (kept, left_out) = reached_markers(mesh, retarget)?;
    let names: Vec<String> = kept.iter().map(|m| m.name.clone()).collect();
    let marker_2d: Vec<[f64; 2]> = kept
        .iter()
        .map(|m| project(frame, DVec3::from(m.position)))
        .collect();
    let marker_vertex = marker_vertices(mesh, &kept)?;
    let diagram = MarkerDiagram::new(&names, &marker_2d)?;
    let cell_sigma = weights::cell_sigmas(&diagram);
    let surface = opts.method == Method::Biharmonic;
    let weighting = weights::Weighting {
        // Parts the surface field cannot reach are weighed in the projection.
        method: if surface {
            Method::NaturalNeighbour
        } else {
            opts.method
        },
        markers: &marker_2d,
        diagram: &diagram,
        sigma: opts.sigma_rad,
        cell_sigma: &cell_sigma,
    };
    // The biharmonic field is restricted by its cuts: nothing passes across the mouth or eyes.
    let restriction = opts
        .restrict
        .then(|| Restriction::new(mesh, topo, set, &names, &marker_vertex, &marker_2d));
    let field = if surface {
        let cut = restriction
            .as_ref()
            .map(|r| r.slit_edges(topo))
            .unwrap_or_default();
        Some(biharmonic::BiharmonicField::new(
            mesh,
            topo,
            &marker_vertex,
            &cut,
            reach(frame, set, &kept),
        )?)
    } else {
        None
    };
    // Parts no marker reaches inside the mouth (teeth, gums, the mouth bag: their nearest
    // marker is on the mouth or chin) follow the jaw's virtual markers or the head, nothing else.
    let jaw = retarget.jaw.as_ref().filter(|_| surface && opts.jaw);
    let jaw_base = names.len() as u32;
    let mouth_marker: Vec<(DVec3, bool)> = kept
        .iter()
        .map(|m| {
            let region = set.get(&m.name).map(|d| d.region);
            let mouth = matches!(region, Some(Region::Mouth | Region::Chin));
            (DVec3::from(m.position), mouth)
        })
        .collect();
    let weigher = vertex::Weigher {
        mesh,
        frame,
        field: field.as_ref(),
        jaw,
        jaw_base,
        mouth_marker: &mouth_marker,
        restriction: restriction.as_ref(),
        weighting: &weighting,
        diagram: &diagram,
        k: opts.k,
    };
    let n = mesh.vertex_count();
    let k = opts.k;
    let mut markers = vec![0u32; n * k];
    let mut weights = vec![0f32; n * k];
    const CHUNK: usize = 4096;
    let stats: Vec<[f64; 7]> = markers
        .par_chunks_mut(CHUNK * k)
        .zip(weights.par_chunks_mut(CHUNK * k))
        .enumerate()
        .map(|(c, (ms, ws))| {
            let mut scratch = vertex::Scratch::default();
            let mut s = [0.0f64; 7];
            for i in 0..ms.len() / k {
                let slots = i * k..(i + 1) * k;
                weigher.weigh(
                    c * CHUNK + i,
                    &mut scratch,
                    &mut ms[slots.clone()],
                    &mut ws[slots],
                    &mut s,
                );
            }
            s
        })
        .collect();
    let total = stats
        .iter()
        .fold([0.0; 7], |a, s| std::array::from_fn(|i| a[i] + s[i]));
    let on_jaw = jaw.filter(|_| total[6] > 0.0);
    let notes = binding_notes(restriction, field.as_ref(), on_jaw, total[6], opts.method);
    let mut names = names;
    if on_jaw.is_some() {
        names.extend(crate::retarget::jaw::JAW_MARKERS.map(String::from));
    }
    Ok(Binding {
        options: opts.clone(),
        marker_names: names,
        mesh: retarget.mesh.clone(),
        influences: Influences {
            k,
            markers,
            weights,
        },
        report: BindReport {
            bound_vertices: total[0] as usize,
            outside_ring: total[1] as usize,
            restricted_vertices: total[2] as usize,
            reweighted_vertices: total[3] as usize,
            normalised_vertices: total[4] as usize,
            mean_rigid_share: if total[0] > 0.0 {
                total[5] / total[0]
            } else {
                0.0
            },
            left_out,
            cell_sigma_rad: cell_sigma,
            notes,
        },
        mesh_hash: Some(mesh_hash),
        markers_hash: Some(retarget.marker_layout_hash()),
    })
}

/// What a binding says it did: the restriction's notes (or that it was off), the field's
/// reach and undershoot, the jaw's share of the mouth's inside, natural-neighbour's ring.
fn binding_notes(
    restriction: Option<Restriction>,
    field: Option<&biharmonic::BiharmonicField>,
    jaw: Option<&crate::retarget::jaw::Jaw>,
    jaw_vertices: f64,
    method: Method,
) -> Vec<String> {
    let mut notes = restriction.map(|r| r.notes).unwrap_or_else(|| {
        vec!["surface restriction off: lips and eyelids may pull across the mouth and eyes".into()]
    });
    if let Some(f) = field {
        notes.push(format!(
            "biharmonic: {} surface vertices beyond {} marker spacings ({} above the top markers) held \
             to the rigid head motion; {} on parts no marker reaches along the surface weighed in the projection; \
             {} vertices' fields undershoot below −{} before clipping (to {:.3} at worst)",
            f.anchored,
            biharmonic::ANCHOR_SPACINGS,
            biharmonic::CRANIUM_SPACINGS,
            f.detached,
            f.undershooting,
            biharmonic::UNDERSHOOT,
            f.min_weight
        ));
        if f.levels > 0 {
            notes.push(format!(
                "biharmonic: the mesh's edges are short against the markers' spacing, so the \
                 fields were solved {} level(s) coarser, on {} unknowns, and interpolated back",
                f.levels, f.unknowns
            ));
        }
    }
    if let Some(j) = jaw {
        notes.push(format!(
            "jaw: {} vertices inside the mouth on parts no marker reaches follow the hinge \
             (axis {:.3?}, through {:.3?}) opened by {}, or the head",
            jaw_vertices as usize,
            j.axis,
            j.centre,
            j.drivers.join(", ")
        ));
    }
    if method == Method::NaturalNeighbour {
        notes.push(
            "natural-neighbour: outside the markers' hull, the share of the bounding ring's \
             sites is left to the rigid head motion"
                .into(),
        );
    }
    notes
}

/// k at least 1 and σ a positive angle.
/// The most influences a vertex can have under `retarget`: its markers and the jaw's virtual
/// ones. Slots past them would hold weight 0 and only grow the binding.
pub fn influence_slots(retarget: &Retarget) -> usize {
    retarget.markers.len()
        + retarget
            .jaw
            .as_ref()
            .map_or(0, |_| crate::retarget::jaw::JAW_MARKERS.len())
}

fn check_options(opts: &BindOptions, retarget: &Retarget) -> Result<()> {
    if opts.k == 0 {
        return Err(Error::invalid_field("bind", "k", "k must be at least 1"));
    }
    let markers = influence_slots(retarget);
    if opts.k > markers {
        return Err(Error::invalid_field(
            "bind",
            "k",
            format!(
                "k {}: the retarget has {markers} markers (the jaw's virtual ones counted), so a \
                 vertex can have no more influences",
                opts.k
            ),
        ));
    }
    if !(opts.sigma_rad.is_finite() && opts.sigma_rad > 0.0) {
        return Err(Error::invalid_field(
            "bind",
            "sigma_rad",
            format!(
                "sigma {} must be a positive angle in radians",
                opts.sigma_rad
            ),
        ));
    }
    Ok(())
}

/// Each kept marker's vertex: its own where it has one on this mesh, else the nearest.
fn marker_vertices(mesh: &Mesh, kept: &[&crate::retarget::RetargetedMarker]) -> Result<Vec<u32>> {
    kept.iter()
        .map(|m| match m.vertex {
            Some(v) if (v as usize) < mesh.vertex_count() => Ok(v),
            _ => nearest_vertex(mesh, DVec3::from(m.position)).ok_or_else(|| {
                Error::invalid_field(
                    "bind",
                    format!("markers[{}]", m.name),
                    format!("no vertex for marker '{}'", m.name),
                )
            }),
        })
        .collect()
}

fn nearest_vertex(mesh: &Mesh, p: DVec3) -> Option<u32> {
    (0..mesh.vertex_count() as u32).min_by(|&a, &b| {
        let d =
            |v: u32| (glam::Vec3::from(mesh.positions[v as usize]).as_dvec3() - p).length_squared();
        d(a).total_cmp(&d(b))
    })
}
