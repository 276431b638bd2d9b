//! The deformation engine on a real adapter (lavapipe in CI) against the CPU reference:
//! positions, normals, tangents and compression rates, on the embedded LeePerrySmith head with
//! its real binding and a real take with head motion, and on the head subdivided to about a
//! million vertices. GPU must equal CPU within 1e-5 relative.

use glam::DQuat;
use markerskin::bind::{bind, BindOptions};
use markerskin::clean::rigid::estimate_head_motion;
use markerskin::clean::rigid_indices;
use markerskin::deform::engine::{DeformEngine, Frames, MeshSetup, RunOptions};
use markerskin::deform::frames::{frame_batch, head_rig, FrameBatch, HeadPose, HeadRig};
use markerskin::deform::{cpu, synthetic_influences, Influences};
use markerskin::gpu::GpuContext;
use markerskin::mesh::{load_mesh, subdivide::subdivide_to, topology::Topology, Mesh};
use std::path::Path;

/// The GPU context for test `what`, or None (said as skipped) only when the GPU is not required.
fn context(what: &str) -> Option<GpuContext> {
    crate::device(&format!("gpu_deform::{what}"))
}

/// |a − b| / max(|b|, floor) over paired vectors.
fn relative<const N: usize>(a: &[[f32; N]], b: &[[f32; N]], floor: f32) -> Vec<f32> {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let d = (0..N).map(|i| (x[i] - y[i]).powi(2)).sum::<f32>().sqrt();
            let n = (0..N).map(|i| y[i].powi(2)).sum::<f32>().sqrt();
            // A NaN on either side is the worst difference, not one `f32::max` skips.
            if d.is_nan() {
                f32::INFINITY
            } else {
                d / n.max(floor)
            }
        })
        .collect()
}

/// Per vertex, |t| / |t − n̂(n̂·t)| of its summed face normal n and UV tangent t (as
/// `deform::normals` sums them, here in f64): how much the tangent's orthogonalisation
/// magnifies a rounding of the sums.
fn tangent_conditioning(mesh: &Mesh, topo: &Topology, positions: &[[f32; 3]]) -> Vec<f32> {
    let p = |i: u32| glam::Vec3::from(positions[i as usize]).as_dvec3();
    let uv = |i: u32| {
        mesh.uvs.as_ref().map_or(glam::DVec2::ZERO, |u| {
            glam::Vec2::from(u[i as usize]).as_dvec2()
        })
    };
    let faces: Vec<[glam::DVec3; 2]> = mesh
        .triangles
        .iter()
        .map(|t| {
            let (e1, e2) = (p(t[1]) - p(t[0]), p(t[2]) - p(t[0]));
            let (d1, d2) = (uv(t[1]) - uv(t[0]), uv(t[2]) - uv(t[0]));
            let det = d1.x * d2.y - d2.x * d1.y;
            let tangent = if det.abs() > 1e-20 {
                (e1 * d2.y - e2 * d1.y) * det.signum()
            } else {
                glam::DVec3::ZERO
            };
            [e1.cross(e2), tangent]
        })
        .collect();
    (0..mesh.vertex_count() as u32)
        .map(|v| {
            let (mut n, mut t) = (glam::DVec3::ZERO, glam::DVec3::ZERO);
            for &tri in topo.triangles_of(v) {
                n += faces[tri as usize][0];
                t += faces[tri as usize][1];
            }
            let n = n.normalize_or_zero();
            let kept = (t - n * n.dot(t)).length();
            if t.length() == 0.0 {
                1.0 // No tangent (no UVs there): nothing to magnify, the output must be 0.
            } else if kept > 0.0 {
                (t.length() / kept) as f32
            } else {
                f32::INFINITY
            }
        })
        .collect()
}

fn worst_relative<const N: usize>(a: &[[f32; N]], b: &[[f32; N]], floor: f32) -> f32 {
    relative(a, b, floor).into_iter().fold(0.0, f32::max)
}

