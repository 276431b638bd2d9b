//! Makes a correspondence file by picking marker positions on a picture of the mesh.
//!
//! 1. `cargo run --example pick_correspondence -- grid MESH OUT.png [SIZE]` renders the mesh
//!    front view with a pixel grid, to read marker positions off.
//! 2. `cargo run --example pick_correspondence -- pick MESH PIXELS.toml OUT.toml [SIZE]` turns
//!    `Marker = [x, y]` pixel positions into `Marker = vertex` (the vertex of the triangle under
//!    the pixel nearest to it on screen).
//!
//! The picture conventions are those of `markerskin inspect --picture` (+Z towards the viewer,
//! +Y up), so the written file can be checked with
//! `markerskin inspect MESH --correspondence OUT.toml --picture CHECK.png`.

use markerskin::markerset::Correspondence;
use markerskin::mesh::load_mesh;
use markerskin::picture::{crop, MeshPicture, View};
use std::collections::BTreeMap;
use std::path::Path;

/// MARKERSKIN_WINDOW="x0,x1,y0,y1,z0,z1" restricts the picture to the face.
fn window(mesh: markerskin::mesh::Mesh) -> markerskin::mesh::Mesh {
    match std::env::var("MARKERSKIN_WINDOW") {
        Ok(w) => {
            let v: Vec<f32> = w
                .split(',')
                .map(|s| s.trim().parse().expect("MARKERSKIN_WINDOW: six numbers"))
                .collect();
            crop(
                &mesh,
                glam::Vec3::new(v[0], v[2], v[4]),
                glam::Vec3::new(v[1], v[3], v[5]),
            )
        }
        Err(_) => mesh,
    }
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let size = |i: usize| {
        args.get(i)
            .map(|s| s.parse::<u32>())
            .transpose()
            .map(|s| s.unwrap_or(900))
    };
    match args.first().map(String::as_str) {
        Some("grid") if args.len() >= 3 => {
            let mesh = window(load_mesh(Path::new(&args[1]), None)?);
            let size = size(3)?;
            let mut pic = MeshPicture::render(&mesh, View::FRONT, size, size);
            let c = &mut pic.canvas;
            for g in (0..size).step_by(25) {
                let colour = if g % 100 == 0 { [255, 0, 0] } else { [255, 190, 190] };
                c.line((g as f32, 0.0), (g as f32, size as f32), colour);
                c.line((0.0, g as f32), (size as f32, g as f32), colour);
                if g % 100 == 0 {
                    c.text(g as i32 + 2, 2, &g.to_string(), 1, [200, 0, 0], [255, 255, 255]);
                    c.text(2, g as i32 + 2, &g.to_string(), 1, [200, 0, 0], [255, 255, 255]);
                }
            }
            c.save_png(Path::new(&args[2]))?;
        }
        Some("pick") if args.len() >= 4 => {
            let mesh = window(load_mesh(Path::new(&args[1]), None)?);
            let pixels: BTreeMap<String, [f32; 2]> = toml::from_str(&std::fs::read_to_string(&args[2])?)?;
            let size = size(4)?;
            let pic = MeshPicture::render(&mesh, View::FRONT, size, size);
            let mut vertices = BTreeMap::new();
            for (name, [x, y]) in pixels {
                let t = pic.triangle_at(x as u32, y as u32).ok_or_else(|| anyhow::anyhow!("{name}: no surface under pixel ({x}, {y})"))?;
                let v = mesh.triangles[t as usize]
                    .into_iter()
                    .min_by(|&a, &b| {
                        let d = |v: u32| {
                            let (px, py, _) = pic.project(mesh.positions[v as usize].into());
                            (px - x).powi(2) + (py - y).powi(2)
                        };
                        d(a).total_cmp(&d(b))
                    })
                    .expect("a triangle has three vertices");
                vertices.insert(name, v);
            }
            let name = Path::new(&args[1]).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let corr = Correspondence { mesh: name, mesh_node: None, markerset: "animface41".into(), jaw_hinge: None, vertex_count: None, vertices };
            markerskin::io::write_atomic(Path::new(&args[3]), corr.to_toml()?.as_bytes())?;
        }
        _ => anyhow::bail!("usage: pick_correspondence grid MESH OUT.png [SIZE] | pick MESH PIXELS.toml OUT.toml [SIZE]"),
    }
    Ok(())
}
