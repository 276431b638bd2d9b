//! Draws the docs' weight-map sheet: the binding methods (columns) for a cheek, a lip
//! and an upper-eyelid marker (rows) on the embedded head, seen from the front.
//!
//! cargo run --release --example weight_sheet -- docs/pictures/weights_methods.png

use markerskin::bind::{bind, BindOptions, Method};
use markerskin::mesh::topology::Topology;
use markerskin::picture::{contact_sheet, crop_around, draw_weight_map, View};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let out: PathBuf = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "weights_methods.png".into())
        .into();
    let scene = markerskin::defaults::default_scene("CheeksMoCap.trc", None)?;
    let (mesh, _take, set, r) = (scene.mesh, scene.take, scene.set, scene.retarget);
    let topo = Topology::new(&mesh);
    let view = View::facing(&r.mesh_frame);
    // The face: the markers' box grown by 40 %.
    let markers = r
        .markers
        .iter()
        .map(|m| glam::DVec3::from(m.position).as_vec3());
    let face = crop_around(&mesh, markers, 0.4);
    let mut tiles = Vec::new();
    let bindings: Vec<_> = Method::ALL
        .iter()
        .map(|&method| {
            bind(
                &mesh,
                &topo,
                &r,
                &set,
                &BindOptions {
                    method,
                    ..BindOptions::default()
                },
            )
        })
        .collect::<Result<_, _>>()?;
    for name in ["Lcheek_Up", "Mouth_Down", "Leye_Up"] {
        let m = r
            .markers
            .iter()
            .position(|m| m.name == name)
            .expect("marker") as u32;
        for b in &bindings {
            let title = format!("{name}: {}", b.options.method.name());
            tiles.push(draw_weight_map(&face, &b.weight_map(m), view, 420, &title));
        }
    }
    contact_sheet(&tiles, Method::ALL.len()).save_png(&out)?;
    println!("wrote {}", out.display());
    Ok(())
}
