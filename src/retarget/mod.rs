//! Retargeting (thesis §8.3): an RBF network places every marker of a take on the mesh from the
//! correspondence pairs (§8.3.1), and each marker gets a map that scales its motion into the
//! mesh's range (§8.3.2). The result is the `Retarget` artifact (RETARGET.json).

pub mod align;
mod file;
pub mod holdout;
pub mod jaw;
pub mod motion;
pub mod propose;
pub mod rbf;
mod seen;

pub use seen::TakeReader;

use crate::error::{Error, Result};
use crate::face_frame::FaceFrame;
use crate::markerset::{Correspondence, MarkerSet, Region};
use crate::mesh::Mesh;
use crate::mocap::Take;
use align::{snap_to_surface, Similarity};
use glam::{DMat3, DVec3};
use motion::{GlobalBox, MotionScaling, RegionBox, RestPairs};
use rbf::{Kernel, RbfNetwork};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How the network is set up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Exactly as the thesis writes it: the kernel sum alone on the raw marker positions.
    Thesis,
    /// A similarity pre-alignment of the markers onto the mesh, then the kernel sum plus an
    /// affine term; optionally snapped onto the surface.
    Improved,
}

/// Settings of the retarget stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RetargetOptions {
    /// The network's radial function.
    pub kernel: Kernel,
    /// How the network is set up.
    pub mode: Mode,
    /// L in metres of the take (default 0.1 m, the decimetre scale of the thesis' scenes).
    pub length_unit_m: f64,
    /// The take frame whose marker positions are the rest pose; `None`: the first frame where
    /// every marker is present (a saved retarget records the frame it used).
    #[serde(default)]
    pub rest_frame: Option<usize>,
    /// How marker displacements are scaled into the mesh's range of motion (§8.3.2).
    pub scaling: MotionScaling,
    /// Move network-placed markers onto the nearest point of the mesh surface.
    pub snap: bool,
}

impl Default for RetargetOptions {
    /// Chosen by leave-out error (10 % hidden, 100 rounds; README): improved + multiquadric is
    /// lowest on both real heads (LeePerrySmith 9.8 mm, facecap 9.9 mm), thesis + polynomial
    /// 10.6 / 10.4 mm; snapping saves about 1 mm everywhere.
    fn default() -> Self {
        RetargetOptions {
            kernel: Kernel::Multiquadric,
            mode: Mode::Improved,
            length_unit_m: 0.1,
            rest_frame: None,
            scaling: MotionScaling::Similarity,
            snap: true,
        }
    }
}

/// Where a marker's place on the mesh came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Placement {
    /// Its vertex in the correspondence file.
    Correspondence,
    /// The RBF network.
    Network,
}

/// One marker of the take placed on the mesh, with the map that scales its motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RetargetedMarker {
    /// The marker's label in the take.
    pub name: String,
    /// Its facial region; None when the marker set does not list it.
    pub region: Option<Region>,
    /// Rest position on the mesh, mesh units (world space).
    pub position: [f64; 3],
    /// The correspondence vertex, or the vertex nearest the snapped position.
    pub vertex: Option<u32>,
    /// Whether the correspondence or the network placed it.
    pub placement: Placement,
    /// Where the network put a marker before it was snapped onto the surface: far from the
    /// surface means the mesh does not reach that part of the face.
    #[serde(default)]
    pub network_position: Option<[f64; 3]>,
    /// Rest position in the take, metres.
    pub rest_in_take: [f64; 3],
    /// Take displacement (metres) → mesh displacement (mesh units), rows of a 3 × 3 matrix.
    pub motion: [[f64; 3]; 3],
    /// The oriented box that scaled it ("mouth", "eyes", "forehead"), or none for the global box.
    pub motion_area: Option<String>,
}

/// Where a binding's marker comes from (`Retarget::source`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MarkerSource {
    /// Index into `Retarget::markers`.
    Marker(usize),
    /// Index into `jaw::JAW_MARKERS`.
    Jaw(usize),
}

