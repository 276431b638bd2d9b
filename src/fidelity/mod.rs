//! Fidelity: how faithfully the chain reproduces what a face did. A performance with known
//! ground truth (a mesh's own morph-target animation, or a known field on a mesh) is sampled at
//! the correspondence vertices as a take, projected back onto the same mesh through the normal
//! chain (retarget → bind → deform), and scored against the truth.

pub mod rig;
pub mod score;
pub mod synthetic;

use crate::error::{Error, Result};
use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::gltf_animation::MorphAnimation;
use crate::mesh::Mesh;
use crate::mocap::Take;
use glam::Vec3;

/// A face's motion with the truth for every vertex.
#[derive(Clone, Debug)]
pub struct Performance {
    /// Name of the performance (the animation's or the synthetic motion's), as reports show it.
    pub name: String,
    /// The rest (bind) mesh the chain binds.
    pub mesh: Mesh,
    /// Frame rate of `frames`, Hz.
    pub rate_hz: f64,
    /// True positions per frame, `frames[f][v]`, mesh units.
    pub frames: Vec<Vec<[f32; 3]>>,
    /// The rig's true weights per frame, `weights[f * targets + s]`, when the performance is
    /// the mesh's own morph animation.
    pub weights: Option<Vec<f32>>,
    /// Named spans of frames scored on their own as well (each target of
    /// `synthetic::targets_in_turn`); empty for a recorded performance.
    pub segments: Vec<(String, std::ops::Range<usize>)>,
}

impl Performance {
    /// A mesh's own morph-target animation.
    pub fn from_morph_animation(mesh: Mesh, anim: &MorphAnimation) -> Result<Performance> {
        if anim.targets != mesh.morph_targets.len() {
            return Err(Error::invalid_field(
                "fidelity",
                "targets",
                format!(
                    "the animation drives {} morph targets, the mesh has {}",
                    anim.targets,
                    mesh.morph_targets.len()
                ),
            ));
        }
        let frames = (0..anim.frames())
            .map(|f| anim.positions(&mesh, f))
            .collect();
        Ok(Performance {
            name: anim.name.clone(),
            rate_hz: anim.rate_hz(),
            mesh,
            frames,
            weights: Some(anim.weights.clone()),
            segments: Vec::new(),
        })
    }

    /// Number of frames of truth.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }
}

/// Metres per mesh unit for the sampled take: the correspondence markers' box at rest gets a
/// diagonal of 0.25 m, an adult face's (the AnimFace takes' box is 0.29 m). The chain is
/// scale-free except for what is set in metres: the RBF length unit and the capture noise the
/// head pose weighs its markers against (`clean::rigidity::CAPTURE_NOISE_M`).
pub fn take_scale(mesh: &Mesh, corr: &Correspondence) -> f64 {
    let (lo, hi) = corr
        .vertices
        .values()
        .filter_map(|&v| mesh.positions.get(v as usize))
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(l, h), p| {
            (l.min(Vec3::from(*p)), h.max(Vec3::from(*p)))
        });
    let d = f64::from((hi - lo).length());
    if d.is_finite() && d > 0.0 {
        0.25 / d
    } else {
        1.0
    }
}

/// The virtual markers: every correspondence vertex in every frame, as a take in metres, in the
/// marker set's order.
pub fn sample_take(
    perf: &Performance,
    corr: &Correspondence,
    set: &MarkerSet,
    metres_per_unit: f64,
) -> Result<Take> {
    let names: Vec<String> = set
        .names()
        .filter(|n| corr.vertices.contains_key(*n))
        .map(str::to_string)
        .collect();
    let vertices: Vec<usize> = names.iter().map(|n| corr.vertices[n] as usize).collect();
    if let Some(&v) = vertices.iter().find(|&&v| v >= perf.mesh.vertex_count()) {
        return Err(Error::invalid_field(
            "fidelity",
            format!("vertices[{v}]"),
            format!(
                "the correspondence names vertex {v}, the mesh has {}",
                perf.mesh.vertex_count()
            ),
        ));
    }
    let mut samples = Vec::with_capacity(perf.frame_count() * names.len());
    for frame in &perf.frames {
        for &v in &vertices {
            samples.push(frame[v].map(|c| f64::from(c) * metres_per_unit));
        }
    }
    Take::new(names, perf.rate_hz, samples)
}
