//! Binding on the real LeePerrySmith head (thesis §8.4): Sibson weights are a partition of unity
//! with linear precision, a marker owns its vertex, nothing pulls across the mouth or the eyes,
//! Σw ≤ 1 everywhere, and the binding file round-trips and rejects damage.

use crate::command::scratch_dir;
use glam::{DVec3, Vec3};
use markerskin::bind::{bind, BindOptions, Binding, Method};
use markerskin::markerset::MarkerSet;
use markerskin::mesh::{topology::Topology, Mesh};
use markerskin::retarget::Retarget;

fn setup() -> (Mesh, Topology, Retarget, MarkerSet) {
    let scene = markerskin::defaults::default_scene("CheeksMoCap.trc", None).unwrap();
    let topo = Topology::new(&scene.mesh);
    (scene.mesh, topo, scene.retarget, scene.set)
}

fn with(method: Method, restrict: bool, k: usize) -> BindOptions {
    BindOptions {
        method,
        restrict,
        k,
        ..BindOptions::default()
    }
}

fn marker(r: &Retarget, name: &str) -> (u32, DVec3, u32) {
    let i = r.markers.iter().position(|m| m.name == name).unwrap();
    let m = &r.markers[i];
    (i as u32, DVec3::from(m.position), m.vertex.unwrap())
}

#[test]
fn sibson_weights_are_a_partition_of_unity_with_linear_precision() {
    let (mesh, topo, r, set) = setup();
    let b = bind(
        &mesh,
        &topo,
        &r,
        &set,
        &with(Method::NaturalNeighbour, false, 16),
    )
    .unwrap();
    let frame = &r.mesh_frame;
    let project = |p: DVec3| {
        let (polar, azimuth) = frame.spherical(p);
        [azimuth, polar]
    };
    let m2d: Vec<[f64; 2]> = r
        .markers
        .iter()
        .map(|m| project(DVec3::from(m.position)))
        .collect();
    let k = b.influences.k;
    let (mut full, mut worst) = (0, 0.0f64);
    for v in 0..b.vertex_count() {
        let sum = b.weight_sum(v) as f64;
        assert!(sum <= 1.0 + 1e-6, "vertex {v}: Σw = {sum}");
        // Inside the markers' hull the ring takes nothing: Σ = 1 and Σ w m = p exactly.
        if (sum - 1.0).abs() < 1e-6 {
            full += 1;
            let p = project(Vec3::from(mesh.positions[v]).as_dvec3());
            let mut q = [0.0, 0.0];
            for s in 0..k {
                let (m, w) = (
                    b.influences.markers[v * k + s] as usize,
                    b.influences.weights[v * k + s] as f64,
                );
                q[0] += w * m2d[m][0];
                q[1] += w * m2d[m][1];
            }
            worst = worst.max((q[0] - p[0]).abs().max((q[1] - p[1]).abs()));
        }
    }
    eprintln!("{full} vertices with Σw = 1; worst linear-precision error {worst:.2e} rad");
    assert!(full > 2000, "{full}");
    assert!(worst < 1e-5, "{worst}");
}

#[test]
fn every_marker_owns_its_vertex_and_sums_stay_at_most_one() {
    let (mesh, topo, r, set) = setup();
    for method in Method::ALL {
        let b = bind(&mesh, &topo, &r, &set, &with(method, true, 8)).unwrap();
        assert!((0..b.vertex_count()).all(|v| b.weight_sum(v) <= 1.0 + 1e-6));
        if method == Method::NaturalNeighbour {
            for (i, m) in r.markers.iter().enumerate() {
                let w = b.weight_map(i as u32)[m.vertex.unwrap() as usize];
                assert!((w - 1.0).abs() < 1e-6, "{}: {w} at its own vertex", m.name);
            }
        } else {
            // The Gaussians peak at the marker (raw weight 1): at its own vertex it is the
            // largest influence, though normalisation shares the vertex with its neighbours.
            let k = b.influences.k;
            for (i, m) in r.markers.iter().enumerate() {
                let v = m.vertex.unwrap() as usize;
                let top = (0..k)
                    .max_by(|&x, &y| {
                        b.influences.weights[v * k + x].total_cmp(&b.influences.weights[v * k + y])
                    })
                    .unwrap();
                assert_eq!(
                    b.influences.markers[v * k + top],
                    i as u32,
                    "{method:?} {}",
                    m.name
                );
            }
        }
    }
}

