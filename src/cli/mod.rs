//! The command-line edge: argument parsing, exit codes (0 ok, 2 bad input, one line naming the
//! file and what is wrong; 3 a GPU fault: no device, lost, out of memory, past its limits) and human or JSON output. The work itself lives in the stage modules.

mod animate;
mod bench;
mod bind;
mod chain_args;
mod clean;
mod demo;
mod fidelity;
mod inspect;
mod latency;
mod morph;
mod progress;
mod propose;
mod render;
mod retarget;
mod solve;
mod stream;
mod view;
mod view_live;
mod view_rig;
mod view_scene;
mod wrinkle;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "markerskin",
    version,
    about = "Projects facial motion capture directly onto arbitrary 3D faces"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The main job on the embedded data: clean, retarget, bind, render a stimulus, glTF.
    Demo(demo::DemoArgs),
    /// Describe a take (.c3d .trc .csv) or a mesh (.glb .gltf .obj); --gpu lists the adapters.
    Inspect(inspect::InspectArgs),
    /// Clean a raw take: merge, fill gaps, label, low-pass, remove the rigid head motion.
    Clean(clean::CleanArgs),
    /// Turn a clean take into a realistic raw one with a known truth (for testing a cleaning).
    Corrupt(clean::CorruptArgs),
    /// Place a take's markers on a mesh (RBF network) and scale their motion to it.
    Retarget(retarget::RetargetArgs),
    /// Propose a whole correspondence from a few landmarks: a template head fitted onto the
    /// mesh (non-rigid ICP), or the RBF network from a take.
    ProposeCorrespondence(propose::ProposeArgs),
    /// Bind a mesh to retargeted markers: Voronoi clusters, weights, surface restriction.
    Bind(bind::BindArgs),
    /// Animate a mesh with a take: retarget, bind, deform every frame; glTF and .npy out.
    Animate(animate::AnimateArgs),
    /// A take as a rigged mesh's own blendshape weights per frame: glTF animation, CSV curves.
    SolveBlendshapes(solve::SolveArgs),
    /// Age regression and shape changes of a head (thesis eq. 8.1–8.8), topology kept.
    Morph(morph::MorphArgs),
    /// Render stimuli headless: an experiment (meshes × takes × conditions) or one stimulus.
    Render(render::RenderArgs),
    /// Turn a drawing of dark wrinkle lines into a tangent-space normal map.
    WrinkleMap(wrinkle::WrinkleMapArgs),
    /// Compression rates (eq. 8.33) of the marker set's wrinkle pairs, per frame, as CSV.
    Compression(wrinkle::CompressionArgs),
    /// How faithfully the chain reproduces a performance with known truth, per method.
    Fidelity(fidelity::FidelityArgs),
    /// Deformation throughput, CPU and GPU, on the embedded head subdivided to benchmark sizes.
    Bench(bench::BenchArgs),
    /// Replay a take as live marker frames over UDP (the `live` format), at the take's rate.
    Stream(stream::StreamArgs),
    /// Play a take on a mesh in a window through the GPU engine; keys listed by `?`.
    View(view::ViewArgs),
}

/// `--cpu` / `--gpu`: which path does the per-frame work (neither: the GPU when there is one).
#[derive(clap::Args)]
pub struct EngineFlags {
    /// The CPU reference path.
    #[arg(long, conflicts_with = "gpu")]
    cpu: bool,
    /// The GPU, or an error when there is none.
    #[arg(long)]
    gpu: bool,
}

impl EngineFlags {
    /// The engine preference the flags ask for (`Auto` when neither is given).
    pub fn preference(&self) -> crate::gpu::EnginePreference {
        use crate::gpu::EnginePreference as P;
        match (self.cpu, self.gpu) {
            (true, _) => P::Cpu,
            (_, true) => P::Gpu,
            _ => P::Auto,
        }
    }
}

/// Library warnings (a truncated C3D read to its last whole frame, ...) go to stderr.
struct StderrLog;

impl log::Log for StderrLog {
    fn enabled(&self, metadata: &log::Metadata) -> bool {
        metadata.level() <= log::Level::Warn && metadata.target().starts_with("markerskin")
    }
    fn log(&self, record: &log::Record) {
        if self.enabled(record.metadata()) {
            eprintln!("warning: {}", record.args());
        }
    }
    fn flush(&self) {}
}

