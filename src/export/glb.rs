//! A GLB writer for one triangle mesh: positions, normals, UVs and vertex colours when present,
//! 32-bit indices. Written by hand from the glTF 2.0 spec (a JSON chunk and a BIN chunk): the
//! gltf crate reads and validates but does not write, and this is all the layout there is.

use super::gltf_doc::{mesh_attributes, write_container, Bin, FLOAT, UNSIGNED_BYTE};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use serde_json::json;
use std::path::Path;

/// Keyframes played as morph targets: target f holds frame f's position offsets from the
/// mesh, and the animation blends from each to the next (LINEAR weights).
pub struct MorphAnimation<'a> {
    /// Time of each keyframe, seconds.
    pub times_s: &'a [f32],
    /// One offset per vertex per keyframe, keyframe-major.
    pub offsets: &'a [[f32; 3]],
}

/// Writes `mesh` as GLB (atomically), with `colours` as COLOR_0 when given.
pub fn write_glb(path: &Path, mesh: &Mesh, colours: Option<&[[u8; 3]]>) -> Result<()> {
    write_glb_with(path, mesh, colours, None)
}

/// Writes `mesh` animated by `positions` (`[keyframe][vertex]`, world space) at `times_s`: one
/// morph target per keyframe, played by an animation.
pub fn write_animated_glb(
    path: &Path,
    mesh: &Mesh,
    positions: &[[f32; 3]],
    times_s: &[f32],
) -> Result<()> {
    let v = mesh.vertex_count();
    if positions.len() != v * times_s.len() {
        return Err(Error::invalid(
            "animated glTF",
            format!(
                "{} positions for {} keyframes of {v} vertices",
                positions.len(),
                times_s.len()
            ),
        ));
    }
    let offsets: Vec<[f32; 3]> = positions
        .chunks(v.max(1))
        .flat_map(|frame| {
            frame
                .iter()
                .zip(&mesh.positions)
                .map(|(p, b)| [p[0] - b[0], p[1] - b[1], p[2] - b[2]])
        })
        .collect();
    let anim = MorphAnimation {
        times_s,
        offsets: &offsets,
    };
    write_glb_with(path, mesh, None, Some(&anim))
}

/// Writes `mesh` as GLB with optional vertex colours and a morph-target animation.
pub fn write_glb_with(
    path: &Path,
    mesh: &Mesh,
    colours: Option<&[[u8; 3]]>,
    animation: Option<&MorphAnimation>,
) -> Result<()> {
    let mut bin = Bin::default();
    let n = mesh.vertex_count();
    let mut attributes = mesh_attributes(&mut bin, mesh);
    if let Some(c) = colours.filter(|c| c.len() == n) {
        // RGBA so every element is 4-byte aligned, as the spec requires of vertex attributes.
        let rgba: Vec<u8> = c.iter().flat_map(|c| [c[0], c[1], c[2], 255]).collect();
        let a = bin.add(
            &rgba,
            n,
            UNSIGNED_BYTE,
            "VEC4",
            json!({ "normalized": true }),
        );
        attributes.insert("COLOR_0".into(), a.into());
    }
    let indices = bin.add_indices(&mesh.triangles);
    let mut primitive = json!({ "attributes": attributes, "indices": indices });
    let mut mesh_json = json!({ "name": mesh.name });
    let mut animations = Vec::new();
    if let Some(a) = animation.filter(|a| a.offsets.len() != a.times_s.len() * n) {
        return Err(Error::invalid_field(
            "glTF export",
            "animation",
            format!(
                "{} offsets for {} keyframes of {n} vertices",
                a.offsets.len(),
                a.times_s.len()
            ),
        ));
    }
    // The mesh's own targets (a rig's blendshapes) are kept, named, at weight 0, unless a
    // keyframe animation takes the targets' place.
    if animation.is_none() && n > 0 && !mesh.morph_targets.is_empty() {
        if let Some(t) = mesh
            .morph_targets
            .iter()
            .find(|t| t.position_deltas.len() != n)
        {
            return Err(Error::invalid_field(
                "glTF export",
                format!("morph target '{}'", t.name),
                format!("{} offsets for {n} vertices", t.position_deltas.len()),
            ));
        }
        let targets: Vec<_> = mesh
            .morph_targets
            .iter()
            .map(|t| json!({ "POSITION": add_offsets(&mut bin, &t.position_deltas) }))
            .collect();
        mesh_json["weights"] = vec![0.0; targets.len()].into();
        let names: Vec<&str> = mesh.morph_targets.iter().map(|t| t.name.as_str()).collect();
        mesh_json["extras"] = json!({ "targetNames": names });
        primitive["targets"] = targets.into();
    }
    // Its length was checked above.
    if let Some(a) = animation.filter(|_| n > 0) {
        let frames = a.times_s.len();
        let mut targets = Vec::with_capacity(frames);
        for f in 0..frames {
            let acc = add_offsets(&mut bin, &a.offsets[f * n..(f + 1) * n]);
            targets.push(json!({ "POSITION": acc }));
        }
        primitive["targets"] = targets.into();
        mesh_json["weights"] = vec![0.0; frames].into();
        let input = bin.add_times(a.times_s);
        // Key f: target f at weight 1, the others 0.
        let mut weights = vec![0f32; frames * frames];
        for f in 0..frames {
            weights[f * frames + f] = 1.0;
        }
        let output = bin.add_view(
            bytemuck::cast_slice(&weights),
            frames * frames,
            FLOAT,
            "SCALAR",
            json!({}),
            None,
        );
        animations.push(json!({
            "name": "take",
            "samplers": [{ "input": input, "output": output, "interpolation": "LINEAR" }],
            "channels": [{ "sampler": 0, "target": { "node": 0, "path": "weights" } }],
        }));
    }
    mesh_json["primitives"] = json!([primitive]);
    let mut doc = json!({
        "asset": { "version": "2.0", "generator": concat!("markerskin ", env!("CARGO_PKG_VERSION")) },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": [{ "mesh": 0, "name": mesh.name }],
        "meshes": [mesh_json],
    });
    if !animations.is_empty() {
        doc["animations"] = animations.into();
    }
    write_container(path, &doc, bin)
}

