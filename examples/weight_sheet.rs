//! Draws the docs' weight-map sheet: the three binding methods (columns) for a cheek, a lip
//! and an upper-eyelid marker (rows) on the embedded head, seen from the front.
//!
//! cargo run --release --example weight_sheet -- docs/pictures/weights_methods.png

use markerskin::bind::{bind, BindOptions, Method};
use markerskin::mesh::topology::Topology;
use markerskin::picture::{contact_sheet, crop, draw_weight_map, View};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let out: PathBuf = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "weights_methods.png".into())
        .into();
    let scene = markerskin::defaults::default_scene("CheeksMoCap.trc", None)?;
    let (mesh, _take, set, r) = (scene.mesh, scene.take, scene.set, scene.retarget);
    let topo = Topology::new(&mesh);
    let view = View {
        forward: r.mesh_frame.forward.as_vec3(),
        up: r.mesh_frame.up.as_vec3(),
    };
    // The face: the markers' box grown by 40 %.
    let (mut lo, mut hi) = (glam::Vec3::splat(f32::MAX), glam::Vec3::splat(f32::MIN));
    for m in &r.markers {
        let p = glam::DVec3::from(m.position).as_vec3();
        lo = lo.min(p);
        hi = hi.max(p);
    }
    let grow = (hi - lo) * 0.4;
    let face = crop(&mesh, lo - grow, hi + grow);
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
    contact_sheet(&tiles, 3).save_png(&out)?;
    println!("wrote {}", out.display());
    Ok(())
}
