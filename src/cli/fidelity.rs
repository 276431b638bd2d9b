//! `markerskin fidelity`: how faithfully the chain reproduces a performance with known truth.

use crate::bind::Method;
use crate::fidelity::score::{evaluate, FidelityOptions, FidelityReport};
use crate::fidelity::synthetic::{performance, with_lower_teeth, Motion};
use crate::fidelity::Performance;
use crate::markerset::Correspondence;
use crate::mesh::gltf_animation::load_morph_animation;
use crate::mesh::load_mesh;
use crate::picture::{draw_weight_map, View};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;

// It binds every method itself (`--methods`): the chain's `--method` and `--binding` are
// refused, so `--help` does not offer them.
#[derive(clap::Args)]
#[command(mut_arg("method", |a| a.hide(true)), mut_arg("binding", |a| a.hide(true)))]
pub struct FidelityArgs {
    /// A mesh with a morph-target animation (its own performance is the truth); default: the
    /// embedded head with a synthetic performance.
    #[arg(long, requires = "correspondence")]
    mesh: Option<PathBuf>,
    #[arg(long)]
    correspondence: Option<PathBuf>,
    /// A synthetic performance (jaw-brows-smile or asymmetric) instead of the mesh's animation;
    /// `rig`: the synthetic motion's parts as six morph targets of the mesh, played by random
    /// weight curves (for the rig paths, `--methods rig --blendshapes`). With a `--mesh` that
    /// has morph targets: `targets` plays each of them alone in turn (1 s each), and
    /// `random-targets` all of them at once by random weight curves (300 frames, `--seed`), a
    /// performance other than the file's own.
    #[arg(long)]
    synthetic: Option<String>,
    /// Seed of the random weight curves of `--synthetic random-targets` and `rig` (default 1).
    #[arg(long)]
    seed: Option<u64>,
    /// With a synthetic performance: add a lower-teeth part inside the mouth (apart from the
    /// skin, no marker on it) that the synthetic jaw carries rigidly.
    #[arg(long)]
    teeth: bool,
    /// Weighting methods to score (default: every one).
    #[arg(long, value_enum, value_delimiter = ',')]
    methods: Vec<Method>,
    /// Amplifications to score each method at; the first is the headline figure.
    #[arg(long, value_delimiter = ',', default_values_t = [1.0f32])]
    amplify: Vec<f32>,
    #[command(flatten)]
    chain: super::chain_args::ChainArgs,
    /// With a rigged mesh's own animation: also solve the take for the rig's weights
    /// (`solve-blendshapes`) and score the mesh they pose and the weights against the true ones.
    #[arg(long)]
    blendshapes: bool,
    /// What the take's rest frame holds for the blendshape solve: neutral (all weights 0) or
    /// from-take (fitted from the rest markers' shape: the take is the rig's own face).
    /// With --blendshapes only (default neutral).
    #[arg(long, value_parser = ["neutral", "from-take"])]
    rest_pose: Option<String>,
    /// Skip the run with the head motion estimated from the rigid markers and put back.
    #[arg(long)]
    no_head_motion_run: bool,
    /// The per-vertex error of each method on the face, one tile each: relative RMS error over
    /// the frames, blue 0, red at or above the face's RMS motion.
    #[arg(long)]
    picture: Option<PathBuf>,
    /// The first method's per-vertex error as float32 .npy of shape [vertices], with the rest
    /// positions ([vertices, 3]) in a second file beside it (`…_rest.npy`), for analysis.
    #[arg(long)]
    vertex_errors: Option<PathBuf>,
    /// Subdivide the mesh (and its morph targets) uniformly until it has at least this many
    /// vertices before sampling and binding: the fidelity of a mesh far finer than the markers,
    /// on the same surface and the same performance.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=50_000_000))]
    subdivide_to: Option<u64>,
    #[arg(long)]
    json: bool,
}

