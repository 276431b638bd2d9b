//! `markerskin animate`: take → head motion split off → retarget → bind → deform → outputs.

use crate::deform::cpu;
use crate::deform::engine::RunOptions;
use crate::deform::frames::frame_batch;
use crate::deform::stream::{deform_streamed, PASS_BYTES};
use crate::experiment::chain::{prepare, Prepared};
use crate::export::glb::write_animated_glb;
use crate::export::npy::NpyWriter;
use crate::export::skinned::{write_skinned_glb, Skin, SkinErrors, SkinnedAnimation};
use crate::gpu::Engine;
use crate::markerset::MarkerSet;
use crate::mesh::{load_mesh, topology::Topology};
use crate::wrinkle::blend::blend;
use crate::wrinkle::gpu::WrinkleBlender;
use crate::wrinkle::picture::render_deformed;
use crate::wrinkle::{
    compression_track, default_region_maps, CompressionOptions, CompressionTrack, LineOptions,
    NormalMap, RegionMaps,
};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct AnimateArgs {
    #[arg(long)]
    mesh: PathBuf,
    /// A labelled take (clean, or at least named with the marker set's names).
    #[arg(long)]
    take: PathBuf,
    /// Keep exact 0 0 0 samples of a TRC or CSV take as positions.
    #[arg(long)]
    keep_zeros: bool,
    #[arg(long)]
    correspondence: PathBuf,
    #[command(flatten)]
    chain: super::chain_args::ChainArgs,
    /// Scales the expression (thesis §8.7 needed 1.2-1.7 for its normalised weights; with the
    /// biharmonic default 1.0 measures best, README "Fidelity").
    #[arg(long, default_value_t = 1.0)]
    amplify: f32,
    /// Subdivide the mesh uniformly (UVs carried) until it has at least this many vertices
    /// before binding: dense meshes for a viewer, or for measuring the limits (at most 50 M).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=50_000_000))]
    subdivide_to: Option<u64>,
    /// Keep the head still (the expression only).
    #[arg(long)]
    no_head_motion: bool,
    /// Switch the wrinkle stage off (thesis experiment 4 compares with and without).
    #[arg(long)]
    no_wrinkles: bool,
    /// Write the wrinkle stage's artifacts here: compression.csv (p per pair per frame), the
    /// default region maps (regions/<pair>.png) and their layout in texture space.
    #[arg(long)]
    wrinkles: Option<PathBuf>,
    /// Side of the generated wrinkle maps, pixels.
    #[arg(long, default_value_t = 1024)]
    wrinkle_resolution: u32,
    /// s of eq. 8.33.
    #[arg(long, default_value_t = crate::wrinkle::compression::DEFAULT_SCALE)]
    compression_scale: f64,
    #[command(flatten)]
    engine: super::EngineFlags,
    /// Every Nth frame of the take becomes a keyframe of the glTF (1 or more).
    #[arg(long, default_value_t = 1, value_parser = clap::builder::TypedValueParser::map(clap::value_parser!(u64).range(1..), |n| n as usize))]
    every: usize,
    /// Marker set (preset or TOML); default: the one the correspondence names.
    #[arg(long)]
    markerset: Option<String>,
    /// float32 positions of shape [frames, vertices, 3], mesh units, world space.
    #[arg(long)]
    positions: Option<PathBuf>,
    /// A contact sheet of eight evenly spaced frames, seen from the front of the face.
    #[arg(long)]
    contact_sheet: Option<PathBuf>,
    /// The animated glTF: skinned (a joint per marker and the head; compact, any viewer) or
    /// morph (one baked target per keyframe, for viewers without skinning; short clips).
    #[arg(short, long)]
    output: PathBuf,
    #[arg(long, value_enum, default_value_t = GltfKind::Skinned)]
    gltf: GltfKind,
    /// Influences per vertex in the skinned glTF, 1…8: 8 fills two sets (Blender), 4 or fewer
    /// one (three.js reads only the first set); the binding is re-fitted and the error reported.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u8).range(1..=8))]
    max_influences: u8,
    /// The skinned glTF's own positions ([frames, vertices, 3], linear blend skinning of what
    /// the file holds, as a viewer computes it): what viewers are checked against.
    #[arg(long)]
    skin_positions: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum GltfKind {
    Skinned,
    Morph,
}

pub fn run_animate(args: AnimateArgs) -> Result<()> {
    if !(args.amplify.is_finite() && args.amplify >= 0.0) {
        bail!(
            "--amplify {} must be a finite, non-negative number",
            args.amplify
        );
    }
    if let Some(dir) = args.wrinkles.as_ref().filter(|d| d.exists() && !d.is_dir()) {
        bail!(
            "--wrinkles {}: names the folder the wrinkle maps are written to; a file is there",
            dir.display()
        );
    }
    if args.gltf == GltfKind::Morph && args.skin_positions.is_some() {
        bail!("--skin-positions: a morph-target glTF has no skin to compute (drop --gltf morph)");
    }
    let outputs = [
        ("-o", Some(args.output.as_path()), "glb"),
        ("--positions", args.positions.as_deref(), "npy"),
        ("--contact-sheet", args.contact_sheet.as_deref(), "png"),
        ("--skin-positions", args.skin_positions.as_deref(), "npy"),
    ];
    super::outputs_ready(&outputs)?;
    super::outputs_apart(
        &[
            ("--mesh", Some(&args.mesh)),
            ("--take", Some(&args.take)),
            ("--correspondence", Some(&args.correspondence)),
            ("--retarget", args.chain.retarget.as_deref()),
            ("--binding", args.chain.binding.as_deref()),
        ],
        &outputs,
    )?;
    let (p, set) = prepared(&args)?;
    let wrinkles = wrinkle_stage(&args, &p.mesh, &p.take, &set, &p.retarget)?;
    let keys: Vec<usize> = (0..p.take.frames()).step_by(args.every).collect();
    let batch = frame_batch(
        &p.take,
        &p.retarget,
        &p.binding.marker_names,
        Some(&p.head),
        keys.iter().copied(),
    )?;
    let engine = Engine::select(args.engine.preference())?;
    let skin = skin(&args, &p)?;
    let streamed = stream(&args, &p, &batch, &engine, skin.as_ref())?;
    let times: Vec<f32> = keys
        .iter()
        .map(|&f| f as f32 / p.take.rate_hz as f32)
        .collect();
    let gltf = match &skin {
        None => {
            write_animated_glb(&args.output, &p.mesh, &streamed.baked, &times)?;
            "morph targets".to_string()
        }
        Some(skin) => write_skin(
            &args,
            &p,
            &batch,
            &times,
            skin,
            &streamed,
            wrinkles.as_ref(),
        )?,
    };
    eprintln!("glTF: {gltf}");
    if let Some(path) = &args.contact_sheet {
        let picked_keys: Vec<usize> = streamed.picked.iter().map(|&k| keys[k]).collect();
        let sheet = Sheet {
            mesh: &p.mesh,
            topo: &p.topo,
            retarget: &p.retarget,
            positions: &streamed.sheet_positions,
            keys: &picked_keys,
            rate_hz: p.take.rate_hz,
        };
        let ctx = match &engine {
            Engine::Gpu(ctx) => Some(ctx),
            Engine::Cpu => None,
        };
        sheet.draw(wrinkles.as_ref(), ctx)?.save_png(path)?;
    }
    eprintln!(
        "{} frames × {} vertices on the {}: {} ({} binding, amplify {}, head motion {}, wrinkles {})",
        batch.frames(),
        p.mesh.vertex_count(),
        streamed.engine,
        args.output.display(),
        p.binding.options.method.name(),
        args.amplify,
        if args.no_head_motion { "off" } else { "on" },
        if wrinkles.is_some() { "on" } else { "off" }
    );
    for (what, path) in [
        ("positions", &args.positions),
        ("contact sheet", &args.contact_sheet),
        ("skin positions", &args.skin_positions),
    ] {
        if let Some(path) = path {
            eprintln!("{what}: {}", path.display());
        }
    }
    Ok(())
}

/// The mesh, take and correspondence read and carried through the chain (retarget, bind, head
/// rig), with what the chain had to make up said on stderr.
fn prepared(args: &AnimateArgs) -> Result<(Prepared, MarkerSet)> {
    let corr = super::load_correspondence(&args.correspondence, &args.mesh)?;
    let mut mesh = load_mesh(&args.mesh, corr.mesh_node.as_deref())?;
    if let Some(n) = args.subdivide_to {
        mesh = crate::mesh::subdivide::subdivide_to(&mesh, n as usize);
    }
    let raw = super::read_take(&args.take, args.keep_zeros)?;
    let set = super::marker_set_for(args.markerset.as_deref(), &corr)?;
    let context = || {
        let saved = args.chain.context();
        let saved = if saved.is_empty() {
            saved
        } else {
            format!(" ({saved})")
        };
        format!("{} on {}{saved}", args.take.display(), args.mesh.display())
    };
    let p = prepare(
        mesh,
        &raw,
        &corr,
        &args.correspondence,
        &set,
        &args.chain.options()?,
    )
    .with_context(context)?;
    for left in p.binding.report.left_out.iter().chain(&p.notes) {
        eprintln!("warning: {left}");
    }
    let placed: Vec<&str> = p
        .retarget
        .markers
        .iter()
        .filter(|m| m.placement == crate::retarget::Placement::Network)
        .map(|m| m.name.as_str())
        .collect();
    if !placed.is_empty() && args.chain.retarget.is_none() {
        eprintln!(
            "note: {} of the take's {} markers are not in {} and were placed by the {:?} \
             network: {}",
            placed.len(),
            p.retarget.markers.len(),
            args.correspondence.display(),
            p.retarget.options.kernel,
            placed.join(", ")
        );
    }
    Ok((p, set))
}

/// The glTF skin fitted to the binding (`--gltf skinned`), or None for morph targets.
fn skin(args: &AnimateArgs, p: &Prepared) -> Result<Option<Skin>> {
    if args.gltf == GltfKind::Morph {
        return Ok(None);
    }
    let rest: Vec<[f32; 3]> = p
        .binding
        .marker_names
        .iter()
        .map(|n| {
            p.retarget
                .rest_position(n)
                .map_or([0.0; 3], |r| r.as_vec3().to_array())
        })
        .collect();
    let skin = Skin::new(
        &p.binding.influences,
        &p.rig,
        &p.binding.marker_names,
        &rest,
        args.max_influences as usize,
    );
    Ok(Some(skin.with_context(|| {
        format!(
            "--gltf skinned with the {} binding (--gltf morph writes any binding)",
            p.binding.options.method.name()
        )
    })?))
}

/// What the deformation pass kept for the outputs.
struct Streamed {
    /// Every frame's positions, for a morph-target glTF (empty for a skin).
    baked: Vec<[f32; 3]>,
    /// The contact sheet's frames (indices into the batch) and their positions.
    picked: Vec<usize>,
    sheet_positions: Vec<[f32; 3]>,
    /// The skin's error against the full binding, frame by frame.
    errors: SkinErrors,
    /// Where it ran ("GPU (…)" or "CPU").
    engine: String,
}

/// Deforms `batch` in passes (only what an output must hold is kept: every frame for a
/// morph-target glTF, eight frames for the contact sheet), writing `--positions` as it goes.
fn stream(
    args: &AnimateArgs,
    p: &Prepared,
    batch: &crate::deform::frames::FrameBatch,
    engine: &Engine,
    skin: Option<&Skin>,
) -> Result<Streamed> {
    let (frames, v) = (batch.frames(), p.mesh.vertex_count());
    let head_motion = !args.no_head_motion;
    let mut npy = match &args.positions {
        Some(path) => Some(NpyWriter::create(path, &[frames, v, 3])?),
        None => None,
    };
    let picked = match &args.contact_sheet {
        Some(_) => crate::picture::sheet_indices(frames, 8),
        None => Vec::new(),
    };
    let mut kept = Streamed {
        baked: Vec::new(),
        sheet_positions: Vec::with_capacity(picked.len() * v),
        picked,
        errors: SkinErrors::default(),
        engine: String::new(),
    };
    let setup = p.mesh_setup();
    let opts = RunOptions::positions(args.amplify, head_motion);
    kept.engine = deform_streamed(engine, &setup, batch, opts, PASS_BYTES, |first, out| {
        if let Some(w) = &mut npy {
            w.write(bytemuck::cast_slice(out))?;
        }
        if skin.is_none() {
            kept.baked.extend_from_slice(out);
        }
        for (i, frame) in out.chunks_exact(v).enumerate() {
            if kept.picked.contains(&(first + i)) {
                kept.sheet_positions.extend_from_slice(frame);
            }
        }
        if let Some(skin) = skin {
            let errors = &mut kept.errors;
            errors.add(skin, &p.mesh, batch, first, out, args.amplify, head_motion);
        }
        Ok(())
    })?;
    if let Some(w) = npy {
        w.finish()?;
    }
    Ok(kept)
}

/// Writes the skinned glTF (and `--skin-positions`), returning what the skin costs.
fn write_skin(
    args: &AnimateArgs,
    p: &Prepared,
    batch: &crate::deform::frames::FrameBatch,
    times: &[f32],
    skin: &Skin,
    streamed: &Streamed,
    wrinkles: Option<&Wrinkles>,
) -> Result<String> {
    let (mesh, head_motion) = (&p.mesh, !args.no_head_motion);
    let report = streamed.errors.report(skin);
    let v = mesh.vertex_count();
    let (mut normals, mut tangents) = (vec![[0.0f32; 3]; v], vec![[0.0f32; 4]; v]);
    cpu::normals(mesh, &p.topo, &mesh.positions, &mut normals, &mut tangents);
    let anim = SkinnedAnimation {
        times_s: times,
        batch,
        amplify: args.amplify,
        head_motion,
        frame: Some((&normals, &tangents)),
        normal_map: wrinkles.map(|w| &w.base),
    };
    write_skinned_glb(&args.output, mesh, skin, &anim)?;
    if let Some(path) = &args.skin_positions {
        let mut w = NpyWriter::create(path, &[batch.frames(), v, 3])?;
        for f in 0..batch.frames() {
            let skinned = skin.skinned(&mesh.positions, batch, f, args.amplify, head_motion);
            w.write(bytemuck::cast_slice(&skinned))?;
        }
        w.finish()?;
    }
    Ok(format!(
        "skinned, {} joints, ≤ {} influences: {:.2e} of the face's size from the full binding at worst, {:.2e} on average",
        skin.joint_count(),
        skin.max_influences,
        report.max_error / report.face_size,
        report.mean_error / report.face_size
    ))
}

/// The wrinkle stage's inputs for this take and mesh: the compression track and the default
/// region maps over a flat base. None when switched off, or when the mesh has no UVs (said).
fn wrinkle_stage(
    args: &AnimateArgs,
    mesh: &crate::mesh::Mesh,
    take: &crate::mocap::Take,
    set: &MarkerSet,
    r: &crate::retarget::Retarget,
) -> Result<Option<Wrinkles>> {
    if args.no_wrinkles {
        return Ok(None);
    }
    if mesh.uvs.is_none() {
        eprintln!(
            "note: {} has no texture coordinates, so no wrinkle maps",
            args.mesh.display()
        );
        return Ok(None);
    }
    let opts = CompressionOptions {
        reference_frame: r.rest_frame(),
        scale: args.compression_scale,
        amplify: args.amplify as f64,
    };
    let track = compression_track(take, set, &opts).with_context(|| {
        format!(
            "{}: the wrinkle stage (--no-wrinkles leaves it out)",
            args.take.display()
        )
    })?;
    let regions = default_region_maps(
        mesh,
        r,
        set,
        args.wrinkle_resolution,
        &LineOptions::default(),
    )?;
    if let Some(dir) = &args.wrinkles {
        track.write_csv(&dir.join("compression.csv"))?;
        for (name, map) in regions.pairs.iter().zip(&regions.maps) {
            map.save_png(&dir.join("regions").join(format!("{name}.png")))?;
        }
        crate::wrinkle::picture::draw_region_masks(mesh, &regions, 768)
            .save_png(&dir.join("region_layout.png"))?;
    }
    let base = NormalMap::flat(regions.resolution, regions.resolution);
    Ok(Some(Wrinkles {
        track,
        regions,
        base,
    }))
}

pub(super) struct Wrinkles {
    track: CompressionTrack,
    regions: RegionMaps,
    base: NormalMap,
}

/// Eight evenly spaced frames (`positions` holds just those, `keys` their take frames), from the front, lit per pixel (through each frame's wrinkle map
/// when wrinkles are on; blended on the GPU when the GPU deformed them).
pub(super) struct Sheet<'a> {
    pub(super) mesh: &'a crate::mesh::Mesh,
    pub(super) topo: &'a Topology,
    pub(super) retarget: &'a crate::retarget::Retarget,
    pub(super) positions: &'a [[f32; 3]],
    pub(super) keys: &'a [usize],
    pub(super) rate_hz: f64,
}

