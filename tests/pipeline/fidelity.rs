//! Fidelity (issue 17): a performance with known truth, sampled at the correspondence vertices
//! and projected back onto the same mesh through the chain, must come back as it went in.
//! CI's case is the embedded head with a synthetic jaw/brow/smile performance; the facecap
//! head's own recorded blendshape performance runs when `../shared/data` is beside the checkout.

use crate::command::scratch_dir;
use markerskin::bind::Method;
use markerskin::experiment::chain::{prepare, ChainOptions};
use markerskin::fidelity::score::{
    evaluate, head_pose_error, FidelityOptions, FidelityReport, Run, Score,
};
use markerskin::fidelity::synthetic::{jaw_hinge, performance, with_lower_teeth, Motion};
use markerskin::fidelity::Performance;
use markerskin::markerset::{Correspondence, MarkerSet};
use markerskin::mesh::gltf_animation::load_morph_animation;
use markerskin::mesh::load_mesh;
use markerskin::retarget::motion::MotionScaling;
use std::path::PathBuf;

/// A performance with its correspondence (shared with the rig tests).
pub(crate) struct Case {
    pub(crate) perf: Performance,
    pub(crate) corr: Correspondence,
    pub(crate) corr_path: PathBuf,
    pub(crate) set: MarkerSet,
}

fn lee(motion: &Motion) -> Case {
    lee_with(motion, false)
}

/// The embedded head, with a lower-teeth part inside its mouth when `teeth`.
fn lee_with(motion: &Motion, teeth: bool) -> Case {
    let corr_path = crate::shared::repo("assets/correspondences/LeePerrySmith.toml");
    let corr = Correspondence::load(&corr_path).unwrap();
    let set = MarkerSet::resolve("animface41").unwrap();
    let mut mesh = load_mesh(&crate::shared::repo("assets/LeePerrySmith.glb"), None).unwrap();
    if teeth {
        mesh = with_lower_teeth(&mesh, &corr, &set).unwrap();
    }
    let perf = performance(&mesh, &corr, &set, motion).unwrap();
    Case {
        perf,
        corr,
        corr_path,
        set,
    }
}

pub(crate) fn facecap() -> Option<Case> {
    let mesh_path = crate::shared::shared_data("meshes/facecap/facecap_decoded.glb")?;
    let corr_path = crate::shared::repo("assets/correspondences/facecap_head.toml");
    let corr = Correspondence::load(&corr_path).unwrap();
    let set = MarkerSet::resolve("animface41").unwrap();
    let mesh = load_mesh(&mesh_path, corr.mesh_node.as_deref()).unwrap();
    let anim = load_morph_animation(&mesh_path, corr.mesh_node.as_deref()).unwrap();
    let perf = Performance::from_morph_animation(mesh, &anim).unwrap();
    Some(Case {
        perf,
        corr,
        corr_path,
        set,
    })
}

fn score(case: &Case, methods: &[Method], chain: ChainOptions) -> FidelityReport {
    let opts = FidelityOptions {
        methods: methods.to_vec(),
        amplify: vec![1.0],
        chain,
        with_head_motion: false,
        blendshapes: None,
    };
    evaluate(&case.perf, &case.corr, &case.corr_path, &case.set, &opts).unwrap()
}

fn run(r: &FidelityReport, method: Method) -> &Run {
    r.runs.iter().find(|x| x.method == method.name()).unwrap()
}

fn print(r: &FidelityReport) {
    for x in &r.runs {
        let s = &x.score;
        eprintln!(
            "{:<18} overall {:.3} skin {:.3} apart {:?} markers {:.4} amplitude {:.3} lips {:?}",
            x.method, s.overall, s.skin, s.apart, s.at_markers, s.amplitude, s.lips_open
        );
    }
}

#[test]
fn the_default_chain_reproduces_the_synthetic_performance_on_the_embedded_head() {
    let case = lee(&Motion::JAW_BROWS_SMILE);
    let r = score(&case, &Method::ALL, ChainOptions::default());
    print(&r);
    let default = run(&r, Method::Biharmonic);
    let s = &default.score;
    // Identity: a take sampled from the mesh moves every marker vertex as the marker moved.
    assert!(s.at_markers <= 0.01, "at the markers {}", s.at_markers);
    // The lips part: the upper lip stays while the jaw opens.
    assert!(s.lips_open.unwrap() <= 0.1, "lips open {:?}", s.lips_open);
    assert!(s.overall <= 0.5, "overall {}", s.overall);
    for m in [
        Method::NaturalNeighbour,
        Method::Gauss,
        Method::GaussVoronoi,
    ] {
        let other = &run(&r, m).score;
        assert!(
            s.overall < other.overall,
            "biharmonic {} is not better than {} {}",
            s.overall,
            m.name(),
            other.overall
        );
    }
}

