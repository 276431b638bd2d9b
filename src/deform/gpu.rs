//! The displacement pass on the GPU (shaders/displace.wgsl). Buffers are created per call here;
//! the batched, chunked engine with persistent buffers is built on this pass.

use super::Influences;
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use wgpu::util::DeviceExt;

const WORKGROUP: u32 = 64;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    vertex_count: u32,
    influences: u32,
    amplify: f32,
    _pad: u32,
}

pub struct DisplacePass {
    pipeline: wgpu::ComputePipeline,
}

impl DisplacePass {
    pub fn new(ctx: &GpuContext) -> Result<DisplacePass> {
        ctx.checked("displace pipeline", || {
            let module = ctx
                .device
                .create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some("displace.wgsl"),
                    source: wgpu::ShaderSource::Wgsl(crate::shaders::DISPLACE.into()),
                });
            let pipeline = ctx
                .device
                .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some("displace"),
                    layout: None,
                    module: &module,
                    entry_point: Some("displace"),
                    compilation_options: Default::default(),
                    cache: None,
                });
            DisplacePass { pipeline }
        })
    }

    /// Deforms one frame and reads the positions back.
    pub fn run(
        &self,
        ctx: &GpuContext,
        base: &[[f32; 3]],
        influences: &Influences,
        deltas: &[[f32; 3]],
        amplify: f32,
    ) -> Result<Vec<[f32; 3]>> {
        influences.validate(deltas.len())?;
        let v = base.len();
        if influences.vertex_count() != v {
            return Err(Error::Invalid(format!(
                "influences cover {} vertices, mesh has {v}",
                influences.vertex_count()
            )));
        }
        if v == 0 {
            return Ok(Vec::new());
        }
        let limit = ctx.report.max_storage_buffer_binding_size;
        let largest = (v * influences.k * 4).max(v * 12) as u64;
        let groups = (v as u32).div_ceil(WORKGROUP);
        if largest > limit || groups > ctx.report.max_compute_workgroups_per_dimension {
            return Err(Error::Gpu(format!(
                "{v} vertices exceed one dispatch on '{}' (binding limit {limit} B)",
                ctx.report.name
            )));
        }
        let device = &ctx.device;
        let storage = |label, bytes: &[u8]| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        // WGSL forbids zero-sized bindings; a take with no markers still needs one element.
        let deltas_bytes: Vec<f32> = if deltas.is_empty() {
            vec![0.0; 3]
        } else {
            bytemuck::cast_slice(deltas).to_vec()
        };
        let out_size = (v * 12) as u64;
        let (readback, encoder) = ctx.checked("displace dispatch", || {
            let params = Params {
                vertex_count: v as u32,
                influences: influences.k as u32,
                amplify,
                _pad: 0,
            };
            let params_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("params"),
                contents: bytemuck::bytes_of(&params),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let base_buf = storage("base", bytemuck::cast_slice(base));
            let markers_buf = storage(
                "influence markers",
                bytemuck::cast_slice(&influences.markers),
            );
            let weights_buf = storage(
                "influence weights",
                bytemuck::cast_slice(&influences.weights),
            );
            let deltas_buf = storage("marker deltas", bytemuck::cast_slice(&deltas_bytes));
            let out = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("positions"),
                size: out_size,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::VERTEX
                    | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let readback = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: out_size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let layout = self.pipeline.get_bind_group_layout(0);
            let entries: Vec<wgpu::BindGroupEntry> = [
                &params_buf,
                &base_buf,
                &markers_buf,
                &weights_buf,
                &deltas_buf,
                &out,
            ]
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
            let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("displace"),
                layout: &layout,
                entries: &entries,
            });
            let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("displace"),
            });
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("displace"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &bind, &[]);
                pass.dispatch_workgroups(groups, 1, 1);
            }
            encoder.copy_buffer_to_buffer(&out, 0, &readback, 0, out_size);
            (readback, encoder)
        })?;
        ctx.queue.submit([encoder.finish()]);
        read_back(ctx, &readback)
    }
}

/// Maps a MAP_READ buffer and copies its vec3<f32> triples out.
fn read_back(ctx: &GpuContext, buffer: &wgpu::Buffer) -> Result<Vec<[f32; 3]>> {
    let (tx, rx) = std::sync::mpsc::channel();
    buffer.map_async(wgpu::MapMode::Read, .., move |r| {
        let _ = tx.send(r);
    });
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| Error::Gpu(format!("waiting for the GPU: {e}")))?;
    rx.recv()
        .map_err(|_| Error::Gpu("readback callback never ran".into()))?
        .map_err(|e| Error::Gpu(format!("mapping the readback buffer: {e}")))?;
    let out = {
        let view = buffer
            .get_mapped_range(..)
            .map_err(|e| Error::Gpu(format!("reading the mapped buffer: {e}")))?;
        bytemuck::cast_slice::<u8, [f32; 3]>(&view).to_vec()
    };
    buffer.unmap();
    Ok(out)
}
