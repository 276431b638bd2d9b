//! `markerskin propose-correspondence`: the whole correspondence from a few landmarks, by
//! registering a template head (the default) or by the RBF network from a take.

use super::retarget::{around, load_inputs, NetworkArgs};
use crate::defaults::asset;
use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::topology::Topology;
use crate::mesh::{load_mesh, Mesh};
use crate::picture::{draw_points_on_mesh, SurfacePoint, View};
use crate::register::{register, RegisterOptions, Template};
use anyhow::{bail, Context, Result};
use std::collections::BTreeSet;
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProposeMethod {
    /// Fit a template head with a full correspondence onto the mesh (non-rigid ICP).
    Template,
    /// Place the take's rest markers with the RBF network trained on the landmarks.
    Rbf,
}

#[derive(clap::Args)]
pub struct ProposeArgs {
    /// The new head.
    #[arg(long)]
    mesh: PathBuf,
    /// A correspondence file with at least 6 hand-picked landmark pairs on the new head.
    #[arg(long)]
    landmarks: PathBuf,
    #[arg(long, value_enum, default_value_t = ProposeMethod::Template)]
    method: ProposeMethod,
    /// Template head (default: the embedded LeePerrySmith head).
    #[arg(long, requires = "template_correspondence")]
    template: Option<PathBuf>,
    /// The template's full correspondence (default: the embedded head's).
    #[arg(long)]
    template_correspondence: Option<PathBuf>,
    /// For --method rbf: a take with the marker set's names (its rest frame gives the layout).
    #[arg(long)]
    take: Option<PathBuf>,
    /// Subdivide the new head uniformly until it has at least this many vertices before
    /// registering (its own vertices keep their indices, so the landmarks hold): the
    /// correspondence is then for `animate --subdivide-to` with the same number.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=50_000_000))]
    subdivide_to: Option<u64>,
    #[command(flatten)]
    network: NetworkArgs,
    /// A picture of the proposal on the mesh (ringed: doubtful for the template method,
    /// proposed for rbf).
    #[arg(long)]
    picture: Option<PathBuf>,
    /// Each marker's confidence as JSON (template method).
    #[arg(long)]
    report: Option<PathBuf>,
    /// The proposed correspondence TOML.
    #[arg(short, long)]
    output: PathBuf,
    /// Write the proposal even when most markers are doubtful (by default that is refused:
    /// landmarks picked on the wrong points, or on another object).
    #[arg(long)]
    keep_doubtful: bool,
}

pub fn run(args: ProposeArgs) -> Result<()> {
    let outputs = [
        ("-o", Some(args.output.as_path()), "toml"),
        ("--picture", args.picture.as_deref(), "png"),
        ("--report", args.report.as_deref(), "json"),
    ];
    super::outputs_ready(&outputs)?;
    super::outputs_apart(
        &[
            ("--mesh", Some(&args.mesh)),
            ("--landmarks", Some(&args.landmarks)),
            ("--template", args.template.as_deref()),
            (
                "--template-correspondence",
                args.template_correspondence.as_deref(),
            ),
            ("--take", args.take.as_deref()),
        ],
        &outputs,
    )?;
    let (mut proposal, mesh, set, ringed) = match args.method {
        ProposeMethod::Template => by_template(&args)?,
        ProposeMethod::Rbf => by_network(&args)?,
    };
    // The landmarks may not say which mesh they are on; the proposal does, and how many
    // vertices its indices refer to (the head subdivided, with --subdivide-to).
    if proposal.mesh.is_empty() {
        proposal.mesh = args.mesh.display().to_string();
    }
    proposal.vertex_count = Some(mesh.vertex_count());
    crate::io::write_atomic(&args.output, proposal.to_toml()?.as_bytes())?;
    if let Some(path) = &args.picture {
        let names: Vec<String> = proposal.vertices.keys().cloned().collect();
        let points: Vec<[f64; 3]> = proposal
            .vertices
            .values()
            .map(|&v| {
                glam::Vec3::from(mesh.positions[v as usize])
                    .as_dvec3()
                    .to_array()
            })
            .collect();
        let frame = crate::face_frame::FaceFrame::from_markers(&names, &points, &set)?;
        let marks: Vec<SurfacePoint> = names
            .iter()
            .zip(&points)
            .map(|(name, p)| SurfacePoint {
                name,
                position: glam::DVec3::from(*p).as_vec3(),
                region: set.get(name).map(|d| d.region),
                ringed: ringed.contains(name),
            })
            .collect();
        draw_points_on_mesh(&around(&mesh, &marks), &marks, View::facing(&frame), 900)
            .save_png(path)?;
    }
    Ok(())
}

type Proposed = (Correspondence, Mesh, MarkerSet, BTreeSet<String>);

