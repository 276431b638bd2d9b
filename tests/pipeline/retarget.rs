//! Retargeting on the real LeePerrySmith mesh with the AnimFace takes (thesis §8.3): training
//! pairs reproduced, similarity reproduced, leave-out errors, motion scaling, bad input.

use glam::{DQuat, DVec3};
use markerskin::markerset::{Correspondence, MarkerSet};
use markerskin::mesh::{load_mesh, Mesh};
use markerskin::mocap::{read_take, Take};
use markerskin::retarget::align::Similarity;
use markerskin::retarget::holdout::{evaluate_holdout, HoldoutOptions};
use markerskin::retarget::motion::MotionScaling;
use markerskin::retarget::propose::propose_correspondence;
use markerskin::retarget::rbf::Kernel;
use markerskin::retarget::{rest_positions, retarget, Mapping, Mode, Placement, RetargetOptions};
use std::path::{Path, PathBuf};

use crate::shared::repo;

fn lee() -> (Mesh, Correspondence, PathBuf) {
    let path = repo("assets/correspondences/LeePerrySmith.toml");
    (
        load_mesh(&repo("assets/LeePerrySmith.glb"), None).unwrap(),
        Correspondence::load(&path).unwrap(),
        path,
    )
}

fn cheeks() -> Take {
    read_take(&repo("assets/takes/CheeksMoCap.trc")).unwrap()
}

fn vertex(mesh: &Mesh, v: u32) -> DVec3 {
    glam::Vec3::from(mesh.positions[v as usize]).as_dvec3()
}

#[test]
fn the_network_reproduces_its_training_pairs() {
    let (mesh, corr, _) = lee();
    let take = cheeks();
    let names: Vec<String> = corr.vertices.keys().cloned().collect();
    let src = rest_positions(&take, &names, 0).unwrap();
    let dst: Vec<DVec3> = corr.vertices.values().map(|&v| vertex(&mesh, v)).collect();
    for kernel in Kernel::ALL {
        for mode in [Mode::Thesis, Mode::Improved] {
            let m = Mapping::train(kernel, mode, 0.1, &names, &src, &dst).unwrap();
            let worst = src
                .iter()
                .zip(&dst)
                .map(|(s, t)| (m.map(*s) - *t).length())
                .fold(0.0, f64::max);
            // Mesh units (the face is about 2 units wide).
            assert!(worst < 1e-6, "{kernel:?} {mode:?}: {worst}");
        }
    }
}

#[test]
fn a_pure_similarity_is_reproduced_exactly_in_the_improved_mode() {
    let take = cheeks();
    let sim = Similarity {
        scale: 14.0,
        rotation: DQuat::from_euler(glam::EulerRot::YXZ, 0.4, -0.2, 0.1),
        translation: DVec3::new(0.3, -9.0, 2.0),
    };
    let all = take.labels.clone();
    let src = rest_positions(&take, &all, 0).unwrap();
    let (train, test) = all.split_at(28);
    let targets: Vec<DVec3> = src[..28].iter().map(|p| sim.apply(*p)).collect();
    for kernel in Kernel::ALL {
        let worst = |mode| {
            let m = Mapping::train(kernel, mode, 0.1, train, &src[..28], &targets).unwrap();
            test.iter()
                .zip(&src[28..])
                .map(|(_, p)| (m.map(*p) - sim.apply(*p)).length())
                .fold(0.0, f64::max)
        };
        let improved = worst(Mode::Improved);
        assert!(improved < 1e-9, "{kernel:?}: {improved}");
        // The thesis network has no affine part: it cannot.
        let thesis = worst(Mode::Thesis);
        assert!(
            thesis > 1e-4,
            "{kernel:?}: thesis mode off by only {thesis}"
        );
    }
}

