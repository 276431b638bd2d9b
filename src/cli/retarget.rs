//! `markerskin retarget`.

use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::{load_mesh, Mesh};
use crate::picture::{draw_points_on_mesh, SurfacePoint, View};
use crate::retarget::holdout::{evaluate_holdout, HoldoutOptions};
use crate::retarget::motion::MotionScaling;
use crate::retarget::rbf::Kernel;
use crate::retarget::{retarget, Mode, Placement, Retarget, RetargetOptions};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct NetworkArgs {
    /// Radial function (thesis eq. 8.11, 8.12, 8.17).
    #[arg(long, value_enum, default_value_t = Kernel::Multiquadric)]
    pub(super) kernel: Kernel,
    /// thesis: the kernel sum as written; improved: similarity pre-alignment + affine term.
    #[arg(long, value_enum, default_value_t = Mode::Improved)]
    pub(super) mode: Mode,
    /// Length unit L in metres of the take.
    #[arg(long, default_value_t = 0.1)]
    pub(super) length_unit: f64,
    /// Take frame used as the rest pose (default: the first frame where every marker is
    /// present).
    #[arg(long)]
    pub(super) rest_frame: Option<usize>,
    /// Marker set (preset name or TOML); default: the one the correspondence names.
    #[arg(long)]
    pub(super) markerset: Option<String>,
}

#[derive(clap::Args)]
pub struct RetargetArgs {
    /// The (clean) take whose markers are retargeted.
    #[arg(long)]
    take: PathBuf,
    #[arg(long)]
    mesh: PathBuf,
    /// Marker name → vertex file for this mesh.
    #[arg(long)]
    correspondence: PathBuf,
    #[command(flatten)]
    network: NetworkArgs,
    /// Motion scaling: one similarity fitted to the rigid markers (default), the global face
    /// box (eq. 8.18) or oriented boxes per area (eq. 8.19-8.24).
    #[arg(long, value_enum, default_value_t = MotionScaling::Similarity)]
    scaling: MotionScaling,
    /// Keep network-placed markers where the network puts them, off the surface.
    #[arg(long)]
    no_snap: bool,
    /// Hide this fraction of the correspondence pairs, retarget them from the rest and print a
    /// per-marker error table for every kernel (thesis Table 8.1).
    #[arg(long)]
    evaluate_holdout: Option<f64>,
    #[arg(long, default_value_t = 1)]
    holdout_seed: u64,
    /// Random splits averaged by the holdout evaluation.
    #[arg(long, default_value_t = 1)]
    holdout_rounds: usize,
    /// The holdout table as JSON.
    #[arg(long)]
    holdout_report: Option<PathBuf>,
    /// A front view of the mesh with the retargeted markers (ringed: placed by the network).
    #[arg(long)]
    picture: Option<PathBuf>,
    #[arg(short, long)]
    output: PathBuf,
}

pub(super) struct Inputs {
    pub(super) take: crate::mocap::Take,
    pub(super) mesh: Mesh,
    pub(super) corr: Correspondence,
    pub(super) set: MarkerSet,
}

pub(super) fn load_inputs(
    take: &Path,
    mesh: &Path,
    corr: &Path,
    set: Option<&str>,
) -> Result<Inputs> {
    let corr_file = super::load_correspondence(corr, mesh)?;
    let take = super::read_take(take, false)?;
    let mesh = load_mesh(mesh, corr_file.mesh_node.as_deref())?;
    let set = super::marker_set_for(set, &corr_file)?;
    Ok(Inputs {
        take,
        mesh,
        corr: corr_file,
        set,
    })
}

pub fn run_retarget(args: RetargetArgs) -> Result<()> {
    let outputs = [
        ("-o", Some(args.output.as_path()), "json"),
        ("--holdout-report", args.holdout_report.as_deref(), "json"),
        ("--picture", args.picture.as_deref(), "png"),
    ];
    super::outputs_ready(&outputs)?;
    super::outputs_apart(
        &[
            ("--take", Some(&args.take)),
            ("--mesh", Some(&args.mesh)),
            ("--correspondence", Some(&args.correspondence)),
        ],
        &outputs,
    )?;
    let n = &args.network;
    let inputs = load_inputs(
        &args.take,
        &args.mesh,
        &args.correspondence,
        n.markerset.as_deref(),
    )?;
    let opts = RetargetOptions {
        kernel: n.kernel,
        mode: n.mode,
        length_unit_m: n.length_unit,
        rest_frame: n.rest_frame,
        scaling: args.scaling,
        snap: !args.no_snap,
    };
    let context = || format!("{} onto {}", args.take.display(), args.mesh.display());
    let mut result = retarget(
        &inputs.take,
        &inputs.mesh,
        &inputs.corr,
        &args.correspondence,
        &inputs.set,
        &opts,
    )
    .with_context(context)?;
    result.mesh = args.mesh.display().to_string();
    result.take = args.take.display().to_string();
    if let Some(fraction) = args.evaluate_holdout {
        let report = evaluate_holdout(
            &inputs.take,
            &inputs.mesh,
            &inputs.corr,
            &args.correspondence,
            &HoldoutOptions {
                fraction,
                seed: args.holdout_seed,
                rounds: args.holdout_rounds,
                kernels: Kernel::ALL.to_vec(),
                mode: opts.mode,
                length_unit_m: opts.length_unit_m,
                rest_frame: crate::retarget::rest_frame(&inputs.take, opts.rest_frame)?,
                snap: opts.snap,
            },
        )
        .with_context(context)?;
        print!("{}", report.table());
        if let Some(path) = &args.holdout_report {
            crate::io::write_atomic(path, serde_json::to_string_pretty(&report)?.as_bytes())?;
        }
    }
    result.save(&args.output)?;
    if let Some(path) = &args.picture {
        draw_retarget(&inputs.mesh, &result, &inputs.set, 900).save_png(path)?;
    }
    let placed = result
        .markers
        .iter()
        .filter(|m| m.placement == Placement::Network)
        .count();
    eprintln!(
        "{} markers: {} from the correspondence, {placed} placed by the {} network ({:?} mode)",
        result.markers.len(),
        result.markers.len() - placed,
        opts.kernel.name(),
        opts.mode
    );
    Ok(())
}

/// The mesh seen along its face frame with every retargeted marker.
pub fn draw_retarget(
    mesh: &Mesh,
    r: &Retarget,
    set: &MarkerSet,
    size: u32,
) -> crate::picture::Canvas {
    let view = View::facing(&r.mesh_frame);
    let points: Vec<SurfacePoint> = r
        .markers
        .iter()
        .map(|m| SurfacePoint {
            name: &m.name,
            position: glam::DVec3::from(m.position).as_vec3(),
            region: set.get(&m.name).map(|d| d.region),
            ringed: m.placement == Placement::Network,
        })
        .collect();
    draw_points_on_mesh(&around(mesh, &points), &points, view, size)
}

/// The mesh cropped to the markers' box grown by half its size, so the face fills the picture.
pub(super) fn around(mesh: &Mesh, points: &[SurfacePoint]) -> Mesh {
    crate::picture::crop_around(mesh, points.iter().map(|p| p.position), 0.5)
}
