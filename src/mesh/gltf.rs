//! glTF 2.0 / GLB loader. Only buffers are loaded (images are never decoded: textures are not
//! needed and are often missing or corrupt). Accessors are read by our own bounds-checked reader
//! so malformed files give errors, never panics.

use super::gltf_accessor::Reader;
use super::gltf_nodes::{
    ancestry, check_transform, display_name, largest, mesh_instances, parents, pick_named,
    scene_roots,
};
use super::{Mesh, MorphTarget};
use crate::error::{Error, Result};
use glam::{Mat3, Mat4, Vec3};
use gltf::mesh::{Mode, Semantic};
use gltf::{Accessor, Document, Node};
use std::path::Path;

/// Loads one mesh instance (a node with a mesh) in world space. By default the instance with
/// the most vertices; `node` picks by node name (the largest instance at or below that node,
/// since exporters often name a transform and leave the mesh node under it unnamed), or else
/// by mesh name.
pub fn load_gltf(path: &Path, node: Option<&str>) -> Result<Mesh> {
    let bytes = crate::io::read(path)?;
    gltf_from_bytes(path, &bytes, node)
}

/// As `load_gltf`, from the file's bytes (`path` names it in errors and locates external
/// buffers).
pub fn gltf_from_bytes(path: &Path, bytes: &[u8], node: Option<&str>) -> Result<Mesh> {
    let chosen = select(path, bytes, node)?;
    let (doc, buffers, parents) = (&chosen.doc, &chosen.buffers, &chosen.parents);
    let reader = Reader {
        file: path,
        buffers,
    };
    let chosen = chosen.node;
    let chain = ancestry(path, parents, chosen)?;
    let nodes: Vec<Node> = doc.nodes().collect();
    for &n in &chain {
        check_transform(path, &nodes[n])?;
    }
    let world = chain.iter().rev().fold(Mat4::IDENTITY, |m, &n| {
        m * Mat4::from_cols_array_2d(&nodes[n].transform().matrix())
    });
    reader.mesh(&nodes[chosen], world, display_name(&nodes, &chain))
}

/// A parsed file with its buffers and the mesh instance `load_gltf` picks.
pub(super) struct Selected {
    pub(super) doc: Document,
    pub(super) buffers: Vec<gltf::buffer::Data>,
    pub(super) parents: Vec<Option<usize>>,
    pub(super) node: usize,
}

/// Parses the file and picks the instance as `load_gltf` documents.
pub(super) fn select(path: &Path, bytes: &[u8], node: Option<&str>) -> Result<Selected> {
    let (doc, blob) = parse(path, bytes)?;
    let buffers = gltf::import_buffers(&doc, path.parent(), blob)
        .map_err(|e| Error::format(path, "buffers", e.to_string()))?;
    let parents = parents(path, &doc)?;
    let instances = mesh_instances(&doc, &scene_roots(&doc, &parents));
    let node = match node {
        Some(name) => pick_named(path, &doc, &parents, &instances, name)?,
        None => largest(&doc, &instances)
            .ok_or_else(|| Error::format(path, "nodes", "no node has a mesh"))?,
    };
    Ok(Selected {
        doc,
        buffers,
        parents,
        node,
    })
}

/// A binary glTF's 12-byte header gives the file's length (bytes 8–11): a file shorter than
/// that, or too short for the header, is truncated, said with the byte where it ends (the
/// gltf crate only says it could not read the object). An empty file is said to be empty.
fn check_glb_length(path: &Path, bytes: &[u8]) -> Result<()> {
    if bytes.is_empty() {
        return Err(Error::format(path, "byte 0", "the file is empty"));
    }
    if !bytes.starts_with(b"glTF") {
        return Ok(());
    }
    if bytes.len() < 12 {
        return Err(Error::format(
            path,
            format!("byte {}", bytes.len()),
            "truncated inside the 12-byte binary glTF header",
        ));
    }
    let length = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
    if bytes.len() < length {
        return Err(Error::format(
            path,
            format!("byte {}", bytes.len()),
            format!(
                "truncated: the header says {length} bytes, the file ends after {}",
                bytes.len()
            ),
        ));
    }
    Ok(())
}

/// The index of the node `load_gltf(path, node)` loads the mesh of (its instance), and the
/// number of morph targets of that mesh's first primitive.
pub fn instance_node(path: &Path, bytes: &[u8], node: Option<&str>) -> Result<(usize, usize)> {
    let chosen = select(path, bytes, node)?;
    let targets = chosen
        .doc
        .nodes()
        .nth(chosen.node)
        .and_then(|n| n.mesh())
        .and_then(|m| m.primitives().next())
        .map_or(0, |p| p.morph_targets().len());
    Ok((chosen.node, targets))
}

