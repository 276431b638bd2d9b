//! The shipped correspondence files: complete, in range, distinct, and anatomically ordered on
//! their meshes (left markers on the performer's left, brows above eyes above nose above lips
//! above chin, upper lip above lower lip), and visible from the front.

use glam::Vec3;
use markerskin::markerset::{Correspondence, MarkerSet};
use markerskin::mesh::{load_mesh, Mesh};
use markerskin::picture::{MeshPicture, View};
use std::collections::HashSet;
use std::path::Path;

use crate::shared::repo;

fn check(mesh: &Mesh, corr_path: &Path) {
    let set = MarkerSet::preset("animface41").unwrap();
    let corr = Correspondence::load(corr_path).unwrap();
    corr.validate(corr_path, mesh.vertex_count(), Some(&set))
        .unwrap();
    assert_eq!(
        corr.vertices.len(),
        41,
        "every marker of animface41 has a vertex"
    );
    let distinct: HashSet<_> = corr.vertices.values().collect();
    assert_eq!(distinct.len(), 41, "no two markers share a vertex");
    let at = |name: &str| Vec3::from(mesh.positions[corr.vertices[name] as usize]);
    // +Z out of the face, +Y up, so the performer's left is +X.
    for (l, r) in [
        ("ForeHead_L", "ForeHead_R"),
        ("Leye_Outside", "Reye_Outside"),
        ("Lcheek_Outside", "Rcheek_Outside"),
        ("Mouth_Lend", "Mouth_Rend"),
        ("Chin_L2", "Chin_R2"),
    ] {
        assert!(at(l).x > at(r).x, "{l} should be left of {r}");
    }
    let chain = [
        "ForeHead_M",
        "Eyebrow_Center",
        "NoseTop",
        "NoseHead",
        "Mouth_Up",
        "Mouth_Down",
        "Chin",
    ];
    for w in chain.windows(2) {
        assert!(at(w[0]).y > at(w[1]).y, "{} should be above {}", w[0], w[1]);
    }
    for (up, down) in [
        ("Leye_Up", "Leye_Down"),
        ("Reye_Up", "Reye_Down"),
        ("Leyebrow_M", "Leye_Up"),
        ("Mouth_UpL1", "Mouth_DownL"),
    ] {
        assert!(at(up).y > at(down).y, "{up} should be above {down}");
    }
    let picture = MeshPicture::render(mesh, View::FRONT, 800, 800);
    let (lo, hi) = mesh.bounds();
    let tolerance = 0.01 * (Vec3::from(hi) - Vec3::from(lo)).length();
    for (name, &v) in &corr.vertices {
        assert!(
            picture.visible(Vec3::from(mesh.positions[v as usize]), tolerance),
            "{name} is hidden from the front"
        );
    }
}

#[test]
fn lee_perry_smith_correspondence() {
    let mesh = load_mesh(&repo("assets/LeePerrySmith.glb"), None).unwrap();
    check(&mesh, &repo("assets/correspondences/LeePerrySmith.toml"));
}

/// The facecap mesh has no licence to ship, so it is read from ../shared when that is beside the
/// checkout (as in CI); a clone without it skips this one test.
#[test]
fn facecap_head_correspondence() {
    let Some(path) = crate::shared::shared_data("meshes/facecap/facecap_decoded.glb") else {
        return;
    };
    let corr = Correspondence::load(&repo("assets/correspondences/facecap_head.toml")).unwrap();
    let mesh = load_mesh(&path, corr.mesh_node.as_deref()).unwrap();
    assert_eq!(mesh.vertex_count(), 2694);
    check(&mesh, &repo("assets/correspondences/facecap_head.toml"));
}