pub fn run_fidelity(args: FidelityArgs) -> Result<()> {
    super::outputs_ready(&[
        ("--picture", args.picture.as_deref(), "png"),
        ("--vertex-errors", args.vertex_errors.as_deref(), "npy"),
    ])?;
    // An option that would change nothing is refused, not ignored.
    let random = matches!(args.synthetic.as_deref(), Some("random-targets" | "rig"));
    if args.seed.is_some() && !random {
        bail!("--seed goes with --synthetic random-targets or rig, whose curves it draws");
    }
    if args.rest_pose.is_some() && !args.blendshapes {
        bail!("--rest-pose goes with --blendshapes, whose solve it starts from");
    }
    if args.chain.binding.is_some() || args.chain.method.is_some() {
        bail!("fidelity binds every method itself: use --methods, not --method or --binding");
    }
    if args.amplify.iter().any(|a| !(a.is_finite() && *a >= 0.0)) {
        bail!("--amplify takes non-negative numbers");
    }
    let (mesh_path, corr_path) = match (&args.mesh, &args.correspondence) {
        (Some(m), Some(c)) => (m.clone(), c.clone()),
        (None, None) => (
            crate::defaults::asset("assets/LeePerrySmith.glb"),
            crate::defaults::asset("assets/correspondences/LeePerrySmith.toml"),
        ),
        _ => bail!("--mesh and --correspondence go together"),
    };
    let corr = Correspondence::load(&corr_path)?;
    let set = super::marker_set_for(None, &corr)?;
    let mut mesh = load_mesh(&mesh_path, corr.mesh_node.as_deref())?;
    // Subdivision keeps the original vertices first, so the correspondence still holds.
    if let Some(n) = args.subdivide_to {
        mesh = crate::mesh::subdivide::subdivide_to(&mesh, n as usize);
    }
    corr.validate(&corr_path, mesh.vertex_count(), Some(&set))?;
    let synthetic = match (&args.synthetic, &args.mesh) {
        (Some(s), _) => Some(s.clone()),
        (None, None) => Some(Motion::JAW_BROWS_SMILE.name.to_string()),
        (None, Some(_)) => None,
    };
    let perf = match synthetic {
        Some(name) if name == "targets" || name == "random-targets" => {
            if args.teeth {
                bail!("--teeth goes with a synthetic field, not with the mesh's own targets");
            }
            if mesh.morph_targets.is_empty() {
                bail!(
                    "--synthetic {name}: {} has no morph targets to play",
                    mesh_path.display()
                );
            }
            if name == "targets" {
                crate::fidelity::synthetic::targets_in_turn(&mesh, 30.0, 1.0)?
            } else {
                crate::fidelity::synthetic::rig_performance(
                    &mesh,
                    300,
                    30.0,
                    args.seed.unwrap_or(1),
                )?
            }
        }
        Some(name) => {
            let mesh = if args.teeth {
                with_lower_teeth(&mesh, &corr, &set)?
            } else {
                mesh
            };
            if name == "rig" {
                let rigged = crate::fidelity::synthetic::rig(&mesh, &corr, &set)?;
                crate::fidelity::synthetic::rig_performance(
                    &rigged,
                    150,
                    30.0,
                    args.seed.unwrap_or(1),
                )?
            } else {
                let motion = Motion::named(&name).with_context(|| {
                    format!(
                        "--synthetic '{name}': expected jaw-brows-smile, asymmetric, rig, \
                         targets or random-targets"
                    )
                })?;
                performance(&mesh, &corr, &set, &motion)?
            }
        }
        None if args.teeth => bail!("--teeth goes with a synthetic performance"),
        None => {
            // Only glTF carries the morph-weight animation that is the truth.
            let ext = mesh_path.extension().and_then(|e| e.to_str()).unwrap_or("");
            if !["glb", "gltf"].iter().any(|g| ext.eq_ignore_ascii_case(g)) {
                bail!(
                    "--mesh {}: a performance to score comes from a glTF's morph-weight \
                     animation; give a .glb/.gltf, or --synthetic for a synthetic one",
                    mesh_path.display()
                );
            }
            let anim = load_morph_animation(&mesh_path, corr.mesh_node.as_deref())?;
            Performance::from_morph_animation(mesh, &anim)
                .with_context(|| mesh_path.display().to_string())?
        }
    };
    let chain = args.chain.options()?;
    let methods = if args.methods.is_empty() {
        Method::ALL.to_vec()
    } else {
        args.methods.clone()
    };
    let opts = FidelityOptions {
        methods: methods.clone(),
        amplify: args.amplify.clone(),
        chain,
        with_head_motion: !args.no_head_motion_run,
        blendshapes: args.blendshapes.then(|| crate::rig::SolveOptions {
            rest: super::solve::rest_pose(args.rest_pose.as_deref().unwrap_or("neutral")),
            ..Default::default()
        }),
    };
    let report = evaluate(&perf, &corr, &corr_path, &set, &opts)?;
    let errors_of = |m: Method| &report.vertex_errors[m.name()];
    if let Some(path) = &args.vertex_errors {
        let map = errors_of(methods[0]);
        use crate::export::npy::write_npy_f32;
        write_npy_f32(path, &[map.len()], map)?;
        let rest = path.with_file_name(format!(
            "{}_rest.npy",
            path.file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("errors")
        ));
        let flat: Vec<f32> = perf.mesh.positions.iter().flatten().copied().collect();
        write_npy_f32(&rest, &[map.len(), 3], &flat)?;
    }
    if let Some(path) = &args.picture {
        // One tile per method, the face from the front.
        let frame = crate::mesh::morph::mesh_face_frame(&perf.mesh, &corr, &set)?;
        let points = corr
            .vertices
            .values()
            .filter_map(|&v| perf.mesh.positions.get(v as usize))
            .map(|p| glam::Vec3::from(*p));
        let face = crate::picture::crop_around(&perf.mesh, points, 0.4);
        let names = methods.iter().map(|m| m.name()).chain(
            report
                .blendshapes
                .as_ref()
                .map(|_| crate::fidelity::rig::RUN),
        );
        let tiles: Vec<_> = names
            .map(|name| {
                let overall = report
                    .runs
                    .iter()
                    .find(|r| r.method == name && !r.head_motion)
                    .map_or(f64::NAN, |r| r.score.overall);
                let title = format!("{name}: {overall:.3}");
                let map = &report.vertex_errors[name];
                draw_weight_map(&face, map, View::facing(&frame), 480, &title)
            })
            .collect();
        crate::picture::contact_sheet(&tiles, tiles.len().min(4)).save_png(path)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report);
    }
    Ok(())
}

