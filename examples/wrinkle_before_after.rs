//! Draws the docs' wrinkle pictures on the embedded head: the frame of EyebrowsMoCap with the
//! most compression, rendered without and with its blended wrinkle map, and the default
//! region masks in texture space.
//!
//! cargo run --release --example wrinkle_before_after -- docs/pictures

use markerskin::bind::{bind, BindOptions};
use markerskin::clean::rigid::{estimate_head_motion, stabilise};
use markerskin::clean::rigid_indices;
use markerskin::deform::{cpu, frames::frame_batch, frames::head_rig};
use markerskin::mesh::topology::Topology;
use markerskin::picture::{contact_sheet, crop_around, View};
use markerskin::wrinkle::{self, picture as wpic, CompressionOptions, LineOptions, NormalMap};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let dir: PathBuf = std::env::args().nth(1).unwrap_or_else(|| ".".into()).into();
    let scene = markerskin::defaults::default_scene("EyebrowsMoCap.trc", None)?;
    let (mesh, raw, set, r) = (scene.mesh, scene.take, scene.set, scene.retarget);
    let track = estimate_head_motion(&raw, &rigid_indices(&raw, &set)?, 0)?;
    let take = stabilise(&raw, &track);
    let amplify = 1.5;
    let compression = wrinkle::compression_track(
        &take,
        &set,
        &CompressionOptions {
            amplify: amplify as f64,
            ..CompressionOptions::default()
        },
    )?;
    let frame = (0..compression.frames())
        .max_by(|&a, &b| {
            let total = |f: usize| compression.weights(f).iter().sum::<f32>();
            total(a).total_cmp(&total(b))
        })
        .unwrap_or(0);
    let topo = Topology::new(&mesh);
    let binding = bind(&mesh, &topo, &r, &set, &BindOptions::default())?;
    let rig = head_rig(&mesh, &r, &set);
    let batch = frame_batch(&take, &r, &binding.marker_names, None, [frame])?;
    let mut positions = vec![[0.0f32; 3]; mesh.vertex_count()];
    cpu::positions(
        &mesh.positions,
        &binding.influences,
        &rig,
        &batch,
        markerskin::deform::RunOptions::positions(amplify, false),
        &mut positions,
    );
    let regions = wrinkle::default_region_maps(&mesh, &r, &set, 1024, &LineOptions::default())?;
    let base = NormalMap::flat(1024, 1024);
    let blended = wrinkle::blend::blend(&base, &regions.maps, &compression.weights(frame))?;
    let markers = r
        .markers
        .iter()
        .map(|m| glam::DVec3::from(m.position).as_vec3());
    let face = crop_around(&mesh, markers, 0.35);
    let view = View::facing(&r.mesh_frame);
    let v = mesh.vertex_count();
    let (mut normals, mut tangents) = (vec![[0.0f32; 3]; v], vec![[0.0f32; 4]; v]);
    markerskin::deform::normals::Normals::new(&mesh, &topo).frame(
        &positions,
        &mut normals,
        &mut tangents,
    );
    let tile = |map: Option<&NormalMap>, label: &str| {
        let mut c =
            wpic::render_deformed(&face, &positions, &normals, &tangents, map, view, 560, 560);
        c.text(8, 8, label, 2, [0, 0, 0], [255, 255, 255]);
        c
    };
    let p: Vec<String> = compression
        .pairs
        .iter()
        .zip(compression.weights(frame))
        .filter(|(_, w)| *w > 0.05)
        .map(|(n, w)| format!("{n} {w:.2}"))
        .collect();
    eprintln!(
        "EyebrowsMoCap frame {frame}, amplify {amplify}: p = {}",
        p.join(", ")
    );
    let sheet = contact_sheet(
        &[
            tile(None, &format!("frame {frame}, no wrinkles")),
            tile(Some(&blended), &format!("frame {frame}, wrinkles")),
        ],
        2,
    );
    sheet.save_png(&dir.join("wrinkles_before_after.png"))?;
    wpic::draw_region_masks(&mesh, &regions, 768).save_png(&dir.join("wrinkle_regions.png"))?;
    blended.save_png(&dir.join("wrinkle_map_blended.png"))?;
    Ok(())
}
