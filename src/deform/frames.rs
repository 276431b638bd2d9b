//! What the per-frame passes consume, prepared on the CPU: marker displacements in mesh units
//! per frame, the rigid head pose per frame, and each vertex's head weight.

use crate::clean::rigid::HeadTrack;
use crate::error::{Error, Result};
use crate::face_frame::FaceFrame;
use crate::markerset::{MarkerSet, Region};
use crate::mesh::Mesh;
use crate::mocap::Take;
use crate::retarget::{MarkerSource, Retarget, TakeReader};
use glam::{DMat3, DQuat, DVec3};

/// A frame's rigid head pose on the mesh: p' = R (p − pivot) + pivot + t.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct HeadPose {
    /// Unit quaternion (x, y, z, w).
    pub rotation: [f32; 4],
    /// xyz; w is padding.
    pub translation: [f32; 4],
}

impl HeadPose {
    /// No rotation and no translation: the pose of a frame without head motion.
    pub const IDENTITY: HeadPose = HeadPose {
        rotation: [0.0, 0.0, 0.0, 1.0],
        translation: [0.0; 4],
    };
}

/// Frames of marker input: `deltas[f * markers + m]` in mesh units, one head pose per frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameBatch {
    /// Markers per frame, in the binding's marker order.
    pub markers: usize,
    /// Marker displacements from rest, `[frame][marker]`, in mesh units.
    pub deltas: Vec<[f32; 3]>,
    /// The head pose of each frame; its length is the frame count.
    pub head: Vec<HeadPose>,
}

impl FrameBatch {
    /// Frames in the batch.
    pub fn frames(&self) -> usize {
        self.head.len()
    }

    /// Frames `range` of this batch.
    pub fn slice(&self, range: std::ops::Range<usize>) -> FrameBatch {
        FrameBatch {
            markers: self.markers,
            deltas: self.deltas[range.start * self.markers..range.end * self.markers].to_vec(),
            head: self.head[range].to_vec(),
        }
    }

    /// Checks there are `markers` deltas for each frame.
    pub fn validate(&self) -> Result<()> {
        if self.deltas.len() != self.markers * self.head.len() {
            return Err(Error::invalid(
                "frame batch",
                format!(
                    "{} deltas for {} frames of {} markers",
                    self.deltas.len(),
                    self.head.len(),
                    self.markers
                ),
            ));
        }
        Ok(())
    }
}

/// Per-mesh constants of the head motion: the pivot and each vertex's head weight.
#[derive(Clone, Debug, PartialEq)]
pub struct HeadRig {
    /// The point the head rotates about, in mesh units (the face frame's origin).
    pub pivot: [f32; 3],
    /// Per vertex, in 0..=1: how much the head pose moves it (1 on the head, 0 below the neck).
    pub weights: Vec<f32>,
}

/// The head rig of a mesh from its face frame: the pivot at the frame's origin (the head's
/// centre); weight 1 down to the chin, falling linearly to 0 over half the face's height below
/// it, so a neck bends and shoulders stay (a head-only mesh is all 1).
pub fn head_rig(mesh: &Mesh, retarget: &Retarget, set: &MarkerSet) -> HeadRig {
    let frame = &retarget.mesh_frame;
    let local = |p: DVec3| frame.to_local(p).y;
    let heights = |r: Region| {
        retarget
            .markers
            .iter()
            .filter(|m| set.get(&m.name).is_some_and(|d| d.region == r))
            .map(|m| local(DVec3::from(m.position)))
            .collect::<Vec<_>>()
    };
    let all: Vec<f64> = retarget
        .markers
        .iter()
        .map(|m| local(DVec3::from(m.position)))
        .collect();
    let top = all.iter().copied().fold(f64::MIN, f64::max);
    let chin = heights(Region::Chin)
        .into_iter()
        .chain(heights(Region::Mouth))
        .fold(f64::MAX, f64::min)
        .min(top);
    let fall = (0.5 * (top - chin)).max(1e-9);
    let weights = mesh
        .positions
        .iter()
        .map(|p| {
            let y = local(glam::Vec3::from(*p).as_dvec3());
            (1.0 - (chin - y) / fall).clamp(0.0, 1.0) as f32
        })
        .collect();
    HeadRig {
        pivot: frame.origin.as_vec3().to_array(),
        weights,
    }
}

