//! The GPU deformation engine (shaders/deform.wgsl): the mesh, its binding and adjacency are
//! uploaded once; each call deforms a batch of frames in one submission. Output buffers are
//! VERTEX | STORAGE, so a viewer draws them without a readback; `read` and `read_async` copy
//! them out for exports. Batches are sized so every binding fits the adapter's
//! max_storage_buffer_binding_size; a mesh whose single frame does not fit runs as parts
//! (`partition`), and dispatches are laid out 2D so no dimension passes
//! max_compute_workgroups_per_dimension.

mod groups;
mod readback;

pub use super::RunOptions;
pub use readback::{Frames, Readback};

use super::frames::{FrameBatch, HeadPose, HeadRig};
use super::partition::{partition, MeshPart};
use super::Influences;
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;
use groups::{compression_groups, part_groups, PartGroups};
use wgpu::util::DeviceExt;

const WORKGROUP: u32 = 64;
/// Frames per batch at most, whatever the limits allow: enough to amortise a submission.
const MAX_BATCH: usize = 64;
/// Bytes of uniforms per part: a block for vertex passes, one for triangle passes, each at a
/// 256-byte offset (the largest min_uniform_buffer_offset_alignment wgpu allows).
const PARAMS_STRIDE: u64 = 512;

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
    owned_count: u32,
    _pad: [u32; 2],
}

struct Pipelines {
    positions: wgpu::ComputePipeline,
    face_normals: wgpu::ComputePipeline,
    vertex_normals: wgpu::ComputePipeline,
    compression: wgpu::ComputePipeline,
}

/// One part's outputs, `[frame][local vertex]` with `layout.vertex_count()` vertices per frame:
/// a viewer binds them as vertex buffers and draws `layout.drawn`.
pub struct PartBuffers {
    /// `vec3<f32>` (tightly packed floats), VERTEX | STORAGE.
    pub positions: wgpu::Buffer,
    /// `vec3<f32>`, VERTEX | STORAGE; meaningful for the owned vertices.
    pub normals: wgpu::Buffer,
    /// `vec4<f32>`, VERTEX | STORAGE; meaningful for the owned vertices.
    pub tangents: wgpu::Buffer,
    face_normals: wgpu::Buffer,
    face_tangents: wgpu::Buffer,
}

/// A part of the mesh on the device: its layout, what is uploaded once, its outputs.
pub struct EnginePart {
    /// Which vertices and triangles the part holds, in local indices.
    pub layout: MeshPart,
    statics: Statics,
    /// The part's output buffers.
    pub buffers: PartBuffers,
    /// The passes' bind groups over these buffers, built once with the engine.
    groups: Option<PartGroups>,
}

/// Buffers all parts share: uniforms, the batch's marker deltas and head poses, compression.
struct Shared {
    params: wgpu::Buffer,
    deltas: wgpu::Buffer,
    head: wgpu::Buffer,
    pairs: wgpu::Buffer,
    rest: wgpu::Buffer,
    /// `[frame][pair]` f32.
    compression: wgpu::Buffer,
}

/// The mesh and its binding on the device, ready to deform frame batches of up to `capacity`
/// frames; outputs stay on the device until read back.
pub struct DeformEngine {
    pipelines: Pipelines,
    vertex_count: usize,
    marker_count: usize,
    pair_count: usize,
    k: usize,
    pivot: [f32; 3],
    /// Frames per batch this device and mesh allow.
    capacity: usize,
    max_groups: u32,
    parts: Vec<EnginePart>,
    shared: Shared,
    /// The compression pass's bind groups (none without wrinkle pairs).
    compression_groups: Option<[wgpu::BindGroup; 2]>,
    /// Frames held in the output buffers after the last run.
    frames: usize,
}

