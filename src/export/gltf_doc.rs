//! The glTF 2.0 binary container, written by hand from the spec (a JSON chunk and a BIN chunk):
//! the gltf crate reads and validates but does not write, and this is all the layout there is.

use crate::error::Result;
use serde_json::{json, Value};
use std::io::Write;
use std::path::Path;

pub(crate) const FLOAT: u32 = 5126;
pub(crate) const UNSIGNED_BYTE: u32 = 5121;
pub(crate) const UNSIGNED_INT: u32 = 5125;

/// Buffer views and accessors appended to one binary buffer.
#[derive(Default)]
pub(crate) struct Bin {
    pub data: Vec<u8>,
    pub views: Vec<Value>,
    pub accessors: Vec<Value>,
}

impl Bin {
    /// Adds `bytes` as a view and an accessor; returns the accessor index.
    pub fn add(
        &mut self,
        bytes: &[u8],
        count: usize,
        component: u32,
        kind: &str,
        extra: Value,
    ) -> usize {
        let target = if kind == "SCALAR" { 34963 } else { 34962 };
        self.add_view(bytes, count, component, kind, extra, Some(target))
    }

    /// A triangle list's indices; returns the accessor index.
    pub fn add_indices(&mut self, triangles: &[[u32; 3]]) -> usize {
        self.add(
            bytemuck::cast_slice(triangles),
            triangles.len() * 3,
            UNSIGNED_INT,
            "SCALAR",
            json!({}),
        )
    }

    /// An animation's keyframe times (seconds): the sampler input, with its bounds.
    pub fn add_times(&mut self, times_s: &[f32]) -> usize {
        let (t0, t1) = (
            times_s.first().copied().unwrap_or(0.0),
            times_s.last().copied().unwrap_or(0.0),
        );
        self.add_view(
            bytemuck::cast_slice(times_s),
            times_s.len(),
            FLOAT,
            "SCALAR",
            json!({ "min": [t0], "max": [t1] }),
            None,
        )
    }

    /// As `add`, with the view's target given (`None` for animation data).
    pub fn add_view(
        &mut self,
        bytes: &[u8],
        count: usize,
        component: u32,
        kind: &str,
        extra: Value,
        target: Option<u32>,
    ) -> usize {
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
        let mut view = json!({
            "buffer": 0, "byteOffset": self.data.len(), "byteLength": bytes.len()
        });
        if let (Some(t), Value::Object(v)) = (target, &mut view) {
            v.insert("target".into(), t.into());
        }
        self.views.push(view);
        self.data.extend_from_slice(bytes);
        let mut accessor = json!({
            "bufferView": self.views.len() - 1, "componentType": component, "count": count, "type": kind
        });
        if let (Value::Object(a), Value::Object(e)) = (&mut accessor, extra) {
            a.extend(e);
        }
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }
}

/// POSITION (with its bounds), NORMAL and TEXCOORD_0 of `mesh`, as far as it has them.
pub(crate) fn mesh_attributes(
    bin: &mut Bin,
    mesh: &crate::mesh::Mesh,
) -> serde_json::Map<String, Value> {
    let n = mesh.vertex_count();
    let (lo, hi) = mesh.bounds();
    let mut attributes = serde_json::Map::new();
    let pos = bin.add(
        bytemuck::cast_slice(&mesh.positions),
        n,
        FLOAT,
        "VEC3",
        json!({ "min": lo, "max": hi }),
    );
    attributes.insert("POSITION".into(), pos.into());
    if let Some(normals) = mesh.normals.as_ref().filter(|v| v.len() == n) {
        let a = bin.add(bytemuck::cast_slice(normals), n, FLOAT, "VEC3", json!({}));
        attributes.insert("NORMAL".into(), a.into());
    }
    if let Some(uvs) = mesh.uvs.as_ref().filter(|v| v.len() == n) {
        let a = bin.add(bytemuck::cast_slice(uvs), n, FLOAT, "VEC2", json!({}));
        attributes.insert("TEXCOORD_0".into(), a.into());
    }
    attributes
}

/// Writes `doc` (buffers, views and accessors are filled in from `bin`) and `bin` as a GLB,
/// atomically.
pub(crate) fn write_container(path: &Path, doc: &Value, mut bin: Bin) -> Result<()> {
    while !bin.data.len().is_multiple_of(4) {
        bin.data.push(0);
    }
    let mut doc = doc.clone();
    doc["buffers"] = json!([{ "byteLength": bin.data.len() }]);
    doc["bufferViews"] = std::mem::take(&mut bin.views).into();
    doc["accessors"] = std::mem::take(&mut bin.accessors).into();
    write_glb(path, &doc, &bin.data)
}

/// The GLB container of `doc` and its (4-byte padded) BIN chunk `data`, written atomically.
pub(crate) fn write_glb(path: &Path, doc: &Value, data: &[u8]) -> Result<()> {
    let mut text = serde_json::to_vec(doc).unwrap_or_default();
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let total = 12 + 8 + text.len() + 8 + data.len();
    crate::io::write_atomic_with(path, |w| {
        w.write_all(b"glTF")?;
        w.write_all(&2u32.to_le_bytes())?;
        w.write_all(&(total as u32).to_le_bytes())?;
        w.write_all(&(text.len() as u32).to_le_bytes())?;
        w.write_all(b"JSON")?;
        w.write_all(&text)?;
        w.write_all(&(data.len() as u32).to_le_bytes())?;
        w.write_all(b"BIN\0")?;
        w.write_all(data)
    })
}
