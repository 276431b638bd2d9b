//! `markerskin solve-blendshapes`: a take as the rig's own weight curves.

use crate::experiment::chain::prepare_markers;
use crate::export::rig_animation::write_with_weight_animation;
use crate::markerset::Correspondence;
use crate::mesh::load_mesh;
use crate::rig::{solve_take, RestPose, RigBasis, SolveOptions};
use anyhow::{bail, Context, Result};
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct SolveArgs {
    /// A binary glTF (.glb) whose mesh has morph targets (blendshapes).
    #[arg(long)]
    mesh: PathBuf,
    /// The take (.c3d .trc .csv), labelled.
    #[arg(long)]
    take: PathBuf,
    /// Marker → vertex of the rigged mesh (its `mesh_node` names the rig's node).
    #[arg(long)]
    correspondence: PathBuf,
    /// Marker set (preset or TOML); default: the correspondence's.
    #[arg(long)]
    markerset: Option<String>,
    /// Treat 0 0 0 samples as measured.
    #[arg(long)]
    keep_zeros: bool,
    /// The take holds no head motion: do not fit one to its rigid markers.
    #[arg(long)]
    no_head_motion: bool,
    /// What the take's rest frame holds: neutral (all weights 0) or from-take (fitted from the
    /// rest markers' shape; for a take of the rig's own face).
    #[arg(long, default_value = "neutral", value_parser = ["neutral", "from-take"])]
    rest_pose: String,
    /// Pull towards the previous frame's weights (over the targets' mean marker energy).
    #[arg(long, default_value_t = SolveOptions::default().smoothness)]
    smoothness: f64,
    /// Cost per unit of weight, so shapes the markers do not ask for stay at 0.
    #[arg(long, default_value_t = SolveOptions::default().sparsity)]
    sparsity: f64,
    /// A saved RETARGET.json for this mesh instead of retargeting.
    #[arg(long)]
    retarget: Option<PathBuf>,
    /// The weight curves as CSV: frame, time_s, one column per shape.
    #[arg(long)]
    curves: Option<PathBuf>,
    /// Per-frame marker residual, the shapes the markers cannot see, timings, as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Eight evenly spaced frames of the rig posed by the curves, from the front (PNG).
    #[arg(long)]
    contact_sheet: Option<PathBuf>,
    /// The input glTF with the curves as its first animation (every node, material, target and
    /// animation kept).
    #[arg(short, long)]
    output: PathBuf,
}

/// `--rest-pose` as the solver takes it.
pub(crate) fn rest_pose(name: &str) -> RestPose {
    match name {
        "from-take" => RestPose::FromTake,
        _ => RestPose::Neutral,
    }
}

pub fn run_solve(args: SolveArgs) -> Result<()> {
    super::outputs_ready(&[
        ("-o", Some(&args.output), "glb"),
        ("--curves", args.curves.as_deref(), "csv"),
        ("--report", args.report.as_deref(), "json"),
        ("--contact-sheet", args.contact_sheet.as_deref(), "png"),
    ])?;
    let corr = Correspondence::load(&args.correspondence)?;
    let mesh = load_mesh(&args.mesh, corr.mesh_node.as_deref())?;
    if mesh.morph_targets.is_empty() {
        bail!(
            "{}: mesh '{}' has no morph targets (blendshapes) to solve for",
            args.mesh.display(),
            mesh.name
        );
    }
    let set = super::marker_set_for(args.markerset.as_deref(), &corr)?;
    corr.validate(&args.correspondence, mesh.vertex_count(), Some(&set))?;
    let raw = super::read_take(&args.take, args.keep_zeros)?;
    let mut chain = crate::experiment::chain::ChainOptions {
        keep_take_as_is: args.no_head_motion,
        ..Default::default()
    };
    if let Some(p) = &args.retarget {
        chain.saved_retarget = Some(
            crate::retarget::Retarget::load(p)
                .with_context(|| format!("--retarget {}", p.display()))?,
        );
    }
    let context = || format!("{} on {}", args.take.display(), args.mesh.display());
    let markers = prepare_markers(&mesh, &raw, &corr, &args.correspondence, &set, &chain)
        .with_context(context)?;
    for note in &markers.notes {
        eprintln!("warning: {note}");
    }
    let opts = SolveOptions {
        smoothness: args.smoothness,
        sparsity: args.sparsity,
        rest: rest_pose(&args.rest_pose),
    };
    let basis = RigBasis::of_markers(&mesh, &markers.retarget)?;
    let started = std::time::Instant::now();
    let curves =
        solve_take(&markers.take, &markers.retarget, &basis, &opts).with_context(context)?;
    let per_frame_ms = started.elapsed().as_secs_f64() * 1e3 / curves.frames().max(1) as f64;
    let name = format!(
        "markerskin {}",
        args.take
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("take")
    );
    write_with_weight_animation(
        &args.mesh,
        corr.mesh_node.as_deref(),
        &curves,
        &name,
        &args.output,
    )?;
    if let Some(path) = &args.curves {
        crate::io::write_atomic(path, curves.to_csv().as_bytes())?;
    }
    if let Some(path) = &args.contact_sheet {
        let keys = crate::picture::sheet_indices(curves.frames(), 8);
        let positions: Vec<[f32; 3]> = keys
            .iter()
            .flat_map(|&f| mesh.posed(curves.frame(f)))
            .collect();
        let topo = crate::mesh::topology::Topology::new(&mesh);
        let sheet = super::animate::Sheet {
            mesh: &mesh,
            topo: &topo,
            retarget: &markers.retarget,
            positions: &positions,
            keys: &keys,
            rate_hz: curves.rate_hz,
        };
        sheet.draw(None, None)?.save_png(path)?;
    }
    let face = crate::rig::basis::face_size(&markers.retarget);
    let reach = basis.reach();
    let unseen: Vec<&str> = basis
        .shapes
        .iter()
        .zip(basis.seen(face))
        .filter(|(_, seen)| !seen)
        .map(|(n, _)| n.as_str())
        .collect();
    let mean_residual = curves.residual.iter().sum::<f64>() / curves.frames().max(1) as f64;
    if let Some(path) = &args.report {
        let report = json!({
            "take": args.take.display().to_string(),
            "mesh": args.mesh.display().to_string(),
            "frames": curves.frames(),
            "rate_hz": curves.rate_hz,
            "shapes": basis.shapes,
            "markers": basis.markers,
            "face_size": face,
            "reach_over_face": reach.iter().map(|r| r / face).collect::<Vec<_>>(),
            "unseen_shapes": unseen,
            "rest_weights": curves.rest,
            "solve_ms_per_frame": per_frame_ms,
            "marker_residual": curves.residual,
            "marker_residual_over_face": curves.residual.iter().map(|r| r / face).collect::<Vec<_>>(),
        });
        crate::io::write_atomic(path, serde_json::to_string_pretty(&report)?.as_bytes())?;
    }
    eprintln!(
        "{} frames, {} shapes from {} markers: marker residual {:.4} of the face on average, \
         {per_frame_ms:.3} ms per frame; {} shapes the markers cannot see{}",
        curves.frames(),
        basis.shapes.len(),
        basis.markers.len(),
        mean_residual / face,
        unseen.len(),
        if unseen.is_empty() {
            String::new()
        } else {
            format!(" ({})", unseen.join(", "))
        }
    );
    Ok(())
}