/// What a part uploads once: its slice of the mesh and the binding, and the gather lists its
/// normals sum over.
struct Statics {
    /// Rest positions, `vec3<f32>` per vertex.
    base: wgpu::Buffer,
    /// The binding's marker indices, K per vertex.
    influence_markers: wgpu::Buffer,
    /// The binding's weights, K per vertex.
    influence_weights: wgpu::Buffer,
    /// The head rig's weight per vertex.
    head_weights: wgpu::Buffer,
    /// The part's triangles, local indices.
    triangles: wgpu::Buffer,
    /// UVs per vertex (zero without them), for the tangents.
    uvs: wgpu::Buffer,
    /// CSR offsets of each vertex's triangles.
    gather_offsets: wgpu::Buffer,
    /// Each vertex's triangles.
    gather: wgpu::Buffer,
}

/// The mesh side of the engine: what is uploaded once.
pub struct MeshSetup<'a> {
    /// The rest mesh: positions, triangles, UVs (zero without them).
    pub mesh: &'a Mesh,
    /// The mesh's vertex → triangle CSR, which normals gather over.
    pub topology: &'a Topology,
    /// The binding's influences, one row per vertex.
    pub influences: &'a Influences,
    /// The head pivot and per-vertex head weights.
    pub rig: &'a HeadRig,
    /// Markers per frame in every batch run (the binding's marker count).
    pub marker_count: usize,
    /// Marker rest positions and wrinkle pairs (a, b) for the compression pass: eq. 8.33 on the
    /// markers the engine is given (rest + amplify · delta), for an embedder streaming markers
    /// without a take. The pipeline's wrinkle weights come from `wrinkle::compression`, on the take.
    pub marker_rest: &'a [[f32; 3]],
    /// Wrinkle pairs as marker indices into `marker_rest`; empty: no compression pass.
    pub pairs: &'a [[u32; 2]],
}

/// Rows `rows` of `src`, `width` items each.
fn rows_of<T: Copy>(src: &[T], rows: &[u32], width: usize) -> Vec<T> {
    rows.iter()
        .flat_map(|&r| &src[r as usize * width..(r as usize + 1) * width])
        .copied()
        .collect()
}

impl DeformEngine {
    /// An engine within the device's binding limits.
    pub fn new(ctx: &GpuContext, setup: &MeshSetup) -> Result<DeformEngine> {
        let limit = ctx
            .report
            .max_storage_buffer_binding_size
            .min(ctx.report.max_buffer_size);
        DeformEngine::with_binding_limit(ctx, setup, limit)
    }

    /// An engine whose bindings stay under `limit` bytes (at most the device's): a lower limit
    /// gives smaller batches and more parts, the same results.
    pub fn with_binding_limit(
        ctx: &GpuContext,
        setup: &MeshSetup,
        limit: u64,
    ) -> Result<DeformEngine> {
        let mesh = setup.mesh;
        let v = mesh.vertex_count();
        setup.influences.validate(setup.marker_count.max(1))?;
        if setup.influences.vertex_count() != v || setup.rig.weights.len() != v {
            return Err(Error::invalid(
                "engine",
                format!(
                    "{v} vertices but {} influence rows and {} head weights",
                    setup.influences.vertex_count(),
                    setup.rig.weights.len()
                ),
            ));
        }
        if v == 0 || setup.marker_count == 0 {
            return Err(Error::invalid("engine", "an empty mesh or no markers"));
        }
        let markers = setup.marker_rest.len().min(setup.marker_count);
        if let Some(p) = setup
            .pairs
            .iter()
            .position(|ab| ab.iter().any(|&m| m as usize >= markers))
        {
            return Err(Error::invalid_field(
                "engine",
                format!("pairs[{p}]"),
                format!("wrinkle pair {p} names a marker beyond the {markers} with rest positions"),
            ));
        }
        let device_limit = ctx
            .report
            .max_storage_buffer_binding_size
            .min(ctx.report.max_buffer_size);
        let limit = limit.min(device_limit);
        let k = setup.influences.k;
        let layouts = partition(mesh, setup.topology, |p| {
            p.bytes_per_frame() <= limit && p.static_bytes(k) <= limit
        })
        .map_err(|e| match e {
            Error::Gpu { fault, message } => Error::gpu(
                fault,
                format!("'{}' ({limit} B per binding): {message}", ctx.report.name),
            ),
            other => other,
        })?;
        let capacity = layouts
            .iter()
            .map(|p| (limit / p.bytes_per_frame().max(1)) as usize)
            .min()
            .unwrap_or(1)
            .clamp(1, MAX_BATCH);
        let pipelines = ctx.checked("deform pipelines", || make_pipelines(&ctx.device))?;
        let mut parts = layouts
            .into_iter()
            .map(|layout| upload_part(ctx, setup, layout, capacity))
            .collect::<Result<Vec<_>>>()?;
        let shared = shared_buffers(ctx, setup, capacity, parts.len())?;
        // Every buffer a pass reads or writes lives as long as the engine: bind once.
        let compression_groups = ctx.checked("deform bind groups", || {
            for (i, part) in parts.iter_mut().enumerate() {
                part.groups = Some(part_groups(&ctx.device, &pipelines, &shared, part, i));
            }
            (!setup.pairs.is_empty()).then(|| compression_groups(&ctx.device, &pipelines, &shared))
        })?;
        Ok(DeformEngine {
            compression_groups,
            pipelines,
            vertex_count: v,
            marker_count: setup.marker_count,
            pair_count: setup.pairs.len(),
            k,
            pivot: setup.rig.pivot,
            capacity,
            max_groups: ctx.report.max_compute_workgroups_per_dimension.max(1),
            parts,
            shared,
            frames: 0,
        })
    }