/// The artifact of the retarget stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Retarget {
    /// Path of the mesh file it was made for, as given (empty until the caller sets it).
    pub mesh: String,
    /// glTF node of the mesh, from the correspondence; None for the default (largest) one.
    pub mesh_node: Option<String>,
    /// Path of the take it was made from, as given (empty until the caller sets it).
    pub take: String,
    /// Name of the marker set.
    pub markerset: String,
    /// The options used, with `rest_frame` always set to the frame actually used.
    pub options: RetargetOptions,
    /// The improved mode's pre-alignment, take metres → mesh units.
    pub similarity: Option<Similarity>,
    /// Condition number of the trained system (largest / smallest kept singular value).
    pub condition: f64,
    /// The face frame of the take's rest markers, metres.
    pub take_frame: FaceFrame,
    /// The face frame of the retargeted markers on the mesh, mesh units.
    pub mesh_frame: FaceFrame,
    /// The global box of eq. 8.18; None when the marker set lacks a region it needs.
    pub global_box: Option<GlobalBox>,
    /// The oriented area boxes (eq. 8.19–8.24); empty unless scaling is `regions`.
    pub region_boxes: Vec<RegionBox>,
    /// Every marker of the take, in the take's order.
    pub markers: Vec<RetargetedMarker>,
    /// The jaw hinge and its virtual markers (none when the marker set lacks chin or mouth).
    #[serde(default)]
    pub jaw: Option<jaw::Jaw>,
    /// `mesh::content_hash` of the mesh it was made for (`retarget` records it), so a saved
    /// retarget is never applied to another mesh.
    #[serde(default)]
    pub mesh_hash: Option<String>,
}

/// A network ready to map take positions (metres) onto the mesh.
pub struct Mapping {
    /// The improved mode's pre-alignment, applied before the network; None in thesis mode.
    pub similarity: Option<Similarity>,
    /// The trained RBF network (on aligned positions when there is a pre-alignment).
    pub network: RbfNetwork,
}

impl Mapping {
    /// Trains the mode's network on named pairs (take metres → mesh units).
    pub fn train(
        kernel: Kernel,
        mode: Mode,
        length_unit_m: f64,
        names: &[String],
        source: &[DVec3],
        target: &[DVec3],
    ) -> Result<Mapping> {
        match mode {
            Mode::Thesis => Ok(Mapping {
                similarity: None,
                network: RbfNetwork::train(kernel, length_unit_m, names, source, target, false)?,
            }),
            Mode::Improved => {
                let sim = Similarity::fit(source, target).ok_or_else(|| {
                    Error::invalid(
                        "retarget",
                        "the correspondence markers are collinear; no alignment",
                    )
                })?;
                let aligned: Vec<DVec3> = source.iter().map(|p| sim.apply(*p)).collect();
                // L scales with the alignment so the kernels see the same geometry as in metres.
                let network = RbfNetwork::train(
                    kernel,
                    length_unit_m * sim.scale,
                    names,
                    &aligned,
                    target,
                    true,
                )?;
                Ok(Mapping {
                    similarity: Some(sim),
                    network,
                })
            }
        }
    }

    /// Maps a take position (metres) onto the mesh (mesh units).
    pub fn map(&self, p: DVec3) -> DVec3 {
        let p = self.similarity.map_or(p, |s| s.apply(p));
        self.network.eval(p)
    }
}

/// The rest frame: `requested`, or the first frame where every marker of `take` is present.
pub fn rest_frame(take: &Take, requested: Option<usize>) -> Result<usize> {
    if take.frames() == 0 {
        return Err(Error::invalid("retarget", "the take has no frames"));
    }
    if let Some(f) = requested {
        return Ok(f);
    }
    take.first_complete_frame().ok_or_else(|| {
        let never: Vec<&str> = (0..take.markers())
            .filter(|&m| (0..take.frames()).all(|f| take.is_missing(f, m)))
            .map(|m| take.labels[m].as_str())
            .collect();
        Error::invalid(
            "retarget",
            if never.is_empty() {
                "no frame of the take has every marker: name one with --rest-frame".into()
            } else {
                format!(
                    "no frame of the take has every marker: {} {} in no frame",
                    never.join(", "),
                    if never.len() == 1 { "is" } else { "are" }
                )
            },
        )
    })
}

