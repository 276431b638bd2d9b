//! Voronoi labelling (thesis §7.3.3) on the three AnimFace takes: each take gets a smooth
//! synthetic head motion (≤ 5°, ≤ 1 cm), 0.2 mm jitter, shuffled order and generic names, and is
//! labelled against frame 0 of each of the other two takes.

use glam::{DMat3, DVec3};
use markerskin::clean::corrupt::Rng;
use markerskin::clean::label::{apply_labels, label_take, LabelOptions, Labelling, Reference};
use markerskin::markerset::MarkerSet;
use markerskin::mocap::{read_take, Take};
use std::path::Path;
use std::sync::OnceLock;

const TAKES: [&str; 3] = ["NoseMoCap", "CheeksMoCap", "EyebrowsMoCap"];

fn original(k: usize) -> &'static Take {
    static CELLS: [OnceLock<Take>; 3] = [OnceLock::new(), OnceLock::new(), OnceLock::new()];
    CELLS[k].get_or_init(|| {
        let p = format!(
            "{}/assets/takes/{}.trc",
            env!("CARGO_MANIFEST_DIR"),
            TAKES[k]
        );
        read_take(Path::new(&p)).unwrap()
    })
}

fn set() -> MarkerSet {
    MarkerSet::preset("animface41").unwrap()
}

/// Head motion, jitter, shuffle and generic names; returns the take and the true name of each
/// of its markers.
fn disguise(take: &Take, seed: u64) -> (Take, Vec<String>) {
    let mut rng = Rng::from_state(seed);
    let n = take.markers();
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        order.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
    }
    let pivot = take.frame(0).iter().map(|p| DVec3::from(*p)).sum::<DVec3>() / n as f64;
    let deg = std::f64::consts::PI / 180.0;
    let mut positions = Vec::with_capacity(take.frames() * n);
    for f in 0..take.frames() {
        let s = f as f64 / take.rate_hz;
        let w = |hz: f64, phase: f64| (std::f64::consts::TAU * hz * s + phase).sin();
        let r = DMat3::from_rotation_y(4.0 * deg * w(0.23, 0.0))
            * DMat3::from_rotation_x(2.5 * deg * w(0.31, 1.0))
            * DMat3::from_rotation_z(1.5 * deg * w(0.17, 2.0));
        let t = DVec3::new(
            0.006 * w(0.11, 0.5),
            0.005 * w(0.19, 1.5),
            0.006 * w(0.07, 2.5),
        );
        for &i in &order {
            let p = DVec3::from(take.position(f, i));
            let j = DVec3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * 0.0002;
            positions.push((r * (p - pivot) + pivot + t + j).to_array());
        }
    }
    let labels = (0..n).map(|k| format!("Unlabeled {}", k + 1)).collect();
    let truth = order.iter().map(|&i| take.labels[i].clone()).collect();
    (Take::new(labels, take.rate_hz, positions).unwrap(), truth)
}

/// Share of present samples whose marker got its true name.
fn accuracy(take: &Take, labelling: &Labelling, truth: &[String]) -> f64 {
    let (mut good, mut all) = (0usize, 0usize);
    for (i, t) in truth.iter().enumerate() {
        let present = (0..take.frames())
            .filter(|&f| !take.is_missing(f, i))
            .count();
        all += present;
        if labelling.names[i].as_deref() == Some(t.as_str()) {
            good += present;
        }
    }
    good as f64 / all.max(1) as f64
}

