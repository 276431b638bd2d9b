//! Binding benchmarks (issue: < 5 s for 1M vertices on 2 cores): topology plus binding of the
//! real LeePerrySmith head and of it subdivided to about a million vertices, per method.

use criterion::{criterion_group, criterion_main, Criterion};
use markerskin::bind::{bind, BindOptions, Method};
use markerskin::markerset::{Correspondence, MarkerSet};
use markerskin::mesh::{load_mesh, subdivide::subdivide_to, topology::Topology, Mesh};
use markerskin::mocap::read_take;
use markerskin::retarget::{retarget, Retarget, RetargetOptions};
use std::hint::black_box;
use std::path::Path;

fn prepared(target: usize) -> (Mesh, Retarget, MarkerSet) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let head = load_mesh(&root.join("assets/LeePerrySmith.glb"), None).unwrap();
    // Subdivision keeps the original vertices first, so the correspondence stays valid.
    let mesh = subdivide_to(&head, target);
    let corr_path = root.join("assets/correspondences/LeePerrySmith.toml");
    let corr = Correspondence::load(&corr_path).unwrap();
    let take = read_take(&root.join("assets/takes/CheeksMoCap.trc")).unwrap();
    let set = MarkerSet::preset("animface41").unwrap();
    let r = retarget(
        &take,
        &mesh,
        &corr,
        &corr_path,
        &set,
        &RetargetOptions::default(),
    )
    .unwrap();
    (mesh, r, set)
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