impl Case {
    /// The same correspondence and marker set with another performance.
    fn with(&self, perf: Performance) -> Case {
        Case {
            perf,
            corr: self.corr.clone(),
            corr_path: self.corr_path.clone(),
            set: self.set.clone(),
        }
    }
}

/// The default chain's score on `case`.
fn biharmonic(case: &Case) -> Score {
    score(case, &[Method::Biharmonic], ChainOptions::default())
        .runs
        .remove(0)
        .score
}

/// `case` with its mesh and every frame of its truth moved by `x` (normals by `turn`).
fn moved(case: &Case, x: impl Fn(glam::Vec3) -> glam::Vec3, turn: glam::Mat3) -> Case {
    let mut perf = case.perf.clone();
    let map = |p: &mut [f32; 3]| *p = x(glam::Vec3::from(*p)).to_array();
    perf.mesh.positions.iter_mut().for_each(map);
    perf.frames.iter_mut().flatten().for_each(map);
    if let Some(normals) = perf.mesh.normals.as_mut() {
        for n in normals {
            *n = (turn * glam::Vec3::from(*n)).to_array();
        }
    }
    case.with(perf)
}

#[test]
fn the_score_depends_on_neither_the_heads_units_nor_its_placement_nor_its_resolution() {
    // Checks on heads no constant was chosen on: the same head and performance a hundred times
    // larger, turned 35° and tipped 20° off the axes, and subdivided to four times the vertices
    // (the synthetic field is defined in space, so its truth holds on any mesh of the head).
    let case = lee(&Motion::JAW_BROWS_SMILE);
    let base = biharmonic(&case);
    let turn = glam::Mat3::from_rotation_y(0.61) * glam::Mat3::from_rotation_x(0.35);
    let offset = glam::Vec3::new(40.0, -25.0, 10.0);
    let placed = biharmonic(&moved(&case, |p| turn * p * 100.0 + offset, turn));
    let mesh = markerskin::mesh::subdivide::subdivide_uniform(&case.perf.mesh, 2);
    let fine = performance(&mesh, &case.corr, &case.set, &Motion::JAW_BROWS_SMILE).unwrap();
    let fine = biharmonic(&case.with(fine));
    eprintln!(
        "overall / at the markers / lips: as shipped {:.4} / {:.4} / {:?}, scaled and turned \
         {:.4} / {:.4} / {:?}, subdivided to {} vertices {:.4} / {:.4} / {:?}",
        base.overall,
        base.at_markers,
        base.lips_open,
        placed.overall,
        placed.at_markers,
        placed.lips_open,
        mesh.vertex_count(),
        fine.overall,
        fine.at_markers,
        fine.lips_open
    );
    assert!(
        (placed.overall - base.overall).abs() < 1e-3,
        "placed {placed:?}"
    );
    assert!(
        (placed.at_markers - base.at_markers).abs() < 1e-3,
        "placed {placed:?}"
    );
    assert!(
        (fine.overall - base.overall).abs() < 0.01,
        "subdivided {fine:?}"
    );
    assert!(fine.at_markers <= 0.01, "subdivided {fine:?}");
    assert!(fine.lips_open.unwrap() <= 0.1, "subdivided {fine:?}");
}

#[test]
fn similarity_scaling_keeps_identity_when_the_rest_frame_holds_an_expression() {
    // Start the take mid-expression (jaw half open, brows up): the rest frame is not the bind
    // pose, as in facecap's performance.
    let mut case = lee(&Motion::JAW_BROWS_SMILE);
    case.perf.frames.drain(..12);
    let mut chain = ChainOptions::default();
    let similarity = score(&case, &[Method::Biharmonic], chain.clone());
    chain.retarget.scaling = MotionScaling::Regions;
    let regions = score(&case, &[Method::Biharmonic], chain);
    let (s, g) = (
        similarity.runs[0].score.at_markers,
        regions.runs[0].score.at_markers,
    );
    eprintln!("at the markers: similarity {s:.4}, region boxes {g:.4}");
    assert!(s <= 0.01, "similarity {s}");
    assert!(
        s < g,
        "similarity {s} is not better than the region boxes {g}"
    );
}