#[test]
fn six_take_reference_pairs_label_at_least_99_percent() {
    let set = set();
    let mut worst = 1.0f64;
    for k in 0..3 {
        let (take, truth) = disguise(original(k), 17 + k as u64);
        for r in (0..3).filter(|&r| r != k) {
            let reference = Reference::from_take_frame(original(r), 0).unwrap();
            let t0 = std::time::Instant::now();
            let l = label_take(&take, &reference, &set, &LabelOptions::default()).unwrap();
            let ms = t0.elapsed().as_secs_f64() * 1e3;
            let acc = accuracy(&take, &l, &truth);
            let wrong: Vec<String> = truth
                .iter()
                .zip(&l.names)
                .filter(|(t, n)| n.as_deref() != Some(t.as_str()))
                .map(|(t, n)| format!("{t}->{n:?}"))
                .collect();
            let low = l.hits.iter().map(|h| h.frequency).fold(1.0f64, f64::min);
            eprintln!(
                "take {} ref {}: {:.2} % correct, {} unresolved, min frequency {low:.2}, \
                 {ms:.0} ms, wrong {wrong:?}",
                TAKES[k],
                TAKES[r],
                100.0 * acc,
                l.unresolved.len()
            );
            worst = worst.min(acc);
        }
    }
    // All six pairs measure 100 %; with 41 equally long trajectories ≥ 99 % already means no
    // marker named wrongly or left unresolved.
    assert!(worst >= 0.99, "worst pair {:.2} %", 100.0 * worst);
}

#[test]
fn applied_labels_restore_reference_order_and_samples() {
    let set = set();
    let (take, truth) = disguise(original(1), 5);
    let reference = Reference::from_take_frame(original(0), 0).unwrap();
    let l = label_take(&take, &reference, &set, &LabelOptions::default()).unwrap();
    let named = apply_labels(&take, &l, &reference);
    assert_eq!(named.labels, reference.labels);
    assert_eq!(named.frames(), take.frames());
    for (i, t) in truth.iter().enumerate() {
        let j = named.marker_index(t).unwrap();
        for f in [0, take.frames() / 2, take.frames() - 1] {
            assert_eq!(named.position(f, j), take.position(f, i));
            assert_eq!(named.provenance(f, j), take.provenance(f, i));
        }
    }
}

#[test]
fn a_reference_name_outside_the_marker_set_is_an_error_naming_it() {
    let set = set();
    let mut reference = Reference::from_take_frame(original(0), 0).unwrap();
    reference.labels[3] = "Bogus_Marker".into();
    let e = reference.validate(&set).unwrap_err().to_string();
    assert!(e.contains("Bogus_Marker"), "{e}");
    let e = label_take(original(1), &reference, &set, &LabelOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("Bogus_Marker"), "{e}");
}

#[test]
fn a_reference_frame_with_missing_markers_names_them() {
    let t = original(0);
    let mut positions = t.samples()[..t.markers()].to_vec();
    positions[2] = [f64::NAN; 3];
    let one = Take::new(t.labels.clone(), t.rate_hz, positions).unwrap();
    let e = Reference::from_take_frame(&one, 0).unwrap_err().to_string();
    assert!(e.contains(&t.labels[2]), "{e}");
    assert!(Reference::from_take_frame(&one, 1).is_err());
}

/// Keeps the take markers whose index passes `keep`, plus `extra` markers `offset` from the
/// chin that move with the head (collarbone-like body markers, as in the thesis's set-up).
fn subset(take: &Take, keep: impl Fn(usize) -> bool, extra: &[DVec3]) -> (Take, Vec<usize>) {
    let kept: Vec<usize> = (0..take.markers()).filter(|&i| keep(i)).collect();
    let chin = take.marker_index("Chin").unwrap();
    let mut labels: Vec<String> = kept.iter().map(|&i| take.labels[i].clone()).collect();
    labels.extend((0..extra.len()).map(|k| format!("Body{k}")));
    let mut positions = Vec::new();
    for f in 0..take.frames() {
        positions.extend(kept.iter().map(|&i| take.position(f, i)));
        let c = DVec3::from(take.position(f, chin));
        positions.extend(extra.iter().map(|o| (c + *o).to_array()));
    }
    (Take::new(labels, take.rate_hz, positions).unwrap(), kept)
}

