//! Embedding the deformation engine in an application that owns its wgpu device: upload a
//! binding once, map each marker frame as it comes (`FrameMapper`, no `Take` needed), deform
//! it with `run_frame` (no allocation, bind groups built once) and draw the output buffers in
//! place (VERTEX | STORAGE) into an offscreen 1280 × 720 target; the frame rate it reaches is
//! printed and the last frame saved. Read back only when exporting.
//!
//! cargo run --release --example embed_engine [-- OUT.png]

use glam::DVec3;
use markerskin::bind::{bind, BindOptions};
use markerskin::deform::engine::{DeformEngine, MeshSetup, RunOptions};
use markerskin::deform::frames::{head_rig, FrameMapper, HeadPose};
use markerskin::gpu::GpuContext;
use markerskin::mesh::topology::Topology;
use markerskin::render::camera::Framing;
use markerskin::render::gpu::StimulusRenderer;
use markerskin::retarget::TakeReader;
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "embed_engine.png".into());
    // The application's own device (here: any adapter, with its full limits).
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = pollster::block_on(instance.request_adapter(&Default::default()))?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        required_limits: adapter.limits(),
        ..Default::default()
    }))?;
    let ctx = GpuContext::from_device(&adapter, device, queue);

    // CPU preparation, once per mesh: retarget, bind, head rig.
    let scene = markerskin::defaults::default_scene("CheeksMoCap.trc", None)?;
    let (mesh, take, set, r) = (scene.mesh, scene.take, scene.set, scene.retarget);
    let topo = Topology::new(&mesh);
    let binding = bind(&mesh, &topo, &r, &set, &BindOptions::default())?;
    let rig = head_rig(&mesh, &r, &set);
    let mut engine = DeformEngine::new(
        &ctx,
        &MeshSetup {
            mesh: &mesh,
            topology: &topo,
            influences: &binding.influences,
            rig: &rig,
            marker_count: binding.marker_names.len(),
            marker_rest: &[],
            pairs: &[],
        },
    )?;
    let (w, h) = (1280, 720);
    let renderer = StimulusRenderer::new(&ctx, &engine, &mesh, w, h)?;
    let rest: Vec<DVec3> = r.markers.iter().map(|m| DVec3::from(m.position)).collect();
    let framing = Framing::face(&r.mesh_frame, &rest, w as f32 / h as f32, 1.25);

    // Per frame: markers as a live source would give them (the retarget's order, metres, NaN
    // where unseen), mapped to the binding's displacements, deformed, drawn.
    let mut mapper = FrameMapper::new(&r, &binding.marker_names)?;
    let mut reader = TakeReader::new(&r, &take);
    let mut deltas = vec![[0.0f32; 3]; mapper.markers()];
    let opts = RunOptions {
        amplify: 1.0,
        head_motion: false,
        normals: true,
    };
    let frames = 240.min(take.frames());
    let start = Instant::now();
    for f in 0..frames {
        mapper.map(reader.frame(&take, f)?, &mut deltas)?;
        engine.run_frame(&ctx, &deltas, HeadPose::IDENTITY, opts)?;
        // The application's own pass would bind `engine.parts()[i].buffers.positions` (and
        // normals, tangents) as vertex buffers here; the stimulus renderer does just that.
        renderer.draw(&ctx, &engine, 0, &framing, None)?;
        ctx.device.poll(wgpu::PollType::wait_indefinitely())?;
    }
    let seconds = start.elapsed().as_secs_f64();
    println!(
        "{frames} frames of {} vertices deformed (normals, tangents) and drawn at {w}×{h} on {}: \
         {:.1} frames per second",
        mesh.vertex_count(),
        ctx.report.name,
        frames as f64 / seconds
    );
    for (i, part) in engine.parts().iter().enumerate() {
        println!(
            "part {i}: positions buffer {} bytes (usage {:?}), draw {} triangles",
            part.buffers.positions.size(),
            part.buffers.positions.usage(),
            part.layout.drawn.len() / 3
        );
    }
    renderer.read(&ctx)?.save(&out)?;
    println!("last frame: {out}");
    Ok(())
}
