//! `markerskin bind`.

use crate::bind::{bind, BindOptions, Binding, Method};
use crate::markerset::MarkerSet;
use crate::mesh::{load_mesh, topology::Topology, Mesh};
use crate::picture::{draw_uv_weight_map, draw_weight_map, View};
use crate::retarget::Retarget;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct BindArgs {
    #[arg(long)]
    mesh: PathBuf,
    /// RETARGET.json from `markerskin retarget` for this mesh.
    #[arg(long)]
    retarget: PathBuf,
    #[arg(long, value_enum, default_value_t = Method::Biharmonic)]
    method: Method,
    /// Fit the weights to the mesh's own blendshapes (morph targets), with the biharmonic
    /// weights as the prior where the rig says nothing: `--method rig`.
    #[arg(long, conflicts_with = "method")]
    from_rig: bool,
    /// Influences kept per vertex.
    #[arg(short, long, default_value_t = 8)]
    k: usize,
    /// σ of the plain Gaussian (eq. 8.26), radians.
    #[arg(long, default_value_t = 0.05)]
    sigma: f64,
    /// Skip the surface restriction at the mouth and eyes (§8.4.3).
    #[arg(long)]
    no_restrict: bool,
    /// Leave the teeth and the mouth's inside (parts no marker reaches) off the jaw hinge: they
    /// are weighed in the projection as the thesis weighs every vertex.
    #[arg(long)]
    no_jaw: bool,
    /// Marker set (preset or TOML); default: the one the retarget names.
    #[arg(long)]
    markerset: Option<String>,
    /// One PNG per marker (texture space when the mesh has UVs, a front view otherwise) and a
    /// vertex-coloured binding.glb.
    #[arg(long)]
    weight_maps: Option<PathBuf>,
    /// What the binding did, as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
    /// BINDING.bin.
    #[arg(short, long)]
    output: PathBuf,
}

pub fn run_bind(args: BindArgs) -> Result<()> {
    // A folder: probed as a file inside it.
    let weight_probe = args.weight_maps.as_ref().map(|d| d.join("binding.glb"));
    let outputs = [
        ("-o", Some(args.output.as_path()), "bin"),
        ("--report", args.report.as_deref(), "json"),
        ("--weight-maps", weight_probe.as_deref(), "glb"),
    ];
    super::outputs_ready(&outputs)?;
    super::outputs_apart(
        &[
            ("--mesh", Some(&args.mesh)),
            ("--retarget", Some(&args.retarget)),
        ],
        &outputs,
    )?;
    let retarget = Retarget::load(&args.retarget)?;
    let markers = crate::bind::influence_slots(&retarget);
    if args.k > markers {
        bail!(
            "-k {}: the retarget has {markers} markers (the jaw's virtual ones counted), so a \
             vertex can have no more influences",
            args.k
        );
    }
    let mesh = load_mesh(&args.mesh, retarget.mesh_node.as_deref())?;
    let set = match &args.markerset {
        Some(s) => MarkerSet::resolve(s)?,
        // A retarget records its set by name: one read from a file is named again here.
        None => MarkerSet::resolve(&retarget.markerset).with_context(|| {
            format!(
                "{}: the retarget was made with marker set '{}'; name its file with --markerset",
                args.retarget.display(),
                retarget.markerset
            )
        })?,
    };
    let opts = BindOptions {
        method: if args.from_rig {
            Method::Rig
        } else {
            args.method
        },
        k: args.k,
        sigma_rad: args.sigma,
        restrict: !args.no_restrict,
        jaw: !args.no_jaw,
    };
    retarget
        .check_mesh(&mesh, &crate::mesh::content_hash(&mesh))
        .with_context(|| format!("--retarget {}", args.retarget.display()))?;
    let topo = Topology::new(&mesh);
    let mut binding = bind(&mesh, &topo, &retarget, &set, &opts)
        .with_context(|| format!("{} with {}", args.mesh.display(), args.retarget.display()))?;
    binding.mesh = args.mesh.display().to_string();
    binding.save(&args.output)?;
    if let Some(path) = &args.report {
        crate::io::write_atomic(
            path,
            serde_json::to_string_pretty(&binding.report)?.as_bytes(),
        )?;
    }
    if let Some(dir) = &args.weight_maps {
        write_weight_maps(&mesh, &binding, &retarget, dir)?;
    }
    let r = &binding.report;
    eprintln!(
        "{} vertices bound ({} by the head alone), {} restricted, {} eyelid-re-weighted; mean rigid share {:.3}",
        r.bound_vertices, r.outside_ring, r.restricted_vertices, r.reweighted_vertices, r.mean_rigid_share
    );
    for note in &r.notes {
        eprintln!("note: {note}");
    }
    for left in &r.left_out {
        eprintln!("warning: {left}");
    }
    Ok(())
}

/// A distinct colour per marker (hues a golden angle apart).
fn marker_colour(m: usize) -> [f32; 3] {
    let h = (m as f32 * 0.618_034).fract() * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [r * 230.0, g * 230.0, b * 230.0]
}

fn write_weight_maps(
    mesh: &Mesh,
    binding: &Binding,
    retarget: &Retarget,
    dir: &Path,
) -> Result<()> {
    let view = View::facing(&retarget.mesh_frame);
    for (m, name) in binding.marker_names.iter().enumerate() {
        let w = binding.weight_map(m as u32);
        let title = format!("{name} ({})", binding.options.method.name());
        let canvas = match draw_uv_weight_map(mesh, &w, 1024) {
            Some(mut c) => {
                c.text(6, 6, &title, 2, [0, 0, 0], [255, 255, 255]);
                c
            }
            None => draw_weight_map(mesh, &w, view, 800, &title),
        };
        canvas.save_png(&dir.join(format!("{name}.png")))?;
    }
    // Each vertex: its markers' colours mixed by weight, the rigid share white.
    let k = binding.influences.k;
    let colours: Vec<[u8; 3]> = (0..binding.vertex_count())
        .map(|v| {
            let mut c = [0.0f32; 3];
            let mut sum = 0.0;
            for s in 0..k {
                let (m, w) = (
                    binding.influences.markers[v * k + s],
                    binding.influences.weights[v * k + s],
                );
                let mc = marker_colour(m as usize);
                for i in 0..3 {
                    c[i] += w * mc[i];
                }
                sum += w;
            }
            c.map(|x| (x + (1.0 - sum).max(0.0) * 255.0).clamp(0.0, 255.0) as u8)
        })
        .collect();
    // The weights as colours only: a rig's blendshapes stay out of this picture.
    let path = dir.join("binding.glb");
    if mesh.morph_targets.is_empty() {
        crate::export::glb::write_glb(&path, mesh, Some(&colours))?;
    } else {
        let plain = crate::mesh::Mesh {
            morph_targets: Vec::new(),
            ..mesh.clone()
        };
        crate::export::glb::write_glb(&path, &plain, Some(&colours))?;
    }
    Ok(())
}
