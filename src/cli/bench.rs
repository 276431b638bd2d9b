//! `markerskin bench`: deformation throughput on the embedded head subdivided to benchmark
//! sizes, with its real retarget and binding and a real take's frames and head motion.

use crate::bind::{bind, BindOptions, Method};
use crate::clean::rigid::estimate_head_motion;
use crate::clean::rigid_indices;
use crate::defaults::default_scene;
use crate::deform::cpu;
use crate::deform::engine::{DeformEngine, MeshSetup, RunOptions};
use crate::deform::frames::{frame_batch, head_rig, FrameBatch};
use crate::deform::normals::Normals;
use crate::gpu::GpuContext;
use crate::mesh::topology::Topology;
use anyhow::Result;
use std::time::Instant;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Vertex counts to run: the head itself (9 279) for sizes up to twice that, else subdivided
    /// to the first size at or above; several as `--vertices 10000,100000` or the flag again.
    #[arg(long, value_delimiter = ',', default_values_t = [10_000usize, 100_000, 1_000_000],
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=50_000_000))]
    vertices: Vec<usize>,
    /// Frames deformed per run (or timed, with --latency), 1…100 000; a run's positions
    /// (frames × vertices × 12 bytes) must fit in 16 GiB.
    #[arg(long, default_value_t = 256, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=100_000))]
    frames: usize,
    /// Influences per vertex (1…41: no more than the embedded take's markers).
    #[arg(long, default_value_t = 8, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=41))]
    influences: usize,
    #[arg(long)]
    cpu: bool,
    #[arg(long)]
    gpu: bool,
    /// One JSON object per line instead of key=value lines.
    #[arg(long)]
    json: bool,
    /// Latency instead of throughput: one marker frame in → positions (with and without
    /// normals and tangents) ready in the engine's buffers, `--frames` times; median and p99.
    #[arg(long)]
    latency: bool,
}

struct Run {
    engine: &'static str,
    v: usize,
    m: usize,
    k: usize,
    f: usize,
    head: bool,
    normals: bool,
    seconds: f64,
    /// Mesh parts the engine ran (the GPU splits meshes past its binding limit).
    parts: usize,
    /// With normals: this run's vertex-frames/s over positions alone (head motion off) on the
    /// same engine and mesh in this run, so the two compare on the same moment's machine.
    of_positions: Option<f64>,
}

impl Run {
    fn print(&self, json: bool) {
        let vps = (self.v * self.f) as f64 / self.seconds;
        if json {
            println!(
                "{}",
                serde_json::json!({
                    "engine": self.engine, "V": self.v, "M": self.m, "K": self.k, "F": self.f,
                    "seconds": self.seconds, "vertices_per_second": vps,
                    "head": self.head, "normals": self.normals, "parts": self.parts,
                    "of_positions": self.of_positions,
                })
            );
        } else {
            let ratio = self
                .of_positions
                .map_or(String::new(), |r| format!(" of_positions={r:.4}"));
            println!(
                "engine={} V={} M={} K={} F={} seconds={:.6} vertices_per_second={:.4e} head={} normals={} parts={}{ratio}",
                self.engine, self.v, self.m, self.k, self.f, self.seconds, vps, self.head, self.normals, self.parts
            );
        }
    }
}

