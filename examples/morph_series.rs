//! Draws the docs' morph picture: the embedded head under each preset of eq. 8.4, from the
//! front (top row) and the side (bottom row).
//!
//! cargo run --release --example morph_series -- docs/pictures/morph_presets.png

use markerskin::deform::cpu;
use markerskin::mesh::morph::{mesh_face_frame, morph, MorphParams};
use markerskin::mesh::topology::Topology;
use markerskin::picture::{contact_sheet, View};
use markerskin::wrinkle::picture::render_skin;
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let out: PathBuf = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "morph_presets.png".into())
        .into();
    let scene = markerskin::defaults::default_scene("CheeksMoCap.trc", None)?;
    let frame = mesh_face_frame(&scene.mesh, &scene.correspondence, &scene.set)?;
    let topo = Topology::new(&scene.mesh);
    let views = [
        View::facing(&frame),
        View {
            forward: frame.left().as_vec3(),
            up: frame.up.as_vec3(),
        },
    ];
    let mut tiles = Vec::new();
    for view in views {
        for name in MorphParams::PRESETS {
            let params = MorphParams::preset(name).expect("a preset");
            let mesh = morph(&scene.mesh, &frame, &params);
            let v = mesh.vertex_count();
            let (mut n, mut t) = (vec![[0.0f32; 3]; v], vec![[0.0f32; 4]; v]);
            cpu::normals(&mesh, &topo, &mesh.positions, &mut n, &mut t);
            let mut c = render_skin(&mesh, &n, &t, None, view, 300, 340);
            c.text(6, 6, name, 2, [0, 0, 0], [255, 255, 255]);
            tiles.push(c);
        }
    }
    contact_sheet(&tiles, MorphParams::PRESETS.len()).save_png(&out)?;
    Ok(())
}
