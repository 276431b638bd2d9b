//! Gap filling measured on the bundled real takes (41 markers, 60 Hz, no gaps): drop ~10 % of
//! the samples as gaps of 3–60 frames, fill, and compare with the original (thesis §7.3.1).

use crate::shared::embedded_take;
use markerskin::clean::corrupt::{corrupt, CorruptionSpec, Truth};
use markerskin::clean::gaps::{fill_gaps, FillOptions};
use markerskin::mocap::{Provenance, Take};

const TAKES: [&str; 3] = ["CheeksMoCap.trc", "EyebrowsMoCap.trc", "NoseMoCap.trc"];
const BUCKETS: [&str; 3] = ["<=250ms", "250-500ms", ">500ms"];

/// Dropouts only: no jitter, head motion, re-registration or shuffling, so raw indices are
/// clean indices.
fn gaps_only(seed: u64) -> CorruptionSpec {
    CorruptionSpec {
        seed,
        jitter_m: 0.0,
        head_rotation_deg: 0.0,
        head_translation_m: 0.0,
        reregister: false,
        shuffle: false,
        ..Default::default()
    }
}

fn bucket(len: usize) -> usize {
    match len {
        0..=15 => 0,
        16..=30 => 1,
        _ => 2,
    }
}

/// Squared error sums and counts per bucket of the dropped samples.
fn errors(truth: &Truth, filled: &Take) -> [(f64, usize); 3] {
    let mut acc = [(0.0, 0); 3];
    for &(m, a, b) in &truth.dropped {
        let k = bucket(b + 1 - a);
        for f in a..=b {
            let p = filled.position(f, m);
            let q = truth.clean.position(f, m);
            let e2: f64 = (0..3).map(|i| (p[i] - q[i]).powi(2)).sum();
            acc[k].0 += e2;
            acc[k].1 += 1;
        }
    }
    acc
}

fn rms(e: (f64, usize)) -> f64 {
    if e.1 == 0 {
        0.0
    } else {
        (e.0 / e.1 as f64).sqrt()
    }
}

#[test]
fn fill_error_on_real_takes() {
    let opts = FillOptions::default();
    let mut all = [(0.0, 0); 3];
    for name in TAKES {
        let clean = embedded_take(name);
        let mut per_take = [(0.0, 0); 3];
        let mut methods = std::collections::BTreeMap::<String, usize>::new();
        for seed in 0..4 {
            let (mut raw, truth) = corrupt(&clean, &gaps_only(seed));
            let before = raw.clone();
            let report = fill_gaps(&mut raw, &opts);
            assert!(
                report.unresolved.is_empty(),
                "{name}: {:?}",
                report.unresolved
            );
            assert_eq!(
                report.filled_samples(),
                truth.dropped.iter().map(|d| d.2 + 1 - d.1).sum::<usize>()
            );
            for f in &report.fills {
                *methods.entry(f.method.clone()).or_default() += f.last_frame + 1 - f.first_frame;
            }
            for (i, (p, q)) in before
                .provenances()
                .iter()
                .zip(raw.provenances())
                .enumerate()
            {
                if *p == Provenance::Missing {
                    assert!(matches!(
                        q,
                        Provenance::FilledRigid
                            | Provenance::FilledNeighbours
                            | Provenance::FilledLinear
                            | Provenance::FilledHold
                            | Provenance::FilledPattern
                    ));
                    assert!(raw.samples()[i].iter().all(|v| v.is_finite()));
                } else {
                    assert_eq!(p, q);
                    assert_eq!(
                        before.samples()[i],
                        raw.samples()[i],
                        "measured sample changed"
                    );
                }
            }
            let e = errors(&truth, &raw);
            for k in 0..3 {
                per_take[k].0 += e[k].0;
                per_take[k].1 += e[k].1;
            }
        }
        eprint!("{name:20}");
        for k in 0..3 {
            eprint!(
                "  {} {:.3} mm (n={})",
                BUCKETS[k],
                rms(per_take[k]) * 1e3,
                per_take[k].1
            );
            all[k].0 += per_take[k].0;
            all[k].1 += per_take[k].1;
        }
        eprintln!("  methods {methods:?}");
        assert!(rms(per_take[0]) < 1e-3, "{name}: short gaps over 1 mm");
    }
    eprint!("{:20}", "all");
    for k in 0..3 {
        eprint!(
            "  {} {:.3} mm (n={})",
            BUCKETS[k],
            rms(all[k]) * 1e3,
            all[k].1
        );
    }
    eprintln!();
    assert!(rms(all[0]) < 1e-3, "target: RMS < 1 mm for gaps <= 250 ms");
}

