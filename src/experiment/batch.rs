//! Running an experiment: each stimulus this shard owns is rendered into `OUT/.partial/<id>`
//! and renamed to `OUT/<id>` once complete, so a killed run leaves no half stimulus where a
//! finished one belongs, and a second run skips what is finished. `manifest.csv` is rebuilt
//! from the finished stimuli after each one. A stimulus that fails is reported and the batch
//! goes on; a rerun tries it again. A GPU device lost mid-batch fails its stimulus; the batch
//! opens a new device (or, failing that, goes on on the CPU path) for the rest.

use super::chain::{prepare, Prepared};
use super::progress::Progress;
use super::spec::{Experiment, Shard, Stimulus};
use super::stimulus::{render_stimulus, Job, StimulusRecord};
use crate::error::{Error, Result};
use crate::gpu::{gpu_required, Engine, GpuContext};
use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::load_mesh;
use crate::mesh::morph::{mesh_face_frame, morph, MorphParams};
use crate::mocap::read_take;
use crate::wrinkle::{default_region_maps, LineOptions, RegionMaps};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// File name of the manifest at the top of the output tree: one row per finished stimulus.
pub const MANIFEST: &str = "manifest.csv";
/// File name of a finished stimulus' record (its manifest row) inside its folder.
pub const RECORD: &str = "stimulus.json";

/// What a run of `run_experiment` did, by stimulus id.
#[derive(Debug, Default)]
pub struct Summary {
    /// Stimuli rendered by this run.
    pub rendered: Vec<String>,
    /// Stimuli already finished by an earlier run with the same settings and inputs, left as
    /// they were.
    pub skipped: Vec<String>,
    /// Stimuli an earlier run had finished with other settings or inputs, or whose files no
    /// longer hash to their record, rendered again by this one (they are among `rendered` when
    /// they succeeded).
    pub again: Vec<String>,
    /// Stimuli that failed, with the error (a GPU fault says which: `Error::gpu_fault`).
    pub failed: Vec<(String, Error)>,
    /// Frames rendered, for a frames-per-second figure.
    pub frames: usize,
    /// Seconds the rendered stimuli took, all told.
    pub seconds: f64,
}

/// Runs the stimuli of `shard` into `out` on `engine`, which is replaced when its device is
/// lost on the way.
pub fn run_experiment(
    exp: &Experiment,
    out: &Path,
    shard: Shard,
    engine: &mut Engine,
    progress: &dyn Progress,
) -> Result<Summary> {
    #[cfg(feature = "test-support")]
    crate::gpu::fault::injected()?;
    let partial = out.join(".partial");
    std::fs::create_dir_all(&partial).map_err(|e| Error::io(&partial, e))?;
    let all = exp.stimuli();
    let owned: Vec<&Stimulus> = all
        .iter()
        .enumerate()
        .filter(|(k, _)| shard.owns(*k))
        .map(|(_, s)| s)
        .collect();
    progress.batch(owned.len());
    // Prepared meshes and region maps, shared by the stimuli that differ only in conditions
    // applied per frame (amplification, wrinkles, head motion).
    type Key = (usize, usize, crate::bind::Method, String);
    let mut prepared: HashMap<Key, (Prepared, MarkerSet)> = HashMap::new();
    let mut regions: HashMap<Key, Option<RegionMaps>> = HashMap::new();
    let mut summary = Summary::default();
    let mut file_digests = HashMap::new();
    for s in owned {
        progress.stimulus(&s.id);
        let done = out.join(&s.id);
        let digest = settings_digest(exp, s, &mut file_digests);
        if let Ok(digest) = &digest {
            match finished(&done) {
                Some(Ok(r)) if r.settings == *digest => {
                    summary.skipped.push(s.id.clone());
                    continue;
                }
                Some(Err(why)) => {
                    progress.say(&format!(
                        "stimulus {} in {} is corrupt ({why}); rendering it again",
                        s.id,
                        out.display()
                    ));
                    summary.again.push(s.id.clone());
                }
                Some(Ok(r)) => {
                    progress.say(&format!(
                        "stimulus {} in {} was rendered with other settings or inputs ({} frames \
                         at {}×{}, {} fps); rendering it again",
                        s.id,
                        out.display(),
                        r.frames,
                        r.width,
                        r.height,
                        r.fps
                    ));
                    summary.again.push(s.id.clone());
                }
                None => {}
            }
        }
        let work = partial.join(&s.id);
        remove_dir(&work)?;
        let result = (|| -> Result<StimulusRecord> {
            let digest = digest?;
            let key = (s.mesh, s.take, s.method, s.morph.clone());
            if !prepared.contains_key(&key) {
                let entry = prepare_entry(exp, s)?;
                for left in &entry.0.binding.report.left_out {
                    progress.say(&format!("warning: {}: {left}", exp.meshes[s.mesh].name));
                }
                prepared.insert(key.clone(), entry);
            }
            let (p, set) = &prepared[&key];
            if !regions.contains_key(&key) && s.wrinkles {
                let maps = match p.mesh.uvs {
                    Some(_) => Some(default_region_maps(
                        &p.mesh,
                        &p.retarget,
                        set,
                        exp.render.wrinkle_resolution,
                        &LineOptions::default(),
                    )?),
                    None => None,
                };
                regions.insert(key.clone(), maps);
            }
            let job = Job {
                prepared: p,
                set,
                stimulus: s,
                mesh_name: &exp.meshes[s.mesh].name,
                take_name: &exp.takes[s.take].name,
                seconds: exp.takes[s.take].seconds,
                settings: &exp.render,
                regions: regions.get(&key).and_then(|r| r.as_ref()),
                digest: &digest,
            };
            let ctx = match &*engine {
                Engine::Gpu(ctx) => Some(ctx),
                Engine::Cpu => None,
            };
            let record = render_stimulus(&job, ctx, &work, progress)?;
            let json = serde_json::to_vec_pretty(&record)
                .map_err(|e| Error::invalid("batch", e.to_string()))?;
            crate::io::write_atomic(&work.join(RECORD), &json)?;
            remove_dir(&done)?;
            std::fs::rename(&work, &done).map_err(|e| Error::io(&done, e))?;
            Ok(record)
        })();
        match result {
            Ok(r) => {
                summary.frames += r.frames;
                summary.seconds += r.render_seconds;
                summary.rendered.push(s.id.clone());
            }
            Err(e) => {
                remove_dir(&work).ok();
                progress.say(&format!("stimulus {} failed: {e}", s.id));
                summary.failed.push((s.id.clone(), e));
                if let Some(note) = replace_lost_device(engine) {
                    progress.say(&note);
                }
            }
        }
        write_manifest(out, &all)?;
    }
    write_manifest(out, &all)?;
    progress.finish();
    std::fs::remove_dir(&partial).ok();
    Ok(summary)
}