    /// Vertices of the whole mesh (all parts' owned vertices).
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// Frames per batch this device and mesh allow: a longer batch runs in slices of this.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Frames held in the output buffers after the last run.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The parts the mesh runs as (one unless it passes the binding limit), with their buffers.
    pub fn parts(&self) -> &[EnginePart] {
        &self.parts
    }

    /// `[frame][pair]` compression rates (eq. 8.33) of the last run, STORAGE | COPY_SRC.
    pub fn compression(&self) -> &wgpu::Buffer {
        &self.shared.compression
    }

    /// (workgroups in x, rows) covering `n` invocations.
    fn layout(&self, n: usize) -> (u32, u32) {
        let groups = (n as u32).div_ceil(WORKGROUP).max(1);
        let x = groups.min(self.max_groups);
        (x, groups.div_ceil(x))
    }

    /// Deforms `batch` (at most `capacity` frames) into the output buffers, one submission.
    pub fn run(&mut self, ctx: &GpuContext, batch: &FrameBatch, opts: RunOptions) -> Result<()> {
        batch.validate()?;
        let f = batch.frames();
        if f == 0 || f > self.capacity || batch.markers != self.marker_count {
            return Err(Error::invalid(
                "engine",
                format!(
                    "a batch of {f} frames of {} markers; this engine takes 1 to {} frames of {}",
                    batch.markers, self.capacity, self.marker_count
                ),
            ));
        }
        self.submit(ctx, &batch.deltas, &batch.head, opts)
    }

    /// Deforms one frame (a viewer's or a live source's, e.g. from `FrameMapper::map`):
    /// `deltas` are the binding's marker displacements in mesh units, `head` the frame's head
    /// pose. Nothing is allocated or bound per call: the uniforms, deltas and pose are written
    /// into the engine's buffers and the passes recorded with the bind groups built once.
    ///
    /// The frame lands at offset 0 of each part's output buffers (`parts()[i].buffers`):
    /// `positions` and `normals` as tightly packed `vec3<f32>` (stride 12 bytes), `tangents`
    /// as `vec4<f32>` (16), all VERTEX | STORAGE, so an application's render pass binds them
    /// as vertex buffers on the same device and draws `layout.drawn` (local indices) after
    /// this call's submission, with no readback (`render::gpu::StimulusRenderer` does so).
    pub fn run_frame(
        &mut self,
        ctx: &GpuContext,
        deltas: &[[f32; 3]],
        head: HeadPose,
        opts: RunOptions,
    ) -> Result<()> {
        if deltas.len() != self.marker_count {
            return Err(Error::invalid(
                "engine",
                format!(
                    "a frame of {} marker displacements; this engine takes {}",
                    deltas.len(),
                    self.marker_count
                ),
            ));
        }
        self.submit(ctx, deltas, std::slice::from_ref(&head), opts)
    }