/// Runs the engine on `batch` and compares every output with the CPU path.
#[allow(clippy::too_many_arguments)]
fn compare(
    ctx: &GpuContext,
    mesh: &Mesh,
    topo: &Topology,
    infl: &Influences,
    rig: &HeadRig,
    batch: &FrameBatch,
    rest: &[[f32; 3]],
    pairs: &[[u32; 2]],
) -> [f32; 4] {
    let setup = MeshSetup {
        mesh,
        topology: topo,
        influences: infl,
        rig,
        marker_count: batch.markers,
        marker_rest: rest,
        pairs,
    };
    let mut engine = DeformEngine::new(ctx, &setup).unwrap();
    let opts = RunOptions {
        amplify: 1.5,
        head_motion: true,
        normals: true,
    };
    let v = mesh.vertex_count();
    let mut worst = [0.0f32; 4];
    let mut first = 0;
    while first < batch.frames() {
        let part = batch.slice(first..(first + engine.capacity()).min(batch.frames()));
        engine.run(ctx, &part, opts).unwrap();
        let gpu = engine.read(ctx, true).unwrap();
        let mut positions = vec![[0.0f32; 3]; v * part.frames()];
        cpu::positions(
            &mesh.positions,
            infl,
            rig,
            &part,
            RunOptions::positions(opts.amplify, true),
            &mut positions,
        );
        worst[0] = worst[0].max(worst_relative(&gpu.positions, &positions, 1e-3));
        for f in 0..part.frames() {
            // The normal passes against the CPU's on the same (GPU) positions: a triangle a
            // thousandth of the head wide turns a 5e-7 position difference into ~1e-3 of its
            // normal, which measures the input's conditioning, not the kernels.
            let frame = &gpu.positions[f * v..(f + 1) * v];
            let (mut n, mut t) = (vec![[0.0f32; 3]; v], vec![[0.0f32; 4]; v]);
            cpu::normals(mesh, topo, frame, &mut n, &mut t);
            worst[1] = worst[1].max(worst_relative(&gpu.normals[f * v..(f + 1) * v], &n, 1.0));
            // A tangent that nearly lies along its normal keeps little after Gram-Schmidt, and
            // any rounding of the sums is magnified by |t| / |t − n(n·t)| (wgpu's GL backend on
            // llvmpipe, where no Vulkan driver is installed, gave 3.5e-5 at 6 of a million
            // vertices and 2.0e-7 at the normals; lavapipe's Vulkan equals the CPU bit for
            // bit): each difference is measured against that conditioning.
            let cond = tangent_conditioning(mesh, topo, frame);
            let tangents = relative(&gpu.tangents[f * v..(f + 1) * v], &t, 1.0);
            let conditioned = tangents.iter().zip(&cond).map(|(d, c)| d / c.max(1.0));
            worst[2] = conditioned.fold(worst[2], f32::max);
            // End to end (each side's own positions), reported as percentiles.
            let own = &positions[f * v..(f + 1) * v];
            let (mut n2, mut t2) = (vec![[0.0f32; 3]; v], vec![[0.0f32; 4]; v]);
            cpu::normals(mesh, topo, own, &mut n2, &mut t2);
            let mut e = relative(&gpu.normals[f * v..(f + 1) * v], &n2, 1.0);
            e.sort_by(f32::total_cmp);
            let at = |q: f64| e[((e.len() - 1) as f64 * q) as usize];
            eprintln!(
                "  frame {}: end-to-end normals median {:.1e}, 99.9 % {:.1e}, worst {:.1e}",
                first + f,
                at(0.5),
                at(0.999),
                at(1.0)
            );
        }
        let rates = cpu::compression(
            rest,
            &part,
            pairs,
            opts.amplify,
            markerskin::deform::COMPRESSION_SCALE,
        );
        let wrap = |x: &[f32]| x.iter().map(|r| [*r]).collect::<Vec<_>>();
        worst[3] = worst[3].max(worst_relative(&wrap(&gpu.compression), &wrap(&rates), 1.0));
        first += part.frames();
    }
    worst
}

/// The embedded head with its real binding and 80 frames of CheeksMoCap with head motion.
struct LeeScene {
    mesh: Mesh,
    topo: Topology,
    influences: Influences,
    rig: HeadRig,
    batch: FrameBatch,
    rest: Vec<[f32; 3]>,
    pairs: Vec<[u32; 2]>,
}

