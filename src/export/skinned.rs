//! The animation as a skinned glTF: compact, and any glTF viewer plays it. Joints: a `body` root
//! that never moves; the `head` under it, rotating about the pivot (§8.5); one joint per marker
//! under the head, translated by the marker's displacement (× amplification); and a static copy of
//! each marker under the body, for what the head weight leaves in place (the neck). A vertex with
//! binding weights w and head weight h takes h·w on the head's markers, h·(1 − Σw) on the head,
//! (1 − h)·w on the static markers and (1 − h)·(1 − Σw) on the body: linear blend skinning then
//! reproduces p = base + amp·Σ w·Δ, moved by the head pose as far as h says.
//!
//! Viewers read at most 4 or 8 influences (three.js r187 reads only JOINTS_0/WEIGHTS_0), so each
//! vertex keeps its largest `max_influences`, the 4 largest in the first set, renormalised;
//! `SkinReport` says how far that is from the full binding.

use super::gltf_doc::{mesh_attributes, write_container, Bin, FLOAT, UNSIGNED_BYTE};
use crate::deform::frames::{FrameBatch, HeadPose, HeadRig};
use crate::deform::Influences;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::wrinkle::NormalMap;
use glam::{Mat4, Quat, Vec3};
use serde_json::json;
use std::path::Path;

/// Joints and per-vertex influences (joint, weight), largest first, summing to 1.
pub struct Skin {
    /// Joint names: `body`, `head`, then the markers, then their `_static` copies.
    pub names: Vec<String>,
    /// Each joint's parent (None for `body`); parents come before their children.
    pub parents: Vec<Option<usize>>,
    /// Bind-pose world translation of each joint (no joint is rotated at rest).
    pub bind: Vec<Vec3>,
    /// Per vertex, its (joint, weight) pairs, largest first, summing to 1.
    pub influences: Vec<Vec<(u16, f32)>>,
    /// Influences kept per vertex (1…8).
    pub max_influences: usize,
    markers: usize,
}

const BODY: usize = 0;
const HEAD: usize = 1;

impl Skin {
    /// The skin of a binding: `marker_rest` are the markers' rest positions on the mesh in the
    /// binding's marker order.
    pub fn new(
        influences: &Influences,
        rig: &HeadRig,
        marker_names: &[String],
        marker_rest: &[[f32; 3]],
        max_influences: usize,
    ) -> Result<Skin> {
        let m = marker_names.len();
        if marker_rest.len() != m || !(1..=8).contains(&max_influences) {
            return Err(Error::invalid(
                "skin",
                format!(
                    "{} rest positions for {m} markers, {max_influences} influences (1…8)",
                    marker_rest.len()
                ),
            ));
        }
        influences.validate(m)?;
        // A glTF skin's weights are non-negative; a rig-fitted binding's may not be.
        if let Some(i) = influences.weights.iter().position(|&w| w < 0.0) {
            return Err(Error::invalid_field(
                "skin",
                "weights",
                format!(
                    "vertex {} has a negative weight ({}): a glTF skin cannot hold it (a \
                     binding fitted to a rig); export the frames as morph targets instead",
                    i / influences.k,
                    influences.weights[i]
                ),
            ));
        }
        let pivot = Vec3::from(rig.pivot);
        let mut names = vec!["body".to_string(), "head".to_string()];
        let mut parents = vec![None, Some(BODY)];
        let mut bind = vec![Vec3::ZERO, pivot];
        for (name, parent) in [("", HEAD), ("_static", BODY)] {
            for (n, r) in marker_names.iter().zip(marker_rest) {
                names.push(format!("{n}{name}"));
                parents.push(Some(parent));
                bind.push(Vec3::from(*r));
            }
        }
        let k = influences.k;
        let per_vertex = (0..influences.vertex_count())
            .map(|v| {
                let h = rig.weights[v].clamp(0.0, 1.0);
                let slots = (v * k..(v + 1) * k).filter(|&s| influences.weights[s] > 0.0);
                let sum: f32 = slots.clone().map(|s| influences.weights[s]).sum();
                let rest = (1.0 - sum).max(0.0);
                let mut all: Vec<(u16, f32)> = Vec::with_capacity(2 * k + 2);
                for s in slots {
                    let (j, w) = (influences.markers[s] as usize, influences.weights[s]);
                    all.push(((2 + j) as u16, h * w));
                    all.push(((2 + m + j) as u16, (1.0 - h) * w));
                }
                all.push((HEAD as u16, h * rest));
                all.push((BODY as u16, (1.0 - h) * rest));
                all.retain(|&(_, w)| w > 0.0);
                all.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
                all.truncate(max_influences);
                let total: f32 = all.iter().map(|x| x.1).sum();
                if total <= 0.0 {
                    return vec![(BODY as u16, 1.0)];
                }
                all.iter().map(|&(j, w)| (j, w / total)).collect()
            })
            .collect();
        Ok(Skin {
            names,
            parents,
            bind,
            influences: per_vertex,
            max_influences,
            markers: m,
        })
    }

