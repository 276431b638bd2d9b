//! Template registration (issue 18): the whole correspondence from six landmarks, measured
//! against hand picks in millimetres of the take's face. The embedded head registers onto
//! itself reshaped by the morph presets (same topology, so the truth is the same vertices; one
//! of them turned and in other units) and with its mouth cut open; facecap and LeePerrySmith register onto each other when
//! ../shared/data is beside the checkout.

use glam::DVec3;
use markerskin::markerset::{Correspondence, MarkerSet};
use markerskin::mesh::geodesic::shortest_path;
use markerskin::mesh::morph::{mesh_face_frame, morph, MorphParams};
use markerskin::mesh::topology::Topology;
use markerskin::mesh::{load_mesh, Mesh};
use markerskin::mocap::read_take;
use markerskin::register::sides::lines;
use markerskin::register::{register, Proposal, RegisterOptions, Template};
use markerskin::retarget::align::Similarity;
use markerskin::retarget::rest_positions;
use std::path::{Path, PathBuf};

use crate::shared::repo;

const SIX: [&str; 6] = [
    "Leye_Outside",
    "Reye_Outside",
    "NoseHead",
    "Mouth_Lend",
    "Mouth_Rend",
    "Chin",
];

struct Head {
    mesh: Mesh,
    topo: Topology,
    corr: Correspondence,
    corr_path: PathBuf,
}

fn head(mesh: Mesh, corr_path: PathBuf) -> Head {
    let corr = Correspondence::load(&corr_path).unwrap();
    Head {
        topo: Topology::new(&mesh),
        mesh,
        corr,
        corr_path,
    }
}

fn lee() -> Head {
    head(
        load_mesh(&repo("assets/LeePerrySmith.glb"), None).unwrap(),
        repo("assets/correspondences/LeePerrySmith.toml"),
    )
}

fn facecap() -> Option<Head> {
    let path = crate::shared::shared_data("meshes/facecap/facecap_decoded.glb")?;
    let corr_path = repo("assets/correspondences/facecap_head.toml");
    let node = Correspondence::load(&corr_path).unwrap().mesh_node;
    Some(head(load_mesh(&path, node.as_deref()).unwrap(), corr_path))
}

fn at(mesh: &Mesh, v: u32) -> DVec3 {
    glam::Vec3::from(mesh.positions[v as usize]).as_dvec3()
}

/// Mesh units per metre of the take's face: the similarity of the take's rest markers onto
/// the hand-picked vertices.
fn units_per_metre(h: &Head) -> f64 {
    let take = read_take(&repo("assets/takes/CheeksMoCap.trc")).unwrap();
    let names: Vec<String> = h.corr.vertices.keys().cloned().collect();
    let from = rest_positions(&take, &names, 0).unwrap();
    let to: Vec<DVec3> = names
        .iter()
        .map(|n| at(&h.mesh, h.corr.vertices[n]))
        .collect();
    Similarity::fit(&from, &to).unwrap().scale
}

/// Registers `template` onto `target` from its six hand-picked landmarks; per marker error in
/// mm (the landmarks left out).
fn register_onto(template: &Head, target: &Head) -> (Proposal, Vec<(String, f64)>) {
    let set = MarkerSet::preset("animface41").unwrap();
    let landmarks = Correspondence {
        jaw_hinge: None,
        vertices: SIX
            .iter()
            .map(|n| (n.to_string(), target.corr.vertices[*n]))
            .collect(),
        ..target.corr.clone()
    };
    let t = Template {
        mesh: &template.mesh,
        topo: &template.topo,
        correspondence: &template.corr,
        correspondence_path: &template.corr_path,
    };
    let p = register(
        &t,
        &target.mesh,
        &target.topo,
        &landmarks,
        Path::new("landmarks.toml"),
        &set,
        &RegisterOptions::default(),
    )
    .unwrap();
    let scale = units_per_metre(target);
    let errors = target
        .corr
        .vertices
        .iter()
        .filter(|(n, _)| !SIX.contains(&n.as_str()))
        .map(|(n, &v)| {
            let d = at(&target.mesh, p.correspondence.vertices[n]).distance(at(&target.mesh, v));
            (n.clone(), d / scale * 1000.0)
        })
        .collect();
    (p, errors)
}

fn summary(label: &str, p: &Proposal, errors: &[(String, f64)]) -> (f64, f64) {
    let mean = errors.iter().map(|e| e.1).sum::<f64>() / errors.len() as f64;
    let worst = errors
        .iter()
        .cloned()
        .fold((String::new(), 0.0), |a, b| if b.1 > a.1 { b } else { a });
    let warned: Vec<&str> = p
        .markers
        .iter()
        .filter(|m| !m.warnings.is_empty())
        .map(|m| m.name.as_str())
        .collect();
    eprintln!(
        "{label}: mean {mean:.1} mm, worst {:.1} mm ({}), {:.2} s, {} rounds, matched {:.2}, warned {warned:?}",
        worst.1, worst.0, p.seconds, p.icp_rounds, p.matched
    );
    (mean, worst.1)
}

