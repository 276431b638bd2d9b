//! `markerskin bench --latency`: one marker frame in → positions (and normals and tangents)
//! ready in the engine's buffers, frame after frame, as `view --live` drives the engine: the
//! take's raw frames steadied as live frames are (`live::LiveSteadier`: the head pose fitted
//! to the rigid markers, causal, against the take's rest frame), mapped by `FrameMapper`, the
//! pose carried onto the mesh, then the CPU path or `DeformEngine::run_frame` and a wait for
//! the device.

use crate::bind::Binding;
use crate::deform::cpu;
use crate::deform::engine::{DeformEngine, MeshSetup, RunOptions};
use crate::deform::frames::{mesh_pose, FrameBatch, FrameMapper, HeadPose, HeadRig};
use crate::deform::normals::Normals;
use crate::gpu::GpuContext;
use crate::live::LiveSteadier;
use crate::markerset::MarkerSet;
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use crate::mocap::Take;
use crate::retarget::{Retarget, TakeReader};
use anyhow::Result;
use glam::DVec3;
use std::time::{Duration, Instant};

/// Frames run before timing: caches, the device's first submissions.
const WARM_UP: usize = 10;

/// One mesh, bound and rigged, with the take that feeds it.
pub(super) struct Case<'a> {
    pub mesh: &'a Mesh,
    pub topo: &'a Topology,
    pub binding: &'a Binding,
    pub rig: &'a HeadRig,
    pub retarget: &'a Retarget,
    pub take: &'a Take,
    pub set: &'a MarkerSet,
}

/// The take's raw frames one at a time, made ready as live frames are and mapped onto the
/// mesh: the input side of a live frame, the socket aside.
struct Input<'a> {
    case: &'a Case<'a>,
    steady: LiveSteadier,
    mapper: FrameMapper<'a>,
    /// The steadied markers (per label) in the retarget's order.
    reader: TakeReader,
    /// The raw frame's markers, per label, written over each frame.
    raw: Vec<DVec3>,
}

impl<'a> Input<'a> {
    fn new(case: &'a Case<'a>) -> Result<Input<'a>> {
        let (r, take) = (case.retarget, case.take);
        // The rest pose the viewer steadies live frames against: the take's rest frame
        // where it is complete, else the first complete frame (`view_live::Live::new`).
        let rest = r.rest_frame().min(take.frames().saturating_sub(1));
        let reference = super::view_live::frame_of(take, rest);
        let complete = reference.iter().all(|q| q.is_finite());
        Ok(Input {
            case,
            steady: LiveSteadier::new(&take.labels, case.set, complete.then_some(reference))?,
            mapper: FrameMapper::new(r, &case.binding.marker_names)?,
            reader: TakeReader::new(r, take),
            raw: vec![DVec3::NAN; take.labels.len()],
        })
    }

    /// Frame `i` (wrapping) steadied and mapped into `deltas`; its head pose on the mesh
    /// (before the rest pose is known, no displacement and no head motion).
    fn frame(&mut self, i: usize, deltas: &mut [[f32; 3]]) -> Result<HeadPose> {
        let take = self.case.take;
        let f = i % take.frames();
        for (m, p) in self.raw.iter_mut().enumerate() {
            *p = DVec3::from(take.position(f, m));
        }
        let Some(steady) = self.steady.frame(&self.raw)? else {
            deltas.fill([0.0; 3]);
            return Ok(HeadPose::IDENTITY);
        };
        self.mapper
            .map(self.reader.reorder(&steady.markers), deltas)?;
        let h = steady.head;
        Ok(mesh_pose(self.case.retarget, h.rotation, h.translation))
    }
}

/// Median and 99th percentile of `times`, milliseconds.
/// The median and the 99th percentile of times in ms (the nearest rank); NaN for none.
pub(super) fn median_p99(ms: &[f64]) -> (f64, f64) {
    let mut sorted = ms.to_vec();
    sorted.sort_by(f64::total_cmp);
    let at = |q: f64| {
        let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
        sorted.get(i).copied().unwrap_or(f64::NAN)
    };
    (at(0.5), at(0.99))
}

fn print(engine: &str, v: usize, normals: bool, frames: usize, times: Vec<Duration>, json: bool) {
    let ms: Vec<f64> = times.iter().map(|d| d.as_secs_f64() * 1e3).collect();
    let (median, p99) = median_p99(&ms);
    if json {
        println!(
            "{}",
            serde_json::json!({
                "engine": engine, "V": v, "normals": normals, "frames": frames,
                "median_ms": median, "p99_ms": p99,
            })
        );
    } else {
        println!(
            "latency engine={engine} V={v} normals={normals} frames={frames} median_ms={median:.3} p99_ms={p99:.3}"
        );
    }
}

/// The CPU path: positions with head motion, then normals and tangents when asked.
pub(super) fn cpu(case: &Case, frames: usize, json: bool) -> Result<()> {
    let v = case.mesh.vertex_count();
    for with_normals in [false, true] {
        let mut input = Input::new(case)?;
        let m = input.mapper.markers();
        let mut batch = FrameBatch {
            markers: m,
            deltas: vec![[0.0; 3]; m],
            head: vec![HeadPose::IDENTITY],
        };
        let mut normals = Normals::new(case.mesh, case.topo);
        let (mut out, mut n, mut t) = (
            vec![[0.0f32; 3]; v],
            vec![[0.0f32; 3]; v],
            vec![[0.0f32; 4]; v],
        );
        let mut times = Vec::with_capacity(frames);
        for i in 0..WARM_UP + frames {
            let start = Instant::now();
            batch.head[0] = input.frame(i, &mut batch.deltas)?;
            cpu::positions(
                &case.mesh.positions,
                &case.binding.influences,
                case.rig,
                &batch,
                RunOptions::positions(1.0, true),
                &mut out,
            );
            if with_normals {
                normals.frame(&out, &mut n, &mut t);
            }
            if i >= WARM_UP {
                times.push(start.elapsed());
            }
        }
        print("cpu", v, with_normals, frames, times, json);
    }
    Ok(())
}

/// The GPU path: `run_frame`, then a wait until the device has finished it.
pub(super) fn gpu(ctx: &GpuContext, case: &Case, frames: usize, json: bool) -> Result<()> {
    let v = case.mesh.vertex_count();
    let mut engine = DeformEngine::new(
        ctx,
        &MeshSetup {
            mesh: case.mesh,
            topology: case.topo,
            influences: &case.binding.influences,
            rig: case.rig,
            marker_count: case.binding.marker_names.len(),
            marker_rest: &[],
            pairs: &[],
        },
    )?;
    for normals in [false, true] {
        let mut input = Input::new(case)?;
        let mut deltas = vec![[0.0f32; 3]; input.mapper.markers()];
        let opts = RunOptions {
            amplify: 1.0,
            head_motion: true,
            normals,
        };
        let mut times = Vec::with_capacity(frames);
        for i in 0..WARM_UP + frames {
            let start = Instant::now();
            let head = input.frame(i, &mut deltas)?;
            engine.run_frame(ctx, &deltas, head, opts)?;
            ctx.device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| anyhow::anyhow!("waiting for the GPU: {e}"))?;
            if i >= WARM_UP {
                times.push(start.elapsed());
            }
        }
        print("gpu", v, normals, frames, times, json);
    }
    Ok(())
}
