//! A rig's own binary glTF with solved weight curves added as a morph-weight animation: every
//! node, mesh, material, texture, target and animation of the input is kept as it is; the BIN
//! chunk grows by the keys' times and weights, and the new animation comes first (the one
//! viewers play by default).

use super::gltf_doc::{Bin, FLOAT};
use crate::error::{Error, Result};
use crate::rig::Curves;
use serde_json::{json, Value};
use std::path::Path;

/// Writes `input` (a .glb) with `curves` as animation `name` on the morph weights of the node
/// `load_gltf(input, node)` loads, to `output`.
pub fn write_with_weight_animation(
    input: &Path,
    node: Option<&str>,
    curves: &Curves,
    name: &str,
    output: &Path,
) -> Result<()> {
    let bytes = crate::io::read(input)?;
    let glb = gltf::binary::Glb::from_slice(&bytes).map_err(|e| {
        Error::format(
            input,
            "file",
            format!("not a binary glTF (.glb), which the weights are written into: {e}"),
        )
    })?;
    let (node_index, targets) = crate::mesh::gltf::instance_node(input, &bytes, node)?;
    if targets != curves.shapes.len() {
        return Err(Error::format(
            input,
            format!("nodes[{node_index}].mesh"),
            format!(
                "the mesh has {targets} morph targets, the curves {}",
                curves.shapes.len()
            ),
        ));
    }
    let mut doc: Value = serde_json::from_slice(&glb.json)
        .map_err(|e| Error::format(input, "JSON chunk", e.to_string()))?;
    let buffers = doc["buffers"].as_array().map_or(0, Vec::len);
    if buffers > 0 && doc["buffers"][0].get("uri").is_some() {
        return Err(Error::format(
            input,
            "buffers[0].uri",
            "the first buffer is an outside file, not the GLB's own chunk",
        ));
    }
    let mut bin = Bin {
        data: glb.bin.map(|b| b.into_owned()).unwrap_or_default(),
        ..Bin::default()
    };
    let times: Vec<f32> = (0..curves.frames())
        .map(|f| (f as f64 / curves.rate_hz) as f32)
        .collect();
    let input_accessor = bin.add_times(&times);
    let output_accessor = bin.add_view(
        bytemuck::cast_slice(&curves.weights),
        curves.weights.len(),
        FLOAT,
        "SCALAR",
        json!({}),
        None,
    );
    // Bin numbers its views and accessors from 0: shift them past the file's own.
    let views = doc["bufferViews"].as_array().map_or(0, Vec::len);
    let accessors = doc["accessors"].as_array().map_or(0, Vec::len);
    for accessor in &mut bin.accessors {
        let view = accessor["bufferView"].as_u64().unwrap_or(0) as usize + views;
        accessor["bufferView"] = view.into();
    }
    push_all(&mut doc, "bufferViews", std::mem::take(&mut bin.views));
    push_all(&mut doc, "accessors", std::mem::take(&mut bin.accessors));
    while !bin.data.len().is_multiple_of(4) {
        bin.data.push(0);
    }
    if buffers == 0 {
        doc["buffers"] = json!([{}]);
    }
    doc["buffers"][0]["byteLength"] = bin.data.len().into();
    let animation = json!({
        "name": name,
        "samplers": [{
            "input": accessors + input_accessor,
            "output": accessors + output_accessor,
            "interpolation": "LINEAR"
        }],
        "channels": [{ "sampler": 0, "target": { "node": node_index, "path": "weights" } }]
    });
    match doc["animations"].as_array_mut() {
        Some(list) => list.insert(0, animation),
        None => doc["animations"] = json!([animation]),
    }
    super::gltf_doc::write_glb(output, &doc, &bin.data)
}

fn push_all(doc: &mut Value, key: &str, items: Vec<Value>) {
    match doc[key].as_array_mut() {
        Some(list) => list.extend(items),
        None => doc[key] = items.into(),
    }
}