/// Runs the CLI and returns the process exit code.
pub fn main() -> i32 {
    if log::set_logger(&StderrLog).is_ok() {
        log::set_max_level(log::LevelFilter::Warn);
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    let result = match cli.command {
        Command::Demo(args) => demo::run_demo(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Clean(args) => clean::run_clean(args),
        Command::Corrupt(args) => clean::run_corrupt(args),
        Command::Retarget(args) => retarget::run_retarget(args),
        Command::ProposeCorrespondence(args) => propose::run(args),
        Command::Bind(args) => bind::run_bind(args),
        Command::SolveBlendshapes(args) => solve::run_solve(args),
        Command::Bench(args) => bench::run_bench(args),
        Command::Stream(args) => stream::run_stream(args),
        Command::View(args) => view::run_view(args),
        Command::Fidelity(args) => fidelity::run_fidelity(args),
        Command::Animate(args) => animate::run_animate(args),
        Command::Render(args) => render::run_render(args),
        Command::Morph(args) => morph::run_morph(args),
        Command::WrinkleMap(args) => wrinkle::run_wrinkle_map(args),
        Command::Compression(args) => wrinkle::run_compression(args),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            exit_code(&e)
        }
    }
}

/// Checks each output (`flag`, path, the extension it must have, or "" for any) before any
/// work: a name that says another format than the one written, or a folder no file can be
/// made in, is refused then, so a failed run leaves no finished outputs beside the failure.
pub(crate) fn outputs_ready(
    outputs: &[(&str, Option<&std::path::Path>, &str)],
) -> anyhow::Result<()> {
    for &(flag, path, ext) in outputs {
        let Some(path) = path else { continue };
        let has = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        if !ext.is_empty() && !has.eq_ignore_ascii_case(ext) {
            anyhow::bail!(
                "{flag} {}: this output is written as .{ext}; name it so",
                path.display()
            );
        }
        // The writers make missing folders: probe the nearest one that is there already.
        let dir = path
            .ancestors()
            .skip(1)
            .find(|d| !d.as_os_str().is_empty() && d.exists())
            .unwrap_or(std::path::Path::new("."));
        let probe = dir.join(format!(".markerskin-probe-{}", std::process::id()));
        std::fs::File::create(&probe)
            .map_err(|e| anyhow::anyhow!("{flag} {}: cannot write there ({e})", path.display()))?;
        let _ = std::fs::remove_file(&probe);
    }
    Ok(())
}

/// Refuses an output (`outputs_ready`'s list) that names the file of an input or of another
/// output: writing it would replace what the command reads, or one output the other. Checked
/// before any work.
pub(crate) fn outputs_apart(
    inputs: &[(&str, Option<&std::path::Path>)],
    outputs: &[(&str, Option<&std::path::Path>, &str)],
) -> anyhow::Result<()> {
    // The file a path names, as far as it can be told: the file itself when it exists, else
    // its existing folder and its name.
    let resolved = |p: &std::path::Path| -> std::path::PathBuf {
        if let Ok(c) = std::fs::canonicalize(p) {
            return c;
        }
        match (p.parent(), p.file_name()) {
            (Some(dir), Some(name)) => std::fs::canonicalize(if dir.as_os_str().is_empty() {
                std::path::Path::new(".")
            } else {
                dir
            })
            .map(|d| d.join(name))
            .unwrap_or_else(|_| p.to_path_buf()),
            _ => p.to_path_buf(),
        }
    };
    let ins: Vec<_> = inputs
        .iter()
        .filter_map(|&(flag, p)| Some((flag, resolved(p?))))
        .collect();
    let outs: Vec<_> = outputs
        .iter()
        .filter_map(|&(flag, p, _)| Some((flag, resolved(p?))))
        .collect();
    for (k, (flag, out)) in outs.iter().enumerate() {
        if let Some((input, _)) = ins.iter().find(|(_, i)| i == out) {
            anyhow::bail!(
                "{flag} {}: the same file as {input}, which this command reads; name another",
                out.display()
            );
        }
        if let Some((other, _)) = outs[..k].iter().find(|(_, o)| o == out) {
            anyhow::bail!(
                "{flag} {}: the same file as {other}; each output needs its own",
                out.display()
            );
        }
    }
    Ok(())
}

/// The chain of causes joined on one line, naming the file and field. A cause whose text its
/// error already ends with (an I/O error's, which `Error::Io` both shows and keeps as its
/// source) is not said twice.
fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string().replace('\n', " ");
        if line.ends_with(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

/// 3 when the device failed (a script may retry elsewhere or with `--cpu`), 1 when `render
/// --check` found stimuli missing or corrupt, 2 for the input.
fn exit_code(e: &anyhow::Error) -> i32 {
    if e.downcast_ref::<render::Incomplete>().is_some() {
        return 1;
    }
    let gpu = e.chain().any(|c| {
        c.downcast_ref::<crate::Error>()
            .is_some_and(|e| e.gpu_fault().is_some())
    });
    if gpu {
        3
    } else {
        2
    }
}

/// The marker set a command uses: the one named on the command line, else the one the
/// correspondence names, else animface41.
pub(crate) fn marker_set_for(
    explicit: Option<&str>,
    correspondence: &crate::markerset::Correspondence,
) -> anyhow::Result<crate::markerset::MarkerSet> {
    let name = correspondence.markerset_to_use(explicit);
    let from = match explicit {
        Some(_) => "--markerset",
        None if !correspondence.markerset.is_empty() => "the correspondence's `markerset`",
        None => "the default",
    };
    use anyhow::Context;
    crate::markerset::MarkerSet::resolve(name).with_context(|| format!("{from} '{name}'"))
}

/// Reads a correspondence and, when it says it was made for a mesh of another file name, says
/// so on stderr: its indices then name that mesh's vertices, which on another mesh of as many
/// vertices are other points of the face (nothing else would tell).
pub(crate) fn load_correspondence(
    path: &std::path::Path,
    mesh: &std::path::Path,
) -> anyhow::Result<crate::markerset::Correspondence> {
    let corr = crate::markerset::Correspondence::load(path)?;
    let named = std::path::Path::new(&corr.mesh).file_name();
    if let (Some(named), Some(given)) = (named, mesh.file_name()) {
        if named != given {
            eprintln!(
                "warning: {} was made for mesh '{}', not '{}': its vertex indices are that \
                 mesh's",
                path.display(),
                corr.mesh,
                mesh.display()
            );
        }
    }
    Ok(corr)
}

/// Reads a take and says on stderr, one line each, what the reader read past.
pub(crate) fn read_take(
    path: &std::path::Path,
    keep_zeros: bool,
) -> anyhow::Result<crate::mocap::Take> {
    let opts = crate::mocap::ReadOptions { keep_zeros };
    let take = crate::mocap::read_take_with(path, &opts)?;
    for w in &take.warnings {
        eprintln!("warning: {w}");
    }
    Ok(take)
}
