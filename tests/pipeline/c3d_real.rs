//! The C3D reader on real files (tests/data/c3d, origins and licences in its LICENSES.md): the
//! figures the files' sources give, measured with ezc3d 1.7.2 / py-c3d 0.6, each checked here.

use markerskin::mocap::c3d::{encode_c3d, parse_c3d, read_c3d};
use markerskin::mocap::{Take, Units};
use std::path::{Path, PathBuf};

fn data(name: &str) -> PathBuf {
    crate::shared::repo("tests/data/c3d").join(name)
}

fn check(take: &Take, markers: usize, frames: usize, rate: f64, missing: f64, tolerance: f64) {
    assert_eq!(take.markers(), markers);
    assert_eq!(take.frames(), frames);
    assert_eq!(take.rate_hz, rate);
    let m = take.missing_fraction();
    assert!(
        (m - missing).abs() <= tolerance,
        "missing fraction {m}, expected {missing}"
    );
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

const EB015: [&str; 6] = [
    "Eb015pi", "Eb015pr", "Eb015si", "Eb015sr", "Eb015vi", "Eb015vr",
];

#[test]
fn eb015_all_six_formats_agree() {
    let takes: Vec<Take> = EB015
        .iter()
        .map(|n| read_c3d(&data(&format!("{n}.c3d"))).unwrap())
        .collect();
    for (name, t) in EB015.iter().zip(&takes) {
        check(t, 26, 450, 50.0, 0.0193, 0.0005);
        assert_eq!(t.source_units, Units::Millimetres, "{name}");
        assert_eq!(&t.labels[..3], ["RFT1", "RFT2", "RFT3"], "{name}");
        assert_eq!(t.labels[25], "pv4", "{name}"); // USED is 26 of 48 labels
    }
    // Same storage on Intel, SGI and DEC: identical. Integer against real: within the
    // 0.0833 mm integer step.
    for (a, b, tol) in [
        (0, 2, 0.0),
        (0, 4, 0.0),
        (1, 3, 0.0),
        (1, 5, 0.0),
        (0, 1, 0.05e-3),
        (4, 5, 0.05e-3),
    ] {
        let (ta, tb) = (&takes[a], &takes[b]);
        assert_eq!(
            ta.provenances(),
            tb.provenances(),
            "{} vs {}",
            EB015[a],
            EB015[b]
        );
        for (p, q) in ta.samples().iter().zip(tb.samples()) {
            if p[0].is_finite() {
                assert!(
                    (0..3).all(|k| (p[k] - q[k]).abs() <= tol),
                    "{} vs {}: {p:?} {q:?}",
                    EB015[a],
                    EB015[b]
                );
            }
        }
    }
}

#[test]
fn dec_integer_head_cluster() {
    let t = read_c3d(&data("read_NOTworking2.c3d")).unwrap();
    check(&t, 23, 670, 25.0, 0.0, 0.0);
    let (l, r) = (
        t.marker_index("LFHD").unwrap(),
        t.marker_index("RFHD").unwrap(),
    );
    let mean = (0..t.frames())
        .map(|f| distance(t.position(f, l), t.position(f, r)))
        .sum::<f64>()
        / t.frames() as f64;
    assert!((mean - 0.1132).abs() < 0.0005, "LFHD-RFHD {mean} m");
}

#[test]
fn optotrak() {
    let t = read_c3d(&data("Optotrak.c3d")).unwrap();
    check(&t, 54, 29, 30.0, 0.038, 0.002);
    assert_eq!(t.labels[0], "Marker_1");
}

#[test]
fn vicon() {
    let p = data("Vicon.c3d");
    let t = read_c3d(&p).unwrap();
    check(&t, 51, 580, 100.0, 0.0103, 0.0005);
    assert!(t.labels.iter().any(|l| l == "Daphnee:ASISr"));
}

#[test]
fn bts_with_blanks_in_labels() {
    let p = data("BTS.c3d");
    let t = read_c3d(&p).unwrap();
    check(&t, 22, 675, 100.0, 0.516, 0.001);
    assert!(t.labels.iter().any(|l| l == "r should"), "{:?}", t.labels);
}

#[test]
fn qualisys() {
    let p = data("Qualisys.c3d");
    let t = read_c3d(&p).unwrap();
    check(&t, 55, 340, 200.0, 0.0, 0.0);
}

#[test]
fn malformed_optitrack_file_is_rejected() {
    let err = read_c3d(&data("mocap36.c3d")).unwrap_err().to_string();
    assert!(
        err.contains("mocap36.c3d") && err.contains("POINT:LABELS"),
        "{err}"
    );
    assert!(err.contains("next-parameter offset"), "{err}");
}

#[test]
fn real_take_survives_write_and_read() {
    let t = read_c3d(&data("Eb015vr.c3d")).unwrap();
    let back = parse_c3d(&encode_c3d(&t).unwrap(), Path::new("mem.c3d")).unwrap();
    assert_eq!(
        (&back.labels, back.rate_hz, back.first_frame),
        (&t.labels, t.rate_hz, t.first_frame)
    );
    assert_eq!(back.provenances(), t.provenances());
    for (p, q) in t.samples().iter().zip(back.samples()) {
        if p[0].is_finite() {
            assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-6));
        }
    }
}

