//! Byte-level entry points of the readers that take a path, for the fuzz targets in `fuzz/`
//! and the regression test over their corpus (`tests/pipeline/fuzz_corpus.rs`). Each returns whether
//! the input was accepted; what matters is that none panics.

use std::path::Path;

/// A glTF or GLB (external buffers are not reachable: the fuzz input is one file).
pub fn gltf(bytes: &[u8]) -> bool {
    crate::mesh::gltf::gltf_from_bytes(Path::new("/nonexistent/fuzz.glb"), bytes, None).is_ok()
}

pub fn obj(text: &str) -> bool {
    crate::mesh::obj::parse_obj(Path::new("fuzz.obj"), text).is_ok()
}

pub fn experiment(text: &str) -> bool {
    crate::experiment::Experiment::from_toml(text, Path::new("/nonexistent/fuzz.toml")).is_ok()
}

pub fn binding(bytes: &[u8]) -> bool {
    crate::bind::Binding::from_bytes(Path::new("fuzz.bin"), bytes).is_ok()
}

/// Every reader on `bytes`, by the corpus folder's name.
pub fn reader(name: &str, bytes: &[u8]) -> bool {
    let text = String::from_utf8_lossy(bytes);
    let path = Path::new("fuzz");
    match name {
        "c3d" => crate::mocap::c3d::parse_c3d(bytes, path).is_ok(),
        "trc" => crate::mocap::trc::parse_trc(&text, path).is_ok(),
        "csv" => crate::mocap::csv::parse_csv(&text, path).is_ok(),
        "gltf" => gltf(bytes),
        "obj" => obj(&text),
        "markerset" => crate::markerset::MarkerSet::from_toml(&text, path).is_ok(),
        "correspondence" => crate::markerset::Correspondence::from_toml(&text, path).is_ok(),
        "experiment" => experiment(&text),
        "binding" => binding(bytes),
        _ => false,
    }
}