    /// Writes the uniforms and the frames' input, records the passes and submits them.
    fn submit(
        &mut self,
        ctx: &GpuContext,
        deltas: &[[f32; 3]],
        head: &[HeadPose],
        opts: RunOptions,
    ) -> Result<()> {
        opts.validate()?;
        let f = head.len();
        for (i, part) in self.parts.iter().enumerate() {
            let l = &part.layout;
            let params = |row: u32| Params {
                vertex_count: l.vertex_count() as u32,
                triangle_count: l.triangles.len() as u32,
                influences: self.k as u32,
                marker_count: self.marker_count as u32,
                frames: f as u32,
                row,
                amplify: opts.amplify,
                head_motion: u32::from(opts.head_motion),
                pivot: self.pivot,
                pair_count: self.pair_count as u32,
                compression_scale: super::COMPRESSION_SCALE,
                owned_count: l.owned_count() as u32,
                _pad: [0; 2],
            };
            let vrow = self.layout(l.vertex_count()).0 * WORKGROUP;
            let trow = self.layout(l.triangles.len()).0 * WORKGROUP;
            let at = i as u64 * PARAMS_STRIDE;
            let q = &ctx.queue;
            q.write_buffer(&self.shared.params, at, bytemuck::bytes_of(&params(vrow)));
            q.write_buffer(
                &self.shared.params,
                at + 256,
                bytemuck::bytes_of(&params(trow)),
            );
        }
        ctx.queue
            .write_buffer(&self.shared.deltas, 0, bytemuck::cast_slice(deltas));
        ctx.queue.write_buffer(
            &self.shared.head,
            0,
            bytemuck::cast_slice::<HeadPose, u8>(head),
        );
        let encoder = ctx.checked("deform dispatch", || self.encode(&ctx.device, f, opts))?;
        ctx.queue.submit([encoder.finish()]);
        self.frames = f;
        Ok(())
    }

    /// The passes of one run: per part positions, then face and vertex normals; compression once.
    fn encode(&self, device: &wgpu::Device, f: usize, opts: RunOptions) -> wgpu::CommandEncoder {
        let p = &self.pipelines;
        let f = f as u32;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("deform"),
        });
        let mut pass = encoder.begin_compute_pass(&Default::default());
        for part in &self.parts {
            let Some(g) = &part.groups else { continue };
            let (vx, vy) = self.layout(part.layout.vertex_count());
            let (tx, ty) = self.layout(part.layout.triangles.len());
            pass.set_pipeline(&p.positions);
            pass.set_bind_group(0, &g.positions, &[]);
            pass.dispatch_workgroups(vx, vy, f);
            if !opts.normals {
                continue;
            }
            pass.set_pipeline(&p.face_normals);
            pass.set_bind_group(0, &g.faces[0], &[]);
            pass.set_bind_group(1, &g.faces[1], &[]);
            pass.dispatch_workgroups(tx, ty, f);
            pass.set_pipeline(&p.vertex_normals);
            pass.set_bind_group(0, &g.vertices[0], &[]);
            pass.set_bind_group(1, &g.vertices[1], &[]);
            pass.dispatch_workgroups(vx, vy, f);
        }
        if let Some([c0, c2]) = &self.compression_groups {
            pass.set_pipeline(&p.compression);
            pass.set_bind_group(0, c0, &[]);
            pass.set_bind_group(2, c2, &[]);
            pass.dispatch_workgroups((self.pair_count as u32).div_ceil(WORKGROUP), 1, f);
        }
        drop(pass);
        encoder
    }
}

fn make_pipelines(device: &wgpu::Device) -> Pipelines {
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
}

fn storage(device: &wgpu::Device, label: &str, bytes: &[u8]) -> wgpu::Buffer {
    // WGSL has no zero-sized bindings: an empty array still gets one element.
    let contents: &[u8] = if bytes.is_empty() { &[0; 16] } else { bytes };
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents,
        usage: wgpu::BufferUsages::STORAGE,
    })
}

