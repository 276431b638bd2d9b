//! Cleaning against ground truth (issue targets): each AnimFace take corrupted with about 10 %
//! of samples dropped (zeros re-registered under new names, jitter, rigid head motion, shuffled
//! names), cleaned with another take's first frame as the neutral reference, and scored.

use crate::shared::embedded_take;
use markerskin::clean::corrupt::{corrupt, rigid_head, CorruptionSpec};
use markerskin::clean::evaluate::{evaluate, Evaluation};
use markerskin::clean::label::Reference;
use markerskin::clean::{clean_take, rigid_indices, CleanOptions};
use markerskin::markerset::MarkerSet;

const TAKES: [&str; 3] = ["CheeksMoCap.trc", "EyebrowsMoCap.trc", "NoseMoCap.trc"];

/// Corrupts, cleans and scores one take; `rigid` first makes its rigid markers exactly rigid.
fn score(i: usize, rigid: bool) -> (String, Evaluation) {
    let set = MarkerSet::preset("animface41").unwrap();
    let name = TAKES[i];
    let mut clean = embedded_take(name);
    if rigid {
        clean = rigid_head(&clean, &rigid_indices(&clean, &set).unwrap());
    }
    let reference = Reference::from_take_frame(&embedded_take(TAKES[(i + 1) % 3]), 0).unwrap();
    let spec = CorruptionSpec {
        seed: 11 + i as u64,
        ..CorruptionSpec::default()
    };
    let (raw, truth) = corrupt(&clean, &spec);
    let dropped: usize = truth.dropped.iter().map(|d| d.2 + 1 - d.1).sum();
    let dropped = dropped as f64 / (clean.frames() * clean.markers()) as f64;
    assert!(
        (dropped - 0.10).abs() < 0.03,
        "{name}: {dropped:.3} of samples dropped"
    );
    let result = clean_take(&raw, &set, Some(&reference), &CleanOptions::default()).unwrap();
    let e = evaluate(&raw, &truth, &result, &set).unwrap();
    eprintln!(
        "{name} (rigid head: {rigid}): {} raw markers -> {}; {e:?}",
        raw.markers(),
        result.take.markers()
    );
    (name.to_string(), e)
}

#[test]
fn cleaning_meets_the_targets_on_all_three_takes() {
    let mut clean_takes = 0;
    for i in 0..TAKES.len() {
        let (name, e) = score(i, false);
        assert!(
            e.labelled_correctly >= 0.99,
            "{name}: {:.4} labelled correctly",
            e.labelled_correctly
        );
        if let Some(rms) = e.fill_rms_m[0] {
            assert!(
                rms < 0.001,
                "{name}: RMS fill error {:.3} mm for gaps <= 250 ms",
                rms * 1000.0
            );
        }
        // As recorded, the AnimFace "rigid" markers move with expression by up to 4 mm, and
        // leaving out any one of them moves their best fit by 0.4-2.5° (see rigid_head): the
        // truth itself is that uncertain where some are hidden. Measured mean 0.15-0.26°, 95th
        // percentile 0.38-0.96° (the pose of a frame missing some of them is fitted to the
        // shape its nearest complete frames saw, which on an exactly rigid head halves the
        // error: clean_raw_takes; the carry from one complete frame it replaced scored mean
        // 0.14-0.20° here, p95 0.30-1.03°); these bounds guard what is reached.
        assert!(
            e.head_rotation_error_mean_deg < 0.3,
            "{name}: mean head rotation error {:.3} deg",
            e.head_rotation_error_mean_deg
        );
        assert!(
            e.head_rotation_error_p95_deg < 1.2,
            "{name}: 95th percentile head rotation error {:.3} deg",
            e.head_rotation_error_p95_deg
        );
        if e.unresolved == 0 {
            clean_takes += 1;
        }
    }
    eprintln!("{clean_takes} of 3 takes cleaned with nothing unresolved");
    assert_eq!(clean_takes, 3);
}

/// With a head that is truly rigid the head-motion truth is defined at every frame, and the
/// estimator is held to the 0.2° (mean over frames; measured 0.10-0.13°, 95th percentile
/// 0.21-0.26°; single frames reach 1.3°, from jitter on the 3-4 rigid markers left visible).
#[test]
fn head_rotation_error_is_under_0_2_degrees_on_a_rigid_head() {
    for i in 0..TAKES.len() {
        let (name, e) = score(i, true);
        assert!(
            e.head_rotation_error_mean_deg < 0.2,
            "{name}: mean head rotation error {:.3} deg",
            e.head_rotation_error_mean_deg
        );
        assert!(
            e.head_rotation_error_p95_deg < 0.3,
            "{name}: 95th percentile head rotation error {:.3} deg",
            e.head_rotation_error_p95_deg
        );
        assert!(e.labelled_correctly >= 0.99);
    }
}

#[test]
fn bad_input_names_what_is_missing() {
    let set = MarkerSet::preset("animface41").unwrap();
    let clean = embedded_take("NoseMoCap.trc");
    // Too few rigid markers: drop four of the six.
    let keep: Vec<usize> = (0..clean.markers())
        .filter(|&m| {
            !["ForeHead_M", "ForeHead_L", "ForeHead_R", "NoseTop"]
                .contains(&clean.labels[m].as_str())
        })
        .collect();
    let labels: Vec<String> = keep.iter().map(|&m| clean.labels[m].clone()).collect();
    let samples: Vec<[f64; 3]> = (0..clean.frames())
        .flat_map(|f| keep.iter().map(move |&m| (f, m)))
        .map(|(f, m)| clean.position(f, m))
        .collect();
    let partial = markerskin::mocap::Take::new(labels, clean.rate_hz, samples).unwrap();
    let mut small = set.clone();
    small
        .markers
        .retain(|d| partial.marker_index(&d.name).is_some());
    let err = clean_take(&partial, &small, None, &CleanOptions::default())
        .err()
        .expect("too few rigid markers");
    assert!(err.to_string().contains("rigid"), "{err}");
    let err = clean_take(&partial, &set, None, &CleanOptions::default())
        .err()
        .expect("markers missing from the set");
    assert!(err.to_string().contains("ForeHead_M"), "{err}");
    // A reference whose names the marker set does not know.
    let mut reference = Reference::from_take_frame(&clean, 0).unwrap();
    reference.labels[3] = "Elbow".into();
    let err = clean_take(&clean, &set, Some(&reference), &CleanOptions::default())
        .err()
        .expect("unknown reference name");
    assert!(err.to_string().contains("Elbow"), "{err}");
}