/// After a failure: when the engine's device is lost (or raised an error no scope caught), a
/// new device on the adapter, else the CPU path (unless MARKERSKIN_REQUIRE_GPU=1, where the
/// lost device stays and every later stimulus fails with its reason). Says what it did.
fn replace_lost_device(engine: &mut Engine) -> Option<String> {
    let Engine::Gpu(ctx) = &*engine else {
        return None;
    };
    // wgpu reports the loss from its maintenance pass; let it run once.
    ctx.device.poll(wgpu::PollType::Poll).ok();
    let why = ctx.unusable()?;
    Some(match GpuContext::new() {
        Ok(fresh) => {
            let note = format!("GPU {why}; opened '{}' again", fresh.report.name);
            *engine = Engine::Gpu(fresh);
            note
        }
        Err(e) if gpu_required() => format!("GPU {why}, and {e}"),
        Err(e) => {
            *engine = Engine::Cpu;
            format!("warning: GPU {why}, and {e}; going on on the CPU path")
        }
    })
}

/// The chain's options for a stimulus: the experiment's `[chain]`, the stimulus' method and
/// its mesh entry's saved stages (a saved binding must have been made with that method).
fn chain_options(exp: &Experiment, s: &Stimulus) -> Result<crate::experiment::chain::ChainOptions> {
    let m = &exp.meshes[s.mesh];
    let mut o = exp.chain.options(s.method);
    if let Some(p) = &m.retarget {
        o.saved_retarget = Some(crate::retarget::Retarget::load(p)?);
    }
    if let Some(p) = &m.binding {
        let b = crate::bind::Binding::load(p)?;
        if b.options.method != s.method {
            return Err(Error::invalid_field(
                "batch",
                "conditions.method",
                format!(
                "{}: the binding was made with {}, the stimulus asks for {} (conditions.method)",
                p.display(),
                b.options.method.name(),
                s.method.name()
            ),
            ));
        }
        o.saved_binding = Some(b);
    }
    Ok(o)
}