    /// Number of joints: 2 + twice the markers.
    pub fn joint_count(&self) -> usize {
        self.names.len()
    }

    /// Local translation and rotation of every joint at one frame.
    fn pose(
        &self,
        deltas: &[[f32; 3]],
        head: &HeadPose,
        amplify: f32,
        head_motion: bool,
    ) -> Vec<(Vec3, Quat)> {
        let m = self.markers;
        let pivot = self.bind[HEAD];
        let (rotation, moved) = if head_motion {
            (
                Quat::from_array(head.rotation).normalize(),
                Vec3::from_slice(&head.translation[..3]),
            )
        } else {
            (Quat::IDENTITY, Vec3::ZERO)
        };
        let mut out = vec![(Vec3::ZERO, Quat::IDENTITY), (pivot + moved, rotation)];
        for j in 0..m {
            out.push((
                self.bind[2 + j] - pivot + amplify * Vec3::from(deltas[j]),
                Quat::IDENTITY,
            ));
        }
        for j in 0..m {
            out.push((
                self.bind[2 + m + j] + amplify * Vec3::from(deltas[j]),
                Quat::IDENTITY,
            ));
        }
        out
    }

    /// Skinning matrices (world × inverse bind) of a pose, as a viewer computes them.
    fn matrices(&self, pose: &[(Vec3, Quat)]) -> Vec<Mat4> {
        let mut world: Vec<Mat4> = Vec::with_capacity(pose.len());
        for (j, &(t, q)) in pose.iter().enumerate() {
            let local = Mat4::from_rotation_translation(q, t);
            // Parents come before children in the joint order.
            world.push(match self.parents[j] {
                Some(p) => world[p] * local,
                None => local,
            });
        }
        world
            .iter()
            .zip(&self.bind)
            .map(|(w, b)| *w * Mat4::from_translation(-*b))
            .collect()
    }

    /// Linear blend skinning of `base` at frame `f` of `batch`.
    pub fn skinned(
        &self,
        base: &[[f32; 3]],
        batch: &FrameBatch,
        f: usize,
        amplify: f32,
        head_motion: bool,
    ) -> Vec<[f32; 3]> {
        let deltas = &batch.deltas[f * batch.markers..(f + 1) * batch.markers];
        let mats = self.matrices(&self.pose(deltas, &batch.head[f], amplify, head_motion));
        base.iter()
            .zip(&self.influences)
            .map(|(p, inf)| {
                let p = Vec3::from(*p);
                inf.iter()
                    .map(|&(j, w)| w * mats[j as usize].transform_point3(p))
                    .sum::<Vec3>()
                    .to_array()
            })
            .collect()
    }
}

/// How far the exported skin is from the full deformation (mesh units and the face's size).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SkinReport {
    /// Largest distance of a skinned vertex from its full position, mesh units.
    pub max_error: f32,
    /// Mean distance of the skinned vertices from their full positions, mesh units.
    pub mean_error: f32,
    /// The diagonal of the markers' box, the scale errors are read against.
    pub face_size: f32,
}

/// Compares `skin` with `full` positions (`[frame][vertex]`) of every frame of `batch`.
pub fn compare(
    skin: &Skin,
    mesh: &Mesh,
    batch: &FrameBatch,
    full: &[[f32; 3]],
    amplify: f32,
    head_motion: bool,
) -> SkinReport {
    let mut errors = SkinErrors::default();
    errors.add(skin, mesh, batch, 0, full, amplify, head_motion);
    errors.report(skin)
}

/// The skin's error against the full deformation, gathered a pass of frames at a time.
#[derive(Debug, Default)]
pub struct SkinErrors {
    max: f32,
    total: f64,
    n: usize,
}

