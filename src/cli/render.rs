//! `markerskin render`: an experiment's stimuli (or one stimulus from --mesh/--take), rendered
//! headless into a tree named by condition, with a manifest; `markerskin demo` runs the main
//! job on the embedded data.

use crate::bind::Method;
use crate::experiment::spec::{Conditions, MeshEntry, RenderSettings, TakeEntry};
use crate::experiment::{run_experiment, Experiment, Shard, Summary};
use crate::gpu::{Engine, EnginePreference};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Meshes × takes × conditions (TOML); see `experiment::spec`. Its `[chain]`, conditions
    /// and `[render]` are the experiment's, so the flags that set them for one stimulus are
    /// refused beside it rather than ignored.
    #[arg(long, conflicts_with_all = [
        "mesh", "take", "correspondence", "method", "kernel", "mode", "scaling", "k", "retarget",
        "binding", "amplify", "no_wrinkles", "no_head_motion", "seconds", "width", "height", "fps",
    ])]
    experiment: Option<PathBuf>,
    #[arg(long, requires_all = ["take", "correspondence"])]
    mesh: Option<PathBuf>,
    #[arg(long)]
    take: Option<PathBuf>,
    #[arg(long)]
    correspondence: Option<PathBuf>,
    #[command(flatten)]
    chain: super::chain_args::ChainArgs,
    #[arg(long, default_value_t = 1.0)]
    amplify: f64,
    #[arg(long)]
    no_wrinkles: bool,
    #[arg(long)]
    no_head_motion: bool,
    /// A part of the take: START,END in seconds.
    #[arg(long, value_delimiter = ',')]
    seconds: Option<Vec<f64>>,
    /// Frame width, pixels (1…8192).
    #[arg(long, default_value_t = 1280, value_parser = clap::value_parser!(u32).range(1..=8192))]
    width: u32,
    /// Frame height, pixels (1…8192).
    #[arg(long, default_value_t = 720, value_parser = clap::value_parser!(u32).range(1..=8192))]
    height: u32,
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// PNG frames only, no MP4.
    #[arg(long)]
    no_video: bool,
    /// This job's share of the stimuli, I/N (stimulus k goes to shard k mod N): for job arrays.
    #[arg(long, default_value = "1/1")]
    shard: Shard,
    #[command(flatten)]
    engine: super::EngineFlags,
    /// Render nothing: check the output folder against the experiment (every stimulus finished,
    /// each one's frames and contact sheet still hashing to its record's SHA-256), rebuild the
    /// manifest from what is finished, and exit 1 when anything is missing or corrupt.
    #[arg(long)]
    check: bool,
    #[arg(short, long)]
    output: PathBuf,
}

/// `render --check` found stimuli missing or corrupt (exit code 1).
#[derive(Debug)]
pub(super) struct Incomplete(String);