#[test]
fn fewer_markers_than_the_reference_label_what_they_can() {
    let set = set();
    let (less, _) = subset(original(2), |i| i % 7 != 3, &[]);
    let (take, truth) = disguise(&less, 9);
    let reference = Reference::from_take_frame(original(0), 0).unwrap();
    let l = label_take(&take, &reference, &set, &LabelOptions::default()).unwrap();
    let acc = accuracy(&take, &l, &truth);
    eprintln!(
        "{} of 41 markers: {:.2} % correct",
        take.markers(),
        100.0 * acc
    );
    assert!(acc >= 0.97, "{acc}");
    // Nothing is named wrongly, and the output keeps the reference order.
    for (t, n) in truth.iter().zip(&l.names) {
        assert!(n.as_ref().is_none_or(|n| n == t), "{t} named {n:?}");
    }
    let named = apply_labels(&take, &l, &reference);
    let order: Vec<usize> = named
        .labels
        .iter()
        .filter_map(|n| reference.labels.iter().position(|r| r == n))
        .collect();
    assert!(order.windows(2).all(|w| w[0] < w[1]));
}

#[test]
fn extra_markers_stay_unresolved() {
    let set = set();
    let body = [
        DVec3::new(0.0, -0.12, -0.04),
        DVec3::new(0.09, -0.14, -0.06),
        DVec3::new(-0.09, -0.14, -0.06),
    ];
    let (more, _) = subset(original(1), |_| true, &body);
    let (take, truth) = disguise(&more, 3);
    let reference = Reference::from_take_frame(original(2), 0).unwrap();
    let l = label_take(&take, &reference, &set, &LabelOptions::default()).unwrap();
    for (i, t) in truth.iter().enumerate() {
        if t.starts_with("Body") {
            assert!(l.names[i].is_none(), "{t} named {:?}", l.names[i]);
            assert!(l.unresolved.contains(&take.labels[i]));
        }
    }
    let face: Vec<bool> = truth.iter().map(|t| !t.starts_with("Body")).collect();
    let good = (0..take.markers())
        .filter(|&i| face[i] && l.names[i].as_deref() == Some(truth[i].as_str()))
        .count();
    assert!(good >= 40, "{good} of 41 face markers named");
    let named = apply_labels(&take, &l, &reference);
    assert_eq!(named.markers(), 44);
    assert!(named.labels[41..]
        .iter()
        .all(|n| n.starts_with("Unlabeled")));
}

#[test]
fn empty_and_one_frame_takes_do_not_panic() {
    let set = set();
    let reference = Reference::from_take_frame(original(0), 0).unwrap();
    let opts = LabelOptions::default();
    let empty = Take::new(vec![], 60.0, vec![]).unwrap();
    let l = label_take(&empty, &reference, &set, &opts).unwrap();
    assert!(l.names.is_empty() && l.hits.is_empty());
    assert_eq!(apply_labels(&empty, &l, &reference).markers(), 0);
    let no_frames = Take::new(vec!["a".into()], 60.0, vec![]).unwrap();
    let l = label_take(&no_frames, &reference, &set, &opts).unwrap();
    assert_eq!(l.unresolved, vec!["a".to_string()]);

    let src = original(1);
    let one = Take::new(
        src.labels.clone(),
        src.rate_hz,
        src.samples()[..src.markers()].to_vec(),
    )
    .unwrap();
    let (one, truth) = disguise(&one, 1);
    let l = label_take(&one, &reference, &set, &opts).unwrap();
    assert!(accuracy(&one, &l, &truth) > 0.9);
    let all_missing =
        Take::new(vec!["a".into(), "b".into()], 60.0, vec![[f64::NAN; 3]; 4]).unwrap();
    let l = label_take(&all_missing, &reference, &set, &opts).unwrap();
    assert_eq!(l.unresolved.len(), 2);
    let single = Take::new(vec!["a".into()], 60.0, vec![[0.0, 0.8, 0.0]]).unwrap();
    assert!(label_take(&single, &reference, &set, &opts).is_ok());
    let zero = LabelOptions { every_nth_frame: 0 };
    assert!(label_take(&one, &reference, &set, &zero).is_ok());
}
