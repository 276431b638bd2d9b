//! The wrinkle blend on the GPU (shaders/wrinkle.wgsl): the base and region maps are uploaded
//! once as textures; each frame writes its weights and blends into `output`, an RGBA8 texture
//! a renderer samples in place (TEXTURE_BINDING) or copies out (`read`).

use super::blend::check_maps;
use super::normal_map::NormalMap;
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use wgpu::util::DeviceExt;

/// The wrinkle blend on the GPU for one base map and its region maps, all of one size.
pub struct WrinkleBlender {
    pipeline: wgpu::ComputePipeline,
    group: wgpu::BindGroup,
    weights: wgpu::Buffer,
    regions: usize,
    width: u32,
    height: u32,
    /// The blended map of the last `blend`, rgba8unorm, TEXTURE_BINDING | STORAGE_BINDING | COPY_SRC.
    pub output: wgpu::Texture,
}

fn texture(
    ctx: &GpuContext,
    label: &str,
    maps: &[&NormalMap],
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    let (w, h) = (maps[0].width, maps[0].height);
    let texels: Vec<u8> = maps
        .iter()
        .flat_map(|m| {
            bytemuck::cast_slice::<[u8; 4], u8>(&m.texels)
                .iter()
                .copied()
        })
        .collect();
    ctx.device.create_texture_with_data(
        &ctx.queue,
        &wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: maps.len() as u32,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        &texels,
    )
}

impl WrinkleBlender {
    /// Uploads `base` and `regions` (one size, `base` not empty) and builds the blend pipeline.
    pub fn new(
        ctx: &GpuContext,
        base: &NormalMap,
        regions: &[NormalMap],
    ) -> Result<WrinkleBlender> {
        check_maps(base, regions, None)?;
        let (width, height) = (base.width, base.height);
        if width == 0 || height == 0 {
            return Err(Error::invalid_field(
                "wrinkle maps",
                "base",
                "an empty base map",
            ));
        }
        let d = &ctx.device;
        ctx.checked("wrinkle blend setup", || {
            let module = d.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("wrinkle.wgsl"),
                source: wgpu::ShaderSource::Wgsl(crate::shaders::WRINKLE.into()),
            });
            let pipeline = d.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("wrinkle blend"),
                layout: None,
                module: &module,
                entry_point: Some("blend"),
                compilation_options: Default::default(),
                cache: None,
            });
            use wgpu::TextureUsages as T;
            let base_tex = texture(ctx, "wrinkle base", &[base], T::TEXTURE_BINDING);
            // A texture array needs a layer: no regions get one flat layer, never read.
            let flat = NormalMap::flat(width, height);
            let layers: Vec<&NormalMap> = if regions.is_empty() {
                vec![&flat]
            } else {
                regions.iter().collect()
            };
            let region_tex = texture(ctx, "wrinkle regions", &layers, T::TEXTURE_BINDING);
            let output = texture(
                ctx,
                "wrinkle blended",
                &[base],
                T::TEXTURE_BINDING | T::STORAGE_BINDING | T::COPY_SRC,
            );
            let params = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("wrinkle params"),
                contents: bytemuck::cast_slice(&[width, height, regions.len() as u32, 0]),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let weights = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("wrinkle weights"),
                size: (regions.len().max(1) * 4) as u64,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let array_view = region_tex.create_view(&wgpu::TextureViewDescriptor {
                dimension: Some(wgpu::TextureViewDimension::D2Array),
                ..Default::default()
            });
            let view = |t: &wgpu::Texture| t.create_view(&Default::default());
            let group = d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("wrinkle blend"),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: params.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::TextureView(&view(&base_tex)),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::TextureView(&array_view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: weights.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 4,
                        resource: wgpu::BindingResource::TextureView(&view(&output)),
                    },
                ],
            });
            WrinkleBlender {
                pipeline,
                group,
                weights,
                regions: regions.len(),
                width,
                height,
                output,
            }
        })
    }

    /// Blends one frame's map into `output` (one submission).
    pub fn blend(&self, ctx: &GpuContext, weights: &[f32]) -> Result<()> {
        if weights.len() != self.regions {
            return Err(Error::invalid_field(
                "wrinkle maps",
                "weights",
                format!(
                    "{} wrinkle weights for {} region maps",
                    weights.len(),
                    self.regions
                ),
            ));
        }
        if let Some(i) = weights.iter().position(|w| !w.is_finite()) {
            return Err(Error::invalid_field(
                "wrinkle maps",
                format!("weights[{i}]"),
                format!("wrinkle weight {i} is {}", weights[i]),
            ));
        }
        if !weights.is_empty() {
            ctx.queue
                .write_buffer(&self.weights, 0, bytemuck::cast_slice(weights));
        }
        let encoder = ctx.checked("wrinkle blend", || {
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &self.group, &[]);
                pass.dispatch_workgroups(self.width.div_ceil(8), self.height.div_ceil(8), 1);
            }
            encoder
        })?;
        ctx.queue.submit([encoder.finish()]);
        Ok(())
    }

    /// The last blended map, copied back (rows padded to 256 bytes on the way).
    pub fn read(&self, ctx: &GpuContext) -> Result<NormalMap> {
        let row = self.width * 4;
        let padded =
            row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let bytes = crate::gpu::read_texture(ctx, &self.output, padded)?;
        let texels = bytes
            .chunks(padded as usize)
            .flat_map(|r| {
                bytemuck::cast_slice::<u8, [u8; 4]>(&r[..row as usize])
                    .iter()
                    .copied()
            })
            .collect();
        Ok(NormalMap {
            width: self.width,
            height: self.height,
            texels,
        })
    }
}
