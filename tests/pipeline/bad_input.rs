//! Every reader against truncated real files, random bytes, bit flips and absurd counts: an
//! error that names the file, or a take/mesh, never a panic. (The C3D reader has its own, finer
//! suite in tests/c3d_real.rs and src/mocap/c3d.rs.)

use crate::command::scratch_dir;
use markerskin::markerset::{Correspondence, MarkerSet};
use markerskin::mesh::load_mesh;
use markerskin::mocap::read_take;
use std::path::{Path, PathBuf};

struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Scratch {
        let dir = scratch_dir(&format!("bad-{tag}"));
        Scratch(dir)
    }
    fn file(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn xorshift(state: &mut u64) -> u64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    *state
}

/// Feeds `reader` truncations every `step` bytes, 200 random inputs and 200 single-bit flips of
/// `good`; an error must name the file.
fn torture(name: &str, good: &[u8], step: usize, reader: impl Fn(&Path) -> Result<(), String>) {
    let scratch = Scratch::new(name);
    let mut inputs: Vec<Vec<u8>> = (0..good.len())
        .step_by(step)
        .map(|n| good[..n].to_vec())
        .collect();
    let mut s = 0x9E3779B97F4A7C15u64;
    for _ in 0..200 {
        let len = (xorshift(&mut s) % 4096) as usize;
        inputs.push((0..len).map(|_| xorshift(&mut s) as u8).collect());
        let mut flipped = good.to_vec();
        let bit = (xorshift(&mut s) % (8 * good.len() as u64)) as usize;
        flipped[bit / 8] ^= 1 << (bit % 8);
        inputs.push(flipped);
    }
    for input in inputs {
        let path = scratch.file(name, &input);
        if let Err(message) = reader(&path) {
            assert!(
                message.contains(name),
                "error does not name the file: {message}"
            );
        }
    }
}

fn repo(p: &str) -> Vec<u8> {
    std::fs::read(crate::shared::repo(p)).unwrap()
}

#[test]
fn trc_reader() {
    let good = repo("assets/takes/NoseMoCap.trc");
    torture("t.trc", &good[..60_000], 997, |p| {
        read_take(p).map(|_| ()).map_err(|e| e.to_string())
    });
}

#[test]
fn csv_reader() {
    let mut good = String::from("# units: mm\ntime,A_x,A_y,A_z,B_x,B_y,B_z\n");
    for f in 0..200 {
        good += &format!("{},{f},2,3,,5,6\n", f as f64 / 100.0);
    }
    torture("t.csv", good.as_bytes(), 53, |p| {
        read_take(p).map(|_| ()).map_err(|e| e.to_string())
    });
}

#[test]
fn obj_reader() {
    let mut good = String::from(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n",
    );
    good += "f 1/1/1 2/2/1 3/3/1 4/4/1\nf -4 -3 -2\n";
    torture("m.obj", good.as_bytes(), 3, |p| {
        load_mesh(p, None).map(|_| ()).map_err(|e| e.to_string())
    });
}

#[test]
fn gltf_reader() {
    let good = repo("assets/LeePerrySmith.glb");
    torture("h.glb", &good, 9_973, |p| {
        load_mesh(p, None).map(|_| ()).map_err(|e| e.to_string())
    });
    // A truncated binary glTF says where it ends and how long its header says it is.
    let scratch = Scratch::new("glb-cut");
    for n in [0, 8, 100_000] {
        let e = load_mesh(&scratch.file("cut.glb", &good[..n]), None)
            .unwrap_err()
            .to_string();
        assert!(e.contains(&format!("byte {n}")), "{n} bytes: {e}");
        if n > 12 {
            assert!(e.contains(&format!("says {} bytes", good.len())), "{e}");
        }
    }
}

#[test]
fn marker_set_and_correspondence_readers() {
    let set = repo("assets/markersets/animface41.toml");
    torture("s.toml", &set, 41, |p| {
        MarkerSet::load(p).map(|_| ()).map_err(|e| e.to_string())
    });
    let corr = repo("assets/correspondences/LeePerrySmith.toml");
    torture("c.toml", &corr, 17, |p| {
        Correspondence::load(p)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}

#[test]
fn absurd_counts_are_refused_without_allocating() {
    let scratch = Scratch::new("counts");
    // A TRC header promising a billion markers and frames.
    let trc = "PathFileType\t4\t(X/Y/Z)\tx.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n60\t60\t1000000000\t1000000000\tmm\nFrame#\tTime\tA\t\t\n\t\tX1\tY1\tZ1\n1\t0\t1\t2\t3\n";
    let e = read_take(&scratch.file("x.trc", trc.as_bytes()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("x.trc") && e.contains("NumMarkers"), "{e}");
    // An OBJ face pointing four billion vertices away.
    let e = load_mesh(
        &scratch.file("x.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4000000000\n"),
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("x.obj") && e.contains("line 4"), "{e}");
    // A correspondence index past the mesh.
    let c =
        Correspondence::from_toml("[vertices]\nChin = 4294967295\n", Path::new("c.toml")).unwrap();
    assert!(c
        .validate(Path::new("c.toml"), 9279, None)
        .unwrap_err()
        .to_string()
        .contains("out of range"));
}