/// Parses without validation first so a required extension is reported as such (validation
/// would reject it with a generic message), then validates.
fn parse(path: &Path, bytes: &[u8]) -> Result<(Document, Option<Vec<u8>>)> {
    check_glb_length(path, bytes)?;
    // The gltf crate validates, but it is third-party parsing of untrusted bytes: a panic in
    // it must still come back as an error naming the file.
    let parsed = std::panic::catch_unwind(|| gltf::Gltf::from_slice_without_validation(bytes))
        .map_err(|_| Error::format(path, "file", "glTF parser failed on malformed data"))?;
    let gltf = parsed.map_err(|e| Error::format(path, "file", e.to_string()))?;
    if let Some(ext) = gltf.document.extensions_required().next() {
        return Err(Error::UnsupportedExtension {
            file: path.to_path_buf(),
            extension: ext.to_string(),
        });
    }
    let json = gltf.document.into_json();
    check_accessor_references(path, &json)?;
    let doc = std::panic::catch_unwind(|| Document::from_json(json))
        .map_err(|_| {
            Error::format(
                path,
                "validation",
                "glTF validator failed on malformed data",
            )
        })?
        .map_err(|e| Error::format(path, "validation", e.to_string()))?;
    Ok((doc, gltf.blob))
}

/// gltf-json's validation indexes a primitive's POSITION accessor before checking that it
/// exists (found by fuzzing: an out-of-range index panicked), so primitive accessor
/// references are checked here first.
fn check_accessor_references(path: &Path, root: &gltf::json::Root) -> Result<()> {
    let n = root.accessors.len();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let targets = prim
                .targets
                .iter()
                .flatten()
                .flat_map(|t| [&t.positions, &t.normals, &t.tangents])
                .flatten();
            let indices = prim
                .attributes
                .values()
                .chain(prim.indices.iter())
                .chain(targets);
            if let Some(i) = indices.map(|i| i.value()).find(|&i| i >= n) {
                return Err(Error::format(
                    path,
                    format!("meshes[{m}].primitives[{p}]"),
                    format!("accessor {i} does not exist ({n} accessors)"),
                ));
            }
        }
    }
    Ok(())
}

/// Morph target names from `mesh.extras.targetNames` (the de-facto convention).
fn target_names(extras: &gltf::json::Extras) -> Vec<String> {
    let Some(raw) = extras else { return Vec::new() };
    let Ok(value) = serde_json::from_str::<serde_json::Value>(raw.get()) else {
        return Vec::new();
    };
    match value.get("targetNames").and_then(|v| v.as_array()) {
        Some(names) => names
            .iter()
            .map(|v| v.as_str().unwrap_or("").to_string())
            .collect(),
        None => Vec::new(),
    }
}

