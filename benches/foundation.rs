//! Foundation benchmarks: reading real takes and meshes, topology, subdivision of the real head
//! to benchmark sizes, and the CPU reference displacement.

use criterion::{criterion_group, criterion_main, Criterion};
use markerskin::deform::{cpu, Influences};
use markerskin::mesh::{load_mesh, subdivide::subdivide_to, topology::Topology};
use markerskin::mocap::read_take;
use std::hint::black_box;
use std::path::Path;

fn asset(p: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn readers(c: &mut Criterion) {
    c.bench_function("read CheeksMoCap.trc (1499 frames x 41 markers)", |b| {
        b.iter(|| read_take(black_box(&asset("assets/takes/CheeksMoCap.trc"))).unwrap())
    });
    c.bench_function("read Vicon.c3d (580 frames x 51 markers)", |b| {
        b.iter(|| read_take(black_box(&asset("tests/data/c3d/Vicon.c3d"))).unwrap())
    });
    c.bench_function("load LeePerrySmith.glb", |b| {
        b.iter(|| load_mesh(black_box(&asset("assets/LeePerrySmith.glb")), None).unwrap())
    });
}

fn topology_and_subdivision(c: &mut Criterion) {
    let head = load_mesh(&asset("assets/LeePerrySmith.glb"), None).unwrap();
    c.bench_function("topology LeePerrySmith", |b| {
        b.iter(|| Topology::new(black_box(&head)))
    });
    let mut g = c.benchmark_group("subdivide LeePerrySmith");
    g.sample_size(10);
    for target in [100_000usize, 1_000_000] {
        g.bench_function(format!("to {target} vertices"), |b| {
            b.iter(|| subdivide_to(black_box(&head), target))
        });
    }
    g.finish();
}

fn displacement(c: &mut Criterion) {
    let head = load_mesh(&asset("assets/LeePerrySmith.glb"), None).unwrap();
    let mesh = subdivide_to(&head, 100_000);
    let (k, m) = (8usize, 41u32);
    let v = mesh.vertex_count();
    let infl = Influences {
        k,
        markers: (0..v * k).map(|i| (i as u32 * 7) % m).collect(),
        weights: vec![1.0 / k as f32; v * k],
    };
    let deltas: Vec<[f32; 3]> = (0..m).map(|i| [i as f32 * 1e-3, 0.0, -1e-3]).collect();
    let mut out = vec![[0.0f32; 3]; v];
    c.bench_function(&format!("cpu displace one frame V={v} K={k}"), |b| {
        b.iter(|| cpu::displace(black_box(&mesh.positions), &infl, &deltas, 1.0, &mut out))
    });
}

criterion_group!(benches, readers, topology_and_subdivision, displacement);
criterion_main!(benches);