#[test]
fn long_gaps_stay_missing_and_are_reported() {
    let mut t = embedded_take("NoseMoCap.trc");
    for f in 100..=200 {
        t.set(f, 3, None, Provenance::Missing); // 101 frames = 1.68 s > 1 s
    }
    for f in 300..=310 {
        t.set(f, 3, None, Provenance::Missing);
    }
    let limited = FillOptions {
        max_gap_s: 1.0,
        ..FillOptions::default()
    };
    let r = fill_gaps(&mut t, &limited);
    assert_eq!(r.unresolved.len(), 1);
    let g = &r.unresolved[0];
    assert_eq!(
        (g.marker.as_str(), g.first_frame, g.last_frame),
        (t.labels[3].as_str(), 100, 200)
    );
    assert!((100..=200).all(|f| t.is_missing(f, 3) && t.position(f, 3)[0].is_nan()));
    assert_eq!(r.fills.len(), 1);
    assert!(!t.is_missing(305, 3));
}

#[test]
fn no_neighbours_means_linear() {
    let clean = embedded_take("NoseMoCap.trc");
    let (mut raw, truth) = corrupt(&clean, &gaps_only(7));
    let lonely = FillOptions {
        radius_m: 1e-6,
        ..Default::default()
    };
    let r = fill_gaps(&mut raw, &lonely);
    for f in &r.fills {
        let interior = f.first_frame > 0 && f.last_frame + 1 < raw.frames();
        assert_eq!(f.method, if interior { "linear" } else { "hold" });
        assert!(f.neighbours.is_empty());
    }
    let &(m, a, b) = truth
        .dropped
        .iter()
        .find(|d| d.1 > 0 && d.2 + 1 < raw.frames())
        .unwrap();
    let (p, q) = (raw.position(a - 1, m), raw.position(b + 1, m));
    let mid = (a + b) / 2;
    let w = (mid + 1 - a) as f64 / (b + 2 - a) as f64;
    let got = raw.position(mid, m);
    for i in 0..3 {
        assert!((got[i] - (p[i] + (q[i] - p[i]) * w)).abs() < 1e-12);
    }
    assert_eq!(raw.provenance(mid, m), Provenance::FilledLinear);
}

/// 3000 frames × 80 markers (two takes side by side, shifted apart so they do not mix).
#[test]
fn fill_is_fast() {
    let a = embedded_take("CheeksMoCap.trc");
    let b = embedded_take("EyebrowsMoCap.trc");
    let (frames, per) = (3000, 40);
    let mut labels = Vec::new();
    for i in 0..2 * per {
        labels.push(format!("m{i}"));
    }
    let mut pos = Vec::with_capacity(frames * 2 * per);
    for f in 0..frames {
        for (k, t) in [&a, &b].into_iter().enumerate() {
            let g = f % t.frames();
            for m in 0..per {
                let p = t.position(g, m);
                pos.push([p[0] + k as f64, p[1], p[2]]);
            }
        }
    }
    let big = Take::new(labels, 60.0, pos).unwrap();
    let (mut raw, _) = corrupt(&big, &gaps_only(3));
    let t0 = std::time::Instant::now();
    let r = fill_gaps(&mut raw, &FillOptions::default());
    let dt = t0.elapsed().as_secs_f64();
    eprintln!("fill 3000x80: {:.3} s, {} fills", dt, r.fills.len());
    // Debug builds run nalgebra's generic SVD unoptimised (~50x slower); the 1 s budget is for
    // release.
    let limit = if cfg!(debug_assertions) { 60.0 } else { 1.0 };
    assert!(dt < limit, "{dt} s");
}
