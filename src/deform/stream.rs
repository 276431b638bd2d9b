//! A take's frames deformed in passes sized to a memory budget, each pass handed to a sink as
//! soon as it is done, so outputs larger than memory (1M vertices × 1000 frames is 12 GB of
//! positions) stream to disk instead of being held.

use super::cpu;
use super::engine::{DeformEngine, MeshSetup, RunOptions};
use super::frames::FrameBatch;
use crate::error::Result;
use crate::gpu::Engine;

/// Positions held per pass by default.
pub const PASS_BYTES: usize = 256 << 20;

/// Frames per pass for `vertices` within `budget` bytes of positions: a whole number of the
/// CPU path's frame blocks where that fits, at least one frame.
pub fn frames_per_pass(vertices: usize, budget: usize) -> usize {
    let frames = (budget / (vertices.max(1) * 12)).max(1);
    if frames >= cpu::LANES {
        frames - frames % cpu::LANES
    } else {
        frames
    }
}

/// Deforms every frame of `batch` on `engine`, `budget` bytes of positions at a time, calling
/// `sink(first_frame, positions)` per pass (`positions[f * V + v]`, frames first_frame..). Returns
/// which engine did the work.
pub fn deform_streamed(
    engine: &Engine,
    setup: &MeshSetup,
    batch: &FrameBatch,
    opts: RunOptions,
    budget: usize,
    mut sink: impl FnMut(usize, &[[f32; 3]]) -> Result<()>,
) -> Result<String> {
    let v = setup.mesh.vertex_count();
    let mut pass = frames_per_pass(v, budget).min(batch.frames().max(1));
    match engine {
        Engine::Cpu => {
            let mut out = vec![[0.0f32; 3]; v * pass];
            for first in (0..batch.frames()).step_by(pass) {
                let part = batch.slice(first..(first + pass).min(batch.frames()));
                let out = &mut out[..v * part.frames()];
                let m = &setup.mesh.positions;
                cpu::positions(
                    m,
                    setup.influences,
                    setup.rig,
                    &part,
                    RunOptions::positions(opts.amplify, opts.head_motion),
                    out,
                );
                sink(first, out)?;
            }
            Ok("cpu".into())
        }
        Engine::Gpu(ctx) => {
            let mut gpu = DeformEngine::new(ctx, setup)?;
            pass = pass.min(gpu.capacity());
            for first in (0..batch.frames()).step_by(pass) {
                let part = batch.slice(first..(first + pass).min(batch.frames()));
                gpu.run(ctx, &part, opts)?;
                sink(first, &gpu.read(ctx, opts.normals)?.positions)?;
            }
            Ok(format!("gpu ({})", ctx.report.name))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::deform::frames::{HeadPose, HeadRig};
    use crate::deform::synthetic_influences;
    use crate::mesh::{topology::Topology, Mesh};

    /// Passes of any size give the frames one whole-batch call gives, in order, bit for bit.
    #[test]
    fn streamed_passes_equal_one_batch() {
        let v = 1000;
        let mesh = Mesh {
            name: "strip".into(),
            positions: (0..v)
                .map(|i| [i as f32 * 0.01, (i % 7) as f32, 0.5])
                .collect(),
            normals: None,
            uvs: None,
            triangles: (0..v as u32 - 2).map(|i| [i, i + 1, i + 2]).collect(),
            morph_targets: Vec::new(),
        };
        let topo = Topology::new(&mesh);
        let (m, frames) = (5, 37);
        let influences = synthetic_influences(v, 3, m, 3);
        let rig = HeadRig {
            pivot: [0.0; 3],
            weights: vec![0.5; v],
        };
        let batch = FrameBatch {
            markers: m,
            deltas: (0..frames * m)
                .map(|i| [0.01 * i as f32, 0.0, -0.002 * i as f32])
                .collect(),
            head: vec![HeadPose::IDENTITY; frames],
        };
        let setup = MeshSetup {
            mesh: &mesh,
            topology: &topo,
            influences: &influences,
            rig: &rig,
            marker_count: m,
            marker_rest: &[],
            pairs: &[],
        };
        let opts = RunOptions {
            amplify: 1.3,
            head_motion: true,
            normals: false,
        };
        let mut whole = vec![[0.0f32; 3]; v * frames];
        cpu::positions(
            &mesh.positions,
            &influences,
            &rig,
            &batch,
            RunOptions::positions(1.3, true),
            &mut whole,
        );
        for budget in [12 * v, 12 * v * 5, 12 * v * 16, 12 * v * 40] {
            let mut streamed = Vec::new();
            let mut firsts = Vec::new();
            deform_streamed(&Engine::Cpu, &setup, &batch, opts, budget, |first, out| {
                firsts.push(first);
                streamed.extend_from_slice(out);
                Ok(())
            })
            .unwrap();
            assert_eq!(streamed, whole, "budget {budget}");
            let pass = frames_per_pass(v, budget).min(frames);
            assert_eq!(firsts, (0..frames).step_by(pass).collect::<Vec<_>>());
        }
    }
}