impl LeeScene {
    /// The engine's view of the scene, wrinkle pairs included.
    fn setup(&self) -> MeshSetup<'_> {
        MeshSetup {
            mesh: &self.mesh,
            topology: &self.topo,
            influences: &self.influences,
            rig: &self.rig,
            marker_count: self.batch.markers,
            marker_rest: &self.rest,
            pairs: &self.pairs,
        }
    }

    /// The worst relative GPU/CPU difference of every output over the scene's frames.
    fn compare(&self, ctx: &GpuContext) -> [f32; 4] {
        compare(
            ctx,
            &self.mesh,
            &self.topo,
            &self.influences,
            &self.rig,
            &self.batch,
            &self.rest,
            &self.pairs,
        )
    }
}

fn lee_scene() -> LeeScene {
    lee_scene_with(false)
}

/// The embedded head with CheeksMoCap, with a lower-teeth part on the jaw hinge when `teeth`.
fn lee_scene_with(teeth: bool) -> LeeScene {
    let scene = markerskin::defaults::default_scene("CheeksMoCap.trc", None).unwrap();
    let (mut mesh, take, set, r) = (scene.mesh, scene.take, scene.set, scene.retarget);
    if teeth {
        let corr = markerskin::markerset::Correspondence::load(&markerskin::defaults::asset(
            "assets/correspondences/LeePerrySmith.toml",
        ))
        .unwrap();
        mesh = markerskin::fidelity::synthetic::with_lower_teeth(&mesh, &corr, &set).unwrap();
    }
    let topo = Topology::new(&mesh);
    let b = bind(&mesh, &topo, &r, &set, &BindOptions::default()).unwrap();
    let track = estimate_head_motion(&take, &rigid_indices(&take, &set).unwrap(), 0).unwrap();
    let batch = frame_batch(&take, &r, &b.marker_names, Some(&track), 300..380).unwrap();
    let rig = head_rig(&mesh, &r, &set);
    let rest: Vec<[f32; 3]> = b
        .marker_names
        .iter()
        .map(|n| r.rest_position(n).unwrap().as_vec3().to_array())
        .collect();
    let index = |n: &str| b.marker_names.iter().position(|m| m == n).unwrap() as u32;
    let pairs: Vec<[u32; 2]> = set
        .wrinkle_pairs
        .iter()
        .map(|p| [index(&p.markers[0]), index(&p.markers[1])])
        .collect();
    LeeScene {
        mesh,
        topo,
        influences: b.influences,
        rig,
        batch,
        rest,
        pairs,
    }
}

#[test]
fn gpu_equals_cpu_on_lee_perry_smith_with_a_real_take() {
    let Some(ctx) = context("gpu_equals_cpu_on_lee_perry_smith_with_a_real_take") else {
        return;
    };
    eprintln!("adapter: {} ({})", ctx.report.name, ctx.report.backend);
    let s = lee_scene();
    assert!(s.rig.weights.contains(&0.0), "the shoulders stay");
    let worst = s.compare(&ctx);
    eprintln!("LeePerrySmith, 80 frames: worst relative GPU/CPU difference {worst:?} (positions, normals, tangents, compression)");
    assert!(worst.iter().all(|w| *w < 1e-5), "{worst:?}");
}

#[test]
fn gpu_equals_cpu_with_teeth_on_the_jaw_hinge() {
    let Some(ctx) = context("gpu_equals_cpu_with_teeth_on_the_jaw_hinge") else {
        return;
    };
    let s = lee_scene_with(true);
    assert!(s.batch.markers > 41, "the jaw's virtual markers are bound");
    let worst = s.compare(&ctx);
    eprintln!("LeePerrySmith with lower teeth on the jaw hinge, 80 frames: worst relative GPU/CPU difference {worst:?}");
    assert!(worst.iter().all(|w| *w < 1e-5), "{worst:?}");
}

/// Every output of `frames` frames from the start of the batch, through `engine`.
fn deform_all(ctx: &GpuContext, engine: &mut DeformEngine, batch: &FrameBatch) -> Vec<Frames> {
    let opts = RunOptions {
        amplify: 1.5,
        head_motion: true,
        normals: true,
    };
    let mut out = Vec::new();
    let mut first = 0;
    while first < batch.frames() {
        let part = batch.slice(first..(first + engine.capacity()).min(batch.frames()));
        engine.run(ctx, &part, opts).unwrap();
        out.push(engine.read(ctx, true).unwrap());
        first += part.frames();
    }
    out
}

