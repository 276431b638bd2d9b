//! `markerskin view` in a real window: under Xvfb (Debian's `xvfb-run`) on the adapter wgpu
//! finds, it plays a take, and the pictures it presented show the face, moving.

use crate::command::scratch_dir;
use std::path::Path;
use std::process::Command;

/// Whether `xvfb-run` is there; with MARKERSKIN_REQUIRE_GPU=1 its absence fails the test.
fn xvfb(what: &str) -> bool {
    let found = Command::new("xvfb-run").arg("--help").output().is_ok();
    if !found {
        assert!(
            !markerskin::gpu::gpu_required(),
            "MARKERSKIN_REQUIRE_GPU=1 but xvfb-run is not installed"
        );
        use std::io::Write;
        writeln!(std::io::stderr(), "SKIPPED {what}: no xvfb-run").ok();
    }
    found
}

/// Pixels of two pictures of one size that differ by more than 8 in a channel.
fn changed_pixels(a: &image::RgbImage, b: &image::RgbImage) -> usize {
    a.pixels()
        .zip(b.pixels())
        .filter(|(p, q)| p.0.iter().zip(q.0).any(|(x, y)| x.abs_diff(y) > 8))
        .count()
}

/// The picture presented as frame `after`, playing every take frame from 600.
fn screenshot(out: &Path, after: u32) -> String {
    screenshot_of(&[], out, after)
}

/// `screenshot` with `view` given `extra` arguments (a mesh, `--rig`).
fn screenshot_of(extra: &[&std::ffi::OsStr], out: &Path, after: u32) -> String {
    let run = crate::command::markerskin_under_xvfb()
        .arg("view")
        .args(extra)
        .args([
            "--every-frame",
            "--start",
            "600",
            "--width",
            "640",
            "--height",
            "360",
        ])
        .arg("--screenshot")
        .arg(out)
        .args(["--screenshot-after", &after.to_string()])
        .env("XDG_RUNTIME_DIR", "/tmp")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout).to_string();
    assert!(
        run.status.success(),
        "view: {}\n{stdout}",
        String::from_utf8_lossy(&run.stderr)
    );
    stdout
}

#[test]
fn view_plays_a_take_in_a_window_and_the_face_moves() {
    if !xvfb("view_plays_a_take_in_a_window_and_the_face_moves") {
        return;
    }
    let dir = scratch_dir("view");
    let (a, b) = (dir.join("first.png"), dir.join("later.png"));
    let said = screenshot(&a, 1);
    assert!(said.contains("take frame 600"), "{said}");
    let said = screenshot(&b, 40);
    assert!(said.contains("take frame 639"), "{said}");
    eprintln!("{said}");
    let (a, b) = (
        image::open(&a).unwrap().to_rgb8(),
        image::open(&b).unwrap().to_rgb8(),
    );
    assert_eq!(a.dimensions(), (640, 360));
    // The face fills a good part of the picture: pixels off the flat grey background.
    let background = *a.get_pixel(0, 0);
    let face = a.pixels().filter(|p| **p != background).count();
    assert!(face > 640 * 360 / 5, "{face} face pixels");
    let changed = changed_pixels(&a, &b);
    eprintln!("{face} face pixels, {changed} changed between take frames 600 and 639");
    assert!(
        changed > 500,
        "the face did not move: {changed} pixels changed"
    );
}

#[test]
fn view_without_a_display_exits_with_the_gpu_fault_code() {
    let run = crate::command::markerskin()
        .arg("view")
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env("XDG_RUNTIME_DIR", "/tmp")
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(3));
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("view: no window system"), "{err}");
}

#[test]
fn view_with_no_matching_adapter_exits_with_the_gpu_fault_code() {
    if !xvfb("view_with_no_matching_adapter_exits_with_the_gpu_fault_code") {
        return;
    }
    // A window system but no adapter of that name: a machine without a usable GPU.
    let run = crate::command::markerskin_under_xvfb()
        .arg("view")
        .env("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere")
        .env("XDG_RUNTIME_DIR", "/tmp")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(3), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("no-such-adapter-anywhere"), "{err}");
}

