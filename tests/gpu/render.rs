//! Stimulus rendering end to end through the CLI: the demo on the embedded data, experiment
//! batches (shards, resuming, a killed run), and the CPU fallback without an adapter.

use crate::command::fresh_dir;
use crate::common;

use std::path::{Path, PathBuf};
use std::process::Output;

fn markerskin(args: &[&str], env: &[(&str, Option<&str>)]) -> Output {
    let mut c = crate::command::markerskin();
    c.args(args);
    for (k, v) in env {
        match v {
            Some(v) => c.env(k, v),
            None => c.env_remove(k),
        };
    }
    c.output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Luminance spread, and the box of pixels unlike the corner (the background) as fractions of
/// the picture's width and height.
fn look(frame: &Path) -> (f64, f64, f64) {
    let img = image::open(frame).unwrap().to_rgb8();
    let bg = *img.get_pixel(0, 0);
    let lum: Vec<f64> = img
        .pixels()
        .map(|p| p.0.iter().map(|&c| c as f64).sum::<f64>() / 3.0)
        .collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let sd = (lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lum.len() as f64).sqrt();
    let (mut x0, mut x1, mut y0, mut y1) = (u32::MAX, 0, u32::MAX, 0);
    for (x, y, p) in img.enumerate_pixels() {
        if p.0.iter().zip(bg.0).any(|(a, b)| a.abs_diff(b) > 8) {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
    }
    let w = (x1.saturating_sub(x0) + 1) as f64 / img.width() as f64;
    let h = (y1.saturating_sub(y0) + 1) as f64 / img.height() as f64;
    (sd, w, h)
}

/// The manifest's rows, fields split as CSV does (quoted fields may hold commas).
fn manifest_rows(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let split = |line: &str| {
        let (mut fields, mut field, mut quoted) = (Vec::new(), String::new(), false);
        for c in line.chars() {
            match c {
                '"' => quoted = !quoted,
                ',' if !quoted => fields.push(std::mem::take(&mut field)),
                c => field.push(c),
            }
        }
        fields.push(field);
        fields
    };
    let mut lines = text.lines();
    assert_eq!(split(lines.next().unwrap()).len(), 20, "manifest columns");
    lines.map(split).collect()
}

#[test]
fn demo_renders_non_blank_frames_that_the_face_fills() {
    let dir = fresh_dir("demo");
    let out = markerskin(
        &[
            "demo",
            "-o",
            dir.to_str().unwrap(),
            "--seconds",
            "0.5",
            "--width",
            "640",
            "--height",
            "360",
        ],
        &[],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    for what in [
        "cleaned take",
        "stimulus",
        "contact sheet",
        "manifest",
        "animated glTF",
    ] {
        assert!(stdout.contains(what), "{stdout}");
    }
    let rows = manifest_rows(&dir.join("stimuli/manifest.csv"));
    assert_eq!(rows.len(), 1);
    let frames_dir = dir.join("stimuli").join(&rows[0][14]);
    let frames: Vec<PathBuf> = {
        let mut f: Vec<PathBuf> = std::fs::read_dir(&frames_dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        f.sort();
        f
    };
    assert_eq!(frames.len(), 15, "0.5 s at 30 frames/s");
    assert_eq!(rows[0][8], "15");
    for f in frames.iter().step_by(7) {
        let (sd, w, h) = look(f);
        eprintln!(
            "{}: luminance sd {sd:.1}, face box {:.0} % × {:.0} %",
            f.display(),
            w * 100.0,
            h * 100.0
        );
        assert!(sd > 10.0, "{} is blank", f.display());
        assert!(
            h > 0.9 && w > 0.3,
            "the face fills the frame: {w:.2} × {h:.2}"
        );
    }
    assert!(
        dir.join("stimuli").join(&rows[0][15]).is_file(),
        "contact sheet"
    );
    let glb = markerskin::mesh::load_mesh(&dir.join("CheeksMoCap.glb"), None).unwrap();
    assert_eq!(glb.morph_targets.len(), 15);
    std::fs::remove_dir_all(&dir).ok();
}

fn spec(dir: &Path, span: &str) -> PathBuf {
    common::four_stimulus_spec(dir, span, (160, 96))
}

#[test]
fn experiment_batches_shard_and_resume() {
    let dir = fresh_dir("batch");
    let spec = spec(&dir, "10.0, 10.3");
    let out = dir.join("out");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "render",
            "--experiment",
            spec.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = markerskin(&args, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let first = run(&["--shard", "1/2"]);
    assert!(first.contains("2 rendered"), "{first}");
    assert_eq!(manifest_rows(&out.join("manifest.csv")).len(), 2);
    let second = run(&["--shard", "2/2"]);
    assert!(second.contains("2 rendered, 0 already there"), "{second}");
    let rows = manifest_rows(&out.join("manifest.csv"));
    assert_eq!(rows.len(), 4, "both shards' stimuli");
    let ids: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
    assert!(
        ids.contains(&"lee_brows_biharmonic_amp1.50_wrinkles-off_head-on_morph-none"),
        "{ids:?}"
    );
    assert!(!out.join(".partial").exists());
    let record = out.join(ids[0]).join("stimulus.json");
    let stamp = std::fs::metadata(&record).unwrap().modified().unwrap();
    let again = run(&[]);
    assert!(again.contains("0 rendered, 4 already there"), "{again}");
    // The same files named by other paths are the same inputs.
    let text = std::fs::read_to_string(&spec).unwrap();
    std::fs::write(&spec, text.replace("/assets/", "/assets/../assets/")).unwrap();
    let same = run(&[]);
    assert!(same.contains("0 rendered, 4 already there"), "{same}");
    std::fs::write(&spec, text).unwrap();
    assert_eq!(
        std::fs::metadata(&record).unwrap().modified().unwrap(),
        stamp
    );
    // Wrinkles on and off differ; the checksums say so too.
    let sheet = |wrinkles: &str| {
        image::open(out.join(format!(
            "lee_brows_biharmonic_amp1.50_wrinkles-{wrinkles}_head-on_morph-none/contact_sheet.png"
        )))
        .unwrap()
        .to_rgb8()
    };
    assert_ne!(sheet("on"), sheet("off"));
    let sums: std::collections::HashSet<&str> = rows.iter().map(|r| r[18].as_str()).collect();
    assert_eq!(sums.len(), 4);
    // `--check` (issue 24): all four intact; then a frame corrupted by hand and a stimulus
    // deleted are both named, the exit code is 1 and the manifest lists what is left.
    let check = |code: i32| {
        let o = markerskin(
            &[
                "render",
                "--experiment",
                spec.to_str().unwrap(),
                "-o",
                out.to_str().unwrap(),
                "--check",
            ],
            &[],
        );
        assert_eq!(o.status.code(), Some(code), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    assert!(check(0).contains("4 of 4 stimuli finished and intact"));
    let frame = out.join(ids[1]).join("frames").join("frame_00001.png");
    let mut bytes = std::fs::read(&frame).unwrap();
    bytes[40] ^= 1;
    std::fs::write(&frame, bytes).unwrap();
    std::fs::remove_dir_all(out.join(ids[2])).unwrap();
    let said = check(1);
    assert!(said.contains(&format!("corrupt {}", ids[1])), "{said}");
    assert!(said.contains(&format!("missing {}", ids[2])), "{said}");
    assert_eq!(manifest_rows(&out.join("manifest.csv")).len(), 3);
    // A plain run reads the finished stimuli's frames too: the corrupt one is rendered again,
    // the missing one rendered, the two intact ones kept.
    let mended = run(&[]);
    assert!(mended.contains("2 rendered (1 again"), "{mended}");
    assert!(mended.contains("2 already there"), "{mended}");
    assert!(
        mended.contains(&format!("stimulus {} in", ids[1])) && mended.contains("is corrupt"),
        "{mended}"
    );
    assert!(check(0).contains("4 of 4 stimuli finished and intact"));
    // The same experiment at another size: what is there was rendered with other settings, so
    // `--check` calls it stale and a run renders it again instead of keeping it.
    common::four_stimulus_spec(&dir, "10.0, 10.3", (128, 80));
    let said = check(1);
    for id in &ids {
        assert!(said.contains(&format!("stale {id}")), "{said}");
    }
    let resized = run(&[]);
    assert!(resized.contains("4 rendered (4 again"), "{resized}");
    assert!(check(0).contains("4 of 4 stimuli finished and intact"));
    let rows = manifest_rows(&out.join("manifest.csv"));
    assert!(
        rows.iter().all(|r| r[11] == "128" && r[12] == "80"),
        "{rows:?}"
    );
    // A bad experiment is one line naming the file.
    std::fs::write(dir.join("bad.toml"), "name = \"x\"\nwidth = 3\n").unwrap();
    let bad = markerskin(
        &[
            "render",
            "--experiment",
            dir.join("bad.toml").to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(bad.status.code(), Some(2));
    assert_eq!(stderr(&bad).trim().lines().count(), 1, "{}", stderr(&bad));
    assert!(stderr(&bad).contains("bad.toml"), "{}", stderr(&bad));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_killed_render_leaves_no_stimulus_and_a_rerun_completes_it() {
    let dir = fresh_dir("kill");
    // Two seconds (60 frames): long enough to be killed after its third frame; the test takes
    // 6.3 s on lavapipe where eight seconds of stimulus took 26.7 s.
    let spec = spec(&dir, "0.0, 2.0");
    let out = dir.join("out");
    let mut child = crate::command::markerskin()
        .args([
            "render",
            "--experiment",
            spec.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--shard",
            "1/4",
        ])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let partial = out.join(".partial");
    let started = std::time::Instant::now();
    // Wait for frames to appear, then kill it mid-stimulus.
    loop {
        let frames = std::fs::read_dir(&partial)
            .ok()
            .and_then(|mut d| d.next())
            .and_then(|e| std::fs::read_dir(e.ok()?.path().join("frames")).ok())
            .map_or(0, |d| d.count());
        if frames >= 3 || started.elapsed().as_secs() > 300 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let id = "lee_brows_biharmonic_amp1.00_wrinkles-on_head-on_morph-none";
    assert!(!out.join(id).exists(), "a killed stimulus is not in place");
    let rows = if out.join("manifest.csv").exists() {
        manifest_rows(&out.join("manifest.csv"))
    } else {
        vec![]
    };
    assert!(rows.is_empty(), "{rows:?}");
    let o = markerskin(
        &[
            "render",
            "--experiment",
            spec.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--shard",
            "1/4",
        ],
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = manifest_rows(&out.join("manifest.csv"));
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0][0], id);
    assert_eq!(rows[0][8], "60");
    assert!(!partial.exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn without_an_adapter_rendering_falls_back_to_the_cpu_and_says_so() {
    let dir = fresh_dir("fallback");
    let out = dir.join("out");
    let o = markerskin(
        &[
            "render",
            "--mesh",
            "assets/LeePerrySmith.glb",
            "--take",
            "assets/takes/NoseMoCap.trc",
            "--correspondence",
            "assets/correspondences/LeePerrySmith.toml",
            "--seconds",
            "3,3.2",
            "--width",
            "200",
            "--height",
            "120",
            "--no-video",
            "-o",
            out.to_str().unwrap(),
        ],
        &[
            ("WGPU_ADAPTER_NAME", Some("no-such-adapter-anywhere")),
            ("MARKERSKIN_REQUIRE_GPU", None),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("using the CPU path"), "{}", stderr(&o));
    let rows = manifest_rows(&out.join("manifest.csv"));
    assert_eq!(rows[0][13], "cpu");
    let frame = out.join(&rows[0][14]).join("frame_00000.png");
    let (sd, _, h) = look(&frame);
    assert!(sd > 10.0 && h > 0.5, "sd {sd}, height {h}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_shipped_experiment_expands_to_its_design() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let exp = markerskin::experiment::Experiment::load(
        &root.join("assets/experiments/amplification.toml"),
    )
    .unwrap();
    let stimuli = exp.stimuli();
    assert_eq!(stimuli.len(), 30);
    assert!(
        exp.meshes[0].mesh.is_file(),
        "paths are relative to the file"
    );
    let ids: std::collections::HashSet<&str> = stimuli.iter().map(|s| s.id.as_str()).collect();
    assert_eq!(ids.len(), 30, "names are unique");
    let shard: Vec<usize> = (0..30)
        .filter(|&k| {
            "2/4"
                .parse::<markerskin::experiment::Shard>()
                .unwrap()
                .owns(k)
        })
        .collect();
    assert_eq!(shard, vec![1, 5, 9, 13, 17, 21, 25, 29]);
    assert!("0/4".parse::<markerskin::experiment::Shard>().is_err());
}

#[test]
fn an_experiment_carries_the_chain_knobs_and_saved_stages() {
    use markerskin::bind::Method;
    use markerskin::experiment::Experiment;
    let root = env!("CARGO_MANIFEST_DIR");
    let dir = fresh_dir("chain");
    let spec = |extra_mesh: &str, takes: usize, chain: &str| {
        let mut text = format!(
            "name = \"chain\"\n[[meshes]]\nname = \"lee\"\nmesh = \"{root}/assets/LeePerrySmith.glb\"\n\
             correspondence = \"{root}/assets/correspondences/LeePerrySmith.toml\"\n{extra_mesh}\n"
        );
        for t in 0..takes {
            text += &format!(
                "[[takes]]\nname = \"t{t}\"\ntake = \"{root}/assets/takes/EyebrowsMoCap.trc\"\n\
                 seconds = [10.0, 10.1]\n"
            );
        }
        text += &format!("{chain}\n[render]\nwidth = 48\nheight = 32\nvideo = false\n");
        text
    };
    // The knobs parse into the chain's options.
    let path = dir.join("spec.toml");
    let chain = "[chain]\nkernel = \"polynomial\"\nmode = \"thesis\"\nscaling = \"global\"\nk = 4";
    let e = Experiment::from_toml(&spec("", 1, chain), &path).unwrap();
    let o = e.chain.options(Method::Gauss);
    assert_eq!(o.bind.method, Method::Gauss);
    assert_eq!(o.bind.k, 4);
    assert_eq!(o.retarget.kernel.name(), "polynomial");
    assert_eq!(
        o.retarget.scaling,
        markerskin::retarget::motion::MotionScaling::Global
    );
    assert_eq!(e.stimuli()[0].method, Method::default());
    // Unknown knobs, and a retarget asked to serve two takes, are refused by field.
    let err = Experiment::from_toml(&spec("", 1, "[chain]\nsigma = 1"), &path).unwrap_err();
    assert!(err.to_string().contains("sigma"), "{err}");
    let err = Experiment::from_toml(&spec("retarget = \"R.json\"", 2, ""), &path).unwrap_err();
    assert!(err.to_string().contains("meshes[0].retarget"), "{err}");
    // `[chain]` knobs a saved stage would ignore are refused by field, as on the command line.
    let knob = |mesh: &str, chain: &str| {
        Experiment::from_toml(&spec(mesh, 1, chain), &path)
            .unwrap_err()
            .to_string()
    };
    let err = knob("retarget = \"R.json\"", "[chain]\nkernel = \"gaussian\"");
    assert!(
        err.contains("chain.kernel") && err.contains("meshes[0]"),
        "{err}"
    );
    let err = knob("binding = \"B.bin\"", "[chain]\nk = 4");
    assert!(
        err.contains("chain.k") && err.contains("saved binding"),
        "{err}"
    );
    let o = markerskin(
        &[
            "render",
            "--experiment",
            path.to_str().unwrap(),
            "--method",
            "gauss",
            "-o",
            "x",
        ],
        &[],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--method"), "{}", stderr(&o));

    // A saved natural-neighbour binding: refused for the default method, used when asked for.
    let bin = dir.join("B.bin");
    let r = dir.join("R.json");
    let run = |args: &[&str]| markerskin(args, &[("XDG_RUNTIME_DIR", Some("/tmp"))]);
    let o = run(&[
        "retarget",
        "--take",
        "assets/takes/EyebrowsMoCap.trc",
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--correspondence",
        "assets/correspondences/LeePerrySmith.toml",
        "-o",
        r.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&[
        "bind",
        "--mesh",
        "assets/LeePerrySmith.glb",
        "--retarget",
        r.to_str().unwrap(),
        "--method",
        "natural-neighbour",
        "-o",
        bin.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let saved = format!("binding = \"{}\"", bin.display());
    std::fs::write(&path, spec(&saved, 1, "")).unwrap();
    let out = dir.join("out");
    let o = run(&[
        "render",
        "--experiment",
        path.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--cpu",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("natural-neighbour") && err.contains("conditions.method"),
        "{err}"
    );
    std::fs::write(
        &path,
        spec(&saved, 1, "[conditions]\nmethod = [\"natural-neighbour\"]"),
    )
    .unwrap();
    let o = run(&[
        "render",
        "--experiment",
        path.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--cpu",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = manifest_rows(&out.join("manifest.csv"));
    assert_eq!(rows.len(), 1);
    assert!(rows[0][0].contains("natural-neighbour"), "{:?}", rows[0]);
    std::fs::remove_dir_all(&dir).ok();
}
