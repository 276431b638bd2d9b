//! The CLI contract: JSON keys, exit codes and one-line errors naming the file.

use std::path::Path;
use std::process::Command;

fn markerskin(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_markerskin"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn inspect_take_json_has_the_contract_keys() {
    let (code, stdout, _) = markerskin(&["inspect", "assets/takes/CheeksMoCap.trc", "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["kind"], "take");
    assert_eq!(v["markers"], 41);
    assert_eq!(v["frames"], 1499);
    assert_eq!(v["rate_hz"], 60.0);
    assert_eq!(v["units"], "cm");
    assert_eq!(v["missing_fraction"], 0.0);
    assert_eq!(v["labels"].as_array().unwrap().len(), 41);
}

#[test]
fn inspect_mesh_json_has_the_contract_keys() {
    let (code, stdout, stderr) = markerskin(&["inspect", "assets/LeePerrySmith.glb", "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["kind"], "mesh");
    assert_eq!(v["vertices"], 9279);
    assert_eq!(v["triangles"], 17684);
    assert_eq!(v["has_uv"], true);
    assert_eq!(v["has_normals"], true);
    // Welded at its UV seams the scan is closed: the neck is capped, eyes and mouth are shut.
    assert_eq!(v["boundary_loops"], serde_json::json!([]));
}

#[test]
fn bad_input_exits_2_with_one_line_naming_the_file() {
    let dir = std::env::temp_dir().join(format!("markerskin-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("broken.trc");
    std::fs::write(&bad, "PathFileType\t4\n").unwrap();
    for file in [
        bad.to_str().unwrap(),
        "no/such/file.c3d",
        "assets/ATTRIBUTION.md",
    ] {
        let (code, stdout, stderr) = markerskin(&["inspect", file]);
        assert_eq!(code, 2, "{file}: {stderr}");
        assert!(stdout.is_empty());
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        let name = Path::new(file).file_name().unwrap().to_str().unwrap();
        assert!(stderr.contains(name), "{stderr}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn take_picture_is_written() {
    let dir = std::env::temp_dir().join(format!("markerskin-pic-{}", std::process::id()));
    let out = dir.join("cheeks.png");
    let (code, _, stderr) = markerskin(&[
        "inspect",
        "assets/takes/NoseMoCap.trc",
        "--picture",
        out.to_str().unwrap(),
        "--size",
        "300",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let img = image::open(&out).unwrap().to_rgb8();
    // Labelled markers put coloured pixels on the white canvas.
    assert!(img.pixels().filter(|p| p.0 != [255, 255, 255]).count() > 1000);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn corrupt_then_clean_end_to_end() {
    let dir = std::env::temp_dir().join(format!("markerskin-clean-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = |n: &str| dir.join(n).to_str().unwrap().to_string();
    let (code, _, stderr) = markerskin(&[
        "corrupt",
        "assets/takes/NoseMoCap.trc",
        "-o",
        &p("raw.c3d"),
        "--truth",
        &p("truth.json"),
        "--seed",
        "3",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let (code, stdout, _) = markerskin(&["inspect", &p("raw.c3d"), "--json"]);
    assert_eq!(code, 0);
    let raw: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert!(
        raw["markers"].as_u64().unwrap() > 41,
        "re-registration adds markers: {raw}"
    );
    let args = [
        "clean",
        &p("raw.c3d"),
        "--markerset",
        "animface41",
        "--reference",
        "assets/takes/CheeksMoCap.trc",
        "-o",
        &p("clean.trc"),
        "--head-track",
        &p("head.csv"),
        "--report",
        &p("report.json"),
        "--plot",
        &p("plot.png"),
    ];
    let (code, _, stderr) = markerskin(&args);
    assert_eq!(code, 0, "{stderr}");
    let (_, stdout, _) = markerskin(&["inspect", &p("clean.trc"), "--json"]);
    let clean: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(clean["markers"], 41);
    assert_eq!(clean["frames"], 962);
    let head = std::fs::read_to_string(p("head.csv")).unwrap();
    assert!(head.starts_with("frame,time,qw,qx,qy,qz,rx,ry,rz,tx,ty,tz"));
    assert_eq!(head.lines().count(), 963);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("report.json")).unwrap()).unwrap();
    for key in [
        "markers_in",
        "markers_out",
        "merge",
        "fill",
        "labels",
        "head_motion_residual_m",
        "unresolved",
    ] {
        assert!(report.get(key).is_some(), "report lacks {key}");
    }
    assert!(image::open(p("plot.png")).is_ok());
    // Bad input: a reference that is not a take.
    let (code, _, stderr) = markerskin(&[
        "clean",
        &p("raw.c3d"),
        "--reference",
        "assets/ATTRIBUTION.md",
        "-o",
        &p("x.trc"),
    ]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("ATTRIBUTION.md") && !dir.join("x.trc").exists(),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn retarget_writes_the_artifact_and_the_holdout_table() {
    let dir = std::env::temp_dir().join(format!("markerskin-retarget-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("RETARGET.json");
    let pic = dir.join("retarget.png");
    let (code, stdout, stderr) = markerskin(&[
        "retarget",
        "--take",
        "assets/takes/NoseMoCap.trc",
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--correspondence",
        "assets/correspondences/LeePerrySmith.toml",
        "--kernel",
        "polynomial",
        "--mode",
        "thesis",
        "--scaling",
        "regions",
        "--evaluate-holdout",
        "0.2",
        "-o",
        out.to_str().unwrap(),
        "--picture",
        pic.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    for k in ["gaussian", "multiquadric", "polynomial", "mean (mm)"] {
        assert!(stdout.contains(k), "{stdout}");
    }
    // 41 × 0.2 → 8 markers hidden: a header, 8 rows, the means.
    assert!(stdout.contains("(8 markers)"), "{stdout}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["options"]["kernel"], "polynomial");
    assert_eq!(v["options"]["mode"], "thesis");
    assert_eq!(v["options"]["length_unit_m"], 0.1);
    assert_eq!(v["options"]["rest_frame"], 0);
    assert_eq!(v["markers"].as_array().unwrap().len(), 41);
    assert!(v["markers"][0]["position"].as_array().unwrap().len() == 3);
    assert!(v["global_box"]["factors"].as_array().unwrap().len() == 3);
    assert_eq!(v["options"]["scaling"], "regions");
    assert_eq!(v["region_boxes"].as_array().unwrap().len(), 3);
    assert!(v["mesh_hash"].as_str().is_some_and(|h| h.len() == 16));
    assert!(image::open(&pic).unwrap().width() > 0);

    // A correspondence naming a marker the take lacks: exit 2, one line naming it.
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "markerset = 'animface41'\n[vertices]\nChin = 7338\nEar_L = 12\n",
    )
    .unwrap();
    let (code, _, stderr) = markerskin(&[
        "retarget",
        "--take",
        "assets/takes/NoseMoCap.trc",
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--correspondence",
        bad.to_str().unwrap(),
        "-o",
        dir.join("never.json").to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("bad.toml") && stderr.contains("Ear_L"),
        "{stderr}"
    );
    assert!(!dir.join("never.json").exists());

    // Landmarks to a whole correspondence.
    let landmarks = dir.join("landmarks.toml");
    std::fs::write(
        &landmarks,
        "mesh = 'LeePerrySmith.glb'\nmarkerset = 'animface41'\n[vertices]\nLeye_Outside = 484\n\
         Reye_Outside = 5189\nNoseHead = 2838\nMouth_Lend = 2582\nMouth_Rend = 7245\nChin = 7338\n",
    )
    .unwrap();
    let proposed = dir.join("proposed.toml");
    let (code, _, stderr) = markerskin(&[
        "propose-correspondence",
        "--method",
        "rbf",
        "--take",
        "assets/takes/NoseMoCap.trc",
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--landmarks",
        landmarks.to_str().unwrap(),
        "-o",
        proposed.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let c = markerskin::markerset::Correspondence::load(&proposed).unwrap();
    assert_eq!(c.vertices.len(), 41);
    assert_eq!(c.vertices["Chin"], 7338);
    // The default: the embedded head as the template, with a confidence report; a take is
    // refused there.
    let report = dir.join("report.json");
    let (code, _, stderr) = markerskin(&[
        "propose-correspondence",
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--landmarks",
        landmarks.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "-o",
        proposed.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let c = markerskin::markerset::Correspondence::load(&proposed).unwrap();
    let hand = markerskin::markerset::Correspondence::load(std::path::Path::new(
        "assets/correspondences/LeePerrySmith.toml",
    ))
    .unwrap();
    assert_eq!(
        c.vertices, hand.vertices,
        "onto itself, the template's own picks"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(json["markers"].as_array().unwrap().len(), 41);
    let (code, _, stderr) = markerskin(&[
        "propose-correspondence",
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--landmarks",
        landmarks.to_str().unwrap(),
        "--take",
        "assets/takes/NoseMoCap.trc",
        "-o",
        proposed.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--method rbf"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bind_writes_a_binding_weight_maps_and_a_coloured_glb() {
    let dir = std::env::temp_dir().join(format!("markerskin-bind-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let r = dir.join("RETARGET.json");
    let (code, _, stderr) = markerskin(&[
        "retarget",
        "--take",
        "assets/takes/CheeksMoCap.trc",
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--correspondence",
        "assets/correspondences/LeePerrySmith.toml",
        "-o",
        r.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let bin = dir.join("BINDING.bin");
    let maps = dir.join("maps");
    let (code, _, stderr) = markerskin(&[
        "bind",
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--retarget",
        r.to_str().unwrap(),
        "--method",
        "gauss-voronoi",
        "-o",
        bin.to_str().unwrap(),
        "--weight-maps",
        maps.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("no hole in the mesh"), "{stderr}");
    let b = markerskin::bind::Binding::load(&bin).unwrap();
    assert_eq!(b.vertex_count(), 9279);
    assert_eq!(b.options.method, markerskin::bind::Method::GaussVoronoi);
    let pngs = std::fs::read_dir(&maps)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert_eq!(pngs, 41);
    let glb = markerskin::mesh::load_mesh(&maps.join("binding.glb"), None).unwrap();
    assert_eq!(glb.vertex_count(), 9279);
    // A damaged retarget file: exit 2, one line naming it.
    let bad = dir.join("bad.json");
    std::fs::write(&bad, "{\"markers\": 3}").unwrap();
    let (code, _, stderr) = markerskin(&[
        "bind",
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--retarget",
        bad.to_str().unwrap(),
        "-o",
        dir.join("never.bin").to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("bad.json"), "{stderr}");
    assert!(!dir.join("never.bin").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn animate_writes_npy_and_an_animated_glb_and_cpu_matches_gpu() {
    let dir = std::env::temp_dir().join(format!("markerskin-animate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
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
        if engine == "--gpu" && code != 0 && !markerskin::gpu::gpu_required() {
            eprintln!("no GPU here: {stderr}");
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
fn bench_prints_one_line_per_run() {
    let (code, stdout, stderr) =
        markerskin(&["bench", "--vertices", "9000", "--frames", "8", "--cpu"]);
    assert_eq!(code, 0, "{stderr}");
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 3, "{stdout}");
    for l in &lines {
        for key in [
            "engine=cpu",
            "V=9279",
            "M=41",
            "K=8",
            "F=8",
            "seconds=",
            "vertices_per_second=",
        ] {
            assert!(l.contains(key), "{l}");
        }
    }
    let (code, stdout, _) = markerskin(&[
        "bench",
        "--vertices",
        "9000",
        "--frames",
        "4",
        "--cpu",
        "--json",
    ]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(stdout.lines().next().unwrap()).unwrap();
    assert_eq!(v["engine"], "cpu");
    assert!(v["vertices_per_second"].as_f64().unwrap() > 0.0);
}

#[test]
fn animate_switches_wrinkles_on_and_off() {
    let dir = std::env::temp_dir().join(format!("markerskin-wrinkles-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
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
    let dir = std::env::temp_dir().join(format!("markerskin-wrinkle-map-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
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
    let dir = std::env::temp_dir().join(format!("markerskin-saved-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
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
    let animate = |extra: &[&str], npy: &str| {
        let out = path(&format!("{npy}.glb"));
        let positions = path(npy);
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
            &base[..],
            &["-o", &out, "--positions", &positions][..],
            extra,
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
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn inspect_counts_zeros_as_missing_and_says_so_unless_kept() {
    let dir = std::env::temp_dir().join(format!("markerskin-zeros-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut take =
        markerskin::mocap::read_take(std::path::Path::new("assets/takes/NoseMoCap.trc")).unwrap();
    for f in 10..20 {
        take.set(f, 0, None, markerskin::mocap::Provenance::Missing);
    }
    let path = dir.join("zeros.trc");
    markerskin::mocap::trc::write_trc_zeros(&take, &path).unwrap();
    let json = |extra: &[&str]| {
        let mut args = vec!["inspect", path.to_str().unwrap(), "--json"];
        args.extend_from_slice(extra);
        let (code, out, err) = markerskin(&args);
        assert_eq!(code, 0, "{err}");
        serde_json::from_str::<serde_json::Value>(&out).unwrap()
    };
    let read = json(&[]);
    let expected = 10.0 / (take.frames() * take.markers()) as f64;
    assert!((read["missing_fraction"].as_f64().unwrap() - expected).abs() < 1e-12);
    let warnings = read["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0]
        .as_str()
        .unwrap()
        .contains("10 samples written as 0 0 0"));
    let kept = json(&["--keep-zeros"]);
    assert_eq!(kept["missing_fraction"].as_f64().unwrap(), 0.0);
    assert!(kept["warnings"].as_array().unwrap().is_empty());
    std::fs::remove_dir_all(&dir).ok();
}
