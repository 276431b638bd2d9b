//! The GPU deformation engine (shaders/deform.wgsl): the mesh, its binding and adjacency are
//! uploaded once; each call deforms a batch of frames in one submission. Output buffers are
//! VERTEX | STORAGE, so a viewer draws them without a readback; `read` and `read_async` copy
//! them out for exports. Batches are sized so every binding fits the adapter's
//! max_storage_buffer_binding_size, and dispatches are laid out 2D so no dimension passes
//! max_compute_workgroups_per_dimension.

use super::frames::{FrameBatch, HeadPose, HeadRig};
use super::Influences;
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use wgpu::util::DeviceExt;

const WORKGROUP: u32 = 64;
/// Frames per batch at most, whatever the limits allow: enough to amortise a submission.
const MAX_BATCH: usize = 64;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    vertex_count: u32,
    triangle_count: u32,
    influences: u32,
    marker_count: u32,
    frames: u32,
    row: u32,
    amplify: f32,
    head_motion: u32,
    pivot: [f32; 3],
    pair_count: u32,
    compression_scale: f32,
    _pad: [u32; 3],
}

/// What a run computes.
#[derive(Clone, Copy, Debug)]
pub struct RunOptions {
    pub amplify: f32,
    pub head_motion: bool,
    /// Normals and tangents (positions only when false).
    pub normals: bool,
}

struct Pipelines {
    positions: wgpu::ComputePipeline,
    face_normals: wgpu::ComputePipeline,
    vertex_normals: wgpu::ComputePipeline,
    compression: wgpu::ComputePipeline,
}

/// Buffers of one batch of frames.
pub struct BatchBuffers {
    params: wgpu::Buffer,
    deltas: wgpu::Buffer,
    head: wgpu::Buffer,
    /// `[frame][vertex]` vec3<f32> (tightly packed floats), VERTEX | STORAGE.
    pub positions: wgpu::Buffer,
    face_normals: wgpu::Buffer,
    face_tangents: wgpu::Buffer,
    /// `[frame][vertex]` vec3<f32>, VERTEX | STORAGE.
    pub normals: wgpu::Buffer,
    /// `[frame][vertex]` vec4<f32>, VERTEX | STORAGE.
    pub tangents: wgpu::Buffer,
    /// `[frame][pair]` f32.
    pub compression: wgpu::Buffer,
}

pub struct DeformEngine {
    pipelines: Pipelines,
    vertex_count: usize,
    triangle_count: usize,
    marker_count: usize,
    pair_count: usize,
    k: usize,
    pivot: [f32; 3],
    /// Frames per batch this device and mesh allow.
    pub capacity: usize,
    max_groups: u32,
    statics: Vec<wgpu::Buffer>,
    pub batch: BatchBuffers,
    /// Frames held in `batch` after the last run.
    pub frames: usize,
}

/// Static buffer indices in `statics`.
const BASE: usize = 0;
const MARKERS: usize = 1;
const WEIGHTS: usize = 2;
const HEADS: usize = 3;
const TRIANGLES: usize = 4;
const UVS: usize = 5;
const OFFSETS: usize = 6;
const VT: usize = 7;
const PAIRS: usize = 8;
const REST: usize = 9;

/// The mesh side of the engine: what is uploaded once.
pub struct MeshSetup<'a> {
    pub mesh: &'a Mesh,
    pub topology: &'a Topology,
    pub influences: &'a Influences,
    pub rig: &'a HeadRig,
    pub marker_count: usize,
    /// Marker rest positions on the mesh and wrinkle pairs (a, b) for the compression pass.
    pub marker_rest: &'a [[f32; 3]],
    pub pairs: &'a [[u32; 2]],
}