impl std::fmt::Display for Incomplete {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Incomplete {}

fn name_of(path: &Path) -> String {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let clean: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if clean.is_empty() {
        "unnamed".into()
    } else {
        clean
    }
}

pub fn run_render(args: RenderArgs) -> Result<()> {
    let mut exp = match (
        &args.experiment,
        &args.mesh,
        &args.take,
        &args.correspondence,
    ) {
        (Some(spec), _, _, _) => Experiment::load(spec)?,
        (None, Some(mesh), Some(take), Some(corr)) => Experiment {
            name: "stimulus".into(),
            meshes: vec![MeshEntry {
                name: name_of(mesh),
                mesh: mesh.clone(),
                correspondence: corr.clone(),
                retarget: args.chain.retarget.clone(),
                binding: args.chain.binding.clone(),
            }],
            takes: vec![TakeEntry {
                name: name_of(take),
                take: take.clone(),
                seconds: args
                    .seconds
                    .as_ref()
                    .filter(|s| s.len() == 2)
                    .map(|s| [s[0], s[1]]),
            }],
            conditions: Conditions {
                method: vec![match (&args.chain.method, &args.chain.binding) {
                    (Some(m), _) => m.name().into(),
                    (None, Some(b)) => crate::bind::Binding::load(b)
                        .with_context(|| format!("--binding {}", b.display()))?
                        .options
                        .method
                        .name()
                        .into(),
                    (None, None) => Method::default_name().into(),
                }],
                amplify: vec![args.amplify],
                wrinkles: vec![!args.no_wrinkles],
                head_motion: vec![!args.no_head_motion],
                morph: vec!["none".into()],
            },
            chain: args.chain.settings(),
            render: RenderSettings {
                width: args.width,
                height: args.height,
                fps: args.fps,
                ..RenderSettings::default()
            },
        },
        _ => bail!("give --experiment SPEC.toml, or --mesh, --take and --correspondence"),
    };
    if args.seconds.as_ref().is_some_and(|s| s.len() != 2) {
        bail!("--seconds takes START,END");
    }
    if args.no_video {
        exp.render.video = false;
    }
    let source = args
        .experiment
        .as_deref()
        .unwrap_or(Path::new("command line"));
    exp.validate(source)?;
    exp.check_files(source)?;
    if args.check {
        return check(&exp, &args.output);
    }
    let preference = args.engine.preference();
    let summary = render_batch(&exp, &args.output, args.shard, preference)?;
    finish(summary)
}

/// `--check`: what is finished and intact, what is not, one line each.
fn check(exp: &Experiment, out: &Path) -> Result<()> {
    let r = crate::experiment::check::check(exp, out)?;
    for id in &r.missing {
        println!("missing {id}");
    }
    for (id, why) in &r.corrupt {
        println!("corrupt {id}: {why} (a render run replaces it)");
    }
    for id in &r.stale {
        println!("stale {id}: rendered with other settings or inputs (a render run replaces it)");
    }
    for id in &r.partial {
        println!("left half-written in .partial/: {id}");
    }
    println!(
        "{}: {} of {} stimuli finished and intact, {} missing, {} corrupt, {} stale; manifest {}",
        exp.name,
        r.intact.len(),
        r.intact.len() + r.missing.len() + r.corrupt.len() + r.stale.len(),
        r.missing.len(),
        r.corrupt.len(),
        r.stale.len(),
        out.join(crate::experiment::batch::MANIFEST).display()
    );
    if r.complete() {
        Ok(())
    } else {
        Err(anyhow::Error::new(Incomplete(format!(
            "{}: {} missing, {} corrupt, {} stale",
            out.display(),
            r.missing.len(),
            r.corrupt.len(),
            r.stale.len()
        ))))
    }
}

/// Runs `exp` on the engine `preference` picks and prints what happened.
pub fn render_batch(
    exp: &Experiment,
    out: &Path,
    shard: Shard,
    preference: EnginePreference,
) -> Result<Summary> {
    let mut engine = Engine::select(preference)?;
    let summary = run_experiment(exp, out, shard, &mut engine, &super::progress::Bars::new())?;
    let fps = if summary.seconds > 0.0 {
        summary.frames as f64 / summary.seconds
    } else {
        0.0
    };
    eprintln!(
        "{}: {} rendered{}, {} already there, {} failed; {} frames at {}×{} on the {} in {:.1} s ({fps:.2} frames/s); manifest {}",
        exp.name,
        summary.rendered.len(),
        match summary.again.len() {
            0 => String::new(),
            n => format!(" ({n} again: rendered before with other settings or inputs, or corrupt)"),
        },
        summary.skipped.len(),
        summary.failed.len(),
        summary.frames,
        exp.render.width,
        exp.render.height,
        match &engine {
            Engine::Gpu(ctx) => format!("gpu ({})", ctx.report.name),
            Engine::Cpu => "cpu".into(),
        },
        summary.seconds,
        out.join(crate::experiment::batch::MANIFEST).display()
    );
    Ok(summary)
}

/// An error when any stimulus failed, carrying the first GPU fault among them (else the first
/// error) as its cause, so the exit code tells a device's failure from the input's.
fn finish(summary: Summary) -> Result<()> {
    if summary.failed.is_empty() {
        return Ok(());
    }
    let names: Vec<String> = summary.failed.iter().map(|(id, _)| id.clone()).collect();
    let mut failed = summary.failed;
    let first = failed
        .iter()
        .position(|(_, e)| e.gpu_fault().is_some())
        .unwrap_or(0);
    let (_, cause) = failed.swap_remove(first);
    // A device's failure may pass; the input's will not, so only the first is worth a rerun
    // (`first` is a GPU fault whenever there is one).
    let advice = if cause.gpu_fault().is_some() {
        "run again to retry them"
    } else {
        "the input must change before a rerun can render them"
    };
    Err(anyhow::Error::new(cause).context(format!(
        "{} stimuli failed ({}); {advice}",
        names.len(),
        names.join(", ")
    )))
}
