//! Cleaning speed and quality. Speed target (issue): a take of 3000 frames × 80 markers cleaned
//! in < 1 s (release, 2 cores). Quality: the ground-truth scores on the three AnimFace takes are
//! printed once before timing.

use criterion::{criterion_group, criterion_main, Criterion};
use markerskin::clean::corrupt::{corrupt, CorruptionSpec};
use markerskin::clean::evaluate::evaluate;
use markerskin::clean::label::Reference;
use markerskin::clean::{clean_take, CleanOptions};
use markerskin::markerset::{MarkerDef, MarkerSet};
use markerskin::mocap::Take;
use std::hint::black_box;

fn asset(name: &str) -> Take {
    markerskin::defaults::take(name).unwrap()
}

/// 3000 frames (the take played forth and back) × 80 markers (the 41 plus a copy of 39 of them
/// shifted 25 cm sideways, the copies not rigid), with the marker set that names them.
fn big_take() -> (Take, MarkerSet) {
    let base = asset("CheeksMoCap.trc");
    let mut set = MarkerSet::preset("animface41").unwrap();
    let extra: Vec<usize> = (0..39).collect();
    let mut labels = base.labels.clone();
    for &m in &extra {
        let name = format!("{}_2", base.labels[m]);
        set.markers.push(MarkerDef {
            name: name.clone(),
            region: set.get(&base.labels[m]).unwrap().region,
            rigid: false,
        });
        labels.push(name);
    }
    let period = 2 * (base.frames() - 1);
    let mut samples = Vec::with_capacity(3000 * labels.len());
    for f in 0..3000 {
        let g = f % period;
        let g = if g < base.frames() { g } else { period - g };
        samples.extend_from_slice(base.frame(g));
        samples.extend(extra.iter().map(|&m| {
            let p = base.position(g, m);
            [p[0] + 0.25, p[1], p[2]]
        }));
    }
    (Take::new(labels, base.rate_hz, samples).unwrap(), set)
}

fn quality_report() {
    let set = MarkerSet::preset("animface41").unwrap();
    let names = ["CheeksMoCap.trc", "EyebrowsMoCap.trc", "NoseMoCap.trc"];
    for (i, name) in names.iter().enumerate() {
        let clean = asset(name);
        let reference = Reference::from_take_frame(&asset(names[(i + 1) % 3]), 0).unwrap();
        let (raw, truth) = corrupt(
            &clean,
            &CorruptionSpec {
                seed: 11 + i as u64,
                ..CorruptionSpec::default()
            },
        );
        let result = clean_take(&raw, &set, Some(&reference), &CleanOptions::default()).unwrap();
        let e = evaluate(&raw, &truth, &result, &set).unwrap();
        let dropped: usize = truth.dropped.iter().map(|d| d.2 + 1 - d.1).sum();
        let dropped = 100.0 * dropped as f64 / (clean.frames() * clean.markers()) as f64;
        println!(
            "quality {name}: {dropped:.1} % dropped, {} raw markers, {}",
            raw.markers(),
            serde_json::to_string(&e).unwrap()
        );
    }
}

fn cleaning(c: &mut Criterion) {
    quality_report();
    let (take, set) = big_take();
    let reference = Reference::from_take_frame(&take, 0).unwrap();
    let (raw, _) = corrupt(&take, &CorruptionSpec::default());
    println!(
        "big take: {} frames x {} raw markers ({} clean)",
        raw.frames(),
        raw.markers(),
        take.markers()
    );
    let opts = CleanOptions::default();
    let mut g = c.benchmark_group("clean");
    g.sample_size(10);
    g.bench_function(
        "3000 frames x 80 markers, 10 % dropped, labelled against a reference",
        |b| b.iter(|| clean_take(black_box(&raw), &set, Some(&reference), &opts).unwrap()),
    );
    g.finish();
}

criterion_group!(benches, cleaning);
criterion_main!(benches);