pub fn run_bench(args: BenchArgs) -> Result<()> {
    // A run holds every frame's positions at once: refused before anything is built.
    const MAX_OUTPUT_BYTES: usize = 16 << 30;
    if let Some(&v) = args
        .vertices
        .iter()
        .find(|&&v| v.saturating_mul(args.frames).saturating_mul(12) > MAX_OUTPUT_BYTES)
    {
        anyhow::bail!(
            "--vertices {v} --frames {}: the run's positions would take {:.0} GiB, past the \
             16 GiB a run may hold (fewer frames)",
            args.frames,
            (v as f64 * args.frames as f64 * 12.0) / (1u64 << 30) as f64
        );
    }
    // Only the take and set are needed before the sizes: the head-motion track of the take.
    let base = default_scene("CheeksMoCap.trc", None)?;
    let (take, set) = (&base.take, &base.set);
    let track = estimate_head_motion(take, &rigid_indices(take, set)?, 0)?;
    let (do_cpu, do_gpu) = match (args.cpu, args.gpu) {
        (false, false) => (true, true),
        both => both,
    };
    let ctx = if do_gpu {
        match GpuContext::new() {
            Ok(c) => Some(c),
            // The typed error, so the exit code says a device failed (3), not the input.
            Err(e) if args.gpu || crate::gpu::gpu_required() => return Err(e.into()),
            Err(e) => {
                eprintln!("warning: no GPU run: {e}");
                None
            }
        }
    } else {
        None
    };
    if let Some(c) = &ctx {
        eprintln!("adapter: {} ({})", c.report.name, c.report.backend);
    }
    for &target in &args.vertices {
        let scene = if target <= 2 * base.mesh.vertex_count() {
            default_scene("CheeksMoCap.trc", None)?
        } else {
            default_scene("CheeksMoCap.trc", Some(target))?
        };
        let (mesh, r) = (&scene.mesh, &scene.retarget);
        let topo = Topology::new(mesh);
        let opts = BindOptions {
            method: Method::NaturalNeighbour,
            k: args.influences,
            ..BindOptions::default()
        };
        let binding = bind(mesh, &topo, r, set, &opts)?;
        let rig = head_rig(mesh, r, set);
        if args.latency {
            let case = super::latency::Case {
                mesh,
                topo: &topo,
                binding: &binding,
                rig: &rig,
                retarget: r,
                take,
                set,
            };
            if do_cpu {
                super::latency::cpu(&case, args.frames.max(1), args.json)?;
            }
            if let Some(ctx) = &ctx {
                super::latency::gpu(ctx, &case, args.frames.max(1), args.json)?;
            }
            continue;
        }
        let frames: Vec<usize> = (0..args.frames.max(1)).map(|i| i % take.frames()).collect();
        let batch = frame_batch(take, r, &binding.marker_names, Some(&track), frames)?;
        let (v, m, k, f) = (
            mesh.vertex_count(),
            batch.markers,
            binding.influences.k,
            batch.frames(),
        );
        let run = |engine, head, normals, seconds, parts, of_positions| Run {
            engine,
            v,
            m,
            k,
            f,
            head,
            normals,
            seconds,
            parts,
            of_positions,
        };
        if do_cpu {
            let mut out = vec![[0.0f32; 3]; v * f];
            let positions = |out: &mut Vec<[f32; 3]>, head_motion: bool| {
                cpu::positions(
                    &mesh.positions,
                    &binding.influences,
                    &rig,
                    &batch,
                    RunOptions::positions(1.0, head_motion),
                    out,
                )
            };
            let mut alone = f64::NAN;
            for head_motion in [false, true] {
                let best = best_of_three(|| positions(&mut out, head_motion));
                if !head_motion {
                    alone = best;
                }
                run("cpu", head_motion, false, best, 1, None).print(args.json);
            }
            // Normals and tangents of every frame, prepared once per mesh like the GPU's.
            let mut normals = Normals::new(mesh, &topo);
            // 16 frames' worth of output, written over (the batch's would be 7 bytes for
            // every 3 of positions), each 16 through the blocks together.
            const NORMAL_FRAMES: usize = 16;
            let (mut n, mut tg) = (
                vec![[0.0f32; 3]; v * NORMAL_FRAMES],
                vec![[0.0f32; 4]; v * NORMAL_FRAMES],
            );
            let best = best_of_three(|| {
                positions(&mut out, true);
                for frames in out.chunks(v * NORMAL_FRAMES) {
                    let len = frames.len();
                    normals.frames(frames, &mut n[..len], &mut tg[..len]);
                }
            });
            run("cpu", true, true, best, 1, Some(alone / best)).print(args.json);
        }
        if let Some(ctx) = &ctx {
            let setup = MeshSetup {
                mesh,
                topology: &topo,
                influences: &binding.influences,
                rig: &rig,
                marker_count: m,
                marker_rest: &[],
                pairs: &[],
            };
            let mut engine = DeformEngine::new(ctx, &setup)?;
            let mut alone = f64::NAN;
            for (head_motion, normals) in [(false, false), (true, false), (true, true)] {
                let opts = RunOptions {
                    amplify: 1.0,
                    head_motion,
                    normals,
                };
                let seconds = time_gpu(ctx, &mut engine, &batch, opts)?;
                if !head_motion {
                    alone = seconds;
                }
                let ratio = normals.then(|| alone / seconds);
                run(
                    "gpu",
                    head_motion,
                    normals,
                    seconds,
                    engine.parts().len(),
                    ratio,
                )
                .print(args.json);
            }
        }
    }
    Ok(())
}

/// Seconds of the fastest of three runs of `work` after one warm-up.
fn best_of_three(mut work: impl FnMut()) -> f64 {
    work();
    (0..3)
        .map(|_| {
            let t = Instant::now();
            work();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Wall time to deform every frame of `batch` in engine-sized batches, waiting for the device
/// (no readback: a viewer draws the buffers in place). One warm-up pass first.
fn time_gpu(
    ctx: &GpuContext,
    engine: &mut DeformEngine,
    batch: &FrameBatch,
    opts: RunOptions,
) -> Result<f64> {
    let pass = |engine: &mut DeformEngine| -> Result<()> {
        let mut first = 0;
        while first < batch.frames() {
            let part = batch.slice(first..(first + engine.capacity()).min(batch.frames()));
            engine.run(ctx, &part, opts)?;
            first += part.frames();
        }
        ctx.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| anyhow::anyhow!("waiting for the GPU: {e}"))?;
        Ok(())
    };
    pass(engine)?;
    let t = Instant::now();
    pass(engine)?;
    Ok(t.elapsed().as_secs_f64())
}
