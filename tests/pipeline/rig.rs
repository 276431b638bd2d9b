//! Rigged faces (issue 22): a take solved for a rig's own blendshape weights, and a binding
//! fitted to the rig's targets. CI's rig is the embedded head with the synthetic motion's six
//! parts as morph targets, played by seeded random weight curves (seeds here differ from the
//! CLI's `fidelity --synthetic rig`, seed 1); facecap's own 52-shape rig and performance run
//! when `../shared/data` is beside the checkout.

use crate::command::scratch_dir;
use markerskin::bind::{BindOptions, Binding, Method};
use markerskin::experiment::chain::{prepare_markers, ChainOptions};
use markerskin::fidelity::score::{evaluate, FidelityOptions, FidelityReport};
use markerskin::fidelity::synthetic::{rig, rig_performance};
use markerskin::fidelity::{sample_take, take_scale};
use markerskin::markerset::{Correspondence, MarkerSet};
use markerskin::mesh::gltf_animation::load_morph_animation;
use markerskin::mesh::load_mesh;
use markerskin::rig::{solve_take, RestPose, RigBasis, SolveOptions};

use super::fidelity::{facecap, Case};

/// The embedded head as a six-target rig, played with curves of `seed`.
fn lee_rig(seed: u64) -> Case {
    let corr_path = crate::shared::repo("assets/correspondences/LeePerrySmith.toml");
    let corr = Correspondence::load(&corr_path).unwrap();
    let set = MarkerSet::resolve("animface41").unwrap();
    let mesh = load_mesh(&crate::shared::repo("assets/LeePerrySmith.glb"), None).unwrap();
    let rigged = rig(&mesh, &corr, &set).unwrap();
    let perf = rig_performance(&rigged, 120, 30.0, seed).unwrap();
    Case {
        perf,
        corr,
        corr_path,
        set,
    }
}

/// The sampled take carried through the marker half of the chain, as the tests' rig solves it.
fn markers(case: &Case) -> markerskin::experiment::chain::PreparedMarkers {
    let scale = take_scale(&case.perf.mesh, &case.corr);
    let take = sample_take(&case.perf, &case.corr, &case.set, scale).unwrap();
    let chain = ChainOptions {
        keep_take_as_is: true,
        ..ChainOptions::default()
    };
    prepare_markers(
        &case.perf.mesh,
        &take,
        &case.corr,
        &case.corr_path,
        &case.set,
        &chain,
    )
    .unwrap()
}

fn score(case: &Case, methods: &[Method], rest: RestPose) -> FidelityReport {
    let opts = FidelityOptions {
        methods: methods.to_vec(),
        amplify: vec![1.0],
        chain: ChainOptions::default(),
        with_head_motion: false,
        blendshapes: Some(SolveOptions {
            rest,
            ..SolveOptions::default()
        }),
    };
    evaluate(&case.perf, &case.corr, &case.corr_path, &case.set, &opts).unwrap()
}

fn overall(r: &FidelityReport, method: &str) -> f64 {
    let run = r.runs.iter().find(|x| x.method == method).unwrap();
    eprintln!(
        "{method}: overall {:.3} at markers {:.4} amplitude {:.3}",
        run.score.overall, run.score.at_markers, run.score.amplitude
    );
    run.score.overall
}

#[test]
fn a_take_of_a_rig_comes_back_as_its_weights_and_its_mesh() {
    let case = lee_rig(7);
    let r = score(&case, &[Method::Biharmonic, Method::Rig], RestPose::Neutral);
    let solved = overall(&r, "solve-blendshapes");
    let fitted = overall(&r, "rig");
    let geometric = overall(&r, "biharmonic");
    let b = r.blendshapes.as_ref().unwrap();
    for s in &b.shapes {
        eprintln!(
            "{}: reach {:.3} rms {:.4} (true {:.3})",
            s.name, s.reach, s.rms_error, s.rms_true
        );
        assert!(s.seen, "{} should be seen by the markers", s.name);
        assert!(
            s.rms_error < 0.02 * s.rms_true.max(0.1) + 0.01,
            "{}: {}",
            s.name,
            s.rms_error
        );
    }
    // The markers carry the whole rig here: the solve is near exact, the rig-fitted binding
    // several times better than the geometric one, which cannot know how the rig moves.
    assert!(solved < 0.02, "solve-blendshapes {solved}");
    assert!(
        fitted < 0.12 && fitted < 0.3 * geometric,
        "rig {fitted}, biharmonic {geometric}"
    );
}

