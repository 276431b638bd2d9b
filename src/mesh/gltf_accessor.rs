//! Bounds-checked reading of glTF accessors. Written by hand because the gltf crate's reader
//! debug-asserts (panics) on malformed views; here every offset, stride and count is checked
//! against the buffer and named in the error.

use crate::error::{Error, Result};
use gltf::accessor::{DataType, Dimensions};
use gltf::Accessor;
use std::path::Path;

pub(super) struct Reader<'a> {
    pub(super) file: &'a Path,
    pub(super) buffers: &'a [gltf::buffer::Data],
}

/// Refuses absurd element counts before allocating (a corrupt count must not exhaust memory).
const MAX_ELEMENTS: usize = 1 << 28;

impl Reader<'_> {
    pub(super) fn err(&self, at: impl Into<String>, message: impl Into<String>) -> Error {
        Error::format(self.file, at, message)
    }

    /// Reads an accessor that must have exactly `count` elements (one per vertex).
    pub(super) fn read_n<const N: usize>(
        &self,
        acc: &Accessor,
        at: &str,
        count: usize,
    ) -> Result<Vec<[f32; N]>> {
        let v = self.read::<N>(acc, at)?;
        if v.len() != count {
            return Err(self.err(
                at,
                format!("{} elements, expected {count} (POSITION count)", v.len()),
            ));
        }
        Ok(v)
    }

    /// Reads a float (or normalized integer) accessor of `N` components per element.
    pub(super) fn read<const N: usize>(&self, acc: &Accessor, at: &str) -> Result<Vec<[f32; N]>> {
        if acc.dimensions().multiplicity() != N || acc.dimensions() == Dimensions::Mat2 {
            return Err(self.err(
                at,
                format!(
                    "accessor type {:?}, expected {N} components",
                    acc.dimensions()
                ),
            ));
        }
        let decode: fn(&[u8]) -> f32 = match (acc.data_type(), acc.normalized()) {
            (DataType::F32, _) => |b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            (DataType::U8, true) => |b| b[0] as f32 / 255.0,
            (DataType::I8, true) => |b| (b[0] as i8 as f32 / 127.0).max(-1.0),
            (DataType::U16, true) => |b| u16::from_le_bytes([b[0], b[1]]) as f32 / 65535.0,
            (DataType::I16, true) => {
                |b| (i16::from_le_bytes([b[0], b[1]]) as f32 / 32767.0).max(-1.0)
            }
            (t, _) => return Err(self.err(at, format!("unsupported component type {t:?}"))),
        };
        let flat = self.components(acc, at, decode)?;
        Ok(flat
            .chunks_exact(N)
            .map(|c| std::array::from_fn(|k| c[k]))
            .collect())
    }

    pub(super) fn read_indices(&self, acc: &Accessor, at: &str) -> Result<Vec<u32>> {
        if acc.dimensions() != Dimensions::Scalar {
            return Err(self.err(at, "index accessor must be SCALAR"));
        }
        let decode: fn(&[u8]) -> u32 = match acc.data_type() {
            DataType::U8 => |b| b[0] as u32,
            DataType::U16 => |b| u16::from_le_bytes([b[0], b[1]]) as u32,
            DataType::U32 => |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            t => return Err(self.err(at, format!("index component type {t:?} is not unsigned"))),
        };
        self.components(acc, at, decode)
    }

    fn view_bytes(&self, view: &gltf::buffer::View, at: &str) -> Result<&[u8]> {
        let buf = self
            .buffers
            .get(view.buffer().index())
            .map(|d| d.0.as_slice())
            .unwrap_or(&[]);
        let (start, len) = (view.offset(), view.length());
        start
            .checked_add(len)
            .and_then(|end| buf.get(start..end))
            .ok_or_else(|| {
                let msg = format!(
                    "bufferView {} (offset {start}, length {len}) exceeds buffer {} ({} bytes)",
                    view.index(),
                    view.buffer().index(),
                    buf.len()
                );
                self.err(at, msg)
            })
    }

    /// All components of an accessor, flattened, with sparse substitution applied.
    fn components<T: Copy + Default>(
        &self,
        acc: &Accessor,
        at: &str,
        decode: fn(&[u8]) -> T,
    ) -> Result<Vec<T>> {
        let dims = acc.dimensions().multiplicity();
        let csize = acc.data_type().size();
        let elem = dims * csize;
        let count = acc.count();
        if count > MAX_ELEMENTS {
            return Err(self.err(at, format!("accessor count {count} is implausibly large")));
        }
        let mut out = vec![T::default(); count * dims];
        // Reads `n` elements of `elem` bytes at `offset` with `stride` from `bytes` into `put`.
        let strided = |bytes: &[u8],
                       offset: usize,
                       stride: usize,
                       n: usize,
                       what: &str|
         -> Result<Vec<T>> {
            if n == 0 {
                return Ok(Vec::new());
            }
            let end = stride
                .checked_mul(n - 1)
                .and_then(|s| s.checked_add(offset))
                .and_then(|s| s.checked_add(elem));
            match end {
                Some(end) if end <= bytes.len() => {}
                _ => {
                    let msg = format!("{what}: {n} elements (offset {offset}, stride {stride}) exceed the {}-byte bufferView", bytes.len());
                    return Err(self.err(at, msg));
                }
            }
            let mut v = Vec::with_capacity(n * dims);
            for i in 0..n {
                let e = offset + i * stride;
                v.extend((0..dims).map(|c| decode(&bytes[e + c * csize..e + (c + 1) * csize])));
            }
            Ok(v)
        };
        if let Some(view) = acc.view() {
            let stride = view.stride().unwrap_or(elem);
            if stride < elem {
                return Err(self.err(
                    at,
                    format!("byteStride {stride} is smaller than the element size {elem}"),
                ));
            }
            out = strided(
                self.view_bytes(&view, at)?,
                acc.offset(),
                stride,
                count,
                "accessor",
            )?;
        }
        if let Some(sparse) = acc.sparse() {
            let n = sparse.count();
            if n > count {
                return Err(self.err(
                    at,
                    format!("sparse count {n} exceeds accessor count {count}"),
                ));
            }
            let iv = sparse.indices();
            let ibytes = self.view_bytes(&iv.view(), at)?;
            let isize = iv.index_type().size();
            let idecode: fn(&[u8]) -> usize = match isize {
                1 => |b| b[0] as usize,
                2 => |b| u16::from_le_bytes([b[0], b[1]]) as usize,
                _ => |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize,
            };
            let vv = sparse.values();
            let values = strided(
                self.view_bytes(&vv.view(), at)?,
                vv.offset(),
                elem,
                n,
                "sparse values",
            )?;
            let end = iv.offset().checked_add(n.saturating_mul(isize));
            if end.is_none_or(|e| e > ibytes.len()) {
                return Err(self.err(at, "sparse indices exceed their bufferView"));
            }
            for k in 0..n {
                let s = iv.offset() + k * isize;
                let target = idecode(&ibytes[s..s + isize]);
                if target >= count {
                    return Err(self.err(
                        at,
                        format!("sparse index {target} out of range for {count} elements"),
                    ));
                }
                out[target * dims..(target + 1) * dims]
                    .copy_from_slice(&values[k * dims..(k + 1) * dims]);
            }
        }
        Ok(out)
    }
}