/// One morph target's POSITION offsets as an accessor, with the bounds the spec requires.
fn add_offsets(bin: &mut Bin, d: &[[f32; 3]]) -> usize {
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for p in d {
        for i in 0..3 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    bin.add(
        bytemuck::cast_slice(d),
        d.len(),
        FLOAT,
        "VEC3",
        json!({ "min": lo, "max": hi }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_glb_loads_back() {
        let mesh = Mesh {
            name: "tri".into(),
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            normals: Some(vec![[0.0, 0.0, 1.0]; 3]),
            uvs: Some(vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
            triangles: vec![[0, 1, 2]],
            morph_targets: Vec::new(),
        };
        let path = std::env::temp_dir().join(format!("markerskin-glb-{}.glb", std::process::id()));
        write_glb(&path, &mesh, Some(&[[255, 0, 0], [0, 255, 0], [0, 0, 255]])).unwrap();
        let back = crate::mesh::load_mesh(&path, None).unwrap();
        let (doc, _, _) = gltf::import(&path).unwrap();
        let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
        assert!(prim.get(&gltf::Semantic::Colors(0)).is_some());
        std::fs::remove_file(&path).ok();
        assert_eq!(back.positions, mesh.positions);
        assert_eq!(back.triangles, mesh.triangles);
        assert_eq!(back.uvs, mesh.uvs);
        // Two keyframes: the mesh lifted by 1 then 2 along z.
        let offsets: Vec<[f32; 3]> = (1..=2)
            .flat_map(|f| vec![[0.0, 0.0, f as f32]; 3])
            .collect();
        let anim = MorphAnimation {
            times_s: &[0.0, 0.5],
            offsets: &offsets,
        };
        write_glb_with(&path, &mesh, None, Some(&anim)).unwrap();
        let (doc, buffers, _) = gltf::import(&path).unwrap();
        std::fs::remove_file(&path).ok();
        let a = doc.animations().next().unwrap();
        let ch = a.channels().next().unwrap();
        let reader = ch.reader(|b| Some(&buffers[b.index()]));
        let times: Vec<f32> = reader.read_inputs().unwrap().collect();
        assert_eq!(times, vec![0.0, 0.5]);
        let back = crate::mesh::load_mesh(&path_again(&path, &mesh, &anim), None).unwrap();
        assert_eq!(back.morph_targets.len(), 2);
        assert_eq!(back.morph_targets[1].position_deltas[2], [0.0, 0.0, 2.0]);
    }

    #[test]
    fn a_meshs_own_targets_are_written_with_their_names() {
        let mesh = Mesh {
            name: "rig".into(),
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            triangles: vec![[0, 1, 2]],
            morph_targets: vec![
                crate::mesh::MorphTarget {
                    name: "jawOpen".into(),
                    position_deltas: vec![[0.0, -0.5, 0.0]; 3],
                },
                crate::mesh::MorphTarget {
                    name: "smile".into(),
                    position_deltas: vec![[0.25, 0.0, 0.0], [0.0; 3], [0.0, 0.0, 1.0]],
                },
            ],
            ..Mesh::default()
        };
        let path = std::env::temp_dir().join(format!("markerskin-rig-{}.glb", std::process::id()));
        write_glb(&path, &mesh, None).unwrap();
        let back = crate::mesh::load_mesh(&path, None).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(back.morph_targets, mesh.morph_targets);
        let mut short = mesh.clone();
        short.morph_targets[1].position_deltas.pop();
        assert!(write_glb(&path, &short, None).is_err());
        assert!(!path.exists(), "nothing is left of a refused write");
        // Keyframes that do not cover the mesh are refused, not dropped with its targets.
        let bad = MorphAnimation {
            times_s: &[0.0, 1.0],
            offsets: &[[0.0; 3]; 5],
        };
        assert!(write_glb_with(&path, &mesh, None, Some(&bad)).is_err());
        assert!(!path.exists());
    }

    fn path_again(path: &Path, mesh: &Mesh, anim: &MorphAnimation) -> std::path::PathBuf {
        let p = path.with_extension("again.glb");
        write_glb_with(&p, mesh, None, Some(anim)).unwrap();
        p
    }
}
