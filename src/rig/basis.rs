//! A rig's targets as the markers see them: each morph target at full weight moves every marker
//! vertex by its delta there, and the jaw's virtual markers by the hinge opening those deltas
//! give (`retarget::jaw`, linear in them). The blendshape solve and the rig-fitted binding both
//! start from these displacements, in mesh units.

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::retarget::{MarkerSource, Retarget};
use glam::{DVec3, Vec3};

/// Marker displacements of every target at full weight.
#[derive(Clone, Debug, PartialEq)]
pub struct RigBasis {
    /// The targets' names, in the mesh's order.
    pub shapes: Vec<String>,
    /// The markers, in the order asked for.
    pub markers: Vec<String>,
    /// `deltas[s * markers.len() + m]`: marker `m`'s displacement under target `s`, mesh units.
    pub deltas: Vec<DVec3>,
}

impl RigBasis {
    /// The basis over `names`, each a marker of `retarget` with a vertex on `mesh`, or one of the
    /// jaw's virtual markers.
    pub fn new(mesh: &Mesh, retarget: &Retarget, names: &[String]) -> Result<RigBasis> {
        if mesh.morph_targets.is_empty() {
            return Err(Error::invalid(
                "rig",
                format!("mesh '{}' has no morph targets (blendshapes)", mesh.name),
            ));
        }
        let vertex_of = |i: usize| -> Result<usize> {
            let m = &retarget.markers[i];
            match m.vertex {
                Some(v) if (v as usize) < mesh.vertex_count() => Ok(v as usize),
                _ => Err(Error::invalid_field(
                    "rig",
                    format!("markers[{}]", m.name),
                    format!("marker '{}' has no vertex on mesh '{}'", m.name, mesh.name),
                )),
            }
        };
        let sources: Vec<MarkerSource> = names
            .iter()
            .map(|n| {
                retarget.source(n).ok_or_else(|| {
                    Error::invalid_field(
                        "rig",
                        format!("markers[{n}]"),
                        format!("marker '{n}' is not in the retarget"),
                    )
                })
            })
            .collect::<Result<_>>()?;
        let vertices: Vec<Option<usize>> = sources
            .iter()
            .map(|s| match *s {
                MarkerSource::Marker(i) => vertex_of(i).map(Some),
                MarkerSource::Jaw(_) => Ok(None),
            })
            .collect::<Result<_>>()?;
        // The jaw's drivers: their rest on the mesh and vertex.
        let drivers: Vec<(DVec3, usize)> = match &retarget.jaw {
            Some(jaw) if vertices.iter().any(Option::is_none) => jaw
                .drivers
                .iter()
                .filter_map(|n| retarget.markers.iter().position(|m| &m.name == n))
                .map(|i| Ok((DVec3::from(retarget.markers[i].position), vertex_of(i)?)))
                .collect::<Result<_>>()?,
            _ => Vec::new(),
        };
        let delta = |t: &crate::mesh::MorphTarget, v: usize| -> DVec3 {
            Vec3::from(t.position_deltas[v]).as_dvec3()
        };
        let mut deltas = Vec::with_capacity(mesh.morph_targets.len() * names.len());
        for target in &mesh.morph_targets {
            let jaw = retarget.jaw.as_ref().map(|jaw| {
                let rest: Vec<DVec3> = drivers.iter().map(|d| d.0).collect();
                let now: Vec<DVec3> = drivers.iter().map(|d| d.0 + delta(target, d.1)).collect();
                (jaw.positions(jaw.opening(&rest, &now)), jaw.markers)
            });
            for (s, v) in sources.iter().zip(&vertices) {
                deltas.push(match (*s, v) {
                    (_, Some(v)) => delta(target, *v),
                    (MarkerSource::Jaw(k), None) => {
                        jaw.map_or(DVec3::ZERO, |(now, rest)| now[k] - DVec3::from(rest[k]))
                    }
                    (MarkerSource::Marker(_), None) => DVec3::ZERO,
                });
            }
        }
        Ok(RigBasis {
            shapes: mesh.morph_targets.iter().map(|t| t.name.clone()).collect(),
            markers: names.to_vec(),
            deltas,
        })
    }

    /// The basis over every marker of `retarget` (the take's markers, no virtual ones).
    pub fn of_markers(mesh: &Mesh, retarget: &Retarget) -> Result<RigBasis> {
        let names: Vec<String> = retarget.markers.iter().map(|m| m.name.clone()).collect();
        RigBasis::new(mesh, retarget, &names)
    }

    /// Marker `m`'s displacement under target `s`.
    pub fn delta(&self, s: usize, m: usize) -> DVec3 {
        self.deltas[s * self.markers.len() + m]
    }

    /// Per target, the largest displacement of any marker at full weight: how well the markers
    /// see it.
    pub fn reach(&self) -> Vec<f64> {
        self.deltas
            .chunks(self.markers.len().max(1))
            .map(|c| c.iter().map(|d| d.length()).fold(0.0, f64::max))
            .collect()
    }
}

/// A target whose full weight moves no marker by more than this share of the face's size is one
/// the markers cannot see.
pub const SEEN: f64 = 0.01;

impl RigBasis {
    /// Per target, whether the markers see it: its `reach` over `face` (the face's size,
    /// `face_size`) above `SEEN`.
    pub fn seen(&self, face: f64) -> Vec<bool> {
        self.reach().iter().map(|r| r / face > SEEN).collect()
    }
}

/// The diagonal of the retargeted markers' box, mesh units: the face's size (never 0).
pub fn face_size(retarget: &Retarget) -> f64 {
    let (lo, hi) =
        retarget
            .markers
            .iter()
            .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(l, h), m| {
                let p = DVec3::from(m.position);
                (l.min(p), h.max(p))
            });
    (hi - lo).length().max(f64::MIN_POSITIVE)
}