impl SkinErrors {
    /// Frames `first..` of `batch`, whose full deformation is `full` (`full[f * V + v]`).
    #[allow(clippy::too_many_arguments)]
    pub fn add(
        &mut self,
        skin: &Skin,
        mesh: &Mesh,
        batch: &FrameBatch,
        first: usize,
        full: &[[f32; 3]],
        amplify: f32,
        head_motion: bool,
    ) {
        let v = mesh.vertex_count();
        for (i, frame) in full.chunks_exact(v.max(1)).enumerate() {
            let ours = skin.skinned(&mesh.positions, batch, first + i, amplify, head_motion);
            for (a, b) in ours.iter().zip(frame) {
                let e = Vec3::from(*a).distance(Vec3::from(*b));
                self.max = self.max.max(e);
                self.total += e as f64;
                self.n += 1;
            }
        }
    }

    /// The errors gathered so far, with `skin`'s face size to read them against.
    pub fn report(&self, skin: &Skin) -> SkinReport {
        let (lo, hi) = skin.bind[2..2 + skin.markers].iter().fold(
            (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        SkinReport {
            max_error: self.max,
            mean_error: (self.total / self.n.max(1) as f64) as f32,
            face_size: (hi - lo).length(),
        }
    }
}

/// Rest-pose normals and tangents, one each per vertex.
pub type RestFrame<'a> = (&'a [[f32; 3]], &'a [[f32; 4]]);

/// What the skinned file plays.
pub struct SkinnedAnimation<'a> {
    /// Time of each keyframe, seconds; one per frame of `batch`.
    pub times_s: &'a [f32],
    /// The marker displacements and head poses of the keyframes.
    pub batch: &'a FrameBatch,
    /// Factor on the marker displacements (1 = as captured).
    pub amplify: f32,
    /// Whether the head joint follows the take's head motion; off, it stays at rest.
    pub head_motion: bool,
    /// Rest-pose normals and tangents as the deformation computes them: the normals are written
    /// where the mesh has none, the tangents (TANGENT, for the normal map) where it has UVs.
    pub frame: Option<RestFrame<'a>>,
    /// The material's normal map (the wrinkle base map).
    pub normal_map: Option<&'a NormalMap>,
}

/// `tangents` as glTF asks (a unit xyz, w ±1): where the UVs give no direction (a triangle
/// whose UVs collapse to a point, as subdivision can make), a unit vector across the normal,
/// along whichever axis the normal leans from least.
fn unit_tangents(normals: &[[f32; 3]], tangents: &[[f32; 4]]) -> Vec<[f32; 4]> {
    use glam::Vec3;
    normals
        .iter()
        .zip(tangents)
        .map(|(&n, &[x, y, z, w])| {
            let w = if w < 0.0 { -1.0 } else { 1.0 };
            let t = Vec3::new(x, y, z);
            if (t.length() - 1.0).abs() < 1e-3 {
                return [x, y, z, w];
            }
            let n = Vec3::from(n).normalize_or(Vec3::Z);
            let t = n.any_orthonormal_vector();
            [t.x, t.y, t.z, w]
        })
        .collect()
}

/// Writes `mesh` skinned by `skin` and animated by `anim` as GLB, atomically.
pub fn write_skinned_glb(
    path: &Path,
    mesh: &Mesh,
    skin: &Skin,
    anim: &SkinnedAnimation,
) -> Result<()> {
    let (v, frames) = (mesh.vertex_count(), anim.times_s.len());
    if skin.influences.len() != v || anim.batch.frames() != frames || frames == 0 {
        return Err(Error::invalid(
            "skinned glTF",
            format!(
                "{v} vertices, {} skinned; {frames} keyframes for a batch of {}",
                skin.influences.len(),
                anim.batch.frames()
            ),
        ));
    }
    let mut bin = Bin::default();
    let mut attributes = mesh_attributes(&mut bin, mesh);
    if let Some((n, t)) = anim.frame.filter(|(n, t)| n.len() == v && t.len() == v) {
        if !attributes.contains_key("NORMAL") {
            let a = bin.add(bytemuck::cast_slice(n), v, FLOAT, "VEC3", json!({}));
            attributes.insert("NORMAL".into(), a.into());
        }
        // Tangents follow the UVs; a mesh without them has none to give (glTF: no TANGENT).
        if mesh.uvs.is_some() {
            let t = unit_tangents(n, t);
            attributes.insert(
                "TANGENT".into(),
                bin.add(bytemuck::cast_slice(&t), v, FLOAT, "VEC4", json!({}))
                    .into(),
            );
        }
    }
    for set in 0..skin.max_influences.div_ceil(4) {
        let (mut joints, mut weights) = (Vec::with_capacity(v * 4), Vec::with_capacity(v * 4));
        for inf in &skin.influences {
            for i in 0..4 {
                let (j, w) = inf.get(set * 4 + i).copied().unwrap_or((0, 0.0));
                joints.push(j as u8);
                weights.push(w);
            }
        }
        attributes.insert(
            format!("JOINTS_{set}"),
            bin.add(&joints, v, UNSIGNED_BYTE, "VEC4", json!({})).into(),
        );
        attributes.insert(
            format!("WEIGHTS_{set}"),
            bin.add(bytemuck::cast_slice(&weights), v, FLOAT, "VEC4", json!({}))
                .into(),
        );
    }
    if skin.joint_count() > 256 {
        return Err(Error::invalid(
            "skinned glTF",
            format!(
                "{} joints do not fit 8-bit joint indices",
                skin.joint_count()
            ),
        ));
    }
    let indices = bin.add_indices(&mesh.triangles);
    let primitive = json!({ "attributes": attributes, "indices": indices, "material": 0 });
    // Nodes: 0 the mesh, then the joints in skin order (parents first).
    let j0 = 1;
    let mut nodes = vec![json!({ "mesh": 0, "skin": 0, "name": mesh.name })];
    for (j, name) in skin.names.iter().enumerate() {
        let local = match skin.parents[j] {
            Some(p) => skin.bind[j] - skin.bind[p],
            None => skin.bind[j],
        };
        let children: Vec<usize> = (0..skin.joint_count())
            .filter(|&c| skin.parents[c] == Some(j))
            .map(|c| c + j0)
            .collect();
        let mut node = json!({ "name": name, "translation": local.to_array() });
        if !children.is_empty() {
            node["children"] = children.into();
        }
        nodes.push(node);
    }
    let ibm: Vec<[f32; 16]> = skin
        .bind
        .iter()
        .map(|b| Mat4::from_translation(-*b).to_cols_array())
        .collect();
    let ibm = bin.add_view(
        bytemuck::cast_slice(&ibm),
        skin.joint_count(),
        FLOAT,
        "MAT4",
        json!({}),
        None,
    );
    let input = bin.add_times(anim.times_s);
    let poses: Vec<Vec<(Vec3, Quat)>> = (0..frames)
        .map(|f| {
            let d = &anim.batch.deltas[f * anim.batch.markers..(f + 1) * anim.batch.markers];
            skin.pose(d, &anim.batch.head[f], anim.amplify, anim.head_motion)
        })
        .collect();
    let (mut samplers, mut channels) = (Vec::new(), Vec::new());
    // One channel per animated property: its keyframe values as a view, sampled linearly.
    let mut channel = |bin: &mut Bin, node: usize, path: &str, values: &[u8], kind: &str| {
        let out = bin.add_view(values, frames, FLOAT, kind, json!({}), None);
        channels
            .push(json!({ "sampler": samplers.len(), "target": { "node": node, "path": path } }));
        samplers.push(json!({ "input": input, "output": out, "interpolation": "LINEAR" }));
    };
    for j in HEAD..skin.joint_count() {
        let translations: Vec<[f32; 3]> = poses.iter().map(|p| p[j].0.to_array()).collect();
        channel(
            &mut bin,
            j + j0,
            "translation",
            bytemuck::cast_slice(&translations),
            "VEC3",
        );
        if j == HEAD {
            // Each key on the side of the one before (q and −q turn alike): a tool that
            // interpolates the components, not the rotations, then never swings the long way.
            let mut rotations: Vec<[f32; 4]> = Vec::with_capacity(poses.len());
            for p in &poses {
                let q = p[j].1;
                let q = match rotations.last() {
                    Some(&last) if Quat::from_array(last).dot(q) < 0.0 => -q,
                    _ => q,
                };
                rotations.push(q.to_array());
            }
            channel(
                &mut bin,
                j + j0,
                "rotation",
                bytemuck::cast_slice(&rotations),
                "VEC4",
            );
        }
    }
    let mut material = json!({
        "name": "skin",
        "pbrMetallicRoughness": { "baseColorFactor": [0.72, 0.50, 0.42, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.6 },
    });
    let mut doc = json!({
        "asset": { "version": "2.0", "generator": concat!("markerskin ", env!("CARGO_PKG_VERSION")) },
        "scene": 0,
        "scenes": [{ "nodes": [0, j0 + BODY] }],
        "nodes": nodes,
        "skins": [{ "inverseBindMatrices": ibm, "joints": (0..skin.joint_count()).map(|j| j + j0).collect::<Vec<_>>(), "skeleton": j0 + BODY }],
        "animations": [{ "name": "take", "samplers": samplers, "channels": channels }],
    });
    if let Some(map) = anim.normal_map {
        let mut png = Vec::new();
        map.to_image()
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| Error::format(path, "normal map", e.to_string()))?;
        while bin.data.len() % 4 != 0 {
            bin.data.push(0);
        }
        bin.views
            .push(json!({ "buffer": 0, "byteOffset": bin.data.len(), "byteLength": png.len() }));
        bin.data.extend_from_slice(&png);
        doc["images"] = json!([{ "bufferView": bin.views.len() - 1, "mimeType": "image/png" }]);
        doc["samplers"] = json!([{ "magFilter": 9729, "minFilter": 9729 }]);
        doc["textures"] = json!([{ "source": 0, "sampler": 0 }]);
        material["normalTexture"] = json!({ "index": 0 });
    }
    doc["materials"] = json!([material]);
    doc["meshes"] = json!([{ "name": mesh.name, "primitives": [primitive] }]);
    write_container(path, &doc, bin)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::deform::frames::HeadPose;

    /// Three vertices: on the head (h = 1), on the neck (h = ½) and on the shoulders (h = 0),
    /// each with two marker weights summing below 1.
    fn case() -> (Mesh, Influences, HeadRig, FrameBatch) {
        let mesh = Mesh {
            positions: vec![[0.0, 1.0, 0.0], [0.5, 0.0, 0.2], [1.0, -1.0, 0.0]],
            triangles: vec![[0, 1, 2]],
            ..Mesh::default()
        };
        let influences = Influences {
            k: 2,
            markers: vec![0, 1, 1, 2, 0, 2],
            weights: vec![0.5, 0.3, 0.6, 0.2, 0.1, 0.4],
        };
        let rig = HeadRig {
            pivot: [0.0, 0.2, -0.5],
            weights: vec![1.0, 0.5, 0.0],
        };
        let q = glam::Quat::from_euler(glam::EulerRot::XYZ, 0.2, -0.1, 0.3);
        let batch = FrameBatch {
            markers: 3,
            deltas: vec![[0.1, 0.0, 0.0], [0.0, -0.2, 0.05], [0.03, 0.02, 0.01]],
            head: vec![HeadPose {
                rotation: q.to_array(),
                translation: [0.05, -0.02, 0.1, 0.0],
            }],
        };
        (mesh, influences, rig, batch)
    }

    #[test]
    fn skinning_reproduces_the_deformation_and_the_file_validates() {
        let (mesh, infl, rig, batch) = case();
        let names: Vec<String> = ["a", "b", "c"].iter().map(|s| s.to_string()).collect();
        let rest = [[0.0, 1.2, 0.1], [0.4, 0.3, 0.2], [0.9, -0.8, 0.0]];
        let skin = Skin::new(&infl, &rig, &names, &rest, 8).unwrap();
        assert_eq!(skin.joint_count(), 2 + 2 * 3);
        for inf in &skin.influences {
            assert!((inf.iter().map(|x| x.1).sum::<f32>() - 1.0).abs() < 1e-6);
        }
        let mut full = vec![[0.0f32; 3]; 3];
        crate::deform::cpu::positions(
            &mesh.positions,
            &infl,
            &rig,
            &batch,
            crate::deform::RunOptions::positions(1.5, true),
            &mut full,
        );
        let report = compare(&skin, &mesh, &batch, &full, 1.5, true);
        assert!(report.max_error < 1e-6, "{report:?}");
        // Keeping 2 influences re-fits the neck vertex (6 influences) and says by how much.
        let two = Skin::new(&infl, &rig, &names, &rest, 2).unwrap();
        assert!(two.influences.iter().all(|i| i.len() <= 2));
        assert!(compare(&two, &mesh, &batch, &full, 1.5, true).max_error > 1e-3);
        let path = std::env::temp_dir().join(format!("markerskin-skin-{}.glb", std::process::id()));
        let anim = SkinnedAnimation {
            times_s: &[0.0],
            batch: &batch,
            amplify: 1.5,
            head_motion: true,
            frame: None,
            normal_map: Some(&NormalMap::flat(4, 4)),
        };
        write_skinned_glb(&path, &mesh, &skin, &anim).unwrap();
        let gltf = gltf::Gltf::open(&path).unwrap();
        assert_eq!(gltf.skins().count(), 1);
        assert_eq!(gltf.skins().next().unwrap().joints().count(), 8);
        assert_eq!(
            gltf.animations().next().unwrap().channels().count(),
            2 * 3 + 2
        );
        assert!(gltf.materials().next().unwrap().normal_texture().is_some());
        std::fs::remove_file(&path).ok();
    }
}
