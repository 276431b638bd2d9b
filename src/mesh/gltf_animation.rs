//! Morph-weight animations of a glTF mesh instance: a recorded blendshape performance (the
//! facecap head's) is what the fidelity benchmark holds the projection to.

use super::gltf::select;
use super::gltf_accessor::Reader;
use super::Mesh;
use crate::error::{Error, Result};
use gltf::animation::{Interpolation, Property};
use std::path::Path;

/// Morph-target weights per key: `weights[key * targets + t]`.
#[derive(Clone, Debug, PartialEq)]
pub struct MorphAnimation {
    /// The animation's name in the file; "animation" when it has none.
    pub name: String,
    /// Key times, seconds, increasing.
    pub times_s: Vec<f32>,
    /// Morph targets weighted per key (the mesh's target count).
    pub targets: usize,
    /// Target weights, `frames() × targets`, key-major.
    pub weights: Vec<f32>,
}

impl MorphAnimation {
    /// Number of keys.
    pub fn frames(&self) -> usize {
        self.times_s.len()
    }

    /// Keys per second (the median key spacing), e.g. 30 for facecap.
    pub fn rate_hz(&self) -> f64 {
        let mut steps: Vec<f64> = self
            .times_s
            .windows(2)
            .map(|w| f64::from(w[1] - w[0]))
            .collect();
        steps.sort_by(f64::total_cmp);
        match steps.get(steps.len() / 2) {
            Some(&s) if s > 0.0 => 1.0 / s,
            _ => 30.0,
        }
    }

    /// The mesh at key `frame`: base positions plus the weighted target deltas.
    pub fn positions(&self, mesh: &Mesh, frame: usize) -> Vec<[f32; 3]> {
        mesh.posed(&self.weights[frame * self.targets..(frame + 1) * self.targets])
    }
}

/// The first animation that drives the morph weights of the instance `load_gltf(path, node)`
/// loads. Linear and step keys are taken as they are; cubic-spline keys by their values.
pub fn load_morph_animation(path: &Path, node: Option<&str>) -> Result<MorphAnimation> {
    let bytes = crate::io::read(path)?;
    let chosen = select(path, &bytes, node)?;
    let reader = Reader {
        file: path,
        buffers: &chosen.buffers,
    };
    let nodes: Vec<gltf::Node> = chosen.doc.nodes().collect();
    let targets = nodes[chosen.node]
        .mesh()
        .and_then(|m| m.primitives().next())
        .map_or(0, |p| p.morph_targets().len());
    if targets == 0 {
        return Err(Error::format(
            path,
            "meshes",
            "the mesh has no morph targets",
        ));
    }
    for anim in chosen.doc.animations() {
        for (c, channel) in anim.channels().enumerate() {
            let target = channel.target();
            if target.node().index() != chosen.node
                || target.property() != Property::MorphTargetWeights
            {
                continue;
            }
            let at = format!("animations[{}].channels[{c}]", anim.index());
            let sampler = channel.sampler();
            let times: Vec<f32> = reader
                .read::<1>(&sampler.input(), &format!("{at}.input"))?
                .into_iter()
                .map(|t| t[0])
                .collect();
            let values: Vec<f32> = reader
                .read::<1>(&sampler.output(), &format!("{at}.output"))?
                .into_iter()
                .map(|v| v[0])
                .collect();
            let per_key = match sampler.interpolation() {
                Interpolation::CubicSpline => 3 * targets,
                _ => targets,
            };
            if values.len() != times.len() * per_key {
                return Err(reader.err(
                    format!("{at}.output"),
                    format!(
                        "{} weights for {} keys of {targets} targets",
                        values.len(),
                        times.len()
                    ),
                ));
            }
            if times.is_empty() || times.windows(2).any(|w| !(w[1] > w[0])) {
                return Err(reader.err(
                    format!("{at}.input"),
                    "key times must be non-empty and increasing",
                ));
            }
            let offset = per_key / targets / 2 * targets; // a cubic key's value sits between its tangents
            let weights = values
                .chunks_exact(per_key)
                .flat_map(|k| k[offset..offset + targets].iter().copied())
                .collect();
            return Ok(MorphAnimation {
                name: anim.name().unwrap_or("animation").to_string(),
                times_s: times,
                targets,
                weights,
            });
        }
    }
    Err(Error::format(
        path,
        "animations",
        "no animation drives the morph weights of the chosen mesh",
    ))
}
