//! Template registration (issue: ≤ 10 s onto LeePerrySmith subdivided to 100 k vertices on 2
//! cores): the embedded head fitted from six landmarks onto its `round` reshaping, subdivided.

use criterion::{criterion_group, criterion_main, Criterion};
use markerskin::defaults::default_scene;
use markerskin::markerset::Correspondence;
use markerskin::mesh::morph::{mesh_face_frame, morph, MorphParams};
use markerskin::mesh::topology::Topology;
use markerskin::register::{register, RegisterOptions, Template};
use std::hint::black_box;
use std::path::Path;

fn registration(c: &mut Criterion) {
    let plain = default_scene("CheeksMoCap.trc", None).unwrap();
    let fine = default_scene("CheeksMoCap.trc", Some(100_000)).unwrap();
    let frame = mesh_face_frame(&fine.mesh, &fine.correspondence, &fine.set).unwrap();
    let target = morph(&fine.mesh, &frame, &MorphParams::preset("round").unwrap());
    let plain_topo = Topology::new(&plain.mesh);
    let six = [
        "Leye_Outside",
        "Reye_Outside",
        "NoseHead",
        "Mouth_Lend",
        "Mouth_Rend",
        "Chin",
    ];
    let landmarks = Correspondence {
        vertices: six
            .iter()
            .map(|n| (n.to_string(), fine.correspondence.vertices[*n]))
            .collect(),
        ..fine.correspondence.clone()
    };
    let template = Template {
        mesh: &plain.mesh,
        topo: &plain_topo,
        correspondence: &plain.correspondence,
        correspondence_path: &plain.correspondence_path,
    };
    let mut g = c.benchmark_group(format!(
        "register LeePerrySmith onto V={}",
        target.vertex_count()
    ));
    g.sample_size(10);
    g.bench_function("topology + six landmarks", |b| {
        b.iter(|| {
            let topo = Topology::new(black_box(&target));
            register(
                &template,
                &target,
                &topo,
                &landmarks,
                Path::new("six.toml"),
                &plain.set,
                &RegisterOptions::default(),
            )
            .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, registration);
criterion_main!(benches);
