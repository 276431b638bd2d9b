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

/// A morph that shrinks the head below a tenth of its size or turns most of its triangles
/// inside out (a negative or zero scale among the parameters) makes no head: refused by name.
fn refuse_collapse_or_inversion(
    mesh: &crate::mesh::Mesh,
    out: &crate::mesh::Mesh,
    params: &str,
) -> Result<()> {
    let size = |m: &crate::mesh::Mesh| {
        let (lo, hi) = m.bounds();
        glam::Vec3::from(hi).distance(glam::Vec3::from(lo))
    };
    if size(out) < 0.1 * size(mesh) {
        bail!(
            "--age-regression {params}: the morph shrinks the head to {:.1} % of its size; its \
             parameters are out of range",
            100.0 * size(out) / size(mesh)
        );
    }
    // Whether each triangle faces away from the mesh's centre: a mirror turns its normal, a
    // negative scale through the centre turns where it sits, either one turns this.
    let outward = |m: &crate::mesh::Mesh, t: &[u32; 3], centre: glam::Vec3| {
        let p = |i: usize| glam::Vec3::from(m.positions[t[i] as usize]);
        (p(1) - p(0))
            .cross(p(2) - p(0))
            .dot((p(0) + p(1) + p(2)) / 3.0 - centre)
            > 0.0
    };
    let centre = |m: &crate::mesh::Mesh| {
        m.positions
            .iter()
            .map(|&p| glam::Vec3::from(p))
            .sum::<glam::Vec3>()
            / m.vertex_count().max(1) as f32
    };
    let (c_in, c_out) = (centre(mesh), centre(out));
    let flipped = mesh
        .triangles
        .iter()
        .filter(|t| outward(mesh, t, c_in) != outward(out, t, c_out))
        .count();
    if 2 * flipped > mesh.triangles.len() {
        bail!(
            "--age-regression {params}: the morph turns {flipped} of the {} triangles inside \
             out; its parameters are out of range",
            mesh.triangles.len()
        );
    }
    Ok(())
}

/// What the input glTF holds beyond the mesh morphed (its other nodes, its animations), said
/// once, since the output is that mesh alone.
fn dropped_parts(path: &std::path::Path) -> Option<String> {
    let g = gltf::Gltf::open(path).ok()?;
    let (nodes, animations) = (g.nodes().count(), g.animations().count());
    (nodes > 1 || animations > 0).then(|| {
        format!(
            "warning: {}: morph writes the morphed mesh alone: the file's other {} nodes and its \
             {animations} animations are not carried",
            path.display(),
            nodes.saturating_sub(1)
        )
    })
}

pub fn run_morph(args: MorphArgs) -> Result<()> {
    let outputs = [("-o", Some(args.output.as_path()), "glb")];
    super::outputs_ready(&outputs)?;
    super::outputs_apart(
        &[
            ("--mesh", Some(&args.mesh)),
            ("--correspondence", args.correspondence.as_deref()),
        ],
        &outputs,
    )?;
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
    refuse_collapse_or_inversion(&mesh, &out, &args.age_regression)?;
    if out.normals.is_none() {
        let v = out.vertex_count();
        let (mut n, mut t) = (vec![[0.0f32; 3]; v], vec![[0.0f32; 4]; v]);
        crate::deform::cpu::normals(&out, &Topology::new(&out), &out.positions, &mut n, &mut t);
        out.normals = Some(n);
    }
    crate::export::glb::write_glb(&args.output, &out, None)?;
    if let Some(note) = dropped_parts(&args.mesh) {
        eprintln!("{note}");
    }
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
