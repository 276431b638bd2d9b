//! Mislabelled stretches and spikes on the embedded CheeksMoCap take, corrupted here with known
//! truth: each repaired to the uncorrupted take (`clean::integrity`, `clean::spikes`), and the
//! uncorrupted take left as it is.

use markerskin::clean::{clean_take, CleanOptions};
use markerskin::markerset::MarkerSet;
use markerskin::mocap::{read_take, Provenance, Take};
use std::path::Path;

fn cheeks() -> Take {
    read_take(Path::new("assets/takes/CheeksMoCap.trc")).unwrap()
}

/// Cleaning with neither the low-pass nor the head motion removed, so samples it keeps are
/// the raw ones: (the clean take, the report as JSON).
fn cleaned(raw: &Take) -> (Take, serde_json::Value) {
    let opts = CleanOptions {
        lowpass: None,
        remove_head_motion: false,
        ..CleanOptions::default()
    };
    let set = MarkerSet::resolve("animface41").unwrap();
    let r = clean_take(raw, &set, None, &opts).unwrap();
    (r.take, serde_json::to_value(&r.report).unwrap())
}

/// RMS distance, mm, between two takes with the same labels over `frames` (every marker).
fn rms_mm(a: &Take, b: &Take, frames: std::ops::Range<usize>) -> f64 {
    let (mut sum, mut n) = (0.0, 0);
    for f in frames {
        for m in 0..a.markers() {
            let j = b.marker_index(&a.labels[m]).unwrap();
            let d = glam::DVec3::from(a.position(f, m)) - glam::DVec3::from(b.position(f, j));
            sum += d.length_squared();
            n += 1;
        }
    }
    (sum / n as f64).sqrt() * 1e3
}

fn put(t: &mut Take, f: usize, m: usize, p: [f64; 3]) {
    t.set(f, m, Some(p), Provenance::Measured);
}

#[test]
fn exchanged_labels_long_spikes_frozen_and_copied_markers_are_repaired() {
    let truth = cheeks();
    let (clean_truth, report) = cleaned(&truth);
    assert_eq!(
        report["integrity"]["exchanges"].as_array().unwrap().len(),
        0
    );
    assert_eq!(report["integrity"]["dropped"].as_array().unwrap().len(), 0);
    let i = |name: &str| truth.marker_index(name).unwrap();
    let mut raw = truth.clone();
    // Two rigid markers exchanged for a second: through the head pose they move every marker.
    for (a, b, span) in [
        ("ForeHead_L", "ForeHead_R", 500..561),
        ("Mouth_Lend", "Mouth_Rend", 700..760),
    ] {
        for f in span {
            let (pa, pb) = (truth.position(f, i(a)), truth.position(f, i(b)));
            put(&mut raw, f, i(a), pb);
            put(&mut raw, f, i(b), pa);
        }
    }
    // Thrown 30 cm off for 6 frames, past the spike filter's window.
    for f in 900..906 {
        let mut p = truth.position(f, i("Chin"));
        p[0] += 0.3;
        put(&mut raw, f, i("Chin"), p);
    }
    // Frozen for 2 s, and a copy of its neighbour for 100 frames.
    let held = truth.position(1000, i("Mouth_Down"));
    for f in 1001..1120 {
        put(&mut raw, f, i("Mouth_Down"), held);
    }
    for f in 1200..1300 {
        put(
            &mut raw,
            f,
            i("Mouth_UpL1"),
            truth.position(f, i("Mouth_Up")),
        );
    }
    let (clean, report) = cleaned(&raw);
    let rms = |span| rms_mm(&clean, &clean_truth, span);
    // Exchanged back exactly; the others filled as gaps are (a few tenths of a mm).
    assert!(
        rms(500..561) < 1e-9 && rms(700..760) < 1e-9,
        "{}",
        rms(500..561)
    );
    // Filled as gaps: within a millimetre RMS over every marker, and a third of the corruption
    // or less.
    let before = |span| rms_mm(&raw, &truth, span);
    for span in [900..906, 1001..1120, 1200..1300] {
        let (after, was) = (rms(span.clone()), before(span.clone()));
        assert!(
            after < 1.0 && after < was / 3.0,
            "{span:?}: {was} → {after}"
        );
    }
    let dropped: Vec<String> = report["integrity"]["dropped"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| format!("{} {}", d["marker"].as_str().unwrap(), d["reason"]))
        .collect();
    assert_eq!(dropped.len(), 3, "{dropped:?}");
    assert!(dropped[0].starts_with("Chin") && dropped[0].contains("displaced"));
    assert!(dropped[1].starts_with("Mouth_Down") && dropped[1].contains("frozen"));
    assert!(dropped[2].starts_with("Mouth_UpL1") && dropped[2].contains("copy of Mouth_Up"));
    assert_eq!(
        report["integrity"]["exchanges"].as_array().unwrap().len(),
        4
    );
}

#[test]
fn a_three_frame_spike_on_a_moving_marker_is_taken_out_whole() {
    let truth = cheeks();
    let mut raw = truth.clone();
    let chin = truth.marker_index("Chin").unwrap();
    for f in 600..603 {
        let mut p = truth.position(f, chin);
        p[0] += 0.02;
        put(&mut raw, f, chin, p);
    }
    let (_, report) = cleaned(&raw);
    let frames: Vec<u64> = report["spikes"]["spikes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["marker"] == "Chin")
        .map(|s| s["frame"].as_u64().unwrap())
        .collect();
    assert_eq!(frames, vec![600, 601, 602]);
}