/// Concatenates batches' outputs in frame order.
fn joined(batches: Vec<Frames>) -> Frames {
    let mut all = Frames::default();
    for b in batches {
        all.positions.extend(b.positions);
        all.normals.extend(b.normals);
        all.tangents.extend(b.tangents);
        all.compression.extend(b.compression);
    }
    all
}

#[test]
fn a_mesh_past_the_binding_limit_runs_in_parts_with_identical_results() {
    let Some(ctx) = context("a_mesh_past_the_binding_limit_runs_in_parts_with_identical_results")
    else {
        return;
    };
    let s = lee_scene();
    let setup = s.setup();
    let batch = s.batch.slice(0..12);
    let mut whole = DeformEngine::new(&ctx, &setup).unwrap();
    assert_eq!(whole.parts().len(), 1);
    // A quarter of one frame's tangents: the head must split into at least four parts.
    let limit = (s.mesh.vertex_count() as u64 * 16 / 4) & !3;
    let mut split = DeformEngine::with_binding_limit(&ctx, &setup, limit).unwrap();
    let parts = split.parts();
    assert!(parts.len() >= 4, "{} parts", parts.len());
    for p in parts {
        assert!(p.layout.bytes_per_frame() <= limit);
        assert!(p.buffers.positions.size() <= limit * split.capacity() as u64);
    }
    let drawn: usize = parts.iter().map(|p| p.layout.drawn.len() / 3).sum();
    assert_eq!(
        drawn,
        s.mesh.triangle_count(),
        "each triangle drawn by one part"
    );
    eprintln!(
        "{} vertices as {} parts under {limit} B, {} frame(s) per batch",
        s.mesh.vertex_count(),
        parts.len(),
        split.capacity()
    );
    let a = joined(deform_all(&ctx, &mut whole, &batch));
    let b = joined(deform_all(&ctx, &mut split, &batch));
    assert_eq!(a.positions.len(), s.mesh.vertex_count() * 12);
    // The same arithmetic in the same order: bit for bit.
    assert!(a.positions == b.positions, "positions differ");
    assert!(a.normals == b.normals, "normals differ");
    assert!(a.tangents == b.tangents, "tangents differ");
    assert!(a.compression == b.compression, "compression differs");
}