/// Vertices that anatomy puts on one side of a hole, chosen from the mesh geometry alone: in
/// the middle 80 % of the hole's width, on the far side from `across` of the line through its
/// corners (along the face's up axis) by more than `margin` and less than `reach`, and on the
/// skin seen from the front (not the inside of the lips or the folds of a closed eye).
fn beyond_line(
    mesh: &Mesh,
    frame: &markerskin::face_frame::FaceFrame,
    corners: (DVec3, DVec3),
    across: DVec3,
    margin: f64,
    reach: f64,
) -> Vec<usize> {
    let (a, b) = corners;
    let mid = (a + b) * 0.5;
    let width = (b - a).length();
    let axis = (b - a).normalize();
    let view = markerskin::picture::View {
        forward: frame.forward.as_vec3(),
        up: frame.up.as_vec3(),
    };
    let picture = markerskin::picture::MeshPicture::render(mesh, view, 1600, 1600);
    let (lo, hi) = mesh.bounds();
    let tolerance = 0.002 * (Vec3::from(hi) - Vec3::from(lo)).length();
    let mut normal = (frame.up - axis * frame.up.dot(axis)).normalize();
    if (across - mid).dot(normal) < 0.0 {
        normal = -normal;
    }
    (0..mesh.vertex_count())
        .filter(|&v| {
            let p = Vec3::from(mesh.positions[v]).as_dvec3();
            let t = (p - a).dot(axis);
            let off = (p - mid).dot(normal);
            t > 0.1 * width
                && t < 0.9 * width
                && off < -margin
                && off > -reach
                && picture.visible(p.as_vec3(), tolerance)
        })
        .collect()
}

#[test]
fn nothing_pulls_across_the_mouth_or_the_eyes() {
    let (mesh, topo, r, set) = setup();
    let groups = |names: &[String]| -> Vec<u32> { names.iter().map(|n| marker(&r, n).0).collect() };
    let s = &set.surface;
    let pos = |n: &str| marker(&r, n).1;
    // (corners, a marker of the far side, markers that must not reach the near side)
    let cases = [
        (
            "lower lip",
            (pos("Mouth_Rend"), pos("Mouth_Lend")),
            pos("Mouth_Up"),
            groups(&s.upper_lip),
        ),
        (
            "upper lip",
            (pos("Mouth_Rend"), pos("Mouth_Lend")),
            pos("Mouth_Down"),
            groups(&s.lower_lip),
        ),
        (
            "under left eye",
            (pos("Leye_Inside"), pos("Leye_Outside")),
            pos("Leye_Up"),
            groups(&s.left_upper_eyelid),
        ),
        (
            "left upper lid",
            (pos("Leye_Inside"), pos("Leye_Outside")),
            pos("Leye_Down"),
            groups(&s.left_lower_eyelid),
        ),
        (
            "under right eye",
            (pos("Reye_Inside"), pos("Reye_Outside")),
            pos("Reye_Up"),
            groups(&s.right_upper_eyelid),
        ),
        (
            "right upper lid",
            (pos("Reye_Inside"), pos("Reye_Outside")),
            pos("Reye_Down"),
            groups(&s.right_lower_eyelid),
        ),
    ];
    for method in Method::ALL {
        let on = bind(&mesh, &topo, &r, &set, &with(method, true, 8)).unwrap();
        let off = bind(&mesh, &topo, &r, &set, &with(method, false, 8)).unwrap();
        eprintln!(
            "{method:?}: the restriction changed {} vertices, the eyelid ellipse {}",
            on.report.restricted_vertices, on.report.reweighted_vertices
        );
        let mut leaks_without = 0;
        let (mut forbidden_on, mut forbidden_off) = (0.0f64, 0.0f64);
        for (what, corners, far, forbidden) in &cases {
            let gap = (corners.0 - corners.1).length();
            let near = beyond_line(&mesh, &r.mesh_frame, *corners, *far, 0.08 * gap, 0.6 * gap);
            assert!(near.len() > 20, "{what}: only {} vertices", near.len());
            let (mut mean_on, mut mean_off) = (0.0f64, 0.0f64);
            for &m in forbidden {
                let w_on = on.weight_map(m);
                let w_off = off.weight_map(m);
                for &v in &near {
                    mean_on += f64::from(w_on[v]) / near.len() as f64;
                    mean_off += f64::from(w_off[v]) / near.len() as f64;
                    leaks_without += usize::from(w_off[v] > 0.0);
                    if method == Method::Biharmonic {
                        continue;
                    }
                    assert_eq!(
                        w_on[v], 0.0,
                        "{method:?} {what}: vertex {v} takes {} from {}",
                        w_on[v], r.markers[m as usize].name
                    );
                }
            }
            // The biharmonic field follows the surface as the slit leaves it: at the right
            // eye's inner corner a fold behind the lid line joins the lower lid, and 10 of the
            // 54 upper-lid vertices there take about 0.2 from Reye_Down. Elsewhere nothing.
            if method == Method::Biharmonic {
                eprintln!(
                    "{what}: mean forbidden weight {mean_on:.4} (unrestricted {mean_off:.4})"
                );
                assert!(mean_on <= 0.05, "{what}: mean forbidden weight {mean_on}");
                forbidden_on += mean_on;
                forbidden_off += mean_off;
            }
        }
        if method == Method::Biharmonic {
            // The check can fail: without the cuts the field does reach across.
            assert!(
                forbidden_off > 2.0 * forbidden_on,
                "{forbidden_off} vs {forbidden_on}"
            );
        }
        eprintln!("{method:?}: without restriction {leaks_without} such cross-hole weights");
        // The check can fail: unrestricted, the lips and lids do reach across.
        assert!(leaks_without > 0, "{method:?}");
    }
}