impl DeformEngine {
    pub fn new(ctx: &GpuContext, setup: &MeshSetup) -> Result<DeformEngine> {
        let mesh = setup.mesh;
        let (v, t) = (mesh.vertex_count(), mesh.triangle_count());
        setup.influences.validate(setup.marker_count.max(1))?;
        if setup.influences.vertex_count() != v || setup.rig.weights.len() != v {
            return Err(Error::Invalid(format!(
                "engine: {v} vertices but {} influence rows and {} head weights",
                setup.influences.vertex_count(),
                setup.rig.weights.len()
            )));
        }
        if v == 0 || setup.marker_count == 0 {
            return Err(Error::Invalid("engine: an empty mesh or no markers".into()));
        }
        let limit = ctx
            .report
            .max_storage_buffer_binding_size
            .min(ctx.report.max_buffer_size);
        // The largest per-frame binding: face normals (3 floats per triangle) or tangents.
        let per_frame = (t as u64 * 12).max(v as u64 * 16);
        let statics_largest = (v as u64 * setup.influences.k as u64 * 4).max(t as u64 * 12);
        if per_frame > limit || statics_largest > limit {
            return Err(Error::Gpu(format!(
                "a mesh of {v} vertices and {t} triangles needs bindings of {} B; '{}' allows {limit} B",
                per_frame.max(statics_largest),
                ctx.report.name
            )));
        }
        let capacity = ((limit / per_frame) as usize).clamp(1, MAX_BATCH);
        let device = &ctx.device;
        let pipelines = ctx.checked("deform pipelines", || {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("deform.wgsl"),
                source: wgpu::ShaderSource::Wgsl(crate::shaders::DEFORM.into()),
            });
            let make = |entry: &str| {
                device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: None,
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    cache: None,
                })
            };
            Pipelines {
                positions: make("positions"),
                face_normals: make("face_normals"),
                vertex_normals: make("vertex_normals"),
                compression: make("compression"),
            }
        })?;
        let storage = |label: &str, bytes: &[u8]| {
            // WGSL has no zero-sized bindings: an empty array still gets one element.
            let bytes: Vec<u8> = if bytes.is_empty() {
                vec![0; 16]
            } else {
                bytes.to_vec()
            };
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: &bytes,
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let uvs: Vec<[f32; 2]> = mesh.uvs.clone().unwrap_or_else(|| vec![[0.0; 2]; v]);
        let pairs: Vec<[f32; 4]> = setup
            .pairs
            .iter()
            .map(|&[a, b]| {
                let (pa, pb) = (setup.marker_rest[a as usize], setup.marker_rest[b as usize]);
                let d0 = glam::Vec3::from(pa).distance(glam::Vec3::from(pb));
                [a as f32, b as f32, d0, 0.0]
            })
            .collect();
        let statics = ctx.checked("deform uploads", || {
            vec![
                storage("base positions", bytemuck::cast_slice(&mesh.positions)),
                storage(
                    "influence markers",
                    bytemuck::cast_slice(&setup.influences.markers),
                ),
                storage(
                    "influence weights",
                    bytemuck::cast_slice(&setup.influences.weights),
                ),
                storage("head weights", bytemuck::cast_slice(&setup.rig.weights)),
                storage("triangles", bytemuck::cast_slice(&mesh.triangles)),
                storage("uvs", bytemuck::cast_slice(&uvs)),
                storage(
                    "vertex triangle offsets",
                    bytemuck::cast_slice(&setup.topology.vertex_triangle_offsets),
                ),
                storage(
                    "vertex triangles",
                    bytemuck::cast_slice(&setup.topology.vertex_triangles),
                ),
                storage("wrinkle pairs", bytemuck::cast_slice(&pairs)),
                storage("marker rest", bytemuck::cast_slice(setup.marker_rest)),
            ]
        })?;
        let batch = batch_buffers(ctx, capacity, v, t, setup.marker_count, setup.pairs.len())?;
        Ok(DeformEngine {
            pipelines,
            vertex_count: v,
            triangle_count: t,
            marker_count: setup.marker_count,
            pair_count: setup.pairs.len(),
            k: setup.influences.k,
            pivot: setup.rig.pivot,
            capacity,
            max_groups: ctx.report.max_compute_workgroups_per_dimension.max(1),
            statics,
            batch,
            frames: 0,
        })
    }

    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// Deforms `batch` (at most `capacity` frames) into the batch buffers, one submission.
    pub fn run(&mut self, ctx: &GpuContext, batch: &FrameBatch, opts: RunOptions) -> Result<()> {
        batch.validate()?;
        let f = batch.frames();
        if f == 0 || f > self.capacity || batch.markers != self.marker_count {
            return Err(Error::Invalid(format!(
                "engine: a batch of {f} frames of {} markers; this engine takes 1 to {} frames of {}",
                batch.markers, self.capacity, self.marker_count
            )));
        }
        let layout = |n: usize| -> (u32, u32) {
            let groups = (n as u32).div_ceil(WORKGROUP).max(1);
            let x = groups.min(self.max_groups);
            (x, groups.div_ceil(x))
        };
        let (vx, vy) = layout(self.vertex_count);
        let (tx, ty) = layout(self.triangle_count);
        let params = |row: u32| Params {
            vertex_count: self.vertex_count as u32,
            triangle_count: self.triangle_count as u32,
            influences: self.k as u32,
            marker_count: self.marker_count as u32,
            frames: f as u32,
            row,
            amplify: opts.amplify,
            head_motion: u32::from(opts.head_motion),
            pivot: self.pivot,
            pair_count: self.pair_count as u32,
            compression_scale: super::COMPRESSION_SCALE,
            _pad: [0; 3],
        };
        let device = &ctx.device;
        // One uniform block per pass layout (vertex rows and triangle rows differ).
        let vparams = bytemuck::bytes_of(&params(vx * WORKGROUP)).to_vec();
        let tparams = bytemuck::bytes_of(&params(tx * WORKGROUP)).to_vec();
        ctx.queue.write_buffer(&self.batch.params, 0, &vparams);
        ctx.queue.write_buffer(&self.batch.params, 256, &tparams);
        ctx.queue
            .write_buffer(&self.batch.deltas, 0, bytemuck::cast_slice(&batch.deltas));
        ctx.queue.write_buffer(
            &self.batch.head,
            0,
            bytemuck::cast_slice::<HeadPose, u8>(&batch.head),
        );
        let encoder = ctx.checked("deform dispatch", || {
            let b = &self.batch;
            let s = &self.statics;
            let uniform = |offset: u64| {
                wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &b.params,
                    offset,
                    size: wgpu::BufferSize::new(std::mem::size_of::<Params>() as u64),
                })
            };
            let group = |pipeline: &wgpu::ComputePipeline,
                         index: u32,
                         entries: Vec<(u32, wgpu::BindingResource)>| {
                let entries: Vec<wgpu::BindGroupEntry> = entries
                    .into_iter()
                    .map(|(binding, resource)| wgpu::BindGroupEntry { binding, resource })
                    .collect();
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: None,
                    layout: &pipeline.get_bind_group_layout(index),
                    entries: &entries,
                })
            };
            let p = &self.pipelines;
            let positions0 = group(
                &p.positions,
                0,
                vec![
                    (0, uniform(0)),
                    (1, s[BASE].as_entire_binding()),
                    (2, s[MARKERS].as_entire_binding()),
                    (3, s[WEIGHTS].as_entire_binding()),
                    (4, s[HEADS].as_entire_binding()),
                    (5, b.deltas.as_entire_binding()),
                    (6, b.head.as_entire_binding()),
                    (7, b.positions.as_entire_binding()),
                ],
            );
            let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("deform"),
            });
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_pipeline(&p.positions);
                pass.set_bind_group(0, &positions0, &[]);
                pass.dispatch_workgroups(vx, vy, f as u32);
                if opts.normals {
                    let faces0 = group(
                        &p.face_normals,
                        0,
                        vec![(0, uniform(256)), (7, b.positions.as_entire_binding())],
                    );
                    let faces1 = group(
                        &p.face_normals,
                        1,
                        vec![
                            (0, s[TRIANGLES].as_entire_binding()),
                            (1, s[UVS].as_entire_binding()),
                            (4, b.face_normals.as_entire_binding()),
                            (7, b.face_tangents.as_entire_binding()),
                        ],
                    );
                    pass.set_pipeline(&p.face_normals);
                    pass.set_bind_group(0, &faces0, &[]);
                    pass.set_bind_group(1, &faces1, &[]);
                    pass.dispatch_workgroups(tx, ty, f as u32);
                    let verts0 = group(&p.vertex_normals, 0, vec![(0, uniform(0))]);
                    let verts1 = group(
                        &p.vertex_normals,
                        1,
                        vec![
                            (2, s[OFFSETS].as_entire_binding()),
                            (3, s[VT].as_entire_binding()),
                            (4, b.face_normals.as_entire_binding()),
                            (5, b.normals.as_entire_binding()),
                            (6, b.tangents.as_entire_binding()),
                            (7, b.face_tangents.as_entire_binding()),
                        ],
                    );
                    pass.set_pipeline(&p.vertex_normals);
                    pass.set_bind_group(0, &verts0, &[]);
                    pass.set_bind_group(1, &verts1, &[]);
                    pass.dispatch_workgroups(vx, vy, f as u32);
                }
                if self.pair_count > 0 {
                    let c0 = group(
                        &p.compression,
                        0,
                        vec![(0, uniform(0)), (5, b.deltas.as_entire_binding())],
                    );
                    let c2 = group(
                        &p.compression,
                        2,
                        vec![
                            (0, s[PAIRS].as_entire_binding()),
                            (1, s[REST].as_entire_binding()),
                            (2, b.compression.as_entire_binding()),
                        ],
                    );
                    pass.set_pipeline(&p.compression);
                    pass.set_bind_group(0, &c0, &[]);
                    pass.set_bind_group(2, &c2, &[]);
                    pass.dispatch_workgroups(
                        (self.pair_count as u32).div_ceil(WORKGROUP),
                        1,
                        f as u32,
                    );
                }
            }
            encoder
        })?;
        ctx.queue.submit([encoder.finish()]);
        self.frames = f;
        Ok(())
    }

    /// Starts copying the last run's positions (and normals, tangents, compression rates) to
    /// mappable buffers; the returned readback completes as the device is polled.
    pub fn read_async(&self, ctx: &GpuContext, normals: bool) -> Readback {
        let (v, f) = (self.vertex_count as u64, self.frames as u64);
        let sizes = [
            (&self.batch.positions, f * v * 12),
            (&self.batch.normals, if normals { f * v * 12 } else { 0 }),
            (&self.batch.tangents, if normals { f * v * 16 } else { 0 }),
            (&self.batch.compression, f * self.pair_count as u64 * 4),
        ];
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        let staging: Vec<Option<wgpu::Buffer>> = sizes
            .iter()
            .map(|(src, size)| {
                (*size > 0).then(|| {
                    let dst = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("deform readback"),
                        size: *size,
                        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    });
                    encoder.copy_buffer_to_buffer(src, 0, &dst, 0, *size);
                    dst
                })
            })
            .collect();
        ctx.queue.submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        for (i, b) in staging.iter().enumerate() {
            if let Some(b) = b {
                let tx = tx.clone();
                b.map_async(wgpu::MapMode::Read, .., move |r| {
                    let _ = tx.send((i, r.is_ok()));
                });
            }
        }
        Readback {
            pending: staging.iter().filter(|b| b.is_some()).count(),
            staging,
            rx,
        }
    }

    /// The last run's results, waiting for the device.
    pub fn read(&self, ctx: &GpuContext, normals: bool) -> Result<Frames> {
        let mut r = self.read_async(ctx, normals);
        loop {
            if let Some(out) = r.try_take()? {
                return Ok(out);
            }
            ctx.device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| Error::Gpu(format!("waiting for the GPU: {e}")))?;
        }
    }
}

