//! Foundation benchmarks: reading real takes and meshes, topology, subdivision of the real head
//! to benchmark sizes. The deformation itself is benched in benches/deform.rs.

use criterion::{criterion_group, criterion_main, Criterion};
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

criterion_group!(benches, readers, topology_and_subdivision);
criterion_main!(benches);
