//! The wgpu stimulus renderer (shaders/render.wgsl): draws a frame of the deformation engine's
//! output buffers in place (no readback of the mesh), each mesh part with its own index list,
//! with 4× MSAA into an sRGB target, and reads the resolved picture back for PNG files.

use super::camera::Framing;
use crate::deform::engine::DeformEngine;
use crate::error::{Error, GpuFault, Result};
use crate::gpu::GpuContext;
use crate::mesh::Mesh;
use wgpu::util::DeviceExt;

/// The pictures' format: 8-bit sRGB, as PNG files and video take them.
pub const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const SAMPLES: u32 = 4;

struct PartDraw {
    uvs: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
}

/// The wgpu stimulus renderer for one deformation engine's mesh: pictures of a fixed size,
/// drawn straight from the engine's buffers with a wrinkle map.
pub struct StimulusRenderer {
    pipeline: wgpu::RenderPipeline,
    format: wgpu::TextureFormat,
    width: u32,
    height: u32,
    colour: wgpu::TextureView,
    depth: wgpu::TextureView,
    /// The resolved picture, RENDER_ATTACHMENT | COPY_SRC: a window copies it onto its surface.
    pub resolved: wgpu::Texture,
    uniform: wgpu::Buffer,
    sampler: wgpu::Sampler,
    flat: wgpu::Texture,
    parts: Vec<PartDraw>,
    resolved_view: wgpu::TextureView,
    /// Bind groups made so far, by the wrinkle map they sample (the flat one and the last
    /// other): a viewer drawing every frame with the same map makes none per frame.
    groups: std::sync::Mutex<Vec<(wgpu::Texture, wgpu::BindGroup)>>,
}

