//! The bad-input suite at the command line: damaged and degenerate real data through the whole
//! chain (`inspect`, `clean`, `animate`). Every case ends in exit 0 (with a warning where the
//! result had to be adapted) or exit 2 with one line naming the file; never a panic, and never
//! an output file from a failed run.

use crate::command::fresh_dir;
use std::path::{Path, PathBuf};

struct Case {
    dir: PathBuf,
}

impl Case {
    fn new(tag: &str) -> Case {
        let dir = fresh_dir(&format!("badcli-{tag}"));
        Case { dir }
    }
    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
    /// Runs markerskin; checks the contract and returns (exit code, stderr).
    fn run(&self, args: &[&str], names: &str, outputs: &[&Path]) -> (i32, String) {
        let o = crate::command::markerskin()
            .args(args)
            .env("MARKERSKIN_REQUIRE_GPU", "0")
            .output()
            .unwrap();
        let code = o.status.code().unwrap_or(-1);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(
            code == 0 || code == 2,
            "{args:?}: exit {code} (a panic is 101): {err}"
        );
        if code == 2 {
            // Warnings about what a reader read past may come first; the error is one line.
            let error_lines = err
                .trim()
                .lines()
                .filter(|l| !l.starts_with("warning: "))
                .count();
            assert_eq!(error_lines, 1, "{args:?}: one error line: {err}");
            assert!(
                err.contains(names),
                "{args:?}: the error names {names}: {err}"
            );
            for p in outputs {
                assert!(!p.exists(), "{args:?}: a failed run left {}", p.display());
            }
        }
        (code, err)
    }
}