fn morphed(base: &Head, preset: &str) -> Head {
    let set = MarkerSet::preset("animface41").unwrap();
    let frame = mesh_face_frame(&base.mesh, &base.corr, &set).unwrap();
    let mesh = morph(&base.mesh, &frame, &MorphParams::preset(preset).unwrap());
    Head {
        topo: Topology::new(&mesh),
        mesh,
        corr: base.corr.clone(),
        corr_path: base.corr_path.clone(),
    }
}

/// `base` turned (25° about its y axis, then 12° about x), scaled to other units (× 37) and
/// moved: a head as another tool might save it.
fn posed(base: Head) -> Head {
    let turn = glam::Quat::from_rotation_x(12f32.to_radians())
        * glam::Quat::from_rotation_y(25f32.to_radians());
    let mut mesh = base.mesh;
    for p in &mut mesh.positions {
        *p = (turn * glam::Vec3::from(*p) * 37.0 + glam::Vec3::new(120.0, -40.0, 15.0)).into();
    }
    Head {
        topo: Topology::new(&mesh),
        mesh,
        ..base
    }
}

/// Lip and lid markers of `c` on the wrong side of the lines the hand picks give `target`.
fn wrong_sides(target: &Head, c: &Correspondence) -> Vec<String> {
    let set = MarkerSet::preset("animface41").unwrap();
    let names: Vec<String> = target.corr.vertices.keys().cloned().collect();
    let truth: Vec<u32> = names.iter().map(|n| target.corr.vertices[n]).collect();
    let frame = mesh_face_frame(&target.mesh, &target.corr, &set).unwrap();
    let lines = lines(&target.mesh, &target.topo, &set, &names, &truth, &frame);
    assert_eq!(lines.len(), 3, "mouth and both eyes have a line");
    let mut wrong = Vec::new();
    for line in &lines {
        for &m in line.upper.iter().chain(&line.lower) {
            let name = &names[m as usize];
            if !line.allows(&frame, m, at(&target.mesh, c.vertices[name])) {
                wrong.push(name.clone());
            }
        }
    }
    wrong
}

/// The head with its mouth opened: the triangles just below the lip line are removed, so the
/// closed template meets an open mouth.
fn mouth_cut_open(base: &Head) -> Head {
    let set = MarkerSet::preset("animface41").unwrap();
    let frame = mesh_face_frame(&base.mesh, &base.corr, &set).unwrap();
    let (l, r) = (
        base.corr.vertices["Mouth_Lend"],
        base.corr.vertices["Mouth_Rend"],
    );
    let path = shortest_path(&base.mesh, &base.topo, l, r, f32::INFINITY).unwrap();
    let inner: std::collections::HashSet<u32> = path[1..path.len() - 1].iter().copied().collect();
    // Height above the line point nearest in the lateral direction.
    let local = |v: u32| frame.to_local(at(&base.mesh, v));
    let height = |v: u32| {
        let p = local(v);
        let q = path
            .iter()
            .map(|&s| local(s))
            .min_by(|a, b| (a.x - p.x).abs().total_cmp(&(b.x - p.x).abs()))
            .unwrap();
        p.y - q.y
    };
    let mut mesh = base.mesh.clone();
    let before = mesh.triangles.len();
    mesh.triangles.retain(|t| {
        let on_line = t
            .iter()
            .any(|&v| inner.contains(&base.topo.weld[v as usize]));
        let below = t.iter().map(|&v| height(v)).sum::<f64>() < 0.0;
        !(on_line && below)
    });
    assert!(mesh.triangles.len() < before);
    let topo = Topology::new(&mesh);
    assert!(topo.boundary_loops().len() > Topology::new(&base.mesh).boundary_loops().len());
    Head {
        topo,
        mesh,
        corr: base.corr.clone(),
        corr_path: base.corr_path.clone(),
    }
}

#[test]
fn the_plain_head_registers_onto_its_reshaped_copies() {
    let lee = lee();
    // `round` is the mouth test's head below; `alien` is also turned and in other units.
    for preset in ["long", "alien"] {
        let target = match morphed(&lee, preset) {
            alien if preset == "alien" => posed(alien),
            target => target,
        };
        let (p, errors) = register_onto(&lee, &target);
        let (mean, worst) = summary(preset, &p, &errors);
        assert!(
            mean < 5.0 && worst < 12.0,
            "{preset}: {mean:.1} / {worst:.1} mm"
        );
        assert_eq!(wrong_sides(&target, &target.corr), Vec::<String>::new());
        assert_eq!(
            wrong_sides(&target, &p.correspondence),
            Vec::<String>::new(),
            "{preset}"
        );
    }
}

