//! Copying the engine's outputs back: one staging buffer per part and output, each no larger
//! than the part's own buffers (so within the device's limits), reassembled on the CPU into
//! the mesh's global `[frame][vertex]` order.

use super::DeformEngine;
use crate::error::{Error, GpuFault, Result};
use crate::gpu::GpuContext;
use std::ops::Range;

/// Results copied out: `[frame][vertex]`.
#[derive(Clone, Debug, Default)]
pub struct Frames {
    /// Deformed positions in mesh units.
    pub positions: Vec<[f32; 3]>,
    /// Unit vertex normals; empty when normals were not read.
    pub normals: Vec<[f32; 3]>,
    /// Unit vertex tangents, w = +1 (right-handed); empty when normals were not read.
    pub tangents: Vec<[f32; 4]>,
    /// `[frame][pair]` compression rates (eq. 8.33); empty without wrinkle pairs.
    pub compression: Vec<f32>,
}

/// Outputs by index in a readback: positions, normals, tangents (per vertex), compression.
const STRIDES: [u64; 3] = [12, 12, 16];
const COMPRESSION: usize = 3;

struct Staged {
    output: usize,
    /// Global vertices the buffer holds per frame (empty for compression).
    owned: Range<usize>,
    buffer: wgpu::Buffer,
}

/// A readback in flight: `try_take` returns the data once every buffer has mapped (poll the
/// device, e.g. once per rendered frame, in between).
pub struct Readback {
    staged: Vec<Staged>,
    rx: std::sync::mpsc::Receiver<(usize, bool)>,
    pending: usize,
    vertex_count: usize,
    frames: usize,
    pair_count: usize,
}

impl DeformEngine {
    /// Starts copying the last run's positions (and normals, tangents, compression rates) to
    /// mappable buffers; the returned readback completes as the device is polled.
    pub fn read_async(&self, ctx: &GpuContext, normals: bool) -> Readback {
        let f = self.frames as u64;
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        let mut staged = Vec::new();
        let staging = |size: u64| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("deform readback"),
                size: size.max(4),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let outputs = if normals { 3 } else { 1 };
        for part in &self.parts {
            let b = &part.buffers;
            let (local, owned) = (
                part.layout.vertex_count() as u64,
                part.layout.owned_count() as u64,
            );
            for (output, src) in [&b.positions, &b.normals, &b.tangents]
                .into_iter()
                .enumerate()
                .take(outputs)
            {
                let stride = STRIDES[output];
                let dst = staging(f * owned * stride);
                if owned == local {
                    encoder.copy_buffer_to_buffer(src, 0, &dst, 0, f * owned * stride);
                } else {
                    // The owned vertices lead each frame; the halo behind them is skipped.
                    for frame in 0..f {
                        let (from, to) = (frame * local * stride, frame * owned * stride);
                        encoder.copy_buffer_to_buffer(src, from, &dst, to, owned * stride);
                    }
                }
                staged.push(Staged {
                    output,
                    owned: part.layout.owned.clone(),
                    buffer: dst,
                });
            }
        }
        let compression_bytes = f * self.pair_count as u64 * 4;
        if compression_bytes > 0 {
            let dst = staging(compression_bytes);
            encoder.copy_buffer_to_buffer(&self.shared.compression, 0, &dst, 0, compression_bytes);
            staged.push(Staged {
                output: COMPRESSION,
                owned: 0..0,
                buffer: dst,
            });
        }
        ctx.queue.submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        for (i, s) in staged.iter().enumerate() {
            let tx = tx.clone();
            s.buffer.map_async(wgpu::MapMode::Read, .., move |r| {
                let _ = tx.send((i, r.is_ok()));
            });
        }
        Readback {
            pending: staged.len(),
            staged,
            rx,
            vertex_count: self.vertex_count,
            frames: self.frames,
            pair_count: self.pair_count,
        }
    }

    /// The last run's results, waiting for the device.
    pub fn read(&self, ctx: &GpuContext, normals: bool) -> Result<Frames> {
        let mut r = self.read_async(ctx, normals);
        loop {
            if let Some(out) = r.try_take()? {
                return Ok(out);
            }
            ctx.alive()?;
            ctx.device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| Error::gpu(GpuFault::Readback, format!("waiting for the GPU: {e}")))?;
        }
    }
}

impl Readback {
    /// The results once every buffer has mapped, else None (poll the device and try again).
    pub fn try_take(&mut self) -> Result<Option<Frames>> {
        while let Ok((i, ok)) = self.rx.try_recv() {
            if !ok {
                return Err(Error::gpu(
                    GpuFault::Readback,
                    format!("mapping readback buffer {i} failed"),
                ));
            }
            self.pending -= 1;
        }
        if self.pending > 0 {
            return Ok(None);
        }
        let (v, f) = (self.vertex_count, self.frames);
        let mut global: [Vec<u8>; 3] = [Vec::new(), Vec::new(), Vec::new()];
        let mut compression = Vec::new();
        for s in &self.staged {
            let bytes = s.buffer.get_mapped_range(..).map_err(|e| {
                Error::gpu(
                    GpuFault::Readback,
                    format!("reading the mapped buffer: {e}"),
                )
            })?;
            if s.output == COMPRESSION {
                compression = bytes[..f * self.pair_count * 4].to_vec();
            } else {
                let stride = STRIDES[s.output] as usize;
                let out = &mut global[s.output];
                out.resize(f * v * stride, 0);
                let row = s.owned.len() * stride;
                for frame in 0..f {
                    let to = (frame * v + s.owned.start) * stride;
                    out[to..to + row].copy_from_slice(&bytes[frame * row..(frame + 1) * row]);
                }
            }
            drop(bytes);
            s.buffer.unmap();
        }
        let [positions, normals, tangents] = global;
        Ok(Some(Frames {
            positions: bytemuck::pod_collect_to_vec(&positions),
            normals: bytemuck::pod_collect_to_vec(&normals),
            tangents: bytemuck::pod_collect_to_vec(&tangents),
            compression: bytemuck::pod_collect_to_vec(&compression),
        }))
    }
}
