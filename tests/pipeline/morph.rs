//! Geometric modification (thesis eq. 8.1–8.8) on the embedded head: k = 0 is the identity to
//! the last bit, the displacements match an independent evaluation of the formula, and a
//! morphed head animates end to end.

use crate::command::scratch_dir;
use markerskin::mesh::morph::{mesh_face_frame, morph, MorphParams, Term};
use std::path::Path;

fn lee() -> markerskin::defaults::DefaultScene {
    markerskin::defaults::default_scene("CheeksMoCap.trc", None).unwrap()
}

#[test]
fn zero_coefficients_are_the_identity_to_the_last_bit() {
    let s = lee();
    let frame = mesh_face_frame(&s.mesh, &s.correspondence, &s.set).unwrap();
    let t = |n, m, a| Term {
        k: 0.0,
        n,
        m,
        alpha_deg: a,
    };
    let params = MorphParams {
        head: t(3.0, 1.0, 0.0),
        nose_bridge: t(40.0, 8.0, 40.0),
        nose_tip: t(0.5, 0.3, 70.0),
        cheeks: t(2.5, 1.0, -20.0),
    };
    for p in [params, MorphParams::preset("none").unwrap()] {
        let out = morph(&s.mesh, &frame, &p);
        let bits = |m: &markerskin::mesh::Mesh| -> Vec<u32> {
            m.positions.iter().flatten().map(|x| x.to_bits()).collect()
        };
        assert_eq!(bits(&out), bits(&s.mesh));
        assert_eq!(out.triangles, s.mesh.triangles);
    }
}

#[test]
fn displacements_match_an_independent_evaluation_of_eq_8_4() {
    let s = lee();
    let frame = mesh_face_frame(&s.mesh, &s.correspondence, &s.set).unwrap();
    for name in ["child", "alien", "round", "long"] {
        let params = MorphParams::preset(name).unwrap();
        let out = morph(&s.mesh, &frame, &params);
        // The formula written out again: local axes, θ = half the polar angle, φ the azimuth.
        let (o, up, fwd) = (frame.origin, frame.up, frame.forward);
        let left = up.cross(fwd);
        let term = |t: &Term, theta: f64, phi: f64, with_phi: bool| {
            let a = (theta - t.alpha_deg * std::f64::consts::PI / 180.0)
                .cos()
                .powf(t.n)
                .abs();
            let b = if with_phi {
                phi.cos().powf(t.m).abs()
            } else {
                1.0
            };
            let v = a * b;
            if v.is_nan() {
                0.0
            } else {
                v
            }
        };
        let (mut worst, mut moved) = (0.0f64, 0.0f64);
        for (p, q) in s.mesh.positions.iter().zip(&out.positions) {
            let p = glam::DVec3::from(p.map(f64::from));
            let d = p - o;
            let (x, y, z) = (d.dot(left), d.dot(up), d.dot(fwd));
            let r = (x * x + y * y + z * z).sqrt();
            let theta = 0.5 * (y / r).clamp(-1.0, 1.0).acos();
            let phi = x.atan2(z);
            let f = 1.0
                + params.head.k * term(&params.head, theta, phi, false)
                + params.nose_bridge.k * term(&params.nose_bridge, theta, phi, true)
                + params.nose_tip.k * term(&params.nose_tip, theta, phi, true)
                + params.cheeks.k * term(&params.cheeks, theta, phi, true);
            let want = o + d * f;
            let got = glam::DVec3::from(q.map(f64::from));
            worst = worst.max((got - want).length() / r.max(1e-9));
            moved = moved.max((got - p).length());
        }
        eprintln!("{name}: worst relative difference {worst:.1e}, largest move {moved:.3} units");
        assert!(worst < 1e-6, "{name}: {worst}");
        assert!(moved > 0.05, "{name} moves the head");
    }
}

