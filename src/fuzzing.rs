//! Byte-level entry points of the readers that take a path, for the fuzz targets in `fuzz/`
//! and the regression test over their corpus (`tests/pipeline/fuzz_corpus.rs`). Each returns whether
//! the input was accepted; none may panic, and a take, binding or correspondence that reads
//! must come back the same through the writer of its format.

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

/// A BINDING.bin that reads is written again, and writing what that reads gives the same
/// bytes (compared as bytes, so a NaN weight compares as itself).
pub fn binding(bytes: &[u8]) -> bool {
    let path = Path::new("fuzz.bin");
    let Ok(read) = crate::bind::Binding::from_bytes(path, bytes) else {
        return false;
    };
    let written = read
        .to_bytes()
        .expect("a binding that reads can be written");
    let again = crate::bind::Binding::from_bytes(path, &written)
        .expect("the binding writer's output reads");
    assert_eq!(
        written,
        again.to_bytes().unwrap(),
        "binding: changed through the writer"
    );
    true
}

/// A correspondence that reads is written as TOML and read again; writing that gives the
/// same text.
fn correspondence_round_trip(text: &str) -> bool {
    use crate::markerset::Correspondence;
    let path = Path::new("fuzz.toml");
    let Ok(read) = Correspondence::from_toml(text, path) else {
        return false;
    };
    let written = read
        .to_toml()
        .expect("a correspondence that reads can be written");
    let again = Correspondence::from_toml(&written, path)
        .unwrap_or_else(|e| panic!("the correspondence writer's output reads: {e}\n{written}"));
    assert_eq!(
        written,
        again.to_toml().unwrap(),
        "correspondence: changed through the writer"
    );
    true
}

/// Every reader on `bytes`, by the corpus folder's name.
pub fn reader(name: &str, bytes: &[u8]) -> bool {
    let text = String::from_utf8_lossy(bytes);
    let path = Path::new("fuzz");
    match name {
        "c3d" => c3d_round_trip(bytes),
        "trc" => trc_round_trip(&text),
        "csv" => crate::mocap::csv::parse_csv(&text, path).is_ok(),
        "gltf" => gltf(bytes),
        "obj" => obj(&text),
        "markerset" => crate::markerset::MarkerSet::from_toml(&text, path).is_ok(),
        "correspondence" => correspondence_round_trip(&text),
        "experiment" => experiment(&text),
        "binding" => binding(bytes),
        _ => false,
    }
}

/// What reads must come back the same through the writer of its format: the labels, the frame
/// count, the rate and every sample (finite ones within the text's or float's precision,
/// missing ones missing). Panics when not, which is what a fuzzer reports (as spade's fuzzers
/// check `sanity_check()`).
fn assert_round_trip(format: &str, read: &crate::mocap::Take, again: &crate::mocap::Take) {
    assert_eq!(read.labels, again.labels, "{format}: labels changed");
    assert_eq!(
        read.frames(),
        again.frames(),
        "{format}: frame count changed"
    );
    let rate = (read.rate_hz - again.rate_hz).abs() <= 1e-6 * read.rate_hz.abs().max(1.0);
    assert!(
        rate,
        "{format}: rate {} became {}",
        read.rate_hz, again.rate_hz
    );
    for f in 0..read.frames() {
        for (m, (a, b)) in read.frame(f).iter().zip(again.frame(f)).enumerate() {
            let same = a.iter().zip(b).all(|(x, y)| {
                (!x.is_finite() && !y.is_finite())
                    || (x - y).abs() <= 1e-6 * x.abs().max(y.abs()) + 1e-9
            });
            assert!(same, "{format}: frame {f} marker {m}: {a:?} became {b:?}");
        }
    }
}

/// A TRC that reads is written and read again, and must come back the same.
fn trc_round_trip(text: &str) -> bool {
    use crate::mocap::{trc, Units};
    let path = Path::new("fuzz.trc");
    let Ok(take) = trc::parse_trc(text, path) else {
        return false;
    };
    let text = trc::encode_trc(&take, "fuzz.trc", Units::Millimetres);
    let again = trc::parse_trc(&text, path).expect("the TRC writer's output reads");
    assert_round_trip("trc", &take, &again);
    true
}

/// A C3D that reads is written and read again, and must come back the same.
fn c3d_round_trip(bytes: &[u8]) -> bool {
    use crate::mocap::c3d;
    let path = Path::new("fuzz.c3d");
    let Ok(take) = c3d::parse_c3d(bytes, path) else {
        return false;
    };
    // A take the writer cannot represent (no markers, or more than POINT:USED counts) is
    // refused by it, not mangled; any other take it must write.
    let bytes = match crate::mocap::c3d::encode_c3d(&take) {
        Ok(bytes) => bytes,
        Err(e) => {
            let markers = take.markers();
            assert!(markers == 0 || markers > usize::from(u16::MAX), "{e}");
            return true;
        }
    };
    let again = c3d::parse_c3d(&bytes, path).expect("the C3D writer's output reads");
    assert_round_trip("c3d", &take, &again);
    true
}