/// Rest positions of `names` in `take` at `frame`; a missing one is an error naming it.
pub fn rest_positions(take: &Take, names: &[String], frame: usize) -> Result<Vec<DVec3>> {
    if frame >= take.frames() {
        return Err(Error::invalid_field(
            "retarget",
            "rest_frame",
            format!(
                "rest frame {frame} is out of range: the take has {} frames",
                take.frames()
            ),
        ));
    }
    names
        .iter()
        .map(|n| {
            let m = take.marker_index(n).ok_or_else(|| {
                Error::invalid_field(
                    "retarget",
                    format!("markers[{n}]"),
                    format!("marker '{n}' is not in the take"),
                )
            })?;
            let p = DVec3::from(take.position(frame, m));
            if p.is_finite() {
                Ok(p)
            } else {
                Err(Error::invalid_field(
                    "retarget",
                    format!("markers[{n}]"),
                    format!("marker '{n}' is missing at rest frame {frame}"),
                ))
            }
        })
        .collect()
}

/// Correspondence pairs usable with `take`: names and mesh positions. Names the take lacks and
/// vertices out of range are errors naming them.
pub fn correspondence_pairs(
    corr: &Correspondence,
    corr_path: &Path,
    take: &Take,
    mesh: &Mesh,
) -> Result<(Vec<String>, Vec<DVec3>)> {
    corr.validate(corr_path, mesh.vertex_count(), None)?;
    let absent: Vec<&str> = corr
        .vertices
        .keys()
        .filter(|n| take.marker_index(n).is_none())
        .map(|n| n.as_str())
        .collect();
    if !absent.is_empty() {
        return Err(Error::format(
            corr_path,
            "vertices",
            format!("markers not in the take: {}", absent.join(", ")),
        ));
    }
    // The network's alignment is a similarity: three markers at least, not in a line.
    if corr.vertices.len() < 3 {
        return Err(Error::format(
            corr_path,
            "vertices",
            format!(
                "{} markers placed; the retarget needs at least 3",
                corr.vertices.len()
            ),
        ));
    }
    corr.check_on_surface(corr_path, mesh)?;
    let names: Vec<String> = corr.vertices.keys().cloned().collect();
    let targets = corr
        .vertices
        .values()
        .map(|&v| DVec3::from(glam::Vec3::from(mesh.positions[v as usize])))
        .collect();
    Ok((names, targets))
}