impl Sheet<'_> {
    pub(super) fn draw(
        &self,
        wrinkles: Option<&Wrinkles>,
        ctx: Option<&crate::gpu::GpuContext>,
    ) -> Result<crate::picture::Canvas> {
        let v = self.mesh.vertex_count();
        let view = crate::picture::View::facing(&self.retarget.mesh_frame);
        // Cropped by the rest pose, so every tile frames the same region.
        let markers = self
            .retarget
            .markers
            .iter()
            .map(|m| glam::DVec3::from(m.position).as_vec3());
        let face = crate::picture::crop_around(self.mesh, markers, 0.6);
        let blender = match (wrinkles, ctx) {
            (Some(w), Some(ctx)) => Some(WrinkleBlender::new(ctx, &w.base, &w.regions.maps)?),
            _ => None,
        };
        let mut tiles = Vec::new();
        // The sheet's frames' normals and tangents in one batched pass.
        let (mut normals, mut tangents) = (
            vec![[0.0f32; 3]; self.positions.len()],
            vec![[0.0f32; 4]; self.positions.len()],
        );
        crate::deform::normals::Normals::new(self.mesh, self.topo).frames(
            self.positions,
            &mut normals,
            &mut tangents,
        );
        for (k, at) in self.positions.chunks_exact(v).enumerate() {
            let map = match wrinkles {
                None => None,
                Some(w) => {
                    let weights = w.track.weights(self.keys[k]);
                    Some(match (&blender, ctx) {
                        (Some(b), Some(ctx)) => {
                            b.blend(ctx, &weights)?;
                            b.read(ctx)?
                        }
                        _ => blend(&w.base, &w.regions.maps, &weights)?,
                    })
                }
            };
            let one = k * v..(k + 1) * v;
            let mut c = render_deformed(
                &face,
                at,
                &normals[one.clone()],
                &tangents[one],
                map.as_ref(),
                view,
                360,
                360,
            );
            let t = self.keys[k] as f64 / self.rate_hz;
            c.text(
                6,
                6,
                &format!("frame {} ({t:.2} s)", self.keys[k]),
                1,
                [0, 0, 0],
                [255, 255, 255],
            );
            tiles.push(c);
        }
        Ok(crate::picture::contact_sheet(&tiles, 4))
    }
}