#[test]
fn motion_of_a_similar_face_is_mapped_exactly() {
    // A "mesh" that is the take's rest pose under a similarity, one vertex per marker: every
    // marker's motion must come out as that similarity's linear part.
    let take = cheeks();
    let set = MarkerSet::preset("animface41").unwrap();
    let sim = Similarity {
        scale: 9.0,
        rotation: DQuat::from_rotation_y(0.7) * DQuat::from_rotation_x(-0.3),
        translation: DVec3::new(1.0, 2.0, -3.0),
    };
    let rest = rest_positions(&take, &take.labels, 0).unwrap();
    let mesh = Mesh {
        positions: rest
            .iter()
            .map(|p| sim.apply(*p).as_vec3().to_array())
            .collect(),
        ..Mesh::default()
    };
    let corr = Correspondence {
        mesh: String::new(),
        mesh_node: None,
        markerset: "animface41".into(),
        jaw_hinge: None,
        vertex_count: None,
        vertices: take
            .labels
            .iter()
            .enumerate()
            .map(|(i, n)| (n.clone(), i as u32))
            .collect(),
    };
    for scaling in [MotionScaling::Global, MotionScaling::Regions] {
        let opts = RetargetOptions {
            scaling,
            snap: false,
            ..RetargetOptions::default()
        };
        let r = retarget(&take, &mesh, &corr, Path::new("c.toml"), &set, &opts).unwrap();
        let b = r
            .global_box
            .as_ref()
            .expect("the AnimFace set spans eq. 8.18's box");
        for f in b.factors {
            assert!(
                (f - 9.0).abs() < 1e-4,
                "{scaling:?}: global factors {:?}",
                b.factors
            );
        }
        assert!(r.marker_positions(&take, take.frames()).is_err());
        for frame in [100, 500, 900] {
            let got = r.marker_positions(&take, frame).unwrap();
            for (m, g) in r.markers.iter().zip(&got) {
                let p = DVec3::from(take.position(frame, take.marker_index(&m.name).unwrap()));
                // f32 vertex storage limits this to ~1e-6 of the ~10-unit coordinates.
                let err = (*g - sim.apply(p)).length();
                assert!(err < 1e-4, "{scaling:?} frame {frame} {}: {err}", m.name);
            }
        }
    }
}

#[test]
fn oriented_boxes_scale_each_area_by_its_own_ratio() {
    // Mouth stretched 1.5× wider (along the face's left axis) on the mesh than in the take.
    let take = cheeks();
    let set = MarkerSet::preset("animface41").unwrap();
    let rest = rest_positions(&take, &take.labels, 0).unwrap();
    let frame =
        markerskin::face_frame::FaceFrame::from_markers(&take.labels, take.frame(0), &set).unwrap();
    let mouth: Vec<bool> = take
        .labels
        .iter()
        .map(|n| markerskin::retarget::motion::area_of(&set, n) == Some("mouth"))
        .collect();
    let centre = rest
        .iter()
        .zip(&mouth)
        .filter(|(_, m)| **m)
        .map(|(p, _)| *p)
        .sum::<DVec3>()
        / mouth.iter().filter(|m| **m).count() as f64;
    let positions: Vec<[f32; 3]> = rest
        .iter()
        .zip(&mouth)
        .map(|(p, &m)| {
            let mut q = *p * 10.0;
            if m {
                let d = *p - centre;
                q += frame.left() * d.dot(frame.left()) * 0.5 * 10.0;
            }
            q.as_vec3().to_array()
        })
        .collect();
    let mesh = Mesh {
        positions,
        ..Mesh::default()
    };
    let corr = Correspondence {
        mesh: String::new(),
        mesh_node: None,
        markerset: "animface41".into(),
        jaw_hinge: None,
        vertex_count: None,
        vertices: (0..take.markers())
            .map(|i| (take.labels[i].clone(), i as u32))
            .collect(),
    };
    let opts = RetargetOptions {
        snap: false,
        scaling: markerskin::retarget::motion::MotionScaling::Regions,
        ..RetargetOptions::default()
    };
    let r = retarget(&take, &mesh, &corr, Path::new("c.toml"), &set, &opts).unwrap();
    let mouth_box = r.region_boxes.iter().find(|b| b.area == "mouth").unwrap();
    // The widest mouth axis is the lateral one: 15 (10 × 1.5); the others stay 10.
    assert!(
        (mouth_box.factors[0] - 15.0).abs() < 0.2,
        "{:?}",
        mouth_box.factors
    );
    assert!(mouth_box.factors[1..]
        .iter()
        .all(|f| (f - 10.0).abs() < 0.5));
    let eyes = r.region_boxes.iter().find(|b| b.area == "eyes").unwrap();
    assert!(
        eyes.factors.iter().all(|f| (f - 10.0).abs() < 0.05),
        "{eyes:?}"
    );
    let lip = r.markers.iter().find(|m| m.name == "Mouth_Lend").unwrap();
    assert_eq!(lip.motion_area.as_deref(), Some("mouth"));
    let lateral = lip.motion_matrix() * frame.left();
    assert!((lateral.length() - 15.0).abs() < 0.3, "{lateral}");
}

