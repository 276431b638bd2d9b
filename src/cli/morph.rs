//! `markerskin morph`: age regression and shape changes of a head (thesis eq. 8.1–8.8).

use crate::markerset::Correspondence;
use crate::mesh::morph::{mesh_face_frame, morph, MorphParams};
use crate::mesh::{load_mesh, topology::Topology};
use anyhow::{bail, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct MorphArgs {
    mesh: PathBuf,
    /// A preset (none, child, toddler, round, long, alien) or a TOML file of eq. 8.4's
    /// parameters ([head], [nose_bridge], [nose_tip], [cheeks] with k, n, m, alpha_deg).
    #[arg(long)]
    age_regression: String,
    /// Places the head centre and axes from the marker vertices (the face frame retargeting
    /// uses). Without it: the bounding box's centre, +Y up, +Z forward (glTF's convention).
    #[arg(long)]
    correspondence: Option<PathBuf>,
    #[arg(short, long)]
    output: PathBuf,
}

pub fn run_morph(args: MorphArgs) -> Result<()> {
    super::outputs_ready(&[("-o", Some(&args.output), "glb")])?;
    let params = MorphParams::resolve(&args.age_regression)?;
    let corr = args
        .correspondence
        .as_ref()
        .map(|p| Correspondence::load(p))
        .transpose()?;
    let mesh = load_mesh(
        &args.mesh,
        corr.as_ref().and_then(|c| c.mesh_node.as_deref()),
    )?;
    let frame = match &corr {
        Some(c) => {
            let set = super::marker_set_for(None, c)?;
            mesh_face_frame(&mesh, c, &set)?
        }
        None => {
            let (lo, hi) = mesh.bounds();
            let centre = (glam::Vec3::from(lo) + glam::Vec3::from(hi)).as_dvec3() * 0.5;
            crate::face_frame::FaceFrame::new(centre, glam::DVec3::Y, glam::DVec3::Z)?
        }
    };
    let mut out = morph(&mesh, &frame, &params);
    // No age or shape moves a head by a thousand times its own size: such parameters (or
    // infinite ones) are refused, not written.
    let (lo, hi) = mesh.bounds();
    let size = glam::Vec3::from(hi).distance(glam::Vec3::from(lo));
    if let Some(v) = (0..out.vertex_count()).find(|&v| {
        let d = glam::Vec3::from(out.positions[v]).distance(glam::Vec3::from(mesh.positions[v]));
        !(d <= 1e3 * size)
    }) {
        bail!(
            "--age-regression {}: the morph sends vertex {v} to {:?}; its parameters are out of range",
            args.age_regression,
            out.positions[v]
        );
    }
    if out.normals.is_none() {
        let v = out.vertex_count();
        let (mut n, mut t) = (vec![[0.0f32; 3]; v], vec![[0.0f32; 4]; v]);
        crate::deform::cpu::normals(&out, &Topology::new(&out), &out.positions, &mut n, &mut t);
        out.normals = Some(n);
    }
    crate::export::glb::write_glb(&args.output, &out, None)?;
    let moved = mesh
        .positions
        .iter()
        .zip(&out.positions)
        .map(|(a, b)| glam::Vec3::from(*a).distance(glam::Vec3::from(*b)))
        .fold(0.0, f32::max);
    let targets = match out.morph_targets.len() {
        0 => String::new(),
        n => format!(", its {n} morph targets morphed with it"),
    };
    eprintln!(
        "{}: {} vertices, the same topology; largest move {moved:.4} mesh units{targets}",
        args.output.display(),
        out.vertex_count()
    );
    Ok(())
}
