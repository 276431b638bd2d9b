//! Mesh input on real files. LeePerrySmith.glb ships in assets/; facecap has no licence to ship,
//! so its checks read ../shared when that is beside the checkout (as in CI) and skip otherwise.

use crate::command::scratch_dir;
use markerskin::mesh::subdivide::{edge_count, subdivide_to, subdivided_vertex_count};
use markerskin::mesh::topology::Topology;
use markerskin::mesh::{load_mesh, Mesh};
use markerskin::Error;
use std::path::PathBuf;

fn asset(name: &str) -> PathBuf {
    markerskin::defaults::asset(&format!("assets/{name}"))
}

fn shared(rel: &str) -> Option<PathBuf> {
    crate::shared::shared_data(&format!("meshes/{rel}"))
}

fn lee() -> Mesh {
    load_mesh(&asset("LeePerrySmith.glb"), None).unwrap()
}

#[test]
fn lee_perry_smith_figures() {
    let m = lee();
    assert_eq!(m.vertex_count(), 9279);
    assert_eq!(m.triangle_count(), 17684);
    assert!(m.normals.is_some() && m.uvs.is_some());
    let t = Topology::new(&m);
    assert_eq!(t.distinct_positions, 8844);
    // Welded, the scan is closed (the neck is capped): V - E + F = 8844 - 26526 + 17684 = 2.
    // Its 858 "boundary" edges on unwelded indices are the two sides of 429 UV-seam edges.
    assert_eq!(t.boundary_edges.len(), 0);
    assert!(t.boundary_loops().is_empty());
    assert_eq!(t.seam_edges, 429);
    assert_eq!(t.boundary_edges.len() + 2 * t.seam_edges, 858);
    assert_eq!(t.non_manifold_edges, 0);
    let (lo, hi) = m.bounds();
    println!("LeePerrySmith: bounds {lo:?}..{hi:?}");
    let size: Vec<f32> = (0..3).map(|k| hi[k] - lo[k]).collect();
    for (s, want) in size.iter().zip([8.55, 7.95, 5.18]) {
        assert!((s - want).abs() < 0.05, "size {size:?}");
    }
    let uvs = m.uvs.as_ref().unwrap();
    assert!(uvs
        .iter()
        .all(|uv| uv.iter().all(|&x| (0.0..=1.0).contains(&x))));
}

/// The loader's vertex order is the POSITION accessor's, read here straight through gltf.
#[test]
fn lee_vertex_order_matches_raw_accessor() {
    let path = asset("LeePerrySmith.glb");
    let m = lee();
    let g = gltf::Gltf::open(&path).unwrap();
    let buffers = gltf::import_buffers(&g.document, None, g.blob.clone()).unwrap();
    // World matrix of the (single) mesh node, composed down the hierarchy.
    fn find(node: gltf::Node, parent: glam::Mat4) -> Option<(gltf::Node, glam::Mat4)> {
        let world = parent * glam::Mat4::from_cols_array_2d(&node.transform().matrix());
        if node.mesh().is_some() {
            return Some((node, world));
        }
        node.children().find_map(|c| find(c, world))
    }
    let scene = g.document.default_scene().unwrap();
    let (node, world) = scene
        .nodes()
        .find_map(|n| find(n, glam::Mat4::IDENTITY))
        .unwrap();
    let prim = node.mesh().unwrap().primitives().next().unwrap();
    let raw: Vec<[f32; 3]> = prim
        .reader(|b| Some(&buffers[b.index()]))
        .read_positions()
        .unwrap()
        .collect();
    assert_eq!(raw.len(), m.vertex_count());
    for (k, (r, p)) in raw.iter().zip(&m.positions).enumerate() {
        let w = world.transform_point3(glam::Vec3::from(*r));
        assert!((w - glam::Vec3::from(*p)).length() < 1e-5, "vertex {k}");
    }
}

#[test]
fn lee_subdivision() {
    let m = lee();
    let e = edge_count(&m);
    let start = std::time::Instant::now();
    let s = subdivide_to(&m, 100_000);
    println!(
        "subdivide_to(lee, 100k): {} vertices in {:?}",
        s.vertex_count(),
        start.elapsed()
    );
    assert!(s.vertex_count() >= 100_000);
    let n = ((s.triangle_count() / m.triangle_count()) as f64).sqrt() as u32;
    assert_eq!(s.triangle_count(), m.triangle_count() * (n * n) as usize);
    assert_eq!(
        s.vertex_count() as u64,
        subdivided_vertex_count(9279, e, 17684, n)
    );
    assert!(
        subdivided_vertex_count(9279, e, 17684, n - 1) < 100_000,
        "smallest n"
    );
    assert_eq!(&s.positions[..9279], &m.positions[..]);
    // Seam edge points must be bit-identical on both sides, or welding would open cracks.
    let t = Topology::new(&s);
    assert_eq!(t.boundary_edges.len(), 0);
    assert_eq!(t.seam_edges, 429 * n as usize);
}