/// Deterministic xorshift64 so failures reproduce.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
}

#[test]
fn truncated_real_files_are_errors() {
    for name in [
        "Eb015pi.c3d",
        "Eb015sr.c3d",
        "Eb015vr.c3d",
        "read_NOTworking2.c3d",
        "Optotrak.c3d",
    ] {
        let bytes = std::fs::read(data(name)).unwrap();
        let full = parse_c3d(&bytes, Path::new(name)).unwrap();
        let mut errors = 0;
        for len in (0..bytes.len()).step_by(37) {
            // A cut on a frame boundary (Optotrak.c3d is such a file) or in the padding after
            // the data reads as the frames before it; anything else is an error.
            let Ok(t) = parse_c3d(&bytes[..len], Path::new(name)) else {
                errors += 1;
                continue;
            };
            {
                assert!(
                    t.frames() <= full.frames() && t.labels == full.labels,
                    "{name} cut to {len}"
                );
                let n = t.frames() * t.markers();
                assert_eq!(
                    t.provenances(),
                    &full.provenances()[..n],
                    "{name} cut to {len}"
                );
                assert!(t
                    .samples()
                    .iter()
                    .zip(full.samples())
                    .all(|(a, b)| a == b || a[0].is_nan()));
            }
        }
        assert!(errors > 100, "{name}: only {errors} cuts rejected");
    }
}

#[test]
fn random_bytes_are_errors() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    for i in 0..400 {
        let len = (rng.next() % 4096) as usize;
        let mut bytes: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
        if i % 2 == 0 && len > 600 {
            // Half get a plausible header and parameter header so parsing goes deeper.
            bytes[0] = 2;
            bytes[1] = 0x50;
            bytes[512 + 3] = 84 + (i % 3) as u8;
        }
        assert!(
            parse_c3d(&bytes, Path::new("random.c3d")).is_err(),
            "input {i}"
        );
    }
}

#[test]
fn bit_flipped_real_files_never_panic() {
    let mut rng = Rng(42);
    for name in [
        "Eb015pi.c3d",
        "Eb015sr.c3d",
        "Eb015vi.c3d",
        "Optotrak.c3d",
        "read_NOTworking2.c3d",
    ] {
        let bytes = std::fs::read(data(name)).unwrap();
        let params_end = (usize::from(bytes[0]) + 12) * 512; // flips mostly in header and parameters
        for _ in 0..300 {
            let mut b = bytes.clone();
            for _ in 0..1 + rng.next() % 4 {
                let at = (rng.next() as usize) % params_end.min(b.len());
                b[at] ^= 1 << (rng.next() % 8);
            }
            if let Ok(t) = parse_c3d(&b, Path::new(name)) {
                // Whatever was read must fit the file: no sample count beyond its bytes.
                assert!(t.frames() * t.markers() * 8 <= b.len());
            }
        }
    }
}

#[test]
fn header_claiming_huge_counts_is_rejected() {
    let mut bytes = std::fs::read(data("Eb015pi.c3d")).unwrap();
    let name = b"FRAMES";
    let at = bytes.windows(name.len()).position(|w| w == name).unwrap();
    let value = at + name.len() + 4;
    bytes[value..value + 2].copy_from_slice(&u16::MAX.to_le_bytes());
    bytes[2..4].copy_from_slice(&u16::MAX.to_le_bytes()); // header point count
    bytes[8..10].copy_from_slice(&u16::MAX.to_le_bytes()); // header last frame
    let err = parse_c3d(&bytes, Path::new("huge.c3d"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("POINT:FRAMES"), "{err}");
}
