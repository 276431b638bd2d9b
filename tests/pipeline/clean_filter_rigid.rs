//! Real-data checks of the clean stage's low-pass and rigid head motion on CheeksMoCap
//! (the SciPy reference comparisons live in src/clean/filter.rs's unit tests).

use glam::{DQuat, DVec3};
use markerskin::clean::rigid::*;
use markerskin::markerset::MarkerSet;
use markerskin::mocap::{Provenance, Take};
use std::path::Path;

fn rotation_error_deg(a: DQuat, b: DQuat) -> f64 {
    let d = RigidTransform {
        rotation: a * b.inverse(),
        translation: DVec3::ZERO,
    };
    d.angle().to_degrees()
}

fn cheeks() -> (Take, Vec<usize>) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/takes/CheeksMoCap.trc");
    let take = markerskin::mocap::trc::read_trc(Path::new(path)).unwrap();
    let set = MarkerSet::preset("animface41").unwrap();
    let rigid = set
        .rigid_markers()
        .map(|n| take.marker_index(n).unwrap())
        .collect();
    (take, rigid)
}

/// Smooth synthetic head motion, identity at frame 0, up to 8° and 3.7 cm.
fn synthetic(f: usize, frames: usize) -> RigidTransform {
    let s = (std::f64::consts::PI * f as f64 / (frames - 1) as f64).sin();
    let axis = DVec3::new(0.3, 1.0, -0.4).normalize();
    RigidTransform {
        rotation: DQuat::from_axis_angle(axis, 8f64.to_radians() * s * s),
        translation: DVec3::new(0.03, -0.02, 0.01) * s,
    }
}

#[test]
fn cheeks_head_motion_is_recovered_and_removed() {
    let (take, rigid) = cheeks();
    let n = take.frames();
    let own = estimate_head_motion(&take, &rigid, 0).unwrap();
    let (mut max_angle, mut max_shift) = (0.0f64, 0.0f64);
    let centroid = |f: usize| {
        rigid
            .iter()
            .map(|&m| DVec3::from(take.position(f, m)))
            .sum::<DVec3>()
            / 6.0
    };
    for (f, t) in own.frames.iter().enumerate() {
        let t = t.expect("CheeksMoCap has every rigid marker in every frame");
        max_angle = max_angle.max(t.angle().to_degrees());
        max_shift = max_shift.max((centroid(f) - centroid(0)).length());
    }
    let max_res = own
        .residual_m
        .iter()
        .flatten()
        .fold(0.0f64, |a, b| a.max(*b));
    eprintln!(
        "CheeksMoCap vs frame 1: max rotation {max_angle:.3} deg, centroid shift {:.3} cm, \
         max rigid residual {:.3} mm",
        max_shift * 100.0,
        max_res * 1000.0
    );
    assert!((3.0..4.5).contains(&max_angle), "{max_angle}");

    let mut positions = Vec::with_capacity(n * take.markers());
    for f in 0..n {
        let s = synthetic(f, n);
        positions.extend(
            take.frame(f)
                .iter()
                .map(|p| s.apply(DVec3::from(*p)).to_array()),
        );
    }
    let moved = Take::new(take.labels.clone(), take.rate_hz, positions).unwrap();
    let est = estimate_head_motion(&moved, &rigid, 0).unwrap();
    let mut worst = 0.0f64;
    for f in 0..n {
        // moved_f = S_f own_f ref, so S_f = est_f ∘ own_f⁻¹ (S_0 = identity).
        let got = est.frames[f]
            .unwrap()
            .compose(&own.frames[f].unwrap().inverse());
        worst = worst.max(rotation_error_deg(got.rotation, synthetic(f, n).rotation));
        assert!((got.translation - synthetic(f, n).translation).length() < 1e-9);
    }
    eprintln!("synthetic head motion: max rotation error {worst:e} deg");
    assert!(worst < 0.01);

    let a = stabilise(&take, &own);
    let b = stabilise(&moved, &est);
    let diff = a
        .samples()
        .iter()
        .zip(b.samples())
        .map(|(p, q)| (DVec3::from(*p) - DVec3::from(*q)).length())
        .fold(0.0f64, f64::max);
    assert!(diff < 1e-9, "{diff}");
    assert_eq!(a.provenances(), take.provenances());
    // The rigid markers of a stabilised frame sit on the reference pose.
    let resid = (0..6)
        .map(|i| {
            let m = rigid[i];
            (DVec3::from(a.position(700, m)) - DVec3::from(take.position(0, m))).length()
        })
        .fold(0.0f64, f64::max);
    assert!(resid < 0.005, "{resid}");
}

#[test]
fn best_reference_frame_finds_the_neutral_pose() {
    let (take, rigid) = cheeks();
    let pose = RigidTransform {
        rotation: DQuat::from_rotation_y(0.3),
        translation: DVec3::new(1.0, 0.0, -0.5),
    };
    let reference: Vec<DVec3> = rigid
        .iter()
        .map(|&m| pose.apply(DVec3::from(take.position(700, m))))
        .collect();
    let (f, rms) = best_reference_frame(&take, &rigid, &reference, 7).unwrap();
    assert_eq!(f, 700);
    assert!(rms < 1e-12, "{rms}");
    assert!(best_reference_frame(&take, &rigid[..2], &reference[..2], 1).is_none());
    assert!(best_reference_frame(&take, &rigid, &reference[..5], 1).is_none());
}

