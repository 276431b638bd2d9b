//! Deformation throughput on the CPU path (the GPU is measured by `markerskin bench --gpu`):
//! the embedded head's real binding, subdivided to ~100k and ~1M vertices, M = 41, K = 8, a
//! batch of 64 real frames with head motion; positions, and normals of one frame.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use markerskin::bind::{bind, BindOptions};
use markerskin::clean::{rigid::estimate_head_motion, rigid_indices};
use markerskin::defaults::default_scene;
use markerskin::deform::cpu;
use markerskin::deform::frames::{frame_batch, head_rig};
use markerskin::mesh::topology::Topology;
use std::hint::black_box;

fn deform(c: &mut Criterion) {
    for target in [100_000usize, 1_000_000] {
        let scene = default_scene("CheeksMoCap.trc", Some(target)).unwrap();
        let (mesh, take, set, r) = (scene.mesh, scene.take, scene.set, scene.retarget);
        let track = estimate_head_motion(&take, &rigid_indices(&take, &set).unwrap(), 0).unwrap();
        let topo = Topology::new(&mesh);
        let b = bind(&mesh, &topo, &r, &set, &BindOptions::default()).unwrap();
        let rig = head_rig(&mesh, &r, &set);
        let batch = frame_batch(&take, &r, &b.marker_names, Some(&track), 200..264).unwrap();
        let v = mesh.vertex_count();
        let mut out = vec![[0.0f32; 3]; v * batch.frames()];
        let mut g = c.benchmark_group(format!("cpu deform V={v} M=41 K=8 F=64"));
        g.sample_size(10);
        g.throughput(Throughput::Elements((v * batch.frames()) as u64));
        for head_motion in [false, true] {
            g.bench_function(format!("positions, head motion {head_motion}"), |bench| {
                bench.iter(|| {
                    cpu::positions(
                        black_box(&mesh.positions),
                        &b.influences,
                        &rig,
                        &batch,
                        markerskin::deform::RunOptions::positions(1.0, head_motion),
                        &mut out,
                    )
                })
            });
        }
        g.throughput(Throughput::Elements(v as u64));
        let (mut n, mut t) = (vec![[0.0f32; 3]; v], vec![[0.0f32; 4]; v]);
        g.bench_function("normals and tangents, one frame", |bench| {
            bench.iter(|| cpu::normals(&mesh, &topo, black_box(&out[..v]), &mut n, &mut t))
        });
        g.finish();
    }
}

criterion_group!(benches, deform);
criterion_main!(benches);