fn by_template(args: &ProposeArgs) -> Result<Proposed> {
    if args.take.is_some() {
        bail!("--take is for --method rbf; the template method needs no take");
    }
    let landmarks = Correspondence::load(&args.landmarks)?;
    let mut mesh = load_mesh(&args.mesh, landmarks.mesh_node.as_deref())?;
    if let Some(n) = args.subdivide_to {
        mesh = crate::mesh::subdivide::subdivide_to(&mesh, n as usize);
    }
    let set = super::marker_set_for(args.network.markerset.as_deref(), &landmarks)?;
    let corr_path = args
        .template_correspondence
        .clone()
        .unwrap_or_else(|| asset("assets/correspondences/LeePerrySmith.toml"));
    let template_corr = Correspondence::load(&corr_path)?;
    let template_path = args
        .template
        .clone()
        .unwrap_or_else(|| asset("assets/LeePerrySmith.glb"));
    let template_mesh = load_mesh(&template_path, template_corr.mesh_node.as_deref())?;
    if mesh.faces_inward() {
        eprintln!(
            "warning: {}: its triangles face inward (their normals point into the head), so the \
             fit's normal agreement fails: flip the winding",
            args.mesh.display()
        );
    }
    let (topo, template_topo) = (Topology::new(&mesh), Topology::new(&template_mesh));
    let template = Template {
        mesh: &template_mesh,
        topo: &template_topo,
        correspondence: &template_corr,
        correspondence_path: &corr_path,
    };
    let proposal = register(
        &template,
        &mesh,
        &topo,
        &landmarks,
        &args.landmarks,
        &set,
        &RegisterOptions::default(),
    )
    .with_context(|| format!("{} onto {}", template_path.display(), args.mesh.display()))?;
    if let Some(path) = &args.report {
        let json = serde_json::to_string_pretty(&proposal)?;
        crate::io::write_atomic(path, json.as_bytes())?;
    }
    let mut doubtful = BTreeSet::new();
    for m in proposal.markers.iter().filter(|m| !m.warnings.is_empty()) {
        eprintln!("warning: {}: {}", m.name, m.warnings.join("; "));
        doubtful.insert(m.name.clone());
    }
    eprintln!(
        "{} markers: {} landmarks, {} carried from {} onto {} vertices ({} ICP rounds, {:.0} % \
         of the template matched, {:.1} s); {} doubtful",
        proposal.markers.len(),
        proposal.markers.iter().filter(|m| m.landmark).count(),
        proposal.markers.iter().filter(|m| !m.landmark).count(),
        template_path.display(),
        mesh.vertex_count(),
        proposal.icp_rounds,
        100.0 * proposal.matched,
        proposal.seconds,
        doubtful.len()
    );
    let carried = proposal.markers.iter().filter(|m| !m.landmark).count();
    if 2 * doubtful.len() > carried && !args.keep_doubtful {
        bail!(
            "{}: {} of the {carried} markers carried are doubtful, so the landmarks are likely \
             on the wrong points (check them with inspect --grid-picture{}); no correspondence \
             written (--keep-doubtful writes it anyway)",
            args.landmarks.display(),
            doubtful.len(),
            if args.report.is_some() {
                "; --report has the fit"
            } else {
                ""
            }
        );
    }
    Ok((proposal.correspondence, mesh, set, doubtful))
}

fn by_network(args: &ProposeArgs) -> Result<Proposed> {
    let Some(take) = &args.take else {
        bail!("--method rbf needs --take (its rest frame gives the marker layout)");
    };
    if args.template.is_some() || args.report.is_some() || args.subdivide_to.is_some() {
        bail!("--template, --report and --subdivide-to are for --method template");
    }
    let n = &args.network;
    let inputs = load_inputs(take, &args.mesh, &args.landmarks, n.markerset.as_deref())?;
    let proposal = crate::retarget::propose::propose_correspondence(
        &inputs.take,
        crate::retarget::rest_frame(&inputs.take, n.rest_frame)?,
        &inputs.mesh,
        &inputs.corr,
        &args.landmarks,
        &inputs.set,
        n.kernel,
        n.mode,
        n.length_unit,
    )
    .with_context(|| format!("{} onto {}", take.display(), args.mesh.display()))?;
    let proposed: BTreeSet<String> = proposal
        .vertices
        .keys()
        .filter(|k| !inputs.corr.vertices.contains_key(*k))
        .cloned()
        .collect();
    eprintln!(
        "{} markers: {} landmarks, {} proposed",
        proposal.vertices.len(),
        inputs.corr.vertices.len(),
        proposed.len()
    );
    Ok((proposal, inputs.mesh, inputs.set, proposed))
}
