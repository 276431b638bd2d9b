//! The displacement kernel on a real adapter (lavapipe in CI) against the CPU reference, on the
//! embedded LeePerrySmith head with weights spread over 41 markers.

use markerskin::deform::{cpu, gpu::DisplacePass, Influences};
use markerskin::gpu::{gpu_required, GpuContext};

/// The GPU context, or None (test passes vacuously) only when the GPU is not required.
fn context() -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(ctx) => Some(ctx),
        Err(e) if gpu_required() => panic!("MARKERSKIN_REQUIRE_GPU=1 but {e}"),
        Err(e) => {
            eprintln!("skipping GPU comparison: {e}");
            None
        }
    }
}

/// Deterministic pseudo-random numbers in [0, 1).
fn lcg(state: &mut u64) -> f32 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 40) as f32) / (1u64 << 24) as f32
}

#[test]
fn gpu_displacement_matches_cpu_on_lee_perry_smith() {
    let Some(ctx) = context() else { return };
    eprintln!("adapter: {} ({})", ctx.report.name, ctx.report.backend);
    let mesh = markerskin::mesh::load_mesh(
        std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/assets/LeePerrySmith.glb"
        )),
        None,
    )
    .unwrap();
    let (markers, k) = (41usize, 8usize);
    let mut s = 7u64;
    let mut infl = Influences {
        k,
        markers: Vec::new(),
        weights: Vec::new(),
    };
    for _ in 0..mesh.vertex_count() {
        let raw: Vec<f32> = (0..k).map(|_| lcg(&mut s)).collect();
        let sum: f32 = raw.iter().sum();
        for (slot, w) in raw.iter().enumerate() {
            infl.markers
                .push(((lcg(&mut s) * markers as f32) as u32).min(markers as u32 - 1));
            // Leave some slots empty, as real bindings do.
            infl.weights.push(if slot == k - 1 { 0.0 } else { w / sum });
        }
    }
    let deltas: Vec<[f32; 3]> = (0..markers)
        .map(|_| [lcg(&mut s) - 0.5, lcg(&mut s) - 0.5, lcg(&mut s) - 0.5])
        .collect();
    let pass = DisplacePass::new(&ctx).unwrap();
    let got = pass
        .run(&ctx, &mesh.positions, &infl, &deltas, 1.5)
        .unwrap();
    let mut want = vec![[0.0f32; 3]; mesh.vertex_count()];
    cpu::displace(&mesh.positions, &infl, &deltas, 1.5, &mut want);
    let scale = mesh
        .positions
        .iter()
        .flatten()
        .fold(0f32, |m, v| m.max(v.abs()));
    let worst = got
        .iter()
        .flatten()
        .zip(want.iter().flatten())
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    eprintln!(
        "worst relative difference GPU vs CPU: {:.3e}",
        worst / scale
    );
    assert!(
        worst / scale <= 1e-5,
        "worst relative difference {}",
        worst / scale
    );
    // The displacement must actually move vertices, or the comparison proves nothing.
    let moved = got
        .iter()
        .zip(&mesh.positions)
        .filter(|(a, b)| a != b)
        .count();
    assert!(moved > mesh.vertex_count() / 2);
}