/// Results copied out: `[frame][vertex]`.
#[derive(Clone, Debug, Default)]
pub struct Frames {
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub tangents: Vec<[f32; 4]>,
    pub compression: Vec<f32>,
}

/// A readback in flight: `try_take` returns the data once every buffer has mapped (poll the
/// device, e.g. once per rendered frame, in between).
pub struct Readback {
    staging: Vec<Option<wgpu::Buffer>>,
    rx: std::sync::mpsc::Receiver<(usize, bool)>,
    pending: usize,
}

impl Readback {
    pub fn try_take(&mut self) -> Result<Option<Frames>> {
        while let Ok((i, ok)) = self.rx.try_recv() {
            if !ok {
                return Err(Error::Gpu(format!("mapping readback buffer {i} failed")));
            }
            self.pending -= 1;
        }
        if self.pending > 0 {
            return Ok(None);
        }
        let copy = |i: usize| -> Result<Vec<u8>> {
            let Some(b) = &self.staging[i] else {
                return Ok(Vec::new());
            };
            let bytes = b
                .get_mapped_range(..)
                .map_err(|e| Error::Gpu(format!("reading the mapped buffer: {e}")))?
                .to_vec();
            b.unmap();
            Ok(bytes)
        };
        Ok(Some(Frames {
            positions: bytemuck::pod_collect_to_vec(&copy(0)?),
            normals: bytemuck::pod_collect_to_vec(&copy(1)?),
            tangents: bytemuck::pod_collect_to_vec(&copy(2)?),
            compression: bytemuck::pod_collect_to_vec(&copy(3)?),
        }))
    }
}

fn batch_buffers(
    ctx: &GpuContext,
    frames: usize,
    v: usize,
    t: usize,
    markers: usize,
    pairs: usize,
) -> Result<BatchBuffers> {
    let (f, v, t) = (frames as u64, v as u64, t as u64);
    ctx.checked("deform batch buffers", || {
        let make = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16),
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        let out = U::STORAGE | U::VERTEX | U::COPY_SRC;
        BatchBuffers {
            params: make("deform params", 512, U::UNIFORM | U::COPY_DST),
            deltas: make(
                "marker deltas",
                f * markers as u64 * 12,
                U::STORAGE | U::COPY_DST,
            ),
            head: make("head poses", f * 32, U::STORAGE | U::COPY_DST),
            positions: make("deformed positions", f * v * 12, out),
            face_normals: make("face normals", f * t * 12, U::STORAGE),
            face_tangents: make("face tangents", f * t * 12, U::STORAGE),
            normals: make("deformed normals", f * v * 12, out),
            tangents: make("deformed tangents", f * v * 16, out),
            compression: make(
                "compression rates",
                f * pairs as u64 * 4,
                U::STORAGE | U::COPY_SRC,
            ),
        }
    })
}