/// The CheeksMoCap TRC with `edit` applied to its lines (header lines 0-4, a blank line, data
/// from line 6).
fn trc_with(edit: impl Fn(&mut Vec<String>)) -> String {
    let text =
        std::fs::read_to_string(crate::shared::repo("assets/takes/CheeksMoCap.trc")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    edit(&mut lines);
    lines.join("\n") + "\n"
}

fn animate(case: &Case, mesh: &str, take: &str, tag: &str) -> (i32, String) {
    let out = case.dir.join(format!("{tag}.glb"));
    let npy = case.dir.join(format!("{tag}.npy"));
    let args = [
        "animate",
        "--mesh",
        mesh,
        "--take",
        take,
        "--correspondence",
        "assets/correspondences/LeePerrySmith.toml",
        "--every",
        "200",
        "--cpu",
        "--no-wrinkles",
        "-o",
        out.to_str().unwrap(),
        "--positions",
        npy.to_str().unwrap(),
    ];
    let name = Path::new(if take.contains(tag) { take } else { mesh })
        .file_name()
        .unwrap()
        .to_str()
        .unwrap()
        .to_string();
    case.run(&args, &name, &[&out, &npy])
}

#[test]
fn damaged_takes_are_refused_or_repaired_through_the_chain() {
    let case = Case::new("takes");
    let lee = "assets/LeePerrySmith.glb";
    let cases: Vec<(&str, String)> = vec![
        // Header only: no frames.
        ("empty", trc_with(|l| l.truncate(6))),
        // One frame.
        ("one_frame", trc_with(|l| l.truncate(7))),
        // NaN and infinite coordinates in a few samples.
        (
            "nan_inf",
            trc_with(|l| {
                for (i, row) in l.iter_mut().enumerate().skip(6).step_by(97) {
                    let mut cells: Vec<String> = row.split('\t').map(String::from).collect();
                    cells[2 + (i % 40) * 3] = if i % 2 == 0 {
                        "NaN".into()
                    } else {
                        "inf".into()
                    };
                    *row = cells.join("\t");
                }
            }),
        ),
        // Two markers with the same label.
        (
            "duplicate_label",
            trc_with(|l| l[3] = l[3].replacen("ForeHead_L", "ForeHead_M", 1)),
        ),
        // A marker the set needs is missing entirely (its label renamed).
        (
            "missing_label",
            trc_with(|l| l[3] = l[3].replacen("NoseHead", "Unknown", 1)),
        ),
        // Every marker in one plane (z = 0).
        (
            "coplanar",
            trc_with(|l| {
                for row in l.iter_mut().skip(6) {
                    let mut cells: Vec<String> = row.split('\t').map(String::from).collect();
                    for c in (4..cells.len()).step_by(3) {
                        cells[c] = "0".into();
                    }
                    *row = cells.join("\t");
                }
            }),
        ),
    ];
    for (tag, text) in &cases {
        let path = case.write(&format!("{tag}.trc"), text);
        let p = path.to_str().unwrap();
        let (code, err) = case.run(&["inspect", p], &format!("{tag}.trc"), &[]);
        eprintln!("inspect {tag}: exit {code} {}", err.trim());
        let clean_out = case.dir.join(format!("{tag}_clean.trc"));
        let (code, err) = case.run(
            &[
                "clean",
                p,
                "--markerset",
                "animface41",
                "-o",
                clean_out.to_str().unwrap(),
            ],
            &format!("{tag}.trc"),
            &[&clean_out],
        );
        eprintln!(
            "clean {tag}: exit {code} {}",
            err.trim().lines().last().unwrap_or("")
        );
        let (code, err) = animate(&case, lee, p, tag);
        eprintln!(
            "animate {tag}: exit {code} {}",
            err.trim().lines().last().unwrap_or("")
        );
        if *tag == "empty" || *tag == "missing_label" || *tag == "duplicate_label" {
            assert_eq!(code, 2, "{tag} cannot animate: {err}");
        }
        if *tag == "duplicate_label" {
            assert!(err.contains("'ForeHead_M' labels markers 1 and 2"), "{err}");
        }
    }
    std::fs::remove_dir_all(&case.dir).ok();
}

/// LeePerrySmith's positions as OBJ (same vertex order, so the correspondence holds), without
/// UVs, with `extra` faces appended.
fn lee_obj(extra: &str, duplicate_vertex: bool) -> String {
    let mesh = markerskin::mesh::load_mesh(&crate::shared::repo("assets/LeePerrySmith.glb"), None)
        .unwrap();
    let mut s = String::new();
    for p in &mesh.positions {
        s.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
    }
    if duplicate_vertex {
        let p = mesh.positions[100];
        s.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
    }
    for t in &mesh.triangles {
        s.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    s + extra
}

/// A vertex at the midpoint of an edge at `marker`'s vertex of the embedded head, moved `lift`
/// of the way towards the triangle's third corner, and a triangle from the edge's ends through
/// it (OBJ lines after the head's): of no area at `lift` 0.
fn collinear_beside(marker: &str, lift: f32) -> String {
    let mesh = markerskin::mesh::load_mesh(&crate::shared::repo("assets/LeePerrySmith.glb"), None)
        .unwrap();
    let corr = markerskin::markerset::Correspondence::load(&crate::shared::repo(
        "assets/correspondences/LeePerrySmith.toml",
    ))
    .unwrap();
    let v = corr.vertices[marker];
    let t = mesh.triangles.iter().find(|t| t.contains(&v)).unwrap();
    let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
    let mid: Vec<f32> = (0..3)
        .map(|k| 0.5 * (a[k] + b[k]))
        .enumerate()
        .map(|(k, m)| m + lift * (c[k] - m))
        .collect();
    let n = mesh.vertex_count();
    format!(
        "v {} {} {}\nf {} {} {}\n",
        mid[0],
        mid[1],
        mid[2],
        t[0] + 1,
        n + 1,
        t[1] + 1
    )
}

#[test]
fn degenerate_meshes_animate_or_say_why() {
    let case = Case::new("meshes");
    let take = "assets/takes/NoseMoCap.trc";
    let cases = [
        ("no_uvs", lee_obj("", false)),
        // Zero-area triangles with a repeated corner.
        ("zero_area", lee_obj("f 1 1 2\nf 10 11 10\n", false)),
        // A collinear one on the face (corners at an edge's ends and its midpoint, a vertex of
        // its own): its cotangents have no bound, and the biharmonic binding skips it.
        (
            "collinear",
            lee_obj(&collinear_beside("Reye_Down", 0.0), false),
        ),
        // A sliver just off that line (its smallest angles 0.001°), as decimation leaves.
        (
            "sliver",
            lee_obj(&collinear_beside("Reye_Down", 1e-5), false),
        ),
        // The held-out sweep's sliver (2026-12-20): across the edge 4840–4858 beside the right
        // eye, through its midpoint as a text file rounds it (area 3.2e-6 of the edge squared).
        (
            "sliver_beside_the_eye",
            lee_obj("v -0.5880189 1.439792 1.395877\nf 4841 9280 4859\n", false),
        ),
        // A duplicated vertex used by a new triangle.
        ("duplicate_vertex", lee_obj("f 101 9280 102\n", true)),
        // A third triangle on an existing edge: non-manifold.
        ("non_manifold", lee_obj("f 1 2 300\n", false)),
    ];
    for (tag, text) in &cases {
        let path = case.write(&format!("{tag}.obj"), text);
        let p = path.to_str().unwrap();
        let (code, err) = case.run(&["inspect", p], &format!("{tag}.obj"), &[]);
        assert_eq!(code, 0, "{tag}: {err}");
        let (code, err) = animate(&case, p, take, tag);
        eprintln!(
            "animate {tag}: exit {code} {}",
            err.trim().lines().last().unwrap_or("")
        );
        assert_eq!(code, 0, "{tag} still animates: {err}");
    }
    std::fs::remove_dir_all(&case.dir).ok();
}

/// A marker the correspondence does not place, lifted 60 cm above the head in every frame: the
/// network puts it far off the surface, so it is left out of the binding with a warning and
/// the rest animates as before.
#[test]
fn a_marker_the_mesh_does_not_reach_is_left_out_with_a_warning() {
    let case = Case::new("reach");
    let take = trc_with(|l| {
        l.truncate(6 + 400);
        for row in l.iter_mut().skip(6) {
            let mut cells: Vec<String> = row.split('\t').map(String::from).collect();
            // ForeHead_M is the first marker: X, Y, Z in columns 2, 3, 4 (cm, Y up).
            let y: f64 = cells[3].parse().unwrap();
            cells[3] = format!("{:.6}", y + 60.0);
            *row = cells.join("\t");
        }
    });
    let take = case.write("lifted.trc", &take);
    let corr = std::fs::read_to_string(crate::shared::repo(
        "assets/correspondences/LeePerrySmith.toml",
    ))
    .unwrap()
    .lines()
    .filter(|l| !l.starts_with("ForeHead_M"))
    .map(|l| {
        l.replace(
            "\"LeePerrySmith.glb\"",
            "\"../../assets/LeePerrySmith.glb\"",
        )
    })
    .collect::<Vec<_>>()
    .join("\n");
    let corr = case.write("no_forehead_m.toml", &corr);
    let out = case.dir.join("lifted.glb");
    let (code, err) = case.run(
        &[
            "animate",
            "--mesh",
            "assets/LeePerrySmith.glb",
            "--take",
            take.to_str().unwrap(),
            "--correspondence",
            corr.to_str().unwrap(),
            "--every",
            "50",
            "--cpu",
            "--no-wrinkles",
            "-o",
            out.to_str().unwrap(),
        ],
        "lifted.trc",
        &[&out],
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("warning: marker 'ForeHead_M'") && err.contains("left out of the binding"),
        "{err}"
    );
    // 84 joints with every marker; one marker fewer is two joints fewer (its joint and its
    // static copy).
    assert!(err.contains("skinned, 82 joints"), "{err}");
    assert!(out.is_file());
    std::fs::remove_dir_all(&case.dir).ok();
}

#[test]
fn a_missing_file_is_named_once_with_the_reason_once() {
    let case = Case::new("missing");
    let gone = case.dir.join("gone.trc");
    let (code, err) = case.run(&["inspect", gone.to_str().unwrap()], "gone.trc", &[]);
    assert_eq!(code, 2, "{err}");
    // The operating system's reason, once: `Error::Io` shows it and keeps it as its source.
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
    // An output in folders not made yet is written (the writers make them); one where no file
    // can be made is refused before any work, leaving nothing.
    let fresh = case.dir.join("new/sub/child.glb");
    let morph = |out: &Path| {
        let args = [
            "morph",
            "assets/LeePerrySmith.glb",
            "--age-regression",
            "child",
            "-o",
            out.to_str().unwrap(),
        ];
        case.run(&args, "-o", &[])
    };
    let (code, err) = morph(&fresh);
    assert!(code == 0 && fresh.exists(), "{err}");
    let (code, err) = morph(Path::new("/proc/markerskin/child.glb"));
    assert_eq!(code, 2, "{err}");
    let (code, err) = morph(&case.dir.join("child.obj"));
    assert!(code == 2 && err.contains(".glb"), "{err}");
    // The viewer's correspondence needs its mesh, and says so before loading anything.
    // (clap's own message, with its usage lines).
    let o = crate::command::markerskin()
        .args(["view", "--correspondence", "x.toml"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--mesh"), "{err}");
}

/// Each stage's side outputs (reports, pictures, the marker to plot) are checked before the
/// work, so a bad one leaves no main output behind it; a picture not named .png is refused
/// rather than written as PNG under another name.
#[test]
fn stage_outputs_are_checked_before_the_work() {
    let case = Case::new("outputs");
    let path = |name: &str| case.dir.join(name);
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (clean, retarget, binding) = (path("CLEAN.trc"), path("R.json"), path("B.bin"));
    let take = "assets/takes/NoseMoCap.trc";
    let clean_args = |extra: &[&str]| {
        let mut a: Vec<String> = ["clean", take, "-o"].map(String::from).to_vec();
        a.push(s(&clean));
        a.extend(extra.iter().map(|x| x.to_string()));
        a
    };
    let run = |args: &[String], names: &str, outputs: &[&Path]| {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        case.run(&args, names, outputs)
    };
    for (extra, names) in [
        (vec!["--plot-marker", "NoSuch"], "--plot-marker NoSuch"),
        (vec!["--report", "/proc/markerskin/r.json"], "--report"),
        (vec!["--plot", "p.jpg"], "--plot"),
    ] {
        let (code, err) = run(&clean_args(&extra), names, &[&clean]);
        assert_eq!(code, 2, "{extra:?}: {err}");
    }
    let lee = "assets/LeePerrySmith.glb";
    let corr = "assets/correspondences/LeePerrySmith.toml";
    let retarget_args = |extra: &[&str]| {
        let mut a: Vec<String> = [
            "retarget",
            "--take",
            take,
            "--mesh",
            lee,
            "--correspondence",
            corr,
            "-o",
        ]
        .map(String::from)
        .to_vec();
        a.push(s(&retarget));
        a.extend(extra.iter().map(|x| x.to_string()));
        a
    };
    let (code, err) = run(
        &retarget_args(&["--picture", "/proc/markerskin/x.png"]),
        "--picture",
        &[&retarget],
    );
    assert_eq!(code, 2, "{err}");
    let (code, err) = run(&retarget_args(&[]), "", &[]);
    assert_eq!(code, 0, "{err}");
    let bind_args = [
        "bind".to_string(),
        "--mesh".into(),
        lee.into(),
        "--retarget".into(),
        s(&retarget),
        "-o".into(),
        s(&binding),
        "--report".into(),
        "/proc/markerskin/b.json".into(),
    ];
    let (code, err) = run(&bind_args, "--report", &[&binding]);
    assert_eq!(code, 2, "{err}");
    // More influences than markers would only pad the file with empty slots.
    let mut too_many = bind_args[..7].to_vec();
    too_many.extend(["-k".to_string(), "100".into()]);
    let (code, err) = run(&too_many, "-k 100", &[&binding]);
    assert_eq!(code, 2, "{err}");
    let grid = path("grid.jpg");
    let inspect = [
        "inspect".to_string(),
        lee.into(),
        "--grid-picture".into(),
        s(&grid),
    ];
    let (code, err) = run(&inspect, ".png", &[&grid]);
    assert_eq!(code, 2, "{err}");
}

/// A command stopped by SIGTERM while it writes an output ends with 128 + 15 and leaves
/// neither the output nor its temporary file (`.NAME.PID.tmp`, gigabytes for a long export).
#[cfg(unix)]
#[test]
fn a_killed_export_leaves_no_temporary_file() {
    let case = Case::new("killed");
    let npy = case.dir.join("k.npy");
    let mut child = crate::command::markerskin()
        .args([
            "animate",
            "--mesh",
            "assets/LeePerrySmith.glb",
            "--take",
            "assets/takes/CheeksMoCap.trc",
            "--correspondence",
            "assets/correspondences/LeePerrySmith.toml",
            "--subdivide-to",
            "40000",
            "--no-wrinkles",
            "--cpu",
            "-o",
            case.dir.join("k.glb").to_str().unwrap(),
            "--positions",
            npy.to_str().unwrap(),
        ])
        .env("MARKERSKIN_REQUIRE_GPU", "0")
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let temporary = || {
        std::fs::read_dir(&case.dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect::<Vec<_>>()
    };
    let started = std::time::Instant::now();
    while temporary().is_empty() && started.elapsed().as_secs() < 300 {
        assert!(
            child.try_wait().unwrap().is_none(),
            "it ended before writing"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(!temporary().is_empty(), "no output was being written");
    let killed = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(128 + 15), "{status:?}");
    assert!(temporary().is_empty(), "left {:?}", temporary());
    assert!(!npy.exists());
}

/// Numbers a run cannot honour are refused by name, not cut to what fits: a stream starting
/// past the take's end, a stimulus or demo longer than its take.
#[test]
fn spans_past_the_take_are_refused_not_cut() {
    let case = Case::new("spans");
    let take = "assets/takes/CheeksMoCap.trc";
    let (code, err) = case.run(
        &[
            "stream",
            take,
            "--to",
            "udp://127.0.0.1:9",
            "--first",
            "5000",
        ],
        "--first 5000",
        &[],
    );
    assert_eq!(code, 2, "{err}");
    let demo = case.dir.join("demo");
    let (code, err) = case.run(
        &["demo", "-o", demo.to_str().unwrap(), "--seconds", "1000"],
        "--seconds 1000",
        &[&demo.join("CheeksMoCap_clean.trc")],
    );
    assert_eq!(code, 2, "{err}");
    // Refused with the spec, before the batch makes its folder.
    let out = case.dir.join("render");
    let o = crate::command::markerskin()
        .args([
            "render",
            "--mesh",
            "assets/LeePerrySmith.glb",
            "--take",
            take,
            "--correspondence",
            "assets/correspondences/LeePerrySmith.toml",
            "--seconds",
            "24,30",
            "--width",
            "32",
            "--height",
            "24",
            "--cpu",
            "-o",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("takes[0].seconds: the span ends at 30 s"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
}

/// One marker of CheeksMoCap thrown 30 cm off for three frames: cleaning takes the three
/// samples out as spikes and fills them near the truth; and a body take cleaned against the face
/// reference is refused rather than named after face markers.
#[test]
fn spikes_are_taken_out_and_a_take_of_another_set_is_refused() {
    use markerskin::clean::{clean_take, label::Reference, CleanOptions};
    use markerskin::mocap::{read_take, Provenance};
    let truth = read_take(&crate::shared::repo("assets/takes/CheeksMoCap.trc")).unwrap();
    let set = markerskin::markerset::MarkerSet::resolve("animface41").unwrap();
    let m = truth.marker_index("Mouth_Up").unwrap();
    let mut raw = truth.clone();
    for f in 600..603 {
        let mut p = raw.position(f, m);
        p[1] += 0.3;
        raw.set(f, m, Some(p), Provenance::Measured);
    }
    let opts = CleanOptions {
        lowpass: None,
        remove_head_motion: false,
        ..CleanOptions::default()
    };
    let clean = clean_take(&raw, &set, None, &opts).unwrap();
    let spikes: Vec<usize> = clean.report.spikes.spikes.iter().map(|s| s.frame).collect();
    assert_eq!(spikes, vec![600, 601, 602]);
    let worst = (600..603)
        .map(|f| {
            let (a, b) = (clean.take.position(f, m), truth.position(f, m));
            (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>().sqrt()
        })
        .fold(0.0, f64::max);
    assert!(worst < 2e-3, "filled {worst} m from the truth");
    // As shipped, nothing is taken out.
    let clean = clean_take(&truth, &set, None, &opts).unwrap();
    assert!(clean.report.spikes.spikes.is_empty());

    let reference = Reference::from_take_frame(&truth, 0).unwrap();
    let body = read_take(&crate::shared::repo("tests/data/c3d/Vicon.c3d")).unwrap();
    let err = clean_take(&body, &set, Some(&reference), &CleanOptions::default())
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        err.contains("reference") && err.contains("marker set"),
        "{err}"
    );
}
