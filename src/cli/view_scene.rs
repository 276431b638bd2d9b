//! The viewer's scene on the device (engine, renderer, wrinkle blend, the take's frames) and
//! its camera.

use crate::bind::Method;
use crate::deform::engine::DeformEngine;
use crate::deform::frames::{FrameBatch, FrameMapper};
use crate::experiment::chain::Prepared;
use crate::gpu::GpuContext;
use crate::markerset::MarkerSet;
use crate::render::camera::Framing;
use crate::render::gpu::StimulusRenderer;
use crate::wrinkle::compression::{CompressionMeter, CompressionOptions};
use crate::wrinkle::gpu::WrinkleBlender;
use crate::wrinkle::layout::default_region_maps;
use crate::wrinkle::normal_map::{LineOptions, NormalMap};
use anyhow::Result;
use glam::{DVec3, Quat};

/// The mesh on the device: engine, renderer, wrinkle blend, the take's frames.
pub(super) struct Scene {
    pub p: Prepared,
    pub method: Method,
    pub batch: FrameBatch,
    pub engine: DeformEngine,
    pub renderer: StimulusRenderer,
    /// Eq. 8.33 measured on each frame shown (the take's or the live one) at the amplification
    /// shown, and the blend it drives.
    pub wrinkles: Option<(CompressionMeter, WrinkleBlender)>,
    /// `--rig`: the rig's solve and drive (the engine runs its virtual markers).
    pub rig: Option<super::view_rig::RigPlay>,
    /// Without `--rig`: the binding's markers resolved against the retarget, for live frames.
    pub mapper: Option<FrameMapper<'static>>,
}

impl Scene {
    pub fn new(
        ctx: &GpuContext,
        mut p: Prepared,
        set: &MarkerSet,
        size: (u32, u32),
        format: wgpu::TextureFormat,
        rig: bool,
    ) -> Result<Scene> {
        let keys: Vec<usize> = (0..p.take.frames()).collect();
        let mut batch = p.frame_batch(&keys)?;
        let mapper = match rig {
            true => None,
            false => Some(FrameMapper::owned(
                p.retarget.clone(),
                &p.binding.marker_names,
            )?),
        };
        let rig = match rig {
            true => {
                let play = super::view_rig::RigPlay::new(&p)?;
                batch = play.batch(&p, &batch)?;
                p.binding = play.binding(&p);
                Some(play)
            }
            false => None,
        };
        let engine = DeformEngine::new(ctx, &p.mesh_setup())?;
        let renderer =
            StimulusRenderer::with_format(ctx, &engine, &p.mesh, size.0, size.1, format)?;
        let wrinkles = match p.mesh.uvs {
            Some(_) => {
                let regions =
                    default_region_maps(&p.mesh, &p.retarget, set, 512, &LineOptions::default())?;
                let opts = CompressionOptions {
                    reference_frame: p.retarget.rest_frame(),
                    ..CompressionOptions::default()
                };
                let reference = take_frame(&p, opts.reference_frame);
                let meter = CompressionMeter::new(&p.take.labels, &reference, set, &opts)?;
                let blender = WrinkleBlender::new(ctx, &NormalMap::flat(512, 512), &regions.maps)?;
                Some((meter, blender))
            }
            None => None,
        };
        Ok(Scene {
            method: p.binding.options.method,
            p,
            batch,
            engine,
            renderer,
            wrinkles,
            rig,
            mapper,
        })
    }
}

/// Frame `f` of the prepared take's markers, in its labels' order.
pub(super) fn take_frame(p: &Prepared, f: usize) -> Vec<DVec3> {
    (0..p.take.markers())
        .map(|m| DVec3::from(p.take.position(f, m)))
        .collect()
}

/// The stimulus framing of the face at this picture size.
pub(super) fn framing(p: &Prepared, width: u32, height: u32) -> Framing {
    let rest: Vec<DVec3> = p
        .retarget
        .markers
        .iter()
        .map(|m| DVec3::from(m.position))
        .collect();
    Framing::face(
        &p.retarget.mesh_frame,
        &rest,
        width as f32 / height.max(1) as f32,
        1.25,
    )
}

/// `framing` with its eye turned about the target: `yaw` about the up axis, `pitch` about
/// the camera's right, radians.
pub(super) fn orbited(framing: &Framing, (yaw, pitch): (f32, f32)) -> Framing {
    let arm = framing.eye - framing.target;
    let right = arm.cross(framing.up).normalize_or_zero();
    let turn = Quat::from_axis_angle(framing.up, yaw) * Quat::from_axis_angle(right, pitch);
    let mut f = *framing;
    f.eye = framing.target + turn * arm;
    f.up = turn * framing.up;
    f
}