#[test]
fn the_binding_file_round_trips_and_rejects_damage() {
    let (mesh, topo, r, set) = setup();
    let b = bind(&mesh, &topo, &r, &set, &BindOptions::default()).unwrap();
    let dir = scratch_dir("bind");
    let path = dir.join("BINDING.bin");
    b.save(&path).unwrap();
    let back = Binding::load(&path).unwrap();
    assert_eq!(back, b);
    let bytes = std::fs::read(&path).unwrap();
    let bad = dir.join("bad.bin");
    for (what, data) in [
        ("magic", [b"XXXXXXXX".as_slice(), &bytes[8..]].concat()),
        (
            "version",
            [&bytes[..8], &99u32.to_le_bytes(), &bytes[12..]].concat(),
        ),
        ("truncated", bytes[..bytes.len() - 5].to_vec()),
    ] {
        std::fs::write(&bad, &data).unwrap();
        let e = Binding::load(&bad).unwrap_err().to_string();
        assert!(e.contains("bad.bin") && e.contains("byte"), "{what}: {e}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_options_are_refused_with_the_stage_that_refused_them() {
    // An embedder matches on the variant and the input, not on the wording.
    let (mesh, topo, r, set) = setup();
    let err = bind(&mesh, &topo, &r, &set, &with(Method::Biharmonic, true, 0)).unwrap_err();
    match &err {
        markerskin::Error::Invalid {
            input,
            field,
            message,
            ..
        } => {
            assert_eq!(input, "bind", "{err}");
            assert_eq!(field.as_deref(), Some("k"), "{err}");
            assert!(message.contains('k'), "{message}");
        }
        other => panic!("not an invalid input: {other:?}"),
    }
    assert_eq!(err.gpu_fault(), None);
    // Another stage's option by its own field name; an input wrong as a whole names none.
    let err = markerskin::clean::filter::validate_design(2, 1.5).unwrap_err();
    assert_eq!(err.field(), Some("wn"), "{err}");
    let err = markerskin::face_frame::FaceFrame::new(DVec3::ZERO, DVec3::Y, DVec3::Y).unwrap_err();
    assert!(matches!(err, markerskin::Error::Invalid { .. }), "{err}");
    assert_eq!(err.field(), None);
}
