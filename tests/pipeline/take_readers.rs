//! The take readers on the embedded AnimFace takes (real data, figures from shared/data/SOURCES.md).

use markerskin::markerset::MarkerSet;
use markerskin::mocap::{read_take, trc, Units};
use std::path::PathBuf;

fn asset(name: &str) -> PathBuf {
    markerskin::defaults::asset(&format!("assets/takes/{name}"))
}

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