#[test]
fn the_rest_pose_is_read_from_the_take_when_the_rest_frame_holds_an_expression() {
    // Frames 40… of the performance: the take's first frame is far from neutral.
    let mut case = lee_rig(3);
    let shapes = case.perf.mesh.morph_targets.len();
    case.perf.frames.drain(..40);
    case.perf.weights.as_mut().unwrap().drain(..40 * shapes);
    let neutral = score(&case, &[], RestPose::Neutral);
    let fitted = score(&case, &[], RestPose::FromTake);
    let (n, f) = (
        overall(&neutral, "solve-blendshapes"),
        overall(&fitted, "solve-blendshapes"),
    );
    let rest = &fitted.blendshapes.as_ref().unwrap().rest;
    let truth = &case.perf.weights.as_ref().unwrap()[..shapes];
    eprintln!("rest {rest:.3?}\ntrue {truth:.3?}");
    assert!(f < 0.5 * n && f < 0.2, "from-take {f}, neutral {n}");
}

#[test]
fn the_solver_keeps_every_weight_in_its_bounds_and_is_causal() {
    let case = lee_rig(5);
    let markers = markers(&case);
    let basis = RigBasis::of_markers(&case.perf.mesh, &markers.retarget).unwrap();
    let opts = SolveOptions::default();
    let whole = solve_take(&markers.take, &markers.retarget, &basis, &opts).unwrap();
    assert!(whole.weights.iter().all(|w| (0.0..=1.0).contains(w)));
    // The first 30 frames alone solve to what the whole take gave them: no look-ahead.
    let t = &markers.take;
    let first = markerskin::mocap::Take::new(
        t.labels.clone(),
        t.rate_hz,
        t.samples()[..30 * t.markers()].to_vec(),
    )
    .unwrap();
    let part = solve_take(&first, &markers.retarget, &basis, &opts).unwrap();
    assert_eq!(&whole.weights[..part.weights.len()], &part.weights[..]);
    // CSV: a header with every shape's name, one row per frame.
    let csv = whole.to_csv();
    assert!(
        csv.starts_with("frame,time_s,jawOpen,browRaise_L"),
        "{}",
        &csv[..80]
    );
    assert_eq!(csv.lines().count(), 1 + whole.frames());
}

#[test]
fn a_rig_fitted_binding_saves_and_loads_with_its_negative_weights() {
    let case = lee_rig(9);
    let markers = markers(&case);
    let mesh = &case.perf.mesh;
    let topo = markerskin::mesh::topology::Topology::new(mesh);
    let opts = BindOptions {
        method: Method::Rig,
        ..BindOptions::default()
    };
    let b = markerskin::bind::bind(mesh, &topo, &markers.retarget, &case.set, &opts).unwrap();
    assert!(
        b.report.notes.iter().any(|n| n.starts_with("rig: ")),
        "{:?}",
        b.report.notes
    );
    let dir = scratch_dir("rig");
    let path = dir.join("rig.bin");
    b.save(&path).unwrap();
    assert_eq!(Binding::load(&path).unwrap().influences, b.influences);
    // A mesh with no targets is refused by name.
    let plain = markerskin::defaults::default_scene("CheeksMoCap.trc", None).unwrap();
    let plain_topo = markerskin::mesh::topology::Topology::new(&plain.mesh);
    let err = markerskin::bind::bind(&plain.mesh, &plain_topo, &plain.retarget, &case.set, &opts)
        .unwrap_err();
    assert!(err.to_string().contains("morph targets"), "{err}");
    // What the library records: each stage the mesh it was made for.
    let hash = markerskin::mesh::content_hash(mesh);
    assert_eq!(markers.retarget.mesh_hash.as_deref(), Some(hash.as_str()));
    assert_eq!(b.mesh_hash.as_deref(), Some(hash.as_str()));
}

#[test]
fn facecaps_performance_comes_back_through_its_own_rig() {
    let Some(case) = facecap() else { return };
    let r = score(
        &case,
        &[Method::Biharmonic, Method::Rig],
        RestPose::FromTake,
    );
    let (solved, fitted, geometric) = (
        overall(&r, "solve-blendshapes"),
        overall(&r, "rig"),
        overall(&r, "biharmonic"),
    );
    let b = r.blendshapes.as_ref().unwrap();
    eprintln!(
        "weights: rms {:.3} seen, {:.3} unseen",
        b.rms_seen, b.rms_unseen
    );
    // Issue 22's targets: ≤ 0.12 through the solve, ≤ 0.13 through the fitted binding.
    assert!(solved <= 0.12, "solve-blendshapes {solved}");
    assert!(
        fitted <= 0.13 && fitted < geometric,
        "rig {fitted}, biharmonic {geometric}"
    );
    let unseen: Vec<&str> = b
        .shapes
        .iter()
        .filter(|s| !s.seen)
        .map(|s| s.name.as_str())
        .collect();
    assert_eq!(unseen, ["tongueOut"]);
}

fn markerskin(args: &[&str]) -> (i32, String) {
    let out = crate::command::markerskin()
        .args(args)
        .env("MARKERSKIN_REQUIRE_GPU", "0")
        .output()
        .unwrap();
    let (code, _, err) = crate::command::outcome(&out);
    (code, err)
}

