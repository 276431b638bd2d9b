//! BINDING.bin: a versioned binary file. Layout (little-endian):
//! `MSKBIND\0`, u32 version, u32 header length, the header as JSON (options, marker names,
//! mesh, vertex count, report), then vertex_count × k u32 marker slots and as many f32 weights.
//! The arrays are binary because a million-vertex binding is 64 MB as slots alone.

use super::{BindOptions, BindReport, Binding};
use crate::deform::Influences;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

const MAGIC: &[u8; 8] = b"MSKBIND\0";
pub const VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct Header {
    options: BindOptions,
    marker_names: Vec<String>,
    mesh: String,
    vertex_count: usize,
    report: BindReport,
    #[serde(default)]
    mesh_hash: Option<String>,
    /// Absent in files written before it was kept: such a binding is not checked against its
    /// retarget.
    #[serde(default)]
    markers_hash: Option<String>,
}

impl Binding {
    /// Writes the binding as BINDING.bin (replaced atomically).
    pub fn save(&self, path: &Path) -> Result<()> {
        let header = self.header()?;
        crate::io::write_atomic_with(path, |w| self.write_parts(&header, w))
    }

    /// The bytes `save` writes, in memory (what `from_bytes` reads).
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let header = self.header()?;
        let mut bytes = Vec::new();
        self.write_parts(&header, &mut bytes)
            .map_err(|e| Error::invalid("binding", format!("cannot encode: {e}")))?;
        Ok(bytes)
    }

    fn header(&self) -> Result<Vec<u8>> {
        serde_json::to_vec(&Header {
            options: self.options.clone(),
            marker_names: self.marker_names.clone(),
            mesh: self.mesh.clone(),
            vertex_count: self.vertex_count(),
            report: self.report.clone(),
            mesh_hash: self.mesh_hash.clone(),
            markers_hash: self.markers_hash.clone(),
        })
        .map_err(|e| Error::invalid("binding", format!("cannot serialise: {e}")))
    }

    fn write_parts(&self, header: &[u8], w: &mut impl Write) -> std::io::Result<()> {
        w.write_all(MAGIC)?;
        w.write_all(&VERSION.to_le_bytes())?;
        w.write_all(&(header.len() as u32).to_le_bytes())?;
        w.write_all(header)?;
        w.write_all(bytemuck::cast_slice(&self.influences.markers))?;
        w.write_all(bytemuck::cast_slice(&self.influences.weights))
    }

    /// Reads a binding saved by `save`.
    pub fn load(path: &Path) -> Result<Binding> {
        let bytes = crate::io::read(path)?;
        Binding::from_bytes(path, &bytes)
    }

    /// As `load`, from the file's bytes (`path` names it in errors).
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Binding> {
        let bad = |at: usize, msg: String| Error::format(path, format!("byte {at}"), msg);
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(bad(0, "not a markerskin binding (no MSKBIND magic)".into()));
        }
        let word = |at: usize| {
            u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]])
        };
        let version = word(8);
        if version != VERSION {
            return Err(bad(
                8,
                format!("binding version {version}; this markerskin reads version {VERSION}"),
            ));
        }
        let len = word(12) as usize;
        let body = 16usize
            .checked_add(len)
            .filter(|&e| e <= bytes.len())
            .ok_or_else(|| {
                bad(
                    12,
                    format!("header of {len} bytes runs past the file's end"),
                )
            })?;
        let header: Header = serde_json::from_slice(&bytes[16..body])
            .map_err(|e| bad(16, format!("header: {e}")))?;
        let k = header.options.k;
        let slots = header
            .vertex_count
            .checked_mul(k)
            .ok_or_else(|| bad(16, "vertex count × k overflows".into()))?;
        let want = slots.checked_mul(8).and_then(|a| a.checked_add(body));
        if want != Some(bytes.len()) || k == 0 {
            return Err(bad(
                body,
                format!(
                    "{} bytes of slots for {} vertices × {k}; expected {}",
                    bytes.len() - body,
                    header.vertex_count,
                    slots * 8
                ),
            ));
        }
        let data = &bytes[body..];
        let markers: Vec<u32> = data[..slots * 4]
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let weights: Vec<f32> = data[slots * 4..]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let influences = Influences {
            k,
            markers,
            weights,
        };
        influences
            .validate(header.marker_names.len())
            .map_err(|e| bad(body, e.to_string()))?;
        if let Some(i) = influences
            .weights
            .iter()
            .position(|w| !(w.is_finite() && (-1.0 - 1e-6..=1.0 + 1e-6).contains(w)))
        {
            return Err(bad(
                body + slots * 4 + 4 * i,
                format!(
                    "weight {} of vertex {} is not in [-1, 1]",
                    influences.weights[i],
                    i / k
                ),
            ));
        }
        Ok(Binding {
            options: header.options,
            marker_names: header.marker_names,
            mesh: header.mesh,
            influences,
            report: header.report,
            mesh_hash: header.mesh_hash,
            markers_hash: header.markers_hash,
        })
    }
}