#[test]
fn leave_out_errors_on_lee_perry_smith() {
    let (mesh, corr, path) = lee();
    let take = cheeks();
    let mut means = Vec::new();
    for mode in [Mode::Thesis, Mode::Improved] {
        let opts = HoldoutOptions {
            fraction: 0.1,
            seed: 7,
            rounds: 30,
            kernels: Kernel::ALL.to_vec(),
            mode,
            length_unit_m: 0.1,
            rest_frame: 0,
            snap: true,
        };
        let report = evaluate_holdout(&take, &mesh, &corr, &path, &opts).unwrap();
        eprintln!("{}", report.table());
        assert_eq!(report.hidden_per_round, 4);
        let again = evaluate_holdout(&take, &mesh, &corr, &path, &opts).unwrap();
        assert_eq!(report.mean, again.mean, "seeded: the same splits");
        means.push(report.mean_mm.clone());
    }
    let (thesis, improved) = (&means[0], &means[1]);
    // Measured (100 rounds): thesis 25.2 / 10.7 / 10.6 mm, improved 10.4 / 9.8 / 10.5 mm for
    // gaussian / multiquadric / polynomial. The gaussian is worst in the thesis mode, as in
    // Table 8.1; the pre-alignment lifts it to the others.
    assert!(
        thesis[0] > 2.0 * thesis[1] && thesis[0] > 2.0 * thesis[2],
        "{thesis:?}"
    );
    assert!(improved[0] < 0.6 * thesis[0], "{improved:?}");
    assert!(
        improved[1] < 11.0 && improved[1] <= thesis[1],
        "{improved:?}"
    );
}

/// Mean distance (mm on the performer's scale) of proposed vertices from the hand-picked ones,
/// over the markers that were not landmarks.
fn proposal_error(landmark_names: &[&str]) -> (f64, Correspondence) {
    let (mesh, corr, path) = lee();
    let take = cheeks();
    let set = MarkerSet::preset("animface41").unwrap();
    let landmarks = Correspondence {
        jaw_hinge: None,
        vertex_count: None,
        vertices: corr
            .vertices
            .iter()
            .filter(|(n, _)| landmark_names.contains(&n.as_str()))
            .map(|(n, v)| (n.clone(), *v))
            .collect(),
        ..corr.clone()
    };
    let proposal = propose_correspondence(
        &take,
        0,
        &mesh,
        &landmarks,
        &path,
        &set,
        Kernel::Multiquadric,
        Mode::Improved,
        0.1,
    )
    .unwrap();
    assert_eq!(proposal.vertices.len(), 41);
    for n in landmark_names {
        assert_eq!(
            proposal.vertices[*n], corr.vertices[*n],
            "landmarks are kept"
        );
    }
    let scale = 14.39; // mesh units per metre of the take (the similarity of all 41 pairs)
    let errors: Vec<f64> = corr
        .vertices
        .iter()
        .filter(|(n, _)| !landmark_names.contains(&n.as_str()))
        .map(|(n, &v)| {
            (vertex(&mesh, proposal.vertices[n]) - vertex(&mesh, v)).length() / scale * 1000.0
        })
        .collect();
    (errors.iter().sum::<f64>() / errors.len() as f64, landmarks)
}