impl Reader<'_> {
    fn mesh(&self, node: &Node, world: Mat4, name: String) -> Result<Mesh> {
        let gmesh = node.mesh().expect("instance has a mesh");
        let linear = Mat3::from_mat4(world);
        let normal_matrix = if linear.determinant().abs() > 1e-30 {
            linear.inverse().transpose()
        } else {
            linear
        };
        // A mirroring transform flips the facing of every triangle; swap winding to keep it.
        let flip = linear.determinant() < 0.0;

        let mut out = Mesh {
            name,
            ..Mesh::default()
        };
        let (mut normals, mut uvs) = (Some(Vec::new()), Some(Vec::new()));
        let mut targets: Vec<Vec<[f32; 3]>> = Vec::new();
        for prim in gmesh.primitives() {
            if prim.mode() != Mode::Triangles {
                continue; // points, lines and strips/fans are not face surface here
            }
            let at = format!("meshes[{}].primitives[{}]", gmesh.index(), prim.index());
            let pos_acc = prim
                .get(&Semantic::Positions)
                .ok_or_else(|| self.err(&at, "primitive has no POSITION attribute"))?;
            let positions: Vec<[f32; 3]> = self.read(&pos_acc, &format!("{at}.POSITION"))?;
            // A NaN or infinite vertex would poison every frame it moves in.
            if let Some(i) = positions
                .iter()
                .position(|p| !p.iter().all(|v| v.is_finite()))
            {
                return Err(self.err(
                    format!("{at}.POSITION (accessor {}) element {i}", pos_acc.index()),
                    format!("vertex {i} is not finite: {:?}", positions[i]),
                ));
            }
            let count = positions.len();
            let base = out.positions.len();
            if base + count > u32::MAX as usize {
                return Err(self.err(&at, "too many vertices"));
            }
            out.positions.extend(
                positions
                    .iter()
                    .map(|&p| world.transform_point3(Vec3::from(p)).to_array()),
            );

            let attr = |sem: Semantic, what: &str| -> Option<(Accessor, String)> {
                prim.get(&sem).map(|a| (a, format!("{at}.{what}")))
            };
            match (&mut normals, attr(Semantic::Normals, "NORMAL")) {
                (Some(all), Some((acc, at_n))) => {
                    let n: Vec<[f32; 3]> = self.read_n(&acc, &at_n, count)?;
                    all.extend(n.iter().map(|&v| {
                        let t = normal_matrix * Vec3::from(v);
                        t.normalize_or(t).to_array()
                    }));
                }
                (_, None) => normals = None,
                (None, Some(_)) => {}
            }
            match (&mut uvs, attr(Semantic::TexCoords(0), "TEXCOORD_0")) {
                (Some(all), Some((acc, at_t))) => all.extend(self.read_n::<2>(&acc, &at_t, count)?),
                (_, None) => uvs = None,
                (None, Some(_)) => {}
            }

            for (t, target) in prim.morph_targets().enumerate() {
                if targets.len() <= t {
                    targets.push(vec![[0.0; 3]; base]);
                }
                match target.positions() {
                    Some(acc) => {
                        let d: Vec<[f32; 3]> =
                            self.read_n(&acc, &format!("{at}.targets[{t}].POSITION"), count)?;
                        targets[t].extend(d.iter().map(|&v| (linear * Vec3::from(v)).to_array()));
                    }
                    None => targets[t].resize(base + count, [0.0; 3]),
                }
            }
            for target in &mut targets {
                target.resize(base + count, [0.0; 3]); // targets this primitive lacks
            }

            let indices: Vec<u32> = match prim.indices() {
                Some(acc) => self.read_indices(&acc, &format!("{at}.indices"))?,
                None => (0..count as u32).collect(),
            };
            if !indices.len().is_multiple_of(3) {
                return Err(self.err(
                    &at,
                    format!("{} indices is not a multiple of 3", indices.len()),
                ));
            }
            if let Some(&bad) = indices.iter().find(|&&i| i as usize >= count) {
                return Err(self.err(
                    &at,
                    format!("index {bad} out of range for {count} vertices"),
                ));
            }
            let b = base as u32;
            out.triangles.extend(indices.chunks_exact(3).map(|t| {
                if flip {
                    [t[0] + b, t[2] + b, t[1] + b]
                } else {
                    [t[0] + b, t[1] + b, t[2] + b]
                }
            }));
        }
        if out.triangles.is_empty() {
            return Err(self.err(
                format!("meshes[{}]", gmesh.index()),
                "mesh has no triangles",
            ));
        }
        out.normals = normals;
        out.uvs = uvs;
        let names = target_names(gmesh.extras());
        out.morph_targets = targets
            .into_iter()
            .enumerate()
            .map(|(i, position_deltas)| MorphTarget {
                name: names
                    .get(i)
                    .filter(|s| !s.is_empty())
                    .cloned()
                    .unwrap_or_else(|| format!("target{i}")),
                position_deltas,
            })
            .collect();
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A GLB holding `json` (with "{BIN_LEN}" replaced) and `bin`.
    pub(crate) fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
        let mut j = json
            .replace("{BIN_LEN}", &bin.len().to_string())
            .into_bytes();
        while !j.len().is_multiple_of(4) {
            j.push(b' ');
        }
        let mut b = bin.to_vec();
        while !b.len().is_multiple_of(4) {
            b.push(0);
        }
        let total = 12 + 8 + j.len() + if b.is_empty() { 0 } else { 8 + b.len() };
        let mut out = Vec::new();
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(j.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&j);
        if !b.is_empty() {
            out.extend_from_slice(&(b.len() as u32).to_le_bytes());
            out.extend_from_slice(b"BIN\0");
            out.extend_from_slice(&b);
        }
        out
    }

    /// One triangle (plus `extra` JSON at top level), u16 indices `idx`, node `xform`.
    fn triangle_glb(idx: [u16; 3], xform: &str, extra: &str) -> Vec<u8> {
        let mut bin = Vec::new();
        for p in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
            p.iter()
                .for_each(|x| bin.extend_from_slice(&x.to_le_bytes()));
        }
        idx.iter()
            .for_each(|i| bin.extend_from_slice(&i.to_le_bytes()));
        let json = format!(
            r#"{{"asset":{{"version":"2.0"}}{extra},"scene":0,"scenes":[{{"nodes":[0]}}],
            "nodes":[{{"name":"tri","mesh":0{xform}}}],
            "meshes":[{{"name":"m","primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
            "buffers":[{{"byteLength":{{BIN_LEN}}}}],
            "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":6}}],
            "accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
                         {{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}}]}}"#
        );
        glb(&json, &bin)
    }

    fn write_temp(name: &str, bytes: &[u8]) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("markerskin-gltf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    #[test]
    fn a_vertex_that_is_not_finite_is_an_error_naming_the_accessor_element() {
        let mut bytes = triangle_glb([0, 1, 2], "", "");
        let bin = bytes.windows(4).position(|w| w == b"BIN\0").unwrap() + 4;
        bytes[bin + 12..bin + 16].copy_from_slice(&f32::NAN.to_le_bytes()); // vertex 1, x
        let p = write_temp("nan.glb", &bytes);
        let e = load_gltf(&p, None).unwrap_err().to_string();
        assert!(
            e.contains("nan.glb") && e.contains("POSITION (accessor 0) element 1"),
            "{e}"
        );
    }

    #[test]
    fn synthetic_triangle_with_transform() {
        let p = write_temp(
            "tri.glb",
            &triangle_glb([0, 1, 2], r#","translation":[1,2,3],"scale":[2,2,2]"#, ""),
        );
        let m = load_gltf(&p, None).unwrap();
        assert_eq!(m.name, "tri");
        assert_eq!(
            m.positions,
            vec![[1.0, 2.0, 3.0], [3.0, 2.0, 3.0], [1.0, 4.0, 3.0]]
        );
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
        assert!(m.normals.is_none() && m.uvs.is_none());
        let e = load_gltf(&p, Some("nope")).unwrap_err().to_string();
        assert!(e.contains("'tri'"), "{e}");
    }

    #[test]
    fn transforms_that_are_not_ones_are_refused_by_field() {
        for (xform, field) in [
            (r#","rotation":[0,0,0,0]"#, "rotation"),
            (r#","scale":[1,0,1]"#, "scale"),
            (
                r#","matrix":[1,0,0,0, 0,0,0,0, 0,0,1,0, 0,0,0,1]"#,
                "matrix",
            ),
        ] {
            let p = write_temp("bad_xform.glb", &triangle_glb([0, 1, 2], xform, ""));
            let e = load_gltf(&p, None).unwrap_err().to_string();
            assert!(e.contains(&format!("nodes[0].{field}")), "{xform}: {e}");
        }
        let turned = r#","rotation":[0,0,0.7071068,0.7071068]"#;
        let p = write_temp("turned.glb", &triangle_glb([0, 1, 2], turned, ""));
        assert!(load_gltf(&p, None).is_ok());
    }

    #[test]
    fn required_extension_refused() {
        let extra = r#","extensionsUsed":["EXT_meshopt_compression"],"extensionsRequired":["EXT_meshopt_compression"]"#;
        let p = write_temp("req.glb", &triangle_glb([0, 1, 2], "", extra));
        match load_gltf(&p, None) {
            Err(Error::UnsupportedExtension { extension, .. }) => {
                assert_eq!(extension, "EXT_meshopt_compression")
            }
            other => panic!("expected UnsupportedExtension, got {other:?}"),
        }
    }

    #[test]
    fn index_out_of_range_names_primitive() {
        let p = write_temp("bad_index.glb", &triangle_glb([0, 1, 7], "", ""));
        let e = load_gltf(&p, None).unwrap_err().to_string();
        assert!(
            e.contains("meshes[0].primitives[0]") && e.contains("index 7"),
            "{e}"
        );
    }

    #[test]
    fn truncated_and_random_bytes_are_errors() {
        let good = triangle_glb([0, 1, 2], "", "");
        for len in 0..good.len() {
            let p = write_temp("trunc.glb", &good[..len]);
            assert!(load_gltf(&p, None).is_err(), "length {len}");
        }
        let mut x = 0x9e3779b9u32;
        for round in 0..64 {
            let bytes: Vec<u8> = (0..200 + round * 7)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    x as u8
                })
                .collect();
            let p = write_temp("random.glb", &bytes);
            assert!(load_gltf(&p, None).is_err());
        }
    }
}