fn output(
    device: &wgpu::Device,
    label: &str,
    size: u64,
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage,
        mapped_at_creation: false,
    })
}

/// Uploads one part's slice of the mesh and binding, and makes its output buffers.
fn upload_part(
    ctx: &GpuContext,
    setup: &MeshSetup,
    layout: MeshPart,
    frames: usize,
) -> Result<EnginePart> {
    let mesh = setup.mesh;
    let d = &ctx.device;
    let rows = &layout.vertices;
    let k = setup.influences.k;
    let uvs: Vec<[f32; 2]> = match &mesh.uvs {
        Some(uv) => rows_of(uv, rows, 1),
        None => vec![[0.0; 2]; rows.len()],
    };
    let statics = ctx.checked("deform uploads", || {
        let cast = |x: &[u32]| bytemuck::cast_slice::<u32, u8>(x).to_vec();
        Statics {
            base: storage(
                d,
                "base positions",
                bytemuck::cast_slice(&rows_of(&mesh.positions, rows, 1)),
            ),
            influence_markers: storage(
                d,
                "influence markers",
                &cast(&rows_of(&setup.influences.markers, rows, k)),
            ),
            influence_weights: storage(
                d,
                "influence weights",
                bytemuck::cast_slice(&rows_of(&setup.influences.weights, rows, k)),
            ),
            head_weights: storage(
                d,
                "head weights",
                bytemuck::cast_slice(&rows_of(&setup.rig.weights, rows, 1)),
            ),
            triangles: storage(d, "triangles", bytemuck::cast_slice(&layout.triangles)),
            uvs: storage(d, "uvs", bytemuck::cast_slice(&uvs)),
            gather_offsets: storage(d, "vertex triangle offsets", &cast(&layout.gather_offsets)),
            gather: storage(d, "vertex triangles", &cast(&layout.gather)),
        }
    })?;
    let (f, v, t) = (
        frames as u64,
        layout.vertex_count() as u64,
        layout.triangles.len() as u64,
    );
    use wgpu::BufferUsages as U;
    let out = U::STORAGE | U::VERTEX | U::COPY_SRC;
    let buffers = ctx.checked("deform part buffers", || PartBuffers {
        positions: output(d, "deformed positions", f * v * 12, out),
        normals: output(d, "deformed normals", f * v * 12, out),
        tangents: output(d, "deformed tangents", f * v * 16, out),
        face_normals: output(d, "face normals", f * t * 12, U::STORAGE),
        face_tangents: output(d, "face tangents", f * t * 12, U::STORAGE),
    })?;
    Ok(EnginePart {
        layout,
        statics,
        buffers,
        groups: None,
    })
}

fn shared_buffers(
    ctx: &GpuContext,
    setup: &MeshSetup,
    frames: usize,
    parts: usize,
) -> Result<Shared> {
    let pairs: Vec<[f32; 4]> = setup
        .pairs
        .iter()
        .map(|&[a, b]| {
            let (pa, pb) = (setup.marker_rest[a as usize], setup.marker_rest[b as usize]);
            let d0 = glam::Vec3::from(pa).distance(glam::Vec3::from(pb));
            [a as f32, b as f32, d0, 0.0]
        })
        .collect();
    let (f, d) = (frames as u64, &ctx.device);
    use wgpu::BufferUsages as U;
    ctx.checked("deform shared buffers", || Shared {
        params: output(
            d,
            "deform params",
            PARAMS_STRIDE * parts as u64,
            U::UNIFORM | U::COPY_DST,
        ),
        deltas: output(
            d,
            "marker deltas",
            f * setup.marker_count as u64 * 12,
            U::STORAGE | U::COPY_DST,
        ),
        head: output(d, "head poses", f * 32, U::STORAGE | U::COPY_DST),
        pairs: storage(d, "wrinkle pairs", bytemuck::cast_slice(&pairs)),
        rest: storage(d, "marker rest", bytemuck::cast_slice(setup.marker_rest)),
        compression: output(
            d,
            "compression rates",
            f * setup.pairs.len() as u64 * 4,
            U::STORAGE | U::COPY_SRC,
        ),
    })
}