/// The saved stage files of a mesh entry, for messages ("" when none).
fn saved_stages(m: &crate::experiment::spec::MeshEntry) -> String {
    [&m.retarget, &m.binding]
        .iter()
        .filter_map(|p| p.as_ref().map(|p| p.display().to_string()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The stimulus' mesh prepared for its take, with the marker set its correspondence names.
fn prepare_entry(exp: &Experiment, s: &Stimulus) -> Result<(Prepared, MarkerSet)> {
    let m = &exp.meshes[s.mesh];
    let corr = Correspondence::load(&m.correspondence)?;
    let set = MarkerSet::resolve(if corr.markerset.is_empty() {
        "animface41"
    } else {
        &corr.markerset
    })?;
    let mut mesh = load_mesh(&m.mesh, corr.mesh_node.as_deref())?;
    // The morph condition (thesis §8.2.2) changes the shape only, so the correspondence holds.
    if s.morph != "none" {
        let params = MorphParams::resolve(&s.morph)?;
        let frame = mesh_face_frame(&mesh, &corr, &set)?;
        mesh = morph(&mesh, &frame, &params);
    }
    let take_path = &exp.takes[s.take].take;
    let raw = read_take(take_path)?;
    let prepared = prepare(
        mesh,
        &raw,
        &corr,
        &m.correspondence,
        &set,
        &chain_options(exp, s)?,
    )
    .map_err(|e| match saved_stages(m) {
        saved if saved.is_empty() => e,
        saved => Error::invalid(
            "batch",
            format!("{e} (saved stages of mesh '{}': {saved})", m.name),
        ),
    })?;
    // The reader's and the chain's warnings reach whoever installed a logger (the CLI prints
    // them); the library prints nothing itself.
    // The reader's warnings name the file already.
    for warning in &raw.warnings {
        log::warn!("{warning}");
    }
    for note in &prepared.notes {
        log::warn!("{}: {note}", take_path.display());
    }
    Ok((prepared, set))
}

/// The record of a stimulus finished in `dir`, if one is there: its record when its files still
/// hash to it, else why not (a corrupt one is rendered again; `check::verify`).
fn finished(dir: &Path) -> Option<std::result::Result<StimulusRecord, String>> {
    let bytes = std::fs::read(dir.join(RECORD)).ok()?;
    Some(super::check::verify(dir, &bytes))
}

/// What decides stimulus `s`'s pictures, as a SHA-256: its mesh and take entries (their names,
/// the take's span and the content of every file they name, not the paths, which change with
/// the folder a spec is run from), the chain and render settings and its conditions. `files`
/// keeps each file's digest for the run. The settings go in as their Debug text, with the
/// crate's version: a new version renders everything again, the safe side.
pub(super) fn settings_digest(
    exp: &Experiment,
    s: &Stimulus,
    files: &mut HashMap<PathBuf, String>,
) -> Result<String> {
    use sha2::{Digest, Sha256};
    let (m, t) = (&exp.meshes[s.mesh], &exp.takes[s.take]);
    let mut h = Sha256::new();
    h.update(env!("CARGO_PKG_VERSION"));
    h.update(format!(
        "{}|{}|{:?}|{:?}|{:?}|{}|{}|{}|{}|{}|{}",
        m.name,
        t.name,
        t.seconds,
        exp.chain,
        exp.render,
        s.id,
        s.method.name(),
        s.amplify,
        s.wrinkles,
        s.head_motion,
        s.morph
    ));
    // Each file by role, so a saved stage added or taken away changes the digest too.
    let named = [
        ("mesh", Some(&m.mesh)),
        ("correspondence", Some(&m.correspondence)),
        ("retarget", m.retarget.as_ref()),
        ("binding", m.binding.as_ref()),
        ("take", Some(&t.take)),
    ];
    for (role, path) in named {
        h.update(role);
        if let Some(path) = path {
            if !files.contains_key(path) {
                let bytes = crate::io::read(path)?;
                files.insert(path.clone(), format!("{:x}", Sha256::digest(&bytes)));
            }
            h.update(&files[path]);
        }
    }
    Ok(format!("{:x}", h.finalize()))
}

fn remove_dir(dir: &Path) -> Result<()> {
    match std::fs::remove_dir_all(dir) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(dir, e)),
        _ => Ok(()),
    }
}

const COLUMNS: &str = "stimulus,mesh,take,method,amplify,wrinkles,head_motion,morph,frames,fps,duration_s,width,height,engine,frames_dir,contact_sheet,video,video_note,sha256,render_seconds";

/// A CSV field: quoted when it holds a comma, quote or newline.
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The manifest of every finished stimulus under `out`, in the experiment's order (stimuli of
/// other shards included once they are there).
pub fn write_manifest(out: &Path, all: &[Stimulus]) -> Result<PathBuf> {
    let mut text = format!("{COLUMNS}\n");
    for s in all {
        let path = out.join(&s.id).join(RECORD);
        let Ok(bytes) = std::fs::read(&path) else {
            continue;
        };
        let r: StimulusRecord = serde_json::from_slice(&bytes)
            .map_err(|e| Error::format(&path, "json", e.to_string()))?;
        let dir = |f: &str| {
            if f.is_empty() {
                String::new()
            } else {
                format!("{}/{f}", r.id)
            }
        };
        let row = [
            r.id.clone(),
            r.mesh,
            r.take,
            r.method,
            format!("{}", r.amplify),
            r.wrinkles.to_string(),
            r.head_motion.to_string(),
            r.morph,
            r.frames.to_string(),
            format!("{}", r.fps),
            format!("{:.4}", r.duration_s),
            r.width.to_string(),
            r.height.to_string(),
            r.engine,
            dir(&r.frames_dir),
            dir(&r.contact_sheet),
            dir(&r.video),
            r.video_note,
            r.sha256,
            format!("{:.3}", r.render_seconds),
        ];
        let row: Vec<String> = row.iter().map(|f| field(f)).collect();
        text.push_str(&row.join(","));
        text.push('\n');
    }
    let path = out.join(MANIFEST);
    crate::io::write_atomic(&path, text.as_bytes())?;
    Ok(path)
}