#[test]
fn the_facecap_performance_comes_back_on_its_own_head() {
    let Some(case) = facecap() else { return };
    let r = score(
        &case,
        &[Method::Biharmonic, Method::NaturalNeighbour],
        ChainOptions::default(),
    );
    print(&r);
    let s = &run(&r, Method::Biharmonic).score;
    assert!(s.at_markers <= 0.01, "at the markers {}", s.at_markers);
    assert!(s.skin <= 0.25, "on the skin {}", s.skin);
    // The teeth and gums (half the motion, no marker on them) follow the jaw hinge.
    assert!(s.overall <= 0.25, "overall {}", s.overall);
    assert!(s.apart.unwrap() <= 0.3, "apart from the skin {:?}", s.apart);
    assert!(s.lips_open.unwrap() <= 0.1, "lips open {:?}", s.lips_open);
    let nn = &run(&r, Method::NaturalNeighbour).score;
    assert!(s.overall < nn.overall, "{} vs {}", s.overall, nn.overall);
    for region in ["mouth", "chin", "cheeks", "nose"] {
        assert!(
            s.regions[region].error <= 0.5,
            "{region} {:?}",
            s.regions[region]
        );
    }
}

#[test]
fn each_of_facecaps_targets_alone_is_scored_on_its_own() {
    // A performance no constant was chosen on: the head's 52 shapes one at a time. What the
    // markers see comes back (the skin, the lips, the jaw's opening); what a one-degree hinge
    // cannot carry (the jaw pushed forward or sideways, the lips closed over an open jaw's
    // teeth) is where the error is.
    let Some(recorded) = facecap() else { return };
    let perf =
        markerskin::fidelity::synthetic::targets_in_turn(&recorded.perf.mesh, 30.0, 1.0).unwrap();
    assert_eq!(perf.segments.len(), 52);
    let case = recorded.with(perf);
    let r = score(&case, &[Method::Biharmonic], ChainOptions::default());
    print(&r);
    let s = &run(&r, Method::Biharmonic).score;
    let seg = |name: &str| s.segments.iter().find(|g| g.name == name).unwrap();
    for g in &s.segments {
        eprintln!(
            "{:<20} {:?} ({:.1} %)",
            g.name,
            g.error,
            100.0 * g.share_of_motion
        );
    }
    let error = |name: &str| seg(name).error.unwrap();
    let share: f64 = s.segments.iter().map(|g| g.share_of_motion).sum();
    assert!(
        (share - 1.0).abs() < 1e-9,
        "the spans hold all the motion: {share}"
    );
    assert!(s.at_markers <= 0.01, "at the markers {}", s.at_markers);
    assert!(s.skin <= 0.3, "on the skin {}", s.skin);
    assert!(s.lips_open.unwrap() <= 0.1, "lips open {:?}", s.lips_open);
    assert!(error("jawOpen") <= 0.35, "{:?}", seg("jawOpen"));
    for shape in [
        "mouthSmile_L",
        "mouthFunnel",
        "mouthLeft",
        "cheekPuff",
        "browInnerUp",
    ] {
        assert!(error(shape) <= 0.6, "{:?}", seg(shape));
    }
    // 0.445 on 2026-12-21, most of it on the teeth under jawForward, jawLeft, jawRight and
    // mouthClose (README, "Fidelity").
    assert!(s.overall <= 0.5, "overall {}", s.overall);
    assert!(seg("tongueOut").error.is_none(), "{:?}", seg("tongueOut"));
}

#[test]
fn teeth_no_marker_reaches_follow_the_jaw_hinge() {
    let case = lee_with(&Motion::JAW_BROWS_SMILE, true);
    let plain = lee(&Motion::JAW_BROWS_SMILE);
    let chain = ChainOptions::default();
    let p = prepare(
        case.perf.mesh.clone(),
        &sample(&case),
        &case.corr,
        &case.corr_path,
        &case.set,
        &ChainOptions {
            keep_take_as_is: true,
            ..chain.clone()
        },
    )
    .unwrap();
    let teeth = plain.perf.mesh.vertex_count()..case.perf.mesh.vertex_count();
    let names = &p.binding.marker_names;
    assert!(names.iter().any(|n| n == "Jaw_A"), "{names:?}");
    assert!(p.binding.report.notes.iter().any(|n| n.starts_with("jaw:")));
    // Every tooth hangs on the jaw's three virtual markers alone, weights summing to 1, and
    // the hinge's displacement field is what they carry.
    let inf = &p.binding.influences;
    let batch = p.frame_batch(&[0, 30]).unwrap();
    let jaw = p.retarget.jaw.as_ref().unwrap();
    for v in teeth.clone() {
        let slots = v * inf.k..(v + 1) * inf.k;
        let sum: f32 = inf.weights[slots.clone()].iter().sum();
        assert!((sum - 1.0).abs() < 1e-5, "vertex {v}: {sum}");
        for s in slots.filter(|&s| inf.weights[s] > 0.0) {
            assert!(names[inf.markers[s] as usize].starts_with("Jaw_"));
        }
    }
    let m = batch.markers;
    let moved: Vec<[f32; 3]> = (0..m).map(|i| batch.deltas[m + i]).collect();
    assert!(moved.iter().any(|d| d[1] != 0.0), "frame 30 opens the jaw");
    assert!(jaw.drivers.iter().any(|d| d == "Chin"));
    let r = score(&case, &[Method::Biharmonic], chain.clone());
    let without = score(&plain, &[Method::Biharmonic], chain);
    print(&r);
    let (s, w) = (&r.runs[0].score, &without.runs[0].score);
    // The synthetic jaw turns about its own hinge (at the nose's height), not the one the
    // chain places from the markers, so this is the hinge's error where it is misplaced.
    assert!(s.apart.unwrap() <= 0.45, "teeth {:?}", s.apart);
    assert!(
        s.overall <= w.overall + 0.01,
        "{} vs {}",
        s.overall,
        w.overall
    );
    assert!(w.apart.is_none());
}

