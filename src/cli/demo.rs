//! `markerskin demo -o DIR`: the main job on the embedded data. The AnimFace CheeksMoCap take is
//! cleaned, retargeted onto the LeePerrySmith head, bound, deformed and rendered as a short
//! stimulus (PNG frames, contact sheet, manifest), and written as an animated glTF.

use crate::clean::{clean_take, CleanOptions};
use crate::defaults::asset;
use crate::experiment::chain::prepare;
use crate::experiment::spec::{Conditions, MeshEntry, RenderSettings, TakeEntry};
use crate::experiment::stimulus::key_frames;
use crate::experiment::{Experiment, Shard};
use crate::markerset::{Correspondence, MarkerSet};
use crate::mesh::load_mesh;
use crate::mocap::{read_take, write_take};
use anyhow::{bail, Result};
use std::path::PathBuf;

/// The amplification with the lowest error on the fidelity benchmark for the default method
/// (README "Fidelity"): biharmonic weights do not damp, so none is needed.
const DEMO_AMPLIFY: f64 = 1.0;

#[derive(clap::Args)]
pub struct DemoArgs {
    /// Seconds of the take to render (from 4 s in, where the cheeks work).
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// Frame width, pixels (1…8192).
    #[arg(long, default_value_t = 1280, value_parser = clap::value_parser!(u32).range(1..=8192))]
    width: u32,
    /// Frame height, pixels (1…8192).
    #[arg(long, default_value_t = 720, value_parser = clap::value_parser!(u32).range(1..=8192))]
    height: u32,
    #[command(flatten)]
    engine: super::EngineFlags,
    #[arg(short, long)]
    output: PathBuf,
}

/// Where in the embedded take the demo's stimulus starts, seconds.
const DEMO_START: f64 = 4.0;

pub fn run_demo(args: DemoArgs) -> Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        bail!("--seconds {} must be a positive number", args.seconds);
    }
    let out = &args.output;
    if out.exists() && !out.is_dir() {
        bail!(
            "-o {}: a file is there; the demo writes a folder",
            out.display()
        );
    }
    let set = MarkerSet::resolve("animface41")?;
    // 1. Clean: gaps filled, low-passed; the head motion stays in, the chain splits it off.
    let raw = read_take(&asset("assets/takes/CheeksMoCap.trc"))?;
    let opts = CleanOptions {
        remove_head_motion: false,
        ..CleanOptions::default()
    };
    // The stimulus starts DEMO_START s in; a longer one than the take holds is refused, not cut.
    let available = raw.frames() as f64 / raw.rate_hz - DEMO_START;
    if args.seconds > available + 1e-9 {
        bail!(
            "--seconds {}: the embedded take holds {available:.2} s after the demo's start at \
             {DEMO_START} s",
            args.seconds
        );
    }
    let cleaned = clean_take(&raw, &set, None, &opts)?;
    let clean_path = out.join("CheeksMoCap_clean.trc");
    // 2. A short stimulus through the experiment machinery: retarget, bind, deform, wrinkles,
    // render, manifest, contact sheet.
    let mesh_path = asset("assets/LeePerrySmith.glb");
    let corr_path = asset("assets/correspondences/LeePerrySmith.toml");
    let span = [DEMO_START, DEMO_START + args.seconds];
    let exp = Experiment {
        name: "demo".into(),
        meshes: vec![MeshEntry {
            name: "LeePerrySmith".into(),
            mesh: mesh_path.clone(),
            correspondence: corr_path.clone(),
            retarget: None,
            binding: None,
        }],
        takes: vec![TakeEntry {
            name: "CheeksMoCap".into(),
            take: clean_path.clone(),
            seconds: Some(span),
        }],
        conditions: Conditions {
            amplify: vec![DEMO_AMPLIFY],
            ..Conditions::default()
        },
        chain: Default::default(),
        render: RenderSettings {
            width: args.width,
            height: args.height,
            ..RenderSettings::default()
        },
    };
    let preference = args.engine.preference();
    let stimuli = out.join("stimuli");
    // The stimulus is rendered from the clean take's file; a run that fails (no device, say)
    // takes it away again, so it leaves no output beside the failure.
    write_take(&cleaned.take, &clean_path)?;
    let summary = exp
        .validate(&clean_path)
        .and_then(|()| exp.check_files(&clean_path))
        .map_err(anyhow::Error::from)
        .and_then(|()| super::render::render_batch(&exp, &stimuli, Shard::ALL, preference))
        .inspect_err(|_| {
            std::fs::remove_file(&clean_path).ok();
        })?;
    if let Some((id, e)) = summary.failed.first() {
        bail!("the demo stimulus {id} failed: {e}");
    }
    // 3. The same frames as an animated glTF (morph targets), deformed on the CPU.
    let corr = Correspondence::load(&corr_path)?;
    let mesh = load_mesh(&mesh_path, corr.mesh_node.as_deref())?;
    let p = prepare(
        mesh,
        &cleaned.take,
        &corr,
        &corr_path,
        &set,
        &crate::experiment::chain::ChainOptions::default(),
    )?;
    let keys = key_frames(p.take.rate_hz, p.take.frames(), Some(span), exp.render.fps);
    let batch = p.frame_batch(&keys)?;
    let mut positions = vec![[0.0f32; 3]; p.mesh.vertex_count() * keys.len()];
    crate::deform::cpu::positions(
        &p.mesh.positions,
        &p.binding.influences,
        &p.rig,
        &batch,
        crate::deform::RunOptions::positions(DEMO_AMPLIFY as f32, true),
        &mut positions,
    );
    let times: Vec<f32> = keys
        .iter()
        .map(|&k| ((k - keys[0]) as f64 / p.take.rate_hz) as f32)
        .collect();
    let glb = out.join("CheeksMoCap.glb");
    crate::export::glb::write_animated_glb(&glb, &p.mesh, &positions, &times)?;
    let id = &exp.stimuli()[0].id;
    println!("cleaned take:   {}", clean_path.display());
    println!(
        "stimulus:       {}",
        stimuli.join(id).join("frames").display()
    );
    println!(
        "contact sheet:  {}",
        stimuli.join(id).join("contact_sheet.png").display()
    );
    let video = stimuli.join(id).join("stimulus.mp4");
    if video.is_file() {
        println!("video:          {}", video.display());
    }
    println!(
        "manifest:       {}",
        stimuli.join(crate::experiment::batch::MANIFEST).display()
    );
    println!("animated glTF:  {}", glb.display());
    Ok(())
}