#[test]
fn errors_name_the_markers_and_frames() {
    let (mut take, rigid) = cheeks();
    let e = estimate_head_motion(&take, &rigid[..2], 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("ForeHead_M") && e.contains("ForeHead_L"), "{e}");
    assert!(estimate_head_motion(&take, &[0, 1, 999], 0).is_err());
    assert!(estimate_head_motion(&take, &[0, 1, 1], 0).is_err());
    assert!(estimate_head_motion(&take, &rigid, 5000).is_err());
    for &m in &rigid[..4] {
        take.set(3, m, None, Provenance::Missing);
    }
    let e = estimate_head_motion(&take, &rigid, 3)
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame 3") && e.contains("NoseTop"), "{e}");
    let track = estimate_head_motion(&take, &rigid, 0).unwrap();
    assert!(track.frames[3].is_none() && track.residual_m[3].is_none());
    // A frame without a transform is left as it is.
    let s = stabilise(&take, &track);
    // (compared bitwise: NaN != NaN)
    let bits =
        |t: &Take| -> Vec<u64> { t.frame(3).iter().flatten().map(|v| v.to_bits()).collect() };
    assert_eq!(bits(&s), bits(&take));
}

#[test]
fn head_track_csv_roundtrip_and_errors() {
    let (mut take, rigid) = cheeks();
    for &m in &rigid[..4] {
        take.set(5, m, None, Provenance::Missing);
    }
    let track = estimate_head_motion(&take, &rigid, 2).unwrap();
    let dir = std::env::temp_dir().join(format!("markerskin-rigid-{}", std::process::id()));
    let path = dir.join("head.csv");
    write_head_track_csv(&track, &path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("frame,time,qw,qx,qy,qz,rx,ry,rz,tx,ty,tz\n"));
    assert!(text.contains("\n5,0.08333333333333333,,,,,,,,,,\n"));
    let back = read_head_track_csv(&path).unwrap();
    assert_eq!(back.rate_hz, 60.0);
    assert_eq!(back.reference_frame, 2);
    assert_eq!(back.frames, track.frames);

    let bad = |body: &str, want: &str| {
        std::fs::write(&path, format!("{HEAD_TRACK_HEADER}\n{body}")).unwrap();
        let e = read_head_track_csv(&path).unwrap_err().to_string();
        assert!(e.contains(want), "{e} lacks {want}");
    };
    bad(
        "0,0,1,0,0,0,0,0,0,0,0,0\n1,0.5,1,0,0,x,0,0,0,0,0,0\n",
        "line 3, column 6 (qz)",
    );
    bad(
        "0,0,1,0,0,0,0,0,0,0,0,0\n2,0.5,,,,,,,,,,\n",
        "line 3, column 1 (frame)",
    );
    bad("0,0,1,0,0,0,0,0,0\n", "line 2");
    bad(
        "0,0,2,0,0,0,0,0,0,0,0,0\n1,0.5,,,,,,,,,,\n",
        "column 3 (qw)",
    );
    bad(
        "0,0,,,,,,,,,,\n1,0.5,,,,,,,,,,\n2,0.7,,,,,,,,,,\n",
        "line 3, column 2 (time)",
    );
    bad("0,0,,,,,,,,,,\n", "frame rate");
    std::fs::write(&path, "frame,time\n").unwrap();
    assert!(read_head_track_csv(&path)
        .unwrap_err()
        .to_string()
        .contains("line 1"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn lowpass_take_on_cheeks_matches_filtfilt_and_keeps_gaps() {
    use markerskin::clean::filter::*;
    let (mut take, _) = cheeks();
    let m = take.marker_index("Mouth_Lend").unwrap();
    for f in 600..620 {
        take.set(f, m, None, Provenance::Missing);
    }
    let before = take.clone();
    let report = lowpass_take(&mut take, DEFAULT_ORDER, DEFAULT_WN);
    assert_eq!(report.runs_filtered, take.markers() + 1);
    assert_eq!(report.runs_too_short, 0);
    let (b, a) = butter_lowpass(DEFAULT_ORDER, DEFAULT_WN);
    for run in [0..600usize, 620..take.frames()] {
        let x: Vec<f64> = run.clone().map(|f| before.position(f, m)[1]).collect();
        let y = filtfilt(&b, &a, &x).unwrap();
        let got: Vec<f64> = run.clone().map(|f| take.position(f, m)[1]).collect();
        assert_eq!(got, y);
    }
    assert!((600..620).all(|f| take.is_missing(f, m) && take.position(f, m)[0].is_nan()));
    assert_eq!(take.provenance(0, 0), Provenance::Filtered);
}
