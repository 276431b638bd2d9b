//! The CLI's animation commands: `animate`'s outputs and its CPU ≡ GPU check, wrinkles on and
//! off, the wrinkle map, and saved stages reproducing `animate` (refused on another mesh).

use super::cli::markerskin;
use crate::command::scratch_dir;
use std::path::Path;

#[test]
fn animate_writes_npy_and_an_animated_glb_and_cpu_matches_gpu() {
    let dir = scratch_dir("animate");
    let mut arrays = Vec::new();
    for engine in ["--cpu", "--gpu"] {
        let npy = dir.join(format!("p{engine}.npy"));
        let glb = dir.join(format!("a{engine}.glb"));
        let (code, _, stderr) = markerskin(&[
            "animate",
            "--mesh",
            "assets/LeePerrySmith.glb",
            "--take",
            "assets/takes/NoseMoCap.trc",
            "--correspondence",
            "assets/correspondences/LeePerrySmith.toml",
            "--every",
            "40",
            "--amplify",
            "1.5",
            engine,
            "--gltf",
            "morph",
            "--positions",
            npy.to_str().unwrap(),
            "-o",
            glb.to_str().unwrap(),
        ]);
        // Only a missing adapter (the GPU-fault exit code) is skipped, and only where the GPU
        // is not required; said past the harness' capture, so a green run says what it left out.
        if engine == "--gpu" && code == 3 && !markerskin::gpu::gpu_required() {
            use std::io::Write;
            writeln!(std::io::stderr(), "SKIPPED animate --gpu: {stderr}").ok();
            continue;
        }
        assert_eq!(code, 0, "{engine}: {stderr}");
        let bytes = std::fs::read(&npy).unwrap();
        let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
        // 962 frames, every 40th: 25 keyframes.
        assert!(header.contains("'shape': (25, 9279, 3)"), "{header}");
        let data: Vec<f32> = bytemuck::pod_collect_to_vec(&bytes[10 + len..]);
        arrays.push(data);
        let mesh = markerskin::mesh::load_mesh(&glb, None).unwrap();
        assert_eq!(mesh.morph_targets.len(), 25);
        let moved = mesh.morph_targets[12]
            .position_deltas
            .iter()
            .map(|d| glam::Vec3::from(*d).length())
            .fold(0.0, f32::max);
        assert!(moved > 0.01, "the face moves: {moved}");
    }
    if arrays.len() == 2 {
        let worst = arrays[0]
            .iter()
            .zip(&arrays[1])
            .map(|(a, b)| (a - b).abs() / a.abs().max(1.0))
            .fold(0.0, f32::max);
        assert!(worst < 1e-5, "CPU and GPU positions differ by {worst}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn animate_switches_wrinkles_on_and_off() {
    let dir = scratch_dir("wrinkles");
    let mut sheets = Vec::new();
    for (i, on) in [true, false].into_iter().enumerate() {
        let out = dir.join(format!("w{i}"));
        let sheet = dir.join(format!("sheet{i}.png"));
        let glb = dir.join(format!("a{i}.glb"));
        let mut args = vec![
            "animate",
            "--mesh",
            "assets/LeePerrySmith.glb",
            "--take",
            "assets/takes/EyebrowsMoCap.trc",
            "--correspondence",
            "assets/correspondences/LeePerrySmith.toml",
            "--every",
            "60",
            "--amplify",
            "1.5",
            "--cpu",
            "--wrinkles",
            out.to_str().unwrap(),
            "--wrinkle-resolution",
            "256",
            "--contact-sheet",
            sheet.to_str().unwrap(),
            "-o",
            glb.to_str().unwrap(),
        ];
        if !on {
            args.push("--no-wrinkles");
        }
        let (code, _, stderr) = markerskin(&args);
        assert_eq!(code, 0, "{stderr}");
        assert!(
            stderr.contains(if on { "wrinkles on" } else { "wrinkles off" }),
            "{stderr}"
        );
        assert_eq!(out.join("compression.csv").exists(), on);
        assert_eq!(out.join("regions/forehead_L.png").exists(), on);
        if on {
            let csv = std::fs::read_to_string(out.join("compression.csv")).unwrap();
            // Every frame of the take, not only the keyframes, plus the header.
            let take =
                markerskin::mocap::read_take(Path::new("assets/takes/EyebrowsMoCap.trc")).unwrap();
            assert_eq!(csv.lines().count(), take.frames() + 1);
        }
        sheets.push(image::open(&sheet).unwrap().to_rgb8());
    }
    let differ = sheets[0]
        .pixels()
        .zip(sheets[1].pixels())
        .filter(|(a, b)| a != b)
        .count();
    eprintln!("{differ} contact-sheet pixels change with wrinkles");
    assert!(
        differ > 2000,
        "wrinkles show on the contact sheet: {differ}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn wrinkle_map_turns_lines_into_normals() {
    let dir = scratch_dir("wrinkle-map");
    let lines = dir.join("lines.png");
    image::RgbImage::from_fn(96, 48, |x, _| {
        image::Rgb(if (47..=48).contains(&x) {
            [0; 3]
        } else {
            [255; 3]
        })
    })
    .save(&lines)
    .unwrap();
    let normal = dir.join("normal.png");
    let (code, _, stderr) = markerskin(&[
        "wrinkle-map",
        lines.to_str().unwrap(),
        "--width",
        "4",
        "-o",
        normal.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let map = image::open(&normal).unwrap().to_rgb8();
    assert_eq!(map.dimensions(), (96, 48));
    assert_eq!(map.get_pixel(5, 20).0, [128, 128, 255], "paper is flat");
    assert!(
        map.get_pixel(45, 20).0[0] > 140,
        "the left wall leans right"
    );
    assert!(
        map.get_pixel(50, 20).0[0] < 116,
        "the right wall leans left"
    );
    let (code, _, stderr) =
        markerskin(&["wrinkle-map", "no-such.png", "-o", normal.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("no-such.png"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn saved_stages_reproduce_animate_and_are_refused_on_another_mesh() {
    let dir = scratch_dir("saved");
    let path = |n: &str| dir.join(n).to_str().unwrap().to_string();
    let base = [
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--take",
        "assets/takes/NoseMoCap.trc",
        "--correspondence",
        "assets/correspondences/LeePerrySmith.toml",
    ];
    let (code, _, stderr) =
        markerskin(&[&["retarget", "-o", &path("R.json")][..], &base[..]].concat());
    assert_eq!(code, 0, "{stderr}");
    let (code, _, stderr) = markerskin(&[
        "bind",
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--retarget",
        &path("R.json"),
        "-o",
        &path("B.bin"),
    ]);
    assert_eq!(code, 0, "{stderr}");
    // `base` with each of `extra`'s flags given there in its place, then the rest of `extra`.
    let animate = |extra: &[&str], npy: &str| {
        let out = path(&format!("{npy}.glb"));
        let positions = path(npy);
        let mut inputs: Vec<&str> = base.to_vec();
        let mut rest = Vec::new();
        for pair in extra.chunks(2) {
            match inputs.iter().position(|a| *a == pair[0]) {
                Some(i) if pair.len() == 2 => inputs[i + 1] = pair[1],
                _ => rest.extend_from_slice(pair),
            }
        }
        let args = [
            &[
                "animate",
                "--every",
                "240",
                "--no-wrinkles",
                "--cpu",
                "--gltf",
                "morph",
            ][..],
            &inputs[..],
            &["-o", &out, "--positions", &positions][..],
            &rest[..],
        ]
        .concat();
        markerskin(&args)
    };
    let (code, _, stderr) = animate(&[], "fresh.npy");
    assert_eq!(code, 0, "{stderr}");
    let (code, _, stderr) = animate(
        &["--retarget", &path("R.json"), "--binding", &path("B.bin")],
        "saved.npy",
    );
    assert_eq!(code, 0, "{stderr}");
    let read = |n: &str| std::fs::read(dir.join(n)).unwrap();
    assert_eq!(
        read("fresh.npy"),
        read("saved.npy"),
        "saved stages changed the result"
    );

    // A binding fixes the method.
    let (code, _, stderr) = animate(&["--binding", &path("B.bin"), "--method", "gauss"], "x.npy");
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("--method") && stderr.contains("--binding"),
        "{stderr}"
    );

    // Made for the head, refused on the head subdivided, by name.
    for (flag, file) in [("--binding", "B.bin"), ("--retarget", "R.json")] {
        let (code, _, stderr) = animate(&["--subdivide-to", "20000", flag, &path(file)], "y.npy");
        assert_eq!(code, 2, "{stderr}");
        let named = stderr.contains(&format!("{flag} {}", path(file)));
        let why = stderr.contains("another mesh") || stderr.contains("9279 vertices");
        assert!(named && why, "{stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
    }

    // Made from NoseMoCap, refused for another take: its rest pose is another's.
    let other_take = [
        "--take",
        "assets/takes/CheeksMoCap.trc",
        "--retarget",
        &path("R.json"),
    ];
    let (code, _, stderr) = animate(&other_take, "z.npy");
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("rest pose") && stderr.contains("NoseMoCap.trc"),
        "{stderr}"
    );
    // Bound with the shipped correspondence, refused beside one that puts the chin elsewhere
    // on the same mesh (a retarget made from it places that marker elsewhere).
    let shipped = std::fs::read_to_string("assets/correspondences/LeePerrySmith.toml").unwrap();
    let chin = markerskin::markerset::Correspondence::from_toml(&shipped, Path::new("c.toml"))
        .unwrap()
        .vertices["Chin"];
    let moved = shipped.replace(&format!("Chin = {chin}"), &format!("Chin = {}", chin + 1));
    assert_ne!(moved, shipped, "the chin's line is written as 'Chin = N'");
    std::fs::write(dir.join("moved.toml"), moved).unwrap();
    let (code, _, stderr) = animate(
        &[
            "--correspondence",
            &path("moved.toml"),
            "--binding",
            &path("B.bin"),
        ],
        "w.npy",
    );
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("placed elsewhere"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The skinned glTF's NORMAL and TANGENT as glTF asks: a mesh without UVs gets its normals and
/// no tangents (they follow the UVs); a subdivided head, some of whose new triangles have UVs
/// collapsed to a point, gets a unit tangent at every vertex.
#[test]
fn skinned_exports_carry_valid_normals_and_tangents() {
    let dir = scratch_dir("skin-frame");
    let mesh = markerskin::mesh::load_mesh(Path::new("assets/LeePerrySmith.glb"), None).unwrap();
    let mut obj = String::new();
    for p in &mesh.positions {
        obj += &format!("v {} {} {}\n", p[0], p[1], p[2]);
    }
    for t in &mesh.triangles {
        obj += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    let bare = dir.join("bare.obj");
    std::fs::write(&bare, obj).unwrap();
    let corr = std::fs::read_to_string("assets/correspondences/LeePerrySmith.toml").unwrap();
    let corr_path = dir.join("bare.toml");
    std::fs::write(&corr_path, corr.replace("LeePerrySmith.glb", "bare.obj")).unwrap();
    let attributes = |mesh: &Path, corr: &Path, extra: &[&str]| {
        let glb = dir.join("out.glb");
        let mut args = vec![
            "animate",
            "--mesh",
            mesh.to_str().unwrap(),
            "--take",
            "assets/takes/NoseMoCap.trc",
            "--correspondence",
            corr.to_str().unwrap(),
            "--every",
            "300",
            "--cpu",
            "--no-wrinkles",
            "-o",
            glb.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let (code, _, stderr) = markerskin(&args);
        assert_eq!(code, 0, "{stderr}");
        let (doc, buffers, _) = gltf::import(&glb).unwrap();
        let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
        let reader = prim.reader(|b| Some(&buffers[b.index()]));
        let normals: Option<Vec<[f32; 3]>> = reader.read_normals().map(|n| n.collect());
        let tangents: Option<Vec<[f32; 4]>> = reader.read_tangents().map(|t| t.collect());
        (normals, tangents)
    };
    let (normals, tangents) = attributes(&bare, &corr_path, &[]);
    let normals = normals.expect("a mesh without normals is given its own");
    assert_eq!(normals.len(), mesh.vertex_count());
    assert!(normals
        .iter()
        .all(|n| (glam::Vec3::from(*n).length() - 1.0).abs() < 1e-4));
    assert!(tangents.is_none(), "no UVs, no TANGENT");
    let (_, tangents) = attributes(
        Path::new("assets/LeePerrySmith.glb"),
        Path::new("assets/correspondences/LeePerrySmith.toml"),
        &["--subdivide-to", "9280"],
    );
    let tangents = tangents.expect("a mesh with UVs has tangents");
    let bad: Vec<usize> = (0..tangents.len())
        .filter(|&i| {
            let [x, y, z, w] = tangents[i];
            (glam::Vec3::new(x, y, z).length() - 1.0).abs() > 1e-4 || w.abs() != 1.0
        })
        .collect();
    assert!(bad.is_empty(), "tangents not unit: {bad:?}");
    std::fs::remove_dir_all(&dir).ok();
}

/// An output naming an input's file (or another output's) is refused before any work, and the
/// input is left as it was; the head track `clean --head-points` adds to a take is no marker
/// of the skin: `retarget` leaves it out and `animate` says so.
#[test]
fn outputs_never_replace_inputs_and_head_points_are_not_markers() {
    let dir = scratch_dir("apart");
    let take = dir.join("take.trc");
    std::fs::copy("assets/takes/NoseMoCap.trc", &take).unwrap();
    let before = std::fs::read(&take).unwrap();
    let t = take.to_str().unwrap();
    let (code, _, stderr) =
        markerskin(&["clean", t, "-o", &format!("{}/./take.trc", dir.display())]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("the same file as RAW"), "{stderr}");
    let chain = [
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--correspondence",
        "assets/correspondences/LeePerrySmith.toml",
        "--cpu",
    ];
    let npy = dir.join("p.npy");
    let head = dir.join("head.glb");
    std::fs::copy("assets/LeePerrySmith.glb", &head).unwrap();
    let (code, _, stderr) = markerskin(&[
        "animate",
        "--take",
        t,
        "--mesh",
        head.to_str().unwrap(),
        "--correspondence",
        "assets/correspondences/LeePerrySmith.toml",
        "-o",
        head.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("the same file as --mesh"), "{stderr}");
    assert_eq!(
        std::fs::read(&head).unwrap(),
        std::fs::read("assets/LeePerrySmith.glb").unwrap()
    );
    let glb = dir.join("a.glb");
    let (code, _, stderr) = markerskin(
        &[
            &["animate", "--take", t, "-o", glb.to_str().unwrap()][..],
            &["--positions", npy.to_str().unwrap()],
            &["--skin-positions", npy.to_str().unwrap()],
            &chain[..],
        ]
        .concat(),
    );
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("the same file as --positions"), "{stderr}");
    assert_eq!(std::fs::read(&take).unwrap(), before);
    assert!(!glb.exists() && !npy.exists());

    let tracked = dir.join("tracked.trc");
    let (code, _, stderr) =
        markerskin(&["clean", t, "-o", tracked.to_str().unwrap(), "--head-points"]);
    assert_eq!(code, 0, "{stderr}");
    let json = dir.join("r.json");
    let (code, _, stderr) = markerskin(&[
        "retarget",
        "--take",
        tracked.to_str().unwrap(),
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--correspondence",
        "assets/correspondences/LeePerrySmith.toml",
        "-o",
        json.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let r = markerskin::retarget::Retarget::load(&json).unwrap();
    assert_eq!(r.markers.len(), 41);
    assert!(r.markers.iter().all(|m| !m.name.starts_with("HEAD_")));
    let (code, _, stderr) = markerskin(
        &[
            &["animate", "--take", tracked.to_str().unwrap()][..],
            &["-o", glb.to_str().unwrap(), "--every", "300"],
            &chain[..],
        ]
        .concat(),
    );
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("HEAD_ORIGIN, HEAD_X, HEAD_Y, HEAD_Z"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