/// A binding's markers resolved against a retarget once, so that each frame of markers maps
/// to the displacements the deformation takes without a `Take` and without allocating: the
/// per-frame path of a viewer or a live source, and the one `frame_batch` runs every frame
/// through.
pub struct FrameMapper<'a> {
    /// Borrowed (`new`), or a copy the mapper keeps (`owned`) for a caller that holds it
    /// across frames beside the stage it came from.
    retarget: std::borrow::Cow<'a, Retarget>,
    /// Per binding marker: where it comes from and its rest position on the mesh.
    order: Vec<(MarkerSource, DVec3)>,
    /// The jaw's drivers as retarget marker indices with their rest positions (empty when no
    /// binding marker is one of the jaw's).
    drivers: Vec<(usize, DVec3)>,
    uses_jaw: bool,
    /// Scratch: the markers on the mesh, then the drivers' positions now.
    on_mesh: Vec<DVec3>,
    rest: Vec<DVec3>,
    now: Vec<DVec3>,
}

impl<'a> FrameMapper<'a> {
    /// The mapper for a binding whose markers are `marker_names` (each a marker of `retarget`
    /// or one of its jaw's virtual markers).
    pub fn new(retarget: &'a Retarget, marker_names: &[String]) -> Result<FrameMapper<'a>> {
        FrameMapper::resolved(std::borrow::Cow::Borrowed(retarget), marker_names)
    }

    /// The same, keeping its own copy of `retarget` (a few kilobytes: the markers and the
    /// network's weights), so that a live feed builds it once and not per frame.
    pub fn owned(retarget: Retarget, marker_names: &[String]) -> Result<FrameMapper<'static>> {
        FrameMapper::resolved(std::borrow::Cow::Owned(retarget), marker_names)
    }

    fn resolved(
        retarget: std::borrow::Cow<'a, Retarget>,
        marker_names: &[String],
    ) -> Result<FrameMapper<'a>> {
        let order: Vec<(MarkerSource, DVec3)> = marker_names
            .iter()
            .map(|n| {
                let source = retarget.source(n);
                source
                    .and_then(|s| Some((s, retarget.rest_of(s)?)))
                    .ok_or_else(|| {
                        Error::invalid_field(
                            "frames",
                            format!("markers[{n}]"),
                            format!("binding marker '{n}' is not in the retarget"),
                        )
                    })
            })
            .collect::<Result<_>>()?;
        let uses_jaw = order.iter().any(|o| matches!(o.0, MarkerSource::Jaw(_)));
        let drivers: Vec<(usize, DVec3)> = match (&retarget.jaw, uses_jaw) {
            (Some(jaw), true) => jaw
                .drivers
                .iter()
                .filter_map(|n| retarget.markers.iter().position(|m| &m.name == n))
                .map(|i| (i, DVec3::from(retarget.markers[i].position)))
                .collect(),
            _ => Vec::new(),
        };
        let on_mesh = vec![DVec3::ZERO; retarget.markers.len()];
        Ok(FrameMapper {
            retarget,
            uses_jaw,
            rest: drivers.iter().map(|d| d.1).collect(),
            now: vec![DVec3::ZERO; drivers.len()],
            drivers,
            order,
            on_mesh,
        })
    }

    /// Markers per frame of the output (the binding's).
    pub fn markers(&self) -> usize {
        self.order.len()
    }

    /// Markers the input holds per frame (the retarget's, in its order).
    pub fn inputs(&self) -> usize {
        self.retarget.markers.len()
    }

    /// One frame: `seen[i]` is the retarget's marker `i` in the take's space (metres, NaN where
    /// it was not seen: it stays at rest); `out` gets the displacements in mesh units, in the
    /// binding's marker order (`markers()` of them).
    pub fn map(&mut self, seen: &[DVec3], out: &mut [[f32; 3]]) -> Result<()> {
        if out.len() != self.order.len() {
            return Err(Error::invalid(
                "frames",
                format!(
                    "{} places for the displacements of {} markers",
                    out.len(),
                    self.order.len()
                ),
            ));
        }
        self.retarget.map_markers_into(seen, &mut self.on_mesh)?;
        let jaw = match &self.retarget.jaw {
            Some(jaw) if self.uses_jaw => {
                for (now, &(i, _)) in self.now.iter_mut().zip(&self.drivers) {
                    *now = self.on_mesh[i];
                }
                Some(jaw.positions(jaw.opening(&self.rest, &self.now)))
            }
            _ => None,
        };
        for (d, &(source, rest)) in out.iter_mut().zip(&self.order) {
            let now = match source {
                MarkerSource::Marker(i) => self.on_mesh[i],
                MarkerSource::Jaw(k) => jaw.map_or(rest, |j| j[k]),
            };
            *d = (now - rest).as_vec3().to_array();
        }
        Ok(())
    }
}

