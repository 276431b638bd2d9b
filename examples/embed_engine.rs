//! Embedding the deformation engine in an application that owns its wgpu device: upload a
//! binding once, push marker frames, and use the output buffers (VERTEX | STORAGE) directly,
//! e.g. as the vertex buffer of a render pass; read back only when exporting.
//!
//! cargo run --release --example embed_engine

use markerskin::bind::{bind, BindOptions};
use markerskin::deform::engine::{DeformEngine, MeshSetup, RunOptions};
use markerskin::deform::frames::{frame_batch, head_rig};
use markerskin::gpu::GpuContext;
use markerskin::mesh::topology::Topology;

fn main() -> anyhow::Result<()> {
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

    // Per frame (or per batch of frames): push marker displacements, deform, draw.
    let batch = frame_batch(
        &take,
        &r,
        &binding.marker_names,
        None,
        600..600 + engine.capacity().min(8),
    )?;
    let opts = RunOptions {
        amplify: 1.0,
        head_motion: false,
        normals: true,
    };
    engine.run(&ctx, &batch, opts)?;
    // A mesh within the device's binding limits is one part; a larger one runs as several,
    // each drawn from its own buffers with its own index list (`layout.drawn`).
    for (i, part) in engine.parts().iter().enumerate() {
        let positions: &wgpu::Buffer = &part.buffers.positions;
        println!(
            "part {i}: {} frames deformed on {}: positions buffer {} bytes (usage {:?}), frame f starts at byte f × {}; draw {} triangles",
            batch.frames(),
            ctx.report.name,
            positions.size(),
            positions.usage(),
            part.layout.vertex_count() * 12,
            part.layout.drawn.len() / 3
        );
    }
    // An export reads back asynchronously while the application keeps polling.
    let mut pending = engine.read_async(&ctx, true);
    let frames = loop {
        ctx.device.poll(wgpu::PollType::Poll)?;
        if let Some(f) = pending.try_take()? {
            break f;
        }
    };
    let moved = frames.positions[..mesh.vertex_count()]
        .iter()
        .zip(&mesh.positions)
        .map(|(p, b)| glam::Vec3::from(*p).distance(glam::Vec3::from(*b)))
        .fold(0.0, f32::max);
    println!("first frame read back: largest vertex motion {moved:.4} mesh units");
    Ok(())
}
