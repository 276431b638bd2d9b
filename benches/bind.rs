//! Binding benchmarks (issue: < 5 s for 1M vertices on 2 cores): topology plus binding of the
//! real LeePerrySmith head and of it subdivided to about a million vertices, per method.

use criterion::{criterion_group, criterion_main, Criterion};
use markerskin::bind::{bind, BindOptions, Method};
use markerskin::defaults::default_scene;
use markerskin::markerset::MarkerSet;
use markerskin::mesh::{topology::Topology, Mesh};
use markerskin::retarget::Retarget;
use std::hint::black_box;

fn prepared(target: usize) -> (Mesh, Retarget, MarkerSet) {
    let scene = default_scene("CheeksMoCap.trc", Some(target)).unwrap();
    (scene.mesh, scene.retarget, scene.set)
}

fn binding(c: &mut Criterion) {
    for target in [0usize, 1_000_000] {
        let (mesh, r, set) = prepared(target);
        let mut g = c.benchmark_group(format!("bind LeePerrySmith V={}", mesh.vertex_count()));
        g.sample_size(10);
        for method in Method::ALL {
            let opts = BindOptions {
                method,
                ..BindOptions::default()
            };
            g.bench_function(format!("topology + {}", method.name()), |b| {
                b.iter(|| {
                    let topo = Topology::new(black_box(&mesh));
                    bind(&mesh, &topo, &r, &set, &opts).unwrap()
                })
            });
        }
        g.finish();
    }
}

criterion_group!(benches, binding);
criterion_main!(benches);