/// Marker displacements on the mesh for `frames` of `take` (retargeted motion, §8.3.2), in the
/// binding's marker order (the jaw's virtual markers included), with the head poses of
/// `track` carried onto the mesh (or identity).
/// Any frames of the take in any order (a range, every Nth, repeated, ...).
pub fn frame_batch(
    take: &Take,
    retarget: &Retarget,
    marker_names: &[String],
    track: Option<&HeadTrack>,
    frames: impl IntoIterator<Item = usize>,
) -> Result<FrameBatch> {
    let mut mapper = FrameMapper::new(retarget, marker_names)?;
    let mut reader = TakeReader::new(retarget, take);
    if reader.found() == 0 && !retarget.markers.is_empty() {
        return Err(Error::invalid_field(
            "frame batch",
            "take.labels",
            format!(
                "the take has none of the retarget's {} markers by name (it names {}): label it \
                 first (`clean` with a reference)",
                retarget.markers.len(),
                match take.labels.first() {
                    Some(l) => format!("'{l}' and {} more", take.labels.len() - 1),
                    None => "none".into(),
                }
            ),
        ));
    }
    if let Some(t) = track.filter(|t| t.frames.len() != take.frames()) {
        return Err(Error::invalid_field(
            "frame batch",
            "head_track",
            format!(
                "the head track has {} frames, the take {}: a track of another take",
                t.frames.len(),
                take.frames()
            ),
        ));
    }
    let (mut deltas, mut head) = (Vec::new(), Vec::new());
    for f in frames {
        let seen = reader.frame(take, f)?;
        let at = deltas.len();
        deltas.resize(at + mapper.markers(), [0.0; 3]);
        mapper.map(seen, &mut deltas[at..])?;
        head.push(
            match track.and_then(|t| t.frames.get(f).copied().flatten()) {
                Some(t) => mesh_pose(retarget, t.rotation, t.translation),
                None => HeadPose::IDENTITY,
            },
        );
    }
    Ok(FrameBatch {
        markers: mapper.markers(),
        deltas,
        head,
    })
}

/// A take-space head pose (p_f = R p_ref + t, metres) as a pose about the mesh's pivot: the
/// rotation carried through the two face frames, the motion of the take's head centre scaled
/// by the global box (eq. 8.18) into mesh units.
pub fn mesh_pose(retarget: &Retarget, rotation: DQuat, translation: DVec3) -> HeadPose {
    let basis = |f: &FaceFrame| DMat3::from_cols(f.left(), f.up, f.forward);
    let (bt, bm) = (basis(&retarget.take_frame), basis(&retarget.mesh_frame));
    let change = bm * bt.transpose();
    let r =
        DQuat::from_mat3(&(change * DMat3::from_quat(rotation) * change.transpose())).normalize();
    let centre = retarget.take_frame.origin;
    let moved = rotation * centre + translation - centre;
    let factors = retarget
        .global_box
        .as_ref()
        .map(|b| b.factors)
        .unwrap_or([retarget.similarity.map_or(1.0, |s| s.scale); 3]);
    let t = bm * (DVec3::from_array(factors) * (bt.transpose() * moved));
    HeadPose {
        rotation: r.as_quat().to_array(),
        translation: [t.x as f32, t.y as f32, t.z as f32, 0.0],
    }
}