#[test]
fn solve_blendshapes_writes_the_rig_back_with_its_curves_as_the_first_animation() {
    let case = lee_rig(11);
    let dir = scratch_dir("rig-solve");
    // The rig as a GLB: its targets as keys of the exporter's morph animation.
    let mesh = &case.perf.mesh;
    let keyed: Vec<[f32; 3]> = (0..mesh.morph_targets.len())
        .flat_map(|s| {
            let mut w = vec![0.0; mesh.morph_targets.len()];
            w[s] = 1.0;
            mesh.posed(&w)
        })
        .collect();
    let times: Vec<f32> = (0..mesh.morph_targets.len()).map(|s| s as f32).collect();
    let rig_path = dir.join("rig.glb");
    markerskin::export::glb::write_animated_glb(&rig_path, mesh, &keyed, &times).unwrap();
    let take_path = dir.join("rig_take.trc");
    let scale = take_scale(mesh, &case.corr);
    let take = sample_take(&case.perf, &case.corr, &case.set, scale).unwrap();
    markerskin::mocap::write_take(&take, &take_path).unwrap();
    let (out, csv, report) = (
        dir.join("solved.glb"),
        dir.join("curves.csv"),
        dir.join("report.json"),
    );
    let (code, err) = markerskin(&[
        "solve-blendshapes",
        "--mesh",
        rig_path.to_str().unwrap(),
        "--take",
        take_path.to_str().unwrap(),
        "--correspondence",
        case.corr_path.to_str().unwrap(),
        "--no-head-motion",
        "-o",
        out.to_str().unwrap(),
        "--curves",
        csv.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    // The mesh and its targets are the input's; the first animation is the solved curves, and
    // the input's own animation is still there.
    let (before, after) = (
        load_mesh(&rig_path, None).unwrap(),
        load_mesh(&out, None).unwrap(),
    );
    assert_eq!(before, after);
    let anim = load_morph_animation(&out, None).unwrap();
    assert_eq!(anim.frames(), take.frames());
    let (doc, _, _) = gltf::import(&out).unwrap();
    assert_eq!(doc.animations().count(), 2);
    let truth = case.perf.weights.as_ref().unwrap();
    let worst = anim
        .weights
        .iter()
        .zip(truth)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 0.05, "weights {worst} from the truth");
    let rows: Vec<Vec<f32>> = std::fs::read_to_string(&csv)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').skip(2).map(|x| x.parse().unwrap()).collect())
        .collect();
    for (f, row) in rows.iter().enumerate() {
        for (s, w) in row.iter().enumerate() {
            assert!((w - anim.weights[f * row.len() + s]).abs() < 1e-5);
        }
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(
        report["marker_residual"].as_array().unwrap().len(),
        take.frames()
    );
    // A mesh with no targets is refused in one line naming it.
    let (code, err) = markerskin(&[
        "solve-blendshapes",
        "--mesh",
        crate::shared::repo("assets/LeePerrySmith.glb")
            .to_str()
            .unwrap(),
        "--take",
        take_path.to_str().unwrap(),
        "--correspondence",
        case.corr_path.to_str().unwrap(),
        "-o",
        dir.join("none.glb").to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("LeePerrySmith.glb") && err.contains("no morph targets"),
        "{err}"
    );
    assert!(!dir.join("none.glb").exists());
}

#[test]
fn marker_noise_moves_the_solved_weights_little() {
    // 0.3 mm of Gaussian noise per axis on every sample, an optical system's typical jitter,
    // on the 0.25 m face the take is sampled at.
    let case = lee_rig(13);
    let clean = markers(&case);
    let mut rng = markerskin::clean::corrupt::Rng::new(13);
    let t = &clean.take;
    let noisy: Vec<[f64; 3]> = t
        .samples()
        .iter()
        .map(|p| p.map(|c| c + 3e-4 * rng.gaussian()))
        .collect();
    let noisy = markerskin::mocap::Take::new(t.labels.clone(), t.rate_hz, noisy).unwrap();
    let basis = RigBasis::of_markers(&case.perf.mesh, &clean.retarget).unwrap();
    let truth = case.perf.weights.as_ref().unwrap();
    let rms = |w: &[f32]| {
        let e: f64 = w
            .iter()
            .zip(truth)
            .map(|(a, b)| f64::from(a - b).powi(2))
            .sum();
        (e / w.len() as f64).sqrt()
    };
    for (smoothness, sparsity) in [(0.001, 0.0001), (0.01, 0.001)] {
        let opts = SolveOptions {
            smoothness,
            sparsity,
            ..SolveOptions::default()
        };
        let exact = solve_take(t, &clean.retarget, &basis, &opts).unwrap();
        let jittered = solve_take(&noisy, &clean.retarget, &basis, &opts).unwrap();
        let (e, n) = (rms(&exact.weights), rms(&jittered.weights));
        eprintln!(
            "smoothness {smoothness} sparsity {sparsity}: weights RMS {e:.4} clean, {n:.4} noisy"
        );
        assert!(n < 0.05, "noisy weights {n}");
    }
}