#[test]
fn a_correspondence_is_proposed_from_a_few_landmarks() {
    // What a user clicks first: eye corners, nose tip, mouth corners, chin; then a few more.
    let six = [
        "Leye_Outside",
        "Reye_Outside",
        "NoseHead",
        "Mouth_Lend",
        "Mouth_Rend",
        "Chin",
    ];
    let (mean6, landmarks) = proposal_error(&six);
    let ten = [
        &six[..],
        &["ForeHead_M", "Lcheek_Outside", "Rcheek_Outside", "NoseTop"],
    ]
    .concat();
    let (mean10, _) = proposal_error(&ten);
    // Measured: 22.1 mm from 6 landmarks, 15.5 mm from 10 (the leave-one-out error with all 40
    // others is 10 mm: the performer's face is not Lee's).
    eprintln!("proposal: {mean6:.1} mm from 6 landmarks, {mean10:.1} mm from 10");
    assert!(mean6 < 25.0 && mean10 < 17.0, "{mean6:.1} / {mean10:.1} mm");
    let (mesh, corr, path) = lee();
    let too_few = Correspondence {
        jaw_hinge: None,
        vertex_count: None,
        vertices: landmarks
            .vertices
            .iter()
            .take(5)
            .map(|(n, v)| (n.clone(), *v))
            .collect(),
        ..corr
    };
    let e = propose_correspondence(
        &cheeks(),
        0,
        &mesh,
        &too_few,
        &path,
        &MarkerSet::preset("animface41").unwrap(),
        Kernel::Multiquadric,
        Mode::Improved,
        0.1,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("at least 6"), "{e}");
}

#[test]
fn bad_input_names_what_is_wrong() {
    let (mesh, corr, path) = lee();
    let take = cheeks();
    let set = MarkerSet::preset("animface41").unwrap();
    let opts = RetargetOptions::default();
    let mut extra = corr.clone();
    extra.vertices.insert("Ear_L".into(), 5);
    let e = retarget(&take, &mesh, &extra, &path, &set, &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("Ear_L") && e.contains("not in the take"), "{e}");
    let mut far = corr.clone();
    far.vertices.insert("Chin".into(), 9_999_999);
    let e = retarget(&take, &mesh, &far, &path, &set, &opts)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("vertices.Chin") && e.contains("out of range"),
        "{e}"
    );
    // Two markers recorded at one place: singular, reported, never NaN.
    let mut twin = take.clone();
    let (a, b) = (
        twin.marker_index("NoseTop").unwrap(),
        twin.marker_index("NoseHead").unwrap(),
    );
    let p = twin.position(0, a);
    twin.set(0, b, Some(p), markerskin::mocap::Provenance::Measured);
    for mode in [Mode::Thesis, Mode::Improved] {
        let e = retarget(
            &twin,
            &mesh,
            &corr,
            &path,
            &set,
            &RetargetOptions {
                mode,
                ..opts.clone()
            },
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("NoseTop") && e.contains("NoseHead") && e.contains("singular"),
            "{e}"
        );
    }
    let mut hole = take.clone();
    hole.set(3, a, None, markerskin::mocap::Provenance::Missing);
    let e = retarget(
        &hole,
        &mesh,
        &corr,
        &path,
        &set,
        &RetargetOptions {
            rest_frame: Some(3),
            ..opts
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("NoseTop") && e.contains("rest frame 3"), "{e}");
}