#[test]
fn a_correspondence_can_place_the_jaw_hinge() {
    // The synthetic jaw turns about its own hinge; named in the correspondence, the chain's
    // hinge is that one.
    let mut case = lee_with(&Motion::JAW_BROWS_SMILE, true);
    let placed = score(&case, &[Method::Biharmonic], ChainOptions::default());
    let hinge = jaw_hinge(&case.perf.mesh, &case.corr, &case.set).unwrap();
    case.corr.jaw_hinge = Some(hinge.to_array());
    let named = score(&case, &[Method::Biharmonic], ChainOptions::default());
    let (a, b) = (
        placed.runs[0].score.apart.unwrap(),
        named.runs[0].score.apart.unwrap(),
    );
    eprintln!("teeth: hinge placed from the markers {a:.3}, named in the correspondence {b:.3}");
    assert!(b < 0.75 * a, "{b} vs {a}");
}

fn sample(case: &Case) -> markerskin::mocap::Take {
    let scale = markerskin::fidelity::take_scale(&case.perf.mesh, &case.corr);
    markerskin::fidelity::sample_take(&case.perf, &case.corr, &case.set, scale).unwrap()
}

#[test]
fn a_morph_target_glb_written_by_the_exporter_reads_back_as_its_animation() {
    let mesh = load_mesh(&crate::shared::repo("assets/LeePerrySmith.glb"), None).unwrap();
    let v = mesh.vertex_count();
    let keys = 3;
    let positions: Vec<[f32; 3]> = (0..keys)
        .flat_map(|k| {
            mesh.positions
                .iter()
                .map(move |p| [p[0], p[1] + 0.01 * k as f32, p[2]])
        })
        .collect();
    let dir = scratch_dir("fidelity");
    let path = dir.join("morph.glb");
    markerskin::export::glb::write_animated_glb(&path, &mesh, &positions, &[0.0, 0.5, 1.0])
        .unwrap();
    let loaded = load_mesh(&path, None).unwrap();
    let anim = load_morph_animation(&path, None).unwrap();
    assert_eq!(anim.frames(), keys);
    assert!((anim.rate_hz() - 2.0).abs() < 1e-6);
    for k in 0..keys {
        let got = anim.positions(&loaded, k);
        let worst = got
            .iter()
            .zip(&positions[k * v..(k + 1) * v])
            .map(|(a, b)| (0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0f32, f32::max))
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "key {k}: {worst}");
    }
    // A mesh with no morph-weight animation is refused by name.
    let err =
        load_morph_animation(&crate::shared::repo("assets/LeePerrySmith.glb"), None).unwrap_err();
    assert!(err.to_string().contains("LeePerrySmith.glb"), "{err}");
}

/// The binding's notes on the mouth and both eyes.
fn opening_notes(case: &Case) -> Vec<String> {
    let p = prepare(
        case.perf.mesh.clone(),
        &sample(case),
        &case.corr,
        &case.corr_path,
        &case.set,
        &ChainOptions {
            keep_take_as_is: true,
            ..ChainOptions::default()
        },
    )
    .unwrap();
    p.binding
        .report
        .notes
        .into_iter()
        .filter(|n| {
            ["mouth:", "left eye:", "right eye:"]
                .iter()
                .any(|s| n.starts_with(s))
        })
        .collect()
}