#[test]
fn lip_markers_stay_on_their_lips_with_the_mouth_cut_open() {
    let lee = lee();
    let open = mouth_cut_open(&morphed(&lee, "round"));
    let (p, errors) = register_onto(&lee, &open);
    let (mean, worst) = summary("mouth cut open", &p, &errors);
    assert_eq!(wrong_sides(&open, &p.correspondence), Vec::<String>::new());
    assert!(mean < 5.0 && worst < 12.0, "{mean:.1} / {worst:.1} mm");
    // A marker put across the line is caught: the check can fail.
    let mut swapped = open.corr.clone();
    let up = swapped.vertices["Mouth_Up"];
    let down = swapped.vertices["Mouth_Down"];
    swapped.vertices.insert("Mouth_Up".into(), down);
    swapped.vertices.insert("Mouth_Down".into(), up);
    let wrong = wrong_sides(&open, &swapped);
    assert!(wrong.contains(&"Mouth_Up".to_string()), "{wrong:?}");
}

#[test]
fn facecap_and_lee_register_onto_each_other() {
    let Some(facecap) = facecap() else { return };
    let lee = lee();
    let (p, errors) = register_onto(&lee, &facecap);
    let a = summary("LeePerrySmith onto facecap", &p, &errors);
    assert!(wrong_sides(&facecap, &facecap.corr).is_empty());
    assert_eq!(
        wrong_sides(&facecap, &p.correspondence),
        Vec::<String>::new()
    );
    let (p, errors) = register_onto(&facecap, &lee);
    let b = summary("facecap onto LeePerrySmith", &p, &errors);
    assert_eq!(wrong_sides(&lee, &p.correspondence), Vec::<String>::new());
    // Measured: 5.9 / 16.6 mm and 5.7 / 15.9 mm (README: the two hand-picked files disagree
    // by as much on a symmetric face). Guarded at what registration reaches, not the target.
    for (mean, worst) in [a, b] {
        assert!(mean < 6.5 && worst < 18.0, "{mean:.1} / {worst:.1} mm");
    }
}

/// Left and right landmarks swapped, and two landmarks on one vertex: refused by field, not
/// fitted into a mirrored correspondence.
#[test]
fn swapped_or_shared_landmarks_are_refused() {
    let lee = lee();
    let round = morphed(&lee, "round");
    let set = MarkerSet::preset("animface41").unwrap();
    let t = Template {
        mesh: &lee.mesh,
        topo: &lee.topo,
        correspondence: &lee.corr,
        correspondence_path: &lee.corr_path,
    };
    let landmarks = |swap: &[(&str, &str)]| Correspondence {
        jaw_hinge: None,
        vertices: SIX
            .iter()
            .map(|n| {
                let from = swap
                    .iter()
                    .find_map(|(a, b)| (a == n).then_some(*b).or((b == n).then_some(*a)))
                    .unwrap_or(n);
                (n.to_string(), round.corr.vertices[from])
            })
            .collect(),
        ..round.corr.clone()
    };
    let fit = |c: &Correspondence| {
        register(
            &t,
            &round.mesh,
            &round.topo,
            c,
            Path::new("six.toml"),
            &set,
            &RegisterOptions::default(),
        )
    };
    let swapped = [
        ("Leye_Outside", "Reye_Outside"),
        ("Mouth_Lend", "Mouth_Rend"),
    ];
    let Err(err) = fit(&landmarks(&swapped)) else {
        panic!("swapped landmarks were fitted")
    };
    let err = err.to_string();
    assert!(
        err.contains("six.toml") && err.contains("mirrored"),
        "{err}"
    );
    // One pair alone exchanged is no mirror image, and is named by its field.
    for pair in [
        ("Mouth_Lend", "Mouth_Rend"),
        ("Leye_Outside", "Reye_Outside"),
        ("NoseHead", "Chin"),
    ] {
        let Err(err) = fit(&landmarks(&[pair])) else {
            panic!("{pair:?} exchanged were fitted")
        };
        let err = err.to_string();
        assert!(
            err.contains("six.toml") && err.contains("look swapped") && err.contains(pair.1),
            "{pair:?}: {err}"
        );
    }
    let mut shared = landmarks(&[]);
    let chin = shared.vertices["Chin"];
    shared.vertices.insert("NoseHead".into(), chin);
    let Err(err) = fit(&shared) else {
        panic!("shared landmarks were fitted")
    };
    let err = err.to_string();
    assert!(
        err.contains("vertices.") && err.contains("its own"),
        "{err}"
    );
    // As given, the same landmarks fit.
    assert!(fit(&landmarks(&[])).is_ok());
}