#[test]
fn truncated_and_corrupt_lee_are_errors() {
    let bytes = std::fs::read(asset("LeePerrySmith.glb")).unwrap();
    let dir = scratch_dir("mesh-real");
    let p = dir.join("cut.glb");
    let step = bytes.len() / 97;
    for len in (0..bytes.len()).step_by(step).chain(1..64) {
        std::fs::write(&p, &bytes[..len]).unwrap();
        let e = load_mesh(&p, None).unwrap_err().to_string();
        assert!(e.contains("cut.glb"), "{e}");
    }
    // Flip bytes across the JSON and binary chunks: an error or a mesh, never a panic.
    for k in (0..bytes.len()).step_by(bytes.len() / 53) {
        let mut b = bytes.clone();
        b[k] ^= 0xa5;
        std::fs::write(&p, &b).unwrap();
        let _ = load_mesh(&p, None);
    }
}

#[test]
fn facecap_meshopt_file_is_refused() {
    let Some(path) = shared("facecap/facecap.glb") else {
        return;
    };
    match load_mesh(&path, None) {
        Err(Error::UnsupportedExtension { extension, .. }) => {
            println!("facecap.glb refused: {extension}")
        }
        other => panic!("expected UnsupportedExtension, got {other:?}"),
    }
}

#[test]
fn facecap_decoded_head() {
    let Some(path) = shared("facecap/facecap_decoded.glb") else {
        return;
    };
    let m = load_mesh(&path, None).unwrap();
    assert_eq!(m.name, "head");
    assert_eq!((m.vertex_count(), m.triangle_count()), (2694, 5032));
    assert_eq!(m.morph_targets.len(), 52);
    let names: Vec<&str> = m.morph_targets.iter().map(|t| t.name.as_str()).collect();
    assert!(
        names.contains(&"browInnerUp") && names.contains(&"jawOpen"),
        "{names:?}"
    );
    assert!(m.normals.is_some() && m.uvs.is_some());
    let t = Topology::new(&m);
    let lens: Vec<usize> = t.boundary_loops().iter().map(Vec::len).collect();
    let (lo, hi) = m.bounds();
    let max_delta = m
        .morph_targets
        .iter()
        .flat_map(|t| &t.position_deltas)
        .map(|d| glam::Vec3::from(*d).length())
        .fold(0.0, f32::max);
    println!(
        "facecap head: distinct {}, boundary edges {}, loops {lens:?}, non-manifold {}, bounds {lo:?}..{hi:?}, max |delta| {max_delta}",
        t.distinct_positions,
        t.boundary_edges.len(),
        t.non_manifold_edges
    );
    assert_eq!(
        t.boundary_edges.len() + 2 * t.seam_edges,
        328,
        "unwelded boundary"
    );
    let figures = (
        t.distinct_positions,
        t.boundary_edges.len(),
        t.boundary_loops().len(),
    );
    assert_eq!(figures, (2659, 260, 19));
    assert_eq!(t.boundary_loops()[0].len(), 52);
    let eye = load_mesh(&path, Some("eyeLeft")).or_else(|_| load_mesh(&path, Some("eyeRight")));
    match eye {
        Ok(e) => assert_eq!(e.vertex_count(), 530),
        Err(e) => panic!("{e}"),
    }
    let e = load_mesh(&path, Some("no-such-node"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("'head'"), "{e}");
    println!("{e}");
}

/// The shipped heads face outward; the embedded one with its winding flipped faces inward (what
/// `propose-correspondence` warns about).
#[test]
fn heads_face_outward_and_a_flipped_one_inward() {
    let m = lee();
    assert!(!m.faces_inward());
    let mut flipped = m.clone();
    for t in &mut flipped.triangles {
        t.swap(1, 2);
    }
    assert!(flipped.faces_inward());
    if let Some(p) = shared("facecap/facecap_decoded.glb") {
        assert!(!load_mesh(&p, None).unwrap().faces_inward());
    }
}