fn print_table(r: &FidelityReport) {
    println!(
        "{}: {} vertices, {} frames, {} markers (take at {:.4} m per mesh unit)",
        r.performance, r.vertices, r.frames, r.markers, r.metres_per_unit
    );
    println!(
        "{:<18} {:>7} {:>5} {:>8} {:>6} {:>6} {:>8} {:>9} {:>10}  worst region",
        "method",
        "amplify",
        "head",
        "overall",
        "skin",
        "apart",
        "markers",
        "amplitude",
        "lips open"
    );
    for run in &r.runs {
        let s = &run.score;
        let worst = s
            .regions
            .iter()
            .max_by(|a, b| a.1.error.total_cmp(&b.1.error))
            .map_or(String::new(), |(n, g)| format!("{n} {:.3}", g.error));
        println!(
            "{:<18} {:>7.2} {:>5} {:>8.3} {:>6.3} {:>6} {:>8.3} {:>9.3} {:>10}  {worst}",
            run.method,
            run.amplify,
            if run.head_motion { "on" } else { "off" },
            s.overall,
            s.skin,
            s.apart.map_or("-".into(), |a| format!("{a:.3}")),
            s.at_markers,
            s.amplitude,
            s.lips_open.map_or("-".into(), |l| format!("{l:.3}")),
        );
    }
    // The head pose is the same for every method: said once.
    if let Some(h) = r.runs.iter().find_map(|run| run.head_pose.as_ref()) {
        println!(
            "head motion estimated where the performance has none: turned {:.3}° on average \
             (p95 {:.3}°), the markers moved {:.2} mm RMS",
            h.mean_turn_deg, h.p95_turn_deg, h.rms_shift_mm
        );
    }
    for (m, a) in &r.best_amplify {
        println!("lowest error for {m}: amplify {a}");
    }
    // The named spans of the first run (each target alone), worst first, those that move the
    // face at all.
    if let Some(run) = r.runs.first().filter(|run| !run.score.segments.is_empty()) {
        let mut spans: Vec<_> = run.score.segments.iter().collect();
        // A span that moves nothing ('-') goes last.
        let error = |s: &crate::fidelity::score::SegmentScore| s.error.unwrap_or(f64::NEG_INFINITY);
        spans.sort_by(|a, b| error(b).total_cmp(&error(a)));
        println!(
            "{} alone, {} (worst first: overall, skin, share of the motion; '-': moves \
             nothing there):",
            spans.len(),
            run.method
        );
        let shown = |e: Option<f64>| e.map_or("-".into(), |e| format!("{e:.3}"));
        for s in spans {
            println!(
                "  {:<24} {:>7} {:>7}  {:>5.1} %",
                s.name,
                shown(s.error),
                shown(s.skin),
                100.0 * s.share_of_motion
            );
        }
    }
    if let Some(b) = &r.blendshapes {
        let seen = b.shapes.iter().filter(|s| s.seen).count();
        println!(
            "blendshape weights: RMS error {:.3} over the {seen} shapes the markers see, {:.3} over \
             the {} they do not (full weight moves no marker by {} of the face); marker residual \
             {:.4} of the face",
            b.rms_seen,
            b.rms_unseen,
            b.shapes.len() - seen,
            crate::rig::basis::SEEN,
            b.residual
        );
        let unseen: Vec<&str> = b
            .shapes
            .iter()
            .filter(|s| !s.seen)
            .map(|s| s.name.as_str())
            .collect();
        if !unseen.is_empty() {
            println!("  not seen by the markers: {}", unseen.join(", "));
        }
    }
}