/// Retargets every marker of `take` onto `mesh` (thesis §8.3).
pub fn retarget(
    take: &Take,
    mesh: &Mesh,
    corr: &Correspondence,
    corr_path: &Path,
    set: &MarkerSet,
    opts: &RetargetOptions,
) -> Result<Retarget> {
    let (train_names, targets) = correspondence_pairs(corr, corr_path, take, mesh)?;
    let rest_at = rest_frame(take, opts.rest_frame)?;
    let sources = rest_positions(take, &train_names, rest_at)?;
    let mapping = Mapping::train(
        opts.kernel,
        opts.mode,
        opts.length_unit_m,
        &train_names,
        &sources,
        &targets,
    )?;
    // Every label of the take is a marker (those the correspondence lacks placed by the
    // network) but the head track `clean --head-points` writes, which is no point of the skin.
    let names: Vec<String> = take
        .labels
        .iter()
        .filter(|l| !crate::clean::rigid::HEAD_POINTS.contains(&l.as_str()))
        .cloned()
        .collect();
    let rest = rest_positions(take, &names, rest_at)?;
    let mut markers = Vec::with_capacity(names.len());
    for (name, p) in names.iter().zip(&rest) {
        let mut network_position = None;
        let (position, vertex, placement) = match corr.vertices.get(name) {
            Some(&v) => (
                DVec3::from(glam::Vec3::from(mesh.positions[v as usize])),
                Some(v),
                Placement::Correspondence,
            ),
            None => {
                let q = mapping.map(*p);
                match opts.snap.then(|| snap_to_surface(mesh, q)).flatten() {
                    Some((s, v)) => {
                        network_position = Some(q.to_array());
                        (s, Some(v), Placement::Network)
                    }
                    None => (q, None, Placement::Network),
                }
            }
        };
        markers.push(RetargetedMarker {
            name: name.clone(),
            region: set.get(name).map(|m| m.region),
            position: position.to_array(),
            vertex,
            placement,
            network_position,
            rest_in_take: p.to_array(),
            motion: [[0.0; 3]; 3],
            motion_area: None,
        });
    }
    let on_mesh: Vec<DVec3> = markers.iter().map(|m| DVec3::from(m.position)).collect();
    let rest_arr: Vec<[f64; 3]> = rest.iter().map(|p| p.to_array()).collect();
    let mesh_arr: Vec<[f64; 3]> = on_mesh.iter().map(|p| p.to_array()).collect();
    let take_frame = FaceFrame::from_markers(&names, &rest_arr, set)?;
    let mesh_frame = FaceFrame::from_markers(&names, &mesh_arr, set)?;
    let pairs = RestPairs {
        names: &names,
        take: &rest,
        mesh: &on_mesh,
    };
    let global_box = motion::global_box(&pairs, set, &take_frame, &mesh_frame);
    // Without the regions eq. 8.18 needs, the pre-alignment's (or 1) uniform scale stands in.
    let global_factors = global_box
        .as_ref()
        .map(|b| b.factors)
        .unwrap_or_else(|| [mapping.similarity.map_or(1.0, |s| s.scale); 3]);
    let region_boxes = match opts.scaling {
        MotionScaling::Regions => {
            motion::region_boxes(&pairs, set, &take_frame, &mesh_frame, &global_factors)
        }
        MotionScaling::Global | MotionScaling::Similarity => Vec::new(),
    };
    let global = match opts.scaling {
        MotionScaling::Similarity => {
            // The rigid markers (forehead, nose bridge, inner eye corners) when 3 are placed:
            // expression does not move them, so the rest frame's expression cannot bias the fit.
            let placed = |rigid_only: bool| -> (Vec<DVec3>, Vec<DVec3>) {
                markers
                    .iter()
                    .zip(&rest)
                    .filter(|(m, _)| m.placement == Placement::Correspondence)
                    .filter(|(m, _)| !rigid_only || set.get(&m.name).is_some_and(|d| d.rigid))
                    .map(|(m, p)| (*p, DVec3::from(m.position)))
                    .unzip()
            };
            let (from, to) = match placed(true) {
                (f, t) if f.len() >= 3 => (f, t),
                _ => placed(false),
            };
            let fit = Similarity::fit(&from, &to).ok_or_else(|| {
                Error::invalid(
                    "retarget",
                    "similarity scaling needs 3 correspondence markers not on a line",
                )
            })?;
            DMat3::from_quat(fit.rotation) * fit.scale
        }
        _ => motion::global_map(&global_factors, &take_frame, &mesh_frame),
    };
    for m in &mut markers {
        let area =
            motion::area_of(set, &m.name).and_then(|a| region_boxes.iter().find(|b| b.area == a));
        let map = area.map_or(global, |b| motion::region_map(b, &take_frame, &mesh_frame));
        m.motion = rows(&map);
        m.motion_area = area.map(|b| b.area.clone());
    }
    Ok(Retarget {
        mesh: String::new(),
        mesh_node: corr.mesh_node.clone(),
        take: String::new(),
        markerset: set.name.clone(),
        options: RetargetOptions {
            rest_frame: Some(rest_at),
            ..opts.clone()
        },
        similarity: mapping.similarity,
        condition: mapping.network.condition,
        take_frame,
        mesh_frame,
        global_box,
        region_boxes,
        jaw: jaw::Jaw::place(
            &markers,
            set,
            &mesh_frame,
            &mesh.positions,
            corr.jaw_hinge.map(DVec3::from),
        ),
        markers,
        mesh_hash: Some(crate::mesh::content_hash(mesh)),
    })
}

fn rows(m: &DMat3) -> [[f64; 3]; 3] {
    let t = m.transpose();
    [
        t.x_axis.to_array(),
        t.y_axis.to_array(),
        t.z_axis.to_array(),
    ]
}