#[test]
fn gpu_equals_cpu_on_a_million_vertices() {
    let Some(ctx) = context("gpu_equals_cpu_on_a_million_vertices") else {
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let head = load_mesh(&root.join("assets/LeePerrySmith.glb"), None).unwrap();
    let mesh = subdivide_to(&head, 1_000_000);
    let topo = Topology::new(&mesh);
    let (m, v) = (41usize, mesh.vertex_count());
    let infl = synthetic_influences(v, 8, m, 3);
    let rig = HeadRig {
        pivot: [0.0, 1.0, 0.5],
        weights: (0..v).map(|i| (i % 97) as f32 / 96.0).collect(),
    };
    let mut rng = markerskin::clean::corrupt::Rng::new(9);
    let frames = 3;
    let batch = FrameBatch {
        markers: m,
        deltas: (0..frames * m)
            .map(|_| [0; 3].map(|_| (rng.uniform() as f32 - 0.5) * 0.2))
            .collect(),
        head: (0..frames)
            .map(|f| {
                let q =
                    DQuat::from_euler(glam::EulerRot::XYZ, 0.05 * f as f64, -0.03, 0.02).as_quat();
                HeadPose {
                    rotation: q.to_array(),
                    translation: [0.01 * f as f32, -0.02, 0.03, 0.0],
                }
            })
            .collect(),
    };
    let rest: Vec<[f32; 3]> = (0..m).map(|i| [i as f32 * 0.05, 1.0, 2.0]).collect();
    let worst = compare(
        &ctx,
        &mesh,
        &topo,
        &infl,
        &rig,
        &batch,
        &rest,
        &[[0, 5], [7, 40]],
    );
    eprintln!("{v} vertices, {frames} frames: worst relative GPU/CPU difference {worst:?}");
    assert!(worst.iter().all(|w| *w < 1e-5), "{worst:?}");
}

#[test]
fn a_frame_run_alone_equals_the_same_frame_in_a_batch() {
    let Some(ctx) = context("a_frame_run_alone_equals_the_same_frame_in_a_batch") else {
        return;
    };
    let s = lee_scene();
    let setup = s.setup();
    let mut engine = DeformEngine::new(&ctx, &setup).unwrap();
    let opts = RunOptions {
        amplify: 1.5,
        head_motion: true,
        normals: true,
    };
    let n = 4.min(engine.capacity());
    engine.run(&ctx, &s.batch.slice(0..n), opts).unwrap();
    let batch = engine.read(&ctx, true).unwrap();
    let (v, m) = (s.mesh.vertex_count(), s.batch.markers);
    for f in 0..n {
        let deltas = &s.batch.deltas[f * m..(f + 1) * m];
        engine
            .run_frame(&ctx, deltas, s.batch.head[f], opts)
            .unwrap();
        assert_eq!(engine.frames(), 1);
        let one = engine.read(&ctx, true).unwrap();
        assert_eq!(
            one.positions,
            batch.positions[f * v..(f + 1) * v],
            "frame {f}"
        );
        assert_eq!(one.normals, batch.normals[f * v..(f + 1) * v], "frame {f}");
        assert_eq!(
            one.tangents,
            batch.tangents[f * v..(f + 1) * v],
            "frame {f}"
        );
        let c = s.pairs.len();
        assert_eq!(
            one.compression,
            batch.compression[f * c..(f + 1) * c],
            "frame {f}"
        );
    }
    let err = engine
        .run_frame(&ctx, &s.batch.deltas[..m - 1], HeadPose::IDENTITY, opts)
        .unwrap_err();
    assert!(err.to_string().contains("marker displacements"), "{err}");
}

#[test]
fn the_gpu_poses_a_blendshape_rig_through_its_virtual_markers() {
    // Issue 22's real-time path (`view --rig`): the rig's targets as three virtual markers each
    // (`rig::RigDrive`), posed by the engine, equal the rig's own base + Σ w·target.
    let Some(ctx) = context("the_gpu_poses_a_blendshape_rig_through_its_virtual_markers") else {
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let corr_path = root.join("assets/correspondences/LeePerrySmith.toml");
    let corr = markerskin::markerset::Correspondence::load(&corr_path).unwrap();
    let set = markerskin::markerset::MarkerSet::resolve("animface41").unwrap();
    let mesh = load_mesh(&root.join("assets/LeePerrySmith.glb"), None).unwrap();
    let rigged = markerskin::fidelity::synthetic::rig(&mesh, &corr, &set).unwrap();
    let drive = markerskin::rig::RigDrive::new(&rigged).unwrap();
    let topo = Topology::new(&rigged);
    let rig = HeadRig {
        pivot: [0.0; 3],
        weights: vec![1.0; rigged.vertex_count()],
    };
    let setup = MeshSetup {
        mesh: &rigged,
        topology: &topo,
        influences: &drive.influences,
        rig: &rig,
        marker_count: drive.markers(),
        marker_rest: &[],
        pairs: &[],
    };
    let mut engine = DeformEngine::new(&ctx, &setup).unwrap();
    let poses: [[f64; 6]; 3] = [
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.3, 0.8, 0.1, 0.5, 0.0, 1.0],
        [0.0, 0.2, 0.9, 0.0, 0.7, 0.4],
    ];
    let mut deltas = vec![[0.0f32; 3]; poses.len() * drive.markers()];
    for (w, out) in poses.iter().zip(deltas.chunks_exact_mut(drive.markers())) {
        drive.deltas(w, out);
    }
    let batch = FrameBatch {
        markers: drive.markers(),
        deltas,
        head: vec![HeadPose::IDENTITY; poses.len()],
    };
    let opts = RunOptions::positions(1.0, false);
    engine.run(&ctx, &batch, opts).unwrap();
    let got = engine.read(&ctx, false).unwrap().positions;
    let v = rigged.vertex_count();
    let size = {
        let (lo, hi) = rigged.bounds();
        (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f32>().sqrt()
    };
    for (f, w) in poses.iter().enumerate() {
        let want = rigged.posed(&w.map(|x| x as f32));
        let worst = got[f * v..(f + 1) * v]
            .iter()
            .zip(&want)
            .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0f32, f32::max))
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5 * size, "pose {f}: {worst} of a {size} head");
    }
}
