//! The blendshape solve (issue 22: ≤ 1 ms per frame for 52 shapes on one core): facecap's
//! size, 52 targets seen by 41 markers, each frame warm-started from the last as a take or a
//! live source runs it. The basis is seeded random with a shared component, so shapes overlap
//! as a real rig's do (a smile and a dimple move the same markers).

use criterion::{criterion_group, criterion_main, Criterion};
use markerskin::clean::corrupt::Rng;
use markerskin::rig::{BlendshapeSolver, RigBasis, SolveOptions};
use std::hint::black_box;

fn solve(c: &mut Criterion) {
    let (shapes, markers, frames) = (52, 41, 300);
    let mut rng = Rng::new(22);
    let common: Vec<glam::DVec3> = (0..markers)
        .map(|_| glam::DVec3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()))
        .collect();
    let deltas = (0..shapes * markers)
        .map(|i| {
            let own = glam::DVec3::new(rng.gaussian(), rng.gaussian(), rng.gaussian());
            1e-3 * (0.7 * common[i % markers] + own)
        })
        .collect();
    let basis = RigBasis {
        shapes: (0..shapes).map(|s| format!("shape{s}")).collect(),
        markers: (0..markers).map(|m| format!("marker{m}")).collect(),
        deltas,
    };
    // Smooth weight curves in [0, 1] and the marker displacements they make.
    let input: Vec<Vec<[f32; 3]>> = (0..frames)
        .map(|f| {
            let w: Vec<f64> = (0..shapes)
                .map(|s| ((f as f64 * 0.05 * (1.0 + s as f64 / 13.0)).sin().powi(2) - 0.2).max(0.0))
                .collect();
            (0..markers)
                .map(|m| {
                    let d: glam::DVec3 = (0..shapes).map(|s| w[s] * basis.delta(s, m)).sum();
                    d.as_vec3().to_array()
                })
                .collect()
        })
        .collect();
    let mut solver =
        BlendshapeSolver::new(&basis, &SolveOptions::default(), &vec![0.0; shapes]).unwrap();
    let mut g = c.benchmark_group("solve-blendshapes");
    g.bench_function("one frame, 52 shapes, 41 markers", |b| {
        let mut f = 0;
        b.iter(|| {
            let answer = solver.solve_frame(black_box(&input[f % frames])).unwrap();
            black_box(answer.residual);
            f += 1;
        })
    });
    g.finish();
}

criterion_group!(benches, solve);
criterion_main!(benches);