#[test]
fn a_morphed_head_animates_end_to_end() {
    let dir = scratch_dir("morph");
    let run = |args: &[&str]| {
        let o = crate::command::markerskin().args(args).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let child = dir.join("child.glb");
    run(&[
        "morph",
        "assets/LeePerrySmith.glb",
        "--age-regression",
        "child",
        "--correspondence",
        "assets/correspondences/LeePerrySmith.toml",
        "-o",
        child.to_str().unwrap(),
    ]);
    let npy = dir.join("child.npy");
    run(&[
        "animate",
        "--mesh",
        child.to_str().unwrap(),
        "--take",
        "assets/takes/CheeksMoCap.trc",
        "--correspondence",
        "assets/correspondences/LeePerrySmith.toml",
        "--every",
        "100",
        "--cpu",
        "--no-wrinkles",
        "--positions",
        npy.to_str().unwrap(),
        "-o",
        dir.join("child_anim.glb").to_str().unwrap(),
    ]);
    let bytes = std::fs::read(&npy).unwrap();
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let data: Vec<f32> = bytemuck::pod_collect_to_vec(&bytes[10 + len..]);
    let mesh = markerskin::mesh::load_mesh(&child, None).unwrap();
    let original =
        markerskin::mesh::load_mesh(Path::new("assets/LeePerrySmith.glb"), None).unwrap();
    assert_eq!(mesh.vertex_count(), original.vertex_count());
    assert_ne!(
        mesh.positions, original.positions,
        "the morph changed the head"
    );
    let v = mesh.vertex_count();
    let frames = data.len() / (v * 3);
    assert_eq!(frames, 15, "1499 frames, every 100th");
    let moved = (0..v * 3)
        .map(|i| (data[7 * v * 3 + i] - mesh.positions[i / 3][i % 3]).abs())
        .fold(0.0, f32::max);
    assert!(moved > 0.01, "the morphed face moves: {moved}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_rigs_blendshapes_are_morphed_with_its_head() {
    // The embedded head with six synthetic blendshapes, through the command: every target
    // comes back by name, as the posed face morphed (morph(p + d) − morph(p)), not as it was.
    let s = lee();
    let rig = markerskin::fidelity::synthetic::rig(&s.mesh, &s.correspondence, &s.set).unwrap();
    assert_eq!(rig.morph_targets.len(), 6);
    let dir = scratch_dir("morph-rig");
    let (input, output) = (dir.join("rig.glb"), dir.join("long.glb"));
    markerskin::export::glb::write_glb(&input, &rig, None).unwrap();
    let o = crate::command::markerskin()
        .args(["morph", input.to_str().unwrap(), "--age-regression", "long"])
        .args([
            "--correspondence",
            "assets/correspondences/LeePerrySmith.toml",
            "-o",
        ])
        .arg(&output)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("its 6 morph targets morphed with it"), "{err}");
    let back = markerskin::mesh::load_mesh(&output, None).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    let frame = mesh_face_frame(&rig, &s.correspondence, &s.set).unwrap();
    let params = MorphParams::preset("long").unwrap();
    let rest = morph(&rig, &frame, &params);
    assert_eq!(back.positions, rest.positions);
    let names = |m: &markerskin::mesh::Mesh| -> Vec<String> {
        m.morph_targets.iter().map(|t| t.name.clone()).collect()
    };
    assert_eq!(names(&back), names(&rig));
    let mut changed = 0;
    for (s_i, (got, was)) in back
        .morph_targets
        .iter()
        .zip(&rig.morph_targets)
        .enumerate()
    {
        let posed = morph(
            &markerskin::mesh::Mesh {
                positions: rig.posed(&(0..6).map(|k| f32::from(k == s_i)).collect::<Vec<_>>()),
                morph_targets: Vec::new(),
                ..rig.clone()
            },
            &frame,
            &params,
        );
        for v in 0..rig.vertex_count() {
            let want = [0, 1, 2].map(|i| posed.positions[v][i] - rest.positions[v][i]);
            let d = (0..3).map(|i| (got.position_deltas[v][i] - want[i]).abs());
            assert!(d.fold(0.0, f32::max) < 1e-5, "target {s_i} vertex {v}");
            changed += usize::from(got.position_deltas[v] != was.position_deltas[v]);
        }
    }
    assert!(
        changed > 1000,
        "the targets were carried as they were ({changed} changed)"
    );
}