impl RetargetedMarker {
    /// `motion` as a matrix M: take displacement (metres) → mesh displacement (mesh units).
    pub fn motion_matrix(&self) -> DMat3 {
        DMat3::from_cols_array_2d(&self.motion).transpose()
    }
}

impl Retarget {
    /// Marker positions on the mesh at `frame` of `take`: rest + M·(p_f − p_rest) (§8.3.2).
    /// Markers the take lacks, or misses at that frame, stay at rest. A frame past the take's
    /// end is an error, not its last frame.
    pub fn marker_positions(&self, take: &Take, frame: usize) -> Result<Vec<DVec3>> {
        self.map_markers(TakeReader::new(self, take).frame(take, frame)?)
    }

    /// One frame of markers seen in the take's space (metres, `markers` order, NaN where
    /// missing) mapped onto the mesh, with no `Take`: what a live source feeds each frame.
    pub fn map_markers(&self, seen: &[DVec3]) -> Result<Vec<DVec3>> {
        let mut on_mesh = vec![DVec3::ZERO; self.markers.len()];
        self.map_markers_into(seen, &mut on_mesh)?;
        Ok(on_mesh)
    }

    /// `map_markers` into `on_mesh` (one per marker), allocating nothing.
    pub fn map_markers_into(&self, seen: &[DVec3], on_mesh: &mut [DVec3]) -> Result<()> {
        if seen.len() != self.markers.len() || on_mesh.len() != self.markers.len() {
            return Err(Error::invalid(
                "retarget",
                format!(
                    "{} markers seen and {} places for them; the retarget has {}",
                    seen.len(),
                    on_mesh.len(),
                    self.markers.len()
                ),
            ));
        }
        for ((m, &p), out) in self.markers.iter().zip(seen).zip(on_mesh) {
            let rest = DVec3::from(m.position);
            *out = if p.is_finite() {
                rest + m.motion_matrix() * (p - DVec3::from(m.rest_in_take))
            } else {
                rest
            };
        }
        Ok(())
    }

    /// Where a binding's marker named `name` comes from: one of `markers` or one of the jaw's
    /// virtual markers (none when it is neither).
    pub fn source(&self, name: &str) -> Option<MarkerSource> {
        if let Some(i) = self.markers.iter().position(|m| m.name == name) {
            return Some(MarkerSource::Marker(i));
        }
        let k = jaw::JAW_MARKERS.iter().position(|j| *j == name)?;
        self.jaw.as_ref().map(|_| MarkerSource::Jaw(k))
    }

    /// The rest position on the mesh of a marker from `source` (none past the markers, or for
    /// the jaw's without a jaw).
    pub fn rest_of(&self, source: MarkerSource) -> Option<DVec3> {
        let p = match source {
            MarkerSource::Marker(i) => self.markers.get(i)?.position,
            MarkerSource::Jaw(k) => *self.jaw.as_ref()?.markers.get(k)?,
        };
        Some(DVec3::from(p))
    }

    /// The rest position on the mesh of a marker, real or one of the jaw's virtual markers.
    pub fn rest_position(&self, name: &str) -> Option<DVec3> {
        self.rest_of(self.source(name)?)
    }

    /// The take frame the rest pose was taken from.
    pub fn rest_frame(&self) -> usize {
        self.options.rest_frame.unwrap_or(0)
    }

    /// Refuses a mesh other than the one this retarget was made for.
    pub fn check_mesh(&self, mesh: &Mesh, hash: &str) -> Result<()> {
        if let Some(m) = self
            .markers
            .iter()
            .find(|m| m.vertex.is_some_and(|v| v as usize >= mesh.vertex_count()))
        {
            return Err(Error::invalid_field(
                "retarget",
                format!("markers[{}]", m.name),
                format!(
                    "the retarget puts marker '{}' at vertex {}, '{}' has {} vertices",
                    m.name,
                    m.vertex.unwrap_or_default(),
                    mesh.name,
                    mesh.vertex_count()
                ),
            ));
        }
        crate::mesh::check_recorded_hash(
            "the retarget",
            &self.mesh,
            self.mesh_hash.as_deref(),
            mesh,
            hash,
        )
    }
}