#[test]
fn markers_without_a_pair_are_placed_by_the_network_and_snapped() {
    let (mesh, mut corr, path) = lee();
    let take = cheeks();
    let set = MarkerSet::preset("animface41").unwrap();
    let truth: Vec<(String, u32)> = ["Lcheek_Up", "Reyebrow_M", "Mouth_DownL"]
        .iter()
        .map(|n| (n.to_string(), corr.vertices.remove(*n).unwrap()))
        .collect();
    let r = retarget(
        &take,
        &mesh,
        &corr,
        &path,
        &set,
        &RetargetOptions::default(),
    )
    .unwrap();
    assert_eq!(r.markers.len(), 41);
    for (name, v) in &truth {
        let m = r.markers.iter().find(|m| &m.name == name).unwrap();
        assert_eq!(m.placement, Placement::Network);
        let d = (DVec3::from(m.position) - vertex(&mesh, *v)).length();
        assert!(d < 0.35, "{name}: {d} units from its hand-picked vertex");
        assert!(m.vertex.is_some());
    }
    let back = {
        let file = std::env::temp_dir().join(format!("retarget-{}.json", std::process::id()));
        r.save(&file).unwrap();
        let back = markerskin::retarget::Retarget::load(&file).unwrap();
        std::fs::remove_file(&file).ok();
        back
    };
    assert_eq!(back, r);
}

#[test]
fn a_live_frame_maps_as_the_same_frame_of_its_take() {
    use markerskin::bind::{bind, BindOptions};
    use markerskin::deform::frames::{frame_batch, FrameMapper};
    for teeth in [false, true] {
        let scene = markerskin::defaults::default_scene("CheeksMoCap.trc", None).unwrap();
        let (mut mesh, take, set, r) = (scene.mesh, scene.take, scene.set, scene.retarget);
        if teeth {
            let corr = Correspondence::load(&markerskin::defaults::asset(
                "assets/correspondences/LeePerrySmith.toml",
            ))
            .unwrap();
            mesh = markerskin::fidelity::synthetic::with_lower_teeth(&mesh, &corr, &set).unwrap();
        }
        let topo = markerskin::mesh::topology::Topology::new(&mesh);
        let b = bind(&mesh, &topo, &r, &set, &BindOptions::default()).unwrap();
        let frames = [250, 700];
        let batch = frame_batch(&take, &r, &b.marker_names, None, frames).unwrap();
        let mut mapper = FrameMapper::new(&r, &b.marker_names).unwrap();
        let m = mapper.markers();
        assert_eq!(m, batch.markers);
        assert_eq!(
            m > r.markers.len(),
            teeth,
            "the jaw's virtual markers with the teeth"
        );
        let mut out = vec![[0.0f32; 3]; m];
        for (k, f) in frames.into_iter().enumerate() {
            let seen: Vec<DVec3> = r
                .markers
                .iter()
                .map(|mk| {
                    take.marker_index(&mk.name)
                        .map_or(DVec3::NAN, |i| DVec3::from(take.position(f, i)))
                })
                .collect();
            mapper.map(&seen, &mut out).unwrap();
            assert_eq!(out, batch.deltas[k * m..(k + 1) * m], "frame {f}");
            assert_eq!(
                r.map_markers(&seen).unwrap(),
                r.marker_positions(&take, f).unwrap()
            );
        }
        // Nothing seen: every marker, and the jaw, at rest.
        let unseen = vec![DVec3::NAN; r.markers.len()];
        mapper.map(&unseen, &mut out).unwrap();
        let moved = out
            .iter()
            .map(|d| glam::Vec3::from(*d).length())
            .fold(0.0f32, f32::max);
        assert!(moved < 1e-6, "moved {moved}");
        assert!(mapper.map(&unseen[1..], &mut out).is_err());
        assert!(mapper.map(&unseen, &mut out[1..]).is_err());
    }
}