fn target(
    ctx: &GpuContext,
    label: &str,
    w: u32,
    h: u32,
    format: wgpu::TextureFormat,
    samples: u32,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: samples,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

impl StimulusRenderer {
    /// A renderer of `engine`'s mesh (`mesh` gives the UVs) into `width × height` pictures.
    pub fn new(
        ctx: &GpuContext,
        engine: &DeformEngine,
        mesh: &Mesh,
        width: u32,
        height: u32,
    ) -> Result<StimulusRenderer> {
        StimulusRenderer::with_format(ctx, engine, mesh, width, height, FORMAT)
    }

    /// The same into pictures of `format` (a window surface's, so that the resolved picture
    /// copies straight onto it): an 8-bit RGBA or BGRA format, sRGB or not.
    pub fn with_format(
        ctx: &GpuContext,
        engine: &DeformEngine,
        mesh: &Mesh,
        width: u32,
        height: u32,
        format: wgpu::TextureFormat,
    ) -> Result<StimulusRenderer> {
        use wgpu::TextureFormat as F;
        if !matches!(
            format,
            F::Rgba8UnormSrgb | F::Rgba8Unorm | F::Bgra8UnormSrgb | F::Bgra8Unorm
        ) {
            return Err(Error::invalid_field(
                "render",
                "format",
                format!("{format:?} pictures; 8-bit RGBA or BGRA only"),
            ));
        }
        if width == 0 || height == 0 || width > 8192 || height > 8192 {
            return Err(Error::invalid_field(
                "render",
                "size",
                format!("size {width}×{height} is outside 1…8192"),
            ));
        }
        let d = &ctx.device;
        ctx.checked("render setup", || {
            let module = d.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("render.wgsl"),
                source: wgpu::ShaderSource::Wgsl(crate::shaders::RENDER.into()),
            });
            let attribute = |location, format| wgpu::VertexAttribute {
                format,
                offset: 0,
                shader_location: location,
            };
            use wgpu::VertexFormat as F;
            let attrs = [
                [attribute(0, F::Float32x3)],
                [attribute(1, F::Float32x3)],
                [attribute(2, F::Float32x4)],
                [attribute(3, F::Float32x2)],
            ];
            let strides = [12u64, 12, 16, 8];
            let buffers: Vec<Option<wgpu::VertexBufferLayout>> = attrs
                .iter()
                .zip(strides)
                .map(|(a, stride)| {
                    Some(wgpu::VertexBufferLayout {
                        array_stride: stride,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: a,
                    })
                })
                .collect();
            let pipeline = d.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("stimulus"),
                layout: None,
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &buffers,
                },
                primitive: wgpu::PrimitiveState {
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: SAMPLES,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(format.into())],
                }),
                multiview_mask: None,
                cache: None,
            });
            use wgpu::TextureUsages as T;
            let colour = target(
                ctx,
                "stimulus msaa",
                width,
                height,
                format,
                SAMPLES,
                T::RENDER_ATTACHMENT,
            );
            let depth = target(
                ctx,
                "stimulus depth",
                width,
                height,
                DEPTH,
                SAMPLES,
                T::RENDER_ATTACHMENT,
            );
            let resolved = target(
                ctx,
                "stimulus",
                width,
                height,
                format,
                1,
                T::RENDER_ATTACHMENT | T::COPY_SRC,
            );
            let flat = ctx.device.create_texture_with_data(
                &ctx.queue,
                &wgpu::TextureDescriptor {
                    label: Some("flat normal map"),
                    size: wgpu::Extent3d {
                        width: 1,
                        height: 1,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: wgpu::TextureFormat::Rgba8Unorm,
                    usage: T::TEXTURE_BINDING,
                    view_formats: &[],
                },
                wgpu::util::TextureDataOrder::LayerMajor,
                &crate::wrinkle::normal_map::FLAT,
            );
            let uvs_all: Vec<[f32; 2]> = mesh
                .uvs
                .clone()
                .unwrap_or_else(|| vec![[0.0; 2]; mesh.vertex_count()]);
            let parts = engine
                .parts()
                .iter()
                .map(|p| {
                    let uvs: Vec<[f32; 2]> = p
                        .layout
                        .vertices
                        .iter()
                        .map(|&v| uvs_all[v as usize])
                        .collect();
                    PartDraw {
                        uvs: d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                            label: Some("part uvs"),
                            contents: bytemuck::cast_slice(&uvs),
                            usage: wgpu::BufferUsages::VERTEX,
                        }),
                        indices: d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                            label: Some("part indices"),
                            contents: bytemuck::cast_slice(&p.layout.drawn),
                            usage: wgpu::BufferUsages::INDEX,
                        }),
                        count: p.layout.drawn.len() as u32,
                    }
                })
                .collect();
            StimulusRenderer {
                pipeline,
                format,
                width,
                height,
                colour: colour.create_view(&Default::default()),
                depth: depth.create_view(&Default::default()),
                resolved_view: resolved.create_view(&Default::default()),
                resolved,
                uniform: d.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("scene"),
                    size: std::mem::size_of::<super::camera::SceneUniform>() as u64,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                }),
                sampler: d.create_sampler(&wgpu::SamplerDescriptor {
                    mag_filter: wgpu::FilterMode::Linear,
                    min_filter: wgpu::FilterMode::Linear,
                    ..Default::default()
                }),
                flat,
                parts,
                groups: std::sync::Mutex::new(Vec::new()),
            }
        })
    }

    /// The bind group sampling `map`: made once per map and kept (the flat map and the last
    /// other one).
    fn group_for(&self, ctx: &GpuContext, map: &wgpu::Texture) -> wgpu::BindGroup {
        // A poisoned lock only means another draw panicked; the cache itself stays valid.
        let mut groups = self.groups.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, g)) = groups.iter().find(|(t, _)| t == map) {
            return g.clone();
        }
        let view = map.create_view(&Default::default());
        let group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("stimulus map"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: self.uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&self.sampler),
                },
            ],
        });
        // Keep the flat map's group and, adding the flat one, the last wrinkle map's too.
        groups.retain(|(t, _)| *t == self.flat || *map == self.flat);
        groups.push((map.clone(), group.clone()));
        group
    }

    /// Draws frame `frame` of the engine's last run (normals included) with `wrinkles` (the
    /// frame's blended map) or a flat map; one submission.
    pub fn draw(
        &self,
        ctx: &GpuContext,
        engine: &DeformEngine,
        frame: usize,
        framing: &Framing,
        wrinkles: Option<&wgpu::Texture>,
    ) -> Result<()> {
        if frame >= engine.frames() || engine.parts().len() != self.parts.len() {
            return Err(Error::invalid(
                "render",
                format!(
                    "frame {frame} of a batch of {} (this renderer was made for {} parts)",
                    engine.frames(),
                    self.parts.len()
                ),
            ));
        }
        ctx.queue
            .write_buffer(&self.uniform, 0, bytemuck::bytes_of(&framing.uniform()));
        let encoder = ctx.checked("render", || {
            let group = self.group_for(ctx, wrinkles.unwrap_or(&self.flat));
            let resolved = &self.resolved_view;
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("stimulus"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &self.colour,
                        depth_slice: None,
                        resolve_target: Some(resolved),
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color {
                                r: 0.5,
                                g: 0.5,
                                b: 0.5,
                                a: 1.0,
                            }),
                            store: wgpu::StoreOp::Discard,
                        },
                    })],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &self.depth,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Clear(1.0),
                            store: wgpu::StoreOp::Discard,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &group, &[]);
                for (part, draw) in engine.parts().iter().zip(&self.parts) {
                    let v = part.layout.vertex_count() as u64;
                    let f = frame as u64;
                    let b = &part.buffers;
                    pass.set_vertex_buffer(0, b.positions.slice(f * v * 12..(f + 1) * v * 12));
                    pass.set_vertex_buffer(1, b.normals.slice(f * v * 12..(f + 1) * v * 12));
                    pass.set_vertex_buffer(2, b.tangents.slice(f * v * 16..(f + 1) * v * 16));
                    pass.set_vertex_buffer(3, draw.uvs.slice(..));
                    pass.set_index_buffer(draw.indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..draw.count, 0, 0..1);
                }
            }
            encoder
        })?;
        ctx.queue.submit([encoder.finish()]);
        Ok(())
    }

    /// The last drawn picture (sRGB bytes).
    pub fn read(&self, ctx: &GpuContext) -> Result<image::RgbaImage> {
        let row = self.width * 4;
        let padded =
            row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let bytes = crate::gpu::read_texture(ctx, &self.resolved, padded)?;
        let mut out = Vec::with_capacity((row * self.height) as usize);
        for r in bytes.chunks(padded as usize) {
            out.extend_from_slice(&r[..row as usize]);
        }
        if matches!(
            self.format,
            wgpu::TextureFormat::Bgra8UnormSrgb | wgpu::TextureFormat::Bgra8Unorm
        ) {
            out.chunks_exact_mut(4).for_each(|p| p.swap(0, 2));
        }
        image::RgbaImage::from_raw(self.width, self.height, out)
            .ok_or_else(|| Error::gpu(GpuFault::Readback, "render readback: wrong size"))
    }
}
