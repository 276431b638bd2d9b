//! The take readers on the embedded AnimFace takes (real data, assets/ATTRIBUTION.md): the
//! frame counts, rates, units and labels their conversion from Maya ASCII recorded.

use markerskin::markerset::MarkerSet;
use markerskin::mocap::{read_take, trc, Units};

use crate::shared::take_asset as asset;

#[test]
fn animface_takes_read_with_their_figures() {
    let set = MarkerSet::preset("animface41").unwrap();
    for (name, frames) in [
        ("CheeksMoCap.trc", 1499),
        ("EyebrowsMoCap.trc", 902),
        ("NoseMoCap.trc", 962),
    ] {
        let take = read_take(&asset(name)).unwrap();
        assert_eq!(take.markers(), 41, "{name}");
        assert_eq!(take.frames(), frames, "{name}");
        assert_eq!(take.rate_hz, 60.0, "{name}");
        assert_eq!(take.source_units, Units::Centimetres);
        assert_eq!(take.missing_fraction(), 0.0);
        assert!(
            set.missing_from(&take).is_empty(),
            "{name} lacks markers of animface41"
        );
        // Converted to metres: the file's extents are about x 7..21, y 63..85, z -3..9 cm.
        for p in take.samples() {
            assert!(
                p[0] > 0.06
                    && p[0] < 0.22
                    && p[1] > 0.62
                    && p[1] < 0.86
                    && p[2] > -0.04
                    && p[2] < 0.10,
                "{name}: {p:?}"
            );
        }
    }
}

#[test]
fn cheeks_take_survives_a_trc_roundtrip() {
    let take = read_take(&asset("CheeksMoCap.trc")).unwrap();
    let dir = std::env::temp_dir().join(format!("markerskin-trc-{}", std::process::id()));
    let out = dir.join("cheeks.trc");
    trc::write_trc(&take, &out).unwrap();
    let back = read_take(&out).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(back.labels, take.labels);
    assert_eq!(back.frames(), take.frames());
    let worst = back
        .samples()
        .iter()
        .flatten()
        .zip(take.samples().iter().flatten())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-11, "worst {worst} m");
}

/// Rows are placed by their Frame#: frames a file skips come back as missing samples with a
/// warning, a number that does not rise is refused by line, and a Time that disagrees with the
/// rate is said.
#[test]
fn trc_rows_are_placed_by_their_frame_numbers() {
    let path = asset("CheeksMoCap.trc");
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    // Header lines 0-4, a blank line, frame 1 on line 6.
    let data = |f: usize| 6 + f;
    let whole = trc::parse_trc(&text, &path).unwrap();
    let edited = |keep: &dyn Fn(usize, &str) -> Option<String>| -> String {
        lines
            .iter()
            .enumerate()
            .filter_map(|(i, l)| keep(i, l))
            .collect::<Vec<_>>()
            .join("\n")
    };
    // Frames 501-800 (lines of frames 500..800) cut out.
    let gap = edited(&|i, l| (!(data(500)..data(800)).contains(&i)).then(|| l.to_string()));
    let take = trc::parse_trc(&gap, &path).unwrap();
    assert_eq!(take.frames(), whole.frames());
    assert!(take.position(650, 0).iter().all(|c| c.is_nan()));
    assert_eq!(take.position(900, 3), whole.position(900, 3));
    assert!(
        take.warnings
            .iter()
            .any(|w| w.contains("frames skipped by Frame#")),
        "{:?}",
        take.warnings
    );
    // Two rows swapped, and a row repeated: refused by line.
    let swapped = edited(&|i, l| {
        Some(match i {
            i if i == data(10) => lines[data(11)].to_string(),
            i if i == data(11) => lines[data(10)].to_string(),
            _ => l.to_string(),
        })
    });
    let err = trc::parse_trc(&swapped, &path).unwrap_err().to_string();
    assert!(
        err.contains(&format!("line {}: Frame#", data(11) + 1)),
        "{err}"
    );
    let repeated =
        edited(&|i, l| Some(if i == data(11) { lines[data(10)] } else { l }.to_string()));
    assert!(trc::parse_trc(&repeated, &path).is_err());
    // A Time a second off on one row: read, and said.
    let late = edited(&|i, l| {
        Some(if i == data(20) {
            let mut f: Vec<String> = l.split('\t').map(String::from).collect();
            f[1] = format!("{:.6}", 20.0 / 60.0 + 1.0);
            f.join("\t")
        } else {
            l.to_string()
        })
    });
    let take = trc::parse_trc(&late, &path).unwrap();
    assert!(
        take.warnings.iter().any(|w| w.contains("Time disagrees")),
        "{:?}",
        take.warnings
    );
    // A jump past anything the file could hold is damage.
    let far = edited(&|i, l| {
        Some(if i == data(20) {
            l.replacen("21\t", "99999999\t", 1)
        } else {
            l.to_string()
        })
    });
    let err = trc::parse_trc(&far, &path).unwrap_err().to_string();
    assert!(err.contains("frames skipped"), "{err}");
    // The file as shipped reads without a word.
    assert!(whole.warnings.is_empty(), "{:?}", whole.warnings);
}