#[test]
fn only_the_skins_own_holes_open_the_mouth_and_the_eyes() {
    // The teeth's rim lies just behind the closed lips: it must not pass for a mouth opening,
    // or the lips are left joined.
    let notes = opening_notes(&lee_with(&Motion::JAW_BROWS_SMILE, true));
    eprintln!("{notes:#?}");
    assert_eq!(notes.len(), 3);
    assert!(notes.iter().all(|n| n.contains("cut along")), "{notes:?}");
    // facecap's eyes are open holes: cut along the corners as well, the path between them
    // runs into the socket and joined its lower rim to the upper lid (eyes 0.83, eyelids 0.52).
    let Some(case) = facecap() else { return };
    let notes = opening_notes(&case);
    eprintln!("{notes:#?}");
    for eye in ["left eye:", "right eye:"] {
        let n = notes.iter().find(|n| n.starts_with(eye)).unwrap();
        assert!(n.contains("hole of"), "{n}");
    }
    let r = score(&case, &[Method::Biharmonic], ChainOptions::default());
    let s = &r.runs[0].score;
    for region in ["eyelids", "brows"] {
        assert!(
            s.regions[region].error <= 0.5,
            "{region} {:?}",
            s.regions[region]
        );
    }
    assert!(s.skin <= 0.2, "on the skin {}", s.skin);
}

#[test]
fn the_scalp_above_the_top_markers_stays_on_the_skull() {
    // Above the highest forehead marker the fields reach 2 marker spacings, not 6: the
    // synthetic brows and facecap's rig both leave the scalp there still (forehead 0.45 and
    // 0.53 when the shorter reach began at the brows' mean height with 4).
    let r = score(
        &lee(&Motion::JAW_BROWS_SMILE),
        &[Method::Biharmonic],
        ChainOptions::default(),
    );
    let s = &r.runs[0].score;
    eprintln!("embedded head {:?}", s.regions["forehead"]);
    assert!(
        s.regions["forehead"].error <= 0.3,
        "{:?}",
        s.regions["forehead"]
    );
    assert!(s.regions["brows"].error <= 0.4, "{:?}", s.regions["brows"]);
    let Some(case) = facecap() else { return };
    let r = score(&case, &[Method::Biharmonic], ChainOptions::default());
    let s = &r.runs[0].score;
    eprintln!("facecap {:?}", s.regions["forehead"]);
    assert!(
        s.regions["forehead"].error <= 0.45,
        "{:?}",
        s.regions["forehead"]
    );
}

#[test]
fn a_brow_lifting_the_forehead_markers_moves_the_head_less_when_weighted_by_rigidity() {
    use markerskin::clean::rigid::estimate_head_motion;
    use markerskin::clean::rigidity::estimate_head_motion_by_rigidity;
    let case = lee(&Motion::ASYMMETRIC);
    let take = sample(&case);
    let rigid = markerskin::clean::rigid_indices(&take, &case.set).unwrap();
    // The performance has no head motion: all the estimated motion is error.
    let error = |t: &markerskin::clean::rigid::HeadTrack| head_pose_error(t, &take).unwrap();
    let plain = error(&estimate_head_motion(&take, &rigid, 0).unwrap()).rms_shift_mm;
    let (track, rigidity) = estimate_head_motion_by_rigidity(&take, &rigid, 0).unwrap();
    let weighted = error(&track).rms_shift_mm;
    eprintln!("plain {plain:.3} mm, weighted {weighted:.3} mm, {rigidity:?}");
    // Measured 1.79 against 1.89 mm: this performance's smooth fields move all six rigid
    // markers together as well, which no weighting tells from the head's motion; facecap's rig
    // (the test below) moves them apart, and there the weighting gains more.
    assert!(weighted < 0.97 * plain, "{weighted} mm against {plain} mm");
}

#[test]
fn facecaps_performance_with_its_head_motion_estimated_and_put_back() {
    let Some(case) = facecap() else { return };
    let opts = FidelityOptions {
        methods: vec![Method::Biharmonic],
        amplify: vec![1.0],
        chain: ChainOptions::default(),
        with_head_motion: true,
        blendshapes: None,
    };
    let r = evaluate(&case.perf, &case.corr, &case.corr_path, &case.set, &opts).unwrap();
    let run = r.runs.iter().find(|x| x.head_motion).unwrap();
    let (on, pose) = (&run.score, run.head_pose.as_ref().unwrap());
    eprintln!(
        "head on: overall {:.4} skin {:.4}, {pose:?}",
        on.overall, on.skin
    );
    // Measured 0.234 overall, 0.210 on the skin, the head turned 0.85° on average where the
    // performance has none (the plain fit of the rigid markers: 0.259, 0.246 and 1.36°).
    assert!(on.overall <= 0.245 && on.skin <= 0.225, "{on:?}");
    assert!(pose.mean_turn_deg <= 1.0, "{pose:?}");
}
