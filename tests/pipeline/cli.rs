//! The CLI contract: JSON keys, exit codes and one-line errors naming the file.

use crate::command::scratch_dir;
use std::path::Path;

/// Runs the built command in the crate's root: its exit code, stdout and stderr.
pub(crate) fn markerskin(args: &[&str]) -> (i32, String, String) {
    crate::command::outcome(&crate::command::markerskin().args(args).output().unwrap())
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
    let dir = scratch_dir("cli");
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
    let dir = scratch_dir("clean");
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
    let dir = scratch_dir("retarget");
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
    let propose = |landmarks: &Path, out: &Path, extra: &[&str]| {
        let (l, o) = (landmarks.to_str().unwrap(), out.to_str().unwrap());
        let mut args = vec![
            "propose-correspondence",
            "--mesh",
            "assets/LeePerrySmith.glb",
        ];
        args.extend(["--landmarks", l, "-o", o]);
        args.extend_from_slice(extra);
        markerskin(&args)
    };
    let report = dir.join("report.json");
    let (code, _, stderr) = propose(
        &landmarks,
        &proposed,
        &["--report", report.to_str().unwrap()],
    );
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
    let (code, _, stderr) = propose(
        &landmarks,
        &proposed,
        &["--take", "assets/takes/NoseMoCap.trc"],
    );
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--method rbf"), "{stderr}");
    // Onto the head subdivided: the same picks (its own vertices keep their indices), for
    // `animate --subdivide-to` with the same number.
    let (code, _, stderr) = propose(&landmarks, &proposed, &["--subdivide-to", "20000"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("onto 36234 vertices"), "{stderr}");
    let c = markerskin::markerset::Correspondence::load(&proposed).unwrap();
    assert_eq!(c.vertices, hand.vertices);
    // The proposal records the vertices it counts: used without --subdivide-to it is refused.
    assert_eq!(c.vertex_count, Some(36234));
    let (code, _, stderr) = markerskin(&[
        "retarget",
        "--take",
        "assets/takes/NoseMoCap.trc",
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--correspondence",
        proposed.to_str().unwrap(),
        "-o",
        dir.join("r.json").to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("vertex_count") && stderr.contains("36234"),
        "{stderr}"
    );
    // Eye and mouth corners exchanged both: most markers doubtful, no proposal written.
    let wrong = dir.join("wrong.toml");
    std::fs::write(
        &wrong,
        "mesh = 'LeePerrySmith.glb'\nmarkerset = 'animface41'\n[vertices]\nLeye_Outside = 2582\n\
         Reye_Outside = 7245\nNoseHead = 2838\nMouth_Lend = 484\nMouth_Rend = 5189\nChin = 7338\n",
    )
    .unwrap();
    let refused = dir.join("refused.toml");
    let (code, _, stderr) = propose(&wrong, &refused, &[]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("doubtful") || stderr.contains("look swapped"),
        "{stderr}"
    );
    assert!(!refused.exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bind_writes_a_binding_weight_maps_and_a_coloured_glb() {
    let dir = scratch_dir("bind-cli");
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
    // The run with normals says how it compares with positions alone in the same run.
    let ratio: f64 = lines[2]
        .split("of_positions=")
        .nth(1)
        .and_then(|r| r.trim().parse().ok())
        .unwrap_or_else(|| panic!("no of_positions on the normals run: {}", lines[2]));
    let vps = |l: &str| -> f64 {
        l.split("vertices_per_second=")
            .nth(1)
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!(
        lines[2].contains("normals=true")
            && (ratio - vps(lines[2]) / vps(lines[0])).abs() < 1e-3 + 1e-2 * ratio,
        "{stdout}"
    );
    assert!(
        !lines[0].contains("of_positions") && !lines[1].contains("of_positions"),
        "{stdout}"
    );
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
    assert!(v["of_positions"].is_null(), "positions alone: {v}");
    let last: serde_json::Value = serde_json::from_str(stdout.lines().nth(2).unwrap()).unwrap();
    assert!(last["of_positions"].as_f64().unwrap() > 0.0, "{last}");
}

/// `bench --latency --json`: one object per case, positions alone then with normals, each a
/// median no larger than its 99th percentile.
#[test]
fn bench_latency_prints_one_object_per_case() {
    let (code, stdout, stderr) = markerskin(&[
        "bench",
        "--latency",
        "--vertices",
        "9000",
        "--frames",
        "20",
        "--cpu",
        "--json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let cases: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    assert_eq!(cases.len(), 2, "{stdout}");
    for (case, normals) in cases.iter().zip([false, true]) {
        assert_eq!(case["engine"], "cpu", "{case}");
        assert_eq!(case["V"], 9279, "{case}");
        assert_eq!(case["normals"], normals, "{case}");
        assert_eq!(case["frames"], 20, "{case}");
        let (median, p99) = (
            case["median_ms"].as_f64().unwrap(),
            case["p99_ms"].as_f64().unwrap(),
        );
        assert!(median > 0.0 && median <= p99, "{case}");
    }
}

#[test]
fn inspect_counts_zeros_as_missing_and_says_so_unless_kept() {
    let dir = scratch_dir("zeros");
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