#[test]
fn view_live_shows_the_frames_a_stream_sends() {
    if !xvfb("view_live_shows_the_frames_a_stream_sends") {
        return;
    }
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("udp://127.0.0.1:{port}");
    let out = std::env::temp_dir().join(format!("markerskin-live-{}.png", std::process::id()));
    let viewer = crate::command::markerskin_under_xvfb()
        .args(["view", "--live", &url])
        .args(["--width", "640", "--height", "360", "--screenshot"])
        .arg(&out)
        // 150 frames (about 9 s on lavapipe at this size) inside the stream's 10 s: the
        // stream goes on after the viewer exits (datagrams to a closed port are not an error
        // for `send_to`), so the test lasts the stream, not 400 frames (24 s alone, 38 s beside
        // the other GPU tests, the binary's longest test).
        .args(["--screenshot-after", "150"])
        .env("XDG_RUNTIME_DIR", "/tmp")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The viewer prepares the chain and opens its window first: send for a while.
    let take = markerskin::defaults::asset("assets/takes/CheeksMoCap.trc");
    let sent = crate::command::markerskin()
        .args(["stream", take.to_str().unwrap(), "--to", &url])
        .args(["--rate", "60", "--first", "600", "--frames", "600"])
        .output()
        .unwrap();
    assert!(sent.status.success());
    let run = viewer.wait_with_output().unwrap();
    let said = String::from_utf8_lossy(&run.stdout).to_string();
    assert!(
        run.status.success(),
        "view --live: {}\n{said}",
        String::from_utf8_lossy(&run.stderr)
    );
    eprintln!("{said}");
    let received: u64 = said
        .split("live ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(received > 10, "frames shown from the stream: {said}");
    assert!(said.contains("malformed 0"), "{said}");
    let picture = image::open(&out).unwrap().to_rgb8();
    let background = *picture.get_pixel(0, 0);
    assert!(picture.pixels().filter(|p| **p != background).count() > 640 * 360 / 5);
    // The live frames moved the face: the same view still (amplify 0, no head motion) differs.
    let still = out.with_extension("still.png");
    let args: [&std::ffi::OsStr; 3] = [
        "--amplify".as_ref(),
        "0".as_ref(),
        "--no-head-motion".as_ref(),
    ];
    screenshot_of(&args, &still, 1);
    let still = image::open(&still).unwrap().to_rgb8();
    let changed = changed_pixels(&picture, &still);
    eprintln!("{changed} pixels changed between the live frame and the face held still");
    assert!(
        changed > 500,
        "the live frames did not move the face: {changed} pixels changed"
    );
}

#[test]
fn view_rig_plays_a_meshs_own_blendshapes() {
    if !xvfb("view_rig_plays_a_meshs_own_blendshapes") {
        return;
    }
    // The embedded head as a six-target rig, written as a GLB.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let corr_path = root.join("assets/correspondences/LeePerrySmith.toml");
    let corr = markerskin::markerset::Correspondence::load(&corr_path).unwrap();
    let set = markerskin::markerset::MarkerSet::resolve("animface41").unwrap();
    let mesh = markerskin::mesh::load_mesh(&root.join("assets/LeePerrySmith.glb"), None).unwrap();
    let rigged = markerskin::fidelity::synthetic::rig(&mesh, &corr, &set).unwrap();
    let shapes = rigged.morph_targets.len();
    let keyed: Vec<[f32; 3]> = (0..shapes)
        .flat_map(|s| {
            let mut w = vec![0.0; shapes];
            w[s] = 1.0;
            rigged.posed(&w)
        })
        .collect();
    let times: Vec<f32> = (0..shapes).map(|s| s as f32).collect();
    let dir = scratch_dir("view-rig");
    let rig_path = dir.join("rig.glb");
    markerskin::export::glb::write_animated_glb(&rig_path, &rigged, &keyed, &times).unwrap();
    let out = dir.join("rig.png");
    screenshot_of(
        &[
            "--rig".as_ref(),
            "--mesh".as_ref(),
            rig_path.as_os_str(),
            "--correspondence".as_ref(),
            corr_path.as_os_str(),
        ],
        &out,
        5,
    );
    let picture = image::open(&out).unwrap().to_rgb8();
    let background = *picture.get_pixel(0, 0);
    assert!(picture.pixels().filter(|p| **p != background).count() > 640 * 360 / 5);
    // The embedded head has no targets: refused, by name, in one line.
    let plain = crate::command::markerskin_under_xvfb()
        .args(["view", "--rig", "--width", "320", "--height", "180"])
        .env("XDG_RUNTIME_DIR", "/tmp")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&plain.stderr);
    assert_eq!(plain.status.code(), Some(2), "{err}");
    assert!(err.contains("no morph targets"), "{err}");
}
